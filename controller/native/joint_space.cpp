// controller/baselines/terms.py on Pinocchio's and Eigen's C++ APIs (see joint_space.hpp).
#include "joint_space.hpp"

#include <string>

#include "errors.hpp"

namespace wbc {

JointSpaceTerms::JointSpaceTerms(const pinocchio::Model& model, const std::vector<Task>& tasks,
                                 const std::vector<PlaneContact>& contacts)
    : kin_(model), stack_(tasks), contacts_(contacts) {
  n = model.nv;
  c = 6 * static_cast<int>(contacts.size());
  k = n - 6;
  n_var = n + c;
  n_eq = 6 + c;
  stacked_rows(contacts, contact_rows, contact_bounds);
  n_cc = static_cast<int>(contact_rows.rows());
  n_in = n_cc + k;
  n_z = n_var - n_eq;
  eq = RowMatrix::Zero(n_eq, n_var);
  eq_rhs = Eigen::VectorXd::Zero(n_eq);
  ineq = RowMatrix::Zero(n_in, n_var);
  ineq.topRightCorner(n_cc, c) = contact_rows;
  lower = Eigen::VectorXd::Constant(n_in, -kQpInf);
  upper = Eigen::VectorXd::Constant(n_in, kQpInf);
  upper.head(n_cc) = contact_bounds;
  h_a = Eigen::VectorXd::Zero(k);
  task_jacobian = Eigen::MatrixXd::Zero(stack_.rows(), n);
  wrench_select = RowMatrix::Zero(5 * static_cast<int>(contacts.size()), n_var);
  for (int j = 0; j < static_cast<int>(contacts.size()); ++j) {  // S_f drops f_z (tangential_selection)
    const int keep[5] = {0, 1, 3, 4, 5};
    for (int i = 0; i < 5; ++i) wrench_select(5 * j + i, n + 6 * j + keep[i]) = 1.0;
  }
  y0 = Eigen::VectorXd::Zero(n_var);
  basis = Eigen::MatrixXd::Zero(n_var, n_z);
  ineq_z = RowMatrix::Zero(n_in, n_z);
  lower_z = Eigen::VectorXd::Zero(n_in);
  upper_z = Eigen::VectorXd::Zero(n_in);
  task_jacobian_z = RowMatrix::Zero(stack_.rows(), n_z);
  task_offset = Eigen::VectorXd::Zero(stack_.rows());
  contact_jacobian_ = Matrix6x::Zero(6, n);
  scaled_t_ = Eigen::MatrixXd::Zero(n_var, n_eq);
  qr_ = Eigen::HouseholderQR<Eigen::MatrixXd>(n_var, n_eq);
  q_full_ = Eigen::MatrixXd::Zero(n_var, n_var);
  basis_scaled_ = Eigen::MatrixXd::Zero(n_var, n_z);
  y0_scaled_ = Eigen::VectorXd::Zero(n_var);
  y_scaled_ = Eigen::VectorXd::Zero(n_var);
  shift_ = Eigen::VectorXd::Zero(n_in);
  scratch_ = Eigen::VectorXd::Zero(n_eq);
}

void JointSpaceTerms::update(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::VectorXd& h,
                             const Eigen::VectorXd& contact_drift, const Eigen::VectorXd& tau_lo,
                             const Eigen::VectorXd& tau_hi) {
  if (h.size() != n || contact_drift.size() != c || tau_lo.size() != k || tau_hi.size() != k)
    throw Error("joint-space terms: h needs " + std::to_string(n) + " entries, J̇_c q̇ " + std::to_string(c) +
                ", the torque limits " + std::to_string(k));
  const Eigen::MatrixXd& a = kin_.update_joint_space(q);  // A (CRBA), the Jacobians at q
  eq.topLeftCorner(6, n) = a.topRows(6);
  eq.topRightCorner(6, c).setZero();
  eq_rhs.head(6) = -h.head(6);
  auto t = ineq.bottomRows(k);  // T
  t.leftCols(n) = a.bottomRows(k);
  for (int j = 0; j < static_cast<int>(contacts_.size()); ++j) {
    kin_.contact_jacobian(contacts_[static_cast<std::size_t>(j)].frame_id, contact_jacobian_);  // LOCAL
    eq.block(0, n + 6 * j, 6, 6) = contact_jacobian_.leftCols(6).transpose();
    eq.block(6 + 6 * j, 0, 6, n) = contact_jacobian_;
    t.middleCols(n + 6 * j, 6) = contact_jacobian_.rightCols(k).transpose();
  }
  eq_rhs.tail(c) = -contact_drift;
  h_a = h.tail(k);
  lower.tail(k) = tau_lo - h_a;
  upper.tail(k) = tau_hi - h_a;
  stack_.jacobian(kin_, task_jacobian);
  reduce();
}

// terms.py's _reduce: one complete QR of the equality rows' transpose on y scaled to ŷ = D⁻¹y, D = diag(1, …,
// 1, σ, …, σ): (E D)ᵀ = [Q₁ Q₂] [R₁; 0], Ẑ = Q₂, ŷ₀ = Q₁ R₁⁻ᵀ f; Z = D Ẑ, y₀ = D ŷ₀. Eigen's Householder
// reflectors follow LAPACK's sign convention (numpy.linalg.qr), so the basis is the Python reference's.
void JointSpaceTerms::reduce() {
  scaled_t_ = eq.transpose();
  scaled_t_.bottomRows(c) *= kForceUnit;
  qr_.compute(scaled_t_);
  q_full_ = qr_.householderQ();
  basis_scaled_ = q_full_.rightCols(n_z);
  scratch_ = qr_.matrixQR().topRows(n_eq).triangularView<Eigen::Upper>().transpose().solve(eq_rhs);
  y0_scaled_.noalias() = q_full_.leftCols(n_eq) * scratch_;
  basis = basis_scaled_;
  basis.bottomRows(c) *= kForceUnit;
  y0 = y0_scaled_;
  y0.tail(c) *= kForceUnit;
  ineq_z.noalias() = ineq * basis;
  shift_.noalias() = ineq * y0;
  lower_z = lower - shift_;
  upper_z = upper - shift_;
  task_jacobian_z.noalias() = task_jacobian * basis.topRows(n);
  task_offset.noalias() = task_jacobian * y0.head(n);
}

void JointSpaceTerms::lift(const Eigen::VectorXd& z, Eigen::VectorXd& y) const {
  y = y0;
  y.noalias() += basis * z;
}

void JointSpaceTerms::project(const Eigen::VectorXd& y, Eigen::VectorXd& z) {
  y_scaled_ = y - y0_scaled_;
  y_scaled_.tail(c) = y.tail(c) / kForceUnit - y0_scaled_.tail(c);
  z.noalias() = basis_scaled_.transpose() * y_scaled_;
}

}  // namespace wbc

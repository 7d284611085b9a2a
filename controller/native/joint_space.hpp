// Joint-space terms of the QP-based baselines (section V; controller/baselines/terms.py): eq. 1 and
// J_c q̈ + J̇_c q̇ = 0 over y = (q̈, F_c), Γ eliminated by the actuated rows of eq. 1,
//     Γ(y) = T y + h_a,   T = [A_a  J_{c,a}ᵀ],
// and both equalities eliminated with one complete QR of their transpose: y = y₀ + Z z (Z: k columns,
// orthonormal with F_c counted in units of σ = 100 N), so that the baselines' QPs run over z with the
// inequality rows C Z z between the bounds shifted by C y₀. Refreshed on the RT tick from the joint-space
// dynamics (A by the CRBA, J by Pinocchio) on kinematics of its own: these methods have no
// contact-constrained operational-space terms for a non-RT thread (paper Remark 4).
#pragma once

#include <Eigen/Core>
#include <Eigen/QR>

#include <vector>

#include "contacts.hpp"
#include "dense_qp.hpp"
#include "kinematics.hpp"
#include "tasks.hpp"

namespace wbc {

// σ: the contact wrench unit of the reduced coordinates z [N] (terms.py's FORCE_UNIT).
constexpr double kForceUnit = 100.0;

class JointSpaceTerms {
 public:
  JointSpaceTerms(const pinocchio::Model& model, const std::vector<Task>& tasks,
                  const std::vector<PlaneContact>& contacts);

  // Fill every matrix at (q, q̇). h = b + g (n,) [N, N·m]; contact_drift: J̇_c q̇ (c,), LOCAL; tau_lo, tau_hi:
  // the torque limits (k,) [N·m].
  void update(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::VectorXd& h,
              const Eigen::VectorXd& contact_drift, const Eigen::VectorXd& tau_lo, const Eigen::VectorXd& tau_hi);

  void lift(const Eigen::VectorXd& z, Eigen::VectorXd& y) const;  // y = y₀ + Z z
  void project(const Eigen::VectorXd& y, Eigen::VectorXd& z);      // z = Ẑᵀ (D⁻¹y − ŷ₀): the warm start of y
  auto torque_map() const { return ineq.bottomRows(k); }    // T (k × n_var)

  // sizes: generalised velocities, contact DoF, actuated joints, y, equalities, contact rows, inequalities, z
  int n, c, k, n_var, n_eq, n_cc, n_in, n_z;
  Eigen::MatrixXd contact_rows;    // C_c (11N × 6N) of eq. 15
  Eigen::VectorXd contact_bounds;  // d_c (11N,)
  RowMatrix wrench_select;         // [0 S_f] (5N × n_var): the tangential wrench of eq. 10/11
  // after update
  RowMatrix eq, ineq;              // the 6 + c equality rows; the 11N contact rows, then the k torque rows
  Eigen::VectorXd eq_rhs, lower, upper;
  Eigen::MatrixXd task_jacobian;   // J_i stacked over the tasks (Σd × n)
  Eigen::VectorXd h_a;             // actuated rows of b + g (k,) [N·m]
  Eigen::VectorXd y0;              // a particular solution of the equalities
  Eigen::MatrixXd basis;           // Z (n_var × n_z)
  RowMatrix ineq_z;                // C Z
  Eigen::VectorXd lower_z, upper_z;
  RowMatrix task_jacobian_z;       // J_i Z_q̈ (Σd × n_z)
  Eigen::VectorXd task_offset;     // J_i y₀,q̈ (Σd,)

 private:
  void reduce();

  Kinematics kin_;
  TaskStack stack_;  // the tasks' Jacobians (its own scratch)
  std::vector<PlaneContact> contacts_;
  Matrix6x contact_jacobian_;
  Eigen::MatrixXd scaled_t_;  // (E D)ᵀ (n_var × n_eq)
  Eigen::HouseholderQR<Eigen::MatrixXd> qr_;
  Eigen::MatrixXd q_full_;    // Q (n_var × n_var)
  Eigen::MatrixXd basis_scaled_;
  Eigen::VectorXd y0_scaled_, shift_, scratch_, y_scaled_;
};

}  // namespace wbc

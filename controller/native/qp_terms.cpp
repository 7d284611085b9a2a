// controller/wbc/qp_terms.py: the task-oriented QP's matrices that change with the snapshot, not the weights.
#include "qp_terms.hpp"

namespace wbc {

QpTermsSpec qp_terms_spec(const std::vector<Task>& tasks, const std::vector<PlaneContact>& contacts,
                          const std::string& wrench_scale) {
  QpTermsSpec spec;
  int row = 0;
  for (const Task& t : tasks) {
    for (int j = 0; j < t.dim(); ++j)
      if (t.amend) spec.amend.push_back(row + j);
    row += t.dim();
  }
  Eigen::VectorXd d;
  stacked_rows(contacts, spec.cc, d);
  spec.pf = wrench_cost_weights(contacts, wrench_scale);
  return spec;
}

void compute_qp_terms(const DynamicsSnapshot& snap, const QpTermsSpec& spec, QpTerms& out) {
  const Eigen::Index k = snap.t_tasks.rows();
  const auto n_a = static_cast<Eigen::Index>(spec.amend.size());
  const Eigen::Index n_c = snap.t_w.cols();
  out.t_rho.resize(k, n_a + n_c);
  for (Eigen::Index j = 0; j < n_a; ++j) out.t_rho.col(j) = snap.t_tasks.col(spec.amend[static_cast<std::size_t>(j)]);
  out.t_rho.rightCols(n_c) = snap.t_w;
  out.e.noalias() = snap.jbar_c_t_s * out.t_rho;
  out.pe = spec.pf.asDiagonal() * out.e;
  Eigen::MatrixXd epe;
  epe.noalias() = out.e.transpose() * out.pe;
  out.epe = 0.5 * (epe + epe.transpose());  // exactly symmetric for H
  out.c_contact.noalias() = spec.cc * out.e;
  out.wt.noalias() = snap.s_phi.rightCols(k) * out.t_rho;  // W T, W = S Φ Sᵀ
}

}  // namespace wbc

// controller/wbc/qp_terms.py: the task-oriented QP's matrices that change with the snapshot, not the weights.
#include "snapshot.hpp"

namespace wbc {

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
}

}  // namespace wbc

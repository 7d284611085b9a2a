// controller/wbc/dynamics.py's compute_snapshot, with the QP terms of qp_terms.py (WholeBodyController.snapshot
// adds them on the Python side): the non-RT thread's work (Fig. 1). At a configuration q (design.md §3):
//
//     Λ_c = (J_c A⁻¹ J_cᵀ)⁻¹,  J̄_c = A⁻¹ J_cᵀ Λ_c,  Φ = A⁻¹ − J̄_c Λ_c⁻¹ J̄_cᵀ   (= A⁻¹ N_cᵀ, PSD)      (2, 8)
//     W = S Φ Sᵀ  (rank n − c; null space N_w of dimension c − 6, from the COD)                   (16)
//     M_i = J_i Φ Sᵀ,  J̃_i = M_i W⁺                                                              (3)
//     D = J̄_cᵀ Sᵀ N_w,  T_w = N_w D⁺ = N_w (DᵀD)⁻¹ Dᵀ           (eq. 6, the typo-free reading)
//
// The velocity-dependent parts (h, J̇ q̇) are not frozen here: the snapshot keeps the matrices that multiply
// them (J_i Φ, J_i J̄_c, J̄_cᵀ, Λ_c) and the RT tick refreshes c_i and μ_c every tick.
//
// Allocation: the intermediates live in a thread_local workspace sized by the first call (the non-RT side
// computes every snapshot with the same sizes); what remains is the snapshot itself (its matrices are new:
// it is immutable and shared with the RT side) and Pinocchio's own work inside update_dynamics.
#include "dynamics.hpp"

#include <chrono>

#include "errors.hpp"
#include "linalg.hpp"
#include "linalg_detail.hpp"
#include "priority.hpp"

namespace wbc {

namespace {

struct SnapshotWorkspace {
  Matrix6x frame;                                  // one contact's LOCAL Jacobian (6 × n)
  Eigen::MatrixXd j_c, a_inv_jct, jc_ainv_jct, chol, jbar_c;  // J_c (c × n), A⁻¹ J_cᵀ, J_c A⁻¹ J_cᵀ, J̄_c
  Eigen::MatrixXd phi;                                          // Φ (n × n)
  Eigen::MatrixXd j_all, jt_all, j_a_inv, n_c;
  std::vector<int> unit;  // unit_rows of J
  Eigen::MatrixXd d, dtd, dtd_inv, dtd_inv_dt;
  Eigen::VectorXd row_traces;
  std::vector<pinocchio::SE3> placements;
  std::vector<bool> is_force;
  std::vector<double> scales;
  RankRevealing fac, pinv_fac;
  PriorityMaps maps;
};

// dynamics._spd_inverse_strict: the inverse of a matrix that must be positive definite (Λ_c), by Cholesky.
void spd_inverse_strict(const Eigen::Ref<const Eigen::MatrixXd>& m, const char* what, Eigen::MatrixXd& chol,
                        Eigen::MatrixXd& out) {
  chol = m;
  const int info = detail::cholesky_upper(chol);
  if (info != 0)
    throw Error(std::string(what) + " is not positive definite (LAPACK info=" + std::to_string(info) +
                "): check the contacts/model");
  out.resize(m.rows(), m.rows());
  detail::cholesky_inverse(chol, out);
}

// Rows of the stacked J that are unit rows e_jᵀ: a posture task's (J = S = [0 I]), unit[row] = j; −1 elsewhere.
void unit_rows(const std::vector<Task>& tasks, const std::vector<int>& bounds, std::vector<int>& unit) {
  unit.assign(static_cast<std::size_t>(bounds.back()), -1);
  for (std::size_t i = 0; i < tasks.size(); ++i) {
    const Task& t = tasks[i];
    if (t.parts.size() != 1 || t.parts[0].kind != PartKind::Posture) continue;
    for (std::size_t j = 0; j < t.rows.size(); ++j) unit[static_cast<std::size_t>(bounds[i]) + j] = 6 + t.rows[j];
  }
}

// out = J B with J's unit rows copied from B's rows (exact: the product adds zeros) and each run of the
// other rows multiplied at once: a posture task makes 28 of paper-1's 42 rows.
void rows_times(const Eigen::MatrixXd& j, const std::vector<int>& unit, const Eigen::Ref<const Eigen::MatrixXd>& b,
                Eigen::MatrixXd& out) {
  const Eigen::Index rows = j.rows();
  out.resize(rows, b.cols());
  for (Eigen::Index r = 0; r < rows;) {
    if (unit[static_cast<std::size_t>(r)] >= 0) {
      out.row(r) = b.row(unit[static_cast<std::size_t>(r)]);
      ++r;
      continue;
    }
    Eigen::Index end = r + 1;
    while (end < rows && unit[static_cast<std::size_t>(end)] < 0) ++end;
    out.middleRows(r, end - r).noalias() = j.middleRows(r, end - r) * b;
    r = end;
  }
}

}  // namespace

SnapshotPtr compute_snapshot(Kinematics& kin, TaskStack& stack, const std::vector<PlaneContact>& contacts,
                             const Eigen::Ref<const Eigen::VectorXd>& q, long tick, const std::string& decomposition,
                             const std::string& resolution, const QpTermsSpec& terms) {
  const auto start = std::chrono::steady_clock::now();
  const bool dynamically_consistent = resolution == "dynamically_consistent";
  if (!dynamically_consistent && resolution != "pseudo_inverse")
    throw Error("unknown resolution " + detail::py_repr(resolution) +
                "; allowed: dynamically_consistent, pseudo_inverse");
  thread_local SnapshotWorkspace ws;
  auto snap = std::make_shared<DynamicsSnapshot>();
  const Eigen::MatrixXd& a_inv = kin.update_dynamics(q);  // A⁻¹ (n × n), by Pinocchio's O(n) algorithm
  const Eigen::Index nv = a_inv.rows(), k = nv - 6;
  const auto nc = static_cast<Eigen::Index>(6 * contacts.size());

  // ---- contact space (eq. 2, 8)
  ws.phi = a_inv;  // exactly symmetric (Kinematics::update_dynamics)
  if (nc > 0) {
    ws.j_c.resize(nc, nv);
    ws.frame.resize(6, nv);
    ws.placements.clear();
    for (std::size_t j = 0; j < contacts.size(); ++j) {
      kin.contact_jacobian(contacts[j].frame_id, ws.frame);  // LOCAL
      ws.j_c.middleRows<6>(static_cast<Eigen::Index>(6 * j)) = ws.frame;
      ws.placements.push_back(kin.placement(contacts[j].frame_id));
    }
    ws.a_inv_jct.noalias() = a_inv * ws.j_c.transpose();
    ws.jc_ainv_jct.noalias() = ws.j_c * ws.a_inv_jct;
    spd_inverse_strict(ws.jc_ainv_jct, "J_c A⁻¹ J_cᵀ (contacts redundant?)", ws.chol, snap->lambda_c);
    ws.jbar_c.noalias() = ws.a_inv_jct * snap->lambda_c;  // J̄_c (n × c)
    snap->jbar_c_t = ws.jbar_c.transpose();
    // A⁻¹ − J̄_c Λ_c⁻¹ J̄_cᵀ = A⁻¹ − A⁻¹ J_cᵀ Λ_c J_c A⁻¹
    ws.phi.triangularView<Eigen::Upper>() -= ws.jbar_c * ws.a_inv_jct.transpose();
    snap->grasp.resize(6, nc);
    grasp_map(ws.placements, snap->grasp);
  } else {
    ws.jbar_c.resize(nv, 0);
    snap->jbar_c_t.resize(0, nv);
    snap->lambda_c.resize(0, 0);
    snap->grasp.resize(6, 0);
  }
  // Φ symmetrised: its upper triangle mirrored (dynamics.py averages the two triangles; the same to rounding,
  // for half the product)
  detail::mirror_upper(ws.phi);
  const auto w = ws.phi.bottomRightCorner(k, k);  // W = S Φ Sᵀ (k × k)
  rank_revealing(w, decomposition, ws.fac, kDefaultRtol, true);

  // ---- tasks (eq. 3)
  const Eigen::Index rows = stack.rows();
  ws.j_all.resize(rows, nv);
  stack.jacobian(kin, ws.j_all);
  const std::vector<Task>& tasks = stack.tasks();
  const std::vector<int>& bounds = stack.bounds();
  unit_rows(tasks, bounds, ws.unit);
  rows_times(ws.j_all, ws.unit, ws.phi, snap->j_phi);
  const auto m_all = snap->j_phi.rightCols(k);  // M = J Φ Sᵀ
  if (dynamically_consistent) {
    ws.jt_all.noalias() = m_all * ws.fac.pinv;  // J̃ = J Φ Sᵀ W⁺ = J · (dynamically consistent inverse of S N_c)
  } else {
    // Baseline: the plain Moore–Penrose inverse of S N_c in place of the dynamically consistent one.
    ws.n_c.setIdentity(nv, nv);
    if (nc > 0) ws.n_c.noalias() -= ws.jbar_c * ws.j_c;  // N_c = I − J̄_c J_c
    rank_revealing(ws.n_c.bottomRows(k), decomposition, ws.pinv_fac, kDefaultRtol, false);
    ws.jt_all.noalias() = ws.j_all * ws.pinv_fac.pinv;
  }
  // tr(J_i A⁻¹ J_iᵀ) per task: the size of its inverse inertia without contacts or higher tasks
  rows_times(ws.j_all, ws.unit, a_inv, ws.j_a_inv);
  ws.row_traces = ws.j_a_inv.cwiseProduct(ws.j_all).rowwise().sum();
  ws.scales.resize(tasks.size());
  ws.is_force.resize(tasks.size());
  for (std::size_t i = 0; i < tasks.size(); ++i) {
    ws.scales[i] = ws.row_traces.segment(bounds[i], bounds[i + 1] - bounds[i]).sum();
    ws.is_force[i] = tasks[i].is_force;
  }
  priority_maps(m_all, ws.jt_all, bounds, w, ws.is_force, decomposition, ws.scales, ws.maps);

  // ---- contact wrench distribution (eq. 6, corrected)
  snap->jbar_c_t_s = snap->jbar_c_t.rightCols(k);  // J̄_cᵀ Sᵀ (c × k)
  const Eigen::MatrixXd& n_w = ws.fac.null_basis;
  if (n_w.cols() > 0) {
    ws.d.noalias() = snap->jbar_c_t_s * n_w;  // (c × (c − 6)), range(D) = ker G
    ws.dtd.noalias() = ws.d.transpose() * ws.d;
    ws.dtd_inv.resize(ws.dtd.rows(), ws.dtd.rows());
    spd_inverse(ws.dtd, decomposition, ws.dtd_inv);
    ws.dtd_inv_dt.noalias() = ws.dtd_inv * ws.d.transpose();
    snap->t_w.noalias() = n_w * ws.dtd_inv_dt;  // N_w D⁺
  } else {
    snap->t_w.setZero(k, nc);
  }

  snap->tick = tick;
  snap->q = q;
  snap->task_bounds = bounds;
  rows_times(ws.j_all, ws.unit, ws.jbar_c, snap->j_jbar_c);
  snap->s_phi = ws.phi.bottomRows(k);
  snap->t_tasks = std::move(ws.maps.t_all);
  snap->lambdas = std::move(ws.maps.lambdas);
  snap->task_full_rank = ws.maps.full_rank;
  snap->w_rank = ws.fac.rank;
  compute_qp_terms(*snap, terms, snap->qp_terms);
  snap->has_qp_terms = true;
  snap->compute_ns = static_cast<long>(
      std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now() - start).count());
  return snap;
}

}  // namespace wbc

// controller/wbc/priority.py: the dynamically consistent priority recursion (eq. 3, 4, 7, 12 as corrected in
// design.md §3) in the same stacked form, with the same rank decisions.
//
// * The leading tasks: the block Cholesky of G = J̃ W J̃ᵀ = Rᵀ R (R_ii its diagonal blocks) is block
//   Gram–Schmidt of J̃'s rows in the W inner product: Λ_{i|p}⁻¹ = R_iiᵀ R_ii, Ĵ = R⁻ᵀ J̃, J̃_{i|p} = R_iiᵀ Ĵ_i,
//   K_iᵀ = R_ii⁻¹ Ĵ_i, Λ_{i|p} = (R_iiᵀ R_ii)⁻¹, Ñ_{p(i)}ᵀ = I − Ĵ_{<i}ᵀ Ĵ_{<i} W — while each R_ii passes
//   spd_inverse's tests (_stacked_prefix). G's Cholesky stops as LAPACK's dpotrf does, at the first leading
//   minor that is not positive definite; the tasks above it keep that factor.
// * From the first task that fails, the recursion:
//     J̃_{i|p}ᵀ = Ñ_{p(i)}ᵀ J̃_iᵀ,  Λ_{i|p} = (J̃_{i|p} W J̃_{i|p}ᵀ)⁺,  K_i = J̃_{i|p}ᵀ Λ_{i|p},
//     Ñ_{p(i+1)}ᵀ = Ñ_{p(i)}ᵀ − K_i J̃_{i|p} W
// * The compensation Γ_i = core_i (u_i − M_i Σ_{j<i} Γ_j): T = 𝒞 (I + L)⁻¹ with L_ij = M_i core_j (j < i; zero
//   on a force task's rows), one unit lower-triangular solve.
//
// Workspace: thread_local, sized by the first call (the non-RT snapshot calls it with the same sizes every
// time); the outputs' matrices keep their buffers when the caller reuses ``out``.
#include "priority.hpp"

#include <cmath>

#include "errors.hpp"
#include "linalg.hpp"
#include "linalg_detail.hpp"

namespace wbc {

namespace {

// Rank threshold of the Λ_{i|p}⁻¹ tests (priority.RCOND, spd_inverse's default).
constexpr double kRcond = kDefaultRcond;

struct PriorityWorkspace {
  Eigen::MatrixXd jt_w, gram, jhat, jhat_w, cores, n_t, jtp_t, w_jtp_t, lam_inv, k_i, lower;
};

// priority._stacked_prefix: how many leading tasks the Cholesky G = Rᵀ R resolves (R over their rows is
// then gram's upper triangle, top-left).
int stacked_prefix(Eigen::Ref<Eigen::MatrixXd> gram, const std::vector<int>& bounds,
                   const std::vector<double>& scales) {
  const int count = static_cast<int>(bounds.size()) - 1;
  const int info = detail::cholesky_upper(gram);
  int tasks = count;
  if (info > 0) {  // the leading minor of order info is not positive definite: keep the tasks above it
    tasks = 0;
    while (tasks < count && bounds[static_cast<std::size_t>(tasks) + 1] < info) ++tasks;
    if (tasks == 0) return 0;
  }
  const double ratio = std::sqrt(kRcond);
  for (int i = 0; i < tasks; ++i) {
    const int start = bounds[static_cast<std::size_t>(i)], d = bounds[static_cast<std::size_t>(i) + 1] - start;
    const auto r_ii = gram.block(start, start, d, d);  // its upper triangle is R_ii
    const auto r_i = r_ii.diagonal();
    if (!std::isfinite(r_i.sum())) throw Error("cannot factor J̃ W J̃ᵀ with non-finite entries (NaN or inf)");
    if (!scales.empty()) {  // diag(R_iiᵀ R_ii) = diag(Λ_{i|p}⁻¹): its largest entry against RCOND × the scale
      double g_max = -INFINITY;
      for (int j = 0; j < d; ++j) g_max = std::max(g_max, r_ii.col(j).head(j + 1).squaredNorm());
      if (g_max <= kRcond * scales[static_cast<std::size_t>(i)]) return i;
    }
    if (!(r_i.minCoeff() > ratio * r_i.maxCoeff())) return i;
  }
  return tasks;
}

}  // namespace

void priority_maps(const Eigen::Ref<const Eigen::MatrixXd>& m_all, const Eigen::Ref<const Eigen::MatrixXd>& jt_all,
                   const std::vector<int>& bounds, const Eigen::Ref<const Eigen::MatrixXd>& w,
                   const std::vector<bool>& is_force, const std::string& decomposition,
                   const std::vector<double>& scales, PriorityMaps& out) {
  thread_local PriorityWorkspace ws;
  const Eigen::Index k = w.rows(), n = jt_all.rows();
  const int count = static_cast<int>(bounds.size()) - 1;
  if (count < 0 || bounds.back() != n || m_all.rows() != n || m_all.cols() != k || jt_all.cols() != k ||
      w.cols() != k || static_cast<int>(is_force.size()) != count ||
      (!scales.empty() && static_cast<int>(scales.size()) != count))
    throw Error("priority_maps: the stacks, W, the task bounds and the per-task flags do not fit together");
  out.lambdas.resize(static_cast<std::size_t>(std::max(count, 0)));
  out.full_rank.assign(static_cast<std::size_t>(std::max(count, 0)), true);
  if (count <= 0) {
    out.t_all.setZero(k, 0);
    out.stacked = 0;
    return;
  }
  auto first = [&](int i) { return static_cast<Eigen::Index>(bounds[static_cast<std::size_t>(i)]); };
  auto dim = [&](int i) { return first(i + 1) - first(i); };

  // G = J̃ W J̃ᵀ (Σd × Σd), its upper triangle (all that the Cholesky reads)
  ws.jt_w.noalias() = jt_all * w;
  ws.gram.resize(n, n);
  ws.gram.triangularView<Eigen::Upper>() = ws.jt_w * jt_all.transpose();
  const int stacked = stacked_prefix(ws.gram, bounds, scales);
  ws.cores.resize(k, n);  // 𝒞 = [core_1 … core_m]: K_i, or J̃_{i|p}ᵀ for a force task
  ws.n_t.setIdentity(k, k);  // Ñ_{p(i)}ᵀ
  if (stacked > 0) {
    const Eigen::Index rows = first(stacked);
    const auto chol = ws.gram.topLeftCorner(rows, rows);
    ws.jhat = jt_all.topRows(rows);  // Ĵ = R⁻ᵀ J̃
    chol.triangularView<Eigen::Upper>().transpose().solveInPlace(ws.jhat);
    for (int i = 0; i < stacked; ++i) {
      const Eigen::Index s = first(i), d = dim(i);
      const auto r_ii = chol.block(s, s, d, d);
      // K_iᵀ = R_ii⁻¹ Ĵ_i
      auto core_t = ws.cores.middleCols(s, d).transpose();
      core_t = ws.jhat.middleRows(s, d);
      r_ii.triangularView<Eigen::Upper>().solveInPlace(core_t);
      // Λ_{i|p} = (R_iiᵀ R_ii)⁻¹
      Eigen::MatrixXd& lam = out.lambdas[static_cast<std::size_t>(i)];
      lam.resize(d, d);
      detail::cholesky_inverse(r_ii, lam);
      if (is_force[static_cast<std::size_t>(i)])  // J̃_{i|p}ᵀ = Ĵ_iᵀ R_ii
        ws.cores.middleCols(s, d).noalias() =
            ws.jhat.middleRows(s, d).transpose() * r_ii.triangularView<Eigen::Upper>();
    }
    if (stacked < count) {  // Ñ_{p(i)}ᵀ = I − Ĵ_{<i}ᵀ Ĵ_{<i} W
      ws.jhat_w.noalias() = ws.jhat * w;
      ws.n_t.noalias() -= ws.jhat.transpose() * ws.jhat_w;
    }
  }
  for (int i = stacked; i < count; ++i) {
    const Eigen::Index s = first(i), d = dim(i);
    ws.jtp_t.noalias() = ws.n_t * jt_all.middleRows(s, d).transpose();  // J̃_{i|p}ᵀ (k × d)
    ws.w_jtp_t.noalias() = w * ws.jtp_t;
    // Λ_{i|p}⁻¹ by its upper triangle, mirrored (priority.py's product is symmetric to rounding)
    ws.lam_inv.resize(d, d);
    ws.lam_inv.triangularView<Eigen::Upper>() = ws.jtp_t.transpose() * ws.w_jtp_t;
    detail::mirror_upper(ws.lam_inv);
    Eigen::MatrixXd& lam = out.lambdas[static_cast<std::size_t>(i)];
    lam.resize(d, d);
    const double scale = scales.empty() ? -1.0 : scales[static_cast<std::size_t>(i)];
    out.full_rank[static_cast<std::size_t>(i)] = spd_inverse(ws.lam_inv, decomposition, lam, kRcond, scale);
    auto core = ws.cores.middleCols(s, d);
    if (is_force[static_cast<std::size_t>(i)]) {
      core = ws.jtp_t;
      if (i < count - 1) {
        ws.k_i.noalias() = ws.jtp_t * lam;  // K_i
        ws.n_t.noalias() -= ws.k_i * ws.w_jtp_t.transpose();
      }
    } else {
      core.noalias() = ws.jtp_t * lam;  // K_i
      if (i < count - 1) ws.n_t.noalias() -= core * ws.w_jtp_t.transpose();  // K_i J̃_{i|p} W (W symmetric)
    }
  }
  // T = 𝒞 (I + L)⁻¹ with L_ij = M_i core_j for j < i (0 on a force task's rows): T (I + L) = 𝒞.
  ws.lower.setZero(n, n);
  for (int i = 1; i < count; ++i) {
    if (is_force[static_cast<std::size_t>(i)]) continue;
    const Eigen::Index s = first(i), d = dim(i);
    ws.lower.block(s, 0, d, s).noalias() = m_all.middleRows(s, d) * ws.cores.leftCols(s);
  }
  // The diagonal blocks of I + L are identities: block back-substitution, T_j = 𝒞_j − Σ_{i>j} T_i L_ij, one
  // product per task (the same solve as priority.py's dtrtrs, without its passes over L's zero blocks).
  out.t_all = ws.cores;
  for (int j = count - 2; j >= 0; --j) {
    const Eigen::Index s = first(j), d = dim(j), below = first(j + 1);
    out.t_all.middleCols(s, d).noalias() -= out.t_all.rightCols(n - below) * ws.lower.block(below, s, n - below, d);
  }
  out.stacked = stacked;
}

}  // namespace wbc

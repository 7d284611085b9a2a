// controller/wbc/linalg.py on Eigen: the COD of eq. 16 (Householder QR with column pivoting, then a QR of
// [R₁₁ R₁₂]ᵀ), its symmetric variant, the SVD twin and the SPD inverse with linalg.py's rank tests.
//
// Same rank decisions as the Python: |R_ii| > rtol·|R_00| on the diagonal of the pivoted R (Eigen's
// ColPivHouseholderQR pivots on the largest remaining column norm with LAPACK's norm downdating, as dgeqp3),
// σ_i > rtol·σ_0 for the SVD; the Cholesky of spd_inverse follows LAPACK's dpotrf (linalg_detail.hpp).
//
// Workspaces: each function keeps its factorisations in a thread_local workspace, so that a caller that
// factors matrices of the same sizes again (the non-RT snapshot, every time) allocates nothing but the
// outputs that change size (RankRevealing's matrices keep their buffers when the rank does not change).
#include "linalg.hpp"

#include <Eigen/Cholesky>
#include <Eigen/QR>
#include <Eigen/SVD>

#include <cmath>

#include "errors.hpp"
#include "linalg_detail.hpp"

namespace wbc {

namespace detail {

int cholesky_upper(Eigen::Ref<Eigen::MatrixXd> a) {
  // LAPACK's dpotf2 (upper): row j of R from the rows above it; stops at the first pivot that is not positive
  // (or NaN) with info = j + 1, leaving rows 0 … j − 1 the Cholesky factor of the leading minor of order j.
  const Eigen::Index n = a.rows();
  for (Eigen::Index j = 0; j < n; ++j) {
    double ajj = a(j, j) - a.col(j).head(j).squaredNorm();
    if (!(ajj > 0.0)) {  // ajj ≤ 0 or NaN
      a(j, j) = ajj;
      return static_cast<int>(j) + 1;
    }
    ajj = std::sqrt(ajj);
    a(j, j) = ajj;
    const Eigen::Index rest = n - j - 1;
    if (rest > 0) {
      if (j > 0) a.row(j).tail(rest).noalias() -= a.col(j).head(j).transpose() * a.topRightCorner(j, rest);
      a.row(j).tail(rest) /= ajj;
    }
  }
  return 0;
}

void cholesky_inverse(const Eigen::Ref<const Eigen::MatrixXd>& r, Eigen::Ref<Eigen::MatrixXd> out) {
  // dpotrs(R, I) as LAPACK's dpotri does it: (Rᵀ R)⁻¹ = X Xᵀ with X = R⁻¹ upper triangular (dtrtri: column j
  // is −X₀₋ⱼ R₀₋ⱼ,ⱼ / R_jj), then X Xᵀ in place (dlauum) — a third of the flops of two triangular solves on I,
  // and exactly symmetric. Only R's upper triangle is read.
  const Eigen::Index n = r.rows();
  for (Eigen::Index j = 0; j < n; ++j) {
    const double x_jj = 1.0 / r(j, j);
    out(j, j) = x_jj;
    if (j > 0) {
      out.col(j).head(j).noalias() = out.topLeftCorner(j, j).triangularView<Eigen::Upper>() * r.col(j).head(j);
      out.col(j).head(j) *= -x_jj;
    }
  }
  for (Eigen::Index i = 0; i < n; ++i)  // (X Xᵀ)_ij = Σ_{p ≥ j} X_ip X_jp for j ≥ i: row i is read right of j only
    for (Eigen::Index j = i; j < n; ++j) out(i, j) = out.row(i).tail(n - j).dot(out.row(j).tail(n - j));
  mirror_upper(out);
}

void mirror_upper(Eigen::Ref<Eigen::MatrixXd> a) {
  const Eigen::Index n = a.rows();
  for (Eigen::Index j = 0; j + 1 < n; ++j) a.col(j).tail(n - j - 1) = a.row(j).tail(n - j - 1).transpose();
}

std::string py_repr(const std::string& s) {
  // Python's repr of a str, for the messages that quote a name as the Python does ({name!r}).
  const bool double_quotes = s.find('\'') != std::string::npos && s.find('"') == std::string::npos;
  const char quote = double_quotes ? '"' : '\'';
  std::string out(1, quote);
  for (char ch : s) {
    if (ch == '\\' || ch == quote) out += '\\';
    out += ch;
  }
  return out + quote;
}

}  // namespace detail

namespace {

using detail::cholesky_inverse;
using detail::cholesky_upper;

// linalg._require_finite's message. Checked on the input itself (Eigen's pivot search does not carry NaN
// into R's diagonal the way dgeqp3 does): the same matrices raise.
void require_finite(const Eigen::Ref<const Eigen::MatrixXd>& y) {
  if (!y.allFinite())
    throw Error("cannot factor a " + std::to_string(y.rows()) + "×" + std::to_string(y.cols()) +
                " matrix with non-finite entries (NaN or inf): the robot state or the model it was computed "
                "from is not finite");
}

void set_rank_zero(Eigen::Index m, Eigen::Index n, RankRevealing& out) {
  out.rank = 0;
  out.pinv.setZero(n, m);
  out.null_basis.setIdentity(n, n);
  out.range_basis.resize(m, 0);
}

// How many |R_ii| exceed rtol·|R_00| (the caller has checked R_00 ≠ 0).
int count_above(const Eigen::Ref<const Eigen::VectorXd>& diag, double rtol) {
  const double threshold = rtol * std::abs(diag[0]);
  int r = 0;
  for (Eigen::Index i = 0; i < diag.size(); ++i) r += std::abs(diag[i]) > threshold ? 1 : 0;
  return r;
}

struct CodWorkspace {
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr;  // Y P = Q R
  Eigen::HouseholderQR<Eigen::MatrixXd> qr2;       // [R₁₁ R₁₂]ᵀ = Z U
  Eigen::MatrixXd q, r_top_t, z, v, l_inv_q1t;
  Eigen::VectorXd diag, householder;
};

struct CodSymmetricWorkspace {
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr;  // W P = Q R
  Eigen::MatrixXd q, r1, pt_q1, c, x;
  Eigen::VectorXd diag, householder;
  Eigen::RowVectorXd householder_row;
};

struct SvdWorkspace {
  Eigen::BDCSVD<Eigen::MatrixXd> svd;
  Eigen::MatrixXd v1_scaled;
};

struct SpdWorkspace {
  Eigen::MatrixXd chol, sym;
  RankRevealing fac;
};

}  // namespace

void cod(const Eigen::Ref<const Eigen::MatrixXd>& y, RankRevealing& out, double rtol) {
  thread_local CodWorkspace ws;
  const Eigen::Index m = y.rows(), n = y.cols();
  require_finite(y);
  if (m == 0 || n == 0) return set_rank_zero(m, n, out);
  ws.qr.compute(y);
  const Eigen::MatrixXd& qr = ws.qr.matrixQR();
  ws.diag = qr.diagonal();
  if (ws.diag[0] == 0.0) return set_rank_zero(m, n, out);
  const int r = count_above(ws.diag, rtol);
  // Q₁ (m × r): the first r columns of Q = H₀ ⋯ H_{min(m,n)−1}, an orthonormal basis of range(Y).
  ws.q.resize(m, m);
  ws.qr.householderQ().evalTo(ws.q, ws.householder);
  out.range_basis = ws.q.leftCols(r);
  // Second QR: [R₁₁ R₁₂]ᵀ = Z U (n × r)  →  Y P = Q₁ Uᵀ Zᵀ, i.e. Y = Q₁ L (P Z)ᵀ with L = Uᵀ.
  ws.r_top_t = qr.topRows(r).triangularView<Eigen::Upper>().transpose();
  ws.qr2.compute(ws.r_top_t);
  ws.z.resize(n, n);
  ws.qr2.householderQ().evalTo(ws.z, ws.householder);
  ws.v.noalias() = ws.qr.colsPermutation() * ws.z;  // V = P Z
  // Y⁺ = V₁ L⁻¹ Q₁ᵀ = V₁ (Uᵀ)⁻¹ Q₁ᵀ (eq. 17, with R₁ = L).
  ws.l_inv_q1t = out.range_basis.transpose();
  ws.qr2.matrixQR().topLeftCorner(r, r).triangularView<Eigen::Upper>().transpose().solveInPlace(ws.l_inv_q1t);
  out.rank = r;
  out.pinv.noalias() = ws.v.leftCols(r) * ws.l_inv_q1t;
  out.null_basis = ws.v.rightCols(n - r);
}

namespace {

// cod_symmetric; bases = false: W⁺ and the rank alone (spd_inverse's rank-deficient case), from Q₁ instead of
// the whole Q.
void cod_symmetric_impl(const Eigen::Ref<const Eigen::MatrixXd>& w, RankRevealing& out, double rtol, bool bases) {
  // For symmetric W the row space equals the column space: W = Q₁ C Q₁ᵀ with C = Q₁ᵀ W Q₁ (r × r, positive
  // definite), i.e. eq. 16 with V₁ = Q₁, V₂ = Q₂; W⁺ = Q₁ C⁻¹ Q₁ᵀ (C by Cholesky), N_w = Q₂.
  thread_local CodSymmetricWorkspace ws;
  const Eigen::Index n = w.rows();
  require_finite(w);
  if (n == 0) return set_rank_zero(n, n, out);
  ws.qr.compute(w);
  ws.diag = ws.qr.matrixQR().diagonal();
  if (ws.diag[0] == 0.0) return set_rank_zero(n, n, out);
  const int r = count_above(ws.diag, rtol);
  if (bases) {
    ws.q.resize(n, n);
    ws.qr.householderQ().evalTo(ws.q, ws.householder);
  } else {  // Q₁ = Q [I; 0]
    ws.q.setIdentity(n, r);
    ws.qr.householderQ().applyThisOnTheLeft(ws.q, ws.householder_row);
  }
  const auto q1 = ws.q.leftCols(r);
  // C = Q₁ᵀ W Q₁ = R₁ Pᵀ Q₁ with R₁ = R's first r rows (Q₁ᵀ W P = R₁ exactly: a third of the flops of the
  // product; the same matrix up to rounding)
  ws.r1 = ws.qr.matrixQR().topRows(r).triangularView<Eigen::Upper>();
  ws.pt_q1.noalias() = ws.qr.colsPermutation().transpose() * q1;
  ws.c.noalias() = ws.r1 * ws.pt_q1;
  if (cholesky_upper(ws.c) != 0)  // C is positive definite by construction; the general COD if rounding says no
    return cod(w, out, rtol);
  // W⁺ = Q₁ C⁻¹ Q₁ᵀ = X Xᵀ with X = Q₁ R_c⁻¹ (C = R_cᵀ R_c): exactly symmetric
  ws.x = q1;
  ws.c.triangularView<Eigen::Upper>().solveInPlace<Eigen::OnTheRight>(ws.x);
  out.rank = r;
  out.pinv.setZero(n, n);
  out.pinv.selfadjointView<Eigen::Upper>().rankUpdate(ws.x);
  detail::mirror_upper(out.pinv);
  if (!bases) return;
  out.null_basis = ws.q.rightCols(n - r);
  out.range_basis = q1;
}

}  // namespace

void cod_symmetric(const Eigen::Ref<const Eigen::MatrixXd>& w, RankRevealing& out, double rtol) {
  cod_symmetric_impl(w, out, rtol, true);
}

void svd_rank_revealing(const Eigen::Ref<const Eigen::MatrixXd>& y, RankRevealing& out, double rtol) {
  // The twin of cod (the conventional OS-WBC route). The Python's numpy SVD fails on a non-finite matrix;
  // both raise linalg._require_finite's message.
  thread_local SvdWorkspace ws;
  const Eigen::Index m = y.rows(), n = y.cols();
  require_finite(y);
  if (m == 0 || n == 0) return set_rank_zero(m, n, out);
  ws.svd.compute(y, Eigen::ComputeFullU | Eigen::ComputeFullV);
  if (ws.svd.info() != Eigen::Success)
    throw Error("the SVD of a " + std::to_string(m) + "×" + std::to_string(n) + " matrix did not converge");
  const Eigen::VectorXd& s = ws.svd.singularValues();
  if (s[0] == 0.0) return set_rank_zero(m, n, out);
  const int r = count_above(s, rtol);
  const Eigen::MatrixXd& u = ws.svd.matrixU();
  const Eigen::MatrixXd& v = ws.svd.matrixV();
  ws.v1_scaled = v.leftCols(r) * s.head(r).cwiseInverse().asDiagonal();
  out.rank = r;
  out.pinv.noalias() = ws.v1_scaled * u.leftCols(r).transpose();
  out.null_basis = v.rightCols(n - r);
  out.range_basis = u.leftCols(r);
}

void rank_revealing(const Eigen::Ref<const Eigen::MatrixXd>& y, const std::string& decomposition, RankRevealing& out,
                    double rtol, bool symmetric) {
  if (decomposition == "cod") return symmetric ? cod_symmetric(y, out, rtol) : cod(y, out, rtol);
  if (decomposition == "svd") return svd_rank_revealing(y, out, rtol);
  throw Error("unknown decomposition " + detail::py_repr(decomposition) + "; allowed: cod, svd");
}

bool spd_inverse(const Eigen::Ref<const Eigen::MatrixXd>& m, const std::string& decomposition,
                 Eigen::Ref<Eigen::MatrixXd> out, double rcond, double scale) {
  thread_local SpdWorkspace ws;
  const Eigen::Index d = m.rows();
  if (m.cols() != d || out.rows() != d || out.cols() != d)
    throw Error("spd_inverse: a square matrix and an output of its size are needed");
  if (d == 0) return true;
  // The absolute test: a matrix uniformly far below the size it would have (a blocked task's Λ_{i|p}⁻¹ ~ 1e-31)
  // is zero. The sum excludes NaN and inf.
  if (scale >= 0.0) {
    const auto entries = m.diagonal();
    if (std::isfinite(entries.sum()) && entries.maxCoeff() <= rcond * scale) {
      out.setZero();
      return false;
    }
  }
  ws.chol = m;
  if (cholesky_upper(ws.chol) == 0) {
    const auto diag = ws.chol.diagonal();
    if (std::isfinite(diag.sum()) && diag.minCoeff() > std::sqrt(rcond) * diag.maxCoeff()) {
      cholesky_inverse(ws.chol, out);
      return true;
    }
  }
  ws.sym = 0.5 * (m + m.transpose());
  if (decomposition == "cod")  // rank_revealing(symmetric=True).pinv, without the bases
    cod_symmetric_impl(ws.sym, ws.fac, rcond, false);
  else
    rank_revealing(ws.sym, decomposition, ws.fac, rcond, true);
  out = ws.fac.pinv;
  return false;
}

}  // namespace wbc

// Rank-revealing factorisations for the dynamically consistent inverses (paper section III-B-1,
// controller/wbc/linalg.py): the complete orthogonal decomposition of eq. 16 on Householder QR with column
// pivoting, its symmetric variant for W = S Φ Sᵀ, an SVD twin, and the SPD inverse with rank tests.
//
//     Y = Q R Vᵀ = [Q₁ Q₂] [R₁ 0; 0 0] [V₁ᵀ; V₂ᵀ]        Y⁺ = V₁ R₁⁻¹ Q₁ᵀ,   null(Y) = range(V₂)      (16)
#pragma once

#include <Eigen/Core>

#include <string>

namespace wbc {

// |R_ii| / |R_00| (COD) or σ_i / σ_0 (SVD) below this is treated as zero (linalg.DEFAULT_RTOL).
constexpr double kDefaultRtol = 1e-9;
// Relative threshold of spd_inverse's rank tests (linalg.spd_inverse's rcond, priority.RCOND).
constexpr double kDefaultRcond = 1e-10;

struct RankRevealing {
  int rank = 0;
  Eigen::MatrixXd pinv;         // Y⁺ (n × m)
  Eigen::MatrixXd null_basis;   // orthonormal basis V₂ of null(Y) (n × (n − r))
  Eigen::MatrixXd range_basis;  // orthonormal basis Q₁ of range(Y) (m × r)
};

// COD of y (m × n). Raises wbc::Error for a NaN or infinite entry, with linalg.py's message.
void cod(const Eigen::Ref<const Eigen::MatrixXd>& y, RankRevealing& out, double rtol = kDefaultRtol);
// COD of a symmetric PSD matrix: W P = Q R alone reveals both spaces; W⁺ = Q₁ C⁻¹ Q₁ᵀ, C = Q₁ᵀ W Q₁.
void cod_symmetric(const Eigen::Ref<const Eigen::MatrixXd>& w, RankRevealing& out, double rtol = kDefaultRtol);
// The SVD twin (the conventional OS-WBC route).
void svd_rank_revealing(const Eigen::Ref<const Eigen::MatrixXd>& y, RankRevealing& out, double rtol = kDefaultRtol);
// "cod" or "svd" (symmetric: y is PSD); raises wbc::Error for another decomposition name.
void rank_revealing(const Eigen::Ref<const Eigen::MatrixXd>& y, const std::string& decomposition, RankRevealing& out,
                    double rtol = kDefaultRtol, bool symmetric = false);

// Inverse of a symmetric PSD matrix (d × d), the rank-revealing pseudo-inverse when it is singular; returns
// whether Cholesky succeeded with a good pivot ratio (full rank). scale < 0: no absolute test (linalg.py's
// scale=None). Same decisions as the Python: a largest diagonal entry ≤ rcond·scale gives a zero matrix.
bool spd_inverse(const Eigen::Ref<const Eigen::MatrixXd>& m, const std::string& decomposition,
                 Eigen::Ref<Eigen::MatrixXd> out, double rcond = kDefaultRcond, double scale = -1.0);

}  // namespace wbc

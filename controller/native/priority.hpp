// The dynamically consistent priority recursion (eq. 3, 4, 7, 12 as corrected; controller/wbc/priority.py),
// computed in the same stacked form as the Python reference, with the same rank decisions:
//
//     J̃_{i|p}ᵀ = Ñ_{p(i)}ᵀ J̃_iᵀ,  Λ_{i|p} = (J̃_{i|p} W J̃_{i|p}ᵀ)⁺,  K_i = J̃_{i|p}ᵀ Λ_{i|p},
//     Γ_i = K_i (ẍ_i − c_i − M_i Γ_{<i}),  Ñ_{p(i+1)}ᵀ = Ñ_{p(i)}ᵀ − K_i J̃_{i|p} W
//
// so that Γ = Σ_i T_i (ẍ_i − c_i); a force task contributes J̃_{i|p}ᵀ F_i. The leading tasks whose Λ_{i|p}⁻¹
// passes spd_inverse's tests come from one block Cholesky of J̃ W J̃ᵀ; the recursion continues from the first
// that does not; the compensation is one unit lower-triangular solve: T = 𝒞 (I + L)⁻¹.
#pragma once

#include <Eigen/Core>

#include <string>
#include <vector>

namespace wbc {

struct PriorityMaps {
  Eigen::MatrixXd t_all;                 // T = [T_1 … T_m] (k × Σd)
  std::vector<Eigen::MatrixXd> lambdas;  // Λ_{i|p} (d_i × d_i)
  std::vector<bool> full_rank;           // Λ_{i|p}⁻¹ invertible (False: conflicts with higher tasks)
  int stacked = 0;                       // leading tasks resolved by the stacked Cholesky
};

// m_all: M = J Φ Sᵀ (Σd × k); jt_all: J̃ (Σd × k); bounds: task row offsets (m + 1); w: W (k × k);
// is_force per task; scales: tr(J_i A⁻¹ J_iᵀ) per task (empty: none). Raises wbc::Error as priority.py does.
void priority_maps(const Eigen::Ref<const Eigen::MatrixXd>& m_all, const Eigen::Ref<const Eigen::MatrixXd>& jt_all,
                   const std::vector<int>& bounds, const Eigen::Ref<const Eigen::MatrixXd>& w,
                   const std::vector<bool>& is_force, const std::string& decomposition,
                   const std::vector<double>& scales, PriorityMaps& out);

}  // namespace wbc

// Contact-constrained operational-space terms (eq. 2–8) → one immutable DynamicsSnapshot: the non-RT side's
// work (Fig. 1), controller/wbc/dynamics.py's compute_snapshot with the QP terms of qp_terms.py added.
//
//     Λ_c = (J_c A⁻¹ J_cᵀ)⁻¹,  J̄_c = A⁻¹ J_cᵀ Λ_c,  Φ = A⁻¹ − J̄_c Λ_c⁻¹ J̄_cᵀ,  W = S Φ Sᵀ (COD: W⁺, N_w)
//     M_i = J_i Φ Sᵀ,  J̃_i = M_i W⁺ (eq. 3),  D = J̄_cᵀ Sᵀ N_w,  T_w = N_w D⁺ (eq. 6, typo-free)
#pragma once

#include <string>
#include <vector>

#include "contacts.hpp"
#include "kinematics.hpp"
#include "qp_terms.hpp"
#include "tasks.hpp"

namespace wbc {

// The snapshot at q on this thread's kin and stack (the non-RT side's own), with its QP terms. resolution:
// "dynamically_consistent" (the paper) or "pseudo_inverse" (section IV-A-3); decomposition "cod" or "svd".
// Raises wbc::Error with dynamics.py's messages (unknown resolution, J_c A⁻¹ J_cᵀ not positive definite…).
SnapshotPtr compute_snapshot(Kinematics& kin, TaskStack& stack, const std::vector<PlaneContact>& contacts,
                             const Eigen::Ref<const Eigen::VectorXd>& q, long tick, const std::string& decomposition,
                             const std::string& resolution, const QpTermsSpec& terms);

}  // namespace wbc

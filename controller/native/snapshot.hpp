// The contact-constrained dynamics at one configuration: the immutable result of the non-RT side (eq. 2–8,
// 16–20, controller/wbc/dynamics.py's DynamicsSnapshot) and the QP's weight-independent matrices of that
// snapshot (controller/wbc/qp_terms.py). Eigen and the standard library only: the binding includes this.
//
// Sizes: k actuated joints, n = k + 6, c = 6 × contacts, Σd task rows, n_var = amendable task rows + c.
#pragma once

#include <Eigen/Core>

#include <memory>
#include <vector>

namespace wbc {

// QpTerms of qp_terms.py: Γ(ρ) = T ρ + γ₀, F_c(ρ) = E ρ + f₀, the contact cost's P E and Eᵀ P E, C_c E.
struct QpTerms {
  Eigen::MatrixXd t_rho;      // T (k × n_var) = [T_i (amendable columns) | T_w]
  Eigen::MatrixXd e;          // E = J̄_cᵀ Sᵀ T (c × n_var)
  Eigen::MatrixXd pe;         // S_fᵀ S_f E (c × n_var)
  Eigen::MatrixXd epe;        // Eᵀ S_fᵀ S_f E (n_var × n_var), exactly symmetric
  Eigen::MatrixXd c_contact;  // C_c E (11N × n_var)
  Eigen::MatrixXd wt;         // W T (k × n_var), W = S Φ Sᵀ: S q̈(ρ) = W T ρ + … (joint-limit rows)
};

struct DynamicsSnapshot {
  long tick = 0;                  // RT tick of the state it was computed from
  Eigen::VectorXd q;              // that configuration (nq,)
  std::vector<int> task_bounds;   // row offsets of the tasks in the stacks (m + 1)
  Eigen::MatrixXd jbar_c_t;       // J̄_cᵀ (c × n)
  Eigen::MatrixXd lambda_c;       // Λ_c (c × c)
  Eigen::MatrixXd jbar_c_t_s;     // J̄_cᵀ Sᵀ (c × k): Γ → contact wrench (eq. 8)
  Eigen::MatrixXd j_phi;          // J_i Φ stacked (Σd × n)
  Eigen::MatrixXd j_jbar_c;       // J_i J̄_c stacked (Σd × c)
  Eigen::MatrixXd s_phi;          // S Φ (k × n): Φ's actuated rows (controller/wbc/joint_limits.py)
  Eigen::MatrixXd t_tasks;        // T = [T_1 … T_m] (k × Σd): Γ = T u + T_w F_c^opt
  Eigen::MatrixXd t_w;            // T_w = N_w D⁺ (k × c)
  Eigen::MatrixXd grasp;          // G of eq. 14 (6 × c)
  std::vector<Eigen::MatrixXd> lambdas;  // Λ_{i|p} per task
  std::vector<bool> task_full_rank;      // False: the task conflicts with higher ones
  int w_rank = 0;                 // rank of W (n − c expected)
  long compute_ns = 0;            // wall time of the computation [ns]
  bool has_qp_terms = false;
  QpTerms qp_terms;
};

using SnapshotPtr = std::shared_ptr<const DynamicsSnapshot>;

}  // namespace wbc

// The task-oriented QP (eq. 9–15) on proxsuite's dense solver: built once, updated, warm-started
// (controller/wbc/qp.py, TaskOrientedQp — the same settings, cost scaling, retries and recovery).
//
// Variables ρ = [ẍ_1^opt … ẍ_m^opt (amendable tasks), F_c^opt (c)]; Γ(ρ) = T ρ + γ₀ (eq. 12) and
// F_c(ρ) = E ρ + f₀ (eq. 13) are substituted through the snapshot's QP terms:
//     minimise ½ Σ_i (ρ_i − ẍ_i*)ᵀ H_i (ρ_i − ẍ_i*) + ½ h_{m+1} ‖W^½ S_f F_c(ρ)‖²          (eq. 9, 10)
//     subject to G F_c^opt = 0 (eq. 14), C_c F_c(ρ) ≤ d_c (eq. 15), Γ_min ≤ Γ(ρ) ≤ Γ_max, |ẍ_i^opt| ≤ ẍ_i^max,
//                this tick's bounds on the bounded rows (the capture-point limits) and, optionally, the joint-limit
//                rows q̈_min ≤ S q̈(ρ) ≤ q̈_max right below the torque rows (joint_limits.hpp).
#pragma once

#include <memory>
#include <vector>

#include "contacts.hpp"
#include "outputs.hpp"
#include "qp_terms.hpp"
#include "tasks.hpp"

namespace wbc {

struct QpResult {
  bool ok = false;
  QpStatus status = QpStatus::NotRun;
  int iterations = 0;            // outer iterations
  Eigen::VectorXd rho;           // the decision variables (n_var,)
  Eigen::VectorXd torque;        // Γ(ρ) (k,) [N·m], before clamping
  Eigen::VectorXd contact_wrench;  // F_c(ρ) (c,)
  Eigen::VectorXd xdd_opt;       // ẍ^opt over all task rows (the reference itself on fixed rows)
};

class TaskOrientedQp {
 public:
  TaskOrientedQp(const std::vector<Task>& tasks, const std::vector<PlaneContact>& contacts,
                 const Eigen::VectorXd& torque_lower, const Eigen::VectorXd& torque_upper,
                 const std::string& wrench_cost, const std::string& wrench_scale, double eps_abs, int max_iter,
                 const std::vector<int>& bounded_rows, bool joint_rows = false);
  ~TaskOrientedQp();
  TaskOrientedQp(const TaskOrientedQp&) = delete;
  TaskOrientedQp& operator=(const TaskOrientedQp&) = delete;

  void set_weights(const std::vector<double>& task_weights, double contact_weight);
  void set_torque_limits(const Eigen::VectorXd& lower, const Eigen::VectorXd& upper);
  // What compute_qp_terms needs (amendable rows, C_c, S_fᵀ W S_f), for the non-RT side.
  const QpTermsSpec& terms_spec() const;

  // Adopt snap ahead of the tick that uses it (qp.py's prepare: matrix update + one solve).
  void prepare(const SnapshotPtr& snap);
  // This tick's vectors and a warm-started solve. row_lower/row_upper: bounds of the bounded rows, or empty;
  // qdd_lower/qdd_upper: q̈_min, q̈_max (k,) [rad/s²] of the joint rows, or empty (unbounded).
  const QpResult& solve(const SnapshotPtr& snap, const Eigen::Ref<const Eigen::VectorXd>& reference,
                        const Eigen::Ref<const Eigen::VectorXd>& drift, const Eigen::Ref<const Eigen::VectorXd>& h,
                        const Eigen::Ref<const Eigen::VectorXd>& contact_drift,
                        const Eigen::Ref<const Eigen::VectorXd>& row_lower,
                        const Eigen::Ref<const Eigen::VectorXd>& row_upper,
                        const Eigen::Ref<const Eigen::VectorXd>& qdd_lower = Eigen::VectorXd(),
                        const Eigen::Ref<const Eigen::VectorXd>& qdd_upper = Eigen::VectorXd());
  void renew();  // the next solve on a fresh solver, the last solution kept as its fallback (qp.py's renew)
  void reset();  // forget the warm start (a reset of the robot)
  const QpResult& result() const;  // of the last solve

  QpProblem problem() const;
  int n_var() const;
  int n_eq() const;
  int n_in() const;
  int retries() const;        // solves retried on a fresh solver
  int joint_relaxations() const;  // ticks solved with the joint-limit rows let go (contacts, torques first)
  double cost_scale() const;  // factor applied to every weight before solving (qp.COST_SCALE_MAX)

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;  // proxsuite lives in qp.cpp only (its dense solver compiles slowly)
};

}  // namespace wbc

// The controller step: robot state + targets + newest snapshot → joint torques and diagnostics
// (controller/wbc/step.py, WholeBodyController.step). One RT tick (Fig. 1):
//   1. kinematics at (q, q̇): task values, ẋ, J̇ q̇; J̇_c q̇; h = b + g;
//   2. the PD references ẍ* and the fresh drifts c_i = J̇_i q̇ − J_i Φ h − J_i J̄_c J̇_c q̇;
//   3. the task-oriented QP (eq. 9–15), warm-started, with the capture-point bounds when enabled;
//   4. Γ (eq. 12) clamped to the torque limits (the last torque if not finite); the predicted wrench (eq. 13).
#pragma once

#include <memory>
#include <vector>

#include "baselines.hpp"
#include "capture.hpp"
#include "joint_limits.hpp"
#include "outputs.hpp"
#include "qp.hpp"
#include "spec.hpp"
#include "tasks.hpp"

namespace wbc {

class RtController {
 public:
  // The RT side of spec's controller on model (which must outlive it).
  RtController(const pinocchio::Model& model, const ControllerSpec& spec);
  ~RtController();

  const TaskStack& stack() const { return stack_; }
  const Kinematics& kinematics() const { return kin_; }
  const StepLayout& layout() const { return layout_; }
  TaskOrientedQp& qp() { return *qp_; }

  void set_weights(const std::vector<double>& task_weights, double contact_weight);
  void set_torque_limit(const Eigen::VectorXd& limit);
  void set_gains(int task, double kp, double kv) { stack_.set_gains(task, kp, kv); }

  // Update the RT kinematics at (q, q̇) (step.py's measure).
  void measure(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v);
  // Targets holding every task at its value at (q, q̇), in the stack's TargetLayout; the capture region is
  // taken here the first time (a start-up error, not one in the RT loop).
  void hold_targets(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v,
                    Eigen::Ref<Eigen::VectorXd> targets);
  void prepare(const SnapshotPtr& snap);
  // One tick; measured: measure() was already called at (q, v). out: layout().size entries.
  StepInfo step(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v,
                const Eigen::Ref<const Eigen::VectorXd>& targets, const SnapshotPtr& snap, bool measured,
                Eigen::Ref<Eigen::VectorXd> out);
  void renew();  // the next tick solves on a fresh QP solver (WholeBodyController.renew_solver)
  void reset();  // the QPs' warm starts and the last applied torque (a reset of the robot)

  // The method of the next ticks (section V, controller/baselines/methods.py): "proposed" (this QP, on
  // whatever snapshot it is given: pinv's too), "qp" (weighted_qp.py) or "hqp" (hqp.py). Throws Error for
  // another name, or for qp/hqp on tasks they do not offer (force tasks, acceleration limits).
  void set_method(const std::string& name);
  void set_baseline_weights(const std::vector<double>& task_weights, double contact_weight);
  const HierarchicalQp* hqp() const { return hqp_.get(); }

 private:
  const pinocchio::Model& model_;
  Settings settings_;
  std::vector<PlaneContact> contacts_;
  Kinematics kin_;
  TaskStack stack_;
  StepLayout layout_;
  std::unique_ptr<TaskOrientedQp> qp_;
  std::vector<int> capture_rows_;  // stacked rows of the CoM task's x and y, if the capture limits are on
  bool has_capture_ = false;
  CaptureRegion capture_;
  Eigen::VectorXd torque_limit_, last_torque_, contact_drift_, drift_;
  Eigen::MatrixXd cc_;
  Eigen::VectorXd dc_;
  Eigen::VectorXd amendment_;               // ẍ^opt − ẍ* (Σd,) scratch
  Eigen::VectorXd no_bounds_;               // empty: no bounded rows this tick
  Eigen::Vector2d capture_lower_, capture_upper_;  // this tick's bounds on c̈ (x, y) [m/s²]
  bool has_joint_limits_ = false;           // the QP has the joint-limit rows (settings.joint_limit_kp > 0)
  JointLimits joint_limits_;
  Eigen::VectorXd qdd_lower_, qdd_upper_;   // this tick's q̈_min, q̈_max (k,) [rad/s²], or empty

  std::unique_ptr<JointSpaceTerms> terms_;  // the baselines' terms (null: this task set has none)
  std::unique_ptr<WeightedQp> weighted_;
  std::unique_ptr<HierarchicalQp> hqp_;
  JointSpaceMethod* baseline_ = nullptr;   // the active baseline, null for "proposed"
  std::string unsupported_;               // why this task set has no baselines ("" if it has)
  Eigen::VectorXd tau_lo_;                 // −limit, for the baselines' terms
  Eigen::VectorXd joint_torque_, achieved_, wrench_;  // a baseline tick's Γ(y), ẍ_i and F_c

  // 1. of step(): kinematics, the task references and J̇_c q̇ (every method's shared part)
  void evaluate(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v,
                const Eigen::Ref<const Eigen::VectorXd>& targets, bool measured);
  // Clamp Γ to the limits into out's torque (the last torque if not finite), write every other field.
  void write_outputs(const Eigen::VectorXd& torque_raw, const Eigen::VectorXd& xdd_opt,
                     const Eigen::VectorXd& contact_wrench, Eigen::Ref<Eigen::VectorXd> out);
  void step_joint_space(Eigen::Ref<Eigen::VectorXd> out, StepInfo& info);
  void check_finite_state(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v) const;
};

}  // namespace wbc

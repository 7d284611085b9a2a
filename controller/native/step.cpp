// controller/wbc/step.py: the RT tick of WholeBodyController (see step.hpp). Every workspace is sized at
// construction; a tick allocates nothing.
#include "step.hpp"

#include <chrono>
#include <cmath>
#include <string>

#include "errors.hpp"

namespace wbc {
namespace {

using ConstRef = Eigen::Ref<const Eigen::VectorXd>;


// step.py's _capture_rows_of: the stacked rows of the CoM task's x and y (the capture-point limits act on
// them), if enabled (γ > 0).
std::vector<int> capture_rows_of(const TaskStack& stack, double gain) {
  if (gain <= 0.0) return {};
  for (std::size_t ti = 0; ti < stack.tasks().size(); ++ti) {
    const Task& task = stack.tasks()[ti];
    if ((task.kind == "com" || task.kind == "com_orientation") && task.amend) {  // tasks.COM_KINDS
      std::vector<int> selected;
      for (int j = 0; j < task.dim(); ++j) {
        const int r = task.rows[static_cast<std::size_t>(j)];
        if (r == 0 || r == 1) selected.push_back(stack.bounds()[ti] + j);
      }
      if (selected.size() == 2) return selected;
    }
  }
  throw Error("capture_gain > 0 needs an amendable CoM task controlling x and y");
}

// The first non-finite entry of x as "name[i] = value", or empty.
std::string first_non_finite(const char* name, const ConstRef& x) {
  for (Eigen::Index i = 0; i < x.size(); ++i)
    if (!std::isfinite(x[i])) return std::string(name) + "[" + std::to_string(i) + "] = " + std::to_string(x[i]);
  return {};
}

}  // namespace

RtController::RtController(const pinocchio::Model& model, const ControllerSpec& spec)
    : model_(model),
      settings_(spec.settings),
      contacts_(PlaneContact::from_specs(spec.contacts)),
      kin_(model),
      stack_(Task::from_specs(spec.tasks, model.nv)),
      layout_(model.nv - 6, stack_.rows(), static_cast<int>(stack_.tasks().size()), 6 * static_cast<int>(contacts_.size())) {
  const int k = model.nv - 6;
  if (spec.torque_limit.size() != k)
    throw Error("torque limits need k = " + std::to_string(k) + " entries, got " + std::to_string(spec.torque_limit.size()));
  capture_rows_ = capture_rows_of(stack_, settings_.capture_gain);
  torque_limit_ = spec.torque_limit;
  has_joint_limits_ = settings_.joint_limit_kp > 0.0;
  if (has_joint_limits_) {  // the actuated joints' ranges (the spec's: the model built from arrays has none)
    if (spec.joint_lower.size() != k || spec.joint_upper.size() != k)
      throw Error("joint limits need k = " + std::to_string(k) + " lower and upper entries, got " +
                  std::to_string(spec.joint_lower.size()) + " and " + std::to_string(spec.joint_upper.size()));
    joint_limits_ = JointLimits(spec.joint_lower, spec.joint_upper, settings_.joint_limit_kp,
                                settings_.joint_limit_kv, settings_.joint_limit_margin);
    qdd_lower_.setZero(k);
    qdd_upper_.setZero(k);
  }
  qp_ = std::make_unique<TaskOrientedQp>(stack_.tasks(), contacts_, -torque_limit_, torque_limit_, settings_.wrench_cost,
                                         settings_.wrench_scale, settings_.qp_eps_abs, settings_.qp_max_iter,
                                         capture_rows_, has_joint_limits_);
  qp_->set_weights(spec.task_weights, spec.contact_weight);
  stacked_rows(contacts_, cc_, dc_);
  last_torque_.setZero(k);
  contact_drift_.setZero(6 * static_cast<Eigen::Index>(contacts_.size()));
  drift_.setZero(stack_.rows());
  amendment_.setZero(stack_.rows());
  capture_lower_.setZero();
  capture_upper_.setZero();
  tau_lo_ = -torque_limit_;
  // the comparison methods, where the task set allows them (base.py: no force task, no acceleration limit)
  for (const Task& task : stack_.tasks())
    if (unsupported_.empty() && (task.is_force || task.has_accel_limit()))
      unsupported_ = "task '" + task.name + "': " + (task.is_force ? "force tasks" : "task acceleration limits") +
                     " are only offered by methods proposed, pinv";
  if (unsupported_.empty()) {
    terms_ = std::make_unique<JointSpaceTerms>(model, stack_.tasks(), contacts_);
    weighted_ = std::make_unique<WeightedQp>(*terms_, stack_.tasks(), settings_.qp_eps_abs, settings_.qp_max_iter);
    hqp_ = std::make_unique<HierarchicalQp>(*terms_, stack_.tasks(), settings_.qp_max_iter);
    set_baseline_weights(spec.task_weights, spec.contact_weight);
    joint_torque_.setZero(k);
    achieved_.setZero(stack_.rows());
    wrench_.setZero(terms_->c);
  }
}

RtController::~RtController() = default;

void RtController::set_weights(const std::vector<double>& task_weights, double contact_weight) {
  qp_->set_weights(task_weights, contact_weight);
}

void RtController::set_torque_limit(const Eigen::VectorXd& limit) {
  if (limit.size() != torque_limit_.size())
    throw Error("torque limits need k = " + std::to_string(torque_limit_.size()) + " entries");
  qp_->set_torque_limits(-limit, limit);
  torque_limit_ = limit;
  tau_lo_ = -limit;
}

void RtController::check_finite_state(const ConstRef& q, const ConstRef& v) const {
  if (std::isfinite(q.sum() + v.sum())) return;  // a sum is finite iff every entry is (barring overflow)
  std::string where = first_non_finite("q", q);
  if (where.empty()) where = first_non_finite("v", v);
  if (where.empty()) where = "q and v overflow";
  throw Error("the robot state is not finite (" + where + ")");
}

void RtController::measure(const ConstRef& q, const ConstRef& v) {
  check_finite_state(q, v);
  kin_.update_motion(q, v);  // h = b + g, placements, velocities, drifts (q̈ = 0)
}

void RtController::hold_targets(const ConstRef& q, const ConstRef& v, Eigen::Ref<Eigen::VectorXd> targets) {
  if (targets.size() != stack_.target_layout().size)
    throw Error("targets need " + std::to_string(stack_.target_layout().size) + " entries, got " +
                std::to_string(targets.size()));
  measure(q, v);
  if (!capture_rows_.empty() && !has_capture_) {  // an error here is a start-up error, not one in the RT loop
    capture_ = support_region(kin_, contacts_, settings_.capture_margin, settings_.capture_gain);
    has_capture_ = true;
  }
  stack_.hold_targets(kin_, targets);
}

void RtController::prepare(const SnapshotPtr& snap) { qp_->prepare(snap); }

void RtController::evaluate(const ConstRef& q, const ConstRef& v, const ConstRef& targets, bool measured) {
  if (targets.size() != stack_.target_layout().size)
    throw Error("targets have " + std::to_string(targets.size()) + " entries; the tasks need " +
                std::to_string(stack_.target_layout().size));
  if (!measured) measure(q, v);
  // task values, errors, ẋ, J̇ q̇ and the PD references ẍ* (or F*)
  stack_.evaluate(kin_, targets);
  // J̇_c q̇ stacked over the contacts (c,)
  for (std::size_t j = 0; j < contacts_.size(); ++j)
    contact_drift_.segment<6>(6 * static_cast<Eigen::Index>(j)) = kin_.contact_drift(contacts_[j].frame_id);
}

void RtController::write_outputs(const Eigen::VectorXd& torque_raw, const Eigen::VectorXd& xdd_opt,
                                 const Eigen::VectorXd& contact_wrench, Eigen::Ref<Eigen::VectorXd> out) {
  // Γ clamped to the limits (NaN kept, as numpy's minimum/maximum do); the last torque if not finite
  const Eigen::Index k = torque_limit_.size();
  auto torque = out.segment(layout_.torque, k);
  for (Eigen::Index i = 0; i < k; ++i) {
    double t = torque_raw[i];
    const double limit = torque_limit_[i];
    if (t > limit) t = limit;
    if (t < -limit) t = -limit;
    torque[i] = t;
  }
  if (!std::isfinite(torque.sum())) torque = last_torque_;  // a sum is finite iff every entry is
  last_torque_ = torque;
  out.segment(layout_.torque_raw, k) = torque_raw;
  const Eigen::Index rows = stack_.rows();
  out.segment(layout_.reference, rows) = stack_.reference();
  out.segment(layout_.xdd_opt, rows) = xdd_opt;
  amendment_ = xdd_opt - stack_.reference();
  stack_.norms(amendment_, out.segment(layout_.amendment, static_cast<Eigen::Index>(stack_.tasks().size())));
  out.segment(layout_.errors, rows) = stack_.error();
  const Eigen::Index c = contact_drift_.size();
  out.segment(layout_.contact_wrench, c) = contact_wrench;
  auto margin = out.segment(layout_.contact_margin, dc_.size());  // d − C F_c (≥ 0: the row of eq. 15 holds)
  margin = dc_;
  margin.noalias() -= cc_ * contact_wrench;
}

StepInfo RtController::step(const ConstRef& q, const ConstRef& v, const ConstRef& targets, const SnapshotPtr& snap,
                            bool measured, Eigen::Ref<Eigen::VectorXd> out) {
  const auto start = std::chrono::steady_clock::now();
  if (!snap) throw Error("no dynamics snapshot");
  if (out.size() != layout_.size)
    throw Error("the step's output buffer needs " + std::to_string(layout_.size) + " entries, got " +
                std::to_string(out.size()));
  // 1. kinematics at (q, q̇), the references ẍ* and the drifts J̇ q̇, J̇_c q̇
  evaluate(q, v, targets, measured);
  StepInfo info;
  info.snapshot_tick = snap->tick;
  info.shared_ns = static_cast<long>(
      std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now() - start).count());
  if (baseline_ != nullptr) {
    step_joint_space(out, info);
  } else {
    const Eigen::VectorXd& h = kin_.h();
    // 2. c_i = J̇_i q̇ − J_i Φ h − J_i J̄_c J̇_c q̇, fresh every tick
    drift_ = stack_.drift();
    drift_.noalias() -= snap->j_phi * h;
    drift_.noalias() -= snap->j_jbar_c * contact_drift_;
    // 3. the task-oriented QP, with this tick's capture-point bounds on the CoM's x and y and joint-limit rows
    if (has_joint_limits_) joint_limits_.acceleration_bounds(q.tail(qdd_lower_.size()), v.tail(qdd_lower_.size()),
                                                             qdd_lower_, qdd_upper_);
    const QpResult* result;
    if (!capture_rows_.empty()) {
      if (!has_capture_) {  // never held: the support as the robot stands at this tick
        capture_ = support_region(kin_, contacts_, settings_.capture_margin, settings_.capture_gain);
        has_capture_ = true;
      }
      capture_.bounds(kin_.com(), kin_.com_velocity(), capture_lower_, capture_upper_);
      result = &qp_->solve(snap, stack_.reference(), drift_, h, contact_drift_, capture_lower_, capture_upper_,
                           qdd_lower_, qdd_upper_);
    } else {
      result = &qp_->solve(snap, stack_.reference(), drift_, h, contact_drift_, no_bounds_, no_bounds_, qdd_lower_,
                           qdd_upper_);
    }
    const QpResult& r = *result;
    // 4. Γ (eq. 12) clamped, the predicted wrench (eq. 13)
    write_outputs(r.torque, r.xdd_opt, r.contact_wrench, out);
    info.qp_ok = r.ok;
    info.qp_status = static_cast<int>(r.status);
    info.qp_iterations = r.iterations;
  }
  info.rt_ns = static_cast<long>(
      std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now() - start).count());
  return info;
}

// controller/baselines/base.py's step after the shared part: the joint-space terms at q, the method's QPs,
// Γ(y) = T y + h_a, the achieved ẍ_i = J_i q̈ + J̇_i q̇ (their "amendment" is what they gave up) and F_c.
void RtController::step_joint_space(Eigen::Ref<Eigen::VectorXd> out, StepInfo& info) {
  JointSpaceTerms& t = *terms_;
  t.update(kin_.q(), kin_.h(), contact_drift_, tau_lo_, torque_limit_);
  const BaselineSolution sol = baseline_->solve(stack_.reference(), stack_.drift());
  const Eigen::VectorXd& y = *sol.y;
  joint_torque_.noalias() = t.torque_map() * y;
  joint_torque_ += t.h_a;
  achieved_.noalias() = t.task_jacobian * y.head(t.n);
  achieved_ += stack_.drift();
  wrench_ = y.tail(t.c);
  write_outputs(joint_torque_, achieved_, wrench_, out);
  info.qp_ok = sol.ok;
  info.qp_status = static_cast<int>(sol.status);
  info.qp_iterations = sol.iterations;
}

void RtController::set_method(const std::string& name) {
  if (name == "proposed") {
    baseline_ = nullptr;
  } else if (name == "qp" || name == "hqp") {
    if (!terms_) throw Error("method '" + name + "' is not available here (" + unsupported_ + ")");
    baseline_ = name == "qp" ? static_cast<JointSpaceMethod*>(weighted_.get()) : hqp_.get();
  } else {
    throw Error("unknown method '" + name + "'; the native core's methods are proposed, qp, hqp");
  }
}

void RtController::set_baseline_weights(const std::vector<double>& task_weights, double contact_weight) {
  if (!terms_) return;
  weighted_->set_weights(task_weights, contact_weight);
  hqp_->set_weights(task_weights, contact_weight);
}

void RtController::renew() { qp_->renew(); }

void RtController::reset() {
  qp_->reset();
  if (terms_) {
    weighted_->reset();
    hqp_->reset();
  }
  last_torque_.setZero();
}

}  // namespace wbc

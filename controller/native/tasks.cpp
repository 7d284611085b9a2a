// controller/wbc/tasks/ (parts.py, task.py, stack.py): task values, errors, motion and Jacobians.
#include "tasks.hpp"

#include <pinocchio/spatial/explog.hpp>

#include <cmath>

#include "errors.hpp"

namespace wbc {
namespace {

using RowMatrix3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;

std::vector<Part> parts_of(const std::string& kind, int frame_id, int nv, const std::string& name) {
  auto frame = [&]() {
    if (frame_id < 0) throw Error("task '" + name + "': a " + kind + " task needs a frame");
    return static_cast<pinocchio::FrameIndex>(frame_id);
  };
  const Part com{PartKind::Com, 0, 3, 3};
  if (kind == "com") return {com};
  if (kind == "position" || kind == "force") return {Part{PartKind::FramePosition, frame(), 3, 3}};
  if (kind == "orientation") return {Part{PartKind::FrameOrientation, frame(), 3, 9}};
  if (kind == "pose")
    return {Part{PartKind::FramePosition, frame(), 3, 3}, Part{PartKind::FrameOrientation, frame(), 3, 9}};
  if (kind == "com_orientation") return {com, Part{PartKind::FrameOrientation, frame(), 3, 9}};
  if (kind == "posture") return {Part{PartKind::Posture, 0, nv - 6, nv - 6}};
  throw Error("unknown task kind '" + kind +
              "'; kinds are: com, position, force, orientation, pose, com_orientation, posture");
}

}  // namespace

std::vector<Task> Task::from_specs(const std::vector<TaskSpec>& specs, int nv) {
  std::vector<Task> tasks;
  for (const TaskSpec& t : specs) tasks.push_back(from_spec(t, nv));
  return tasks;
}

Task Task::from_spec(const TaskSpec& spec, int nv) {
  Task t;
  t.name = spec.name;
  t.kind = spec.kind;
  t.parts = parts_of(spec.kind, spec.frame_id, nv, spec.name);
  for (const Part& p : t.parts) t.full_dim += p.dim;
  t.rows = spec.rows;
  if (t.rows.empty()) throw Error("task '" + spec.name + "': no rows selected");
  for (int r : t.rows)
    if (r < 0 || r >= t.full_dim)
      throw Error("task '" + spec.name + "': rows outside 0.." + std::to_string(t.full_dim - 1));
  t.priority = spec.priority;
  t.kp = spec.kp;
  t.kv = spec.kv;
  t.amend = spec.amend;
  t.accel_limit = spec.accel_limit;
  t.is_force = spec.kind == "force";
  return t;
}

TargetLayout::TargetLayout(const std::vector<Task>& tasks) {
  int at = 0;
  for (const Task& t : tasks) {
    values.push_back(at);
    for (const Part& p : t.parts) at += p.value_size;
    velocity.push_back(at);
    at += t.full_dim;
    acceleration.push_back(at);
    at += t.full_dim;
    force.push_back(at);
    if (t.is_force) at += t.dim();
  }
  size = at;
}

TaskStack::TaskStack(std::vector<Task> tasks) : tasks_(std::move(tasks)), layout_(tasks_) {
  bounds_.push_back(0);
  int values = 0, widest = 0;
  for (const Task& t : tasks_) {
    bounds_.push_back(bounds_.back() + t.dim());
    for (const Part& p : t.parts) values += p.value_size;
    widest = std::max(widest, t.full_dim);
  }
  const int n = bounds_.back();
  error_.setZero(n);
  velocity_.setZero(n);
  drift_.setZero(n);
  reference_.setZero(n);
  values_.setZero(values);
  kp_.resize(n);
  kv_.resize(n);
  for (std::size_t i = 0; i < tasks_.size(); ++i) {
    kp_.segment(bounds_[i], tasks_[i].dim()).setConstant(tasks_[i].kp);
    kv_.segment(bounds_[i], tasks_[i].dim()).setConstant(tasks_[i].kv);
  }
  part_error_.setZero(widest);
  part_velocity_.setZero(widest);
  part_drift_.setZero(widest);
}

void TaskStack::evaluate(const Kinematics& kin, const Eigen::Ref<const Eigen::VectorXd>& targets) {
  if (targets.size() != layout_.size)
    throw Error("targets have " + std::to_string(targets.size()) + " entries; the tasks need " +
                std::to_string(layout_.size));
  Vector6 frame_velocity, frame_drift;
  int value_at = 0;
  for (std::size_t ti = 0; ti < tasks_.size(); ++ti) {
    const Task& task = tasks_[ti];
    int row = 0, target_at = layout_.values[ti];
    for (const Part& part : task.parts) {
      auto err = part_error_.segment(row, part.dim);
      auto vel = part_velocity_.segment(row, part.dim);
      auto drift = part_drift_.segment(row, part.dim);
      const auto desired = targets.segment(target_at, part.value_size);
      auto value = values_.segment(value_at, part.value_size);
      switch (part.kind) {
        case PartKind::Com:
          value = kin.com();
          err = desired - value;
          vel = kin.com_velocity();
          drift = kin.com_drift();
          break;
        case PartKind::FramePosition:
          value = kin.placement(part.frame).translation();
          err = desired - value;
          kin.frame_motion(part.frame, frame_velocity, frame_drift);
          vel = frame_velocity.head<3>();
          drift = frame_drift.head<3>();
          break;
        case PartKind::FrameOrientation: {
          const Eigen::Matrix3d& rotation = kin.placement(part.frame).rotation();
          Eigen::Map<RowMatrix3>(value.data()) = rotation;
          const Eigen::Matrix3d goal = Eigen::Map<const RowMatrix3>(desired.data());
          err = pinocchio::log3(Eigen::Matrix3d(goal * rotation.transpose()));  // log₃(R_d Rᵀ) [rad]
          kin.frame_motion(part.frame, frame_velocity, frame_drift);
          vel = frame_velocity.tail<3>();
          drift = frame_drift.tail<3>();
          break;
        }
        case PartKind::Posture:
          value = kin.q().tail(part.dim);
          err = desired - value;
          vel = kin.v().tail(part.dim);
          drift.setZero();
          break;
      }
      row += part.dim;
      target_at += part.value_size;
      value_at += part.value_size;
    }
    const int out = bounds_[ti];
    const int vel_d = layout_.velocity[ti], acc_d = layout_.acceleration[ti];
    for (int j = 0; j < task.dim(); ++j) {
      const int r = task.rows[static_cast<std::size_t>(j)];
      const int o = out + j;
      error_[o] = part_error_[r];
      velocity_[o] = part_velocity_[r];
      drift_[o] = part_drift_[r];
      reference_[o] = targets[acc_d + r] + kp_[o] * error_[o] + kv_[o] * (targets[vel_d + r] - velocity_[o]);
    }
    if (task.is_force) {
      const auto force = targets.segment(layout_.force[ti], task.dim());
      if (!std::isnan(force.sum())) reference_.segment(out, task.dim()) = force;
    }
  }
}

void TaskStack::hold_targets(const Kinematics& kin, Eigen::Ref<Eigen::VectorXd> targets) const {
  if (targets.size() != layout_.size)
    throw Error("targets need " + std::to_string(layout_.size) + " entries, got " + std::to_string(targets.size()));
  targets.setZero();
  for (std::size_t ti = 0; ti < tasks_.size(); ++ti) {
    int at = layout_.values[ti];
    for (const Part& part : tasks_[ti].parts) {
      auto value = targets.segment(at, part.value_size);
      switch (part.kind) {
        case PartKind::Com: value = kin.com(); break;
        case PartKind::FramePosition: value = kin.placement(part.frame).translation(); break;
        case PartKind::FrameOrientation:
          Eigen::Map<RowMatrix3>(value.data()) = kin.placement(part.frame).rotation();
          break;
        case PartKind::Posture: value = kin.q().tail(part.dim); break;
      }
      at += part.value_size;
    }
  }
}

void TaskStack::jacobian(const Kinematics& kin, Eigen::Ref<Eigen::MatrixXd> out) {
  const int nv = kin.model().nv;
  if (out.rows() != rows() || out.cols() != nv) throw Error("task Jacobian: wrong output shape");
  frame_jacobian_.resize(6, nv);
  for (std::size_t ti = 0; ti < tasks_.size(); ++ti) {
    const Task& task = tasks_[ti];
    part_jacobian_.resize(task.full_dim, nv);
    int row = 0;
    for (const Part& part : task.parts) {
      auto block = part_jacobian_.middleRows(row, part.dim);
      switch (part.kind) {
        case PartKind::Com: block = kin.com_jacobian(); break;
        case PartKind::FramePosition:
          kin.frame_jacobian(part.frame, frame_jacobian_);
          block = frame_jacobian_.topRows<3>();
          break;
        case PartKind::FrameOrientation:
          kin.frame_jacobian(part.frame, frame_jacobian_);
          block = frame_jacobian_.bottomRows<3>();
          break;
        case PartKind::Posture:
          block.setZero();
          block.rightCols(part.dim).setIdentity();  // J = S = [0 I]
          break;
      }
      row += part.dim;
    }
    for (int j = 0; j < task.dim(); ++j) out.row(bounds_[ti] + j) = part_jacobian_.row(task.rows[static_cast<std::size_t>(j)]);
  }
}

void TaskStack::set_gains(int task, double kp, double kv) {
  if (task < 0 || task >= static_cast<int>(tasks_.size())) throw Error("no task " + std::to_string(task));
  Task& t = tasks_[static_cast<std::size_t>(task)];
  if (!std::isnan(kp)) {
    t.kp = kp;
    kp_.segment(bounds_[static_cast<std::size_t>(task)], t.dim()).setConstant(kp);
  }
  if (!std::isnan(kv)) {
    t.kv = kv;
    kv_.segment(bounds_[static_cast<std::size_t>(task)], t.dim()).setConstant(kv);
  }
}

void TaskStack::norms(const Eigen::Ref<const Eigen::VectorXd>& x, Eigen::Ref<Eigen::VectorXd> out) const {
  for (std::size_t ti = 0; ti < tasks_.size(); ++ti)
    out[static_cast<Eigen::Index>(ti)] = x.segment(bounds_[ti], tasks_[ti].dim()).norm();
}

}  // namespace wbc

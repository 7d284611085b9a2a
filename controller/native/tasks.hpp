// Operational-space tasks and their stacked evaluation on the RT tick (controller/wbc/tasks/: parts.py,
// task.py, stack.py).
//
// A task is a stack of parts (the CoM, a frame's position, a frame's orientation, the joint posture) with a
// row selection (the axis mask), gains and a priority. The PD reference of section IV:
//     ẍ* = ẍ_d + k_p (x_d − x) + k_v (ẋ_d − ẋ)
// with the orientation error log₃(R_d Rᵀ). A force task (Remark 1) commands F* instead.
//
// Targets arrive as one flat vector, task by task (TargetLayout): each part's desired value (3 for a
// position, 9 for a rotation in row-major order, k for the posture), then ẋ_d and ẍ_d over the task's full
// rows, then F* over its selected rows for a force task (NaN: none given).
#pragma once

#include <vector>

#include "kinematics.hpp"
#include "spec.hpp"

namespace wbc {

enum class PartKind { Com, FramePosition, FrameOrientation, Posture };

struct Part {
  PartKind kind;
  pinocchio::FrameIndex frame = 0;
  int dim = 3;         // rows: 3, or k for the posture
  int value_size = 3;  // entries of its value in a target: 3, 9 (rotation) or k
  bool rotational() const { return kind == PartKind::FrameOrientation; }
};

struct Task {
  std::string name;
  std::string kind;
  std::vector<Part> parts;
  std::vector<int> rows;  // selected rows of the stacked parts
  int priority = 1;
  double kp = 100.0, kv = 20.0;
  bool amend = true;
  double accel_limit = std::numeric_limits<double>::quiet_NaN();
  bool is_force = false;
  int full_dim = 0;
  int dim() const { return static_cast<int>(rows.size()); }
  bool has_accel_limit() const { return accel_limit == accel_limit; }

  // Raises wbc::Error for an unknown kind or rows outside the parts, as the Python side does.
  static Task from_spec(const TaskSpec& spec, int nv);
  static std::vector<Task> from_specs(const std::vector<TaskSpec>& specs, int nv);  // each by from_spec
};

// Where each task's values, ẋ_d, ẍ_d and F* sit in the flat target vector.
struct TargetLayout {
  std::vector<int> values, velocity, acceleration, force;  // offsets per task
  int size = 0;
  explicit TargetLayout(const std::vector<Task>& tasks);
  TargetLayout() = default;
};

class TaskStack {
 public:
  explicit TaskStack(std::vector<Task> tasks);

  const std::vector<Task>& tasks() const { return tasks_; }
  const std::vector<int>& bounds() const { return bounds_; }  // row offsets, m + 1 entries
  int rows() const { return bounds_.back(); }                 // Σd
  const TargetLayout& target_layout() const { return layout_; }

  // Fill error, velocity, drift and reference from kin (after update_motion); targets: TargetLayout.
  void evaluate(const Kinematics& kin, const Eigen::Ref<const Eigen::VectorXd>& targets);
  const Eigen::VectorXd& error() const { return error_; }          // x_d − x (Σd,)
  const Eigen::VectorXd& velocity() const { return velocity_; }    // ẋ (Σd,)
  const Eigen::VectorXd& drift() const { return drift_; }          // J̇ q̇ (Σd,)
  const Eigen::VectorXd& reference() const { return reference_; }  // ẍ* or F* (Σd,)

  // Every task's part values at the state of kin, in the TargetLayout's value slots (ẋ_d = ẍ_d = F* = 0):
  // targets that hold the tasks where they are.
  void hold_targets(const Kinematics& kin, Eigen::Ref<Eigen::VectorXd> targets) const;
  // The measured part values at the last evaluate, task by task, part by part (rotations row-major).
  const Eigen::VectorXd& values() const { return values_; }

  // J (Σd × nv) stacked over the tasks at the state of kin (after update_dynamics).
  void jacobian(const Kinematics& kin, Eigen::Ref<Eigen::MatrixXd> out);

  void set_gains(int task, double kp, double kv);  // NaN keeps a gain
  const Eigen::VectorXd& kp() const { return kp_; }  // per row
  const Eigen::VectorXd& kv() const { return kv_; }

  // Per-task Euclidean norms of a stacked vector (Σd,) → (m,).
  void norms(const Eigen::Ref<const Eigen::VectorXd>& x, Eigen::Ref<Eigen::VectorXd> out) const;

 private:
  std::vector<Task> tasks_;
  std::vector<int> bounds_;
  TargetLayout layout_;
  Eigen::VectorXd error_, velocity_, drift_, reference_, values_, kp_, kv_;
  Eigen::VectorXd part_error_, part_velocity_, part_drift_;  // scratch over one task's full rows
  Matrix6x frame_jacobian_;
  Eigen::MatrixXd part_jacobian_;  // one task's full rows × nv
};

}  // namespace wbc

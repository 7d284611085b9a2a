// What the Python side hands over to build a native controller: the robot's Pinocchio model as arrays, the
// tasks, the contacts and the numerical settings (controller/wbc/native.py fills these from the very objects
// the Python controller is built from). Eigen and the standard library only: the binding includes this.
#pragma once

#include <Eigen/Core>

#include <limits>
#include <string>
#include <vector>

namespace wbc {

// The Pinocchio model of controller/robot/model.py, joint by joint and frame by frame (the universe joint
// and frame excluded: Pinocchio creates them). Rotations are row-major 3 × 3 flattened to 9 columns.
struct ModelSpec {
  std::vector<std::string> joint_names;  // nj
  std::vector<std::string> joint_types;  // "free", "rx", "ry", "rz" or "revolute" (axis in joint_axes)
  std::vector<int> parents;              // nj, 0 = the universe
  Eigen::MatrixXd joint_axes;            // (nj, 3) unit axes of "revolute" joints (other rows unused)
  Eigen::MatrixXd joint_translations;    // (nj, 3) [m] joint placement in the parent joint's frame
  Eigen::MatrixXd joint_rotations;       // (nj, 9)
  Eigen::VectorXd masses;                // (nj,) [kg] the joint's body (all bodies appended to it)
  Eigen::MatrixXd levers;                // (nj, 3) [m] its centre of mass in the joint frame
  Eigen::MatrixXd inertias;              // (nj, 9) [kg·m²] its rotational inertia about the centre of mass
  std::vector<std::string> frame_names;  // nf
  std::vector<int> frame_parent_joints;  // nf
  std::vector<int> frame_parent_frames;  // nf
  std::vector<int> frame_types;          // nf, pinocchio::FrameType
  Eigen::MatrixXd frame_translations;    // (nf, 3) [m] in the parent joint's frame
  Eigen::MatrixXd frame_rotations;       // (nf, 9)
  Eigen::VectorXd armature;              // (nv,) [kg·m²]
  Eigen::Vector3d gravity = Eigen::Vector3d(0.0, 0.0, -9.81);  // [m/s²] linear part of model.gravity
};

// One task of controller/wbc/tasks (task.py): kind, frame, selected rows (the axis mask) and gains.
struct TaskSpec {
  std::string name;
  std::string kind;      // "com", "position", "orientation", "pose", "com_orientation", "posture", "force"
  int frame_id = -1;     // Pinocchio frame id; -1 for com and posture
  std::vector<int> rows; // selected rows of the kind's stacked parts
  int priority = 1;      // 1 is the highest
  double kp = 100.0;     // [1/s²]
  double kv = 20.0;      // [1/s]
  bool amend = true;     // ẍ_i^opt is a QP variable
  double accel_limit = std::numeric_limits<double>::quiet_NaN();  // |ẍ_i^opt| per row; NaN: none
};

// A plane contact of controller/wbc/contacts.py, with the bounds the controller uses (backed off).
struct ContactSpec {
  std::string name;
  int frame_id = -1;
  double mu = 0.5;        // μ [-]
  double fz_max = -30.0;  // ε [N] < 0
  double cop_x_min = -0.05, cop_x_max = 0.05;  // [m] in the contact frame
  double cop_y_min = -0.05, cop_y_max = 0.05;  // [m]
};

// controller/wbc/step.py's ControllerSettings.
struct Settings {
  std::string decomposition = "cod";              // "cod" or "svd"
  std::string resolution = "dynamically_consistent";  // or "pseudo_inverse"
  std::string wrench_cost = "resulting";          // or "literal"
  std::string wrench_scale = "uniform";           // or "bounds"
  double qp_eps_abs = 1e-6;
  int qp_max_iter = 200;
  double capture_gain = 0.0;     // [1/s] γ; 0: off
  double capture_margin = 0.005; // [m]
  double joint_limit_kp = 0.0;     // [1/s²] k_p of the joint-limit rows (joint_limits.py); 0: off
  double joint_limit_kv = 20.0;    // [1/s]
  double joint_limit_margin = 0.02;  // [rad]
};

struct ControllerSpec {
  ModelSpec model;
  std::vector<TaskSpec> tasks;  // in priority order
  std::vector<ContactSpec> contacts;
  Eigen::VectorXd torque_limit;  // (k,) [N·m] symmetric
  Eigen::VectorXd joint_lower, joint_upper;  // (k,) [rad] the actuated joints' ranges (the joint-limit rows)
  std::vector<double> task_weights;  // h_i per task
  double contact_weight = 1.0;       // h_{m+1}
  Settings settings;
};

}  // namespace wbc

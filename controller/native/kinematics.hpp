// Per-thread kinematic state on one pinocchio::Data, computed once per tick (controller/wbc/kinematics.py).
//
// update_motion (RT thread, every tick): h = b + g, frame placements, velocities and the drift
// accelerations at q̈ = 0 (J̇ q̇), the CoM with its velocity and drift. update_dynamics (non-RT thread):
// A⁻¹, the joint Jacobians and the CoM Jacobian. Task Jacobians are LOCAL_WORLD_ALIGNED and their drift is the
// classical acceleration; contact Jacobians are LOCAL and their drift the spatial acceleration in the contact
// frame (design notes in the Python module).
#pragma once

#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>

namespace wbc {

using Vector6 = Eigen::Matrix<double, 6, 1>;
using Matrix6x = Eigen::Matrix<double, 6, Eigen::Dynamic>;

class Kinematics {
 public:
  explicit Kinematics(const pinocchio::Model& model);

  // ---- RT level
  // h = b + g [N, N·m] (nv,), placements, velocities and drifts (q̈ = 0) at (q, v).
  void update_motion(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v);
  const Eigen::VectorXd& q() const { return q_; }
  const Eigen::VectorXd& v() const { return v_; }
  const Eigen::VectorXd& h() const { return h_; }
  const Eigen::Vector3d& com() const { return data_.com[0]; }           // [m] world
  const Eigen::Vector3d& com_velocity() const { return data_.vcom[0]; } // [m/s]
  const Eigen::Vector3d& com_drift() const { return data_.acom[0]; }    // J̇_com q̇ [m/s²]
  const pinocchio::SE3& placement(pinocchio::FrameIndex frame) const { return data_.oMf[frame]; }
  // A frame's [linear; angular] velocity in world-aligned axes and J̇ q̇ of its LWA Jacobian (classical).
  void frame_motion(pinocchio::FrameIndex frame, Vector6& velocity, Vector6& drift) const;
  // J̇_c q̇ of a LOCAL contact Jacobian: the spatial acceleration at q̈ = 0 in the contact frame.
  Vector6 contact_drift(pinocchio::FrameIndex frame) const;

  // ---- non-RT level
  // Joint Jacobians, frame placements, the CoM Jacobian and A⁻¹ (nv × nv, symmetric) at q.
  const Eigen::MatrixXd& update_dynamics(const Eigen::Ref<const Eigen::VectorXd>& q);
  // The joint-space inertia A instead of A⁻¹ (the joint-space baselines).
  const Eigen::MatrixXd& update_joint_space(const Eigen::Ref<const Eigen::VectorXd>& q);
  const Eigen::Matrix<double, 3, Eigen::Dynamic>& com_jacobian() const { return data_.Jcom; }
  // LOCAL_WORLD_ALIGNED (task) and LOCAL (contact) frame Jacobians, written into out (6 × nv).
  void frame_jacobian(pinocchio::FrameIndex frame, Eigen::Ref<Matrix6x> out) const;
  void contact_jacobian(pinocchio::FrameIndex frame, Eigen::Ref<Matrix6x> out) const;

  const pinocchio::Model& model() const { return model_; }

 private:
  void update_jacobians(const Eigen::Ref<const Eigen::VectorXd>& q);

  const pinocchio::Model& model_;
  mutable pinocchio::Data data_;  // getFrameJacobian writes its scratch into data
  Eigen::VectorXd q_, v_, h_, zero_;
  Eigen::MatrixXd inertia_;  // A⁻¹ or A, symmetric
};

}  // namespace wbc

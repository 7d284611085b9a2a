// controller/wbc/kinematics.py on Pinocchio's C++ API.
#include "kinematics.hpp"

#include <pinocchio/algorithm/center-of-mass.hpp>
#include <pinocchio/algorithm/compute-all-terms.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody/fwd.hpp>

// computeMinverse
#include <pinocchio/algorithm/aba.hpp>

namespace wbc {

using ConstRef = Eigen::Ref<const Eigen::VectorXd>;

Kinematics::Kinematics(const pinocchio::Model& model)
    : model_(model),
      data_(model),
      q_(pinocchio::neutral(model)),
      v_(Eigen::VectorXd::Zero(model.nv)),
      h_(Eigen::VectorXd::Zero(model.nv)),
      zero_(Eigen::VectorXd::Zero(model.nv)),
      inertia_(Eigen::MatrixXd::Zero(model.nv, model.nv)) {}

void Kinematics::update_motion(const ConstRef& q, const ConstRef& v) {
  q_ = q;
  v_ = v;
  h_ = pinocchio::nonLinearEffects(model_, data_, ConstRef(q_), ConstRef(v_));
  // RNEA leaves data.a biased by gravity: recompute the kinematics with q̈ = 0 afterwards.
  pinocchio::centerOfMass(model_, data_, ConstRef(q_), ConstRef(v_), ConstRef(zero_), false);
  pinocchio::updateFramePlacements(model_, data_);
}

void Kinematics::frame_motion(pinocchio::FrameIndex frame, Vector6& velocity, Vector6& drift) const {
  velocity = pinocchio::getFrameVelocity(model_, data_, frame, pinocchio::LOCAL_WORLD_ALIGNED).toVector();
  drift = pinocchio::getFrameClassicalAcceleration(model_, data_, frame, pinocchio::LOCAL_WORLD_ALIGNED).toVector();
}

Vector6 Kinematics::contact_drift(pinocchio::FrameIndex frame) const {
  return pinocchio::getFrameAcceleration(model_, data_, frame, pinocchio::LOCAL).toVector();
}

const Eigen::MatrixXd& Kinematics::update_dynamics(const ConstRef& q) {
  q_ = q;
  pinocchio::computeMinverse(model_, data_, ConstRef(q_));  // the upper triangle, by an O(n) recursion
  inertia_ = data_.Minv.selfadjointView<Eigen::Upper>();
  update_jacobians(q_);
  return inertia_;
}

const Eigen::MatrixXd& Kinematics::update_joint_space(const ConstRef& q) {
  q_ = q;
  pinocchio::crba(model_, data_, ConstRef(q_));  // the upper triangle
  inertia_ = data_.M.selfadjointView<Eigen::Upper>();
  update_jacobians(q_);
  return inertia_;
}

void Kinematics::update_jacobians(const ConstRef& q) {
  pinocchio::computeJointJacobians(model_, data_, q);
  pinocchio::updateFramePlacements(model_, data_);
  pinocchio::jacobianCenterOfMass(model_, data_, false);
}

void Kinematics::frame_jacobian(pinocchio::FrameIndex frame, Eigen::Ref<Matrix6x> out) const {
  out.setZero();
  pinocchio::getFrameJacobian(model_, data_, frame, pinocchio::LOCAL_WORLD_ALIGNED, out);
}

void Kinematics::contact_jacobian(pinocchio::FrameIndex frame, Eigen::Ref<Matrix6x> out) const {
  out.setZero();
  pinocchio::getFrameJacobian(model_, data_, frame, pinocchio::LOCAL, out);
}

}  // namespace wbc

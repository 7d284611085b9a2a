// controller/robot/model.py's Pinocchio model, from the arrays of a ModelSpec.
#include "model.hpp"

#include <pinocchio/multibody/joint/joints.hpp>

#include "errors.hpp"

namespace wbc {
namespace {

using RowMatrix3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;

Eigen::Matrix3d row_major(const Eigen::MatrixXd& rows, Eigen::Index i) {
  RowMatrix3 m;
  for (int j = 0; j < 9; ++j) m.data()[j] = rows(i, j);
  return Eigen::Matrix3d(m);
}

void require_rows(const char* what, Eigen::Index rows, Eigen::Index cols, const Eigen::MatrixXd& m) {
  if (m.rows() != rows || m.cols() != cols)
    throw Error(std::string("model spec: ") + what + " must be " + std::to_string(rows) + " × " +
                std::to_string(cols) + ", got " + std::to_string(m.rows()) + " × " + std::to_string(m.cols()));
}

pinocchio::JointIndex add_joint(pinocchio::Model& model, const std::string& type, const Eigen::Vector3d& axis,
                                pinocchio::JointIndex parent, const pinocchio::SE3& placement,
                                const std::string& name) {
  if (type == "free") return model.addJoint(parent, pinocchio::JointModelFreeFlyer(), placement, name);
  if (type == "rx") return model.addJoint(parent, pinocchio::JointModelRX(), placement, name);
  if (type == "ry") return model.addJoint(parent, pinocchio::JointModelRY(), placement, name);
  if (type == "rz") return model.addJoint(parent, pinocchio::JointModelRZ(), placement, name);
  if (type == "revolute")
    return model.addJoint(parent, pinocchio::JointModelRevoluteUnaligned(axis), placement, name);
  throw Error("joint '" + name + "': unknown joint type '" + type + "'; types are: free, rx, ry, rz, revolute");
}

}  // namespace

pinocchio::Model build_model(const ModelSpec& spec) {
  const auto nj = static_cast<Eigen::Index>(spec.joint_names.size());
  const auto nf = static_cast<Eigen::Index>(spec.frame_names.size());
  if (static_cast<Eigen::Index>(spec.joint_types.size()) != nj ||
      static_cast<Eigen::Index>(spec.parents.size()) != nj || spec.masses.size() != nj)
    throw Error("model spec: joint_types, parents and masses need one entry per joint");
  require_rows("joint_axes", nj, 3, spec.joint_axes);
  require_rows("joint_translations", nj, 3, spec.joint_translations);
  require_rows("joint_rotations", nj, 9, spec.joint_rotations);
  require_rows("levers", nj, 3, spec.levers);
  require_rows("inertias", nj, 9, spec.inertias);
  if (static_cast<Eigen::Index>(spec.frame_parent_joints.size()) != nf ||
      static_cast<Eigen::Index>(spec.frame_parent_frames.size()) != nf ||
      static_cast<Eigen::Index>(spec.frame_types.size()) != nf)
    throw Error("model spec: frame_parent_joints, frame_parent_frames and frame_types need one entry per frame");
  require_rows("frame_translations", nf, 3, spec.frame_translations);
  require_rows("frame_rotations", nf, 9, spec.frame_rotations);

  pinocchio::Model model;
  model.gravity.linear(spec.gravity);
  for (Eigen::Index i = 0; i < nj; ++i) {
    const int parent = spec.parents[static_cast<std::size_t>(i)];
    const std::string& name = spec.joint_names[static_cast<std::size_t>(i)];
    if (parent < 0 || parent > i) throw Error("joint '" + name + "': its parent must be an earlier joint");
    const pinocchio::SE3 placement(row_major(spec.joint_rotations, i), spec.joint_translations.row(i).transpose());
    const Eigen::Vector3d axis = spec.joint_axes.row(i).transpose();
    const auto id = add_joint(model, spec.joint_types[static_cast<std::size_t>(i)], axis,
                              static_cast<pinocchio::JointIndex>(parent), placement, name);
    const pinocchio::Inertia body(spec.masses[i], spec.levers.row(i).transpose(), row_major(spec.inertias, i));
    model.appendBodyToJoint(id, body, pinocchio::SE3::Identity());
  }
  if (spec.armature.size() != model.nv)
    throw Error("model spec: armature needs nv = " + std::to_string(model.nv) + " entries, got " +
                std::to_string(spec.armature.size()));
  model.armature = spec.armature;
  for (Eigen::Index i = 0; i < nf; ++i) {
    const auto s = static_cast<std::size_t>(i);
    const int joint = spec.frame_parent_joints[s];
    const int parent = spec.frame_parent_frames[s];
    if (joint < 0 || joint >= model.njoints || parent < 0 || parent > i)
      throw Error("frame '" + spec.frame_names[s] + "': its parent joint or frame is not in the model");
    const pinocchio::SE3 placement(row_major(spec.frame_rotations, i), spec.frame_translations.row(i).transpose());
    const pinocchio::Frame frame(spec.frame_names[s], static_cast<pinocchio::JointIndex>(joint),
                                 static_cast<pinocchio::FrameIndex>(parent), placement,
                                 static_cast<pinocchio::FrameType>(spec.frame_types[s]));
    model.addFrame(frame, false);  // the bodies' inertias came with their joints
  }
  return model;
}

}  // namespace wbc

// The robot's Pinocchio model rebuilt from a ModelSpec (the arrays of controller/robot/model.py's model).
#pragma once

#include <pinocchio/multibody/model.hpp>

#include "spec.hpp"

namespace wbc {

// Joint by joint, then frame by frame, in the order handed over, so that joint, dof and frame ids equal the
// Python model's. Raises wbc::Error naming the first inconsistent entry.
pinocchio::Model build_model(const ModelSpec& spec);

}  // namespace wbc

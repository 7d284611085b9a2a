// Capture-point limits on the CoM task's reference: state-dependent bounds on ẍ_com^opt (x, y), not in the
// paper (controller/wbc/capture.py, which derives them):
//     ω = √(g / h),  ξ = c + ċ / ω,  ξ̇ ≤ γ (ξ_max − ξ)  ⇔  c̈ ≤ ω (γ (ξ_max − ξ) − ċ)   (and the lower twin)
//     ω² (c − p_max) ≤ c̈ ≤ ω² (c − p_min)                 (never more than a CoP inside the box can give)
#pragma once

#include <vector>

#include "contacts.hpp"
#include "kinematics.hpp"

namespace wbc {

constexpr double kGravity = 9.81;  // [m/s²] capture.GRAVITY

struct CaptureRegion {
  Eigen::Vector2d lower, upper;  // ξ_min, ξ_max [m] world (x, y)
  double support_z = 0.0;        // [m]
  double gain = 0.0;             // γ [1/s]
  // (lower, upper) bounds on c̈ (x, y) [m/s²] at the CoM position [m] and velocity [m/s].
  void bounds(const Eigen::Vector3d& com, const Eigen::Vector3d& com_velocity, Eigen::Ref<Eigen::Vector2d> lower_out,
              Eigen::Ref<Eigen::Vector2d> upper_out) const;
};

// The box of the supporting contacts' CoP rectangles at the state of kin, shrunk by margin [m]. Raises
// wbc::Error with capture.py's messages (no contact on the ground; a margin that empties the box).
CaptureRegion support_region(const Kinematics& kin, const std::vector<PlaneContact>& contacts, double margin, double gain);

}  // namespace wbc

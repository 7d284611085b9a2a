// controller/wbc/capture.py: the capture-point limits on the CoM task's reference (see capture.hpp).
#include "capture.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>

#include "errors.hpp"

namespace wbc {
namespace {

// capture.SUPPORT_TILT: a contact is a support when its normal is within 10° of vertical [rad].
const double kSupportTilt = 10.0 * M_PI / 180.0;

// Python's format(x, "g") (C's %g: the same digits).
std::string g(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", x);
  return buf;
}

}  // namespace

void CaptureRegion::bounds(const Eigen::Vector3d& com, const Eigen::Vector3d& com_velocity,
                           Eigen::Ref<Eigen::Vector2d> lower_out, Eigen::Ref<Eigen::Vector2d> upper_out) const {
  const double height = std::max(com[2] - support_z, 1e-3);  // h [m]
  const double omega = std::sqrt(kGravity / height);          // ω [1/s]
  const Eigen::Vector2d velocity = com_velocity.head<2>();
  const Eigen::Vector2d xi = com.head<2>() + velocity / omega;  // ξ = c + ċ / ω [m]
  // ξ̇ ≤ γ (ξ_max − ξ) ⇔ c̈ ≤ ω (γ (ξ_max − ξ) − ċ), and the lower twin [m/s²]
  const Eigen::Vector2d upper = omega * (gain * (this->upper - xi) - velocity);
  const Eigen::Vector2d lower = omega * (gain * (this->lower - xi) - velocity);
  // never more than a CoP inside the box can give: ω² (c − p_max) ≤ c̈ ≤ ω² (c − p_min)
  const Eigen::Vector2d reach_lower = omega * omega * (com.head<2>() - this->upper);
  const Eigen::Vector2d reach_upper = omega * omega * (com.head<2>() - this->lower);
  for (int i = 0; i < 2; ++i) {  // where the two disagree the reach wins (the hardest brake)
    upper_out[i] = std::max(std::min(upper[i], reach_upper[i]), reach_lower[i]);
    lower_out[i] = std::min(std::max(lower[i], reach_lower[i]), reach_upper[i]);
  }
}

CaptureRegion support_region(const Kinematics& kin, const std::vector<PlaneContact>& contacts, double margin,
                             double gain) {
  const double inf = std::numeric_limits<double>::infinity();
  Eigen::Vector2d box_lower(inf, inf), box_upper(-inf, -inf);
  double support_z = -inf;
  bool any = false;
  for (const PlaneContact& contact : contacts) {
    const pinocchio::SE3& placement = kin.placement(contact.frame_id);
    const Eigen::Matrix3d& rotation = placement.rotation();
    if (rotation(2, 2) < std::cos(kSupportTilt)) continue;  // not a sole on the ground
    for (double x : {contact.cop_x_min, contact.cop_x_max})
      for (double y : {contact.cop_y_min, contact.cop_y_max}) {
        const Eigen::Vector3d corner = placement.translation() + rotation * Eigen::Vector3d(x, y, 0.0);
        box_lower = box_lower.cwiseMin(corner.head<2>());
        box_upper = box_upper.cwiseMax(corner.head<2>());
      }
    support_z = std::max(support_z, placement.translation()[2]);
    any = true;
  }
  if (!any) {
    std::string names;
    for (const PlaneContact& c : contacts) names += (names.empty() ? "" : ", ") + c.name;
    throw Error("capture-point limits need a contact on the ground (a sole); contacts: " +
                (names.empty() ? std::string("none") : names));
  }
  CaptureRegion region;
  region.lower = box_lower.array() + margin;
  region.upper = box_upper.array() - margin;
  if ((region.lower.array() >= region.upper.array()).any())
    throw Error("capture margin " + g(margin) + " m leaves no support region (box x " + g(box_lower[0]) + "…" +
                g(box_upper[0]) + " m, y " + g(box_lower[1]) + "…" + g(box_upper[1]) + " m)");
  region.support_z = support_z;
  region.gain = gain;
  return region;
}

}  // namespace wbc

// Joint position limits as bounds on the joint accelerations of the QP (controller/wbc/joint_limits.py, not
// in the paper): S q̈(ρ) = W T ρ + q̈₀ kept within a damper towards each end of the range,
//     q̈_max = k_p (q_max − m − q) − k_v q̇,   q̈_min = k_p (q_min + m − q) − k_v q̇.
#pragma once

#include <Eigen/Core>

#include <string>

#include "errors.hpp"

namespace wbc {

struct JointLimits {
  Eigen::VectorXd lower, upper;  // q_min, q_max (k,) [rad]
  double kp = 0.0;               // [1/s²]
  double kv = 0.0;               // [1/s]
  double margin = 0.0;           // [rad]

  JointLimits() = default;
  // joint_limits.py's checks: matching (k,) ranges wider than twice the margin, kp > 0, kv ≥ 0, margin ≥ 0.
  JointLimits(const Eigen::VectorXd& lo, const Eigen::VectorXd& hi, double kp_, double kv_, double margin_)
      : lower(lo), upper(hi), kp(kp_), kv(kv_), margin(margin_) {
    if (lo.size() != hi.size())
      throw Error("joint limits: " + std::to_string(lo.size()) + " lower and " + std::to_string(hi.size()) +
                  " upper entries");
    if (!(kp > 0.0 && kv >= 0.0 && margin >= 0.0))
      throw Error("joint limits: need kp > 0, kv ≥ 0, margin ≥ 0; got " + std::to_string(kp) + ", " +
                  std::to_string(kv) + ", " + std::to_string(margin));
    for (Eigen::Index i = 0; i < lo.size(); ++i)
      if (hi[i] - lo[i] <= 2.0 * margin)
        throw Error("joint limits: the range of joint " + std::to_string(i) + " is not wider than twice the margin");
  }

  // (q̈_min, q̈_max) (k,) [rad/s²] at the actuated joints' q [rad] and q̇ [rad/s], into preallocated storage.
  template <class Q, class V>
  void acceleration_bounds(const Q& q, const V& v, Eigen::VectorXd& qdd_lower, Eigen::VectorXd& qdd_upper) const {
    qdd_upper = kp * (upper.array() - margin - q.array()) - kv * v.array();
    qdd_lower = kp * (lower.array() + margin - q.array()) - kv * v.array();
  }
};

}  // namespace wbc

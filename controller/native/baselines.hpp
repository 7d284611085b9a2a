// The comparison methods of section V on the native core (controller/baselines/weighted_qp.py, hqp.py), over
// the joint-space terms y = y₀ + Z z of joint_space.hpp:
//   - WeightedQp (V-A, eq. 22, 23, 25): one QP, the tasks as weighted costs — a soft hierarchy;
//   - HierarchicalQp (V-B): one QP per priority level, the optima of the levels above frozen as equalities,
//     the same inequalities at every level, and a last level for the least tangential wrench, torque and
//     acceleration — a strict hierarchy.
// Each proxsuite QP is allocated once and warm-started (the first level from the last tick's optimum, each
// next level from the one above), as the Python reference does.
#pragma once

#include <vector>

#include "dense_qp.hpp"
#include "joint_space.hpp"

namespace wbc {

// weighted_qp.py's constants: the largest weight the solver sees [-], w_Γ [1/(N·m)²], w_q̈ [s⁴/rad²].
constexpr double kBaselineCostScaleMax = 1e5;
constexpr double kTorqueWeight = 1e-6;
constexpr double kAccelerationWeight = 1e-3;
// hqp.py's EPS_ABS: every level's absolute tolerance [-] (a frozen level is only as exact as its rows).
constexpr double kHqpEpsAbs = 1e-8;

struct BaselineSolution {
  bool ok = false;
  QpStatus status = QpStatus::NotRun;
  int iterations = 0;  // summed over the QPs of the tick
  const Eigen::VectorXd* y = nullptr;  // y = (q̈, F_c): the new optimum if ok, else the last good one
};

class JointSpaceMethod {
 public:
  virtual ~JointSpaceMethod() = default;
  // w_i per task (priority order) and w_f.
  virtual void set_weights(const std::vector<double>& task_weights, double contact_weight) = 0;
  // y after terms.update; reference: ẍ* (Σd,), drift: J̇_i q̇ (Σd,).
  virtual BaselineSolution solve(const Eigen::VectorXd& reference, const Eigen::VectorXd& drift) = 0;
  virtual void reset() = 0;  // forget the warm starts
};

class WeightedQp final : public JointSpaceMethod {
 public:
  WeightedQp(JointSpaceTerms& terms, const std::vector<Task>& tasks, double eps_abs, int max_iter);
  void set_weights(const std::vector<double>& task_weights, double contact_weight) override;
  BaselineSolution solve(const Eigen::VectorXd& reference, const Eigen::VectorXd& drift) override;
  void reset() override;

 private:
  JointSpaceTerms& terms_;  // project() uses its scratch
  std::vector<int> task_dims_;
  DenseQp qp_;
  Eigen::VectorXd sqrt_w_, y_, start_;
  double w_f_ = 1.0, w_tau_ = kTorqueWeight, w_qdd_ = kAccelerationWeight;
  RowMatrix a_, jw_, h_, tz_, sz_, zq_;
  Eigen::VectorXd b_, g_, rw_, t0_, s0_;
};

class HierarchicalQp final : public JointSpaceMethod {
 public:
  HierarchicalQp(JointSpaceTerms& terms, const std::vector<Task>& tasks, int max_iter);
  void set_weights(const std::vector<double>& task_weights, double contact_weight) override;
  BaselineSolution solve(const Eigen::VectorXd& reference, const Eigen::VectorXd& drift) override;
  void reset() override;
  int levels() const { return static_cast<int>(levels_.size()); }  // priority levels + the last one
  const Eigen::VectorXd& level_z(int level) const;  // a level's inequality multipliers (its last good solve)

 private:
  struct Level {
    int start, stop;  // its rows in the stacked task vector (start = stop: the last level)
    DenseQp qp;
    Eigen::VectorXd y_start;  // the warm start of its equality multipliers (start entries)
  };
  JointSpaceTerms& terms_;  // project() uses its scratch
  std::vector<int> task_dims_;
  std::vector<Level> levels_;
  Eigen::VectorXd sqrt_w_, y_, frozen_, target_, z_;
  double w_f_ = 1.0;
  RowMatrix jw_, h_, tz_, sz_, zq_;
  Eigen::VectorXd g_, t0_, s0_;
};

}  // namespace wbc

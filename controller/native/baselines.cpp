// controller/baselines/weighted_qp.py and hqp.py over joint_space.hpp's terms (see baselines.hpp).
#include "baselines.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "errors.hpp"

namespace wbc {
namespace {

std::vector<int> dims_of(const std::vector<Task>& tasks) {
  std::vector<int> dims;
  for (const Task& t : tasks) dims.push_back(t.dim());
  return dims;
}

// w_i repeated over each task's rows (Σd,).
Eigen::VectorXd per_row(const std::vector<int>& dims, const std::vector<double>& weights) {
  if (weights.size() != dims.size())
    throw Error("the baselines need one weight per task (" + std::to_string(dims.size()) + "), got " +
                std::to_string(weights.size()));
  int rows = 0;
  for (int d : dims) rows += d;
  Eigen::VectorXd w(rows);
  int at = 0;
  for (std::size_t i = 0; i < dims.size(); ++i) {
    w.segment(at, dims[i]).setConstant(weights[i]);
    at += dims[i];
  }
  return w;
}

// The last level's and the weighted QP's regularisation, ½ w_f ‖S_f F_c‖² + ½ w_Γ ‖Γ‖² + ½ w_q̈ ‖q̈‖² over z:
// H += w_Γ (TZ)ᵀ(TZ) + w_f (S Z)ᵀ(S Z) + w_q̈ Z_q̈ᵀ Z_q̈, g += w_Γ (TZ)ᵀ Γ(y₀) + w_f (S Z)ᵀ S y₀ + w_q̈ Z_q̈ᵀ y₀,q̈.
void add_regularisation(const JointSpaceTerms& t, double w_tau, double w_f, double w_qdd, RowMatrix& tz,
                        RowMatrix& sz, RowMatrix& zq, Eigen::VectorXd& t0, Eigen::VectorXd& s0, RowMatrix& h,
                        Eigen::VectorXd& g) {
  tz = t.ineq_z.bottomRows(t.k);
  t0.noalias() = t.torque_map() * t.y0;
  t0 += t.h_a;
  sz.noalias() = t.wrench_select * t.basis;
  s0.noalias() = t.wrench_select * t.y0;
  zq = t.basis.topRows(t.n);
  h.noalias() += w_tau * (tz.transpose() * tz);
  h.noalias() += w_f * (sz.transpose() * sz);
  h.noalias() += w_qdd * (zq.transpose() * zq);
  g.noalias() += w_tau * (tz.transpose() * t0);
  g.noalias() += w_f * (sz.transpose() * s0);
  g.noalias() += w_qdd * (zq.transpose() * t.y0.head(t.n));
}

}  // namespace

// ------------------------------------------------------------------------------------------- WeightedQp

WeightedQp::WeightedQp(JointSpaceTerms& terms, const std::vector<Task>& tasks, double eps_abs, int max_iter)
    : terms_(terms),
      task_dims_(dims_of(tasks)),
      qp_(terms.n_z, 0, terms.n_in, eps_abs, max_iter),
      y_(Eigen::VectorXd::Zero(terms.n_var)),
      start_(Eigen::VectorXd::Zero(terms.n_z)),
      a_(RowMatrix::Zero(0, terms.n_z)),
      b_(Eigen::VectorXd::Zero(0)) {
  set_weights(std::vector<double>(tasks.size(), 1.0), 1.0);
}

void WeightedQp::set_weights(const std::vector<double>& task_weights, double contact_weight) {
  const Eigen::VectorXd w = per_row(task_dims_, task_weights);
  const double largest = std::max(contact_weight, w.size() ? w.maxCoeff() : contact_weight);
  const double scale = std::min(1.0, kBaselineCostScaleMax / largest);  // same minimiser, a solver-friendly size
  sqrt_w_ = (scale * w).cwiseSqrt();
  w_f_ = scale * contact_weight;
  w_tau_ = scale * kTorqueWeight;
  w_qdd_ = scale * kAccelerationWeight;
}

// Eq. 22 as a QP (23) with the Hessian (25), over z.
BaselineSolution WeightedQp::solve(const Eigen::VectorXd& reference, const Eigen::VectorXd& drift) {
  const JointSpaceTerms& t = terms_;
  jw_ = sqrt_w_.asDiagonal() * t.task_jacobian_z;  // √w_i J_i Z_q̈
  rw_ = (reference - drift - t.task_offset).cwiseProduct(sqrt_w_);  // √w_i (ẍ_i* − J̇_i q̇ − J_i y₀,q̈)
  h_.noalias() = jw_.transpose() * jw_;
  g_.noalias() = -(jw_.transpose() * rw_);
  add_regularisation(t, w_tau_, w_f_, w_qdd_, tz_, sz_, zq_, t0_, s0_, h_, g_);
  terms_.project(y_, start_);  // the last optimum in this tick's coordinates
  const DenseSolution sol = qp_.solve(h_, g_, a_, b_, t.ineq_z, t.lower_z, t.upper_z, start_, b_, qp_.z());
  if (sol.ok) t.lift(qp_.x(), y_);
  return {sol.ok, sol.status, sol.iterations, &y_};
}

void WeightedQp::reset() {
  qp_.reset();
  y_.setZero();
}

// ------------------------------------------------------------------------------------------- HierarchicalQp

HierarchicalQp::HierarchicalQp(JointSpaceTerms& terms, const std::vector<Task>& tasks, int max_iter)
    : terms_(terms), task_dims_(dims_of(tasks)), y_(Eigen::VectorXd::Zero(terms.n_var)),
      z_(Eigen::VectorXd::Zero(terms.n_z)) {
  std::vector<int> starts{0};  // task rows per priority level
  int previous = 0;
  bool first = true;
  for (const Task& task : tasks) {
    if (first || task.priority != previous) {
      starts.push_back(starts.back());
      previous = task.priority;
      first = false;
    }
    starts.back() += task.dim();
  }
  for (std::size_t i = 0; i + 1 < starts.size(); ++i)
    levels_.push_back({starts[i], starts[i + 1], DenseQp(terms.n_z, starts[i], terms.n_in, kHqpEpsAbs, max_iter),
                       Eigen::VectorXd::Zero(starts[i])});
  const int total = starts.back();
  levels_.push_back(
      {total, total, DenseQp(terms.n_z, total, terms.n_in, kHqpEpsAbs, max_iter), Eigen::VectorXd::Zero(total)});
  frozen_ = Eigen::VectorXd::Zero(total);
  set_weights(std::vector<double>(tasks.size(), 1.0), 1.0);
}

void HierarchicalQp::set_weights(const std::vector<double>& task_weights, double contact_weight) {
  Eigen::VectorXd w = per_row(task_dims_, task_weights);
  for (const Level& level : levels_) {  // relative weights within a level
    const int rows = level.stop - level.start;
    if (rows > 0) w.segment(level.start, rows) /= w.segment(level.start, rows).maxCoeff();
  }
  sqrt_w_ = w.cwiseSqrt();
  w_f_ = contact_weight;
}

// The levels in order, each with the optima of the levels above frozen (over z, y = y₀ + Z z).
BaselineSolution HierarchicalQp::solve(const Eigen::VectorXd& reference, const Eigen::VectorXd& drift) {
  const JointSpaceTerms& t = terms_;
  target_ = reference - drift - t.task_offset;  // J_i Z_q̈ z must equal ẍ_i* − J̇_i q̇ − J_i y₀,q̈
  const RowMatrix& jz = t.task_jacobian_z;
  bool ok = true;
  int iterations = 0;
  QpStatus status = QpStatus::Solved;
  terms_.project(y_, z_);  // the last optimum in this tick's coordinates
  const Level* prev = nullptr;
  for (Level& level : levels_) {
    const int rows = level.stop - level.start, above = level.start;
    // the start: the latest optimum z (feasible here), the level above's multipliers padded with zeros
    // for the rows it adds, and its inequality multipliers (the first level: its own of the last tick)
    level.y_start.setZero();
    if (prev != nullptr) level.y_start.head(prev->qp.n_eq()) = prev->qp.y();
    const Eigen::VectorXd& z_start = (prev != nullptr ? prev : &level)->qp.z();
    if (rows > 0) {
      jw_ = sqrt_w_.segment(level.start, rows).asDiagonal() * jz.middleRows(level.start, rows);
      h_.noalias() = jw_.transpose() * jw_;
      g_.noalias() = -(jw_.transpose() * target_.segment(level.start, rows).cwiseProduct(sqrt_w_.segment(level.start, rows)));
    } else {  // the last level: least tangential wrench, torque and acceleration among all optima
      h_.setZero(t.n_z, t.n_z);
      g_.setZero(t.n_z);
      add_regularisation(t, kTorqueWeight, w_f_, kAccelerationWeight, tz_, sz_, zq_, t0_, s0_, h_, g_);
    }
    // the levels above frozen at the latest optimum z: consistent even when they outnumber z's entries
    frozen_.head(above).noalias() = jz.topRows(above) * z_;
    const DenseSolution sol = level.qp.solve(h_, g_, jz.topRows(above), frozen_.head(above), t.ineq_z, t.lower_z,
                                             t.upper_z, z_, level.y_start, z_start);
    iterations += sol.iterations;
    if (sol.ok) {
      z_ = level.qp.x();
    } else if (ok) {
      ok = false;
      status = sol.status;
    }
    prev = &level;
  }
  t.lift(z_, y_);
  return {ok, status, iterations, &y_};
}

const Eigen::VectorXd& HierarchicalQp::level_z(int level) const {
  if (level < 0 || level >= levels()) throw Error("no HQP level " + std::to_string(level));
  return levels_[static_cast<std::size_t>(level)].qp.z();
}

void HierarchicalQp::reset() {
  for (Level& level : levels_) level.qp.reset();
  y_.setZero();
}

}  // namespace wbc

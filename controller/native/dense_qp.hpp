// One proxsuite dense QP of a fixed size for the joint-space baselines (controller/baselines/dense_qp.py):
// allocated once, every matrix updated on each solve (the preconditioner kept), warm-started from a given
// point, its status always read; a failed solve is retried once cold on a fresh solver, and otherwise the
// last good solution is kept.
#pragma once

#include <Eigen/Core>

#include <memory>

#include "outputs.hpp"

namespace wbc {

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using MatView = Eigen::Ref<const RowMatrix>;
using VecView = Eigen::Ref<const Eigen::VectorXd>;
// proxsuite's "no bound" (terms.py's INF).
constexpr double kQpInf = 1e20;

struct DenseSolution {
  bool ok = false;
  QpStatus status = QpStatus::NotRun;
  int iterations = 0;  // outer iterations of the last solve (the retry's, if retried)
};

// min ½xᵀHx + gᵀx s.t. Ax = b, l ≤ Cx ≤ u.
class DenseQp {
 public:
  DenseQp(int n, int n_eq, int n_in, double eps_abs, int max_iter);
  ~DenseQp();
  DenseQp(DenseQp&&) noexcept;
  DenseQp& operator=(DenseQp&&) noexcept;

  // Update every matrix and solve, warm-started from (x0, y0, z0): primal, equality and inequality
  // multipliers (n, n_eq, n_in).
  // The arguments are views (proxsuite's own MatRef/VecRef): blocks of the callers' storage pass uncopied.
  DenseSolution solve(const MatView& h, const VecView& g, const MatView& a, const VecView& b, const MatView& c,
                      const VecView& l, const VecView& u, const VecView& x0, const VecView& y0, const VecView& z0);
  // The last good solution and its multipliers (zeros before one).
  const Eigen::VectorXd& x() const;
  const Eigen::VectorXd& y() const;
  const Eigen::VectorXd& z() const;
  int n_eq() const;
  int retries() const;  // solves retried on a fresh solver
  void reset();         // forget the warm start

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;  // proxsuite lives in dense_qp.cpp only
};

}  // namespace wbc

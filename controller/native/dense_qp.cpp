// controller/baselines/dense_qp.py on proxsuite's dense C++ solver: the same settings, calls and retry, so
// that the native baselines follow the Python ones' iterates (tests/test_native_baselines.py).
#include "dense_qp.hpp"

#include <proxsuite/proxqp/dense/dense.hpp>

#include <cmath>

namespace wbc {
namespace {

namespace pq = proxsuite::proxqp;

bool solved(pq::QPSolverOutput s) {
  return s == pq::QPSolverOutput::PROXQP_SOLVED || s == pq::QPSolverOutput::PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE;
}

}  // namespace

struct DenseQp::Impl {
  int n, n_eq, n_in, max_iter;
  double eps_abs;
  std::unique_ptr<pq::dense::QP<double>> qp;
  bool initialised = false;
  int retries = 0;
  Eigen::VectorXd x, y, z;  // the last good solution

  Impl(int n_, int n_eq_, int n_in_, double eps, int iters)
      : n(n_), n_eq(n_eq_), n_in(n_in_), max_iter(iters), eps_abs(eps),
        x(Eigen::VectorXd::Zero(n_)), y(Eigen::VectorXd::Zero(n_eq_)), z(Eigen::VectorXd::Zero(n_in_)) {
    qp = fresh();
  }

  // dense_qp.py's _fresh: a cold solve without a start starts from the equality-constrained optimum.
  std::unique_ptr<pq::dense::QP<double>> fresh() const {
    auto s = std::make_unique<pq::dense::QP<double>>(n, n_eq, n_in);
    s->settings.eps_abs = eps_abs;
    s->settings.eps_rel = 0.0;
    s->settings.max_iter = max_iter;
    s->settings.max_iter_in = max_iter;
    s->settings.initial_guess = pq::InitialGuessStatus::EQUALITY_CONSTRAINED_INITIAL_GUESS;
    return s;
  }
};

DenseQp::DenseQp(int n, int n_eq, int n_in, double eps_abs, int max_iter)
    : impl_(std::make_unique<Impl>(n, n_eq, n_in, eps_abs, max_iter)) {}
DenseQp::~DenseQp() = default;
DenseQp::DenseQp(DenseQp&&) noexcept = default;
DenseQp& DenseQp::operator=(DenseQp&&) noexcept = default;

DenseSolution DenseQp::solve(const MatView& h, const VecView& g, const MatView& a, const VecView& b,
                             const MatView& c, const VecView& l, const VecView& u, const VecView& x0,
                             const VecView& y0, const VecView& z0) {
  Impl& q = *impl_;
  pq::dense::QP<double>* qp = q.qp.get();
  if (!q.initialised) {
    qp->init(h, g, a, b, c, l, u);
    q.initialised = true;
  } else {
    qp->update(h, g, a, b, c, l, u, false);
  }
  qp->settings.initial_guess = pq::InitialGuessStatus::WARM_START;
  qp->solve(x0, y0, z0);
  qp->settings.initial_guess = pq::InitialGuessStatus::WARM_START_WITH_PREVIOUS_RESULT;
  if (!solved(qp->results.info.status)) {
    ++q.retries;
    q.qp = q.fresh();  // a new solver with a preconditioner for this very problem, cold (rare: allocates)
    qp = q.qp.get();
    qp->init(h, g, a, b, c, l, u);
    qp->solve();
  }
  const pq::QPSolverOutput status = qp->results.info.status;
  DenseSolution out;
  out.ok = solved(status) && std::isfinite(qp->results.x.sum());
  out.status = static_cast<QpStatus>(static_cast<int>(status));
  out.iterations = static_cast<int>(qp->results.info.iter_ext);
  if (out.ok) {
    q.x = qp->results.x;
    q.y = qp->results.y;
    q.z = qp->results.z;
  }
  return out;
}

const Eigen::VectorXd& DenseQp::x() const { return impl_->x; }
const Eigen::VectorXd& DenseQp::y() const { return impl_->y; }
const Eigen::VectorXd& DenseQp::z() const { return impl_->z; }
int DenseQp::n_eq() const { return impl_->n_eq; }
int DenseQp::retries() const { return impl_->retries; }

void DenseQp::reset() {
  Impl& q = *impl_;
  q.qp = q.fresh();
  q.initialised = false;
  q.x.setZero();
  q.y.setZero();
  q.z.setZero();
}

}  // namespace wbc

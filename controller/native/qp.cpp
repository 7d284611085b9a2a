// controller/wbc/qp.py: the task-oriented QP (eq. 9–15) on proxsuite's dense C++ solver, allocated once.
//
// The only translation unit that includes proxsuite's dense solver (it compiles slowly). Every matrix and vector
// is sized at construction; a tick (solve) and a snapshot change (prepare, or a solve with a new snapshot)
// allocate nothing: the problem's matrices are row-major as proxsuite's MatRef wants them (no temporary
// copies), products go through noalias() into preallocated storage, and a "fresh" solver for the retry is the
// same solver object returned to the state of a newly constructed one (results and workspace cleaned, the
// preconditioner recomputed by init) instead of a new allocation.
#include "qp.hpp"

#include <proxsuite/proxqp/dense/dense.hpp>

#include <Eigen/SVD>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "errors.hpp"

namespace wbc {
namespace {

namespace pq = proxsuite::proxqp;
using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using ConstRef = Eigen::Ref<const Eigen::VectorXd>;

// qp.COST_SCALE_MAX [-]: the largest weight the solver sees (see qp.py: proxsuite's dual-residual floor).
constexpr double kCostScaleMax = 1e7;
// qp.INNER_ITERATIONS [-]: proxsuite's inner iterations per outer one.
constexpr int kInnerIterations = 10;
// qp.RECOVERY_ITERATIONS [-]: outer iterations allowed while the solves keep failing.
constexpr int kRecoveryIterations = 5;
// qp._INF: proxsuite's "no bound".
constexpr double kInf = 1e20;
// numpy.linalg.pinv's default rcond: singular values ≤ rcond σ_max are dropped.
constexpr double kPinvRcond = 1e-15;

QpStatus status_of(pq::QPSolverOutput s) { return static_cast<QpStatus>(static_cast<int>(s)); }

bool solved(pq::QPSolverOutput s) {
  return s == pq::QPSolverOutput::PROXQP_SOLVED || s == pq::QPSolverOutput::PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE;
}

}  // namespace

// A force task's block of the weights (Remark 1): H_i → Λ_{i|p}⁻ᵀ H_i Λ_{i|p}⁻¹, with the pseudo-inverse of
// Λ_{i|p} as numpy.linalg.pinv computes it (SVD, rcond 1e-15), on storage sized at construction.
struct ForceBlock {
  int task = 0;  // index in the task list
  int pos = 0;   // first of its (contiguous) positions among the amendable rows
  int dim = 0;
  Eigen::JacobiSVD<Eigen::MatrixXd> svd;
  Eigen::MatrixXd lam_inv, left, block;
  Eigen::VectorXd inv_sigma;
  ForceBlock(int t, int p, int d)
      : task(t), pos(p), dim(d), svd(d, d, Eigen::ComputeFullU | Eigen::ComputeFullV),
        lam_inv(d, d), left(d, d), block(d, d), inv_sigma(d) {}

  // block = Λ⁺ᵀ hw Λ⁺, symmetrised, written over hw's diagonal block.
  void weigh(const Eigen::MatrixXd& lambda, Eigen::MatrixXd& hw) {
    if (lambda.rows() != dim || lambda.cols() != dim)
      throw Error("force task " + std::to_string(task) + ": Λ_{i|p} is " + std::to_string(lambda.rows()) + " × " +
                  std::to_string(lambda.cols()) + ", the task has " + std::to_string(dim) + " rows");
    svd.compute(lambda);
    const Eigen::VectorXd& s = svd.singularValues();
    const double cutoff = kPinvRcond * (dim > 0 ? s.maxCoeff() : 0.0);
    for (int i = 0; i < dim; ++i) inv_sigma[i] = s[i] > cutoff ? 1.0 / s[i] : 0.0;
    // Λ⁺ = V Σ⁺ Uᵀ
    left.noalias() = svd.matrixV() * inv_sigma.asDiagonal();
    lam_inv.noalias() = left * svd.matrixU().transpose();
    auto h = hw.block(pos, pos, dim, dim);
    left.noalias() = lam_inv.transpose() * h;  // (Λ⁺ᵀ H_i) Λ⁺, numpy's order
    block.noalias() = left * lam_inv;
    h = 0.5 * (block + block.transpose());
  }
};

struct TaskOrientedQp::Impl {
  // ---- structure (fixed at construction)
  QpTermsSpec terms;              // amendable rows, C_c, diag(S_fᵀ W S_f)
  std::vector<int> task_dims;     // d_i per task
  std::vector<int> fixed;         // task rows that are not QP variables
  std::vector<int> force_index;   // rows of force tasks
  std::vector<int> limit_rows;    // positions (in ρ) of the constant acceleration limits
  std::vector<int> bounded;       // positions (in ρ) of the per-tick bounded rows
  std::vector<ForceBlock> force_blocks;  // amendable force tasks (Remark 1)
  Eigen::VectorXd dc;             // d_c of eq. 15 (11N,)
  bool literal = false;           // wrench_cost "literal": χ_{m+1} on S_f F_c^opt
  bool has_force_task = false;
  int n_task_rows = 0, n_a = 0, n_c = 0, n_var = 0, n_eq = 0, n_in = 0, n_cc = 0, k = 0;
  int n_joint = 0;  // joint-limit rows (k or 0), right below the torque rows
  int max_iter = 200;
  Eigen::VectorXd tau_lo, tau_hi;  // Γ_min, Γ_max (k,) [N·m]

  // ---- weights
  Eigen::VectorXd weights;  // h_i per task row (Σd,)
  double contact_weight = 1.0;
  bool weights_changed = true;
  double cost_scale = 1.0;
  double hf = 1.0;           // the scaled h_{m+1}
  Eigen::MatrixXd hw;        // the amendable rows' weights (n_a × n_a), force blocks Λ⁻ᵀ H Λ⁻¹
  RowMatrix h_weights;       // the weight part of H (n_var × n_var)

  // ---- the problem in proxsuite's form: min ½ ρᵀHρ + gᵀρ s.t. Aρ = b, l ≤ Cρ ≤ u
  RowMatrix h, a, c;
  Eigen::VectorXd g, b, l, u;
  SnapshotPtr snapshot;            // the snapshot the matrices are of (kept alive: T, E are read per tick)
  const QpTerms* current = nullptr;  // its QP terms
  QpTerms own_terms;               // a snapshot without them gets them here
  bool g_wrench = false;           // g += h_{m+1} Eᵀ S_fᵀ S_f f₀ ("resulting")

  // ---- per tick
  Eigen::VectorXd u0, gamma0, f0, qdd0, ref_amend, x_prev;
  QpResult result;

  // ---- the solver
  pq::dense::QP<double> qp;
  bool initialised = false;
  bool solved_last = true;
  bool renewed = false;  // the next solve runs on a solver renew() made fresh
  int retries = 0;
  int joint_relaxations = 0;  // ticks solved with the joint-limit rows let go (qp.py's joint_relaxations)

  Impl(int n_var_, int n_eq_, int n_in_) : qp(n_var_, n_eq_, n_in_) {}

  void check_snapshot(const SnapshotPtr& snap) const {
    if (!snap) throw Error("no dynamics snapshot");
    if (snap->t_tasks.rows() != k || snap->t_tasks.cols() != n_task_rows || snap->t_w.cols() != n_c ||
        snap->jbar_c_t_s.rows() != n_c || snap->jbar_c_t.rows() != n_c || snap->lambda_c.rows() != n_c ||
        snap->grasp.cols() != n_c ||
        (n_joint > 0 && (snap->s_phi.rows() != k || snap->s_phi.cols() != k + 6)) ||
        (snap->has_qp_terms && (snap->qp_terms.t_rho.cols() != n_var || snap->qp_terms.c_contact.rows() != n_cc ||
                                (n_joint > 0 && snap->qp_terms.wt.rows() != k))))
      throw Error("the snapshot's matrices do not fit this QP's tasks and contacts");
  }

  // qp.py's _update_weights: H_w = diag(h_i) (+ h_{m+1} S_fᵀ S_f for the literal cost), scaled so that the
  // largest weight is at most COST_SCALE_MAX; force tasks weighted Λ⁻ᵀ H_i Λ⁻¹ (Remark 1).
  void update_weights(const DynamicsSnapshot& snap) {
    double largest = contact_weight;
    for (int r : terms.amend) largest = std::max(largest, weights[r]);
    cost_scale = std::min(1.0, kCostScaleMax / largest);
    hw.setZero();
    for (int j = 0; j < n_a; ++j) hw(j, j) = cost_scale * weights[terms.amend[static_cast<std::size_t>(j)]];
    for (ForceBlock& f : force_blocks) {
      if (static_cast<std::size_t>(f.task) >= snap.lambdas.size())
        throw Error("the snapshot has no Λ_{i|p} for force task " + std::to_string(f.task));
      f.weigh(snap.lambdas[static_cast<std::size_t>(f.task)], hw);
    }
    h_weights.setZero();
    h_weights.topLeftCorner(n_a, n_a) = hw;
    hf = cost_scale * contact_weight;
    if (n_c > 0 && literal) h_weights.bottomRightCorner(n_c, n_c).diagonal() += hf * terms.pf;
    weights_changed = false;
  }

  // qp.py's _update_matrices: adopt a new snapshot (or new weights): H, the contact rows, T and E.
  void update_matrices(const SnapshotPtr& snap) {
    if (snap->has_qp_terms) {
      current = &snap->qp_terms;
    } else {
      compute_qp_terms(*snap, terms, own_terms);
      current = &own_terms;
    }
    if (weights_changed || has_force_task) update_weights(*snap);
    const QpTerms& t = *current;
    g_wrench = false;
    if (n_c > 0 && !literal) {
      h = h_weights + hf * t.epe;  // both exactly symmetric
      g_wrench = true;
    } else {
      h = h_weights;
    }
    if (n_c > 0) a.rightCols(n_c) = snap->grasp;  // G F_c^opt = 0 (eq. 14)
    c.topRows(n_cc) = t.c_contact;                 // C_c F_c(ρ) ≤ d_c (eq. 15)
    c.middleRows(n_cc, k) = t.t_rho;               // Γ_min ≤ Γ(ρ) ≤ Γ_max
    if (n_joint > 0) c.middleRows(n_cc + k, n_joint) = t.wt;  // q̈_min ≤ W T ρ + q̈₀ ≤ q̈_max; the rows below are constant
    snapshot = snap;
  }

  // proxsuite's update(g, …) copies every vector it is given through a heap temporary (dense::update's
  // `.eval()`). The vectors go into its model directly instead, and update() is called without them: the
  // same steps (the matrices it is given assigned and marked for refactorisation, the model's scaled copy
  // redone with the kept preconditioner by its setup), allocation-free.
  void load_vectors() {
    qp.model.g = g;
    qp.model.l = l;
    qp.model.u = u;
  }
  // Every matrix and the current g, l, u (keeping the preconditioner: see solve).
  void load_problem() {
    load_vectors();
    qp.model.b = b;
    qp.update(h, proxsuite::nullopt, a, proxsuite::nullopt, c, proxsuite::nullopt, proxsuite::nullopt, false);
  }
  // g, l, u only (the matrices of the current snapshot stay factorised).
  void load_tick() {
    load_vectors();
    qp.update(proxsuite::nullopt, proxsuite::nullopt, proxsuite::nullopt, proxsuite::nullopt, proxsuite::nullopt,
              proxsuite::nullopt, proxsuite::nullopt, false);
  }

  // A solver as a newly constructed one (qp.py's _fresh_like: same settings, cold, no preconditioner yet).
  void make_fresh() {
    qp.results.cleanup(qp.settings);
    qp.work.cleanup(false);
  }

  // This tick's problem on a fresh solver: cold, at the full iteration cap, its preconditioner computed for
  // this very problem (qp.py's _solve_fresh).
  void solve_fresh() {
    make_fresh();
    qp.settings.max_iter = max_iter;
    qp.init(h, g, a, b, c, l, u);
    qp.solve();
  }
};

TaskOrientedQp::TaskOrientedQp(const std::vector<Task>& tasks, const std::vector<PlaneContact>& contacts,
                               const Eigen::VectorXd& torque_lower, const Eigen::VectorXd& torque_upper,
                               const std::string& wrench_cost, const std::string& wrench_scale, double eps_abs,
                               int max_iter, const std::vector<int>& bounded_rows, bool joint_rows) {
  if (wrench_cost != "resulting" && wrench_cost != "literal")
    throw std::invalid_argument("unknown wrench_cost '" + wrench_cost + "'; allowed: resulting, literal");
  if (torque_lower.size() != torque_upper.size())
    throw Error("torque limits: " + std::to_string(torque_lower.size()) + " lower and " +
                std::to_string(torque_upper.size()) + " upper entries");
  QpTermsSpec spec = qp_terms_spec(tasks, contacts, wrench_scale);
  const int k = static_cast<int>(torque_lower.size());
  const int n_a = static_cast<int>(spec.amend.size());
  const int n_c = 6 * static_cast<int>(contacts.size());
  const int n_cc = static_cast<int>(spec.cc.rows());

  // Where each task row sits in ρ (−1: not a variable), and the rows' roles, as qp.py's constructor finds them.
  std::vector<int> task_dims, fixed, force_index, limit_rows;
  std::vector<double> limit_vals;
  std::vector<int> position;
  struct Force { int task, pos, dim; };
  std::vector<Force> forces;
  int n_task_rows = 0;
  for (const Task& t : tasks) {
    task_dims.push_back(t.dim());
    n_task_rows += t.dim();
  }
  position.assign(static_cast<std::size_t>(n_task_rows), -1);
  for (int j = 0; j < n_a; ++j) position[static_cast<std::size_t>(spec.amend[static_cast<std::size_t>(j)])] = j;
  int start = 0;
  for (std::size_t ti = 0; ti < tasks.size(); ++ti) {
    const Task& t = tasks[ti];
    for (int j = 0; j < t.dim(); ++j) {
      const int row = start + j;
      if (!t.amend) fixed.push_back(row);
      if (t.is_force) force_index.push_back(row);
      if (t.amend && t.has_accel_limit() && !t.is_force) {
        limit_rows.push_back(position[static_cast<std::size_t>(row)]);
        limit_vals.push_back(t.accel_limit);
      }
    }
    if (t.amend && t.is_force) forces.push_back({static_cast<int>(ti), position[static_cast<std::size_t>(start)], t.dim()});
    start += t.dim();
  }
  std::vector<int> bounded, unknown;
  for (int r : bounded_rows) {
    if (r < 0 || r >= n_task_rows || position[static_cast<std::size_t>(r)] < 0)
      unknown.push_back(r);
    else
      bounded.push_back(position[static_cast<std::size_t>(r)]);
  }
  if (!unknown.empty()) {
    std::string list;
    for (std::size_t i = 0; i < unknown.size(); ++i) list += (i ? ", " : "") + std::to_string(unknown[i]);
    throw std::invalid_argument("bounded rows [" + list + "] are not amendable task rows");
  }
  const int n_var = n_a + n_c;
  const int n_eq = n_c > 0 ? 6 : 0;
  const int n_joint = joint_rows ? k : 0;
  const int n_in = n_cc + k + n_joint + static_cast<int>(limit_rows.size() + bounded.size());

  impl_ = std::make_unique<Impl>(n_var, n_eq, n_in);
  Impl& q = *impl_;
  q.terms = std::move(spec);
  q.task_dims = std::move(task_dims);
  q.fixed = std::move(fixed);
  q.force_index = std::move(force_index);
  q.limit_rows = limit_rows;
  q.bounded = std::move(bounded);
  for (const Force& f : forces) q.force_blocks.emplace_back(f.task, f.pos, f.dim);
  Eigen::MatrixXd cc;
  stacked_rows(contacts, cc, q.dc);
  q.literal = wrench_cost == "literal";
  q.has_force_task = !q.force_index.empty();
  q.n_task_rows = n_task_rows;
  q.n_a = n_a;
  q.n_c = n_c;
  q.n_var = n_var;
  q.n_eq = n_eq;
  q.n_in = n_in;
  q.n_cc = n_cc;
  q.k = k;
  q.n_joint = n_joint;
  q.max_iter = max_iter;
  q.tau_lo = torque_lower;
  q.tau_hi = torque_upper;
  q.weights = Eigen::VectorXd::Ones(n_task_rows);
  q.hw = Eigen::MatrixXd::Zero(n_a, n_a);
  q.h_weights = RowMatrix::Identity(n_var, n_var);
  q.h = RowMatrix::Identity(n_var, n_var);
  q.a = RowMatrix::Zero(n_eq, n_var);
  q.c = RowMatrix::Zero(n_in, n_var);
  q.g = Eigen::VectorXd::Zero(n_var);
  q.b = Eigen::VectorXd::Zero(n_eq);
  q.l = Eigen::VectorXd::Constant(n_in, -kInf);
  q.u = Eigen::VectorXd::Constant(n_in, kInf);
  // The rows of C below the contact, torque and joint rows select single variables and never change: the
  // constant acceleration limits |ẍ_i^opt| ≤ ẍ_i^max, then the per-tick bounded rows (only their l, u change).
  const int n0 = n_cc + k + n_joint;
  for (std::size_t i = 0; i < limit_rows.size(); ++i) {
    const int row = n0 + static_cast<int>(i);
    q.u[row] = limit_vals[i];
    q.l[row] = -limit_vals[i];
    q.c(row, limit_rows[i]) = 1.0;
  }
  for (std::size_t i = 0; i < q.bounded.size(); ++i)
    q.c(n0 + static_cast<int>(limit_rows.size() + i), q.bounded[i]) = 1.0;
  q.u0.setZero(n_task_rows);
  q.gamma0.setZero(k);
  q.f0.setZero(n_c);
  q.qdd0.setZero(n_joint);
  q.ref_amend.setZero(n_a);
  q.x_prev.setZero(n_var);
  q.result.rho.setZero(n_var);
  q.result.torque.setZero(k);
  q.result.contact_wrench.setZero(n_c);
  q.result.xdd_opt.setZero(n_task_rows);

  q.qp.settings.eps_abs = eps_abs;
  q.qp.settings.eps_rel = 0.0;
  q.qp.settings.max_iter = max_iter;
  q.qp.settings.max_iter_in = kInnerIterations;
  q.qp.settings.initial_guess = pq::InitialGuessStatus::WARM_START_WITH_PREVIOUS_RESULT;
}

TaskOrientedQp::~TaskOrientedQp() = default;

const QpTermsSpec& TaskOrientedQp::terms_spec() const { return impl_->terms; }

void TaskOrientedQp::set_weights(const std::vector<double>& task_weights, double contact_weight) {
  Impl& q = *impl_;
  if (task_weights.size() != q.task_dims.size())
    throw Error(std::to_string(task_weights.size()) + " task weights for " + std::to_string(q.task_dims.size()) +
                " tasks");
  int at = 0;
  for (std::size_t i = 0; i < task_weights.size(); ++i) {  // H_i = h_i I
    q.weights.segment(at, q.task_dims[i]).setConstant(task_weights[i]);
    at += q.task_dims[i];
  }
  q.contact_weight = contact_weight;  // H_{m+1} = h_{m+1} I
  q.weights_changed = true;           // takes effect at the next solve
}

void TaskOrientedQp::set_torque_limits(const Eigen::VectorXd& lower, const Eigen::VectorXd& upper) {
  Impl& q = *impl_;
  if (lower.size() != q.k || upper.size() != q.k)
    throw Error("torque limits need k = " + std::to_string(q.k) + " entries");
  q.tau_lo = lower;
  q.tau_hi = upper;
}

void TaskOrientedQp::prepare(const SnapshotPtr& snap) {
  Impl& q = *impl_;
  q.check_snapshot(snap);
  if (!q.initialised || (snap.get() == q.snapshot.get() && !q.weights_changed)) return;
  // The matrix update, proxsuite's copy of H, A, C and the refactorisation of its next solve, now: one solve
  // with the new matrices and the last tick's vectors; the tick's solve then warm-starts from it.
  q.update_matrices(snap);
  q.load_problem();
  q.qp.solve();
}

const QpResult& TaskOrientedQp::solve(const SnapshotPtr& snap, const ConstRef& reference, const ConstRef& drift,
                                      const ConstRef& h, const ConstRef& contact_drift, const ConstRef& row_lower,
                                      const ConstRef& row_upper, const ConstRef& qdd_lower,
                                      const ConstRef& qdd_upper) {
  Impl& q = *impl_;
  q.check_snapshot(snap);
  const auto nb = static_cast<Eigen::Index>(q.bounded.size());
  if (reference.size() != q.n_task_rows || drift.size() != q.n_task_rows || contact_drift.size() != q.n_c ||
      h.size() != q.k + 6 || (row_lower.size() != 0 && row_lower.size() != nb) ||
      (row_upper.size() != 0 && row_upper.size() != nb) || (qdd_lower.size() != 0 && qdd_lower.size() != q.n_joint) ||
      (qdd_upper.size() != 0 && qdd_upper.size() != q.n_joint))
    throw Error("the QP's vectors do not fit its tasks and contacts");
  const bool new_matrices = snap.get() != q.snapshot.get() || q.weights_changed;
  if (new_matrices) q.update_matrices(snap);
  const DynamicsSnapshot& s = *snap;
  const QpTerms& t = *q.current;
  // u₀: the parts of Γ that are not QP variables (eq. 12's Γ_gc and the fixed tasks)
  q.u0 = -drift;
  for (int r : q.force_index) q.u0[r] = 0.0;
  for (int r : q.fixed) q.u0[r] += reference[r];
  q.gamma0.noalias() = s.t_tasks * q.u0;  // γ₀ (k,) [N·m]
  // f₀ = J̄_cᵀ Sᵀ γ₀ − J̄_cᵀ h + Λ_c J̇_c q̇ (eq. 13 at ρ = 0)
  q.f0.noalias() = s.jbar_c_t_s * q.gamma0;
  q.f0.noalias() -= s.jbar_c_t * h;
  q.f0.noalias() += s.lambda_c * contact_drift;
  // g = −H ẍ* on the amendable rows (+ h_{m+1} Eᵀ S_fᵀ S_f f₀ for the resulting wrench's cost)
  for (int j = 0; j < q.n_a; ++j) q.ref_amend[j] = reference[q.terms.amend[static_cast<std::size_t>(j)]];
  q.g.head(q.n_a).noalias() = -q.hw * q.ref_amend;
  q.g.tail(q.n_c).setZero();
  if (q.g_wrench) q.g.noalias() += q.hf * (t.pe.transpose() * q.f0);
  // bounds: C_c F_c(ρ) ≤ d_c, Γ_min − γ₀ ≤ T ρ ≤ Γ_max − γ₀, and this tick's bounded rows
  q.u.head(q.n_cc) = q.dc;
  q.u.head(q.n_cc).noalias() -= q.terms.cc * q.f0;
  q.u.segment(q.n_cc, q.k) = q.tau_hi - q.gamma0;
  q.l.segment(q.n_cc, q.k) = q.tau_lo - q.gamma0;
  if (q.n_joint > 0) {  // S q̈(ρ) = W T ρ + q̈₀, q̈₀ = W γ₀ − S Φ h − S J̄_c J̇_c q̇
    q.qdd0.noalias() = s.s_phi.rightCols(q.k) * q.gamma0;
    q.qdd0.noalias() -= s.s_phi * h;
    q.qdd0.noalias() -= s.jbar_c_t_s.transpose() * contact_drift;
    const Eigen::Index j0 = q.n_cc + q.k;
    if (qdd_upper.size()) q.u.segment(j0, q.n_joint) = qdd_upper - q.qdd0; else q.u.segment(j0, q.n_joint).setConstant(kInf);
    if (qdd_lower.size()) q.l.segment(j0, q.n_joint) = qdd_lower - q.qdd0; else q.l.segment(j0, q.n_joint).setConstant(-kInf);
  }
  if (nb > 0) {
    if (row_lower.size()) q.l.tail(nb) = row_lower; else q.l.tail(nb).setConstant(-kInf);
    if (row_upper.size()) q.u.tail(nb) = row_upper; else q.u.tail(nb).setConstant(kInf);
  }
  auto& qp = q.qp;
  const bool renewed = q.renewed;
  q.renewed = false;
  if (!q.initialised) {
    qp.init(q.h, q.g, q.a, q.b, q.c, q.l, q.u);
    q.initialised = true;
  } else if (new_matrices) {
    q.load_problem();
  } else {
    q.load_tick();
  }
  qp.solve();
  if (!solved(qp.results.info.status) && q.solved_last && !renewed) {
    // The preconditioner is only refreshed at init; when the active set changes a lot (a CoP reaching its
    // bound) the stale one can stall the solver. Retry once on a fresh solver, cold, with a preconditioner
    // computed for this very problem (qp.py: 5 iterations where 200 failed).
    ++q.retries;
    q.solve_fresh();
  }
  if (!solved(qp.results.info.status) && q.n_joint > 0) {
    // The joint-limit rows demand a deceleration the torque limits and the contacts cannot give: let them go
    // for this tick, on a fresh solver at the full iteration cap (qp.py: MuJoCo's own limit then stops the joint).
    ++q.joint_relaxations;
    q.l.segment(q.n_cc + q.k, q.n_joint).setConstant(-kInf);
    q.u.segment(q.n_cc + q.k, q.n_joint).setConstant(kInf);
    q.solve_fresh();
  }
  const pq::QPSolverOutput status = qp.results.info.status;
  const bool ok = solved(status) && std::isfinite(qp.results.x.sum());
  if (ok != q.solved_last || renewed)  // leaving or entering a run of failures
    qp.settings.max_iter = ok ? q.max_iter : kRecoveryIterations;
  q.solved_last = ok;
  if (ok) q.x_prev = qp.results.x;  // else: the last good ρ
  QpResult& r = q.result;
  r.ok = ok;
  r.status = status_of(status);
  r.iterations = static_cast<int>(qp.results.info.iter_ext);
  r.rho = q.x_prev;
  r.torque.noalias() = t.t_rho * q.x_prev;  // Γ(ρ) = T ρ + γ₀ (eq. 12)
  r.torque += q.gamma0;
  r.contact_wrench.noalias() = t.e * q.x_prev;  // F_c(ρ) = E ρ + f₀ (eq. 13)
  r.contact_wrench += q.f0;
  r.xdd_opt = reference;
  for (int j = 0; j < q.n_a; ++j) r.xdd_opt[q.terms.amend[static_cast<std::size_t>(j)]] = q.x_prev[j];
  return r;
}

void TaskOrientedQp::renew() {
  // qp.py's renew: the next problem on a fresh solver, cold, at the full iteration cap, its matrices rebuilt
  // from the next snapshot; the last solution stays the fallback if that solve fails too
  Impl& q = *impl_;
  q.make_fresh();
  q.qp.settings.max_iter = q.max_iter;
  q.initialised = false;
  q.snapshot.reset();
  q.current = nullptr;
  q.renewed = true;
}

void TaskOrientedQp::reset() {
  Impl& q = *impl_;
  q.renewed = false;
  q.initialised = false;
  q.snapshot.reset();
  q.current = nullptr;
  q.x_prev.setZero();
  q.make_fresh();
  q.qp.settings.max_iter = q.max_iter;
  q.solved_last = true;
}

QpProblem TaskOrientedQp::problem() const {
  const Impl& q = *impl_;
  return QpProblem{q.h, q.a, q.c, q.g, q.b, q.l, q.u};
}

const QpResult& TaskOrientedQp::result() const { return impl_->result; }
int TaskOrientedQp::n_var() const { return impl_->n_var; }
int TaskOrientedQp::n_eq() const { return impl_->n_eq; }
int TaskOrientedQp::n_in() const { return impl_->n_in; }
int TaskOrientedQp::retries() const { return impl_->retries; }
int TaskOrientedQp::joint_relaxations() const { return impl_->joint_relaxations; }
double TaskOrientedQp::cost_scale() const { return impl_->cost_scale; }

}  // namespace wbc

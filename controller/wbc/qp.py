"""The task-oriented QP (eq. 9–15) on proxsuite's dense solver: built once, updated, warm-started.

Decision variables ρ = [ẍ_1^opt … ẍ_m^opt (amendable tasks), F_c^opt (c)]. Γ and F_c are substituted
(design.md §3), both affine in ρ through the snapshot:

    Γ(ρ)   = T ρ + γ₀                         (eq. 12; γ₀ = Γ_gc plus the fixed, non-amendable tasks)
    F_c(ρ) = J̄_cᵀ Sᵀ Γ(ρ) − μ_c − p_c = E ρ + f₀                       (eq. 13, via J̄_cᵀ Sᵀ T_w)

    minimise   ½ Σ_i (ρ_i − ẍ_i*)ᵀ H_i (ρ_i − ẍ_i*) + ½ h_{m+1} ‖W^½ S_f F_c(ρ)‖²       (eq. 9, 10)
    subject to G F_c^opt = 0                                                             (eq. 14)
               C_c F_c(ρ) ≤ d_c                 (contact rows, eq. 15)
               Γ_min ≤ Γ(ρ) ≤ Γ_max,  |ẍ_i^opt| ≤ ẍ_i^max   (torque and task-acceleration limits)
               q̈_min ≤ S q̈(ρ) ≤ q̈_max                     (optional joint-limit rows, joint_limits.py)

``wrench_cost="resulting"`` puts χ_{m+1} on the resulting wrench S_f F_c(ρ) (the stated intent: most
stable CoP, least slipping); ``"literal"`` puts it on S_f F_c^opt as eq. 10 is printed. W = I is the
paper's H_{m+1} = I; ``wrench_scale="bounds"`` weighs each component by how narrow its bound is. A force task
(Remark 1) is weighted Λ_{i|p}⁻ᵀ H_i Λ_{i|p}⁻¹ so force and acceleration tasks share one cost.
The cost is not normalised by the largest weight: proxsuite's absolute tolerance would then leave
F_c newtons away from its optimum (design.md §3).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import proxsuite
from numpy.typing import NDArray

from controller.wbc.contacts import PlaneContact, stacked_rows, wrench_cost_weights
from controller.wbc.dynamics import DynamicsSnapshot
from controller.wbc.qp_terms import QpTerms, qp_terms
from controller.wbc.tasks.task import Task

Array = NDArray[np.float64]

WRENCH_COSTS: tuple[str, ...] = ("resulting", "literal")
_INF = 1e20
#: Largest weight the solver sees [-]. The dual residual of a solve bottoms out at ~1e-16 of |g| ≈ h·|ẍ*|:
#: with H_1 = 10¹¹ (five priority levels 10² apart) that floor is 3·10⁻⁶, above eps_abs = 10⁻⁶, and proxsuite
#: hit its iteration cap on every tick with an active CoP bound (measured). Scaling the whole cost (same
#: minimiser) so that max h ≤ 10⁷ — the top weight of eq. 21 — keeps the floor at ~10⁻¹⁰; H_{m+1} then
#: becomes ≥ 10⁻⁴, which leaves F_c within ~10⁻² N of its optimum at eps_abs = 10⁻⁶.
COST_SCALE_MAX = 1e7
#: proxsuite's inner iterations per outer one [-]. Its default (1500, or our max_iter) let a QP that cannot
#: be solved — the robot falling — take 20 000 iterations and 0.25–1.1 s per tick (measured, max_iter 200).
INNER_ITERATIONS = 10
#: Outer iterations allowed while the solves keep failing [-]: warm-started, a solvable problem needs 2–11
#: (measured over scenarios #1–#3); a failing one then costs ~5 ms instead of ~180 ms per tick.
RECOVERY_ITERATIONS = 5
_SOLVED = (
    proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED,
    proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE,
)
_SOLVED_NAME = _SOLVED[0].name


@dataclass(frozen=True)
class QpProblem:
    """The assembled QP in proxsuite's form: min ½ρᵀHρ + gᵀρ s.t. Aρ = b, l ≤ Cρ ≤ u."""

    h: Array
    g: Array
    a: Array
    b: Array
    c: Array
    l: Array
    u: Array


@dataclass(frozen=True)
class QpResult:
    """Outcome of one solve.

    Attributes:
        ok: solver reported a solution.
        status: proxsuite status name.
        iterations: solver iterations.
        rho: decision variables.
        torque: Γ(ρ) (k,) [N·m], before any clamping.
        contact_wrench: predicted F_c(ρ) (c,) [N, N·m].
        xdd_opt: ẍ^opt (or F^opt) over all task rows (Σd,) — the reference itself for fixed tasks.
    """

    ok: bool
    status: str
    iterations: int
    rho: Array
    torque: Array
    contact_wrench: Array
    xdd_opt: Array


class TaskOrientedQp:
    """Owns one proxsuite dense QP for a fixed task/contact structure."""

    def __init__(
        self,
        tasks: Sequence[Task],
        contacts: Sequence[PlaneContact],
        torque_lower: Array,
        torque_upper: Array,
        wrench_cost: str = "resulting",
        wrench_scale: str = "uniform",
        eps_abs: float = 1e-6,
        max_iter: int = 200,
        bounded_rows: Sequence[int] = (),
        joint_rows: bool = False,
    ) -> None:
        """Args:
        tasks: tasks in priority order.
        contacts: active plane contacts.
        torque_lower, torque_upper: Γ_min, Γ_max (k,) [N·m].
        wrench_cost: one of WRENCH_COSTS.
        wrench_scale: one of contacts.WRENCH_SCALES: W of the contact cost (``wrench_cost_weights``).
        eps_abs: proxsuite's absolute tolerance.
        max_iter: proxsuite's iteration cap.
        bounded_rows: stacked task rows (amendable ones) whose ẍ^opt gets bounds that change every tick
            (``row_lower``/``row_upper`` of :meth:`solve`; the capture-point limits of ``capture.py``).
        joint_rows: add the rows q̈_min ≤ S q̈(ρ) ≤ q̈_max on the k actuated joints (``qdd_lower``/
            ``qdd_upper`` of :meth:`solve`; ``joint_limits.py``), right below the torque rows.
        """
        if wrench_cost not in WRENCH_COSTS:
            raise ValueError(f"unknown wrench_cost {wrench_cost!r}; allowed: {', '.join(WRENCH_COSTS)}")
        self.tasks = tuple(tasks)
        self.contacts = tuple(contacts)
        self.wrench_cost = wrench_cost
        self.tau_lo = np.asarray(torque_lower, dtype=float)
        self.tau_hi = np.asarray(torque_upper, dtype=float)
        k = self.tau_lo.size
        rows, amend, force, limits = [], [], [], []
        start = 0
        for t in self.tasks:
            idx = list(range(start, start + t.dim))
            start += t.dim
            rows.append(idx)
            if t.amend:
                amend.extend(idx)
                if t.accel_limit is not None and not t.is_force:
                    limits.append((idx, t.accel_limit))
            if t.is_force:
                force.extend(idx)
        self.n_task_rows = start
        self._amend = np.asarray(amend, dtype=np.intp)
        self._fixed = np.setdiff1d(np.arange(start), self._amend)
        self._force_rows = np.zeros(start, dtype=bool)
        self._force_rows[force] = True
        self.n_c = 6 * len(self.contacts)
        self.n_var = self._amend.size + self.n_c
        self._cc, self._dc = stacked_rows(self.contacts)
        self._pf = np.diag(wrench_cost_weights(self.contacts, wrench_scale))  # S_fᵀ W S_f (diagonal)
        limit_rows: list[int] = []
        limit_vals: list[float] = []
        amend_pos = {r: i for i, r in enumerate(amend)}
        for idx, lim in limits:
            limit_rows.extend(amend_pos[r] for r in idx)
            limit_vals.extend([lim] * len(idx))
        unknown = [r for r in bounded_rows if r not in amend_pos]
        if unknown:
            raise ValueError(f"bounded rows {unknown} are not amendable task rows")
        self._bounded = np.asarray([amend_pos[r] for r in bounded_rows], dtype=np.intp)
        self._limit_rows = np.asarray(limit_rows, dtype=np.intp)
        self._limit_vals = np.asarray(limit_vals, dtype=float)
        self.n_eq = 6 if self.n_c > 0 else 0
        self.n_joint = k if joint_rows else 0  # joint-limit rows, after the torque rows
        self.n_in = self._cc.shape[0] + k + self.n_joint + self._limit_rows.size + self._bounded.size
        self._qp = proxsuite.proxqp.dense.QP(self.n_var, self.n_eq, self.n_in)
        self._qp.settings.eps_abs = eps_abs
        self._qp.settings.eps_rel = 0.0
        self.max_iter = max_iter
        self._qp.settings.max_iter = max_iter
        self._qp.settings.max_iter_in = INNER_ITERATIONS
        self._qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        self._initialised = False
        self._solved_last = True
        self._renewed = False  # the next solve runs on a solver renew() made fresh
        #: Solves retried with a fresh preconditioner (see :meth:`solve`).
        self.retries = 0
        #: Ticks solved with the joint-limit rows let go because they could not be met with the contacts and
        #: torque limits (see :meth:`solve`).
        self.joint_relaxations = 0
        #: Factor applied to every weight before solving (see COST_SCALE_MAX).
        self.cost_scale = 1.0
        self._snapshot: DynamicsSnapshot | None = None
        self._weights_changed = True  # H depends on the weights: rebuild the matrices at the next solve
        self._weights = np.ones(start)
        self._contact_weight = 1.0
        self._x_prev = np.zeros(self.n_var)
        self._force_index = np.flatnonzero(self._force_rows)
        self._g = np.zeros(self.n_var)
        self._b = np.zeros(self.n_eq)
        self._l = np.full(self.n_in, -_INF)
        self._u = np.full(self.n_in, _INF)
        if self._limit_rows.size:
            n0 = self._cc.shape[0] + k + self.n_joint
            self._u[n0 : n0 + self._limit_rows.size] = self._limit_vals
            self._l[n0 : n0 + self._limit_rows.size] = -self._limit_vals
        self._g_wrench: Array | None = None
        self._g_reference = np.zeros((self.n_var, start))
        # per-snapshot matrices
        self._t_rho = np.zeros((k, self.n_var))
        self._e = np.zeros((self.n_c, self.n_var))
        self._h = np.eye(self.n_var)
        self._c = np.zeros((self.n_in, self.n_var))
        self._wt = np.zeros((self.n_joint, self.n_var))
        # rows of C below the contact, torque and joint rows select single variables and never change: the
        # constant acceleration limits, then the per-tick bounded rows (only their l, u change)
        selected = np.concatenate([self._limit_rows, self._bounded])
        self._c[self._cc.shape[0] + k + self.n_joint + np.arange(selected.size), selected] = 1.0
        self._a = np.zeros((self.n_eq, self.n_var))
        self._hw = np.zeros((self._amend.size, self._amend.size))
        self._h_weights = np.eye(self.n_var)
        self._hf = 1.0
        self._has_force_task = bool(self._force_rows.any())

    # ---- configuration -------------------------------------------------------------------------
    def set_weights(self, task_weights: Sequence[float], contact_weight: float) -> None:
        """H_i = h_i I per task (priority order) and H_{m+1} = h_{m+1} I; takes effect at the next solve."""
        per_row = np.concatenate(
            [np.full(t.dim, float(h)) for t, h in zip(self.tasks, task_weights, strict=True)]
        )
        self._weights = per_row if per_row.size else np.zeros(0)
        self._contact_weight = float(contact_weight)
        self._weights_changed = True

    def set_torque_limits(self, lower: Array, upper: Array) -> None:
        """Replace Γ_min, Γ_max [N·m] (k,)."""
        self.tau_lo = np.asarray(lower, dtype=float)
        self.tau_hi = np.asarray(upper, dtype=float)

    # ---- per-snapshot ----------------------------------------------------------------------------
    def terms(self, snap: DynamicsSnapshot) -> QpTerms:
        """The weight-independent matrices of ``snap`` (computed with the snapshot, on the non-RT side)."""
        return qp_terms(snap, self._amend, self._cc, self._pf)

    def _update_weights(self, snap: DynamicsSnapshot) -> None:
        """The weight part of the cost: H_w = diag(h_i) (+ h_{m+1} S_fᵀS_f for the literal cost), −H ẍ*.

        Only when the weights change — or with every snapshot when a force task's Λ_{i|p}⁻ᵀ H_i Λ_{i|p}⁻¹
        (Remark 1) makes it depend on the configuration.
        """
        n_a = self._amend.size
        # Scale the whole cost so that its largest weight is at most COST_SCALE_MAX (same minimiser).
        largest = max([self._contact_weight, *self._weights[self._amend].tolist()])
        self.cost_scale = min(1.0, COST_SCALE_MAX / largest)
        hw = np.diag(self.cost_scale * self._weights[self._amend]) if n_a else np.zeros((0, 0))
        if self._force_rows.any():  # Remark 1: Λ⁻ᵀ H Λ⁻¹ on force tasks
            for t, s, lam in zip(self.tasks, snap.task_slices, snap.lambdas, strict=True):
                if t.is_force and t.amend:
                    pos = np.searchsorted(self._amend, np.arange(s.start, s.stop))
                    lam_inv = np.linalg.pinv(lam)
                    block = lam_inv.T @ hw[np.ix_(pos, pos)] @ lam_inv
                    hw[np.ix_(pos, pos)] = 0.5 * (block + block.T)
        self._hw = hw
        self._g_reference = np.zeros((self.n_var, self.n_task_rows))
        self._g_reference[:n_a, self._amend] = -hw
        h = np.zeros((self.n_var, self.n_var))
        h[:n_a, :n_a] = hw
        self._hf = self.cost_scale * self._contact_weight
        if self.n_c and self.wrench_cost != "resulting":
            h[n_a:, n_a:] += self._hf * self._pf
        self._h_weights = h
        self._weights_changed = False

    def _update_matrices(self, snap: DynamicsSnapshot) -> None:
        """Adopt a new snapshot (or new weights): H, the contact rows and T, E of the affine maps."""
        terms = QpTerms(*snap.qp_terms) if snap.qp_terms else self.terms(snap)
        if self._weights_changed or self._has_force_task:
            self._update_weights(snap)
        self._t_rho = terms.t_rho
        self._e = terms.e  # E = J̄_cᵀ Sᵀ T  (c × n_var)
        self._g_wrench = None
        h = self._h_weights
        if self.n_c:
            if self.wrench_cost == "resulting":
                h = h + self._hf * terms.epe  # both exactly symmetric
                self._g_wrench = self._hf * terms.pe.T  # g += h_{m+1} Eᵀ S_fᵀ S_f f₀
            self._a[:, self._amend.size :] = snap.grasp
        self._h = h
        n_cc = self._cc.shape[0]
        c = self._c
        c[:n_cc] = terms.c_contact
        k = self._t_rho.shape[0]
        c[n_cc : n_cc + k] = self._t_rho
        if self.n_joint:
            self._wt = terms.wt  # W T (k × n_var): S q̈(ρ) = W T ρ + q̈₀
            c[n_cc + k : n_cc + 2 * k] = self._wt  # the rows below are constant (set in __init__)
        self._snapshot = snap

    def prepare(self, snap: DynamicsSnapshot) -> None:
        """Adopt ``snap`` ahead of the tick that will use it (in the RT thread's slack).

        Adopting a snapshot costs the tick that takes it ~60 µs (measured, paper-1): the matrix update
        here, proxsuite's copy and scaling of H, A, C, and the refactorisation in its next solve (45 vs
        20 µs). ``prepare`` does all three now — it solves once with the new matrices and the last tick's
        vectors — so the next :meth:`solve` with ``snap`` only updates g, l, u; it warm-starts from that
        solve instead of the last tick's. Does nothing before the first solve or if ``snap`` is current.
        """
        if not self._initialised or (snap is self._snapshot and not self._weights_changed):
            return
        self._update_matrices(snap)
        self._load_problem()
        self._qp.solve()

    def _load_problem(self) -> None:
        """Hand proxsuite every matrix and the current g, l, u (keeping the preconditioner: see solve)."""
        self._qp.update(
            H=self._h, g=self._g, A=self._a, b=self._b, C=self._c, l=self._l, u=self._u,
            update_preconditioner=False,
        )  # fmt: skip

    # ---- per-tick -------------------------------------------------------------------------------
    def solve(
        self,
        snap: DynamicsSnapshot,
        reference: Array,
        drift: Array,
        h: Array,
        contact_drift: Array,
        row_lower: Array | None = None,
        row_upper: Array | None = None,
        qdd_lower: Array | None = None,
        qdd_upper: Array | None = None,
    ) -> QpResult:
        """Assemble the vectors of this tick and solve, warm-started.

        Args:
            snap: the newest dynamics snapshot.
            reference: ẍ* (or F*) over all task rows (Σd,).
            drift: c_i over all task rows (Σd,) (fresh this tick).
            h: b + g (n,) (fresh this tick).
            contact_drift: J̇_c q̇ (c,) (fresh this tick).
            row_lower, row_upper: this tick's bounds on the ``bounded_rows`` (None: unbounded).
            qdd_lower, qdd_upper: this tick's q̈_min, q̈_max (k,) [rad/s²] of the joint rows (None: unbounded).
        """
        new_matrices = snap is not self._snapshot or self._weights_changed
        if new_matrices:
            self._update_matrices(snap)
        n_a, n_cc, k = self._amend.size, self._cc.shape[0], self._t_rho.shape[0]
        # u₀: the parts of Γ that are not QP variables (eq. 12's Γ_gc and fixed tasks)
        u0 = -drift
        u0[self._force_index] = 0.0
        if self._fixed.size:
            u0[self._fixed] += reference[self._fixed]
        gamma0 = snap.t_tasks @ u0
        f0 = snap.jbar_c_t_s @ gamma0 - snap.jbar_c_t @ h + snap.lambda_c @ contact_drift
        lower, upper = self._l, self._u
        g = self._g_reference @ reference  # −H ẍ* on the amendable rows
        if self._g_wrench is not None:
            g += self._g_wrench @ f0
        self._g = g
        upper[:n_cc] = self._dc - self._cc @ f0
        upper[n_cc : n_cc + k] = self.tau_hi - gamma0
        lower[n_cc : n_cc + k] = self.tau_lo - gamma0
        if self.n_joint:  # S q̈(ρ) = W T ρ + q̈₀, q̈₀ = W γ₀ − S Φ h − S J̄_c J̇_c q̇
            s_phi = snap.s_phi
            qdd0 = s_phi[:, -k:] @ gamma0 - s_phi @ h - snap.jbar_c_t_s.T @ contact_drift
            upper[n_cc + k : n_cc + 2 * k] = _INF if qdd_upper is None else qdd_upper - qdd0
            lower[n_cc + k : n_cc + 2 * k] = -_INF if qdd_lower is None else qdd_lower - qdd0
        if self._bounded.size:
            lower[self.n_in - self._bounded.size :] = -_INF if row_lower is None else row_lower
            upper[self.n_in - self._bounded.size :] = _INF if row_upper is None else row_upper
        qp = self._qp
        renewed, self._renewed = self._renewed, False
        if not self._initialised:
            qp.init(self._h, g, self._a, self._b, self._c, lower, upper)
            self._initialised = True
        elif new_matrices:
            self._load_problem()
        else:
            qp.update(g=g, l=lower, u=upper, update_preconditioner=False)
        qp.solve()
        info = qp.results.info
        if info.status not in _SOLVED and self._solved_last and not renewed:
            # The preconditioner is only refreshed at init (updating it costs ~200 µs); when the active set
            # changes a lot (a CoP reaching its bound) the stale one can stall the solver. Retry once on a
            # fresh solver, cold, with a preconditioner computed for this very problem — measured: 5
            # iterations where 200 failed.
            self.retries += 1
            qp = self._solve_fresh(g, lower, upper)
            info = qp.results.info
        if info.status not in _SOLVED and self.n_joint:
            # The joint-limit rows demand a deceleration the torque limits and the contacts cannot give (a
            # joint driven fast into its margin). The contacts and torques are physics, the joint rows a
            # safeguard: let the joint rows go for this tick, on a fresh solver as above — MuJoCo's own limit
            # then stops the joint, as without the rows (measured with wbc-studio soak).
            self.joint_relaxations += 1
            rows = slice(n_cc + k, n_cc + k + self.n_joint)
            lower[rows], upper[rows] = -_INF, _INF
            qp = self._solve_fresh(g, lower, upper)
            info = qp.results.info
        status = info.status
        x = qp.results.x
        solved = status == _SOLVED[0]
        ok = (solved or status == _SOLVED[1]) and math.isfinite(float(x.sum()))
        if ok != self._solved_last or renewed:  # leaving or entering a run of failures
            qp.settings.max_iter = self.max_iter if ok else RECOVERY_ITERATIONS
        self._solved_last = ok
        if ok:
            self._x_prev = x.copy()
        rho = self._x_prev
        torque = self._t_rho @ rho + gamma0
        wrench = self._e @ rho + f0
        xdd_opt = reference.copy()
        xdd_opt[self._amend] = rho[:n_a]
        name = _SOLVED_NAME if solved else status.name  # the enum's .name costs ~3 µs
        return QpResult(ok, name, int(info.iter_ext), rho, torque, wrench, xdd_opt)

    def _solve_fresh(self, g: Array, lower: Array, upper: Array) -> proxsuite.proxqp.dense.QP:
        """Solve this tick's problem on a fresh solver: cold, at the full iteration cap, with a
        preconditioner computed for this very problem (it becomes the solver of the next ticks)."""
        qp = self._qp = _fresh_like(self._qp, self.n_var, self.n_eq, self.n_in)
        qp.settings.max_iter = self.max_iter
        qp.init(self._h, g, self._a, self._b, self._c, lower, upper)
        qp.solve()
        return qp

    @property
    def problem(self) -> QpProblem:
        """The QP of the last solve (matrices of the current snapshot, vectors of the last tick)."""
        return QpProblem(self._h, self._g, self._a, self._b, self._c, self._l, self._u)

    def renew(self) -> None:
        """Solve the next problem on a fresh solver: cold, at the full iteration cap, with a preconditioner
        computed for that very problem (the in-solve retry of a first failure, on demand: the RT loop's soft
        deadline re-solves a failed tick this way with a snapshot of the tick's own state). Unlike
        :meth:`reset` it keeps the last solution, the fallback if that solve fails too."""
        self._qp = _fresh_like(self._qp, self.n_var, self.n_eq, self.n_in)
        self._qp.settings.max_iter = self.max_iter
        self._initialised = False
        self._snapshot = None  # the matrices are rebuilt from the snapshot of the next solve
        self._renewed = True  # that solve is the fresh one: no second retry inside it

    def reset(self) -> None:
        """Forget the warm start (e.g. after a reset of the robot)."""
        self._initialised = False
        self._snapshot = None
        self._x_prev = np.zeros(self.n_var)
        self._qp = _fresh_like(self._qp, self.n_var, self.n_eq, self.n_in)
        self._qp.settings.max_iter = self.max_iter
        self._solved_last = True
        self._renewed = False


def _fresh_like(old: proxsuite.proxqp.dense.QP, n: int, n_eq: int, n_in: int) -> proxsuite.proxqp.dense.QP:
    qp = proxsuite.proxqp.dense.QP(n, n_eq, n_in)
    for name in ("eps_abs", "eps_rel", "max_iter", "max_iter_in", "initial_guess"):
        setattr(qp.settings, name, getattr(old.settings, name))
    return qp

"""The hierarchical QP (HQP) baseline of section V-B: a *strict* hierarchy, one QP per priority level.

In the spirit of Saab et al. 2011 / Escande et al. 2014 (the paper's [33], [35]), over y = (q̈, F_c) with Γ
eliminated (``terms.py``). Level ℓ = 1 … L (tasks grouped by priority) solves

    minimise  ½ Σ_{i ∈ ℓ} w̄_i ‖J_i q̈ + J̇_i q̇ − ẍ_i*‖²
    subject to eq. 1 (un-actuated rows), J_c q̈ + J̇_c q̇ = 0,
               J_j q̈ = J_j q̈^(ℓ−1)  for every task j of the levels above   ← their optima, frozen
               eq. 15 and the torque limits (the same inequality set at every level)

and a last level L + 1 picks, among the optima of all levels, the least tangential contact wrench, torque and
acceleration (½ w_f ‖S_f F_c‖² + ½ w_Γ ‖Γ‖² + ½ w_q̈ ‖q̈‖², as the weighted QP's X_2, X_3 and damping).
A lower level can never move a higher one, even when it is infeasible or the inequalities bind. w̄_i are
the weight set's weights normalised per level (they only matter between tasks of one priority).

Efficiency, for a fair comparison (Table 3): Γ is eliminated, then eq. 1 and the contact constraint too
(y = y₀ + Z z, one QR per tick shared by all levels, ``terms.py``), so every level solves over z (k = 28
variables); the inequality rows over z are computed once per tick and shared; every level's proxsuite QP is
allocated once and started from the optimum of the level above (feasible for it) with its multipliers, the
first from the last tick's optimum. The frozen optima enter as equality constraints rather than a further
null-space basis per level (one more QR per level per tick); proxsuite's augmented Lagrangian takes the
consistent, possibly redundant rows of a conflicting task as they are.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from controller.baselines.base import JointSpaceController
from controller.baselines.dense_qp import DenseQp, Solution
from controller.baselines.weighted_qp import ACCELERATION_WEIGHT, TORQUE_WEIGHT
from controller.wbc.step import WholeBodyController

Array = NDArray[np.float64]


#: Absolute tolerance of every level's QP [-]. A frozen level is only as exact as its equality rows: at the
#: controller's 1e-6, scenario #3's elbow (T2) missed its acceleration by 4·10⁻⁷ m/s² at rest, at 1e-8 by
#: 1·10⁻⁸ (measured, tests/test_baselines.py's set-up); the strict hierarchy is the point of this method.
EPS_ABS = 1e-8


class _Level:
    """One priority level: its task rows, the frozen rows above it, and its QP over z."""

    def __init__(self, rows: slice, n_z: int, n_in: int, eps_abs: float, max_iter: int) -> None:
        self.rows = rows  # this level's rows in the stacked task vector (empty for the last level)
        self.above = rows.start  # frozen task rows above this level
        self.qp = DenseQp(n_z, self.above, n_in, eps_abs, max_iter)


class HierarchicalQpController(JointSpaceController):
    """Strict hierarchy: L + 1 dense QPs per tick."""

    name = "hqp"

    def __init__(
        self, wbc: WholeBodyController, task_weights: Sequence[float], contact_weight: float
    ) -> None:
        super().__init__(wbc)
        t, s = self.terms, wbc.settings
        dims: list[int] = []  # task rows per priority level
        previous: int | None = None
        for task in wbc.tasks:
            if task.priority != previous:
                dims.append(0)
                previous = task.priority
            dims[-1] += task.dim
        starts = [0, *np.cumsum(dims, dtype=int).tolist()]
        total = starts[-1]
        self.levels = [
            _Level(slice(a, b), t.n_z, t.n_in, EPS_ABS, s.qp_max_iter) for a, b in itertools.pairwise(starts)
        ]
        self.levels.append(_Level(slice(total, total), t.n_z, t.n_in, EPS_ABS, s.qp_max_iter))
        self._y = np.zeros(t.n_var)
        self._frozen = np.zeros(total)  # J_j Z_q̈ z over all task rows
        self.set_weights(task_weights, contact_weight)

    def set_weights(self, task_weights: Sequence[float], contact_weight: float) -> None:
        """Relative weights within a level (normalised per level) and w_f of the last level."""
        per_row = np.concatenate(
            [np.full(t.dim, float(w)) for t, w in zip(self.wbc.tasks, task_weights, strict=True)]
        )
        for level in self.levels[:-1]:
            block = per_row[level.rows]
            per_row[level.rows] = block / block.max()
        self._sqrt_w = np.sqrt(per_row)
        self._w_f = float(contact_weight)

    def solve(self, reference: Array, drift: Array) -> Solution:
        """The levels in order, each with the optima of the levels above frozen (over z, y = y₀ + Z z)."""
        t, n = self.terms, self.n
        target = reference - drift - t.task_offset  # J_i Z_q̈ z must equal ẍ_i* − J̇_i q̇ − J_i y₀,q̈
        jz = t.task_jacobian_z
        frozen = self._frozen  # J_i Z_q̈ z of the levels done, at the latest optimum
        ok, iterations, status = True, 0, ""
        z = t.project(self._y)  # the last optimum in this tick's coordinates
        start = (z, np.zeros(0), self.levels[0].qp.z)
        for level in self.levels:
            rows = level.rows
            if rows.stop > rows.start:
                jw = jz[rows] * self._sqrt_w[rows, None]
                h = jw.T @ jw
                g = -(jw.T @ (target[rows] * self._sqrt_w[rows]))
            else:  # the last level: least tangential wrench, torque and acceleration among all optima
                basis, y0 = t.basis, t.y0
                zq, tz, sz = basis[:n], t.ineq_z[t.n_cc :], t.wrench_select @ basis
                h = TORQUE_WEIGHT * (tz.T @ tz) + self._w_f * (sz.T @ sz) + ACCELERATION_WEIGHT * (zq.T @ zq)
                g = TORQUE_WEIGHT * (tz.T @ (t.torque_map @ y0 + t.h_a))
                g += self._w_f * (sz.T @ (t.wrench_select @ y0)) + ACCELERATION_WEIGHT * (zq.T @ y0[:n])
            qp = level.qp
            # The levels above frozen at the latest optimum z: it meets them all (to the solver's tolerance,
            # ~1e-6), so the equalities are exactly consistent even when they outnumber z's k entries (a
            # conflicting or posture task) — freezing each level's own optimum made the last level primal
            # infeasible on 454 of paper-1's 20 000 ticks.
            np.matmul(jz[: level.above], z, out=frozen[: level.above])
            sol = qp.solve(
                h, g, jz[: level.above], frozen[: level.above], t.ineq_z, t.lower_z, t.upper_z, start
            )
            iterations += sol.iterations
            if sol.ok:
                z = sol.x
            elif ok:
                ok, status = False, sol.status
            y = np.zeros(level.above + rows.stop - rows.start)
            y[: qp.n_eq] = qp.y
            start = (z, y, qp.z)  # the next level starts from this optimum, feasible there
        self._y = t.lift(z)
        return Solution(ok, status or "PROXQP_SOLVED", iterations, self._y)

    def reset(self) -> None:
        """Forget the warm starts."""
        for level in self.levels:
            level.qp.reset()
        self._y = np.zeros(self.terms.n_var)

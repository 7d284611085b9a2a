"""The hierarchical QP (HQP) baseline of section V-B: a *strict* hierarchy, one QP per priority level.

In the spirit of Saab et al. 2011 / Escande et al. 2014 (the paper's [33], [35]), over y = (q̈, F_c) with Γ
eliminated (``terms.py``). Level ℓ = 1 … L (tasks grouped by priority) solves

    minimise  ½ Σ_{i ∈ ℓ} w̄_i ‖J_i q̈ + J̇_i q̇ − ẍ_i*‖²
    subject to eq. 1 (un-actuated rows), J_c q̈ + J̇_c q̇ = 0,
               J_j q̈ = J_j q̈^(j)  for every task j of the levels above   ← their optima, frozen
               eq. 15 and the torque limits (the same inequality set at every level)

and a last level L + 1 picks, among the optima of all levels, the least tangential contact wrench and torque
(½ w_f ‖S_f F_c‖² + ½ w_Γ ‖Γ‖², as the weighted QP's X_2, X_3). A lower level can never move a higher
one, even when it is infeasible or the inequalities bind. w̄_i are the weight set's weights normalised per
level (they only matter between tasks of one priority).

Efficiency, for a fair comparison (Table 3): every level's proxsuite QP is allocated once and started from
the optimum of the level above (feasible for it) with its multipliers; Γ is eliminated; the equality and
inequality blocks are computed once per tick and shared by all levels (only the frozen task rows and the
cost differ). The frozen optima enter as equality constraints rather than a null-space basis: a basis per
level would cost one QR/SVD per level per tick, and proxsuite's augmented Lagrangian takes the consistent,
possibly redundant rows of a conflicting task as they are.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from controller.baselines.base import JointSpaceController
from controller.baselines.dense_qp import DenseQp, Solution
from controller.baselines.weighted_qp import TORQUE_WEIGHT
from controller.wbc import WholeBodyController

Array = NDArray[np.float64]


class _Level:
    """One priority level: its task rows, the frozen rows above it, and its QP."""

    def __init__(self, rows: slice, n_eq0: int, n_var: int, n_in: int, eps_abs: float, max_iter: int) -> None:
        self.rows = rows  # this level's rows in the stacked task vector (empty for the last level)
        self.above = rows.start  # frozen task rows above this level
        self.a = np.zeros((n_eq0 + self.above, n_var))
        self.b = np.zeros(n_eq0 + self.above)
        self.h = np.zeros((n_var, n_var))
        self.g = np.zeros(n_var)
        self.qp = DenseQp(n_var, n_eq0 + self.above, n_in, eps_abs, max_iter)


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
            _Level(slice(a, b), t.n_eq, t.n_var, t.n_in, s.qp_eps_abs, s.qp_max_iter)
            for a, b in itertools.pairwise(starts)
        ]
        self.levels.append(_Level(slice(total, total), t.n_eq, t.n_var, t.n_in, s.qp_eps_abs, s.qp_max_iter))
        self._frozen = np.zeros(total)  # J_j q̈^(j) over all task rows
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
        """The levels in order, each with the optima of the levels above frozen."""
        t, n, n_eq0 = self.terms, self.n, self.terms.n_eq
        target = reference - drift  # J_i q̈ must equal ẍ_i* − J̇_i q̇
        frozen = self._frozen
        ok, iterations, status = True, 0, ""
        x = self.levels[-1].qp.x
        previous: DenseQp | None = None
        for level in self.levels:
            a, b, h, g = level.a, level.b, level.h, level.g
            a[:n_eq0] = t.eq
            b[:n_eq0] = t.eq_rhs
            a[n_eq0:, :n] = t.task_jacobian[: level.above]
            b[n_eq0:] = frozen[: level.above]
            rows = level.rows
            if rows.stop > rows.start:
                jw = t.task_jacobian[rows] * self._sqrt_w[rows, None]
                h[:n, :n] = jw.T @ jw
                g[:n] = -(jw.T @ (target[rows] * self._sqrt_w[rows]))
            else:  # the last level: least tangential wrench and torque among all optima
                tm, sel = t.torque_map, t.wrench_select
                np.matmul(tm.T, tm, out=h)
                h *= TORQUE_WEIGHT
                h += self._w_f * (sel.T @ sel)
                np.matmul(tm.T, t.h_a, out=g)
                g *= TORQUE_WEIGHT
            start = None
            if previous is not None:  # the level above's optimum is feasible here: start from it
                y = np.zeros(level.qp.n_eq)
                y[: previous.n_eq] = previous.y
                start = (x, y, previous.z)
            sol = level.qp.solve(h, g, a, b, t.ineq, t.lower, t.upper, start)
            previous = level.qp
            iterations += sol.iterations
            if sol.ok:
                x = sol.x
            elif ok:
                ok, status = False, sol.status
            # freeze what this level achieved (the previous level's optimum if it failed: still feasible)
            frozen[rows] = t.task_jacobian[rows] @ x[:n]
        return Solution(ok, status or "PROXQP_SOLVED", iterations, x)

    def reset(self) -> None:
        """Forget the warm starts."""
        for level in self.levels:
            level.qp.reset()

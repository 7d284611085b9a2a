"""The weighted QP-WBC of section V-A (eq. 22, 23, 25): one QP, tasks as weighted costs — a *soft* hierarchy.

Over y = (q̈, F_c) (Γ eliminated, ``terms.py``), subject to eq. 1, J_c q̈ + J̇_c q̇ = 0, eq. 15 and the torque
limits:

    minimise  ½ Σ_i w_i ‖J_i q̈ + J̇_i q̇ − ẍ_i*‖²  +  ½ w_f ‖S_f F_c‖²  +  ½ w_Γ ‖Γ(y)‖²

with w_i the task weights of the weight set (the paper: 10⁹, 10⁶, 10³, 1 for scenario #3, set "qp"), w_f its
contact weight (X_2 of eq. 22 = eq. 11) and w_Γ = :data:`TORQUE_WEIGHT` (X_3 = Γ, Υ_3 the smallest). A lower
task that conflicts with a higher one pulls it: the optimum trades their weighted errors.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from controller.baselines.base import JointSpaceController
from controller.baselines.dense_qp import DenseQp, Solution
from controller.wbc import WholeBodyController

Array = NDArray[np.float64]

#: Largest weight the solver sees [-] (the cost is scaled, same minimiser; cf. ``qp.COST_SCALE_MAX`` = 10⁷).
#: Measured on Table 3's five tasks with priority weights 10¹¹ … 10³: scaled to 10⁷ the cold solve hits the
#: iteration cap (200, and 2000), at 10⁵ it takes 143 iterations and then 0 warm. The price: the dual
#: tolerance (10⁻⁶) over the smallest scaled weight bounds the lowest task's accuracy (~10⁻³ m/s² there).
COST_SCALE_MAX = 1e5
#: w_Γ, the weight of ‖Γ‖² [1/(N·m)²]: it only makes the optimum unique (X_3 of eq. 22, Υ_3 ≪ Υ_2).
TORQUE_WEIGHT = 1e-6


class WeightedQpController(JointSpaceController):
    """Soft hierarchy by weights, one dense QP per tick."""

    name = "qp"

    def __init__(
        self, wbc: WholeBodyController, task_weights: Sequence[float], contact_weight: float
    ) -> None:
        super().__init__(wbc)
        terms = self.terms
        s = wbc.settings
        self.qp = DenseQp(terms.n_var, terms.n_eq, terms.n_in, s.qp_eps_abs, s.qp_max_iter)
        self._h = np.zeros((terms.n_var, terms.n_var))
        self._g = np.zeros(terms.n_var)
        self.set_weights(task_weights, contact_weight)

    def set_weights(self, task_weights: Sequence[float], contact_weight: float) -> None:
        """w_i per task (priority order) and w_f; the cost is scaled so that max w ≤ COST_SCALE_MAX."""
        per_row = np.concatenate(
            [np.full(t.dim, float(w)) for t, w in zip(self.wbc.tasks, task_weights, strict=True)]
        )
        largest = max([float(contact_weight), *per_row.tolist()])
        scale = min(1.0, COST_SCALE_MAX / largest)  # same minimiser, a solver-friendly size (see qp.py)
        self._sqrt_w = np.sqrt(scale * per_row)
        self._w_f = scale * float(contact_weight)
        self._w_tau = scale * TORQUE_WEIGHT

    def solve(self, reference: Array, drift: Array) -> Solution:
        """Eq. 22 as a QP (23) with the Hessian (25)."""
        t, n = self.terms, self.n
        jw = t.task_jacobian * self._sqrt_w[:, None]  # √w_i J_i
        rw = (reference - drift) * self._sqrt_w  # √w_i (ẍ_i* − J̇_i q̇)
        h, g = self._h, self._g
        tm, sel = t.torque_map, t.wrench_select
        np.matmul(tm.T, tm, out=h)
        h *= self._w_tau
        h += self._w_f * (sel.T @ sel)
        h[:n, :n] += jw.T @ jw
        np.matmul(tm.T, t.h_a, out=g)
        g *= self._w_tau
        g[:n] -= jw.T @ rw
        return self.qp.solve(h, g, t.eq, t.eq_rhs, t.ineq, t.lower, t.upper)

    def reset(self) -> None:
        """Forget the warm start."""
        self.qp.reset()

"""The weighted QP-WBC of section V-A (eq. 22, 23, 25): one QP, tasks as weighted costs — a *soft* hierarchy.

Over y = (q̈, F_c) (Γ eliminated, ``terms.py``), subject to eq. 1, J_c q̈ + J̇_c q̇ = 0, eq. 15 and the torque
limits:

    minimise  ½ Σ_i w_i ‖J_i q̈ + J̇_i q̇ − ẍ_i*‖²  +  ½ w_f ‖S_f F_c‖²  +  ½ w_Γ ‖Γ(y)‖²  +  ½ w_q̈ ‖q̈‖²

solved over z with y = y₀ + Z z (``terms.py``: both equalities eliminated), with w_i the task weights of the
weight set (the paper: 10⁹, 10⁶, 10³, 1 for scenario #3, set "qp"), w_f its contact weight (X_2 of eq. 22 =
eq. 11) and w_Γ = :data:`TORQUE_WEIGHT` (X_3 = Γ, Υ_3 the smallest); w_q̈ = :data:`ACCELERATION_WEIGHT` damps
the joint accelerations that no task constrains. A lower task that conflicts with a higher one pulls it: the
optimum trades their weighted errors.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from controller.baselines.base import JointSpaceController
from controller.baselines.dense_qp import DenseQp, Solution
from controller.wbc.step import WholeBodyController

Array = NDArray[np.float64]

#: Largest weight the solver sees [-] (the cost is scaled, same minimiser; cf. ``qp.COST_SCALE_MAX`` = 10⁷).
#: Measured on Table 3's five tasks with priority weights 10¹¹ … 10³: scaled to 10⁷ the cold solve hits the
#: iteration cap (200, and 2000), at 10⁵ it takes 143 iterations and then 0 warm. The price: the dual
#: tolerance (10⁻⁶) over the smallest scaled weight bounds the lowest task's accuracy (~10⁻³ m/s² there).
COST_SCALE_MAX = 1e5
#: w_Γ, the weight of ‖Γ‖² [1/(N·m)²]: it only makes the optimum unique (X_3 of eq. 22, Υ_3 ≪ Υ_2).
TORQUE_WEIGHT = 1e-6
#: w_q̈, the weight of ‖q̈‖² [s⁴/rad²]. Measured on Table 3's one- and two-task sets (no posture task): with
#: only w_Γ to fix the free joints the QP hit proxsuite's iteration cap on every tick (30–75 ms per tick).
ACCELERATION_WEIGHT = 1e-3


class WeightedQpController(JointSpaceController):
    """Soft hierarchy by weights, one dense QP per tick."""

    name = "qp"

    def __init__(
        self, wbc: WholeBodyController, task_weights: Sequence[float], contact_weight: float
    ) -> None:
        super().__init__(wbc)
        terms = self.terms
        s = wbc.settings
        self.qp = DenseQp(terms.n_z, 0, terms.n_in, s.qp_eps_abs, s.qp_max_iter)
        self._a = np.zeros((0, terms.n_z))  # no equality left over z
        self._no_eq = np.zeros(0)
        self._y = np.zeros(terms.n_var)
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
        self._w_qdd = scale * ACCELERATION_WEIGHT

    def solve(self, reference: Array, drift: Array) -> Solution:
        """Eq. 22 as a QP (23) with the Hessian (25), over z (y = y₀ + Z z, the equalities eliminated)."""
        t, n = self.terms, self.n
        basis, y0 = t.basis, t.y0
        zq = basis[:n]
        jw = t.task_jacobian_z * self._sqrt_w[:, None]  # √w_i J_i Z_q̈
        rw = (reference - drift - t.task_offset) * self._sqrt_w  # √w_i (ẍ_i* − J̇_i q̇ − J_i y₀,q̈)
        tz = t.ineq_z[t.n_cc :]  # T Z
        t0 = t.torque_map @ y0 + t.h_a  # Γ at z = 0
        sz = t.wrench_select @ basis
        s0 = t.wrench_select @ y0
        h = jw.T @ jw
        h += self._w_tau * (tz.T @ tz)
        h += self._w_f * (sz.T @ sz)
        h += self._w_qdd * (zq.T @ zq)
        g = -(jw.T @ rw)
        g += self._w_tau * (tz.T @ t0)
        g += self._w_f * (sz.T @ s0)
        g += self._w_qdd * (zq.T @ y0[:n])
        qp = self.qp
        start = (t.project(self._y), self._no_eq, qp.z)  # the last optimum in this tick's coordinates
        sol = qp.solve(h, g, self._a, self._no_eq, t.ineq_z, t.lower_z, t.upper_z, start)
        if sol.ok:
            self._y = t.lift(sol.x)
        return Solution(sol.ok, sol.status, sol.iterations, self._y)

    def reset(self) -> None:
        """Forget the warm start."""
        self.qp.reset()
        self._y = np.zeros(self.terms.n_var)

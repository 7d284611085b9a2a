"""One proxsuite dense QP of a fixed size: allocated once, warm-started, its status always read.

Every matrix of a joint-space baseline changes with q, so each solve updates all of them (without a new
preconditioner, ~0.2 ms saved); a failed solve is retried once cold, on a fresh solver with a preconditioner
for this very problem (as ``controller/wbc/qp.py`` does), and otherwise the last good solution is kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import proxsuite
from numpy.typing import NDArray

Array = NDArray[np.float64]

_SOLVED = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
_CLOSEST = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE
_SOLVED_NAME = _SOLVED.name
_WARM_PREVIOUS = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
_WARM_GIVEN = proxsuite.proxqp.InitialGuess.WARM_START


@dataclass(frozen=True)
class Solution:
    """Outcome of one solve: ``x`` is the new solution if ``ok``, else the last good one."""

    ok: bool
    status: str
    iterations: int
    x: Array


class DenseQp:
    """min ½xᵀHx + gᵀx s.t. Ax = b, l ≤ Cx ≤ u on proxsuite's dense backend."""

    def __init__(self, n: int, n_eq: int, n_in: int, eps_abs: float = 1e-6, max_iter: int = 200) -> None:
        self.n, self.n_eq, self.n_in = n, n_eq, n_in
        self.eps_abs, self.max_iter = eps_abs, max_iter
        self._qp = self._fresh()
        self._initialised = False
        self.x = np.zeros(n)
        self.y = np.zeros(n_eq)  # multipliers of the last good solution
        self.z = np.zeros(n_in)
        #: Solves retried on a fresh solver.
        self.retries = 0

    def _fresh(self) -> proxsuite.proxqp.dense.QP:
        qp = proxsuite.proxqp.dense.QP(self.n, self.n_eq, self.n_in)
        qp.settings.eps_abs = self.eps_abs
        qp.settings.eps_rel = 0.0
        qp.settings.max_iter = self.max_iter
        qp.settings.max_iter_in = self.max_iter
        # a cold solve without a start starts from the equality-constrained optimum, later ones from the
        # previous result
        qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
        return qp

    def solve(
        self,
        h: Array,
        g: Array,
        a: Array,
        b: Array,
        c: Array,
        lo: Array,
        up: Array,
        start: tuple[Array, Array, Array] | None = None,
    ) -> Solution:
        """Update every matrix and solve, warm-started from the previous solution or from ``start``
        = (x, y, z) (primal, equality and inequality multipliers)."""
        qp = self._qp
        if not self._initialised:
            qp.init(h, g, a, b, c, lo, up)
            self._initialised = True
        else:
            qp.update(H=h, g=g, A=a, b=b, C=c, l=lo, u=up, update_preconditioner=False)
        if start is None:
            qp.solve()
        else:
            qp.settings.initial_guess = _WARM_GIVEN
            qp.solve(*start)
        qp.settings.initial_guess = _WARM_PREVIOUS
        info = qp.results.info
        if info.status not in (_SOLVED, _CLOSEST):
            self.retries += 1
            qp = self._qp = self._fresh()
            qp.init(h, g, a, b, c, lo, up)
            qp.solve()
            info = qp.results.info
        status = info.status
        x = qp.results.x
        ok = status in (_SOLVED, _CLOSEST) and math.isfinite(float(x.sum()))
        if ok:
            self.x = x.copy()
            self.y = qp.results.y.copy()
            self.z = qp.results.z.copy()
        return Solution(ok, _SOLVED_NAME if status == _SOLVED else status.name, int(info.iter_ext), self.x)

    def reset(self) -> None:
        """Forget the warm start."""
        self._qp = self._fresh()
        self._initialised = False
        self.x = np.zeros(self.n)
        self.y = np.zeros(self.n_eq)
        self.z = np.zeros(self.n_in)

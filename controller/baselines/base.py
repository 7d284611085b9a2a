"""The tick shared by the joint-space baselines (weighted QP, HQP): same robot, tasks, contacts and limits.

A baseline rides on the proposed controller (``wbc.py``): it uses its RT kinematics (h = b + g, J̇_c q̇), its
``TaskStack`` (ẍ* and J̇_i q̇ per tick) and its torque limits, and returns the same :class:`StepOutput`, so
recorder, summary, figures and the live loop work unchanged. Its "amendment" is what the method gave up of
each task: ‖ẍ_i − ẍ_i*‖ with the achieved ẍ_i = J_i q̈ + J̇_i q̇ in ``xdd_opt``.
"""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from controller.baselines.dense_qp import Solution
from controller.baselines.terms import JointSpaceTerms
from controller.errors import ConfigError
from controller.wbc.step import StepOutput, WholeBodyController
from controller.wbc.tasks import Task, TaskTarget

Array = NDArray[np.float64]


def unsupported(tasks: Sequence[Task]) -> str:
    """Why the joint-space formulation cannot run ``tasks`` (it offers no force tasks and no task
    acceleration limits), or "" if it can."""
    for t in tasks:
        if t.is_force or t.accel_limit is not None:
            what = "force tasks" if t.is_force else "task acceleration limits"
            return f"task {t.name!r}: {what} are only offered by methods proposed, pinv"
    return ""


class JointSpaceController(ABC):
    """A QP-based WBC over y = (q̈, F_c) (``terms.py``); subclasses say how the tasks enter (:meth:`solve`)."""

    #: The method's name (``--method``).
    name: str = ""

    def __init__(self, wbc: WholeBodyController) -> None:
        """Args:
        wbc: the proposed controller whose kinematics, tasks, contacts and torque limits are shared.

        Raises:
            ConfigError: for tasks the joint-space formulation does not offer (force tasks, acceleration
                limits).
        """
        reason = unsupported(wbc.tasks)
        if reason:
            raise ConfigError("<method>", self.name, reason)
        self.wbc = wbc
        self.terms = JointSpaceTerms(wbc.kin_rt.model, wbc.tasks, wbc.contacts)
        self.n = self.terms.n

    def set_weights(self, task_weights: Sequence[float], contact_weight: float) -> None:  # noqa: B027
        """Change the task weights (per task, priority order) and the contact-wrench weight."""

    @abstractmethod
    def solve(self, reference: Array, drift: Array) -> Solution:
        """Solve for y = (q̈, F_c) after ``terms`` were updated.

        Args:
            reference: ẍ* over all task rows (Σd,).
            drift: J̇_i q̇ over all task rows (Σd,).
        """

    @abstractmethod
    def reset(self) -> None:
        """Forget the warm starts."""

    def step(
        self,
        q: Array,
        v: Array,
        targets: Sequence[TaskTarget],
        fallback: Array,
        snapshot_tick: int = -1,
        measured: bool = False,
    ) -> StepOutput:
        """One RT tick.

        Args:
            q, v: the state.
            targets: the task targets of this tick.
            fallback: the torque to apply if this tick's is not finite (the last one applied) (k,) [N·m].
            snapshot_tick: reported as is (the baselines use no snapshot).
            measured: True when ``wbc.measure`` was already called at (q, v).
        """
        start = time.perf_counter_ns()
        wbc = self.wbc
        if not measured:
            wbc.measure(q, v)
        stack = wbc.stack
        reference = stack.evaluate(wbc.kin_rt, targets).copy()
        drift = stack.drift
        contact_drift = wbc.contact_drift()
        shared_ns = time.perf_counter_ns() - start
        terms = self.terms
        terms.update(q, wbc.kin_rt.h, contact_drift, -wbc.torque_limit, wbc.torque_limit)
        sol = self.solve(reference, drift)
        y = sol.x
        torque_raw = terms.torque(y)
        torque = np.minimum(torque_raw, wbc.torque_limit)
        np.maximum(torque, -wbc.torque_limit, out=torque)
        if not math.isfinite(float(torque.sum())):
            torque = fallback.copy()
        achieved = terms.task_jacobian @ y[: self.n] + drift  # ẍ_i = J_i q̈ + J̇_i q̇
        wrench = y[self.n :].copy()
        return StepOutput(
            torque=torque,
            torque_raw=torque_raw,
            qp_ok=sol.ok,
            qp_status=sol.status,
            qp_iterations=sol.iterations,
            reference=reference,
            xdd_opt=achieved,
            amendment=stack.norms(achieved - reference),
            errors=stack.error.copy(),
            contact_wrench=wrench,
            contact_margin=terms.contact_bounds - terms.contact_rows @ wrench,
            snapshot_tick=snapshot_tick,
            rt_ns=time.perf_counter_ns() - start,
            shared_ns=shared_ns,
        )

"""The controller's method, switchable between two ticks: proposed, pinv, qp, hqp (section V).

:class:`MultiMethodController` *is* the proposed controller (``wbc.py``) — same identity for the whole run, so
the RT loop, the recorder and every holder of ``assembly.controller`` keep working — and it hands its ticks to
the active method:

- ``proposed``: the paper's OS-WBC with the task-oriented QP (dynamically consistent J̃);
- ``pinv``: the same tick on snapshots whose J̃ comes from the plain pseudo-inverse (section IV-A-3): only the
  non-RT snapshot changes, so :meth:`snapshot` takes the method (the worker process is told it with each
  posted state, ``nonrt_process.py``);
- ``qp``, ``hqp``: the joint-space baselines of ``controller/baselines`` (they use no snapshot; the
  non-RT side keeps computing the proposed one so that a switch back finds a fresh snapshot). On the native
  backend their C++ ports run (``controller/native/baselines.hpp``, on the native kinematics and tasks); the
  Python classes stay the reference they are tested against (``tests/test_native_baselines.py``).

A switch keeps the targets (the target generator is shared), the warm starts of every QP (each method keeps
its own) and the last applied torque (the fallback for a non-finite tick). Two methods generally command
different torques at the same state (pinv is not dynamically consistent; the baselines distribute the contact
wrench their own way): measured on paper-1, switching hqp → pinv jumped a joint by 40 N·m and pinv →
proposed by 73 N·m in one tick. So the difference between the last torque of the old method and the first of
the new one is faded out linearly over :data:`SWITCH_BLEND_TICKS` ticks.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from controller.baselines import HierarchicalQpController, JointSpaceController, WeightedQpController
from controller.baselines.base import unsupported
from controller.errors import WbcError
from controller.wbc.contacts import PlaneContact
from controller.wbc.dynamics import DynamicsSnapshot
from controller.wbc.step import ControllerSettings, StepOutput, WholeBodyController
from controller.wbc.tasks import Task, TaskTarget

Array = NDArray[np.float64]

#: The controller methods, switchable between two ticks (section V).
METHODS: tuple[str, ...] = ("proposed", "pinv", "qp", "hqp")

#: The joint-space baselines (``controller/baselines``), offered unless the tasks rule them out.
JOINT_SPACE_METHODS: tuple[str, ...] = ("qp", "hqp")

#: Ticks over which a switch fades the torque difference between the old and the new method [ticks] (50 ms).
SWITCH_BLEND_TICKS = 50

#: J̃ resolution of the snapshot each method needs (qp/hqp: the proposed one, for a switch back).
RESOLUTION: dict[str, str] = {
    "proposed": "dynamically_consistent",
    "pinv": "pseudo_inverse",
    "qp": "dynamically_consistent",
    "hqp": "dynamically_consistent",
}


class MethodError(WbcError):
    """An unknown method, or one this task set does not allow; names the methods."""


class MultiMethodController(WholeBodyController):
    """The proposed controller plus the comparison methods, one of them active."""

    def __init__(
        self,
        model: pin.Model,
        tasks: Sequence[Task],
        contacts: Sequence[PlaneContact],
        torque_limit: Array,
        task_weights: Sequence[float],
        contact_weight: float = 1.0,
        settings: ControllerSettings | None = None,
        method: str = "proposed",
        baseline_weights: tuple[Sequence[float], float] | None = None,
    ) -> None:
        """Args as :class:`WholeBodyController`, plus:
        method: the active method at start, one of :data:`METHODS`.
        baseline_weights: (task weights, contact weight) of the qp/hqp baselines (default: the same).
        """
        super().__init__(model, tasks, contacts, torque_limit, task_weights, contact_weight, settings)
        weights, contact = baseline_weights or (task_weights, contact_weight)
        self._unsupported = unsupported(self.tasks)
        #: The joint-space methods these tasks allow (none with force tasks or acceleration limits).
        self.joint_space_methods: tuple[str, ...] = () if self._unsupported else JOINT_SPACE_METHODS
        #: The Python baselines, by name; on the native backend none: its core runs its own
        #: (``native/baselines.hpp``, tested against these in ``tests/test_native_baselines.py``).
        self.baselines: dict[str, JointSpaceController] = {}
        if self.joint_space_methods and self.native is None:
            self.baselines = {
                "qp": WeightedQpController(self, weights, contact),
                "hqp": HierarchicalQpController(self, weights, contact),
            }
        elif self.joint_space_methods and self.native is not None:
            self.native.core.set_baseline_weights([float(w) for w in weights], float(contact))
        self._active: JointSpaceController | None = None
        self._blend_left = 0
        self._blend_from = self._last_torque
        self._blend_offset: Array | None = None
        self.method = "proposed"
        self.set_method(method)

    # ---- the method ---------------------------------------------------------------------------------
    @property
    def methods(self) -> tuple[str, ...]:
        """The methods this controller can switch to."""
        return tuple(m for m in METHODS if m not in JOINT_SPACE_METHODS or m in self.joint_space_methods)

    @property
    def method_index(self) -> int:
        """Index of the active method in :data:`controller.baselines.methods.METHODS`."""
        return METHODS.index(self.method)

    @property
    def uses_snapshot(self) -> bool:
        """Whether the active method reads the dynamics snapshot (qp/hqp do not)."""
        return self.method not in JOINT_SPACE_METHODS

    def set_method(self, name: str) -> None:
        """Make ``name`` the active method from the next tick on (call between two ticks, on the RT thread).

        Raises:
            MethodError: for an unknown method, or qp/hqp on tasks they do not offer.
        """
        if name not in RESOLUTION:
            raise MethodError(f"unknown method {name!r}; methods are: {', '.join(self.methods)}")
        if name in JOINT_SPACE_METHODS and name not in self.joint_space_methods:
            raise MethodError(
                f"method {name!r} is not available here ({self._unsupported}); "
                f"methods are: {', '.join(self.methods)}"
            )
        if name != self.method:
            self._blend_from = self._last_torque.copy()  # the last torque applied by the old method
            self._blend_left = SWITCH_BLEND_TICKS
            self._blend_offset = None
        self._active = self.baselines.get(name)
        if self.native is not None:  # pinv is the proposed QP on pseudo-inverse snapshots
            self.native.core.set_method(name if name in JOINT_SPACE_METHODS else "proposed")
        self.method = name

    # ---- non-RT -------------------------------------------------------------------------------------
    def snapshot(self, q: Array, tick: int = 0, method: str | None = None) -> DynamicsSnapshot:
        """The snapshot for ``method`` (default: the active one) at q (the non-RT thread's work)."""
        return super().snapshot(q, tick, RESOLUTION[method or self.method])

    def snapshot_soon(
        self, q: Array, tick: int = 0, method: str | None = None
    ) -> Callable[[], DynamicsSnapshot]:
        """:meth:`snapshot`, started now and claimed by calling the returned function."""
        return super().snapshot_soon(q, tick, RESOLUTION[method or self.method])

    # ---- RT -----------------------------------------------------------------------------------------
    def prepare(self, snap: DynamicsSnapshot) -> None:
        """Adopt ``snap`` ahead of its tick (only the proposed/pinv QP reads snapshots)."""
        if self.uses_snapshot:
            super().prepare(snap)

    def step(
        self,
        q: Array,
        v: Array,
        targets: Sequence[TaskTarget],
        snap: DynamicsSnapshot,
        measured: bool = False,
    ) -> StepOutput:
        """One RT tick of the active method (blended with the previous one's torque just after a switch)."""
        active = self._active
        fallback = self._last_torque
        if active is None:  # the proposed QP, or the native core, which runs every method itself
            out = super().step(q, v, targets, snap, measured)
        else:
            out = active.step(q, v, targets, fallback, snap.tick, measured)
        if self._blend_left > 0:
            if self._blend_offset is None:
                self._blend_offset = self._blend_from - out.torque
            offset = self._blend_offset
            torque = out.torque + offset * (self._blend_left / (SWITCH_BLEND_TICKS + 1))
            np.clip(torque, -self.torque_limit, self.torque_limit, out=torque)
            self._blend_left -= 1
            out = dataclasses.replace(out, torque=torque)
        self._last_torque = out.torque
        return out

    def reset_solvers(self) -> None:
        """Forget the warm starts of every method, the last torque and a switch's fade (a reset)."""
        super().reset_solvers()
        for baseline in self.baselines.values():
            baseline.reset()
        self._blend_left = 0
        self._blend_offset = None

    def set_weights(self, task_weights: Sequence[float], contact_weight: float) -> None:
        """Change the task and contact weights of every method."""
        super().set_weights(task_weights, contact_weight)
        for baseline in self.baselines.values():
            baseline.set_weights(task_weights, contact_weight)
        if self.native is not None and self.joint_space_methods:
            self.native.core.set_baseline_weights([float(w) for w in task_weights], float(contact_weight))

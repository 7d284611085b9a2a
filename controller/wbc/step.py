"""The controller step: robot state + targets + newest snapshot → joint torques and diagnostics.

No threads and no I/O here (the two-thread structure lives in ``loop.py``). One tick (Fig. 1, RT side):

1. kinematics at (q, q̇): task values, ẋ, J̇ q̇; J̇_c q̇; h = b + g;
2. PD references ẍ* (section IV) and the fresh drifts c_i = J̇_i q̇ − J_i Φ h − J_i J̄_c J̇_c q̇;
3. the task-oriented QP (eq. 9–15), warm-started;
4. Γ (eq. 12) clamped to the torque limits; predicted contact wrench (eq. 13).

Not in the paper, both optional: capture-point limits on the CoM task (``capture.py``) and joint-limit rows on
the joint accelerations (``joint_limits.py``).

The non-RT side is :meth:`WholeBodyController.snapshot` (eq. 2–8, ``dynamics.py``).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from controller.errors import WbcError
from controller.wbc.capture import CaptureRegion, support_region
from controller.wbc.contacts import PlaneContact, stacked_rows
from controller.wbc.dynamics import DynamicsSnapshot, compute_snapshot
from controller.wbc.joint_limits import JointLimits
from controller.wbc.kinematics import Kinematics
from controller.wbc.linalg import Decomposition
from controller.wbc.native import BACKENDS, QP_STATUS_NAMES, NativeBackend
from controller.wbc.qp import TaskOrientedQp
from controller.wbc.tasks import COM_KINDS, Task, TaskStack, TaskTarget

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ControllerSettings:
    """Numerical settings of the controller (see ``[controller]`` in docs/scenarios.md)."""

    decomposition: Decomposition = "cod"
    resolution: str = "dynamically_consistent"
    wrench_cost: str = "resulting"
    wrench_scale: str = "uniform"  # W of the contact cost: contacts.WRENCH_SCALES
    qp_eps_abs: float = 1e-6
    qp_max_iter: int = 200
    capture_gain: float = 0.0  # [1/s] γ of the capture-point limits on the CoM task (capture.py); 0: off
    capture_margin: float = 0.005  # [m] the capture point keeps this far inside the feet's CoP box
    joint_limit_kp: float = 0.0  # [1/s²] k_p of the joint-limit rows (joint_limits.py); 0: off
    joint_limit_kv: float = 20.0  # [1/s] k_v of the joint-limit rows
    joint_limit_margin: float = 0.02  # [rad] the rows stop each joint this far inside its range
    backend: str = "native"  # native.BACKENDS: the native core (C++) or this package (the reference)


@dataclass(frozen=True)
class StepOutput:
    """What one tick produces.

    Attributes:
        torque: Γ clamped to the limits (k,) [N·m] — the command to apply.
        torque_raw: Γ(ρ) before clamping (k,) [N·m].
        qp_ok, qp_status, qp_iterations: solver outcome (on failure the previous ρ is reused).
        reference: ẍ* (or F*) over all task rows (Σd,).
        xdd_opt: ẍ^opt over all task rows (Σd,).
        amendment: ‖ẍ_i^opt − ẍ_i*‖ per task.
        errors: x_d − x over all task rows (Σd,); task i's rows are ``task_slices[i]``.
        contact_wrench: predicted F_c (c,) in the contact frames [N, N·m].
        contact_margin: d − C F_c for each row of eq. 15 (11 per contact; ≥ 0 means satisfied).
        snapshot_tick: tick of the snapshot used.
        rt_ns: compute time of this tick [ns].
        shared_ns: of ``rt_ns``, the part every method needs: kinematics at (q, q̇), the task references
            and J̇_c q̇ [ns] (``bench``'s Table 3 splits each method's time at it).
    """

    torque: Array
    torque_raw: Array
    qp_ok: bool
    qp_status: str
    qp_iterations: int
    reference: Array
    xdd_opt: Array
    amendment: Array
    errors: Array
    contact_wrench: Array
    contact_margin: Array
    snapshot_tick: int
    rt_ns: int
    shared_ns: int = 0


class WholeBodyController:
    """The paper's OS-WBC with the task-oriented QP, for one fixed set of tasks and contacts."""

    def __init__(
        self,
        model: pin.Model,
        tasks: Sequence[Task],
        contacts: Sequence[PlaneContact],
        torque_limit: Array,
        task_weights: Sequence[float],
        contact_weight: float = 1.0,
        settings: ControllerSettings | None = None,
    ) -> None:
        """Args:
        model: the Pinocchio model.
        tasks: tasks in priority order (priority 1 first).
        contacts: active plane contacts.
        torque_limit: symmetric limits |Γ| ≤ torque_limit (k,) [N·m].
        task_weights: h_i per task (H_i = h_i I).
        contact_weight: h_{m+1} (H_{m+1} = h_{m+1} I).
        settings: numerical settings.
        """
        self.settings = settings or ControllerSettings()
        self.tasks = tuple(sorted(tasks, key=lambda t: t.priority))
        self.contacts = tuple(contacts)
        self.kin_rt = Kinematics(model)
        self.kin_nonrt = Kinematics(model)
        self.torque_limit = np.asarray(torque_limit, dtype=float)
        self._neg_limit = -self.torque_limit
        self.stack = TaskStack(self.tasks)
        self._capture_rows = self._capture_rows_of(self.settings.capture_gain)
        self._capture: CaptureRegion | None = None
        s = self.settings
        #: The joint-limit rows' ranges and damper (None: off), on the actuated joints (q[7:], v[6:]).
        self.joint_limits = (
            JointLimits(
                model.lowerPositionLimit[7:].copy(), model.upperPositionLimit[7:].copy(),
                s.joint_limit_kp, s.joint_limit_kv, s.joint_limit_margin,
            )
            if s.joint_limit_kp > 0.0
            else None
        )  # fmt: skip
        self.qp = TaskOrientedQp(
            self.tasks,
            self.contacts,
            -self.torque_limit,
            self.torque_limit,
            wrench_cost=self.settings.wrench_cost,
            wrench_scale=self.settings.wrench_scale,
            eps_abs=self.settings.qp_eps_abs,
            max_iter=self.settings.qp_max_iter,
            bounded_rows=self._capture_rows,
            joint_rows=self.joint_limits is not None,
        )
        self.qp.set_weights(task_weights, contact_weight)
        self._cc, self._dc = stacked_rows(self.contacts)
        self.task_slices = self.stack.slices
        self._last_torque = np.zeros(self.torque_limit.size)
        if self.settings.backend not in BACKENDS:
            raise WbcError(f"unknown backend {self.settings.backend!r}; backends are: {', '.join(BACKENDS)}")
        #: The native core running the snapshot and the step (backend "native"), or None (this package's).
        self.native: NativeBackend | None = None
        if self.settings.backend == "native":
            self.native = NativeBackend(
                model,
                self.tasks,
                self.contacts,
                self.torque_limit,
                task_weights,
                contact_weight,
                self.settings,
            )
        self._native_stepped = False  # the last tick ran on the native core (its kinematics are current)

    def _capture_rows_of(self, gain: float) -> tuple[int, ...]:
        """Stacked rows of the CoM task's x and y (the capture-point limits act on them), if enabled."""
        if gain <= 0.0:
            return ()
        for task, rows in zip(self.tasks, self.stack.slices, strict=True):
            if task.kind in COM_KINDS and task.amend:
                selected = [rows.start + i for i, r in enumerate(task.rows) if r in (0, 1)]
                if len(selected) == 2:
                    return tuple(selected)
        raise WbcError("capture_gain > 0 needs an amendable CoM task controlling x and y")

    @property
    def joint_relaxations(self) -> int:
        """Ticks solved with the joint-limit rows let go (``TaskOrientedQp.solve``): they could not be met
        together with the contacts and the torque limits."""
        if self.native is not None:
            return int(self.native.core.qp_joint_relaxations)
        return self.qp.joint_relaxations

    # ---- configuration (applied between ticks) ----------------------------------------------------
    def set_weights(self, task_weights: Sequence[float], contact_weight: float) -> None:
        """Change H_i and H_{m+1}."""
        self.qp.set_weights(task_weights, contact_weight)
        if self.native is not None:
            self.native.core.set_weights([float(h) for h in task_weights], float(contact_weight))

    def set_torque_limit(self, torque_limit: Array) -> None:
        """Change the symmetric torque limits [N·m] (k,)."""
        self.torque_limit = np.asarray(torque_limit, dtype=float)
        self._neg_limit = -self.torque_limit
        self.qp.set_torque_limits(-self.torque_limit, self.torque_limit)
        if self.native is not None:
            self.native.core.set_torque_limit(self.torque_limit)

    def set_gains(self, index: int, kp: float | None = None, kv: float | None = None) -> None:
        """Change k_p [1/s²] and/or k_v [1/s] of task ``index`` (None keeps a gain)."""
        self.stack.set_gains(index, kp, kv)
        if self.native is not None:
            self.native.core.set_gains(index, math.nan if kp is None else kp, math.nan if kv is None else kv)

    def renew_solver(self) -> None:
        """The next :meth:`step` solves on a fresh QP solver (``TaskOrientedQp.renew``), the last solution
        kept as its fallback."""
        self.qp.renew()
        if self.native is not None:
            self.native.core.renew()

    def reset_solvers(self) -> None:
        """Forget every warm start and the last applied torque (a reset of the robot)."""
        self.qp.reset()
        self._last_torque = np.zeros(self.torque_limit.size)
        if self.native is not None:
            self.native.core.reset()

    # ---- non-RT ---------------------------------------------------------------------------------------
    def snapshot(self, q: Array, tick: int = 0, resolution: str | None = None) -> DynamicsSnapshot:
        """The contact-constrained dynamics parameters at q with the QP's weight-independent matrices
        (``qp_terms.py``): the non-RT thread's work. ``resolution`` overrides the settings' (pinv)."""
        if self.native is not None:
            return self.native.snapshot(q, tick, resolution or self.settings.resolution, self.task_slices)
        return self.reference_snapshot(q, tick, resolution)

    def snapshot_soon(
        self, q: Array, tick: int = 0, resolution: str | None = None
    ) -> Callable[[], DynamicsSnapshot]:
        """:meth:`snapshot` started now and claimed by calling the returned function: on the native backend
        it runs on the native core's non-RT thread meanwhile (the same function on the same q: the same
        snapshot); on the Python backend it is computed here, before returning."""
        if self.native is not None:
            return self.native.snapshot_soon(
                q, tick, resolution or self.settings.resolution, self.task_slices
            )
        snap = self.reference_snapshot(q, tick, resolution)
        return lambda: snap

    def reference_snapshot(self, q: Array, tick: int = 0, resolution: str | None = None) -> DynamicsSnapshot:
        """The snapshot at q as this package computes it (the Python reference), whatever the backend: a
        native-backend controller's step adopts it (``NativeBackend.handle``), so that tests can compare
        the two backends' RT ticks on one snapshot."""
        s = self.settings
        snap = compute_snapshot(
            self.kin_nonrt, q, self.tasks, self.contacts, tick, s.decomposition, resolution or s.resolution
        )
        start = time.perf_counter_ns()
        terms = self.qp.terms(snap)  # the QP's per-snapshot products, off the RT tick
        spent = time.perf_counter_ns() - start
        return dataclasses.replace(snap, qp_terms=tuple(terms), compute_ns=snap.compute_ns + spent)

    # ---- RT ---------------------------------------------------------------------------------------
    def prepare(self, snap: DynamicsSnapshot) -> None:
        """Adopt ``snap`` into the QP before the tick that uses it, in the RT thread's slack
        (:meth:`TaskOrientedQp.prepare`); the next :meth:`step` with ``snap`` then costs what a tick that
        keeps its snapshot costs."""
        if self.native is not None:
            self.native.core.prepare(self.native.handle(snap))
        else:
            self.qp.prepare(snap)

    def measure(self, q: Array, v: Array) -> None:
        """Update the RT kinematics at (q, q̇): frames, velocities, drifts, h = b + g."""
        self.kin_rt.update_motion(q, v)
        self._native_stepped = False

    def hold_targets(self, q: Array, v: Array) -> list[TaskTarget]:
        """Targets holding every task at its value at (q, q̇)."""
        self.measure(q, v)
        if self._capture_rows and self._capture is None:  # an error here is a start-up error, not one in
            self._capture = self._support()  # the RT loop (a reset returns to the same stance)
        if self.native is not None:  # the native side takes its capture region here too
            self.native.core.hold_targets(q, v, np.empty(self.native.core.target_size))
        self._native_stepped = False
        return self.stack.hold_targets(self.kin_rt)

    def com(self) -> Array:
        """The CoM in world [m] (3,) at the state of the last tick (or :meth:`measure`)."""
        if self._native_stepped and self.native is not None:
            return self.native.core.com()
        return self.kin_rt.com()

    def task_values(self) -> list[Array]:
        """Measured part values of every task at the last tick, task by task, part by part. On the native
        backend always the native core's: this package's task stack only evaluates the tasks in a tick of
        its own (a :meth:`measure` since moves only the kinematics)."""
        if self.native is not None:
            return self.native.values(self.native.core.task_values())
        return self.stack.flat_values()

    def _support(self) -> CaptureRegion:
        """The capture-point region where the robot stands now (after :meth:`measure`)."""
        s = self.settings
        return support_region(self.kin_rt, self.contacts, margin=s.capture_margin, gain=s.capture_gain)

    def contact_drift(self) -> Array:
        """J̇_c q̇ stacked over the contacts (c,), after :meth:`measure`."""
        if not self.contacts:
            return np.zeros(0)
        return np.concatenate([self.kin_rt.contact_drift(c.frame_id) for c in self.contacts])

    def step(
        self,
        q: Array,
        v: Array,
        targets: Sequence[TaskTarget],
        snap: DynamicsSnapshot,
        measured: bool = False,
    ) -> StepOutput:
        """One RT tick; ``measured=True`` when :meth:`measure` was already called at (q, v)."""
        start = time.perf_counter_ns()
        if self.native is not None:
            return self._native_step(q, v, targets, snap, start)
        if not measured:
            self.measure(q, v)
        stack = self.stack
        reference = stack.evaluate(self.kin_rt, targets).copy()
        a_c = self.contact_drift()
        shared_ns = time.perf_counter_ns() - start
        h = self.kin_rt.h
        drift = stack.drift - snap.j_phi @ h - snap.j_jbar_c @ a_c  # c_i, fresh every tick
        lower = upper = None
        if self._capture_rows:
            if self._capture is None:  # never held: the support as the robot stands at this tick
                self._capture = self._support()
            lower, upper = self._capture.bounds(self.kin_rt.com(), self.kin_rt.com_velocity())
        qdd_lower = qdd_upper = None
        if self.joint_limits is not None:
            qdd_lower, qdd_upper = self.joint_limits.acceleration_bounds(q[7:], v[6:])
        result = self.qp.solve(snap, reference, drift, h, a_c, lower, upper, qdd_lower, qdd_upper)
        torque = np.minimum(result.torque, self.torque_limit)  # np.clip costs ~3× more here
        np.maximum(torque, self._neg_limit, out=torque)
        if not math.isfinite(float(torque.sum())):  # a sum is finite iff every entry is
            torque = self._last_torque.copy()
        self._last_torque = torque
        return StepOutput(
            torque=torque,
            torque_raw=result.torque,
            qp_ok=result.ok,
            qp_status=result.status,
            qp_iterations=result.iterations,
            reference=reference,
            xdd_opt=result.xdd_opt,
            amendment=stack.norms(result.xdd_opt - reference),
            errors=stack.error.copy(),
            contact_wrench=result.contact_wrench,
            contact_margin=self._dc - self._cc @ result.contact_wrench,
            snapshot_tick=snap.tick,
            rt_ns=time.perf_counter_ns() - start,
            shared_ns=shared_ns,
        )

    def _native_step(
        self, q: Array, v: Array, targets: Sequence[TaskTarget], snap: DynamicsSnapshot, start: int
    ) -> StepOutput:
        """The tick on the native core: the same numbers, computed in C++ into one buffer."""
        native = self.native
        assert native is not None
        flat = native.pack(targets)
        out = np.empty(native.step_offsets[-1])
        info = native.core.step(q, v, flat, native.handle(snap), False, out)
        native.output = out
        o = native.step_offsets
        torque = out[o[0] : o[1]]
        self._last_torque = torque
        self._native_stepped = True
        return StepOutput(
            torque=torque,
            torque_raw=out[o[1] : o[2]],
            qp_ok=bool(info.qp_ok),
            qp_status=QP_STATUS_NAMES[info.qp_status],
            qp_iterations=int(info.qp_iterations),
            reference=out[o[2] : o[3]],
            xdd_opt=out[o[3] : o[4]],
            amendment=out[o[4] : o[5]],
            errors=out[o[5] : o[6]],
            contact_wrench=out[o[6] : o[7]],
            contact_margin=out[o[7] : o[8]],
            snapshot_tick=int(info.snapshot_tick),
            rt_ns=time.perf_counter_ns() - start,
            shared_ns=int(info.shared_ns),
        )


__all__ = ["ControllerSettings", "StepOutput", "WholeBodyController"]

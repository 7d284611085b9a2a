"""The state message: one numpy structured record per sample, its layout, and the RT-side encoder.

The layout is fixed per controller (tasks and contacts decide it) and described in the config reply
(:meth:`StateLayout.describe`: names, dtypes, shapes, byte offsets, units), so a client in any language reads
a sample with one ``frombuffer``. Conventions (PROTOCOL.md): ``q``/``v`` are MuJoCo's qpos/qvel (base
quaternion w, x, y, z; base linear velocity in world axes), positions in world [m], orientations as unit
quaternions (w, x, y, z) in world, contact wrenches the robot applies on the environment in the contact frame
(f [N], m [N·m] about the frame origin), CoP in the contact frame [m].

:class:`StateEncoder` fills a preallocated record from the per-tick hook's :class:`TickInfo` on the RT thread
(a few tens of µs; ``bench`` in the tests measures it) and returns its bytes.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from controller.bus.live import LiveSettings
from controller.bus.native_state import NativeStatePath
from controller.errors import WbcError
from controller.runtime.loop_options import LoopContext, TickInfo
from controller.scenarios.assembly import Assembly
from controller.wbc.contacts import cop
from controller.wbc.tasks import Task

Array = NDArray[np.float64]

#: proxsuite statuses in the order of the record's ``qp_status`` code (−1: another status).
QP_STATUSES: tuple[str, ...] = (
    "PROXQP_SOLVED",
    "PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE",
    "PROXQP_MAX_ITER_REACHED",
    "PROXQP_PRIMAL_INFEASIBLE",
    "PROXQP_DUAL_INFEASIBLE",
    "PROXQP_NOT_RUN",
)
_STATUS_CODE = {name: i for i, name in enumerate(QP_STATUSES)}
ID_BYTES = 24  # bytes kept of the last command id (UTF-8, NUL-padded)
MEAS_PERIOD_S = 0.01  # [s] the measured contact wrenches are refreshed this often (~40 µs each time)


@dataclass(frozen=True)
class Field:
    """One field of the record: name, numpy dtype, shape, unit (and what it is)."""

    name: str
    dtype: str
    shape: tuple[int, ...]
    unit: str
    doc: str = ""


def value_width(task: Task) -> int:
    """Floats of a task's value: 3 per position, 4 per orientation (w, x, y, z), k for joints."""
    return sum(4 if p.rotational else p.dim for p in task.parts)


def value_unit(task: Task) -> str:
    """Unit text of a task's value, part by part."""
    units = {"com": "m", "position": "m", "orientation": "quat wxyz", "posture": "rad"}
    return " | ".join(
        "quat wxyz" if p.rotational else ("rad" if task.kind == "posture" else "m") for p in task.parts
    ) or units.get(task.kind, "")


def state_fields(asm: Assembly) -> list[Field]:
    """The fields of the state record of an assembled controller, in record order.

    Order: every float64 field first, then the integers, the flags and the id; within the floats the fields
    of all tasks (all contacts) that come from one stacked controller vector are adjacent, so that the
    encoder copies each vector (ẍ*, ẍ_opt, errors, contact wrenches, margins) with one slice assignment.
    """
    robot = asm.robot
    f = Field
    fields = [
        f("t", "f8", (), "s", "simulation time of the sample"),
        f("stamp", "f8", (), "s", "wall-clock time (UNIX epoch) when the sample was encoded"),
        f("rt_ms", "f8", (), "ms", "RT compute time of the controller step"),
        f("nonrt_ms", "f8", (), "ms", "compute time of a snapshot first used on this tick, else NaN"),
        f("lateness_ms", "f8", (), "ms", "start of this tick after its due time"),
        f("contact_weight", "f8", (), "", "h_{m+1} of H_{m+1} = h I"),
        f(
            "meas_t",
            "f8",
            (),
            "s",
            "simulation time of the measured contact wrenches (refreshed at ≤ 100 Hz)",
        ),
        f("rtf", "f8", (), "", "real-time factor over the controller's last status window (~1 s)"),
        f("nonrt_p50_ms", "f8", (), "ms", "median snapshot compute time over that window"),
        f("tick_p99_ms", "f8", (), "ms", "99th percentile of the tick time over that window, waits excluded"),
        f("rt_cpu", "f8", (), "", "CPU time of the RT thread / wall time over that window"),
        f("fell_t", "f8", (), "s", "simulation time of the fall since the last reset (NaN: no fall)"),
        f(
            "q",
            "f8",
            (robot.nq,),
            "m | quat wxyz | rad",
            "MuJoCo qpos: base position, base quaternion, joints",
        ),
        f("v", "f8", (robot.nv,), "m/s | rad/s", "MuJoCo qvel: base linear (world), angular (base), joints"),
        f("com", "f8", (3,), "m", "centre of mass, world"),
        f("tau", "f8", (robot.k,), "N·m", "joint torques Γ applied (clamped to the limits)"),
    ]
    per_task = (
        ("target", "value", "desired value x_d now (base + scripted offsets)"),
        ("goal", "value", "commanded base target (reached by a C² glide)"),
        ("actual", "value", "measured value x"),
        ("error", "dim", "x_d − x on the selected rows [m | rad]"),
        ("ref", "dim", "ẍ* (PD reference) [m/s² | rad/s²]"),
        ("opt", "dim", "ẍ_opt (QP solution) [m/s² | rad/s²]"),
        ("amendment", "", "‖ẍ_opt − ẍ*‖ [m/s² | rad/s²]"),
        ("weight", "", "h_i of H_i = h I"),
        ("kp", "", "proportional gain [1/s²]"),
        ("kv", "", "derivative gain [1/s]"),
    )
    units = {"error": "m | rad", "ref": "m/s² | rad/s²", "opt": "m/s² | rad/s²", "amendment": "m/s² | rad/s²",
             "weight": "", "kp": "1/s²", "kv": "1/s"}  # fmt: skip
    for name, size, doc in per_task:
        for task in asm.tasks:
            shape = (value_width(task),) if size == "value" else (task.dim,) if size == "dim" else ()
            unit = value_unit(task) if size == "value" else units[name]
            fields.append(f(f"task.{task.name}.{name}", "f8", shape, unit, doc))
    per_contact = (
        ("wrench_pred", 6, "N | N·m", "predicted F_c, contact frame, robot on environment"),
        ("wrench_meas", 6, "N | N·m", "measured (MuJoCo) wrench, same convention"),
        ("cop_pred", 2, "m", "CoP of the predicted wrench, contact frame (NaN: not pressing)"),
        ("cop_meas", 2, "m", "CoP of the measured wrench, contact frame (NaN: not pressing)"),
        ("margin", 11, "N | N·m", "d − C F_c per row of eq. 15 (≥ 0: satisfied)"),
    )
    for cname, width, cunit, cdoc in per_contact:
        for contact in asm.contacts:
            fields.append(f(f"contact.{contact.name}.{cname}", "f8", (width,), cunit, cdoc))
    fields += [
        f("tick", "i8", (), "tick", "tick index k"),
        f("late_ticks", "i8", (), "ticks", "ticks that ended after their period, since start"),
        f("commands_applied", "i8", (), "", "commands applied since start"),
        f("rejected", "i8", (), "", "commands rejected since start"),
        f("method", "i4", (), "", "index into the config's methods"),
        f("qp_status", "i4", (), "", "index into the config's qp_statuses (−1: other)"),
        f("qp_iterations", "i4", (), "", "proxsuite iterations"),
        f("age_ticks", "i4", (), "ticks", "age of the dynamics snapshot used"),
        f(
            "slowdown",
            "i4",
            (),
            "",
            "why that window ran slower than real time: index into the config's "
            "runtime.slowdown_causes (0: it did not)",
        ),
        f("fall_cause", "i4", (), "", "index into the config's runtime.fall_causes (−1: no fall)"),
        f("paused", "u1", (), "", "1 while the simulation is paused"),
        f("scenario_running", "u1", (), "", "1 while scripted motions are running"),
        f("qp_ok", "u1", (), "", "1 if the QP was solved on this tick"),
        f("last_command_id", f"S{ID_BYTES}", (), "", "id of the last applied command (UTF-8, NUL-padded)"),
    ]
    return fields


class StateLayout:
    """The numpy dtype of the record (C-aligned) and its description for the config reply."""

    def __init__(self, fields: list[Field]) -> None:
        self.fields = tuple(fields)
        self.dtype = np.dtype([(fd.name, fd.dtype, fd.shape) for fd in fields], align=True)

    def offset(self, name: str) -> int:
        """Byte offset of a field."""
        return int(self.dtype.fields[name][1])  # type: ignore[index]

    def span(self, first: str, last: str, itemsize: int = 8) -> slice:
        """Item slice (in ``itemsize`` units) from the start of ``first`` to the end of ``last``."""
        end = self.offset(last) + self.dtype.fields[last][0].itemsize  # type: ignore[index]
        return slice(self.offset(first) // itemsize, end // itemsize)

    def describe(self) -> dict[str, Any]:
        """``{"itemsize", "byteorder", "fields": [{"name", "dtype", "shape", "offset", "unit", "doc"}]}``."""
        out = []
        for fd in self.fields:
            sub, offset = self.dtype.fields[fd.name][:2]  # type: ignore[index]
            base = sub.base if sub.shape else sub
            out.append(
                {
                    "name": fd.name,
                    "dtype": base.str,
                    "shape": list(fd.shape),
                    "offset": int(offset),
                    "unit": fd.unit,
                    "doc": fd.doc,
                }
            )
        return {"itemsize": self.dtype.itemsize, "byteorder": "little", "fields": out}


def scalar_fields(layout: StateLayout) -> tuple[str, ...]:
    """The record's top-level float64 scalars (``t``, ``stamp``, ``rt_ms``, …), in record order: the encoder
    hands their values in one tuple (:meth:`StateEncoder.scalars`)."""
    return tuple(f.name for f in layout.fields if f.dtype == "f8" and not f.shape and "." not in f.name)


def int_fields(layout: StateLayout) -> tuple[str, ...]:
    """The record's integer and flag fields (``tick`` … ``qp_ok``), in record order: the encoder hands their
    values in one tuple (:meth:`StateEncoder.ints`)."""
    return tuple(f.name for f in layout.fields if f.dtype in ("i8", "i4", "u1"))


class StateEncoder:
    """Fills one preallocated record per sample on the RT thread.

    With the native backend (``asm.controller.native``) one call to the native core's encoder
    (``controller/native/state_encoder.cpp``, :mod:`controller.bus.native_state`) writes the whole record from
    the tick's output buffer, the packed targets and the controller's RT state (q, q̇, CoM, task values,
    gains); Python hands it the scalars and integers (:meth:`scalars`, :meth:`ints`) and the goals when they
    change, and has it read the measured wrenches from MuJoCo's data when they are due. A tick that the
    native step did not produce (a baseline method's, a blend after a method switch) and the python backend
    take the Python path, which writes the same bytes (tests/test_native_state_encoder.py):

    Every float64 field is written by one ``np.concatenate`` of the tick's arrays, in record order (see
    :func:`state_fields`), into a float64 view of the record; the integers, flags and id follow as slice
    stores. Rotations become quaternions with MuJoCo's ``mju_mat2Quat``, written straight into their place in
    the record after the concatenation (which copies a placeholder there); a target or goal rotation that is
    the same object as at the last sample reuses its quaternion. The CoPs go into a preallocated block
    (:func:`~controller.wbc.contacts.cop` with ``out``).

    A new top-level scalar or integer field is its :class:`Field` in :func:`state_fields` (the float scalars
    first, before ``q``; the integers grouped by width as they are) and its value in :meth:`scalars` or
    :meth:`ints`, in record order: neither path needs more.
    """

    def __init__(
        self, asm: Assembly, layout: StateLayout, live: LiveSettings, use_native: bool | None = None
    ) -> None:
        """Args:
        asm: The assembled controller whose ticks are encoded.
        layout: Its record layout (:func:`state_fields`).
        live: The live settings the bus changes (weights, method, counters, the last command id).
        use_native: Encode the native step's ticks natively (default: when the controller has the native
            backend); False: always the Python path (the reference the tests compare with).
        """
        self.asm = asm
        self.layout = layout
        self.live = live
        self.rejected = 0  # validation rejections counted by the bus thread (an int assignment)
        self.buffer = np.zeros(layout.dtype.itemsize, dtype=np.uint8)
        self.record = self.buffer.view(layout.dtype).reshape(())
        scalars, ints = scalar_fields(layout), int_fields(layout)
        for i, name in enumerate(scalars):  # the Python path writes them as the concatenation's first block
            assert layout.offset(name) == 8 * i, "the float scalars must be the record's first fields"
        widths = [layout.dtype.fields[n][0].itemsize for n in ints]  # type: ignore[index]
        assert widths == sorted(widths, reverse=True), "integers must be grouped by width: i8, i4, u1"
        n8, n4 = widths.count(8), widths.count(4)
        self._int_groups = (slice(0, n8), slice(n8, n8 + n4), slice(n8 + n4, len(ints)))
        first = layout.offset(ints[0])
        self._f = self.buffer[:first].view(np.float64)
        self._i8 = self.buffer[first : first + 8 * n8].view(np.int64)
        self._i4 = self.buffer[first + 8 * n8 : first + 8 * n8 + 4 * n4].view(np.int32)
        self._u1 = self.buffer[first + 8 * n8 + 4 * n4 : layout.offset("last_command_id")]
        self._id = layout.offset("last_command_id")
        self._stamp = layout.offset("stamp") // 8
        q0, v0 = layout.offset("q") // 8, layout.offset("v") // 8
        self._base_quat = self._f[q0 + 3 : q0 + 7]
        self._base_vel = self._f[v0 : v0 + 3]
        self._scalars = np.zeros(len(scalars))  # the values of scalar_fields
        self._meas_t = -math.inf  # [s] sim time of the last measured wrenches (the refresh timer)
        self._meas_at = 0.0  # [s] ... as the record reports it (0 until the first measurement)
        self._frames = [c.frame for c in asm.contacts]
        self._first_rows = np.asarray([s.start for s in asm.controller.task_slices], dtype=np.intp)
        self._kp = np.zeros(len(asm.tasks))
        self._kv = np.zeros(len(asm.tasks))
        n = len(asm.contacts)
        self._both = np.zeros(12 * n)  # predicted then measured wrenches, for the CoPs
        self._measured = self._both[6 * n :]  # the measured wrenches (both paths refresh them here)
        self._xy = np.zeros((2 * n, 2))  # their CoPs (x, y)
        # one slot per (value source, task, part) in record order: targets, goals, actual values
        self._rotational: list[bool] = []
        self._cacheable: list[bool] = []
        self._quat_view: list[Array] = []  # where a rotational slot's quaternion goes in the record
        for source, cacheable in (("target", True), ("goal", True), ("actual", False)):
            for task in asm.tasks:
                at = layout.offset(f"task.{task.name}.{source}") // 8
                for part in task.parts:
                    width = 4 if part.rotational else part.dim
                    self._rotational.append(part.rotational)
                    self._cacheable.append(cacheable and part.rotational)
                    self._quat_view.append(self._f[at : at + width])
                    at += width
        self._cached: list[object] = [None] * len(self._rotational)  # the rotation last converted per slot
        self._cached_quat = [np.zeros(4) for _ in self._rotational]
        self._placeholder = np.zeros(4)
        total = sum(fd.dtype == "f8" and int(np.prod(fd.shape)) for fd in layout.fields)
        assert total == self._f.size, "float fields must come first and be contiguous"
        native = getattr(asm.controller, "native", None)
        if use_native is None:
            use_native = native is not None
        self._native: NativeStatePath | None = None
        if use_native:
            if native is None:
                raise WbcError("the native state encoder needs a controller with the native backend")
            self._native = NativeStatePath(asm, layout, native, scalars, ints, ID_BYTES, self.buffer)

    def scalars(self, ctx: LoopContext, info: TickInfo, stamp: float) -> tuple[float, ...]:
        """The values of the record's top-level float scalars, in record order (:func:`scalar_fields`)."""
        live, status, fall = self.live, ctx.status, ctx.fall.fallen
        nan = math.nan
        return (
            info.state.t,  # t
            stamp,  # stamp
            info.output.rt_ns * 1e-6,  # rt_ms
            info.nonrt_ms,  # nonrt_ms
            info.lateness_ns * 1e-6,  # lateness_ms
            live.contact_weight,  # contact_weight
            self._meas_at,  # meas_t
            nan if status is None else status.window_rtf,  # rtf
            nan if status is None else status.nonrt_p50_ms,  # nonrt_p50_ms
            nan if status is None else status.tick_p99_ms,  # tick_p99_ms
            nan if status is None else status.rt_cpu_share,  # rt_cpu
            nan if fall is None else fall.t,  # fell_t
        )

    def ints(self, ctx: LoopContext, info: TickInfo) -> tuple[int, ...]:
        """The values of the record's integer and flag fields, in record order (:func:`int_fields`)."""
        live, out = self.live, info.output
        return (
            info.tick,  # tick
            ctx.late_ticks,  # late_ticks
            live.commands_applied,  # commands_applied
            live.refused + self.rejected,  # rejected
            live.method_index,  # method
            _STATUS_CODE.get(out.qp_status, -1),  # qp_status
            out.qp_iterations,  # qp_iterations
            info.age_ticks,  # age_ticks
            0 if ctx.status is None else ctx.status.slowdown,  # slowdown
            -1 if ctx.fall.fallen is None else ctx.fall.fallen.code,  # fall_cause
            ctx.paused,  # paused
            self.asm.targets.motions_running(info.state.t),  # scenario_running
            out.qp_ok,  # qp_ok
        )

    def _measurement_due(self, t: float) -> bool:
        """Whether the measured wrenches are :data:`MEAS_PERIOD_S` old at sim time t [s] (then read them: at
        most 100 times a second)."""
        return bool(self._frames) and not 0.0 <= t - self._meas_t < MEAS_PERIOD_S

    def encode(self, ctx: LoopContext, info: TickInfo) -> bytes:
        """Fill the record from this tick and return its bytes (the sample to publish)."""
        path = self._native
        # NativeStatePath.owns and _measurement_due inline: a call costs ~1 µs on the RT thread's cold caches
        output = None if path is None else path.native.output
        if output is None or info.output.torque.base is not output:
            return self._encode_python(ctx, info)
        assert path is not None
        t = info.state.t
        if self._frames and not 0.0 <= t - self._meas_t < MEAS_PERIOD_S:  # ~4 µs, at most 100 times a second
            path.measure(ctx.sim, self._measured)
            self._meas_t = self._meas_at = t
        return path.encode(self, ctx, info, self._measured if path.measured_stale else None)

    def _encode_python(self, ctx: LoopContext, info: TickInfo) -> bytes:
        """The Python path of :meth:`encode`."""
        asm, live, out, state = self.asm, self.live, info.output, info.state
        ctl, gen = asm.controller, asm.targets
        if self._measurement_due(state.t):  # ~25–50 µs
            self._measured[:] = ctx.sim.stacked_wrenches(self._frames)
            self._meas_t = self._meas_at = state.t
            if self._native is not None:
                self._native.measured_stale = True  # the native path hands these over next time
        sc = self._scalars
        sc[:] = self.scalars(ctx, info, 0.0)
        parts: list[Any] = [sc, state.q, state.v, ctl.com(), out.torque]
        targets, stack = info.targets, ctl.stack
        values = [v for t in targets for v in t.values]
        values += [v for i in range(len(targets)) for v in gen.goal(i)]
        values += ctl.task_values()
        rotational, cacheable, cached, cached_quat = (
            self._rotational,
            self._cacheable,
            self._cached,
            self._cached_quat,
        )
        pending: list[tuple[int, Array]] = []
        placeholder = self._placeholder
        for j, value in enumerate(values):
            if not rotational[j]:
                parts.append(value)
            elif cached[j] is value:
                parts.append(cached_quat[j])
            else:
                parts.append(placeholder)
                pending.append((j, value))
        parts += [out.errors, out.reference, out.xdd_opt, out.amendment, live.task_weights]
        parts += [
            stack.kp.take(self._first_rows, out=self._kp),
            stack.kv.take(self._first_rows, out=self._kv),
        ]
        if self._frames:
            both, n6 = self._both, out.contact_wrench.size
            both[:n6] = out.contact_wrench
            cop(both.reshape(-1, 6), out=self._xy)  # the predicted contacts, then the measured ones
            parts += [both, self._xy.ravel(), out.contact_margin]
        f = self._f
        np.concatenate(parts, out=f)
        for j, value in pending:
            quat = self._quat_view[j]
            mujoco.mju_mat2Quat(quat, np.ascontiguousarray(value).reshape(9))
            if cacheable[j]:
                cached[j] = value
                cached_quat[j][:] = quat
        quat = self._base_quat
        quat[0] = state.q[6]  # Pinocchio base quaternion x, y, z, w → MuJoCo w, x, y, z
        quat[1:] = state.q[3:6]
        mujoco.mju_rotVecQuat(self._base_vel, state.v[0:3], quat)  # base linear velocity → world axes
        ints, (g8, g4, g1) = self.ints(ctx, info), self._int_groups
        self._i8[:] = ints[g8]
        self._i4[:] = ints[g4]
        self._u1[:] = ints[g1]
        ident = live.last_id[:ID_BYTES]
        buffer = self.buffer
        buffer[self._id : self._id + ID_BYTES] = 0
        if ident:
            buffer[self._id : self._id + len(ident)] = np.frombuffer(ident, dtype=np.uint8)
        f[self._stamp] = time.time()
        return buffer.tobytes()


def decode(layout_or_dtype: np.dtype, payload: bytes) -> np.void:
    """One record from a sample's bytes (a read-only view)."""
    return np.frombuffer(payload, dtype=layout_or_dtype, count=1)[0]


def dtype_from_layout(layout: dict[str, Any]) -> np.dtype:
    """The record dtype described by a config reply's ``state_layout`` (what clients do)."""
    fields = layout["fields"]
    return np.dtype(
        {
            "names": [f["name"] for f in fields],
            "formats": [(f["dtype"], tuple(f["shape"])) if f["shape"] else f["dtype"] for f in fields],
            "offsets": [f["offset"] for f in fields],
            "itemsize": layout["itemsize"],
        }
    )


def finite_or_none(x: float) -> float | None:
    """JSON-friendly float (None for NaN/inf)."""
    return x if math.isfinite(x) else None

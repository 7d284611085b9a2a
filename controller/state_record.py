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

from controller.assembly import Assembly
from controller.contacts import cop
from controller.live import LiveSettings
from controller.loop_options import LoopContext, TickInfo
from controller.tasks import Task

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


class StateEncoder:
    """Fills one preallocated record per sample on the RT thread.

    The record's bytes are viewed as float64 and int views; each stacked controller vector lands in its
    record span with one slice assignment (see :func:`state_fields` for the order that makes this work).
    """

    def __init__(self, asm: Assembly, layout: StateLayout, live: LiveSettings) -> None:
        self.asm = asm
        self.layout = layout
        self.live = live
        self.rejected = 0  # validation rejections counted by the bus thread (an int assignment)
        self.buffer = np.zeros(layout.dtype.itemsize, dtype=np.uint8)
        self.record = self.buffer.view(layout.dtype).reshape(())
        n8 = layout.offset("tick") // 8
        self._f = self.buffer[: n8 * 8].view(np.float64)
        lay, tasks, contacts = layout, asm.tasks, asm.contacts
        self._i8 = self.buffer[layout.offset("tick") : layout.offset("method")].view(np.int64)
        self._i4 = self.buffer[layout.offset("method") : layout.offset("paused")].view(np.int32)
        self._u1 = self.buffer[layout.offset("paused") : layout.offset("last_command_id")]
        self._id = layout.offset("last_command_id")
        scalars = ("t", "stamp", "rt_ms", "nonrt_ms", "lateness_ms", "contact_weight")
        self._scalar = {name: lay.offset(name) // 8 for name in scalars}
        self._q, self._v = lay.span("q", "q"), lay.span("v", "v")
        self._com, self._tau = lay.span("com", "com"), lay.span("tau", "tau")
        first, last = tasks[0].name, tasks[-1].name

        def block(kind: str) -> slice:
            return lay.span(f"task.{first}.{kind}", f"task.{last}.{kind}")

        self._error, self._ref, self._opt = block("error"), block("ref"), block("opt")
        self._amend, self._weight = block("amendment"), block("weight")
        self._kp, self._kv = block("kp"), block("kv")
        self._values = [
            (i, task, lay.span(f"task.{task.name}.target", f"task.{task.name}.target"),
             lay.span(f"task.{task.name}.actual", f"task.{task.name}.actual"),
             lay.span(f"task.{task.name}.goal", f"task.{task.name}.goal"))
            for i, task in enumerate(tasks)
        ]  # fmt: skip
        self._frames = [c.frame for c in contacts]
        if contacts:
            a, b = contacts[0].name, contacts[-1].name
            self._contact = {
                k: lay.span(f"contact.{a}.{k}", f"contact.{b}.{k}")
                for k in ("wrench_pred", "wrench_meas", "cop_pred", "cop_meas", "margin")
            }
        self._n6 = 6 * len(contacts)
        self._both = np.zeros(2 * self._n6)  # predicted and measured wrenches, stacked for one cop() call
        self._xy = np.zeros((2 * len(contacts), 2))
        self._goal_seen: dict[int, object] = {}
        self._quat = np.empty(4)

    def encode(self, ctx: LoopContext, info: TickInfo) -> bytes:
        """Fill the record from this tick and return its bytes (the sample to publish)."""
        f, sc, asm, live, out = self._f, self._scalar, self.asm, self.live, info.output
        ctl, state = asm.controller, info.state
        q = state.q
        f[sc["t"]] = state.t
        f[sc["rt_ms"]] = out.rt_ns * 1e-6
        f[sc["nonrt_ms"]] = info.nonrt_ms
        f[sc["lateness_ms"]] = info.lateness_ns * 1e-6
        f[sc["contact_weight"]] = live.contact_weight
        qs = f[self._q]
        qs[:] = q
        qs[3:7] = q[[6, 3, 4, 5]]  # Pinocchio xyzw → MuJoCo wxyz
        vs = f[self._v]
        vs[:] = state.v
        mujoco.mju_rotVecQuat(vs[0:3], state.v[0:3], qs[3:7])  # base linear velocity → world axes
        f[self._com] = ctl.kin_rt.com()
        f[self._tau] = out.torque
        f[self._error] = out.errors
        f[self._ref] = out.reference
        f[self._opt] = out.xdd_opt
        f[self._amend] = out.amendment
        f[self._weight] = live.task_weights
        tasks = asm.tasks
        f[self._kp] = [t.kp for t in tasks]
        f[self._kv] = [t.kv for t in tasks]
        gen, stack, targets = asm.targets, ctl.stack, info.targets
        for i, task, target, actual, goal in self._values:
            self._put(task, targets[i].values, f[target])
            self._put(task, stack.values(i), f[actual])
            goal_values = gen.goal(i)
            if self._goal_seen.get(i) is not goal_values:  # goals change rarely: convert once per change
                self._put(task, goal_values, f[goal])
                self._goal_seen[i] = goal_values
        if self._frames:
            c = self._contact
            measured = ctx.sim.contact_wrenches(self._frames)
            meas = np.concatenate([measured[name] for name in self._frames])
            f[c["wrench_pred"]] = out.contact_wrench
            f[c["wrench_meas"]] = meas
            f[c["margin"]] = out.contact_margin
            both = self._both
            both[: self._n6] = out.contact_wrench
            both[self._n6 :] = meas
            x, y = cop(both.reshape(-1, 6))  # predicted contacts, then measured ones
            xy = self._xy
            xy[:, 0], xy[:, 1] = x, y
            n = len(self._frames)
            f[c["cop_pred"]] = xy[:n].ravel()
            f[c["cop_meas"]] = xy[n:].ravel()
        i8, i4, u1 = self._i8, self._i4, self._u1
        i8[0] = info.tick
        i8[1] = ctx.late_ticks
        i8[2] = live.commands_applied
        i8[3] = live.refused + self.rejected
        i4[0] = live.method_index
        i4[1] = _STATUS_CODE.get(out.qp_status, -1)
        i4[2] = out.qp_iterations
        i4[3] = info.age_ticks
        u1[0] = ctx.paused
        u1[1] = gen.motions_running(state.t)
        u1[2] = out.qp_ok
        ident = live.last_id[:ID_BYTES]
        self.buffer[self._id : self._id + ID_BYTES] = 0
        self.buffer[self._id : self._id + len(ident)] = np.frombuffer(ident, dtype=np.uint8)
        f[sc["stamp"]] = time.time()
        return self.buffer.tobytes()

    def _put(self, task: Task, values: tuple[Array, ...], dest: Array) -> None:
        start = 0
        for part, value in zip(task.parts, values, strict=True):
            if part.rotational:
                mujoco.mju_mat2Quat(self._quat, np.ascontiguousarray(value).reshape(9))
                dest[start : start + 4] = self._quat
                start += 4
            else:
                dest[start : start + part.dim] = value
                start += part.dim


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

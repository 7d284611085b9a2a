"""The state record on the native core: the plan of ``controller/native/state_encoder.cpp`` and its call.

:class:`~controller.bus.state_record.StateEncoder` takes this path for the ticks of the native step: the plan
(:func:`state_plan`, the byte offset of every field of :class:`~controller.bus.state_record.StateLayout`) is
made once, and each sample is one call that writes the whole record into the encoder's buffer from the step's
output buffer, the controller's RT state (q and q̇ of the tick, CoM, task values, gains) and the packed
targets, plus what Python hands in: the float scalars (and the task weights), the integers, the last command
id, and, only when they change, the goals; the measured wrenches it reads from MuJoCo's data when they are
due (:meth:`NativeStatePath.measure`).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from controller.errors import WbcError
from controller.wbc.native import NativeBackend, load

if TYPE_CHECKING:
    from controller.bus.state_record import StateEncoder, StateLayout
    from controller.robot.sim import Sim
    from controller.runtime.loop_options import LoopContext, TickInfo
    from controller.scenarios.assembly import Assembly
    from controller.wbc.step import StepOutput

Array = NDArray[np.float64]


def state_plan(
    asm: Assembly, layout: StateLayout, scalars: tuple[str, ...], ints: tuple[str, ...], id_bytes: int
) -> Any:
    """The native ``StatePlan`` of a record layout: byte offsets of every field the encoder writes.

    The scalars it is handed each sample are ``scalars`` (top-level float fields) then every task's weight;
    the integers are ``ints``, each with its width; each contact's site, body and root body in the MuJoCo
    model let it read the measured wrenches from MuJoCo's data.

    Raises:
        WbcError: For a contact frame that is not a site of the robot's MuJoCo model.
    """
    off = layout.offset
    plan = load().StatePlan()
    plan.itemsize = layout.dtype.itemsize
    plan.scalars = [off(n) for n in scalars] + [off(f"task.{t.name}.weight") for t in asm.tasks]
    plan.ints = [off(n) for n in ints]
    plan.int_sizes = [layout.dtype.fields[n][0].itemsize for n in ints]  # type: ignore[index]
    plan.q, plan.v, plan.com, plan.tau = off("q"), off("v"), off("com"), off("tau")
    for name in ("target", "goal", "actual", "error", "ref", "opt", "amendment", "kp", "kv"):
        setattr(plan, name, [off(f"task.{t.name}.{name}") for t in asm.tasks])
    for name in ("wrench_pred", "wrench_meas", "cop_pred", "cop_meas", "margin"):
        setattr(plan, name, [off(f"contact.{c.name}.{name}") for c in asm.contacts])
    plan.last_command_id = off("last_command_id")
    plan.id_size = id_bytes
    model = asm.robot.mj_model  # the sim's model is a copy of it (the same ids)
    sites = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, c.frame) for c in asm.contacts]
    missing = [c.frame for c, s in zip(asm.contacts, sites, strict=True) if s < 0]
    if missing:
        raise WbcError(f"contact frame {missing[0]!r} is not a site of the MuJoCo model")
    plan.sites = sites
    plan.bodies = [int(model.site_bodyid[s]) for s in sites]
    plan.roots = [int(model.body_rootid[b]) for b in plan.bodies]
    return plan


class NativeStatePath:
    """The native encoder of one assembly's record, and the goals it was handed last."""

    def __init__(
        self,
        asm: Assembly,
        layout: StateLayout,
        native: NativeBackend,
        scalars: tuple[str, ...],
        ints: tuple[str, ...],
        id_bytes: int,
        record: NDArray[np.uint8],
    ) -> None:
        """Args:
        asm: The assembly whose ticks are encoded.
        layout: Its record layout.
        native: Its controller's native backend (the step's buffer, the packed targets, the RT state).
        scalars: The float scalar fields handed each sample (then the task weights), in order.
        ints: The integer fields handed each sample, in order.
        id_bytes: Bytes of the last command id.
        record: The record's buffer (``layout.dtype.itemsize`` bytes), written in place.
        """
        self.native = native
        plan = state_plan(asm, layout, scalars, ints, id_bytes)
        self.core = load().StateEncoder(native.core, plan, native.targets, record)
        self._targets = asm.targets
        #: The measured wrenches the native side holds are older than the encoder's (none yet, or the Python
        #: path refreshed them): the encoder hands them over with the next sample.
        self.measured_stale = True
        # the goals' value slots (as a target's: 3, 9 row-major, k per part), packed when a goal changes
        self._goals = np.zeros(self.core.goal_size)
        self._goal_slots: list[list[Array]] = []
        at = 0
        for task in asm.tasks:
            slots = []
            for part in task.parts:
                size = 9 if part.rotational else part.dim
                slot = self._goals[at : at + size]
                slots.append(slot.reshape(3, 3) if part.rotational else slot)
                at += size
            self._goal_slots.append(slots)
        assert at == self._goals.size, "the goal slots must fill the native encoder's goal vector"
        self._goal_version = -1  # the target generator's goal_version when the goals were packed
        self._bound: tuple[object, object] = (None, None)  # the MuJoCo data the measurements read, their out

    def owns(self, out: StepOutput) -> bool:
        """Whether ``out`` is the native step's last output (its buffer and the RT state are this tick's)."""
        output = self.native.output
        return output is not None and out.torque.base is output

    def measure(self, sim: Sim, out: Array) -> None:
        """Read the measured contact wrenches from MuJoCo's data (``Sim.stacked_wrenches``'s numbers, a few
        µs where that takes ~30): kept for the next records and written into ``out`` (6 per contact). The
        data's arrays and ``out`` are bound once (again for another sim's data or another ``out``)."""
        data = sim.data
        if data is not self._bound[0] or out is not self._bound[1]:
            self.core.bind(data.cfrc_ext, data.subtree_com, data.site_xpos, data.site_xmat, out)
            self._bound = (data, out)
        mujoco.mj_rnePostConstraint(sim.model, data)
        self.core.measure()
        self.measured_stale = False

    def encode(
        self, encoder: StateEncoder, ctx: LoopContext, info: TickInfo, measured: Array | None
    ) -> bytes:
        """Write the record of ``info`` (the native step's last tick) in one native call and return its
        bytes; ``measured``: measured wrenches read by Python (else None: the ones measured or handed last).

        The goals are packed only when the target generator's ``goal_version`` moved, the targets only if
        they are not the sequence the step packed.
        """
        goals = None
        if self._targets.goal_version != self._goal_version:
            self._pack_goals()
            goals = self._goals
        if info.targets is not self.native.packed_targets:
            self.native.pack(info.targets)
        self.measured_stale = False
        return self.core.encode(
            self.native.output,
            measured,
            goals,
            (*encoder.scalars(ctx, info, time.time()), *encoder.live.task_weights),
            encoder.ints(ctx, info),
            encoder.live.last_id,
        )

    def _pack_goals(self) -> None:
        """Every task's goal into the goal vector (as a target's value slots)."""
        gen = self._targets
        self._goal_version = gen.goal_version
        for i, slots in enumerate(self._goal_slots):
            for slot, value in zip(slots, gen.goal(i), strict=True):
                slot[...] = value

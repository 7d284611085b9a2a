"""The state record on the native core: the plan of ``controller/native/state_encoder.cpp`` and its call.

:class:`~controller.bus.state_record.StateEncoder` takes this path for the ticks of the native step: the plan
(:func:`state_plan`, the byte offset of every field of :class:`~controller.bus.state_record.StateLayout`) is
made once, and each sample is one call that writes the whole record into the encoder's buffer from the step's
output buffer, the controller's RT state (CoM, measured task values, gains) and the packed targets, plus what
Python hands in: q, q̇, the float scalars (and the task weights), the integers, the last command id, and,
only when they change, the goals; the measured wrenches it reads from MuJoCo's data when they are due
(:meth:`NativeStatePath.measure`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from operator import is_not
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
    ) -> None:
        self.native = native
        self.core = load().StateEncoder(native.core, state_plan(asm, layout, scalars, ints, id_bytes))
        self._targets = asm.targets
        self._tasks = range(len(asm.tasks))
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
        self._packed: Sequence[object] = [None] * len(asm.tasks)  # the goal tuples the slots hold

    def owns(self, out: StepOutput) -> bool:
        """Whether ``out`` is the native step's last output (its buffer and the RT state are this tick's)."""
        return out.torque.base is self.native.output and self.native.output is not None

    def measure(self, sim: Sim, out: Array) -> None:
        """Read the measured contact wrenches from MuJoCo's data (``Sim.stacked_wrenches``'s numbers, ~4 µs
        where that takes ~30): kept for the next records and written into ``out`` (6 per contact)."""
        data = sim.data
        mujoco.mj_rnePostConstraint(sim.model, data)
        self.core.measure(data.cfrc_ext, data.subtree_com, data.site_xpos, data.site_xmat, out)
        self.measured_stale = False

    def encode(
        self, encoder: StateEncoder, ctx: LoopContext, info: TickInfo, measured: Array | None, record: Any
    ) -> None:
        """Write the record of ``info`` into ``record`` (the encoder's buffer) in one native call;
        ``measured``: measured wrenches read by Python (else None: the ones measured or handed last)."""
        goals = list(map(self._targets.goal, self._tasks))
        packed = None
        if any(map(is_not, goals, self._packed)):  # a new goal (a command, a glide's end): pack them
            for slots, goal in zip(self._goal_slots, goals, strict=True):
                for slot, value in zip(slots, goal, strict=True):
                    slot[...] = value
            self._packed = goals
            packed = self._goals
        state = info.state
        self.measured_stale = False
        self.core.encode(
            self.native.output,
            self.native.pack(info.targets),
            state.q,
            state.v,
            measured,
            packed,
            (*encoder.scalars(ctx, info, time.time()), *encoder.live.task_weights),
            encoder.ints(ctx, info),
            encoder.live.last_id,
            record,
        )

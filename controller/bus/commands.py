"""Validated commands → callables that the RT thread applies at a tick boundary (``loop.commands``).

:meth:`CommandBuilder.build` runs on the bus thread: it does the heavy part (rotation matrices, weight vectors
of a preset) so that the callable only assigns. The callable runs on the RT thread, changes the controller
(targets, H_i, H_{m+1}, gains, method, pause/reset/scenario) and records the outcome in the
:class:`~controller.bus.live.LiveSettings`, whose queue the bus thread turns into events. A callable never
raises:
a command the RT side cannot apply (a method switch the controller does not support, a scenario still running)
is refused with an event and changes nothing.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from controller.bus.live import LiveSettings
from controller.bus.protocol import (
    CONTACTS,
    CommandMessage,
    ControlCommand,
    GainsCommand,
    MethodCommand,
    PresetCommand,
    TargetCommand,
    WeightCommand,
)
from controller.errors import WbcError
from controller.robot.model import rotation_from_wxyz
from controller.runtime.loop_options import Command, LoopContext
from controller.runtime.reset import stand
from controller.scenarios.assembly import Assembly
from controller.scenarios.spec import WeightSet
from controller.wbc.reach import ReachCheck
from controller.wbc.tasks import Task

#: How far inside the joint-limit rows' margin an accepted target's configuration keeps every joint [rad]:
#: room for the motion that gets there. With ``wbc-studio soak`` on scenario #1, 0.05 and 0.15 rad gave the
#: same accepted and refused counts and the same falls on the three seeds tried (docs/contacts.md, hyp. 12).
REACH_MARGIN_RAD = 0.05


class TargetRefused(WbcError):
    """A valid target the robot cannot hold with the other tasks' goals (``reach.py``): refused unapplied."""


class TargetGate:
    """The reach check (``controller/wbc/reach.py``) of commanded targets: the new goal of one task with
    every other checked task's current goal (``TargetGenerator.goal``), from a recent configuration."""

    def __init__(self, asm: Assembly) -> None:
        robot, settings = asm.robot, asm.controller.settings
        margin = REACH_MARGIN_RAD + (settings.joint_limit_margin if settings.joint_limit_kp > 0.0 else 0.0)
        self.asm = asm
        self.check = ReachCheck(robot.pin_model, asm.tasks, asm.contacts, robot.joint_names, margin)
        self._index = {t.name: i for i, t in enumerate(asm.tasks)}
        self._checked = [self._index[t.name] for t in self.check.tasks]

    def refusal(self, q: np.ndarray, msg: TargetCommand) -> str | None:
        """Why the target of ``msg`` cannot be held from configuration q (nq,), or None if it can."""
        index = self._index[msg.task]
        if index not in self._checked:
            return None
        new = target_goal(self.asm.tasks[index], msg)
        goals = []
        for i in self._checked:
            current = self.asm.targets.goal(i)
            goals.append(
                current
                if i != index
                else tuple(c if g is None else g for c, g in zip(current, new, strict=True))
            )
        unreachable = self.check.check(q, goals)
        return None if unreachable is None else unreachable.sentence(msg.task)


def target_goal(task: Task, msg: TargetCommand) -> list[np.ndarray | None]:
    """The goal of :meth:`TargetGenerator.set_goal` for a validated target of ``task``: per part, the position
    (3,) [m], the rotation (3, 3) from the quaternion, or None where the message leaves the part as it is."""
    goal: list[np.ndarray | None] = [None] * len(task.parts)
    for i, part in enumerate(task.parts):
        if part.rotational and msg.orientation is not None:
            goal[i] = rotation_from_wxyz(np.asarray(msg.orientation))
        elif not part.rotational and msg.position is not None and task.kind != "posture":
            goal[i] = np.asarray(msg.position, dtype=float)
    return goal


class CommandBuilder:
    """Turns validated command messages into loop commands for one assembled controller."""

    def __init__(self, asm: Assembly, live: LiveSettings, presets: Mapping[str, WeightSet]) -> None:
        self.asm = asm
        self.live = live
        self.gate = TargetGate(asm)
        self.presets = dict(presets)
        self._index = {t.name: i for i, t in enumerate(asm.tasks)}

    def build(self, msg: CommandMessage) -> Command:
        """The loop command of a validated message (bus thread).

        Raises:
            TargetRefused: For a target the robot cannot hold (checked from the configuration of the
                latest tick, ``LiveSettings.configuration``).
        """
        apply: Callable[[LoopContext], str]
        if isinstance(msg, TargetCommand):
            q = self.live.configuration
            reason = None if q is None else self.gate.refusal(q, msg)
            if reason is not None:
                raise TargetRefused(reason)
            apply = self._target(msg)
        elif isinstance(msg, WeightCommand):
            apply = self._weight(msg)
        elif isinstance(msg, PresetCommand):
            apply = self._preset(msg)
        elif isinstance(msg, GainsCommand):
            apply = self._gains(msg)
        elif isinstance(msg, MethodCommand):
            apply = self._method(msg)
        else:
            apply = self._control(msg)
        live = self.live

        def command(ctx: LoopContext) -> None:
            try:
                message = apply(ctx)
            except WbcError as exc:
                live.refused_command(msg.kind, msg.id, str(exc))
            except Exception as exc:  # never take the loop down for one command
                live.refused_command(msg.kind, msg.id, f"failed: {type(exc).__name__}: {exc}")
            else:
                live.applied(msg.kind, msg.id, message)

        return command

    # ---- the kinds ------------------------------------------------------------------------------------
    def _target(self, msg: TargetCommand) -> Callable[[LoopContext], str]:
        index = self._index[msg.task]
        goal = target_goal(self.asm.tasks[index], msg)

        def apply(ctx: LoopContext) -> str:
            duration = ctx.targets.set_goal(index, goal, ctx.sim.time)
            return f"task {msg.task!r} glides to its new target in {duration:.2f} s"

        return apply

    def _set_weights(self, ctx: LoopContext) -> None:
        ctx.controller.set_weights(self.live.task_weights, self.live.contact_weight)

    def _weight(self, msg: WeightCommand) -> Callable[[LoopContext], str]:
        live = self.live

        def apply(ctx: LoopContext) -> str:
            if msg.task == CONTACTS:
                live.contact_weight = msg.value
            else:
                live.task_weights[self._index[msg.task]] = msg.value
            self._set_weights(ctx)
            what = "H_{m+1}" if msg.task == CONTACTS else f"H of task {msg.task!r}"
            return f"{what} = {msg.value:g}·I"

        return apply

    def _preset(self, msg: PresetCommand) -> Callable[[LoopContext], str]:
        weight_set = self.presets[msg.name]
        weights = [float(weight_set.tasks[t.name]) for t in self.asm.tasks]
        contact = float(weight_set.contact)
        live = self.live

        def apply(ctx: LoopContext) -> str:
            live.task_weights[:] = weights
            live.contact_weight = contact
            self._set_weights(ctx)
            return f"weights {msg.name!r}: {weight_set.description}"

        return apply

    def _gains(self, msg: GainsCommand) -> Callable[[LoopContext], str]:
        index = self._index[msg.task]

        def apply(ctx: LoopContext) -> str:
            ctx.controller.set_gains(index, msg.kp, msg.kv)
            task = ctx.controller.stack.tasks[index]
            return f"task {msg.task!r}: kp = {task.kp:g} 1/s², kv = {task.kv:g} 1/s"

        return apply

    def _method(self, msg: MethodCommand) -> Callable[[LoopContext], str]:
        live = self.live

        def apply(ctx: LoopContext) -> str:
            if msg.name == live.method:
                return f"method {msg.name!r} already runs"
            set_method = getattr(ctx.assembly, "set_method", None)
            if set_method is None:
                raise WbcError(
                    f"switching the method at run time is not available yet; the controller runs "
                    f"{live.method!r}; restart it with --method NAME (methods: {', '.join(live.methods)})"
                )
            set_method(msg.name)
            live.method = msg.name
            return f"method {msg.name!r}"

        return apply

    def _control(self, msg: ControlCommand) -> Callable[[LoopContext], str]:
        action = msg.action

        def apply(ctx: LoopContext) -> str:
            gen, t = ctx.targets, ctx.sim.time
            if action == "pause":
                ctx.paused = True
                return "simulation paused"
            if action == "resume":
                ctx.paused = False
                return "simulation resumed"
            if action == "start_scenario":
                gen.start_motions(t)
                return f"scenario motions start now (t = {t:.3f} s)"
            if action == "stop_scenario":
                gen.stop_motions(t)
                return "scenario stopped: motions under way finish, later ones are dropped"
            return stand(ctx)

        return apply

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


class CommandBuilder:
    """Turns validated command messages into loop commands for one assembled controller."""

    def __init__(self, asm: Assembly, live: LiveSettings, presets: Mapping[str, WeightSet]) -> None:
        self.asm = asm
        self.live = live
        self.presets = dict(presets)
        self._index = {t.name: i for i, t in enumerate(asm.tasks)}

    def build(self, msg: CommandMessage) -> Command:
        """The loop command of a validated message (bus thread)."""
        apply: Callable[[LoopContext], str]
        if isinstance(msg, TargetCommand):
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
        task = self.asm.tasks[index]
        goal: list[np.ndarray | None] = [None] * len(task.parts)
        for i, part in enumerate(task.parts):
            if part.rotational and msg.orientation is not None:
                goal[i] = rotation_from_wxyz(np.asarray(msg.orientation))
            elif not part.rotational and msg.position is not None and task.kind != "posture":
                goal[i] = np.asarray(msg.position, dtype=float)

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

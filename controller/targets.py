"""Desired task trajectories x_d(t), ẋ_d(t), ẍ_d(t): held initial values plus scripted offsets.

A scenario's motions (``trajectory.py``) are offsets on a task's selected rows. Position rows add to the
held position; orientation rows rotate the held orientation about world axes (R_d = exp(δ) R₀); joint
rows add to the held joint angles.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from controller.scenario import MotionSpec
from controller.tasks import Task, TaskTarget
from controller.trajectory import offsets_at

Array = NDArray[np.float64]


class TargetGenerator:
    """Targets of every task at time t (one generator per controller, RT-thread only)."""

    def __init__(self, tasks: Sequence[Task], motions: Sequence[MotionSpec] = ()) -> None:
        self.tasks = tuple(tasks)
        self.motions = tuple(motions)
        self._moving = {m.task for m in self.motions}
        self.base: list[TaskTarget] = []
        self._rest: dict[int, tuple[int, TaskTarget, TaskTarget]] = {}

    def hold(self, targets: Sequence[TaskTarget]) -> None:
        """Hold every task at these targets (its measured values, at start and after a reset)."""
        self.base = list(targets)

    def at(self, t: float) -> list[TaskTarget]:
        """The targets at time t [s] since the scenario started."""
        out = []
        for i, (task, base) in enumerate(zip(self.tasks, self.base, strict=True)):
            if task.name not in self._moving:
                out.append(base)
                continue
            phase = self._phase(task.name, t)
            cached = self._rest.get(i)
            if phase is not None and cached is not None and cached[0] == phase and cached[1] is base:
                out.append(cached[2])  # between motions the offset is constant: reuse the target
                continue
            pos, vel, acc = offsets_at(self.motions, task.name, task.dim, t)
            target = _offset(task, base, pos, vel, acc)
            if phase is not None:
                self._rest[i] = (phase, base, target)
            out.append(target)
        return out

    def _phase(self, task: str, t: float) -> int | None:
        """None while a motion of ``task`` is running, else how many of its motions have ended."""
        ended = 0
        for m in self.motions:
            if m.task != task:
                continue
            if m.start <= t <= m.start + m.duration:
                return None
            ended += t > m.start + m.duration
        return ended


def _offset(task: Task, base: TaskTarget, pos: Array, vel: Array, acc: Array) -> TaskTarget:
    full_pos = np.zeros(task.full_dim)
    full_pos[list(task.rows)] = pos
    full_vel = base.velocity.copy()
    full_vel[list(task.rows)] += vel
    full_acc = base.acceleration.copy()
    full_acc[list(task.rows)] += acc
    values = []
    start = 0
    for part, value in zip(task.parts, base.values, strict=True):
        delta = full_pos[start : start + part.dim]
        start += part.dim
        if part.rotational:
            values.append(pin.exp3(delta) @ value)
        else:
            values.append(value + delta)
    return TaskTarget(tuple(values), full_vel, full_acc, base.force)

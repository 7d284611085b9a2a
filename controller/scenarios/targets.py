"""Desired task trajectories x_d(t), ẋ_d(t), ẍ_d(t): base targets plus scripted offsets.

A scenario's motions (``trajectory.py``) are offsets on a task's selected rows. Position rows add to the
base position; orientation rows rotate the base orientation about world axes (R_d = exp(δ) R₀); joint
rows add to the base joint angles.

The base of a task is its held initial value until a target command gives it a new goal: then it glides
there along a C² quintic (``glide.py``). The scripted motions run from time 0 by default (headless runs);
the interactive controller starts and stops them at any time (:meth:`TargetGenerator.start_motions`,
:meth:`TargetGenerator.stop_motions`). Everything stays continuous up to ẍ_d: a stop lets the motions
already under way finish (every profile ends at rest), a start carries the offsets the finished motions
left (a ramp's +A) into the next run.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from controller.errors import WbcError
from controller.scenarios.glide import Glide, start_glide
from controller.scenarios.spec import MotionSpec
from controller.scenarios.trajectory import offsets_at
from controller.wbc.tasks import Task, TaskTarget

Array = NDArray[np.float64]


class TargetGenerator:
    """Targets of every task at time t (one generator per controller, RT-thread only)."""

    def __init__(self, tasks: Sequence[Task], motions: Sequence[MotionSpec] = ()) -> None:
        self.tasks = tuple(tasks)
        self.motions = tuple(motions)
        self.base: list[TaskTarget] = []
        self._glides: dict[int, Glide] = {}
        self._rest: dict[int, tuple[int, TaskTarget, TaskTarget]] = {}
        self._active = self.motions  # the motions of the current run, timed from _origin
        self._origin = 0.0  # [s] time the current run of the motions started
        self._carried: dict[str, Array] = {}  # offsets left by earlier runs (task → (dim,))
        self._moving = {m.task for m in self.motions}
        #: Counts the changes of any task's :meth:`goal` (a hold, a new goal, a glide's end): readers that
        #: keep the goals (the state encoder) compare it instead of every goal.
        self.goal_version = 0
        self._active_end: tuple[object, float] = ((), -math.inf)  # (a run's motions, when the last one ends)

    def hold(self, targets: Sequence[TaskTarget]) -> None:
        """Hold every task at these targets (its measured values, at start and after a reset)."""
        self.base = list(targets)
        self._glides.clear()
        self._rest.clear()
        self.goal_version += 1

    # ---- commanded goals ---------------------------------------------------------------------------
    def goal(self, index: int) -> tuple[Array, ...]:
        """Part values the base of task ``index`` is at or gliding to (without scripted offsets)."""
        glide = self._glides.get(index)
        return glide.goal if glide is not None else self.base[index].values

    def set_goal(self, index: int, goal: Sequence[Array | None], t: float) -> float:
        """Glide the base of task ``index`` to ``goal`` from time t [s]; return the glide's duration [s].

        Args:
            index: Task index (priority order).
            goal: One entry per part of the task (position (3,) [m], rotation (3, 3)); None keeps that part's
                current goal.
            t: Now [s] (sim time, as passed to :meth:`at`).
        """
        task = self.tasks[index]
        if len(goal) != len(task.parts):
            raise WbcError(f"task {task.name!r} has {len(task.parts)} parts, got {len(goal)} goal values")
        kept = self.goal(index)
        full = [kept[i] if g is None else np.asarray(g, dtype=float) for i, g in enumerate(goal)]
        glide = start_glide(task, self._base_at(index, t), full, t)
        self._glides[index] = glide
        self.goal_version += 1
        return glide.duration_s

    def _base_at(self, index: int, t: float) -> TaskTarget:
        glide = self._glides.get(index)
        if glide is None:
            return self.base[index]
        if glide.done(t):
            self.base[index] = glide.final(self.base[index].force)
            del self._glides[index]
            self.goal_version += 1
            return self.base[index]
        return glide.at(self.tasks[index], t, self.base[index].force)

    # ---- scripted motions --------------------------------------------------------------------------
    def motions_running(self, t: float) -> bool:
        """True while a motion of the current run has not yet ended at time t [s]."""
        if self._active is not self._active_end[0]:  # a new run: its end, once (this runs every sample)
            self._active_end = (
                self._active,
                max((m.start + m.duration for m in self._active), default=-math.inf),
            )
        return t - self._origin < self._active_end[1]

    def start_motions(self, t: float) -> None:
        """Run the scenario's motions again, timed from t [s] (continuous: see the module docstring).

        Raises:
            WbcError: While motions of the previous run are still under way.
        """
        if self.motions_running(t):
            raise WbcError("the scenario's motions are still running; stop them and wait until they end")
        for task in self._moving:  # every motion has ended: its offsets are constant now
            dim = next(k.dim for k in self.tasks if k.name == task)
            pos = offsets_at(self._active, task, dim, t - self._origin)[0]
            self._carried[task] = self._carried.get(task, np.zeros(dim)) + pos
        self._active, self._origin = self.motions, t
        self._rest.clear()

    def stop_motions(self, t: float) -> None:
        """Drop the motions that have not started by t [s]; those under way finish (at rest)."""
        self._active = tuple(m for m in self._active if m.start <= t - self._origin)
        self._rest.clear()

    def clear_motions(self) -> None:
        """No motions and no carried offsets (after a reset to the standing posture)."""
        self._active, self._origin = (), 0.0
        self._carried.clear()
        self._rest.clear()

    # ---- the targets of a tick ---------------------------------------------------------------------
    def at(self, t: float) -> list[TaskTarget]:
        """The targets at time t [s] (sim time)."""
        out = []
        glides = self._glides
        for i, task in enumerate(self.tasks):
            base = self._base_at(i, t) if glides and i in glides else self.base[i]
            if task.name not in self._moving:
                out.append(base)
                continue
            local = t - self._origin
            phase = self._phase(task.name, local)
            cached = self._rest.get(i)
            if phase is not None and cached is not None and cached[0] == phase and cached[1] is base:
                out.append(cached[2])  # between motions the offset is constant: reuse the target
                continue
            pos, vel, acc = offsets_at(self._active, task.name, task.dim, local)
            carried = self._carried.get(task.name)
            if carried is not None:
                pos = pos + carried
            target = _offset(task, base, pos, vel, acc)
            if phase is not None:
                self._rest[i] = (phase, base, target)
            out.append(target)
        return out

    def _phase(self, task: str, t: float) -> int | None:
        """None while a motion of ``task`` is running, else how many of its motions have ended."""
        ended = 0
        for m in self._active:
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

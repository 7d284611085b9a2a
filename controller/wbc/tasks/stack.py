"""All tasks evaluated together on the RT tick, into preallocated stacked vectors.

Per tick the controller needs, over all task rows (Σd): the error x_d − x, ẋ, J̇ q̇ and the PD
reference ẍ* = ẍ_d + k_p e + k_v (ẋ_d − ẋ). Evaluating task by task costs ~10 µs of Python per task.
The stack instead reads each motion block once (a frame's velocity and drift serve all its parts),
concatenates the blocks, the parts' full errors and the targets' ẋ_d, ẍ_d into flat buffers, and picks
the selected rows with one precomputed gather each (``np.take``).
"""

from __future__ import annotations

import itertools
from collections.abc import Hashable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from controller.wbc.kinematics import Kinematics
from controller.wbc.tasks.parts import Part
from controller.wbc.tasks.task import Task, TaskTarget

Array = NDArray[np.float64]


@dataclass(frozen=True)
class _Step:
    part: Part
    task: int  # task index
    part_index: int  # index of the part within its task
    rows: NDArray[np.intp] | None  # selected rows within this part; None for all of them


class TaskStack:
    """Stacked evaluation of tasks (priority order)."""

    def __init__(self, tasks: Sequence[Task]) -> None:
        self.tasks = tuple(tasks)
        plan: list[_Step] = []
        out = 0
        bounds = [0]
        for ti, task in enumerate(self.tasks):
            start = 0
            selected = list(task.rows)
            for pi, part in enumerate(task.parts):
                rows = [r - start for r in selected if start <= r < start + part.dim]
                if rows:
                    every = rows == list(range(part.dim))
                    plan.append(_Step(part, ti, pi, None if every else np.asarray(rows, dtype=np.intp)))
                    out += len(rows)
                start += part.dim
            bounds.append(out)
        self.plan = tuple(plan)
        self.n = out
        self.bounds = np.asarray(bounds, dtype=np.intp)
        self.slices = tuple(slice(int(a), int(b)) for a, b in itertools.pairwise(bounds))
        self.kp = np.concatenate([np.full(t.dim, t.kp) for t in self.tasks]) if self.tasks else np.zeros(0)
        self.kv = np.concatenate([np.full(t.dim, t.kv) for t in self.tasks]) if self.tasks else np.zeros(0)
        self.is_force = (
            np.concatenate([np.full(t.dim, t.is_force) for t in self.tasks])
            if self.tasks
            else np.zeros(0, bool)
        )
        self._has_force = bool(self.is_force.any())
        # gathers: motion blocks (one per distinct key), the parts' full errors, the targets' full rows
        sources: dict[Hashable, tuple[Part, int]] = {}
        motion_index: list[int] = []
        error_index: list[int] = []
        error_at = 0
        for st in self.plan:
            part = st.part
            if part.motion_key not in sources:
                sources[part.motion_key] = (part, sum(p.motion_size for p, _ in sources.values()))
            block_at = sources[part.motion_key][1] + part.motion_row
            picked = range(part.dim) if st.rows is None else st.rows.tolist()
            motion_index.extend(block_at + r for r in picked)
            error_index.extend(error_at + r for r in picked)
            error_at += part.dim
        self._sources = tuple(p for p, _ in sources.values())
        self._motion_index = np.asarray(motion_index, dtype=np.intp)
        self._error_index = np.asarray(error_index, dtype=np.intp)
        self._motion_v = np.zeros(sum(p.motion_size for p in self._sources))
        self._motion_d = np.zeros_like(self._motion_v)
        self._full_error = np.zeros(error_at)
        target_index: list[int] = []
        target_at = 0
        for task in self.tasks:
            target_index.extend(target_at + r for r in task.rows)
            target_at += task.full_dim
        self._target_index = np.asarray(target_index, dtype=np.intp)
        self._full_target = np.zeros(target_at)
        self.error = np.zeros(self.n)
        self.velocity = np.zeros(self.n)
        self.drift = np.zeros(self.n)
        self.reference = np.zeros(self.n)
        self._vel_d = np.zeros(self.n)
        self._acc_d = np.zeros(self.n)
        self._values: list[list[Array]] = [[np.zeros(0)] * len(t.parts) for t in self.tasks]

    def evaluate(self, kin: Kinematics, targets: Sequence[TaskTarget]) -> Array:
        """Fill error, velocity, drift and reference from ``kin`` (after ``update_motion``); return ẍ*."""
        ref = self.reference
        if not self.plan:
            return ref
        blocks = [p.motion(kin) for p in self._sources]
        np.concatenate([b[0] for b in blocks], out=self._motion_v)
        np.concatenate([b[1] for b in blocks], out=self._motion_d)
        vel = self._motion_v.take(self._motion_index, out=self.velocity)
        self._motion_d.take(self._motion_index, out=self.drift)
        values, errors = self._values, []
        for st in self.plan:
            part = st.part
            value = part.value(kin)
            values[st.task][st.part_index] = value
            errors.append(part.error(targets[st.task].values[st.part_index], value))
        np.concatenate(errors, out=self._full_error)
        err = self._full_error.take(self._error_index, out=self.error)
        full, index = self._full_target, self._target_index
        np.concatenate([t.velocity for t in targets], out=full)
        vel_d = full.take(index, out=self._vel_d)
        np.concatenate([t.acceleration for t in targets], out=full)
        acc_d = full.take(index, out=self._acc_d)
        np.multiply(self.kp, err, out=ref)
        ref += acc_d
        vel_d -= vel
        vel_d *= self.kv
        ref += vel_d
        if self._has_force:
            for ti, (task, target) in enumerate(zip(self.tasks, targets, strict=True)):
                if task.is_force and target.force is not None:
                    ref[self.slices[ti]] = target.force
        return ref

    def set_gains(self, index: int, kp: float | None = None, kv: float | None = None) -> None:
        """Change k_p [1/s²] and/or k_v [1/s] of task ``index`` (its rows of ẍ* and the Task itself)."""
        task, rows = self.tasks[index], self.slices[index]
        if kp is not None:
            task.kp = float(kp)
            self.kp[rows] = task.kp
        if kv is not None:
            task.kv = float(kv)
            self.kv[rows] = task.kv

    def flat_values(self) -> list[Array]:
        """Measured part values of every task at the last :meth:`evaluate`, task by task, part by part."""
        return [value for values in self._values for value in values]

    def hold_targets(self, kin: Kinematics) -> list[TaskTarget]:
        """Targets that hold every task at its current value (at rest)."""
        out = []
        for task in self.tasks:
            values = tuple(np.array(p.value(kin), copy=True) for p in task.parts)
            zeros = np.zeros(task.full_dim)
            force = np.zeros(task.dim) if task.is_force else None
            out.append(TaskTarget(values, zeros, zeros.copy(), force))
        return out

    def norms(self, x: Array) -> Array:
        """Per-task Euclidean norms of a stacked vector (Σd,) → (m,)."""
        if self.n == 0:
            return np.zeros(0)
        return np.sqrt(np.add.reduceat(x * x, self.bounds[:-1]))

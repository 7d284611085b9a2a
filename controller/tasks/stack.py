"""All tasks evaluated together on the RT tick, into preallocated stacked vectors.

Per tick the controller needs, over all task rows (Σd): the error x_d − x, ẋ, J̇ q̇ and the PD
reference ẍ* = ẍ_d + k_p e + k_v (ẋ_d − ẋ). Evaluating task by task costs ~10 µs of Python per task;
the stack walks a precomputed plan of (part, selected rows, output slice) once and fills flat arrays.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from controller.kinematics import Kinematics
from controller.tasks.parts import Part
from controller.tasks.task import Task, TaskTarget

Array = NDArray[np.float64]


@dataclass(frozen=True)
class _Step:
    part: Part
    task: int  # task index
    part_index: int  # index of the part within its task
    full: slice  # rows of this part within the task's full vector
    rows: NDArray[np.intp] | None  # selected rows within this part; None for all of them
    out: slice  # output rows in the stacked vector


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
                    plan.append(
                        _Step(
                            part,
                            ti,
                            pi,
                            slice(start, start + part.dim),
                            None if rows == list(range(part.dim)) else np.asarray(rows, dtype=np.intp),
                            slice(out, out + len(rows)),
                        )
                    )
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
        self._rows = [np.asarray(t.rows, dtype=np.intp) for t in self.tasks]
        self.error = np.zeros(self.n)
        self.velocity = np.zeros(self.n)
        self.drift = np.zeros(self.n)
        self.reference = np.zeros(self.n)
        self._vel_d = np.zeros(self.n)
        self._acc_d = np.zeros(self.n)
        self._values: list[list[Array]] = [[np.zeros(0)] * len(t.parts) for t in self.tasks]

    def evaluate(self, kin: Kinematics, targets: Sequence[TaskTarget]) -> Array:
        """Fill error, velocity, drift and reference from ``kin`` (after ``update_motion``); return ẍ*."""
        err, vel, drift = self.error, self.velocity, self.drift
        vel_d, acc_d = self._vel_d, self._acc_d
        for ti, target in enumerate(targets):
            s, task_rows = self.slices[ti], self._rows[ti]
            vel_d[s] = target.velocity[task_rows]
            acc_d[s] = target.acceleration[task_rows]
        for st in self.plan:
            part = st.part
            value = part.value(kin)
            self._values[st.task][st.part_index] = value
            target = targets[st.task]
            rows = st.rows
            if rows is None:  # all rows of the part: no fancy indexing (~1 µs each)
                err[st.out] = part.error(target.values[st.part_index], value)
                vel[st.out] = part.velocity(kin)
                drift[st.out] = part.drift(kin)
            else:
                err[st.out] = part.error(target.values[st.part_index], value)[rows]
                vel[st.out] = part.velocity(kin)[rows]
                drift[st.out] = part.drift(kin)[rows]
        ref = self.reference
        np.multiply(self.kp, err, out=ref)
        ref += acc_d
        ref += self.kv * (vel_d - vel)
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

    def values(self, index: int) -> tuple[Array, ...]:
        """Measured part values of task ``index`` at the last :meth:`evaluate`."""
        return tuple(self._values[index])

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

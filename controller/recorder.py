"""Per-tick time series of a run, preallocated (no allocation growth on the hot path).

Signals (one row per tick; names are the keys of :meth:`Recorder.arrays`):

- ``t`` [s]; ``com``, ``com_target`` (3) [m];
- per task i: ``err_pos/<name>``, ``err_ori/<name>``, ``err_joint/<name>`` — norms of x_d − x over the
  selected position [m], orientation [rad] and joint [rad] rows (NaN when the task has none);
  ``amend/<name>`` — ‖ẍ_i^opt − ẍ_i*‖; ``err/<name>`` — x_d − x on the selected rows;
- ``torque`` (k) [N·m] applied, ``torque_raw`` (k) Γ(ρ) before clamping;
- ``wrench_pred`` and ``wrench_meas`` (c) [N, N·m] in the contact frames (robot on environment);
- ``qp_ok``, ``qp_iter``, ``rt_ms``, ``nonrt_ms`` (NaN on ticks without a refresh), ``age_ticks``.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from controller.tasks import Task
from controller.tasks.parts import PosturePart
from controller.wbc import StepOutput

Array = NDArray[np.float64]


def row_kinds(task: Task) -> list[str]:
    """'pos', 'ori' or 'joint' for each selected row of a task."""
    kinds: list[str] = []
    for part in task.parts:
        kind = "ori" if part.rotational else "joint" if isinstance(part, PosturePart) else "pos"
        kinds.extend([kind] * part.dim)
    return [kinds[r] for r in task.rows]


class Recorder:
    """Fixed-size buffers for ``n`` ticks."""

    def __init__(self, n: int, tasks: Sequence[Task], k: int, n_c: int) -> None:
        self.n = n
        self.count = 0
        self.tasks = tuple(tasks)
        self._masks = []
        bounds = np.cumsum([0] + [t.dim for t in self.tasks])
        self._slices = [slice(int(a), int(b)) for a, b in itertools.pairwise(bounds)]
        for t in self.tasks:
            kinds = np.array(row_kinds(t))
            self._masks.append({kind: kinds == kind for kind in ("pos", "ori", "joint")})
        nan = np.nan
        self.data: dict[str, Array] = {
            "t": np.full(n, nan),
            "com": np.full((n, 3), nan),
            "com_target": np.full((n, 3), nan),
            "torque": np.full((n, k), nan),
            "torque_raw": np.full((n, k), nan),
            "wrench_pred": np.full((n, n_c), nan),
            "wrench_meas": np.full((n, n_c), nan),
            "qp_ok": np.zeros(n),
            "qp_iter": np.zeros(n),
            "rt_ms": np.full(n, nan),
            "nonrt_ms": np.full(n, nan),
            "age_ticks": np.full(n, nan),
        }
        for t in self.tasks:
            for kind in ("pos", "ori", "joint"):
                self.data[f"err_{kind}/{t.name}"] = np.full(n, nan)
            self.data[f"amend/{t.name}"] = np.full(n, nan)
            self.data[f"err/{t.name}"] = np.full((n, t.dim), nan)

    def record(
        self,
        t: float,
        out: StepOutput,
        wrench_meas: Array,
        com: Array,
        com_target: Array | None,
        nonrt_ms: float,
        age_ticks: int,
    ) -> None:
        """Store one tick."""
        i = self.count
        if i >= self.n:
            return
        d = self.data
        d["t"][i] = t
        d["com"][i] = com
        if com_target is not None:
            d["com_target"][i] = com_target
        d["torque"][i] = out.torque
        d["torque_raw"][i] = out.torque_raw
        d["wrench_pred"][i] = out.contact_wrench
        d["wrench_meas"][i] = wrench_meas
        d["qp_ok"][i] = out.qp_ok
        d["qp_iter"][i] = out.qp_iterations
        d["rt_ms"][i] = out.rt_ns * 1e-6
        d["nonrt_ms"][i] = nonrt_ms
        d["age_ticks"][i] = age_ticks
        errors = out.errors
        for task, s, amend, masks in zip(self.tasks, self._slices, out.amendment, self._masks, strict=True):
            name = task.name
            err = errors[s]
            d[f"err/{name}"][i] = err
            d[f"amend/{name}"][i] = amend
            for kind, mask in masks.items():
                if mask.any():
                    d[f"err_{kind}/{name}"][i] = np.linalg.norm(err[mask])
        self.count = i + 1

    def arrays(self) -> Mapping[str, Array]:
        """The recorded part of every signal."""
        return {key: value[: self.count] for key, value in self.data.items()}

    def save(self, path: str) -> None:
        """Write the time series as a compressed ``.npz`` (keys as in :meth:`arrays`)."""
        arrays: dict[str, Array] = {k.replace("/", "__"): v for k, v in self.arrays().items()}
        np.savez_compressed(path, **arrays)  # type: ignore[arg-type]

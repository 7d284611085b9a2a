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

from controller.wbc.step import StepOutput
from controller.wbc.tasks import Task
from controller.wbc.tasks.parts import PosturePart

Array = NDArray[np.float64]


KINDS: tuple[str, ...] = ("pos", "ori", "joint")


def row_kinds(task: Task) -> list[str]:
    """'pos', 'ori' or 'joint' for each selected row of a task."""
    kinds: list[str] = []
    for part in task.parts:
        kind = "ori" if part.rotational else "joint" if isinstance(part, PosturePart) else "pos"
        kinds.extend([kind] * part.dim)
    return [kinds[r] for r in task.rows]


class Recorder:
    """Fixed-size buffers for ``n`` ticks; per-task signals are stored as (n, m) blocks, named on export."""

    def __init__(self, n: int, tasks: Sequence[Task], k: int, n_c: int) -> None:
        self.n = n
        self.count = 0
        self.tasks = tuple(tasks)
        m = len(self.tasks)
        kinds = [np.array(row_kinds(t)) for t in self.tasks]
        self._group = {
            kind: np.concatenate([np.where(kk == kind, i, m) for i, kk in enumerate(kinds)]).astype(np.intp)
            for kind in KINDS
        }
        self._has = {kind: [bool((kk == kind).any()) for kk in kinds] for kind in KINDS}
        bounds = np.cumsum([0] + [t.dim for t in self.tasks])
        self._slices = [slice(int(a), int(b)) for a, b in itertools.pairwise(bounds)]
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
            "err": np.full((n, int(bounds[-1])), nan),
            "amend": np.full((n, m), nan),
        }
        for kind in KINDS:
            self.data[f"err_{kind}"] = np.full((n, m), nan)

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
        d["err"][i] = out.errors
        d["amend"][i] = out.amendment
        m = len(self.tasks)
        squared = out.errors * out.errors
        for kind in KINDS:
            d[f"err_{kind}"][i] = np.sqrt(np.bincount(self._group[kind], squared, m + 1)[:m])
        self.count = i + 1

    def arrays(self) -> Mapping[str, Array]:
        """The recorded part of every signal, per-task signals under ``<signal>/<task>``."""
        c = self.count
        out: dict[str, Array] = {}
        for key in (
            "t",
            "com",
            "com_target",
            "torque",
            "torque_raw",
            "wrench_pred",
            "wrench_meas",
            "qp_ok",
            "qp_iter",
            "rt_ms",
            "nonrt_ms",
            "age_ticks",
        ):
            out[key] = self.data[key][:c]
        for j, (task, s) in enumerate(zip(self.tasks, self._slices, strict=True)):
            out[f"err/{task.name}"] = self.data["err"][:c, s]
            out[f"amend/{task.name}"] = self.data["amend"][:c, j]
            for kind in KINDS:
                column = self.data[f"err_{kind}"][:c, j]
                out[f"err_{kind}/{task.name}"] = column if self._has[kind][j] else np.full(c, np.nan)
        return out

    def save(self, path: str) -> None:
        """Write the time series as a compressed ``.npz`` (keys as in :meth:`arrays`, "/" written "__")."""
        arrays: dict[str, Array] = {k.replace("/", "__"): v for k, v in self.arrays().items()}
        np.savez_compressed(path, **arrays)  # type: ignore[arg-type]

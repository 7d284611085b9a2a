"""Table 3 of the paper (section IV-D) from one shadowed run: RT time per tick of the proposed method, the HQP
and the weighted QP for 1–5 tasks, on each backend, each split where the methods part ways.

Every method's tick starts with the same work (kinematics at (q, q̇), the task references ẍ*, J̇_c q̇:
``StepOutput.shared_ns``); the rest is its own — the proposed method's fresh drifts and one QP on the
snapshot's terms, the baselines' joint-space terms (CRBA, Jacobians, one QR) and their QP(s). ``own`` is the
call's time minus the shared part, so it also holds the call's binding and wrapper (the same for every
method of a backend). The ratio hqp / proposed at five tasks is reported beside the paper's (6.34 / 0.30 ms
= 21×, both in C++, a non-RT thread doing the proposed method's dynamics).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from controller.bench.configs import TABLE3_METHODS

#: The paper's Table 3, five tasks (20 DoF): HQP and proposed RT thread [ms].
PAPER_FIVE_TASKS_MS = {"hqp": 6.34, "proposed": 0.30}
#: The task count whose ratio is reported [-].
RATIO_AT = "5"


def _p50_ms(values: Any) -> float:
    return round(float(np.median(np.asarray(values, dtype=float))) * 1e-6, 4)


def key(tasks: str, method: str, backend: str = "") -> str:
    """The shadowed variant's name: ``"5/hqp"``, or ``"python/5/hqp"`` for the reference backend."""
    return f"{backend}/{tasks}/{method}" if backend else f"{tasks}/{method}"


def table(timings: Mapping[str, Any], tasks: list[str], backend: str = "") -> dict[str, dict[str, float]]:
    """{tasks: {"<method>_ms": median RT time per tick}} (the paper's Table 3 layout)."""
    return {k: {f"{m}_ms": _p50_ms(timings[key(k, m, backend)].rt_ns) for m in TABLE3_METHODS} for k in tasks}


def split(timings: Mapping[str, Any], tasks: list[str], backend: str = "") -> dict[str, dict[str, Any]]:
    """{tasks: {method: {"shared_ms", "own_ms"}}}: medians of the shared part and of the rest of each tick."""
    out: dict[str, dict[str, Any]] = {}
    for k in tasks:
        out[k] = {}
        for m in TABLE3_METHODS:
            t = timings[key(k, m, backend)]
            rt, shared = np.asarray(t.rt_ns, dtype=float), np.asarray(t.shared_ns, dtype=float)
            out[k][m] = {"shared_ms": _p50_ms(shared), "own_ms": _p50_ms(rt - shared)}
    return out


def ratios(
    tables: Mapping[str, Mapping[str, Any]], splits: Mapping[str, Mapping[str, Any]]
) -> dict[str, Any]:
    """hqp / proposed at :data:`RATIO_AT` tasks per backend, of the whole tick and of the methods' own parts,
    beside the paper's."""
    paper = PAPER_FIVE_TASKS_MS["hqp"] / PAPER_FIVE_TASKS_MS["proposed"]
    out: dict[str, Any] = {"tasks": int(RATIO_AT), "paper": round(paper, 1)}
    for backend, t in tables.items():
        row, own = t[RATIO_AT], splits[backend][RATIO_AT]
        out[backend] = round(row["hqp_ms"] / row["proposed_ms"], 2)
        out[f"{backend}_own"] = round(own["hqp"]["own_ms"] / own["proposed"]["own_ms"], 2)
    return out

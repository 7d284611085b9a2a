"""``wbc-studio bench``: the paper's computation-cost experiment (section IV-D, Fig. 14, Table 3) here.

Writes ``DIR/bench.json`` (the keys of issue 3, nothing else), ``DIR/bench_details.json`` (configurations,
QP iterations, RT times with and without a fresh snapshot, machine load during each section) and
``DIR/fig14.png``. Sections, all in one process and one run:

- ``rt_ms``/``nonrt_ms`` — ``by_contacts`` and ``by_tasks`` configurations (``bench_configs.py``) timed side
  by side on the states of a simulated robot (``bench_shadow.py``); medians and 99th percentiles over
  ≥ 1000 ticks (snapshots every 2 ticks: ≥ 1000 snapshot computations) after warm-up;
- ``cod_vs_svd`` — the rank-revealing factorisation of W from a real snapshot (5 tasks, both feet),
  COD and SVD calls interleaved, and the whole snapshot of that configuration with COD and with SVD at the
  same states; ratio = SVD time / COD time;
- ``table3`` — RT time per tick (median) of the ``by_tasks`` configurations with the proposed method, the HQP
  and the weighted QP (``controller/baselines``; on the native backend their C++ ports), all timed in that
  same shadowed run, interleaved: the proposed tick reads the snapshot of the non-RT side, the baselines
  compute A, J and solve on the tick. ``table3_split`` splits each into the part every method shares and
  its own, ``table3_ratio`` gives hqp / proposed at five tasks beside the paper's (``table3.py``); with the
  native backend the Python backend's Table 3 is timed in the same run (``python.table3``);
- ``interactive`` — the paced 1 kHz controller (paper-1, the non-RT side live) for 60 s (``--quick``: 5 s).

``--method`` chooses the method of the ``rt_ms``/``nonrt_ms`` and ``interactive`` sections (default proposed),
``--backend`` the backend of every section (default: native). With the native backend the ``by_contacts`` and
``by_tasks`` configurations are also timed on the Python backend in the same shadowed runs (same states, the
variants interleaved): ``bench.json``'s ``python`` block and ``native_vs_python`` ratios (Python / native).
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from controller.bench import configs, table3
from controller.bench.shadow import Timings, shadow
from controller.errors import WbcError
from controller.runtime.control_loop import run_metered
from controller.runtime.loop_options import LoopOptions
from controller.runtime.machine import LoadMeter, machine_info
from controller.scenarios.assembly import Assembly
from controller.wbc.linalg import Decomposition, rank_revealing

Progress = Callable[[str], None]
#: The backend timed beside the native one.
REFERENCE = "python"
#: The configuration of the headline figures and of native_vs_python: paper-1's five tasks + posture on
#: three contacts (``by_contacts`` "3").
HEADLINE = "3"


def _ms(values: Sequence[float] | np.ndarray, p: float) -> float:
    return round(float(np.percentile(np.asarray(values, dtype=float), p)) * 1e-6, 4)


def _p50_p99(values: Sequence[float] | np.ndarray) -> dict[str, float]:
    return {"p50": _ms(values, 50), "p99": _ms(values, 99)}


def _describe(asm: Assembly, t: Timings) -> dict[str, Any]:
    return {
        "tasks": [f"{task.name} ({task.dim})" for task in asm.tasks],
        "task_dof": sum(task.dim for task in asm.tasks if task.kind != "posture"),
        "contacts": [f"{c.name}@{c.frame}" for c in asm.contacts],
        "contact_dof": 6 * len(asm.contacts),
        "method": asm.method,
        "qp_variables": asm.controller.qp.n_var,
        "qp_iterations_p50": float(np.median(t.qp_iterations)),
        "qp_failures": t.qp_failures,
        "rt_ms_fresh_snapshot": _p50_p99(t.rt_new_ns),
        "rt_ms_same_snapshot": _p50_p99(t.rt_same_ns),
        "prepare_ms": _p50_p99(t.prepare_ns),  # the adoption, in the RT thread's slack (not in rt_ms)
        "samples": {"rt": len(t.rt_ns), "nonrt": len(t.nonrt_ns)},
    }


def w_matrix(asm: Assembly, q: np.ndarray) -> np.ndarray:
    """W = S Φ Sᵀ at q, computed here from Pinocchio (Φ = A⁻¹ − A⁻¹J_cᵀ Λ_c J_c A⁻¹, design.md §3)."""
    model = asm.robot.pin_model
    data = model.createData()
    a_inv = pin.computeMinverse(model, data, q)
    a_inv = np.triu(a_inv) + np.triu(a_inv, 1).T  # Pinocchio fills the upper triangle
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    j_c = np.vstack([pin.getFrameJacobian(model, data, c.frame_id, pin.LOCAL) for c in asm.contacts])
    a_inv_jct = a_inv @ j_c.T
    phi = a_inv - a_inv_jct @ np.linalg.solve(j_c @ a_inv_jct, a_inv_jct.T)
    return 0.5 * (phi + phi.T)[6:, 6:]


def _factorisation(w: np.ndarray, reps: int, expected_rank: int) -> dict[str, float]:
    """COD vs SVD of W, calls interleaved (the order alternates) so both see the same machine."""
    cod_ns: list[int] = []
    svd_ns: list[int] = []
    clock = time.perf_counter_ns
    for i in range(reps):
        order: tuple[Decomposition, Decomposition] = ("cod", "svd") if i % 2 == 0 else ("svd", "cod")
        for kind in order:
            start = clock()
            fac = rank_revealing(w, kind, symmetric=True)
            (cod_ns if kind == "cod" else svd_ns).append(clock() - start)
            if fac.rank != expected_rank:
                raise WbcError(f"{kind} finds rank {fac.rank} for W, the snapshot says {expected_rank}")
    cod, svd = _ms(cod_ns, 50), _ms(svd_ns, 50)
    return {"w_cod_ms": cod, "w_svd_ms": svd, "w_ratio": round(svd / cod, 3)}


def interactive_figures(seconds: float, options: LoopOptions) -> tuple[dict[str, Any], dict[str, Any]]:
    """One paced run of ``options`` (``seconds`` of it): the bench's figures and their details, the first
    0.5 s left out."""
    loop, meter = run_metered(options)
    status = loop.status
    assert status is not None
    arrays = loop.ring.arrays()
    warm = min(
        500, arrays["late"].size // 10
    )  # first 0.5 s: QP warm-up, caches, the worker's first snapshots
    a = {k: v[warm:] for k, v in arrays.items()}
    figures = {
        "duration_s": seconds,
        "ticks": int(status.ticks),
        "late_fraction": round(float(np.mean(a["late"])), 6),
        "rt_p50": _ms(a["rt_ns"], 50),
        "rt_p99": _ms(a["rt_ns"], 99),
        "age_ticks_p99": float(np.percentile(a["age_ticks"], 99)),
        "real_time_factor": round(status.real_time_factor, 4),
    }
    details = {
        "options": {k: v for k, v in vars(loop.options).items() if k != "source"}  # as run
        | {"scenario": options.source.scenario},
        "rt_policy": loop.rt_policy,
        "tick_ms": _p50_p99(a["tick_ns"]),
        "lateness_p99_ms": _ms(a["lateness_ns"], 99),
        "age_ticks_p50": float(np.median(a["age_ticks"])),
        "nonrt_ms": _p50_p99(a["nonrt_ns"][np.isfinite(a["nonrt_ns"])]),
        "resyncs": status.resyncs,
        "qp_failures": status.qp_failures,
        "late_ticks": int(np.sum(a["late"])),
        "warmup_ticks_excluded": warm,
        "load": _load(meter),
    }
    return figures, details


def _reference_block(
    bench: dict[str, Any],
    contacts_t: dict[str, Timings],
    tasks_t: dict[str, Timings],
    specs: dict[str, Any],
    tspecs: dict[str, Any],
) -> dict[str, Any]:
    """``python``: rt_ms/nonrt_ms of the Python backend timed beside the native one (same states, same run);
    ``native_vs_python``: Python p50 / native p50 of the headline configuration (:data:`HEADLINE`)."""

    def figures(attr: str) -> dict[str, Any]:
        return {
            "by_contacts": {k: _p50_p99(getattr(contacts_t[f"{REFERENCE}/{k}"], attr)) for k in specs},
            "by_tasks": {k: _p50_p99(getattr(tasks_t[f"{REFERENCE}/{k}"], attr)) for k in tspecs},
        }

    python = {"rt_ms": figures("rt_ns"), "nonrt_ms": figures("nonrt_ns")}
    ratios = {
        f"{kind}_p50_ratio": round(python[f"{kind}_ms"]["by_contacts"][HEADLINE]["p50"]
                                   / bench[f"{kind}_ms"]["by_contacts"][HEADLINE]["p50"], 2)
        for kind in ("rt", "nonrt")
    }  # fmt: skip
    return {"python": python, "native_vs_python": ratios}


def _load(meter: LoadMeter) -> dict[str, float]:
    return {
        "foreign_cores": round(meter.foreign_cores, 3),
        "steal_cores": round(meter.steal_cores, 3),
        "own_cores": round(meter.own_cores, 3),  # this process and its worker
    }


@dataclass(frozen=True)
class BenchSizes:
    """How much to measure.

    Attributes:
        ticks: Measured ticks per shadowed section (snapshots every 2 ticks).
        warmup: Ticks before recording.
        reps: Calls of each factorisation of W.
        interactive_s: Paced run [s].
    """

    ticks: int
    warmup: int
    reps: int
    interactive_s: float


FULL = BenchSizes(ticks=2000, warmup=200, reps=3000, interactive_s=60.0)
QUICK = BenchSizes(ticks=400, warmup=100, reps=500, interactive_s=5.0)


def run_bench(
    sizes: BenchSizes = FULL,
    interactive: LoopOptions | None = None,
    progress: Progress = print,
    method: str = "proposed",
    backend: str | None = None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Run every section; return (bench.json, bench_details.json) contents.

    Args:
        sizes: :data:`FULL` (≥ 1000 samples per figure, 60 s interactive) or :data:`QUICK`.
        interactive: Loop options of the interactive section (default: ``LoopOptions(deadline="hard")``,
            paper-1: does the loop keep 1 kHz).
        progress: Receives one line per section.
        method: Method of the rt_ms/nonrt_ms and interactive sections (Table 3 always times all of them).
        backend: Backend of every timed controller ("native" or "python"; None: the scenario's).
    """
    ticks, warmup, reps, seconds = sizes.ticks, sizes.warmup, sizes.reps, sizes.interactive_s
    # the hard deadline: the interactive figures say whether the loop keeps 1 kHz, which a soft one would
    # not try to (it waits for the snapshot instead)
    given = interactive or LoopOptions(deadline="hard")
    interactive = dataclasses.replace(given, duration_s=seconds, paced=True)
    interactive = dataclasses.replace(
        interactive, source=dataclasses.replace(interactive.source, method=method, backend=backend)
    )
    details: dict[str, Any] = {
        "ticks": ticks,
        "warmup_ticks": warmup,
        "refresh_every": 2,
        "notes": configs.__doc__,
    }

    progress(f"by_contacts: {len(configs.BY_CONTACTS)} configurations × {ticks} ticks")
    specs, wall = configs.by_contacts_specs()
    variants = {k: configs.build(s, wall, method=method, backend=backend) for k, s in specs.items()}
    chosen = variants["3"].controller.settings.backend
    # the reference beside the native core: the same configurations on the Python backend, same states
    reference = chosen == "native"
    if reference:
        variants |= {
            f"{REFERENCE}/{k}": configs.build(s, wall, method=method, backend=REFERENCE)
            for k, s in specs.items()
        }
    meter = LoadMeter()
    meter.start()
    contacts_all, _ = shadow(configs.build(specs["3"], wall), wall, variants, ticks, warmup)
    meter.stop()
    contacts_t = {k: contacts_all[k] for k in specs}
    for k in specs:
        variants.pop(f"{REFERENCE}/{k}", None)
    details["by_contacts"] = {k: _describe(variants[k], t) for k, t in contacts_t.items()}
    details["by_contacts_load"] = _load(meter)

    progress(
        f"by_tasks + Table 3: {len(configs.TABLE3_TASKS)} configurations × {len(configs.TABLE3_METHODS)} "
        f"methods + an SVD twin × {ticks} ticks"
    )
    tspecs, driver, floor = configs.by_tasks_specs()
    timed = (*configs.TABLE3_METHODS, *(() if method in configs.TABLE3_METHODS else (method,)))
    tvariants = {
        table3.key(k, m): configs.build(s, floor, method=m, backend=backend)
        for k, s in tspecs.items()
        for m in timed
    }
    if reference:  # Table 3 on the Python backend too, same states, interleaved
        tvariants |= {
            table3.key(k, m, REFERENCE): configs.build(s, floor, method=m, backend=REFERENCE)
            for k, s in tspecs.items()
            for m in timed
        }
    svd_twin = configs.build(tspecs["5"], floor, decomposition="svd", method=method, backend=backend)
    meter.start()
    all_t, q_last = shadow(
        configs.build(driver, floor), floor, tvariants, ticks, warmup, twins={f"5/{method}": svd_twin}
    )
    meter.stop()
    tasks_t = {k: all_t[f"{k}/{method}"] for k in tspecs}
    keys = list(tspecs)
    backends = {chosen: "", **({REFERENCE: REFERENCE} if reference else {})}
    tables = {b: table3.table(all_t, keys, prefix) for b, prefix in backends.items()}
    splits = {b: table3.split(all_t, keys, prefix) for b, prefix in backends.items()}
    details["table3"] = {k: {} for k in tspecs}
    for k in tspecs:
        for m in configs.TABLE3_METHODS:
            details["table3"][k][m] = _describe(tvariants[table3.key(k, m)], all_t[table3.key(k, m)])
    details["by_tasks"] = {k: _describe(tvariants[f"{k}/{method}"], t) for k, t in tasks_t.items()}
    details["by_tasks_load"] = _load(meter)

    progress(f"COD vs SVD of W: {reps} calls each, interleaved")
    five = tvariants[f"5/{method}"]
    snap = five.controller.snapshot(q_last, 0)
    w = w_matrix(five, q_last)
    cod_vs_svd = _factorisation(w, reps, snap.w_rank)
    cod_snap, svd_snap = _ms(tasks_t["5"].nonrt_ns, 50), _ms(tasks_t["5"].twin_nonrt_ns, 50)
    cod_vs_svd |= {
        "snapshot_cod_ms": cod_snap,
        "snapshot_svd_ms": svd_snap,
        "snapshot_ratio": round(svd_snap / cod_snap, 3),
    }
    details["cod_vs_svd"] = {"w_shape": list(w.shape), "w_rank": snap.w_rank, "reps": reps}

    carrier = interactive.nonrt or "the backend's"
    progress(f"interactive: paced 1 kHz for {seconds:g} s ({carrier} non-RT side)")
    figures, details["interactive"] = interactive_figures(seconds, interactive)
    bench: dict[str, Any] = {
        "machine": machine_info(),
        "rt_ms": {
            "by_contacts": {k: _p50_p99(t.rt_ns) for k, t in contacts_t.items()},
            "by_tasks": {k: _p50_p99(t.rt_ns) for k, t in tasks_t.items()},
        },
        "nonrt_ms": {
            "by_contacts": {k: _p50_p99(t.nonrt_ns) for k, t in contacts_t.items()},
            "by_tasks": {k: _p50_p99(t.nonrt_ns) for k, t in tasks_t.items()},
        },
        "cod_vs_svd": cod_vs_svd,
        "table3": tables[chosen],
        "table3_split": splits[chosen],
        "table3_ratio": table3.ratios(tables, splits),
        "interactive": figures,
        "method": method,
        "backend": chosen,
    }
    if reference:
        for k in tspecs:  # the by_tasks figures of the Python backend: its run of the chosen method
            all_t[f"{REFERENCE}/{k}"] = all_t[table3.key(k, method, REFERENCE)]
        bench |= _reference_block(bench, contacts_all, all_t, specs, tspecs)
        bench["python"] |= {"table3": tables[REFERENCE], "table3_split": splits[REFERENCE]}
    bench["machine"].pop("load_avg_1min", None)
    details["machine_load_avg_1min"] = machine_info()["load_avg_1min"]
    return bench, details


def write_bench(out: Path, bench: dict[str, Any], details: dict[str, Any]) -> list[Path]:
    """Write bench.json, bench_details.json, fig14.png and table3.png into ``out``."""
    from controller.bench.figure import fig14, table3_figure

    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "bench.json", out / "bench_details.json", out / "fig14.png", out / "table3.png"]
    paths[0].write_text(json.dumps(bench, indent=2) + "\n")
    paths[1].write_text(json.dumps(details, indent=2, default=str) + "\n")
    fig14(bench, details, paths[2])
    table3_figure(bench, details, paths[3])
    return paths

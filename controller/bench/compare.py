"""``wbc-studio compare``: one scenario, several methods, lock-step headless runs side by side.

Writes into DIR: every run's own outputs under ``DIR/<method>/`` (as ``headless --out``), the overlay figures
``compare_task_errors.png``, ``compare_amendments.png``, ``compare_cop.png``, ``compare_torques.png``,
``compare.md`` (a markdown table of the summary figures) and ``compare.json`` (the summaries by method).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from controller.bench import compare_figures as figs
from controller.errors import WbcError
from controller.runtime.headless import RunOptions, RunResult, run, write_outputs
from controller.scenarios.assembly import METHODS_AVAILABLE


def parse_methods(text: str) -> list[str]:
    """``"proposed,qp,hqp"`` → the list, validated (at least one, no repeats, known names)."""
    methods = [m.strip() for m in text.split(",") if m.strip()]
    unknown = [m for m in methods if m not in METHODS_AVAILABLE]
    if not methods or unknown or len(set(methods)) != len(methods):
        raise WbcError(
            f"--methods must list distinct methods separated by commas, got {text!r}; "
            f"methods are: {', '.join(METHODS_AVAILABLE)}"
        )
    return methods


def run_all(
    options: RunOptions, methods: Sequence[str], progress: Callable[[str], None] | None = None
) -> dict[str, RunResult]:
    """Run the scenario once per method (each with its default weights unless ``options.weights``)."""
    results = {}
    for method in methods:
        if progress is not None:
            progress(f"{options.scenario} with {method}")
        results[method] = run(RunOptions(**{**vars(options), "method": method}))
    return results


def _fmt(x: Any) -> str:
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return "—" if not math.isfinite(x) else f"{x:.3g}"
    return str(x)


def table(results: dict[str, RunResult]) -> str:
    """The markdown table: one column per method, one row per summary figure."""
    methods = list(results)
    first = results[methods[0]].summary
    window = first["window_s"]
    rows: list[tuple[str, list[Any]]] = [("weights", [results[m].summary["weights"] for m in methods])]
    for task, figures in first["tasks"].items():
        for key in figures:
            if key.endswith("_mean"):
                unit = {"pos": " [m]", "ori": " [rad]", "joi": " [rad]"}.get(key[:3], "")
                rows.append(
                    (f"{task} {key}{unit}", [results[m].summary["tasks"][task][key] for m in methods])
                )
    rows += [
        ("fell", [results[m].summary["fell"] for m in methods]),
        ("QP failures", [results[m].summary["qp"]["failures"] for m in methods]),
        ("RT tick p50 [ms]", [results[m].summary["timing_ms"]["rt_p50"] for m in methods]),
        ("RT tick p99 [ms]", [results[m].summary["timing_ms"]["rt_p99"] for m in methods]),
        ("real-time factor", [results[m].summary["real_time_factor"] for m in methods]),
    ]
    lines = [
        f"# {first['scenario']}: {', '.join(methods)}",
        "",
        f"Mean error norms and amendments over t = {window[0]:g}–{window[1]:g} s (lock-step, "
        f"snapshot every {first['snapshot_every']} tick(s)); amendment = ‖ẍ_opt − ẍ*‖ (qp, hqp: "
        "‖ẍ_achieved − ẍ*‖).",
        "",
        "| figure | " + " | ".join(methods) + " |",
        "|---|" + "---|" * len(methods),
    ]
    lines += [f"| {name} | " + " | ".join(_fmt(v) for v in values) + " |" for name, values in rows]
    return "\n".join(lines) + "\n"


def write_compare(results: dict[str, RunResult], out: Path) -> list[Path]:
    """Every run's outputs, the overlay figures, compare.md and compare.json."""
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    for method, result in results.items():
        paths += write_outputs(result, out / method)
    any_run = next(iter(results.values()))
    asm = any_run.assembly
    names = [t.name for t in asm.tasks]
    runs = {m: r.recorder.arrays() for m, r in results.items()}
    title = f"{asm.spec.name}: {', '.join(results)}"
    paths += [
        figs.task_errors(runs, names, out / "compare_task_errors.png", title),
        figs.amendments(runs, names, out / "compare_amendments.png", title),
        figs.cop_overlay(runs, asm.contacts, out / "compare_cop.png", title),
        figs.torques(runs, asm.torque_limit, out / "compare_torques.png", title),
    ]
    (out / "compare.md").write_text(table(results))
    summaries = {m: r.summary for m, r in results.items()}
    (out / "compare.json").write_text(json.dumps(summaries, indent=2, allow_nan=True) + "\n")
    return [*paths, out / "compare.md", out / "compare.json"]

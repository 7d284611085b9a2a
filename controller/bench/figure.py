"""Fig. 14 of the paper from ``bench.json``: RT and non-RT computation time vs contacts and vs tasks."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

RT_PERIOD_MS = 1.0  # [ms] the RT thread's period


def _panel(ax: Any, groups: dict[str, dict[str, dict[str, float]]], labels: list[str], xlabel: str) -> None:
    x = np.arange(len(labels))
    width = 0.38
    for offset, (name, values) in zip((-width / 2, width / 2), groups.items(), strict=True):
        p50 = np.array([values[k]["p50"] for k in values])
        p99 = np.array([values[k]["p99"] for k in values])
        ax.bar(x + offset, p50, width, label=f"{name} (median)", alpha=0.85)
        ax.errorbar(x + offset, p50, yerr=[np.zeros_like(p50), p99 - p50], fmt="none", ecolor="k", capsize=3)
    ax.axhline(RT_PERIOD_MS, color="tab:red", linestyle="--", linewidth=1, label="RT period (1 ms)")
    ax.set_xticks(x, labels)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("computation time [ms]  (bar: median, whisker: p99)")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8)


def fig14(bench: dict[str, Any], details: dict[str, Any], path: Path) -> Path:
    """Two panels like the paper's Fig. 14: by number of contact planes (left) and of tasks (right)."""
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    contacts = list(bench["rt_ms"]["by_contacts"])
    tasks = list(bench["rt_ms"]["by_tasks"])
    _panel(
        left,
        {"RT thread": bench["rt_ms"]["by_contacts"], "non-RT thread": bench["nonrt_ms"]["by_contacts"]},
        [f"{k}\n(c = {6 * int(k)})" for k in contacts],
        "number of contact planes",
    )
    _panel(
        right,
        {"RT thread": bench["rt_ms"]["by_tasks"], "non-RT thread": bench["nonrt_ms"]["by_tasks"]},
        [f"{k}\n({details['by_tasks'][k]['task_dof']} DoF)" for k in tasks],
        "number of prioritised tasks (double support)",
    )
    cpu = bench["machine"]["cpu"]
    fig.suptitle(
        f"Computation time per thread (cf. paper Fig. 14) — {cpu}, Python {bench['machine']['python']}"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def table3_figure(bench: dict[str, Any], details: dict[str, Any], path: Path) -> Path:
    """Table 3 as bars: median RT time per tick against the number of tasks, one bar per method, split into
    the part every method shares (kinematics, ẍ*, J̇_c q̇; hatched) and the method's own; one panel per
    backend timed (the native core, and the Python reference beside it)."""
    panels = [(str(bench.get("backend", "")), bench["table3"], bench.get("table3_split"))]
    reference = bench.get("python", {})
    if "table3" in reference:
        panels.append(("python", reference["table3"], reference.get("table3_split")))
    ratio = bench.get("table3_ratio", {})
    fig, axes = plt.subplots(1, len(panels), figsize=(7.0 * len(panels), 4.4), squeeze=False)
    for ax, (backend, table, split) in zip(axes[0], panels, strict=True):
        keys = list(table)
        methods = [name[: -len("_ms")] for name in table[keys[0]]]
        x = np.arange(len(keys))
        width = 0.8 / len(methods)
        for i, method in enumerate(methods):
            at = x + (i - (len(methods) - 1) / 2) * width
            total = [table[k][f"{method}_ms"] for k in keys]
            colour = f"C{i}"
            if split is None:
                bars = ax.bar(at, total, width, label=method, color=colour, alpha=0.85)
            else:
                shared = [split[k][method]["shared_ms"] for k in keys]
                own = [split[k][method]["own_ms"] for k in keys]
                ax.bar(at, shared, width, color=colour, alpha=0.35, hatch="//", edgecolor=colour)
                bars = ax.bar(at, own, width, bottom=shared, label=method, color=colour, alpha=0.85)
            ax.bar_label(bars, labels=[f"{v:.2f}" for v in total], fontsize=7)
        ax.axhline(RT_PERIOD_MS, color="tab:red", linestyle="--", linewidth=1, label="RT period (1 ms)")
        dof = [details["by_tasks"][k]["task_dof"] for k in keys]
        ax.set_xticks(x, [f"{k}\n({d} DoF)" for k, d in zip(keys, dof, strict=True)])
        ax.set_xlabel("number of prioritised tasks (double support, c = 12)")
        ax.set_ylabel("RT time per tick, median [ms] (hatched: shared part)")
        r = ratio.get(backend)
        note = f": hqp / proposed at 5 tasks {r:.1f}× (paper {ratio.get('paper', 21.1):.0f}×)" if r else ""
        ax.set_title(f"Table 3, {backend or 'this'} backend{note}", fontsize=10)
        ax.grid(axis="y", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path

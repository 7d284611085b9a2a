"""Which non-RT carrier keeps the RT thread on time? Late ticks per strategy, measured side by side.

``python -m controller.strategy_study [--seconds S] [--rounds R] [--out FILE.json]`` runs the paced 1 kHz
loop on a scenario once per strategy per round, strategies interleaved within each round so that the
machine's background load hits them alike, and prints one table (medians over rounds of each figure).
The evidence is quoted in docs/performance.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from controller.control_loop import run_metered
from controller.loop_options import LoopOptions
from controller.machine import machine_info
from controller.source import AssemblySource
from controller.timing import percentile

#: name → LoopOptions fields: each entry overrides the same baseline — normal priority, sleep until each
#: due time, re-sync only beyond 0.1 s (design.md §6), take the newest snapshot unless the tick starts late.
_BASE = {
    "rt_priority": None,
    "rt_nice": 0,
    "resync_s": 0.1,
    "spin_s": 0.0,
    "prefetch": False,
    "post_next_state": False,
    "adopt_every": 1,
}
_FIFO = {"rt_priority": 50}
_SKIP = {"resync_s": 2e-3}
_SPIN = {"spin_s": 1e-3}  # busy-wait the whole slack: the vCPU never idles between ticks
_DEFAULT = {
    **_SKIP,
    **_SPIN,
    "rt_nice": -20,
    "prefetch": True,
    "post_next_state": True,
    "adopt_every": None,
    "fetch_while_waiting": False,
    "prepare": True,
}
_NO_WAIT = {"fetch_while_waiting": False, "prepare": False}
STRATEGIES: dict[str, dict[str, Any]] = {
    "thread, switch 5 ms (default)": {"nonrt": "thread"},
    "thread, switch 0.2 ms": {"nonrt": "thread", "switch_interval_s": 2e-4},
    "thread 0.2 ms, RT FIFO, resync 2 ms": {"nonrt": "thread", "switch_interval_s": 2e-4, **_FIFO, **_SKIP},
    "process": {"nonrt": "process"},
    "process, RT FIFO, resync 2 ms": {"nonrt": "process", **_FIFO, **_SKIP},
    "process, resync 2 ms, spin": {"nonrt": "process", **_SKIP, **_SPIN},
    "process, resync 2 ms, spin, RT nice -20": {"nonrt": "process", **_SKIP, **_SPIN, "rt_nice": -20},
    "+ prefetch": {"nonrt": "process", **_DEFAULT, **_NO_WAIT, "post_next_state": False, "adopt_every": 1},
    "+ state posted at the end of the tick": {"nonrt": "process", **_DEFAULT, **_NO_WAIT, "adopt_every": 1},
    "+ adopt every 2nd tick": {"nonrt": "process", **_DEFAULT, **_NO_WAIT},
    "loop default (+ prepare in the slack)": {"nonrt": "process", **_DEFAULT},
    "+ prepare in the slack, adopt every tick": {"nonrt": "process", **_DEFAULT, "adopt_every": 1},
    "+ prepare, fetch while waiting": {"nonrt": "process", **_DEFAULT, "fetch_while_waiting": True},
    "+ fetch while waiting, no prepare": {"nonrt": "process", **_NO_WAIT, "fetch_while_waiting": True},
    "loop default, adopt every 3": {"nonrt": "process", **_DEFAULT, "adopt_every": 3},
    "loop default, pinned CPUs": {"nonrt": "process", **_DEFAULT, "pin_cpus": True},
}


def measure(source: AssemblySource, seconds: float, **fields: Any) -> dict[str, float]:
    """One paced run; figures over every tick after the first 0.5 s (warm-up)."""
    options = LoopOptions(source=source, paced=True, duration_s=seconds, **{**_BASE, **fields})
    loop, meter = run_metered(options)
    status = loop.status
    assert status is not None
    arrays = loop.ring.arrays()
    skip = round(0.5 / loop.dt)
    a = {k: v[skip:] for k, v in arrays.items()}
    return {
        "ticks": float(a["late"].size),
        "late_fraction": float(np.mean(a["late"])),
        "rt_p50_ms": percentile(a["rt_ns"], 50) * 1e-6,
        "rt_p99_ms": percentile(a["rt_ns"], 99) * 1e-6,
        "tick_p50_ms": percentile(a["tick_ns"], 50) * 1e-6,
        "tick_p99_ms": percentile(a["tick_ns"], 99) * 1e-6,
        "lateness_p99_ms": percentile(a["lateness_ns"], 99) * 1e-6,
        "age_p50": percentile(a["age_ticks"], 50),
        "age_p99": percentile(a["age_ticks"], 99),
        "nonrt_p50_ms": percentile(a["nonrt_ns"], 50) * 1e-6,
        "resyncs": float(status.resyncs),
        "real_time_factor": status.real_time_factor,
        "foreign_cores": meter.foreign_cores,
        "steal_cores": meter.steal_cores,
    }


def study(scenario: str, seconds: float, rounds: int, names: list[str]) -> dict[str, Any]:
    """Run every strategy ``rounds`` times, interleaved; medians over rounds per figure."""
    source = AssemblySource(scenario)
    runs: dict[str, list[dict[str, float]]] = {name: [] for name in names}
    for r in range(rounds):
        for name in names:
            result = measure(source, seconds, **STRATEGIES[name])
            runs[name].append(result)
            late = 100 * result["late_fraction"]
            sys.stderr.write(f"round {r + 1}/{rounds}  {name:32s} late {late:6.2f} %\n")
    medians = {name: {k: float(np.median([x[k] for x in rs])) for k in rs[0]} for name, rs in runs.items()}
    return {"machine": machine_info(), "scenario": scenario, "seconds": seconds, "rounds": rounds,
            "median": medians, "runs": runs}  # fmt: skip


def table(result: dict[str, Any]) -> str:
    """The medians as a Markdown table."""
    head = (
        "| strategy | late % | tick p50 / p99 ms | RT p50 / p99 ms | age p50 / p99 | non-RT p50 ms | RTF "
        "| foreign cores |"
    )
    rows = [head, "|" + "---|" * 8]
    for name, m in result["median"].items():
        rows.append(
            f"| {name} | {100 * m['late_fraction']:.2f} | {m['tick_p50_ms']:.2f} / {m['tick_p99_ms']:.2f} | "
            f"{m['rt_p50_ms']:.2f} / {m['rt_p99_ms']:.2f} | {m['age_p50']:.0f} / {m['age_p99']:.0f} | "
            f"{m['nonrt_p50_ms']:.2f} | {m['real_time_factor']:.3f} | {m['foreign_cores']:.2f} |"
        )
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    """Command line: see the module docstring."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="paper-1")
    p.add_argument("--seconds", type=float, default=15.0, help="paced run per strategy [s]")
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--only", nargs="*", choices=list(STRATEGIES), help="subset of strategies")
    p.add_argument("--out", type=Path, help="write the full result as JSON")
    args = p.parse_args(argv)
    result = study(args.scenario, args.seconds, args.rounds, args.only or list(STRATEGIES))
    print(table(result))
    if args.out is not None:
        args.out.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

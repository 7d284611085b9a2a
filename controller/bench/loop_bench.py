"""``wbc-studio loop-bench``: how the paced loop should wait and where its non-RT side should run.

The live loop's shape — an RT thread busy-waiting through its slack, the non-RT side in a worker process —
was chosen when a tick took ~0.2 ms of CPython and a snapshot ~0.6 ms (docs/performance.md, "Choosing the
structure"). On the native core both are a fraction of that, so the choices are open again. This command
runs the paced 1 kHz loop of a scenario (paper-1 by default, the hard deadline: does the loop keep 1 kHz)
with each *variant* of the pacing and the non-RT carrier, the variants alternated over ``--rounds`` so the
host's drift hits them alike, and writes ``DIR/loop_bench.json``: per variant and round the late ticks, the
real-time factor, the RT tick's p50/p99, the snapshot's age and the cores the controller's processes used
(``LoadMeter.own_cores``: this process and its worker), with the medians over the rounds.

A variant is ``pacing/carrier[/N]``. Pacing (``LoopOptions.spin_s``): ``spin`` busy-waits through the whole
slack; ``sleep-Mus`` sleeps to M µs before the due time, then spins — a late tick stays one that ended
after its deadline either way. Carrier: ``process`` or ``thread`` (``LoopOptions.nonrt``). N: adopt a new
snapshot at most every N ticks (``LoopOptions.adopt_every``; none given: the loop's default).
"""

from __future__ import annotations

import argparse
import json
import statistics
from collections.abc import Callable
from pathlib import Path
from typing import Any

from controller.errors import WbcError

#: Pacings by name: the busy-wait before each due time [s] (the period or more: never sleep).
PACINGS: dict[str, float] = {"spin": 1e-3, "sleep-200us": 2e-4, "sleep-100us": 1e-4}
#: A variant: (pacing, non-RT carrier, adopt every N ticks or None for the loop's default).
Variant = tuple[str, str, int | None]
#: The variants timed by default.
DEFAULT_VARIANTS: tuple[Variant, ...] = (
    ("spin", "process", None),
    ("spin", "thread", None),
    ("sleep-200us", "thread", None),
    ("sleep-100us", "thread", None),
    ("sleep-100us", "thread", 1),
    ("sleep-100us", "process", 1),
)
#: The figures whose medians over the rounds are reported.
_FIGURES = ("late_fraction", "real_time_factor", "rt_p50", "rt_p99", "age_ticks_p99", "own_cores")


def name(variant: Variant) -> str:
    """A variant's name, as ``--variants`` takes it."""
    pacing, carrier, every = variant
    return f"{pacing}/{carrier}" + ("" if every is None else f"/{every}")


def parse_variants(text: str) -> tuple[Variant, ...]:
    """``"spin/process,sleep-200us/thread/1"`` → variants.

    Raises:
        WbcError: For an unknown pacing or carrier or a bad N (the message says what is allowed).
    """
    from controller.runtime.loop_options import NONRT_KINDS  # here: the CLI's start-up stays light

    out: list[Variant] = []
    for item in filter(None, (part.strip() for part in text.split(","))):
        parts = item.split("/")
        every = parts[2] if len(parts) == 3 else None
        if (
            len(parts) not in (2, 3)
            or parts[0] not in PACINGS
            or parts[1] not in NONRT_KINDS
            or (every is not None and not (every.isdigit() and int(every) >= 1))
        ):
            raise WbcError(
                f"unknown loop variant {item!r}: give pacing/carrier[/N], pacings {', '.join(PACINGS)}, "
                f"carriers {', '.join(NONRT_KINDS)}, N ≥ 1 (adopt a snapshot at most every N ticks)"
            )
        out.append((parts[0], parts[1], None if every is None else int(every)))
    if not out:
        raise WbcError("no loop variant given")
    return tuple(out)


def run_loop_bench(
    out_dir: Path,
    scenario: str = "paper-1",
    seconds: float = 15.0,
    rounds: int = 2,
    variants: tuple[Variant, ...] = DEFAULT_VARIANTS,
    backend: str | None = None,
    progress: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Run every variant ``rounds`` times, alternated; write and return ``DIR/loop_bench.json``'s object."""
    from controller.bench.cost import interactive_figures
    from controller.runtime.loop_options import LoopOptions
    from controller.scenarios.source import AssemblySource

    if seconds <= 1.0 or rounds < 1:
        raise WbcError(f"loop-bench needs --seconds > 1 and --rounds ≥ 1, got {seconds:g} and {rounds}")
    source = AssemblySource(scenario=scenario, backend=backend)
    runs: dict[str, list[dict[str, Any]]] = {name(v): [] for v in variants}
    for r in range(rounds):
        order = variants if r % 2 == 0 else tuple(reversed(variants))
        for variant in order:
            pacing, carrier, every = variant
            options = LoopOptions(
                source=source,
                deadline="hard",
                nonrt=carrier,
                spin_s=PACINGS[pacing],
                adopt_every=every,
                duration_s=seconds,
            )
            figures, details = interactive_figures(seconds, options)
            run = {
                **figures,
                "own_cores": details["load"]["own_cores"],
                "foreign_cores": details["load"]["foreign_cores"],
                "age_ticks_p50": details["age_ticks_p50"],
                "nonrt_ms": details["nonrt_ms"],
                "resyncs": details["resyncs"],
            }
            runs[name(variant)].append(run)
            progress(
                f"round {r + 1} {name(variant):24s} late {100 * run['late_fraction']:.3f} %  RTF "
                f"{run['real_time_factor']:.3f}  RT p50 {run['rt_p50']:.3f} ms  age p99 "
                f"{run['age_ticks_p99']:.0f}  own {run['own_cores']:.2f} cores  "
                f"other {run['foreign_cores']:.2f}"
            )
    result = {
        "scenario": scenario,
        "deadline": "hard",
        "seconds": seconds,
        "rounds": rounds,
        "median": {
            key: {k: statistics.median(run[k] for run in rs) for k in _FIGURES} for key, rs in runs.items()
        },
        "runs": runs,
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "loop_bench.json").write_text(json.dumps(result, indent=2, default=float) + "\n")
    return result


def add_parser(sub: Any) -> None:
    """The ``loop-bench`` subcommand's arguments."""
    p = sub.add_parser(
        "loop-bench",
        help="the paced loop per pacing and non-RT carrier, alternated: DIR/loop_bench.json",
    )
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--scenario", default="paper-1", help="scenario name or path (default: paper-1)")
    p.add_argument("--seconds", type=float, default=15.0, help="wall time of each run [s] (default: 15)")
    p.add_argument("--rounds", type=int, default=2, help="rounds over the variants, alternated (default: 2)")
    p.add_argument(
        "--variants",
        type=parse_variants,
        default=DEFAULT_VARIANTS,
        help="comma-separated pacing/carrier[/N], pacings "
        + ", ".join(PACINGS)
        + "; carriers process, thread; N: adopt a snapshot at most every N ticks",
    )
    p.add_argument("--backend", choices=("native", "python"), help="controller backend (default: scenario's)")


def main(args: argparse.Namespace) -> int:
    """Run the subcommand."""
    result = run_loop_bench(args.out, args.scenario, args.seconds, args.rounds, args.variants, args.backend)
    print(f"wrote {args.out}/loop_bench.json ({len(result['median'])} variants × {result['rounds']} rounds)")
    return 0


__all__ = [
    "DEFAULT_VARIANTS",
    "PACINGS",
    "Variant",
    "add_parser",
    "main",
    "name",
    "parse_variants",
    "run_loop_bench",
]

"""``wbc-studio``: the command line of WBC Studio.

Subcommands: ``headless`` (a scenario without a browser). The studio itself (bare command), ``controller``,
``server``, ``bench``, ``probe``, ``send`` and ``echo`` arrive with their issues.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from controller.errors import WbcError


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="wbc-studio", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command")
    h = sub.add_parser("headless", help="simulate a scenario without a browser and write results")
    h.add_argument("--scenario", required=True, help="scenario name (config/scenarios/NAME.toml) or path")
    h.add_argument("--weights", help="weight set name (priority, identical, …) or path to a weight file")
    h.add_argument("--method", help="controller method: proposed (default) or pinv")
    h.add_argument("--duration", type=float, help="simulated time [s] (default: the scenario's)")
    h.add_argument("--snapshot-every", type=int, help="non-RT snapshot refresh period [ticks]")
    h.add_argument("--decomposition", choices=["cod", "svd"], help="rank-revealing factorisation")
    h.add_argument("--out", type=Path, help="output directory (summary.json, timeseries.npz, PNGs)")
    h.add_argument("--quiet", action="store_true", help="no progress output")
    return p


def _headless(args: argparse.Namespace) -> int:
    from controller.headless import RunOptions, print_progress, run, write_outputs

    options = RunOptions(
        scenario=args.scenario,
        weights=args.weights,
        method=args.method,
        duration=args.duration,
        snapshot_every=args.snapshot_every,
        decomposition=args.decomposition,
    )
    result = run(options, None if args.quiet else print_progress)
    if not args.quiet:
        sys.stderr.write("\n")
    s = result.summary
    print(
        f"{s['scenario']} [{s['method']}, weights {s['weights']}]: {s['sim_time_s']:.2f} s simulated in "
        f"{s['wall_time_s']:.2f} s ({s['real_time_factor']:.2f}× real time), fell={s['fell']}, "
        f"QP failures={s['qp']['failures']}"
    )
    for name, fig in s["tasks"].items():
        parts = [f"{k}={v:.3g}" for k, v in fig.items() if k.endswith("_mean")]
        print(f"  {name:12s} " + "  ".join(parts))
    if args.out is not None:
        for path in write_outputs(result, args.out):
            print(f"  wrote {path}")
    return 1 if s["fell"] else 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``wbc-studio`` console script."""
    args = _parser().parse_args(argv)
    try:
        if args.command == "headless":
            return _headless(args)
        _parser().print_help()
        return 0
    except WbcError as exc:
        print(f"wbc-studio: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

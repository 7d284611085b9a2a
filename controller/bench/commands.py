"""The benchmark subcommands of ``wbc-studio``: ``bench``, ``compare``, ``checks``, ``contact-probe``,
``soak``, ``bus-bench``, ``load-bench``, ``encode-bench`` and ``loop-bench`` — their arguments and what
each prints (``controller/cli.py`` hands them over; each measurement lives in its own module here)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from controller.bench import loop_bench
from controller.errors import WbcError

#: The subcommands this module runs.
COMMANDS = (
    "bench", "compare", "checks", "contact-probe", "soak", "bus-bench", "load-bench", "encode-bench",
    "loop-bench",
)  # fmt: skip


def add_parsers(
    sub: Any, methods: list[str], method_help: str, backends: list[str], backend_help: str
) -> None:
    """The subcommands' arguments (``--method`` and ``--backend`` as the CLI spells them)."""
    b = sub.add_parser("bench", help="computation-cost benchmark (paper IV-D, Fig. 14): DIR/bench.json + PNG")
    b.add_argument("--out", type=Path, required=True, help="output directory")
    b.add_argument("--quick", action="store_true", help="short run (~20 s): fewer ticks, 5 s interactive")
    b.add_argument(
        "--method", choices=methods, default="proposed", help=method_help + "; Table 3 times all of them"
    )
    b.add_argument("--backend", choices=backends, help=backend_help)
    lb = sub.add_parser(
        "load-bench",
        help="scenario #1's CoM move beside busy loops, per snapshot-age bound, vs lock-step (JSON)",
    )
    lb.add_argument("--out", type=Path, required=True, help="output directory")
    lb.add_argument(
        "--runs",
        default="1,3,5,10",
        help="comma-separated max snapshot ages [ticks], or 'hard' for the hard deadline (default: 1,3,5,10)",
    )
    lb.add_argument("--stand", type=float, default=30.0, help="wall time standing before the move [s]")
    lb.add_argument("--busy", type=int, default=2, help="busy-looping processes beside the controller")
    lb.add_argument("--repeat", type=int, default=1, help="rounds over --runs (alternated)")
    loop_bench.add_parser(sub)
    m = sub.add_parser("compare", help="one scenario with several methods: overlay figures and a table")
    m.add_argument("--scenario", required=True, help="scenario name or path")
    m.add_argument(
        "--methods", default="proposed,qp,hqp", help="comma-separated methods (default: proposed,qp,hqp)"
    )
    m.add_argument("--weights", help="weight set for every method (default: each method's own)")
    m.add_argument("--duration", type=float, help="simulated time [s] (default: the scenario's)")
    m.add_argument("--backend", choices=backends, help=backend_help)
    m.add_argument(
        "--out", type=Path, default=Path("runs/compare"), help="output directory (default: runs/compare)"
    )
    c = sub.add_parser(
        "checks", help="the off-paper check scenarios (config/scenarios/checks) against their bars (JSON)"
    )
    c.add_argument("--out", type=Path, default=Path("runs/checks"), help="output directory")
    c.add_argument("--only", help="comma-separated check names (default: all)")
    c.add_argument("--short", action="store_true", help="end each run 1 s after its last move (the tests')")
    cp = sub.add_parser(
        "contact-probe", help="each contact in MuJoCo beside the QP's prediction, tick by tick (JSON)"
    )
    cp.add_argument("--scenario", required=True, help="scenario name or path")
    cp.add_argument("--from", dest="t_from", type=float, default=0.0, help="window start [s] (default: 0)")
    cp.add_argument("--to", dest="t_to", type=float, required=True, help="window end, the run's end [s]")
    cp.add_argument("--every", type=int, default=10, help="record every N-th tick (default: 10)")
    cp.add_argument("--out", type=Path, default=Path("runs/contact-probe"), help="output directory")
    so = sub.add_parser(
        "soak", help="random accepted targets for every commandable task, lock-step: does the robot stay up"
    )
    so.add_argument("--scenario", default="paper-1", help="scenario name or path (default: paper-1)")
    so.add_argument("--seconds", type=float, default=120.0, help="simulated time [s] (default: 120)")
    so.add_argument("--seed", type=int, default=0, help="seed of the targets and their times (default: 0)")
    so.add_argument("--only", help="comma-separated tasks or task.part (e.g. com,rhand_ori.orientation)")
    so.add_argument("--backend", choices=backends, help=backend_help)
    so.add_argument("--out", type=Path, default=Path("runs/soak"), help="output directory")
    bb = sub.add_parser(
        "bus-bench", help="late ticks with the state published vs not, one run: bus_bench.json"
    )
    bb.add_argument("--out", type=Path, required=True, help="output directory")
    bb.add_argument("--rate", type=float, default=1000.0, help="state rate while publishing [Hz]")
    bb.add_argument("--window", type=float, default=5.0, help="seconds per on/off window [s]")
    bb.add_argument("--windows", type=int, default=12, help="number of windows (off, on, off, …)")
    bb.add_argument("--listen", help="endpoint (default: a free loopback port)")
    bb.add_argument("--publisher", choices=["rt", "thread"], default="rt", help="who publishes (default: rt)")
    bb.add_argument("--backend", choices=backends, help=backend_help)
    eb = sub.add_parser(
        "encode-bench",
        help="the state encoder's time per sample, native and Python side by side: encode_bench.json",
    )
    eb.add_argument("--out", type=Path, required=True, help="output directory")
    eb.add_argument("--scenario", default="paper-1", help="scenario name or file (default: paper-1)")
    eb.add_argument("--ticks", type=int, default=4000, help="lock-step ticks to encode (default: 4000)")


def run(args: argparse.Namespace) -> int:
    """Run the benchmark subcommand ``args.command`` (one of :data:`COMMANDS`)."""
    handlers = {
        "bench": _bench,
        "compare": _compare,
        "checks": _checks,
        "contact-probe": _contact_probe,
        "soak": _soak,
        "bus-bench": _bus_bench,
        "load-bench": _load_bench,
        "encode-bench": _encode_bench,
        "loop-bench": loop_bench.main,
    }
    return handlers[args.command](args)


def _bus_bench(args: argparse.Namespace) -> int:
    import zenoh

    from controller.bench.bus_bench import run_bus_bench

    zenoh.init_log_from_env_or("error")
    from controller.bus.zenoh_config import free_endpoint

    endpoint = args.listen or free_endpoint()
    result = run_bus_bench(
        args.out,
        endpoint,
        args.rate,
        args.window,
        args.windows,
        lambda m: print(f"bus-bench: {m}", flush=True),
        args.publisher,
        args.backend,
    )
    off, on = result["publishing_off"]["late_fraction"], result["publishing_on"]["late_fraction"]
    cost, foreign = result["encode_and_publish_us_mean"], result["machine"]["foreign_cores"]
    print(
        f"late ticks: {100 * off:.3f} % without publishing, {100 * on:.3f} % publishing at "
        f"{result['rate_hz']:.0f} Hz ({cost:.0f} µs per sample, {result['samples_received']} of "
        f"{result['samples_published']} received); other processes used {foreign:.2f} cores; "
        f"wrote {args.out}/bus_bench.json"
    )
    return 0


def _load_bench(args: argparse.Namespace) -> int:
    import zenoh

    from controller.bench.load import run_load_bench

    zenoh.init_log_from_env_or("error")
    runs = [r.strip() for r in args.runs.split(",") if r.strip()]
    for r in runs:
        if r != "hard" and not r.isdigit():
            raise WbcError(f"--runs: {r!r} is neither a snapshot age in ticks nor 'hard'")
    result = run_load_bench(
        args.out, runs, args.stand, args.busy, args.repeat, lambda m: print(f"load-bench: {m}", flush=True)
    )
    ref = result["lockstep"]
    print(
        f"lock-step: CoM error mean {ref['com_error_mm']['mean']:.4f} max {ref['com_error_mm']['max']:.4f} mm"
    )
    for run in result["runs"]:
        print(
            f"{' '.join(run['extra_arguments']):24s} rtf {run['rtf']['measured']:.3f}  "
            f"age max {run['age_ticks']['max']}  falls {run['events']['fell']}  "
            f"CoM error mean {run['com_error_mm']['mean']:.4f} max {run['com_error_mm']['max']:.4f} mm  "
            f"bounds passed beyond lock-step: {'; '.join(run['passed_beyond_lockstep']) or 'none'}"
        )
    print(f"wrote {args.out}/load_bench.json")
    return 0


def _encode_bench(args: argparse.Namespace) -> int:
    from controller.bench.encode_bench import run_encode_bench

    result = run_encode_bench(args.out, args.scenario, args.ticks)
    native, python = result["native"], result["python"]
    print(
        f"state encoder per sample, {result['ticks']} ticks of {result['scenario']}: native p50 "
        f"{native['p50_us']:.1f} µs (mean {native['mean_us']:.1f}), python p50 {python['p50_us']:.1f} µs "
        f"(mean {python['mean_us']:.1f}); other processes used {result['machine']['foreign_cores']:.2f} "
        f"cores; wrote {args.out}/encode_bench.json"
    )
    return 0


def _bench(args: argparse.Namespace) -> int:
    from controller.bench.cost import FULL, QUICK, run_bench, write_bench

    def progress(message: str) -> None:
        print(f"bench: {message}", file=sys.stderr, flush=True)

    bench, details = run_bench(
        QUICK if args.quick else FULL, progress=progress, method=args.method, backend=args.backend
    )
    for path in write_bench(args.out, bench, details):
        print(f"  wrote {path}")
    rt, nonrt = bench["rt_ms"]["by_contacts"]["3"], bench["nonrt_ms"]["by_contacts"]["3"]
    cod, inter = bench["cod_vs_svd"], bench["interactive"]
    backend = bench["backend"]
    print(f"RT, paper-1 tasks, 3 contacts ({backend}): p50 {rt['p50']:.3f} ms, p99 {rt['p99']:.3f} ms")
    print(
        f"non-RT, paper-1 tasks, 3 contacts ({backend}): p50 {nonrt['p50']:.3f} ms, p99 {nonrt['p99']:.3f} ms"
    )
    if "python" in bench:
        py, ratio = bench["python"], bench["native_vs_python"]
        py_rt, py_nonrt = py["rt_ms"]["by_contacts"]["3"], py["nonrt_ms"]["by_contacts"]["3"]
        print(
            f"the same on the Python backend, side by side: RT p50 {py_rt['p50']:.3f} ms, non-RT p50 "
            f"{py_nonrt['p50']:.3f} ms (native {ratio['rt_p50_ratio']:.1f}× and "
            f"{ratio['nonrt_p50_ratio']:.1f}× faster)"
        )
    print(
        f"COD vs SVD (SVD time / COD time): W {cod['w_ratio']:.2f}x, "
        f"whole snapshot {cod['snapshot_ratio']:.2f}x"
    )
    ratio3 = bench["table3_ratio"]
    backends = [b for b in (backend, "python") if b in ratio3]
    print(
        "Table 3, 5 tasks, hqp / proposed: "
        + ", ".join(f"{ratio3[b]:.1f}× {b} (own parts {ratio3[b + '_own']:.1f}×)" for b in backends)
        + f"; the paper {ratio3['paper']:.0f}×"
    )
    print(
        f"interactive {inter['duration_s']:g} s: {100 * inter['late_fraction']:.3f} % late, "
        f"real-time factor {inter['real_time_factor']:.3f}, snapshot age p99 {inter['age_ticks_p99']:g} ticks"
    )
    return 0


def _compare(args: argparse.Namespace) -> int:
    from controller.bench.compare import parse_methods, run_all, write_compare
    from controller.runtime.headless import RunOptions

    methods = parse_methods(args.methods)
    options = RunOptions(
        scenario=args.scenario, weights=args.weights, duration=args.duration, backend=args.backend
    )
    results = run_all(
        options, methods, progress=lambda m: print(f"compare: {m}", file=sys.stderr, flush=True)
    )
    for path in write_compare(results, args.out):
        print(f"  wrote {path}")
    print((args.out / "compare.md").read_text())
    return 1 if any(r.summary["fell"] for r in results.values()) else 0


def _checks(args: argparse.Namespace) -> int:
    from controller.bench.checks import check_paths, run_checks, write_checks

    paths = check_paths()
    if args.only:
        wanted = [n.strip() for n in args.only.split(",") if n.strip()]
        known = {p.stem: p for p in paths}
        unknown = [n for n in wanted if n not in known]
        if unknown:
            raise WbcError(f"--only: no check {', '.join(unknown)}; the checks are: {', '.join(known)}")
        paths = [known[n] for n in wanted]
    verdicts = run_checks(paths, args.short, progress=lambda m: print(f"checks: {m}", flush=True))
    path = write_checks(args.out, verdicts)
    passed = sum(v.passed for v in verdicts)
    print(f"{passed} of {len(verdicts)} checks pass; wrote {path}")
    return 0 if passed == len(verdicts) else 1


def _contact_probe(args: argparse.Namespace) -> int:
    from controller.bench.contact_probe import probe, write_probe

    result = probe(args.scenario, args.t_from, args.t_to, args.every)
    path = write_probe(args.out, result)
    worst: dict[str, float] = {}
    for sample in result["samples"]:
        for name, c in sample["contacts"].items():
            worst[name] = max(worst.get(name, 0.0), c["drift_rad"])
    drifts = ", ".join(f"{n} {v:.4f} rad" for n, v in worst.items())
    print(f"{len(result['samples'])} samples; largest contact-site rotation: {drifts}; wrote {path}")
    return 0


def _soak(args: argparse.Namespace) -> int:
    from controller.bench.soak import soak, write_soak

    only = tuple(n for n in (args.only or "").split(",") if n)
    result = soak(args.scenario, args.seconds, args.seed, args.backend, only)
    path = write_soak(result, args.out)
    fall = result["fall"]
    verdict = "stood" if fall is None else f"fell at t = {fall['t_s']:.2f} s ({fall['cause']})"
    print(
        f"{result['accepted']} targets accepted, {result['rejected']} rejected; the robot {verdict}; "
        f"{result['qp_failures']} QP failures; wrote {path}"
    )
    return 0 if fall is None and result["qp_failures"] == 0 else 1

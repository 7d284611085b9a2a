"""``wbc-studio``: the command line of WBC Studio.

Bare ``wbc-studio`` runs the studio: the controller (spawned) and the web page (``server/cli_studio.py``).
Subcommands: ``headless`` (a scenario without a browser), ``controller`` (sim + control paced at 1 kHz as a
Zenoh peer until Ctrl-C, a status line per second), ``server`` (the web page alone, a client of a running
controller), ``send``, ``echo`` and ``probe`` (clients of a running controller), ``bench`` (the
computation-cost benchmark), ``bus-bench`` and ``load-bench`` (the controller publishing, and beside busy
loops), ``compare`` (one scenario with several methods, overlay figures and a table).
"""

from __future__ import annotations

import argparse
import faulthandler
import sys
from pathlib import Path

from controller.errors import WbcError

#: ``--method`` values (``controller.scenarios.assembly.METHODS_AVAILABLE``; spelled out here to keep
#: start-up light).
_METHODS = ["proposed", "pinv", "qp", "hqp"]
_METHOD_HELP = (
    "controller method: proposed (the paper, default), pinv (pseudo-inverse J̃, IV-A-3), "
    "qp (weighted QP-WBC, V-A), hqp (one QP per priority level, V-B)"
)
#: ``--backend`` values (``controller.wbc.native.BACKENDS``).
_BACKENDS = ["native", "python"]
_BACKEND_HELP = "native (the C++ core) or python (the reference implementation); default: the scenario's"


def _parser() -> argparse.ArgumentParser:
    from server.cli_studio import add_server_parser, add_studio_arguments

    p = argparse.ArgumentParser(prog="wbc-studio", description=__doc__.splitlines()[0])
    add_studio_arguments(p)
    sub = p.add_subparsers(dest="command")
    add_server_parser(sub)
    h = sub.add_parser("headless", help="simulate a scenario without a browser and write results")
    h.add_argument("--scenario", required=True, help="scenario name (config/scenarios/NAME.toml) or path")
    h.add_argument("--weights", help="weight set name (priority, identical, …) or path to a weight file")
    h.add_argument("--method", choices=_METHODS, help=_METHOD_HELP)
    h.add_argument("--duration", type=float, help="simulated time [s] (default: the scenario's)")
    h.add_argument("--snapshot-every", type=int, help="non-RT snapshot refresh period [ticks]")
    h.add_argument("--decomposition", choices=["cod", "svd"], help="rank-revealing factorisation")
    h.add_argument("--backend", choices=_BACKENDS, help=_BACKEND_HELP)
    h.add_argument(
        "--pipelined",
        action=argparse.BooleanOptionalAction,
        help="use each snapshot N ticks after its state, computed by a worker process on the other core "
        "(deterministic; default: the scenario's [controller] pipelined)",
    )
    h.add_argument(
        "--in-process",
        action="store_true",
        help="with --pipelined: compute the snapshots in this process (the same numbers, slower)",
    )
    h.add_argument("--out", type=Path, help="output directory (summary.json, timeseries.npz, PNGs)")
    h.add_argument("--quiet", action="store_true", help="no progress output")
    h.add_argument(
        "--async",
        dest="run_async",
        choices=["fast", "paced"],
        help="run the real RT thread and non-RT worker instead of lock-step: as fast as possible or at 1 kHz",
    )
    _deadline_arguments(h, "with --async: ")
    _controller_parser(sub)
    _client_parsers(sub)
    b = sub.add_parser("bench", help="computation-cost benchmark (paper IV-D, Fig. 14): DIR/bench.json + PNG")
    b.add_argument("--out", type=Path, required=True, help="output directory")
    b.add_argument("--quick", action="store_true", help="short run (~20 s): fewer ticks, 5 s interactive")
    b.add_argument(
        "--method", choices=_METHODS, default="proposed", help=_METHOD_HELP + "; Table 3 times all of them"
    )
    b.add_argument("--backend", choices=_BACKENDS, help=_BACKEND_HELP)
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
    from controller.bench import loop_bench

    loop_bench.add_parser(sub)
    m = sub.add_parser("compare", help="one scenario with several methods: overlay figures and a table")
    m.add_argument("--scenario", required=True, help="scenario name or path")
    m.add_argument(
        "--methods", default="proposed,qp,hqp", help="comma-separated methods (default: proposed,qp,hqp)"
    )
    m.add_argument("--weights", help="weight set for every method (default: each method's own)")
    m.add_argument("--duration", type=float, help="simulated time [s] (default: the scenario's)")
    m.add_argument("--backend", choices=_BACKENDS, help=_BACKEND_HELP)
    m.add_argument(
        "--out", type=Path, default=Path("runs/compare"), help="output directory (default: runs/compare)"
    )
    return p


def _deadline_arguments(parser: argparse.ArgumentParser, prefix: str = "") -> None:
    parser.add_argument(
        "--deadline",
        choices=["soft", "hard"],
        help=prefix + "soft (default): simulated time waits for the controller, so a slow computer slows the "
        "robot down instead of making it fall; hard: never wait, like a real robot",
    )
    parser.add_argument(
        "--max-snapshot-age",
        type=int,
        help=prefix + "soft deadline: the oldest dynamics snapshot a tick may step the simulation with "
        "[ticks], 0-1000 (default: 0, the snapshot of the tick's own state: lock-step physics)",
    )


def _controller_parser(sub: argparse._SubParsersAction) -> None:
    c = sub.add_parser(
        "controller", help="sim + controller paced at 1 kHz as a Zenoh peer (state, config, commands)"
    )
    c.add_argument(
        "--config", type=Path, help="controller settings (TOML: scenario, weights, state_rate_hz, …)"
    )
    c.add_argument("--scenario", help="scenario name or path (default: paper-1)")
    c.add_argument(
        "--zenoh", type=Path, help="Zenoh settings (JSON5; default: config/zenoh/controller.json5)"
    )
    c.add_argument("--listen", help="endpoint to listen on instead of the file's, e.g. tcp/127.0.0.1:7500")
    c.add_argument(
        "--rate",
        type=float,
        help="state samples per second [Hz], 1-1000 (default: 1000 on the native backend, 500 on python)",
    )
    c.add_argument(
        "--publisher", choices=["rt", "thread"], help="who publishes a sample (default: rt, the RT thread)"
    )
    c.add_argument("--duration", type=float, help="stop after this much simulated time [s] (default: never)")
    c.add_argument("--weights", help="weight set name or path")
    c.add_argument("--method", choices=_METHODS, help=_METHOD_HELP)
    c.add_argument("--decomposition", choices=["cod", "svd"], help="rank-revealing factorisation")
    c.add_argument("--backend", choices=_BACKENDS, help=_BACKEND_HELP)
    c.add_argument(
        "--nonrt",
        choices=["process", "thread"],
        help="non-RT carrier (default: thread on the native backend, process on the python one)",
    )
    c.add_argument(
        "--rt-priority",
        type=int,
        help="SCHED_FIFO priority of the RT thread, 1-99, 0: none (default: 50 and the non-RT thread 49 on "
        "the native backend where the OS allows it; none on python; nice -20 on both)",
    )
    c.add_argument(
        "--no-spin",
        action="store_true",
        help="sleep to each due time (default: spin its last 0.1 ms on the native backend, the whole "
        "slack on the python one)",
    )
    c.add_argument(
        "--nonrt-nice", type=int, help="nice value of the non-RT worker, -20..19 (below 0 needs CAP_SYS_NICE)"
    )
    c.add_argument(
        "--nonrt-delay",
        type=float,
        default=0.0,
        help="studies: sleep this long after each snapshot [s], to emulate a slower non-RT computer",
    )
    c.add_argument(
        "--nonrt-priority",
        type=int,
        help="SCHED_FIFO priority of the non-RT thread, 1-99, 0: none (default: 49 on the native backend "
        "where the OS allows it)",
    )
    _deadline_arguments(c)


def _controller(args: argparse.Namespace) -> int:
    from controller.bus.serve import ControllerSettings, load_settings, merge, run
    from controller.runtime.loop_options import LoopOptions

    if args.duration is not None and not args.duration > 0:
        raise WbcError(f"--duration must be a positive number of seconds, got {args.duration}")
    base = load_settings(args.config) if args.config is not None else ControllerSettings()
    settings = merge(
        base,
        scenario=args.scenario,
        weights=args.weights,
        method=args.method,
        decomposition=args.decomposition,
        backend=args.backend,
        state_rate_hz=args.rate,
        zenoh=args.zenoh,
        listen=args.listen,
        publisher=args.publisher,
        deadline=args.deadline,
        max_snapshot_age=args.max_snapshot_age,
    )
    defaults = LoopOptions()
    fifo = args.rt_priority is not None and args.rt_priority > 0  # asked for: a FIFO thread must sleep
    options = LoopOptions(
        nonrt=args.nonrt,  # None: the backend's (LoopOptions.for_backend)
        duration_s=args.duration,
        rt_priority=args.rt_priority,  # None: the backend's (LoopOptions.for_backend)
        # a SCHED_FIFO thread must sleep: the kernel throttles RT threads that busy-wait at 95 % of a CPU
        spin_s=0.0 if fifo or args.no_spin else None,
        nonrt_nice=defaults.nonrt_nice if args.nonrt_nice is None else args.nonrt_nice,
        nonrt_priority=args.nonrt_priority,  # None: the backend's
        nonrt_delay_s=args.nonrt_delay,
    )
    return run(settings, options, lambda line: print(line, flush=True))


def _client_parsers(sub: argparse._SubParsersAction) -> None:
    def common(p: argparse.ArgumentParser) -> None:
        p.add_argument("--connect", help="controller endpoint (default: tcp/127.0.0.1:7447)")
        p.add_argument("--robot", help="robot name (default: the one controller that answers)")
        p.add_argument("--wait", type=float, default=5.0, help="wait this long for the controller [s]")

    s = sub.add_parser("send", help="send one command to a running controller and print its event")
    s.add_argument("kind", help="target, weight, preset, gains, method or control")
    s.add_argument("args", nargs="*", help="e.g. 'com 0.0 0.02 0.88', 'rhand_pos 1e5', 'identical', 'pause'")
    s.add_argument("--json", help="send this JSON text as the payload instead of building one from ARGS")
    s.add_argument("--id", help="command id echoed in the event (default: generated)")
    common(s)
    r = sub.add_parser("probe", help="measure a running controller: DIR/probe.json (rate, latency, effect)")
    r.add_argument("--out", type=Path, required=True, help="output directory")
    r.add_argument("--listen-time", type=float, default=5.0, help="how long to count state samples [s]")
    common(r)
    bb = sub.add_parser(
        "bus-bench", help="late ticks with the state published vs not, one run: bus_bench.json"
    )
    bb.add_argument("--out", type=Path, required=True, help="output directory")
    bb.add_argument("--rate", type=float, default=1000.0, help="state rate while publishing [Hz]")
    bb.add_argument("--window", type=float, default=5.0, help="seconds per on/off window [s]")
    bb.add_argument("--windows", type=int, default=12, help="number of windows (off, on, off, …)")
    bb.add_argument("--listen", help="endpoint (default: a free loopback port)")
    bb.add_argument("--publisher", choices=["rt", "thread"], default="rt", help="who publishes (default: rt)")
    bb.add_argument("--backend", choices=_BACKENDS, help=_BACKEND_HELP)
    eb = sub.add_parser(
        "encode-bench",
        help="the state encoder's time per sample, native and Python side by side: encode_bench.json",
    )
    eb.add_argument("--out", type=Path, required=True, help="output directory")
    eb.add_argument("--scenario", default="paper-1", help="scenario name or file (default: paper-1)")
    eb.add_argument("--ticks", type=int, default=4000, help="lock-step ticks to encode (default: 4000)")
    e = sub.add_parser("echo", help="print the controller's state at a readable rate")
    e.add_argument(
        "--fields", default="", help="comma-separated field names or parts of names (e.g. com,cop)"
    )
    e.add_argument("--rate", type=float, default=5.0, help="lines per second [Hz] (default: 5)")
    e.add_argument("--count", type=int, help="stop after this many lines (default: until Ctrl-C)")
    common(e)


def _send(args: argparse.Namespace) -> int:
    import json

    import zenoh

    from controller.bus.client import command_payload, fetch_config, new_id, send
    from controller.bus.zenoh_config import open_client

    zenoh.init_log_from_env_or("error")
    command_id = args.id or new_id()
    payload = args.json.encode() if args.json is not None else None
    if payload is None:
        payload = json.dumps(command_payload(args.kind, args.args, command_id)).encode()
    session = open_client(args.connect, args.wait)
    try:
        controller = fetch_config(session, args.robot, args.wait)
        event = send(session, controller.keys, args.kind, payload, command_id)
    finally:
        session.close()
    if event is None:
        print(f"send: no answer to {command_id} (a payload without this id is answered under its own id)")
        return 3
    print(json.dumps(event, ensure_ascii=False))
    return 0 if event["kind"] == "accepted" else 1


def _probe(args: argparse.Namespace) -> int:
    import zenoh

    from controller.bench.probe import measure, write_probe
    from controller.bus.client import fetch_config
    from controller.bus.zenoh_config import open_client

    zenoh.init_log_from_env_or("error")
    session = open_client(args.connect, args.wait)
    try:
        controller = fetch_config(session, args.robot, args.wait)
        result = measure(session, controller, args.listen_time, lambda m: print(f"probe: {m}", flush=True))
    finally:
        session.close()
    path = write_probe(args.out, result)
    lat, eff = result["latency_ms"], result["command_effect_ms"]
    print(
        f"state {result['state_rate_hz']:.1f} Hz, latency p50 {lat['p50']:.3f} ms p99 {lat['p99']:.3f} ms, "
        f"command effect p50 {eff['p50']:.2f} ms p99 {eff['p99']:.2f} ms, "
        f"bad input rejected: {result['bad_input_rejected']}; wrote {path}"
    )
    return 0 if result["bad_input_rejected"] else 1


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


def _echo(args: argparse.Namespace) -> int:
    import zenoh

    from controller.bus.client import echo, fetch_config
    from controller.bus.zenoh_config import open_client

    zenoh.init_log_from_env_or("error")
    session = open_client(args.connect, args.wait)
    try:
        controller = fetch_config(session, args.robot, args.wait)
        fields = [f.strip() for f in args.fields.split(",") if f.strip()]
        return echo(session, controller, fields, args.rate, args.count, lambda s: print(s, flush=True))
    except KeyboardInterrupt:
        return 0
    finally:
        session.close()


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


def _headless(args: argparse.Namespace) -> int:
    from controller.runtime.headless import RunOptions, print_progress, run, write_outputs

    options = RunOptions(
        scenario=args.scenario,
        weights=args.weights,
        method=args.method,
        duration=args.duration,
        snapshot_every=args.snapshot_every,
        decomposition=args.decomposition,
        backend=args.backend,
        pipelined=args.pipelined,
        snapshot_worker=not args.in_process,
    )
    progress = None if args.quiet else print_progress
    if args.run_async is None:
        if args.deadline is not None or args.max_snapshot_age is not None:
            raise WbcError(
                "--deadline and --max-snapshot-age apply to --async runs only (a lock-step run computes "
                "every snapshot on its schedule and never outruns it)"
            )
        result = run(options, progress)
    else:
        from controller.runtime.loop import run_async
        from controller.runtime.loop_options import LoopOptions

        defaults = LoopOptions()
        result = run_async(
            options,
            paced=args.run_async == "paced",
            progress=progress,
            deadline=args.deadline or defaults.deadline,
            max_snapshot_age=(
                defaults.max_snapshot_age if args.max_snapshot_age is None else args.max_snapshot_age
            ),
        )
    if not args.quiet:
        sys.stderr.write("\n")
    s = result.summary
    print(
        f"{s['scenario']} [{s['method']}, weights {s['weights']}]: {s['sim_time_s']:.2f} s simulated in "
        f"{s['wall_time_s']:.2f} s ({s['real_time_factor']:.2f}× real time), fell={s['fell']}, "
        f"QP failures={s['qp']['failures']}"
    )
    if s["fell"]:
        print(f"  the robot fell at t = {s['fell_at_s']:.2f} s ({s['fall_cause']})")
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
        if args.command == "controller":
            from controller.runtime import sigterm

            try:  # a crash prints every thread's stack to stderr (the controller's log)
                faulthandler.enable()
            except (OSError, ValueError):  # a stderr without a file descriptor (captured, in tests)
                pass
            sigterm.hold()  # a clean stop from here on, also during the imports (runtime/sigterm.py)
            sigterm.stop_with_parent()  # spawned by the studio: stop when it dies, even by SIGKILL
            try:
                return _controller(args)
            except KeyboardInterrupt:
                print("controller: stopped during start-up", flush=True)
                return 0
            finally:
                sigterm.release()
        if args.command == "bench":
            return _bench(args)
        if args.command == "compare":
            return _compare(args)
        if args.command == "send":
            return _send(args)
        if args.command == "echo":
            return _echo(args)
        if args.command == "probe":
            return _probe(args)
        if args.command == "bus-bench":
            return _bus_bench(args)
        if args.command == "load-bench":
            return _load_bench(args)
        if args.command == "encode-bench":
            return _encode_bench(args)
        if args.command == "loop-bench":
            from controller.bench import loop_bench

            return loop_bench.main(args)
        if args.command == "server":
            from server.cli_studio import run_server

            return run_server(args)
        from server.cli_studio import run_studio

        return run_studio(args)
    except WbcError as exc:
        print(f"wbc-studio: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

"""``wbc-studio``: the command line of WBC Studio.

Bare ``wbc-studio`` runs the studio: the controller (spawned) and the web page (``server/cli_studio.py``).
Subcommands: ``headless`` (a scenario without a browser), ``controller`` (sim + control paced at 1 kHz as a
Zenoh peer until Ctrl-C, a status line per second), ``server`` (the web page alone, a client of a running
controller), ``send``, ``echo`` and ``probe`` (clients of a running controller), and the measurements of
``controller/bench/commands.py``: ``bench`` (the computation-cost benchmark), ``bus-bench``, ``load-bench``,
``encode-bench`` and ``loop-bench`` (the controller publishing, beside busy loops, its state encoder, its
pacing and carriers), ``compare`` (one scenario with several methods, overlay figures and a table).
"""

from __future__ import annotations

import argparse
import faulthandler
import sys
from pathlib import Path

from controller.bench import commands as bench_commands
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
    bench_commands.add_parsers(sub, _METHODS, _METHOD_HELP, _BACKENDS, _BACKEND_HELP)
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
    fifo = args.rt_priority is not None and args.rt_priority > 0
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
        if args.command == "send":
            return _send(args)
        if args.command == "echo":
            return _echo(args)
        if args.command == "probe":
            return _probe(args)
        if args.command in bench_commands.COMMANDS:
            return bench_commands.run(args)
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

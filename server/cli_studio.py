"""Command line of the web studio: bare ``wbc-studio`` (controller + web), ``wbc-studio server`` (web only).

``wbc-studio`` spawns the controller as its own process (``python -m controller.cli controller``, in a new
session so that Ctrl-C reaches only this process), serves the page and prints its URL; Ctrl-C or SIGTERM
stops the web side, then the controller (SIGTERM, its clean stop; SIGKILL if it has not exited in 15 s).
``wbc-studio server`` runs the web side alone as a Zenoh client of a running controller, possibly on
another machine (``--connect tcp/HOST:7447``).
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import time
from types import FrameType

from controller.runtime.sigterm import popen_holding_sigterm
from server.bridge import DEFAULT_CONNECT, DEFAULT_ROBOT

DEFAULT_PORT = 8080
_STOP_WAIT_S = 15.0  # [s] wait after SIGTERM before SIGKILL


def port_number(text: str) -> int:
    """argparse type of ``--port``: a TCP port, 1–65535 (:func:`server.app.check_port`)."""
    from server.app import StudioError, check_port

    try:
        return check_port(int(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number: allowed 1–65535") from None
    except StudioError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_studio_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the bare command (the studio: controller + web)."""
    # own dests: subcommands have options of the same names, and their defaults would win
    parser.add_argument(
        "--host",
        dest="studio_host",
        default="127.0.0.1",
        help="interface of the web page (default: 127.0.0.1)",
    )
    parser.add_argument(
        "--port",
        dest="studio_port",
        type=port_number,
        default=DEFAULT_PORT,
        help="port of the web page (default: 8080)",
    )
    parser.add_argument(
        "--scenario", dest="studio_scenario", default="paper-1", help="scenario the controller loads"
    )
    parser.add_argument(
        "--deadline",
        dest="studio_deadline",
        choices=["soft", "hard"],
        default="soft",
        help="soft (default): simulated time waits for the controller, a slow computer slows the robot down "
        "instead of making it fall; hard: never wait, like a real robot",
    )
    parser.add_argument(
        "--listen",
        dest="studio_listen",
        default=DEFAULT_CONNECT,
        help=f"Zenoh endpoint the controller listens on (default: {DEFAULT_CONNECT})",
    )


def add_server_parser(sub: argparse._SubParsersAction) -> None:
    """The ``server`` subcommand: the web side alone, a Zenoh client of a running controller."""
    s = sub.add_parser("server", help="the web studio alone, connected to a running controller over Zenoh")
    s.add_argument(
        "--connect", default=DEFAULT_CONNECT, help=f"controller's Zenoh endpoint (default: {DEFAULT_CONNECT})"
    )
    s.add_argument("--host", default="127.0.0.1", help="interface of the web page (default: 127.0.0.1)")
    s.add_argument(
        "--port", type=port_number, default=DEFAULT_PORT, help="port of the web page (default: 8080)"
    )
    s.add_argument(
        "--robot", default=DEFAULT_ROBOT, help=f"robot name in the keys (default: {DEFAULT_ROBOT})"
    )


def _raise_interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


def run_server(args: argparse.Namespace) -> int:
    """``wbc-studio server``: serve the page until Ctrl-C."""
    from server.app import AppOptions, StudioApp

    app = StudioApp(AppOptions(host=args.host, port=args.port, connect=args.connect, robot=args.robot))
    signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        app.start()
        print(f"WBC Studio: {app.url} (controller at {args.connect})", flush=True)
        if app.port_note:
            print(f"wbc-studio: {app.port_note}", flush=True)
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        print("wbc-studio: stopping", flush=True)
    finally:
        app.stop()
    return 0


def stop_process(child: subprocess.Popen[bytes]) -> int:
    """SIGTERM (the controller's clean stop, also when SIGINT is ignored), then SIGKILL; the exit code."""
    if child.poll() is None:
        child.send_signal(signal.SIGTERM)
        try:
            child.wait(timeout=_STOP_WAIT_S)
        except subprocess.TimeoutExpired:
            child.kill()
    return child.wait()


def controller_command(args: argparse.Namespace) -> list[str]:
    """The command line of the controller that bare ``wbc-studio`` spawns (scenario, endpoint, deadline)."""
    command = [sys.executable, "-m", "controller.cli", "controller", "--scenario", args.studio_scenario]
    return [*command, "--listen", args.studio_listen, "--deadline", args.studio_deadline]


def run_studio(args: argparse.Namespace) -> int:
    """Bare ``wbc-studio``: spawn the controller, serve the page, stop both on Ctrl-C."""
    from server.app import AppOptions, StudioApp

    command = controller_command(args)
    signal.signal(signal.SIGTERM, _raise_interrupt)
    # SIGTERM held from the child's first instant: stop_process's SIGTERM is then a clean stop even while
    # the controller still starts (controller/runtime/sigterm.py)
    child = popen_holding_sigterm(command, stdout=subprocess.DEVNULL, start_new_session=True)
    app = StudioApp(AppOptions(host=args.studio_host, port=args.studio_port, connect=args.studio_listen))
    code = 0
    try:
        app.start()
        print(
            f"WBC Studio: {app.url}  (controller pid {child.pid}, {args.studio_scenario}; Ctrl-C stops)",
            flush=True,
        )
        if app.port_note:
            print(f"wbc-studio: {app.port_note}", flush=True)
        while child.poll() is None:
            time.sleep(0.25)
        print(f"wbc-studio: the controller exited with code {child.returncode}", file=sys.stderr, flush=True)
        code = 1
    except KeyboardInterrupt:
        print("wbc-studio: stopping", flush=True)
    finally:
        try:
            app.stop()
        finally:  # the controller runs in its own session: nothing else would stop it
            controller_code = stop_process(child)
    print(f"wbc-studio: stopped (controller exit code {controller_code})", flush=True)
    return code

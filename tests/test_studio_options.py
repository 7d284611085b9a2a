"""Where the web studio serves its page: a bad port or host is a clear error at once (viser alone waits
forever: it retries 1000 ports on an unbindable host and its thread dies on a port above 65535), and a port
in use is reported as the port actually served. A real viser server on loopback; no browser needed.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from collections.abc import Callable
from pathlib import Path

import pytest

from controller.bus.zenoh_config import free_endpoint, free_port
from controller.runtime.machine import running_controllers
from server.app import AppOptions, StudioApp, StudioError

ROOT = Path(__file__).resolve().parents[1]


def within(seconds: float, call: Callable[[], object], what: str) -> None:
    """Run ``call`` and fail, instead of hanging the suite, if it takes longer than ``seconds``; its
    exception, if any, is raised here."""
    failure: list[BaseException] = []

    def run() -> None:
        try:
            call()
        except BaseException as exc:  # re-raised in the test's thread
            failure.append(exc)

    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    worker.join(seconds)
    assert not worker.is_alive(), f"{what} did not return within {seconds:g} s"
    if failure:
        raise failure[0]


@pytest.mark.parametrize("port", [-1, 65536, 99999])
def test_a_port_outside_the_tcp_range_is_refused_naming_it(port: int) -> None:
    with pytest.raises(StudioError, match=rf"port {port}.*1–65535"):
        AppOptions(port=port)


def test_a_host_that_is_not_this_machine_is_refused_at_start_not_left_hanging() -> None:
    app = StudioApp(AppOptions(host="192.0.2.1", port=free_port(), connect=free_endpoint()))  # TEST-NET-1
    with pytest.raises(StudioError, match=r"192\.0\.2\.1.*127\.0\.0\.1"):
        within(10.0, app.start, "start() on a host of another machine")
    app.stop()  # nothing was started: stop is still safe


def test_a_port_in_use_is_served_on_the_next_free_one_and_the_url_says_which() -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = int(taken.getsockname()[1])
        app = StudioApp(AppOptions(port=port, connect=free_endpoint()))
        within(10.0, app.start, "start() on a port in use")
        try:
            assert app.port != port
            assert app.url == f"http://127.0.0.1:{app.port}"
            assert app.port_note == f"port {port} is in use: serving on {app.port}"
            with urllib.request.urlopen(app.url, timeout=10) as response:
                assert response.status == 200
        finally:
            app.stop()


def test_without_a_controller_the_page_is_served_at_once_says_it_waits_and_stops() -> None:
    app = StudioApp(AppOptions(port=free_port(), connect=free_endpoint()))  # nobody listens there
    within(10.0, app.start, "start() without a controller")
    try:
        with urllib.request.urlopen(app.url, timeout=10) as response:
            assert response.status == 200
        time.sleep(1.5)  # a few attempts to open the session
        assert app.link == "waiting" and app.built is None and not app.bridge.is_open
    finally:
        within(8.0, app.stop, "stop() while no controller answers")


def test_studio_server_without_a_controller_prints_its_url_and_stops_on_ctrl_c() -> None:
    port = free_port()
    command = [
        sys.executable,
        "-m",
        "controller.cli",
        "server",
        "--port",
        str(port),
        "--connect",
        free_endpoint(),
    ]
    child = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert child.stdout is not None
        lines: list[str] = []
        deadline = time.monotonic() + 60.0
        while not any(line.startswith("WBC Studio: http://127.0.0.1:") for line in lines):
            assert time.monotonic() < deadline and child.poll() is None, f"no URL printed: {lines}"
            lines.append(child.stdout.readline())
        child.send_signal(signal.SIGINT)
        assert child.wait(timeout=30) == 0
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()


def test_the_command_line_refuses_a_bad_port_before_starting_anything() -> None:
    command = [sys.executable, "-m", "controller.cli", "--port", "99999", "--listen", free_endpoint()]
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert "99999" in done.stderr and "1–65535" in done.stderr, done.stderr


def _running(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (Linux /proc)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux: /proc, PR_SET_PDEATHSIG")
def test_a_killed_studio_does_not_leave_its_controller_running() -> None:
    """Bare ``wbc-studio`` starts its controller in a session of its own, so nothing else would stop it: a
    studio killed with SIGKILL (no ``finally`` runs) must still take its running controller with it."""
    port, endpoint = free_port(), free_endpoint()
    command = [sys.executable, "-m", "controller.cli", "--port", str(port), "--listen", endpoint]
    studio = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    controller = -1
    try:
        assert studio.stdout is not None
        lines: list[str] = []
        deadline = time.monotonic() + 120.0
        while not (found := re.search(r"controller pid (\d+)", lines[-1] if lines else "")):
            assert time.monotonic() < deadline and studio.poll() is None, f"no controller pid: {lines}"
            lines.append(studio.stdout.readline())
        controller = int(found[1])
        host, listen_port = endpoint.removeprefix("tcp/").rsplit(":", 1)
        while True:  # until the controller listens: it runs, its start-up is over
            assert time.monotonic() < deadline and _running(controller), "the controller did not listen"
            try:
                socket.create_connection((host, int(listen_port)), timeout=1.0).close()
                break
            except OSError:
                time.sleep(0.2)
        assert controller in [c.pid for c in running_controllers()]  # the census the suite's header prints
        studio.kill()
        studio.wait(timeout=10)
        deadline = time.monotonic() + 30.0
        while _running(controller):
            assert time.monotonic() < deadline, f"controller {controller} runs 30 s after its studio died"
            time.sleep(0.2)
        assert controller not in [c.pid for c in running_controllers()]
    finally:
        if studio.poll() is None:
            studio.kill()
            studio.wait()
        if controller > 0 and _running(controller):
            os.kill(controller, signal.SIGKILL)


def test_the_studio_hands_its_deadline_to_the_controller_it_spawns() -> None:
    from controller.cli import _parser
    from server.cli_studio import controller_command

    for argv, deadline in (([], "soft"), (["--deadline", "hard"], "hard")):
        command = controller_command(_parser().parse_args(argv))
        assert command[command.index("--deadline") + 1] == deadline
        controller = _parser().parse_args(command[3:])  # what the spawned `controller.cli` parses
        assert controller.command == "controller" and controller.deadline == deadline
    with pytest.raises(SystemExit):
        _parser().parse_args(["--deadline", "firm"])

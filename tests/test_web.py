"""The web studio in a real browser: a real controller process (Zenoh peer on a free port), the real viser
server (free port) and Debian Chromium driven by playwright (design.md §8).

The controller's state is read back with this test's own Zenoh client, never through the studio. Without
chromium (or playwright) the tests skip with a message; with ``WBC_REQUIRE_BROWSER=1`` (set by ``.ci/run``)
that skip is a failure. One controller, one studio and one browser are shared by the module (the tests
run in file order; the last one kills and restarts the controller).
"""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh

from controller.bus.zenoh_config import free_endpoint, free_port
from controller.runtime.machine import LoadMeter, running_controllers
from controller.runtime.sigterm import popen_holding_sigterm
from server.app import StudioApp, connected_studio
from server.browser import (
    SCENE_CANVAS,
    SMALL_VIEWPORT,
    BrowserMissing,
    canvas_stddev,
    chromium,
    chromium_path,
    open_live_page,
    project,
)
from server.gizmos import GIZMO_SCALE_M

ROOT = Path(__file__).resolve().parents[1]
ROBOT = "comanplus"
SCENE = SCENE_CANVAS


def _require_browser() -> None:
    try:
        chromium_path()
        import playwright.sync_api  # noqa: F401
    except (BrowserMissing, ImportError) as exc:
        if os.environ.get("WBC_REQUIRE_BROWSER") == "1":
            pytest.fail(f"browser tests required (WBC_REQUIRE_BROWSER=1) but: {exc}")
        pytest.skip(f"browser tests need Debian chromium and playwright: {exc}")


class Probe:
    """This test's own Zenoh client: the controller's config and newest state record."""

    def __init__(self, endpoint: str) -> None:
        doc = {
            "mode": "client",
            "connect": {"endpoints": [endpoint], "timeout_ms": -1},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        }
        self.session = zenoh.open(zenoh.Config.from_json5(json.dumps(doc)))
        self.states = self.session.declare_subscriber(f"wbc/{ROBOT}/state", zenoh.handlers.RingChannel(16))
        self.dtype: np.dtype | None = None

    def fetch_config(self, timeout: float = 30.0) -> dict[str, Any]:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for reply in self.session.get(f"wbc/{ROBOT}/config", timeout=1.0):
                if reply.ok is not None:
                    config = json.loads(reply.ok.payload.to_bytes())
                    layout = config["state_layout"]
                    self.dtype = np.dtype(
                        {
                            "names": [f["name"] for f in layout["fields"]],
                            "formats": [(f["dtype"], tuple(f["shape"])) for f in layout["fields"]],
                            "offsets": [f["offset"] for f in layout["fields"]],
                            "itemsize": layout["itemsize"],
                        }
                    )
                    return config
            time.sleep(0.2)
        raise AssertionError("the controller's config queryable did not answer")

    def latest(self, timeout: float = 5.0) -> np.void:
        assert self.dtype is not None
        end, last = time.monotonic() + timeout, None
        while last is None and time.monotonic() < end:
            while (sample := self.states.try_recv()) is not None:
                last = sample
            if last is None:
                time.sleep(0.01)
        assert last is not None, "no state from the controller"
        return np.frombuffer(last.payload.to_bytes(), dtype=self.dtype)[0]

    def wait_for(self, predicate: Callable[[np.void], bool], timeout: float, what: str) -> np.void:
        end = time.monotonic() + timeout
        record = self.latest()
        while not predicate(record):
            assert time.monotonic() < end, f"timed out waiting for {what}"
            time.sleep(0.05)
            record = self.latest()
        return record

    def close(self) -> None:
        self.session.close()


class Controller:
    """``wbc-studio controller`` as a child process on a fixed endpoint (restartable on the same one)."""

    def __init__(self) -> None:
        self.endpoint = free_endpoint()
        self.process: subprocess.Popen[bytes] | None = None

    def start(self) -> None:
        command = [sys.executable, "-m", "controller.cli", "controller", "--listen", self.endpoint]
        # a session of its own, as `wbc-studio` starts it: in this process's session (one Linux autogroup) its
        # RT thread, busy-waiting at nice −20, starved the studio and playwright here (render loop 10–17 Hz
        # instead of 40, the first playwright call on the page up to 10 s). It stops with this process
        # (controller/runtime/sigterm.py), so a killed test run leaves no controller behind.
        self.process = popen_holding_sigterm(
            command, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
        )

    def kill(self) -> None:
        assert self.process is not None
        self.process.kill()
        self.process.wait(timeout=10)

    def stop(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    _require_browser()
    with chromium(SMALL_VIEWPORT) as context:
        yield context


@pytest.fixture(scope="module")
def controller(browser: Any) -> Iterator[Controller]:
    ctl = Controller()
    ctl.start()
    yield ctl
    ctl.stop()


@pytest.fixture(scope="module")
def probe(controller: Controller) -> Iterator[Probe]:
    p = Probe(controller.endpoint)
    p.config = p.fetch_config()  # type: ignore[attr-defined]
    yield p
    p.close()


@pytest.fixture(scope="module")
def studio(controller: Controller, probe: Probe) -> Iterator[StudioApp]:
    with connected_studio(controller.endpoint) as app:
        yield app


@pytest.fixture(scope="module")
def page(browser: Any, studio: StudioApp) -> Any:
    return open_live_page(browser, studio.url, timeout_ms=60_000)


@pytest.fixture(autouse=True)
def diagnose_a_failure(request: pytest.FixtureRequest) -> Iterator[None]:
    """After a failed test, print what the machine, the studio and the page were doing (pytest shows it
    under the failure, so a CI log says whether the host was starved, the studio slow or the page stuck)."""
    yield
    report = getattr(request.node, "report_call", None)
    if report is None or not report.failed:
        return
    meter = LoadMeter()
    meter.start()
    time.sleep(1.0)
    meter.stop()
    lines = [
        f"machine: load {os.getloadavg()[0]:.1f}, {meter.busy_cores:.2f} cores busy and "
        f"{meter.steal_cores:.2f} stolen over 1 s",
        *(f"controller pid {c.pid}: {c.age_s:.0f} s old, {c.cpu_s:.0f} s CPU" for c in running_controllers()),
    ]
    if "studio" in request.fixturenames:
        app: StudioApp = request.getfixturevalue("studio")
        frame_ms = np.asarray(app.frame_ms) if app.frame_ms else np.full(1, np.nan)
        lines.append(
            f"studio: link {app.link}, render {app.render_hz():.1f} Hz, {app.frames_total} frames, Python "
            f"per frame p50 {np.percentile(frame_ms, 50):.1f} / max {frame_ms.max():.1f} ms"
        )
    if "page" in request.fixturenames:
        page = request.getfixturevalue("page")
        start = time.monotonic()
        try:
            page.wait_for_function("() => true", timeout=20_000)
            lines.append(f"page: a script ran after {time.monotonic() - start:.2f} s")
        except Exception as exc:  # the diagnosis must not raise in its turn
            lines.append(f"page: no script ran within 20 s ({type(exc).__name__})")
    print("\n".join(["diagnosis of the failure:", *lines]))


def _number_input(page: Any, label: str) -> Any:
    """The text box of a viser number or slider row with this label."""
    row = page.locator("div", has=page.get_by_text(label, exact=True)).filter(has=page.locator("input")).last
    return row.locator("input").last


def test_page_draws_the_robot_and_one_slider_per_weight(page: Any, studio: StudioApp, probe: Probe) -> None:
    assert studio.built is not None
    time.sleep(1.0)  # a few frames at the robot's pose
    assert canvas_stddev(page) > 8.0, "the 3-D canvas is (nearly) blank"
    for task in probe.config["tasks"]:  # type: ignore[attr-defined]
        assert page.get_by_text(f"H{task['priority']} {task['name']}", exact=True).count() == 1
    assert page.get_by_text("H_m+1 contacts", exact=True).count() == 1
    assert page.locator(".uplot").count() >= 8


def test_weight_field_sets_the_controllers_weight(page: Any, probe: Probe) -> None:
    box = _number_input(page, "H2 rhand_pos")
    box.fill("5")
    box.press("Enter")
    record = probe.wait_for(lambda r: abs(float(r["task.rhand_pos.weight"]) - 1e5) < 1.0, 30.0, "H2 = 1e5")
    assert float(record["task.com.weight"]) > 1e5  # the others are untouched
    box.fill("9")  # back to the paper's H2 for the tests that move the robot
    box.press("Enter")
    probe.wait_for(lambda r: abs(float(r["task.rhand_pos.weight"]) - 1e9) < 1e3, 30.0, "H2 = 1e9")


def test_rejected_gain_is_shown_and_reverted(page: Any, probe: Probe) -> None:
    kp = float(probe.latest()["task.com.kp"])
    box = _number_input(page, "com kp")
    box.fill("-5")
    box.press("Enter")
    page.get_by_text("rejected", exact=False).first.wait_for(timeout=30_000)
    end = time.monotonic() + 30
    while float(box.input_value() or "nan") != kp:
        assert time.monotonic() < end, f"the field kept {box.input_value()!r}, controller has {kp}"
        time.sleep(0.1)
    assert float(probe.latest()["task.com.kp"]) == kp


def _wait(condition: Callable[[], bool], timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < end, f"timed out waiting for {what}"
        time.sleep(0.05)


def test_dragging_the_com_gizmo_moves_the_target_and_the_com(
    page: Any, studio: StudioApp, probe: Probe
) -> None:
    assert studio.built is not None and studio.server is not None
    gizmo = next(g for g in studio.built.gizmos.gizmos if g.group.key == "com")
    clients = list(studio.server.get_clients().values())
    assert clients, "the page's client is not registered"
    camera = clients[-1].camera
    origin = np.asarray(gizmo.handle.position, dtype=float)
    camera.position = origin + np.array([1.0, -0.6, 0.15])  # close up, so that the arrow is ~70 px long
    camera.look_at = origin
    time.sleep(2.0)  # the client reports its new camera back
    canvas = page.locator(SCENE).bounding_box()
    scale = camera.image_width / canvas["width"]
    start = probe.latest()
    start_goal = np.asarray(start["task.com.goal"], dtype=float)
    # grab the z arrow of the translation gizmo on its shaft and pull it down by 40 mm
    grab = origin + np.array([0.0, 0.0, 0.6 * GIZMO_SCALE_M])
    drop = grab + np.array([0.0, 0.0, -0.04])
    a, b = project(camera, grab) / scale, project(camera, drop) / scale
    moved = lambda r: float(r["task.com.goal"][2]) < start_goal[2] - 0.01  # noqa: E731
    record = None
    for _ in range(3):  # on a loaded machine a stale link hides the gizmo for a moment: drag again
        _wait(lambda: studio.link == "alive" and gizmo.handle.visible, 30.0, "the gizmo to show")
        page.mouse.move(canvas["x"] + a[0], canvas["y"] + a[1])
        page.mouse.down()
        for s in np.linspace(0.0, 1.0, 12)[1:]:
            p = a + s * (b - a)
            page.mouse.move(canvas["x"] + p[0], canvas["y"] + p[1])
            time.sleep(0.02)
        page.mouse.up()
        try:
            record = probe.wait_for(moved, 15.0, "the CoM goal to move down")
            break
        except AssertionError:
            continue
    assert record is not None, (
        f"three drags did not move the CoM goal; sent: {studio.built.gizmos.drag_log[-3:]}"
    )
    goal = np.asarray(record["task.com.goal"], dtype=float)
    np.testing.assert_allclose(goal[:2], start_goal[:2], atol=2e-3)  # a z arrow moves z only
    assert goal[2] > start_goal[2] - 0.1, f"goal {goal}: a runaway, not the 40 mm dragged"
    com0 = float(start["com"][2])
    end = time.monotonic() + 30.0
    com = float(probe.latest()["com"][2])
    while com > com0 - min(5e-3, 0.5 * (com0 - goal[2])):  # the simulated CoM goes down after its goal
        assert time.monotonic() < end, f"CoM z {com:.4f} m, was {com0:.4f} m, goal {goal[2]:.4f} m"
        time.sleep(0.05)
        com = float(probe.latest()["com"][2])


def test_two_pages_follow_the_same_robot(browser: Any, page: Any, studio: StudioApp, probe: Probe) -> None:
    second = open_live_page(browser, studio.url, timeout_ms=60_000)
    try:
        box = _number_input(page, "H3 trunk_ori")
        box.fill("4")
        box.press("Enter")
        probe.wait_for(lambda r: abs(float(r["task.trunk_ori.weight"]) - 1e4) < 1.0, 30.0, "H3 = 1e4")
        other = _number_input(second, "H3 trunk_ori")
        end = time.monotonic() + 30
        while other.input_value() != "4":
            assert time.monotonic() < end, f"the second page shows H3 = {other.input_value()!r}"
            time.sleep(0.1)
    finally:
        second.close()


def test_lost_controller_shows_a_banner_and_a_restart_clears_it(
    page: Any, studio: StudioApp, controller: Controller, probe: Probe
) -> None:
    epoch = studio.bridge.epoch
    controller.kill()
    page.get_by_text("Controller lost", exact=False).first.wait_for(state="visible", timeout=30_000)
    assert studio.link == "lost"
    assert studio.built is not None and not any(g.handle.visible for g in studio.built.gizmos.gizmos)
    controller.start()
    _wait(lambda: studio.link == "alive", 90.0, "the studio to see the controller again")
    page.get_by_text("Controller lost", exact=False).first.wait_for(state="hidden", timeout=30_000)
    assert studio.bridge.epoch > epoch  # config fetched again
    end = time.monotonic() + 30
    while not all(g.handle.visible for g in studio.built.gizmos.gizmos):
        assert time.monotonic() < end, "the gizmos did not come back"
        time.sleep(0.1)


def test_bare_command_serves_the_page_and_ctrl_c_stops_both() -> None:
    port, endpoint = free_port(), free_endpoint()
    command = [sys.executable, "-m", "controller.cli", "--port", str(port), "--listen", endpoint]
    studio = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=lambda: [lines.put(x) for x in studio.stdout or ()], daemon=True).start()
        seen: list[str] = []
        while not any(f"http://127.0.0.1:{port}" in line for line in seen):
            seen.append(lines.get(timeout=180))
        with urllib.request.urlopen(f"http://127.0.0.1:{port}", timeout=10) as response:
            assert response.status == 200
        studio.send_signal(signal.SIGINT)
        studio.wait(timeout=60)
        time.sleep(0.2)
        out = "".join(seen) + "".join(lines.get() for _ in range(lines.qsize()))
        assert studio.returncode == 0, out
        assert "controller exit code 0" in out, out
    finally:
        if studio.poll() is None:
            studio.kill()

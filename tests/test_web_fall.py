"""A fall and a slowdown in a real browser: the fall banner with the sim time and the cause, the plots frozen
at the fall, the Reset button under the banner that brings the robot back standing; and the status block
saying how much slower than real time the controller runs, and why.

As test_web.py: a real controller process (its own session, a free loopback port) running a scenario in
which a CoM target 0.12 m forward, past the toes, is accepted (tests/falls.py), the real studio, Debian
Chromium; the controller's state is read back with this test's own Zenoh client, never through the studio.
The slowdown test runs a second controller allowed no older snapshot than its own state's
(``--max-snapshot-age 0``): every tick waits for the non-RT side, so it is slower than real time whatever
the machine.
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from controller.bus.zenoh_config import free_endpoint
from controller.runtime.sigterm import popen_holding_sigterm
from controller.runtime.slowdown import CAUSES
from server.app import StudioApp, connected_studio
from server.browser import SMALL_VIEWPORT, chromium, open_live_page
from server.plots import SAMPLE_S
from tests.falls import FAR_FORWARD, wide_com_workspace
from tests.test_web import ROBOT, Probe, _require_browser

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    _require_browser()
    with chromium(SMALL_VIEWPORT) as context:
        yield context


@contextmanager
def spawned(*extra: str) -> Iterator[str]:
    """``wbc-studio controller`` with ``extra`` arguments on a free loopback endpoint, in a session of its own
    as `wbc-studio` starts it (test_web.py's Controller says why); stopped with Ctrl-C."""
    endpoint = free_endpoint()
    command = [sys.executable, "-m", "controller.cli", "controller", "--listen", endpoint, *extra]
    process = popen_holding_sigterm(
        command, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
    )
    try:
        yield endpoint
    finally:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


@contextmanager
def probe_of(endpoint: str) -> Iterator[Probe]:
    """This test's own client of the controller, with its config fetched."""
    p = Probe(endpoint)
    p.config = p.fetch_config()  # type: ignore[attr-defined]
    try:
        yield p
    finally:
        p.close()


# the fall test's controller, studio and page end with it: the slowdown test then runs beside nothing else
@pytest.fixture()
def endpoint(browser: Any, tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    with spawned("--scenario", str(wide_com_workspace(tmp_path_factory.mktemp("fall")))) as endpoint:
        yield endpoint


@pytest.fixture()
def probe(endpoint: str) -> Iterator[Probe]:
    with probe_of(endpoint) as p:
        yield p


@pytest.fixture()
def studio(endpoint: str, probe: Probe) -> Iterator[StudioApp]:
    with connected_studio(endpoint) as app:
        yield app


def test_a_fall_shows_its_banner_freezes_the_plots_and_reset_brings_the_robot_back(
    browser: Any, studio: StudioApp, probe: Probe
) -> None:
    page = open_live_page(browser, studio.url, timeout_ms=60_000)
    causes = probe.config["runtime"]["fall_causes"]  # type: ignore[attr-defined]
    standing = probe.latest()
    assert np.isnan(standing["fell_t"])
    assert page.get_by_text("The robot fell", exact=False).count() == 0
    goal = np.asarray(standing["task.com.goal"]) + FAR_FORWARD
    body = json.dumps({"task": "com", "position": goal.tolist(), "id": "away"})
    probe.session.put(f"wbc/{ROBOT}/cmd/target", body)
    down = probe.wait_for(lambda r: np.isfinite(r["fell_t"]), 120.0, "the fall")
    sentence = f"The robot fell at t = {float(down['fell_t']):.2f} s ({causes[int(down['fall_cause'])]})"
    page.get_by_text(f"{sentence} — Reset", exact=True).wait_for(state="visible", timeout=60_000)
    reset = page.get_by_role("button", name="Reset the robot")
    assert reset.is_visible()
    # the plots stay at the fall while the simulation goes on
    probe.wait_for(lambda r: float(r["t"]) > float(down["fell_t"]) + 0.5, 60.0, "time after the fall")
    time.sleep(0.5)  # a few frames of the studio
    assert studio.built is not None
    t, _ = studio.built.plots.history.ordered()
    assert t.size > 10 and float(t[-1]) <= float(down["fell_t"]) + 1e-9
    assert float(t[-1]) > float(down["fell_t"]) - 2 * SAMPLE_S - 0.05  # frozen at the fall, not before
    reset.click()
    up = probe.wait_for(lambda r: np.isnan(r["fell_t"]) and float(r["t"]) > 1.0, 60.0, "1 s after the reset")
    assert abs(float(up["com"][2]) - float(standing["com"][2])) < 0.01  # standing again
    assert int(up["fall_cause"]) == -1
    # the banner goes (the event log below keeps its line "fell: The robot fell at …")
    page.get_by_text(f"{sentence} — Reset", exact=True).wait_for(state="hidden", timeout=30_000)
    assert not reset.is_visible()
    t, _ = studio.built.plots.history.ordered()
    assert t.size > 10 and float(t[-1]) < float(down["fell_t"])  # plotting again, from the reset's t = 0
    page.close()


def test_the_status_block_says_the_controller_is_slowed_down_and_why(browser: Any) -> None:
    with (
        # a non-RT side 2 ms slower per snapshot: the soft deadline then slows the robot down on any machine
        spawned("--max-snapshot-age", "0", "--nonrt-delay", "0.002") as endpoint,
        probe_of(endpoint) as probe,
        connected_studio(endpoint) as app,
    ):
        assert probe.config["runtime"]["max_snapshot_age"] == 0  # type: ignore[attr-defined]
        slow = probe.wait_for(lambda r: np.isfinite(r["rtf"]), 60.0, "the first status window")
        assert float(slow["rtf"]) < 0.98 and CAUSES[int(slow["slowdown"])] == "snapshot"
        page = open_live_page(browser, app.url, timeout_ms=60_000)
        line = page.get_by_text(
            re.compile(
                r"slowed to \d\.\d\d× real time: waiting for the dynamics snapshot \(non-RT p50 [\d.]+ ms\)"
            )
        )
        line.first.wait_for(state="visible", timeout=60_000)
        shown = re.search(r"slowed to (\d\.\d\d)× real time", line.first.inner_text())
        assert shown is not None and float(shown.group(1)) < 0.98
        assert "deadline soft" in line.first.inner_text()
        assert probe.latest()["slowdown"] == CAUSES.index("snapshot")  # still: every tick waits
        page.close()

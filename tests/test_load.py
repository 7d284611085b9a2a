"""A loaded machine slows the simulated robot down and never makes it fall (issue 15, "Done when" item 1).

Two busy-looping processes of the test's own (nice 0, each bounded in time, killed by pid on the way out)
share the 2 cores with ``wbc-studio controller`` (soft deadline), which stands for ``WBC_LOAD_STAND_S``
seconds of wall time (30 by default) and then runs scenario #1's CoM move; every state sample is read over
Zenoh (``controller/bench/load.py``). The same scenario lock-step is the reference.

The first test runs the controller time-shared (``--rt-priority 0 --nonrt-priority 0``, as on a machine
that refuses SCHED_FIFO): the busy loops slow it down, and it says why. The second runs it at its defaults:
where the OS grants SCHED_FIFO its two threads keep real time beside the same loops.
``wbc-studio load-bench`` runs the same measurement for several snapshot-age bounds.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from controller.bench.load import com_move_scenario, live_figures, lockstep_figures, passed_beyond

STAND_S = float(os.environ.get("WBC_LOAD_STAND_S", "30"))  # [s] of wall time standing before the move


@pytest.mark.slow
@pytest.mark.load
def test_beside_two_busy_loops_the_robot_slows_down_says_why_and_does_not_fall(tmp_path: Path) -> None:
    scenario = com_move_scenario(tmp_path)
    reference, contacts = lockstep_figures(scenario)
    assert not reference["fell"] and reference["qp_failures"] == 0
    time_shared = ("--rt-priority", "0", "--nonrt-priority", "0")
    live = live_figures(scenario, contacts, STAND_S, 2, time_shared, tmp_path / "controller.log")
    figures = json.dumps(live, indent=1)
    assert live["finished"], f"the CoM move did not end within its time: {figures}"
    assert live["deadline"] == "soft" and live["busy_nice"] == [0, 0]
    assert live["events"]["fell"] == 0 and live["fell_t"] == [], figures
    assert live["events"]["sim_diverged"] == 0, figures
    assert passed_beyond(live, reference) == [], figures
    assert live["age_ticks"]["max"] <= live["max_snapshot_age"], figures  # the soft deadline's promise
    assert live["rtf"]["measured"] < 1.0 and live["rtf"]["reported_median"] < 1.0, figures
    slowed = sum(n for cause, n in live["slowdown"].items() if cause != "none")
    assert slowed > live["slowdown"]["none"], figures  # most samples under load name a cause
    assert live["status_lines_slowed"] > 0 and live["last_slowed_line"].startswith("slowed to "), figures
    assert live["exit_code"] == 0, (tmp_path / "controller.log").read_text()[-3000:]


@pytest.mark.slow
@pytest.mark.load
def test_beside_two_busy_loops_the_fifo_controller_keeps_real_time(tmp_path: Path) -> None:
    if not _fifo_granted():
        pytest.skip("this machine refuses SCHED_FIFO (no CAP_SYS_NICE): the controller runs time-shared")
    scenario = com_move_scenario(tmp_path)
    reference, contacts = lockstep_figures(scenario)
    live = live_figures(scenario, contacts, 5.0, 2, (), tmp_path / "controller.log")
    figures = json.dumps(live, indent=1)
    assert live["finished"] and live["events"]["fell"] == 0 and live["fell_t"] == [], figures
    assert passed_beyond(live, reference) == [], figures
    assert live["age_ticks"]["max"] <= live["max_snapshot_age"], figures
    assert live["rtf"]["measured"] > 0.95, figures  # time-shared: 0.48 beside the same loops
    assert live["exit_code"] == 0, (tmp_path / "controller.log").read_text()[-3000:]


def _fifo_granted() -> bool:
    """Whether this process may put a thread at SCHED_FIFO (tried on a thread of its own, then undone)."""
    import threading

    granted: list[bool] = []

    def attempt() -> None:
        try:
            os.sched_setscheduler(threading.get_native_id(), os.SCHED_FIFO, os.sched_param(1))
            os.sched_setscheduler(threading.get_native_id(), os.SCHED_OTHER, os.sched_param(0))
            granted.append(True)
        except (AttributeError, OSError):
            granted.append(False)

    thread = threading.Thread(target=attempt)
    thread.start()
    thread.join()
    return granted[0]

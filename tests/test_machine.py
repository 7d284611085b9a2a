"""The machine census the benchmarks quote: every process's CPU time, and the cores groups of them used."""

from __future__ import annotations

import os
import subprocess
import sys
import time

from controller.runtime.machine import cpu_shares, is_controller, processes

BUSY = "import time\nend = time.monotonic() + 1.5\nwhile time.monotonic() < end: pass\n"


def test_a_busy_child_uses_about_one_core_and_an_idle_sleeper_none() -> None:
    """A child spinning for the whole window counts ~1 core (a 2-core machine may give it less when other
    work runs), a sleeping one ~0, and the census knows both by pid."""
    busy = subprocess.Popen([sys.executable, "-c", BUSY])
    idle = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(1.5)"])
    try:
        time.sleep(0.2)  # both interpreters started
        before, start = processes(), time.monotonic()
        time.sleep(1.0)
        after, wall = processes(), time.monotonic() - start
        names = {busy.pid: "busy", idle.pid: "idle", os.getpid(): "me"}
        shares = cpu_shares(before, after, wall, lambda p: names.get(p.pid, "other"))
        assert 0.5 < shares["busy"] <= 1.05, shares
        assert shares["idle"] < 0.05, shares
        assert list(shares.values()) == sorted(shares.values(), reverse=True)
    finally:
        for child in (busy, idle):
            child.kill()
            child.wait()


def test_controller_command_lines_are_told_apart() -> None:
    assert is_controller("/venv/bin/python -m controller.cli controller --listen tcp/127.0.0.1:7447")
    assert is_controller("/venv/bin/python /venv/bin/wbc-studio controller")
    assert not is_controller("timeout 60 python -m controller.cli controller")  # its python child counts
    assert not is_controller("/venv/bin/python -m controller.cli headless --scenario controller")
    assert not is_controller("vim controller.py")

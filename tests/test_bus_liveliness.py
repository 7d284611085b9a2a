"""Liveliness over real Zenoh sessions: a SIGKILLed controller's token disappears (within the 1 s lease) and
a client that keeps waiting finds the restarted controller again, with its state (the controllers run the
non-RT side as a thread: no worker process to spawn or to leave behind)."""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import zenoh

from controller.bus.zenoh_config import free_endpoint
from tests.bus_harness import (
    START_TIMEOUT_S,
    client,
    connect,
    newest,
    spawn_controller,
    stop_controller,
)


def test_liveliness_follows_a_killed_and_restarted_controller(tmp_path: Path) -> None:
    endpoint = free_endpoint()
    light = ("--rate", "100", "--nonrt", "thread")  # no worker process: quicker to start and to kill
    first = spawn_controller(endpoint, *light, log=tmp_path / "first.log")
    second: subprocess.Popen[bytes] | None = None
    try:
        with client(endpoint) as session:
            ctl = connect(session)
            alive = session.liveliness().declare_subscriber(
                ctl.keys.alive, zenoh.handlers.FifoChannel(64), history=True
            )
            state = session.declare_subscriber(ctl.keys.state, zenoh.handlers.RingChannel(1))
            token = _next_kind(alive, START_TIMEOUT_S)
            assert token == zenoh.SampleKind.PUT
            first.send_signal(signal.SIGKILL)
            first.wait(10.0)
            assert _next_kind(alive, 10.0) == zenoh.SampleKind.DELETE  # within the 1 s lease (and slack)
            second = spawn_controller(endpoint, *light, log=tmp_path / "second.log")
            assert _next_kind(alive, START_TIMEOUT_S) == zenoh.SampleKind.PUT  # the same session finds it
            first_tick = newest(ctl, state, START_TIMEOUT_S)["tick"]
            assert first_tick >= 0
            alive.undeclare()
            state.undeclare()
        assert stop_controller(second) == 0
    finally:
        for p in (first, second):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()


def _next_kind(sub: Any, timeout_s: float) -> object:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        sample = sub.try_recv()
        if sample is not None:
            return sample.kind
        time.sleep(0.01)
    raise AssertionError("no liveliness change")

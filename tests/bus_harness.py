"""A controller in a spawned subprocess on a free loopback port, and a client session to it (bus tests)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from controller.bus.client import Controller, fetch_config
from controller.bus.zenoh_config import open_client
from controller.runtime.sigterm import popen_holding_sigterm

ROOT = Path(__file__).resolve().parents[1]
NICE = ("--nonrt-nice", "-5") if os.geteuid() == 0 else ()
START_TIMEOUT_S = 120.0  # [s] a controller builds its model and spawns its worker (slow on a busy machine)


def spawn_controller(endpoint: str, *extra: str, log: Path | None = None) -> subprocess.Popen[bytes]:
    """``python -m controller.cli controller --listen ENDPOINT ...`` with cwd = the repository root."""
    out = open(log, "wb") if log is not None else subprocess.DEVNULL
    return popen_holding_sigterm(  # as the studio spawns it: SIGTERM is a clean stop from the start
        # --no-spin: sleep through the slack instead of busy-waiting, which leaves the CPU to the worker
        # process and to the other test processes on this shared 2-core machine; the worker at nice −5
        # keeps the snapshot young when other programs load the machine (best effort without the right)
        [
            sys.executable,
            "-m",
            "controller.cli",
            "controller",
            "--listen",
            endpoint,
            "--no-spin",
            *NICE,
            *extra,
        ],
        cwd=ROOT,
        stdout=out,
        stderr=subprocess.STDOUT,
    )


def stop_controller(process: subprocess.Popen[bytes], timeout_s: float = 30.0) -> int:
    """SIGTERM, wait; SIGKILL if it hangs (then the test that called this fails on the return code)."""
    if process.poll() is None:
        process.terminate()
        try:
            return process.wait(timeout_s)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(10.0)
            return -9999
    return int(process.returncode)


@contextmanager
def client(endpoint: str, timeout_s: float | None = START_TIMEOUT_S) -> Iterator[zenoh.Session]:
    """A client session (closed on exit)."""
    session = open_client(endpoint, timeout_s)
    try:
        yield session
    finally:
        session.close()


def connect(session: zenoh.Session) -> Controller:
    """The controller's config (waits until it answers)."""
    return fetch_config(session, None, START_TIMEOUT_S)


def collect(sub: Any, seconds: float) -> list[bytes]:
    """Every sample a FIFO subscriber delivers within ``seconds``."""
    out: list[bytes] = []
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        sample = sub.try_recv()
        if sample is None:
            time.sleep(0.002)
        else:
            out.append(sample.payload.to_bytes())
    return out


def wait_for(sub: Any, predicate: Callable[[bytes], bool], timeout_s: float) -> bytes | None:
    """The first sample satisfying ``predicate`` within ``timeout_s``, or None."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        sample = sub.try_recv()
        if sample is None:
            time.sleep(0.002)
            continue
        payload = sample.payload.to_bytes()
        if predicate(payload):
            return payload
    return None


def record(ctl: Controller, payload: bytes) -> np.void:
    """One state record."""
    return np.frombuffer(payload, dtype=ctl.dtype, count=1)[0]


def newest(ctl: Controller, sub: Any, timeout_s: float = 10.0) -> np.void:
    """The newest state sample of a ring subscriber (waits for one)."""
    deadline = time.monotonic() + timeout_s
    latest = None
    while time.monotonic() < deadline:
        sample = sub.try_recv()
        if sample is not None:
            latest = sample
        elif latest is not None:
            return record(ctl, latest.payload.to_bytes())
        else:
            time.sleep(0.002)
    raise AssertionError("no state sample arrived")


def put(session: zenoh.Session, ctl: Controller, kind: str, obj: object) -> None:
    """Send one command (reliable, blocking congestion control)."""
    payload = obj if isinstance(obj, bytes) else json.dumps(obj).encode()
    session.put(ctl.keys.command(kind), payload, congestion_control=zenoh.CongestionControl.BLOCK)

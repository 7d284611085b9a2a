"""``wbc-studio probe --out DIR``: measure a running controller over Zenoh and write ``DIR/probe.json``.

- ``state_rate_hz``: state samples received per second of wall time over the listening window;
- ``latency_ms``: arrival wall-clock time (stamped by a subscriber callback on Zenoh's thread) − the
  sample's ``stamp`` (set just before publishing), p50/p99;
- ``command_effect_ms``: a CoM target command sent (± 2 mm around its goal, then back) → the first state
  sample whose ``last_command_id`` is that command's id, p50/p99;
- ``bad_input_rejected``: several invalid commands, each answered by a ``rejected`` event with its id while
  the goals, weights, gains, method and the applied-command count stay as they were.

Both ends read the same clock (one machine); across machines the latency needs synchronised clocks.
"""

from __future__ import annotations

import json
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from controller.bus.client import ClientError, Controller
from controller.bus.state_record import decode

PROBE_COMMANDS = 20  # target commands timed
COMMAND_SPACING_S = 0.15  # [s] between timed commands
STEP_M = 0.002  # [m] CoM target offset of the timed commands

#: Invalid commands of the bad-input check: (kind, payload) — each must be rejected with its id.
BAD_INPUT: tuple[tuple[str, bytes], ...] = (
    ("target", b'{"id": "bad-1", "task": "no_such_task", "position": [0, 0, 1]}'),
    ("target", b'{"id": "bad-2", "task": "com", "position": [0, NaN, 1]}'),
    ("target", b'{"id": "bad-3", "task": "com", "position": [0.0, 0.0, 9.0]}'),
    ("target", b'{"id": "bad-4", "task": "com", "position": [0.0, 0.0]}'),
    ("weight", b'{"id": "bad-5", "task": "com", "value": 1e20}'),
    ("gains", b'{"id": "bad-6", "task": "com", "kp": -1}'),
    ("control", b'{"id": "bad-7", "action": "self_destruct"}'),
    ("preset", b'{"id": "bad-8", "name": 42}'),
)


def _percentiles(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"p50": None, "p99": None}
    array = np.asarray(values)
    return {"p50": float(np.percentile(array, 50)), "p99": float(np.percentile(array, 99))}


def _unchanged(ctl: Controller, before: np.void, after: np.void) -> list[str]:
    """Fields that commands can change and that differ between two samples."""
    changed = []
    for name in ctl.dtype.names or ():
        watched = name.endswith((".goal", ".weight", ".kp", ".kv")) or name in (
            "contact_weight",
            "method",
            "paused",
            "commands_applied",
        )
        if watched and not np.array_equal(before[name], after[name]):
            changed.append(name)
    return changed


def _put(session: zenoh.Session, ctl: Controller, kind: str, payload: bytes) -> None:
    session.put(ctl.keys.command(kind), payload, congestion_control=zenoh.CongestionControl.BLOCK)


def measure(
    session: zenoh.Session,
    ctl: Controller,
    listen_s: float = 5.0,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run the three measurements against the controller ``ctl`` answers for; return probe.json's object."""
    say = progress or (lambda _: None)
    arrivals: deque[tuple[float, float, bytes]] = deque()

    def arrived(sample: zenoh.Sample) -> None:  # on Zenoh's thread: stamp the arrival, nothing else
        arrivals.append((time.time(), time.perf_counter(), sample.payload.to_bytes()))

    # a callback subscriber stamps each sample when it arrives, however late this thread polls; it is
    # undeclared in the finally below (a callback still declared at exit would hang the interpreter)
    state = session.declare_subscriber(ctl.keys.state, arrived)
    events = session.declare_subscriber(ctl.keys.events, zenoh.handlers.FifoChannel(1024))
    latest: list[np.void] = []
    latencies: list[float] = []
    seen: dict[bytes, float] = {}  # command id → perf_counter time of the first sample carrying it

    def drain(wait_s: float = 0.0) -> None:
        """Take every sample that arrived (after sleeping ``wait_s`` [s])."""
        if wait_s:
            time.sleep(wait_s)
        while arrivals:
            wall, perf, payload = arrivals.popleft()
            record = decode(ctl.dtype, payload)
            latencies.append((wall - float(record["stamp"])) * 1e3)
            ident = bytes(record["last_command_id"])
            if ident not in seen:
                seen[ident] = perf
            latest[:] = [record]

    try:
        say(f"listening to {ctl.keys.state} for {listen_s:g} s")
        deadline = time.perf_counter() + 10.0
        while not latest and time.perf_counter() < deadline:
            drain()
            time.sleep(0.01)
        if not latest:
            raise ClientError(f"no state sample on {ctl.keys.state} within 10 s")
        latencies.clear()
        start, count = time.perf_counter(), 0
        while time.perf_counter() - start < listen_s:
            before = len(latencies)
            drain(0.01)
            count += len(latencies) - before
        rate = count / (time.perf_counter() - start)

        say(f"timing {PROBE_COMMANDS} CoM target commands")
        goal = np.array(latest[-1]["task.com.goal"], dtype=float)
        effects: list[float] = []
        run = f"probe-{time.monotonic_ns() % 10**8}"
        for i in range(PROBE_COMMANDS + 1):
            last = i == PROBE_COMMANDS  # the last one puts the goal back
            offset = 0.0 if last else (STEP_M if i % 2 == 0 else -STEP_M)
            ident = f"{run}-{i}"
            position = (goal + np.array([0.0, offset, 0.0])).tolist()
            payload = json.dumps({"id": ident, "task": "com", "position": position}).encode()
            sent = time.perf_counter()
            _put(session, ctl, "target", payload)
            deadline = sent + (10.0 if last else 2.0)  # the last one must land before the bad-input check
            while ident.encode() not in seen and time.perf_counter() < deadline:
                drain(0.001)
            if ident.encode() in seen and not last:
                effects.append((seen[ident.encode()] - sent) * 1e3)
            time.sleep(COMMAND_SPACING_S)

        say(f"sending {len(BAD_INPUT)} invalid commands")
        time.sleep(0.5)
        drain()
        before_bad = latest[-1]
        while events.try_recv() is not None:
            pass
        rejected: set[str] = set()
        for kind, payload in BAD_INPUT:
            _put(session, ctl, kind, payload)
        deadline = time.perf_counter() + 5.0
        wanted = {json.loads(p.replace(b"NaN", b"0"))["id"] for _, p in BAD_INPUT}
        while rejected != wanted and time.perf_counter() < deadline:
            sample = events.try_recv()
            if sample is None:
                time.sleep(0.005)
                continue
            event = json.loads(sample.payload.to_bytes())
            if event.get("kind") == "rejected" and event.get("id") in wanted:
                rejected.add(event["id"])
        time.sleep(0.2)
        drain()
        changed = _unchanged(ctl, before_bad, latest[-1])
        return {
            "state_rate_hz": rate,
            "configured_rate_hz": ctl.config.get("state_rate_hz"),
            "latency_ms": _percentiles(latencies),
            "command_effect_ms": _percentiles(effects),
            "bad_input_rejected": rejected == wanted and not changed,
            "details": {
                "samples": len(latencies),
                "listen_s": listen_s,
                "commands_timed": len(effects),
                "commands_sent": PROBE_COMMANDS,
                "bad_inputs": len(BAD_INPUT),
                "bad_inputs_rejected": len(rejected),
                "changed_by_bad_input": changed,
                "robot": ctl.keys.robot,
            },
        }
    finally:
        state.undeclare()
        events.undeclare()


def write_probe(out_dir: Path, result: dict[str, Any]) -> Path:
    """``DIR/probe.json``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "probe.json"
    path.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    return path

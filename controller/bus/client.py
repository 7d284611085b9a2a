"""Command-line clients of a running controller: ``wbc-studio send`` and ``wbc-studio echo``.

Both are Zenoh clients (``config/zenoh/client.json5``: connect ``tcp/127.0.0.1:7447``, scouting off). They
find the controller through its config queryable (``wbc/*/config`` unless ``--robot`` names it), read the
state layout from the reply and decode samples with one ``numpy.frombuffer``.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import zenoh

from controller.bus.protocol import COMMAND_KINDS, Keys
from controller.bus.state_record import decode, dtype_from_layout
from controller.errors import WbcError


class ClientError(WbcError):
    """A client could not reach the controller or was given an invalid command line."""


@dataclass(frozen=True)
class Controller:
    """What a client knows about the controller it talks to (from the config reply)."""

    keys: Keys
    config: dict[str, Any]
    dtype: np.dtype


def fetch_config(session: zenoh.Session, robot: str | None = None, timeout_s: float = 5.0) -> Controller:
    """Query ``wbc/<robot>/config`` (``wbc/*/config`` if no robot is given), retrying until ``timeout_s``.

    Raises:
        ClientError: If no controller answers in time, or several do and no robot was named.
    """
    selector = Keys(robot).config if robot else "wbc/*/config"
    deadline = time.monotonic() + timeout_s
    while True:
        replies = [r.ok for r in session.get(selector, timeout=min(timeout_s, 2.0)) if r.ok is not None]
        if replies:
            break
        if time.monotonic() > deadline:
            raise ClientError(f"no controller answered {selector} within {timeout_s:g} s")
        time.sleep(0.1)
    configs = [json.loads(r.payload.to_bytes()) for r in replies]
    names = sorted({c["robot"]["name"] for c in configs})
    if len(names) > 1:
        raise ClientError(f"several controllers answer: {', '.join(names)}; pick one with --robot NAME")
    config = configs[0]
    return Controller(Keys(config["robot"]["name"]), config, dtype_from_layout(config["state_layout"]))


# ---------------------------------------------------------------------------------------------- send


def command_payload(kind: str, args: Sequence[str], command_id: str) -> dict[str, Any]:
    """The JSON object of ``wbc-studio send KIND ARGS...``.

    Forms: ``target TASK X Y Z`` (position [m]), ``target TASK W X Y Z`` (orientation), ``target TASK X Y Z
    W X Y Z`` (both); ``weight TASK VALUE`` (TASK ``contacts`` = H_{m+1}); ``preset NAME``;
    ``gains TASK KP [KV]``; ``method NAME``; ``control ACTION`` (pause, resume, reset, start_scenario,
    stop_scenario).

    Raises:
        ClientError: On a wrong number of arguments or a non-number where a number is expected.
    """

    def numbers(values: Sequence[str]) -> list[float]:
        try:
            return [float(v) for v in values]
        except ValueError:
            raise ClientError(f"{kind}: expected numbers, got {' '.join(values)}") from None

    usage = {
        "target": "target TASK X Y Z | TASK QW QX QY QZ | TASK X Y Z QW QX QY QZ",
        "weight": "weight TASK VALUE",
        "preset": "preset NAME",
        "gains": "gains TASK KP [KV]",
        "method": "method NAME",
        "control": "control ACTION",
    }
    if kind not in COMMAND_KINDS:
        raise ClientError(f"unknown command kind {kind!r}; kinds are: {', '.join(COMMAND_KINDS)}")
    out: dict[str, Any] = {"id": command_id}
    n = len(args)
    if kind == "target" and n in (4, 5, 8):
        values = numbers(args[1:])
        out["task"] = args[0]
        if n in (4, 8):
            out["position"] = values[:3]
        if n in (5, 8):
            out["orientation"] = values[-4:]
    elif kind == "weight" and n == 2:
        out.update(task=args[0], value=numbers(args[1:])[0])
    elif kind in ("preset", "method") and n == 1:
        out["name"] = args[0]
    elif kind == "gains" and n in (2, 3):
        gains = numbers(args[1:])
        out.update(task=args[0], kp=gains[0], **({"kv": gains[1]} if n == 3 else {}))
    elif kind == "control" and n == 1:
        out["action"] = args[0]
    else:
        raise ClientError(f"usage: wbc-studio send {usage[kind]}")
    return out


def send(
    session: zenoh.Session,
    keys: Keys,
    kind: str,
    payload: bytes,
    command_id: str,
    timeout_s: float = 3.0,
) -> dict[str, Any] | None:
    """Put one command and wait for the event that answers it (same id); None if none came in time."""
    events = session.declare_subscriber(keys.events, zenoh.handlers.FifoChannel(256))
    try:
        time.sleep(0.05)  # let the subscription reach the controller before the command does
        session.put(keys.command(kind), payload, congestion_control=zenoh.CongestionControl.BLOCK)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            sample = events.try_recv()
            if sample is None:
                time.sleep(0.005)
                continue
            event = json.loads(sample.payload.to_bytes())
            if event.get("id") == command_id and event.get("kind") in ("accepted", "rejected"):
                return dict(event)
        return None
    finally:
        events.undeclare()


def new_id(prefix: str = "cli") -> str:
    """A command id unique enough for one user: prefix, process id and a time stamp."""
    return f"{prefix}-{os.getpid()}-{time.monotonic_ns() % 10**9}"


# ---------------------------------------------------------------------------------------------- echo


def select_fields(names: Sequence[str], wanted: Sequence[str]) -> list[str]:
    """Record fields matching the wanted names: exact names, else every field containing the text.

    Raises:
        ClientError: If a wanted name matches no field (the message lists a few).
    """
    if not wanted:
        return ["t", "com", "qp_status", "late_ticks"]
    out: list[str] = []
    for w in wanted:
        matched = [w] if w in names else [n for n in names if w in n]
        if not matched:
            raise ClientError(f"no state field matches {w!r}; fields are e.g.: {', '.join(names[:12])}, …")
        out += [m for m in matched if m not in out]
    return out


def format_sample(record: np.void, fields: Sequence[str]) -> str:
    """One line: ``name=value`` for each field, numbers with 4 significant digits."""
    parts = []
    for name in fields:
        value = record[name]
        if isinstance(value, bytes):
            text = value.decode(errors="replace")
        elif np.ndim(value):
            text = "[" + " ".join(f"{x:.4g}" for x in np.asarray(value).ravel()) + "]"
        else:
            text = f"{value:.6g}" if isinstance(value, float | np.floating) else str(value)
        parts.append(f"{name}={text}")
    return "  ".join(parts)


def echo(
    session: zenoh.Session,
    controller: Controller,
    fields: Sequence[str],
    rate_hz: float,
    count: int | None,
    out: Callable[[str], None] = print,
) -> int:
    """Print the newest state sample at ``rate_hz`` until ``count`` lines (None: until Ctrl-C)."""
    if not rate_hz > 0:
        raise ClientError(f"--rate must be > 0 Hz, got {rate_hz}")
    names = list(controller.dtype.names or ())
    chosen = select_fields(names, fields)
    sub = session.declare_subscriber(controller.keys.state, zenoh.handlers.RingChannel(1))
    printed = 0
    try:
        while count is None or printed < count:
            time.sleep(1.0 / rate_hz)
            sample = sub.try_recv()
            if sample is None:
                continue
            record = decode(controller.dtype, sample.payload.to_bytes())
            out(format_sample(record, chosen))
            printed += 1
    finally:
        sub.undeclare()
    return 0

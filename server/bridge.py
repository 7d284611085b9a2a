"""The web side's only link to the controller: a Zenoh client session (design.md §7).

The render loop calls :meth:`Bridge.poll` once per frame; it drains the state ring channel, the event FIFO
and the liveliness FIFO with ``try_recv`` (never a Python callback per sample), fetches the config from the
queryable when the controller appears or comes back, and reports the link as ``waiting`` (never seen),
``alive``, ``stale`` (token present but no state for :data:`STALE_AFTER_S`) or ``lost`` (token gone).
:meth:`Bridge.send` publishes a command and may be called from any thread (viser callbacks call it directly,
so a drag reaches the controller without waiting for the next frame).
"""

from __future__ import annotations

import itertools
import json
import math
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import zenoh

from controller.errors import WbcError
from server.studio_config import ConfigReplyError, StudioConfig, parse_config

#: No state for this long [s] while the liveliness token is present: the controller is stale (deadlocked).
STALE_AFTER_S = 0.5
DEFAULT_CONNECT = "tcp/127.0.0.1:7447"
DEFAULT_ROBOT = "comanplus"
COMMAND_KINDS = ("target", "weight", "preset", "gains", "method", "control")
_STATE_RING = 512  # samples kept between two polls (≥ 0.5 s at 1 kHz)
_CONFIG_TIMEOUT_S = 1.0
_CONFIG_RETRY_S = 1.0  # [s] between two fetch attempts


class BridgeError(WbcError):
    """A bad command or connection parameter on the web side."""


def check_endpoint(connect: str) -> None:
    """A :class:`BridgeError` unless ``connect`` looks like a Zenoh endpoint (``tcp/HOST:PORT`` …)."""
    if not connect.startswith(("tcp/", "udp/", "tls/", "quic/", "ws/", "unixsock-stream/")):
        raise BridgeError(f"--connect {connect!r}: expected an endpoint like tcp/127.0.0.1:7447")


def client_config(connect: str, timeout_s: float | None = None) -> zenoh.Config:
    """A Zenoh client of the controller at ``connect``: no scouting, reconnects to it after a restart;
    ``zenoh.open`` waits up to ``timeout_s`` [s] for it (None: forever)."""
    check_endpoint(connect)
    timeout_ms = -1 if timeout_s is None else max(1, round(timeout_s * 1e3))
    doc = {
        "mode": "client",
        "connect": {"endpoints": [connect], "timeout_ms": timeout_ms, "exit_on_failure": False},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    }
    return zenoh.Config.from_json5(json.dumps(doc))


@dataclass(frozen=True)
class Poll:
    """What one :meth:`Bridge.poll` found.

    Attributes:
        link: ``waiting``, ``alive``, ``stale`` or ``lost``.
        config: the controller's config (None until fetched).
        epoch: incremented every time a config is (re)fetched: plots clear and gizmos re-seed on change.
        samples: state records received since the last poll (n,), structured dtype of the config.
        events: decoded event objects since the last poll.
        state_age_s: time since the last state sample [s] (inf before the first).
    """

    link: str
    config: StudioConfig | None
    epoch: int
    samples: np.ndarray
    events: tuple[Mapping[str, Any], ...]
    state_age_s: float


@dataclass
class _Link:
    alive: bool = False
    seen: bool = False
    need_config: bool = False
    last_state: float = -np.inf
    last_tick: int = -1
    last_fetch: float = -np.inf
    errors: list[str] = field(default_factory=list)


class Bridge:
    """Zenoh client session to one robot's controller."""

    def __init__(self, robot: str = DEFAULT_ROBOT, connect: str = DEFAULT_CONNECT) -> None:
        """Raises :class:`BridgeError` for a malformed endpoint (at once, not when the session opens)."""
        check_endpoint(connect)
        self.robot = robot
        self.connect = connect
        self._prefix = f"wbc/{robot}"
        self._session: zenoh.Session | None = None
        self._config: StudioConfig | None = None
        self._epoch = 0
        self._link = _Link()
        self._ids = itertools.count(1)
        self._send_lock = threading.Lock()
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._attempts = 0  # calls of open() so far

    # ---- life cycle ------------------------------------------------------------------------------
    def open(self, timeout_s: float | None = None) -> bool:
        """Open the session once the controller answers, waiting up to ``timeout_s`` [s] (None: forever).

        Returns:
            True when open; False when no controller answered in time (call again: nothing is left open).
            A Zenoh client cannot open without the peer it connects to, and a thread blocked in
            ``zenoh.open`` cannot be interrupted, so the studio calls this with a short timeout in a loop.
        """
        if self._attempts == 0:
            zenoh.init_log_from_env_or("error")  # once: the studio retries every 0.5 s until it opens
        self._attempts += 1
        config = client_config(self.connect, timeout_s)
        try:
            self._session = s = zenoh.open(config)
        except zenoh.ZError:
            if timeout_s is None:
                raise
            return False
        self._state = s.declare_subscriber(f"{self._prefix}/state", zenoh.handlers.RingChannel(_STATE_RING))
        self._events = s.declare_subscriber(f"{self._prefix}/events", zenoh.handlers.FifoChannel(256))
        self._alive = s.liveliness().declare_subscriber(
            f"{self._prefix}/alive", zenoh.handlers.FifoChannel(64), history=True
        )
        for kind in COMMAND_KINDS:
            self._publishers[kind] = s.declare_publisher(
                f"{self._prefix}/cmd/{kind}", reliability=zenoh.Reliability.RELIABLE
            )
        return True

    @property
    def is_open(self) -> bool:
        return self._session is not None

    def close(self) -> None:
        """Undeclare everything and close the session (a session left open hangs interpreter exit)."""
        session, self._session = self._session, None
        if session is not None:
            with self._send_lock:
                self._publishers.clear()
            session.close()

    def __enter__(self) -> Bridge:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- commands (any thread) -------------------------------------------------------------------
    def send(self, kind: str, payload: Mapping[str, Any]) -> str:
        """Publish a command on ``cmd/<kind>``; returns its id (echoed by the controller's events)."""
        if kind not in COMMAND_KINDS:
            raise BridgeError(f"unknown command kind {kind!r}; kinds are: {', '.join(COMMAND_KINDS)}")
        command_id = f"w{next(self._ids)}"
        body = json.dumps({**payload, "id": command_id}).encode()
        with self._send_lock:
            publisher = self._publishers.get(kind)
            if publisher is not None:
                publisher.put(body)
        return command_id

    # ---- the render loop's poll ------------------------------------------------------------------
    @property
    def config(self) -> StudioConfig | None:
        """The controller's config, once fetched."""
        return self._config

    @property
    def epoch(self) -> int:
        """Number of configs fetched so far (a new one after every reconnect)."""
        return self._epoch

    def poll(self, now: float | None = None) -> Poll:
        """Drain every channel once; fetch the config when needed. Call from one thread only."""
        now = time.monotonic() if now is None else now
        link = self._link
        if self._session is None:  # not open yet: no controller has answered
            return Poll("waiting", None, self._epoch, np.zeros(0), (), math.inf)
        while (token := self._alive.try_recv()) is not None:
            if token.kind == zenoh.SampleKind.PUT:
                if not link.alive:
                    link.need_config = True
                link.alive = link.seen = True
            else:
                link.alive = False
        if link.alive and link.need_config and now - link.last_fetch >= _CONFIG_RETRY_S:
            link.last_fetch = now
            self._fetch_config()
        samples = self._drain_states(now)
        events = []
        while (sample := self._events.try_recv()) is not None:
            try:
                events.append(json.loads(sample.payload.to_bytes()))
            except (json.JSONDecodeError, UnicodeDecodeError):
                events.append({"kind": "error", "message": "undecodable event from the controller"})
        while link.errors:
            events.append({"kind": "error", "message": link.errors.pop(0)})
        age = now - link.last_state
        if not link.seen:
            state = "waiting"
        elif not link.alive:
            state = "lost"
        elif age > STALE_AFTER_S:
            state = "stale"
        else:
            state = "alive"
        return Poll(state, self._config, self._epoch, samples, tuple(events), age)

    def _drain_states(self, now: float) -> np.ndarray:
        cfg = self._config
        chunks: list[bytes] = []
        while (sample := self._state.try_recv()) is not None:
            chunks.append(sample.payload.to_bytes())
        if cfg is None:
            return np.zeros(0)
        size = cfg.dtype.itemsize
        good = [c for c in chunks if len(c) == size]
        if len(good) != len(chunks):  # the layout changed (another scenario): fetch the new config
            self._link.need_config = True
        if not good:
            return np.zeros(0, dtype=cfg.dtype)
        records = np.frombuffer(b"".join(good), dtype=cfg.dtype)
        if int(records["tick"][0]) < self._link.last_tick:
            self._link.need_config = True  # ticks went back: a restarted controller
        self._link.last_tick = int(records["tick"][-1])
        self._link.last_state = now
        return records

    def _fetch_config(self) -> None:
        assert self._session is not None
        replies = self._session.get(f"{self._prefix}/config", timeout=_CONFIG_TIMEOUT_S)
        for reply in replies:
            if reply.ok is None:
                continue
            try:
                self._config = parse_config(reply.ok.payload.to_bytes())
            except ConfigReplyError as exc:
                self._link.errors.append(str(exc))
                return
            self._epoch += 1
            self._link.need_config = False
            self._link.last_tick = -1
            return
        self._link.errors.append(f"no reply from {self._prefix}/config within {_CONFIG_TIMEOUT_S} s")

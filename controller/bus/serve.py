"""``wbc-studio controller``: the paced controller + sim as a Zenoh peer, until Ctrl-C or SIGTERM.

Order of events: build the controller (off any thread) → hold every task (scripted motions wait for a
``start_scenario`` command) → open the Zenoh peer session → declare publishers, queryable, subscriber and
start the bus thread → start the RT loop with the bus's per-tick hook → declare the liveliness token. On the
way out everything is undone in reverse and the session is closed explicitly (a session left to the
interpreter's exit can hang it, design.md §7).

Settings come from ``--config FILE`` (TOML, :class:`ControllerSettings`; the loop's deadline in its
``[runtime]`` table) with command-line flags on top.
"""

from __future__ import annotations

import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from types import FrameType

import zenoh

from controller.bus.commands import CommandBuilder
from controller.bus.config_reply import catalog, config_reply, encode_reply, presets
from controller.bus.live import LiveSettings
from controller.bus.protocol import Keys
from controller.bus.session import Bus
from controller.bus.state_record import StateEncoder, StateLayout, state_fields
from controller.bus.zenoh_config import controller_config, listen_endpoints
from controller.errors import WbcError
from controller.runtime import sigterm
from controller.runtime.control_loop import ControlLoop
from controller.runtime.loop_options import (
    DEADLINES,
    DEFAULT_MAX_SNAPSHOT_AGE,
    MAX_SNAPSHOT_AGE_LIMIT,
    LoopOptions,
)
from controller.scenarios.source import AssemblySource
from controller.scenarios.toml_table import read_toml

#: State samples per second by backend [Hz]: every tick on the native core (its encoder takes ~15 µs a sample
#: in the loop; bus-bench: late ticks 0.017 % off, 0.030 % publishing), every 2nd tick on the Python one
#: (~100 µs a sample in numpy).
DEFAULT_STATE_RATE_HZ: dict[str, float] = {"native": 1000.0, "python": 500.0}
MAX_STATE_RATE_HZ = 1000.0  # [Hz] every tick
PUBLISHERS = ("rt", "thread")


@dataclass(frozen=True)
class ControllerSettings:
    """What ``wbc-studio controller`` runs (``--config`` TOML keys of the same names).

    Attributes:
        scenario: Scenario name or path.
        weights: Weight set name or file (None: the scenario's default).
        method: Controller method (None: the scenario's).
        decomposition: "cod" or "svd" (None: the scenario's).
        backend: "native" or "python" (None: the scenario's).
        state_rate_hz: State samples per second [Hz], 1–1000 (rounded to 1000/n); None: the backend's
            (:data:`DEFAULT_STATE_RATE_HZ`).
        zenoh: Zenoh settings file (None: ``config/zenoh/controller.json5``).
        listen: Endpoint to listen on instead of the file's (e.g. ``tcp/127.0.0.1:7500``).
        publisher: Who calls Zenoh's ``put`` for a state sample: "rt" (the RT thread, inside its tick) or
            "thread" (a publisher thread: the put leaves the tick, but the samples wait for the GIL; see
            ``bus.py``).
        deadline: ``[runtime] deadline``: "soft" (simulated time waits for the controller) or "hard"
            (never wait, like a real robot) — ``LoopOptions.deadline``.
        max_snapshot_age: ``[runtime] max_snapshot_age``: soft deadline, the oldest snapshot a tick may step
            the simulation with [ticks], 0–1000.
        snapshot_timeout_s: ``[runtime] snapshot_timeout_s``: soft deadline, a wait for the snapshot this
            long [s] stops the controller with an error (a hung non-RT worker).
    """

    scenario: str = "paper-1"
    weights: str | None = None
    method: str | None = None
    decomposition: str | None = None
    backend: str | None = None
    state_rate_hz: float | None = None
    zenoh: Path | None = None
    listen: str | None = None
    publisher: str = "rt"
    deadline: str = "soft"
    max_snapshot_age: int = DEFAULT_MAX_SNAPSHOT_AGE
    snapshot_timeout_s: float = 10.0

    def validate(self) -> None:
        """Raise WbcError naming an invalid setting and what is allowed."""
        if self.deadline not in DEADLINES:
            raise WbcError(f"unknown deadline {self.deadline!r}; deadlines are: {', '.join(DEADLINES)}")
        if not 0 <= self.max_snapshot_age <= MAX_SNAPSHOT_AGE_LIMIT:
            raise WbcError(
                f"max snapshot age must be 0–{MAX_SNAPSHOT_AGE_LIMIT} ticks, got {self.max_snapshot_age}"
            )
        if not self.snapshot_timeout_s > 0:
            raise WbcError(f"snapshot timeout must be > 0 s, got {self.snapshot_timeout_s:g}")
        if self.publisher not in PUBLISHERS:
            raise WbcError(f"unknown publisher {self.publisher!r}; publishers are: {', '.join(PUBLISHERS)}")
        if self.state_rate_hz is not None and not 1.0 <= self.state_rate_hz <= MAX_STATE_RATE_HZ:
            raise WbcError(f"state rate must be 1–{MAX_STATE_RATE_HZ:g} Hz, got {self.state_rate_hz:g}")


def load_settings(path: Path) -> ControllerSettings:
    """Read a ``--config`` TOML file (unknown keys rejected with their path)."""
    table = read_toml(path)
    keys = (
        "scenario", "weights", "method", "decomposition", "backend", "state_rate_hz", "zenoh", "listen",
        "publisher",
    )  # fmt: skip
    table.only((*keys, "runtime"))
    runtime = table.table("runtime")
    runtime.only(("deadline", "max_snapshot_age", "snapshot_timeout_s"))
    d = ControllerSettings()
    age = runtime.integer("max_snapshot_age", d.max_snapshot_age, lo=0)
    if age > MAX_SNAPSHOT_AGE_LIMIT:
        raise runtime.error("max_snapshot_age", f"must be ≤ {MAX_SNAPSHOT_AGE_LIMIT} ticks, got {age}")
    zenoh_file = table.string("zenoh", "")
    settings = ControllerSettings(
        scenario=table.string("scenario", d.scenario),
        weights=table.string("weights", "") or None,
        method=table.string("method", "") or None,
        decomposition=table.string("decomposition", "") or None,
        backend=table.string("backend", "") or None,
        state_rate_hz=table.optional_number("state_rate_hz", ge=1.0, le=MAX_STATE_RATE_HZ),
        zenoh=(path.parent / zenoh_file) if zenoh_file else None,
        listen=table.string("listen", "") or None,
        publisher=table.string("publisher", d.publisher, PUBLISHERS),
        deadline=runtime.string("deadline", d.deadline, DEADLINES),
        max_snapshot_age=age,
        snapshot_timeout_s=runtime.number("snapshot_timeout_s", d.snapshot_timeout_s, gt=0.0),
    )
    settings.validate()
    return settings


def merge(settings: ControllerSettings, **overrides: object) -> ControllerSettings:
    """Settings with the non-None overrides applied (command-line flags on top of the file)."""
    given = {k: v for k, v in overrides.items() if v is not None}
    merged = replace(settings, **given)  # type: ignore[arg-type]
    merged.validate()
    return merged


class ControllerNode:
    """The loop plus its bus on one Zenoh session; ``start``/``stop`` (or ``with``)."""

    def __init__(self, settings: ControllerSettings, loop_options: LoopOptions) -> None:
        settings.validate()
        self.settings = settings
        source = AssemblySource(
            settings.scenario, settings.weights, settings.method, settings.decomposition, settings.backend
        )
        # a diverged sim (MuJoCo resets it to qpos0) is reset to standing and reported as an event
        options = replace(
            loop_options,
            source=source,
            reset_on_divergence=True,
            deadline=settings.deadline,
            max_snapshot_age=settings.max_snapshot_age,
            snapshot_timeout_s=settings.snapshot_timeout_s,
        )
        self.loop = ControlLoop(options)
        asm = self.loop.assembly
        asm.targets.clear_motions()  # stand and hold until start_scenario
        state = self.loop.sim.state()
        held = asm.controller.hold_targets(state.q, state.v)
        rate = settings.state_rate_hz or DEFAULT_STATE_RATE_HZ[asm.controller.settings.backend]
        self.state_every = max(1, round(1.0 / (rate * self.loop.dt)))
        self.state_rate_hz = 1.0 / (self.state_every * self.loop.dt)
        weights = [float(asm.weights.tasks[t.name]) for t in asm.tasks]
        self.live = LiveSettings(weights, asm.weights.contact, catalog(asm, held).methods, asm.method)
        self.layout = StateLayout(state_fields(asm))
        self.encoder = StateEncoder(asm, self.layout, self.live)
        self.catalog = catalog(asm, held)
        reply = config_reply(
            asm,
            held,
            self.layout,
            weights,
            asm.weights.contact,
            self.state_rate_hz,
            self.loop.dt,
            settings.deadline,
            settings.max_snapshot_age,
        )
        self.config_bytes = encode_reply(reply)
        self.keys = Keys(asm.robot.name)
        self.zenoh_config = controller_config(settings.zenoh, settings.listen)
        self.session: zenoh.Session | None = None
        self.bus: Bus | None = None

    @property
    def endpoints(self) -> list[str]:
        """Where the peer listens."""
        return listen_endpoints(self.zenoh_config)

    def start(self) -> None:
        """Open the session, start the bus, the loop, then declare the liveliness token."""
        try:
            self.session = zenoh.open(self.zenoh_config)
            builder = CommandBuilder(self.loop.assembly, self.live, presets(self.loop.assembly))
            self.bus = Bus(
                self.session,
                self.keys,
                self.catalog,
                builder,
                self.loop.commands,
                self.encoder,
                self.config_bytes,
                self.state_every,
                self.settings.publisher == "thread",
            )
            self.bus.divergences = self.loop.context.divergences
            self.bus.falls = self.loop.context.falls
            self.bus.start()
            self.loop.on_slack = self.bus.on_tick  # encode + publish in the slack after each tick
            self.loop.start()
            self.bus.declare_alive()
        except BaseException:
            self.stop()
            raise

    def stop(self) -> None:
        """Stop the loop, the bus and close the session (idempotent, never raises)."""
        self.loop.stop()
        if self.bus is not None:
            self.bus.close()
        if self.session is not None:
            try:
                self.session.close()
            except Exception:
                pass
            self.session = None

    def __enter__(self) -> ControllerNode:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _raise_interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


def run(
    settings: ControllerSettings,
    loop_options: LoopOptions,
    out: Callable[[str], None] = print,
) -> int:
    """Run a node until Ctrl-C/SIGTERM (or ``loop_options.duration_s``); print a line per second."""
    zenoh.init_log_from_env_or("error")
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    sigterm.release()  # one sent during start-up (held since the process began) arrives now
    node = ControllerNode(settings, loop_options)
    printed = 0
    last_published, last_time = 0, time.monotonic()
    try:
        node.start()
        loop, bus = node.loop, node.bus
        assert bus is not None
        out(
            f"controller: {loop.assembly.spec.name} ({node.keys.prefix}) at {1 / loop.dt:.0f} Hz, state at "
            f"{node.state_rate_hz:.0f} Hz on {', '.join(node.endpoints)}; RT thread: {loop.rt_policy}; "
            "holding until start_scenario; Ctrl-C stops"
        )
        sys.stdout.flush()
        while not loop.wait(0.25):
            status = loop.status
            if status is not None and status.ticks > printed:
                printed = status.ticks
                now = time.monotonic()
                rate = (bus.published - last_published) / max(now - last_time, 1e-9)
                cost = bus.publish_ns / max(bus.published, 1) * 1e-3
                last_published, last_time = bus.published, now
                out(f"{status.line()} | state {rate:.0f} Hz, {cost:.0f} µs/sample, rejected {bus.rejected}")
                sys.stdout.flush()
    except KeyboardInterrupt:
        out("controller: stopping")
    finally:
        node.stop()
        signal.signal(signal.SIGTERM, previous)
    status = node.loop.status
    if status is not None:
        out(f"controller: stopped after {status.ticks} ticks; {status.line()}")
    sys.stdout.flush()
    return 0

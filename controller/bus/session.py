"""The controller's Zenoh side: state publisher, config queryable, command drain, events, liveliness.

Threads (design.md §7, style habit 10):

- the **RT thread** calls :meth:`Bus.on_tick` after every tick (the loop's slack hook: after the tick is
  timed, before the next one is due); every ``state_every``-th tick it encodes the state
  record into its preallocated buffer and publishes it (congestion control DROP, express: a slow reader never
  blocks the loop). Zenoh's ``put`` releases the GIL for its work (~40 µs on an idle core).
- optionally (``publish_thread=True``) a **publisher thread** ``wbc-pub`` does the ``put`` instead. It takes
  the put out of the tick, but a busy-waiting RT thread lets another thread have the GIL only when the
  interpreter forces a switch (every 5 ms), so samples then leave in bursts, up to 5 ms late: not the default;
- the **bus thread** ``wbc-bus`` polls Zenoh FIFO channels with ``try_recv`` (no per-sample Python
  callbacks, which a busy interpreter delays by milliseconds): commands are validated here
  (:func:`~controller.bus.command_decoding.decode_command`, never raises), built into callables and put on
  ``loop.commands``; rejections, the RT side's outcomes, QP failures, falls and a diverged simulation
  become events; config queries are answered
  from precomputed bytes.

Nothing mutable is shared: the RT thread hands over commands through the loop's queue and outcomes come back
through :class:`~controller.bus.live.LiveSettings`' queue; counters are ints written by one thread only.
"""

from __future__ import annotations

import queue
import threading
import time
from typing import Any

import zenoh

from controller.bus.command_decoding import decode_command
from controller.bus.commands import CommandBuilder, TargetRefused
from controller.bus.live import LiveSettings
from controller.bus.protocol import Catalog, Keys, Rejection, encode_event, event, fall_event
from controller.bus.state_record import StateEncoder
from controller.runtime.fall import Fall
from controller.runtime.joinable import JoinableThread
from controller.runtime.loop_options import Command, LoopContext, TickInfo

POLL_S = 1e-3  # [s] bus thread's sleep between polls of the channels
COMMAND_CHANNEL = 256  # commands buffered by Zenoh before the bus thread drains them
QP_EVENT_EVERY_S = 1.0  # [s] at most one qp_failure event per this interval
MAX_BACKLOG = 50  # samples queued for the publisher thread beyond which the older ones are dropped


class Bus:
    """Zenoh entities of one controller on an open session (the caller opens and closes the session)."""

    def __init__(
        self,
        session: zenoh.Session,
        keys: Keys,
        catalog: Catalog,
        builder: CommandBuilder,
        commands: queue.SimpleQueue[Command],
        encoder: StateEncoder,
        config_bytes: bytes,
        state_every: int,
        publish_thread: bool = False,
    ) -> None:
        """Args:
        session: An open Zenoh session (peer).
        keys: The robot's key expressions.
        catalog: What commands may refer to.
        builder: Builds loop commands from validated messages.
        commands: The loop's command queue.
        encoder: Fills the state record on the RT thread.
        config_bytes: The config reply (UTF-8 JSON).
        state_every: Publish the state every this many ticks [ticks], ≥ 1.
        publish_thread: True: the publisher thread puts the samples; False: the RT thread itself.
        """
        self.session = session
        self.keys = keys
        self.catalog = catalog
        self.builder = builder
        self.commands = commands
        self.encoder = encoder
        self.live: LiveSettings = builder.live
        self.config_bytes = config_bytes
        self.state_every = max(1, int(state_every))
        self.publishing = True  # False: skip the state entirely (the A/B benchmark's "off" windows)
        self.publish_thread = publish_thread
        self.rejected = 0  # validation rejections (bus thread)
        self.published = 0  # state samples published (RT thread)
        self.publish_ns = 0  # total time spent encoding + publishing on the RT thread [ns]
        self.encode_ns = 0  # ... of which encoding the record [ns]
        self._qp_failures = 0  # QP failures seen by the RT thread
        self._qp_reported = 0
        self._qp_reported_at = 0.0
        #: The loop's ``LoopContext.divergences`` (appended by the RT thread only; the node passes it).
        self.divergences: list[float] = []
        self._divergences_reported = 0
        #: The loop's ``LoopContext.falls`` (appended by the RT thread only; the node passes it).
        self.falls: list[Fall] = []
        self._falls_reported = 0
        self._stop = threading.Event()
        self._thread: JoinableThread | None = None
        self._outbox: queue.SimpleQueue[bytes | None] = queue.SimpleQueue()
        self._publisher: JoinableThread | None = None
        self.dropped = 0  # samples the publisher thread skipped because it fell behind
        self._entities: list[Any] = []
        self._token: Any = None
        self._state_pub: Any = None
        self._event_pub: Any = None
        self._cmd_sub: Any = None
        self._queryable: Any = None

    # ---- lifecycle ----------------------------------------------------------------------------------
    def start(self) -> None:
        """Declare the publishers, the queryable and the subscriber, start the bus thread."""
        s, k = self.session, self.keys
        self._state_pub = s.declare_publisher(
            k.state, congestion_control=zenoh.CongestionControl.DROP, express=True
        )
        self._event_pub = s.declare_publisher(k.events, congestion_control=zenoh.CongestionControl.BLOCK)
        self._queryable = s.declare_queryable(k.config, zenoh.handlers.FifoChannel(16))
        self._cmd_sub = s.declare_subscriber(k.commands, zenoh.handlers.FifoChannel(COMMAND_CHANNEL))
        self._entities = [self._state_pub, self._event_pub, self._queryable, self._cmd_sub]
        self._thread = JoinableThread(self._run, "wbc-bus")
        self._thread.start()
        if self.publish_thread:
            self._publisher = JoinableThread(self._publish, "wbc-pub")
            self._publisher.start()

    def declare_alive(self) -> None:
        """Declare the liveliness token ``wbc/<robot>/alive`` (once the state flows)."""
        if self._token is None:
            self._token = self.session.liveliness().declare_token(self.keys.alive)

    def close(self) -> None:
        """Stop the bus thread and undeclare everything (idempotent; the session stays open)."""
        self._stop.set()
        self._outbox.put(None)
        for thread in (self._thread, self._publisher):
            if thread is not None:
                thread.join(5.0)
        self._thread = self._publisher = None
        for entity in [self._token, *reversed(self._entities)]:
            if entity is not None:
                try:
                    entity.undeclare()
                except Exception:  # already undeclared or the session is closing
                    pass
        self._token = None
        self._entities = []

    def __enter__(self) -> Bus:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- RT thread ------------------------------------------------------------------------------------
    def on_tick(self, ctx: LoopContext, info: TickInfo) -> None:
        """Per-tick hook: publish the state every ``state_every`` ticks."""
        if not info.output.qp_ok:
            self._qp_failures += 1
        self.live.configuration = info.state.q  # the reach check's start (commands.TargetGate)
        if info.tick % self.state_every or not self.publishing:
            return
        start = time.perf_counter_ns()
        self.encoder.rejected = self.rejected
        payload = self.encoder.encode(ctx, info)
        encoded = time.perf_counter_ns()
        if self.publish_thread:
            self._outbox.put(payload)
        elif self._state_pub is not None:
            self._state_pub.put(payload)
        end = time.perf_counter_ns()
        self.encode_ns += encoded - start
        self.publish_ns += end - start
        self.published += 1

    # ---- publisher thread ------------------------------------------------------------------------------
    def _publish(self) -> None:
        outbox, publisher = self._outbox, self._state_pub
        while True:
            payload = outbox.get()
            if payload is None:
                return
            backlog = outbox.qsize()
            if backlog > MAX_BACKLOG:  # fell behind (a stalled link): keep the newest, drop the rest
                for _ in range(backlog):
                    newer = outbox.get()
                    if newer is None:
                        return
                    payload = newer
                    self.dropped += 1
            try:
                publisher.put(payload)
            except Exception:  # the session is closing
                return

    # ---- bus thread ------------------------------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.is_set():
            busy = self.poll()
            if not busy:
                time.sleep(POLL_S)

    def poll(self) -> bool:
        """Serve queries, drain commands and publish events once; True if there was anything to do."""
        busy = False
        query = self._queryable.try_recv() if self._queryable is not None else None
        while query is not None:
            busy = True
            try:
                query.reply(self.keys.config, self.config_bytes)
            finally:
                query.drop()
            query = self._queryable.try_recv()
        for _ in range(COMMAND_CHANNEL):
            sample = self._cmd_sub.try_recv() if self._cmd_sub is not None else None
            if sample is None:
                break
            busy = True
            self.receive(str(sample.key_expr), sample.payload.to_bytes())
        while True:
            try:
                outcome = self.live.outcomes.get_nowait()
            except queue.Empty:
                break
            busy = True
            kind = "accepted" if outcome.accepted else "rejected"
            self.publish_event(event(kind, outcome.kind, outcome.id, outcome.message, outcome.allowed))
        if self._qp_failures > self._qp_reported:
            now = time.monotonic()
            if now - self._qp_reported_at >= QP_EVENT_EVERY_S:
                count = self._qp_failures
                new = count - self._qp_reported
                message = (
                    f"{new} QP failure(s) since the last report ({count} in all); the previous ρ was kept"
                )
                self.publish_event(event("qp_failure", "", "", message))
                self._qp_reported, self._qp_reported_at = count, now
        while self._divergences_reported < len(self.divergences):
            t = self.divergences[self._divergences_reported]
            self._divergences_reported += 1
            busy = True
            message = (
                f"the simulation diverged at t = {t:.3f} s (MuJoCo found NaN or huge positions, velocities "
                "or accelerations and reset its state); the robot was reset to the standing posture, "
                "targets held, scenario stopped"
            )
            self.publish_event(event("sim_diverged", "", "", message))
        while self._falls_reported < len(self.falls):
            fall = self.falls[self._falls_reported]
            self._falls_reported += 1
            busy = True
            self.publish_event(fall_event(fall))
        return busy

    def receive(self, key: str, payload: bytes) -> None:
        """Validate one command and queue it for the RT thread, or publish its rejection (never raises)."""
        decoded = decode_command(self.keys.kind_of(key), payload, self.catalog)
        if isinstance(decoded, Rejection):
            self.rejected += 1
            self.publish_event(decoded.event())
            return
        try:
            command = self.builder.build(decoded)
        except TargetRefused as exc:  # valid, but not holdable with the other targets: nothing changes
            self.rejected += 1
            self.publish_event(event("rejected", decoded.kind, decoded.id, str(exc)))
            return
        except Exception as exc:  # a validated command that cannot be built: report, never die
            self.rejected += 1
            self.publish_event(event("rejected", decoded.kind, decoded.id, f"cannot apply: {exc}"))
            return
        self.commands.put(command)

    def publish_event(self, obj: dict[str, Any]) -> None:
        """Publish one event (JSON) on ``wbc/<robot>/events``."""
        if self._event_pub is not None:
            try:
                self._event_pub.put(encode_event(obj))
            except Exception:  # the session is closing
                pass

"""The non-RT side (paper Fig. 1): keeps the dynamics snapshot fresh while the RT thread runs.

It loops on the newest robot state the RT side posted, computes ``WholeBodyController.snapshot`` (eq. 2–8,
~0.6–1 ms) and publishes it; the RT side takes the newest published snapshot every tick and never waits.
Two interchangeable carriers, chosen by measurement (docs/performance.md):

- :class:`NonRtThread` — a Python thread and :class:`~controller.runtime.exchange.Latest` (reference swap).
  Cheap,
  but it shares the GIL with the RT thread;
- :class:`~controller.runtime.nonrt_process.NonRtProcess` — a worker process (spawned, never forked) with its
  own
  controller built from the same :class:`~controller.scenarios.source.AssemblySource`, exchanging states and
  snapshots through shared-memory seqlocks.

Both offer the same RT-side interface: ``post_state``, ``latest``, ``wait_for``, ``check``; and
``start``/``stop``. ``wait_for`` is the only call that blocks: the soft deadline (``LoopOptions.deadline``)
waits there, off the CPU, for a young enough snapshot — a thread on a :class:`threading.Event`, a worker
process on a pipe it writes one byte to after each snapshot — and never spins: on two cores a spinning RT
thread starves the very worker it waits for.
"""

from __future__ import annotations

import threading
import time
import traceback
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from controller.errors import WbcError
from controller.runtime.exchange import Latest
from controller.runtime.joinable import JoinableThread
from controller.runtime.scheduling import renice
from controller.wbc.dynamics import DynamicsSnapshot

Array = NDArray[np.float64]

#: While :meth:`NonRtThread.wait_for` blocks, it looks whether the non-RT side failed this often [s]; the
#: thread's own loop, waiting for a posted state, whether it is stopped.
CHECK_EVERY_S = 0.05


class NonRtError(WbcError):
    """The non-RT side failed or could not start; the message carries its error."""


class NonRtThread:
    """The non-RT loop as a thread of this process, exchanging by reference swap."""

    def __init__(
        self,
        compute: Callable[[Array, int], DynamicsSnapshot],
        first: DynamicsSnapshot,
        delay_s: float = 0.0,
        nice: int = 0,
    ) -> None:
        """Args:
        compute: (q, tick) → snapshot, e.g. ``WholeBodyController.snapshot`` (uses its own Pinocchio data).
        first: The snapshot the RT side uses until the first one computed here.
        delay_s: Extra sleep after each computation [s]: emulates a slower non-RT computer (tests, studies).
        nice: Nice value of the thread (Linux per-thread), −20…19 (best effort: see :attr:`nice_note`).
        """
        self._compute = compute
        self._delay_s = delay_s
        self._nice = nice
        self.nice_note = ""
        self._state: Latest[tuple[int, Array]] = Latest((first.tick, first.q))
        self._snapshot: Latest[DynamicsSnapshot] = Latest(first)
        self._failure: Latest[str] = Latest("")
        self._published = threading.Event()  # set after every publish (wait_for blocks on it)
        self._posted = threading.Event()  # set by every post_state (the loop blocks on it)
        self._stop = threading.Event()
        self._thread: JoinableThread | None = None

    def start(self) -> None:
        """Start the thread (named ``wbc-nonrt``)."""
        self._thread = JoinableThread(self._run, "wbc-nonrt")
        self._thread.start()
        if self._thread.native_id is not None:
            self.nice_note = renice(self._thread.native_id, self._nice)

    def _run(self) -> None:
        last: object = None
        try:
            while not self._stop.is_set():
                # blocks off the CPU, the GIL released, until the RT side posts (no polling: each look at
                # the state would take the GIL from the RT thread, ~10⁴ times a second)
                if not self._posted.wait(CHECK_EVERY_S):
                    continue
                self._posted.clear()  # before the read: a post after it sets the event again
                posted = self._state.read()
                if posted is last:  # every post is a new tuple: a state re-posted for the same tick (after
                    continue  # a command moved the sim) is computed again
                tick, q = posted
                snap = self._compute(q, tick)
                if self._delay_s > 0 and self._stop.wait(self._delay_s):
                    return
                self._snapshot.publish(snap)
                self._published.set()
                last = posted
        except Exception:
            self._failure.publish(traceback.format_exc())
            self._published.set()  # a waiting RT side sees the failure at once

    @property
    def native_id(self) -> int:
        """The thread's OS id (for scheduling), 0 before start."""
        return (self._thread.native_id or 0) if self._thread is not None else 0

    def post_state(self, tick: int, q: Array, method: int = 0) -> None:
        """RT side: the newest configuration (nq,) at ``tick``; ``q`` must not be modified afterwards.

        ``method`` is ignored: the thread shares the controller, whose snapshot follows its active method.
        """
        self._state.publish((tick, q))
        self._posted.set()

    def latest(self) -> DynamicsSnapshot:
        """RT side: the newest snapshot (never blocks)."""
        return self._snapshot.read()

    def wait_for(
        self,
        min_tick: int,
        timeout_s: float,
        stopping: threading.Event | None = None,
        newer_than: DynamicsSnapshot | None = None,
    ) -> DynamicsSnapshot | None:
        """RT side: block (off the CPU) until a snapshot of tick ``min_tick`` or later, other than
        ``newer_than``, is published; None if ``stopping`` is set meanwhile (looked at every
        :data:`CHECK_EVERY_S`).

        Raises:
            NonRtError: If the thread failed, or nothing young enough came within ``timeout_s`` [s].
        """
        return wait_for_snapshot(
            self._published.clear,  # before the read: a publish after it sets the event again
            self._snapshot.read,
            self.check,
            self._published.wait,
            min_tick,
            timeout_s,
            stopping,
            newer_than,
            "thread",
        )

    def check(self) -> None:
        """Raise :class:`NonRtError` if the thread failed."""
        failure = self._failure.read()
        if failure:
            raise NonRtError(f"the non-RT thread failed:\n{failure}")

    def stop(self) -> None:
        """Stop and join the thread (idempotent)."""
        self._stop.set()
        self._posted.set()
        if self._thread is not None:
            self._thread.join(10.0)
            self._thread = None


def wait_for_snapshot(
    arm: Callable[[], object],
    latest: Callable[[], DynamicsSnapshot],
    check: Callable[[], None],
    block: Callable[[float], object],
    min_tick: int,
    timeout_s: float,
    stopping: threading.Event | None,
    newer_than: DynamicsSnapshot | None,
    carrier: str,
) -> DynamicsSnapshot | None:
    """The wait of both non-RT carriers (thread, worker process): ``arm`` the wake-up, read the ``latest``
    snapshot, return it if it is of ``min_tick`` or later and not ``newer_than``; else ``check`` the carrier,
    give up (None) if ``stopping`` is set, and ``block`` off the CPU for at most :data:`CHECK_EVERY_S`.

    Raises:
        NonRtError: Nothing young enough within ``timeout_s`` [s] (or ``check``'s error).
    """
    end = time.monotonic() + timeout_s
    while True:
        arm()
        snap = latest()
        if snap.tick >= min_tick and snap is not newer_than:
            return snap
        check()
        if stopping is not None and stopping.is_set():
            return None
        left = end - time.monotonic()
        if left <= 0:
            raise NonRtError(too_late_message(min_tick, snap.tick, timeout_s, carrier))
        block(min(left, CHECK_EVERY_S))


def too_late_message(wanted: int, newest: int, timeout_s: float, carrier: str) -> str:
    """The error of a :meth:`wait_for` that timed out: what was wanted, what came, what to do."""
    return (
        f"the non-RT {carrier} delivered no snapshot of tick {wanted} or later within {timeout_s:g} s "
        f"(newest: tick {newest}); it is hung or starved — run with a longer snapshot_timeout_s, or "
        "--deadline hard to never wait"
    )

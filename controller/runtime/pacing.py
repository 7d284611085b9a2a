"""Wall-clock pacing of the RT loop: one tick per period, re-sync instead of bursting.

Tick k is due at s_k = t₀ + k·Δt. :meth:`Pacer.wait` sleeps until ``spin`` before the next due time, then
busy-waits on ``time.sleep(0)``, which releases the GIL on every turn. A turn is only a busy one when the
thread's timer slack is small: at Linux's default 50 µs, ``sleep(0)`` is a ~56 µs nap off the CPU (measured:
a thread spinning on it alone ran 13 % of the time); ``LoopOptions.rt_timer_slack_ns = 1`` sets the RT
thread's slack to 1 ns (~7 µs a turn, on the CPU; not the default, docs/performance.md item 10). On this
VM an idle vCPU costs the next tick dearly (measured: ticks 40 % slower and 10–20 % of them late when
sleeping between ticks, < 1 % late when busy-waiting), so the loop's default is to spin through the
whole slack. A tick that is behind its
schedule by less than ``resync`` starts at once, so the loop catches up on a short hiccup; behind by
more, the schedule jumps to *now* (t₀ moves, the missed slots are dropped and counted), so the loop
never runs a long burst of back-to-back ticks after a stall (design.md §6). The tick that re-syncs is
still reported against its original due time, so a stall is never hidden from the late-tick count.

The clock and the sleep are injectable for tests.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from controller.errors import WbcError


class PacingError(WbcError):
    """Invalid pacing parameters."""


class Pacer:
    """Schedules ticks at a fixed period on a monotonic nanosecond clock."""

    def __init__(
        self,
        period_ns: int,
        resync_ns: int = 100_000_000,
        spin_ns: int = 0,
        clock: Callable[[], int] = time.perf_counter_ns,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        """Args:
        period_ns: Δt [ns], > 0.
        resync_ns: Lag beyond which the schedule re-syncs to now [ns], ≥ period_ns.
        spin_ns: Busy-wait this long before a due time instead of sleeping [ns], ≥ 0 (≥ period: never
            sleep). Sleeping alone overshoots by ~0.1 ms on Linux and lets the CPU idle.
        clock: Monotonic clock [ns].
        sleep: Sleep function [s].
        """
        if period_ns <= 0:
            raise PacingError(f"period must be > 0 ns, got {period_ns}")
        if resync_ns < period_ns:
            raise PacingError(f"re-sync threshold must be ≥ the period ({period_ns} ns), got {resync_ns}")
        if spin_ns < 0:
            raise PacingError(f"spin must be ≥ 0 ns, got {spin_ns}")
        self.period_ns = period_ns
        self.resync_ns = resync_ns
        self.spin_ns = spin_ns
        self._clock = clock
        self._sleep = sleep
        self._next = 0
        self.origin_ns = 0  # clock value of the first due time
        self.resyncs = 0  # times the schedule jumped ahead
        self.skipped = 0  # tick slots dropped by re-syncs

    def start(self) -> None:
        """The first tick is due now."""
        self._next = self.origin_ns = self._clock()

    def wait(self, idle: Callable[[int], object] | None = None) -> int:
        """Block until the next tick is due; return its due time s_k [ns] (clock units, before re-sync).

        ``idle(remaining_ns)`` is called on every turn of the busy-wait with the time left until the due
        time [ns] (the loop fetches the next snapshot there); it must be short.
        """
        due = self._next
        now = self._clock()
        lag = now - due
        if lag > self.resync_ns:
            # re-sync: this tick runs now and is reported late against its own due time; the schedule
            # restarts from now, dropping the missed slots instead of running them back to back
            self.resyncs += 1
            self.skipped += lag // self.period_ns
            self._next = now + self.period_ns
            return due
        if lag < 0:
            remaining = -lag - self.spin_ns
            if remaining > 0:
                self._sleep(remaining * 1e-9)
            while (now := self._clock()) < due:
                if idle is not None:
                    idle(due - now)
                self._sleep(0.0)  # releases the GIL; a ~56 µs nap at the default timer slack (docstring)
        self._next = due + self.period_ns
        return due

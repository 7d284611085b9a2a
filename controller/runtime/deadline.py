"""The soft deadline on the RT thread: simulated time never outruns the controller.

A simulated robot has no reason to fall because the computer is slow — only a real one cannot wait. So with
``LoopOptions.deadline = "soft"`` (the default) the RT loop asks :class:`SoftDeadline`, every tick:

- **which snapshot may step the simulation**: one of the last ``max_snapshot_age`` ticks at most, and never
  one computed before the simulation was last reset (``Sim.resets``: a reset jumps the state, and the
  snapshot of a fallen robot is no snapshot of a standing one). When the newest is older,
  :meth:`SoftDeadline.young` blocks in the carrier's ``wait_for`` — off the CPU, on a pipe or an event —
  until the non-RT side publishes a young enough one: the real-time factor drops, the physics stays what a
  lock-step run with snapshots that old gives;
- **whether a failed QP is solved again** before the simulation steps (:meth:`SoftDeadline.may_resolve`):
  on a fresh solver with the snapshot of the tick's own state. A fresh solve that fails too means the
  problem has no solution at this state (the robot is falling), not that the solver stalled — measured, such
  a solve takes 50–70 ms at the full iteration cap — so the ticks of that run of failures then keep the last
  safe torque without re-solving, until a solve succeeds; after a detected fall nothing is re-solved.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from controller.robot.sim import Sim
from controller.runtime.loop_options import LoopContext, LoopError
from controller.runtime.nonrt import NonRtThread
from controller.runtime.nonrt_process import NonRtProcess
from controller.wbc.dynamics import DynamicsSnapshot
from controller.wbc.step import StepOutput, WholeBodyController

Array = NDArray[np.float64]


class LoopStopping(LoopError):
    """The loop was asked to stop while a tick waited for its snapshot: the tick does not step."""


class SoftDeadline:
    """Bookkeeping of the soft deadline for one run (RT thread only)."""

    def __init__(
        self,
        nonrt: NonRtThread | NonRtProcess,
        sim: Sim,
        max_age: int,
        timeout_s: float,
        stopping: threading.Event,
        clock: Callable[[], int] = time.perf_counter_ns,
    ) -> None:
        """Args:
        nonrt: The non-RT side to wait for.
        sim: The simulation (its reset counter).
        max_age: The oldest snapshot a tick may step the simulation with [ticks], ≥ 0.
        timeout_s: A wait longer than this is an error [s].
        stopping: Set when the loop is asked to stop: a wait then ends (:class:`LoopStopping`).
        clock: Monotonic clock [ns].
        """
        self.nonrt = nonrt
        self.sim = sim
        self.max_age = max_age
        self.timeout_s = timeout_s
        self.stopping = stopping
        self.clock = clock
        self.valid_from = 0  # tick of the first state posted after the last reset of the simulation
        self._valid_q: Array | None = None  # ... and that state's configuration
        self._resets = sim.resets
        self._resolving = True  # False within a run of failures whose fresh re-solve failed too
        self.resolves = 0  # ticks whose failed QP was solved again, since start

    def posted(self, tick: int, q: Array) -> None:
        """After every post of a state (``tick``, configuration ``q``) to the non-RT side: the first post
        after a reset of the simulation is the oldest state a snapshot may come from. A state re-posted for
        the same tick after a reset command (the one posted at the end of the tick before was the old
        state's, and its snapshot carries the same tick) is told apart by its configuration."""
        if self.sim.resets != self._resets:
            self._resets = self.sim.resets
            self.valid_from, self._valid_q = tick, q

    def usable(self, snap: DynamicsSnapshot, tick: int, max_age: int | None = None) -> bool:
        """Whether tick ``tick`` may step the simulation with ``snap``: at most ``max_age`` (default: the
        deadline's) ticks old, and computed from a state posted after the last reset."""
        if snap.tick < tick - (self.max_age if max_age is None else max_age) or snap.tick < self.valid_from:
            return False
        return snap.tick > self.valid_from or self._valid_q is None or np.array_equal(snap.q, self._valid_q)

    def young(self, tick: int, max_age: int | None = None) -> tuple[DynamicsSnapshot, int]:
        """The newest snapshot if tick ``tick`` may use it (:meth:`usable`), else the first usable one the
        non-RT side publishes (blocking, off the CPU); and the time blocked [ns].

        Raises:
            NonRtError: If the non-RT side failed, exited, or hung for ``timeout_s``.
            LoopStopping: If the loop was asked to stop meanwhile.
        """
        snap: DynamicsSnapshot | None = self.nonrt.latest()
        assert snap is not None
        if self.usable(snap, tick, max_age):
            return snap, 0
        start = self.clock()
        oldest = max(tick - (self.max_age if max_age is None else max_age), self.valid_from)
        while snap is not None and not self.usable(snap, tick, max_age):
            snap = self.nonrt.wait_for(oldest, self.timeout_s, self.stopping, newer_than=snap)
        if snap is None:
            raise LoopStopping
        return snap, self.clock() - start

    def may_resolve(self, out: StepOutput, ctx: LoopContext, controller: WholeBodyController) -> bool:
        """Whether this tick's output must be solved again before the simulation steps."""
        if out.qp_ok:
            self._resolving = True
            return False
        return (
            self._resolving
            and not ctx.paused
            and ctx.fall.fallen is None
            and getattr(controller, "uses_snapshot", True)  # qp/hqp read no snapshot and retry on their own
        )

    def resolved(self, out: StepOutput) -> None:
        """Record the outcome of a re-solve."""
        self.resolves += 1
        self._resolving = out.qp_ok

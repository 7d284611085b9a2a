"""Which dynamics snapshot a lock-step tick uses, and who computes it.

Two deterministic schedules, N = ``snapshot_every`` [ticks]:

- **synchronous** (``pipelined=False``): at every tick k with k mod N = 0 the snapshot is computed from
  q_k before the RT step of that tick; ticks see snapshots 0 … N − 1 ticks old.
- **pipelined** (``pipelined=True``): the snapshot computed from q_k is used from tick k + N to k + 2N − 1
  (age N … 2N − 1; the first one, from q_0, from tick 0). That is the two-thread structure of Fig. 1–2
  with a non-RT side that takes N ticks per update, made deterministic — and it lets a worker process
  (``nonrt_process.py``, the other core) compute the snapshot of q_k while this process runs the N RT
  ticks in between. With ``worker=True`` the run waits for that snapshot at tick k + N if it is not there
  yet; with ``worker=False`` the same schedule is computed in-process — the same numbers, bit for bit
  (tested), only slower.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from controller.errors import WbcError
from controller.runtime.nonrt_process import NonRtProcess
from controller.scenarios.source import AssemblySource
from controller.wbc.dynamics import DynamicsSnapshot
from controller.wbc.step import WholeBodyController

Array = NDArray[np.float64]

#: How long a pipelined run waits for the worker's snapshot before giving up [s].
WORKER_TIMEOUT_S = 30.0


class LockstepSnapshots:
    """The snapshot of each lock-step tick (call :meth:`at` once per tick, in order; then :meth:`close`)."""

    def __init__(
        self,
        controller: WholeBodyController,
        every: int,
        pipelined: bool = False,
        worker: AssemblySource | None = None,
    ) -> None:
        """Args:
        controller: Computes the in-process snapshots (all of them unless a worker is given).
        every: N, the refresh period [ticks] (≥ 1).
        pipelined: Use each snapshot N ticks after its state (see the module docstring).
        worker: With ``pipelined``: build the same controller from this source in a worker process and
            let it compute the snapshots; None computes them in-process.
        """
        if every < 1:
            raise WbcError(f"--snapshot-every must be ≥ 1 tick, got {every}")
        if worker is not None and not pipelined:
            raise WbcError(
                "a snapshot worker needs the pipelined schedule (the synchronous one waits anyway)"
            )
        self.controller = controller
        self.every = every
        self.pipelined = pipelined
        self._source = worker
        self._worker: NonRtProcess | None = None
        self._current: DynamicsSnapshot | None = None
        self._pending: DynamicsSnapshot | None = None
        self._first_used = False
        # (tick, q, claim) of a synchronous snapshot started ahead by prefetch
        self._soon: tuple[int, Array, Callable[[], DynamicsSnapshot]] | None = None
        #: Time spent waiting for the worker [s].
        self.waited_s = 0.0

    def start(self, q: Array) -> None:
        """Compute the snapshot of q_0 (nq,), which every schedule starts from, and start the worker."""
        if self._current is not None:
            raise WbcError("LockstepSnapshots.start runs once, before the first tick")
        self._current = self._pending = self.controller.snapshot(q, 0)
        self._first_used = False
        if self._source is not None:
            self._worker = NonRtProcess(self._source, self._current)
            self._worker.start()

    def at(self, tick: int, q: Array) -> tuple[DynamicsSnapshot, float]:
        """The snapshot for ``tick`` at configuration ``q`` (nq,), and its compute time [ms] if it is
        used for the first time on this tick (NaN otherwise)."""
        if self._current is None:
            self.start(q)
        current = self._current
        assert current is not None
        previous = current if self._first_used else None
        self._first_used = True
        if tick % self.every == 0 and tick > 0:
            if not self.pipelined:
                self._current = self._synchronous(tick, q)
            elif self._worker is None:
                self._current, self._pending = self._pending, self.controller.snapshot(q, tick)
            else:
                # At tick N the snapshot due is q_0's, which we hold already: the worker's copy of it is a
                # new object, which would cost the QP a matrix update that the in-process schedule skips.
                if current.tick != tick - self.every:
                    self._current = self._wait_for(tick - self.every)
                self._worker.post_state(tick, q)
        snap = self._current
        assert snap is not None
        fresh = snap is not previous
        return snap, snap.compute_ns * 1e-6 if fresh else math.nan

    def prefetch(self, tick: int, q: Array) -> None:
        """The synchronous schedule's snapshot for ``tick`` at ``q``, started now if that tick takes one:
        on the native backend it is computed on the native core's non-RT thread while the caller finishes
        the previous tick (records it), and :meth:`at` claims it — the same snapshot as computed there."""
        if self.pipelined or tick % self.every != 0 or tick <= 0:
            return
        self._claim_soon()  # one at a time
        self._soon = (tick, np.array(q, dtype=float), self.controller.snapshot_soon(q, tick))

    def _synchronous(self, tick: int, q: Array) -> DynamicsSnapshot:
        soon = self._soon
        if soon is not None and soon[0] == tick and np.array_equal(soon[1], q):
            self._soon = None
            return soon[2]()
        self._claim_soon()  # started for another tick or state (a reset moved the sim): not this one's
        return self.controller.snapshot(q, tick)

    def _claim_soon(self) -> None:
        soon, self._soon = self._soon, None
        if soon is not None:
            soon[2]()

    def _wait_for(self, tick: int) -> DynamicsSnapshot:
        worker = self._worker
        assert worker is not None
        snap = worker.latest()
        if snap.tick == tick:
            return snap
        start = time.perf_counter()
        deadline = start + WORKER_TIMEOUT_S
        while (snap := worker.latest()).tick != tick:
            worker.check()
            if time.perf_counter() > deadline:
                raise WbcError(
                    f"the snapshot worker did not deliver tick {tick} within {WORKER_TIMEOUT_S:g} s "
                    f"(newest: tick {snap.tick})"
                )
            time.sleep(0)  # yield; the worker is on the other core
        self.waited_s += time.perf_counter() - start
        return snap

    def close(self) -> None:
        """Stop the worker process, if any, and claim a prefetched snapshot (idempotent)."""
        self._claim_soon()
        if self._worker is not None:
            self._worker.stop()
            self._worker = None

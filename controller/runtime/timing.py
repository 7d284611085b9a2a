"""Per-tick loop instrumentation: a preallocated ring of tick timings and the status derived from it.

Definitions (design.md §6, issue 3):

- tick k is *scheduled* at s_k = t₀ + k·Δt (Δt = the sim timestep, 1 ms); after a re-sync t₀ moves;
- *lateness* = start_k − s_k [ns] (how late the tick began);
- *tick time* = end_k − start_k [ns]: everything the RT thread does in the tick (state, commands,
  targets, controller step, sim step, hook);
- *RT compute* = ``StepOutput.rt_ns`` (kinematics + QP + Γ, the paper's RT-thread time);
- a tick is *late* when it ends after s_k + Δt: it began more than one period after its schedule or ran
  past the end of its period (both readings of "late" in the issue are covered by this one test);
- *age* = k − tick of the snapshot used [ticks]; *non-RT* = ``compute_ns`` of a snapshot on the tick it
  was first used (NaN on other ticks);
- *wait* = time the tick blocked for a young enough snapshot (the soft deadline; inside the tick time).

Each status window also says whether and why it ran slower than real time (``slowdown.py``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from controller.runtime.slowdown import CAUSES, NONE, slowdown_cause, slowdown_text

Array = NDArray[np.float64]

#: Signals of :class:`TickRing` (all float64; NaN where a tick has no value).
SIGNALS: tuple[str, ...] = (
    "scheduled_ns",  # s_k relative to the loop start [ns]
    "lateness_ns",  # start − s_k [ns]
    "tick_ns",  # end − start [ns]
    "rt_ns",  # controller step [ns]
    "nonrt_ns",  # compute time of a snapshot used for the first time on this tick [ns]
    "age_ticks",  # k − snapshot tick
    "qp_iter",  # proxsuite iterations
    "qp_ok",  # 1 solved, 0 failed
    "late",  # 1 late, 0 on time
    "wait_ns",  # blocked for a young enough snapshot [ns] (soft deadline), inside tick_ns
)


class TickRing:
    """Fixed-capacity ring of per-tick timings, written by the RT thread only.

    Another thread reads it only after the RT thread has stopped (:meth:`arrays`); while running, the
    RT thread itself summarises the last window into an immutable :class:`LoopStatus`.
    """

    def __init__(self, capacity: int) -> None:
        """Args:
        capacity: Ticks kept (the newest ``capacity`` ticks) [ticks], ≥ 1.
        """
        self.capacity = max(1, int(capacity))
        self.count = 0  # ticks recorded so far (may exceed capacity)
        self._data = np.full((len(SIGNALS), self.capacity), np.nan)

    def record(
        self,
        scheduled_ns: int,
        lateness_ns: int,
        tick_ns: int,
        rt_ns: int,
        nonrt_ns: float,
        age_ticks: int,
        qp_iter: int,
        qp_ok: bool,
        late: bool,
        wait_ns: int = 0,
    ) -> None:
        """Store one tick (a handful of scalar stores; no allocation)."""
        column = self._data[:, self.count % self.capacity]
        column[0] = scheduled_ns
        column[1] = lateness_ns
        column[2] = tick_ns
        column[3] = rt_ns
        column[4] = nonrt_ns
        column[5] = age_ticks
        column[6] = qp_iter
        column[7] = qp_ok
        column[8] = late
        column[9] = wait_ns
        self.count += 1

    def last(self, n: int) -> Mapping[str, Array]:
        """The newest min(n, recorded, capacity) ticks, oldest first, per signal (copies)."""
        n = min(n, self.count, self.capacity)
        end = self.count % self.capacity
        index = np.arange(end - n, end) % self.capacity
        return {name: self._data[i, index] for i, name in enumerate(SIGNALS)}

    def arrays(self) -> Mapping[str, Array]:
        """Every retained tick, oldest first, per signal (copies)."""
        return self.last(self.capacity)


def percentile(x: Array, p: float) -> float:
    """The p-th percentile of the finite entries of x, NaN if there are none."""
    finite = x[np.isfinite(x)]
    return float(np.percentile(finite, p)) if finite.size else float("nan")


@dataclass(frozen=True)
class LoopStatus:
    """What the loop reports once per window (immutable; published by the RT thread).

    Attributes:
        ticks: Ticks run since start.
        sim_time_s: Simulated time [s].
        wall_time_s: Wall time since the first tick [s].
        rate_hz: Ticks per wall second over the last window [Hz].
        late_window: Late ticks in the last window.
        late_total: Late ticks since start.
        rt_p50_ms, rt_p99_ms: Controller step over the window [ms].
        tick_p99_ms: Whole tick over the window, waits for the snapshot excluded [ms].
        lateness_p99_ms: Start lateness over the window [ms].
        age_p50, age_p99: Snapshot age over the window [ticks].
        nonrt_p50_ms: Snapshot compute time over the window [ms] (NaN if none arrived).
        resyncs: Re-syncs since start (the loop fell > 0.1 s behind and skipped ahead).
        qp_failures: Ticks whose QP did not solve, since start.
        rejected_commands: Commands that raised a WbcError, since start.
        last_rejection: The message of the last rejected command ("" if none).
        rt_cpu_share: CPU time the RT thread got over the window / the window's wall time [-] (NaN: not
            measured). A busy-waiting RT thread on a vCPU of its own is near 1; well below, the OS gave its
            CPU to others — Linux's autogroup scheduling shares the CPU equally between sessions whatever
            the nice values (README, "Web studio").
        window_rtf: Simulated time over wall time in the last window [-] (``real_time_factor`` is since
            start).
        slowdown: Why the last window ran slower than real time: an index into ``slowdown.CAUSES`` (0: it
            did not).
        wait_ms: Time the RT thread blocked for snapshots in the last window [ms] (soft deadline).
        waits: Ticks of the last window that waited for a snapshot.
        resolves: Ticks whose failed QP was solved again on a fresh solver, since start (soft deadline).
        deadline: The loop's deadline, "soft" or "hard" (``LoopOptions.deadline``).
        period_ms: One tick's period Δt [ms].
    """

    ticks: int
    sim_time_s: float
    wall_time_s: float
    rate_hz: float
    late_window: int
    late_total: int
    rt_p50_ms: float
    rt_p99_ms: float
    tick_p99_ms: float
    lateness_p99_ms: float
    age_p50: float
    age_p99: float
    nonrt_p50_ms: float
    resyncs: int
    qp_failures: int
    rejected_commands: int = 0
    last_rejection: str = ""
    rt_cpu_share: float = math.nan
    window_rtf: float = math.nan
    slowdown: int = NONE
    wait_ms: float = 0.0
    waits: int = 0
    resolves: int = 0
    deadline: str = "soft"
    period_ms: float = 1.0

    @property
    def real_time_factor(self) -> float:
        """Simulated time per wall time [-]."""
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else float("nan")

    @property
    def slowdown_cause(self) -> str:
        """The name of :attr:`slowdown` (``slowdown.CAUSES``: none, snapshot, long_ticks, off_cpu)."""
        return CAUSES[self.slowdown]

    def slowdown_text(self) -> str:
        """Why the last window was slower than real time, in words ("" if it was not)."""
        return slowdown_text(
            self.window_rtf,
            self.slowdown,
            self.nonrt_p50_ms,
            self.tick_p99_ms,
            self.rt_cpu_share,
            self.period_ms,
        )

    def line(self) -> str:
        """A one-line summary for a terminal, ending with why the loop was slow if it was."""
        late_pct = 100.0 * self.late_total / self.ticks if self.ticks else 0.0
        soft = f", waited {self.waits} ticks {self.wait_ms:.0f} ms" if self.deadline == "soft" else ""
        line = (
            f"t={self.sim_time_s:7.2f} s  {self.rate_hz:7.1f} Hz  late {self.late_window:3d} "
            f"(total {self.late_total}, {late_pct:.3f} %)  "
            f"RT p50 {self.rt_p50_ms:.3f} p99 {self.rt_p99_ms:.3f} ms  tick p99 {self.tick_p99_ms:.3f} ms  "
            f"age p50 {self.age_p50:.0f} p99 {self.age_p99:.0f}  non-RT p50 {self.nonrt_p50_ms:.3f} ms  "
            f"rtf {self.real_time_factor:.3f} (window {self.window_rtf:.3f})  resyncs {self.resyncs}  "
            f"RT thread on CPU {100.0 * self.rt_cpu_share:.0f} %  deadline {self.deadline}{soft}"
        )
        why = self.slowdown_text()
        return f"{line}  — {why}" if why else line


def window_status(
    ring: TickRing,
    window: int,
    *,
    sim_time_s: float,
    wall_time_s: float,
    window_wall_s: float,
    late_total: int,
    resyncs: int,
    qp_failures: int,
    rejected_commands: int,
    last_rejection: str,
    rt_cpu_share: float = math.nan,
    period_ns: int = 1_000_000,
    resolves: int = 0,
    deadline: str = "soft",
) -> LoopStatus:
    """Summarise the last ``window`` ticks of ``ring`` (called by the RT thread, ~60 µs)."""
    w = ring.last(window)
    n = w["tick_ns"].size
    wait = np.nan_to_num(w["wait_ns"])
    working = w["tick_ns"] - wait  # [ns] each tick without its wait
    sim_s = n * period_ns * 1e-9
    window_rtf = sim_s / window_wall_s if window_wall_s > 0 else math.nan
    cause = slowdown_cause(
        window_rtf,
        lost_s=window_wall_s - sim_s,
        wait_s=float(wait.sum()) * 1e-9,
        long_s=float(np.maximum(working - period_ns, 0.0).sum()) * 1e-9,
    )
    return LoopStatus(
        ticks=ring.count,
        sim_time_s=sim_time_s,
        wall_time_s=wall_time_s,
        rate_hz=n / window_wall_s if window_wall_s > 0 else float("nan"),
        late_window=int(np.nansum(w["late"])),
        late_total=late_total,
        rt_p50_ms=percentile(w["rt_ns"], 50) * 1e-6,
        rt_p99_ms=percentile(w["rt_ns"], 99) * 1e-6,
        tick_p99_ms=percentile(working, 99) * 1e-6,
        lateness_p99_ms=percentile(w["lateness_ns"], 99) * 1e-6,
        age_p50=percentile(w["age_ticks"], 50),
        age_p99=percentile(w["age_ticks"], 99),
        nonrt_p50_ms=percentile(w["nonrt_ns"], 50) * 1e-6,
        resyncs=resyncs,
        qp_failures=qp_failures,
        rejected_commands=rejected_commands,
        last_rejection=last_rejection,
        rt_cpu_share=rt_cpu_share,
        window_rtf=window_rtf,
        slowdown=cause,
        wait_ms=float(wait.sum()) * 1e-6,
        waits=int(np.count_nonzero(wait)),
        resolves=resolves,
        deadline=deadline,
        period_ms=period_ns * 1e-6,
    )

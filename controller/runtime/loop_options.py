"""The vocabulary of the real-time loop: its options, what a tick reports, and the hooks' context.

Extension points for a transport layer (the Zenoh bus) that must not touch the loop's internals:

- **commands** — put any ``Command`` (a callable taking the :class:`LoopContext`) on
  ``ControlLoop.commands`` (a :class:`queue.SimpleQueue`) from any thread; the RT thread drains the queue
  at the start of each tick, before it reads the state. A command that raises :class:`WbcError` is
  rejected (counted, its message in the status); the tick goes on.
- **per-tick hook** — ``ControlLoop(on_tick=hook)``: ``hook(context, info)`` runs on the RT thread at the
  end of every tick with an immutable :class:`TickInfo` (state, targets, controller output, timing). It
  counts in the tick's time, so it should only copy/encode and hand over (e.g. ``tobytes()`` + publish).
- **slack hook** — ``ControlLoop(on_slack=hook)``: the same call, made after the tick has ended and been
  timed (in the slack before the next tick is due). Its cost shows as lateness of the next tick only when it
  overruns the slack; the Zenoh bus publishes the state from here.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

from controller.errors import WbcError
from controller.robot.sim import Sim, SimState
from controller.runtime.fall import Fall, FallDetector
from controller.runtime.timing import LoopStatus
from controller.scenarios.assembly import Assembly
from controller.scenarios.source import AssemblySource
from controller.wbc.step import StepOutput
from controller.wbc.tasks import TaskTarget

#: Carriers of the non-RT side: a worker process over shared memory, or a thread of this process.
NONRT_KINDS: tuple[str, ...] = ("process", "thread")
#: Deadlines of the live loop: "soft" (simulated time waits for the controller) or "hard" (a real robot's:
#: never wait, whatever the snapshot's age).
DEADLINES: tuple[str, ...] = ("soft", "hard")


#: Soft deadline: the oldest snapshot a tick may step the simulation with, by default [ticks]: 0, the
#: snapshot of the tick's own state — the physics of the lock-step run. Measured (docs/performance.md, "The
#: soft deadline"; why: docs/design.md, "The soft deadline"): 1 tick already lets the palm's measured CoP
#: pass its bound during scenario #1's CoM move, 3 by 5–7 mm, 5 lifts a foot.
DEFAULT_MAX_SNAPSHOT_AGE = 0
#: The largest ``max_snapshot_age`` accepted [ticks] (1 s of a 1 kHz loop).
MAX_SNAPSHOT_AGE_LIMIT = 1000


class LoopError(WbcError):
    """Invalid loop options, misuse (start twice), or a failure of the RT or non-RT side."""


@dataclass(frozen=True)
class LoopOptions:
    """How to run the two-sided loop (validated by :meth:`validate`).

    The defaults are the measured best on this 2-core VM (docs/performance.md), and five of them depend on
    the backend (:data:`BACKEND_DEFAULTS`, filled in by :meth:`for_backend` when the loop is built). On the
    native core (a tick ~0.06 ms, a snapshot ~0.2 ms, the GIL released inside both) the non-RT side is a
    thread of this process, the RT thread sleeps to 0.1 ms before each due time and then spins, every tick
    adopts the newest snapshot, and both threads run at SCHED_FIFO where the OS allows it (RT 50, non-RT
    49): ``wbc-studio loop-bench``, alternated 12 s runs of paper-1 at the hard deadline, gave 0–0.017 %
    late ticks, RTF 1.000 and snapshot age p99 1 tick, against 0.096 % late and age p99 44 for the worker
    process with the busy-wait; beside a browser, FIFO took the soft-deadline loop from 42 % late to
    0.2–0.3 %. On the Python backend a thread shares the GIL with the tick (49–98 % late), so the non-RT
    side is a worker process, the RT thread busy-waits through the slack (an idle vCPU made the next
    CPython tick ~40 % slower: 13–21 % late → < 1 %; a busy-waiting SCHED_FIFO thread is throttled by the
    kernel at 95 % of a CPU, so it stays time-shared) and adopts a snapshot every 2nd tick. On both: the RT
    thread at nice −20 when the OS allows it, the next snapshot fetched in the slack after each tick, and a
    re-sync as soon as the loop is 2 ms behind. design.md §6 asks for a re-sync only beyond 0.1 s; measured,
    catching up lags of up to 0.1 s back to back multiplies the late ticks (~3 per ms of stall at ~0.35 ms
    of slack per tick), while re-syncing at 2 ms cost no measurable real-time factor (≥ 0.999).

    Attributes:
        source: The controller to build (scenario, weights, method, decomposition).
        deadline: One of :data:`DEADLINES`. ``"soft"`` (the default): a simulated robot has no reason to
            fall because the computer is slow, so before a tick steps the simulation with a snapshot older
            than ``max_snapshot_age`` — or with one computed before the sim was reset — the RT thread blocks
            (off the CPU: ``NonRtThread``/``NonRtProcess.wait_for``) until the non-RT side has a young enough
            one; and a tick whose QP fails is solved again on a fresh solver with the snapshot of its own
            state before the sim steps (if that fails too, the last safe torque, counted as a failure; the
            ticks of the same run of failures then keep it without re-solving, until a solve succeeds). The
            real-time factor drops instead, and the status says why. ``"hard"``: never wait, as a real robot
            cannot — for studying what staleness does.
        max_snapshot_age: Soft deadline: the oldest snapshot a tick may step the simulation with [ticks],
            ≥ 0 (0: the snapshot of the tick's own state, i.e. lock-step). Chosen by measurement
            (docs/performance.md, "The soft deadline").
        snapshot_timeout_s: Soft deadline: a wait for the snapshot that lasts longer than this [s] stops the
            loop with an error (a hung non-RT side; a dead or failed one stops it at once).
        nonrt: Non-RT carrier, one of :data:`NONRT_KINDS`; None: the backend's (:data:`BACKEND_DEFAULTS`).
        paced: True: one tick per sim timestep of wall time (1 kHz); False: as fast as possible.
        duration_s: Stop after this much simulated time [s]; None runs until :meth:`stop`.
        switch_interval_s: With ``nonrt="thread"``: ``sys.setswitchinterval`` during the run [s]
            (None keeps the interpreter's, 5 ms by default).
        resync_s: Paced: re-sync when behind schedule by more than this [s] (0.1 s: design.md §6).
        spin_s: Paced: busy-wait this long before each due time instead of sleeping [s] (≥ the period:
            never sleep); None: the backend's (:data:`BACKEND_DEFAULTS`).
        rt_timer_slack_ns: The RT thread's timer slack [ns] (Linux): 1 makes its ``time.sleep(0)`` busy-wait
            a real one (~7 µs a turn, on the CPU) instead of 50 µs naps; None (the default) keeps the OS's
            50 µs — measured, 1 ns gave a modest, noisy gain alone and takes ~12 % more of a CPU from
            everything else, a browser included (docs/performance.md, item 10).
        nonrt_delay_s: Extra sleep after each snapshot computation [s], to emulate a slower non-RT side.
        rt_priority: SCHED_FIFO priority of the RT thread (1–99; Linux, needs CAP_SYS_NICE; best effort
            unless ``require_priority``: refused, the thread still gets ``rt_nice`` if that is allowed); 0:
            time-sharing; None: the backend's (:data:`BACKEND_DEFAULTS`). A FIFO thread must not busy-wait
            through its slack (the kernel throttles RT threads at 95 % of a CPU): the native default spins
            0.1 ms a tick.
        rt_nice: Nice value of the RT thread (−20…0; below 0 needs CAP_SYS_NICE): a time-sharing
            alternative to ``rt_priority`` that the kernel's RT throttling does not stall.
        require_priority: If the OS refuses ``rt_priority``/``rt_nice``: True raises, False runs at normal
            priority and says so in ``ControlLoop.rt_policy``.
        pin_cpus: Pin the RT thread to the last CPU and the non-RT side to the others (Linux), so that
            neither preempts the other and the scheduler never migrates them.
        nonrt_nice: Nice value of the non-RT thread or process (−20…19): > 0 lets the RT thread win a
            core it shares with the non-RT side; < 0 (needs CAP_SYS_NICE) lets the non-RT side win against
            other programs.
        nonrt_priority: SCHED_FIFO priority of the non-RT thread or process (1–99, below ``rt_priority``
            so that the RT thread wins; best effort as ``rt_priority``); 0: time-sharing; None: the
            backend's. With the soft deadline every tick waits for the non-RT side, so its wake-up latency
            beside other programs is the loop's (docs/performance.md, "The live loop on the native core").
        adopt_lateness_s: Take a newer snapshot only on ticks that start at most this late [s]: a new
            snapshot costs the QP a full matrix update (~0.08 ms in the paced loop), so a tick that is
            already behind keeps the current one and catches up. None: always take the newest.
        prefetch: Poll (and, for the process route, decode ~20–80 µs) the newest snapshot at the end of
            each tick, in its slack, rather than at the start of the next one.
        fetch_while_waiting: With ``prefetch`` and paced: keep fetching (and preparing) while busy-waiting
            for the next due time (until ``control_loop.FETCH_GUARD_NS`` before it), so a snapshot the
            worker finishes in the slack is taken a tick earlier. Off by default: with the Zenoh bus in
            the process (its threads share the GIL with the spin) it made the late ticks publishing at
            1 kHz 10–17 % against 1.4–3.9 % (``wbc-studio bus-bench``, alternated runs, 1621fa4).
        prepare: Paced, with ``prefetch``: adopt the fetched snapshot into the QP in the slack when the next
            tick will take it (``WholeBodyController.prepare``: the QP's matrix update and refactorisation,
            ~60 µs of the adopting tick otherwise), so every tick costs what a tick that keeps its snapshot
            costs (strategy study, docs/performance.md: RT p50 0.25–0.39 → 0.17–0.32 ms). Unpaced loops
            never prepare: there it would add a solve to every adoption.
        adopt_every: ... and at most every this many ticks [ticks]: each adoption costs the RT tick the QP's
            full matrix update or, with ``prepare``, the slack that update. None: 1 unpaced (ticks then come
            faster than snapshots, and the age in ticks grows with the speed: with 2, one of two 20 s runs
            of paper-1 lifted a foot); paced, the backend's (:data:`BACKEND_DEFAULTS`): 1 on the native
            core (age p99 2 → 1 at no measurable cost, ``loop-bench``), 2 on the Python one (late ticks
            2.0 → 0.56 %, age p99 5 → 4 without ``prepare``).
        adopt_max_age: ... unless the snapshot in use is this old [ticks]: then take the newest anyway.
        status_every: Ticks per status window (the status line, rate and percentiles) [ticks].
        ring_ticks: Ticks of timing kept in the ring buffer [ticks].
        post_next_state: Post the state for tick k + 1 to the non-RT side at the end of tick k (right after
            the sim step) instead of at the start of tick k + 1: the worker then computes its snapshot
            while the RT thread waits for its next due time, not while it computes its tick (sharing a
            core's caches and execution units with it), and the snapshot is a tick younger.
        reset_on_divergence: When MuJoCo finds the simulated state diverged (it then resets its data to
            qpos0, a posture nobody asked for: ``Sim.step``), reset the robot to the standing posture as the
            reset command does and log the sim time in :attr:`LoopContext.divergences` (the live controller).
            False leaves it to the caller (headless runs count it as a fall).
    """

    source: AssemblySource = field(default_factory=AssemblySource)
    deadline: str = "soft"
    max_snapshot_age: int = DEFAULT_MAX_SNAPSHOT_AGE
    snapshot_timeout_s: float = 10.0
    nonrt: str | None = None
    paced: bool = True
    duration_s: float | None = None
    switch_interval_s: float | None = None
    resync_s: float = 2e-3
    spin_s: float | None = None
    rt_timer_slack_ns: int | None = None
    nonrt_delay_s: float = 0.0
    rt_priority: int | None = None
    rt_nice: int = -20
    require_priority: bool = False
    pin_cpus: bool = False
    nonrt_nice: int = 0
    nonrt_priority: int | None = None
    adopt_lateness_s: float | None = 2e-4
    prefetch: bool = True
    fetch_while_waiting: bool = False
    prepare: bool = True
    adopt_every: int | None = None
    adopt_max_age: int = 10
    status_every: int = 1000
    ring_ticks: int = 1 << 17
    reset_on_divergence: bool = False
    post_next_state: bool = True

    def validate(self) -> None:
        """Raise :class:`LoopError` naming the first invalid option and what is allowed."""
        if self.deadline not in DEADLINES:
            raise LoopError(f"unknown deadline {self.deadline!r}; deadlines are: {', '.join(DEADLINES)}")
        if isinstance(self.max_snapshot_age, bool) or not isinstance(self.max_snapshot_age, int):
            raise LoopError(f"max_snapshot_age must be a number of ticks, got {self.max_snapshot_age!r}")
        if not 0 <= self.max_snapshot_age <= MAX_SNAPSHOT_AGE_LIMIT:
            raise LoopError(
                f"max_snapshot_age must be 0–{MAX_SNAPSHOT_AGE_LIMIT} ticks, got {self.max_snapshot_age}"
            )
        if not (self.snapshot_timeout_s > 0 and math.isfinite(self.snapshot_timeout_s)):
            raise LoopError(f"snapshot_timeout_s must be finite and > 0 s, got {self.snapshot_timeout_s}")
        if self.nonrt is not None and self.nonrt not in NONRT_KINDS:
            raise LoopError(f"unknown non-RT kind {self.nonrt!r}; kinds are: {', '.join(NONRT_KINDS)}")
        if self.duration_s is not None and not (self.duration_s > 0 and math.isfinite(self.duration_s)):
            raise LoopError(f"duration must be a positive number of seconds or None, got {self.duration_s}")
        if self.rt_timer_slack_ns is not None and not 1 <= self.rt_timer_slack_ns <= 10_000_000:
            raise LoopError(f"RT timer slack must be 1 ns … 10 ms or None, got {self.rt_timer_slack_ns}")
        if self.switch_interval_s is not None and not self.switch_interval_s > 0:
            raise LoopError(f"switch interval must be > 0 s or None, got {self.switch_interval_s}")
        if self.switch_interval_s is not None and self.nonrt not in (None, "thread"):
            raise LoopError("a switch interval only applies to nonrt='thread' (the process route has no GIL")
        for name in ("resync_s", "spin_s", "nonrt_delay_s"):
            value = getattr(self, name)
            if value is None and name == "spin_s":
                continue
            if not (value >= 0 and math.isfinite(value)):
                raise LoopError(f"{name} must be a finite number ≥ 0 s, got {value}")
        for name in ("rt_priority", "nonrt_priority"):
            value = getattr(self, name)
            if value is not None and not 0 <= value <= 99:
                raise LoopError(f"{name} must be 1–99 (SCHED_FIFO), 0 (time-sharing) or None, got {value}")
        if not -20 <= self.rt_nice <= 0:
            raise LoopError(f"rt_nice must be −20…0, got {self.rt_nice}")
        if self.adopt_lateness_s is not None and not self.adopt_lateness_s >= 0:
            raise LoopError(f"adopt_lateness_s must be ≥ 0 s or None, got {self.adopt_lateness_s}")
        if self.adopt_every is not None and self.adopt_every < 1:
            raise LoopError(f"adopt_every must be ≥ 1 tick or None, got {self.adopt_every}")
        if self.adopt_max_age < 1:
            raise LoopError(f"adopt_max_age must be ≥ 1 tick, got {self.adopt_max_age}")
        if not -20 <= self.nonrt_nice <= 19:
            raise LoopError(f"nonrt_nice must be −20…19, got {self.nonrt_nice}")
        if self.status_every < 1 or self.ring_ticks < self.status_every:
            raise LoopError(
                "need status_every ≥ 1 and ring_ticks ≥ status_every, "
                f"got {self.status_every} and {self.ring_ticks}"
            )

    def for_backend(self, backend: str) -> LoopOptions:
        """These options with every field left None (:data:`BACKEND_DEFAULTS`) set to ``backend``'s default.

        Raises:
            LoopError: For a backend without defaults, or options that are invalid once filled in.
        """
        defaults = BACKEND_DEFAULTS.get(backend)
        if defaults is None:
            known = ", ".join(BACKEND_DEFAULTS)
            raise LoopError(f"no loop defaults for backend {backend!r}; backends: {known}")
        filled = {name: value for name, value in defaults.items() if getattr(self, name) is None}
        if not self.paced:
            filled.pop("adopt_every", None)  # unpaced: 1 (the loop's own rule)
        out = replace(self, **filled) if filled else self
        out.validate()
        return out


#: The loop's defaults that depend on the controller's backend (``LoopOptions`` fields left None), chosen
#: by ``wbc-studio loop-bench`` (native) and the strategy study of docs/performance.md (Python).
BACKEND_DEFAULTS: dict[str, dict[str, Any]] = {
    "native": {"nonrt": "thread", "spin_s": 1e-4, "adopt_every": 1, "rt_priority": 50, "nonrt_priority": 49},
    "python": {"nonrt": "process", "spin_s": 1e-3, "adopt_every": 2, "rt_priority": 0, "nonrt_priority": 0},
}


class TickInfo(NamedTuple):
    """What one tick did, handed to the per-tick hook (immutable).

    Attributes:
        tick: Tick index k (0 at start).
        state: The state the controller saw (before the sim step).
        targets: The task targets of this tick.
        output: The controller's output (torque, QP status, predicted wrenches, ``rt_ns``...).
        scheduled_ns: Due time s_k relative to the loop start [ns].
        lateness_ns: Start − s_k [ns].
        age_ticks: k − tick of the snapshot used [ticks].
        nonrt_ms: Compute time of the snapshot if it was used for the first time on this tick [ms], else NaN.
    """

    tick: int
    state: SimState
    targets: list[TaskTarget]
    output: StepOutput
    scheduled_ns: int
    lateness_ns: int
    age_ticks: int
    nonrt_ms: float


class LoopContext:
    """What commands and hooks may use, on the RT thread only: the assembly, the sim, a stop request.

    Commands may set ``paused`` (freeze the sim; the ticks, the controller and the hook go on).
    """

    def __init__(self, assembly: Assembly, sim: Sim, request_stop: Callable[[], None]) -> None:
        """Args:
        assembly: The controller, its tasks, contacts and target generator.
        sim: The simulation being driven.
        request_stop: Ends the loop after the current tick.
        """
        self.assembly = assembly
        self.sim = sim
        self.controller = assembly.controller
        self.targets = assembly.targets
        self.request_stop = request_stop
        self.tick = 0  # ticks run so far (updated by the RT thread)
        self.late_ticks = 0  # ticks that ended after their period so far (updated by the RT thread)
        #: True: the sim is frozen (no torque applied, no step); the controller and the hook keep running.
        self.paused = False
        #: Sim times [s] at which the simulation diverged and the loop reset the robot to standing
        #: (``LoopOptions.reset_on_divergence``); appended by the RT thread only.
        self.divergences: list[float] = []
        #: Watches for a fall; reset to the standing height by the loop's start and by ``reset.stand``.
        self.fall = FallDetector(sim, [(c.name, c.frame) for c in assembly.contacts])
        #: Every fall detected so far, in order (appended by the RT thread only; the bus announces them).
        self.falls: list[Fall] = []
        #: The loop's newest status (replaced, never mutated, by the RT thread once per window).
        self.status: LoopStatus | None = None


Command = Callable[[LoopContext], None]
TickHook = Callable[[LoopContext, TickInfo], None]

"""The RT thread at 1 kHz and its non-RT side (paper Fig. 1–2): :class:`ControlLoop`.

RT thread, every tick: drain commands → the sim state (read and posted to the non-RT side at the end of
the previous tick; read and posted again if a command ran) → take the newest snapshot fetched at the end of
the previous tick → with the soft deadline (``deadline.py``, the default), block for a young enough one if it
is too old → targets → ``WholeBodyController.step`` (soft: a failed QP is solved again on a fresh solver with
the snapshot of this state) → apply Γ → ``Sim.step`` → look for a fall (``fall.py``) → read the next state
and post it, so that the worker computes its snapshot in this tick's slack → hook → record timing → fetch
the next snapshot in the slack → slack hook. The non-RT side (``nonrt.py``,
``nonrt_process.py``: a worker process by default, or a thread) loops on the newest state and publishes
snapshots. Modes: paced at wall-clock 1 kHz with re-sync
(``paced=True``, the interactive controller) or as fast as possible (``paced=False``); ``loop.run_async`` is
the async twin of the lock-step ``headless.run``. Extension points (commands, per-tick hook) and the
measured defaults: ``loop_options.py``.
"""

from __future__ import annotations

import math
import queue
import sys
import threading
import time

from controller.errors import WbcError
from controller.robot.sim import Sim
from controller.runtime.deadline import LoopStopping, SoftDeadline
from controller.runtime.joinable import JoinableThread
from controller.runtime.loop_options import Command, LoopContext, LoopError, LoopOptions, TickHook, TickInfo
from controller.runtime.machine import LoadMeter
from controller.runtime.nonrt import NonRtThread
from controller.runtime.nonrt_process import NonRtProcess
from controller.runtime.pacing import Pacer
from controller.runtime.reset import stand
from controller.runtime.scheduling import pin, prioritise, set_timer_slack, split_cpus
from controller.runtime.timing import LoopStatus, TickRing, window_status
from controller.wbc.dynamics import DynamicsSnapshot
from controller.wbc.step import WholeBodyController


class ControlLoop:
    """One run of sim + controller with its non-RT side; ``start`` once, ``stop`` always (or ``with``)."""

    def __init__(
        self, options: LoopOptions, on_tick: TickHook | None = None, on_slack: TickHook | None = None
    ) -> None:
        """Build the controller and the sim (nothing runs yet).

        Args:
            options: What to run and how.
            on_tick: Called on the RT thread at the end of every tick (see ``loop_options.py``).
            on_slack: Called on the RT thread after the tick has ended and been timed, in the slack before
                the next one (e.g. to publish the tick's state; see ``loop_options.py``).
        """
        options.validate()
        self.assembly = options.source.build()
        #: The options as run: the backend's defaults filled in (``LoopOptions.for_backend``).
        self.options = options = options.for_backend(self.assembly.controller.settings.backend)
        spec, robot = self.assembly.spec, self.assembly.robot
        self.sim = Sim(robot, joint_damping=spec.sim.joint_damping)
        self.dt = float(robot.mj_model.opt.timestep)  # [s] one tick
        self.period_ns = round(self.dt * 1e9)
        self.on_tick = on_tick
        self.on_slack = on_slack
        #: Commands to apply at the next tick boundary (any thread may put; the RT thread drains).
        self.commands: queue.SimpleQueue[Command] = queue.SimpleQueue()
        self.ring = TickRing(options.ring_ticks)
        self._status: LoopStatus | None = None  # replaced (never mutated) by the RT thread
        self._cpu_mark = -1  # the RT thread's CPU time at the last status [ns] (-1: not started)
        self._stop = threading.Event()
        self._done = threading.Event()
        self._thread: JoinableThread | None = None
        self._nonrt: NonRtThread | NonRtProcess | None = None
        self._failure: BaseException | None = None
        self._deadline: SoftDeadline | None = None  # the soft deadline's bookkeeping (set by the RT thread)
        self._saved_interval: float | None = None
        self.context = LoopContext(self.assembly, self.sim, self._stop.set)
        self._rejected = 0
        self._last_rejection = ""
        #: Shared-memory segments of the non-RT worker process (empty with a thread), unlinked at stop.
        self.shared_segments: tuple[str, ...] = ()
        #: Scheduling of the RT thread as obtained ("normal" unless rt_priority/rt_nice were granted).
        self._rt_policy = "normal"
        self.timer_slack = ""  # what the RT thread obtained (set by it when it starts)
        #: Scheduling of the non-RT thread/worker as obtained.
        self.nonrt_policy = "normal"

    # ---- lifecycle ------------------------------------------------------------------------------------
    def start(self) -> None:
        """Reset the sim, hold the targets, start the non-RT side, then the RT thread ``wbc-rt``."""
        if self._thread is not None or self._done.is_set():
            raise LoopError("a ControlLoop runs once: build a new one to run again")
        ctl, sim = self.assembly.controller, self.sim
        sim.reset()
        state = sim.state()
        self.assembly.targets.hold(ctl.hold_targets(state.q, state.v))
        self.context.fall.reset(float(ctl.com()[2]))  # the standing height falls are measured from
        first = ctl.snapshot(state.q, 0)
        o = self.options
        if o.nonrt == "thread":
            self._nonrt = NonRtThread(ctl.snapshot, first, o.nonrt_delay_s, o.nonrt_nice)
            if o.switch_interval_s is not None:
                self._saved_interval = sys.getswitchinterval()
                sys.setswitchinterval(o.switch_interval_s)
        else:
            self._nonrt = NonRtProcess(o.source, first, o.nonrt_delay_s, o.nonrt_nice, ctl.method_index)
        try:
            self._nonrt.start()
            if isinstance(self._nonrt, NonRtProcess):
                self.shared_segments = self._nonrt.segments
        except BaseException:
            self.stop()
            raise
        self._thread = JoinableThread(self._run, "wbc-rt", (first,))
        self._thread.start()
        self._schedule()

    @property
    def rt_policy(self) -> str:
        """The RT thread's scheduling as obtained: policy/nice, CPU pinning, timer slack (or why not)."""
        return ", ".join(p for p in (self._rt_policy, self.timer_slack) if p)

    def _schedule(self) -> None:
        """Apply the requested priorities and CPU pinning (best effort unless ``require_priority``)."""
        o, thread, nonrt = self.options, self._thread, self._nonrt
        assert thread is not None and thread.native_id is not None and nonrt is not None
        self._rt_policy, error = prioritise(thread.native_id, o.rt_priority, o.rt_nice)
        nonrt_notes = [nonrt.nice_note or (f"nice {o.nonrt_nice}" if o.nonrt_nice else "")]
        if o.nonrt_priority:
            fifo, nonrt_error = prioritise(nonrt.native_id, o.nonrt_priority, 0)
            nonrt_notes.insert(0, fifo)
            error = error or nonrt_error
        if o.pin_cpus:
            split = split_cpus()
            if split is None:
                nonrt_notes.append("not pinned: fewer than 2 CPUs")
            else:
                rt_cpus, nonrt_cpus = split
                self._rt_policy += ", " + (pin(thread.native_id, rt_cpus) or f"CPU {sorted(rt_cpus)}")
                nonrt_notes.append(pin(nonrt.native_id, nonrt_cpus) or f"CPUs {sorted(nonrt_cpus)}")
        self.nonrt_policy = ", ".join(n for n in nonrt_notes if n) or "normal"
        if error and o.require_priority:
            self.stop()
            raise LoopError(
                f"{error}; run with rt_priority/nonrt_priority 0 and rt_nice 0, with require_priority=False, "
                "or grant CAP_SYS_NICE"
            )

    def stop(self) -> None:
        """Stop the RT thread and the non-RT side and wait for both (idempotent; never raises)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(10.0)
        if self._nonrt is not None:
            self._nonrt.stop()
        if self._saved_interval is not None:
            sys.setswitchinterval(self._saved_interval)
            self._saved_interval = None
        self._done.set()

    def wait(self, timeout_s: float | None = None) -> bool:
        """Wait until the RT thread has finished (duration reached or stopped); True if it has.

        Raises:
            LoopError: If the RT thread or the non-RT side failed.
        """
        thread = self._thread
        if thread is not None:
            finished = thread.join(timeout_s)
        else:
            finished = self._done.is_set()
        if self._failure is not None:
            raise LoopError(f"the loop failed: {self._failure}") from self._failure
        return finished

    def __enter__(self) -> ControlLoop:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def status(self) -> LoopStatus | None:
        """The newest status (one per ``status_every`` ticks, and a final one); None before the first."""
        return self._status

    # ---- the RT thread ----------------------------------------------------------------------------------
    def _drain(self) -> None:
        while True:
            try:
                command = self.commands.get_nowait()
            except queue.Empty:
                return
            try:
                command(self.context)
            except WbcError as exc:
                self._rejected += 1
                self._last_rejection = str(exc)

    def _run(self, first: DynamicsSnapshot) -> None:
        o, ctx, ring, sim = self.options, self.context, self.ring, self.sim
        if o.rt_timer_slack_ns is not None:  # prctl sets the calling thread's slack: it must run here
            self.timer_slack = set_timer_slack(o.rt_timer_slack_ns) or f"timer slack {o.rt_timer_slack_ns} ns"
        ctl, gen, nonrt, hook = self.assembly.controller, self.assembly.targets, self._nonrt, self.on_tick
        slack = self.on_slack
        assert nonrt is not None
        period, window = self.period_ns, o.status_every
        n_max = math.inf if o.duration_s is None else round(o.duration_s / self.dt)
        assert o.spin_s is not None  # filled in by for_backend
        pacer = Pacer(period, round(o.resync_s * 1e9), round(o.spin_s * 1e9)) if o.paced else None
        clock, stop, commands = time.perf_counter_ns, self._stop, self.commands
        adopt_ns = math.inf if o.adopt_lateness_s is None else o.adopt_lateness_s * 1e9
        max_age = o.adopt_max_age
        preparing = o.prefetch and o.prepare and o.paced
        every = o.adopt_every if o.adopt_every is not None else 1  # paced: the backend's (for_backend)
        adopted_at = -every
        snap = previous = first
        prefetch, reset_on_divergence, post_next = o.prefetch, o.reset_on_divergence, o.post_next_state
        soft = None
        if o.deadline == "soft":
            soft = SoftDeadline(nonrt, sim, o.max_snapshot_age, o.snapshot_timeout_s, stop, clock)
            max_age = min(max_age, o.max_snapshot_age + 1)  # adopt the newest before it is too old
        self._deadline = soft
        work = SlackWork(nonrt, ctl, first, preparing)
        fetcher = work.poll if prefetch and o.fetch_while_waiting else None
        following = None  # the state after the last step, posted at the end of that tick (post_next_state)
        tick, late_total, qp_failures = 0, 0, 0
        origin = clock()
        if pacer is not None:
            pacer.start()
            origin = pacer.origin_ns
        window_start = origin
        self._cpu_mark = time.thread_time_ns()
        try:
            while tick < n_max and not stop.is_set():
                due = pacer.wait(fetcher) if pacer is not None else clock()
                start = clock()
                if not commands.empty():
                    self._drain()
                    following = None  # a command may have moved the sim (reset)
                if following is None:
                    state = sim.state()
                    nonrt.post_state(tick, state.q, ctl.method_index)
                    if soft is not None:
                        soft.posted(tick, state.q)  # after a reset: no snapshot of before it steps the sim
                else:
                    state = following  # posted at the end of the previous tick
                prepared = work.take_prepared()
                if prepared is not None:  # already in the QP (the slack's work): no cost here
                    snap = prepared
                    adopted_at = tick
                elif (tick - adopted_at >= every and start - due <= adopt_ns) or tick - snap.tick >= max_age:
                    snap = work.snapshot if prefetch else nonrt.latest()
                    if snap is not previous:
                        adopted_at = tick
                wait_ns = 0
                if soft is not None and not ctx.paused and not soft.usable(snap, tick):
                    snap, wait_ns = soft.young(tick)  # blocks, off the CPU, if it must
                    adopted_at = tick
                    work.snapshot = snap
                targets = gen.at(state.t)
                out = ctl.step(state.q, state.v, targets, snap)
                if soft is not None and soft.may_resolve(out, ctx, ctl):  # never step on a failed solve
                    if not soft.usable(snap, tick, max_age=0):  # the snapshot of this very state
                        snap, waited = soft.young(tick, max_age=0)
                        wait_ns += waited
                        adopted_at = tick
                        work.snapshot = snap
                    ctl.renew_solver()
                    out = ctl.step(state.q, state.v, targets, snap, measured=True)
                    soft.resolved(out)
                if not ctx.paused:  # paused: the controller runs on the frozen state, the sim waits
                    sim.apply(out.torque)
                    sim.step()
                    fall = ctx.fall.check(state.t, ctl.com())  # at the state this tick controlled
                    if fall is not None:
                        ctx.falls.append(fall)
                    if sim.diverged_at and reset_on_divergence:  # MuJoCo put the robot at qpos0
                        ctx.divergences.append(sim.diverged_at[-1])
                        stand(ctx, keep_fall=True)  # standing again, the fall still reported
                if post_next:  # the worker computes the next state's snapshot in this tick's slack
                    following = sim.state()
                    nonrt.post_state(tick + 1, following.q, ctl.method_index)
                    if soft is not None:
                        soft.posted(tick + 1, following.q)
                nonrt_ms = snap.compute_ns * 1e-6 if snap is not previous else math.nan
                previous = snap
                info = None
                if hook is not None or slack is not None:
                    age = tick - snap.tick
                    info = TickInfo(tick, state, targets, out, due - origin, start - due, age, nonrt_ms)
                    if hook is not None:
                        hook(ctx, info)
                end = clock()
                late = end - due > period
                ring.record(
                    due - origin, start - due, end - start, out.rt_ns, nonrt_ms * 1e6, tick - snap.tick,
                    out.qp_iterations, out.qp_ok, late, wait_ns,
                )  # fmt: skip
                if prefetch:  # poll + decode (+ prepare) in the slack, off the next tick's critical path
                    work.in_use = snap
                    work.adopt_next = tick + 1 - adopted_at >= every or tick + 1 - snap.tick >= max_age
                    work.after_tick()
                late_total += late
                qp_failures += not out.qp_ok
                tick += 1
                ctx.tick = tick
                ctx.late_ticks = late_total
                if slack is not None and info is not None:  # after the tick's end: its cost delays only
                    slack(ctx, info)  # the next tick, and only if it overruns the slack
                if tick % window == 0:
                    now = clock()
                    span = now - window_start
                    self._publish_status(window, origin, now, span, late_total, pacer, qp_failures)
                    window_start = now
                    nonrt.check()
        except LoopStopping:  # asked to stop while a tick waited for its snapshot: that tick never stepped
            pass
        except BaseException as exc:  # surfaced by wait(); the loop must not die silently
            self._failure = exc
        finally:
            if tick % window or tick == 0:  # the ticks since the last status (none if it was just published)
                now = clock()
                span = now - window_start
                self._publish_status(tick % window, origin, now, span, late_total, pacer, qp_failures)

    def _publish_status(
        self, window: int, origin: int, now: int, window_ns: int, late: int, pacer: Pacer | None, qp_fail: int
    ) -> None:
        cpu = time.thread_time_ns()  # CPU time of this thread: the status is published on the RT thread
        share = (cpu - self._cpu_mark) / window_ns if window_ns > 0 and self._cpu_mark >= 0 else math.nan
        self._cpu_mark = cpu
        self._status = window_status(
            self.ring,
            window,
            sim_time_s=self.ring.count * self.dt,
            wall_time_s=(now - origin) * 1e-9,
            window_wall_s=window_ns * 1e-9,
            late_total=late,
            resyncs=pacer.resyncs if pacer is not None else 0,
            qp_failures=qp_fail,
            rejected_commands=self._rejected,
            last_rejection=self._last_rejection,
            rt_cpu_share=share,
            period_ns=self.period_ns,
            resolves=self._deadline.resolves if self._deadline is not None else 0,
            deadline=self.options.deadline,
        )
        self.context.status = self._status


#: While busy-waiting, fetch the next snapshot only if at least this much time is left before the due
#: time [ns] (a decode takes ~20–80 µs), and adopt it into the QP there (``WholeBodyController.prepare``,
#: ~80–150 µs) only with this much left. Overrunning costs the next tick a late start, not a late tick: a
#: tick is late when it *ends* a period after its due time, and it takes ~0.3 ms of the 1 ms.
FETCH_GUARD_NS = 50_000
PREPARE_GUARD_NS = 150_000


class SlackWork:
    """The RT thread's work in the slack: fetch the newest snapshot (``prefetch``) and, when the next tick
    will take it, adopt it into the QP there (``prepare``), so that tick costs what a tick that keeps its
    snapshot costs. The loop sets :attr:`adopt_next` after each tick."""

    def __init__(
        self,
        nonrt: NonRtThread | NonRtProcess,
        controller: WholeBodyController,
        first: DynamicsSnapshot,
        prepare: bool,
    ) -> None:
        self.nonrt = nonrt
        self.controller = controller
        self.prepare = prepare
        self.snapshot = first  # the newest fetched
        self.in_use = first  # the snapshot of the last tick
        self.prepared: DynamicsSnapshot | None = None  # fetched and adopted into the QP: the next tick's
        self.adopt_next = False

    def after_tick(self) -> None:
        """Right after a tick: fetch, and prepare if the next tick adopts."""
        self.snapshot = self.nonrt.latest()
        self._prepare()

    def poll(self, remaining_ns: int) -> None:
        """Pacer idle hook: a poll costs ~1 µs when nothing is new, a decode when something is."""
        if remaining_ns > FETCH_GUARD_NS:
            self.snapshot = self.nonrt.latest()
            if remaining_ns > PREPARE_GUARD_NS:
                self._prepare()

    def take_prepared(self) -> DynamicsSnapshot | None:
        """The snapshot already in the QP, which the tick starting now must use (None: none)."""
        snap, self.prepared = self.prepared, None
        return snap

    def _prepare(self) -> None:
        snap = self.snapshot
        if self.prepare and self.adopt_next and snap is not self.prepared and snap is not self.in_use:
            self.controller.prepare(snap)
            self.prepared = snap


def run_metered(options: LoopOptions) -> tuple[ControlLoop, LoadMeter]:
    """Run a loop to its end while metering the machine's load from other processes (benchmarks).

    Returns the finished loop (``status``, ``ring``, ``dt``, ``rt_policy``) and the load meter.
    """
    meter = LoadMeter()
    with ControlLoop(options) as loop:
        meter.start()
        loop.wait()
        meter.stop()
    return loop, meter

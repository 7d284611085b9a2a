"""The two-sided loop: pacing, slow non-RT side, clean start/stop, hooks, and lock-step repeatability.

Timing assertions are loose on purpose (this 2-core machine is shared and noisy); the properties checked
are structural: the age grows when the non-RT side is slow while the RT rate holds, nothing is left
running after ``stop``, and the lock-step runner is deterministic.
"""

from __future__ import annotations

import ctypes
import json
import multiprocessing as mp
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from controller.errors import WbcError
from controller.robot.sim import Sim
from controller.runtime.control_loop import FETCH_GUARD_NS, PREPARE_GUARD_NS, ControlLoop, SlackWork
from controller.runtime.headless import RunOptions, run
from controller.runtime.loop import run_async
from controller.runtime.loop_options import LoopContext, LoopError, LoopOptions, TickInfo
from controller.runtime.nonrt_process import NonRtProcess
from controller.runtime.pacing import Pacer, PacingError
from controller.runtime.scheduling import set_timer_slack
from controller.scenarios.source import AssemblySource

SLOW_NONRT_S = 0.02  # [s] extra time per snapshot: the snapshot age grows to ~20–25 ticks
STAND_TOL_M = 0.005  # [m] CoM drift allowed while the snapshot is that old


class FakeClock:
    """A clock that advances only when slept on (or by hand)."""

    def __init__(self) -> None:
        self.now = 0

    def __call__(self) -> int:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += round(seconds * 1e9)


def test_pacer_sleeps_to_each_due_time_and_catches_up_short_lags() -> None:
    clock = FakeClock()
    pacer = Pacer(1_000_000, resync_ns=100_000_000, clock=clock, sleep=clock.sleep)
    pacer.start()
    assert [pacer.wait() for _ in range(3)] == [0, 1_000_000, 2_000_000]
    assert clock.now == 2_000_000
    clock.now += 5_500_000  # a 5.5 ms stall: the next ticks run at once until back on schedule
    assert pacer.wait() == 3_000_000 and clock.now == 7_500_000
    assert pacer.resyncs == 0


def test_pacer_resyncs_instead_of_bursting_after_a_long_stall() -> None:
    clock = FakeClock()
    pacer = Pacer(1_000_000, resync_ns=100_000_000, clock=clock, sleep=clock.sleep)
    pacer.start()
    pacer.wait()
    clock.now += 250_000_000  # 0.25 s stall
    assert pacer.wait() == 1_000_000  # reported against its own due time: late, not hidden
    start = clock.now
    assert pacer.wait() == start + 1_000_000  # the schedule restarted from now: no burst of 249 ticks
    assert pacer.resyncs == 1 and pacer.skipped == 249


def test_pacer_hands_its_busy_wait_to_an_idle_hook_until_the_due_time() -> None:
    clock = FakeClock()
    pacer = Pacer(1_000_000, spin_ns=1_000_000, clock=clock, sleep=clock.sleep)
    pacer.start()
    pacer.wait()
    left: list[int] = []

    def idle(remaining_ns: int) -> None:
        left.append(remaining_ns)
        clock.now += 300_000  # the hook's own work advances the clock

    assert pacer.wait(idle) == 1_000_000
    assert left == [1_000_000, 700_000, 400_000, 100_000] and clock.now == 1_200_000


class _Source:
    """A non-RT side whose newest snapshot is set by hand."""

    def __init__(self, first: object) -> None:
        self.newest = first

    def latest(self) -> object:
        return self.newest


class _Preparer:
    def __init__(self) -> None:
        self.prepared: list[object] = []

    def prepare(self, snap: object) -> None:
        self.prepared.append(snap)


def test_slack_work_prepares_the_newest_snapshot_only_for_a_tick_that_adopts() -> None:
    a, b, c = object(), object(), object()
    source, ctl = _Source(a), _Preparer()
    work = SlackWork(source, ctl, a, prepare=True)  # type: ignore[arg-type]
    work.adopt_next = True
    work.after_tick()  # nothing new: the snapshot in use is not prepared again
    assert ctl.prepared == [] and work.take_prepared() is None
    source.newest = b
    work.adopt_next = False
    work.after_tick()  # new, but the next tick keeps its snapshot: fetched only
    assert work.snapshot is b and ctl.prepared == []
    work.adopt_next = True
    work.after_tick()
    assert ctl.prepared == [b]
    source.newest = c
    work.poll(FETCH_GUARD_NS + 1)  # arrives while waiting, too close to the due time to prepare
    assert work.snapshot is c and ctl.prepared == [b]
    assert work.take_prepared() is b and work.take_prepared() is None  # the tick takes b, once
    work.in_use = b
    work.poll(PREPARE_GUARD_NS + 1)  # the next wait has time: c is prepared there
    assert ctl.prepared == [b, c]
    work.after_tick()
    assert ctl.prepared == [b, c] and work.take_prepared() is c
    source.newest = a
    work.poll(FETCH_GUARD_NS - 1)  # too close even to fetch
    assert work.snapshot is c
    work.poll(PREPARE_GUARD_NS + 1)
    assert ctl.prepared == [b, c, a]
    off = SlackWork(source, ctl, a, prepare=False)  # type: ignore[arg-type]
    source.newest, off.adopt_next = b, True
    off.after_tick()
    assert off.snapshot is b and off.take_prepared() is None and ctl.prepared == [b, c, a]


def test_pacer_rejects_bad_parameters() -> None:
    with pytest.raises(PacingError, match="period"):
        Pacer(0)
    with pytest.raises(PacingError, match="re-sync"):
        Pacer(1_000_000, resync_ns=10)


def test_loop_options_are_validated() -> None:
    with pytest.raises(LoopError, match="kinds are: process, thread"):
        LoopOptions(nonrt="fork").validate()
    with pytest.raises(LoopError, match="only applies to nonrt='thread'"):
        LoopOptions(nonrt="process", switch_interval_s=1e-4).validate()
    with pytest.raises(LoopError, match=r"1 ns … 10 ms or None"):
        LoopOptions(rt_timer_slack_ns=0).validate()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="timer slack is a Linux thread attribute")
def test_the_timer_slack_is_set_for_the_calling_thread_only() -> None:
    """Read back with the kernel's own PR_GET_TIMERSLACK, in a fresh thread and in the one that called it."""
    libc = ctypes.CDLL(None, use_errno=True)
    PR_GET_TIMERSLACK = 30
    seen: dict[str, int] = {}

    def in_thread() -> None:
        seen["before"] = libc.prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0)
        assert set_timer_slack(1000) == ""
        seen["after"] = libc.prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0)

    main_before = libc.prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0)
    thread = threading.Thread(target=in_thread)
    thread.start()
    thread.join()
    assert seen["after"] == 1000 and seen["before"] != 1000
    assert libc.prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0) == main_before  # the caller's thread only


def test_lockstep_runs_are_bit_for_bit_repeatable() -> None:
    """Two 0.3 s paper-1 runs in one fresh interpreter give identical arrays (timing signals aside).

    Run with proxsuite's portable build: its AVX2/AVX-512 builds depend on the solver workspace's heap
    alignment at the 1e-11 level (see tests/lockstep_child.py), which no runner can make repeatable.
    """
    child = subprocess.run(
        [sys.executable, "-m", "tests.lockstep_child"],
        cwd=Path(__file__).resolve().parents[1],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    result = json.loads(child.stdout.strip().splitlines()[-1])
    assert result["proxsuite"] == "proxsuite.proxsuite_pywrap.proxqp"
    assert result["ticks"] == 300
    assert result["differing"] == {}


def test_hard_deadline_slow_nonrt_side_ages_the_snapshot_while_the_rt_rate_and_the_robot_hold() -> None:
    """The hard deadline (a real robot's): the RT thread never waits, whatever the snapshot's age (the soft
    twin of this test is in test_deadline.py)."""
    com: list[np.ndarray] = []

    def hook(ctx: LoopContext, info: TickInfo) -> None:
        com.append(ctx.controller.com().copy())

    options = LoopOptions(
        nonrt="thread", paced=True, duration_s=2.0, nonrt_delay_s=SLOW_NONRT_S, deadline="hard"
    )
    with ControlLoop(options, on_tick=hook) as loop:
        loop.wait()
    status, ring = loop.status, loop.ring.arrays()
    assert status is not None and status.ticks == 2000
    age = ring["age_ticks"][500:]
    assert np.median(age) >= 15  # ~20–25 ticks: 20 ms of sleep + ~1 ms of computation per snapshot
    # The RT thread never waited for the 20 ms snapshots: its ticks stay far below that (a wall-clock
    # real-time factor would also measure the machine's load, which is not this test's business).
    assert np.median(ring["tick_ns"][500:]) < 0.25 * SLOW_NONRT_S * 1e9
    assert status.qp_failures == 0
    # the busy-waiting RT thread's CPU time over its last window: the units and the wiring (the value
    # itself depends on what else the machine runs), and the status line says it
    assert 0.2 < status.rt_cpu_share <= 1.05 and "RT thread on CPU" in status.line()
    drift = np.linalg.norm(np.array(com) - com[0], axis=1)
    assert drift.max() < STAND_TOL_M  # still standing, holding its CoM within 5 mm with a ~20-tick snapshot


def _shm_names() -> set[str]:
    return set(os.listdir("/dev/shm")) if Path("/dev/shm").is_dir() else set()


@pytest.mark.parametrize("nonrt", ["thread", "process"])
def test_start_stop_leaves_no_thread_process_or_segment_behind(nonrt: str) -> None:
    threads = set(threading.enumerate())
    # the hard deadline: > 100 ticks in 0.3 s whatever the machine lends the non-RT side (with the soft one a
    # starved worker slows the ticks down; its clean stop while waiting: test_deadline.py)
    loop = ControlLoop(LoopOptions(nonrt=nonrt, paced=True, deadline="hard"))
    loop.start()
    segments = set(loop.shared_segments)  # its own: other programs may create segments meanwhile
    assert len(segments) == (3 if nonrt == "process" else 0)
    assert segments <= _shm_names()
    assert not loop.wait(0.3)  # still running: no duration
    names = {t.name for t in threading.enumerate()}
    assert "wbc-rt" in names
    if nonrt == "process":
        assert [p.name for p in mp.active_children()] == ["wbc-nonrt"]
    loop.stop()
    assert set(threading.enumerate()) == threads
    assert mp.active_children() == []
    assert not segments & _shm_names()
    assert loop.status is not None and loop.status.ticks > 100
    with pytest.raises(LoopError, match="runs once"):
        loop.start()


def test_worker_process_computes_the_same_snapshot_as_this_process() -> None:
    asm = AssemblySource("paper-1").build()
    ctl = asm.controller
    q = Sim(asm.robot).state().q
    first = ctl.snapshot(q, 0)
    worker = NonRtProcess(AssemblySource("paper-1"), first)
    worker.start()
    try:
        moved = q.copy()
        moved[7:] += 0.01 * np.random.default_rng(0).standard_normal(moved.size - 7)  # joints [rad]
        worker.post_state(5, moved)
        deadline = time.monotonic() + 10.0
        while (snap := worker.latest()).tick != 5 and time.monotonic() < deadline:
            time.sleep(0.001)
        worker.check()
    finally:
        worker.stop()
    expected = ctl.snapshot(moved, 5)
    assert snap.tick == 5
    for name in ("q", "j_phi", "t_tasks", "t_w", "jbar_c_t", "lambda_c", "grasp"):
        np.testing.assert_allclose(getattr(snap, name), getattr(expected, name), rtol=0, atol=1e-12)
    assert snap.task_full_rank == expected.task_full_rank and snap.w_rank == expected.w_rank


def test_commands_run_at_tick_boundaries_hook_sees_every_tick_and_rejections_are_counted() -> None:
    seen: list[int] = []
    applied: list[int] = []

    def hook(ctx: LoopContext, info: TickInfo) -> None:
        seen.append(info.tick)

    def command(ctx: LoopContext) -> None:
        applied.append(ctx.tick)

    def bad(ctx: LoopContext) -> None:
        raise WbcError("unknown task 'rhnad'; tasks are: com, rhand_pos")

    loop = ControlLoop(LoopOptions(nonrt="thread", paced=False, duration_s=0.2), on_tick=hook)
    for c in (command, bad, command):
        loop.commands.put(c)
    with loop:
        loop.wait()
    status = loop.status
    assert seen == list(range(200))
    assert applied == [0, 0]  # drained before the first tick read its state
    assert status is not None and status.rejected_commands == 1 and "rhnad" in status.last_rejection


def test_run_async_records_like_the_lockstep_runner() -> None:
    # the hard deadline: never waiting for the non-RT side (the default waits for each tick's own snapshot)
    result = run_async(RunOptions("paper-1", duration=0.5), nonrt="thread", paced=False, deadline="hard")
    lockstep = run(RunOptions("paper-1", duration=0.05))
    assert set(result.recorder.arrays()) == set(lockstep.recorder.arrays())
    s = result.summary
    assert not s["fell"] and s["snapshot_every"] == 0 and s["async"]["nonrt"] == "thread"
    assert s["timing_ms"]["age_ticks_p50"] >= 1  # asynchronous: the snapshot is at least a tick old
    assert result.recorder.count == 500


def test_the_slack_hook_sees_every_tick_after_it_was_timed() -> None:
    seen: list[tuple[str, int, int]] = []

    def hook(ctx: LoopContext, info: TickInfo) -> None:
        seen.append(("tick", info.tick, ctx.tick))

    def slack(ctx: LoopContext, info: TickInfo) -> None:
        seen.append(("slack", info.tick, ctx.tick))

    options = LoopOptions(nonrt="thread", paced=False, duration_s=0.05)
    with ControlLoop(options, on_tick=hook, on_slack=slack) as loop:
        loop.wait()
    assert seen == [entry for k in range(50) for entry in (("tick", k, k), ("slack", k, k + 1))]


@pytest.mark.parametrize("reset", [True, False])
def test_a_diverged_simulation_is_reset_to_standing_only_when_asked(reset: bool) -> None:
    """MuJoCo resets a blown-up state to qpos0 (straight legs, the robot in the air). The live controller
    (reset_on_divergence) puts the robot back on its feet in the standing posture and logs the sim time;
    otherwise the loop leaves the sim where MuJoCo put it and the caller sees ``Sim.diverged_at``."""
    ticks: list[int] = []
    qs: list[np.ndarray] = []

    def blow_up(ctx: LoopContext) -> None:  # 10¹² rad/s, past MuJoCo's 10¹⁰ limit (BADQVEL)
        ticks.append(ctx.tick)
        ctx.sim.data.qvel[:] = 1e12

    def hook(ctx: LoopContext, info: TickInfo) -> None:
        qs.append(info.state.q)
        if info.tick == 50:  # mid-run, whatever the loop's speed (unpaced, the native core runs 300 ticks
            loop.commands.put(blow_up)  # in less than 50 ms)

    options = LoopOptions(nonrt="thread", paced=False, duration_s=0.3, reset_on_divergence=reset)
    loop = ControlLoop(options, on_tick=hook)
    standing = loop.sim.state().q
    mj_origin = loop.sim.model.qpos0.copy()
    with loop:
        finished = loop.wait()
    assert finished and len(qs) == 300 and len(ticks) == 1
    ctx, sim = loop.context, loop.sim
    if reset:
        assert len(ctx.divergences) == 1 and not sim.diverged_at  # reset: MuJoCo's record is cleared
        assert ctx.divergences[0] == pytest.approx(ticks[0] * loop.dt, abs=2 * loop.dt)
        # back to the standing posture within a few ticks, and still standing at the end
        np.testing.assert_allclose(qs[ticks[0] + 1][7:], standing[7:], rtol=0, atol=1e-12)
        np.testing.assert_allclose(qs[-1][7:], standing[7:], atol=0.02)
        assert abs(qs[-1][2] - standing[2]) < STAND_TOL_M
    else:
        assert not ctx.divergences and len(sim.diverged_at) >= 1
        after = qs[ticks[0] + 1][7:]  # left at MuJoCo's qpos0 (one step of torque away from it)
        assert np.linalg.norm(after - mj_origin[7:]) < 0.5 * np.linalg.norm(after - standing[7:])


@pytest.mark.parametrize("post_next", [True, False])
def test_each_snapshot_is_computed_from_the_state_its_tick_controlled(post_next: bool) -> None:
    """Whether the state of tick k + 1 is posted at the end of tick k (after the sim step, default) or at the
    start of tick k + 1, the snapshot tagged k + 1 is computed from exactly the state tick k + 1 controlled.
    One exception, with early posting: a reset command drained at the start of tick r moves the sim after
    the state of r was posted; tick r re-posts what it controls, but the worker may already have computed
    the posted one (and a newer state can supersede the re-post), so only r is exempt."""
    seen: dict[int, np.ndarray] = {}
    computed: list[tuple[int, np.ndarray]] = []

    def hook(ctx: LoopContext, info: TickInfo) -> None:
        seen[info.tick] = info.state.q.copy()

    resets: list[int] = []

    def reset(ctx: LoopContext) -> None:
        resets.append(ctx.tick)
        ctx.sim.reset()

    options = LoopOptions(nonrt="thread", paced=False, duration_s=None, post_next_state=post_next)
    loop = ControlLoop(options, on_tick=hook)
    ctl = loop.assembly.controller
    original = ctl.snapshot

    def snapshot(q: np.ndarray, tick: int = 0, method: str | None = None) -> Any:
        computed.append((tick, q.copy()))
        return original(q, tick, method)

    def until(condition: Callable[[], bool], what: str) -> None:
        deadline = (
            time.monotonic() + 60.0
        )  # the counts, not the time, make the test: a loaded machine is slow
        while not condition():
            assert time.monotonic() < deadline, f"timed out waiting for {what}"
            time.sleep(0.01)

    ctl.snapshot = snapshot  # type: ignore[method-assign]  # the non-RT thread calls this one
    with loop:
        # 16 + 16 snapshots: > 20 distinct ticks below even if a few ticks were computed twice (tick 0, a
        # re-post) — with 11 + 11 a run once had exactly 20
        until(lambda: len(computed) > 15, "16 snapshots before the reset")
        loop.commands.put(reset)
        until(lambda: bool(resets) and sum(t > resets[0] for t, _ in list(computed)) > 15, "16 after it")
    newest = {tick: q for tick, q in computed if 0 < tick and tick in seen}  # the last one computed per tick
    assert len(newest) > 20 and len(resets) == 1
    if post_next:
        newest.pop(resets[0], None)
    for tick, q in newest.items():
        np.testing.assert_array_equal(q, seen[tick], err_msg=f"tick {tick} (reset at {resets[0]})")

"""The soft deadline: simulated time waits for the controller, off the CPU; the hard one never waits.

References: the OS's per-thread CPU clock (a wait that spins would use its whole wall time), the lock-step
runner (a soft loop allowed no snapshot older than its own state is that very run), the injected delays and
failures (the cause the status names, the ticks that must be solved again).
"""

from __future__ import annotations

import dataclasses
import math
import os
import signal
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from controller.robot.sim import Sim
from controller.runtime.control_loop import ControlLoop
from controller.runtime.deadline import SoftDeadline
from controller.runtime.headless import RunOptions, run
from controller.runtime.loop import run_async
from controller.runtime.loop_options import LoopContext, LoopError, LoopOptions, TickInfo
from controller.runtime.nonrt import NonRtError, NonRtThread
from controller.runtime.nonrt_process import NonRtProcess
from controller.runtime.reset import stand
from controller.runtime.slowdown import LONG_TICKS, NONE, OFF_CPU, SNAPSHOT, slowdown_cause, slowdown_text
from controller.scenarios.source import AssemblySource

ROOT = Path(__file__).resolve().parents[1]
SLOW_NONRT_S = 0.02  # [s] extra time per snapshot (as test_loop.py's hard-deadline twin)


def _standing_snapshot() -> tuple[Any, Any]:
    asm = AssemblySource("paper-1").build()
    q = Sim(asm.robot).state().q
    return asm.controller, q


def _carrier(kind: str, delay_s: float) -> NonRtThread | NonRtProcess:
    ctl, q = _standing_snapshot()
    first = ctl.snapshot(q, 0)
    if kind == "thread":
        return NonRtThread(ctl.snapshot, first, delay_s)
    return NonRtProcess(AssemblySource("paper-1"), first, delay_s)


@pytest.mark.parametrize("kind", ["thread", "process"])
def test_waiting_for_a_snapshot_blocks_off_the_cpu_until_it_is_published(kind: str) -> None:
    carrier = _carrier(kind, delay_s=0.3)
    carrier.start()
    try:
        _, q = _standing_snapshot()
        carrier.post_state(5, q)
        wall, cpu = time.monotonic(), time.thread_time()
        snap = carrier.wait_for(5, timeout_s=20.0)
        wall, cpu = time.monotonic() - wall, time.thread_time() - cpu
    finally:
        carrier.stop()
    assert snap is not None and snap.tick == 5
    assert wall > 0.2  # it did wait for the 0.3 s snapshot
    assert cpu < 0.1 * wall, f"the waiting thread used {cpu:.3f} s of CPU in {wall:.3f} s: it spun"


def test_a_wait_that_lasts_too_long_names_what_it_waited_for() -> None:
    carrier = _carrier("thread", delay_s=3.0)
    carrier.start()
    try:
        _, q = _standing_snapshot()
        carrier.post_state(7, q)
        start = time.monotonic()
        with pytest.raises(
            NonRtError, match=r"no snapshot of tick 7 or later within 0\.3 s \(newest: tick 0\)"
        ):
            carrier.wait_for(7, timeout_s=0.3)
        assert 0.25 < time.monotonic() - start < 2.0
    finally:
        carrier.stop()


def test_a_loop_waiting_for_a_dead_worker_stops_with_an_error_at_once() -> None:
    options = LoopOptions(nonrt="process", paced=True, nonrt_delay_s=0.5, snapshot_timeout_s=60.0)
    loop = ControlLoop(options)
    with loop:
        deadline = time.monotonic() + 30
        while loop.ring.count < 5:  # running (and soon waiting: each snapshot takes 0.5 s)
            assert time.monotonic() < deadline
            time.sleep(0.01)
        assert loop._nonrt is not None
        os.kill(loop._nonrt.native_id, signal.SIGKILL)  # the worker this test's loop started
        killed = time.monotonic()
        with pytest.raises(LoopError, match="the non-RT worker exited"):
            loop.wait(20.0)
        assert time.monotonic() - killed < 5.0  # not the 60 s timeout


def test_stopping_a_loop_that_waits_for_its_snapshot_is_quick_and_clean() -> None:
    loop = ControlLoop(LoopOptions(nonrt="thread", paced=True, nonrt_delay_s=30.0))
    loop.start()
    time.sleep(0.5)  # the first ticks ran; now it waits for a snapshot due in 30 s
    start = time.monotonic()
    loop.stop()
    assert time.monotonic() - start < 3.0
    assert loop.wait(0) and loop.status is not None  # no failure reported


def test_soft_deadline_caps_the_snapshot_age_and_says_why_the_loop_slowed_down() -> None:
    """The twin of test_loop.py's hard-deadline test: the same 20 ms snapshots, and no tick steps the
    simulation with a snapshot older than max_snapshot_age; the real-time factor pays, the status says why,
    and the RT thread waited off its CPU."""
    com: list[np.ndarray] = []

    def hook(ctx: LoopContext, info: TickInfo) -> None:
        com.append(ctx.controller.com().copy())

    options = LoopOptions(
        nonrt="thread", paced=True, duration_s=0.5, nonrt_delay_s=SLOW_NONRT_S, max_snapshot_age=3
    )
    with ControlLoop(options, on_tick=hook) as loop:
        loop.wait()
    status, ring = loop.status, loop.ring.arrays()
    assert status is not None and status.ticks == 500
    assert ring["age_ticks"].max() <= 3
    # ~(1 + 3) ticks per 20 ms snapshot at most: far below real time, and the waits are where it went
    assert status.window_rtf < 0.5 and status.real_time_factor < 0.5
    window_wall_ms = 1e3 * 500 / status.rate_hz
    assert status.waits > 50 and status.wait_ms > 0.5 * window_wall_ms
    assert status.slowdown_cause == "snapshot"
    assert "waiting for the dynamics snapshot" in status.line()
    assert status.rt_cpu_share < 0.5  # blocked, not spinning (a spinning RT thread is near 1)
    drift = np.linalg.norm(np.array(com) - com[0], axis=1)
    assert drift.max() < 0.002  # standing: the snapshot was never more than 3 ticks old


def _move_scenario(tmp_path: Path) -> Path:
    """Scenario #1 shortened to 0.6 s with a 3 mm CoM move in x over 0.05–0.55 s (something to follow)."""
    text = (ROOT / "config/scenarios/paper-1.toml").read_text()
    text = text.replace("duration = 20.0 ", "duration = 0.6 ").replace(
        "window = [9.0, 19.0]", "window = [0, 0.6]"
    )
    text = text[: text.index("# ---- motions")]
    text += '[[motions]]\ntask = "com"\naxis = "x"\nshape = "updown"\nstart = 0.05\nduration = 0.5\n'
    text += "amplitude = 0.003\n"
    path = tmp_path / "move.toml"
    path.write_text(text)
    return path


def test_a_soft_loop_allowed_no_older_snapshot_than_its_own_state_is_the_lockstep_run(tmp_path: Path) -> None:
    """max_snapshot_age = 0: every tick waits for the snapshot of its own state — lock-step with a snapshot
    every tick, which the lock-step runner computes in this very process (measured: identical; one tick of
    age already moves a torque by ~1.6 N·m)."""
    path = _move_scenario(tmp_path)
    lockstep = run(RunOptions(str(path))).recorder.arrays()
    soft = run_async(RunOptions(str(path)), nonrt="thread", paced=False, max_snapshot_age=0)
    arrays = soft.recorder.arrays()
    assert arrays["t"].size == lockstep["t"].size == 600
    assert arrays["age_ticks"].max() == 0
    np.testing.assert_allclose(arrays["torque"], lockstep["torque"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(arrays["com"], lockstep["com"], rtol=0, atol=1e-9)


def test_after_a_reset_no_tick_steps_the_simulation_with_a_snapshot_of_before() -> None:
    snapshots: dict[int, int] = {}
    resets: list[int] = []

    def hook(ctx: LoopContext, info: TickInfo) -> None:
        snapshots[info.tick] = info.output.snapshot_tick

    def reset(ctx: LoopContext) -> None:
        resets.append(ctx.tick)
        stand(ctx)

    for deadline in ("soft", "hard"):
        snapshots.clear()
        resets.clear()
        options = LoopOptions(nonrt="thread", paced=True, duration_s=0.4, deadline=deadline)
        loop = ControlLoop(options, on_tick=hook)
        with loop:
            time.sleep(0.15)
            loop.commands.put(reset)
            loop.wait()
        (r,) = resets
        after = [snapshots[k] for k in range(r, r + 3)]
        if deadline == "soft":
            assert min(after) >= r, f"reset at tick {r}; the next ticks used snapshots {after}"
        else:  # the hard deadline takes what there is: the snapshot of the state before the reset
            assert min(after) < r, f"reset at tick {r}; the next ticks used snapshots {after}"


class _Failing:
    """Wraps a controller's QP so that chosen ticks fail: ``fail`` ticks on the warm solver only, ``both``
    ticks on the fresh one as well. Records the snapshot tick of every fresh (renewed) solve."""

    def __init__(self, loop: ControlLoop, fail: set[int], both: set[int]) -> None:
        self.loop, self.fail, self.both = loop, fail, both
        self.qp = loop.assembly.controller.qp
        self.solve = self.qp.solve
        self.renewed: list[tuple[int, int]] = []  # (tick, snapshot tick) of each fresh solve
        self.qp.solve = self  # type: ignore[method-assign]

    def __call__(self, snap: Any, *args: Any) -> Any:
        tick, renewed = self.loop.context.tick, self.qp._renewed
        result = self.solve(snap, *args)
        if renewed:
            self.renewed.append((tick, snap.tick))
        if tick in self.both or (tick in self.fail and not renewed):
            return dataclasses.replace(result, ok=False, status="PROXQP_MAX_ITER_REACHED")
        return result


@pytest.mark.parametrize("deadline", ["soft", "hard"])
def test_a_failed_qp_is_solved_again_on_a_fresh_solver_before_the_sim_steps(deadline: str) -> None:
    """Soft: a tick whose QP fails is solved again — fresh solver, the snapshot of the tick's own state —
    and steps the simulation with that solution; when the fresh solve fails too, the tick keeps the last
    safe torque (a failure) and the rest of that run of failures is not re-solved. Hard: as a real robot."""
    fail, both = {100, 101, 102}, {200, 201, 202}
    outputs: dict[int, bool] = {}

    def hook(ctx: LoopContext, info: TickInfo) -> None:
        outputs[info.tick] = info.output.qp_ok  # the output whose torque steps the simulation

    # the Python backend: _Failing injects the failures into its QP (the native renew is compared with the
    # Python one tick by tick in test_native_step.py)
    source = AssemblySource(backend="python")
    loop = ControlLoop(
        LoopOptions(nonrt="thread", paced=True, duration_s=0.3, deadline=deadline, source=source),
        on_tick=hook,
    )
    failing = _Failing(loop, fail, both)
    with loop:
        loop.wait()
    status = loop.status
    assert status is not None
    if deadline == "hard":
        assert not any(outputs[k] for k in fail | both)
        assert status.qp_failures == 6 and status.resolves == 0 and failing.renewed == []
        return
    assert all(outputs[k] for k in fail)  # solved again: the sim never stepped on their failed solves
    assert not any(outputs[k] for k in both)
    assert status.qp_failures == 3  # the ticks whose fresh solve failed too
    # 100, 101, 102 each re-solved, and 200 (whose fresh solve failed: 201, 202 are not re-solved)
    assert [k for k, _ in failing.renewed] == [100, 101, 102, 200] and status.resolves == 4
    assert all(snap == tick for tick, snap in failing.renewed)  # with the snapshot of the tick's state


def test_the_slowdown_cause_is_where_the_lost_time_went() -> None:
    # a window of 1000 ticks (1 s simulated) over 2 s of wall: 1 s lost
    assert slowdown_cause(0.5, lost_s=1.0, wait_s=0.7, long_s=0.2) == SNAPSHOT
    assert slowdown_cause(0.5, lost_s=1.0, wait_s=0.1, long_s=0.6) == LONG_TICKS
    assert slowdown_cause(0.5, lost_s=1.0, wait_s=0.1, long_s=0.2) == OFF_CPU
    assert slowdown_cause(0.99, lost_s=0.01, wait_s=0.01, long_s=0.0) == NONE
    assert slowdown_cause(math.nan, lost_s=0.0, wait_s=0.0, long_s=0.0) == NONE
    assert slowdown_text(0.42, SNAPSHOT, 13.0, 0.4, 0.9) == (
        "slowed to 0.42× real time: waiting for the dynamics snapshot (non-RT p50 13.0 ms)"
    )
    assert slowdown_text(0.42, LONG_TICKS, 0.6, 1.8, 0.48).startswith(
        "slowed to 0.42× real time: ticks take longer than 1 ms (tick p99 1.80 ms, RT thread on a CPU 48 %"
    )
    assert slowdown_text(1.0, NONE, 0.6, 0.4, 0.9) == ""


def test_ticks_made_long_by_a_hook_are_named_as_the_cause() -> None:
    def slow(ctx: LoopContext, info: TickInfo) -> None:
        end = time.perf_counter() + 0.0025  # 2.5 ms of work in every tick
        while time.perf_counter() < end:
            pass

    options = LoopOptions(nonrt="thread", paced=True, duration_s=0.3, deadline="hard", status_every=100)
    with ControlLoop(options, on_tick=slow) as loop:
        loop.wait()
    status = loop.status
    assert status is not None
    assert status.window_rtf < 0.5 and status.slowdown_cause == "long_ticks"
    assert "ticks take longer than 1 ms" in status.slowdown_text()


def test_deadline_options_are_validated() -> None:
    for bad, says in (
        ({"deadline": "firm"}, "unknown deadline 'firm'; deadlines are: soft, hard"),
        ({"max_snapshot_age": -1}, "max_snapshot_age must be 0–1000 ticks, got -1"),
        ({"max_snapshot_age": 2.5}, "max_snapshot_age must be a number of ticks, got 2.5"),
        ({"snapshot_timeout_s": 0.0}, "snapshot_timeout_s must be finite and > 0 s"),
    ):
        with pytest.raises(LoopError, match=says.replace("(", r"\(").replace(")", r"\)")):
            LoopOptions(**bad).validate()  # type: ignore[arg-type]


def test_a_snapshot_of_the_state_replaced_by_a_reset_is_never_usable_even_with_the_same_tick() -> None:
    """A reset command drained at the start of tick r re-posts the standing state for tick r; the state the
    previous tick had posted for r (the fallen robot) may already be in the non-RT side's hands, and its
    snapshot says tick r too. Only the snapshot of the re-posted configuration counts."""
    asm = AssemblySource("paper-1").build()
    ctl, sim = asm.controller, Sim(asm.robot)
    standing = sim.state().q
    fallen = standing.copy()
    fallen[2] -= 0.3  # [m] the base 30 cm lower
    carrier = NonRtThread(ctl.snapshot, ctl.snapshot(standing, 0))
    soft = SoftDeadline(carrier, sim, max_age=3, timeout_s=1.0, stopping=threading.Event())
    r = 40
    soft.posted(r, fallen)  # before the reset: nothing changes
    assert soft.usable(ctl.snapshot(fallen, r - 2), r)
    sim.reset()
    soft.posted(r, standing)
    assert not soft.usable(ctl.snapshot(fallen, r), r)  # same tick, the old state
    assert soft.usable(ctl.snapshot(standing, r), r)
    assert not soft.usable(ctl.snapshot(standing, r - 1), r)  # posted before the reset
    assert soft.usable(ctl.snapshot(fallen, r + 1), r + 1)  # later ticks are states after the reset
    assert not soft.usable(ctl.snapshot(standing, r + 1), r + 5)  # 4 ticks old: too old
    assert soft.usable(ctl.snapshot(standing, r + 1), r + 4)

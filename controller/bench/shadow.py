"""Timing controller configurations side by side on the states of one simulated robot ("shadowing").

A *driver* controller keeps the simulated robot standing (lock-step, the snapshot refreshed every
``refresh_every`` ticks); at every tick each *variant* controller computes its own snapshot (on refresh
ticks) and RT step from the same state, without applying its torques. All variants thus see identical,
realistic states (standing, or paper-1's moves), their QPs are warm-started by their own previous solution
as in a running controller, and the machine's noise hits them alike: the variants run in a rotating order
within each tick. Times are ``perf_counter_ns`` around each whole Python call (``snapshot``, ``step``), so
that both backends are timed alike: the native one's include its binding and its Python wrapper. As in the
paced loop, a fresh snapshot is adopted into the QP before the tick that uses it
(``WholeBodyController.prepare``, the RT thread's slack work), timed on its own.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from controller.errors import WbcError
from controller.robot.model import RobotModel
from controller.robot.sim import Sim
from controller.runtime.fall import FallDetector
from controller.scenarios.assembly import Assembly
from controller.wbc.dynamics import DynamicsSnapshot


@dataclass
class Timings:
    """Per-call times of one variant [ns] and its QP outcome, after warm-up."""

    rt_ns: list[int] = field(default_factory=list)  # every tick
    shared_ns: list[int] = field(default_factory=list)  # of it: the part every method shares (StepOutput)
    rt_new_ns: list[int] = field(default_factory=list)  # ticks with a fresh snapshot (full QP matrix update)
    rt_same_ns: list[int] = field(default_factory=list)  # ticks reusing the snapshot
    nonrt_ns: list[int] = field(default_factory=list)  # refresh ticks
    prepare_ns: list[int] = field(default_factory=list)  # refresh ticks: the adoption, before the tick
    twin_nonrt_ns: list[int] = field(default_factory=list)  # the twin's snapshot at the same states
    qp_iterations: list[int] = field(default_factory=list)
    qp_failures: int = 0


def _timed_snapshot(asm: Assembly, q: np.ndarray, tick: int) -> tuple[DynamicsSnapshot, int]:
    """The variant's snapshot at q and the time of the whole call [ns]."""
    start = time.perf_counter_ns()
    snap = asm.controller.snapshot(q, tick)
    return snap, time.perf_counter_ns() - start


def shadow(
    driver: Assembly,
    robot: RobotModel,
    variants: dict[str, Assembly],
    ticks: int,
    warmup: int,
    refresh_every: int = 2,
    twins: dict[str, Assembly] | None = None,
) -> tuple[dict[str, Timings], np.ndarray]:
    """Run the driver for ``warmup + ticks`` ticks and time every variant at each tick.

    Args:
        driver: Controls the sim (its spec gives the sim settings and the motions).
        robot: The robot and scene of the driver and every variant.
        variants: Configurations to time, by name.
        ticks: Measured ticks after warm-up.
        warmup: Ticks before recording (QP warm start, caches, first-call costs).
        refresh_every: Snapshot period of driver and variants [ticks] (the loop's typical snapshot age).
        twins: Per variant name, a second assembly whose snapshot is timed right before or after the
            variant's (alternating) at the same state, e.g. the same tasks with SVD instead of COD.

    Returns:
        The timings per variant and the last configuration q.

    Raises:
        WbcError: If the driver lets the robot fall (the timings would then not be of a standing robot).
    """
    twins = twins or {}
    twin_ns = prepare_ns = 0
    sim = Sim(robot, joint_damping=driver.spec.sim.joint_damping)
    sim.reset()
    state = sim.state()
    everyone = [driver, *variants.values(), *twins.values()]
    for asm in everyone:
        asm.targets.hold(asm.controller.hold_targets(state.q, state.v))
    snaps = {name: asm.controller.snapshot(state.q, 0) for name, asm in variants.items()}
    driver_snap = driver.controller.snapshot(state.q, 0)
    falls = FallDetector(sim, [(c.name, c.frame) for c in driver.contacts])
    falls.reset(float(driver.controller.com()[2]))
    names = list(variants)
    out = {name: Timings() for name in names}
    for tick in range(warmup + ticks):
        state = sim.state()
        refresh = tick % refresh_every == 0
        if refresh:
            driver_snap = driver.controller.snapshot(state.q, tick)
        command = driver.controller.step(state.q, state.v, driver.targets.at(state.t), driver_snap)
        shift = tick % len(names)
        for name in names[shift:] + names[:shift]:
            asm, record = variants[name], out[name]
            ctl = asm.controller
            if refresh:
                twin = twins.get(name)
                if twin is not None and tick % (2 * refresh_every) == 0:
                    twin_ns = _timed_snapshot(twin, state.q, tick)[1]
                snaps[name], snap_ns = _timed_snapshot(asm, state.q, tick)
                if twin is not None and tick % (2 * refresh_every) != 0:
                    twin_ns = _timed_snapshot(twin, state.q, tick)[1]
                start = time.perf_counter_ns()
                ctl.prepare(snaps[name])
                prepare_ns = time.perf_counter_ns() - start
            targets = asm.targets.at(state.t)
            start = time.perf_counter_ns()
            result = ctl.step(state.q, state.v, targets, snaps[name])
            rt_ns = time.perf_counter_ns() - start
            if tick < warmup:
                continue
            record.rt_ns.append(rt_ns)
            record.shared_ns.append(result.shared_ns)
            (record.rt_new_ns if refresh else record.rt_same_ns).append(rt_ns)
            record.qp_iterations.append(result.qp_iterations)
            record.qp_failures += not result.qp_ok
            if refresh:
                record.nonrt_ns.append(snap_ns)
                record.prepare_ns.append(prepare_ns)
                if name in twins:
                    record.twin_nonrt_ns.append(twin_ns)
        sim.apply(command.torque)
        sim.step()
        fall = falls.check(state.t, driver.controller.com())
        if fall is not None:
            raise WbcError(f"the benchmark's driver {driver.spec.name!r}: {fall.sentence()}")
    return out, sim.state().q

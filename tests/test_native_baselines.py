"""The comparison methods on the native core (controller/native/baselines.hpp) against the Python reference
(controller/baselines): the same torques on recorded states, the same active inequality rows per HQP level.

The states are those of the robot of scenario #2 standing through its first 0.6 s (the proposed controller
drives it, lock-step). At each state both backends' weighted QP and HQP step from the same targets, each
warm-started from its own previous solution, as in a running controller. The weighted QP's targets add a
CoM acceleration circling at PUSH: its contact rows are active on every tick. The HQP gets the scenario's
targets: there only its last level's contact rows are active (in both backends alike; pushed harder, its
task levels meet the bounds and both backends' levels turn primal infeasible on the same ticks but one, a
property of the reference's frozen equalities, not of the port). The hierarchy properties on the native
backend are tests/test_baselines.py's, run on both backends there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from controller.robot.sim import Sim
from controller.scenarios.assembly import Assembly, assemble, load_spec
from controller.wbc.tasks import TaskTarget

TICKS = 600  # [ticks] 0.6 s of the scenario, from rest into its CoM move
TORQUE_TOL = 1e-8  # [N·m] where both backends' solvers stop at the same iteration
# [N·m] where they stop one or two iterations apart: both optima are within the solver's tolerance (the HQP's
# 1e-8 per level), and rounding (numpy's BLAS against Eigen's products) moved its stopping test; on the
# recorded states this happens on 2–3 % of the HQP's ticks (1.6e-8 N·m at most), never for the weighted QP
TORQUE_TOL_APART = 1e-7
APART_SHARE = 0.05  # [-] the largest share of ticks allowed to stop apart
PUSH = {"qp": 3.0, "hqp": 0.0}  # [m/s²] the CoM acceleration added to the targets, circling in x-y
PUSH_PERIOD_S = 0.4  # [s]
ACTIVE_REL = 1e-7  # a multiplier above this (relative to the largest of its level) marks an active row [-]
ACTIVE_ABS = 1e-9  # and above this (a level with no active row has multipliers of ~1e-15)


@dataclass
class Recorded:
    q: list[np.ndarray]
    v: list[np.ndarray]
    t: list[float]


@pytest.fixture(scope="module")
def recorded() -> Recorded:
    spec, robot = load_spec("paper-2")
    driver = assemble(spec, robot)
    sim = Sim(robot, joint_damping=spec.sim.joint_damping)
    sim.reset()
    state = sim.state()
    driver.targets.hold(driver.controller.hold_targets(state.q, state.v))
    out = Recorded([], [], [])
    for tick in range(TICKS):
        state = sim.state()
        out.q.append(state.q.copy())
        out.v.append(state.v.copy())
        out.t.append(state.t)
        snap = driver.controller.snapshot(state.q, tick)
        step = driver.controller.step(state.q, state.v, driver.targets.at(state.t), snap)
        sim.apply(step.torque)
        sim.step()
    return out


def _pair(method: str) -> tuple[Assembly, Assembly]:
    spec, robot = load_spec("paper-2")
    return (assemble(spec, robot, method=method, backend="native"),
            assemble(spec, robot, method=method, backend="python"))  # fmt: skip


def _pushed(asm: Assembly, t: float, amplitude: float) -> list[TaskTarget]:
    """The scenario's targets at t, the CoM's ẍ_d plus ``amplitude`` [m/s²] circling in x-y."""
    out = []
    for task, target in zip(asm.controller.tasks, asm.targets.at(t), strict=True):
        if task.name == "com" and amplitude:
            phase = 2 * np.pi * t / PUSH_PERIOD_S
            a = np.array(target.acceleration, dtype=float) + amplitude * np.array(
                [np.cos(phase), np.sin(phase), 0]
            )
            target = TaskTarget(target.values, target.velocity, a, target.force)
        out.append(target)
    return out


def _active(z: np.ndarray) -> set[int]:
    threshold = ACTIVE_ABS + ACTIVE_REL * float(np.abs(z).max(initial=0.0))
    return {int(i) for i in np.flatnonzero(np.abs(z) > threshold)}


@pytest.mark.parametrize("method", ["qp", "hqp"])
def test_native_baseline_torques_match_the_python_reference_on_recorded_states(
    method: str, recorded: Recorded
) -> None:
    native, python = _pair(method)
    assert native.controller.native is not None and python.controller.native is None
    q0, v0 = recorded.q[0], recorded.v[0]
    for asm in (native, python):
        asm.targets.hold(asm.controller.hold_targets(q0, v0))
    worst, apart, active_levels, active_ticks = 0.0, 0, 0, 0
    for tick, (q, v, t) in enumerate(zip(recorded.q, recorded.v, recorded.t, strict=True)):
        outs = []
        for asm in (native, python):
            snap = asm.controller.snapshot(q, tick)
            outs.append(asm.controller.step(q, v, _pushed(asm, t, PUSH[method]), snap))
        a, b = outs
        assert a.qp_ok and b.qp_ok and a.qp_status == b.qp_status, tick
        same = a.qp_iterations == b.qp_iterations
        apart += not same
        if same:
            worst = max(worst, float(np.abs(a.torque_raw - b.torque_raw).max()))
        tol = TORQUE_TOL if same else TORQUE_TOL_APART
        np.testing.assert_allclose(a.torque_raw, b.torque_raw, rtol=0, atol=tol, err_msg=f"tick {tick}")
        np.testing.assert_allclose(a.xdd_opt, b.xdd_opt, rtol=0, atol=1e-6, err_msg=f"tick {tick}")
        if method == "qp":
            active_ticks += bool(_active(python.controller.baselines["qp"].qp.z))  # type: ignore[attr-defined]
        if method == "hqp":
            core = native.controller.native.core  # type: ignore[union-attr]
            levels = python.controller.baselines["hqp"].levels  # type: ignore[attr-defined]
            assert core.hqp_levels == len(levels)
            for i, level in enumerate(levels):
                theirs, ours = _active(level.qp.z), _active(np.asarray(core.hqp_level_z(i)))
                assert ours == theirs, (tick, i, sorted(ours ^ theirs))
                active_levels += bool(ours)
    assert worst < TORQUE_TOL and apart <= APART_SHARE * TICKS, (worst, apart)
    if method == "qp":
        assert active_ticks == TICKS  # contact rows active on every tick: not a free problem
    else:
        assert active_levels >= TICKS

"""The comparison controllers of section V (``controller/baselines``, ``controller/baselines/methods.py``).

Checked against the KKT oracle of eq. 1 (``tests/oracle.py``), never against the controllers themselves;
the first three on both backends (the native core's methods, ``controller/native/baselines.hpp``, and the
Python reference):

- oracle 6 (design.md §4): feasible, non-conflicting tasks and no active inequality → proposed, qp, hqp and
  the unconstrained OS-WBC (eq. 7 without QP) produce the same task accelerations;
- pinv breaks dynamic consistency (a lower task moves task 1) where ours keeps it;
- HQP keeps the higher levels exact while a lower one is infeasible; the weighted QP lets it pull them;
- live switching proposed → qp → hqp → pinv → proposed by loop commands: no NaN, no fall, bounded jumps;
- the non-RT worker process computes the snapshot of the method posted with the state.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pytest

from controller.baselines.methods import METHODS
from controller.bench.configs import by_tasks_specs
from controller.errors import WbcError
from controller.robot.sim import Sim
from controller.runtime.fall import COM_DROP_M as FALL_DROP_M
from controller.runtime.loop import AssemblySource, Command, LoopContext
from controller.runtime.nonrt_process import NonRtProcess
from controller.scenarios.assembly import Assembly, assemble, load_spec
from controller.scenarios.spec import WeightSet
from controller.wbc.tasks import TaskTarget
from tests.oracle import KktOracle


def _state(asm: Assembly) -> tuple[np.ndarray, np.ndarray]:
    sim = Sim(asm.robot)
    sim.reset()
    s = sim.state()
    return s.q, s.v


def _accelerations(asm: Assembly, q: np.ndarray, v: np.ndarray, torque: np.ndarray) -> np.ndarray:
    """ẍ_i of every task row for Γ, from the KKT solve of eq. 1 (independent of the controllers)."""
    oracle = KktOracle(asm.robot.pin_model, q, v, [c.frame_id for c in asm.contacts])
    qdd, _ = oracle.solve(torque)
    rows = []
    for task in asm.controller.tasks:
        full = []
        for part in task.parts:
            frame = getattr(part, "frame_id", None)
            if part.dim == asm.robot.k:  # posture: the joint accelerations
                full.append(qdd[6:])
            elif frame is None:
                full.append(oracle.com_acceleration(qdd))
            else:
                acc = oracle.frame_acceleration(frame, qdd)
                full.append(acc[3:] if part.rotational else acc[:3])
        rows.append(np.concatenate(full)[list(task.rows)])
    return np.concatenate(rows)


def _targets(asm: Assembly, q: np.ndarray, v: np.ndarray, accel: dict[str, np.ndarray]) -> list[TaskTarget]:
    """Hold every task at its value with a feedforward ẍ_d per task (full rows): ẍ* = ẍ_d at (q, 0)."""
    held = asm.controller.hold_targets(q, v)
    out = []
    for task, target in zip(asm.controller.tasks, held, strict=True):
        a = accel.get(task.name, np.zeros(task.full_dim))
        out.append(TaskTarget(target.values, target.velocity, a, target.force))
    return out


@pytest.fixture(scope="module", params=["native", "python"])
def five_tasks(request: pytest.FixtureRequest) -> dict[str, Assembly]:
    """Table 3's five tasks (20 DoF) on both feet, one assembly per method.

    The weighted QP gets weights 10⁷ … 10³: with feasible tasks any weights meet them, and the priority
    weights (10¹¹ … 10³) bound the lowest task's accuracy by the solver's tolerance
    (``weighted_qp.COST_SCALE_MAX``).
    """
    backend = request.param  # the native core's methods (native/baselines.hpp) and the Python reference
    specs, _, floor = by_tasks_specs()
    out = {m: assemble(specs["5"], floor, method=m, backend=backend) for m in ("proposed", "pinv", "hqp")}
    tens = WeightSet("tens", MappingProxyType({t.name: 10.0 ** (8 - t.priority) for t in specs["5"].tasks}))
    spec = dataclasses.replace(
        specs["5"], weight_sets=MappingProxyType({"tens": tens}), default_weights="tens"
    )
    return out | {"qp": assemble(spec, floor, method="qp", backend=backend)}


def test_oracle6_all_methods_give_the_same_task_accelerations_when_nothing_saturates(
    five_tasks: dict[str, Assembly],
) -> None:
    rng = np.random.default_rng(6)
    proposed = five_tasks["proposed"]
    q, v = _state(proposed)
    accel = {
        t.name: 0.05 * rng.standard_normal(t.full_dim) for t in proposed.controller.tasks
    }  # [m/s², rad/s²]
    wanted = None
    achieved = {}
    for method in ("proposed", "qp", "hqp"):
        asm = five_tasks[method]
        ctl = asm.controller
        targets = _targets(asm, q, v, accel)
        snap = ctl.snapshot(q, 0)
        for _ in range(3):  # a few warm-started solves at the same state
            out = ctl.step(q, v, targets, snap)
        assert out.qp_ok
        assert out.contact_margin.min() > 1.0  # [N, N·m] no contact row of eq. 15 is active
        assert np.all(np.abs(out.torque_raw) < 0.9 * asm.torque_limit)  # no torque limit is active
        achieved[method] = _accelerations(asm, q, v, out.torque_raw)
        wanted = out.reference
    # the unconstrained OS-WBC (eq. 7, no QP, no contact distribution): Γ = Σ T_i (ẍ_i* − c_i)
    ctl = proposed.controller
    ctl.measure(q, v)
    snap = ctl.snapshot(q, 0)
    drift = ctl.stack.drift - snap.j_phi @ ctl.kin_rt.h - snap.j_jbar_c @ ctl.contact_drift()
    assert wanted is not None
    achieved["os-wbc"] = _accelerations(proposed, q, v, snap.t_tasks @ (wanted - drift))
    assert np.abs(wanted).max() > 0.05
    for method, xdd in achieved.items():
        # [m/s², rad/s²] of 0.05-sized references: the proposed QP amends feasible tasks by ~1e-5 (design §3)
        np.testing.assert_allclose(xdd, wanted, rtol=0, atol=1e-4, err_msg=method)


def test_pinv_lets_a_lower_task_move_task_1_where_ours_does_not(five_tasks: dict[str, Assembly]) -> None:
    q, v = _state(five_tasks["proposed"])
    com = {}
    for method in ("proposed", "pinv"):
        asm = five_tasks[method]
        ctl = asm.controller
        snap = ctl.snapshot(q, 0)
        results = []
        for hand in (0.0, 2.0):  # [m/s²] the right hand (priority 3) accelerates forward or not
            accel = {"rhand_pose": np.array([hand, 0, 0, 0, 0, 0])}
            out = ctl.step(q, v, _targets(asm, q, v, accel), snap)
            results.append(_accelerations(asm, q, v, out.torque_raw)[:3])  # CoM (task 1)
        com[method] = results
    assert np.abs(com["proposed"][0]).max() < 1e-6 and np.abs(com["proposed"][1]).max() < 1e-6
    assert np.abs(com["pinv"][0]).max() > 1e-2  # [m/s²] misses task 1 even at rest
    assert np.abs(com["pinv"][1] - com["pinv"][0]).max() > 1e-3  # and the hand moves the CoM


@pytest.fixture(scope="module", params=["native", "python"])
def conflicting(request: pytest.FixtureRequest) -> dict[str, Assembly]:
    """Scenario #3's tasks (T3 = left hand conflicts with T2 = left elbow), qp with the paper's 1e9…1."""
    spec, robot = load_spec("paper-3")
    return {m: assemble(spec, robot, method=m, backend=request.param) for m in ("proposed", "qp", "hqp")}


def _elbow_and_top(asm: Assembly, q: np.ndarray, v: np.ndarray, hand: float) -> tuple[float, float]:
    """Errors ‖ẍ − ẍ*‖ of T1 and T2 (oracle) when the left hand is asked to accelerate forward [m/s²]."""
    ctl = asm.controller
    targets = _targets(asm, q, v, {"lhand": np.array([hand, 0, 0, 0, 0, 0])})
    snap = ctl.snapshot(q, 0)
    for _ in range(3):
        out = ctl.step(q, v, targets, snap)
    assert out.qp_ok
    err = _accelerations(asm, q, v, out.torque_raw) - out.reference
    s = ctl.task_slices
    return float(np.linalg.norm(err[s[0]])), float(np.linalg.norm(err[s[1]]))


def test_hqp_keeps_higher_levels_exact_while_the_weighted_qp_lets_the_lower_task_pull_them(
    conflicting: dict[str, Assembly],
) -> None:
    q, v = _state(conflicting["qp"])
    for method in ("hqp", "proposed"):
        for hand in (1.0, 4.0):
            top, elbow = _elbow_and_top(conflicting[method], q, v, hand)
            assert top < 1e-5 and elbow < 1e-5, (method, hand, top, elbow)
    qp_small = _elbow_and_top(conflicting["qp"], q, v, 1.0)[1]
    qp_large = _elbow_and_top(conflicting["qp"], q, v, 4.0)[1]
    assert qp_small > 1e-4  # the soft hierarchy: T3 pulls T2 [m/s²]
    assert qp_large > 3.0 * qp_small  # and pulls harder the more it asks


def test_set_method_rejects_unknown_names_and_lists_the_methods(five_tasks: dict[str, Assembly]) -> None:
    asm = five_tasks["proposed"]
    with pytest.raises(WbcError, match="unknown method 'hpq'; methods are: proposed, pinv, qp, hqp"):
        asm.set_method("hpq")
    assert asm.method == "proposed" and asm.controller.method == "proposed"


def test_live_switching_by_commands_keeps_the_robot_up_without_jumps() -> None:
    """proposed → qp → hqp → pinv → proposed, lock-step (deterministic), each switch a loop Command."""
    asm = AssemblySource("paper-1").build()
    sim = Sim(asm.robot)
    sim.reset()
    ctx = LoopContext(asm, sim, lambda: None)
    ctl = ctx.controller
    state = sim.state()
    asm.targets.hold(ctl.hold_targets(state.q, state.v))
    plan = {150: "qp", 300: "hqp", 450: "pinv", 550: "proposed"}
    torques, coms, methods = [], [], []
    snap = ctl.snapshot(state.q, 0)
    for tick in range(700):
        if tick in plan:
            command: Command = lambda c, n=plan[tick]: c.assembly.set_method(n)  # noqa: E731
            command(ctx)  # as ControlLoop._drain runs it, between two ticks
        state = sim.state()
        if ctl.uses_snapshot and tick > snap.tick:
            snap = ctl.snapshot(state.q, tick)
        out = ctl.step(state.q, state.v, asm.targets.at(state.t), snap)
        sim.apply(out.torque)
        sim.step()
        torques.append(out.torque.copy())
        coms.append(ctl.com().copy())
        methods.append(asm.method)
    with pytest.raises(WbcError, match="methods are"):
        ctx.assembly.set_method("bogus")  # a loop counts this command as rejected
    tau, com = np.array(torques), np.array(coms)
    assert np.isfinite(tau).all()
    assert [methods[t] for t in plan] == ["qp", "hqp", "pinv", "proposed"]
    assert np.abs(com[:450] - com[0]).max() < 0.005  # [m] nearly still through proposed, qp and hqp
    assert com[:, 2].min() > com[0, 2] - FALL_DROP_M  # pinv sags the CoM (Fig. 6/7) but nobody falls
    jumps = np.abs(np.diff(tau, axis=0)).max(axis=1)  # [N·m] largest joint torque change per tick
    at_switch = jumps[[t - 1 for t in plan]]
    assert at_switch.max() < 0.05 * asm.torque_limit.max(), at_switch
    assert jumps.max() < 0.1 * asm.torque_limit.max(), (jumps.argmax(), jumps.max())


def test_the_worker_process_follows_the_posted_method() -> None:
    asm = AssemblySource("paper-1").build()
    ctl = asm.controller
    q = Sim(asm.robot).state().q
    worker = NonRtProcess(AssemblySource("paper-1"), ctl.snapshot(q, 0))
    worker.start()
    try:
        worker.post_state(7, q, METHODS.index("pinv"))
        deadline = time.monotonic() + 10.0
        while (snap := worker.latest()).tick != 7 and time.monotonic() < deadline:
            time.sleep(0.001)
        worker.check()
    finally:
        worker.stop()
    assert snap.tick == 7
    np.testing.assert_allclose(snap.t_tasks, ctl.snapshot(q, 7, "pinv").t_tasks, rtol=0, atol=1e-12)
    assert np.abs(snap.t_tasks - ctl.snapshot(q, 7, "proposed").t_tasks).max() > 1e-3


def test_compare_writes_overlays_a_table_and_the_methods(tmp_path: Path) -> None:
    from controller.cli import main

    out = tmp_path / "cmp"
    assert main(["compare", "--scenario", "paper-3", "--methods", "proposed,qp", "--duration", "0.1",
                 "--out", str(out)]) == 0  # fmt: skip
    for name in ("task_errors", "amendments", "cop", "torques"):
        assert (out / f"compare_{name}.png").stat().st_size > 10_000
    table = (out / "compare.md").read_text()
    assert "| figure | proposed | qp |" in table and "lelbow pos_error_mean [m]" in table
    summaries = json.loads((out / "compare.json").read_text())
    assert [summaries[m]["method"] for m in ("proposed", "qp")] == ["proposed", "qp"]
    assert summaries["qp"]["weights"] == "qp" and summaries["proposed"]["weights"] == "identical"
    with pytest.raises(SystemExit):
        main(["headless", "--scenario", "paper-3", "--method", "hqqp"])

"""The native RT tick (controller/native/step.cpp, qp.cpp, capture.cpp) against the Python reference
(controller/wbc/step.py, qp.py, capture.py), and the native QP's rows at its own solution against the KKT
oracle of design.md §4 — never the native result against itself:

- states recorded from closed-loop lock-step runs (``controller.runtime.headless.run``, 1 s) of paper-1,
  paper-2 (capture-point limits) and paper-3 (a conflicting task), their motions moved to t = 0.2 s: a
  native-backend and a python-backend controller stepped from the same warm start on the same snapshots give
  the same torques (1e-8 N·m), QP status and iterations, StepOutput and QpProblem;
- oracle 4 at native solutions with bounds active (a CoM target past the soles, low torque limits, the
  capture-point limits), a force task (Remark 1's weighting), acceleration limits, the literal wrench cost,
  axis masks, a fixed (``amend = false``) task and the CoP/f_z back-offs;
- the retry on a fresh solver, the recovery iterations and the fallback to the last good ρ;
- a 2 s closed-loop run of paper-1 gives the Python backend's task errors to 3 significant digits;
- bad input raises WbcError and leaves the controller as it was.

Snapshots: at recorded states every snapshot is the Python reference's
(``WholeBodyController.reference_snapshot``), which the native step adopts (``NativeBackend.handle``; the
native core computes its QP terms), so that the two ticks compare on one snapshot; the closed-loop run uses
each backend's own (tests/test_native_snapshot.py compares the snapshots).
"""

from __future__ import annotations

import copy
import re
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from controller.baselines.methods import MultiMethodController
from controller.errors import WbcError
from controller.robot.model import load_robot
from controller.runtime.headless import RunOptions, run
from controller.scenarios.assembly import Assembly, assemble, load_spec
from controller.scenarios.locations import config_dir
from controller.wbc.capture import support_region
from controller.wbc.contacts import PlaneContact, stacked_rows
from controller.wbc.dynamics import DynamicsSnapshot
from controller.wbc.kinematics import Kinematics
from controller.wbc.native import NativeBackend
from controller.wbc.step import ControllerSettings, StepOutput, WholeBodyController
from controller.wbc.tasks import TaskTarget, build_task
from tests.oracle import KktOracle
from tests.test_oracles import task_acceleration

TORQUE_TOL = 1e-8  # [N·m]
TOL = 1e-9  # relative to the largest entry of the compared quantity (StepOutput fields, QP matrices)
ROW_TOL = 1e-5  # solver tolerance on a QP row (eps_abs 1e-6 on the scaled problem)
FIELDS = ("torque_raw", "reference", "xdd_opt", "amendment", "errors", "contact_wrench", "contact_margin")
WINDOWS = (0, 300, 600, 900, 996)  # first ticks of the recorded runs of 4 ticks
RUN_S = 1.0
SCENARIOS = ("paper-1", "paper-2", "paper-3")
#: The joint-limit rows off (they are on in every shipped scenario): for the tests of the retry and recovery
#: machinery, which a tick that lets its joint rows go (joint_limits.py) changes by design, and of an active
#: CoP row, where with the rows the two backends' solves agree to the solver's tolerance, 1.3e-6 N·m, rather
#: than 1e-8 (tests/test_joint_limits.py checks the rows on both backends against the KKT oracle).
NO_JOINT_ROWS = "joint_limit_kp = 0.0\n"


def early(name: str, folder: Path, extra: str = "") -> Path:
    """Scenario ``name`` with its motions starting at t = 0.2 s (and ``extra`` lines in [controller])."""
    text = (config_dir() / "scenarios" / f"{name}.toml").read_text()
    text = re.sub(r"^start = [0-9.]+", "start = 0.2", text, flags=re.MULTILINE)
    text = text.replace("[controller]\n", f"[controller]\n{extra}", 1)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}-early.toml"
    path.write_text(text)
    return path


@dataclass
class Tick:
    """A lock-step tick's inputs as the run's controller got them."""

    q: np.ndarray
    v: np.ndarray
    targets: list[TaskTarget]
    snapshot: DynamicsSnapshot


@dataclass
class Recording:
    path: Path
    ticks: dict[int, Tick]


def record(path: Path, seconds: float, ticks: set[int]) -> Recording:
    """Run ``path`` on the python backend for ``seconds`` and keep the inputs of the given ticks."""
    kept: dict[int, Tick] = {}
    step = MultiMethodController.step
    count = 0

    def recording(
        self: MultiMethodController, q: Any, v: Any, targets: Any, snap: Any, measured: bool = False
    ):  # type: ignore[no-untyped-def]
        nonlocal count
        if count in ticks:
            kept[count] = Tick(q.copy(), v.copy(), copy.deepcopy(list(targets)), snap)
        count += 1
        return step(self, q, v, targets, snap, measured)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(MultiMethodController, "step", recording)
        result = run(RunOptions(scenario=str(path), duration=seconds, backend="python"))
    assert not result.summary["fell"]
    return Recording(path, kept)


@pytest.fixture(scope="module", params=SCENARIOS)
def recorded(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Recording:
    folder = tmp_path_factory.mktemp(request.param)
    return record(early(request.param, folder), RUN_S, {w + j for w in WINDOWS for j in range(4)})


def pair(path: Path, start: Tick) -> tuple[Assembly, Assembly]:
    """The python- and the native-backend controllers of a scenario, holding their tasks at ``start`` (the
    run's first tick: the capture region is taken there, as in the run)."""
    spec, robot = load_spec(str(path))
    out = []
    for backend in ("python", "native"):
        asm = assemble(spec, robot, backend=backend)
        asm.controller.hold_targets(start.q, start.v)
        out.append(asm)
    return out[0], out[1]


def _close(native: np.ndarray, python: np.ndarray, name: str, tol: float = TOL) -> None:
    python = np.asarray(python)
    assert native.shape == python.shape, name
    scale = max(1.0, float(np.abs(python).max(initial=0.0)))
    np.testing.assert_allclose(native, python, rtol=0, atol=tol * scale, err_msg=name)


def assert_same_tick(
    native: StepOutput, python: StepOutput, nctl: WholeBodyController, pctl: WholeBodyController
) -> None:
    """The two backends' tick: torques to 1e-8 N·m, the QP's outcome, every StepOutput array and QpProblem."""
    assert (native.qp_ok, native.qp_status, native.qp_iterations) == (
        python.qp_ok,
        python.qp_status,
        python.qp_iterations,
    )
    np.testing.assert_allclose(native.torque, python.torque, rtol=0, atol=TORQUE_TOL)
    for name in FIELDS:
        _close(getattr(native, name), getattr(python, name), name)
    assert native.snapshot_tick == python.snapshot_tick
    problem, reference = native_problem(nctl), pctl.qp.problem
    for name in ("h", "a", "b", "c", "l", "u"):
        _close(getattr(problem, name), getattr(reference, name), f"QpProblem.{name}")
    # g = −H ẍ* + …: in the units of ρ (divided by H's diagonal), as H_i = 10⁷ magnifies ẍ*'s last bits
    units = np.maximum(np.diag(reference.h), 1.0)
    _close(problem.g / units, reference.g / units, "QpProblem.g")
    assert nctl.native is not None
    assert nctl.native.core.qp_cost_scale == pctl.qp.cost_scale
    assert nctl.native.core.qp_retries == pctl.qp.retries


def native_problem(ctl: WholeBodyController) -> Any:
    assert ctl.native is not None
    return ctl.native.core.qp_problem()


def native_rho(ctl: WholeBodyController) -> np.ndarray:
    assert ctl.native is not None
    return np.asarray(ctl.native.core.qp_rho())


# ---- the two backends at recorded states -------------------------------------------------------------------


@pytest.mark.parametrize("prepared", [False, True], ids=["in-tick", "prepared"])
def test_native_tick_equals_the_python_one_at_recorded_states(recorded: Recording, prepared: bool) -> None:
    """From a cold start on each window's first tick, then warm-started through the next three (a new
    snapshot every tick, adopted in the tick or beforehand with ``prepare``), both backends agree."""
    for w in WINDOWS:
        py, nat = pair(recorded.path, recorded.ticks[0])
        for j in range(4):
            tick = recorded.ticks[w + j]
            if prepared and j > 0:
                py.controller.prepare(tick.snapshot)
                nat.controller.prepare(tick.snapshot)
            python = py.controller.step(tick.q, tick.v, tick.targets, tick.snapshot)
            native = nat.controller.step(tick.q, tick.v, tick.targets, tick.snapshot)
            assert python.qp_ok, (w + j, python.qp_status)
            if recorded.path.name.startswith("paper-3"):  # T3 (left hand) conflicts with T2 (left elbow)
                assert tick.snapshot.task_full_rank[:3] == (True, True, False)
            assert_same_tick(native, python, nat.controller, py.controller)
        # the same snapshot again: only g, l, u change (here: nothing), warm-started from the last solve
        python = py.controller.step(tick.q, tick.v, tick.targets, tick.snapshot)
        native = nat.controller.step(tick.q, tick.v, tick.targets, tick.snapshot)
        assert_same_tick(native, python, nat.controller, py.controller)


def test_paper2s_capture_limits_are_active_and_hold_natively(tmp_path: Path) -> None:
    """paper-2's CoM target runs past the support: the capture-point bound on ẍ_com x is active at the
    native solution, holds (within the solver's tolerance), equals the Python backend's and is the CoM
    acceleration the KKT system realises from the native torques."""
    rec = record(early("paper-2", tmp_path), 0.8, {0, 699, 700})
    py, nat = pair(rec.path, rec.ticks[0])
    rows = list(py.controller._capture_rows)
    for t in (699, 700):
        tick = rec.ticks[t]
        python = py.controller.step(tick.q, tick.v, tick.targets, tick.snapshot)
        native = nat.controller.step(tick.q, tick.v, tick.targets, tick.snapshot)
        assert_same_tick(native, python, nat.controller, py.controller)
    problem = native_problem(nat.controller)
    lower, upper = problem.l[-2:], problem.u[-2:]
    # independently: the support as the robot stood at the first tick (hold_targets), the bounds at this one
    region = support_region(_measured(py.controller, rec.ticks[0]), py.controller.contacts, 0.005, 3.0)
    kin = _measured(py.controller, tick)
    expected = region.bounds(kin.com(), kin.com_velocity())
    np.testing.assert_allclose(lower, expected[0], atol=1e-12)
    np.testing.assert_allclose(upper, expected[1], atol=1e-12)
    xdd = native.xdd_opt[rows]
    assert np.all(xdd >= lower - ROW_TOL) and np.all(xdd <= upper + ROW_TOL)
    assert xdd[0] == pytest.approx(upper[0], abs=ROW_TOL)  # pressed against the bound
    assert native.reference[rows[0]] > upper[0] + 1.0  # while asked for far more [m/s²]
    assert_oracle_4(nat.controller, tick, native)


def _measured(ctl: WholeBodyController, tick: Tick) -> Kinematics:
    kin = Kinematics(ctl.kin_rt.model)
    kin.update_motion(tick.q, tick.v)
    return kin


# ---- oracle 4 at native solutions --------------------------------------------------------------------------


def assert_oracle_4(ctl: WholeBodyController, tick: Tick, out: StepOutput) -> None:
    """Every row of the native QP holds at its solution ρ (l ≤ Cρ ≤ u, Aρ = b, i.e. G F_c^opt = 0), the
    contact rows and torque limits hold for the predicted wrench and Γ, and the KKT system at the tick's
    state driven by Γ realises the predicted wrench and the ẍ^opt of every task that is not in conflict."""
    assert out.qp_ok, out.qp_status
    problem, rho = native_problem(ctl), native_rho(ctl)
    row = problem.c @ rho
    assert np.all(row >= problem.l - ROW_TOL) and np.all(row <= problem.u + ROW_TOL)
    np.testing.assert_allclose(problem.a @ rho, problem.b, atol=ROW_TOL)
    cc, dc = stacked_rows(ctl.contacts)
    assert np.all(cc @ out.contact_wrench <= dc + ROW_TOL)
    assert np.all(out.contact_margin >= -ROW_TOL)
    assert np.all(np.abs(out.torque_raw) <= ctl.torque_limit + ROW_TOL)
    oracle = KktOracle(ctl.kin_rt.model, tick.q, tick.v, [c.frame_id for c in ctl.contacts])
    qdd, wrench = oracle.solve(out.torque_raw)
    np.testing.assert_allclose(wrench, out.contact_wrench, atol=1e-6 * np.abs(wrench).max())
    full_rank = tick.snapshot.task_full_rank
    for task, rows, exact in zip(ctl.tasks, ctl.task_slices, full_rank, strict=True):
        if exact and not task.is_force and task.kind != "posture":
            np.testing.assert_allclose(
                task_acceleration(oracle, task, qdd), out.xdd_opt[rows], atol=1e-8, err_msg=task.name
            )


def _moved(targets: Sequence[TaskTarget], index: int, offset: np.ndarray) -> list[TaskTarget]:
    out = list(targets)
    target = out[index]
    out[index] = replace(target, values=(target.values[0] + offset, *target.values[1:]))
    return out


def test_oracle_4_holds_natively_with_a_com_target_past_the_soles(tmp_path: Path) -> None:
    """paper-1 with the CoM target 0.12 m forward (the soles reach ±0.075 m): the QP amends the CoM task
    and a sole's CoP row is active; every row holds, the KKT oracle realises the solution, both backends
    agree."""
    rec = record(early("paper-1", tmp_path, NO_JOINT_ROWS), 0.05, {0, 49})
    py, nat = pair(rec.path, rec.ticks[0])
    tick = rec.ticks[49]
    targets = _moved(tick.targets, 0, np.array([0.12, 0.0, 0.0]))
    for _ in range(3):  # the same problem, warm-started: the active set settles
        python = py.controller.step(tick.q, tick.v, targets, tick.snapshot)
        native = nat.controller.step(tick.q, tick.v, targets, tick.snapshot)
        assert_same_tick(native, python, nat.controller, py.controller)
    assert native.amendment[0] > 1.0  # [m/s²] the CoM task is amended
    cop_rows = np.array([[11 * j + r for r in (7, 8, 9, 10)] for j in range(2)]).ravel()  # both soles
    assert native.contact_margin[cop_rows].min() < ROW_TOL  # a CoP on its bound
    assert_oracle_4(nat.controller, tick, native)


def test_oracle_4_holds_natively_at_low_torque_limits(tmp_path: Path) -> None:
    """paper-1 with the limits of the joints above 10 N·m at 70 % of their unconstrained |Γ|: torque rows
    are active, Γ stays within the new limits, every row holds and both backends agree."""
    rec = record(early("paper-1", tmp_path), 0.05, {0, 49})
    py, nat = pair(rec.path, rec.ticks[0])
    tick = rec.ticks[49]
    free = py.controller.step(tick.q, tick.v, tick.targets, tick.snapshot).torque
    nat.controller.step(tick.q, tick.v, tick.targets, tick.snapshot)  # the same warm start for both
    limit = py.controller.torque_limit.copy()
    big = np.abs(free) > 10.0  # [N·m] five joints here
    limit[big] = 0.7 * np.abs(free[big])
    for asm in (py, nat):
        asm.controller.set_torque_limit(limit)
    for _ in range(3):
        python = py.controller.step(tick.q, tick.v, tick.targets, tick.snapshot)
        native = nat.controller.step(tick.q, tick.v, tick.targets, tick.snapshot)
        assert_same_tick(native, python, nat.controller, py.controller)
    assert np.sum(np.abs(native.torque_raw) > limit - 1e-4) >= 3  # on their limits
    np.testing.assert_array_equal(np.abs(native.torque) <= limit, True)
    assert_oracle_4(nat.controller, tick, native)


def test_a_force_task_and_acceleration_limits_natively() -> None:
    """Remark 1: a force task (right hand, priority 1) is weighted Λ⁺ᵀ H Λ⁺ in the native QP's H (Λ⁺ from the
    snapshot, independently here with numpy), an acceleration-limited task stays within |ẍ^opt| ≤ 0.05,
    every row holds and both backends agree, with F* given and without (NaN: the PD reference)."""
    robot = load_robot("wall")
    specs = [
        ("rhand_force", "force", "rhand", (), None),
        ("com", "com", "", (), None),
        ("trunk_ori", "orientation", "trunk", (), 0.05),
        ("torso_ori", "orientation", "torso", (0, 2), None),
    ]
    tasks = [
        build_task(
            name=name,
            kind=kind,
            frame=frame,
            axes=axes,
            priority=p,
            kp=100.0,
            kv=20.0,
            frame_ids=robot.frame_ids,
            nv=robot.nv,
            accel_limit=limit,
        )
        for p, (name, kind, frame, axes, limit) in enumerate(specs, start=1)
    ]
    contacts = [
        PlaneContact("lfoot", "lsole", robot.frame_id("lsole"), 0.5, -30.0, (-0.075, 0.075), (-0.05, 0.05)),
        PlaneContact("rfoot", "rsole", robot.frame_id("rsole"), 0.5, -30.0, (-0.075, 0.075), (-0.05, 0.05)),
        PlaneContact(
            "lhand", "lpalm", robot.frame_id("lpalm"), 0.05, -30.0, (-0.005, 0.005), (-0.005, 0.005)
        ),
    ]
    weights = [1e7, 1e7, 1e3, 1e3]
    ctls = [
        WholeBodyController(
            robot.pin_model, tasks, contacts, robot.torque_limits, weights, 1.0, ControllerSettings(backend=b)
        )
        for b in ("python", "native")
    ]
    q = robot.standing_q.copy()
    v = np.random.default_rng(3).normal(0, 0.2, robot.nv)
    held = ctls[0].hold_targets(q, v)
    ctls[1].hold_targets(q, v)
    snap = ctls[0].reference_snapshot(q, 0)
    tick = Tick(q, v, held, snap)
    trunk = ctls[0].task_slices[2]
    for force in (np.array([5.0, -3.0, 10.0]), None):
        targets = [
            replace(held[0], force=force),
            *held[1:3],
            replace(held[3], velocity=np.array([0.5, 0, -0.5])),
        ]
        for _ in range(2):
            python = ctls[0].step(q, v, targets, snap)
            native = ctls[1].step(q, v, targets, snap)
            assert_same_tick(native, python, ctls[1], ctls[0])
        if force is not None:
            np.testing.assert_array_equal(native.reference[:3], force)  # F* enters as the reference
        assert np.all(np.abs(native.xdd_opt[trunk]) <= 0.05 + ROW_TOL)
        assert_oracle_4(ctls[1], tick, native)
    native_backend = ctls[1].native
    assert native_backend is not None
    scale = native_backend.core.qp_cost_scale
    lam_pinv = np.linalg.pinv(snap.lambdas[0])
    block = lam_pinv.T @ (scale * 1e7 * np.eye(3)) @ lam_pinv  # H_1 = 1e7 I, scaled (COST_SCALE_MAX)
    # H = H_w + h_{m+1} Eᵀ S_fᵀ S_f E (the resulting wrench's cost, h_{m+1} = 1 scaled)
    wrench_part = scale * 1.0 * native_backend.handle(snap).epe[:3, :3]
    h = native_problem(ctls[1]).h
    np.testing.assert_allclose(
        h[:3, :3] - wrench_part, 0.5 * (block + block.T), rtol=0, atol=1e-9 * np.abs(block).max()
    )


def test_literal_wrench_cost_masks_fixed_tasks_and_backoffs_natively(tmp_path: Path) -> None:
    """paper-1 with the literal wrench cost (χ_{m+1} on S_f F_c^opt): both backends agree; its masked task
    (torso roll, yaw) has two rows, its fixed posture task (amend = false) keeps ẍ* = ẍ^opt exactly, and the
    contact rows carry the CoP (0.5 mm) and f_z (0.5 N) back-offs: d − C F_c of the backed-off contacts."""
    path = early("paper-1", tmp_path, 'wrench_cost = "literal"\n')
    rec = record(path, 0.05, {0, 40, 41})
    py, nat = pair(rec.path, rec.ticks[0])
    for t in (40, 41):
        tick = rec.ticks[t]
        python = py.controller.step(tick.q, tick.v, tick.targets, tick.snapshot)
        native = nat.controller.step(tick.q, tick.v, tick.targets, tick.snapshot)
        assert_same_tick(native, python, nat.controller, py.controller)
    ctl = nat.controller
    names = [t.name for t in ctl.tasks]
    torso, posture = ctl.task_slices[names.index("torso_ori")], ctl.task_slices[names.index("posture")]
    assert torso.stop - torso.start == 2
    np.testing.assert_array_equal(native.xdd_opt[posture], native.reference[posture])
    assert native.amendment[names.index("posture")] == 0.0
    cc, dc = stacked_rows(ctl.contacts)  # the controller's contacts are the backed-off ones
    np.testing.assert_allclose(native.contact_margin, dc - cc @ native.contact_wrench, atol=1e-9)
    assert set(dc[::11]) == {-30.5}  # f_z ≤ ε − 0.5 N
    for contact in ctl.contacts[:2]:  # the soles: ±75 mm × ±50 mm less 0.5 mm
        assert contact.cop_x == pytest.approx((-0.0745, 0.0745)) and contact.cop_y == pytest.approx(
            (-0.0495, 0.0495)
        )
    assert_oracle_4(ctl, tick, native)


def test_retry_on_a_fresh_solver_recovery_and_fallback_match_python(tmp_path: Path) -> None:
    """paper-2 with proxsuite's iteration cap at 4: when the CoM's capture bound becomes active the solve
    fails, is retried once on a fresh solver (cold, its own preconditioner), fails again, and the run of
    failures that follows gets RECOVERY_ITERATIONS and the last good ρ: tick by tick as on the Python
    backend. A reset then restores the cap and solves again."""
    path = early("paper-2", tmp_path / "capped", "qp_max_iter = 4\n" + NO_JOINT_ROWS)
    rec = record(early("paper-2", tmp_path, NO_JOINT_ROWS), 0.34, set(range(300, 340)) | {0})
    py, nat = pair(path, rec.ticks[0])
    statuses = []
    for t in range(300, 340):
        tick = rec.ticks[t]
        python = py.controller.step(tick.q, tick.v, tick.targets, tick.snapshot)
        native = nat.controller.step(tick.q, tick.v, tick.targets, tick.snapshot)
        assert_same_tick(native, python, nat.controller, py.controller)
        statuses.append((native.qp_ok, native.qp_iterations))
    assert statuses[0] == (True, 3) and statuses[-1] == (False, 5)  # solved, then a run of failures at 5
    assert nat.controller.native is not None and nat.controller.native.core.qp_retries == 1
    for asm in (py, nat):
        asm.controller.reset_solvers()
    tick = rec.ticks[300]
    python = py.controller.step(tick.q, tick.v, tick.targets, tick.snapshot)
    native = nat.controller.step(tick.q, tick.v, tick.targets, tick.snapshot)
    assert native.qp_ok
    assert_same_tick(native, python, nat.controller, py.controller)


def test_renewed_solver_matches_python(tmp_path: Path) -> None:
    """The soft deadline's re-solve (WholeBodyController.renew_solver): after a run of capped failures the
    next solve runs on a fresh solver at the full cap with no second retry inside it, keeping the last good
    ρ as its fallback — tick by tick as on the Python backend, then back to warm-started ticks."""
    path = early("paper-2", tmp_path / "capped", "qp_max_iter = 4\n" + NO_JOINT_ROWS)
    rec = record(early("paper-2", tmp_path, NO_JOINT_ROWS), 0.34, set(range(300, 330)) | {0})
    py, nat = pair(path, rec.ticks[0])
    for t in range(300, 320):  # into the run of failures
        tick = rec.ticks[t]
        assert_same_tick(
            nat.controller.step(tick.q, tick.v, tick.targets, tick.snapshot),
            py.controller.step(tick.q, tick.v, tick.targets, tick.snapshot),
            nat.controller,
            py.controller,
        )
    assert nat.controller.native is not None
    retries = nat.controller.native.core.qp_retries
    statuses = []
    for t in range(320, 330):
        tick = rec.ticks[t]
        if t in (320, 325):
            for asm in (py, nat):
                asm.controller.renew_solver()
        python = py.controller.step(tick.q, tick.v, tick.targets, tick.snapshot)
        native = nat.controller.step(tick.q, tick.v, tick.targets, tick.snapshot)
        assert_same_tick(native, python, nat.controller, py.controller)
        statuses.append((native.qp_ok, native.qp_iterations))
    assert nat.controller.native.core.qp_retries == retries  # a renewed solve is not retried
    # the renewed solves ran at the full cap (4 here), the failures after them at RECOVERY_ITERATIONS (5)
    assert [s[1] for s in statuses] == [4, 5, 5, 5, 5, 4, 5, 5, 5, 5]


# ---- closed loop -------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_two_seconds_closed_loop_give_the_python_task_errors(tmp_path: Path) -> None:
    """paper-1 lock-step for 2 s (the CoM move from t = 0.2 s) on each backend, each with its own snapshot:
    every task's error figures agree to 3 significant digits, and the native run stepped on the native core
    throughout."""
    path = early("paper-1", tmp_path)
    summaries = {}
    for backend in ("python", "native"):
        result = run(RunOptions(scenario=str(path), duration=2.0, backend=backend))
        assert (result.assembly.controller.native is not None) == (backend == "native")
        assert not result.summary["fell"] and result.summary["qp"]["failures"] == 0
        summaries[backend] = result.summary
    python, native = summaries["python"]["tasks"], summaries["native"]["tasks"]
    assert python.keys() == native.keys()
    compared = 0
    for task, figures in python.items():
        for key, value in figures.items():
            if isinstance(value, float) and np.isfinite(value):
                assert native[task][key] == pytest.approx(value, rel=1e-3), (task, key)
                compared += 1
    assert compared >= 2 * len(python)
    assert summaries["native"]["qp"] == summaries["python"]["qp"]


# ---- bad input ---------------------------------------------------------------------------------------------


def test_bad_input_raises_wbc_error_and_leaves_the_controller_usable(tmp_path: Path) -> None:
    """Wrong sizes and a non-finite state raise WbcError naming the problem, before anything changes: the
    next good tick equals the Python backend's, which never saw the bad input."""
    rec = record(early("paper-1", tmp_path), 0.02, {0, 10, 11})
    py, nat = pair(rec.path, rec.ticks[0])
    a, b = rec.ticks[10], rec.ticks[11]
    ctl = nat.controller
    assert_same_tick(
        ctl.step(a.q, a.v, a.targets, a.snapshot),
        py.controller.step(a.q, a.v, a.targets, a.snapshot),
        ctl,
        py.controller,
    )
    nan_q, inf_v = b.q.copy(), b.v.copy()
    nan_q[9], inf_v[3] = np.nan, np.inf
    short = replace(b.targets[1], values=(b.targets[1].values[0][:2],))
    bad: list[tuple[tuple[Any, ...], str]] = [
        ((b.q[:-1], b.v, b.targets), "nq = 34, nv = 34; the model has nq = 35"),
        ((b.q, b.v[:-1], b.targets), "nv = 33"),
        ((nan_q, b.v, b.targets), r"the robot state is not finite \(q\[9\] = nan\)"),
        ((b.q, inf_v, b.targets), r"not finite \(v\[3\] = inf\)"),
        ((b.q, b.v, b.targets[:-1]), "5 targets for 6 tasks"),
        ((b.q, b.v, [b.targets[0], short, *b.targets[2:]]), "the target of task 'rhand_pos' does not fit it"),
    ]
    for args, message in bad:
        with pytest.raises(WbcError, match=message):
            ctl.step(*args, b.snapshot)
    with pytest.raises(WbcError, match="not finite"):
        ctl.hold_targets(nan_q, b.v)
    assert ctl.native is not None
    with pytest.raises(WbcError, match="output buffer needs"):
        ctl.native.core.step(
            b.q, b.v, ctl.native.pack(b.targets), ctl.native.handle(b.snapshot), False, np.empty(3)
        )
    with pytest.raises(WbcError, match="targets have 3 entries"):
        ctl.native.core.step(
            b.q, b.v, np.zeros(3), ctl.native.handle(b.snapshot), False, np.empty(ctl.native.step_offsets[-1])
        )
    python = py.controller.step(b.q, b.v, b.targets, b.snapshot)
    native = ctl.step(b.q, b.v, b.targets, b.snapshot)
    assert_same_tick(native, python, ctl, py.controller)


def test_native_capture_errors_are_the_python_ones(tmp_path: Path) -> None:
    """The native capture-point set-up raises capture.py's and step.py's messages: no sole on the ground, a
    margin that empties the support box, capture limits without an amendable CoM task controlling x, y."""
    spec, robot = load_spec("paper-2")
    asm = assemble(spec, robot, backend="python")
    ctl = asm.controller
    q = robot.standing_q.copy()
    v = np.zeros(robot.nv)
    palm = [c for c in ctl.contacts if c.frame == "lpalm"]
    cases = [
        (palm, ControllerSettings(capture_gain=3.0)),
        (ctl.contacts, ControllerSettings(capture_gain=3.0, capture_margin=0.2)),
    ]
    for contacts, settings in cases:
        kin = Kinematics(robot.pin_model)
        kin.update_motion(q, v)
        with pytest.raises(WbcError) as expected:
            support_region(kin, contacts, settings.capture_margin, settings.capture_gain)
        weights = [1.0] * len(ctl.tasks)
        native = NativeBackend(robot.pin_model, ctl.tasks, contacts, ctl.torque_limit, weights, 1.0, settings)
        with pytest.raises(WbcError) as got:
            native.core.hold_targets(q, v, np.empty(native.core.target_size))
        assert str(got.value) == str(expected.value)
    no_com = tuple(t for t in ctl.tasks if t.kind != "com")
    with pytest.raises(WbcError) as expected:
        WholeBodyController(
            robot.pin_model,
            no_com,
            ctl.contacts,
            ctl.torque_limit,
            [1.0] * len(no_com),
            1.0,
            ControllerSettings(capture_gain=3.0),
        )
    with pytest.raises(WbcError) as got:
        NativeBackend(
            robot.pin_model,
            no_com,
            ctl.contacts,
            ctl.torque_limit,
            [1.0] * len(no_com),
            1.0,
            ControllerSettings(capture_gain=3.0),
        )
    assert str(got.value) == str(expected.value)

"""The joint-limit rows of the QP (controller/wbc/joint_limits.py, native/joint_limits.hpp; not in the paper).

Checked against the KKT oracle of eq. 1 (tests/oracle.py), not against the controller: at states where joints
sit near an end of their range and move towards it, the joint accelerations that the rigid-contact dynamics
give for the controller's torque stay within the damper's bounds, computed here from the model's ranges,

    q̈_max = k_p (q_max − m − q) − k_v q̇,   q̈_min = k_p (q_min + m − q) − k_v q̇,

on both backends; without the rows the same states pass them (the test can fail), and both backends agree.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from controller.errors import WbcError
from controller.robot.sim import Sim
from controller.scenarios.assembly import Assembly, assemble, load_spec
from controller.wbc.joint_limits import JointLimits
from tests.oracle import KktOracle
from tests.test_native_step import early

KP, KV, MARGIN = 100.0, 20.0, 0.02  # [1/s²], [1/s], [rad]: paper-1's shipped joint-limit rows
ROW_TOL = 1e-4  # [rad/s²] the solver's tolerance on a row, seen through the oracle's solve
STATES = 6
ARM = ("RSh", "RElb", "RForearm", "RWr")  # the right arm's joints, free of contacts in paper-1


def _assembled(path: Path, backend: str) -> Assembly:
    spec, robot = load_spec(str(path))
    return assemble(spec, robot, backend=backend)


def _states(asm: Assembly, seed: int) -> list[tuple[np.ndarray, np.ndarray, list[int]]]:
    """Standing states with two joints of the free (right) arm each put 15 mrad inside the rows' margin to 15
    mrad past it, moving towards that end at 0.2–1 rad/s (the legs and the left arm close chains through
    their contacts: a velocity of their own would break J_c q̇ = 0)."""
    rng = np.random.default_rng(seed)
    model = asm.robot.pin_model
    sim = Sim(asm.robot)
    sim.reset()
    q0, v0 = sim.state().q, sim.state().v
    lo, hi = model.lowerPositionLimit[7:], model.upperPositionLimit[7:]
    arm = [i for i, name in enumerate(asm.robot.joint_names) if name.startswith(ARM)]
    out = []
    for _ in range(STATES):
        q, v = q0.copy(), v0.copy()
        joints = rng.choice(arm, size=2, replace=False).tolist()
        for j in joints:
            inside = float(rng.uniform(0.005, 0.035))  # [rad] from the end
            speed = float(rng.uniform(0.2, 1.0))  # [rad/s]
            if rng.random() < 0.5:
                q[7 + j], v[6 + j] = hi[j] - inside, speed
            else:
                q[7 + j], v[6 + j] = lo[j] + inside, -speed
        out.append((q, v, joints))
    return out


def _oracle_qdd(asm: Assembly, q: np.ndarray, v: np.ndarray, torque: np.ndarray) -> np.ndarray:
    oracle = KktOracle(asm.robot.pin_model, q, v, [c.frame_id for c in asm.contacts])
    qdd, _ = oracle.solve(torque)
    return qdd[6:]


def _bounds(asm: Assembly, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    model = asm.robot.pin_model
    lo, hi = model.lowerPositionLimit[7:], model.upperPositionLimit[7:]
    return KP * (lo + MARGIN - q[7:]) - KV * v[6:], KP * (hi - MARGIN - q[7:]) - KV * v[6:]


def _tick(asm: Assembly, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    ctl = asm.controller
    held = ctl.hold_targets(q, v)
    out = ctl.step(q, v, held, ctl.reference_snapshot(q, 0))
    assert out.qp_ok, out.qp_status
    return out.torque_raw.copy()


@pytest.fixture(scope="module")
def scenarios(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("joint-limits")
    with_rows = early("paper-1", folder / "on", f"joint_limit_kp = {KP}\njoint_limit_kv = {KV}\n"
                      f"joint_limit_margin = {MARGIN}\n")  # fmt: skip
    without = early("paper-1", folder / "off", "joint_limit_kp = 0.0\n")
    return with_rows, without


@pytest.mark.parametrize("backend", ["python", "native"])
def test_joint_accelerations_stay_within_the_damper_bounds(
    scenarios: tuple[Path, Path], backend: str
) -> None:
    """Every joint's oracle q̈ within its bounds with the rows; without them the same states pass a bound."""
    with_rows, without = (_assembled(p, backend) for p in scenarios)
    passed_without = 0.0
    for q, v, joints in _states(with_rows, seed=3):
        lower, upper = _bounds(with_rows, q, v)
        qdd = _oracle_qdd(with_rows, q, v, _tick(with_rows, q, v))
        passed = max((qdd - upper).max(), (lower - qdd).max())
        assert passed <= ROW_TOL, f"joints {joints}: q̈ passes its bound by {passed:.3g} rad/s²"
        free = _oracle_qdd(without, q, v, _tick(without, q, v))
        passed_without = max(passed_without, float((free - upper).max()), float((lower - free).max()))
    assert passed_without > 1.0  # [rad/s²] the rows are what holds them


def test_both_backends_give_the_same_torque_with_the_rows(scenarios: tuple[Path, Path]) -> None:
    python, native = (_assembled(scenarios[0], b) for b in ("python", "native"))
    for q, v, _ in _states(python, seed=5):
        np.testing.assert_allclose(_tick(native, q, v), _tick(python, q, v), rtol=0, atol=1e-6)


def test_bad_joint_limit_settings_are_refused_with_the_reason() -> None:
    lo, hi = np.array([-1.0, 0.0]), np.array([1.0, 0.03])
    with pytest.raises(WbcError, match=r"joints \[1\] are not wider than twice the margin"):
        JointLimits(lo, hi, KP, KV, MARGIN)
    with pytest.raises(WbcError, match="need kp > 0"):
        JointLimits(lo, hi + 1.0, -1.0, KV, MARGIN)


@pytest.mark.parametrize("backend", ["python", "native"])
def test_rows_that_cannot_be_met_are_let_go_for_the_contacts_and_torques(
    scenarios: tuple[Path, Path], backend: str
) -> None:
    """A right-arm joint driven at 40 rad/s into its margin needs a deceleration no torque gives: the tick
    is solved without the joint rows (the same torque as the controller without them), and counted."""
    with_rows, without = (_assembled(p, backend) for p in scenarios)
    model = with_rows.robot.pin_model
    j = with_rows.robot.joint_names.index("RElbj")
    sim = Sim(with_rows.robot)
    sim.reset()
    q, v = sim.state().q.copy(), sim.state().v.copy()
    q[7 + j], v[6 + j] = model.upperPositionLimit[7 + j] - 0.01, 40.0
    assert with_rows.controller.joint_relaxations == 0
    torque = _tick(with_rows, q, v)
    assert with_rows.controller.joint_relaxations == 1
    np.testing.assert_allclose(torque, _tick(without, q, v), rtol=0, atol=1e-3)

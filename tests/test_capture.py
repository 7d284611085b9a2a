"""Capture-point limits (controller/wbc/capture.py) against the linear inverted pendulum they come from.

The reference is the LIPM itself, c̈ = ω² (c − p), integrated here tick by tick: the limits must keep its
CoP p inside the box and bring its CoM to rest over the support however far the target lies, where the
same pendulum driven by the unlimited PD command leaves the box. The support box is checked against
MuJoCo's sole sites, not the Pinocchio kinematics the controller uses.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.errors import WbcError
from controller.robot.model import load_robot
from controller.scenarios.assembly import assemble, load_spec
from controller.scenarios.locations import config_dir
from controller.wbc.capture import GRAVITY, CaptureRegion, support_region
from controller.wbc.contacts import PlaneContact
from controller.wbc.kinematics import Kinematics

HEIGHT = 0.75  # [m] CoM above the support
OMEGA = math.sqrt(GRAVITY / HEIGHT)  # [1/s]
BOX = (np.array([-0.07, -0.12]), np.array([0.07, 0.12]))  # [m] p_min, p_max
DT = 1e-3  # [s]


def region(gain: float = 3.0) -> CaptureRegion:
    return CaptureRegion(BOX[0].copy(), BOX[1].copy(), 0.0, gain)


def pendulum(target: np.ndarray, limited: bool, seconds: float = 4.0) -> dict[str, np.ndarray]:
    """Integrate the LIPM (semi-implicit Euler, 1 kHz) under the PD command kp = 100, kv = 20 towards
    ``target`` (x, y), its acceleration clipped to the capture-point limits when ``limited``."""
    reg = region()
    c, cd = np.zeros(2), np.zeros(2)
    cops, xis, coms = [], [], []
    for _ in range(round(seconds / DT)):
        command = 100.0 * (target - c) - 20.0 * cd
        if limited:
            lower, upper = reg.bounds(np.array([*c, HEIGHT]), np.array([*cd, 0.0]))
            command = np.clip(command, lower, upper)
        cops.append(c - command / OMEGA**2)  # the CoP this acceleration needs
        cd = cd + DT * command
        c = c + DT * cd
        xis.append(c + cd / OMEGA)
        coms.append(c.copy())
    return {"cop": np.array(cops), "xi": np.array(xis), "com": np.array(coms), "velocity": cd}


@pytest.mark.parametrize("target", [(0.30, 0.0), (-0.25, 0.05), (0.2, -0.4)])
def test_limits_keep_the_pendulums_cop_in_the_box_and_stop_its_com_over_the_support(target):
    goal = np.array(target)
    free = pendulum(goal, limited=False)
    assert (free["cop"] > BOX[1]).any() or (free["cop"] < BOX[0]).any()  # unlimited, it leaves the box
    run = pendulum(goal, limited=True)
    assert (run["cop"] >= BOX[0] - 1e-12).all() and (run["cop"] <= BOX[1] + 1e-12).all()
    assert (run["xi"] >= BOX[0] - 1e-4).all() and (run["xi"] <= BOX[1] + 1e-4).all()  # Euler at 1 kHz
    assert np.linalg.norm(run["velocity"]) < 1e-3  # at rest after 4 s
    inside = np.clip(goal, BOX[0], BOX[1])
    np.testing.assert_allclose(run["com"][-1], inside, atol=2e-3)  # as close to the target as it may go


def test_limits_leave_a_feasible_command_alone():
    goal = np.array([0.004, -0.003])  # a small step: its CoP stays well inside, no limit is active
    free, run = pendulum(goal, limited=False), pendulum(goal, limited=True)
    np.testing.assert_allclose(run["com"], free["com"], atol=1e-12)


finite = st.floats(-1.0, 1.0, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3)), st.tuples(finite, finite))
def test_bounds_never_cross_and_inside_the_box_any_allowed_acceleration_has_its_cop_inside(com, vel):
    c, cd = np.array(com), np.array(vel)
    lower, upper = region().bounds(np.array([*c, HEIGHT]), np.array([*cd, 0.0]))
    assert (lower <= upper + 1e-12).all()
    inside = (c >= BOX[0]) & (c <= BOX[1])
    for a in (lower, upper, 0.5 * (lower + upper)):
        p = c - a / OMEGA**2
        assert ((p >= BOX[0] - 1e-9) & (p <= BOX[1] + 1e-9))[inside].all()


def test_support_box_is_the_feet_cop_rectangles_shrunk_by_the_margin():
    robot = load_robot("wall")
    kin = Kinematics(robot.pin_model)
    kin.update_motion(robot.standing_q, np.zeros(robot.nv))
    feet = [
        PlaneContact(n, n, robot.frame_id(n), 0.5, -30.0, (-0.075, 0.075), (-0.05, 0.05))
        for n in ("lsole", "rsole")
    ]
    palm = PlaneContact(
        "lpalm", "lpalm", robot.frame_id("lpalm"), 0.05, -30.0, (-0.005, 0.005), (-0.005, 0.005)
    )
    reg = support_region(kin, [*feet, palm], gain=3.0, margin=0.005)  # the palm on the wall is no support
    data = mujoco.MjData(robot.mj_model)
    data.qpos[:] = robot.standing_qpos
    mujoco.mj_forward(robot.mj_model, data)
    sites = [data.site(n) for n in ("lsole", "rsole")]
    xs = [s.xpos[0] for s in sites]
    ys = [s.xpos[1] for s in sites]
    np.testing.assert_allclose(reg.lower, [min(xs) - 0.075 + 0.005, min(ys) - 0.05 + 0.005], atol=1e-6)
    np.testing.assert_allclose(reg.upper, [max(xs) + 0.075 - 0.005, max(ys) + 0.05 - 0.005], atol=1e-6)
    assert reg.support_z == pytest.approx(max(s.xpos[2] for s in sites), abs=1e-6)
    with pytest.raises(WbcError, match="contact on the ground"):
        support_region(kin, [palm], gain=3.0, margin=0.005)
    with pytest.raises(WbcError, match="leaves no support region"):
        support_region(kin, feet, gain=3.0, margin=0.2)


def test_capture_limits_without_an_amendable_com_task_are_refused_when_the_scenario_is_assembled(tmp_path):
    text = (config_dir() / "scenarios" / "paper-2.toml").read_text()
    path = tmp_path / "no-com.toml"
    path.write_text(text.replace('kind = "com"', 'kind = "com"\namend = false', 1))
    spec, robot = load_spec(str(path))
    with pytest.raises(WbcError, match="capture_gain > 0 needs an amendable CoM task"):
        assemble(spec, robot)

"""The standing postures and the simulator: contact geometry at rest and measured contact wrenches."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from controller.errors import ModelError
from controller.robot.model import RobotModel, load_robot
from controller.robot.sim import CONTACT_PRELOAD, Sim
from controller.robot.standing import StandingSpec, hip_width

GRAVITY = 9.81  # [m/s²]
ARM_JOINTS = ("Sh", "El", "Fo", "Wr")


@pytest.fixture(scope="module", params=["floor", "wall"])
def robot(request: pytest.FixtureRequest) -> RobotModel:
    return load_robot(request.param)


@pytest.fixture(scope="module")
def floor_robot() -> RobotModel:
    return load_robot("floor")


def _geom_distance(model: mujoco.MjModel, data: mujoco.MjData, geom1: str, geom2: str) -> float:
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in (geom1, geom2)]
    return float(mujoco.mj_geomDistance(model, data, ids[0], ids[1], 0.1, None))


def _pd_hold(sim: Sim, steps: int) -> None:
    """Joint PD around the standing posture: stiff legs and waist, softer arms (light wrists, 1 ms steps)."""
    q0 = sim.robot.standing_q[7:]
    kp = np.where([n[1:3] in ARM_JOINTS for n in sim.robot.joint_names], 200.0, 2000.0)  # [N·m/rad]
    kd = kp / 40.0  # [N·m·s/rad]
    for _ in range(steps):
        state = sim.state()
        sim.apply(kp * (q0 - state.q[7:]) - kd * state.v[6:])
        sim.step()


def test_standing_soles_flat_parallel_and_com_over_support(robot: RobotModel) -> None:
    model = robot.pin_model
    data = model.createData()
    q = robot.standing_q
    width = hip_width(model, model.createData(), robot.frame_ids)
    pin.framesForwardKinematics(model, data, q)
    soles = [data.oMf[robot.frame_id(name)] for name in ("lsole", "rsole")]
    for sole, y in zip(soles, (width, -width), strict=True):
        np.testing.assert_allclose(sole.translation, [0.0, y, 0.0], atol=1e-9)
        np.testing.assert_allclose(sole.rotation, np.eye(3), atol=1e-9)  # level and parallel
    com = pin.centerOfMass(model, data, q)
    midpoint = 0.5 * (soles[0].translation + soles[1].translation)[:2]
    if robot.scene == "wall":  # shifted towards the wall so that the palm's 30 N push and gravity balance
        midpoint[1] += 30.0 * 1.0 / (robot.mass * 9.81)  # palm at 1.0 m
    np.testing.assert_allclose(com[:2], midpoint, atol=1e-9)
    assert 0.85 < com[2] < 0.95
    margin = np.minimum(q[7:] - robot.joint_lower, robot.joint_upper - q[7:])
    assert margin.min() >= StandingSpec().joint_margin - 1e-12
    knees = [q[7 + robot.joint_names.index(n)] for n in ("LKneePitch", "RKneePitch")]
    assert min(knees) > 0.5  # bent knees


def test_standing_contacts_in_mujoco(robot: RobotModel) -> None:
    sim = Sim(robot)
    for sole in ("lsole_box", "rsole_box"):
        assert abs(_geom_distance(sim.model, sim.data, sole, "floor")) <= 5e-4
    data = robot.pin_model.createData()
    np.testing.assert_allclose(sim.com(), pin.centerOfMass(robot.pin_model, data, sim.state().q), atol=1e-12)
    if robot.scene != "wall":
        return
    assert abs(_geom_distance(sim.model, sim.data, "lpalm_plate", "wall")) <= 5e-4
    palm = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_SITE, "lpalm")
    np.testing.assert_allclose(sim.data.site_xmat[palm].reshape(3, 3)[:, 2], [0.0, -1.0, 0.0], atol=1e-9)
    assert 0.9 <= sim.data.site_xpos[palm][2] <= 1.1
    elbow = robot.standing_q[7 + robot.joint_names.index("LElbj")]
    assert -2.2 < elbow < -0.5  # bent, away from its limits


def test_reset_state_and_apply_clip(floor_robot: RobotModel) -> None:
    sim = Sim(floor_robot, joint_damping=3.0)
    assert floor_robot.mj_model.dof_damping.max() == 0.0  # the robot's model is never modified
    np.testing.assert_array_equal(sim.model.dof_damping[6:], 3.0)
    state = sim.state()
    preloaded = floor_robot.standing_q.copy()
    preloaded[2] -= CONTACT_PRELOAD  # reset presses the soles in by the preload
    np.testing.assert_allclose(state.q, preloaded, atol=1e-15)
    np.testing.assert_array_equal(state.v, 0.0)
    assert state.t == 0.0
    sim.apply(np.full(floor_robot.k, 1e4))
    np.testing.assert_array_equal(sim.data.ctrl, floor_robot.torque_limits)
    sim.step()
    assert sim.time == pytest.approx(sim.model.opt.timestep)
    sim.reset()
    assert sim.time == 0.0
    with pytest.raises(ModelError, match="frames are:"):
        sim.contact_wrenches(["lfoot"])


def test_measured_wrenches_carry_the_weight(floor_robot: RobotModel) -> None:
    sim = Sim(floor_robot)
    _pd_hold(sim, 400)
    wrenches = sim.contact_wrenches(["lsole", "rsole", "lpalm"])
    total_fz = wrenches["lsole"][2] + wrenches["rsole"][2]
    assert total_fz == pytest.approx(-floor_robot.mass * GRAVITY, rel=0.03)
    np.testing.assert_array_equal(wrenches["lpalm"], 0.0)
    for name in ("lsole", "rsole"):
        force, moment = wrenches[name][:3], wrenches[name][3:]
        assert force[2] < 0.0  # the sole pushes down on the floor
        cop = np.array([-moment[1], moment[0]]) / force[2]  # in the sole frame [m]
        assert -0.1035 < cop[0] < 0.107
        assert abs(cop[1]) < 0.055


def test_measured_wrenches_equal_the_sum_of_mujocos_contact_forces(floor_robot: RobotModel) -> None:
    """Independent reference: every MuJoCo contact of the site's body, one ``mj_contactForce`` at a time
    (force of geom1 on geom2 in the contact frame), summed about the site in the site's axes."""
    sim = Sim(floor_robot)
    _pd_hold(sim, 50)
    wrenches = sim.contact_wrenches(["lsole", "rsole"])
    model, data = sim.model, sim.data
    for name, wrench in wrenches.items():
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
        body = model.site_bodyid[site]
        force, moment, count = np.zeros(3), np.zeros(3), 0
        for i in range(data.ncon):
            contact = data.contact[i]
            owner = model.geom_bodyid[[contact.geom1, contact.geom2]] == body
            sign = int(owner[0]) - int(owner[1])
            if sign == 0:
                continue
            local = np.zeros(6)
            mujoco.mj_contactForce(model, data, i, local)
            axes = contact.frame.reshape(3, 3)  # rows: normal, tangents (world)
            f, m = sign * (local[:3] @ axes), sign * (local[3:] @ axes)  # the robot on the environment
            force += f
            moment += m + np.cross(contact.pos - data.site_xpos[site], f)
            count += 1
        assert count >= 3  # a flat sole touches at its corners
        rot = data.site_xmat[site].reshape(3, 3)
        expected = np.concatenate([rot.T @ force, rot.T @ moment])
        np.testing.assert_allclose(wrench, expected, atol=1e-9 * np.abs(expected).max())


def test_a_diverged_state_is_reported_not_silently_reset(
    floor_robot: RobotModel, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """MuJoCo resets a blown-up state to qpos0 with only a warning; Sim records when it happened."""
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warning to MUJOCO_LOG.TXT in the working directory
    sim = Sim(floor_robot)
    sim.step()
    assert sim.diverged_at == []
    sim.data.qvel[:] = 1e12  # [rad/s, m/s] no controller asks for this
    t = sim.time
    sim.step()
    assert sim.diverged_at == [pytest.approx(t)]
    np.testing.assert_allclose(sim.data.qpos[:3], floor_robot.mj_model.qpos0[:3], atol=1e-2)  # base at qpos0
    sim.reset()
    assert sim.diverged_at == []

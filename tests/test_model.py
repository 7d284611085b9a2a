"""Oracle 5 (design.md §4): the Pinocchio model equals MuJoCo's after the q/v conversion, and the MJCF
matches the robot description (shared/robots/comanplus.md)."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from controller.errors import ModelError
from controller.robot.model import (
    RobotModel,
    generalized_force_mj_from_pin,
    generalized_force_pin_from_mj,
    load_robot,
    q_pin_from_mj,
    qpos_from_pin,
    qvel_from_pin,
    v_pin_from_mj,
    velocity_map_drift,
    velocity_map_mj_from_pin,
)

TOL = 1e-9  # relative to the largest entry of the compared quantity
N_STATES = 20

# The description's joint table: range [rad] and effort [N·m] (left side, then the right-side differences).
JOINT_TABLE = {
    "HipLat": ((-0.5236, 1.6581), 200),
    "HipSag": ((-1.9199, 1.5533), 200),
    "HipYaw": ((-0.5585, 1.5708), 120),
    "KneePitch": ((0.0, 2.4435), 200),
    "AnklePitch": ((-0.8727, 0.6981), 200),
    "AnkleRoll": ((-0.2618, 0.2618), 60),
    "ShSag": ((-3.352, 1.603), 140),
    "ShLat": ((0.0, 3.517), 140),
    "ShYaw": ((-2.55, 2.55), 120),
    "Elbj": ((-2.492, 0.298), 120),
    "ForearmPlate": ((-2.55, 2.55), 35),
    "Wrj1": ((-1.562, 1.478), 35),
    "Wrj2": ((-2.55, 2.55), 20),
}
RIGHT_RANGES = {
    "RHipLat": (-1.6581, 0.5236),
    "RHipYaw": (-1.5708, 0.5585),
    "RShSag": (-3.359, 1.606),
    "RShLat": (-3.43, 0.0),
    "RElbj": (-2.488, 0.292),
    "RWrj1": (-1.542, 1.508),
}
WAIST = {"WaistLat": ((-0.5236, 0.5236), 140), "WaistYaw": ((-1.7453, 1.7453), 120)}
LEG = ("HipLat", "HipSag", "HipYaw", "KneePitch", "AnklePitch", "AnkleRoll")
ARM = ("ShSag", "ShLat", "ShYaw", "Elbj", "ForearmPlate", "Wrj1", "Wrj2")
JOINT_ORDER = (
    tuple("L" + j for j in LEG)
    + tuple("R" + j for j in LEG)
    + ("WaistLat", "WaistYaw")
    + tuple("L" + j for j in ARM)
    + tuple("R" + j for j in ARM)
)


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return load_robot("floor")


def _expected_joint(name: str) -> tuple[tuple[float, float], float]:
    if name in WAIST:
        return WAIST[name]
    rng, effort = JOINT_TABLE[name[1:]]
    return RIGHT_RANGES.get(name, rng), effort


def _random_states(robot: RobotModel, rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray]]:
    states = []
    for _ in range(N_STATES):
        q = np.zeros(robot.nq)
        q[0:3] = rng.normal(0.0, 1.0, 3)
        quat = rng.normal(size=4)
        q[3:7] = quat / np.linalg.norm(quat)
        q[7:] = rng.uniform(robot.joint_lower, robot.joint_upper)
        states.append((q, rng.normal(0.0, 2.0, robot.nv)))
    return states


def _mujoco_at(robot: RobotModel, q: np.ndarray, v: np.ndarray) -> mujoco.MjData:
    data = mujoco.MjData(robot.mj_model)
    data.qpos[:] = qpos_from_pin(q)
    data.qvel[:] = qvel_from_pin(q, v)
    mujoco.mj_forward(robot.mj_model, data)
    return data


def _close(actual: np.ndarray, expected: np.ndarray) -> float:
    """Largest error relative to the largest expected entry (at least 1)."""
    error = float(np.abs(actual - expected).max() / max(1.0, np.abs(expected).max()))
    assert error < TOL, error
    return error


def test_dynamics_match_mujoco(robot: RobotModel) -> None:
    model, mj = robot.pin_model, robot.mj_model
    pdata = model.createData()
    mass_mj = np.zeros((robot.nv, robot.nv))
    for q, v in _random_states(robot, np.random.default_rng(5)):
        data = _mujoco_at(robot, q, v)
        t = velocity_map_mj_from_pin(q, robot.nv)
        mujoco.mj_fullM(mj, data, mass_mj)
        mass = pin.crba(model, pdata, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        _close(mass, t.T @ mass_mj @ t)
        bias_expected = t.T @ (data.qfrc_bias + mass_mj @ velocity_map_drift(q, v))
        _close(pin.nonLinearEffects(model, pdata, q, v), bias_expected)
        _close(pin.centerOfMass(model, pdata, q), data.subtree_com[1])


def test_frames_and_jacobians_match_mujoco(robot: RobotModel) -> None:
    model, mj = robot.pin_model, robot.mj_model
    pdata = model.createData()
    jacp, jacr = np.zeros((3, robot.nv)), np.zeros((3, robot.nv))
    assert set(robot.frame_ids) == {
        "lsole",
        "rsole",
        "lpalm",
        "rpalm",
        "lhand",
        "rhand",
        "lelbow",
        "relbow",
        "trunk",
        "torso",
        "head",
    }
    for q, v in _random_states(robot, np.random.default_rng(6)):
        data = _mujoco_at(robot, q, v)
        t = velocity_map_mj_from_pin(q, robot.nv)
        pin.computeJointJacobians(model, pdata, q)
        pin.updateFramePlacements(model, pdata)
        for name, fid in robot.frame_ids.items():
            site = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SITE, name)
            _close(pdata.oMf[fid].translation, data.site_xpos[site])
            _close(pdata.oMf[fid].rotation, data.site_xmat[site].reshape(3, 3))
            mujoco.mj_jacSite(mj, data, jacp, jacr, site)
            jac = pin.getFrameJacobian(model, pdata, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            _close(jac, np.vstack([jacp, jacr]) @ t)


def test_conversions_round_trip_and_agree_with_mujoco_integration(robot: RobotModel) -> None:
    rng = np.random.default_rng(7)
    for q, v in _random_states(robot, rng):
        qpos, qvel = qpos_from_pin(q), qvel_from_pin(q, v)
        np.testing.assert_allclose(q_pin_from_mj(qpos), q, atol=1e-15)
        np.testing.assert_allclose(v_pin_from_mj(qpos, qvel), v, atol=1e-12)
        tau = rng.normal(size=robot.nv)
        np.testing.assert_allclose(
            generalized_force_pin_from_mj(q, generalized_force_mj_from_pin(q, tau)), tau
        )
        # power is frame independent: τ_pin · v = f_mj · qvel
        assert np.isclose(tau @ v, generalized_force_mj_from_pin(q, tau) @ qvel)
        # MuJoCo's own integrator, read back through Pinocchio, recovers v (first order in h)
        h = 1e-7
        moved = qpos.copy()
        mujoco.mj_integratePos(robot.mj_model, moved, qvel, h)
        v_fd = pin.difference(robot.pin_model, q, q_pin_from_mj(moved)) / h
        np.testing.assert_allclose(v_fd, v, atol=1e-5)


def test_armature_and_joint_order(robot: RobotModel) -> None:
    np.testing.assert_array_equal(robot.pin_model.armature, robot.mj_model.dof_armature)
    np.testing.assert_array_equal(robot.mj_model.dof_armature[6:], 0.01)
    assert robot.joint_names == JOINT_ORDER
    assert tuple(robot.pin_model.names[2:]) == JOINT_ORDER
    assert (robot.nq, robot.nv, robot.k) == (35, 34, 28)


def test_mjcf_matches_description(robot: RobotModel) -> None:
    mj = robot.mj_model
    assert mj.nu == 28
    for a in range(mj.nu):
        joint = int(mj.actuator_trnid[a, 0])
        name = mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_JOINT, joint)
        (low, high), effort = _expected_joint(name)
        np.testing.assert_allclose(mj.actuator_ctrlrange[a], (-effort, effort))
        assert mj.actuator_ctrllimited[a]
        np.testing.assert_allclose(mj.jnt_range[joint], (low, high))
        assert mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_ACTUATOR, a) == name
    np.testing.assert_array_equal(mj.dof_damping, 0.0)
    assert abs(robot.mass - 65.3) < 1.0
    assert np.isclose(robot.mass, pin.computeTotalMass(robot.pin_model))


def test_every_body_has_positive_definite_inertia(robot: RobotModel) -> None:
    mj = robot.mj_model
    robot_bodies = np.flatnonzero(mj.body_rootid == 1)
    assert len(robot_bodies) == 36
    for body in robot_bodies:
        principal = np.sort(mj.body_inertia[body])
        assert mj.body_mass[body] > 0
        assert principal[0] > 0
        assert principal[0] + principal[1] >= principal[2]  # triangle inequality


def test_only_soles_and_palms_collide_and_visuals_are_massless(robot: RobotModel) -> None:
    mj = robot.mj_model
    colliding = {
        mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_GEOM, g)
        for g in range(mj.ngeom)
        if mj.geom_bodyid[g] != 0 and (mj.geom_contype[g] or mj.geom_conaffinity[g])
    }
    assert colliding == {"lsole_box", "rsole_box", "lpalm_plate", "rpalm_plate"}
    robot_geoms = mj.geom_bodyid != 0
    np.testing.assert_allclose(mj.geom_solref[robot_geoms & (mj.geom_contype > 0)], [[0.002, 1.0]] * 4)
    assert mj.opt.timestep == 0.001
    assert mj.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert mj.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert 10 <= mj.opt.impratio <= 100


def test_errors_name_the_choices(robot: RobotModel) -> None:
    with pytest.raises(ModelError, match="scenes are: floor, wall"):
        load_robot("flor")
    with pytest.raises(ModelError, match="frames are: head, lelbow"):
        robot.frame_id("lsloe")
    assert robot.frame_id("lsole") == robot.pin_model.getFrameId("lsole")

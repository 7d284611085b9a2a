"""The robot model: the MJCF scene compiled by MuJoCo and the matching Pinocchio model.

The Pinocchio model is built by walking the *compiled* ``MjModel`` (one source of truth): a free-flyer root,
one revolute joint per MuJoCo hinge with the same placement and axis, body inertias from ``body_mass``,
``body_ipos``, ``body_iquat``, ``body_inertia``, joint-less bodies appended to their parent joint, and every
MuJoCo site as an ``OP_FRAME``. Pinocchio's joint order is MuJoCo's dof order.

Configuration conventions (the only place in WBC Studio that converts them):

- MuJoCo ``qpos = [p (3), quat wxyz (4), joints (k)]``, ``qvel = [ṗ in world (3), ω in body (3), q̇ (k)]``.
- Pinocchio ``q = [p (3), quat xyzw (4), joints (k)]``, ``v = [Rᵀṗ (3), ω in body (3), q̇ (k)]``.

Hence ``qvel = T(q) v`` with ``T = blkdiag(R, I)``, generalised forces map as ``τ_pin = Tᵀ f_mj`` and
``f_mj = T τ_pin`` (T is orthogonal), and ``M_pin = Tᵀ M_mj T``, ``b_pin = Tᵀ (b_mj + M_mj Ṫ v)``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType

import mujoco
import numpy as np
import pinocchio as pin

from controller.errors import ModelError
from controller.robot.standing import StandingSpec, solve_standing

ROBOT_NAME = "comanplus"
ROBOT_DIR = Path(__file__).resolve().parents[2] / "config" / "robots" / ROBOT_NAME
SCENES: Mapping[str, Path] = MappingProxyType(
    {"floor": ROBOT_DIR / "scene_floor.xml", "wall": ROBOT_DIR / "scene_wall.xml"}
)
ROOT_JOINT = "root"

_STANDING_CACHE: dict[str, np.ndarray] = {}


@dataclasses.dataclass(frozen=True)
class RobotModel:
    """MuJoCo and Pinocchio views of one robot in one scene (read-only arrays).

    Attributes:
        name: Robot name.
        scene: Scene name ("floor", "wall") or the stem of a user MJCF file.
        mj_model: Compiled MuJoCo model of the scene (do not mutate; ``Sim`` works on a copy).
        pin_model: Pinocchio model of the robot; make data with ``pin_model.createData()``.
        joint_names: Actuated joint names in joint (= actuator = dof) order, (k,).
        torque_limits: Symmetric actuator limits [N·m], (k,).
        joint_lower: Lower joint limits [rad], (k,).
        joint_upper: Upper joint limits [rad], (k,).
        mass: Total robot mass [kg].
        nq: Pinocchio configuration size (k + 7).
        nv: Velocity size (k + 6).
        k: Number of actuated joints.
        frame_ids: Pinocchio frame id of every MuJoCo site, by site name.
        standing_q: Standing configuration for this scene (Pinocchio q), (nq,).
        standing_qpos: The same posture as MuJoCo qpos, (nq,).
    """

    name: str
    scene: str
    mj_model: mujoco.MjModel
    pin_model: pin.Model
    joint_names: tuple[str, ...]
    torque_limits: np.ndarray
    joint_lower: np.ndarray
    joint_upper: np.ndarray
    mass: float
    nq: int
    nv: int
    k: int
    frame_ids: Mapping[str, int]
    standing_q: np.ndarray
    standing_qpos: np.ndarray

    def frame_id(self, name: str) -> int:
        """Pinocchio frame id of a site.

        Raises:
            ModelError: If ``name`` is not a site of the model; the message lists the known frames.
        """
        try:
            return self.frame_ids[name]
        except KeyError:
            known = ", ".join(sorted(self.frame_ids))
            raise ModelError(f"unknown frame '{name}'; frames are: {known}") from None


# ------------------------------------------------------------------------------------------- conversions


def rotation_from_wxyz(quat: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion given as (w, x, y, z)."""
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, np.ascontiguousarray(quat, dtype=float))
    return mat.reshape(3, 3)


def _base_rotation_pin(q: np.ndarray) -> np.ndarray:
    return rotation_from_wxyz(q[[6, 3, 4, 5]])


def q_pin_from_mj(qpos: np.ndarray) -> np.ndarray:
    """Pinocchio q (nq,) from MuJoCo qpos (nq,): the base quaternion goes from wxyz to xyzw."""
    q = np.array(qpos, dtype=float)
    q[3:7] = qpos[[4, 5, 6, 3]]
    return q


def qpos_from_pin(q: np.ndarray) -> np.ndarray:
    """MuJoCo qpos (nq,) from Pinocchio q (nq,): the base quaternion goes from xyzw to wxyz."""
    qpos = np.array(q, dtype=float)
    qpos[3:7] = q[[6, 3, 4, 5]]
    return qpos


def v_pin_from_mj(qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """Pinocchio v (nv,) from MuJoCo qvel (nv,): base linear velocity from world to body axes [m/s]."""
    v = np.array(qvel, dtype=float)
    inverse = np.empty(4)
    mujoco.mju_negQuat(inverse, np.ascontiguousarray(qpos[3:7], dtype=float))
    mujoco.mju_rotVecQuat(v[0:3], v[0:3].copy(), inverse)
    return v


def qvel_from_pin(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """MuJoCo qvel (nv,) from Pinocchio v (nv,): base linear velocity from body to world axes [m/s]."""
    qvel = np.array(v, dtype=float)
    mujoco.mju_rotVecQuat(qvel[0:3], qvel[0:3].copy(), np.ascontiguousarray(q[[6, 3, 4, 5]], dtype=float))
    return qvel


def velocity_map_mj_from_pin(q: np.ndarray, nv: int) -> np.ndarray:
    """T(q) (nv, nv) with ``qvel = T v``; T = blkdiag(R, I) is orthogonal, so also ``f_mj = T τ_pin``."""
    t = np.eye(nv)
    t[0:3, 0:3] = _base_rotation_pin(q)
    return t


def velocity_map_drift(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Ṫ v (nv,): the MuJoCo acceleration that Pinocchio's a = 0 implies, ``R (ω × v_lin)`` on the base rows.

    With it ``q̈_mj = T a + Ṫ v``, ``M_pin = Tᵀ M_mj T`` and ``b_pin = Tᵀ (b_mj + M_mj Ṫ v)``.
    """
    drift = np.zeros(len(v))
    drift[0:3] = _base_rotation_pin(q) @ np.cross(v[3:6], v[0:3])
    return drift


def generalized_force_pin_from_mj(q: np.ndarray, force_mj: np.ndarray) -> np.ndarray:
    """Pinocchio generalised force (nv,) from a MuJoCo one (e.g. ``qfrc_*``): τ = Tᵀ f [N, N·m]."""
    tau = np.array(force_mj, dtype=float)
    tau[0:3] = _base_rotation_pin(q).T @ force_mj[0:3]
    return tau


def generalized_force_mj_from_pin(q: np.ndarray, tau_pin: np.ndarray) -> np.ndarray:
    """MuJoCo generalised force (nv,) (e.g. for ``qfrc_applied``) from a Pinocchio one: f = T τ [N, N·m]."""
    force = np.array(tau_pin, dtype=float)
    force[0:3] = _base_rotation_pin(q) @ tau_pin[0:3]
    return force


# --------------------------------------------------------------------------------- MjModel → Pinocchio


def _se3(pos: np.ndarray, quat_wxyz: np.ndarray) -> pin.SE3:
    return pin.SE3(rotation_from_wxyz(quat_wxyz), np.array(pos, dtype=float))


def _revolute(axis: np.ndarray) -> pin.JointModel:
    for i, joint in enumerate((pin.JointModelRX, pin.JointModelRY, pin.JointModelRZ)):
        if np.allclose(axis, np.eye(3)[i], atol=1e-12):
            return joint()
    return pin.JointModelRevoluteUnaligned(np.array(axis, dtype=float))


def _body_inertia(mj: mujoco.MjModel, body: int) -> pin.Inertia:
    rot = rotation_from_wxyz(mj.body_iquat[body])
    inertia_com = rot @ np.diag(mj.body_inertia[body]) @ rot.T  # about the CoM, body axes [kg·m²]
    return pin.Inertia(float(mj.body_mass[body]), mj.body_ipos[body].copy(), inertia_com)


def _add_joint(
    mj: mujoco.MjModel, model: pin.Model, body: int, parent_joint: int, body_in_parent: pin.SE3
) -> tuple[int, pin.SE3]:
    """Add the single joint of ``body``; return its Pinocchio id and the body frame in the joint frame."""
    jnt = int(mj.body_jntadr[body])
    dof = int(mj.jnt_dofadr[jnt])
    name = mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_JOINT, jnt) or f"joint{jnt}"
    jtype = int(mj.jnt_type[jnt])
    if jtype == mujoco.mjtJoint.mjJNT_FREE:
        if parent_joint != 0 or mj.body_parentid[body] != 0:
            raise ModelError(f"free joint '{name}' must belong to a child of the world body")
        if np.ptp(mj.dof_armature[dof : dof + 3]) > 0:  # MuJoCo's is in world axes, Pinocchio's in local
            raise ModelError(f"free joint '{name}' needs the same armature on its three translations")
        jid = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), name)
        body_in_joint = pin.SE3.Identity()
    elif jtype == mujoco.mjtJoint.mjJNT_HINGE:
        anchor = mj.jnt_pos[jnt].copy()  # joint position in the body frame [m]
        placement = body_in_parent * pin.SE3(np.eye(3), anchor)
        jid = model.addJoint(parent_joint, _revolute(mj.jnt_axis[jnt]), placement, name)
        if mj.jnt_limited[jnt]:
            model.lowerPositionLimit[model.idx_qs[jid]] = mj.jnt_range[jnt, 0]
            model.upperPositionLimit[model.idx_qs[jid]] = mj.jnt_range[jnt, 1]
        body_in_joint = pin.SE3(np.eye(3), -anchor)
    else:
        raise ModelError(f"joint '{name}' has an unsupported type; joint types are: free (root), hinge")
    if model.idx_vs[jid] != dof:
        raise ModelError(f"joint '{name}': Pinocchio dof {model.idx_vs[jid]} differs from MuJoCo dof {dof}")
    nv = model.nvs[jid]
    model.armature[dof : dof + nv] = mj.dof_armature[dof : dof + nv]
    return jid, body_in_joint


def build_pin_model(mj: mujoco.MjModel) -> pin.Model:
    """Pinocchio model of the robot in ``mj``: the first child of the world body and its subtree.

    Raises:
        ModelError: On a body with several joints, a joint type other than hinge (or the free root), a dof
            order Pinocchio cannot reproduce, or other moving bodies in the scene.
    """
    if mj.njnt == 0 or mj.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE or mj.jnt_bodyid[0] != 1:
        raise ModelError("the robot must be the first body under <worldbody>, with a free joint as its root")
    model = pin.Model()
    model.name = ROBOT_NAME
    model.gravity = pin.Motion(np.array(mj.opt.gravity, dtype=float), np.zeros(3))
    joint_of = {0: 0}  # MuJoCo body → Pinocchio joint carrying it
    placement_of = {0: pin.SE3.Identity()}  # MuJoCo body frame in that joint's frame
    frame_of = {0: 0}  # MuJoCo body → Pinocchio body frame
    robot_bodies = [b for b in range(1, mj.nbody) if mj.body_rootid[b] == 1]
    for body in robot_bodies:
        parent = int(mj.body_parentid[body])
        name = mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_BODY, body) or f"body{body}"
        in_parent = placement_of[parent] * _se3(mj.body_pos[body], mj.body_quat[body])
        if mj.body_jntnum[body] > 1:
            raise ModelError(f"body '{name}' has {mj.body_jntnum[body]} joints; use one joint per body")
        if mj.body_jntnum[body] == 1:
            jid, placement = _add_joint(mj, model, body, joint_of[parent], in_parent)
            model.addJointFrame(jid, frame_of[parent])
        else:
            jid, placement = joint_of[parent], in_parent
        if mj.body_mass[body] > 0:
            model.appendBodyToJoint(jid, _body_inertia(mj, body), placement)
        joint_of[body], placement_of[body] = jid, placement
        frame_of[body] = model.addBodyFrame(name, jid, placement, frame_of[parent])
    for site in range(mj.nsite):
        body = int(mj.site_bodyid[site])
        if body not in joint_of or body == 0:
            continue  # a site of the environment
        name = mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_SITE, site) or f"site{site}"
        placement = placement_of[body] * _se3(mj.site_pos[site], mj.site_quat[site])
        model.addFrame(pin.Frame(name, joint_of[body], frame_of[body], placement, pin.FrameType.OP_FRAME))
    if model.nv != mj.nv or model.nq != mj.nq:
        raise ModelError(f"Pinocchio has nq={model.nq}, nv={model.nv}; MuJoCo has nq={mj.nq}, nv={mj.nv}")
    return model


# --------------------------------------------------------------------------------------------- loading


def _resolve_scene(scene: str) -> tuple[str, Path]:
    if scene in SCENES:
        return scene, SCENES[scene]
    path = Path(scene)
    if path.suffix == ".xml" and path.is_file():
        return path.stem, path.resolve()
    raise ModelError(f"unknown scene '{scene}'; scenes are: {', '.join(SCENES)} (or a path to an MJCF file)")


def _actuated_joints(mj: mujoco.MjModel) -> tuple[tuple[str, ...], np.ndarray]:
    """Actuated joint names and torque limits [N·m]; every hinge must have one motor, in joint order."""
    hinges = [j for j in range(mj.njnt) if mj.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    targets = [int(mj.actuator_trnid[a, 0]) for a in range(mj.nu)]
    if targets != hinges:
        raise ModelError("actuators must drive every hinge joint once, in the order the joints appear")
    ctrl_range = mj.actuator_ctrlrange
    if not (mj.actuator_ctrllimited.all() and np.allclose(ctrl_range[:, 0], -ctrl_range[:, 1])):
        raise ModelError("every motor needs a symmetric ctrlrange (±effort) with ctrllimited")
    names = tuple(mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}" for j in hinges)
    return names, np.array(ctrl_range[:, 1], dtype=float)


#: Forward position of the left palm on the wall [m] (see standing.WALL_ARM_POSTURE for why).
WALL_PALM_X = 0.10


def _standing_spec(mj: mujoco.MjModel) -> StandingSpec:
    """Standing targets read from the scene: the floor height and, if present, the wall for the left palm."""
    floor = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    wall = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_GEOM, "wall")
    floor_z = float(mj.geom_pos[floor, 2]) if floor >= 0 else 0.0
    wall_y = None
    if wall >= 0:
        if (
            not np.allclose(mj.geom_quat[wall], [1, 0, 0, 0])
            or mj.geom_type[wall] != mujoco.mjtGeom.mjGEOM_BOX
        ):
            raise ModelError("geom 'wall' must be an axis-aligned box whose surface faces -y")
        wall_y = float(mj.geom_pos[wall, 1] - mj.geom_size[wall, 1])
    return StandingSpec(floor_z=floor_z, wall_y=wall_y, palm_x=WALL_PALM_X if wall_y is not None else None)


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.array(array, dtype=float)
    array.setflags(write=False)
    return array


def load_robot(scene: str = "floor") -> RobotModel:
    """Load the COMAN+-like robot in a scene and solve its standing posture (cached per scene file).

    Args:
        scene: "floor", "wall", or a path to an MJCF file whose first worldbody child is the robot.

    Raises:
        ModelError: For an unknown scene or an inconsistent model.
    """
    scene_name, path = _resolve_scene(scene)
    try:
        mj = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise ModelError(f"cannot compile '{path}': {exc}") from exc
    model = build_pin_model(mj)
    joint_names, torque_limits = _actuated_joints(mj)
    hinge_ids = [mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, n) for n in joint_names]
    frame_ids = {
        frame.name: fid for fid, frame in enumerate(model.frames) if frame.type == pin.FrameType.OP_FRAME
    }
    key = str(path)
    if key not in _STANDING_CACHE:
        _STANDING_CACHE[key] = solve_standing(model, frame_ids, _standing_spec(mj))
    standing_q = _STANDING_CACHE[key]
    robot_bodies = mj.body_rootid == mj.body_rootid[1]
    return RobotModel(
        name=ROBOT_NAME,
        scene=scene_name,
        mj_model=mj,
        pin_model=model,
        joint_names=joint_names,
        torque_limits=_readonly(torque_limits),
        joint_lower=_readonly(mj.jnt_range[hinge_ids, 0]),
        joint_upper=_readonly(mj.jnt_range[hinge_ids, 1]),
        mass=float(mj.body_mass[robot_bodies].sum()),
        nq=model.nq,
        nv=model.nv,
        k=len(joint_names),
        frame_ids=MappingProxyType(frame_ids),
        standing_q=_readonly(standing_q),
        standing_qpos=_readonly(qpos_from_pin(standing_q)),
    )

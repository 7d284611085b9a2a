"""MuJoCo simulation of the robot behind a small interface: ``reset``, ``state``, ``apply``, ``step``.

The controller only sees Pinocchio-convention states (``SimState``) and hands back joint torques, so the
same loop can later drive a real robot. Measured contact wrenches are aggregated per contact site from
MuJoCo's contacts, as the wrench the robot applies *on the environment* (the paper's F_c convention: a
pressing sole has f_z < 0 in its frame, whose z points into the foot).

Timing convention (MuJoCo's): after ``step()`` the state is the integrated one, while contacts and their
forces are those computed during that step, i.e. at the state the controller saw before it.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Sequence

import mujoco
import numpy as np

from controller.errors import ModelError
from controller.robot.model import RobotModel, q_pin_from_mj, qpos_from_pin, v_pin_from_mj


@dataclasses.dataclass(frozen=True)
class SimState:
    """One simulator sample in Pinocchio conventions.

    Attributes:
        t: Simulation time [s].
        q: Configuration (nq,): base position [m], base quaternion xyzw, joint angles [rad].
        v: Velocity (nv,): base linear [m/s] and angular [rad/s] velocity in the base frame, joint rates.
    """

    t: float
    q: np.ndarray
    v: np.ndarray


#: Initial penetration of soles (and palm) into floor (and wall) at reset [m]: below the ~8.5 µm steady state.
CONTACT_PRELOAD = 5e-6


class Sim:
    """MuJoCo stepping of one ``RobotModel`` scene.

    Args:
        robot: The robot and scene to simulate (its ``mj_model`` is copied, never modified).
        joint_damping: Viscous damping on every actuated joint [N·m·s/rad]; a modelling error the
            controller does not know about (the description lists 0.03–3.0; the default is 0).
    """

    def __init__(self, robot: RobotModel, joint_damping: float = 0.0) -> None:
        if joint_damping < 0.0:
            raise ModelError(f"joint_damping must be >= 0 N·m·s/rad, got {joint_damping}")
        self.robot = robot
        self._model: mujoco.MjModel = copy.copy(robot.mj_model)
        self._model.dof_damping[6:] = joint_damping
        self._data = mujoco.MjData(self._model)
        self._com_data = mujoco.MjData(self._model)  # scratch data for com(): keeps _data untouched
        self._ctrl_low = self._model.actuator_ctrlrange[:, 0].copy()  # [N·m] (k,)
        self._ctrl_high = self._model.actuator_ctrlrange[:, 1].copy()  # [N·m] (k,)
        self._root_body = int(self._model.jnt_bodyid[0])
        self._site_ids = {
            name: mujoco.mj_name2id(self._model, mujoco.mjtObj.mjOBJ_SITE, name) for name in robot.frame_ids
        }
        self._wrench_index: dict[tuple[str, ...], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        #: Sim times [s] of the steps at which MuJoCo found the state diverged and reset it (:meth:`step`).
        self.diverged_at: list[float] = []
        #: Calls of :meth:`reset` since the one of the constructor (a loop tells by it that the state jumped:
        #: the snapshots of before are void).
        self.resets = -1
        self._bad = 0  # MuJoCo's divergence warnings counted so far
        self._warnings = self._data.warning.number  # a live view of every warning's count
        self.reset()

    @property
    def model(self) -> mujoco.MjModel:
        """The simulated MuJoCo model (a copy of ``robot.mj_model`` with the chosen damping)."""
        return self._model

    @property
    def data(self) -> mujoco.MjData:
        """The MuJoCo data, e.g. for rendering (read it; change the state only through this class)."""
        return self._data

    @property
    def time(self) -> float:
        """Simulation time [s]."""
        return float(self._data.time)

    def reset(self, q: np.ndarray | None = None) -> None:
        """Reset to the standing posture (or ``q``, Pinocchio convention) at rest, zero torque, t = 0."""
        mujoco.mj_resetData(self._model, self._data)  # also zeroes MuJoCo's warning counters, qacc and
        self.diverged_at = []  # its warm start, the contacts and every force: nothing of before is left
        self.resets += 1
        self._bad = 0
        if q is None:
            self._data.qpos[:] = self.robot.standing_qpos
            # The IK puts soles and palm exactly on their surfaces (distance 0), where MuJoCo's contact
            # detection is a coin flip: start them engaged, pressed in by about the steady-state penetration.
            self._data.qpos[2] -= CONTACT_PRELOAD
            if self.robot.scene == "wall":
                self._data.qpos[1] += CONTACT_PRELOAD
        else:
            self._data.qpos[:] = qpos_from_pin(np.asarray(q))
        mujoco.mj_forward(self._model, self._data)

    def state(self) -> SimState:
        """The current state in Pinocchio conventions (fresh arrays)."""
        qpos = self._data.qpos
        return SimState(
            t=float(self._data.time), q=q_pin_from_mj(qpos), v=v_pin_from_mj(qpos, self._data.qvel)
        )

    def apply(self, tau: np.ndarray) -> None:
        """Set the joint torques (k,) [N·m] for the next steps, clipped to the actuator ranges."""
        ctrl = self._data.ctrl
        np.minimum(tau, self._ctrl_high, out=ctrl)  # np.clip costs ~3× more on 28 entries
        np.maximum(ctrl, self._ctrl_low, out=ctrl)

    def step(self) -> None:
        """Advance one timestep (``model.opt.timestep`` [s]).

        When the state blows up (NaN, Inf or huge qpos, qvel or qacc — a fallen robot under large torques),
        MuJoCo warns and silently resets its data to the model's qpos0, a posture the controller never
        asked for; the sim time of each such step is appended to :attr:`diverged_at`.
        """
        data = self._data
        t = data.time
        mujoco.mj_step(self._model, data)
        bad = int(self._warnings[_DIVERGENCE].sum())  # ~1.6 µs (a loop over the warnings: ~4.4)
        if bad != self._bad:
            self._bad = bad
            self.diverged_at.append(float(t))

    def com(self) -> np.ndarray:
        """World position of the robot's centre of mass at the current state [m] (3,)."""
        self._com_data.qpos[:] = self._data.qpos
        mujoco.mj_kinematics(self._model, self._com_data)
        mujoco.mj_comPos(self._model, self._com_data)
        return self._com_data.subtree_com[self._root_body].copy()

    def active_joint_limits(self) -> list[str]:
        """Names of the joints whose MuJoCo limit constraint acts after the last step (sorted): forces the
        controller, which does not model joint limits, does not plan for."""
        data, n = self._data, self._data.nefc
        limited = data.efc_type[:n] == mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT
        return sorted(mujoco.mj_id2name(self._model, mujoco.mjtObj.mjOBJ_JOINT, int(j))
                      for j in np.unique(data.efc_id[:n][limited]))  # fmt: skip

    def normal_forces(self, frames: Sequence[str]) -> np.ndarray:
        """The normal force f_z [N] (one per frame,) of :meth:`stacked_wrenches` — the robot on the
        environment along the site's z axis, so a pressing contact has f_z < 0 — in a few numpy calls.

        Raises:
            ModelError: For a frame that is not a site of the model; the message lists the sites.
        """
        sites, bodies, _ = self._index(frames)
        mujoco.mj_rnePostConstraint(self._model, self._data)
        force = self._data.cfrc_ext[bodies, 3:6]  # (s, 3) on the body, world axes
        z_axis = self._data.site_xmat[sites][:, 2::3]  # (s, 3): the third column of each site's rotation
        return -np.einsum("ij,ij->i", force, z_axis)

    def contact_wrenches(self, frames: Sequence[str]) -> dict[str, np.ndarray]:
        """:meth:`stacked_wrenches` per frame name: frame → its wrench (6,)."""
        stacked = self.stacked_wrenches(frames)
        return {name: stacked[6 * i : 6 * i + 6] for i, name in enumerate(frames)}

    def stacked_wrenches(self, frames: Sequence[str]) -> np.ndarray:
        """Measured wrenches (6 per frame,) = (f [N], m [N·m]) the robot applies on the environment at each
        contact site, stacked in the order of ``frames``.

        The external (contact) force MuJoCo's constraint solver put on the site's body — every contact of
        its geoms — from ``cfrc_ext`` (``mj_rnePostConstraint``: one C call, ~2 µs, where summing
        ``mj_contactForce`` per contact in Python cost ~120 µs a tick); expressed in the site's frame, moments
        about the site's origin, negated (the robot on the environment). After :meth:`step` it belongs to
        the state the step started from.

        Raises:
            ModelError: For a frame that is not a site of the model; the message lists the sites.
        """
        sites, bodies, roots = self._index(frames)
        model, data = self._model, self._data
        mujoco.mj_rnePostConstraint(model, data)
        ext = data.cfrc_ext[bodies].reshape(-1, 2, 3)  # (s, 2, 3): torque, force on the body, world axes,
        force = ext[:, 1]  # about the subtree CoM of the body's root
        on_body = np.empty((sites.size, 2, 3))
        on_body[:, 0] = force
        on_body[:, 1] = ext[:, 0] + _cross(data.subtree_com[roots] - data.site_xpos[sites], force)
        in_site = on_body @ data.site_xmat[sites].reshape(-1, 3, 3)  # (s, 2, 3): Rᵀ f, Rᵀ m
        in_site *= -1.0  # the environment pushes the body; we report the robot pushing the environment
        return in_site.reshape(-1)

    def _index(self, frames: Sequence[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Site ids, their bodies and those bodies' roots for ``frames`` (cached per tuple of names)."""
        key = tuple(frames)
        cached = self._wrench_index.get(key)
        if cached is None:
            unknown = [name for name in frames if name not in self._site_ids]
            if unknown:
                raise ModelError(
                    f"unknown contact frame '{unknown[0]}'; frames are: {', '.join(sorted(self._site_ids))}"
                )
            sites = np.array([self._site_ids[name] for name in frames], dtype=int)
            bodies = self._model.site_bodyid[sites]
            cached = self._wrench_index[key] = (sites, bodies, self._model.body_rootid[bodies])
        return cached


#: MuJoCo's warnings for a diverged state: NaN, Inf or huge qpos, qvel, qacc.
_DIVERGENCE = np.array(
    [mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC],
    dtype=np.intp,
)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a × b for (n, 3) arrays (np.cross and einsum cost ~10× more on these small arrays)."""
    out = np.empty_like(b)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out

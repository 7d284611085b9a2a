"""Standing posture of the humanoid: a small damped least-squares IK with two priorities on Pinocchio.

Priority 1 (solved exactly): both soles flat on the floor at ``(0, ±w, floor_z)`` with the foot axes aligned
with the world (w is the hip width: the ankles' lateral offset at the zero posture), the CoM horizontally at
the midpoint of the soles (shifted towards the wall by ``palm_push`` · ``palm_height`` / (m g) when the palm
presses a wall) and, for the wall scene, the left palm flat on the wall: its contact frame's z axis
(pointing into the hand) equal to world −y, its origin on the wall surface at ``palm_height``.
Priority 2 (least squares in the null space of priority 1): the bent-knee "home" posture of the robot
description and an upright trunk. Joints are kept ``joint_margin`` inside their ranges.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np
import pinocchio as pin

from controller.errors import ModelError

# Home posture of the description (comanplus.md), per joint name without the L/R prefix [rad].
# ShLat is ±0.1 (the description's ±0.007 lies inside our 0.05 rad limit margin).
HOME_POSTURE: Mapping[str, float] = {
    "HipSag": -0.363826,
    "KneePitch": 0.731245,
    "AnklePitch": -0.307420,
    "ShSag": 0.959931,
    "ShLat": 0.1,
    "Elbj": -1.919862,
    "Wrj1": -0.523599,
}
# Left arm with the palm flat on a wall beside the robot [rad]: upper arm a little back and well out, elbow
# bent about 100°, forearm forward, the forearm plate and last wrist joint turning the palm outwards; the
# right upper arm a little out. With the palm 0.35 m ahead of the ankles (model.py) every joint keeps
# ≥ 0.22 rad from its limits while the CoM travels ±150 mm (scenario #2) with the palm held — with the
# shoulders closer in, LShLat reached its limit at +140 mm, MuJoCo's limit pushed the palm off the wall and
# the robot fell (the controller, like the paper's, has no joint-limit constraint).
WALL_ARM_POSTURE: Mapping[str, float] = {
    "LShSag": 0.3,
    "LShLat": 0.9,
    "LShYaw": 0.5,
    "LElbj": -1.7,
    "LForearmPlate": 1.5,
    "LWrj1": 0.0,
    "LWrj2": 1.5,
    "RShLat": -0.3,
}
_SIGNED = ("ShLat",)  # mirrored joints: the right side takes the opposite sign


@dataclasses.dataclass(frozen=True)
class StandingSpec:
    """What the standing posture must satisfy.

    Attributes:
        floor_z: Floor height [m].
        wall_y: y of a wall surface facing −y on the robot's left [m]; None for no wall contact.
        palm_height: Height of the left palm centre on the wall above the floor [m].
        palm_x: Forward position of the left palm on the wall [m]; None leaves it to the posture.
        com_x: Forward offset of the CoM from the soles' midpoint [m] (0 for standing; other values to check
            how far the CoM can travel with the palm held, e.g. scenario #2's ±150 mm).
        palm_push: Force with which the palm is expected to press the wall [N]: the contact's |ε| = 30 N of
            the paper. The CoM is shifted towards the wall by palm_push · palm_height / (m g) so that the
            wall's push and gravity balance over the feet and both soles carry the same load (without the
            shift the left sole carried 176 N and the right 464 N, and the lighter foot's CoP saturated
            first as soon as the CoM moved).
        joint_margin: Distance kept from every joint limit [rad].
        trunk_weight: Weight of the upright-trunk residual against the joint posture residual (1 per joint).
        damping: λ of the damped least-squares steps [m, rad]; it slows, never biases, the solution.
    """

    floor_z: float = 0.0
    wall_y: float | None = None
    palm_height: float = 1.0
    palm_x: float | None = None
    palm_push: float = 30.0
    com_x: float = 0.0
    joint_margin: float = 0.05
    trunk_weight: float = 3.0
    damping: float = 1e-4


def reference_posture(model: pin.Model, spec: StandingSpec) -> np.ndarray:
    """The priority-2 target q (nq,): home posture (plus the wall arm pose), base upright at the origin."""
    q = pin.neutral(model)
    for jid in range(1, model.njoints):
        name = model.names[jid]
        if model.nqs[jid] != 1:
            continue
        side, base = name[0], name[1:]
        value = HOME_POSTURE.get(base, 0.0) if side in "LR" else 0.0
        if base in _SIGNED and side == "R":
            value = -value
        if spec.wall_y is not None:
            value = WALL_ARM_POSTURE.get(name, value)
        q[model.idx_qs[jid]] = value
    return q


def _frame_error(
    model: pin.Model, data: pin.Data, fid: int, target: pin.SE3
) -> tuple[np.ndarray, np.ndarray]:
    """6D pose error log6(target⁻¹ · M) (6,) and its Jacobian (6, nv), both in the frame's local axes."""
    error = target.actInv(data.oMf[fid])
    jac = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL)
    return pin.log6(error).vector, pin.Jlog6(error) @ jac


def _palm_on_wall(
    model: pin.Model, data: pin.Data, fid: int, spec: StandingSpec
) -> tuple[np.ndarray, np.ndarray]:
    """Palm rows: position (x,) y, z on the wall [m]; the frame's z axis minus world −y (3 rows, rank 2)."""
    assert spec.wall_y is not None
    frame = data.oMf[fid]
    jac = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)  # (6, nv)
    rows = slice(0 if spec.palm_x is not None else 1, 3)
    target = np.array([spec.palm_x or 0.0, spec.wall_y, spec.floor_z + spec.palm_height])
    normal = frame.rotation[:, 2]
    error = np.concatenate([(frame.translation - target)[rows], normal - (0.0, -1.0, 0.0)])
    # d(normal)/dt = ω × normal = −[normal]× ω
    jac_rows = np.vstack([jac[rows], -pin.skew(normal) @ jac[3:6]])
    return error, jac_rows


def _primary(
    model: pin.Model,
    data: pin.Data,
    q: np.ndarray,
    frames: Mapping[str, int],
    spec: StandingSpec,
    width: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Stacked priority-1 residual and Jacobian (kinematics of ``q`` must be up to date)."""
    errors, jacs = [], []
    for name, y in (("lsole", width), ("rsole", -width)):
        target = pin.SE3(np.eye(3), np.array([0.0, y, spec.floor_z]))
        error, jac = _frame_error(model, data, frames[name], target)
        errors.append(error)
        jacs.append(jac)
    com_jac = pin.jacobianCenterOfMass(model, data, q, False)  # (3, nv), also sets data.com[0]
    com_y = 0.0  # the soles' midpoint is the origin
    if spec.wall_y is not None:
        weight = pin.computeTotalMass(model) * 9.81
        com_y = spec.palm_push * spec.palm_height / weight  # [m] towards the wall
    errors.append(data.com[0][:2] - (spec.com_x, com_y))
    jacs.append(com_jac[:2])
    if spec.wall_y is not None:
        error, jac = _palm_on_wall(model, data, frames["lpalm"], spec)
        errors.append(error)
        jacs.append(jac)
    return np.concatenate(errors), np.vstack(jacs)


def _secondary(
    model: pin.Model, q: np.ndarray, q_ref: np.ndarray, spec: StandingSpec
) -> tuple[np.ndarray, np.ndarray]:
    """Priority-2 residual: trunk orientation log3(R) (3,) and joint deviations (k,), with the Jacobian."""
    x, y, z, w = q[3:7]
    rot = pin.Quaternion(w, x, y, z).toRotationMatrix()
    jac = np.zeros((3 + model.nv - 6, model.nv))
    jac[0:3, 3:6] = spec.trunk_weight * pin.Jlog3(rot)
    jac[3:, 6:] = np.eye(model.nv - 6)
    error = np.concatenate([spec.trunk_weight * pin.log3(rot), q[7:] - q_ref[7:]])
    return error, jac


def _damped_solve(jac: np.ndarray, rhs: np.ndarray, damping: float) -> np.ndarray:
    """Damped least-squares step Jᵀ (J Jᵀ + λ² I)⁻¹ r; zero exactly when Jᵀ r = 0 (any λ)."""
    gram = jac @ jac.T + damping**2 * np.eye(jac.shape[0])
    return jac.T @ np.linalg.solve(gram, rhs)


def _null_space_basis(jac: np.ndarray, rcond: float = 1e-10) -> np.ndarray:
    """Orthonormal basis (n, n − rank) of the null space of ``jac`` from its SVD."""
    _, singular, vt = np.linalg.svd(jac)
    rank = int(np.sum(singular > rcond * singular[0]))
    return vt[rank:].T


def _clamp_joints(model: pin.Model, q: np.ndarray, margin: float) -> None:
    low = model.lowerPositionLimit[7:] + margin
    high = model.upperPositionLimit[7:] - margin
    np.clip(q[7:], low, high, out=q[7:])


def hip_width(model: pin.Model, data: pin.Data, frames: Mapping[str, int]) -> float:
    """Lateral distance of the left sole from the base at the zero posture [m]."""
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    return float(data.oMf[frames["lsole"]].translation[1] - data.oMi[1].translation[1])


def solve_standing(
    model: pin.Model,
    frames: Mapping[str, int],
    spec: StandingSpec,
    max_iterations: int = 200,
    tolerance: float = 1e-11,
    step_tolerance: float = 1e-8,
) -> np.ndarray:
    """Solve the standing posture.

    Args:
        model: Pinocchio model with a free-flyer root and the frames lsole, rsole (and lpalm for a wall).
        frames: Frame ids by site name.
        spec: The constraints of the posture.
        max_iterations: Gauss–Newton iterations.
        tolerance: Priority-1 residual to reach [m, rad].
        step_tolerance: Largest last step [m, rad] at which the posture (priority 2) counts as converged;
            it stalls at a few 1e-9 in floating point, far below anything physical.

    Returns:
        The standing configuration q (nq,).

    Raises:
        ModelError: If a needed frame is missing or the IK does not converge.
    """
    needed = ["lsole", "rsole"] + (["lpalm"] if spec.wall_y is not None else [])
    missing = [name for name in needed if name not in frames]
    if missing:
        raise ModelError(f"standing posture needs frames {missing}; frames are: {', '.join(sorted(frames))}")
    data = model.createData()
    width = hip_width(model, data, frames)
    q_ref = reference_posture(model, spec)
    q = q_ref.copy()
    _clamp_joints(model, q, spec.joint_margin)
    pin.framesForwardKinematics(model, data, q)
    sole_mid = 0.5 * (data.oMf[frames["lsole"]].translation + data.oMf[frames["rsole"]].translation)
    q[0:3] -= sole_mid - (0.0, 0.0, spec.floor_z)
    step_norm = np.inf
    for _ in range(max_iterations):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        error, jac = _primary(model, data, q, frames, spec, width)
        if np.abs(error).max() < tolerance and step_norm < step_tolerance:
            return q
        step = _damped_solve(jac, -error, spec.damping)
        null_basis = _null_space_basis(jac)  # (nv, nv − rank): priority 2 moves only along these
        error2, jac2 = _secondary(model, q, q_ref, spec)
        step += null_basis @ _damped_solve(jac2 @ null_basis, -error2 - jac2 @ step, spec.damping)
        step *= min(1.0, 0.3 / max(np.abs(step).max(), 1e-300))  # at most 0.3 rad / m per iteration
        q = pin.integrate(model, q, step)
        _clamp_joints(model, q, spec.joint_margin)
        step_norm = float(np.abs(step).max())
    raise ModelError(
        f"standing posture did not converge in {max_iterations} iterations: "
        f"residual {np.abs(error).max():.2e}"
    )

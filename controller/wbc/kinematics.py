"""Per-thread kinematic state: one Pinocchio ``Data`` per thread, computed once per tick (style habit 2).

Two levels are computed on demand:

* :meth:`Kinematics.update_motion` (RT thread, every tick): frame placements, velocities and the drift
  accelerations at q̈ = 0 (J̇ q̇), the CoM with its velocity and drift, and h = b + g (eq. 1).
* :meth:`Kinematics.update_dynamics` (non-RT thread): the inverse joint-space inertia A⁻¹, all joint
  Jacobians and the CoM Jacobian, from which task and contact Jacobians are read;
  :meth:`Kinematics.update_joint_space` gives A instead of A⁻¹ (the joint-space baselines, RT thread).

Frames: task Jacobians are LOCAL_WORLD_ALIGNED (linear rows = world velocity of the frame origin, angular
rows = world angular velocity), so their drift is the *classical* acceleration (design.md §3). Contact
Jacobians are LOCAL (the wrench is then expressed in the contact frame, where the rows of eq. 15 live),
and their drift is the spatial acceleration in the contact frame, the derivative of the body twist.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

Array = NDArray[np.float64]

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
LOCAL = pin.ReferenceFrame.LOCAL


class Kinematics:
    """Kinematic and dynamic quantities of one robot state, on a ``pin.Data`` owned by one thread."""

    def __init__(self, model: pin.Model) -> None:
        self.model = model
        self.data = model.createData()
        self.q: Array = pin.neutral(model)
        self.v: Array = np.zeros(model.nv)
        self.h: Array = np.zeros(model.nv)  # b + g [N, N·m] (n,)
        self._a0 = np.zeros(model.nv)

    # ---- RT level -------------------------------------------------------------------------------
    def update_motion(self, q: Array, v: Array) -> None:
        """Compute h = b + g, placements, velocities and drift accelerations (q̈ = 0) at (q, v)."""
        self.q, self.v = q, v
        model, data = self.model, self.data
        self.h = pin.nonLinearEffects(model, data, q, v).copy()
        # RNEA leaves data.a biased by gravity: recompute the kinematics with q̈ = 0 afterwards.
        pin.centerOfMass(model, data, q, v, self._a0, False)
        pin.updateFramePlacements(model, data)

    def com(self) -> Array:
        """CoM position in world [m] (3,)."""
        return self.data.com[0]

    def com_velocity(self) -> Array:
        """CoM velocity in world [m/s] (3,)."""
        return self.data.vcom[0]

    def com_drift(self) -> Array:
        """J̇_com q̇: CoM acceleration at q̈ = 0 [m/s²] (3,)."""
        return self.data.acom[0]

    def placement(self, frame_id: int) -> pin.SE3:
        """World placement of a frame."""
        return self.data.oMf[frame_id]

    def frame_motion(self, frame_id: int) -> tuple[Array, Array]:
        """A frame's [linear; angular] velocity in world-aligned axes [m/s, rad/s] (6,) and its classical
        acceleration at q̈ = 0, J̇ q̇ of the LWA Jacobian (6,). ``TaskStack`` reads it once per frame and tick,
        for all the parts on that frame."""
        model, data = self.model, self.data
        return (
            pin.getFrameVelocity(model, data, frame_id, LWA).vector,
            pin.getFrameClassicalAcceleration(model, data, frame_id, LWA).vector,
        )

    def contact_drift(self, frame_id: int) -> Array:
        """Spatial acceleration at q̈ = 0 in the contact frame: J̇_c q̇ of the LOCAL Jacobian (6,)."""
        return pin.getFrameAcceleration(self.model, self.data, frame_id, LOCAL).vector

    # ---- non-RT level ---------------------------------------------------------------------------
    def update_dynamics(self, q: Array) -> Array:
        """Compute the joint Jacobians, CoM Jacobian and the inverse inertia A⁻¹ (n × n, returned) at q.

        A⁻¹ comes from Pinocchio's ``computeMinverse`` (an ABA-like O(n) recursion, 18 µs here), not from
        factoring A (45 µs with LAPACK's Cholesky on the 34 × 34 matrix); Pinocchio fills its upper triangle.
        """
        a_inv = _symmetric_from_upper(pin.computeMinverse(self.model, self.data, q))
        self._update_jacobians(q)
        return a_inv

    def update_joint_space(self, q: Array) -> Array:
        """Compute the joint Jacobians, the CoM Jacobian and the joint-space inertia A (n × n, returned) at q.

        The joint-space baselines (``controller/baselines``) need A itself, not A⁻¹: Pinocchio's CRBA, which
        fills the upper triangle.
        """
        a = _symmetric_from_upper(pin.crba(self.model, self.data, q))
        self._update_jacobians(q)
        return a

    def update_kinematics(self, q: Array) -> None:
        """Frame placements, joint Jacobians, the CoM and its Jacobian at q, without the dynamics (the
        commanded targets' reach check, ``reach.py``)."""
        self.q = q
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        pin.jacobianCenterOfMass(model, data, q, False)

    def _update_jacobians(self, q: Array) -> None:
        """Joint Jacobians, frame placements and the CoM Jacobian at q (after a dynamics recursion at q)."""
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        pin.jacobianCenterOfMass(model, data, False)

    def com_jacobian(self) -> Array:
        """CoM Jacobian (3 × n) after :meth:`update_dynamics`."""
        return self.data.Jcom

    def frame_jacobian(self, frame_id: int) -> Array:
        """LOCAL_WORLD_ALIGNED frame Jacobian (6 × n) after :meth:`update_dynamics`."""
        return pin.getFrameJacobian(self.model, self.data, frame_id, LWA)

    def contact_jacobian(self, frame_id: int) -> Array:
        """LOCAL contact Jacobian (6 × n) after :meth:`update_dynamics`."""
        return pin.getFrameJacobian(self.model, self.data, frame_id, LOCAL)


_UPPER: dict[int, NDArray[np.bool_]] = {}


def _symmetric_from_upper(m: Array) -> Array:
    """The symmetric matrix whose upper triangle Pinocchio filled (CRBA, computeMinverse).

    One ``np.where`` on a cached mask: 3 µs on the 34 × 34 A⁻¹, against 22 µs for ``triu(m) + triu(m, 1).T``.
    """
    n = m.shape[0]
    upper = _UPPER.get(n)
    if upper is None:
        upper = _UPPER[n] = np.triu(np.ones((n, n), dtype=bool))
    return np.where(upper, m, m.T)

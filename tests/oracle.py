"""Independent references for the controller tests (design.md §4): the KKT solve of eq. 1.

    [ A    J_cᵀ ] [ q̈  ]   [ SᵀΓ − h  ]
    [ J_c  0    ] [ F_c ] = [ −J̇_c q̇  ]

computed directly from Pinocchio's A, h and the contact Jacobians — none of the controller's
operational-space algebra is used here.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

LOCAL = pin.ReferenceFrame.LOCAL
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class KktOracle:
    """Constrained forward dynamics at (q, q̇) with rigid stationary contacts at the given frames."""

    def __init__(self, model: pin.Model, q: np.ndarray, v: np.ndarray, contact_frames: Sequence[int]) -> None:
        self.model, self.data = model, model.createData()
        self.q, self.v = q, v
        d = self.data
        self.a = pin.crba(model, d, q)
        self.a = np.triu(self.a) + np.triu(self.a, 1).T
        self.h = pin.nonLinearEffects(model, d, q, v).copy()
        pin.computeJointJacobians(model, d, q)
        pin.forwardKinematics(model, d, q, v, np.zeros(model.nv))
        pin.updateFramePlacements(model, d)
        self.jc = (
            np.vstack([pin.getFrameJacobian(model, d, f, LOCAL) for f in contact_frames])
            if contact_frames
            else np.zeros((0, model.nv))
        )
        self.jc_dot_v = (
            np.concatenate([pin.getFrameAcceleration(model, d, f, LOCAL).vector for f in contact_frames])
            if contact_frames
            else np.zeros(0)
        )
        nc = self.jc.shape[0]
        self.kkt = np.block([[self.a, self.jc.T], [self.jc, np.zeros((nc, nc))]])

    def solve(self, torque: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q̈, F_c) for joint torques Γ (k,)."""
        nv = self.model.nv
        rhs = np.concatenate([np.concatenate([np.zeros(6), torque]) - self.h, -self.jc_dot_v])
        sol = np.linalg.solve(self.kkt, rhs)
        return sol[:nv], sol[nv:]

    def frame_acceleration(self, frame_id: int, qdd: np.ndarray) -> np.ndarray:
        """Classical LWA acceleration [linear; angular] of a frame for q̈ (6,)."""
        d = self.model.createData()
        pin.forwardKinematics(self.model, d, self.q, self.v, qdd)
        pin.updateFramePlacements(self.model, d)
        return pin.getFrameClassicalAcceleration(self.model, d, frame_id, LWA).vector

    def com_acceleration(self, qdd: np.ndarray) -> np.ndarray:
        """CoM acceleration for q̈ (3,)."""
        d = self.model.createData()
        pin.centerOfMass(self.model, d, self.q, self.v, qdd)
        return d.acom[0].copy()

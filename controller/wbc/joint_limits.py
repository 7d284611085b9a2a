"""Joint position limits as bounds on the joint accelerations of the QP (not in the paper).

The paper's QP bounds torques and contact wrenches (eq. 15) but not joint positions, and MuJoCo's joints
are limited: a joint that reaches its range's end gets a constraint force the controller did not plan for,
and the contacts pay for it (docs/contacts.md, hypothesis 6: the palm of scenario #2 and the falls of the
soak). The joint accelerations are affine in ρ through the snapshot,

    q̈ = Φ (Sᵀ Γ − h) − J̄_c J̇_c q̇      (eq. 1 with the contact constraint J_c q̈ + J̇_c q̇ = 0)
    S q̈ = W T ρ + (W γ₀ − S Φ h − S J̄_c J̇_c q̇),   W = S Φ Sᵀ,

so the limits enter as rows q̈_min ≤ S q̈(ρ) ≤ q̈_max with a damper towards each end of the range,

    q̈_max = k_p (q_max − m − q) − k_v q̇,   q̈_min = k_p (q_min + m − q) − k_v q̇,

the same critically damped PD law the tasks use: far from an end (k_p × distance) the row is loose, at the
margin m it stops the joint, and a joint driven towards its end approaches q_max − m without passing it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from controller.errors import WbcError

Array = NDArray[np.float64]


@dataclass(frozen=True)
class JointLimits:
    """The range of each actuated joint and the damper that keeps it there.

    Attributes:
        lower, upper: q_min, q_max (k,) [rad].
        kp: k_p [1/s²] of the damper.
        kv: k_v [1/s] of the damper.
        margin: m [rad]: how far inside its range a joint is stopped.
    """

    lower: Array
    upper: Array
    kp: float
    kv: float
    margin: float

    def __post_init__(self) -> None:
        if self.lower.shape != self.upper.shape or self.lower.ndim != 1:
            raise WbcError(
                f"joint limits: lower {self.lower.shape} and upper {self.upper.shape} must be (k,)"
            )
        if not (self.kp > 0 and self.kv >= 0 and self.margin >= 0):
            raise WbcError(
                f"joint limits: need kp > 0, kv ≥ 0, margin ≥ 0; got {self.kp}, {self.kv}, {self.margin}"
            )
        narrow = np.flatnonzero(self.upper - self.lower <= 2.0 * self.margin)
        if narrow.size:
            raise WbcError(
                f"joint limits: the ranges of joints {narrow.tolist()} are not wider than twice the margin "
                f"{self.margin} rad"
            )

    def acceleration_bounds(self, q: Array, v: Array) -> tuple[Array, Array]:
        """(q̈_min, q̈_max) (k,) [rad/s²] at the actuated joints' positions q [rad] and velocities v [rad/s]."""
        damping = self.kv * v
        upper = self.kp * (self.upper - self.margin - q) - damping
        lower = self.kp * (self.lower + self.margin - q) - damping
        return lower, upper

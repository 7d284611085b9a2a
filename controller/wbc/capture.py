"""Capture-point limits on the CoM task reference: state-dependent bounds on ẍ_com^opt.

The paper's QP accepts limits on the task references (the text after eq. 15); a constant bound cannot stop
a CoM whose target lies beyond the support (scenario #2 asks for ±150 mm against ±75 mm CoP bounds):
the one-tick QP keeps accelerating it until its CoP saturates with the CoM already past the support,
and then nothing can brake it. These bounds are the viability condition of the linear inverted pendulum
(LIPM) written as task-reference limits, so the QP amends the CoM task *before* that happens:

    ω = √(g / h),   ξ = c + ċ / ω            capture point of the CoM c (x, y), h = c_z − z_support
    ξ̇ = ċ + c̈ / ω  ≤  γ (ξ_max − ξ)          keeps ξ ≤ ξ_max (an exponential barrier, rate γ [1/s])
    ⇔  c̈ ≤ ω (γ (ξ_max − ξ) − ċ),   and likewise c̈ ≥ ω (γ (ξ_min − ξ) − ċ)

and, since c̈ = ω² (c − p) for a CoP p, never more than a CoP inside the box can give:

    ω² (c − p_max) ≤ c̈ ≤ ω² (c − p_min)

with [ξ_min, ξ_max] = [p_min, p_max] the axis-aligned box of the feet's CoP rectangles in the world, shrunk by
a margin. Without the second pair the QP buys the CoM acceleration the CoP cannot give with angular momentum
(at H_com = 10⁷ against 10³ it amends the trunk), which runs out: scenario #2 then falls when its command
reverses. A ξ inside the box can always be brought to rest over the support; the bounds never cross (where
the barrier and the CoP's reach disagree, with ξ already outside after a push, the reach wins: the hardest
brake). Off (``capture_gain = 0``) by default; scenario #2 turns it on (``[controller] capture_gain``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from controller.errors import WbcError
from controller.wbc.contacts import PlaneContact
from controller.wbc.kinematics import Kinematics

Array = NDArray[np.float64]

GRAVITY = 9.81  # [m/s²]
#: A contact counts as a support (a sole on the ground) when its normal is within this of vertical [rad].
SUPPORT_TILT = math.radians(10.0)


@dataclass(frozen=True)
class CaptureRegion:
    """Where the capture point may be, and how fast it may approach the boundary.

    Attributes:
        lower, upper: ξ_min, ξ_max = p_min, p_max (x, y) in the world [m]: the CoP box shrunk by the margin.
        support_z: height of the support plane [m].
        gain: γ [1/s].
    """

    lower: Array
    upper: Array
    support_z: float
    gain: float

    def bounds(self, com: Array, com_velocity: Array) -> tuple[Array, Array]:
        """(lower, upper) bounds on c̈ (x, y) [m/s²] at the CoM position (3,) [m] and velocity (3,) [m/s]."""
        height = max(float(com[2]) - self.support_z, 1e-3)
        omega = math.sqrt(GRAVITY / height)
        velocity = com_velocity[:2]
        xi = com[:2] + velocity / omega
        upper = omega * (self.gain * (self.upper - xi) - velocity)
        lower = omega * (self.gain * (self.lower - xi) - velocity)
        reach_lower = omega * omega * (com[:2] - self.upper)
        reach_upper = omega * omega * (com[:2] - self.lower)
        upper = np.maximum(np.minimum(upper, reach_upper), reach_lower)
        lower = np.minimum(np.maximum(lower, reach_lower), reach_upper)
        return lower, upper


def support_region(
    kin: Kinematics, contacts: Sequence[PlaneContact], margin: float, gain: float = 0.0
) -> CaptureRegion:
    """The box of the supporting contacts' CoP rectangles at the state of ``kin`` (after a kinematics update),
    shrunk by ``margin`` [m]; ``gain`` γ [1/s] is only needed for :meth:`CaptureRegion.bounds`.

    Raises:
        WbcError: If no contact is a support (normal within 10° of vertical), or the margin empties the box.
    """
    corners: list[Array] = []
    heights: list[float] = []
    for contact in contacts:
        placement = kin.placement(contact.frame_id)
        rotation = np.asarray(placement.rotation)
        if rotation[2, 2] < math.cos(SUPPORT_TILT):
            continue
        for x in contact.cop_x:
            for y in contact.cop_y:
                corners.append(np.asarray(placement.translation) + rotation @ np.array([x, y, 0.0]))
        heights.append(float(placement.translation[2]))
    if not corners:
        names = ", ".join(c.name for c in contacts) or "none"
        raise WbcError(f"capture-point limits need a contact on the ground (a sole); contacts: {names}")
    points = np.array(corners)[:, :2]
    box_lower, box_upper = points.min(axis=0), points.max(axis=0)
    lower, upper = box_lower + margin, box_upper - margin
    if (lower >= upper).any():
        raise WbcError(
            f"capture margin {margin:g} m leaves no support region "
            f"(box x {box_lower[0]:g}…{box_upper[0]:g} m, y {box_lower[1]:g}…{box_upper[1]:g} m)"
        )
    return CaptureRegion(lower, upper, max(heights), gain)

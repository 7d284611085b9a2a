"""Building blocks of a task: the CoM, a frame's position, a frame's orientation, the joint posture.

A task (``task.py``) is a stack of parts with a row selection (axis mask). Each part gives, from a
:class:`~controller.wbc.kinematics.Kinematics` state, its value x, its motion block (ẋ = J q̇ and J̇ q̇, from
which ``TaskStack`` takes the part's rows), Jacobian J and the error x_d − x (the SO(3) log for
orientations, design.md §3).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Hashable

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from controller.wbc.kinematics import Kinematics

Array = NDArray[np.float64]


class Part(ABC):
    """One block of rows of a task, ``dim`` rows wide (3 for points and orientations, k for posture).

    ẋ and J̇ q̇ come from a *motion block* (:meth:`motion`) that parts with the same :attr:`motion_key`
    share — a frame's 6-vectors [linear; angular] serve both its position and its orientation part — so the
    RT tick reads each block once (``TaskStack``); this part's rows start at :attr:`motion_row` in it.
    """

    dim: int
    #: True for parts whose value is a rotation matrix (error via log₃).
    rotational: bool = False
    #: Size of the motion block [-] and this part's first row in it.
    motion_size: int
    motion_row: int = 0

    @property
    @abstractmethod
    def motion_key(self) -> Hashable:
        """Identifies the motion block (equal keys: the same block)."""

    @abstractmethod
    def motion(self, kin: Kinematics) -> tuple[Array, Array]:
        """The motion block at the state of ``kin``: (ẋ, J̇ q̇), ``motion_size`` rows each."""

    @abstractmethod
    def value(self, kin: Kinematics) -> Array:
        """Current value: position (3,) [m], rotation (3 × 3) or joint angles (k,) [rad]."""

    @abstractmethod
    def jacobian(self, kin: Kinematics) -> Array:
        """J (dim × n), after :meth:`Kinematics.update_dynamics`."""

    def error(self, desired: Array, actual: Array) -> Array:
        """x_d − x (dim,)."""
        return desired - actual


class ComPart(Part):
    """Centre of mass position in world [m]."""

    dim = 3
    motion_size = 3
    motion_key = "com"

    def motion(self, kin: Kinematics) -> tuple[Array, Array]:
        return kin.com_velocity(), kin.com_drift()

    def value(self, kin: Kinematics) -> Array:
        return kin.com().copy()

    def jacobian(self, kin: Kinematics) -> Array:
        return kin.com_jacobian()


class _FramePart(Part):
    """A part of a frame's motion: rows ``motion_row`` … + 3 of its LWA [linear; angular] 6-vectors."""

    dim = 3
    motion_size = 6

    def __init__(self, frame_id: int) -> None:
        self.frame_id = frame_id

    @property
    def motion_key(self) -> Hashable:
        return ("frame", self.frame_id)

    def motion(self, kin: Kinematics) -> tuple[Array, Array]:
        return kin.frame_motion(self.frame_id)

    def jacobian(self, kin: Kinematics) -> Array:
        row = self.motion_row
        return kin.frame_jacobian(self.frame_id)[row : row + 3]


class FramePositionPart(_FramePart):
    """Position of a frame origin in world [m]."""

    def value(self, kin: Kinematics) -> Array:
        return kin.placement(self.frame_id).translation.copy()


class FrameOrientationPart(_FramePart):
    """Orientation of a frame; rows are world roll/pitch/yaw rates (angular velocity in world axes)."""

    rotational = True
    motion_row = 3

    def value(self, kin: Kinematics) -> Array:
        return kin.placement(self.frame_id).rotation.copy()

    def error(self, desired: Array, actual: Array) -> Array:
        """log₃(R_d Rᵀ): the world-frame rotation vector taking R to R_d [rad] (3,)."""
        return pin.log3(desired @ actual.T)


class PosturePart(Part):
    """Actuated joint angles [rad] (k,): J = S = [0 I], J̇ q̇ = 0."""

    motion_key = "posture"

    def __init__(self, nv: int) -> None:
        self.nv = nv
        self.dim = self.motion_size = nv - 6
        self._jacobian = np.hstack([np.zeros((self.dim, 6)), np.eye(self.dim)])
        self._zero = np.zeros(self.dim)

    def motion(self, kin: Kinematics) -> tuple[Array, Array]:
        return kin.v[6:], self._zero

    def value(self, kin: Kinematics) -> Array:
        return kin.q[7:].copy()

    def jacobian(self, kin: Kinematics) -> Array:
        return self._jacobian

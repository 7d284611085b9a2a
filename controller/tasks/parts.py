"""Building blocks of a task: the CoM, a frame's position, a frame's orientation, the joint posture.

A task (``task.py``) is a stack of parts with a row selection (axis mask). Each part gives, from a
:class:`~controller.kinematics.Kinematics` state, its value x, velocity ẋ = J q̇, drift J̇ q̇, Jacobian J
and the error x_d − x (the SO(3) log for orientations, design.md §3).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from controller.kinematics import Kinematics

Array = NDArray[np.float64]


class Part(ABC):
    """One block of rows of a task, ``dim`` rows wide (3 for points and orientations, k for posture)."""

    dim: int
    #: True for parts whose value is a rotation matrix (error via log₃).
    rotational: bool = False

    @abstractmethod
    def value(self, kin: Kinematics) -> Array:
        """Current value: position (3,) [m], rotation (3 × 3) or joint angles (k,) [rad]."""

    @abstractmethod
    def velocity(self, kin: Kinematics) -> Array:
        """ẋ = J q̇ (dim,)."""

    @abstractmethod
    def drift(self, kin: Kinematics) -> Array:
        """J̇ q̇ (dim,)."""

    @abstractmethod
    def jacobian(self, kin: Kinematics) -> Array:
        """J (dim × n), after :meth:`Kinematics.update_dynamics`."""

    def error(self, desired: Array, actual: Array) -> Array:
        """x_d − x (dim,)."""
        return desired - actual


class ComPart(Part):
    """Centre of mass position in world [m]."""

    dim = 3

    def value(self, kin: Kinematics) -> Array:
        return kin.com().copy()

    def velocity(self, kin: Kinematics) -> Array:
        return kin.com_velocity()

    def drift(self, kin: Kinematics) -> Array:
        return kin.com_drift()

    def jacobian(self, kin: Kinematics) -> Array:
        return kin.com_jacobian()


class FramePositionPart(Part):
    """Position of a frame origin in world [m]."""

    dim = 3

    def __init__(self, frame_id: int) -> None:
        self.frame_id = frame_id

    def value(self, kin: Kinematics) -> Array:
        return kin.placement(self.frame_id).translation.copy()

    def velocity(self, kin: Kinematics) -> Array:
        return kin.frame_velocity(self.frame_id)[:3]

    def drift(self, kin: Kinematics) -> Array:
        return kin.frame_drift(self.frame_id)[:3]

    def jacobian(self, kin: Kinematics) -> Array:
        return kin.frame_jacobian(self.frame_id)[:3]


class FrameOrientationPart(Part):
    """Orientation of a frame; rows are world roll/pitch/yaw rates (angular velocity in world axes)."""

    dim = 3
    rotational = True

    def __init__(self, frame_id: int) -> None:
        self.frame_id = frame_id

    def value(self, kin: Kinematics) -> Array:
        return kin.placement(self.frame_id).rotation.copy()

    def velocity(self, kin: Kinematics) -> Array:
        return kin.frame_velocity(self.frame_id)[3:]

    def drift(self, kin: Kinematics) -> Array:
        return kin.frame_drift(self.frame_id)[3:]

    def jacobian(self, kin: Kinematics) -> Array:
        return kin.frame_jacobian(self.frame_id)[3:]

    def error(self, desired: Array, actual: Array) -> Array:
        """log₃(R_d Rᵀ): the world-frame rotation vector taking R to R_d [rad] (3,)."""
        return pin.log3(desired @ actual.T)


class PosturePart(Part):
    """Actuated joint angles [rad] (k,): J = S = [0 I], J̇ q̇ = 0."""

    def __init__(self, nv: int) -> None:
        self.nv = nv
        self.dim = nv - 6
        self._jacobian = np.hstack([np.zeros((self.dim, 6)), np.eye(self.dim)])
        self._zero = np.zeros(self.dim)

    def value(self, kin: Kinematics) -> Array:
        return kin.q[7:].copy()

    def velocity(self, kin: Kinematics) -> Array:
        return kin.v[6:]

    def drift(self, kin: Kinematics) -> Array:
        return self._zero

    def jacobian(self, kin: Kinematics) -> Array:
        return self._jacobian

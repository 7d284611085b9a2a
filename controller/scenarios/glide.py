"""A commanded target reached through a C² quintic, so that x_d, ẋ_d and ẍ_d never jump.

A target command (Zenoh ``cmd/target``) moves a task's *base* target. Stepping x_d would put a step into
the PD reference ẍ* = ẍ_d + k_p(x_d − x) + k_v(ẋ_d − ẋ) (section IV); instead the base glides from its
current desired state (x₀, ẋ₀, ẍ₀) — which may itself be mid-glide — to the goal x₁ at rest, along the
unique quintic with those six boundary conditions:

    x(τ) = x₀ + ẋ₀τ + ½ẍ₀τ² + c₃τ³ + c₄τ⁴ + c₅τ⁵,  τ ∈ [0, T],  x(T) = x₁, ẋ(T) = ẍ(T) = 0.

Orientation rows glide in world rotation vectors δ about the start orientation: R_d(τ) = exp(δ(τ)) R₀ with
δ: 0 → log(R₁R₀ᵀ), ẋ₀ the world angular velocity (the convention of ``targets.py``). The duration T grows
with the distance so that the peak speed (1.875·Δ/T) and the peak acceleration ((10/√3)·Δ/T²) of a
rest-to-rest glide stay below :data:`MAX_SPEED_M_S`, :data:`MAX_ACCEL_M_S2` (positions) and
:data:`MAX_RATE_RAD_S`, :data:`MAX_ANGULAR_ACCEL_RAD_S2` (orientations), and is at least
:data:`MIN_DURATION_S`. The acceleration bound matters for the CoM: its ẍ_d moves the CoP by h·ẍ_d/g in the
LIPM, and on this robot by ~1.8× that (measured: 51 mm at 0.3 m/s² where the LIPM says 28 mm; a glide of
±41 mm rolled the feet onto their edges), so CoM tasks glide at :data:`MAX_COM_ACCEL_M_S2`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from controller.wbc.tasks import COM_KINDS, Task, TaskTarget

Array = NDArray[np.float64]

MIN_DURATION_S = 0.2  # [s] shortest glide
MAX_SPEED_M_S = 0.25  # [m/s] peak speed of a rest-to-rest position glide
MAX_RATE_RAD_S = 1.0  # [rad/s] peak angular rate of a rest-to-rest orientation glide
MAX_ACCEL_M_S2 = 0.3  # [m/s²] peak acceleration of a rest-to-rest position glide
MAX_COM_ACCEL_M_S2 = 0.1  # [m/s²] the same for the CoM rows of com and com_orientation tasks
#: Measured ratio of the CoP shift a CoM acceleration causes on this robot to the LIPM's h·c̈/g [-].
COP_SHIFT_FACTOR = 2.0
MAX_ANGULAR_ACCEL_RAD_S2 = 2.0  # [rad/s²] peak angular acceleration of a rest-to-rest orientation glide
_PEAK = 1.875  # peak of ds/dτ of the rest-to-rest quintic 10τ³ − 15τ⁴ + 6τ⁵
_PEAK_ACCEL = 10.0 / math.sqrt(3.0)  # peak of |d²s/dτ²| of the same quintic


def quintic(x0: Array, v0: Array, a0: Array, x1: Array, duration: float) -> Array:
    """Coefficients c (6, n) of x(τ) = Σ c_j τʲ from (x₀, ẋ₀, ẍ₀) at τ = 0 to (x₁, 0, 0) at τ = T."""
    t = duration
    h = x1 - x0 - v0 * t - 0.5 * a0 * t * t  # what the cubic-and-up terms must add at T
    dv = -v0 - a0 * t  # ... to the velocity at T
    da = -a0  # ... to the acceleration at T
    c3 = (10.0 * h - 4.0 * dv * t + 0.5 * da * t * t) / t**3
    c4 = (-15.0 * h + 7.0 * dv * t - da * t * t) / t**4
    c5 = (6.0 * h - 3.0 * dv * t + 0.5 * da * t * t) / t**5
    return np.stack([x0, v0, 0.5 * a0, c3, c4, c5])


def evaluate(coefficients: Array, tau: float) -> tuple[Array, Array, Array]:
    """x, ẋ, ẍ (n,) of a quintic (6, n) at τ [s]."""
    c = coefficients
    x = c[0] + tau * (c[1] + tau * (c[2] + tau * (c[3] + tau * (c[4] + tau * c[5]))))
    v = c[1] + tau * (2 * c[2] + tau * (3 * c[3] + tau * (4 * c[4] + tau * 5 * c[5])))
    a = 2 * c[2] + tau * (6 * c[3] + tau * (12 * c[4] + tau * 20 * c[5]))
    return x, v, a


@dataclass(frozen=True)
class Glide:
    """One task's base target on its way to a goal (all parts, all full rows).

    Attributes:
        start_s: Time the glide started [s] (sim time).
        duration_s: T [s].
        origin: Part values at the start (positions (3,), rotations (3, 3), joints (k,)).
        goal: Part values at the end.
        coefficients: Quintic (6, full_dim) of the offsets from ``origin`` (rotation vectors for rotations).
    """

    start_s: float
    duration_s: float
    origin: tuple[Array, ...]
    goal: tuple[Array, ...]
    coefficients: Array

    def done(self, t: float) -> bool:
        """True once the goal is reached (at t ≥ start + T)."""
        return t >= self.start_s + self.duration_s

    def at(self, task: Task, t: float, force: Array | None) -> TaskTarget:
        """The base target at time t [s]."""
        x, v, a = evaluate(self.coefficients, min(max(t - self.start_s, 0.0), self.duration_s))
        values, row = [], 0
        for part, origin in zip(task.parts, self.origin, strict=True):
            delta = x[row : row + part.dim]
            row += part.dim
            values.append(pin.exp3(delta) @ origin if part.rotational else origin + delta)
        return TaskTarget(tuple(values), v, a, force)

    def final(self, force: Array | None) -> TaskTarget:
        """The goal at rest."""
        zeros = np.zeros(self.coefficients.shape[1])
        return TaskTarget(tuple(np.array(g, copy=True) for g in self.goal), zeros, zeros.copy(), force)


def start_glide(task: Task, current: TaskTarget, goal: Sequence[Array | None], t: float) -> Glide:
    """A glide of ``task`` from its current base target to ``goal`` (None keeps a part's current goal).

    Args:
        task: The task.
        current: Its base target now (values, full-row ẋ_d, ẍ_d), possibly mid-glide.
        goal: One entry per part: position (3,) [m], rotation (3, 3), joints (k,) [rad], or None.
        t: Now [s] (sim time).
    """
    offsets, duration = [], MIN_DURATION_S
    for part, value, target in zip(task.parts, current.values, goal, strict=True):
        end = value if target is None else target
        if part.rotational:
            delta = pin.log3(end @ value.T)  # world rotation vector from now to the goal [rad]
            speed, accel = MAX_RATE_RAD_S, MAX_ANGULAR_ACCEL_RAD_S2
        else:
            delta = end - value  # [m] or [rad]
            speed = MAX_SPEED_M_S
            com = part is task.parts[0] and task.kind in COM_KINDS
            accel = MAX_COM_ACCEL_M_S2 if com else MAX_ACCEL_M_S2
        distance = float(np.linalg.norm(delta))
        duration = max(duration, _PEAK * distance / speed, math.sqrt(_PEAK_ACCEL * distance / accel))
        offsets.append(delta)
    x1 = np.concatenate(offsets)
    coefficients = quintic(np.zeros_like(x1), current.velocity, current.acceleration, x1, duration)
    goals = tuple(
        np.array(value if target is None else target, dtype=float, copy=True)
        for value, target in zip(current.values, goal, strict=True)
    )
    origin = tuple(np.array(v, copy=True) for v in current.values)
    return Glide(t, duration, origin, goals, coefficients)

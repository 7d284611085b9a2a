"""Smooth (C²) task-offset profiles for the scenarios' scripted motions (paper section IV, Fig. 4).

The PD reference of section IV, ẍ* = ẍ_d + k_p(x_d − x) + k_v(ẋ_d − ẋ), needs a desired trajectory whose
velocity and acceleration are continuous (design.md §3): every profile here is built from quintic
"smoothstep" segments s(τ) = 10τ³ − 15τ⁴ + 6τ⁵, which start and end with zero velocity and zero acceleration,
so the joined profile is C² everywhere.

Shapes (A = ``motion.amplitude``, T = ``motion.duration``, t₀ = ``motion.start``):

- ``"updown"``: 0 → +A over a·T, +A → −A over (1 − 2a)·T, −A → 0 over a·T with a = 1/(2 + √2) ≈ 0.293
  (Fig. 4). This split minimises the peak acceleration of the three rest-to-rest quintics (the middle one
  travels 2A): 67.3·A/T² against 92.4·A/T² for T/4, T/2, T/4. For scenario #1 (A = 25 mm, T = 2 s, CoM
  0.915 m high) the reference's ZMP then stays within ~62 mm of the start instead of 77 mm — inside the
  feet's ±75 mm CoP bounds, as the paper designed scenario #1 ("without saturating inequality constraints").
- ``"ramp"``: 0 → +A over T, then holds +A. The paper says "cubic spline" for scenario #3; a cubic cannot have
  zero acceleration at both ends, so this uses the quintic (C²) instead.

Outside [t₀, t₀ + T] a profile is at rest: 0 before, its final value (0 or +A) after.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable

import numpy as np
import numpy.typing as npt

from controller.errors import WbcError
from controller.scenarios.spec import MOTION_SHAPES, MotionSpec

FloatArray = npt.NDArray[np.float64]

#: First knot of "updown" as a fraction of the duration: a = 1/(2 + √2) ≈ 0.293 gives the outer segments
#: (A in a·T) and the middle one (2A in (1 − 2a)·T) the same peak acceleration (10/√3)·A/(a·T)².
UPDOWN_KNOT = 1.0 / (2.0 + np.sqrt(2.0))

#: Knots of each shape as (fraction of the duration, value in units of the amplitude).
_KNOTS: dict[str, tuple[tuple[float, float], ...]] = {
    "updown": ((0.0, 0.0), (UPDOWN_KNOT, 1.0), (1.0 - UPDOWN_KNOT, -1.0), (1.0, 0.0)),
    "ramp": ((0.0, 0.0), (1.0, 1.0)),
}
assert set(_KNOTS) == set(MOTION_SHAPES)


def smoothstep5(tau: float) -> tuple[float, float, float]:
    """Quintic rest-to-rest blend s(τ) on τ ∈ [0, 1] and its first two derivatives.

    Args:
        tau: Normalised time τ, clipped to [0, 1] [-].

    Returns:
        (s, ds/dτ, d²s/dτ²) with s(0) = 0, s(1) = 1 and zero first and second derivatives at both ends.
    """
    u = min(max(tau, 0.0), 1.0)
    s = u**3 * (10.0 + u * (-15.0 + 6.0 * u))
    ds = 30.0 * u**2 * (1.0 - u) ** 2
    dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u)
    return s, ds, dds


def motion_offset(motion: MotionSpec, t: float) -> tuple[float, float, float]:
    """Offset of one scripted motion at time ``t``.

    Args:
        motion: The motion (shape, start [s], duration [s], amplitude [m, rad or N]).
        t: Time since the start of the scenario [s].

    Returns:
        (offset, velocity, acceleration) in the units of the amplitude: [m], [m/s], [m/s²] for a position row,
        [rad], [rad/s], [rad/s²] for an orientation row.

    Raises:
        WbcError: If ``motion.shape`` is not one of :data:`controller.scenarios.spec.MOTION_SHAPES`.
    """
    knots = _KNOTS.get(motion.shape)
    if knots is None:
        raise WbcError(f"unknown motion shape {motion.shape!r}; shapes are: {', '.join(MOTION_SHAPES)}")
    elapsed = t - motion.start  # [s]
    if elapsed <= 0.0:
        return knots[0][1] * motion.amplitude, 0.0, 0.0
    if elapsed >= motion.duration:
        return knots[-1][1] * motion.amplitude, 0.0, 0.0
    fraction = elapsed / motion.duration
    for (f0, y0), (f1, y1) in itertools.pairwise(knots):
        if fraction <= f1:
            span = (f1 - f0) * motion.duration  # [s] length of this segment
            rise = (y1 - y0) * motion.amplitude  # change of the offset over the segment
            s, ds, dds = smoothstep5((elapsed - f0 * motion.duration) / span)
            return y0 * motion.amplitude + rise * s, rise * ds / span, rise * dds / span**2
    raise AssertionError("unreachable: fraction < 1 lies in some segment")


def offsets_at(
    motions: Iterable[MotionSpec], task_name: str, dim: int, t: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Sum of the offsets of every motion of one task at time ``t``.

    Args:
        motions: All motions of a scenario (those of other tasks are skipped).
        task_name: The task whose offsets are wanted.
        dim: The task's dimension (number of selected rows); ``motion.axis`` indexes these rows.
        t: Time since the start of the scenario [s].

    Returns:
        (offset (dim,), velocity (dim,), acceleration (dim,)) to add to the task's held target x_d, ẋ_d, ẍ_d.

    Raises:
        WbcError: If a motion of this task addresses a row ≥ ``dim``.
    """
    pos = np.zeros(dim)
    vel = np.zeros(dim)
    acc = np.zeros(dim)
    for motion in motions:
        if motion.task != task_name:
            continue
        if not 0 <= motion.axis < dim:
            raise WbcError(
                f"motion on task {task_name!r} addresses row {motion.axis}; the task has {dim} rows"
            )
        x, v, a = motion_offset(motion, t)
        pos[motion.axis] += x
        vel[motion.axis] += v
        acc[motion.axis] += a
    return pos, vel, acc

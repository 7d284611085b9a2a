"""Plane contacts: the grasp map G (eq. 14) and the inequality rows of eq. 15.

Conventions (design.md §3): F_c is the wrench the robot applies on the environment (eq. 1 carries
+J_cᵀ F_c), expressed in the contact frame whose z axis points from the surface into the robot, with
moments about the frame origin. A pressing contact therefore has f_z < 0, hence "f_z < ε" with ε < 0.

Rows of eq. 15 for one contact, written as C F ≤ d on F = [f_x f_y f_z m_x m_y m_z]:

    f_z ≤ ε                                            normal force (unilateral, with margin ε)
    ±f_x + (μ/√2) f_z ≤ 0,  ±f_y + (μ/√2) f_z ≤ 0      friction pyramid inscribed in the cone
    ±m_z + μ f_z ≤ 0                                   yaw friction |m_z| ≤ μ |f_z|
    −m_y − x_min f_z ≤ 0,  m_y + x_max f_z ≤ 0         CoP x = −m_y / f_z ∈ [x_min, x_max]
    m_x − y_min f_z ≤ 0,  −m_x + y_max f_z ≤ 0         CoP y =  m_x / f_z ∈ [y_min, y_max]

(the CoP rows are multiplied through by f_z < 0, which flips the inequalities).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from controller.errors import WbcError

Array = NDArray[np.float64]


class ContactError(WbcError):
    """An invalid contact definition or margin."""


#: Names of the 11 rows of :meth:`PlaneContact.rows`, in order.
ROW_NAMES: tuple[str, ...] = (
    "fz",
    "fx+",
    "fx-",
    "fy+",
    "fy-",
    "mz+",
    "mz-",
    "cop_x_min",
    "cop_x_max",
    "cop_y_min",
    "cop_y_max",
)
ROWS_PER_CONTACT = len(ROW_NAMES)


@dataclass(frozen=True)
class PlaneContact:
    """A rigid plane contact at a frame of the robot.

    Attributes:
        name: e.g. ``"lfoot"``.
        frame: the robot frame (site) name, e.g. ``"lsole"``.
        frame_id: its Pinocchio frame id.
        mu: static friction coefficient μ_s [-].
        fz_max: ε [N] (< 0): the contact must press with at least |ε|.
        cop_x, cop_y: CoP bounds in the contact frame [m].
    """

    name: str
    frame: str
    frame_id: int
    mu: float
    fz_max: float
    cop_x: tuple[float, float]
    cop_y: tuple[float, float]

    def rows(self) -> tuple[Array, Array]:
        """(C (11 × 6), d (11,)) with C F ≤ d ⇔ eq. 15 for this contact."""
        mu, m2 = self.mu, self.mu / np.sqrt(2.0)
        (xmin, xmax), (ymin, ymax) = self.cop_x, self.cop_y
        c = np.array(
            [
                [0, 0, 1, 0, 0, 0],
                [1, 0, m2, 0, 0, 0],
                [-1, 0, m2, 0, 0, 0],
                [0, 1, m2, 0, 0, 0],
                [0, -1, m2, 0, 0, 0],
                [0, 0, mu, 0, 0, 1],
                [0, 0, mu, 0, 0, -1],
                [0, 0, -xmin, 0, -1, 0],
                [0, 0, xmax, 0, 1, 0],
                [0, 0, -ymin, 1, 0, 0],
                [0, 0, ymax, -1, 0, 0],
            ],
            dtype=float,
        )
        d = np.zeros(ROWS_PER_CONTACT)
        d[0] = self.fz_max
        return c, d

    def backed_off(self, cop_m: float, fz_n: float) -> PlaneContact:
        """The same contact with bounds tightened by a safety margin (not in the paper).

        The controller's predicted wrench sits exactly on an active bound; the wrench the robot then
        exerts differs by the model's errors (measured in MuJoCo: a sole's CoP 0.01 mm past ±75 mm, the
        palm's f_z 0.25 N above ε). A controller built on the backed-off contact keeps that much in hand.

        Args:
            cop_m: every CoP bound moves this far towards the frame origin [m], ≥ 0.
            fz_n: ε becomes ε − fz_n (press that much harder) [N], ≥ 0.

        Raises:
            ContactError: for a negative margin or one that would leave no CoP interval.
        """
        if cop_m < 0.0 or fz_n < 0.0:
            raise ContactError(
                f"contact {self.name!r}: back-off must be ≥ 0, got cop {cop_m} m and f_z {fz_n} N"
            )
        (xmin, xmax), (ymin, ymax) = self.cop_x, self.cop_y
        narrowest = min(xmax - xmin, ymax - ymin) / 2.0
        if cop_m >= narrowest:
            raise ContactError(
                f"contact {self.name!r}: a CoP back-off of {cop_m} m leaves no CoP region; "
                f"it must be < {narrowest:g} m (half its narrowest CoP interval)"
            )
        return replace(
            self,
            fz_max=self.fz_max - fz_n,
            cop_x=(xmin + cop_m, xmax - cop_m),
            cop_y=(ymin + cop_m, ymax - cop_m),
        )


def cop(wrenches: Array, out: Array | None = None) -> tuple[Array, Array]:
    """Centre of pressure (x, y) [m] of contact wrenches (..., 6) in their frame: (−m_y / f_z, m_x / f_z).

    NaN where the contact does not press (f_z ≥ −1e-6 N): a CoP is only defined under a pushing contact.
    ``out`` (..., 2), if given, receives (x, y) in place (the state encoder's preallocated block); the
    returned pair are views of it.
    """
    fz = wrenches[..., 2]
    if out is None:
        out = np.empty((*fz.shape, 2))
    x, y = out[..., 0], out[..., 1]
    safe = np.minimum(fz, -1e-6)  # never 0: no division warning
    np.divide(wrenches[..., 4], safe, out=x)
    np.negative(x, out=x)
    np.divide(wrenches[..., 3], safe, out=y)
    loose = fz >= -1e-6
    if loose.any():
        out[loose] = np.nan
    return x, y


def grasp_map(placements: list[pin.SE3]) -> Array:
    """G (6 × 6N) of eq. 14: maps contact-frame wrenches to the net wrench at the world origin.

    Block j is [[R_j, 0], [p̂_j R_j, R_j]] for the contact frame's rotation R_j and position p_j.
    """
    g = np.zeros((6, 6 * len(placements)))
    for j, m in enumerate(placements):
        r = m.rotation
        g[:3, 6 * j : 6 * j + 3] = r
        g[3:, 6 * j : 6 * j + 3] = pin.skew(m.translation) @ r
        g[3:, 6 * j + 3 : 6 * j + 6] = r
    return g


def stacked_rows(contacts: tuple[PlaneContact, ...]) -> tuple[Array, Array]:
    """Block-diagonal C (11N × 6N) and d (11N,) for all contacts."""
    n = len(contacts)
    c = np.zeros((ROWS_PER_CONTACT * n, 6 * n))
    d = np.zeros(ROWS_PER_CONTACT * n)
    for j, contact in enumerate(contacts):
        cj, dj = contact.rows()
        c[ROWS_PER_CONTACT * j : ROWS_PER_CONTACT * (j + 1), 6 * j : 6 * j + 6] = cj
        d[ROWS_PER_CONTACT * j : ROWS_PER_CONTACT * (j + 1)] = dj
    return c, d


#: How the contact-wrench cost χ_{m+1} weighs each contact's components (see :func:`wrench_cost_weights`).
WRENCH_SCALES: tuple[str, ...] = ("uniform", "bounds")


def wrench_cost_weights(contacts: Sequence[PlaneContact], scale: str) -> Array:
    """Diagonal of S_fᵀ W S_f (6N,): the weight of each wrench component in the cost ½ h_{m+1} ‖W^½ S_f F‖².

    ``"uniform"``: W = I (the paper's H_{m+1} = I; f_z is never weighted). ``"bounds"``: each component
    weighted by (b_ref / b)², b its contact's bound on it relative to |f_z| — μ for f_x, f_y and m_z, the CoP
    half-widths for m_x (y) and m_y (x) — and b_ref the widest over the contacts: the widest contacts (the
    feet) keep weight 1, a narrow one (the palm, μ 0.05 and ±5 mm) pays for the share of its bounds it uses,
    so the cost no longer parks it on all of them at once.
    """
    if scale not in WRENCH_SCALES:
        raise ValueError(f"unknown wrench scale {scale!r}; allowed: {', '.join(WRENCH_SCALES)}")
    n = len(contacts)
    mask = np.tile([1.0, 1.0, 0.0, 1.0, 1.0, 1.0], n)
    if scale == "uniform" or n == 0:
        return mask
    bounds = np.array(
        [[c.mu, c.mu, 1.0, max(map(abs, c.cop_y)), max(map(abs, c.cop_x)), c.mu] for c in contacts]
    )
    return mask * ((bounds.max(axis=0) / bounds) ** 2).reshape(-1)


def tangential_selection(n_contacts: int) -> Array:
    """S_f of eq. 10: drops the normal-force row f_z of each contact ((5N) × (6N))."""
    keep = [6 * j + i for j in range(n_contacts) for i in (0, 1, 3, 4, 5)]
    return np.eye(6 * n_contacts)[keep]

"""Can the robot hold a set of task targets? A kinematic check of commanded targets (not in the paper).

The QP amends the tasks that the constraints do not allow, lowest priority first; that is the paper's
answer to a target the robot cannot reach *now*. A target it cannot reach *at all* — the trunk turned
past what the hip-yaw joints allow with both feet down, the hand beyond the arm's reach — is another matter:
the amended tasks' errors then grow without bound, their PD references with them, and the robot ends up
toppled (measured with ``wbc-studio soak``: the left hip-yaw joint pinned at its range's end while the
trunk's error grew to 0.4 rad, then a fall). A commanded target is therefore checked before it is accepted:
is there a configuration, inside every joint's range less a margin, at which every task with a position or
orientation reaches its goal (the new one and the others' current goals) while every contact frame keeps
its current placement?

The check is a damped least-squares inverse kinematics from the current configuration,

    Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e,    e = the stacked task and contact errors (the tasks' own error maps:
                                    x_d − x, log₃(R_d Rᵀ); contacts: log₆ of their drift, 10× weighted),

each step at most 0.05 rad per joint, with the joints at a range's end locked while the step would push them
past it (a joint that starts past its margin may stay there, not go further). It answers with the task that
stays off and the joints at their limits, or None when every error falls within its tolerance.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from controller.wbc.contacts import PlaneContact
from controller.wbc.kinematics import Kinematics
from controller.wbc.tasks import Task

Array = NDArray[np.float64]

#: A task position held when it is this close to its goal [m].
POSITION_TOL_M = 2e-3
#: An orientation held when it is this close [rad].
ORIENTATION_TOL_RAD = 2e-2
#: A contact kept when its frame moved less than this [m, rad].
CONTACT_TOL = 1e-3
#: The weight of the contact rows against the task rows [-].
CONTACT_WEIGHT = 10.0
#: λ of the damped least squares [-].
DAMPING = 1e-3
#: The largest joint step of one iteration [rad] (or [m] of the root).
MAX_STEP = 0.05
#: Iterations of the inverse kinematics [-].
MAX_ITERATIONS = 80


@dataclass(frozen=True)
class Unreachable:
    """Why a target set cannot be held: the task that stays off, by how much, and the joints at a limit."""

    task: str
    error: float  # [m] or [rad]
    unit: str
    joints: tuple[str, ...]

    def sentence(self, commanded: str) -> str:
        """ "the target of task 'trunk_ori' cannot be held with the other tasks' targets and the contacts:
        task 'com' would stay 0.00575 m off (joints at their limits: LHipYaw, LKneePitch)"."""
        at_limit = f" (joints at their limits: {', '.join(self.joints)})" if self.joints else ""
        what = self.task if self.task.startswith("contact") else f"task {self.task}"
        return (
            f"the target of task {commanded!r} cannot be held with the other tasks' targets and the "
            f"contacts: {what} would stay {self.error:.3g} {self.unit} off{at_limit}"
        )


class ReachCheck:
    """The kinematic check of one controller's task and contact set (its own Pinocchio data)."""

    def __init__(
        self,
        model: pin.Model,
        tasks: Sequence[Task],
        contacts: Sequence[PlaneContact],
        joint_names: Sequence[str],
        margin: float,
    ) -> None:
        """Args:
        model: the Pinocchio model (free-flyer root).
        tasks: the tasks in priority order; those with a position or orientation part are checked.
        contacts: the contacts, kept at their placement.
        joint_names: the actuated joints' names (k), for the answer.
        margin: every joint stays this far inside its range [rad] (the QP's joint-limit margin).
        """
        self.kin = Kinematics(model)
        self.tasks = [t for t in tasks if t.kind not in ("posture", "force")]
        self.contacts = tuple(contacts)
        self.joint_names = tuple(joint_names)
        self.lower = model.lowerPositionLimit[7:] + margin
        self.upper = model.upperPositionLimit[7:] - margin

    def check(self, q: Array, goals: Sequence[Sequence[Array]]) -> Unreachable | None:
        """None if the goals (one tuple of part values per checked task, in :attr:`tasks` order) can be
        held from configuration q (nq,) with the contacts where they are at q; else why not."""
        return self.solve(q, goals)[1]

    def solve(self, q: Array, goals: Sequence[Sequence[Array]]) -> tuple[Array, Unreachable | None]:
        """The configuration the inverse kinematics ends at (nq,), and :meth:`check`'s answer."""
        kin, model = self.kin, self.kin.model
        kin.update_kinematics(q)
        anchors = [kin.placement(c.frame_id).copy() for c in self.contacts]
        q = np.array(q, dtype=float)
        # a joint already past its margin may stay where it is, but not go further
        lower, upper = np.minimum(self.lower, q[7:]), np.maximum(self.upper, q[7:])
        locked = np.zeros(model.nv, dtype=bool)
        for iteration in range(MAX_ITERATIONS + 1):  # the kinematics are at q here
            errors, j, worst = self._rows(goals, anchors)
            if worst is None:
                return q, None
            if iteration == MAX_ITERATIONS:
                break
            j[:, locked] = 0.0
            step = j.T @ np.linalg.solve(j @ j.T + DAMPING**2 * np.eye(j.shape[0]), errors)
            largest = float(np.abs(step).max())
            if largest > MAX_STEP:  # the linearisation holds for small steps only
                step *= MAX_STEP / largest
            candidate = pin.integrate(model, q, step)
            past = (candidate[7:] < lower) | (candidate[7:] > upper)
            locked[6:] = past | (locked[6:] & ((q[7:] <= lower) | (q[7:] >= upper)))
            candidate[7:] = np.clip(candidate[7:], lower, upper)
            q = candidate
            kin.update_kinematics(q)
        assert worst is not None
        task, error, unit = worst
        at_limit = (q[7:] <= lower + 1e-9) | (q[7:] >= upper - 1e-9)
        joints = tuple(n for n, a in zip(self.joint_names, at_limit, strict=True) if a)
        return q, Unreachable(task, error, unit, joints)

    def _rows(
        self, goals: Sequence[Sequence[Array]], anchors: Sequence[pin.SE3]
    ) -> tuple[Array, Array, tuple[str, float, str] | None]:
        """The weighted errors and Jacobian at the current kinematics, and the worst row out of tolerance
        (task or contact name, its error, its unit) relative to its tolerance, or None."""
        kin = self.kin
        errors, rows = [], []
        worst: tuple[str, float, str] | None = None
        worst_ratio = 1.0
        for c, anchor in zip(self.contacts, anchors, strict=True):
            drift = pin.log6(kin.placement(c.frame_id).actInv(anchor)).vector  # in the contact frame
            errors.append(CONTACT_WEIGHT * drift)
            rows.append(CONTACT_WEIGHT * kin.contact_jacobian(c.frame_id))
            ratio = float(np.abs(drift).max()) / CONTACT_TOL
            if ratio > worst_ratio:
                worst, worst_ratio = (f"contact {c.name}", float(np.abs(drift).max()), "m or rad"), ratio
        for task, goal in zip(self.tasks, goals, strict=True):
            full_e, full_j = [], []
            for part, target in zip(task.parts, goal, strict=True):
                full_e.append(part.error(target, part.value(kin)))
                full_j.append(part.jacobian(kin))
            e = np.concatenate(full_e)[list(task.rows)]
            errors.append(e)
            rows.append(np.vstack(full_j)[list(task.rows)])
            rotational = all(p.rotational for p in task.parts)
            tol, unit = (ORIENTATION_TOL_RAD, "rad") if rotational else (POSITION_TOL_M, "m")
            ratio = float(np.abs(e).max()) / tol
            if ratio > worst_ratio:
                worst, worst_ratio = (task.name, float(np.linalg.norm(e)), unit), ratio
        return np.concatenate(errors), np.vstack(rows), worst

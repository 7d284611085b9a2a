"""An operational-space task: a stack of parts, an axis mask, gains, a priority and a weight.

The PD reference of section IV (with feedforward, design.md §5):

    ẍ* = ẍ_d + k_p (x_d − x) + k_v (ẋ_d − ẋ)

Tasks are evaluated together on the RT tick by :class:`~controller.wbc.tasks.stack.TaskStack`.

A *force* task (Remark 1) commands an operational force F* instead of an acceleration; its QP variable is
F_i^opt and its torque is J̃_{i|p}ᵀ F_i (see ``controller/wbc/priority.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from controller.wbc.kinematics import Kinematics
from controller.wbc.tasks.parts import Part

Array = NDArray[np.float64]

#: Task kinds whose first part is the centre of mass (x, y, z) [m].
COM_KINDS: tuple[str, ...] = ("com", "com_orientation")


@dataclass(frozen=True)
class TaskTarget:
    """Desired value per part (position (3,), rotation (3 × 3) or joints (k,)) with full-row ẋ_d, ẍ_d.

    For a force task, ``force`` holds F* for the selected rows [N] and the other fields are unused.
    """

    values: tuple[Array, ...]
    velocity: Array
    acceleration: Array
    force: Array | None = None


@dataclass
class Task:
    """A prioritised task; ``rows`` selects rows of the stacked parts (the axis mask).

    Attributes:
        name: unique task name, e.g. ``"com"``.
        kind: ``com``, ``position``, ``orientation``, ``pose``, ``com_orientation``, ``posture`` or ``force``.
        parts: the stacked parts.
        rows: selected row indices into the stacked parts (e.g. (0, 2) = roll and yaw of an orientation).
        priority: 1 is the highest.
        kp, kv: PD gains [1/s², 1/s].
        amend: the QP may amend ẍ* (a QP variable) — False enters ẍ* as a fixed term (no variables).
        accel_limit: |ẍ_opt| bound per row, or None.
        is_force: a force-level task (Remark 1).
    """

    name: str
    kind: str
    parts: tuple[Part, ...]
    rows: tuple[int, ...]
    priority: int
    kp: float
    kv: float
    amend: bool = True
    accel_limit: float | None = None
    is_force: bool = False
    frame: str = ""
    full_dim: int = field(init=False)
    _rows: NDArray[np.intp] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.full_dim = sum(p.dim for p in self.parts)
        self._rows = np.asarray(self.rows, dtype=np.intp)
        if not self.rows or max(self.rows) >= self.full_dim or min(self.rows) < 0:
            raise ValueError(f"task {self.name!r}: rows {self.rows} outside 0..{self.full_dim - 1}")

    @property
    def dim(self) -> int:
        """Number of controlled rows d_i."""
        return len(self.rows)

    def jacobian(self, kin: Kinematics) -> Array:
        """J_i (d_i × n) at the state of ``kin`` (after ``update_dynamics``)."""
        if len(self.parts) == 1:
            return self.parts[0].jacobian(kin)[self._rows]
        return np.vstack([p.jacobian(kin) for p in self.parts])[self._rows]

"""The scenario data model: frozen dataclasses of a validated scenario and the vocabulary of its keys.

A scenario is the paper's section IV set-up as data: the prioritised tasks (Table 1, Table 2), the
plane contacts and their inequality coefficients (eq. 15), the scripted motions (Fig. 4), torque-limit
overrides, the weight sets H_i (section III-A-4, eq. 21) and the controller and simulation settings.
The schema is documented for users in ``docs/scenarios.md``; ``loader.py`` reads and validates the files.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from controller.errors import WbcError

TASK_KINDS = ("com", "position", "orientation", "pose", "com_orientation", "posture", "force")
#: Names of the rows of each kind's full task vector, in row order (posture rows are the actuated joints).
AXIS_NAMES: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        "com": ("x", "y", "z"),
        "position": ("x", "y", "z"),
        "orientation": ("roll", "pitch", "yaw"),
        "pose": ("x", "y", "z", "roll", "pitch", "yaw"),
        "com_orientation": ("x", "y", "z", "roll", "pitch", "yaw"),
        "posture": (),
        "force": ("x", "y", "z"),  # contact force at the frame [N], world axes
    }
)
FRAMELESS_KINDS = ("com", "posture")
#: Kinds with world-frame position rows x, y, z, to which a ``workspace`` box applies.
POSITION_KINDS = ("com", "position", "pose", "com_orientation")
#: Kinds with a world-frame orientation part, to which an ``orientation_reach`` applies.
ORIENTATION_KINDS = ("orientation", "pose", "com_orientation")
SCENES = ("floor", "wall")
MOTION_SHAPES = ("updown", "ramp")
WEIGHT_MIN, WEIGHT_MAX = 1e-3, 1e12  # allowed diagonal values h of H_i = h·I
IDENTICAL_WEIGHT = 1e7  # section IV-B-3: H_i = 10⁷·I for all tasks


@dataclass(frozen=True)
class TaskSpec:
    """One prioritised operational-space task (a row of Table 1 or Table 2)."""

    name: str
    kind: str  # one of TASK_KINDS
    frame: str  # site name; "" for com and posture
    axes: tuple[int, ...]  # selected rows of the kind's full vector (AXIS_NAMES); () for posture
    priority: int  # 1 = highest; unique and contiguous 1..m
    kp: float = 100.0  # [1/s²] proportional gain of ẍ*
    kv: float = 20.0  # [1/s] derivative gain of ẍ*
    weight: float | None = None  # h of H_i = h·I for weight sets that do not list this task
    amend: bool = True  # True: ẍ_i^opt is a QP variable; False: ẍ_i* enters as a fixed term
    accel_limit: float | None = None  # |ẍ_i^opt| bound per row [m/s², rad/s²]
    workspace: tuple[tuple[float, ...], tuple[float, ...]] | None = None  # world box (lo, hi) [m]
    orientation_reach: float | None = None  # [rad] orientation targets within this of the held one

    @property
    def dim(self) -> int:
        """Number of task rows: ``len(axes)``; 0 for posture, whose dimension is the robot's joint count."""
        return len(self.axes)

    @property
    def axis_names(self) -> tuple[str, ...]:
        """Names of the selected rows, e.g. ``("roll", "yaw")``."""
        return tuple(AXIS_NAMES[self.kind][row] for row in self.axes)


@dataclass(frozen=True)
class ContactSpec:
    """A plane contact and the coefficients of its inequality rows (eq. 15)."""

    name: str
    frame: str  # site name of the contact frame
    mu: float  # static friction coefficient μ_s [-], > 0
    fz_max: float  # ε [N], < 0: the normal force the robot applies satisfies f_z ≤ ε
    cop_x: tuple[float, float]  # [x_p^min, x_p^max] [m] in the contact frame
    cop_y: tuple[float, float]  # [y_p^min, y_p^max] [m] in the contact frame
    cop_backoff: float | None = None  # [m] this contact's back-off (None: the controller's cop_backoff)


@dataclass(frozen=True)
class MotionSpec:
    """A scripted offset added to one row of a task's target (Fig. 4); see controller.scenarios.trajectory."""

    task: str
    axis: int  # index into the task's selected rows (0 … dim − 1)
    shape: str  # one of MOTION_SHAPES
    start: float  # [s]
    duration: float  # [s]
    amplitude: float  # [m, rad or N]


@dataclass(frozen=True)
class WeightSet:
    """Diagonal task weights H_i = h_i·I (eq. 10) and the contact-wrench weight H_{m+1}."""

    name: str
    tasks: Mapping[str, float]  # task name → h_i, one entry per task
    contact: float = 1.0  # H_{m+1} = contact·I
    description: str = ""


@dataclass(frozen=True)
class ControllerSpec:
    """Controller settings shared by all tasks."""

    kp: float = 100.0  # [1/s²] default task gain (section IV)
    kv: float = 20.0  # [1/s] default task gain (section IV)
    snapshot_every: int = 1  # [ticks] lock-step refresh period of the dynamics snapshot
    pipelined: bool = False  # lock-step: use each snapshot N ticks after its state (lockstep.py)
    wrench_cost: str = "resulting"  # one of WRENCH_COSTS (design.md §3, "Cost term m+1")
    wrench_scale: str = "uniform"  # one of WRENCH_SCALES: W of the contact cost (wrench_cost_weights)
    decomposition: str = "cod"  # one of DECOMPOSITIONS
    qp_eps_abs: float = 1e-6  # proxsuite absolute tolerance
    qp_max_iter: int = 200  # proxsuite iteration cap
    method: str = "proposed"  # one of METHODS
    backend: str = "native"  # one of wbc.native.BACKENDS: the native core (C++) or the Python reference
    capture_gain: float = 0.0  # [1/s] capture-point limits on the CoM task (capture.py); 0: off
    capture_margin: float = 0.005  # [m] capture point kept this far inside the feet's CoP box
    joint_limit_kp: float = 100.0  # [1/s²] joint-limit rows on q̈ (joint_limits.py); 0: off
    joint_limit_kv: float = 20.0  # [1/s] their damping
    joint_limit_margin: float = 0.02  # [rad] they stop each joint this far inside its range
    cop_backoff: float = 0.0  # [m] the controller keeps every CoP this far inside its bounds
    fz_backoff: float = 0.0  # [N] ... and every contact pressing this much harder than its ε


@dataclass(frozen=True)
class SimSpec:
    """Simulation settings (modelling errors the controller does not know about)."""

    joint_damping: float = 0.0  # [N·m·s/rad]


@dataclass(frozen=True)
class ScenarioSpec:
    """A whole scenario as loaded and validated from one TOML file."""

    name: str
    source: str  # the file it was loaded from
    description: str
    scene: str  # one of SCENES
    duration: float  # [s]
    window: tuple[float, float]  # [s] evaluation window for error statistics
    tasks: tuple[TaskSpec, ...]  # sorted by priority
    contacts: tuple[ContactSpec, ...]
    motions: tuple[MotionSpec, ...]
    torque_limits: Mapping[str, float]  # joint (or pattern, if loaded without joints) → limit [N·m]
    weight_sets: Mapping[str, WeightSet]  # includes the built-in "priority" and "identical"
    default_weights: str
    controller: ControllerSpec = field(default_factory=ControllerSpec)
    sim: SimSpec = field(default_factory=SimSpec)

    def task(self, name: str) -> TaskSpec:
        """The task called ``name``; raises WbcError listing the tasks if there is none."""
        for task in self.tasks:
            if task.name == name:
                return task
        raise WbcError(f"unknown task {name!r}; tasks are: {', '.join(t.name for t in self.tasks)}")

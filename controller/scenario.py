"""Scenario files (TOML) → frozen dataclasses, validated once at load.

A scenario is the paper's section IV set-up as data: the prioritised tasks (Table 1, Table 2), the
plane contacts and their inequality coefficients (eq. 15), the scripted motions (Fig. 4), torque-limit
overrides, the weight sets H_i (section III-A-4, eq. 21) and the controller and simulation settings.
The schema is documented for users in ``docs/scenarios.md``.

Every problem is reported as one :class:`~controller.errors.ConfigError` naming the file, the key path
(``tasks[2].frame``, 0-based indices) and what is allowed. Unknown keys are rejected at every level.
"""

from __future__ import annotations

import fnmatch
import os
from collections.abc import Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from types import MappingProxyType

from controller.contacts import WRENCH_SCALES
from controller.errors import ConfigError, WbcError
from controller.linalg import DECOMPOSITIONS
from controller.qp import WRENCH_COSTS
from controller.toml_table import NAME_RE as _NAME_RE
from controller.toml_table import Table as _Table
from controller.toml_table import join_key as _join
from controller.toml_table import listing as _listing
from controller.toml_table import read_toml as _read_toml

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
SCENES = ("floor", "wall")
MOTION_SHAPES = ("updown", "ramp")
METHODS = ("proposed", "pinv", "qp", "hqp")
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


@dataclass(frozen=True)
class MotionSpec:
    """A scripted offset added to one row of a task's target (Fig. 4); see controller.trajectory."""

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
    capture_gain: float = 0.0  # [1/s] capture-point limits on the CoM task (capture.py); 0: off
    capture_margin: float = 0.005  # [m] capture point kept this far inside the feet's CoP box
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


# ------------------------------------------------------------------------------------------ locations


def config_dir() -> Path:
    """The configuration directory: ``$WBC_STUDIO_CONFIG`` if set, else the repository's ``config/``."""
    override = os.environ.get("WBC_STUDIO_CONFIG")
    return Path(override) if override else Path(__file__).resolve().parents[1] / "config"


def scenario_names() -> list[str]:
    """Names of the scenario files in ``config/scenarios`` (without ``.toml``), sorted."""
    return sorted(p.stem for p in (config_dir() / "scenarios").glob("*.toml"))


def weight_file_names() -> list[str]:
    """Names of the weight files in ``config/weights`` (without ``.toml``), sorted."""
    return sorted(p.stem for p in (config_dir() / "weights").glob("*.toml"))


def _is_path(name_or_path: str) -> bool:
    return name_or_path.endswith(".toml") or os.sep in name_or_path or "/" in name_or_path


# ------------------------------------------------------------------------------------------ weights


def priority_weights(tasks: Iterable[TaskSpec], ratio: float = 1e2, lowest: float = 1e3) -> WeightSet:
    """Weights by priority (paper III-A-4): H_1 ≥ … ≥ H_m ≫ H_{m+1} = 1.

    The lowest-priority amendable task gets ``lowest``; each level above gets ``ratio`` times more, capped at
    1e12. Tasks with ``amend = False`` are not QP variables: they do not count as levels and get ``lowest``.

    Args:
        tasks: The scenario's tasks.
        ratio: Factor between adjacent priority levels (the paper suggests 10²–10³) [-], ≥ 1.
        lowest: h of the lowest amendable task [-], in [1e-3, 1e12].

    Returns:
        The weight set named "priority" with contact weight 1.
    """
    if not (ratio >= 1.0 and WEIGHT_MIN <= lowest <= WEIGHT_MAX):
        raise WbcError(f"priority_weights needs ratio ≥ 1 and lowest in [{WEIGHT_MIN:g}, {WEIGHT_MAX:g}]")
    ordered = sorted(tasks, key=lambda t: t.priority)
    levels = [t for t in ordered if t.amend]
    weights = {t.name: lowest for t in ordered}
    for rank, task in enumerate(reversed(levels)):
        weights[task.name] = min(lowest * ratio**rank, WEIGHT_MAX)
    return WeightSet("priority", MappingProxyType(weights), 1.0, "by priority (paper III-A-4)")


def _weight_set(table: _Table, name: str, tasks: Sequence[TaskSpec]) -> WeightSet:
    table.only(("description", "contact", "default", "tasks"))
    bounds = {"ge": WEIGHT_MIN, "le": WEIGHT_MAX}
    description = table.string("description", "")
    contact = table.number("contact", 1.0, **bounds)
    default = table.optional_number("default", **bounds)
    listed = table.table("tasks")
    names = [t.name for t in tasks]
    listed.only(names, "task")
    weights = dict(priority_weights(tasks).tasks)
    for task in tasks:  # listed, else the set's default, else the task's own weight, else by priority
        if task.name in listed.data:
            weights[task.name] = listed.number(task.name, **bounds)
        elif default is not None:
            weights[task.name] = default
        elif task.weight is not None:
            weights[task.name] = task.weight
    return WeightSet(name, MappingProxyType(weights), contact, description)


def _builtin_weight_sets(tasks: Sequence[TaskSpec]) -> dict[str, WeightSet]:
    priority = {"description": "by priority (paper III-A-4), task weights where given"}
    identical = {"description": "identical 1e7 for all tasks (paper IV-B-3)", "default": IDENTICAL_WEIGHT}
    return {
        "priority": _weight_set(_Table(priority, "<built-in>"), "priority", tasks),
        "identical": _weight_set(_Table(identical, "<built-in>"), "identical", tasks),
    }


def load_weights(name_or_path: str, scenario: ScenarioSpec) -> WeightSet:
    """A weight set for ``scenario``.

    Args:
        name_or_path: A name of ``scenario.weight_sets`` (which always holds "priority" and "identical"), the
            name of a file ``config/weights/<name>.toml``, or a path to such a file.
        scenario: The scenario whose tasks the weights are for.

    Returns:
        The weight set, with one entry per task of the scenario.

    Raises:
        ConfigError: If the name is unknown or the file is malformed (unknown task names list the tasks).
    """
    if name_or_path in scenario.weight_sets:
        return scenario.weight_sets[name_or_path]
    if _is_path(name_or_path):
        path = Path(name_or_path)
    else:
        path = config_dir() / "weights" / f"{name_or_path}.toml"
        if not path.is_file():
            raise ConfigError(
                scenario.source,
                "weight_sets",
                f"unknown weight set {name_or_path!r}; sets are: {_listing(scenario.weight_sets)}; "
                f"weight files are: {_listing(weight_file_names())}",
            )
    return _weight_set(_read_toml(path), path.stem, scenario.tasks)


# ------------------------------------------------------------------------------------------ torque limits


def expand_torque_limits(
    limits: Mapping[str, float], joints: Collection[str], source: str
) -> dict[str, float]:
    """Resolve torque-limit keys (joint names or ``fnmatch`` patterns such as ``"LHip*"``) to joints.

    Args:
        limits: Key → symmetric limit [N·m].
        joints: The robot's actuated joint names.
        source: File name for error messages.

    Returns:
        Joint name → limit [N·m].

    Raises:
        ConfigError: If a key matches no joint (the joints are listed) or a joint is matched by two keys.
    """
    resolved: dict[str, float] = {}
    owner: dict[str, str] = {}
    for key, limit in limits.items():
        matched = [j for j in joints if fnmatch.fnmatchcase(j, key)]
        if not matched:
            raise ConfigError(
                source, _join("torque_limits", key), f"matches no joint; joints are: {_listing(joints)}"
            )
        for joint in matched:
            if joint in owner:
                message = f"joint {joint!r} is also matched by {owner[joint]!r}; give each joint one limit"
                raise ConfigError(source, _join("torque_limits", key), message)
            owner[joint], resolved[joint] = key, limit
    return resolved


# ------------------------------------------------------------------------------------------ sections


def _keys(spec: type) -> tuple[str, ...]:
    """The TOML keys of a section: the fields of its dataclass."""
    return tuple(f.name for f in fields(spec))


def _frame(table: _Table, frames: Collection[str] | None, owner: str) -> str:
    frame = table.string("frame")
    if frames is not None and frame not in frames:
        raise table.error("frame", f"unknown frame {frame!r} for {owner}; frames are: {_listing(frames)}")
    return frame


def _axes(table: _Table, kind: str) -> tuple[int, ...]:
    names = AXIS_NAMES[kind]
    if kind == "posture":
        if "axes" in table.data:
            raise table.error("axes", "a posture task takes no axes: it controls every actuated joint")
        return ()
    given = table.data.get("axes", list(names))
    if (
        not isinstance(given, list)
        or not given
        or any(a not in names for a in given)
        or len(set(given)) != len(given)
    ):
        allowed = ", ".join(f'"{n}"' for n in names)
        raise table.error(
            "axes", f"must be a non-empty array of distinct {kind} axes ({allowed}), got {given!r}"
        )
    return tuple(sorted(names.index(a) for a in given))


def _workspace(table: _Table, kind: str) -> tuple[tuple[float, ...], tuple[float, ...]] | None:
    if "workspace" not in table.data:
        return None
    if kind not in POSITION_KINDS:
        raise table.error("workspace", f"only these task kinds take a workspace: {', '.join(POSITION_KINDS)}")
    box = table.table("workspace")
    box.only(("min", "max"))
    lo, hi = box.vector("min", 3), box.vector("max", 3)
    if not all(a < b for a, b in zip(lo, hi, strict=True)):
        raise box.error(None, f"needs min < max on every axis, got min {list(lo)}, max {list(hi)}")
    return lo, hi


def _task(table: _Table, control: ControllerSpec, frames: Collection[str] | None) -> TaskSpec:
    table.only(_keys(TaskSpec))
    name = table.name("name")
    kind = table.string("kind", allowed=TASK_KINDS)
    if kind in FRAMELESS_KINDS and "frame" in table.data:
        raise table.error(
            "frame", f"a {kind} task takes no frame; remove the key (frameless kinds: com, posture)"
        )
    return TaskSpec(
        name=name,
        kind=kind,
        frame="" if kind in FRAMELESS_KINDS else _frame(table, frames, f"task {name!r}"),
        axes=_axes(table, kind),
        priority=table.integer("priority"),
        kp=table.number("kp", control.kp, ge=0.0),
        kv=table.number("kv", control.kv, ge=0.0),
        weight=table.optional_number("weight", ge=WEIGHT_MIN, le=WEIGHT_MAX),
        amend=table.boolean("amend", True),
        accel_limit=table.optional_number("accel_limit", gt=0.0),
        workspace=_workspace(table, kind),
    )


def _check_tasks(tables: Sequence[_Table], tasks: Sequence[TaskSpec], source: str) -> None:
    if not tasks:
        raise ConfigError(source, "tasks", "needs at least one [[tasks]] table")
    seen: dict[str, int] = {}
    by_priority: dict[int, int] = {}
    for i, task in enumerate(tasks):
        if task.name in seen:
            raise tables[i].error(
                "name", f"duplicate task name {task.name!r} (also tasks[{seen[task.name]}])"
            )
        if task.priority in by_priority:
            other = tasks[by_priority[task.priority]].name
            message = f"priority {task.priority} is also given to task {other!r}; priorities must be unique"
            raise tables[i].error("priority", f"{message} and contiguous 1..{len(tasks)}")
        seen[task.name], by_priority[task.priority] = i, i
    for i, task in enumerate(tasks):
        if task.priority > len(tasks):
            message = f"priorities must be contiguous 1..{len(tasks)} (one per task), got {task.priority}"
            raise tables[i].error("priority", message)


def _contact(table: _Table, frames: Collection[str] | None) -> ContactSpec:
    table.only(_keys(ContactSpec))
    name = table.name("name")
    return ContactSpec(
        name=name,
        frame=_frame(table, frames, f"contact {name!r}"),
        mu=table.number("mu", gt=0.0),
        fz_max=table.number("fz_max", -30.0, lt=0.0),
        cop_x=table.interval("cop_x"),
        cop_y=table.interval("cop_y"),
    )


def _check_contacts(tables: Sequence[_Table], contacts: Sequence[ContactSpec], source: str) -> None:
    if not contacts:
        raise ConfigError(
            source, "contacts", "needs at least one [[contacts]] table (the robot has a floating base)"
        )
    names: dict[str, int] = {}
    frames: dict[str, int] = {}
    for i, contact in enumerate(contacts):
        if contact.name in names:
            raise tables[i].error(
                "name", f"duplicate contact name {contact.name!r} (also contacts[{names[contact.name]}])"
            )
        if contact.frame in frames:
            raise tables[i].error(
                "frame", f"frame {contact.frame!r} already has a contact (contacts[{frames[contact.frame]}])"
            )
        names[contact.name], frames[contact.frame] = i, i


def _motion(table: _Table, tasks: Mapping[str, TaskSpec], duration: float) -> MotionSpec:
    table.only(_keys(MotionSpec))
    task_name = table.string("task")
    task = tasks.get(task_name)
    if task is None:
        raise table.error("task", f"unknown task {task_name!r}; tasks are: {_listing(tasks)}")
    if task.kind == "posture":
        raise table.error("task", f"task {task_name!r} is a posture task, which takes no motions")
    axis = table.string("axis")
    if axis not in task.axis_names:
        raise table.error(
            "axis", f"task {task_name!r} has no axis {axis!r}; its axes are: {', '.join(task.axis_names)}"
        )
    start = table.number("start", ge=0.0)
    length = table.number("duration", gt=0.0)
    if start + length > duration:
        message = f"start + duration = {start + length:g} s ends after the scenario's duration {duration:g} s"
        raise table.error("duration", message)
    return MotionSpec(
        task=task_name,
        axis=task.axis_names.index(axis),
        shape=table.string("shape", allowed=MOTION_SHAPES),
        start=start,
        duration=length,
        amplitude=table.number("amplitude"),
    )


def _controller(table: _Table) -> ControllerSpec:
    table.only(_keys(ControllerSpec))
    d = ControllerSpec()
    return ControllerSpec(
        kp=table.number("kp", d.kp, ge=0.0),
        kv=table.number("kv", d.kv, ge=0.0),
        snapshot_every=table.integer("snapshot_every", d.snapshot_every),
        pipelined=table.boolean("pipelined", d.pipelined),
        wrench_cost=table.string("wrench_cost", d.wrench_cost, WRENCH_COSTS),
        wrench_scale=table.string("wrench_scale", d.wrench_scale, WRENCH_SCALES),
        decomposition=table.string("decomposition", d.decomposition, DECOMPOSITIONS),
        qp_eps_abs=table.number("qp_eps_abs", d.qp_eps_abs, gt=0.0),
        qp_max_iter=table.integer("qp_max_iter", d.qp_max_iter),
        method=table.string("method", d.method, METHODS),
        capture_gain=table.number("capture_gain", d.capture_gain, ge=0.0),
        capture_margin=table.number("capture_margin", d.capture_margin, ge=0.0),
        cop_backoff=table.number("cop_backoff", d.cop_backoff, ge=0.0),
        fz_backoff=table.number("fz_backoff", d.fz_backoff, ge=0.0),
    )


def _torque_limits(table: _Table, joints: Collection[str] | None) -> Mapping[str, float]:
    limits = {key: table.number(key, gt=0.0) for key in table.data}
    resolved = limits if joints is None else expand_torque_limits(limits, joints, table.source)
    return MappingProxyType(resolved)


# ------------------------------------------------------------------------------------------ entry point

_TOP_KEYS = tuple(f.name for f in fields(ScenarioSpec) if f.name != "source")


def load_scenario(
    name_or_path: str, *, frames: Collection[str] | None = None, joints: Collection[str] | None = None
) -> ScenarioSpec:
    """Load and validate a scenario file.

    Args:
        name_or_path: A scenario name (``config/scenarios/<name>.toml``) or a path to a TOML file.
        frames: The robot's site names; when given, task and contact frames must be among them.
        joints: The robot's actuated joint names; when given, ``torque_limits`` keys (names or patterns) are
            resolved to joint names, otherwise they are kept as written (see :func:`expand_torque_limits`).

    Returns:
        The validated scenario, tasks sorted by priority.

    Raises:
        ConfigError: On the first problem found, naming the file, the key path and what is allowed.
    """
    if _is_path(name_or_path):
        path = Path(name_or_path)
    else:
        path = config_dir() / "scenarios" / f"{name_or_path}.toml"
        if not path.is_file():
            message = f"unknown scenario {name_or_path!r}; scenarios are: {_listing(scenario_names())}"
            raise ConfigError(str(path), "", message)
    top = _read_toml(path)
    top.only(_TOP_KEYS)
    duration = top.number("duration", gt=0.0)
    window = top.interval("window", [0.0, duration])
    if not 0.0 <= window[0] < window[1] <= duration:
        message = f"must lie within [0, duration] = [0, {duration:g}] s, got [{window[0]:g}, {window[1]:g}]"
        raise top.error("window", message)
    controller = _controller(top.table("controller"))
    sim_table = top.table("sim")
    sim_table.only(_keys(SimSpec))

    task_tables = top.tables("tasks")
    tasks = [_task(t, controller, frames) for t in task_tables]
    _check_tasks(task_tables, tasks, top.source)
    tasks.sort(key=lambda t: t.priority)
    contact_tables = top.tables("contacts")
    contacts = [_contact(t, frames) for t in contact_tables]
    _check_contacts(contact_tables, contacts, top.source)
    by_name = {t.name: t for t in tasks}
    motions = tuple(_motion(t, by_name, duration) for t in top.tables("motions"))

    weight_sets = _builtin_weight_sets(tasks)
    sets_table = top.table("weight_sets")
    for set_name in sets_table.data:
        if not _NAME_RE.match(set_name):
            raise sets_table.error(set_name, "a weight set name uses letters, digits, '_' or '-'")
        weight_sets[set_name] = _weight_set(sets_table.table(set_name), set_name, tasks)
    default_weights = top.string("default_weights", "priority")
    if default_weights not in weight_sets:
        message = f"unknown weight set {default_weights!r}; sets are: {_listing(weight_sets)}"
        raise top.error("default_weights", message)

    return ScenarioSpec(
        name=top.name("name", path.stem),
        source=top.source,
        description=top.string("description", ""),
        scene=top.string("scene", "floor", SCENES),
        duration=duration,
        window=window,
        tasks=tuple(tasks),
        contacts=tuple(contacts),
        motions=motions,
        torque_limits=_torque_limits(top.table("torque_limits"), joints),
        weight_sets=MappingProxyType(weight_sets),
        default_weights=default_weights,
        controller=controller,
        sim=SimSpec(joint_damping=sim_table.number("joint_damping", 0.0, ge=0.0)),
    )

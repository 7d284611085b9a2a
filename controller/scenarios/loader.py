"""Scenario files (TOML) → the frozen dataclasses of ``spec.py``, validated once at load.

Every problem is reported as one :class:`~controller.errors.ConfigError` naming the file, the key path
(``tasks[2].frame``, 0-based indices) and what is allowed. Unknown keys are rejected at every level.
"""

from __future__ import annotations

import fnmatch
import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import fields
from pathlib import Path
from types import MappingProxyType

from controller.baselines.methods import METHODS
from controller.errors import ConfigError
from controller.scenarios.locations import config_dir, is_path, scenario_names
from controller.scenarios.spec import (
    AXIS_NAMES,
    FRAMELESS_KINDS,
    MOTION_SHAPES,
    ORIENTATION_KINDS,
    POSITION_KINDS,
    SCENES,
    TASK_KINDS,
    WEIGHT_MAX,
    WEIGHT_MIN,
    ContactSpec,
    ControllerSpec,
    MotionSpec,
    ScenarioSpec,
    SimSpec,
    TaskSpec,
)
from controller.scenarios.toml_table import NAME_RE as _NAME_RE
from controller.scenarios.toml_table import Table as _Table
from controller.scenarios.toml_table import join_key as _join
from controller.scenarios.toml_table import listing as _listing
from controller.scenarios.toml_table import read_toml as _read_toml
from controller.scenarios.weights import builtin_weight_sets, weight_set
from controller.wbc.contacts import WRENCH_SCALES
from controller.wbc.linalg import DECOMPOSITIONS
from controller.wbc.native import BACKENDS
from controller.wbc.qp import WRENCH_COSTS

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


def _orientation_reach(table: _Table, kind: str) -> float | None:
    if "orientation_reach" in table.data and kind not in ORIENTATION_KINDS:
        raise table.error(
            "orientation_reach",
            f"only these task kinds take an orientation_reach: {', '.join(ORIENTATION_KINDS)}",
        )
    return table.optional_number("orientation_reach", gt=0.0, le=math.pi)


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
        orientation_reach=_orientation_reach(table, kind),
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
        cop_backoff=table.optional_number("cop_backoff", ge=0.0),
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
        backend=table.string("backend", d.backend, BACKENDS),
        capture_gain=table.number("capture_gain", d.capture_gain, ge=0.0),
        capture_margin=table.number("capture_margin", d.capture_margin, ge=0.0),
        joint_limit_kp=table.number("joint_limit_kp", d.joint_limit_kp, ge=0.0),
        joint_limit_kv=table.number("joint_limit_kv", d.joint_limit_kv, ge=0.0),
        joint_limit_margin=table.number("joint_limit_margin", d.joint_limit_margin, ge=0.0),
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
    if is_path(name_or_path):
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

    weight_sets = builtin_weight_sets(tasks)
    sets_table = top.table("weight_sets")
    for set_name in sets_table.data:
        if not _NAME_RE.match(set_name):
            raise sets_table.error(set_name, "a weight set name uses letters, digits, '_' or '-'")
        weight_sets[set_name] = weight_set(sets_table.table(set_name), set_name, tasks)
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

"""The controller's config reply (queryable ``wbc/<robot>/config``) as frozen dataclasses.

Everything the web side shows is generated from this: one slider per task weight H_i, one gizmo per
position/orientation target, one plot series per contact. Parsing is strict at this boundary: a reply that
does not match the protocol raises :class:`ConfigReplyError` naming the key.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from controller.errors import WbcError

PROTOCOL = 1
#: Target parts per task kind, in the order the state's ``task.<name>.target`` concatenates them.
_PARTS_BY_KIND: Mapping[str, tuple[str, ...]] = {
    "com": ("position",),
    "position": ("position",),
    "force": ("position",),
    "orientation": ("orientation",),
    "pose": ("position", "orientation"),
    "com_orientation": ("position", "orientation"),
    "posture": ("joints",),
}
_PART_SIZE = {"position": 3, "orientation": 4}


class ConfigReplyError(WbcError):
    """The controller's config reply does not follow the protocol."""


@dataclass(frozen=True)
class TargetPart:
    """A block of a task's target vector: ``position`` (3) [m], ``orientation`` (4, w x y z), ``joints``."""

    kind: str
    offset: int
    size: int


@dataclass(frozen=True)
class TaskInfo:
    """A task as the controller describes it.

    Attributes:
        name, kind, frame: as in the scenario (``frame`` is a site name, or "" for CoM/posture).
        dim: controlled rows d_i.
        priority: 1 is the highest.
        weight: H_i (scalar on the identity) [-].
        kp, kv: PD gains [1/s², 1/s].
        parts: layout of ``task.<name>.target``/``actual`` in the state.
        workspace: per axis (lower, upper) bounds of a position target [m, world], or None.
    """

    name: str
    kind: str
    frame: str
    dim: int
    priority: int
    weight: float
    kp: float
    kv: float
    parts: tuple[TargetPart, ...]
    workspace: tuple[tuple[float, float], ...] | None

    def part(self, kind: str) -> TargetPart | None:
        """The first target part of a kind, or None."""
        return next((p for p in self.parts if p.kind == kind), None)

    @property
    def point_frame(self) -> str:
        """Frame whose position the task's position part controls ("com" for the centre of mass)."""
        return "com" if self.kind in ("com", "com_orientation") else self.frame


@dataclass(frozen=True)
class ContactInfo:
    """A plane contact: site frame, friction μ, normal-force bound ε [N], CoP bounds [m] in its frame."""

    name: str
    frame: str
    mu: float
    eps: float
    cop_x: tuple[float, float]
    cop_y: tuple[float, float]


@dataclass(frozen=True)
class StudioConfig:
    """The parsed config reply."""

    robot: str
    joint_names: tuple[str, ...]
    nq: int
    nv: int
    torque_limits: np.ndarray
    mjcf: str
    tasks: tuple[TaskInfo, ...]
    contact_weight: float
    contacts: tuple[ContactInfo, ...]
    methods: tuple[str, ...]
    method: str
    presets: tuple[str, ...]
    scenarios: tuple[str, ...]
    scenario: str
    qp_statuses: tuple[str, ...]
    weight_range: tuple[float, float]
    dtype: np.dtype
    deadline: str = "soft"  # the controller's runtime.deadline ("" from a controller that does not say)
    fall_causes: tuple[str, ...] = ()  # runtime.fall_causes, indexed by the record's fall_cause

    def same_layout(self, other: StudioConfig) -> bool:
        """True if ``other`` has the same scene, tasks, contacts, choices and state layout (values aside)."""
        shape = lambda c: (  # noqa: E731
            c.robot,
            c.mjcf,
            c.dtype,
            tuple((t.name, t.kind, t.frame, t.parts) for t in c.tasks),
            c.contacts,
            c.methods,
            c.presets,
            c.scenario,
        )
        return bool(shape(self) == shape(other))

    def task(self, name: str) -> TaskInfo:
        """A task by name; raises with the valid names when unknown."""
        for t in self.tasks:
            if t.name == name:
                return t
        raise ConfigReplyError(f"unknown task {name!r}; tasks are: {', '.join(t.name for t in self.tasks)}")


def _get(table: Mapping[str, Any], key: str, path: str) -> Any:
    if key not in table:
        raise ConfigReplyError(f"config reply: missing key {path}{key!r}; keys present: {', '.join(table)}")
    return table[key]


def _pair(value: Any, path: str) -> tuple[float, float]:
    if not isinstance(value, Sequence) or len(value) != 2:
        raise ConfigReplyError(f"config reply: {path} must be [lower, upper], got {value!r}")
    return (float(value[0]), float(value[1]))


def _parts(task: Mapping[str, Any], kind: str, nv: int, path: str) -> tuple[TargetPart, ...]:
    layout = task.get("target_layout")
    names: list[tuple[str, int | None]] = []
    if layout:
        for entry in layout:
            if isinstance(entry, str):
                names.append((entry, None))
            elif isinstance(entry, Mapping):
                part = entry.get("part", entry.get("kind", entry.get("name")))
                names.append((str(part), int(entry["size"]) if "size" in entry else None))
            else:
                raise ConfigReplyError(f"config reply: {path}target_layout entries must be names or tables")
    else:
        if kind not in _PARTS_BY_KIND:
            raise ConfigReplyError(
                f"config reply: {path}kind {kind!r}; kinds are: {', '.join(_PARTS_BY_KIND)}"
            )
        names = [(p, None) for p in _PARTS_BY_KIND[kind]]
    parts, offset = [], 0
    for name, size in names:
        n = size if size is not None else _PART_SIZE.get(name, nv - 6)
        parts.append(TargetPart(kind=name, offset=offset, size=n))
        offset += n
    return tuple(parts)


def _workspace(value: Any, path: str) -> tuple[tuple[float, float], ...] | None:
    if not value:
        return None
    if isinstance(value, Mapping):
        lower = value.get("lower", value.get("min"))
        upper = value.get("upper", value.get("max"))
        if lower is None or upper is None:
            return None
        return tuple((float(lo), float(hi)) for lo, hi in zip(lower, upper, strict=True))
    return tuple(_pair(v, f"{path}workspace") for v in value)


def _dtype(layout: Mapping[str, Any]) -> np.dtype:
    fields = _get(layout, "fields", "state_layout.")
    names, formats, offsets = [], [], []
    for f in fields:
        shape = tuple(f.get("shape") or ())
        names.append(str(f["name"]))
        formats.append((np.dtype(f["dtype"]), shape) if shape else np.dtype(f["dtype"]))
        offsets.append(int(f["offset"]))
    return np.dtype(
        {"names": names, "formats": formats, "offsets": offsets, "itemsize": int(layout["itemsize"])}
    )


def parse_config(payload: bytes | str) -> StudioConfig:
    """Parse the controller's UTF-8 JSON config reply."""
    try:
        doc = json.loads(payload)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ConfigReplyError(f"config reply is not UTF-8 JSON: {exc}") from exc
    if doc.get("protocol") != PROTOCOL:
        raise ConfigReplyError(
            f"config reply: protocol {doc.get('protocol')!r}; this studio speaks {PROTOCOL}"
        )
    robot = _get(doc, "robot", "")
    nv = int(_get(robot, "nv", "robot."))
    tasks = []
    for i, t in enumerate(_get(doc, "tasks", "")):
        path = f"tasks[{i}]."
        kind = str(_get(t, "kind", path))
        tasks.append(
            TaskInfo(
                name=str(_get(t, "name", path)),
                kind=kind,
                frame=str(t.get("frame") or ""),
                dim=int(_get(t, "dim", path)),
                priority=int(_get(t, "priority", path)),
                weight=float(_get(t, "weight", path)),
                kp=float(_get(t, "kp", path)),
                kv=float(_get(t, "kv", path)),
                parts=_parts(t, kind, nv, path),
                workspace=_workspace(t.get("workspace"), path),
            )
        )
    contacts = tuple(
        ContactInfo(
            name=str(_get(c, "name", f"contacts[{i}].")),
            frame=str(_get(c, "frame", f"contacts[{i}].")),
            mu=float(_get(c, "mu", f"contacts[{i}].")),
            eps=float(_get(c, "eps", f"contacts[{i}].")),
            cop_x=_pair(_get(c, "cop_x", f"contacts[{i}]."), f"contacts[{i}].cop_x"),
            cop_y=_pair(_get(c, "cop_y", f"contacts[{i}]."), f"contacts[{i}].cop_y"),
        )
        for i, c in enumerate(_get(doc, "contacts", ""))
    )

    def names(key: str) -> tuple[str, ...]:
        value = doc.get(key) or ()
        if isinstance(value, Mapping):
            return tuple(str(k) for k in value)
        return tuple(str(v["name"]) if isinstance(v, Mapping) else str(v) for v in value)

    scenario = doc.get("scenario")
    runtime = doc.get("runtime") or {}
    if not isinstance(runtime, Mapping):
        raise ConfigReplyError(f"config reply: runtime must be an object, got {runtime!r}")
    return StudioConfig(
        robot=str(_get(robot, "name", "robot.")),
        joint_names=tuple(str(j) for j in _get(robot, "joint_names", "robot.")),
        nq=int(_get(robot, "nq", "robot.")),
        nv=nv,
        torque_limits=np.asarray(_get(robot, "torque_limits", "robot."), dtype=float),
        mjcf=str(_get(robot, "mjcf", "robot.")),
        tasks=tuple(tasks),
        contact_weight=float(_get(doc, "contact_weight", "")),
        contacts=contacts,
        methods=names("methods"),
        method=str(doc.get("method", "")),
        presets=names("presets"),
        scenarios=names("scenarios"),
        scenario=str(scenario.get("name", "")) if isinstance(scenario, Mapping) else str(scenario or ""),
        qp_statuses=names("qp_statuses"),
        weight_range=_pair(doc.get("commands", {}).get("weight_range", (1.0, 1e12)), "commands.weight_range"),
        dtype=_dtype(_get(doc, "state_layout", "")),
        deadline=str(runtime.get("deadline", "")),
        fall_causes=tuple(str(c) for c in runtime.get("fall_causes", ())),
    )

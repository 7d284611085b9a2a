"""The Zenoh protocol of the controller (PROTOCOL.md): key expressions, commands, events — pure, no Zenoh.

Commands arrive as UTF-8 JSON objects on ``wbc/<robot>/cmd/<kind>``;
:func:`controller.bus.command_decoding.decode_command` turns one payload into a validated command (a frozen
dataclass below) or a :class:`Rejection` that says what was wrong and what is allowed. What a command may
refer to (tasks, workspace boxes, presets, methods) comes from a :class:`Catalog` built once from the loaded
controller.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the protocol stays pure: no simulator behind an import of it
    from controller.runtime.fall import Fall

PROTOCOL_VERSION = 1
COMMAND_KINDS: tuple[str, ...] = ("target", "weight", "preset", "gains", "method", "control")
CONTROL_ACTIONS: tuple[str, ...] = ("pause", "resume", "reset", "start_scenario", "stop_scenario")
#: Task name of the contact-wrench weight H_{m+1} in ``cmd/weight``.
CONTACTS = "contacts"
KP_MAX = 1e4  # [1/s²] largest accepted proportional gain
KV_MAX = 1e3  # [1/s] largest accepted derivative gain
QUATERNION_TOLERANCE = 1e-2  # accepted | ‖q‖ − 1 | of an orientation target (it is then normalised)
MAX_PAYLOAD_BYTES = 65536  # larger command payloads are rejected unread
MAX_ID_CHARS = 64  # longest accepted command id


@dataclass(frozen=True)
class Keys:
    """Key expressions of one robot (``wbc/<robot>/...``)."""

    robot: str

    @property
    def prefix(self) -> str:
        """``wbc/<robot>``."""
        return f"wbc/{self.robot}"

    @property
    def state(self) -> str:
        """State records (publisher: congestion control DROP, express)."""
        return f"{self.prefix}/state"

    @property
    def config(self) -> str:
        """Config queryable (JSON)."""
        return f"{self.prefix}/config"

    @property
    def events(self) -> str:
        """Events (JSON): accepted and rejected commands, QP failures."""
        return f"{self.prefix}/events"

    @property
    def alive(self) -> str:
        """Liveliness token of the controller."""
        return f"{self.prefix}/alive"

    @property
    def commands(self) -> str:
        """All command keys (what the controller subscribes to)."""
        return f"{self.prefix}/cmd/**"

    def command(self, kind: str) -> str:
        """The key of one command kind."""
        return f"{self.prefix}/cmd/{kind}"

    def kind_of(self, key: str) -> str:
        """The command kind of a key under ``cmd/`` (the rest of the key, possibly not a known kind)."""
        head = f"{self.prefix}/cmd/"
        return key[len(head) :] if key.startswith(head) else key


# ------------------------------------------------------------------------------------------- catalog


@dataclass(frozen=True)
class TaskEntry:
    """What a command may do with one task.

    Attributes:
        name: Task name.
        position_part: Index of the task's position part (CoM or frame origin), or None.
        orientation_part: Index of its orientation part, or None.
        workspace: World box (lo (3,), hi (3,)) [m] that position targets must lie in, or None.
        orientation_reach: (held orientation (w, x, y, z), angle [rad]): orientation targets must lie within
            that angle of the held orientation; None accepts any orientation.
    """

    name: str
    position_part: int | None
    orientation_part: int | None
    workspace: tuple[tuple[float, ...], tuple[float, ...]] | None
    orientation_reach: tuple[tuple[float, ...], float] | None = None


@dataclass(frozen=True)
class Catalog:
    """Everything validation checks against (built once from the loaded controller)."""

    tasks: tuple[TaskEntry, ...]
    presets: tuple[str, ...]
    methods: tuple[str, ...]
    scenario: str
    scenarios: tuple[str, ...]

    @property
    def task_names(self) -> tuple[str, ...]:
        """Names of the tasks in priority order."""
        return tuple(t.name for t in self.tasks)

    def task(self, name: str) -> TaskEntry | None:
        """The task called ``name`` or None."""
        return next((t for t in self.tasks if t.name == name), None)


# ------------------------------------------------------------------------------------------ commands


@dataclass(frozen=True)
class TargetCommand:
    """New goal for a task's base target: position [m, world] and/or orientation (w, x, y, z, unit)."""

    id: str
    task: str
    position: tuple[float, ...] | None  # (3,)
    orientation: tuple[float, ...] | None  # (4,)
    kind: str = "target"


@dataclass(frozen=True)
class WeightCommand:
    """H_i = value·I of one task, or H_{m+1} for ``task == "contacts"`` (eq. 10)."""

    id: str
    task: str
    value: float
    kind: str = "weight"


@dataclass(frozen=True)
class PresetCommand:
    """A named weight set (``priority``, ``identical``, a weight file)."""

    id: str
    name: str
    kind: str = "preset"


@dataclass(frozen=True)
class GainsCommand:
    """New PD gains of one task (either may be None: unchanged) [1/s², 1/s]."""

    id: str
    task: str
    kp: float | None
    kv: float | None
    kind: str = "gains"


@dataclass(frozen=True)
class MethodCommand:
    """Switch the controller method."""

    id: str
    name: str
    kind: str = "method"


@dataclass(frozen=True)
class ControlCommand:
    """pause, resume, reset (to the standing posture), start_scenario, stop_scenario."""

    id: str
    action: str
    kind: str = "control"


CommandMessage = TargetCommand | WeightCommand | PresetCommand | GainsCommand | MethodCommand | ControlCommand


@dataclass(frozen=True)
class Rejection:
    """A command that was not accepted: what was wrong and what is allowed."""

    kind: str
    id: str
    message: str
    allowed: str

    def event(self) -> dict[str, Any]:
        """The event JSON object."""
        return event("rejected", self.kind, self.id, self.message, self.allowed)


def event(kind: str, command: str, command_id: str, message: str, allowed: str = "") -> dict[str, Any]:
    """An event on ``wbc/<robot>/events`` (``kind``: accepted, rejected, qp_failure, …)."""
    out: dict[str, Any] = {"kind": kind, "command": command, "id": command_id, "message": message}
    if allowed:
        out["allowed"] = allowed
    return out


def fall_event(fall: Fall) -> dict[str, Any]:
    """The ``fell`` event: the sentence as its message, the sim time ``t`` [s] and the ``cause`` in words."""
    return {**event("fell", "", "", fall.sentence()), "t": fall.t, "cause": fall.cause}


def encode_event(obj: Mapping[str, Any]) -> bytes:
    """UTF-8 JSON of an event."""
    return json.dumps(obj, allow_nan=False, default=str).encode()

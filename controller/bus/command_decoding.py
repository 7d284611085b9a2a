"""Decoding of command payloads (PROTOCOL.md, "Validation"): bytes → a validated command or a Rejection.

:func:`decode_command` never raises, whatever the bytes: the receive path of the controller must survive any
input (tested with hypothesis). It checks each command against the :class:`~controller.bus.protocol.Catalog`
of
the loaded controller and names what was wrong and what is allowed.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

from controller.bus.protocol import (
    COMMAND_KINDS,
    CONTACTS,
    CONTROL_ACTIONS,
    KP_MAX,
    KV_MAX,
    MAX_ID_CHARS,
    MAX_PAYLOAD_BYTES,
    QUATERNION_TOLERANCE,
    Catalog,
    CommandMessage,
    ControlCommand,
    GainsCommand,
    MethodCommand,
    PresetCommand,
    Rejection,
    TargetCommand,
    WeightCommand,
)
from controller.scenarios.spec import WEIGHT_MAX, WEIGHT_MIN


class _Invalid(Exception):
    def __init__(self, message: str, allowed: str) -> None:
        super().__init__(message)
        self.message = message
        self.allowed = allowed


_KEYS: Mapping[str, tuple[str, ...]] = {
    "target": ("id", "task", "position", "orientation"),
    "weight": ("id", "task", "value"),
    "preset": ("id", "name"),
    "gains": ("id", "task", "kp", "kv"),
    "method": ("id", "name"),
    "control": ("id", "action", "scenario"),
}


def _listing(names: Sequence[str]) -> str:
    return ", ".join(names) if names else "(none)"


def _parse(payload: bytes) -> dict[str, Any]:
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise _Invalid(f"payload of {len(payload)} bytes is too large", f"≤ {MAX_PAYLOAD_BYTES} bytes")
    try:
        text = payload.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise _Invalid(f"payload is not UTF-8 ({exc.reason} at byte {exc.start})", "UTF-8 JSON") from None
    try:
        obj = json.loads(text)  # NaN and ±Infinity parse, and are rejected by the field checks (with the id)
    except (ValueError, RecursionError) as exc:
        raise _Invalid(f"payload is not JSON: {str(exc)[:80]}", "a UTF-8 JSON object") from None
    if not isinstance(obj, dict):
        raise _Invalid(f"payload is a JSON {type(obj).__name__}, not an object", "a JSON object {...}")
    return obj


def _id(obj: Mapping[str, Any]) -> str:
    value = obj.get("id", "")
    if not isinstance(value, str) or len(value) > MAX_ID_CHARS:
        raise _Invalid("id must be a string", f"a string of at most {MAX_ID_CHARS} characters")
    return value


def _number(obj: Mapping[str, Any], key: str, lo: float, hi: float, unit: str = "") -> float:
    value = obj.get(key)
    allowed = f"a number in [{lo:g}, {hi:g}]{' ' + unit if unit else ''}"
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _Invalid(f"{key} must be a number, got {_short(value)}", allowed)
    number = float(value) if abs(value) < 1e308 else math.inf  # huge JSON integers overflow to ∞
    if not math.isfinite(number):
        raise _Invalid(f"{key} is not finite", allowed)
    if not lo <= number <= hi:
        raise _Invalid(f"{key} = {number:g} is out of range", allowed)
    return number


def _vector(obj: Mapping[str, Any], key: str, n: int, unit: str) -> tuple[float, ...]:
    value = obj[key]
    allowed = f"an array of {n} finite numbers {unit}".rstrip()
    if not isinstance(value, list) or len(value) != n:
        raise _Invalid(f"{key} must be an array of {n} numbers, got {_short(value)}", allowed)
    out = []
    for x in value:
        if isinstance(x, bool) or not isinstance(x, int | float):
            raise _Invalid(f"{key} has a non-number {_short(x)}", allowed)
        number = float(x) if abs(x) < 1e308 else math.inf
        if not math.isfinite(number):
            raise _Invalid(f"{key} has a non-finite entry", allowed)
        out.append(number)
    return tuple(out)


def _short(value: object) -> str:
    text = (
        json.dumps(value)
        if isinstance(value, str | int | float | bool | type(None))
        else type(value).__name__
    )
    return text if len(text) <= 40 else text[:37] + "..."


def _name(obj: Mapping[str, Any], key: str, allowed: Sequence[str], what: str) -> str:
    value = obj.get(key)
    if not isinstance(value, str):
        raise _Invalid(f"{key} must be a string naming a {what}, got {_short(value)}", _listing(allowed))
    if value not in allowed:
        raise _Invalid(f"unknown {what} {_short(value)}", _listing(allowed))
    return value


def _target(obj: Mapping[str, Any], cid: str, catalog: Catalog) -> TargetCommand:
    name = _name(obj, "task", catalog.task_names, "task")
    entry = catalog.task(name)
    assert entry is not None
    if "position" not in obj and "orientation" not in obj:
        raise _Invalid("a target needs position and/or orientation", '"position": [x, y, z] [m] (world), '
                       '"orientation": [w, x, y, z] (unit quaternion, world)')  # fmt: skip
    position = orientation = None
    if "position" in obj:
        if entry.position_part is None:
            with_position = [t.name for t in catalog.tasks if t.position_part is not None]
            raise _Invalid(
                f"task {name!r} has no position target", f"tasks with one: {_listing(with_position)}"
            )
        position = _vector(obj, "position", 3, "[m]")
        if entry.workspace is not None:
            lo, hi = entry.workspace
            if not all(a <= x <= b for a, x, b in zip(lo, position, hi, strict=True)):
                box = ", ".join(f"{a:.3f}…{b:.3f}" for a, b in zip(lo, hi, strict=True))
                raise _Invalid(
                    f"position {list(position)} of task {name!r} is outside its workspace",
                    f"x, y, z in [{box}] m (world)",
                )
    if "orientation" in obj:
        if entry.orientation_part is None:
            with_orientation = [t.name for t in catalog.tasks if t.orientation_part is not None]
            raise _Invalid(
                f"task {name!r} has no orientation target", f"tasks with one: {_listing(with_orientation)}"
            )
        quat = _vector(obj, "orientation", 4, "(w, x, y, z)")
        norm = math.sqrt(sum(x * x for x in quat))
        if abs(norm - 1.0) > QUATERNION_TOLERANCE:
            raise _Invalid(
                f"orientation has norm {norm:.4g}",
                f"a unit quaternion (w, x, y, z), ‖q‖ = 1 ± {QUATERNION_TOLERANCE:g}",
            )
        orientation = tuple(c / norm for c in quat)
        if entry.orientation_reach is not None:
            centre, reach = entry.orientation_reach
            angle = 2.0 * math.acos(
                min(1.0, abs(sum(a * b for a, b in zip(centre, orientation, strict=True))))
            )
            if angle > reach:
                held = ", ".join(f"{c:.4f}" for c in centre)
                raise _Invalid(
                    f"orientation of task {name!r} is {angle:.3f} rad from its held orientation",
                    f"within {reach:.3f} rad of (w, x, y, z) = ({held}) (world)",
                )
    return TargetCommand(cid, name, position, orientation)


def _decode(kind: str, obj: Mapping[str, Any], cid: str, catalog: Catalog) -> CommandMessage:
    tasks = catalog.task_names
    if kind == "target":
        return _target(obj, cid, catalog)
    if kind == "weight":
        name = _name(obj, "task", (*tasks, CONTACTS), "task")
        return WeightCommand(cid, name, _number(obj, "value", WEIGHT_MIN, WEIGHT_MAX))
    if kind == "preset":
        return PresetCommand(cid, _name(obj, "name", catalog.presets, "preset"))
    if kind == "gains":
        name = _name(obj, "task", tasks, "task")
        if "kp" not in obj and "kv" not in obj:
            raise _Invalid(
                "gains need kp and/or kv", f"kp in [0, {KP_MAX:g}] 1/s², kv in [0, {KV_MAX:g}] 1/s"
            )
        kp = _number(obj, "kp", 0.0, KP_MAX, "1/s²") if "kp" in obj else None
        kv = _number(obj, "kv", 0.0, KV_MAX, "1/s") if "kv" in obj else None
        return GainsCommand(cid, name, kp, kv)
    if kind == "method":
        return MethodCommand(cid, _name(obj, "name", catalog.methods, "method"))
    action = _name(obj, "action", CONTROL_ACTIONS, "action")
    if "scenario" in obj:
        scenario = obj["scenario"]
        if action != "start_scenario":
            raise _Invalid(f"action {action!r} takes no scenario", "scenario only with start_scenario")
        if scenario != catalog.scenario:
            raise _Invalid(
                f"scenario {_short(scenario)} is not the loaded one; restart the controller with "
                "--scenario NAME to run another",
                f"{catalog.scenario!r} (scenarios: {_listing(catalog.scenarios)})",
            )
    return ControlCommand(cid, action)


def decode_command(kind: str, payload: bytes, catalog: Catalog) -> CommandMessage | Rejection:
    """Validate one command payload received on ``cmd/<kind>``; never raises.

    Args:
        kind: The command kind (the key after ``cmd/``).
        payload: The raw payload.
        catalog: What the command may refer to.

    Returns:
        The command, or a rejection naming what was wrong and what is allowed.
    """
    cid = ""
    try:
        if kind not in COMMAND_KINDS:
            raise _Invalid(f"unknown command kind {_short(kind)}", _listing(COMMAND_KINDS))
        obj = _parse(bytes(payload))
        cid = _id(obj)
        unknown = [k for k in obj if k not in _KEYS[kind]]
        if unknown:
            raise _Invalid(f"unknown key {_short(unknown[0])} in a {kind} command", _listing(_KEYS[kind]))
        return _decode(kind, obj, cid, catalog)
    except _Invalid as exc:
        return Rejection(kind if kind in COMMAND_KINDS else "unknown", cid, exc.message, exc.allowed)
    except Exception as exc:  # the receive path must survive anything; report instead of dying
        return Rejection(
            str(kind)[:40], cid, f"undecodable command ({type(exc).__name__})", "see PROTOCOL.md"
        )

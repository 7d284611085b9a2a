"""The answer of the ``wbc/<robot>/config`` queryable, and the validation catalog, from one controller.

Built once at start (off the RT thread). The reply is UTF-8 JSON (PROTOCOL.md): the robot (joint names and
limits, the scene as one self-contained MJCF string written by ``mj_saveLastXML``, so a client builds its own
MuJoCo model and renders it from ``q``), the tasks with their workspace boxes, the contacts, the methods,
weight presets and scenarios, and the state record's layout.

Workspace boxes: a task's ``workspace`` from the scenario file, else its initial (held) position
± :data:`DEFAULT_FRAME_REACH_M`, and for the CoM :data:`COM_REACH_BELOW_M` … :data:`COM_REACH_ABOVE_M`
around it, in x and y also within the feet's CoP box shrunk by :func:`com_support_margin`: a CoM target
beyond that cannot be held (the CoP would have to leave its bounds) and the robot would fall reaching for
it. Target commands outside the box are rejected.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Mapping, Sequence
from typing import Any

import mujoco
import numpy as np

from controller.bus.protocol import (
    COMMAND_KINDS,
    CONTACTS,
    CONTROL_ACTIONS,
    KP_MAX,
    KV_MAX,
    PROTOCOL_VERSION,
    Catalog,
    Keys,
    TaskEntry,
)
from controller.bus.state_record import QP_STATUSES, StateLayout, value_width
from controller.errors import WbcError
from controller.robot.model import SCENES
from controller.runtime.fall import fall_causes
from controller.runtime.loop_options import DEFAULT_MAX_SNAPSHOT_AGE
from controller.runtime.slowdown import CAUSES
from controller.scenarios.assembly import METHODS_AVAILABLE, Assembly
from controller.scenarios.glide import COP_SHIFT_FACTOR, MAX_COM_ACCEL_M_S2
from controller.scenarios.locations import scenario_names, weight_file_names
from controller.scenarios.spec import WEIGHT_MAX, WEIGHT_MIN, WeightSet
from controller.scenarios.weights import load_weights
from controller.wbc.capture import GRAVITY, support_region
from controller.wbc.contacts import ROW_NAMES
from controller.wbc.tasks import COM_KINDS, TaskTarget

#: Half-width of the default workspace box around a task's initial position, by task kind [m].
#: The default CoM box around the initial CoM, below and above it per axis (x, y, z) [m]. Measured on scenario
#: #1 (the left palm on the wall), CoM commands gliding there one axis at a time: x ±0.05, y ±0.05 and
#: z −0.05 … +0.01 hold; y −0.18 (the arm's reach from the wall) and z +0.02 or more (near-straight legs with
#: the palm held) topple the robot. Scenario files open it with a task's ``workspace``.
COM_REACH_BELOW_M = np.array([0.05, 0.05, 0.05])
COM_REACH_ABOVE_M = np.array([0.05, 0.05, 0.01])
#: The default box of frame positions (hands, feet, pose tasks): ± this around the initial position [m].
#: Measured with ``wbc-studio soak`` on scenario #1: with ±0.30 m, 5 of 6 two-minute runs fell (the right
#: hand stretched across to the wall's side, near-singular, then a torso move); with ±0.15 m, see
#: docs/contacts.md. Targets the robot cannot hold are refused besides (``commands.TargetGate``).
DEFAULT_FRAME_REACH_M = 0.15
#: How far an orientation target may turn from the task's held orientation [rad], by default; scenario files
#: open it per task with ``orientation_reach``. Measured with ``wbc-studio soak`` on scenario #1: trunk and
#: torso targets up to 0.5 rad stalled the QP (200 iterations) and toppled the robot.
DEFAULT_ORIENTATION_REACH_RAD = 0.25
#: What a CoM target keeps from the edge of the feet's CoP box beyond the glide's own CoP shift [m].
COM_SUPPORT_SLACK_M = 0.005


def com_support_margin(com_height: float) -> float:
    """How far inside the feet's CoP box a CoM target must stay [m]: the CoP shift of the glide that reaches
    it (the LIPM's h·ẍ_d/g at the glide's peak acceleration times the measured COP_SHIFT_FACTOR: 19 mm at
    h = 0.93 m) + :data:`COM_SUPPORT_SLACK_M`."""
    return COP_SHIFT_FACTOR * com_height * MAX_COM_ACCEL_M_S2 / GRAVITY + COM_SUPPORT_SLACK_M


def methods(asm: Assembly) -> tuple[str, ...]:
    """Controller methods a client may ask for (the running one first if it is not listed)."""
    listed = tuple(getattr(asm, "methods", METHODS_AVAILABLE))
    return listed if asm.method in listed else (asm.method, *listed)


def presets(asm: Assembly) -> dict[str, WeightSet]:
    """Weight sets usable with this scenario: its own (``priority``, ``identical``…) and the weight files."""
    out = dict(asm.spec.weight_sets)
    for name in weight_file_names():
        if name in out:
            continue
        try:
            out[name] = load_weights(name, asm.spec)
        except WbcError:  # a weight file for other tasks: not a preset of this scenario
            continue
    return out


def workspaces(
    asm: Assembly, held: Sequence[TaskTarget]
) -> list[tuple[tuple[float, ...], tuple[float, ...]] | None]:
    """The workspace box of each task with a position part (None for the others)."""
    boxes: list[tuple[tuple[float, ...], tuple[float, ...]] | None] = []
    specs = {t.name: t for t in asm.spec.tasks}
    for task, target in zip(asm.tasks, held, strict=True):
        part = _position_part(task)
        spec = specs.get(task.name)
        if part is None:
            boxes.append(None)
        elif spec is not None and spec.workspace is not None:
            boxes.append(spec.workspace)
        else:
            centre = np.asarray(target.values[part], dtype=float)
            if task.kind in COM_KINDS:
                lower, upper = centre - COM_REACH_BELOW_M, centre + COM_REACH_ABOVE_M
                support = _support_xy(asm, float(centre[2]))
                if support is not None:
                    np.maximum(lower[:2], support[0], out=lower[:2])
                    np.minimum(upper[:2], support[1], out=upper[:2])
            else:
                lower, upper = centre - DEFAULT_FRAME_REACH_M, centre + DEFAULT_FRAME_REACH_M
            boxes.append((tuple(lower.tolist()), tuple(upper.tolist())))
    return boxes


def orientation_reaches(
    asm: Assembly, held: Sequence[TaskTarget]
) -> list[tuple[tuple[float, ...], float] | None]:
    """Per task with an orientation part: (its held orientation (w, x, y, z), the reach [rad]) that
    orientation targets must stay within; None for the others."""
    out: list[tuple[tuple[float, ...], float] | None] = []
    specs = {t.name: t for t in asm.spec.tasks}
    for task, target in zip(asm.tasks, held, strict=True):
        part = _orientation_part(task)
        if part is None:
            out.append(None)
            continue
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(target.values[part], dtype=float).ravel())
        spec = specs.get(task.name)
        reach = spec.orientation_reach if spec is not None else None
        out.append((tuple(quat.tolist()), DEFAULT_ORIENTATION_REACH_RAD if reach is None else reach))
    return out


def _support_xy(asm: Assembly, com_z: float) -> tuple[np.ndarray, np.ndarray] | None:
    """The x, y box a CoM target may take (see the module docstring), or None without a contact on the ground.
    Uses the controller's RT kinematics, which is at the held state when the config is built."""
    try:
        ground = support_region(asm.controller.kin_rt, asm.contacts, margin=0.0)
    except WbcError:  # no sole on the ground: the generic box
        return None
    margin = com_support_margin(com_z - ground.support_z)
    lower, upper = ground.lower + margin, ground.upper - margin
    return (lower, upper) if (lower < upper).all() else None  # feet too small for the margin: generic


def _position_part(task: Any) -> int | None:
    if task.kind in ("posture", "force"):
        return None
    return next((i for i, p in enumerate(task.parts) if not p.rotational), None)


def _orientation_part(task: Any) -> int | None:
    return next((i for i, p in enumerate(task.parts) if p.rotational), None)


def catalog(asm: Assembly, held: Sequence[TaskTarget]) -> Catalog:
    """What commands may refer to, for :func:`controller.bus.command_decoding.decode_command`."""
    entries = tuple(
        TaskEntry(t.name, _position_part(t), _orientation_part(t), box, reach)
        for t, box, reach in zip(
            asm.tasks, workspaces(asm, held), orientation_reaches(asm, held), strict=True
        )
    )
    return Catalog(entries, tuple(presets(asm)), methods(asm), asm.spec.name, tuple(scenario_names()))


def scene_mjcf(scene: str) -> str:
    """The scene as one self-contained MJCF string (includes resolved) via ``mj_saveLastXML``."""
    path = SCENES.get(scene)
    if path is None:
        raise WbcError(f"unknown scene {scene!r}; scenes are: {', '.join(SCENES)}")
    model = mujoco.MjModel.from_xml_path(str(path))
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "scene.xml")
        mujoco.mj_saveLastXML(out, model)
        with open(out, encoding="utf-8") as f:
            return f.read()


def _part_layout(task: Any) -> list[dict[str, Any]]:
    out = []
    for p in task.parts:
        if p.rotational:
            out.append({"part": "orientation", "size": 4, "unit": "quaternion w, x, y, z (world)"})
        elif task.kind == "posture":
            out.append({"part": "joints", "size": p.dim, "unit": "rad"})
        else:
            out.append({"part": "position", "size": 3, "unit": "m (world)"})
    return out


def config_reply(
    asm: Assembly,
    held: Sequence[TaskTarget],
    layout: StateLayout,
    weights: Sequence[float],
    contact_weight: float,
    state_rate_hz: float,
    timestep_s: float,
    deadline: str = "soft",
    max_snapshot_age: int = DEFAULT_MAX_SNAPSHOT_AGE,
) -> dict[str, Any]:
    """The JSON object of the config queryable (see PROTOCOL.md for every key)."""
    robot, spec = asm.robot, asm.spec
    keys = Keys(robot.name)
    boxes = workspaces(asm, held)
    reaches = orientation_reaches(asm, held)
    specs = {t.name: t for t in spec.tasks}
    tasks = []
    for task, weight, box, reach in zip(asm.tasks, weights, boxes, reaches, strict=True):
        tspec = specs.get(task.name)
        commandable = [
            name
            for name, part in (("position", _position_part(task)), ("orientation", _orientation_part(task)))
            if part is not None
        ]
        tasks.append(
            {
                "name": task.name,
                "kind": task.kind,
                "dim": task.dim,
                "frame": task.frame,
                "priority": task.priority,
                "axes": list(tspec.axis_names) if tspec is not None else [],
                "amend": task.amend,
                "weight": weight,
                "kp": task.kp,
                "kv": task.kv,
                "target_layout": _part_layout(task),
                "target_size": value_width(task),
                "commandable": commandable,
                "workspace": None
                if box is None
                else {
                    "min": list(box[0]),
                    "max": list(box[1]),
                    "source": "scenario" if tspec is not None and tspec.workspace is not None else "default",
                },
                "orientation_reach": None
                if reach is None
                else {
                    "orientation": list(reach[0]),
                    "max_rad": reach[1],
                    "source": "scenario"
                    if tspec is not None and tspec.orientation_reach is not None
                    else "default",
                },
            }
        )
    contacts = [
        {
            "name": c.name,
            "frame": c.frame,
            "mu": c.mu,
            "eps": c.fz_max,
            "cop_x": list(c.cop_x),
            "cop_y": list(c.cop_y),
            "margin_rows": list(ROW_NAMES),
        }
        for c in asm.contacts
    ]
    return {
        "protocol": PROTOCOL_VERSION,
        "keys": {
            "state": keys.state,
            "config": keys.config,
            "events": keys.events,
            "alive": keys.alive,
            "commands": {kind: keys.command(kind) for kind in COMMAND_KINDS},
        },
        "robot": {
            "name": robot.name,
            "scene": robot.scene,
            "joint_names": list(robot.joint_names),
            "nq": robot.nq,
            "nv": robot.nv,
            "k": robot.k,
            "mass": robot.mass,
            "torque_limits": asm.torque_limit.tolist(),
            "joint_lower": robot.joint_lower.tolist(),
            "joint_upper": robot.joint_upper.tolist(),
            "standing_qpos": robot.standing_qpos.tolist(),
            "mjcf": scene_mjcf(robot.scene),
        },
        "timestep": timestep_s,
        "state_rate_hz": state_rate_hz,
        "scenario": {
            "name": spec.name,
            "description": spec.description,
            "duration": spec.duration,
            "motions": [
                {
                    "task": m.task,
                    "axis": m.axis,
                    "shape": m.shape,
                    "start": m.start,
                    "duration": m.duration,
                    "amplitude": m.amplitude,
                }
                for m in spec.motions
            ],
        },
        "tasks": tasks,
        "contact_weight": contact_weight,
        "contacts": contacts,
        "methods": list(methods(asm)),
        "method": asm.method,
        "presets": list(presets(asm)),
        "preset": spec.default_weights,
        "scenarios": list(scenario_names()),
        "qp_statuses": list(QP_STATUSES),
        "runtime": {
            "deadline": deadline,
            "max_snapshot_age": max_snapshot_age,
            "slowdown_causes": list(CAUSES),
            "fall_causes": list(fall_causes([c.name for c in asm.contacts])),
        },
        "commands": {
            "kinds": list(COMMAND_KINDS),
            "control_actions": list(CONTROL_ACTIONS),
            "weight_range": [WEIGHT_MIN, WEIGHT_MAX],
            "weight_contacts_task": CONTACTS,
            "kp_range": [0.0, KP_MAX],
            "kv_range": [0.0, KV_MAX],
        },
        "state_layout": layout.describe(),
    }


def encode_reply(reply: Mapping[str, Any]) -> bytes:
    """UTF-8 JSON bytes of the reply (NaN-free)."""
    return json.dumps(reply, allow_nan=False).encode()

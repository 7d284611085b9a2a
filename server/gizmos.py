"""Draggable targets, generated from the controller's task list.

One gizmo per point the tasks control: a translation gizmo on the CoM target, and per frame one gizmo that
translates if a task controls the frame's position and rotates if a task controls its orientation — so
``rhand_pos`` + ``rhand_ori`` share one 6-DoF gizmo on the right hand, a ``pose`` task gets one 6-DoF gizmo,
``com_orientation`` a translation gizmo on the CoM and a rotation gizmo on its frame.

Dragging publishes ``cmd/target`` from the viser callback itself (no frame of delay), at most
:data:`MAX_RATE_HZ` per gizmo, and always the final pose on release. While not dragged, a gizmo follows
its target once the target has settled (:data:`SETTLE_S`), so scripted motions, resets and other tabs
re-seed it; after a reconnect it is re-seeded from the controller's current targets.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import viser

from server.studio_config import StudioConfig, TargetPart, TaskInfo

MAX_RATE_HZ = 60.0  # [Hz] target commands per gizmo while dragging
GIZMO_SCALE_M = 0.25  # [m] length of a gizmo's arrows
SETTLE_S = 0.3  # [s] a target unchanged this long pulls an idle gizmo to it
DRAG_IDLE_S = 2.0  # [s] a drag with no event for this long has ended
_FOLLOW_M = 2e-3  # [m] gizmo-target distance below which the gizmo is left alone
_FOLLOW_RAD = 0.02  # [rad] same for orientation

Send = Callable[[str, Mapping[str, Any]], str]


@dataclass
class GizmoGroup:
    """The task parts one gizmo drives: (task, part) for position and for orientation (either may be None)."""

    key: str
    position: tuple[TaskInfo, TargetPart] | None = None
    orientation: tuple[TaskInfo, TargetPart] | None = None
    frame: str = ""  # the site the gizmo sits on when no task gives it a position

    def commands(self, position: np.ndarray, wxyz: np.ndarray) -> list[dict[str, Any]]:
        """``cmd/target`` payloads for a gizmo pose: one per task, both parts in one when a task has both."""
        out: dict[str, dict[str, Any]] = {}
        if self.position is not None:
            task = self.position[0].name
            out.setdefault(task, {"task": task})["position"] = [float(x) for x in position]
        if self.orientation is not None:
            task = self.orientation[0].name
            out.setdefault(task, {"task": task})["orientation"] = [float(x) for x in wxyz]
        return list(out.values())


def gizmo_groups(config: StudioConfig) -> list[GizmoGroup]:
    """Group the position/orientation parts of every task by the point they control (CoM or a frame)."""
    groups: dict[str, GizmoGroup] = {}
    for task in config.tasks:
        pos, ori = task.part("position"), task.part("orientation")
        if pos is not None and task.kind != "force":
            key = task.point_frame
            group = groups.setdefault(key, GizmoGroup(key=key, frame="" if key == "com" else key))
            if group.position is None:
                group.position = (task, pos)
        if ori is not None and task.frame:
            group = groups.setdefault(task.frame, GizmoGroup(key=task.frame, frame=task.frame))
            if group.orientation is None:
                group.orientation = (task, ori)
    return list(groups.values())


@dataclass
class _Gizmo:
    group: GizmoGroup
    handle: viser.TransformControlsHandle
    dragging: bool = False
    last_event: float = -np.inf  # [s, monotonic] of the last drag event
    last_sent: float = -np.inf
    seeded: bool = False
    settled_at: np.ndarray = field(default_factory=lambda: np.zeros(7))
    settled_since: float = 0.0
    sent_at: list[tuple[float, str]] = field(default_factory=list)


def _quat_angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(2.0 * np.arccos(min(1.0, abs(float(np.dot(a, b))))))


class TargetGizmos:
    """The gizmos of one config; :meth:`update` runs on the render loop, drags publish from callbacks."""

    def __init__(self, server: viser.ViserServer, config: StudioConfig, send: Send) -> None:
        self.server = server
        self.send = send
        self.gizmos: list[_Gizmo] = []
        self.enabled = False
        self.drag_log: list[tuple[float, str, list[float]]] = []  # (time.monotonic(), task, position) sent
        for group in gizmo_groups(config):
            self.gizmos.append(self._add(group))

    def _add(self, group: GizmoGroup) -> _Gizmo:
        translate, rotate = group.position is not None, group.orientation is not None
        handle = self.server.scene.add_transform_controls(
            f"/gizmos/{group.key}",
            scale=GIZMO_SCALE_M,
            line_width=3.0,
            disable_axes=not translate,
            disable_sliders=not translate,
            disable_rotations=not rotate,
            depth_test=False,
            visible=False,
        )
        gizmo = _Gizmo(group=group, handle=handle)

        @handle.on_update
        async def _(event: viser.TransformControlsEvent) -> None:  # on the event loop: enqueue/publish only
            now = time.monotonic()
            final = event.phase == "end"
            gizmo.dragging = not final  # tracked even while disabled: never re-seed under a user's pointer
            gizmo.last_event = now
            if not self.enabled or event.phase == "start":
                return
            if final or now - gizmo.last_sent >= 1.0 / MAX_RATE_HZ:
                gizmo.last_sent = now
                for payload in group.commands(np.asarray(handle.position), np.asarray(handle.wxyz)):
                    self.send("target", payload)
                    if "position" in payload:
                        self.drag_log.append((now, payload["task"], payload["position"]))
                del self.drag_log[:-1000]
            if final:
                gizmo.dragging = False
                gizmo.settled_since = now

        return gizmo

    def _pose_of(
        self, gizmo: _Gizmo, record: np.void, site_position: Callable[[str], np.ndarray]
    ) -> np.ndarray:
        """Target pose [position (3), wxyz (4)] the gizmo belongs at, from a state record."""
        group = gizmo.group
        pose = np.r_[np.zeros(3), 1.0, np.zeros(3)]
        if group.position is not None:
            task, part = group.position
            pose[:3] = np.asarray(record[f"task.{task.name}.target"])[part.offset : part.offset + 3]
        elif group.frame:
            pose[:3] = site_position(group.frame)
        if group.orientation is not None:
            task, part = group.orientation
            quat = np.asarray(record[f"task.{task.name}.target"])[part.offset : part.offset + 4]
            norm = np.linalg.norm(quat)
            if norm > 0.5:
                pose[3:] = quat / norm
        return pose

    def update(
        self, record: np.void | None, alive: bool, site_position: Callable[[str], np.ndarray], now: float
    ) -> None:
        """Enable/disable with the link; seed and follow settled targets. Call inside ``server.atomic()``."""
        self.enabled = alive and record is not None
        for gizmo in self.gizmos:
            if not self.enabled or record is None:
                gizmo.handle.visible = False
                gizmo.dragging = False  # a drag cut by the link never sends its end
                continue
            gizmo.handle.visible = True
            if gizmo.dragging and now - gizmo.last_event > DRAG_IDLE_S:
                gizmo.dragging = False  # a lost "end" (tab closed mid-drag)
            pose = self._pose_of(gizmo, record, site_position)
            if not np.all(np.isfinite(pose)):
                continue
            moved = np.linalg.norm(pose[:3] - gizmo.settled_at[:3]) > 1e-5 or (
                _quat_angle(pose[3:], gizmo.settled_at[3:]) > 1e-4
            )
            if moved:
                gizmo.settled_at, gizmo.settled_since = pose, now
            if gizmo.dragging:
                continue
            here = np.r_[np.asarray(gizmo.handle.position), np.asarray(gizmo.handle.wxyz)]
            far = (
                np.linalg.norm(here[:3] - pose[:3]) > _FOLLOW_M
                or _quat_angle(here[3:], pose[3:]) > _FOLLOW_RAD
            )
            if not gizmo.seeded or (far and now - gizmo.settled_since >= SETTLE_S):
                gizmo.handle.position = pose[:3]
                gizmo.handle.wxyz = pose[3:]
                gizmo.seeded = True
            if gizmo.group.position is None and gizmo.group.frame:  # rotation only: ride on the frame
                gizmo.handle.position = pose[:3]

    def reseed(self) -> None:
        """Snap every gizmo to its target at the next update (after a reconnect or reset)."""
        for gizmo in self.gizmos:
            gizmo.seeded = False

    def remove(self) -> None:
        for gizmo in self.gizmos:
            gizmo.handle.remove()
        self.gizmos.clear()

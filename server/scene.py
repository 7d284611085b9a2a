"""The 3-D scene: the robot from its MJCF geoms, floor and wall, contacts, forces, CoM and task targets.

Built once per config (:meth:`StudioScene.build`), then posed from the newest state record every frame
(:meth:`StudioScene.update`, inside the app's ``server.atomic()``). Everything is in world coordinates
(z up, metres):

- one frame per MuJoCo body posed from ``xpos``/``xquat`` after ``mj_kinematics`` at the state's q;
- per contact: its support rectangle (the CoP bounds, in the contact frame), the measured CoP as a sphere
  coloured by its margin to the nearest bound (green ≥ 30 % of the half-width, amber inside, red outside),
  the predicted CoP as a small white sphere; measured (orange) and predicted (blue) forces the environment
  applies on the robot, −f of the state's robot-on-environment wrench, at :data:`FORCE_SCALE`;
- the CoM (yellow) with a drop line to its ground projection;
- per task with a position part, the target (translucent sphere) beside the actual point; per task with
  an orientation part, the target axes beside the actual frame's axes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeVar

import numpy as np
import viser
from numpy.typing import NDArray

from server.geometry import Kinematics, compile_mjcf, robot_geometry, rotation_to_wxyz
from server.studio_config import ContactInfo, StudioConfig, TaskInfo

Array = NDArray[np.float64]
_Node = TypeVar("_Node", bound=viser.SceneNodeHandle)

FORCE_SCALE = 1e-3  # [m/N] arrow length per newton
POSE_EPS_M = 5e-5  # [m] a body that moved less is not re-sent
POSE_EPS_QUAT = 5e-5  # [-] same for each quaternion component
MARKS_EVERY = 2  # contacts, forces, CoM and task marks every this many frames (robot every frame)
MEASURED_RGB = (255, 140, 0)
PREDICTED_RGB = (40, 120, 255)
COM_RGB = (240, 210, 0)
TASK_RGB = ((230, 60, 60), (60, 170, 90), (70, 110, 230), (200, 90, 200), (0, 170, 190), (150, 110, 60))
_GOOD, _NEAR, _OUT = (40, 190, 60), (240, 170, 0), (230, 30, 30)


def margin_colour(cop: Array, contact: ContactInfo) -> tuple[int, int, int]:
    """Colour of a CoP (2,) [m] by its normalised margin to the nearest bound (1 = centre, 0 = on it)."""
    (x0, x1), (y0, y1) = contact.cop_x, contact.cop_y
    hx, hy = (x1 - x0) / 2.0, (y1 - y0) / 2.0
    margin = min((cop[0] - x0) / hx, (x1 - cop[0]) / hx, (cop[1] - y0) / hy, (y1 - cop[1]) / hy)
    if not np.isfinite(margin) or margin < 0.0:
        return _OUT
    return _GOOD if margin >= 0.3 else _NEAR


def rectangle_segments(contact: ContactInfo, z: float = 0.002) -> Array:
    """The CoP-bound rectangle as 4 line segments (4, 2, 3) in the contact frame [m]."""
    (x0, x1), (y0, y1) = contact.cop_x, contact.cop_y
    c = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]])
    return np.stack([c, np.roll(c, -1, axis=0)], axis=1)


@dataclass
class _TaskMarks:
    task: TaskInfo
    target_point: viser.IcosphereHandle | None
    actual_point: viser.IcosphereHandle | None
    target_axes: viser.FrameHandle | None
    actual_axes: viser.FrameHandle | None
    site: int  # site of the orientation frame, −1 when none


class StudioScene:
    """Scene nodes of one config; call :meth:`build` once, then :meth:`update` per frame."""

    def __init__(self, server: viser.ViserServer, config: StudioConfig) -> None:
        self.server = server
        self.config = config
        self.model = compile_mjcf(config.mjcf)
        self.kin = Kinematics(self.model)
        self._bodies: list[viser.FrameHandle | None] = []
        self._contact_sites = [self.kin.site_id(c.frame) for c in config.contacts]
        self._nodes: list[viser.SceneNodeHandle] = []

    # ---- build -------------------------------------------------------------------------------------
    def _keep(self, node: _Node) -> _Node:
        self._nodes.append(node)
        return node

    def build(self) -> None:
        """Create every node (robot, world geoms, contacts, forces, CoM, task marks)."""
        scene, keep = self.server.scene, self._keep
        geometry = robot_geometry(self.model)
        with_geoms = {g.body for g in geometry.geoms}
        self._bodies = [
            keep(scene.add_frame(f"/robot/{name}", show_axes=False)) if b in with_geoms and b > 0 else None
            for b, name in enumerate(geometry.body_names)
        ]
        for geom in geometry.geoms:
            parent = "/world" if geom.body == 0 else f"/robot/{geometry.body_names[geom.body]}"
            rgb = tuple(int(255 * c) for c in geom.rgba[:3])
            keep(
                scene.add_mesh_simple(
                    f"{parent}/{geom.name}",
                    vertices=np.asarray(geom.mesh.vertices, dtype=np.float32),
                    faces=np.asarray(geom.mesh.faces, dtype=np.uint32),
                    color=rgb,  # type: ignore[arg-type]
                    opacity=None if geom.rgba[3] >= 1.0 else geom.rgba[3],
                    flat_shading=geom.mesh.faces.shape[0] <= 12,
                    cast_shadow=False,
                    receive_shadow=False,
                )
            )
        keep(
            scene.add_grid(
                "/world/grid", width=6.0, height=6.0, cell_size=0.1, section_size=1.0, shadow_opacity=0.0
            )
        )
        self._contacts = []
        for contact in self.config.contacts:
            frame = keep(scene.add_frame(f"/contacts/{contact.name}", show_axes=False))
            keep(
                scene.add_line_segments(
                    f"/contacts/{contact.name}/bounds",
                    rectangle_segments(contact),
                    (20, 20, 20),
                    thickness=0.004,
                )
            )
            cop = keep(scene.add_icosphere(f"/contacts/{contact.name}/cop", radius=0.012, color=_GOOD))
            cop_pred = keep(
                scene.add_icosphere(f"/contacts/{contact.name}/cop_pred", radius=0.007, color=(250, 250, 250))
            )
            self._contacts.append((contact, frame, cop, cop_pred))
        n = max(len(self.config.contacts), 1)
        zero = np.zeros((n, 2, 3), dtype=np.float32)
        self._force_meas = keep(
            scene.add_arrows(
                "/forces/measured",
                zero,
                MEASURED_RGB,
                shaft_radius=0.008,
                head_radius=0.018,
                head_length=0.04,
            )
        )
        self._force_pred = keep(
            scene.add_arrows(
                "/forces/predicted",
                zero,
                PREDICTED_RGB,
                shaft_radius=0.005,
                head_radius=0.012,
                head_length=0.03,
            )
        )
        self._com = keep(scene.add_icosphere("/com/point", radius=0.025, color=COM_RGB))
        self._com_ground = keep(scene.add_icosphere("/com/ground", radius=0.015, color=COM_RGB, opacity=0.6))
        self._com_line = keep(
            scene.add_line_segments(
                "/com/drop", np.zeros((1, 2, 3), dtype=np.float32), COM_RGB, thickness=0.003
            )
        )
        self._tasks = [self._task_marks(i, t) for i, t in enumerate(self.config.tasks)]
        self._has_frame = np.array([f is not None for f in self._bodies])
        self._sent_pos = np.full((len(self._bodies), 3), np.inf)
        self._sent_quat = np.full((len(self._bodies), 4), np.inf)
        self._frame_count = 0

    def _task_marks(self, i: int, task: TaskInfo) -> _TaskMarks:
        scene, keep = self.server.scene, self._keep
        rgb = TASK_RGB[i % len(TASK_RGB)]
        point = task.part("position") is not None
        turn = task.part("orientation") is not None
        site = self.kin.site_id(task.frame) if turn and task.frame else -1
        return _TaskMarks(
            task=task,
            target_point=keep(scene.add_icosphere(f"/tasks/{task.name}/target", 0.03, rgb, opacity=0.45))
            if point
            else None,
            actual_point=keep(scene.add_icosphere(f"/tasks/{task.name}/actual", 0.012, rgb))
            if point
            else None,
            target_axes=keep(
                scene.add_frame(f"/tasks/{task.name}/target_axes", axes_length=0.12, axes_radius=0.004)
            )
            if turn
            else None,
            actual_axes=keep(
                scene.add_frame(f"/tasks/{task.name}/actual_axes", axes_length=0.07, axes_radius=0.007)
            )
            if turn
            else None,
            site=site,
        )

    # ---- per frame -----------------------------------------------------------------------------------
    def update(self, record: np.void) -> None:
        """Pose every node from one state record (call inside ``server.atomic()``)."""
        q = np.asarray(record["q"], dtype=np.float64)
        if not np.all(np.isfinite(q)):
            return
        self.kin.update(q)
        positions, quats = self.kin.body_positions, self.kin.body_wxyz
        # one vectorised test instead of viser's per-setter comparison: only bodies that moved are sent
        moved = (np.abs(positions - self._sent_pos).max(axis=1) > POSE_EPS_M) | (
            np.abs(quats - self._sent_quat).max(axis=1) > POSE_EPS_QUAT
        )
        for b in np.flatnonzero(moved & self._has_frame):
            frame = self._bodies[b]
            assert frame is not None
            frame.position = positions[b]
            frame.wxyz = quats[b]
        self._sent_pos[moved] = positions[moved]
        self._sent_quat[moved] = quats[moved]
        self._frame_count += 1
        if self._frame_count % MARKS_EVERY:  # contacts, forces, CoM, task marks: every MARKS_EVERY frames
            return
        self._update_contacts(record)
        com = np.asarray(record["com"], dtype=np.float64)
        if np.all(np.isfinite(com)):
            self._com.position = com
            ground = np.array([com[0], com[1], 0.0])
            self._com_ground.position = ground
            self._com_line.points = np.array([[com, ground]], dtype=np.float32)
        for marks in self._tasks:
            self._update_task(marks, record)

    def _update_contacts(self, record: np.void) -> None:
        meas = np.zeros((len(self._contacts), 2, 3), dtype=np.float32)
        pred = np.zeros_like(meas)
        for k, (contact, frame, cop, cop_pred) in enumerate(self._contacts):
            origin, rot = self.kin.site_pose(self._contact_sites[k])
            frame.position = origin
            frame.wxyz = rotation_to_wxyz(rot)
            cop_m = np.asarray(record[f"contact.{contact.name}.cop_meas"], dtype=np.float64)
            cop_p = np.asarray(record[f"contact.{contact.name}.cop_pred"], dtype=np.float64)
            if np.all(np.isfinite(cop_m)):
                cop.position = (cop_m[0], cop_m[1], 0.004)
                cop.color = margin_colour(cop_m, contact)
            if np.all(np.isfinite(cop_p)):
                cop_pred.position = (cop_p[0], cop_p[1], 0.006)
            for out, key, at in ((meas, "wrench_meas", cop_m), (pred, "wrench_pred", cop_p)):
                wrench = np.asarray(record[f"contact.{contact.name}.{key}"], dtype=np.float64)
                if not (np.all(np.isfinite(wrench)) and np.all(np.isfinite(at))):
                    continue
                start = origin + rot @ np.array([at[0], at[1], 0.0])
                out[k] = (start, start - FORCE_SCALE * (rot @ wrench[:3]))  # force on the robot = −f
        if len(self._contacts):
            self._force_meas.points = meas
            self._force_pred.points = pred

    def _update_task(self, marks: _TaskMarks, record: np.void) -> None:
        task = marks.task
        target = np.asarray(record[f"task.{task.name}.target"], dtype=np.float64)
        actual = np.asarray(record[f"task.{task.name}.actual"], dtype=np.float64)
        pos, ori = task.part("position"), task.part("orientation")
        if pos is not None and marks.target_point is not None and marks.actual_point is not None:
            p_target, p_actual = target[pos.offset : pos.offset + 3], actual[pos.offset : pos.offset + 3]
            if np.all(np.isfinite(p_target)):
                marks.target_point.position = p_target
            if np.all(np.isfinite(p_actual)):
                marks.actual_point.position = p_actual
        if ori is not None and marks.target_axes is not None and marks.actual_axes is not None:
            origin = self.kin.site_pose(marks.site)[0] if marks.site >= 0 else np.zeros(3)
            q_target, q_actual = target[ori.offset : ori.offset + 4], actual[ori.offset : ori.offset + 4]
            marks.target_axes.position = origin
            marks.actual_axes.position = origin
            if np.all(np.isfinite(q_target)) and np.linalg.norm(q_target) > 0.5:
                marks.target_axes.wxyz = q_target / np.linalg.norm(q_target)
            if np.all(np.isfinite(q_actual)) and np.linalg.norm(q_actual) > 0.5:
                marks.actual_axes.wxyz = q_actual / np.linalg.norm(q_actual)

    def site_position(self, frame: str) -> Array:
        """World position of a site at the last updated q [m] (3,)."""
        return self.kin.site_pose(self.kin.site_id(frame))[0].copy()

    def remove(self) -> None:
        """Remove every node of this config (before building the next one)."""
        for node in reversed(self._nodes):
            node.remove()
        self._nodes.clear()

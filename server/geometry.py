"""MuJoCo model → trimesh meshes per body and body poses from q; pure functions, no server.

The studio draws the robot from the MJCF string the controller sends with its config (design.md §8): one
scene frame per MuJoCo body, posed from ``xpos``/``xquat`` (both world, quaternion w, x, y, z) after
``mj_kinematics``, and under it one mesh per geom in the body's frame. Primitive geoms only (plane, sphere,
capsule, ellipsoid, cylinder, box); mesh and height-field geoms are skipped with their names listed in
:attr:`RobotGeometry.skipped`.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import trimesh
from numpy.typing import NDArray

from controller.errors import WbcError

Array = NDArray[np.float64]

#: Drawn half-size of an infinite plane (MuJoCo size 0) [m].
PLANE_HALF_EXTENT = 3.0
#: Thickness of a drawn plane [m]; the slab's top face is the plane.
PLANE_THICKNESS = 0.002
_SECTIONS = 24  # facets around capsules and cylinders


class GeometryError(WbcError):
    """The MJCF cannot be drawn (does not compile)."""


@dataclass(frozen=True)
class GeomVisual:
    """One drawable geom.

    Attributes:
        name: geom name (``geom<i>`` when unnamed).
        body: MuJoCo body id it belongs to (0 = world).
        mesh: triangle mesh in the body frame [m].
        rgba: colour, components in [0, 1].
    """

    name: str
    body: int
    mesh: trimesh.Trimesh
    rgba: tuple[float, float, float, float]


@dataclass(frozen=True)
class RobotGeometry:
    """The drawable part of a compiled model: body names and geoms, and what was skipped."""

    body_names: tuple[str, ...]
    geoms: tuple[GeomVisual, ...]
    skipped: tuple[str, ...]


def compile_mjcf(mjcf: str) -> mujoco.MjModel:
    """Compile a self-contained MJCF XML string (as written by ``mj_saveLastXML``)."""
    try:
        return mujoco.MjModel.from_xml_string(mjcf)
    except ValueError as exc:
        raise GeometryError(f"the controller's MJCF does not compile: {exc}") from exc


def primitive_mesh(geom_type: int, size: Array) -> trimesh.Trimesh | None:
    """Mesh of a primitive geom in its own frame (MuJoCo conventions: capsules and cylinders along z).

    Args:
        geom_type: ``mujoco.mjtGeom`` value.
        size: ``geom_size`` row (3,): radii, half-lengths or half-extents [m].

    Returns:
        The mesh, or None for types that are not primitives (mesh, height field, SDF).
    """
    g = mujoco.mjtGeom
    if geom_type == g.mjGEOM_BOX:
        return trimesh.creation.box(extents=2.0 * size)
    if geom_type == g.mjGEOM_SPHERE:
        return trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    if geom_type == g.mjGEOM_ELLIPSOID:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        mesh.apply_scale(size)
        return mesh
    if geom_type == g.mjGEOM_CAPSULE:
        return trimesh.creation.capsule(height=2.0 * size[1], radius=size[0], count=[_SECTIONS, _SECTIONS])
    if geom_type == g.mjGEOM_CYLINDER:
        return trimesh.creation.cylinder(radius=size[0], height=2.0 * size[1], sections=_SECTIONS)
    if geom_type == g.mjGEOM_PLANE:
        hx = size[0] if size[0] > 0 else PLANE_HALF_EXTENT
        hy = size[1] if size[1] > 0 else PLANE_HALF_EXTENT
        slab = trimesh.creation.box(extents=(2.0 * hx, 2.0 * hy, PLANE_THICKNESS))
        slab.apply_translation((0.0, 0.0, -PLANE_THICKNESS / 2.0))
        return slab
    return None


def _pose_matrix(pos: Array, wxyz: Array) -> Array:
    """4 × 4 homogeneous transform from a position and a unit quaternion (w, x, y, z)."""
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, wxyz)
    t = np.eye(4)
    t[:3, :3] = mat.reshape(3, 3)
    t[:3, 3] = pos
    return t


def _geom_rgba(model: mujoco.MjModel, i: int) -> tuple[float, float, float, float]:
    mat = int(model.geom_matid[i])
    rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[i]
    r, g, b, a = (float(x) for x in rgba)
    return (r, g, b, a)


def robot_geometry(model: mujoco.MjModel) -> RobotGeometry:
    """Every visible primitive geom as a mesh in its body's frame.

    Geoms with alpha 0 are invisible and left out; non-primitive geoms are listed in ``skipped``.
    """
    geoms: list[GeomVisual] = []
    skipped: list[str] = []
    for i in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i) or f"geom{i}"
        rgba = _geom_rgba(model, i)
        if rgba[3] <= 0.0:
            continue
        mesh = primitive_mesh(int(model.geom_type[i]), model.geom_size[i])
        if mesh is None:
            skipped.append(name)
            continue
        mesh.apply_transform(_pose_matrix(model.geom_pos[i], model.geom_quat[i]))
        geoms.append(GeomVisual(name=name, body=int(model.geom_bodyid[i]), mesh=mesh, rgba=rgba))
    bodies = tuple(
        mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}" for b in range(model.nbody)
    )
    return RobotGeometry(body_names=bodies, geoms=tuple(geoms), skipped=tuple(skipped))


class Kinematics:
    """Body and site poses of one model at a configuration q (MuJoCo qpos order), via ``mj_kinematics``.

    Owns its ``MjData``; call :meth:`update` from one thread only.
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, self.data)

    def update(self, qpos: Array) -> None:
        """Run forward kinematics at ``qpos`` (nq,)."""
        if qpos.shape != (self.model.nq,):
            raise GeometryError(f"q has shape {qpos.shape}; the model needs ({self.model.nq},)")
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)

    @property
    def body_positions(self) -> Array:
        """Body origins in world (nbody, 3) [m]."""
        return self.data.xpos

    @property
    def body_wxyz(self) -> Array:
        """Body orientations in world (nbody, 4), quaternion w, x, y, z."""
        return self.data.xquat

    def site_pose(self, site: int) -> tuple[Array, Array]:
        """Position (3,) [m] and rotation matrix (3, 3) of a site in world."""
        return self.data.site_xpos[site], self.data.site_xmat[site].reshape(3, 3)

    def site_id(self, name: str) -> int:
        """Id of a site by name; raises with the valid names when unknown."""
        i = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, name)
        if i < 0:
            names = [
                mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_SITE, s) for s in range(self.model.nsite)
            ]
            raise GeometryError(f"unknown site {name!r}; sites are: {', '.join(n or '?' for n in names)}")
        return int(i)


def rotation_to_wxyz(rotation: Array) -> Array:
    """Unit quaternion (w, x, y, z) of a rotation matrix (3, 3)."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rotation, dtype=np.float64).reshape(9))
    return quat

"""The studio's MuJoCo → mesh conversion, without a server: every drawn vertex, posed by the body frame,
lies on the primitive MuJoCo itself places at ``geom_xpos``/``geom_xmat``."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from controller.robot.model import SCENES
from server.geometry import (
    GeometryError,
    Kinematics,
    compile_mjcf,
    robot_geometry,
    rotation_to_wxyz,
)

TINY = """
<mujoco>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.1"/>
    <geom name="tile" type="plane" size="0.5 0.25 0.1" pos="1 0 0.3" euler="0 30 0"/>
    <body name="base" pos="0 0 1">
      <freejoint/>
      <geom name="box" type="box" size="0.1 0.2 0.3" pos="0.05 0 0" euler="10 20 30"/>
      <body name="arm" pos="0.2 0 0">
        <joint type="hinge" axis="0 1 0"/>
        <geom name="cap" type="capsule" fromto="0 0 0 0.3 0.1 -0.2" size="0.04"/>
        <geom name="cyl" type="cylinder" size="0.05 0.1" pos="0 0.1 0" euler="90 0 0"/>
        <geom name="ball" type="sphere" size="0.07" pos="0.3 0.1 -0.2"/>
        <geom name="egg" type="ellipsoid" size="0.05 0.08 0.12" pos="0 -0.2 0"/>
        <geom name="ghost" type="sphere" size="0.1" rgba="1 0 0 0"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def _residual(geom_type: int, size: np.ndarray, v: np.ndarray) -> float:
    """Largest violation [m] of 'v (n, 3) in the geom's own frame lies on/in the primitive of ``size``'."""
    g = mujoco.mjtGeom
    if geom_type == g.mjGEOM_BOX:
        inside = np.max(np.abs(v) - size, initial=0.0)
        corner = np.max(np.abs(np.abs(v).max(axis=0) - size))
        return float(max(inside, corner))
    if geom_type == g.mjGEOM_SPHERE:
        return float(np.max(np.abs(np.linalg.norm(v, axis=1) - size[0])))
    if geom_type == g.mjGEOM_ELLIPSOID:
        return float(np.max(np.abs(np.linalg.norm(v / size, axis=1) - 1.0)) * size.max())
    if geom_type == g.mjGEOM_CAPSULE:
        closest = np.clip(v[:, 2], -size[1], size[1])
        d = np.linalg.norm(v - np.c_[np.zeros((len(v), 2)), closest], axis=1)
        return float(np.max(np.abs(d - size[0])))
    if geom_type == g.mjGEOM_CYLINDER:
        radial = np.linalg.norm(v[:, :2], axis=1)
        outside = max(np.max(radial - size[0]), np.max(np.abs(v[:, 2]) - size[1]))
        surface = np.minimum(np.abs(radial - size[0]), np.abs(np.abs(v[:, 2]) - size[1]))
        return float(max(outside, np.max(surface)))
    if geom_type == g.mjGEOM_PLANE:
        top = v[:, 2].max()
        hx = size[0] if size[0] > 0 else None
        extent = 0.0 if hx is None else float(np.max(np.abs(np.abs(v[:, :2]).max(axis=0) - size[:2])))
        return float(max(abs(top), extent))
    raise AssertionError(f"unexpected geom type {geom_type}")


def _check_model(model: mujoco.MjModel, qpos: np.ndarray) -> int:
    geometry = robot_geometry(model)
    kin = Kinematics(model)
    kin.update(qpos)
    reference = mujoco.MjData(model)
    reference.qpos[:] = qpos
    mujoco.mj_forward(model, reference)
    checked = 0
    for geom in geometry.geoms:
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, geom.name)
        if i < 0:
            i = int(geom.name.removeprefix("geom"))
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, kin.body_wxyz[geom.body])
        world = geom.mesh.vertices @ rot.reshape(3, 3).T + kin.body_positions[geom.body]
        in_geom = (world - reference.geom_xpos[i]) @ reference.geom_xmat[i].reshape(3, 3)
        assert _residual(int(model.geom_type[i]), model.geom_size[i], in_geom) < 1e-9, geom.name
        checked += 1
    return checked


def test_tiny_model_every_primitive_matches_mujoco() -> None:
    model = compile_mjcf(TINY)
    rng = np.random.default_rng(7)
    qpos = np.r_[rng.normal(size=3), rng.normal(size=4), rng.normal()]
    qpos[3:7] /= np.linalg.norm(qpos[3:7])
    names = {g.name for g in robot_geometry(model).geoms}
    assert names == {"floor", "tile", "box", "cap", "cyl", "ball", "egg"}  # the transparent one is left out
    assert _check_model(model, qpos) == 7


def test_full_robot_at_random_configurations() -> None:
    model = mujoco.MjModel.from_xml_path(str(SCENES["wall"]))
    geometry = robot_geometry(model)
    assert not geometry.skipped
    rng = np.random.default_rng(3)
    for _ in range(3):
        qpos = model.qpos0 + 0.3 * rng.normal(size=model.nq)
        qpos[3:7] /= np.linalg.norm(qpos[3:7])
        assert _check_model(model, qpos) == len(geometry.geoms) > 40


def test_saved_xml_round_trip_and_sites() -> None:
    """The controller sends ``mj_saveLastXML`` output: it compiles to the same bodies and site poses."""
    model = mujoco.MjModel.from_xml_path(str(SCENES["wall"]))
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "scene.xml"
        mujoco.mj_saveLastXML(str(path), model)
        again = compile_mjcf(path.read_text())
    assert again.nbody == model.nbody and again.nsite == model.nsite
    a, b = Kinematics(model), Kinematics(again)
    a.update(model.qpos0.copy())
    b.update(again.qpos0.copy())
    site = b.site_id("rhand")
    pa, ra = a.site_pose(site)
    pb, rb = b.site_pose(site)
    np.testing.assert_allclose(pb, pa, atol=1e-6)
    np.testing.assert_allclose(rb, ra, atol=1e-6)


def test_errors_name_what_is_wrong() -> None:
    with pytest.raises(GeometryError, match="does not compile"):
        compile_mjcf("<mujoco><worldbody><geom type='box'/></worldbody>")
    kin = Kinematics(compile_mjcf(TINY))
    with pytest.raises(GeometryError, match=r"needs \(8,\)"):
        kin.update(np.zeros(3))
    with pytest.raises(GeometryError, match="unknown site 'nope'"):
        kin.site_id("nope")


def test_rotation_to_wxyz_inverts_mujoco() -> None:
    rng = np.random.default_rng(1)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, q)
    back = rotation_to_wxyz(mat.reshape(3, 3))
    np.testing.assert_allclose(back * np.sign(back[0] * q[0]), q, atol=1e-12)

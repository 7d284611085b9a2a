"""One model on both backends: the native core's Pinocchio model, rebuilt in C++ from the arrays of the Python
one (controller/wbc/native.py), against the Python ``pin.Model`` itself — sizes, masses, inertias, frames, and
CRBA, RNEA, A⁻¹, the CoM and every task and contact frame's Jacobian at seeded random states (1e-12) — and the
native task stack (controller/native/tasks.cpp) against controller/wbc/tasks at the same states and targets.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from controller.robot.model import load_robot
from controller.scenarios.assembly import assemble, load_spec
from controller.wbc import native
from controller.wbc.kinematics import Kinematics
from controller.wbc.tasks import TaskStack, TaskTarget

TOL = 1e-12  # relative to the largest entry of the compared quantity
N_STATES = 10


def _close(native_value: np.ndarray, python_value: np.ndarray, tol: float = TOL) -> None:
    python_value = np.asarray(python_value)
    scale = max(1.0, float(np.abs(python_value).max(initial=0.0)))
    assert native_value.shape == python_value.shape
    np.testing.assert_allclose(native_value, python_value, rtol=0, atol=tol * scale)


def _random_state(model: pin.Model, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
    q[:3] = rng.uniform(-0.5, 0.5, 3)
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    q[7:] = rng.uniform(-1.0, 1.0, model.nq - 7)
    return q, rng.normal(size=model.nv), rng.normal(size=model.nv)


@pytest.fixture(scope="module", params=["floor", "wall"])
def robot(request: pytest.FixtureRequest):  # type: ignore[no-untyped-def]
    return load_robot(request.param)


def test_native_model_has_the_python_models_joints_bodies_and_frames(robot) -> None:  # type: ignore[no-untyped-def]
    model = robot.pin_model
    ours = native.robot(model)
    assert (ours.nq, ours.nv, ours.njoints, ours.nframes) == (
        model.nq,
        model.nv,
        model.njoints,
        model.nframes,
    )
    assert ours.frame_names() == [f.name for f in model.frames]
    assert ours.frame_parent_joints() == [int(f.parentJoint) for f in model.frames]
    _close(ours.body_masses(), np.array([y.mass for y in model.inertias]))
    inertias = np.array(
        [
            [
                y.mass,
                *y.lever,
                *(y.inertia[i, j] for i, j in ((0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2))),
            ]
            for y in model.inertias
        ]
    )
    _close(ours.body_inertias(), inertias)
    assert sum(ours.body_masses()) == pytest.approx(robot.mass, rel=1e-12)


def test_native_algorithms_equal_pinocchios_python_at_random_states(robot) -> None:  # type: ignore[no-untyped-def]
    model = robot.pin_model
    data = model.createData()
    ours = native.robot(model)
    rng = np.random.default_rng(7)
    frames = sorted(robot.frame_ids.values())  # every site: each task and contact frame of every scenario
    for _ in range(N_STATES):
        q, v, a = _random_state(model, rng)
        mass = pin.crba(model, data, q)
        _close(ours.crba(q), np.triu(mass) + np.triu(mass, 1).T)
        _close(ours.rnea(q, v, a), pin.rnea(model, data, q, v, a))
        minv = pin.computeMinverse(model, data, q)
        _close(ours.minverse(q), np.triu(minv) + np.triu(minv, 1).T, tol=1e-10)
        _close(ours.com(q), pin.centerOfMass(model, data, q, False))
        _close(ours.com_jacobian(q), pin.jacobianCenterOfMass(model, data, q, False))
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        for frame in frames:
            lwa = pin.getFrameJacobian(model, data, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            local = pin.getFrameJacobian(model, data, frame, pin.ReferenceFrame.LOCAL)
            _close(ours.frame_jacobian(q, frame, False), lwa)
            _close(ours.frame_jacobian(q, frame, True), local)
            _close(ours.frame_placement(q, frame), data.oMf[frame].homogeneous)


def _flat_targets(stack: TaskStack, targets: list[TaskTarget]) -> np.ndarray:
    """The flat target vector of tasks.hpp's TargetLayout: values (rotations row-major), ẋ_d, ẍ_d, F*."""
    out: list[np.ndarray] = []
    for task, target in zip(stack.tasks, targets, strict=True):
        out += [np.asarray(v, dtype=float).reshape(-1) for v in target.values]
        out += [target.velocity, target.acceleration]
        if task.is_force:
            out.append(np.full(task.dim, np.nan) if target.force is None else target.force)
    return np.concatenate(out)


def _random_targets(stack: TaskStack, kin: Kinematics, rng: np.random.Generator) -> list[TaskTarget]:
    """Targets near the current values: positions moved, rotations turned, random ẋ_d and ẍ_d."""
    held = stack.hold_targets(kin)
    out = []
    for task, target in zip(stack.tasks, held, strict=True):
        values = []
        for part, value in zip(task.parts, target.values, strict=True):
            if part.rotational:
                values.append(pin.exp3(rng.normal(scale=0.3, size=3)) @ value)
            else:
                values.append(value + rng.normal(scale=0.05, size=value.shape))
        force = rng.normal(size=task.dim) * 20 if task.is_force else None
        velocity, acceleration = rng.normal(size=task.full_dim), rng.normal(size=task.full_dim)
        out.append(TaskTarget(tuple(values), velocity, acceleration, force))
    return out


@pytest.mark.parametrize("scenario", ["paper-1", "paper-3"])
def test_native_task_stack_equals_the_python_one(scenario: str) -> None:
    spec, robot_model = load_spec(scenario)
    asm = assemble(spec, robot_model)
    tasks = asm.controller.tasks
    model = robot_model.pin_model
    stack, kin = TaskStack(tasks), Kinematics(model)
    ours = native.robot(model)
    specs = [native.task_spec(t) for t in tasks]
    rng = np.random.default_rng(11)
    for _ in range(N_STATES):
        q = robot_model.standing_q + np.concatenate([np.zeros(7), rng.normal(scale=0.1, size=model.nv - 6)])
        v = rng.normal(scale=0.5, size=model.nv)
        kin.update_motion(q, v)
        targets = _random_targets(stack, kin, rng)
        reference = stack.evaluate(kin, targets).copy()
        got = ours.evaluate_tasks(specs, q, v, _flat_targets(stack, targets))
        _close(got.error, stack.error)
        _close(got.velocity, stack.velocity)
        _close(got.drift, stack.drift)
        _close(got.reference, reference)
        value_rows = np.concatenate([np.asarray(v, dtype=float).reshape(-1) for v in stack.flat_values()])
        _close(got.values, value_rows)
        kin.update_dynamics(q)
        _close(got.jacobian, np.vstack([t.jacobian(kin) for t in tasks]))

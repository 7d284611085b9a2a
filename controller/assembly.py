"""Wire a validated scenario to the robot: tasks, contacts, torque limits, weights → a controller.

This is the only place where configuration (``scenario.py``) meets the maths (``wbc.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from controller.contacts import PlaneContact
from controller.errors import ConfigError
from controller.model import RobotModel, load_robot
from controller.scenario import ScenarioSpec, WeightSet, load_scenario, load_weights
from controller.targets import TargetGenerator
from controller.tasks import Task, build_task
from controller.wbc import ControllerSettings, WholeBodyController

#: Controller methods; the baselines of section V arrive with the comparison issue.
METHODS_AVAILABLE: tuple[str, ...] = ("proposed", "pinv")
_RESOLUTION = {"proposed": "dynamically_consistent", "pinv": "pseudo_inverse"}


@dataclass
class Assembly:
    """Everything a run needs, built from one scenario."""

    spec: ScenarioSpec
    robot: RobotModel
    weights: WeightSet
    method: str
    tasks: tuple[Task, ...]
    contacts: tuple[PlaneContact, ...]
    torque_limit: np.ndarray
    controller: WholeBodyController
    targets: TargetGenerator


def load_spec(scenario: str) -> tuple[ScenarioSpec, RobotModel]:
    """Load a scenario (name or path) and its robot, validating frames and joints against the robot."""
    first = load_scenario(scenario)
    robot = load_robot(first.scene)
    spec = load_scenario(scenario, frames=tuple(robot.frame_ids), joints=robot.joint_names)
    return spec, robot


def assemble(
    spec: ScenarioSpec,
    robot: RobotModel,
    weights: str | None = None,
    method: str | None = None,
    decomposition: str | None = None,
) -> Assembly:
    """Build the controller of a scenario.

    Args:
        spec: the validated scenario.
        robot: its robot (scene ``spec.scene``).
        weights: weight set name or file (default: the scenario's ``default_weights``).
        method: controller method (default: the scenario's ``[controller].method``).
        decomposition: "cod" or "svd" (default: the scenario's).
    """
    method = method or spec.controller.method
    if method not in METHODS_AVAILABLE:
        raise ConfigError(
            spec.source,
            "controller.method",
            f"method {method!r} is not available; methods are: {', '.join(METHODS_AVAILABLE)}",
        )
    weight_set = load_weights(weights or spec.default_weights, spec)
    tasks = tuple(
        build_task(
            name=t.name,
            kind=t.kind,
            frame=t.frame,
            axes=t.axes,
            priority=t.priority,
            kp=t.kp,
            kv=t.kv,
            frame_ids=robot.frame_ids,
            nv=robot.nv,
            amend=t.amend,
            accel_limit=t.accel_limit,
        )
        for t in spec.tasks
    )
    contacts = tuple(
        PlaneContact(c.name, c.frame, robot.frame_id(c.frame), c.mu, c.fz_max, c.cop_x, c.cop_y)
        for c in spec.contacts
    )
    limit = robot.torque_limits.copy()
    for joint, value in spec.torque_limits.items():
        limit[robot.joint_names.index(joint)] = value
    ctl = spec.controller
    settings = ControllerSettings(
        decomposition=decomposition or ctl.decomposition,  # type: ignore[arg-type]
        resolution=_RESOLUTION[method],
        wrench_cost=ctl.wrench_cost,
        qp_eps_abs=ctl.qp_eps_abs,
        qp_max_iter=ctl.qp_max_iter,
    )
    controller = WholeBodyController(
        robot.pin_model,
        tasks,
        contacts,
        limit,
        [weight_set.tasks[t.name] for t in tasks],
        weight_set.contact,
        settings,
    )
    return Assembly(
        spec=replace(spec),
        robot=robot,
        weights=weight_set,
        method=method,
        tasks=controller.tasks,
        contacts=contacts,
        torque_limit=limit,
        controller=controller,
        targets=TargetGenerator(controller.tasks, spec.motions),
    )

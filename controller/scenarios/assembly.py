"""Wire a validated scenario to the robot: tasks, contacts, torque limits, weights → a controller.

This is the only place where configuration (``scenario.py``) meets the maths (``wbc.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from controller.baselines.methods import MethodError, MultiMethodController
from controller.errors import ConfigError
from controller.robot.model import RobotModel, load_robot
from controller.scenarios.loader import load_scenario
from controller.scenarios.spec import ScenarioSpec, WeightSet
from controller.scenarios.targets import TargetGenerator
from controller.scenarios.weights import load_weights
from controller.wbc.contacts import ContactError, PlaneContact
from controller.wbc.step import ControllerSettings
from controller.wbc.tasks import Task, build_task

#: Controller methods (``methods.py``): the proposed one and the comparison controllers of section V.
METHODS_AVAILABLE: tuple[str, ...] = ("proposed", "pinv", "qp", "hqp")
#: The weight set the joint-space baselines use when the scenario has it and no weights are given (the
#: paper's 10⁹, 10⁶, 10³, 1 of section V-A for scenario #3).
BASELINE_WEIGHTS = "qp"


@dataclass
class Assembly:
    """Everything a run needs, built from one scenario."""

    spec: ScenarioSpec
    robot: RobotModel
    weights: WeightSet
    method: str
    tasks: tuple[Task, ...]
    contacts: tuple[PlaneContact, ...]  # as the scenario gives them; controller.contacts are backed off
    torque_limit: np.ndarray
    controller: MultiMethodController
    targets: TargetGenerator

    def set_method(self, name: str) -> None:
        """Switch the controller's method between two ticks (e.g. from a loop Command on the RT thread).

        Raises:
            MethodError: (a WbcError) for an unknown method, naming the methods.
        """
        if name not in METHODS_AVAILABLE:
            raise MethodError(f"unknown method {name!r}; methods are: {', '.join(METHODS_AVAILABLE)}")
        self.controller.set_method(name)
        self.method = name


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
    backend: str | None = None,
) -> Assembly:
    """Build the controller of a scenario.

    Args:
        spec: the validated scenario.
        robot: its robot (scene ``spec.scene``).
        weights: weight set name or file (default: the scenario's ``default_weights``).
        method: controller method (default: the scenario's ``[controller].method``). Without ``weights``,
            qp and hqp use the scenario's weight set "qp" if it has one (:data:`BASELINE_WEIGHTS`).
        decomposition: "cod" or "svd" (default: the scenario's).
        backend: "native" or "python" (default: the scenario's ``[controller].backend``).
    """
    method = method or spec.controller.method
    if method not in METHODS_AVAILABLE:
        raise ConfigError(
            spec.source,
            "controller.method",
            f"method {method!r} is not available; methods are: {', '.join(METHODS_AVAILABLE)}",
        )
    baseline_set = load_weights(
        weights or (BASELINE_WEIGHTS if BASELINE_WEIGHTS in spec.weight_sets else spec.default_weights), spec
    )
    weight_set = (
        baseline_set if method in ("qp", "hqp") else load_weights(weights or spec.default_weights, spec)
    )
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
    ctl = spec.controller
    held_list = []
    for c, cs in zip(contacts, spec.contacts, strict=True):
        # the controller's bounds, tightened by the back-off; the run is checked against the scenario's
        own = cs.cop_backoff is not None
        backoff = ctl.cop_backoff if cs.cop_backoff is None else cs.cop_backoff
        try:
            held_list.append(c.backed_off(backoff, ctl.fz_backoff))
        except ContactError as exc:
            key = f"contacts.{cs.name}.cop_backoff" if own else "controller.cop_backoff"
            raise ConfigError(spec.source, key, str(exc)) from exc
    held = tuple(held_list)
    limit = robot.torque_limits.copy()
    for joint, value in spec.torque_limits.items():
        limit[robot.joint_names.index(joint)] = value
    settings = ControllerSettings(
        decomposition=decomposition or ctl.decomposition,  # type: ignore[arg-type]
        resolution="dynamically_consistent",
        wrench_cost=ctl.wrench_cost,
        wrench_scale=ctl.wrench_scale,
        qp_eps_abs=ctl.qp_eps_abs,
        qp_max_iter=ctl.qp_max_iter,
        capture_gain=ctl.capture_gain,
        capture_margin=ctl.capture_margin,
        joint_limit_kp=ctl.joint_limit_kp,
        joint_limit_kv=ctl.joint_limit_kv,
        joint_limit_margin=ctl.joint_limit_margin,
        backend=backend or ctl.backend,
    )
    ordered = sorted(tasks, key=lambda t: t.priority)  # the controller's order
    try:
        controller = MultiMethodController(
            robot.pin_model,
            tasks,
            held,
            limit,
            [weight_set.tasks[t.name] for t in ordered],
            weight_set.contact,
            settings,
            method,
            ([baseline_set.tasks[t.name] for t in ordered], baseline_set.contact),
        )
    except MethodError as exc:
        raise ConfigError(spec.source, "controller.method", str(exc)) from exc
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

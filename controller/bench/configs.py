"""The controller configurations of the computation-cost benchmark (paper section IV-D, Fig. 14, Table 3).

- ``by_contacts`` (wall scene, the paper-1 tasks T1–T5 + the posture task): 1 to 4 plane contacts,
  c = 6 … 24 — left sole; + right sole; + left palm on the wall (paper-1 itself); + right palm. With the
  right palm in contact the right-hand tasks T2 and T5 are dropped: a hand held by a plane contact cannot
  also track a pose (its task Jacobian through Φ is zero, Λ_{i|p} ≈ 10³⁰ and the QP fails — measured).
  Only the first three contacts touch something in the sim; a contact may be active in a controller without
  touching, because the benchmark times the computation at the robot's real (standing/moving) states.
- ``by_tasks`` (floor scene, both soles, c = 12): 1 to 5 prioritised tasks with 3, 6, 12, 18, 20 task DoF
  as Table 3 — CoM (3); + trunk orientation (3); + right-hand pose (6); + left-hand pose (6); + torso
  roll/yaw (2). No posture task: Table 3 counts prioritised tasks only. Table 3 times these with the
  proposed method, the weighted QP and the HQP side by side (:data:`TABLE3_METHODS`).

Each configuration is a :class:`~controller.scenarios.spec.ScenarioSpec` derived from paper-1 with its own
priority weights, assembled like any scenario.
"""

from __future__ import annotations

import dataclasses
from types import MappingProxyType

from controller.robot.model import RobotModel, load_robot
from controller.scenarios.assembly import Assembly, assemble, load_spec
from controller.scenarios.spec import MotionSpec, ScenarioSpec, TaskSpec
from controller.scenarios.weights import priority_weights

#: Right-hand tasks of paper-1, dropped when the right palm is a contact.
RIGHT_HAND_TASKS = ("rhand_pos", "rhand_ori")
#: Contacts (by name) of each by_contacts configuration.
BY_CONTACTS: dict[str, tuple[str, ...]] = {
    "1": ("lfoot",),
    "2": ("lfoot", "rfoot"),
    "3": ("lfoot", "rfoot", "lhand"),
    "4": ("lfoot", "rfoot", "lhand", "rhand"),
}
_POSE = (0, 1, 2, 3, 4, 5)
#: The nested task sets of by_tasks (Table 3): the first k tasks, k = 1 … 5.
TABLE3_TASKS: tuple[TaskSpec, ...] = (
    TaskSpec("com", "com", "", (0, 1, 2), 1),
    TaskSpec("trunk_ori", "orientation", "trunk", (0, 1, 2), 2),
    TaskSpec("rhand_pose", "pose", "rhand", _POSE, 3),
    TaskSpec("lhand_pose", "pose", "lhand", _POSE, 4),
    TaskSpec("torso_ori", "orientation", "torso", (0, 2), 5),  # roll, yaw
)
#: Methods of Table 3, timed side by side (the paper compares HQP with the proposed method; we add the QP).
TABLE3_METHODS: tuple[str, ...] = ("proposed", "hqp", "qp")
#: Motion starts are moved to this time so that the measured ticks include paper-1's CoM and hand moves [s].
MOTION_START_S = 0.2


def _derive(
    base: ScenarioSpec,
    name: str,
    tasks: tuple[TaskSpec, ...],
    contacts_: tuple[str, ...],
    scene: str,
    motions: tuple[MotionSpec, ...],
) -> ScenarioSpec:
    known = {c.name: c for c in base.contacts}
    left_palm = known["lhand"]
    known["rhand"] = dataclasses.replace(left_palm, name="rhand", frame="rpalm")
    names = {t.name for t in tasks}
    weights = priority_weights(tasks)
    return dataclasses.replace(
        base,
        name=name,
        scene=scene,
        tasks=tasks,
        contacts=tuple(known[c] for c in contacts_),
        motions=tuple(m for m in motions if m.task in names),
        weight_sets=MappingProxyType({"priority": weights}),
        default_weights="priority",
    )


def _shifted(motions: tuple[MotionSpec, ...]) -> tuple[MotionSpec, ...]:
    return tuple(dataclasses.replace(m, start=MOTION_START_S) for m in motions)


def by_contacts_specs() -> tuple[dict[str, ScenarioSpec], RobotModel]:
    """The by_contacts configurations (wall scene) and their robot; "3" is paper-1 with earlier motions."""
    base, robot = load_spec("paper-1")
    motions = _shifted(base.motions)
    specs = {}
    for key, contacts_ in BY_CONTACTS.items():
        tasks = base.tasks
        if "rhand" in contacts_:
            tasks = tuple(t for t in tasks if t.name not in RIGHT_HAND_TASKS)
            tasks = tuple(dataclasses.replace(t, priority=i + 1) for i, t in enumerate(tasks))
        specs[key] = _derive(base, f"bench-contacts-{key}", tasks, contacts_, "wall", motions)
    return specs, robot


def by_tasks_specs() -> tuple[dict[str, ScenarioSpec], ScenarioSpec, RobotModel]:
    """The by_tasks configurations (floor, both soles), the driver that keeps the robot standing, the robot.

    The driver holds the home posture with all five Table 3 tasks plus paper-1's posture task.
    """
    base, _ = load_spec("paper-1")
    robot = load_robot("floor")
    feet = ("lfoot", "rfoot")
    specs = {
        str(k): _derive(base, f"bench-tasks-{k}", TABLE3_TASKS[:k], feet, "floor", ())
        for k in range(1, len(TABLE3_TASKS) + 1)
    }
    posture = dataclasses.replace(base.task("posture"), priority=len(TABLE3_TASKS) + 1)
    driver = _derive(base, "bench-tasks-driver", (*TABLE3_TASKS, posture), feet, "floor", ())
    return specs, driver, robot


def build(
    spec: ScenarioSpec,
    robot: RobotModel,
    decomposition: str | None = None,
    method: str | None = None,
    backend: str | None = None,
) -> Assembly:
    """Assemble one configuration (with ``method``, default: proposed; ``backend``, default: the spec's)."""
    return assemble(spec, robot, method=method, decomposition=decomposition, backend=backend)

"""The reach check of commanded targets (controller/wbc/reach.py, controller/bus/commands.py's TargetGate).

Against independent references, never the check against itself:
- an accepted target: the configuration the check ends at, evaluated with Pinocchio's forward kinematics
  here, keeps every contact within 1 mm / 1 mrad of where it was, puts the task on its target within the
  check's tolerance, and every joint inside its range less the margin;
- a refused target: a right-hand target farther from the (fixed) left sole than the summed lengths of the
  kinematic chain between them — unreachable by the triangle inequality — is refused, naming the task;
- a trunk yawed by 1 rad with both soles flat asks a hip-yaw joint to pass its range (−0.56 … 1.57 rad on
  this robot): refused, naming the hip-yaw joint among those at their limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest

from controller.bus.commands import REACH_MARGIN_RAD, TargetGate
from controller.bus.protocol import TargetCommand
from controller.robot.sim import Sim
from controller.scenarios.assembly import Assembly, assemble, load_spec
from controller.wbc.reach import CONTACT_TOL, POSITION_TOL_M


@dataclass
class Standing:
    """Scenario #1 standing, its targets held, the gate of its commands and a Pinocchio data of our own."""

    asm: Assembly
    q0: np.ndarray
    gate: TargetGate
    model: pin.Model
    data: pin.Data

    def goal(self, task: str) -> tuple[np.ndarray, ...]:
        return self.asm.targets.goal([t.name for t in self.asm.tasks].index(task))


@pytest.fixture(scope="module")
def standing() -> Standing:
    spec, robot = load_spec("paper-1")
    asm = assemble(spec, robot, backend="python")
    sim = Sim(robot)
    sim.reset()
    state = sim.state()
    asm.targets.clear_motions()
    asm.targets.hold(asm.controller.hold_targets(state.q, state.v))
    return Standing(asm, state.q, TargetGate(asm), robot.pin_model, robot.pin_model.createData())


def _goals(s: Standing, task: str, position: np.ndarray) -> list[tuple[np.ndarray, ...]]:
    return [(position, *s.goal(t.name)[1:]) if t.name == task else s.goal(t.name) for t in s.gate.check.tasks]


def test_an_accepted_target_is_reached_by_a_configuration_that_keeps_the_contacts(standing: Standing) -> None:
    asm, q0, gate, model, data = (
        standing.asm, standing.q0, standing.gate, standing.model, standing.data
    )  # fmt: skip
    hand = asm.tasks[[t.name for t in asm.tasks].index("rhand_pos")]
    target = standing.goal("rhand_pos")[0] + np.array([0.08, -0.05, 0.06])  # [m]
    q, answer = gate.check.solve(q0, _goals(standing, "rhand_pos", target))
    assert answer is None
    pin.framesForwardKinematics(model, data, q0)
    before = {c.frame_id: data.oMf[c.frame_id].copy() for c in asm.contacts}
    pin.framesForwardKinematics(model, data, q)
    for fid, placement in before.items():
        drift = pin.log6(data.oMf[fid].actInv(placement)).vector
        assert np.abs(drift).max() < CONTACT_TOL
    frame = hand.parts[0].frame_id  # type: ignore[attr-defined]
    assert np.linalg.norm(data.oMf[frame].translation - target) < np.sqrt(3) * POSITION_TOL_M
    margin = asm.controller.settings.joint_limit_margin + REACH_MARGIN_RAD
    assert (q[7:] >= model.lowerPositionLimit[7:] + margin - 1e-9).all()
    assert (q[7:] <= model.upperPositionLimit[7:] - margin + 1e-9).all()
    msg = TargetCommand("a", "rhand_pos", tuple(target), None)
    assert gate.refusal(q0, msg) is None


def _chain_length(model: pin.Model, data: pin.Data, q: np.ndarray, a: int, b: int) -> float:
    """Sum of the distances between successive joint origins on the path from frame a to frame b [m], plus
    the frames' offsets from their joints: no configuration puts b farther than this from a."""
    pin.framesForwardKinematics(model, data, q)

    def path(frame: int) -> list[int]:
        joints, j = [], model.frames[frame].parentJoint
        while j > 0:
            joints.append(j)
            j = model.parents[j]
        return joints

    pa, pb = path(a), path(b)
    common = [j for j in pa if j in pb]
    top = common[0] if common else 0
    length = 0.0
    for p in (pa, pb):
        chain = p[: p.index(top)] if top in p else p
        for j in chain:
            length += float(np.linalg.norm(model.jointPlacements[j].translation))
    for f in (a, b):
        length += float(np.linalg.norm(model.frames[f].placement.translation))
    return length


def test_a_hand_target_beyond_the_chain_from_the_fixed_sole_is_refused(standing: Standing) -> None:
    q0, gate, model, data = standing.q0, standing.gate, standing.model, standing.data
    sole = model.getFrameId("lsole")
    hand = model.getFrameId("rhand")
    reach = _chain_length(model, data, q0, sole, hand)
    pin.framesForwardKinematics(model, data, q0)
    direction = data.oMf[hand].translation - data.oMf[sole].translation
    target = data.oMf[sole].translation + direction / np.linalg.norm(direction) * (reach + 0.05)
    reason = gate.refusal(q0, TargetCommand("far", "rhand_pos", tuple(target), None))
    assert reason is not None and "task rhand_pos would stay" in reason


def test_a_trunk_yaw_past_the_hip_yaw_ranges_is_refused_naming_the_joint(standing: Standing) -> None:
    q0, gate = standing.q0, standing.gate
    held = standing.goal("trunk_ori")[0]
    turned = pin.exp3(np.array([0.0, 0.0, 1.0])) @ held  # 1 rad about the world z
    quat = pin.Quaternion(turned)
    wxyz = (quat.w, quat.x, quat.y, quat.z)
    reason = gate.refusal(q0, TargetCommand("yaw", "trunk_ori", None, wxyz))
    assert (
        reason is not None
        and "the target of task 'trunk_ori' cannot be held" in reason
        and "HipYaw" in reason
    )

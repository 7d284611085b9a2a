"""The default CoM workspace (config_reply.workspaces) and the CoM glide (glide.py) that reaches its edges.

A CoM target the feet cannot hold must be rejected, not glided to: the box is checked against MuJoCo's sole
sites and the documented reach and margin, and closed loop in MuJoCo against the measured CoP.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from controller.bus.command_decoding import decode_command
from controller.bus.config_reply import catalog
from controller.bus.protocol import TargetCommand
from controller.robot.sim import Sim
from controller.scenarios.assembly import Assembly
from controller.scenarios.source import AssemblySource


def test_default_com_workspace_is_the_feet_support_less_the_glides_cop_shift(
    assembled: tuple[Assembly, Sim],
) -> None:
    """The soles from MuJoCo's sites (not the controller's kinematics); the margin: the CoM glide's peak
    acceleration (0.1 m/s²) through the LIPM (CoP shift h·ẍ/g), twice that (as measured here), + 5 mm."""
    asm, sim = assembled
    state = sim.state()
    held = asm.controller.hold_targets(state.q, state.v)
    cat = catalog(asm, held)
    entry = cat.task("com")
    assert entry is not None and entry.workspace is not None
    lo, hi = (np.array(b) for b in entry.workspace)
    soles = np.array([sim.data.site(n).xpos for n in ("lsole", "rsole")])
    height = held[0].values[0][2] - soles[:, 2].max()
    margin = 2.0 * height * 0.1 / 9.81 + 0.005
    half = np.array([0.075, 0.05])  # the soles' CoP bounds [m]
    start = np.asarray(held[0].values[0])
    below, above = np.array([0.05, 0.05, 0.05]), np.array([0.05, 0.05, 0.01])  # the documented reach
    support_lo = soles[:, :2].min(axis=0) - half + margin
    support_hi = soles[:, :2].max(axis=0) + half - margin
    expected_lo = [*np.maximum(start[:2] - below[:2], support_lo), start[2] - below[2]]
    expected_hi = [*np.minimum(start[:2] + above[:2], support_hi), start[2] + above[2]]
    np.testing.assert_allclose(lo, expected_lo, atol=1e-6)
    np.testing.assert_allclose(hi, expected_hi, atol=1e-6)
    assert support_hi[0] - start[0] < 0.06  # the support alone stops x at ~51 mm (the old box: 150)
    inside = [float(hi[0]) - 1e-3, float(held[0].values[0][1]), float(held[0].values[0][2])]
    beyond = [float(hi[0]) + 0.02, *inside[1:]]  # the CoM over the toes: cannot be held
    assert isinstance(decode_command("target", json.dumps({"task": "com", "position": inside}).encode(), cat),
                      TargetCommand)  # fmt: skip
    rejected = decode_command("target", json.dumps({"task": "com", "position": beyond}).encode(), cat)
    assert not isinstance(rejected, TargetCommand) and "outside its workspace" in rejected.message


@pytest.mark.slow
def test_com_glides_to_the_workspace_edges_keep_the_measured_cop_inside_its_bounds() -> None:
    """Closed loop in MuJoCo: the CoM commanded to the front edge of its default workspace, then to the back
    edge (a 0.1 m move): the robot stays up and the feet's measured CoP never leaves ±75 mm (with the old
    0.3 m/s² glide and ±42 mm the feet rolled onto their edges)."""
    asm = AssemblySource("paper-1").build()
    sim = Sim(asm.robot)
    ctl, frames = asm.controller, [c.frame for c in asm.contacts]
    state = sim.state()
    asm.targets.clear_motions()
    held = ctl.hold_targets(state.q, state.v)
    asm.targets.hold(held)
    entry = catalog(asm, held).task("com")
    assert entry is not None and entry.workspace is not None
    lo, hi = entry.workspace
    start = np.array(held[0].values[0])
    plan = {200: np.array([hi[0], *start[1:]]), 4000: np.array([lo[0], *start[1:]])}
    worst = 0.0
    for tick in range(8500):
        state = sim.state()
        if tick in plan:
            asm.targets.set_goal(0, [plan[tick]], state.t)
        out = ctl.step(state.q, state.v, asm.targets.at(state.t), ctl.snapshot(state.q, tick))
        sim.apply(out.torque)
        sim.step()
        measured = sim.contact_wrenches(frames)
        for name in ("lsole", "rsole"):
            f = measured[name]
            assert f[2] < -30.0, f"{name} unloaded at t = {state.t:.3f} s"
            worst = max(worst, abs(f[4] / f[2]))
    np.testing.assert_allclose(ctl.com()[0], lo[0], atol=2e-3)
    assert worst < 0.075, f"measured CoP x reached {worst * 1e3:.1f} mm"

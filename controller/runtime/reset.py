"""Reset: the robot back to its standing posture, every task held there (a loop command, RT thread)."""

from __future__ import annotations

from controller.runtime.loop_options import LoopContext


def stand(ctx: LoopContext) -> str:
    """Reset the robot to the standing posture, hold every task there, stop the scenario (RT thread)."""
    ctl, sim, gen = ctx.controller, ctx.sim, ctx.targets
    sim.reset()
    state = sim.state()
    gen.hold(ctl.hold_targets(state.q, state.v))
    gen.clear_motions()
    ctl.reset()
    return "reset to the standing posture, targets held, scenario stopped"

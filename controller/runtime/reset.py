"""Reset: the robot back to its standing posture, every task held there (a loop command, RT thread).

From any state, a diverged simulation included: ``Sim.reset`` re-creates MuJoCo's data (time, positions,
velocities, accelerations and their warm start, contacts, forces, the warning counters), the controller
forgets its QP warm starts and last torque, the targets are held where the standing robot is, the scenario's
motions are dropped, and the fall detector measures from the standing height again. The loop itself sees
``Sim.resets`` change and takes no snapshot of before the reset any more.
"""

from __future__ import annotations

from controller.runtime.loop_options import LoopContext


def stand(ctx: LoopContext, keep_fall: bool = False) -> str:
    """Reset the robot to the standing posture, hold every task there, stop the scenario (RT thread).

    Args:
        ctx: The loop's context.
        keep_fall: Keep a detected fall reported (the loop's own reset after a divergence); a user's reset
            clears it.
    """
    ctl, sim, gen = ctx.controller, ctx.sim, ctx.targets
    sim.reset()
    state = sim.state()
    gen.hold(ctl.hold_targets(state.q, state.v))
    gen.clear_motions()
    ctl.reset_solvers()
    ctx.fall.reset(float(ctl.com()[2]), keep_fall=keep_fall)
    return "reset to the standing posture, targets held, scenario stopped"

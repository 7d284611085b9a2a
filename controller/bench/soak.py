"""``wbc-studio soak``: random accepted targets for every commandable task, the robot must stay up.

A person at the studio drags the CoM and the hands around. The soak does the same without a browser, in
lock-step with a snapshot every tick: every 1–3 s of simulated time (uniform, seeded) it picks one commandable
task part (a position or an orientation, from the config reply's catalog) and draws a target inside what that
catalog advertises for it — a position uniform in the task's workspace box, an orientation within its reach
(a rotation of uniform random axis and an angle uniform in [0, reach] from the held orientation). The target
goes through :func:`~controller.bus.command_decoding.decode_command` as a JSON payload, like a Zenoh command,
then through the controller's reach check (:class:`~controller.bus.commands.TargetGate`, ``reach.py``) from
the tick's configuration, and an accepted one through :func:`~controller.bus.commands.target_goal` to the
same glide the controller applies. The contract (issue 19): an accepted target never topples the robot; a
refused one says why.

The output is ``DIR/soak.json``: the commands (time, task, part, target, accepted or the rejection), the fall
if one happened, the QP failures, the joints whose MuJoCo limit acted (the controller does not model joint
limits) with the first time each did, and the ticks run.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from controller.bus.command_decoding import decode_command
from controller.bus.commands import TargetGate, target_goal
from controller.bus.config_reply import catalog
from controller.bus.protocol import Catalog, Rejection, TargetCommand
from controller.errors import WbcError
from controller.robot.sim import Sim
from controller.runtime.fall import FallDetector
from controller.scenarios.assembly import assemble, load_spec

#: Shortest and longest time between two targets [s] of simulated time.
GAP_S = (1.0, 3.0)


@dataclass(frozen=True)
class Pick:
    """One commandable part: the task, ``"position"`` or ``"orientation"``."""

    task: str
    part: str


def commandable(cat: Catalog) -> list[Pick]:
    """Every part a target command may set, in the catalog's task order."""
    picks = []
    for entry in cat.tasks:
        if entry.position_part is not None and entry.workspace is not None:
            picks.append(Pick(entry.name, "position"))
        if entry.orientation_part is not None and entry.orientation_reach is not None:
            picks.append(Pick(entry.name, "orientation"))
    return picks


def draw(rng: np.random.Generator, cat: Catalog, pick: Pick) -> dict[str, Any]:
    """A target payload for ``pick`` inside what the catalog advertises for it."""
    entry = cat.task(pick.task)
    assert entry is not None
    if pick.part == "position":
        assert entry.workspace is not None
        lo, hi = (np.asarray(b, dtype=float) for b in entry.workspace)
        return {"task": pick.task, "position": rng.uniform(lo, hi).tolist()}
    assert entry.orientation_reach is not None
    centre, reach = entry.orientation_reach
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    turn = np.empty(4)
    mujoco.mju_axisAngle2Quat(turn, axis, float(rng.uniform(0.0, reach)))
    quat = np.empty(4)
    mujoco.mju_mulQuat(quat, turn, np.asarray(centre, dtype=float))  # world rotation, then the held one
    return {"task": pick.task, "orientation": quat.tolist()}


def soak(
    scenario: str,
    seconds: float,
    seed: int,
    backend: str | None = None,
    only: Sequence[str] = (),
) -> dict[str, Any]:
    """Run ``scenario`` lock-step for ``seconds`` [s] of simulated time under random accepted targets.

    Args:
        only: Task names or ``task.part`` (``rhand_pos.position``) to command; empty: every commandable part.

    Raises:
        WbcError: For a non-positive duration or a scenario with nothing to command.
    """
    if not (seconds > 0 and math.isfinite(seconds)):
        raise WbcError(f"soak: --seconds must be a positive number of seconds, got {seconds}")
    spec, robot = load_spec(scenario)
    asm = assemble(spec, robot, backend=backend)
    ctl = asm.controller
    sim = Sim(robot, joint_damping=spec.sim.joint_damping)
    sim.reset()
    state = sim.state()
    held = ctl.hold_targets(state.q, state.v)
    asm.targets.clear_motions()
    asm.targets.hold(held)
    cat = catalog(asm, held)
    every = commandable(cat)
    picks = [p for p in every if not only or p.task in only or f"{p.task}.{p.part}" in only]
    if not picks:
        names = ", ".join(f"{p.task}.{p.part}" for p in every) or "(none)"
        raise WbcError(f"soak: nothing to command in scenario {scenario!r} with {list(only)}; parts: {names}")
    index = {t.name: i for i, t in enumerate(asm.tasks)}
    gate = TargetGate(asm)
    falls = FallDetector(sim, [(c.name, c.frame) for c in asm.contacts])
    falls.reset(float(ctl.com()[2]))
    rng = np.random.default_rng(seed)
    dt = float(robot.mj_model.opt.timestep)
    n = round(seconds / dt)
    next_at = float(rng.uniform(*GAP_S))
    commands: list[dict[str, Any]] = []
    qp_failures, fall, ticks = 0, None, 0
    first_failure: float | None = None
    limits: dict[str, float] = {}  # joint → first time [s] its MuJoCo limit acted
    wall = time.perf_counter()
    for tick in range(n):
        state = sim.state()
        if state.t >= next_at:
            pick = picks[int(rng.integers(len(picks)))]
            payload = draw(rng, cat, pick)
            msg = decode_command("target", json.dumps(payload).encode(), cat)
            record: dict[str, Any] = {"t_s": state.t, "task": pick.task, "part": pick.part, **payload}
            if isinstance(msg, TargetCommand):
                reason = gate.refusal(state.q, msg)
                if reason is None:
                    goal = target_goal(asm.tasks[index[msg.task]], msg)
                    record["glide_s"] = asm.targets.set_goal(index[msg.task], goal, state.t)
            else:
                reason = msg.message if isinstance(msg, Rejection) else f"not a target: {msg!r}"
            if reason is not None:
                record["rejected"] = reason
            commands.append(record)
            next_at = state.t + float(rng.uniform(*GAP_S))
        out = ctl.step(state.q, state.v, asm.targets.at(state.t), ctl.snapshot(state.q, tick))
        if not out.qp_ok:
            qp_failures += 1
            first_failure = state.t if first_failure is None else first_failure
        sim.apply(out.torque)
        sim.step()
        ticks = tick + 1
        for joint in sim.active_joint_limits():
            limits.setdefault(joint, state.t)
        fallen = falls.check(state.t, ctl.com())
        if fallen is not None:
            fall = {"t_s": fallen.t, "cause": fallen.cause}
            break
    return {
        "scenario": scenario,
        "backend": backend or spec.controller.backend,
        "seed": seed,
        "seconds": seconds,
        "simulated_s": ticks * dt,
        "wall_s": time.perf_counter() - wall,
        "fall": fall,
        "qp_failures": qp_failures,
        "first_qp_failure_s": first_failure,
        "joint_limit_relaxations": ctl.joint_relaxations,
        "joint_limits_hit_s": limits,
        "accepted": sum("rejected" not in c for c in commands),
        "rejected": sum("rejected" in c for c in commands),
        "commands": commands,
    }


def write_soak(result: dict[str, Any], out: Path) -> Path:
    """Write ``out/soak.json``; return its path."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / "soak.json"
    path.write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")
    return path

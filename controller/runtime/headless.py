"""Headless lock-step runs: MuJoCo + the controller, the dynamics snapshot refreshed every N ticks.

Deterministic: the snapshot schedule (``lockstep.py``) is fixed by N = ``snapshot_every`` — synchronous
(age 0 … N − 1, computed in this process) or pipelined (age N … 2N − 1, computed by a worker process on the
other core while this one runs the RT ticks, as the non-RT thread of Fig. 1 would; bit for bit the same as
computing that schedule in-process).
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from controller.errors import WbcError
from controller.robot.sim import Sim
from controller.runtime import figures, summary
from controller.runtime.fall import Fall, FallDetector
from controller.runtime.lockstep import LockstepSnapshots
from controller.runtime.recorder import Recorder
from controller.scenarios.assembly import Assembly, assemble, load_spec
from controller.scenarios.source import AssemblySource
from controller.wbc.tasks import com_task_index


@dataclass(frozen=True)
class RunOptions:
    """What to run. None means: as the scenario says."""

    scenario: str
    weights: str | None = None
    method: str | None = None
    duration: float | None = None
    snapshot_every: int | None = None
    decomposition: str | None = None
    pipelined: bool | None = None
    snapshot_worker: bool = True
    backend: str | None = None  # the controller's backend (wbc.native.BACKENDS); None: the default


@dataclass
class RunResult:
    """A finished run: its assembly, recorded signals and summary."""

    assembly: Assembly
    recorder: Recorder
    summary: dict[str, Any]


def run(options: RunOptions, progress: Callable[[float, float], None] | None = None) -> RunResult:
    """Simulate a scenario lock-step and summarise it."""
    spec, robot = load_spec(options.scenario)
    asm = assemble(spec, robot, options.weights, options.method, options.decomposition, options.backend)
    duration = spec.duration if options.duration is None else options.duration
    if not (duration > 0 and math.isfinite(duration)):
        raise WbcError(f"--duration must be a positive number of seconds, got {duration}")
    every = spec.controller.snapshot_every if options.snapshot_every is None else options.snapshot_every
    pipelined = spec.controller.pipelined if options.pipelined is None else options.pipelined
    if every < 1:
        raise WbcError(f"--snapshot-every must be ≥ 1 tick, got {every}")
    sim = Sim(robot, joint_damping=spec.sim.joint_damping)
    sim.reset()
    dt = float(robot.mj_model.opt.timestep)
    n = round(duration / dt)
    ctl = asm.controller
    rec = Recorder(n, asm.tasks, robot.k, 6 * len(asm.contacts))
    state = sim.state()
    asm.targets.hold(ctl.hold_targets(state.q, state.v))
    falls = FallDetector(sim, [(c.name, c.frame) for c in asm.contacts])
    falls.reset(float(ctl.com()[2]))
    com_index = com_task_index(asm.tasks)
    fall = None
    worker = None
    if pipelined and options.snapshot_worker:
        worker = AssemblySource(
            options.scenario, options.weights, options.method, options.decomposition, options.backend
        )
    snapshots = LockstepSnapshots(ctl, every, pipelined, worker)
    try:
        snapshots.start(state.q)  # the worker's start-up (~1–3 s of imports) is not simulation time
        wall_start = time.perf_counter()
        fall = _loop(asm, sim, snapshots, rec, n, com_index, falls, progress, duration)
    finally:
        snapshots.close()
    wall = time.perf_counter() - wall_start
    if progress is not None:
        progress(duration if fall is None else rec.arrays()["t"][-1], duration)
    result = make_summary(asm, rec, duration, wall, fall, every, dt)
    result["pipelined"] = pipelined
    result["snapshot_worker"] = worker is not None
    result["worker_wait_s"] = snapshots.waited_s
    result["sim_diverged_at_s"] = sim.diverged_at
    return RunResult(asm, rec, result)


def _loop(
    asm: Assembly,
    sim: Sim,
    snapshots: LockstepSnapshots,
    rec: Recorder,
    n: int,
    com_index: int | None,
    falls: FallDetector,
    progress: Callable[[float, float], None] | None,
    duration: float,
) -> Fall | None:
    """Run ``n`` lock-step ticks; the fall that ended them early, if any (nothing after it counts)."""
    ctl = asm.controller
    frames = [c.frame for c in asm.contacts]
    last_report = time.perf_counter()
    state = sim.state()
    for tick in range(n):
        snap, nonrt_ms = snapshots.at(tick, state.q)
        targets = asm.targets.at(state.t)
        out = ctl.step(state.q, state.v, targets, snap)
        sim.apply(out.torque)
        sim.step()
        following = sim.state()
        snapshots.prefetch(tick + 1, following.q)  # computed (natively) while this tick is recorded
        meas = sim.stacked_wrenches(frames)
        com = ctl.com()  # at the state this tick controlled, like the task errors
        com_target = targets[com_index].values[0] if com_index is not None else None
        rec.record(state.t, out, meas, com, com_target, nonrt_ms, tick - snap.tick)
        fall = falls.check(state.t, com)
        if fall is not None:
            return fall
        now = time.perf_counter()
        if progress is not None and now - last_report > 0.5:
            progress(state.t, duration)
            last_report = now
        state = following
    return None


def make_summary(
    asm: Assembly, rec: Recorder, duration: float, wall: float, fall: Fall | None, every: int, dt: float
) -> dict[str, Any]:
    """The summary.json dictionary (see ``summary.py`` for the definitions); ``fell``, and when it did
    ``fell_at_s`` [s] and ``fall_cause`` (in words, ``fall.py``), else None."""
    arrays = rec.arrays()
    spec, robot = asm.spec, asm.robot
    t = arrays["t"]
    window = (spec.window[0], min(spec.window[1], duration))
    if window[0] >= window[1]:  # a run shorter than the scenario's window: use all of it
        window = (0.0, duration)
    return {
        "scenario": spec.name,
        "weights": asm.weights.name,
        "method": asm.method,
        "decomposition": asm.controller.settings.decomposition,
        "backend": asm.controller.settings.backend,
        "snapshot_every": every,
        "robot": {"name": robot.name, "nv": robot.nv, "actuated": robot.k, "mass_kg": round(robot.mass, 3)},
        "sim_time_s": float(t[-1] + dt) if t.size else 0.0,
        "wall_time_s": wall,
        "real_time_factor": (float(t[-1] + dt) / wall) if t.size and wall > 0 else float("nan"),
        "fell": fall is not None,
        "fell_at_s": None if fall is None else fall.t,
        "fall_cause": None if fall is None else fall.cause,
        "window_s": list(window),
        "tasks": summary.task_figures(arrays, [tk.name for tk in asm.tasks], window),
        "contacts": summary.contact_figures(arrays["wrench_meas"], asm.contacts, arrays["wrench_pred"]),
        "torque": summary.torque_figures(
            arrays["torque"], arrays["torque_raw"], asm.torque_limit, robot.joint_names, dt
        ),
        "qp": {
            "failures": int(np.sum(arrays["qp_ok"] == 0)),
            "iterations_p50": float(np.median(arrays["qp_iter"])) if t.size else float("nan"),
            "iterations_max": int(np.max(arrays["qp_iter"])) if t.size else 0,
            "joint_limit_relaxations": asm.controller.joint_relaxations,
        },
        "timing_ms": summary.timing_figures(arrays),
    }


def write_outputs(result: RunResult, out: Path) -> list[Path]:
    """Write summary.json, timeseries.npz and the figures into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    asm, arrays = result.assembly, result.recorder.arrays()
    (out / "summary.json").write_text(json.dumps(result.summary, indent=2, allow_nan=True) + "\n")
    result.recorder.save(str(out / "timeseries.npz"))
    names = [t.name for t in asm.tasks]
    label = f"{asm.spec.name} · {asm.method} · weights {asm.weights.name}"
    return [
        out / "summary.json",
        out / "timeseries.npz",
        figures.task_errors(arrays, names, out / "task_errors.png", label),
        figures.amendments(arrays, names, out / "amendments.png", label),
        figures.constraints(
            arrays, asm.contacts, asm.robot.joint_names, asm.torque_limit, out / "constraints.png", label
        ),
        figures.tracking(arrays, names, out / "tracking.png", label),
    ]


def print_progress(t: float, duration: float) -> None:
    """One-line terminal progress."""
    sys.stderr.write(f"\r  simulated {t:6.2f} / {duration:.2f} s")
    sys.stderr.flush()

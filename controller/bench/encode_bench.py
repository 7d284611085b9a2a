"""``wbc-studio encode-bench``: the state encoder's time per sample, native and Python side by side, one run.

A lock-step closed loop of a scenario on the native backend (paper-1 by default, its motions moved to the
start so that the targets move) encodes every tick's state record twice, once with the
native encoder (``controller/native/state_encoder.cpp``) and once with the Python path the python backend uses
(``StateEncoder(use_native=False)``), alternating which goes first; each call is timed as the bus times it
(``Bus.on_tick``: ``encode`` including the record's bytes, the measured wrenches refreshed at 100 Hz inside).
The two records are checked equal (but the stamp) on every tick, so both timed the same work. Writes
``DIR/encode_bench.json``; design.md §9's budget is ≤ 10 µs a sample.
"""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from controller.bus.live import LiveSettings
from controller.bus.state_record import StateEncoder, StateLayout, state_fields
from controller.errors import WbcError
from controller.robot.sim import Sim
from controller.runtime.loop_options import LoopContext, TickInfo
from controller.runtime.machine import LoadMeter
from controller.scenarios.assembly import assemble, load_spec


def _stats(ns: np.ndarray) -> dict[str, float]:
    us = ns * 1e-3
    return {
        "p50_us": float(np.percentile(us, 50)),
        "mean_us": float(us.mean()),
        "p99_us": float(np.percentile(us, 99)),
    }


def run_encode_bench(out_dir: Path, scenario: str = "paper-1", ticks: int = 4000) -> dict[str, Any]:
    """Run the measurement and write ``DIR/encode_bench.json``; return its object.

    Raises:
        WbcError: If the two encoders' records differ (then the figures would not time the same work).
    """
    spec, robot = load_spec(scenario)
    # the motions one after the other from t = 0.1 s, so that the targets move during the run
    starts = 0.1 + np.cumsum([0.0, *(m.duration for m in spec.motions)])
    motions = tuple(replace(m, start=float(t)) for m, t in zip(spec.motions, starts, strict=False))
    asm = assemble(replace(spec, motions=motions), robot, backend="native")
    ctl, gen = asm.controller, asm.targets
    sim = Sim(robot, joint_damping=spec.sim.joint_damping)
    sim.reset()
    state = sim.state()
    gen.hold(ctl.hold_targets(state.q, state.v))
    live = LiveSettings([asm.weights.tasks[t.name] for t in asm.tasks], 1.0, ctl.methods, ctl.method)
    layout = StateLayout(state_fields(asm))
    encoders = {"native": StateEncoder(asm, layout, live), "python": StateEncoder(asm, layout, live, False)}
    times = {name: np.zeros(ticks, dtype=np.int64) for name in encoders}
    stamp = slice(layout.offset("stamp"), layout.offset("stamp") + 8)
    ctx = LoopContext(asm, sim, lambda: None)
    clock = time.perf_counter_ns
    meter = LoadMeter()
    meter.start()
    snap = ctl.snapshot(state.q, 0)
    for tick in range(ticks):
        state = sim.state()
        if tick % 10 == 0:
            snap = ctl.snapshot(state.q, tick)
        targets = gen.at(state.t)
        out = ctl.step(state.q, state.v, targets, snap)
        info = TickInfo(tick, state, targets, out, 0, 0, tick - snap.tick, float("nan"))
        records = {}
        for name in ("native", "python") if tick % 2 == 0 else ("python", "native"):
            start = clock()
            payload = encoders[name].encode(ctx, info)
            times[name][tick] = clock() - start
            records[name] = bytearray(payload)
            records[name][stamp] = bytes(8)
        if records["native"] != records["python"]:
            raise WbcError(f"encode-bench: the native and the Python records differ at tick {tick}")
        sim.apply(out.torque)
        sim.step()
    meter.stop()
    result: dict[str, Any] = {
        "scenario": scenario,
        "ticks": ticks,
        "native": _stats(times["native"]),
        "python": _stats(times["python"]),
        "machine": {"busy_cores": meter.busy_cores, "foreign_cores": meter.foreign_cores},
    }
    result["python_vs_native_p50"] = result["python"]["p50_us"] / result["native"]["p50_us"]
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "encode_bench.json").write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    return result

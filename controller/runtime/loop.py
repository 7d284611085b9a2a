"""The two-sided real-time loop (paper Fig. 1–2): an RT thread at 1 kHz and a non-RT side beside it.

The public face of the loop: :class:`~controller.runtime.control_loop.ControlLoop` (start, stop, commands,
per-tick
hook, status), its options (``loop_options.py``), and :func:`run_async`, the async twin of the lock-step
``headless.run`` (same recorded arrays and summary, with the real threads).

RT thread, every tick: drain commands → the sim state → take the newest snapshot (never waits) → targets →
``WholeBodyController.step`` → apply Γ → ``Sim.step`` → post the next state to the non-RT side → hook →
record timing. The non-RT side (a thread on the native backend, a worker process on the Python one:
``nonrt*.py``) loops on the newest state and publishes snapshots.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from controller.errors import WbcError
from controller.runtime.control_loop import ControlLoop
from controller.runtime.headless import RunOptions, RunResult, make_summary
from controller.runtime.loop_options import (
    NONRT_KINDS,
    Command,
    LoopContext,
    LoopError,
    LoopOptions,
    TickHook,
    TickInfo,
)
from controller.runtime.recorder import Recorder
from controller.runtime.timing import LoopStatus
from controller.scenarios.loader import load_scenario
from controller.scenarios.source import AssemblySource
from controller.wbc.tasks import com_task_index

__all__ = [
    "NONRT_KINDS",
    "AssemblySource",
    "Command",
    "ControlLoop",
    "LoopContext",
    "LoopError",
    "LoopOptions",
    "LoopStatus",
    "TickHook",
    "TickInfo",
    "run_async",
]


class _Recording:
    """Per-tick hook of :func:`run_async`: the lock-step runner's signals, and its fall test."""

    def __init__(self, loop: ControlLoop, n: int) -> None:
        asm = loop.assembly
        self.frames = [c.frame for c in asm.contacts]
        self.recorder = Recorder(n, asm.tasks, asm.robot.k, 6 * len(asm.contacts))
        self.com_index = com_task_index(asm.tasks)

    def __call__(self, ctx: LoopContext, info: TickInfo) -> None:
        sim, frames = ctx.sim, self.frames
        measured = sim.stacked_wrenches(frames)
        com = ctx.controller.com()  # at the state this tick controlled (as headless.run records it)
        target = info.targets[self.com_index].values[0] if self.com_index is not None else None
        self.recorder.record(info.state.t, info.output, measured, com, target, info.nonrt_ms, info.age_ticks)
        if ctx.fall.fallen is not None:  # the loop's detector (fall.py), as headless.run's
            ctx.request_stop()


def run_async(
    options: RunOptions,
    nonrt: str | None = None,
    paced: bool = False,
    switch_interval_s: float | None = None,
    progress: Callable[[float, float], None] | None = None,
    **loop_fields: Any,
) -> RunResult:
    """A headless run with the real RT thread and non-RT side (the async twin of ``headless.run``).

    Args:
        options: Scenario, weights, method, duration, decomposition (``snapshot_every`` is ignored: the
            snapshot age is whatever the non-RT side achieves).
        nonrt: "process" or "thread"; None: the backend's (``LoopOptions.for_backend``).
        paced: True: wall-clock 1 kHz; False: as fast as possible.
        switch_interval_s: ``sys.setswitchinterval`` for the thread route [s].
        progress: Called about twice a second with (simulated, total) time [s].
        loop_fields: Further :class:`LoopOptions` fields (e.g. ``adopt_every=1``, ``spin_s=0.0``).

    Returns:
        Assembly, recorded signals (as ``headless.run``) and a summary with ``"snapshot_every": 0``
        (asynchronous) plus an ``"async"`` block (carrier, pacing, late ticks, re-syncs).
    """
    source = AssemblySource(options.scenario, options.weights, options.method, options.decomposition)
    duration = load_scenario(options.scenario).duration if options.duration is None else options.duration
    if not (duration > 0 and math.isfinite(duration)):
        raise WbcError(f"--duration must be a positive number of seconds, got {duration}")
    loop_options = LoopOptions(
        source=source,
        nonrt=nonrt,
        paced=paced,
        duration_s=duration,
        switch_interval_s=switch_interval_s,
        **loop_fields,
    )
    loop = ControlLoop(loop_options)
    recording = _Recording(loop, round(duration / loop.dt))
    loop.on_tick = recording
    with loop:
        while not loop.wait(0.5):
            if progress is not None:
                progress(loop.context.tick * loop.dt, duration)
    status = loop.status
    assert status is not None
    asm = loop.assembly
    fall = loop.context.fall.fallen
    summary = make_summary(asm, recording.recorder, duration, status.wall_time_s, fall, 0, loop.dt)
    summary["async"] = {
        "nonrt": loop.options.nonrt,
        "paced": paced,
        "deadline": loop_options.deadline,
        "max_snapshot_age": loop_options.max_snapshot_age,
        "late_ticks": status.late_total,
        "resyncs": status.resyncs,
        "qp_resolves": status.resolves,
        "switch_interval_s": switch_interval_s,
    }
    return RunResult(asm, recording.recorder, summary)

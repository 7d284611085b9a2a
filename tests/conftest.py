"""Fixtures shared by test modules."""

from __future__ import annotations

from typing import Any

import pytest

from controller.bus.config_reply import config_reply
from controller.bus.state_record import StateLayout, state_fields
from controller.robot.sim import Sim
from controller.runtime.machine import running_controllers
from controller.scenarios.assembly import Assembly
from controller.scenarios.source import AssemblySource
from controller.wbc.tasks import TaskTarget


def pytest_report_header(config: pytest.Config) -> list[str]:
    """Name the controllers already running beside this run: each busy-waits on a vCPU (an orphaned one
    starved two CI runs of the start-up tests until they timed out)."""
    return [
        f"warning: controller pid {c.pid} already runs ({c.age_s:.0f} s old, {c.cpu_s:.0f} s of CPU): "
        + c.command
        for c in running_controllers()
    ]


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]) -> Any:
    """Keep each phase's report on the item (``item.report_call`` …) for fixtures that diagnose a failure."""
    report = yield
    setattr(item, f"report_{report.when}", report)
    return report


@pytest.fixture(scope="module")
def assembled() -> tuple[Assembly, Sim]:
    """Scenario #1 built as the live controller builds it, standing and holding every task (motions off)."""
    asm = AssemblySource("paper-1").build()
    sim = Sim(asm.robot)
    state = sim.state()
    asm.targets.clear_motions()
    asm.targets.hold(asm.controller.hold_targets(state.q, state.v))
    return asm, sim


def reply_of(asm: Assembly, sim: Sim) -> tuple[dict[str, Any], StateLayout, list[TaskTarget]]:
    """The config reply of a standing controller (500 Hz state, 1 ms ticks), its state layout and the held
    targets it reports."""
    layout = StateLayout(state_fields(asm))
    state = sim.state()
    held = asm.controller.hold_targets(state.q, state.v)
    weights = [asm.weights.tasks[t.name] for t in asm.tasks]
    return config_reply(asm, held, layout, weights, 1.0, 500.0, 0.001), layout, held

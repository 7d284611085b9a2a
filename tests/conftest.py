"""Fixtures shared by test modules."""

from __future__ import annotations

import pytest

from controller.assembly import Assembly
from controller.sim import Sim
from controller.source import AssemblySource


@pytest.fixture(scope="module")
def assembled() -> tuple[Assembly, Sim]:
    """Scenario #1 built as the live controller builds it, standing and holding every task (motions off)."""
    asm = AssemblySource("paper-1").build()
    sim = Sim(asm.robot)
    state = sim.state()
    asm.targets.clear_motions()
    asm.targets.hold(asm.controller.hold_targets(state.q, state.v))
    return asm, sim

"""Falls: detected when the robot is down, with the sim time and the cause in words.

References: the lock-step recorder's own measured wrenches (``Sim.stacked_wrenches``, every tick) for when
a contact stopped pressing; MuJoCo's warnings for a diverged state; the shipped scenarios (no fall; scenario
#2's palm lifts off the wall for ~13 ticks and lands again) are run by test_headless.py.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from controller.cli import main
from controller.robot.sim import Sim
from controller.runtime.control_loop import ControlLoop
from controller.runtime.fall import (
    CHECK_EVERY_S,
    COM_DROP_M,
    LOST_AFTER_S,
    NOT_PRESSING_N,
    FallDetector,
    contact_words,
)
from controller.runtime.headless import RunOptions, run
from controller.runtime.loop_options import LoopContext, LoopOptions, TickInfo
from controller.runtime.reset import stand
from controller.scenarios.source import AssemblySource

ROOT = Path(__file__).resolve().parents[1]


def weak_knees(tmp_path: Path) -> Path:
    """Scenario #1 without motions, 1.5 s, with both knees limited to 1 N·m: the robot cannot stand."""
    text = (ROOT / "config/scenarios/paper-1.toml").read_text()
    text = text.replace("duration = 20.0 ", "duration = 1.5 ")
    text = text.replace("window = [9.0, 19.0]", "window = [0.0, 1.5]")
    text = text[: text.index("# ---- motions")]
    text += "[torque_limits]\nLKneePitch = 1.0             # [N·m]\nRKneePitch = 1.0             # [N·m]\n"
    path = tmp_path / "weak-knees.toml"
    path.write_text(text)
    return path


def test_contact_names_are_said_in_words() -> None:
    assert contact_words("lfoot") == "left foot"
    assert contact_words("rhand") == "right hand"
    assert contact_words("l_palm") == "left palm"
    assert contact_words("wall_pad") == "wall_pad"  # not a side and a part: the name as it is


def test_a_contact_that_stops_pressing_is_a_fall_once_it_has_not_pressed_for_a_moment(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert main(["headless", "--scenario", str(weak_knees(tmp_path)), "--quiet", "--out", str(out)]) == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["fell"] is True
    cause, t_fall = summary["fall_cause"], summary["fell_at_s"]
    printed = capsys.readouterr().out
    assert f"the robot fell at t = {t_fall:.2f} s ({cause})" in printed
    # the rule applied to the recorder's wrenches (every tick, Sim.stacked_wrenches) at the detector's looks,
    # every CHECK_EVERY_S: the first look at which a contact had not pressed at any look for > LOST_AFTER_S
    series = np.load(out / "timeseries.npz")
    t, fz = series["t"], series["wrench_meas"][:, 2::6]  # (n, contacts): f_z, pressing < 0
    looks = np.flatnonzero(np.round(t / 1e-3).astype(int) % round(CHECK_EVERY_S / 1e-3) == 0)
    expected: tuple[float, int] | None = None
    since = np.full(fz.shape[1], np.inf)
    for k in looks:
        loose = fz[k] > -NOT_PRESSING_N
        since = np.where(loose, np.minimum(since, t[k]), np.inf)
        lost = np.flatnonzero(t[k] - since > LOST_AFTER_S)
        if lost.size:
            expected = (float(t[k]), int(lost[0]))
            break
    assert expected is not None
    names = ["lfoot", "rfoot", "lhand"]
    assert t_fall == pytest.approx(expected[0], abs=1e-9)
    assert cause == f"{contact_words(names[expected[1]])} lost contact"
    # and over that last moment the contact pressed on few ticks, if any (it is down, not chattering)
    window = (t > t_fall - LOST_AFTER_S) & (t <= t_fall)
    assert np.mean(fz[window, expected[1]] <= -NOT_PRESSING_N) < 0.2


def test_a_drop_of_the_com_and_a_diverged_simulation_are_falls() -> None:
    asm = AssemblySource("paper-1").build()
    sim = Sim(asm.robot)
    falls = FallDetector(sim, [(c.name, c.frame) for c in asm.contacts])
    z0 = 0.9
    falls.reset(z0)
    com = np.array([0.0, 0.0, z0 - COM_DROP_M + 1e-3])
    assert falls.check(0.0, com) is None  # standing height − 14.9 cm: not yet
    com[2] = z0 - COM_DROP_M - 1e-3
    fall = falls.check(0.001, com)
    assert fall is not None and fall.code == 0 and "centre of mass dropped more than 15 cm" in fall.cause
    assert falls.check(0.002, com) is None and falls.fallen is fall  # latched: one fall, reported once
    falls.reset(z0)
    assert falls.fallen is None
    sim.data.qvel[:] = 1e12  # past MuJoCo's 1e10 limit: it warns and resets the state to qpos0
    sim.step()
    assert sim.diverged_at
    fall = falls.check(sim.time, np.array([0.0, 0.0, z0]))
    assert fall is not None and fall.cause == "the simulation diverged"
    assert fall.sentence() == f"The robot fell at t = {fall.t:.2f} s (the simulation diverged)"
    sim.reset()  # a reset clears MuJoCo's record: the detector, reset too, sees a standing robot
    falls.reset(z0)
    assert falls.check(sim.time, np.array([0.0, 0.0, z0])) is None


def test_the_lockstep_summary_of_a_run_that_stands_has_no_fall(tmp_path: Path) -> None:
    text = weak_knees(tmp_path).read_text()
    path = tmp_path / "stands.toml"
    text = text[: text.index("[torque_limits]")].replace("duration = 1.5 ", "duration = 0.3 ")
    path.write_text(text.replace("window = [0.0, 1.5]", "window = [0.0, 0.3]"))
    summary = run(RunOptions(str(path))).summary
    assert summary["fell"] is False and summary["fell_at_s"] is None and summary["fall_cause"] is None


def _until(condition: Callable[[], bool], what: str, timeout_s: float = 60.0) -> None:
    end = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < end, f"timed out waiting for {what}"
        time.sleep(0.005)


@pytest.mark.parametrize("how", ["fall", "divergence"])
def test_reset_restores_the_standing_robot_exactly_as_it_started(how: str) -> None:
    """After a fall (the CoM sent 0.3 m sideways) or a diverged simulation (left where MuJoCo put it), a
    reset runs the very ticks the loop ran from its start: the same states and torques, tick for tick —
    so the simulation (MuJoCo's warnings, accelerations and their warm start), the QP's warm start, the last
    torque, the targets and the fall detector were all reset. A snapshot of its own state every tick
    (max_snapshot_age 0) makes the run deterministic (test_deadline.py)."""
    ticks: list[tuple[np.ndarray, np.ndarray]] = []
    cleared: dict[str, float] = {}
    resets: list[int] = []

    def hook(ctx: LoopContext, info: TickInfo) -> None:
        ticks.append((info.state.q.copy(), info.output.torque.copy()))

    def upset(ctx: LoopContext) -> None:
        if how == "divergence":
            ctx.sim.data.qvel[:] = 1e12  # past MuJoCo's 1e10: it warns and resets the state to qpos0
        else:
            com = ctx.controller.com().copy()
            ctx.targets.set_goal(0, [com + np.array([0.0, 0.3, 0.0])], ctx.sim.time)

    def reset(ctx: LoopContext) -> None:
        resets.append(ctx.tick)
        stand(ctx)
        data = ctx.sim.data
        cleared["warnings"] = float(data.warning.number.sum())
        cleared["qacc_warmstart"] = float(np.abs(data.qacc_warmstart).max())
        cleared["qacc"] = float(np.abs(data.qacc - fresh.data.qacc).max())  # mj_forward's, at rest
        cleared["time"] = float(data.time)

    options = LoopOptions(nonrt="thread", paced=False, max_snapshot_age=0, reset_on_divergence=False)
    loop = ControlLoop(options, on_tick=hook)
    fresh = Sim(loop.assembly.robot)  # a simulation that never ran
    assert loop.assembly.tasks[0].name == "com"
    with loop:
        _until(lambda: len(ticks) >= 300, "300 ticks")
        loop.commands.put(upset)
        _until(lambda: loop.context.fall.fallen is not None, "the fall")
        fall = loop.context.fall.fallen
        loop.commands.put(reset)
        _until(lambda: bool(resets) and len(ticks) >= resets[0] + 300, "300 ticks after the reset")
    assert fall is not None
    assert ("diverged" in fall.cause) == (how == "divergence")
    assert cleared == {"warnings": 0.0, "qacc_warmstart": 0.0, "qacc": 0.0, "time": 0.0}
    assert loop.context.fall.fallen is None and not loop.sim.diverged_at
    r = resets[0]
    for k in range(300):
        np.testing.assert_array_equal(ticks[r + k][0], ticks[k][0], err_msg=f"q, {k} ticks after the reset")
        np.testing.assert_array_equal(ticks[r + k][1], ticks[k][1], err_msg=f"Γ, {k} ticks after the reset")

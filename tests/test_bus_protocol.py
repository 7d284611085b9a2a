"""The protocol without Zenoh: command validation (fuzzed), the state record, the config reply, glides.

The receive path must survive any bytes: :func:`decode_command` is fuzzed with hypothesis on random bytes,
random JSON and well-typed but wrong messages, and must return a command or a rejection that names what
was wrong and what is allowed — never raise.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.bus.command_decoding import decode_command
from controller.bus.commands import CommandBuilder
from controller.bus.config_reply import catalog, presets
from controller.bus.live import LiveSettings
from controller.bus.protocol import (
    COMMAND_KINDS,
    Catalog,
    ControlCommand,
    GainsCommand,
    Rejection,
    TargetCommand,
    TaskEntry,
    WeightCommand,
)
from controller.bus.serve import load_settings, merge
from controller.bus.state_record import StateEncoder, StateLayout, dtype_from_layout, state_fields
from controller.errors import WbcError
from controller.robot.model import qpos_from_pin, qvel_from_pin, rotation_from_wxyz
from controller.robot.sim import Sim
from controller.runtime.loop_options import LoopContext, TickInfo
from controller.runtime.slowdown import SNAPSHOT
from controller.runtime.timing import LoopStatus
from controller.scenarios.assembly import Assembly
from controller.scenarios.glide import evaluate, quintic, start_glide
from tests.conftest import reply_of

ROOT = Path(__file__).resolve().parents[1]
BOX = ((-0.2, -0.2, 0.7), (0.2, 0.2, 1.1))
CATALOG = Catalog(
    tasks=(
        TaskEntry("com", 0, None, BOX),
        TaskEntry("rhand_pos", 0, None, ((-1.0, -1.0, 0.0), (1.0, 1.0, 2.0))),
        TaskEntry("rhand_ori", None, 0, None),
        TaskEntry("posture", None, None, None),
    ),
    presets=("priority", "identical"),
    methods=("proposed", "pinv"),
    scenario="paper-1",
    scenarios=("paper-1", "paper-2"),
)


def decode(kind: str, obj: object) -> object:
    return decode_command(kind, json.dumps(obj).encode(), CATALOG)


def test_valid_commands_decode() -> None:
    assert decode("target", {"task": "com", "position": [0, 0.02, 0.88], "id": "a"}) == TargetCommand(
        "a", "com", (0.0, 0.02, 0.88), None
    )
    target = decode("target", {"task": "rhand_ori", "orientation": [2e-3 + 1, 0, 0, 0]})
    assert isinstance(target, TargetCommand) and target.orientation == (1.0, 0.0, 0.0, 0.0)
    assert decode("weight", {"task": "contacts", "value": 10}) == WeightCommand("", "contacts", 10.0)
    assert decode("gains", {"task": "com", "kv": 5}) == GainsCommand("", "com", None, 5.0)
    assert decode("control", {"action": "start_scenario", "scenario": "paper-1"}) == ControlCommand(
        "", "start_scenario"
    )


@pytest.mark.parametrize(
    ("kind", "obj", "says", "allows"),
    [
        ("target", {"task": "rhnad", "position": [0, 0, 1]}, "unknown task", "com, rhand_pos"),
        ("target", {"task": "com", "position": [0, 0]}, "array of 3", "3 finite"),
        ("target", {"task": "com", "position": [0, 0, 5.0]}, "outside its workspace", "0.700…1.100"),
        ("target", {"task": "com", "position": [0, 0, "x"]}, "non-number", "3 finite"),
        ("target", {"task": "com", "position": [0, math.nan, 1]}, "non-finite", "3 finite"),
        ("target", {"task": "com", "position": [0, 0, 1e400]}, "non-finite", "3 finite"),
        ("target", {"task": "com", "orientation": [1, 0, 0, 0]}, "no orientation", "rhand_ori"),
        ("target", {"task": "rhand_ori", "orientation": [2, 0, 0, 0]}, "norm", "unit quaternion"),
        ("target", {"task": "posture", "position": [0, 0, 1]}, "no position", "com, rhand_pos"),
        ("target", {"task": "com"}, "position and/or orientation", "position"),
        ("weight", {"task": "com", "value": 1e13}, "out of range", "[0.001, 1e+12]"),
        ("weight", {"task": "com", "value": 1e-4}, "out of range", "[0.001, 1e+12]"),
        ("weight", {"task": "com", "value": True}, "must be a number", "[0.001"),
        ("weight", {"task": "com", "value": 10**400}, "not finite", "[0.001"),
        ("preset", {"name": "soft-ish"}, "unknown preset", "priority, identical"),
        ("method", {"name": "qp"}, "unknown method", "proposed, pinv"),
        ("gains", {"task": "com", "kp": -1}, "out of range", "[0, 10000]"),
        ("gains", {"task": "com"}, "kp and/or kv", "kp in"),
        ("control", {"action": "jump"}, "unknown action", "pause, resume, reset"),
        ("control", {"action": "start_scenario", "scenario": "paper-9"}, "not the loaded", "paper-1"),
        ("control", {"action": "pause", "extra": 1}, "unknown key", "id, action, scenario"),
        ("control", {"action": "pause", "id": 7}, "id must be a string", "at most 64"),
        ("control", [1, 2], "not an object", "JSON object"),
        ("frobnicate", {"action": "pause"}, "unknown command kind", "target, weight"),
    ],
)
def test_invalid_commands_say_what_is_wrong_and_what_is_allowed(
    kind: str, obj: object, says: str, allows: str
) -> None:
    result = decode(kind, obj)
    assert isinstance(result, Rejection), result
    assert says in result.message and allows in result.allowed, result


@pytest.mark.parametrize(
    ("payload", "says"),
    [
        (b"\xff\xfe", "not UTF-8"),
        (b"{", "not JSON"),
        (b'{"task": "com", "value": NaN}', "value is not finite"),
        (b'{"task": "com", "value": -Infinity}', "value is not finite"),
        (b"[" * 100000, "too large"),
        (b"[" * 5000 + b"]" * 5000, "not JSON"),
    ],
)
def test_undecodable_payloads_are_rejected(payload: bytes, says: str) -> None:
    result = decode_command("weight", payload, CATALOG)
    assert isinstance(result, Rejection) and says in result.message, result


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)
field_values = (
    st.sampled_from(["com", "rhand_pos", "rhand_ori", "posture", "contacts", "priority", "pause", "x"])
    | st.lists(st.floats() | st.integers(-(10**20), 10**20), max_size=8)
    | json_values
)
messages = st.dictionaries(
    st.sampled_from(
        ["id", "task", "position", "orientation", "value", "name", "kp", "kv", "action", "scenario"]
    ),
    field_values,
    max_size=5,
)


def _check(result: object) -> None:
    if isinstance(result, Rejection):
        assert result.message and result.allowed
        json.dumps(result.event())  # always encodable as an event
    else:
        assert isinstance(result, TargetCommand | WeightCommand | GainsCommand | ControlCommand) or hasattr(
            result, "kind"
        )


@settings(max_examples=300, deadline=None)
@given(kind=st.sampled_from([*COMMAND_KINDS, "nope", ""]), payload=st.binary(max_size=200))
def test_random_bytes_never_raise(kind: str, payload: bytes) -> None:
    _check(decode_command(kind, payload, CATALOG))


@settings(max_examples=500, deadline=None)
@given(kind=st.sampled_from(COMMAND_KINDS), obj=messages)
def test_well_typed_but_wrong_messages_never_raise(kind: str, obj: dict[str, object]) -> None:
    try:
        payload = json.dumps(obj).encode()
    except ValueError:
        payload = json.dumps(obj, allow_nan=True).encode()
    result = decode_command(kind, payload, CATALOG)
    _check(result)
    if isinstance(result, TargetCommand) and result.position is not None:  # accepted: inside the box
        entry = CATALOG.task(result.task)
        assert entry is not None and entry.workspace is not None
        assert all(math.isfinite(x) for x in result.position)
    if isinstance(result, WeightCommand):
        assert 1e-3 <= result.value <= 1e12


@settings(max_examples=200, deadline=None)
@given(obj=json_values)
def test_any_json_never_raises(obj: object) -> None:
    for kind in COMMAND_KINDS:
        _check(decode_command(kind, json.dumps(obj).encode(), CATALOG))


# ------------------------------------------------------------------------------------ glides


def test_quintic_meets_its_six_boundary_conditions() -> None:
    rng = np.random.default_rng(0)
    x0, v0, a0, x1 = rng.normal(size=(4, 3))
    c = quintic(x0, v0, a0, x1, 0.7)
    x, v, a = evaluate(c, 0.0)
    np.testing.assert_allclose(np.concatenate([x, v, a]), np.concatenate([x0, v0, a0]), atol=1e-12)
    x, v, a = evaluate(c, 0.7)
    np.testing.assert_allclose(np.concatenate([x, v, a]), np.concatenate([x1, 0 * x1, 0 * x1]), atol=1e-9)
    h = 1e-6  # finite differences: v = dx/dt, a = dv/dt inside the segment
    xp, vp, _ = evaluate(c, 0.3 + h)
    xm, vm, _ = evaluate(c, 0.3 - h)
    _, v, a = evaluate(c, 0.3)
    np.testing.assert_allclose((xp - xm) / (2 * h), v, atol=1e-6)
    np.testing.assert_allclose((vp - vm) / (2 * h), a, atol=1e-6)


# -------------------------------------------------------------------- one assembled controller


def test_a_replanned_glide_keeps_x_v_and_a_continuous(assembled: tuple[Assembly, Sim]) -> None:
    asm, _ = assembled
    gen, index = asm.targets, 0  # the CoM
    base = gen.base[index].values[0].copy()
    gen.set_goal(index, [base + np.array([0.0, 0.03, 0.0])], 1.0)
    before = gen.at(1.1 - 1e-4)[index], gen.at(1.1)[index]
    gen.set_goal(index, [base + np.array([0.02, -0.02, 0.0])], 1.1)  # re-plan mid-glide
    after = gen.at(1.1)[index], gen.at(1.1 + 1e-4)[index]
    np.testing.assert_allclose(after[0].values[0], before[1].values[0], atol=1e-12)
    np.testing.assert_allclose(after[0].velocity, before[1].velocity, atol=1e-9)
    np.testing.assert_allclose(after[0].acceleration, before[1].acceleration, atol=1e-6)
    assert np.linalg.norm(after[1].acceleration - before[0].acceleration) < 0.05  # no jump in ẍ_d
    final = gen.at(10.0)[index]
    np.testing.assert_allclose(final.values[0], base + np.array([0.02, -0.02, 0.0]), atol=1e-12)
    assert not final.velocity.any() and not final.acceleration.any()
    state = assembled[1].state()
    gen.hold(asm.controller.hold_targets(state.q, state.v))


def test_orientation_glide_ends_on_the_goal_rotation(assembled: tuple[Assembly, Sim]) -> None:
    asm, _ = assembled
    index = next(i for i, t in enumerate(asm.tasks) if t.name == "rhand_ori")
    task, current = asm.tasks[index], asm.targets.base[index]
    goal = pin.exp3(np.array([0.0, 0.0, 0.3])) @ current.values[0]
    glide = start_glide(task, current, [goal], 0.0)
    np.testing.assert_allclose(glide.at(task, 0.0, None).values[0], current.values[0], atol=1e-12)
    np.testing.assert_allclose(glide.at(task, glide.duration_s, None).values[0], goal, atol=1e-9)


def test_stopping_and_restarting_the_motions_is_continuous(assembled: tuple[Assembly, Sim]) -> None:
    asm, _ = assembled
    gen = asm.targets
    com = next(i for i, t in enumerate(asm.tasks) if t.name == "com")
    rest = gen.at(0.0)[com].values[0].copy()
    gen.start_motions(1.0)  # paper-1: the CoM moves from t0 + 10 s to t0 + 12 s
    assert gen.motions_running(1.0)
    mid = gen.at(11.5)[com]
    gen.stop_motions(11.5)  # under way: it finishes; the hand's motion (t0 + 14 s) is dropped
    np.testing.assert_allclose(gen.at(11.5)[com].values[0], mid.values[0], atol=1e-12)
    assert gen.motions_running(12.0) and not gen.motions_running(13.1)
    np.testing.assert_allclose(gen.at(20.0)[com].values[0], rest, atol=1e-12)
    gen.clear_motions()


def test_state_layout_round_trips_through_the_config_description(assembled: tuple[Assembly, Sim]) -> None:
    asm = assembled[0]
    reply, layout, held = reply_of(*assembled)
    text = json.dumps(reply, allow_nan=False)
    dtype = dtype_from_layout(json.loads(text)["state_layout"])
    assert dtype == layout.dtype and dtype.itemsize == layout.dtype.itemsize
    assert [t["name"] for t in reply["tasks"]] == [t.name for t in asm.tasks]
    model = mujoco.MjModel.from_xml_string(reply["robot"]["mjcf"])  # a client renders from this alone
    assert model.nq == asm.robot.nq and model.ngeom == asm.robot.mj_model.ngeom
    com = reply["tasks"][0]["workspace"]
    assert com["source"] == "default" and com["min"][2] < held[0].values[0][2] < com["max"][2]


def test_commands_apply_on_the_rt_side_and_report_outcomes(assembled: tuple[Assembly, Sim]) -> None:
    asm, sim = assembled
    state = sim.state()
    held = asm.controller.hold_targets(state.q, state.v)
    cat = catalog(asm, held)
    live = LiveSettings([asm.weights.tasks[t.name] for t in asm.tasks], 1.0, cat.methods, asm.method)
    builder = CommandBuilder(asm, live, presets(asm))
    ctx = LoopContext(asm, sim, lambda: None)

    def apply(kind: str, obj: dict[str, object]) -> None:
        msg = decode_command(kind, json.dumps(obj).encode(), cat)
        assert not isinstance(msg, Rejection), msg
        builder.build(msg)(ctx)

    apply("weight", {"task": "rhand_pos", "value": 1e5, "id": "w"})
    apply("preset", {"name": "identical"})
    apply("gains", {"task": "com", "kp": 50.0, "kv": 14.0})
    apply("control", {"action": "pause"})
    other = next(m for m in cat.methods if m != asm.method)
    apply("method", {"name": other})
    outcomes = [live.outcomes.get_nowait() for _ in range(5)]
    assert [o.accepted for o in outcomes] == [True, True, True, True, hasattr(asm, "set_method")]
    assert live.task_weights == [1e7] * len(asm.tasks)  # "identical" after the single weight
    assert live.commands_applied == 4 + hasattr(asm, "set_method")
    assert asm.controller.stack.tasks[0].kp == 50.0 and np.all(asm.controller.stack.kp[:3] == 50.0)
    assert ctx.paused
    if not hasattr(asm, "set_method"):
        assert "not available yet" in outcomes[4].message and other in outcomes[4].message
    asm.controller.stack.set_gains(0, 100.0, 20.0)


def test_controller_settings_file_and_flags(tmp_path: Path) -> None:
    settings = load_settings(ROOT / "config" / "controller.toml")
    assert settings.scenario == "paper-1" and settings.state_rate_hz is None  # the backend's default
    assert merge(settings, state_rate_hz=1000.0, scenario=None).state_rate_hz == 1000.0
    bad = tmp_path / "bad.toml"
    bad.write_text("state_rate = 5\n")
    with pytest.raises(WbcError, match="state_rate"):
        load_settings(bad)
    with pytest.raises(WbcError, match="1–1000 Hz"):
        merge(settings, state_rate_hz=5000.0)


def test_the_runtime_table_sets_the_deadline_and_rejects_what_it_does_not_know(tmp_path: Path) -> None:
    shipped = load_settings(ROOT / "config" / "controller.toml")
    assert (shipped.deadline, shipped.max_snapshot_age, shipped.snapshot_timeout_s) == ("soft", 0, 10.0)
    file = tmp_path / "controller.toml"
    file.write_text('[runtime]\ndeadline = "hard"\nmax_snapshot_age = 5\nsnapshot_timeout_s = 2.5\n')
    settings = load_settings(file)
    assert (settings.deadline, settings.max_snapshot_age, settings.snapshot_timeout_s) == ("hard", 5, 2.5)
    assert merge(settings, deadline="soft", max_snapshot_age=None).deadline == "soft"
    for text, says in (
        (
            "[runtime]\nmax_age = 3\n",
            "runtime.max_age: unknown key 'max_age'; allowed keys are: deadline, "
            "max_snapshot_age, snapshot_timeout_s",
        ),
        (
            '[runtime]\ndeadline = "firm"\n',
            "runtime.deadline: unknown value 'firm'; allowed values are: soft, hard",
        ),
        ("[runtime]\nmax_snapshot_age = 5000\n", "runtime.max_snapshot_age: must be ≤ 1000 ticks, got 5000"),
        ("[runtime]\nmax_snapshot_age = -1\n", "runtime.max_snapshot_age: must be ≥ 0, got -1"),
        ("[runtime]\nsnapshot_timeout_s = 0\n", "runtime.snapshot_timeout_s: must be > 0"),
        ("runtime = 3\n", "runtime: must be a table, got 3"),
    ):
        file.write_text(text)
        with pytest.raises(WbcError) as error:
            load_settings(file)
        assert str(error.value).startswith(f"{file}: {says}"), str(error.value)
    with pytest.raises(WbcError, match="unknown deadline 'firm'; deadlines are: soft, hard"):
        merge(settings, deadline="firm")


def test_the_record_says_why_the_loop_is_slow_and_when_the_robot_fell(
    assembled: tuple[Assembly, Sim],
) -> None:
    asm, sim = assembled
    state = sim.state()
    ctl, gen = asm.controller, asm.targets
    targets = gen.at(state.t)
    out = ctl.step(state.q, state.v, targets, ctl.snapshot(state.q, 0))
    info = TickInfo(9, state, targets, out, 0, 1000, 2, 0.5)
    live = LiveSettings([asm.weights.tasks[t.name] for t in asm.tasks], 1.0, ("proposed",), "proposed")
    layout = StateLayout(state_fields(asm))
    encoder = StateEncoder(asm, layout, live)
    ctx = LoopContext(asm, sim, lambda: None)
    reply = reply_of(asm, sim)[0]
    r = np.frombuffer(encoder.encode(ctx, info), dtype=layout.dtype, count=1)[0]
    assert np.isnan(r["rtf"]) and r["slowdown"] == 0  # no status yet
    assert np.isnan(r["fell_t"]) and r["fall_cause"] == -1
    ctx.status = LoopStatus(
        1000, 2.0, 4.0, 500.0, 900, 900, 0.3, 0.5, 0.6, 0.1, 2, 3, 13.0, 4, 0,
        rt_cpu_share=0.35, window_rtf=0.42, slowdown=SNAPSHOT,
    )  # fmt: skip
    ctx.fall.reset(0.9)
    ctx.fall.check(8.8, np.array([0.0, 0.0, 0.5]))  # the CoM 40 cm down
    r = np.frombuffer(encoder.encode(ctx, info), dtype=layout.dtype, count=1)[0]
    assert (r["rtf"], r["nonrt_p50_ms"], r["tick_p99_ms"], r["rt_cpu"]) == (0.42, 13.0, 0.6, 0.35)
    assert reply["runtime"]["slowdown_causes"][r["slowdown"]] == "snapshot"
    assert r["fell_t"] == 8.8
    assert reply["runtime"]["fall_causes"][r["fall_cause"]] == "the centre of mass dropped more than 15 cm"
    assert reply["runtime"]["fall_causes"][1:4] == [
        "left foot lost contact", "right foot lost contact", "left hand lost contact",
    ]  # fmt: skip
    assert (reply["runtime"]["deadline"], reply["runtime"]["max_snapshot_age"]) == ("soft", 0)


def test_the_encoded_record_carries_the_tick(assembled: tuple[Assembly, Sim]) -> None:
    asm, sim = assembled
    state = sim.state()
    ctl, gen = asm.controller, asm.targets
    gen.hold(ctl.hold_targets(state.q, state.v))
    targets = gen.at(state.t)
    out = ctl.step(state.q, state.v, targets, ctl.snapshot(state.q, 0))
    info = TickInfo(7, state, targets, out, 0, 1000, 2, 0.5)
    live = LiveSettings([asm.weights.tasks[t.name] for t in asm.tasks], 2.0, ("proposed", "pinv"), "pinv")
    live.applied("weight", "abc", "")
    layout = StateLayout(state_fields(asm))
    encoder = StateEncoder(asm, layout, live)
    ctx = LoopContext(asm, sim, lambda: None)
    r = np.frombuffer(encoder.encode(ctx, info), dtype=layout.dtype, count=1)[0]
    assert r["tick"] == 7 and r["t"] == state.t and r["method"] == 1 and r["age_ticks"] == 2
    assert r["last_command_id"] == b"abc" and r["commands_applied"] == 1 and r["contact_weight"] == 2.0
    np.testing.assert_array_equal(r["q"], qpos_from_pin(state.q))
    np.testing.assert_allclose(r["v"], qvel_from_pin(state.q, state.v), atol=1e-14)
    np.testing.assert_array_equal(r["tau"], out.torque)
    np.testing.assert_allclose(r["com"], sim.com(), atol=1e-9)  # Pinocchio's CoM = MuJoCo's
    for i, task in enumerate(asm.tasks):
        s = ctl.task_slices[i]
        np.testing.assert_array_equal(r[f"task.{task.name}.error"], out.errors[s])
        np.testing.assert_array_equal(r[f"task.{task.name}.opt"], out.xdd_opt[s])
        assert r[f"task.{task.name}.kp"] == task.kp
    ori = next(i for i, t in enumerate(asm.tasks) if t.kind == "orientation")
    quat = r[f"task.{asm.tasks[ori].name}.target"]
    np.testing.assert_allclose(rotation_from_wxyz(quat), targets[ori].values[0], atol=1e-12)
    for j, contact in enumerate(asm.contacts):
        np.testing.assert_array_equal(
            r[f"contact.{contact.name}.wrench_pred"], out.contact_wrench[6 * j : 6 * j + 6]
        )
        np.testing.assert_array_equal(
            r[f"contact.{contact.name}.margin"], out.contact_margin[11 * j : 11 * j + 11]
        )
        fz, my = out.contact_wrench[6 * j + 2], out.contact_wrench[6 * j + 4]
        assert r[f"contact.{contact.name}.cop_pred"][0] == pytest.approx(-my / fz)
    # measured values against MuJoCo directly: each orientation task's frame (a site) and the contacts' CoP
    model, data = sim._model, sim._data
    for task in asm.tasks:
        if task.kind == "orientation":
            site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, task.frame)
            actual = rotation_from_wxyz(r[f"task.{task.name}.actual"])
            np.testing.assert_allclose(actual, data.site_xmat[site].reshape(3, 3), atol=1e-9)
    measured = sim.stacked_wrenches([c.frame for c in asm.contacts]).reshape(-1, 6)
    for j, contact in enumerate(asm.contacts):
        fz, mx, my = measured[j, 2], measured[j, 3], measured[j, 4]
        assert fz < 0.0, "standing: every contact presses"
        np.testing.assert_allclose(r[f"contact.{contact.name}.cop_meas"], [-my / fz, mx / fz], atol=1e-12)
    # a new goal (another object) is converted again, the unchanged target quaternion is reused correctly
    turned = pin.utils.rpyToMatrix(0.1, -0.2, 0.3) @ targets[ori].values[0]
    gen.set_goal(ori, [turned], state.t)
    r2 = np.frombuffer(encoder.encode(ctx, info), dtype=layout.dtype, count=1)[0]
    np.testing.assert_allclose(rotation_from_wxyz(r2[f"task.{asm.tasks[ori].name}.goal"]), turned, atol=1e-12)
    np.testing.assert_allclose(
        rotation_from_wxyz(r2[f"task.{asm.tasks[ori].name}.target"]), targets[ori].values[0], atol=1e-12
    )
    gen.hold(ctl.hold_targets(state.q, state.v))


def test_the_encoded_cop_is_nan_where_a_contact_does_not_press(assembled: tuple[Assembly, Sim]) -> None:
    asm, sim = assembled
    state = sim.state()
    ctl, gen = asm.controller, asm.targets
    targets = gen.at(state.t)
    out = ctl.step(state.q, state.v, targets, ctl.snapshot(state.q, 0))
    out.contact_wrench[2] = 0.0  # the first contact's predicted f_z: exactly zero (no division warning)
    out.contact_wrench[8] = +5.0  # the second one pulls
    info = TickInfo(3, state, targets, out, 0, 1000, 0, 0.5)
    live = LiveSettings([asm.weights.tasks[t.name] for t in asm.tasks], 1.0, ("proposed",), "proposed")
    layout = StateLayout(state_fields(asm))
    with np.errstate(all="raise"):
        r = np.frombuffer(
            StateEncoder(asm, layout, live).encode(LoopContext(asm, sim, lambda: None), info),
            dtype=layout.dtype,
            count=1,
        )[0]
    first, second, third = (c.name for c in asm.contacts)
    assert np.isnan(r[f"contact.{first}.cop_pred"]).all() and np.isnan(r[f"contact.{second}.cop_pred"]).all()
    w = out.contact_wrench[12:18]
    np.testing.assert_allclose(r[f"contact.{third}.cop_pred"], [-w[4] / w[2], w[3] / w[2]], atol=1e-15)
    assert np.isfinite(r[f"contact.{first}.cop_meas"]).all()

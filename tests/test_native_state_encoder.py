"""The native state encoder (controller/native/state_encoder.cpp) against the Python one
(controller/bus/state_record.py's StateEncoder on its Python path) — never against itself:

- at every tick of a 0.3 s closed-loop lock-step run of paper-1 on the native backend (its motions moved to
  t = 0.1 s; a new orientation goal, new weights and a command id along the way; a switch to the qp baseline
  and back, whose ticks take the Python path), both encoders' records are equal field by field (floats to
  1e-12, integers exact), and byte for byte but for the stamp;
- the measured wrenches are refreshed on the same ticks (``meas_t``), their CoPs and the predicted ones
  equal, NaN where a contact does not press;
- the quaternions equal MuJoCo's ``mju_mat2Quat`` bit for bit on random and on ill-placed rotations (180°
  turns, ties between diagonal entries, a zero trace) and the base velocity in world axes
  ``mju_rotVecQuat``'s;
- a python-backend assembly keeps the Python path; bad plans and bad samples raise WbcError naming the
  problem; ``encode-bench`` times both encoders on the same ticks.

paper-1, -2 and -3 all have contacts: no scenario without any exists to run.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from fractions import Fraction
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from controller.baselines.methods import SWITCH_BLEND_TICKS
from controller.bench.encode_bench import run_encode_bench
from controller.bus.live import LiveSettings
from controller.bus.native_state import state_plan
from controller.bus.state_record import (
    ID_BYTES,
    StateEncoder,
    StateLayout,
    decode,
    int_fields,
    scalar_fields,
    state_fields,
)
from controller.errors import WbcError
from controller.robot.sim import Sim
from controller.runtime.loop_options import LoopContext, TickInfo
from controller.scenarios.assembly import Assembly, assemble, load_spec
from controller.wbc import native
from tests.test_native_step import early

FLOAT_TOL = 1e-12
RUN_TICKS = 300  # 0.3 s of 1 ms ticks
GOAL_TICK, WEIGHT_TICK, BASELINE_TICKS = 60, 120, (200, 215)  # the switch back blends for a few ticks


def numpy_matmul_fuses() -> bool:
    """Whether numpy's batched 3-vector × 3 × 3 products (Sim.stacked_wrenches's) sum by fused multiply-adds
    in row order, as the native measurement does: then the measured wrenches agree bit for bit, else to the
    last bit (numpy's BLAS kernel decides)."""
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(64, 2, 3)), rng.normal(size=(64, 3, 3))
    got = a @ b

    def fused(x: np.ndarray, m: np.ndarray, j: int) -> float:
        """x · m[:, j] rounded once per term: fma(x2, m2j, fma(x1, m1j, x0 m0j)) (no zeros here)."""
        acc = Fraction(0)
        for i in range(3):
            acc = Fraction(float(Fraction(x[i]) * Fraction(m[i, j]) + acc))
        return float(acc)

    exact = [fused(a[k, i], b[k], j) for k in range(64) for i in range(2) for j in range(3)]
    return got.reshape(-1).tolist() == exact


def assert_same_record(got: bytes, want: bytes, layout: StateLayout, where: str) -> None:
    """Field by field (floats to 1e-12, NaN where NaN; the rest exact), then byte for byte but the stamp (and
    the measured wrenches and their CoPs if numpy's BLAS does not fuse, see :func:`numpy_matmul_fuses`)."""
    a, b = decode(layout.dtype, got), decode(layout.dtype, want)
    for field in layout.fields:
        if field.name == "stamp":
            continue
        if field.dtype == "f8":
            np.testing.assert_allclose(a[field.name], b[field.name], rtol=0, atol=FLOAT_TOL, err_msg=where)
        else:
            assert np.array_equal(a[field.name], b[field.name]), f"{where}: {field.name}"
    skipped = ["stamp"]
    if not FUSES:
        skipped += [f.name for f in layout.fields if f.name.endswith(("wrench_meas", "cop_meas"))]
    masked = [bytearray(got), bytearray(want)]
    for name in skipped:
        at, size = layout.offset(name), layout.dtype.fields[name][0].itemsize  # type: ignore[index]
        for m in masked:
            m[at : at + size] = bytes(size)
    assert masked[0] == masked[1], f"{where}: the records differ in bytes outside {', '.join(skipped)}"


FUSES = numpy_matmul_fuses()


def live_of(asm: Assembly) -> LiveSettings:
    return LiveSettings(
        [asm.weights.tasks[t.name] for t in asm.tasks], 1.0, asm.controller.methods, asm.controller.method
    )


@pytest.fixture(scope="module")
def early_paper1(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = early("paper-1", tmp_path_factory.mktemp("paper-1"))
    path.write_text(path.read_text().replace("start = 0.2", "start = 0.1"))
    return path


@pytest.fixture(scope="module")
def standing() -> Iterator[tuple[Assembly, Sim]]:
    """paper-1 on the native backend, standing, every task held, one native tick done."""
    spec, robot = load_spec("paper-1")
    asm = assemble(spec, robot, backend="native")
    sim = Sim(robot)
    state = sim.state()
    asm.targets.clear_motions()
    asm.targets.hold(asm.controller.hold_targets(state.q, state.v))
    yield asm, sim


def one_tick(asm: Assembly, sim: Sim, tick: int = 0) -> tuple[LoopContext, TickInfo]:
    ctl = asm.controller
    state = sim.state()
    targets = asm.targets.at(state.t)
    out = ctl.step(state.q, state.v, targets, ctl.snapshot(state.q, tick))
    return LoopContext(asm, sim, lambda: None), TickInfo(tick, state, targets, out, 0, 1000, 0, 0.5)


# ---- the closed loop --------------------------------------------------------------------------------------
def test_native_records_equal_the_python_ones_in_a_closed_loop(early_paper1: Path) -> None:
    spec, robot = load_spec(str(early_paper1))
    asm = assemble(spec, robot, backend="native")
    ctl, gen = asm.controller, asm.targets
    assert ctl.native is not None and "qp" in ctl.methods
    sim = Sim(robot)
    sim.reset()
    state = sim.state()
    gen.hold(ctl.hold_targets(state.q, state.v))
    live = live_of(asm)
    layout = StateLayout(state_fields(asm))
    fast, reference = StateEncoder(asm, layout, live), StateEncoder(asm, layout, live, use_native=False)
    assert fast._native is not None and reference._native is None
    ctx = LoopContext(asm, sim, lambda: None)
    ori = next(i for i, t in enumerate(asm.tasks) if t.kind == "orientation")
    refreshed, native_ticks, quats = [], 0, set()
    for tick in range(RUN_TICKS):
        state = sim.state()
        if tick == GOAL_TICK:  # a glide to a turned goal: new goal tuple, moving rotation targets
            turned = pin.utils.rpyToMatrix(0.02, -0.03, 0.05) @ gen.goal(ori)[0]
            gen.set_goal(ori, [turned], state.t)
            live.applied("target", "goal-1", "")
        if tick == WEIGHT_TICK:
            live.task_weights = [2.0 * w for w in live.task_weights]
            live.contact_weight = 3.0
            live.applied("weight", "a-command-id-longer-than-24-bytes", "")
            ctx.late_ticks, ctx.paused = 2, tick % 2 == 0
        if tick in BASELINE_TICKS:
            asm.set_method("qp" if tick == BASELINE_TICKS[0] else "proposed")
            live.method = asm.method
        targets = gen.at(state.t)
        out = ctl.step(state.q, state.v, targets, ctl.snapshot(state.q, tick))
        info = TickInfo(tick, state, targets, out, 1_000_000 * tick, 1000 + tick, tick % 3, 0.1 * tick)
        native_ticks += fast._native.owns(out)
        before = reference._meas_t
        want = reference.encode(ctx, info)
        got = fast.encode(ctx, info)
        assert_same_record(got, want, layout, f"tick {tick}")
        if reference._meas_t != before:
            refreshed.append(tick)
        record = decode(layout.dtype, got)
        quats.add(tuple(record[f"task.{asm.tasks[ori].name}.target"]))
        sim.apply(out.torque)
        sim.step()
    assert not sim.diverged_at
    # the native step's ticks went native, the qp baseline's and the blend after it the Python path
    assert native_ticks == RUN_TICKS - (BASELINE_TICKS[1] - BASELINE_TICKS[0]) - SWITCH_BLEND_TICKS
    # the measured wrenches every MEAS_PERIOD_S (10 ticks, 11 where the summed sim time falls just short);
    # meas_t in the compared records says the native encoder refreshed them on the same ticks
    assert refreshed[0] == 0 and set(np.diff(refreshed)) <= {10, 11} and len(refreshed) > 25
    assert len(quats) > 100, "the orientation target moved (a new quaternion nearly every tick)"
    assert decode(layout.dtype, got)["last_command_id"] == b"a-command-id-longer-than"


def test_cops_are_nan_where_a_contact_does_not_press(standing: tuple[Assembly, Sim]) -> None:
    asm, sim = standing
    ctx, info = one_tick(asm, sim)
    info.output.contact_wrench[2] = 0.0  # the first contact's predicted f_z: exactly zero
    info.output.contact_wrench[8] = +5.0  # the second one pulls
    live = live_of(asm)
    layout = StateLayout(state_fields(asm))
    got = StateEncoder(asm, layout, live).encode(ctx, info)
    want = StateEncoder(asm, layout, live, use_native=False).encode(ctx, info)
    assert_same_record(got, want, layout, "pulling contacts")
    record = decode(layout.dtype, got)
    first, second, third = (c.name for c in asm.contacts)
    assert np.isnan(record[f"contact.{first}.cop_pred"]).all()
    assert np.isnan(record[f"contact.{second}.cop_pred"]).all()
    w = info.output.contact_wrench[12:18]
    assert record[f"contact.{third}.cop_pred"].tolist() == [-(w[4] / w[2]), w[3] / w[2]]
    assert np.isfinite(record[f"contact.{first}.cop_meas"]).all()


def test_a_python_backend_keeps_the_python_path() -> None:
    spec, robot = load_spec("paper-1")
    asm = assemble(spec, robot, backend="python")
    layout = StateLayout(state_fields(asm))
    assert StateEncoder(asm, layout, live_of(asm))._native is None
    with pytest.raises(WbcError, match="needs a controller with the native backend"):
        StateEncoder(asm, layout, live_of(asm), use_native=True)


def test_measured_wrenches_equal_the_sims(standing: tuple[Assembly, Sim]) -> None:
    """The native measurement from MuJoCo's data against Sim.stacked_wrenches, at states of a falling-free
    0.2 s of zero torque on a fresh sim (to 1e-12; bit for bit when numpy's matmul fuses)."""
    asm, _ = standing
    sim = Sim(asm.robot)
    layout = StateLayout(state_fields(asm))
    path = StateEncoder(asm, layout, live_of(asm))._native
    assert path is not None
    frames = [c.frame for c in asm.contacts]
    out = np.zeros(6 * len(frames))
    for step in range(200):
        sim.apply(np.zeros(asm.robot.k))
        sim.step()
        if step % 20:
            continue
        want = sim.stacked_wrenches(frames)
        path.measure(sim, out)
        np.testing.assert_allclose(out, want, rtol=0, atol=FLOAT_TOL)
        assert out.tobytes() == want.tobytes() or not FUSES
        assert np.abs(want).max() > 1.0, "the contacts carry the robot"


# ---- quaternions ------------------------------------------------------------------------------------------
def mujoco_quat(rotation: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rotation).reshape(9))
    return quat


def rotations() -> list[np.ndarray]:
    """Seeded random rotations, and the ones where the formula switches branch or ties."""
    rng = np.random.default_rng(16)
    out = [pin.exp3(rng.normal(size=3) * rng.uniform(0, math.pi)) for _ in range(2000)]
    axes: list[list[float]] = [*np.eye(3).tolist(), [1, 1, 0], [1, 0, 1], [0, 1, 1], [1, 1, 1], [1, -1, 0]]
    for axis in axes:
        unit = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
        for angle in (0.0, 1e-9, 0.5, 2 * math.pi / 3, math.pi / 2, math.pi - 1e-9, math.pi):
            out.append(pin.exp3(unit * angle))
    out += [np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])]
    return out


def test_quaternions_equal_mujocos() -> None:
    """Bit for bit, on rotations and on slightly scaled ones (where mju_mat2Quat normalises)."""
    core = native.load()
    for rotation in rotations():
        for scale in (1.0, 1.0 + 4e-16, 1.0 + 3e-15, 0.98):
            got = core.mat2quat(scale * rotation)
            want = mujoco_quat(scale * rotation)
            assert got.tobytes() == want.tobytes(), (scale * rotation, got, want)


def test_the_base_velocity_turns_as_mujocos() -> None:
    """R(q) v bit for bit equal to mju_rotVecQuat (the record's base linear velocity in world axes)."""
    core = native.load()
    rng = np.random.default_rng(15)
    for i in range(2000):
        quat = rng.normal(size=4) if i % 2 else np.array([1.0, *(1e-3 * rng.normal(size=3))])
        quat /= np.linalg.norm(quat)
        v = rng.normal(size=3)
        want = np.zeros(3)
        mujoco.mju_rotVecQuat(want, v, quat)
        assert core.rotate(quat, v).tobytes() == want.tobytes(), (quat, v)


# ---- bad input --------------------------------------------------------------------------------------------
def test_bad_plans_raise(standing: tuple[Assembly, Sim]) -> None:
    asm, _ = standing
    layout = StateLayout(state_fields(asm))
    core = native.load()
    ctl = asm.controller.native
    assert ctl is not None
    record = np.zeros(layout.dtype.itemsize, dtype=np.uint8)

    def plan() -> Any:
        return state_plan(asm, layout, scalar_fields(layout), int_fields(layout), ID_BYTES)

    def make(p: Any, targets: np.ndarray = ctl.targets, buffer: np.ndarray = record) -> Any:
        return core.StateEncoder(ctl.core, p, targets, buffer)

    p = plan()
    p.kp = p.kp[:-1]
    with pytest.raises(WbcError, match=f"{len(asm.tasks) - 1} offsets of kp for {len(asm.tasks)} tasks"):
        make(p)
    p = plan()
    p.q = p.v
    with pytest.raises(WbcError, match="overlaps"):
        make(p)
    p = plan()
    p.itemsize -= 8
    with pytest.raises(WbcError, match="ends past the record's"):
        make(p, buffer=record[:-8])
    p = plan()
    p.com += 4
    with pytest.raises(WbcError, match=r"com at byte .* is not aligned"):
        make(p)
    p = plan()
    p.int_sizes = [2, *p.int_sizes[1:]]
    with pytest.raises(WbcError, match="integers are 8, 4 or 1 bytes wide"):
        make(p)
    p = plan()
    p.tau = -1
    with pytest.raises(WbcError, match="no offset for tau"):
        make(p)
    p = plan()
    p.sites = p.sites[:1]
    with pytest.raises(WbcError, match=f"1 offsets of sites for {len(asm.contacts)} contacts"):
        make(p)
    # the arrays handed once: sizes, dtype, writability (never converted: the encoder writes in place)
    with pytest.raises(WbcError, match=f"the record has {record.size - 8} entries"):
        make(plan(), buffer=record[:-8])
    with pytest.raises(WbcError, match="the targets has"):
        make(plan(), targets=ctl.targets[:-1])
    with pytest.raises(WbcError, match="not aligned to 8 bytes"):
        make(plan(), buffer=np.zeros(record.size + 1, dtype=np.uint8)[1:])
    with pytest.raises(TypeError):
        make(plan(), buffer=np.zeros(record.size, dtype=np.float32))
    readonly = record.copy()
    readonly.flags.writeable = False
    with pytest.raises(TypeError):
        make(plan(), buffer=readonly)
    # MuJoCo's arrays are checked at the measurement: the model's sizes are known only to the data
    p = plan()
    p.sites = [10**6] * len(asm.contacts)
    encoder = make(p)
    data = Sim(asm.robot).data
    with pytest.raises(WbcError, match=r"contact #0's site 1000000 or body .* is not in MuJoCo's data"):
        encoder.bind(data.cfrc_ext, data.subtree_com, data.site_xpos, data.site_xmat, np.zeros(18))
    with pytest.raises(WbcError, match="site_xmat \\(nsite, 9\\) expected"):
        encoder.bind(data.cfrc_ext, data.subtree_com, data.site_xpos, data.site_xpos, np.zeros(18))
    with pytest.raises(WbcError, match="the measured wrenches' output has 17 entries; the encoder needs 18"):
        make(plan()).bind(data.cfrc_ext, data.subtree_com, data.site_xpos, data.site_xmat, np.zeros(17))
    with pytest.raises(WbcError, match="no MuJoCo data bound to measure from"):
        encoder.measure()


def test_bad_samples_raise(standing: tuple[Assembly, Sim]) -> None:
    asm, sim = standing
    ctx, info = one_tick(asm, sim)
    live = live_of(asm)
    layout = StateLayout(state_fields(asm))
    encoder = StateEncoder(asm, layout, live)
    path = encoder._native
    assert path is not None and path.native.output is not None
    output = path.native.output
    scalars = (*encoder.scalars(ctx, info, 0.0), *live.task_weights)
    ints = encoder.ints(ctx, info)
    good: list[Any] = [output, None, None, scalars, ints, b""]
    assert path.core.encode(*good) == encoder.buffer.tobytes()  # the sample: the record's bytes
    written = encoder.buffer.copy()

    def call(index: int, value: object) -> None:
        args = list(good)
        args[index] = value
        path.core.encode(*args)

    with pytest.raises(WbcError, match="the step's output buffer has"):
        call(0, output[:-1].copy())
    with pytest.raises(WbcError, match="the measured wrenches has 5 entries; the encoder needs 18"):
        call(1, np.zeros(5))
    with pytest.raises(WbcError, match=f"the goals has 1 entries; the encoder needs {path.core.goal_size}"):
        call(2, np.zeros(1))
    with pytest.raises(WbcError, match=f"the scalars has {len(scalars) - 1} entries"):
        call(3, scalars[:-1])
    with pytest.raises(WbcError, match="scalar #2 is not a number"):
        call(3, (*scalars[:2], "fast", *scalars[3:]))
    with pytest.raises(WbcError, match="integer #0 is not an integer"):
        call(4, (1.5, *ints[1:]))
    with pytest.raises(TypeError):  # float32 wrenches: refused, never converted
        call(1, np.zeros(18, dtype=np.float32))
    assert np.array_equal(encoder.buffer, written), "a sample that raised wrote nothing"


def test_encode_bench_times_both_encoders(tmp_path: Path) -> None:
    """``wbc-studio encode-bench``'s JSON: both encoders' figures from the same ticks (a short run)."""
    result = run_encode_bench(tmp_path, ticks=40)
    written = json.loads((tmp_path / "encode_bench.json").read_text())
    assert written == result and written["ticks"] == 40
    for name in ("native", "python"):
        assert set(written[name]) == {"p50_us", "mean_us", "p99_us"}
        assert 0.0 < written[name]["p50_us"] <= written[name]["p99_us"]
    assert written["python_vs_native_p50"] == written["python"]["p50_us"] / written["native"]["p50_us"]

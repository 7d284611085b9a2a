"""The native non-RT snapshot (controller/native/linalg.cpp, priority.cpp, dynamics.cpp) against the Python
reference (controller/wbc/linalg.py, priority.py, dynamics.py) and against independent references: numpy's SVD
and pseudo-inverse for the factorisations; the KKT oracles of design.md §4 run on the native snapshot in
tests/test_oracles.py. A native result is never compared only with itself.

- linalg: COD, its symmetric variant and the SVD twin on random and rank-deficient inputs (rank, Y⁺, the
  null space and range projectors); spd_inverse's decisions on SPD, singular, tiny and ill-conditioned
  matrices; the same WbcError messages for NaN/inf input and an unknown decomposition.
- priority_maps on the inputs the Python snapshot hands it, for paper-1's stack (Table 1 + posture), paper-3's
  (a conflicting task) and a task blocked by its contact, and on synthetic stacks that take each branch of the
  stacked Cholesky (a failing leading minor, the pivot-ratio and the absolute tests).
- the whole snapshot, WholeBodyController(backend="native") vs backend="python", on states recorded from short
  closed-loop lock-step runs of paper-1, paper-2 and paper-3: every matrix to 1e-9 relative to its largest
  entry, the rank decisions equal; with decomposition "svd" and with the pseudo-inverse resolution too.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import controller.wbc.dynamics as dynamics
from controller.errors import WbcError
from controller.runtime import headless
from controller.runtime.lockstep import LockstepSnapshots
from controller.scenarios.assembly import assemble, load_spec
from controller.scenarios.locations import config_dir
from controller.wbc import linalg, native, priority
from controller.wbc.dynamics import compute_snapshot
from controller.wbc.kinematics import Kinematics
from controller.wbc.step import ControllerSettings
from tests.test_oracles import BLOCKED, TABLE1, TABLE2, make_contacts, make_tasks, random_state

_native = native.load()

#: Snapshot matrices: native vs Python, relative to the largest entry of the Python one (the issue's 1e-9).
SNAPSHOT_TOL = 1e-9
#: Factorisations of well-separated random matrices, relative to the largest entry.
LINALG_TOL = 1e-10


def assert_close(
    ours: np.ndarray, reference: np.ndarray, tol: float, what: str = "", scale: float | None = None
) -> None:
    """``ours`` equals ``reference`` to ``tol`` relative to ``scale``: by default the reference's largest
    entry (1 for a zero one); 1 for projectors and orthonormality."""
    ours, reference = np.asarray(ours), np.asarray(reference)
    assert ours.shape == reference.shape, what
    if scale is None:
        scale = float(np.abs(reference).max(initial=0.0)) or 1.0
    np.testing.assert_allclose(ours, reference, rtol=0.0, atol=tol * scale, err_msg=what)


# ---- linalg ---------------------------------------------------------------------------------------------


def low_rank(rng: np.random.Generator, m: int, n: int, r: int) -> np.ndarray:
    return rng.normal(size=(m, r)) @ rng.normal(size=(r, n))


SHAPES = [(28, 28, 28), (28, 28, 16), (6, 28, 5), (6, 28, 6), (30, 12, 7), (30, 12, 12), (1, 1, 1), (3, 5, 0)]


@pytest.mark.parametrize(("m", "n", "r"), SHAPES)
def test_cod_equals_the_python_cod_and_numpys_svd(m: int, n: int, r: int) -> None:
    """Y⁺, the projectors onto null(Y) and range(Y) and the rank of the native COD equal numpy's SVD route
    (np.linalg.pinv at the same relative threshold) and linalg.cod's; the bases are orthonormal."""
    rng = np.random.default_rng(100 * m + n + r)
    y = low_rank(rng, m, n, r) if r else np.zeros((m, n))
    ours, python = _native.cod(y), linalg.cod(y)
    assert ours.rank == python.rank == np.linalg.matrix_rank(y) == r
    pinv = np.linalg.pinv(y, rcond=linalg.DEFAULT_RTOL)
    assert_close(ours.pinv, pinv, LINALG_TOL, "Y⁺ vs numpy")
    assert_close(ours.pinv, python.pinv, LINALG_TOL, "Y⁺ vs linalg.cod")
    null = np.asarray(ours.null_basis)
    assert null.shape == (n, n - r)
    assert_close(null.T @ null, np.eye(n - r), LINALG_TOL, "V₂ orthonormal", scale=1.0)
    assert_close(null @ null.T, np.eye(n) - pinv @ y, LINALG_TOL, "null projector", scale=1.0)
    rng_basis = np.asarray(ours.range_basis)
    assert rng_basis.shape == (m, r)
    assert_close(rng_basis @ rng_basis.T, y @ pinv, LINALG_TOL, "range projector", scale=1.0)


@pytest.mark.parametrize(("n", "r"), [(28, 16), (28, 28), (12, 12), (12, 1), (28, 22)])
@pytest.mark.parametrize("decomposition", ["cod", "svd"])
def test_symmetric_factorisations_equal_python_and_numpy(n: int, r: int, decomposition: str) -> None:
    """The PSD route (W = S Φ Sᵀ, a rank-deficient Λ_{i|p}⁻¹): cod_symmetric / the SVD twin against numpy's
    hermitian pseudo-inverse and linalg.rank_revealing(symmetric=True)."""
    rng = np.random.default_rng(n * r)
    root = rng.normal(size=(n, r)) * np.logspace(0, -3, r)  # singular values over six decades
    w = root @ root.T
    ours = _native.rank_revealing(w, decomposition, symmetric=True)
    python = linalg.rank_revealing(w, decomposition, symmetric=True)  # type: ignore[arg-type]
    assert ours.rank == python.rank == r
    pinv = np.linalg.pinv(w, rcond=linalg.DEFAULT_RTOL, hermitian=True)
    tol = 1e-8  # cond(W) ~ 1e6 here
    assert_close(ours.pinv, pinv, tol, "W⁺ vs numpy")
    assert_close(ours.pinv, python.pinv, tol, "W⁺ vs linalg")
    null = np.asarray(ours.null_basis)
    assert_close(null @ null.T, np.eye(n) - pinv @ w, tol, "N_w projector", scale=1.0)
    if decomposition == "cod":
        assert_close(_native.cod_symmetric(w).pinv, ours.pinv, 0.0, "cod_symmetric is rank_revealing's")


@pytest.mark.parametrize(("m", "n", "r"), SHAPES)
def test_svd_twin_equals_pythons(m: int, n: int, r: int) -> None:
    rng = np.random.default_rng(7 * m + n + r)
    y = low_rank(rng, m, n, r) if r else np.zeros((m, n))
    ours, python = _native.svd_rank_revealing(y), linalg.svd_rank_revealing(y)
    assert ours.rank == python.rank == r
    assert_close(ours.pinv, python.pinv, LINALG_TOL)
    assert_close(
        ours.null_basis @ ours.null_basis.T, python.null_basis @ python.null_basis.T, LINALG_TOL, scale=1
    )
    assert_close(
        ours.range_basis @ ours.range_basis.T, python.range_basis @ python.range_basis.T, LINALG_TOL, scale=1
    )


def spd_cases() -> Iterator[tuple[str, str, np.ndarray, float | None]]:
    """(kind, name, matrix, scale) for spd_inverse: every branch of its decisions."""
    rng = np.random.default_rng(11)
    for d in (1, 3, 6, 12, 28):
        root = rng.normal(size=(d, d))
        spd = root @ root.T + 0.1 * np.eye(d)
        yield "spd", f"spd {d}", spd, float(np.trace(spd))
        yield "spd", f"spd {d}, no scale", spd, None
        yield "tiny", f"tiny {d}", 1e-31 * spd, float(np.trace(spd))  # a blocked task: zero map
        if d > 1:
            low = rng.normal(size=(d, d - 1))
            yield "singular", f"singular {d}", low @ low.T, None  # Cholesky fails or a tiny last pivot
            yield "singular", f"singular {d}, scaled", low @ low.T, float(np.trace(low @ low.T))
            u, _ = np.linalg.qr(rng.normal(size=(d, d)))
            for tiny in (1e-7, 1e-16):  # Cholesky's pivot ratio ~√tiny either side of √rcond = 1e-5
                s = np.append(np.logspace(0, -3, d - 1), tiny)
                yield "conditioned", f"cond {d} {tiny:g}", (u * s) @ u.T, None
            asym = spd.copy()
            asym[0, -1] += 1e-3  # dpotrf reads the upper triangle; the fallback (m + mᵀ)/2
            yield "asymmetric", f"asymmetric {d}", asym, None
    yield "empty", "empty", np.zeros((0, 0)), None


@pytest.mark.parametrize("decomposition", ["cod", "svd"])
def test_spd_inverse_makes_the_pythons_decisions(decomposition: str) -> None:
    """Same full-rank decision as linalg.spd_inverse on every case and the same (pseudo-)inverse; numpy's
    inverse where Cholesky is clean."""
    decisions = set()
    for kind, name, m, scale in spd_cases():
        inv, full = _native.spd_inverse(m, decomposition, scale=scale)
        ref, ref_full = linalg.spd_inverse(m, decomposition, scale=scale)  # type: ignore[arg-type]
        assert full == ref_full, name
        decisions.add((kind, full))
        tol = 1e-7 if kind == "conditioned" or not full else 1e-9  # cond up to 1e7
        assert_close(inv, ref, tol, name)
        if full and m.size:  # Cholesky reads the upper triangle
            assert_close(inv, np.linalg.inv(np.triu(m) + np.triu(m, 1).T), 10 * tol, name)
    assert {("spd", True), ("tiny", False), ("singular", False), ("empty", True)} <= decisions
    assert {("conditioned", True), ("conditioned", False)} <= decisions


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_input_raises_the_pythons_error(value: float) -> None:
    """A corrupt state is a WbcError with the Python's message, in every factorisation."""
    bad = np.eye(4)
    bad[2, 2] = value
    rect = np.ones((3, 5))
    rect[1, 4] = value
    calls: list[tuple[Callable[..., Any], Callable[..., Any], np.ndarray]] = [
        (_native.cod, linalg.cod, rect),
        (_native.cod_symmetric, linalg.cod_symmetric, bad),
        (_native.svd_rank_revealing, linalg.svd_rank_revealing, rect),
        (
            lambda m: _native.spd_inverse(m, "cod", scale=4.0),
            lambda m: linalg.spd_inverse(m, "cod", scale=4.0),
            bad,
        ),
        (lambda m: _native.spd_inverse(m, "svd"), lambda m: linalg.spd_inverse(m, "svd"), bad),
    ]
    for ours, python, m in calls:
        with pytest.raises(WbcError, match="non-finite") as reference:
            python(m)
        with pytest.raises(WbcError) as got:
            ours(m)
        assert str(got.value) == str(reference.value)


def test_unknown_decomposition_raises_the_pythons_error() -> None:
    with pytest.raises(WbcError) as reference:
        linalg.rank_revealing(np.eye(3), "qr")  # type: ignore[arg-type]
    with pytest.raises(WbcError) as got:
        _native.rank_revealing(np.eye(3), "qr")
    assert str(got.value) == str(reference.value)
    assert "allowed: cod, svd" in str(got.value)


# ---- priority maps ------------------------------------------------------------------------------------


def priority_inputs(robot: Any, tasks: list[Any], contacts: list[Any], q: np.ndarray, **kwargs: Any) -> tuple:
    """The arguments the Python snapshot hands priority_maps at q (recorded from compute_snapshot)."""
    seen: list[tuple[tuple, dict]] = []
    original = dynamics.priority_maps

    def recording(*args: Any, **kw: Any) -> Any:
        seen.append((args, kw))
        return original(*args, **kw)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(dynamics, "priority_maps", recording)
        compute_snapshot(Kinematics(robot.pin_model), q, tasks, contacts, **kwargs)
    ((args, kw),) = seen
    return args, kw


def bounds_of(slices: tuple[slice, ...]) -> list[int]:
    return [0, *(s.stop for s in slices)]


def assert_same_maps(args: tuple, scales: list[float] | None) -> priority.PriorityMaps:
    m_all, jt_all, slices, w, is_force, decomposition = args
    python = priority.priority_maps(m_all, jt_all, slices, w, is_force, decomposition, scales=scales)
    ours = _native.priority_maps(
        m_all, jt_all, bounds_of(slices), w, list(is_force), decomposition, [] if scales is None else scales
    )
    assert ours.stacked == python.stacked
    assert tuple(ours.full_rank) == python.full_rank
    assert_close(ours.t_all, python.t_all, 1e-10, "T")
    for i, (lam, ref) in enumerate(zip(ours.lambdas, python.lambdas, strict=True)):
        assert_close(lam, ref, 1e-10, f"Λ_{i + 1}|p")
    return python


@pytest.fixture(scope="module")
def wall_robot() -> Any:
    from controller.robot.model import load_robot

    return load_robot("wall")


STACKS = {
    # paper-1: Table 1 + posture on three contacts; the stacked Cholesky takes T1–T5, the posture recurses
    "paper-1": ([*TABLE1, ("posture", "posture", "", ())], ("lsole", "rsole", "lpalm"), 5),
    # paper-3: Table 2 on the feet; lhand conflicts with lelbow: the recursion from lhand on
    "paper-3": (TABLE2, ("lsole", "rsole"), 2),
    # a position task on a contact frame: blocked (zero map), the recursion from it on
    "blocked": (BLOCKED, ("lsole", "rsole"), 1),
}


@pytest.mark.parametrize("stack", list(STACKS))
@pytest.mark.parametrize("decomposition", ["cod", "svd"])
def test_priority_maps_equal_pythons_on_the_paper_stacks(
    wall_robot: Any, stack: str, decomposition: str
) -> None:
    """T_i, Λ_{i|p}, the rank decisions and the stacked count equal priority.py's, with and without the
    absolute (scale) test, at seeded random states."""
    spec, frames, expected_stacked = STACKS[stack]
    tasks, contacts = make_tasks(wall_robot, spec), make_contacts(wall_robot, frames)
    for seed in range(4):
        q, _ = random_state(wall_robot, 11 if stack == "blocked" else seed)
        args, kw = priority_inputs(wall_robot, tasks, contacts, q, decomposition=decomposition)
        python = assert_same_maps(args, kw["scales"])
        assert python.stacked == expected_stacked
        assert_same_maps(args, None)
    if stack == "blocked":
        assert python.full_rank == (True, False, True)
    if stack != "paper-1":
        assert not all(python.full_rank)


def synthetic_stack(rng: np.random.Generator, dims: list[int], k: int = 12) -> tuple[np.ndarray, ...]:
    root = rng.normal(size=(k, k))
    w = root @ root.T + np.eye(k)
    jt = rng.normal(size=(sum(dims), k))
    m_all = rng.normal(size=(sum(dims), k))
    return m_all, jt, w


@pytest.mark.parametrize(
    "case", ["independent", "zero-task", "duplicate-rows", "tiny-task", "force", "force-last", "one-task"]
)
def test_priority_maps_branches_on_synthetic_stacks(case: str) -> None:
    """Each branch of the stacked prefix (dpotrf's failing leading minor, the pivot ratio, the absolute test)
    and force tasks (P_i = I, J̃_{i|p}ᵀ as the core), native vs priority.py."""
    rng = np.random.default_rng(sum(map(ord, case)))
    dims = [3, 2, 4, 3] if case != "one-task" else [5]
    m_all, jt, w = synthetic_stack(rng, dims)
    bounds = np.cumsum([0, *dims])
    slices = tuple(slice(int(a), int(b)) for a, b in itertools.pairwise(bounds))
    force = [False] * len(dims)
    scales: list[float] | None = None
    if case == "zero-task":  # task 2's rows exactly zero: dpotrf stops at its first pivot (info > 0)
        jt[slices[1]] = 0.0
    elif case == "duplicate-rows":  # task 3 repeats task 1's rows: a rounding-sized pivot
        jt[slices[2]][:3] = jt[slices[0]]
    elif case == "tiny-task":  # task 3 uniformly tiny: the absolute test against its scale
        jt[slices[2]] *= 1e-9
        scales = [float(np.sum(jt[s] ** 2)) * 1e12 for s in slices]
    elif case == "force":
        force = [False, True, False, True]
    elif case == "force-last":
        force = [True, False, False, True]
        jt[slices[2]][:3] = jt[slices[0]]
    args = (m_all, jt, slices, w, force, "cod")
    python = assert_same_maps(args, scales)
    if case == "independent":
        assert python.stacked == 4
    if case in ("zero-task", "duplicate-rows", "tiny-task"):
        assert python.stacked < 4 and not all(python.full_rank)


# ---- the whole snapshot ---------------------------------------------------------------------------------

#: Every how many ticks of a recorded run a state is kept (1 s at 1 kHz: 40 states per scenario).
RECORD_EVERY = 25
RECORD_S = 1.0
#: The scenarios' motions start at 10–11 s; the recorded runs move them here [s] so that the states move.
MOTION_START_S = 0.1


def early_motions(scenario: str, folder: Path) -> Path:
    """A copy of ``scenario``'s file with every motion starting at MOTION_START_S (only motions have a
    ``start``)."""
    text = (config_dir() / "scenarios" / f"{scenario}.toml").read_text()
    path = folder / f"{scenario}.toml"
    path.write_text(re.sub(r"(?m)^start = [0-9.]+", f"start = {MOTION_START_S}", text))
    return path


def recorded_states(scenario: str) -> list[tuple[int, np.ndarray]]:
    """(tick, q) every RECORD_EVERY ticks of a closed-loop lock-step run of ``scenario`` (a name or a file;
    Python backend, in-process snapshots), taken where the run asks for the snapshot of its tick."""
    states: list[tuple[int, np.ndarray]] = []

    class Recording(LockstepSnapshots):
        def at(self, tick: int, q: np.ndarray) -> Any:
            if tick % RECORD_EVERY == 0:
                states.append((tick, q.copy()))
            return super().at(tick, q)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(headless, "LockstepSnapshots", Recording)
        result = headless.run(
            headless.RunOptions(scenario=scenario, duration=RECORD_S, snapshot_worker=False)
        )
    assert not result.summary["fell"], scenario
    return states


@pytest.fixture(scope="module", params=["paper-1", "paper-2", "paper-3"])
def recorded(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> tuple[str, list[tuple[int, np.ndarray]]]:
    """A scenario and the states of its 1 s run with early motions (paper-1 and -2 move the CoM and the right
    hand, paper-3 starts its left-hand ramp)."""
    scenario = request.param
    states = recorded_states(str(early_motions(scenario, tmp_path_factory.mktemp(scenario))))
    moved = max(float(np.abs(q - states[0][1]).max()) for _, q in states)
    assert moved > 5e-3, f"{scenario}: the recorded states hardly move ({moved:g} rad)"
    return scenario, states


MATRICES = ("jbar_c_t", "lambda_c", "jbar_c_t_s", "j_phi", "j_jbar_c", "s_phi", "t_tasks", "t_w", "grasp")


def assert_same_snapshot(
    ours: dynamics.DynamicsSnapshot, python: dynamics.DynamicsSnapshot, what: str
) -> None:
    assert ours.native is not None and python.native is None
    assert ours.tick == python.tick
    np.testing.assert_array_equal(ours.q, python.q)
    assert ours.task_slices == python.task_slices
    assert ours.w_rank == python.w_rank, what
    assert ours.task_full_rank == python.task_full_rank, what
    for name in MATRICES:
        assert_close(getattr(ours, name), getattr(python, name), SNAPSHOT_TOL, f"{what}: {name}")
    assert len(ours.lambdas) == len(python.lambdas)
    for i, (lam, ref) in enumerate(zip(ours.lambdas, python.lambdas, strict=True)):
        assert_close(lam, ref, SNAPSHOT_TOL, f"{what}: Λ_{i + 1}|p")
    assert len(ours.qp_terms) == len(python.qp_terms) == 6
    for name, term, ref in zip(
        ("T", "E", "PE", "EᵀPE", "C_c E", "W T"), ours.qp_terms, python.qp_terms, strict=True
    ):
        assert_close(term, ref, SNAPSHOT_TOL, f"{what}: qp {name}")


@pytest.mark.parametrize(
    ("decomposition", "method"), [(None, None), ("svd", None), (None, "pinv")], ids=["cod", "svd", "pinv"]
)
def test_native_snapshot_equals_pythons_on_recorded_states(
    recorded: tuple[str, list[tuple[int, np.ndarray]]], decomposition: str | None, method: str | None
) -> None:
    """WholeBodyController with backend="native" vs "python", both assembled from the scenario, at the states
    of a closed-loop run: every matrix of the snapshot and its QP terms to 1e-9 relative, the rank decisions
    equal — with the paper's COD, with the SVD, and with the pseudo-inverse resolution (method pinv)."""
    scenario, states = recorded
    assert len(states) == round(RECORD_S * 1000 / RECORD_EVERY)
    spec, robot = load_spec(scenario)
    built = {
        backend: assemble(spec, robot, method=method, decomposition=decomposition, backend=backend)
        for backend in native.BACKENDS
    }
    ours, python = built["native"].controller, built["python"].controller
    assert ours.native is not None and python.native is None
    ranks = set()
    for tick, q in states:
        a, b = ours.snapshot(q, tick), python.snapshot(q, tick)
        assert_same_snapshot(a, b, f"{scenario} tick {tick}")
        ranks.add(b.task_full_rank)
    if scenario == "paper-3":  # the posture (and lhand when it conflicts) fail the Λ⁻¹ tests: the recursion
        assert all(not r[-1] for r in ranks)


def test_unknown_resolution_raises_the_pythons_error(wall_robot: Any) -> None:
    tasks, contacts = make_tasks(wall_robot, TABLE1), make_contacts(wall_robot)
    q = wall_robot.standing_q
    with pytest.raises(WbcError) as reference:
        compute_snapshot(Kinematics(wall_robot.pin_model), q, tasks, contacts, resolution="rebalance")
    backend = native.NativeBackend(
        wall_robot.pin_model, tasks, contacts, wall_robot.torque_limits, [1.0] * 5, 1.0, ControllerSettings()
    )
    with pytest.raises(WbcError) as got:
        backend.snapshot(q, 0, "rebalance", ())
    assert str(got.value) == str(reference.value)
    assert "allowed: dynamically_consistent, pseudo_inverse" in str(got.value)


def test_a_native_snapshot_reads_and_pickles_as_a_dynamics_snapshot(wall_robot: Any) -> None:
    """The native backend's snapshot makes its fields when first read (``native.NativeSnapshot``): every
    field reads as the handle's, and pickling gives the plain ``DynamicsSnapshot`` without the handle."""
    import dataclasses
    import pickle

    tasks, contacts = make_tasks(wall_robot, TABLE1), make_contacts(wall_robot)
    backend = native.NativeBackend(
        wall_robot.pin_model, tasks, contacts, wall_robot.torque_limits, [1.0] * 5, 1.0, ControllerSettings()
    )
    snap = backend.snapshot(wall_robot.standing_q, 7, "dynamically_consistent", dynamics.task_slices(tasks))
    assert isinstance(snap, dynamics.DynamicsSnapshot) and snap.tick == 7
    handle = snap.native
    for name in MATRICES:
        np.testing.assert_array_equal(getattr(snap, name), getattr(handle, name))
    np.testing.assert_array_equal(snap.q, wall_robot.standing_q)
    assert snap.w_rank == handle.w_rank and len(snap.qp_terms) == 6 and len(snap.lambdas) == len(tasks)
    copy = pickle.loads(pickle.dumps(snap))
    assert type(copy) is dynamics.DynamicsSnapshot and copy.native is None
    for f in dataclasses.fields(dynamics.DynamicsSnapshot):
        if f.name == "native":
            continue
        mine, theirs = getattr(snap, f.name), getattr(copy, f.name)
        if isinstance(mine, tuple) and mine and isinstance(mine[0], np.ndarray):
            assert all(np.array_equal(a, b) for a, b in zip(mine, theirs, strict=True)), f.name
        else:
            np.testing.assert_array_equal(mine, theirs, err_msg=f.name)
    with pytest.raises(AttributeError):
        _ = snap.not_a_field  # type: ignore[attr-defined]

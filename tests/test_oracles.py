"""Oracles 1–4 of design.md §4 on the full robot at seeded random states, to 1e-8.

Every check compares the controller's operational-space algebra against the KKT solve of eq. 1
(tests/oracle.py), never against itself. The snapshot oracles (dynamic consistency, the contact wrench
prediction, the pseudo-inverse baseline, the force task, the blocked task) run on both backends: the Python
reference (controller/wbc/dynamics.py) and the native core's snapshot (controller/native/dynamics.cpp).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from controller.errors import WbcError
from controller.robot.model import load_robot
from controller.wbc.contacts import PlaneContact, stacked_rows
from controller.wbc.dynamics import compute_snapshot
from controller.wbc.kinematics import Kinematics
from controller.wbc.linalg import cod, dc_inverse, spd_inverse, svd_rank_revealing
from controller.wbc.native import BACKENDS
from controller.wbc.qp import TaskOrientedQp
from controller.wbc.step import ControllerSettings, WholeBodyController
from controller.wbc.tasks import Task, TaskStack, TaskTarget, build_task
from controller.wbc.tasks.parts import ComPart, FrameOrientationPart, FramePositionPart, PosturePart
from tests.oracle import KktOracle

TOL = 1e-8
SEEDS = range(4)


@pytest.fixture(scope="module")
def robot():
    return load_robot("wall")


def make_tasks(robot, spec):
    tasks = []
    for prio, (name, kind, frame, axes) in enumerate(spec, start=1):
        tasks.append(
            build_task(
                name=name,
                kind=kind,
                frame=frame,
                axes=axes,
                priority=prio,
                kp=100.0,
                kv=20.0,
                frame_ids=robot.frame_ids,
                nv=robot.nv,
            )
        )
    return tasks


TABLE1 = [
    ("com", "com", "", ()),
    ("rhand_pos", "position", "rhand", ()),
    ("trunk_ori", "orientation", "trunk", ()),
    ("torso_ori", "orientation", "torso", (0, 2)),
    ("rhand_ori", "orientation", "rhand", ()),
]
TABLE2 = [
    ("com_trunk", "com_orientation", "trunk", ()),
    ("lelbow", "pose", "lelbow", ()),
    ("lhand", "pose", "lhand", ()),
    ("posture", "posture", "", ()),
]


def make_contacts(robot, frames=("lsole", "rsole", "lpalm")):
    """The paper's coefficients (section IV): feet μ 0.5, CoP ±75 × ±50 mm; palm μ 0.05, CoP ±5 mm."""
    out = []
    for f in frames:
        if f.endswith("palm"):
            out.append(PlaneContact(f, f, robot.frame_id(f), 0.05, -30.0, (-0.005, 0.005), (-0.005, 0.005)))
        else:
            out.append(PlaneContact(f, f, robot.frame_id(f), 0.5, -30.0, (-0.075, 0.075), (-0.05, 0.05)))
    return out


def random_state(robot, seed):
    rng = np.random.default_rng(seed)
    q = robot.standing_q.copy()
    q[:3] += rng.normal(0, 0.05, 3)
    quat = pin.Quaternion(pin.exp3(rng.normal(0, 0.2, 3)) @ pin.Quaternion(q[3:7]).matrix())
    q[3:7] = quat.coeffs()
    lo, hi = robot.joint_lower, robot.joint_upper
    q[7:] = np.clip(q[7:] + rng.normal(0, 0.3, robot.k), lo + 0.05, hi - 0.05)
    v = rng.normal(0, 0.5, robot.nv)
    return q, v


def task_acceleration(oracle: KktOracle, task: Task, qdd: np.ndarray) -> np.ndarray:
    """ẍ of a task's selected rows from the oracle's q̈ (Pinocchio kinematics, not the controller's)."""
    rows = []
    for part in task.parts:
        if isinstance(part, ComPart):
            rows.append(oracle.com_acceleration(qdd))
        elif isinstance(part, FramePositionPart):
            rows.append(oracle.frame_acceleration(part.frame_id, qdd)[:3])
        elif isinstance(part, FrameOrientationPart):
            rows.append(oracle.frame_acceleration(part.frame_id, qdd)[3:])
        elif isinstance(part, PosturePart):
            rows.append(qdd[6:])
    return np.concatenate(rows)[list(task.rows)]


def drifts(robot, tasks, contacts, q, v, snap):
    kin = Kinematics(robot.pin_model)
    kin.update_motion(q, v)
    stack = TaskStack(tasks)
    stack.evaluate(kin, stack.hold_targets(kin))
    jdq = stack.drift.copy()
    a_c = np.concatenate([kin.contact_drift(c.frame_id) for c in contacts])
    return jdq - snap.j_phi @ kin.h - snap.j_jbar_c @ a_c, kin.h, a_c


def standing_problem(robot, v):
    """Table 1 on both soles and the palm at the standing posture with velocity v: the QP's inputs
    (tasks, contacts, q, snapshot, (c, h, J̇_c q̇))."""
    tasks, contacts = make_tasks(robot, TABLE1), make_contacts(robot)
    q = robot.standing_q.copy()
    snap = compute_snapshot(Kinematics(robot.pin_model), q, tasks, contacts)
    return tasks, contacts, q, snap, drifts(robot, tasks, contacts, q, v, snap)


def snapshot_of(robot, tasks, contacts, q, backend="python", decomposition="cod", resolution=None):
    """The snapshot at q from the Python reference (dynamics.compute_snapshot) or the native core (a
    WholeBodyController with backend "native", whose snapshot controller/native/dynamics.cpp computes)."""
    resolution = resolution or "dynamically_consistent"
    if backend == "python":
        kin = Kinematics(robot.pin_model)
        return compute_snapshot(kin, q, tasks, contacts, decomposition=decomposition, resolution=resolution)
    settings = ControllerSettings(decomposition=decomposition, backend=backend)
    weights = [1.0] * len(tasks)
    ctl = WholeBodyController(
        robot.pin_model, tasks, contacts, robot.torque_limits, weights, settings=settings
    )
    snap = ctl.snapshot(q, resolution=resolution)
    assert snap.native is not None
    return snap


def torque_from(snap, u, f_opt):
    return snap.t_tasks @ u + snap.t_w @ f_opt


@pytest.mark.parametrize("seed", SEEDS)
def test_stacked_task_evaluation_matches_jacobians_and_placements(robot, seed):
    """The RT tick's stacked ẋ, x_d − x and ẍ* (one gather over every task) against Pinocchio's own
    Jacobians (ẋ = J q̇) and placements, task by task, with masked rows (torso roll/yaw) and targets away
    from the state."""
    tasks = make_tasks(robot, [*TABLE1, ("posture", "posture", "", ())])
    q, v = random_state(robot, seed)
    kin = Kinematics(robot.pin_model)
    kin.update_motion(q, v)
    stack = TaskStack(tasks)
    rng = np.random.default_rng(300 + seed)
    targets = []
    for t in tasks:
        values = []
        for part in t.parts:
            if isinstance(part, FrameOrientationPart):
                values.append(pin.exp3(rng.normal(0, 0.3, 3)))
            else:
                values.append(rng.normal(0, 0.5, part.dim))
        targets.append(TaskTarget(tuple(values), rng.normal(0, 1, t.full_dim), rng.normal(0, 1, t.full_dim)))
    reference = stack.evaluate(kin, targets).copy()
    data = robot.pin_model.createData()
    pin.computeJointJacobians(robot.pin_model, data, q)
    pin.updateFramePlacements(robot.pin_model, data)
    pin.centerOfMass(robot.pin_model, data, q)
    jcom = pin.jacobianCenterOfMass(robot.pin_model, data, q)
    for t, s, target in zip(tasks, stack.slices, targets, strict=True):
        jac, err = [], []
        for part, desired in zip(t.parts, target.values, strict=True):
            if isinstance(part, ComPart):
                jac.append(jcom)
                err.append(desired - data.com[0])
            elif isinstance(part, PosturePart):
                jac.append(np.hstack([np.zeros((robot.k, 6)), np.eye(robot.k)]))
                err.append(desired - q[7:])
            else:
                j6 = pin.getFrameJacobian(robot.pin_model, data, part.frame_id, pin.LOCAL_WORLD_ALIGNED)
                placement = data.oMf[part.frame_id]
                if isinstance(part, FramePositionPart):
                    jac.append(j6[:3])
                    err.append(desired - placement.translation)
                else:
                    jac.append(j6[3:])
                    err.append(pin.log3(desired @ placement.rotation.T))
        rows = list(t.rows)
        velocity = (np.vstack(jac) @ v)[rows]
        error = np.concatenate(err)[rows]
        np.testing.assert_allclose(stack.velocity[s], velocity, atol=TOL, err_msg=t.name)
        np.testing.assert_allclose(stack.error[s], error, atol=TOL, err_msg=t.name)
        expected = target.acceleration[rows] + t.kp * error + t.kv * (target.velocity[rows] - velocity)
        np.testing.assert_allclose(reference[s], expected, atol=TOL, err_msg=t.name)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("decomposition", ["cod", "svd"])
@pytest.mark.parametrize("backend", BACKENDS)
def test_feasible_tasks_are_all_exact(robot, seed, decomposition, backend):
    """Oracle 1: with non-conflicting feasible tasks every task meets its ẍ_i* (Table 1, three contacts)."""
    tasks, contacts = make_tasks(robot, TABLE1), make_contacts(robot)
    q, v = random_state(robot, seed)
    snap = snapshot_of(robot, tasks, contacts, q, backend, decomposition)
    assert snap.w_rank == robot.nv - 18
    c, _, _ = drifts(robot, tasks, contacts, q, v, snap)
    rng = np.random.default_rng(100 + seed)
    xdd = rng.normal(0, 1.0, c.size)
    oracle = KktOracle(robot.pin_model, q, v, [ct.frame_id for ct in contacts])
    qdd, _ = oracle.solve(torque_from(snap, xdd - c, np.zeros(18)))
    for t, s in zip(tasks, snap.task_slices, strict=True):
        np.testing.assert_allclose(task_acceleration(oracle, t, qdd), xdd[s], atol=TOL, err_msg=t.name)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("backend", BACKENDS)
def test_lower_tasks_never_move_higher_ones(robot, seed, backend):
    """Oracle 1: changing ẍ_2*… leaves task 1 unchanged, also when a lower task conflicts (Table 2)."""
    tasks, contacts = make_tasks(robot, TABLE2), make_contacts(robot, ("lsole", "rsole"))
    q, v = random_state(robot, seed)
    snap = snapshot_of(robot, tasks, contacts, q, backend)
    c, _, _ = drifts(robot, tasks, contacts, q, v, snap)
    oracle = KktOracle(robot.pin_model, q, v, [ct.frame_id for ct in contacts])
    rng = np.random.default_rng(200 + seed)
    xdd = rng.normal(0, 1.0, c.size)
    base, _ = oracle.solve(torque_from(snap, xdd - c, np.zeros(12)))
    for level in range(1, len(tasks)):
        other = xdd.copy()
        for s in snap.task_slices[level:]:
            other[s] += rng.normal(0, 5.0, s.stop - s.start)
        qdd, _ = oracle.solve(torque_from(snap, other - c, np.zeros(12)))
        for t in tasks[:level]:
            np.testing.assert_allclose(
                task_acceleration(oracle, t, qdd),
                task_acceleration(oracle, t, base),
                atol=TOL,
                err_msg=t.name,
            )
    # the first two tasks are met exactly, the posture (rank-deficient last level) is not
    for t, s in zip(tasks[:2], snap.task_slices[:2], strict=True):
        np.testing.assert_allclose(task_acceleration(oracle, t, base), xdd[s], atol=TOL)
    assert not snap.task_full_rank[-1]


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("backend", BACKENDS)
def test_contact_wrench_prediction(robot, seed, backend):
    """Oracle 2: F_c of the KKT solve equals eq. 13 at the same ρ; G F_c^opt = 0 ⇒ ΔF_c = F_c^opt."""
    tasks, contacts = make_tasks(robot, TABLE1), make_contacts(robot)
    q, v = random_state(robot, seed)
    snap = snapshot_of(robot, tasks, contacts, q, backend)
    c, h, a_c = drifts(robot, tasks, contacts, q, v, snap)
    rng = np.random.default_rng(300 + seed)
    xdd = rng.normal(0, 1.0, c.size)
    null_g = svd_rank_revealing(snap.grasp).null_basis
    f_opt = null_g @ rng.normal(0, 20.0, null_g.shape[1])
    oracle = KktOracle(robot.pin_model, q, v, [ct.frame_id for ct in contacts])
    gamma = torque_from(snap, xdd - c, f_opt)
    _, f_kkt = oracle.solve(gamma)
    predicted = snap.jbar_c_t_s @ gamma - (snap.jbar_c_t @ h - snap.lambda_c @ a_c)  # eq. 8
    np.testing.assert_allclose(predicted, f_kkt, atol=1e-7 * max(1.0, np.abs(f_kkt).max()))
    _, f_zero = oracle.solve(torque_from(snap, xdd - c, np.zeros(18)))
    np.testing.assert_allclose(f_kkt - f_zero, f_opt, atol=1e-7 * np.abs(f_opt).max())
    np.testing.assert_allclose(snap.grasp @ (f_kkt - f_zero), 0.0, atol=1e-7 * np.abs(f_opt).max())
    qdd_opt, _ = oracle.solve(gamma)
    qdd_zero, _ = oracle.solve(torque_from(snap, xdd - c, np.zeros(18)))
    np.testing.assert_allclose(qdd_opt, qdd_zero, atol=TOL)  # Γ_c leaves q̈ unchanged


def test_cod_equals_svd_on_rank_deficient_inputs():
    """Oracle 3: COD pseudo-inverse, null space and the dynamically consistent inverse equal the SVD's."""
    rng = np.random.default_rng(7)
    for m, n, r in [(28, 28, 16), (6, 28, 5), (30, 12, 7)]:
        y = rng.normal(size=(m, r)) @ rng.normal(size=(r, n))
        a, b = cod(y), svd_rank_revealing(y)
        assert a.rank == b.rank == r
        np.testing.assert_allclose(a.pinv, b.pinv, atol=1e-10)
        np.testing.assert_allclose(a.null_basis @ a.null_basis.T, b.null_basis @ b.null_basis.T, atol=1e-10)
        wroot = rng.normal(size=(n, n))
        weight = wroot @ wroot.T + n * np.eye(n)
        np.testing.assert_allclose(dc_inverse(y, weight, "cod"), dc_inverse(y, weight, "svd"), atol=1e-9)


def test_spd_inverse_against_numpy():
    """Λ = (J̃ W J̃ᵀ)⁺ of eq. 12: numpy's inverse when Cholesky is clean, numpy's pseudo-inverse when the matrix
    is rank deficient, zero for a uniformly tiny one (a blocked task), and never a clean claim on NaN/inf."""
    rng = np.random.default_rng(11)
    for d in (1, 3, 6, 12):
        root = rng.normal(size=(d, d))
        spd = root @ root.T + 0.1 * np.eye(d)
        inv, full = spd_inverse(spd, scale=float(np.trace(spd)))
        assert full
        np.testing.assert_allclose(inv, np.linalg.inv(spd), rtol=1e-9, atol=1e-12)
        if d > 1:
            low = rng.normal(size=(d, d - 1))
            singular = low @ low.T
            pinv, full = spd_inverse(singular)
            assert not full
            np.testing.assert_allclose(pinv, np.linalg.pinv(singular, rcond=1e-10, hermitian=True), atol=1e-8)
        tiny, full = spd_inverse(1e-31 * spd, scale=float(np.trace(spd)))
        assert not full and not tiny.any()
    for value in (np.nan, np.inf):  # a corrupt state: a clear error, not a LAPACK shape error or a number
        bad = np.eye(4)
        bad[2, 2] = value
        with pytest.raises(WbcError, match="non-finite"):
            spd_inverse(bad, scale=4.0)
        with pytest.raises(WbcError, match="non-finite"):
            cod(bad)
    assert spd_inverse(np.zeros((0, 0)))[1]


@pytest.mark.parametrize("seed", SEEDS)
def test_dc_inverse_of_s_nc_is_phi_s_w_pinv(robot, seed):
    """Eq. 17–20 with Y = S N_c and weight A give Φ Sᵀ W⁺ (the closed form the controller uses)."""
    contacts = make_contacts(robot)
    q, v = random_state(robot, seed)
    oracle = KktOracle(robot.pin_model, q, v, [ct.frame_id for ct in contacts])
    kkt_inv = np.linalg.inv(oracle.kkt)
    phi = kkt_inv[: robot.nv, : robot.nv]  # the KKT inverse's top-left block is Φ = A⁻¹ N_cᵀ
    a_inv = np.linalg.inv(oracle.a)
    jbar = a_inv @ oracle.jc.T @ np.linalg.inv(oracle.jc @ a_inv @ oracle.jc.T)
    s_nc = (np.eye(robot.nv) - jbar @ oracle.jc)[6:]
    w = phi[6:, 6:]
    expected = phi[:, 6:] @ np.linalg.pinv(w, rcond=1e-9, hermitian=True)
    got = dc_inverse(s_nc, oracle.a, "cod")
    np.testing.assert_allclose(got, expected, atol=1e-8 * np.abs(expected).max())


@pytest.mark.parametrize("seed", SEEDS)
def test_qp_solution_meets_every_row_and_stays_dynamically_consistent(robot, seed):
    """Oracle 4: at the QP solution every inequality row holds, G F_c^opt = 0, and applying Γ in the KKT
    system realises ẍ^opt exactly for every (feasible) task."""
    v = np.random.default_rng(seed).normal(0, 0.2, robot.nv)
    tasks, contacts, q, snap, (c, h, a_c) = standing_problem(robot, v)
    limit = robot.torque_limits.copy()
    qp = TaskOrientedQp(tasks, contacts, -limit, limit)
    qp.set_weights([1e7, 1e7, 1e3, 1e3, 1e3], 1.0)
    ref = np.random.default_rng(400 + seed).normal(0, 3.0, c.size)
    res = qp.solve(snap, ref, c, h, a_c)
    assert_oracle_4(robot, tasks, contacts, q, v, snap, res, limit)


def assert_oracle_4(robot, tasks, contacts, q, v, snap, res, limit):
    """Every row of eq. 15 and the torque limits hold, G F_c^opt = 0, and the KKT system at (q, v) given
    the QP's Γ realises its predicted wrench and every task's ẍ^opt."""
    assert res.ok, res.status
    cc, dc = stacked_rows(tuple(contacts))
    assert np.all(cc @ res.contact_wrench <= dc + 1e-5)
    assert np.all(np.abs(res.torque) <= limit + 1e-5)
    np.testing.assert_allclose(snap.grasp @ res.rho[-18:], 0.0, atol=1e-5)
    oracle = KktOracle(robot.pin_model, q, v, [ct.frame_id for ct in contacts])
    qdd, f_kkt = oracle.solve(res.torque)
    np.testing.assert_allclose(f_kkt, res.contact_wrench, atol=1e-6 * np.abs(f_kkt).max())
    for t, s in zip(tasks, snap.task_slices, strict=True):
        np.testing.assert_allclose(
            task_acceleration(oracle, t, qdd), res.xdd_opt[s], atol=TOL, err_msg=t.name
        )


@pytest.mark.parametrize("prepared", [False, True])
def test_a_new_snapshot_adopted_in_the_slack_gives_the_same_solution(robot, prepared):
    """Oracle 4 across an adoption: after a solve at one state, the QP takes the snapshot of another — in
    the tick's own solve, or beforehand with ``prepare`` (the RT thread's slack) — and its solution there
    meets every row and is realised exactly by the KKT system at that state."""
    v = np.random.default_rng(7).normal(0, 0.2, robot.nv)
    tasks, contacts, q, snap, (c, h, a_c) = standing_problem(robot, v)
    limit = robot.torque_limits.copy()
    qp = TaskOrientedQp(tasks, contacts, -limit, limit)
    qp.set_weights([1e7, 1e7, 1e3, 1e3, 1e3], 1.0)
    ref = np.random.default_rng(8).normal(0, 3.0, c.size)
    assert qp.solve(snap, ref, c, h, a_c).ok
    q2 = q.copy()
    q2[7:] += np.random.default_rng(9).normal(0, 0.01, robot.k)
    snap2 = compute_snapshot(Kinematics(robot.pin_model), q2, tasks, contacts)
    c2, h2, a_c2 = drifts(robot, tasks, contacts, q2, v, snap2)
    if prepared:
        qp.prepare(snap2)
    res = qp.solve(snap2, ref, c2, h2, a_c2)
    assert_oracle_4(robot, tasks, contacts, q2, v, snap2, res, limit)


@pytest.mark.parametrize("seed", SEEDS)
def test_bounded_task_rows_hold_in_the_realised_motion(robot, seed):
    """The state-dependent limits on ẍ^opt (capture.py's, on CoM x and y) hold for the motion the KKT
    system realises from the QP's Γ, and the other rows of oracle 4 still hold."""
    v = np.random.default_rng(seed).normal(0, 0.2, robot.nv)
    tasks, contacts, q, snap, (c, h, a_c) = standing_problem(robot, v)
    limit = robot.torque_limits.copy()
    qp = TaskOrientedQp(tasks, contacts, -limit, limit, bounded_rows=(0, 1))
    qp.set_weights([1e7, 1e7, 1e3, 1e3, 1e3], 1.0)
    ref = np.random.default_rng(500 + seed).normal(0, 3.0, c.size)
    ref[:2] = (2.0, -2.0)  # [m/s²] asked for ...
    lower, upper = np.array([-0.3, -0.5]), np.array([0.4, 0.1])  # ... and allowed
    res = qp.solve(snap, ref, c, h, a_c, lower, upper)
    assert res.ok, res.status
    oracle = KktOracle(robot.pin_model, q, v, [ct.frame_id for ct in contacts])
    qdd, f_kkt = oracle.solve(res.torque)
    com_xy = oracle.com_acceleration(qdd)[:2]
    np.testing.assert_allclose(com_xy, res.xdd_opt[:2], atol=TOL)
    assert np.all(com_xy >= lower - 1e-5) and np.all(com_xy <= upper + 1e-5)
    np.testing.assert_allclose(com_xy, [0.4, -0.5], atol=1e-4)  # pressed against the bound nearest ẍ*
    cc, dc = stacked_rows(tuple(contacts))
    assert np.all(cc @ res.contact_wrench <= dc + 1e-5)
    np.testing.assert_allclose(f_kkt, res.contact_wrench, atol=1e-6 * np.abs(f_kkt).max())


def palm_use(res, contacts) -> float:
    """Largest share of its CoP bounds the palm's predicted wrench uses [-] (1: on a bound)."""
    j = [c.name for c in contacts].index("lpalm")
    f = res.contact_wrench[6 * j : 6 * j + 6]
    return float(max(abs(f[3] / f[2]) / 0.005, abs(f[4] / f[2]) / 0.005))


def test_bounds_scaled_wrench_cost_takes_the_palm_off_its_bounds_and_keeps_every_row(robot):
    """With W = I the contact cost parks the narrow palm on its CoP bounds; weighed by its bounds
    (wrench_scale="bounds") it uses a fraction of them, every row still holds and the feasible tasks stay
    realised exactly in the KKT oracle's motion."""
    v = np.zeros(robot.nv)
    tasks, contacts, q, snap, (c, h, a_c) = standing_problem(robot, v)
    limit = robot.torque_limits.copy()
    oracle = KktOracle(robot.pin_model, q, v, [ct.frame_id for ct in contacts])
    cc, dc = stacked_rows(tuple(contacts))
    use = {}
    for scale in ("uniform", "bounds"):
        qp = TaskOrientedQp(tasks, contacts, -limit, limit, wrench_scale=scale)
        qp.set_weights([1e7, 1e7, 1e3, 1e3, 1e3], 1.0)
        res = qp.solve(snap, np.zeros(c.size), c, h, a_c)  # stand still
        assert res.ok, res.status
        assert np.all(cc @ res.contact_wrench <= dc + 1e-5)
        qdd, f_kkt = oracle.solve(res.torque)
        np.testing.assert_allclose(f_kkt, res.contact_wrench, atol=1e-6 * np.abs(f_kkt).max())
        for t, s in zip(tasks, snap.task_slices, strict=True):
            np.testing.assert_allclose(
                task_acceleration(oracle, t, qdd), res.xdd_opt[s], atol=TOL, err_msg=t.name
            )
        assert np.abs(res.xdd_opt).max() < 1e-2  # standing still: barely amended
        use[scale] = palm_use(res, contacts)
    assert use["uniform"] > 0.99  # on a bound
    assert use["bounds"] < 0.6


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("backend", BACKENDS)
def test_pseudo_inverse_resolution_breaks_dynamic_consistency(robot, seed, backend):
    """Oracle 4 (second half): the pseudo-inverse J̃ misses task 1 measurably where ours is exact."""
    tasks, contacts = make_tasks(robot, TABLE1), make_contacts(robot)
    q, v = random_state(robot, seed)
    oracle = KktOracle(robot.pin_model, q, v, [ct.frame_id for ct in contacts])
    rng = np.random.default_rng(500 + seed)
    misses = {}
    for resolution in ("dynamically_consistent", "pseudo_inverse"):
        snap = snapshot_of(robot, tasks, contacts, q, backend, resolution=resolution)
        c, _, _ = drifts(robot, tasks, contacts, q, v, snap)
        xdd = np.random.default_rng(600 + seed).normal(0, 1.0, c.size)
        qdd, _ = oracle.solve(torque_from(snap, xdd - c, np.zeros(18)))
        misses[resolution] = np.linalg.norm(
            task_acceleration(oracle, tasks[0], qdd) - xdd[snap.task_slices[0]]
        )
    del rng
    assert misses["dynamically_consistent"] < TOL
    assert misses["pseudo_inverse"] > 1e-3


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("backend", BACKENDS)
def test_force_task_applies_its_operational_force_dynamically_consistently(robot, seed, backend):
    """Remark 1: a force task (priority 1, right hand) commanded F gives Δẍ = M W⁺ Mᵀ ΔF, with M (the task's
    response to unit joint torques) and W = S Φ Sᵀ both read off the KKT system, and the lower tasks cannot
    change its acceleration."""
    spec = [
        ("rhand_force", "force", "rhand", ()),
        ("com", "com", "", ()),
        ("trunk_ori", "orientation", "trunk", ()),
    ]
    tasks, contacts = make_tasks(robot, spec), make_contacts(robot)
    q, v = random_state(robot, seed)
    snap = snapshot_of(robot, tasks, contacts, q, backend)
    c, _, _ = drifts(robot, tasks, contacts, q, v, snap)
    oracle = KktOracle(robot.pin_model, q, v, [ct.frame_id for ct in contacts])
    rng = np.random.default_rng(700 + seed)
    u = np.concatenate([rng.normal(0, 20.0, 3), rng.normal(0, 1.0, 6) - c[3:]])  # F [N]; ẍ* − c of the rest
    f_rows = snap.task_slices[0]
    base, _ = oracle.solve(torque_from(snap, u, np.zeros(18)))
    x0 = task_acceleration(oracle, tasks[0], base)
    # independent reference: M from unit torques through the KKT system, W from its inverse
    free = task_acceleration(oracle, tasks[0], oracle.solve(np.zeros(robot.k))[0])
    m = np.column_stack(
        [task_acceleration(oracle, tasks[0], oracle.solve(e)[0]) - free for e in np.eye(robot.k)]
    )
    w = np.linalg.inv(oracle.kkt)[6 : robot.nv, 6 : robot.nv]
    response = m @ np.linalg.pinv(w, rcond=1e-9, hermitian=True) @ m.T  # Λ⁻¹ of the force task
    delta_f = rng.normal(0, 20.0, 3)
    pushed = u.copy()
    pushed[f_rows] += delta_f
    qdd, _ = oracle.solve(torque_from(snap, pushed, np.zeros(18)))
    np.testing.assert_allclose(task_acceleration(oracle, tasks[0], qdd) - x0, response @ delta_f, atol=1e-7)
    lower = u.copy()
    lower[3:] += rng.normal(0, 5.0, 6)
    qdd, _ = oracle.solve(torque_from(snap, lower, np.zeros(18)))
    np.testing.assert_allclose(task_acceleration(oracle, tasks[0], qdd), x0, atol=TOL)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_task_blocked_by_its_contact_gets_no_torque_and_the_others_stay_exact(robot, backend):
    """A position task on a contact frame (the left sole) can do nothing: Λ_{i|p}⁻¹ ≈ 0 must give a zero map
    (not a 1e31 gain), and the other tasks keep meeting their references in the KKT oracle."""
    spec = [
        ("com", "com", "", ()),
        ("lsole_pos", "position", "lsole", ()),
        ("trunk_ori", "orientation", "trunk", ()),
    ]
    tasks, contacts = make_tasks(robot, spec), make_contacts(robot, ("lsole", "rsole"))
    q, v = random_state(robot, 11)
    snap = snapshot_of(robot, tasks, contacts, q, backend)
    assert snap.task_full_rank == (True, False, True)
    blocked = snap.task_slices[1]
    assert np.abs(snap.t_tasks[:, blocked]).max() < 1e-6
    c, _, _ = drifts(robot, tasks, contacts, q, v, snap)
    xdd = np.random.default_rng(12).normal(0, 1.0, c.size)
    oracle = KktOracle(robot.pin_model, q, v, [ct.frame_id for ct in contacts])
    qdd, _ = oracle.solve(torque_from(snap, xdd - c, np.zeros(12)))
    for i in (0, 2):
        s = snap.task_slices[i]
        np.testing.assert_allclose(task_acceleration(oracle, tasks[i], qdd), xdd[s], atol=TOL)


BLOCKED = [
    ("com", "com", "", ()),
    ("lsole_pos", "position", "lsole", ()),
    ("trunk_ori", "orientation", "trunk", ()),
]


@pytest.mark.parametrize(
    ("spec", "feet_only", "expected"), [(TABLE1, False, 5), (TABLE2, True, 2), (BLOCKED, True, 1)]
)
def test_the_oracles_exercise_both_the_stacked_cholesky_and_the_recursion(
    robot, monkeypatch, spec, feet_only, expected
):
    """The priority maps come from one Cholesky of J̃ W J̃ᵀ for the leading tasks that pass the Λ_{i|p}⁻¹ tests
    and from the recursion after them; the KKT oracles above run on configurations that take each route
    (Table 1: all five stacked; Table 2: the recursion from lhand on, which conflicts; a task blocked by its
    contact: from that task on)."""
    import controller.wbc.dynamics as dynamics

    seen: list[int] = []
    original = dynamics.priority_maps

    def recording(*args, **kwargs):
        maps = original(*args, **kwargs)
        seen.append(maps.stacked)
        return maps

    monkeypatch.setattr(dynamics, "priority_maps", recording)
    tasks = make_tasks(robot, spec)
    contacts = make_contacts(robot, ("lsole", "rsole")) if feet_only else make_contacts(robot)
    for seed in SEEDS:
        compute_snapshot(Kinematics(robot.pin_model), random_state(robot, seed)[0], tasks, contacts)
    assert seen == [expected] * len(SEEDS)

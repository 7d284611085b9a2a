"""The lock-step snapshot schedules (controller/runtime/lockstep.py): ages; worker process = in-process."""

from __future__ import annotations

import numpy as np
import pytest

from controller.errors import WbcError
from controller.runtime.headless import RunOptions, run
from controller.runtime.lockstep import LockstepSnapshots
from controller.scenarios.assembly import assemble, load_spec


@pytest.mark.parametrize("every", [1, 2])
def test_pipelined_ages_are_n_to_2n_minus_1(every: int) -> None:
    """Pipelined: the snapshot of q_k is used from tick k + N to k + 2N − 1 (q_0's from tick 0)."""
    result = run(
        RunOptions("paper-1", duration=0.02, snapshot_every=every, pipelined=True, snapshot_worker=False)
    )
    age = result.recorder.arrays()["age_ticks"]
    ticks = np.arange(age.size)
    expected = np.where(ticks < 2 * every, ticks, every + ticks % every)
    np.testing.assert_array_equal(age, expected)


def test_synchronous_ages_are_0_to_n_minus_1() -> None:
    result = run(RunOptions("paper-1", duration=0.02, snapshot_every=3))
    age = result.recorder.arrays()["age_ticks"]
    np.testing.assert_array_equal(age, np.arange(age.size) % 3)


def test_worker_process_gives_the_in_process_run_bit_for_bit() -> None:
    """The pipelined schedule computed by the worker process (shared memory, the other core) and in-process
    are the same computation: every recorded signal is bit-for-bit identical."""
    options = RunOptions("paper-1", duration=0.3, snapshot_every=2, pipelined=True)
    by_worker = run(options)
    in_process = run(
        RunOptions("paper-1", duration=0.3, snapshot_every=2, pipelined=True, snapshot_worker=False)
    )
    assert by_worker.summary["snapshot_worker"] and not in_process.summary["snapshot_worker"]
    a, b = by_worker.recorder.arrays(), in_process.recorder.arrays()
    for key in ("torque", "wrench_pred", "wrench_meas", "com", "qp_iter", "age_ticks"):
        assert np.array_equal(a[key], b[key]), key
    assert np.array_equal(a["err/com"], b["err/com"])
    assert not np.array_equal(
        a["torque"], run(RunOptions("paper-1", duration=0.3, snapshot_every=2)).recorder.arrays()["torque"]
    )


def test_prefetched_synchronous_snapshots_give_the_computed_ones_bit_for_bit(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """headless.run starts each synchronous snapshot on the native core's non-RT thread while it records
    the previous tick (LockstepSnapshots.prefetch): the same snapshot as computed at the tick, so every
    recorded signal equals a run without the prefetch bit for bit."""
    prefetched = run(RunOptions("paper-1", duration=0.3))
    assert prefetched.summary["backend"] == "native"
    monkeypatch.setattr(LockstepSnapshots, "prefetch", lambda self, tick, q: None)
    computed = run(RunOptions("paper-1", duration=0.3))
    a, b = prefetched.recorder.arrays(), computed.recorder.arrays()
    for key in ("torque", "wrench_pred", "wrench_meas", "com", "qp_iter", "age_ticks"):
        assert np.array_equal(a[key], b[key]), key


def test_a_prefetch_for_another_state_is_not_used() -> None:
    """A snapshot started for a state the tick does not have (a reset moved the sim) is claimed and
    dropped: the tick computes its own."""
    spec, robot = load_spec("paper-1")
    ctl = assemble(spec, robot).controller
    snapshots = LockstepSnapshots(ctl, 1)
    q0 = robot.standing_q.copy()
    snapshots.start(q0)
    moved = q0.copy()
    moved[9] += 0.1
    snapshots.prefetch(1, moved)
    snap, _ = snapshots.at(1, q0)
    assert snap.tick == 1 and np.array_equal(snap.q, q0)
    snapshots.prefetch(2, moved)
    snap, _ = snapshots.at(2, moved)
    assert snap.tick == 2 and np.array_equal(snap.q, moved)
    reference = ctl.reference_snapshot(moved, 2)
    np.testing.assert_allclose(snap.t_tasks, reference.t_tasks, rtol=1e-9, atol=1e-9)
    snapshots.prefetch(3, q0)
    snapshots.close()  # claims the pending one
    with pytest.raises(WbcError, match="no snapshot is being computed"):
        assert ctl.native is not None
        ctl.native.core.snapshot_end()

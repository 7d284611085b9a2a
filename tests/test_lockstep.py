"""The lock-step snapshot schedules (controller/runtime/lockstep.py): ages; worker process = in-process."""

from __future__ import annotations

import numpy as np
import pytest

from controller.runtime.headless import RunOptions, run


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

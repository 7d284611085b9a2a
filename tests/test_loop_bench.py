"""The loop's backend-dependent defaults and ``wbc-studio loop-bench`` (a real paced loop, briefly)."""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path

import pytest

from controller.bench import loop_bench
from controller.errors import WbcError
from controller.runtime.control_loop import ControlLoop
from controller.runtime.loop_options import BACKEND_DEFAULTS, LoopError, LoopOptions
from controller.runtime.scheduling import prioritise
from controller.scenarios.source import AssemblySource


def test_the_backend_fills_in_what_was_left_open_and_nothing_else() -> None:
    native, python = LoopOptions().for_backend("native"), LoopOptions().for_backend("python")
    assert (native.nonrt, native.spin_s, native.adopt_every) == ("thread", 1e-4, 1)
    assert (native.rt_priority, native.nonrt_priority) == (50, 49)  # SCHED_FIFO where the OS allows it
    assert (python.nonrt, python.spin_s, python.adopt_every) == ("process", 1e-3, 2)
    assert (python.rt_priority, python.nonrt_priority) == (0, 0)
    given = LoopOptions(nonrt="process", spin_s=0.0, adopt_every=3).for_backend("native")
    assert (given.nonrt, given.spin_s, given.adopt_every) == ("process", 0.0, 3)
    unpaced = LoopOptions(paced=False).for_backend("native")
    assert unpaced.adopt_every is None and unpaced.nonrt == "thread"  # unpaced: a snapshot every tick
    with pytest.raises(LoopError, match="no loop defaults for backend 'fortran'; backends: native, python"):
        LoopOptions().for_backend("fortran")
    assert set(BACKEND_DEFAULTS["native"]) == set(BACKEND_DEFAULTS["python"])


def test_a_loop_runs_with_its_backends_defaults() -> None:
    """ControlLoop fills the defaults from the controller it builds (the scenario's backend, native)."""
    for backend, carrier in (("native", "thread"), ("python", "process")):
        loop = ControlLoop(LoopOptions(source=AssemblySource(backend=backend), duration_s=0.01))
        assert loop.options.nonrt == carrier
        assert loop.options.spin_s == BACKEND_DEFAULTS[backend]["spin_s"]


def test_loop_bench_variants_parse_or_say_what_is_allowed() -> None:
    assert loop_bench.parse_variants("spin/process, sleep-100us/thread/1") == (
        ("spin", "process", None),
        ("sleep-100us", "thread", 1),
    )
    for bad in ("spin", "nap/thread", "spin/fork", "spin/thread/0", "spin/thread/x", ""):
        with pytest.raises(WbcError, match=r"pacing|no loop variant"):
            loop_bench.parse_variants(bad)


def test_loop_bench_writes_each_variant_per_round_and_the_medians(tmp_path: Path) -> None:
    variants = loop_bench.parse_variants("sleep-100us/thread/1")
    lines: list[str] = []
    result = loop_bench.run_loop_bench(
        tmp_path, seconds=2.0, rounds=1, variants=variants, progress=lines.append
    )
    written = json.loads((tmp_path / "loop_bench.json").read_text())
    assert written["median"].keys() == {"sleep-100us/thread/1"} == result["runs"].keys()
    run = written["runs"]["sleep-100us/thread/1"][0]
    assert run["ticks"] > 1000 and 0.0 <= run["late_fraction"] <= 1.0
    assert run["own_cores"] > 0.05  # the loop ran, and was metered
    assert run["age_ticks_p99"] >= 0 and len(lines) == 1


def test_a_refused_fifo_priority_still_leaves_the_nice_value() -> None:
    """``prioritise`` is best effort part by part: priority 100 is no SCHED_FIFO priority (refused, said),
    while nice 5 (raising it needs no privilege) is applied to that thread alone."""
    seen: dict[str, tuple[str, str] | int] = {}

    def in_thread() -> None:
        tid = threading.get_native_id()
        seen["result"] = prioritise(tid, 100, 5)
        seen["nice"] = os.getpriority(os.PRIO_PROCESS, tid)

    thread = threading.Thread(target=in_thread)
    thread.start()
    thread.join()
    result = seen["result"]
    assert isinstance(result, tuple)
    policy, error = result
    assert policy.startswith("nice 5 (refused SCHED_FIFO 100")
    assert error.startswith("cannot set SCHED_FIFO 100")
    assert seen["nice"] == 5
    assert prioritise(threading.get_native_id(), None, 0) == ("normal", "")

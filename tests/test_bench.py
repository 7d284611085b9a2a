"""The benchmark's plumbing on tiny sizes: exact bench.json keys, the figure, and the configurations.

The figures themselves are measurements (``wbc-studio bench``), not assertions; this only checks that a
run produces every key of issue 3 (and issue 16's backend comparison) with finite numbers and that the
configurations have the stated sizes.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from controller.bench import configs
from controller.bench.cost import BenchSizes, run_bench, write_bench
from controller.runtime.loop_options import LoopOptions

TINY = BenchSizes(ticks=12, warmup=4, reps=10, interactive_s=0.5)
KEYS = {
    "machine": {"cpu", "cores", "python", "numpy_blas"},
    "cod_vs_svd": {"w_cod_ms", "w_svd_ms", "w_ratio", "snapshot_cod_ms", "snapshot_svd_ms", "snapshot_ratio"},
    "interactive": {
        "duration_s",
        "ticks",
        "late_fraction",
        "rt_p50",
        "rt_p99",
        "age_ticks_p99",
        "real_time_factor",
    },
}


def test_configurations_have_the_stated_contacts_and_task_dof() -> None:
    specs, _ = configs.by_contacts_specs()
    assert [len(s.contacts) for s in specs.values()] == [1, 2, 3, 4]
    assert "rhand_pos" not in {t.name for t in specs["4"].tasks}  # the right palm holds the right hand
    tspecs, driver, _ = configs.by_tasks_specs()
    assert [sum(t.dim for t in s.tasks) for s in tspecs.values()] == [3, 6, 12, 18, 20]
    assert all(len(s.contacts) == 2 for s in tspecs.values()) and driver.tasks[-1].kind == "posture"


def test_bench_writes_exactly_the_issue_keys_and_a_figure(tmp_path: Path) -> None:
    interactive = LoopOptions(nonrt="thread")  # no worker start-up in a unit test
    bench, details = run_bench(TINY, interactive, progress=lambda _: None)
    paths = write_bench(tmp_path, bench, details)
    written = json.loads((tmp_path / "bench.json").read_text())
    assert set(written) == {
        "machine", "rt_ms", "nonrt_ms", "cod_vs_svd", "table3", "table3_split", "table3_ratio", "interactive",
        "method", "backend", "python", "native_vs_python",
    }  # fmt: skip
    assert written["method"] == "proposed" and written["backend"] == "native"
    assert set(written["python"]) == {"rt_ms", "nonrt_ms", "table3", "table3_split"}
    assert set(written["native_vs_python"]) == {"rt_p50_ratio", "nonrt_p50_ratio"}
    py_rt, native_rt = written["python"]["rt_ms"]["by_contacts"]["3"], written["rt_ms"]["by_contacts"]["3"]
    ratio = written["native_vs_python"]["rt_p50_ratio"]
    assert ratio == pytest.approx(py_rt["p50"] / native_rt["p50"], abs=0.01)
    for backend in (written, written["python"]):  # Table 3 on both backends, each tick split where they part
        assert list(backend["table3"]) == ["1", "2", "3", "4", "5"]
        for k, row in backend["table3"].items():
            assert set(row) == {"proposed_ms", "hqp_ms", "qp_ms"} and all(v > 0 for v in row.values())
            for method, part in backend["table3_split"][k].items():
                assert part["shared_ms"] > 0 and part["own_ms"] > 0
                # medians of the parts, not of the sum: close to the whole tick's median, not equal to it
                assert part["shared_ms"] + part["own_ms"] == pytest.approx(row[f"{method}_ms"], rel=0.5)
    ratio3 = written["table3_ratio"]
    assert ratio3["tasks"] == 5 and ratio3["paper"] == pytest.approx(21.1)
    five = written["table3"]["5"]
    assert ratio3["native"] == pytest.approx(five["hqp_ms"] / five["proposed_ms"], abs=0.01)
    assert {"python", "native_own", "python_own"} <= set(ratio3)
    for block, keys in KEYS.items():
        assert set(written[block]) == keys, block
    for kind, blocks in ((k, b) for k in ("rt_ms", "nonrt_ms") for b in (written, written["python"])):
        assert set(blocks[kind]) == {"by_contacts", "by_tasks"}
        assert list(blocks[kind]["by_contacts"]) == ["1", "2", "3", "4"]
        assert list(blocks[kind]["by_tasks"]) == ["1", "2", "3", "4", "5"]
        for group in blocks[kind].values():
            for figure in group.values():
                assert set(figure) == {"p50", "p99"} and 0 < figure["p50"] <= figure["p99"]
    assert all(math.isfinite(v) and v > 0 for v in written["cod_vs_svd"].values())
    assert written["interactive"]["ticks"] == 500
    assert paths[2].stat().st_size > 10_000  # a PNG with two panels
    assert paths[3].name == "table3.png" and paths[3].stat().st_size > 10_000


def test_cli_controller_prints_a_status_line_and_stops(capsys: pytest.CaptureFixture[str]) -> None:
    from controller.bus.zenoh_config import free_endpoint
    from controller.cli import main

    endpoint = free_endpoint()  # not 7447: other controllers may be running on this machine
    args = ["controller", "--duration", "1.2", "--nonrt", "thread", "--no-spin", "--listen", endpoint]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "controller: paper-1 (wbc/comanplus) at 1000 Hz" in out and endpoint in out
    assert " Hz  late " in out and "stopped after 1200 ticks" in out


@pytest.mark.skipif(shutil.which("setpriv") is None or os.geteuid() != 0, reason="needs root and setpriv")
def test_a_controller_refused_its_priorities_runs_time_shared_and_says_so() -> None:
    """Without CAP_SYS_NICE (dropped here with util-linux's setpriv, as a user without it would run) the
    native defaults' SCHED_FIFO and nice −20 are refused: the controller still runs its 1 kHz loop, time-
    shared, and its first line names what it was refused."""
    from controller.bus.zenoh_config import free_endpoint

    endpoint = free_endpoint()
    command = ["setpriv", "--bounding-set", "-sys_nice", "--inh-caps", "-sys_nice", sys.executable, "-m"]
    command += ["controller.cli", "controller", "--duration", "1.0", "--listen", endpoint]
    done = subprocess.run(command, capture_output=True, text=True, timeout=120, cwd=Path(__file__).parents[1])
    assert done.returncode == 0, done.stderr[-2000:]
    first = done.stdout.splitlines()[0]
    assert "RT thread: normal (refused SCHED_FIFO 50: " in first and "nice -20: " in first, first
    assert "stopped after 1000 ticks" in done.stdout

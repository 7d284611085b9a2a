"""Closed-loop headless runs (MuJoCo + controller), short versions of the paper's scenarios.

The full 20 s scenarios are commands (``wbc-studio headless --scenario paper-1``); these tests shift the
motions early so that a few simulated seconds exercise the same references.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from controller.cli import main
from controller.runtime.headless import RunOptions, run, write_outputs
from controller.scenarios.locations import config_dir


def early_paper1(tmp_path: Path) -> Path:
    """paper-1 with the CoM move at t = 0.5–2.5 s and the hand move at 3–5 s, 5.5 s long."""
    text = (config_dir() / "scenarios" / "paper-1.toml").read_text()
    text = text.replace("duration = 20.0", "duration = 5.5", 1).replace(
        "window = [9.0, 19.0]", "window = [0.4, 5.5]"
    )
    text = text.replace("start = 10.0", "start = 0.5").replace("start = 14.0", "start = 3.0")
    path = tmp_path / "paper-1-early.toml"
    path.write_text(text)
    return path


@pytest.mark.slow
def test_paper1_tracks_the_com_and_hand_moves_without_failures(tmp_path: Path) -> None:
    result = run(RunOptions(scenario=str(early_paper1(tmp_path))))
    s = result.summary
    assert not s["fell"]
    assert s["qp"]["failures"] == 0
    # the paper's scenario #1 means over 9–19 s: 0.045 mm (CoM) and 0.281 mm (right hand)
    assert s["tasks"]["com"]["pos_error_mean"] < 0.045e-3
    assert s["tasks"]["rhand_pos"]["pos_error_mean"] < 0.281e-3
    for name in ("lfoot", "rfoot"):
        contact = s["contacts"][name]
        assert contact["fz_max"] < -30.0  # measured: pressing with more than |ε|
        assert -0.075 <= contact["cop_x"][0] and contact["cop_x"][1] <= 0.075
    files = write_outputs(result, tmp_path / "out")
    assert all(f.exists() and f.stat().st_size > 0 for f in files)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    for key in (
        "scenario",
        "weights",
        "method",
        "robot",
        "sim_time_s",
        "wall_time_s",
        "fell",
        "window_s",
        "tasks",
        "contacts",
        "torque",
        "qp",
        "timing_ms",
    ):
        assert key in summary
    assert summary["robot"] == {
        "name": "comanplus",
        "nv": 34,
        "actuated": 28,
        "mass_kg": pytest.approx(65.3, abs=0.5),
    }


@pytest.mark.slow
def test_paper1_contacts_realise_the_wrench_the_qp_predicts() -> None:
    """The whole scenario #1, as shipped: at the 99th percentile of its ticks each contact's measured CoP is
    within 1 mm of the QP's prediction and its f_z within 2 N (docs/contacts.md). A percentile over a run
    depends on how much of it moves: the compressed ``early_paper1`` (5.5 s, moving for 4) gives 1.7 mm."""
    s = run(RunOptions(scenario="paper-1")).summary
    assert not s["fell"] and s["qp"]["failures"] == 0
    for name, contact in s["contacts"].items():
        assert contact["cop_pred_error_p99_m"] < 1e-3, name
        assert contact["fz_pred_error_p99_N"] < 2.0, name


@pytest.mark.slow
def test_paper1_passes_no_measured_bound_of_eq_15_where_the_papers_cost_lets_the_palm_pass_them(
    tmp_path: Path,
) -> None:
    """Measured in MuJoCo: with the paper's H_{m+1} = I and no back-off the palm's CoP wanders past its
    ±5 mm; with the shipped bounds-scaled cost and back-off no contact passes any bound, the tracking
    unchanged."""
    path = early_paper1(tmp_path)
    s = run(RunOptions(scenario=str(path))).summary
    assert not s["fell"] and s["qp"]["failures"] == 0
    assert s["tasks"]["com"]["pos_error_mean"] < 0.045e-3
    assert s["tasks"]["rhand_pos"]["pos_error_mean"] < 0.281e-3
    passed = {name: c["violation_max"] for name, c in s["contacts"].items()}
    assert passed == dict.fromkeys(s["contacts"], 0.0)
    text = path.read_text()
    for setting in ('wrench_scale = "bounds"', "cop_backoff = 0.0005", "fz_backoff = 0.5"):
        assert setting in text
        text = text.replace(setting, "")
    paper = tmp_path / "paper-1-uniform.toml"
    paper.write_text(text)
    palm = run(RunOptions(scenario=str(paper))).summary["contacts"]["lhand"]
    assert max(-palm["cop_x"][0], palm["cop_x"][1], -palm["cop_y"][0], palm["cop_y"][1]) > 0.005


def early_paper2(tmp_path: Path, capture_gain: float | None = None) -> Path:
    """paper-2 with the CoM move (±150 mm) at t = 0.5–4.5 s and the hand move at 5–7 s, 7 s long;
    ``capture_gain`` overrides the scenario's."""
    text = (config_dir() / "scenarios" / "paper-2.toml").read_text()
    text = text.replace("duration = 20.0", "duration = 7.0", 1).replace(
        "window = [9.0, 19.0]", "window = [0.4, 7.0]"
    )
    text = text.replace("start = 10.0", "start = 0.5").replace("start = 16.0", "start = 5.0")
    if capture_gain is not None:
        text = re.sub(r"(?m)^capture_gain = [0-9.]+", f"capture_gain = {capture_gain}", text)
    path = tmp_path / "paper-2-early.toml"
    path.write_text(text)
    return path


@pytest.mark.slow
def test_paper2_infeasible_com_command_is_amended_and_the_robot_stays_up(tmp_path: Path) -> None:
    """±150 mm of CoM against ±75 mm CoP bounds: without the capture-point limits the robot falls;
    with them the CoM stops over the support, the feet stay flat and every bound holds."""
    fell = run(RunOptions(scenario=str(early_paper2(tmp_path, capture_gain=0.0))))
    assert fell.summary["fell"]  # the one-tick QP alone tracks the command off the support
    result = run(RunOptions(scenario=str(early_paper2(tmp_path))))
    s = result.summary
    assert not s["fell"]
    assert s["qp"]["failures"] == 0
    arrays = result.recorder.arrays()
    com_x = arrays["com"][:, 0] - arrays["com"][0, 0]
    assert com_x.max() < 0.075 and com_x.min() > -0.075  # stopped inside the feet's CoP bounds
    assert arrays["com_target"][:, 0].max() - arrays["com_target"][0, 0] == pytest.approx(0.150, abs=1e-3)
    for name in ("lfoot", "rfoot"):  # measured in MuJoCo: pressing, CoP within 1 mm of its bounds
        contact = s["contacts"][name]
        assert contact["fz_max"] < -30.0
        assert -0.076 <= contact["cop_x"][0] and contact["cop_x"][1] <= 0.076
    assert s["torque"]["violation_max_Nm"] < 1e-6


def test_bad_scenario_is_one_clear_error_and_nothing_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(
        (config_dir() / "scenarios" / "paper-1.toml")
        .read_text()
        .replace('frame = "rhand"', 'frame = "rhnad"', 1)
    )
    out = tmp_path / "out"
    assert main(["headless", "--scenario", str(bad), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "tasks[1].frame" in err and "rhand" in err
    assert not out.exists()


def test_unknown_weight_set_names_the_choices(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["headless", "--scenario", "paper-2", "--weights", "heavy", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "heavy" in err and "priority" in err and "identical" in err


@pytest.mark.parametrize("args", [["--duration", "nan"], ["--duration", "-1"], ["--snapshot-every", "0"]])
def test_out_of_range_options_are_rejected(args: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["headless", "--scenario", "paper-1", "--quiet", *args]) == 2
    assert "must be" in capsys.readouterr().err


def test_async_headless_runs_the_real_threads_and_says_so(tmp_path: Path) -> None:
    assert main(["headless", "--scenario", "paper-3", "--duration", "0.3", "--async", "fast", "--quiet",
                 "--out", str(tmp_path)]) == 0  # fmt: skip
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["snapshot_every"] == 0  # asynchronous: the age is whatever the non-RT side achieves
    assert summary["fell"] is False and summary["qp"]["failures"] == 0
    assert summary["timing_ms"]["age_ticks_p99"] >= 0
    assert summary["async"]["deadline"] == "soft" and summary["async"]["max_snapshot_age"] == 0
    assert summary["timing_ms"]["age_ticks_max"] == 0  # the soft deadline's bound on every tick


def test_async_headless_takes_the_deadline_and_lockstep_refuses_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["headless", "--scenario", "paper-3", "--duration", "0.2", "--async", "fast", "--quiet",
                 "--deadline", "hard", "--out", str(tmp_path)]) == 0  # fmt: skip
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["async"]["deadline"] == "hard"
    lockstep = ["headless", "--scenario", "paper-3", "--duration", "0.2", "--quiet", "--deadline", "hard"]
    assert main(lockstep) == 2
    assert "--deadline and --max-snapshot-age apply to --async runs only" in capsys.readouterr().err
    assert main(["headless", "--scenario", "paper-3", "--async", "fast", "--max-snapshot-age", "-2"]) == 2
    assert "max_snapshot_age must be 0–1000 ticks, got -2" in capsys.readouterr().err

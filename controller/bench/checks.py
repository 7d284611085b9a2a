"""``wbc-studio checks``: the off-paper check scenarios of ``config/scenarios/checks/`` against the bars of
issue 19, lock-step with a snapshot every tick, each figure from the run's ``summary.json``.

A check passes when its run:
- does not fall and has no QP failure;
- passes no *measured* bound: the rows of eq. 15 of every contact (``violation_max``) and the torque limits;
- realises the predicted wrench: each contact's measured CoP within :data:`COP_PRED_M` of the predicted one
  and f_z within :data:`FZ_PRED_N`, at the 99th percentile of the run;
- tracks every non-posture task within :data:`ERROR_FACTOR` × scenario #1's mean error of the same task and
  kind (scenario #1 is run first, as shipped, as the reference);
- keeps the contact arm's posture: no joint of the arm whose palm is a contact more than :data:`ARM_RAD` from
  its posture target, over the whole run.

The verdicts and figures go to ``DIR/checks.json``; docs/contacts.md says why the failing ones fail.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from controller.runtime.headless import RunOptions, RunResult, run
from controller.scenarios.assembly import load_spec
from controller.scenarios.locations import config_dir

COP_PRED_M = 1e-3  # [m] measured against predicted CoP, 99th percentile
FZ_PRED_N = 2.0  # [N] measured against predicted f_z, 99th percentile
ERROR_FACTOR = 3.0  # [-] against scenario #1's mean error of the same task and kind
ARM_RAD = 0.1  # [rad] the contact arm's largest joint error
SHORT_AFTER_S = 1.0  # [s] a short run ends this long after the check's last move
TORQUE_TOL_NM = 1e-6  # [N·m] Γ(ρ) past its limit that still counts as on it
#: The reference scenario of the error bars.
REFERENCE = "paper-1"
#: Joint name prefixes of an arm (the COMAN+ model's: shoulder, elbow, forearm, wrist) by palm contact frame.
ARM_JOINTS = {"lpalm": ("LSh", "LElb", "LForearm", "LWr"), "rpalm": ("RSh", "RElb", "RForearm", "RWr")}


def check_paths() -> list[Path]:
    """The check scenario files, sorted by name."""
    return sorted((config_dir() / "scenarios" / "checks").glob("*.toml"))


def short_duration(path: Path) -> float:
    """Simulated time [s] of a check's short run: to :data:`SHORT_AFTER_S` after its last move ends."""
    spec, _ = load_spec(str(path))
    return max((m.start + m.duration for m in spec.motions), default=0.0) + SHORT_AFTER_S


@dataclass(frozen=True)
class Verdict:
    """One check: its name, whether it passed, and each bar it missed with the figure (empty if none)."""

    name: str
    passed: bool
    failures: tuple[str, ...]
    figures: dict[str, Any]


def _arm_error(result: RunResult) -> float:
    """Largest |x_d − x| [rad] over the run of the joints of every arm whose palm is a contact (0 if none)."""
    asm = result.assembly
    names = asm.robot.joint_names
    arms = [ARM_JOINTS[c.frame] for c in asm.contacts if c.frame in ARM_JOINTS]
    if not arms or "posture" not in {t.name for t in asm.controller.tasks}:
        return 0.0
    joints = [i for i, n in enumerate(names) if any(n.startswith(p) for arm in arms for p in arm)]
    errors = result.recorder.arrays()["err/posture"][:, joints]
    return float(np.nanmax(np.abs(errors))) if errors.size else 0.0


def judge(name: str, result: RunResult, reference: dict[str, Any]) -> Verdict:
    """The bars of the module docstring for one run; ``reference``: scenario #1's ``summary["tasks"]``."""
    s = result.summary
    missed: list[str] = []
    if s["fell"]:
        missed.append(f"fell at {s['fell_at_s']:.2f} s ({s['fall_cause']})")
    if s["qp"]["failures"]:
        missed.append(f"{s['qp']['failures']} QP failures")
    for contact, c in s["contacts"].items():
        if c["violation_max"] > 0.0:
            missed.append(f"{contact}: a measured row of eq. 15 passed by {c['violation_max']:.3g}")
        cop_m, fz_n = c["cop_pred_error_p99_m"], c["fz_pred_error_p99_N"]
        if not cop_m <= COP_PRED_M:  # NaN (never pressing) fails too
            missed.append(f"{contact}: CoP {cop_m * 1e3:.2f} mm from the prediction (p99)")
        if not fz_n <= FZ_PRED_N:
            missed.append(f"{contact}: f_z {fz_n:.2f} N from the prediction (p99)")
    if s["torque"]["violation_max_Nm"] > TORQUE_TOL_NM:
        missed.append(f"torque limit passed by {s['torque']['violation_max_Nm']:.3g} N·m")
    for task, figures in s["tasks"].items():
        if task == "posture" or task not in reference:
            continue
        for kind in ("pos", "ori"):
            key = f"{kind}_error_mean"
            if key not in figures or key not in reference[task]:
                continue
            got, bar = figures[key], reference[task][key]
            if got > ERROR_FACTOR * bar:
                missed.append(f"{task}: {key} {got:.3g} > {ERROR_FACTOR:g} × {bar:.3g}")
    arm = _arm_error(result)
    if arm > ARM_RAD:
        missed.append(f"contact arm posture {arm:.3f} rad")
    figures = {
        "contacts": {k: {f: c[f] for f in ("violation_max", "cop_pred_error_p99_m", "fz_pred_error_p99_N")}
                     for k, c in s["contacts"].items()},
        "tasks": {k: {f: v for f, v in t.items() if f.endswith("error_mean")} for k, t in s["tasks"].items()},
        "contact_arm_error_max_rad": arm,
        "fell": s["fell"],
        "qp_failures": s["qp"]["failures"],
    }  # fmt: skip
    return Verdict(name, not missed, tuple(missed), figures)


def run_checks(
    paths: Sequence[Path], short: bool = False, progress: Callable[[str], None] = print
) -> list[Verdict]:
    """Scenario #1 as the reference, then every check, whole or ``short`` (:func:`short_duration`)."""
    reference = run(RunOptions(scenario=REFERENCE)).summary["tasks"]
    out = []
    for path in paths:
        duration = short_duration(path) if short else None
        verdict = judge(path.stem, run(RunOptions(scenario=str(path), duration=duration)), reference)
        progress(f"{verdict.name}: {'pass' if verdict.passed else 'FAIL: ' + '; '.join(verdict.failures)}")
        out.append(verdict)
    return out


def write_checks(out: Path, verdicts: Sequence[Verdict]) -> Path:
    """``out/checks.json``: per check its verdict, the bars missed and the figures."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / "checks.json"
    body = {
        "bars": {"cop_pred_m": COP_PRED_M, "fz_pred_N": FZ_PRED_N, "error_factor": ERROR_FACTOR,
                 "arm_rad": ARM_RAD, "reference": REFERENCE},
        "checks": {v.name: {"passed": v.passed, "failures": list(v.failures), **v.figures} for v in verdicts},
    }  # fmt: skip
    path.write_text(json.dumps(body, indent=2) + "\n")
    return path

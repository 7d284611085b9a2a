"""``wbc-studio contact-probe`` on scenario #1 standing: the contact sites stay put, the palm's plate touches
the wall at its four corners, MuJoCo's wrench is the predicted one, and no joint limit is active."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from controller.bench.contact_probe import probe
from controller.cli import main
from controller.errors import WbcError


def test_a_standing_robot_keeps_its_contacts_where_and_as_predicted(tmp_path: Path) -> None:
    assert main(["contact-probe", "--scenario", "paper-1", "--from", "0.2", "--to", "0.5", "--every", "50",
                 "--out", str(tmp_path)]) == 0  # fmt: skip
    result = json.loads((tmp_path / "contact_probe.json").read_text())
    assert [s["t"] for s in result["samples"]] == pytest.approx([0.2, 0.25, 0.3, 0.35, 0.4, 0.45])
    for sample in result["samples"]:
        assert sample["qp_ok"] and sample["joint_limits"] == []
        for name, c in sample["contacts"].items():
            assert c["drift_m"] < 1e-4 and c["drift_rad"] < 1e-3, name  # [m], [rad]
            assert c["mujoco_contacts"] == 4, name  # a box on a plane: its four corners
            np.testing.assert_allclose(c["cop_measured_m"], c["cop_predicted_m"], atol=5e-4, err_msg=name)
            assert c["fz_measured_N"] == pytest.approx(c["fz_predicted_N"], abs=1.0), name


def test_an_empty_window_is_refused_with_what_is_allowed() -> None:
    with pytest.raises(WbcError, match="need 0 ≤ --from < --to"):
        probe("paper-1", 0.5, 0.5)

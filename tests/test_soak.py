"""The interactive soak (controller/bench/soak.py, ``wbc-studio soak``): random targets drawn inside what the
config reply advertises, for every commandable task part, a new one every 1–3 s — an accepted target never
topples the robot, and every refused one says why.

Lock-step in MuJoCo with a snapshot every tick on the shipped default scenario, seed 0, two minutes of
simulated time (``wbc-studio soak --seconds S --seed N`` runs any other).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from controller.bench.soak import soak, write_soak
from controller.errors import WbcError

SEED = 0
SECONDS = 120.0  # [s] of simulated time


@pytest.mark.slow
def test_two_minutes_of_random_accepted_targets_leave_the_robot_standing(tmp_path: Path) -> None:
    result = soak("paper-1", SECONDS, SEED)
    path = write_soak(result, tmp_path)
    assert json.loads(path.read_text())["seed"] == SEED
    commands = result["commands"]
    parts = {(c["task"], c["part"]) for c in commands}
    assert {("com", "position"), ("rhand_pos", "position"), ("trunk_ori", "orientation")} <= parts
    assert result["accepted"] >= 30 and result["simulated_s"] == pytest.approx(SECONDS)
    assert result["fall"] is None, f"fell: {result['fall']}; last commands {commands[-3:]}"
    assert result["qp_failures"] == 0
    for c in commands:
        if "rejected" in c:
            assert "cannot be held" in c["rejected"] or "outside" in c["rejected"], c


def test_a_soak_names_what_it_cannot_command() -> None:
    with pytest.raises(WbcError, match=r"nothing to command .* parts: com\.position"):
        soak("paper-1", 1.0, SEED, only=("no_such_task",))
    with pytest.raises(WbcError, match="positive number of seconds"):
        soak("paper-1", 0.0, SEED)

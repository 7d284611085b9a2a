"""The off-paper check scenarios (config/scenarios/checks, issue 19) against their bars, short runs (to 1 s
after each check's last move; ``wbc-studio checks`` runs them whole).

The bars are controller/bench/checks.py's. Checks the controller does not meet yet are strict expected
failures, with what they miss (docs/contacts.md has why). Once one passes, its XPASS fails this test: then it
moves to the passing ones.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from controller.bench.checks import Verdict, check_paths, run_checks

#: The checks that miss their bars today, with the first bar each misses (the whole list is in checks.json).
MISSING = {
    "floor-com-y": "trunk_ori's mean error above 3× scenario #1's (2.6–3.0e-6 against 3 × 2.9e-7 rad)",
    "floor-com-y-then-hand-z": "trunk_ori's mean error above 3× scenario #1's",
    "floor-hand-x-double-fast": "rhand_pos's mean error 0.10 mm against 3 × 0.010 mm",
    "wall-com-x-double": "falls at 2.66 s: the right foot lifts (±50 mm in 2 s)",
    "wall-com-x-fast": "falls at 2.26 s: the palm lets go (±25 mm in 1 s)",
    "wall-com-y": "trunk_ori's mean error above 3× scenario #1's; the contact arm 0.19 rad off its posture",
    "wall-com-y-then-hand-z": "trunk_ori's mean error above 3× scenario #1's; the contact arm 0.19 rad off",
    "wall-com-z": "stands; trunk, torso and right-hand orientation errors above 3× scenario #1's",
}
NAMES = [p.stem for p in check_paths()]


@pytest.fixture(scope="module")
def verdicts() -> Iterator[dict[str, Verdict]]:
    yield {v.name: v for v in run_checks(check_paths(), short=True, progress=lambda _: None)}


def test_there_are_at_least_eight_checks_on_both_scenes() -> None:
    assert len(NAMES) >= 8
    assert {n.split("-")[0] for n in NAMES} == {"wall", "floor"}
    assert set(MISSING) <= set(NAMES)


@pytest.mark.slow
@pytest.mark.parametrize(
    "name",
    [
        pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=MISSING[n])) if n in MISSING else n
        for n in NAMES
    ],
)
def test_a_check_meets_its_bars(name: str, verdicts: dict[str, Verdict]) -> None:
    verdict = verdicts[name]
    assert verdict.passed, "; ".join(verdict.failures)


def test_the_command_names_the_checks_when_asked_for_an_unknown_one(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from controller.cli import main

    assert main(["checks", "--only", "wall-com-q", "--out", "unused"]) == 2
    err = capsys.readouterr().err
    assert "no check wall-com-q" in err and "wall-hand-z" in err

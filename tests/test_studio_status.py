"""The studio's status words from a state record: the slowdown line, the fall sentence, and the samples the
plots keep around a fall (pure functions of records laid out as the controller lays them out; no server)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from controller.robot.sim import Sim
from controller.runtime.slowdown import CAUSES, slowdown_text
from controller.scenarios.assembly import Assembly
from server.app import before_the_fall, speed_line
from server.panels import fall_sentence
from server.studio_config import StudioConfig, parse_config
from tests.conftest import reply_of


@pytest.fixture(scope="module")
def config(assembled: tuple[Assembly, Sim]) -> StudioConfig:
    return parse_config(json.dumps(reply_of(*assembled)[0]))


def _record(config: StudioConfig, **fields: float) -> np.void:
    r = np.zeros(1, dtype=config.dtype)
    r["fell_t"] = np.nan
    r["fall_cause"] = -1
    for name, value in fields.items():
        r[name] = value
    return r[0]


def test_the_config_names_the_deadline_and_the_fall_causes_in_words(config: StudioConfig) -> None:
    assert config.deadline == "soft"
    assert config.fall_causes[0].startswith("the centre of mass dropped")
    assert "left foot lost contact" in config.fall_causes
    assert config.fall_causes[-1] == "the simulation diverged"


def test_a_slowed_controller_is_said_slowed_with_its_cause_as_the_controller_says_it(
    config: StudioConfig,
) -> None:
    r = _record(config, rtf=0.42, slowdown=CAUSES.index("snapshot"), nonrt_p50_ms=13.04, tick_p99_ms=0.4)
    line = speed_line(r, "soft")
    assert line == "**slowed to 0.42× real time**: waiting for the dynamics snapshot (non-RT p50 13.0 ms)" + (
        " · deadline soft"
    )
    said = slowdown_text(0.42, CAUSES.index("snapshot"), 13.04, 0.4, 0.0)
    assert line.replace("**", "").removesuffix(" · deadline soft") == said
    r = _record(config, rtf=0.3, slowdown=CAUSES.index("off_cpu"), rt_cpu=0.31)
    assert speed_line(r, "hard") == (
        "**slowed to 0.30× real time**: the RT thread is off the CPU between ticks (on it 31 % of the time)"
        " · deadline hard"
    )


def test_a_controller_at_real_time_is_said_so(config: StudioConfig) -> None:
    assert speed_line(_record(config, rtf=0.995, slowdown=0), "soft") == "real time (0.99×) · deadline soft"
    assert speed_line(_record(config, rtf=np.nan, slowdown=0), "") == "real time"


def test_the_fall_sentence_names_the_time_and_the_cause_only_after_a_fall(config: StudioConfig) -> None:
    assert fall_sentence(_record(config), config.fall_causes) == ""
    left = config.fall_causes.index("left foot lost contact")
    r = _record(config, fell_t=8.8, fall_cause=left)
    assert fall_sentence(r, config.fall_causes) == "The robot fell at t = 8.80 s (left foot lost contact)"
    r = _record(config, fell_t=1.0, fall_cause=len(config.fall_causes))
    assert fall_sentence(r, config.fall_causes).endswith(f"(cause {len(config.fall_causes)})")


def test_the_plots_take_the_samples_up_to_the_fall_and_none_after(config: StudioConfig) -> None:
    r = np.zeros(10, dtype=config.dtype)
    r["t"] = np.arange(10) / 10  # [s] 0.6 exactly
    r["fell_t"] = np.nan
    assert before_the_fall(r) is r
    r["fell_t"][6:] = 0.6  # the records from the fall on say so
    kept = before_the_fall(r)
    np.testing.assert_array_equal(kept["t"], r["t"][:7])
    assert len(before_the_fall(r[7:])) == 0

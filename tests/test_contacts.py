"""Weights of the contact-wrench cost (contacts.wrench_cost_weights), by hand from the paper's bounds."""

from __future__ import annotations

import numpy as np
import pytest

from controller.contacts import PlaneContact, wrench_cost_weights
from controller.errors import ConfigError
from controller.scenario import config_dir, load_scenario

FOOT = PlaneContact("lfoot", "lsole", 0, 0.5, -30.0, (-0.075, 0.075), (-0.05, 0.05))
PALM = PlaneContact("lhand", "lpalm", 1, 0.05, -30.0, (-0.005, 0.005), (-0.005, 0.005))


def test_uniform_is_s_f_transposed_s_f_the_normal_force_unweighted():
    np.testing.assert_array_equal(wrench_cost_weights([FOOT, PALM], "uniform"), [1, 1, 0, 1, 1, 1] * 2)


def test_bounds_keep_the_feet_at_one_and_weigh_the_palm_by_its_narrow_bounds():
    np.testing.assert_array_equal(wrench_cost_weights([FOOT, FOOT], "bounds"), [1, 1, 0, 1, 1, 1] * 2)
    # μ 0.5 vs 0.05 → (10)² on f_x, f_y, m_z; CoP ±50 vs ±5 mm (m_x) → 100, ±75 vs ±5 mm (m_y) → 225
    np.testing.assert_allclose(
        wrench_cost_weights([FOOT, PALM], "bounds"), [1, 1, 0, 1, 1, 1, 100, 100, 0, 100, 225, 100]
    )


def test_unknown_scale_is_refused_in_code_and_in_a_scenario(tmp_path):
    with pytest.raises(ValueError, match="allowed: uniform, bounds"):
        wrench_cost_weights([FOOT], "per-contact")
    text = (config_dir() / "scenarios" / "paper-2.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('wrench_scale = "bounds"', 'wrench_scale = "bound"'))
    with pytest.raises(ConfigError, match=r"wrench_scale.*uniform.*bounds"):
        load_scenario(str(bad))

"""Weights of the contact-wrench cost (contacts.wrench_cost_weights) and the back-off of the bounds, by hand
from the paper's bounds."""

from __future__ import annotations

import numpy as np
import pytest

from controller.errors import ConfigError
from controller.scenarios.assembly import assemble, load_spec
from controller.scenarios.loader import load_scenario
from controller.scenarios.locations import config_dir
from controller.wbc.contacts import ContactError, PlaneContact, wrench_cost_weights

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


def test_back_off_tightens_the_rows_of_eq_15_as_bounds_written_by_hand():
    tight = FOOT.backed_off(0.001, 2.0)
    by_hand = PlaneContact("lfoot", "lsole", 0, 0.5, -32.0, (-0.074, 0.074), (-0.049, 0.049))
    for got, want in zip(tight.rows(), by_hand.rows(), strict=True):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)
    # a wrench on the tightened CoP bound (x = 74 mm, f_z = −32 N) meets its row exactly; 75 mm is refused
    c, d = tight.rows()
    on_bound = np.array([0, 0, -32.0, 0, 0.074 * 32.0, 0])
    outside = np.array([0, 0, -32.0, 0, 0.075 * 32.0, 0])
    assert np.max(c @ on_bound - d) == pytest.approx(0.0, abs=1e-12)
    assert np.max(c @ outside - d) == pytest.approx(0.001 * 32.0)


def test_back_off_wider_than_the_palm_is_refused_naming_the_contact_and_the_limit(tmp_path):
    with pytest.raises(ContactError, match=r"'lhand'.*must be < 0.005 m"):
        PALM.backed_off(0.005, 0.0)
    with pytest.raises(ContactError, match="≥ 0"):
        FOOT.backed_off(0.0, -1.0)
    text = (config_dir() / "scenarios" / "paper-1.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("cop_backoff = 0.0005", "cop_backoff = 0.006"))
    spec, robot = load_spec(str(bad))
    with pytest.raises(ConfigError, match=r"cop_backoff.*'lhand'.*must be < 0.005 m"):
        assemble(spec, robot)


def test_the_controller_holds_the_backed_off_contacts_and_the_run_keeps_the_papers():
    spec, robot = load_spec("paper-1")
    asm = assemble(spec, robot)
    ctl = spec.controller
    assert ctl.cop_backoff > 0 and ctl.fz_backoff > 0
    for written, paper, held in zip(spec.contacts, asm.contacts, asm.controller.contacts, strict=True):
        assert paper.cop_x == written.cop_x and paper.fz_max == written.fz_max
        b = ctl.cop_backoff
        assert held.cop_x == pytest.approx((written.cop_x[0] + b, written.cop_x[1] - b))
        assert held.cop_y == pytest.approx((written.cop_y[0] + b, written.cop_y[1] - b))
        assert held.fz_max == pytest.approx(written.fz_max - ctl.fz_backoff)


def test_a_contact_of_its_own_backs_off_by_its_own_amount(tmp_path):
    """``[[contacts]] cop_backoff`` replaces the controller's for that contact only; too wide, the error
    names the contact's key."""
    text = (config_dir() / "scenarios" / "paper-1.toml").read_text()
    own = tmp_path / "own.toml"
    own.write_text(text.replace('frame = "lsole"', 'frame = "lsole"\ncop_backoff = 0.005', 1))
    spec, robot = load_spec(str(own))
    held = {c.name: c for c in assemble(spec, robot).controller.contacts}
    assert held["lfoot"].cop_x == pytest.approx((-0.075 + 0.005, 0.075 - 0.005))
    assert held["rfoot"].cop_x == pytest.approx((-0.075 + 0.0005, 0.075 - 0.0005))
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('frame = "lpalm"', 'frame = "lpalm"\ncop_backoff = 0.006', 1))
    spec, robot = load_spec(str(bad))
    with pytest.raises(ConfigError, match=r"contacts\.lhand\.cop_backoff.*must be < 0.005 m"):
        assemble(spec, robot)

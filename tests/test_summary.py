"""summary.json's contact figures against wrenches written by hand: how far the measured contact left the
predicted one (``contacts.<name>.cop_pred_error_p99_m``, ``fz_pred_error_p99_N``)."""

from __future__ import annotations

import numpy as np
import pytest

from controller.runtime.summary import contact_figures, prediction_figures
from controller.wbc.contacts import PlaneContact


def _wrench(fz: float, cop_x: float, cop_y: float) -> np.ndarray:
    """[f_x f_y f_z m_x m_y m_z] with its CoP at (cop_x, cop_y): m_x = f_z y, m_y = −f_z x."""
    return np.array([0.0, 0.0, fz, fz * cop_y, -fz * cop_x, 0.0])


def test_the_prediction_errors_are_the_99th_percentiles_of_the_cop_distance_and_the_normal_force() -> None:
    ticks = 1000
    predicted = np.tile(_wrench(-100.0, 0.0, 0.0), (ticks, 1))
    measured = predicted.copy()
    # 1 % of the ticks realised 3 mm along x and 4 mm along y away (5 mm) with 7 N less push; one tick more
    # 1 mm away: the 99th percentile lies between the two groups
    far = np.arange(0, ticks, 100)
    measured[far] = _wrench(-93.0, 0.003, 0.004)
    measured[1] = _wrench(-100.0, 0.001, 0.0)
    got = prediction_figures(measured, predicted)
    distances = np.zeros(ticks)
    distances[far], distances[1] = 0.005, 0.001
    assert got["cop_pred_error_p99_m"] == pytest.approx(np.percentile(distances, 99), abs=1e-12)
    forces = np.zeros(ticks)
    forces[far] = 7.0
    assert got["fz_pred_error_p99_N"] == pytest.approx(np.percentile(forces, 99), abs=1e-9)


def test_ticks_without_a_defined_cop_or_a_finite_wrench_are_left_out() -> None:
    predicted = np.tile(_wrench(-50.0, 0.01, 0.0), (4, 1))
    measured = predicted.copy()
    measured[0] = 0.0  # lifted: no CoP, |f_z| error 50 N
    measured[1] = np.nan  # not recorded
    got = prediction_figures(measured, predicted)
    assert got["cop_pred_error_p99_m"] == pytest.approx(0.0, abs=1e-15)
    assert got["fz_pred_error_p99_N"] == pytest.approx(np.percentile([50.0, 0.0, 0.0], 99))


def test_contact_figures_carry_the_prediction_errors_only_when_given_the_prediction() -> None:
    contact = PlaneContact(
        "sole", "sole_frame", 0, mu=0.5, fz_max=-30.0, cop_x=(-0.05, 0.05), cop_y=(-0.03, 0.03)
    )
    wrench = np.tile(_wrench(-100.0, 0.002, 0.0), (10, 1))
    assert "cop_pred_error_p99_m" not in contact_figures(wrench, [contact])["sole"]
    figures = contact_figures(wrench, [contact], np.tile(_wrench(-100.0, 0.0, 0.0), (10, 1)))["sole"]
    assert figures["cop_pred_error_p99_m"] == pytest.approx(0.002)
    assert figures["fz_pred_error_p99_N"] == pytest.approx(0.0)

"""``summary.json`` of a run: task errors over the window, measured contact figures, torques, QP, timing.

Errors are norms of x_d − x over the scenario's window (``pos_`` in m, ``ori_`` in rad, ``joint_`` in
rad), amendments are ‖ẍ_opt − ẍ*‖. Contact figures come from the *measured* MuJoCo wrenches in each
contact frame over the whole run; ``violation_max`` is by how much a measured row of eq. 15 passed its
bound (in the row's unit, N or N·m as the rows are written in ``contacts.py``; 0 when it never did), and
``violations`` gives the same per quantity in natural units (f_z [N], friction ratio [-], CoP [m]).
Given the predicted wrenches too (the QP's F_c of each tick, eq. 13), ``cop_pred_error_p99_m`` and
``fz_pred_error_p99_N`` say how far MuJoCo's realised contact left the prediction: the 99th percentile over
the run's ticks of the distance between measured and predicted CoP [m] and of |f_z measured − predicted| [N].
A joint is "saturated" when its applied torque sat at its limit for at least 50 ms.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from controller.wbc.contacts import PlaneContact, cop

Array = NDArray[np.float64]

SATURATION_MIN_S = 0.05  # [s]
SATURATION_TOL = 1e-3  # relative distance to the limit counted as "at the limit" [-]


def _stats(x: Array) -> tuple[float, float]:
    x = x[np.isfinite(x)]
    if x.size == 0:
        return float("nan"), float("nan")
    return float(np.mean(x)), float(np.max(x))


def task_figures(arrays: Mapping[str, Array], task_names: Sequence[str], window: tuple[float, float]) -> dict:
    """Mean/max error norms and amendments per task over the window."""
    t = arrays["t"]
    sel = (t >= window[0]) & (t <= window[1])
    out: dict[str, dict[str, float]] = {}
    for name in task_names:
        entry: dict[str, float] = {}
        for kind in ("pos", "ori", "joint"):
            series = arrays[f"err_{kind}/{name}"][sel]
            if np.isfinite(series).any():
                entry[f"{kind}_error_mean"], entry[f"{kind}_error_max"] = _stats(series)
        entry["amendment_mean"], entry["amendment_max"] = _stats(arrays[f"amend/{name}"][sel])
        out[name] = entry
    return out


def prediction_figures(measured: Array, predicted: Array) -> dict[str, float]:
    """p99 over the ticks of ‖CoP measured − predicted‖ [m] and |f_z measured − predicted| [N] of one contact
    (wrenches (n, 6) in its frame); ticks where either is not finite are left out."""
    keep = np.all(np.isfinite(measured), axis=1) & np.all(np.isfinite(predicted), axis=1)
    m, p = measured[keep], predicted[keep]
    if not len(m):
        return {"cop_pred_error_p99_m": float("nan"), "fz_pred_error_p99_N": float("nan")}
    (mx, my), (px, py) = cop(m), cop(p)
    distance = np.hypot(mx - px, my - py)
    distance = distance[np.isfinite(distance)]  # f_z = 0: no CoP
    return {
        "cop_pred_error_p99_m": float(np.percentile(distance, 99)) if distance.size else float("nan"),
        "fz_pred_error_p99_N": float(np.percentile(np.abs(m[:, 2] - p[:, 2]), 99)),
    }


def contact_figures(wrench: Array, contacts: Sequence[PlaneContact], predicted: Array | None = None) -> dict:
    """Measured f_z, CoP range, friction use and violations per contact (whole run); with the predicted
    wrenches also how far the measured ones left them (:func:`prediction_figures`)."""
    out = {}
    for j, c in enumerate(contacts):
        w = wrench[:, 6 * j : 6 * j + 6]
        w = w[np.all(np.isfinite(w), axis=1)]
        fz = w[:, 2]
        cop_x, cop_y = cop(w)
        friction = np.hypot(w[:, 0], w[:, 1]) / np.maximum(np.abs(fz), 1e-9)
        rows, bound = c.rows()
        excess = w @ rows.T - bound
        viol = {
            "fz_N": max(0.0, float(np.max(fz - c.fz_max))) if fz.size else 0.0,
            "friction_ratio": max(0.0, float(np.nanmax(friction - c.mu))) if fz.size else 0.0,
            "cop_x_m": max(0.0, float(np.nanmax(np.maximum(cop_x - c.cop_x[1], c.cop_x[0] - cop_x))))
            if np.isfinite(cop_x).any()
            else 0.0,
            "cop_y_m": max(0.0, float(np.nanmax(np.maximum(cop_y - c.cop_y[1], c.cop_y[0] - cop_y))))
            if np.isfinite(cop_y).any()
            else 0.0,
        }
        out[c.name] = {
            "fz_max": float(np.max(fz)) if fz.size else float("nan"),
            "fz_min": float(np.min(fz)) if fz.size else float("nan"),
            "cop_x": [float(np.nanmin(cop_x)), float(np.nanmax(cop_x))] if np.isfinite(cop_x).any() else None,
            "cop_y": [float(np.nanmin(cop_y)), float(np.nanmax(cop_y))] if np.isfinite(cop_y).any() else None,
            "friction_ratio_max": float(np.nanmax(friction)) if fz.size else float("nan"),
            "violation_max": max(0.0, float(np.max(excess))) if excess.size else 0.0,
            "violations": viol,
        }
        if predicted is not None:
            out[c.name] |= prediction_figures(wrench[:, 6 * j : 6 * j + 6], predicted[:, 6 * j : 6 * j + 6])
    return out


def torque_figures(
    torque: Array, torque_raw: Array, limit: Array, joint_names: Sequence[str], dt: float
) -> dict[str, Any]:
    """Limit violations of Γ(ρ) (before clamping) and the joints that saturated for ≥ 50 ms."""
    finite = np.all(np.isfinite(torque_raw), axis=1)
    raw = torque_raw[finite]
    violation = float(np.max(np.abs(raw) - limit)) if raw.size else 0.0
    at_limit = np.abs(torque) >= limit * (1.0 - SATURATION_TOL)
    need = max(1, round(SATURATION_MIN_S / dt))
    saturated = []
    for j, name in enumerate(joint_names):
        run = best = 0
        for flag in at_limit[:, j]:
            run = run + 1 if flag else 0
            best = max(best, run)
        if best >= need:
            saturated.append(name)
    return {
        "violation_max_Nm": max(0.0, violation),
        "saturated_joints": saturated,
        "abs_max_Nm": {n: float(np.nanmax(np.abs(torque[:, j]))) for j, n in enumerate(joint_names)},
    }


def timing_figures(arrays: Mapping[str, Array]) -> dict[str, float]:
    """Medians and 99th percentiles of the RT and non-RT compute times [ms] and snapshot age [ticks], and
    the oldest snapshot any tick used [ticks]."""
    rt = arrays["rt_ms"][np.isfinite(arrays["rt_ms"])]
    nonrt = arrays["nonrt_ms"][np.isfinite(arrays["nonrt_ms"])]
    age = arrays["age_ticks"][np.isfinite(arrays["age_ticks"])]

    def pct(x: Array, p: float) -> float:
        return float(np.percentile(x, p)) if x.size else float("nan")

    return {
        "rt_p50": pct(rt, 50),
        "rt_p99": pct(rt, 99),
        "nonrt_p50": pct(nonrt, 50),
        "nonrt_p99": pct(nonrt, 99),
        "age_ticks_p50": pct(age, 50),
        "age_ticks_p99": pct(age, 99),
        "age_ticks_max": float(age.max()) if age.size else float("nan"),
    }

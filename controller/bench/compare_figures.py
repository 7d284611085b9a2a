"""Overlay figures of one scenario run with several methods (``wbc-studio compare``): task errors,
amendments, measured CoP and torques, one line per method."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import NDArray

from controller.wbc.contacts import PlaneContact, cop

Array = NDArray[np.float64]
Runs = Mapping[str, Mapping[str, Array]]  # method → recorded arrays

_UNITS = {
    "pos": ("position [mm]", 1e3, "-"),
    "ori": ("orientation [rad]", 1.0, "--"),
    "joint": ("joints [rad]", 1.0, ":"),
}


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _colours(runs: Runs) -> dict[str, str]:
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    return {m: cycle[i % len(cycle)] for i, m in enumerate(runs)}


def task_errors(runs: Runs, tasks: Sequence[str], path: Path, title: str) -> Path:
    """‖x_d − x‖ per task (one panel each): position solid [mm], orientation dashed [rad], joints dotted."""
    colour = _colours(runs)
    fig, axes = plt.subplots(len(tasks), 1, figsize=(9, 2.1 * len(tasks) + 1), sharex=True, squeeze=False)
    for ax, name in zip(axes[:, 0], tasks, strict=True):
        for method, arrays in runs.items():
            for kind, (unit, scale, style) in _UNITS.items():
                y = arrays[f"err_{kind}/{name}"]
                if np.isfinite(y).any():
                    ax.plot(
                        arrays["t"], y * scale, style, color=colour[method], lw=1, label=f"{method} {unit}"
                    )
        ax.set_yscale("log")
        ax.set_ylabel(name, fontsize=8)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, ncol=3, loc="upper left")
    axes[0, 0].set_title(title)
    axes[-1, 0].set_xlabel("t [s]")
    return _save(fig, path)


def amendments(runs: Runs, tasks: Sequence[str], path: Path, title: str) -> Path:
    """‖ẍ_opt − ẍ*‖ per task (for qp/hqp: ‖ẍ_achieved − ẍ*‖)."""
    colour = _colours(runs)
    fig, axes = plt.subplots(len(tasks), 1, figsize=(9, 1.8 * len(tasks) + 1), sharex=True, squeeze=False)
    for ax, name in zip(axes[:, 0], tasks, strict=True):
        for method, arrays in runs.items():
            ax.plot(arrays["t"], arrays[f"amend/{name}"], color=colour[method], lw=1, label=method)
        ax.set_yscale("symlog", linthresh=1e-4)
        ax.set_ylabel(name, fontsize=8)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, ncol=len(runs), loc="upper left")
    axes[0, 0].set_title(title)
    axes[-1, 0].set_xlabel("t [s]")
    return _save(fig, path)


def cop_overlay(runs: Runs, contacts: Sequence[PlaneContact], path: Path, title: str) -> Path:
    """Measured CoP x and y of every contact against its bounds."""
    colour = _colours(runs)
    fig, axes = plt.subplots(
        len(contacts), 2, figsize=(11, 2.2 * len(contacts) + 1), sharex=True, squeeze=False
    )
    for j, contact in enumerate(contacts):
        for method, arrays in runs.items():
            xy = cop(arrays["wrench_meas"][:, 6 * j : 6 * j + 6])
            for axis in (0, 1):
                axes[j, axis].plot(arrays["t"], xy[axis] * 1e3, color=colour[method], lw=1, label=method)
        for axis, bounds in ((0, contact.cop_x), (1, contact.cop_y)):
            ax = axes[j, axis]
            for b in bounds:
                ax.axhline(b * 1e3, color="k", ls="--", lw=0.7)
            ax.set_ylabel(f"{contact.name} CoP {'xy'[axis]} [mm]", fontsize=8)
            ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=7, ncol=len(runs))
    axes[0, 0].set_title(title)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    return _save(fig, path)


def torques(runs: Runs, torque_limit: Array, path: Path, title: str) -> Path:
    """‖Γ‖ [N·m] (upper) and the largest |Γ_j| / Γ_j^max (lower) per method."""
    colour = _colours(runs)
    fig, axes = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    for method, arrays in runs.items():
        tau = arrays["torque"]
        axes[0].plot(arrays["t"], np.linalg.norm(tau, axis=1), color=colour[method], lw=1, label=method)
        axes[1].plot(arrays["t"], np.max(np.abs(tau) / torque_limit, axis=1), color=colour[method], lw=1)
    axes[0].set_ylabel("‖Γ‖ [N·m]")
    axes[1].set_ylabel("max_j |Γ_j| / Γ_j^max")
    axes[1].axhline(1.0, color="k", ls="--", lw=0.7)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[0].set_title(title)
    axes[1].set_xlabel("t [s]")
    return _save(fig, path)

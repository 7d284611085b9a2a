"""PNG figures of a headless run, in the spirit of the paper's Fig. 5, 8, 9/11 and 10/13."""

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


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def task_errors(arrays: Mapping[str, Array], tasks: Sequence[str], path: Path, title: str) -> Path:
    """Fig. 5 / 10 / 13: error norms of the position (upper) and orientation (lower) tasks."""
    t = arrays["t"]
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for kind, ax, unit, scale in (("pos", axes[0], "mm", 1e3), ("ori", axes[1], "rad", 1.0)):
        for name in tasks:
            y = arrays[f"err_{kind}/{name}"]
            if np.isfinite(y).any():
                ax.plot(t, y * scale, label=name, lw=1)
        ax.set_ylabel(f"‖x_d − x‖ [{unit}]")
        ax.set_yscale("log")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", fontsize=8)
    axes[0].set_title(title)
    axes[1].set_xlabel("t [s]")
    return _save(fig, path)


def amendments(arrays: Mapping[str, Array], tasks: Sequence[str], path: Path, title: str) -> Path:
    """Fig. 9 / 11: ‖ẍ_opt − ẍ*‖ per task."""
    t = arrays["t"]
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for name in tasks:
        ax.plot(t, arrays[f"amend/{name}"], label=name, lw=1)
    ax.set_ylabel("‖ẍ_opt − ẍ*‖")
    ax.set_xlabel("t [s]")
    ax.set_yscale("symlog", linthresh=1e-4)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    return _save(fig, path)


def constraints(
    arrays: Mapping[str, Array],
    contacts: Sequence[PlaneContact],
    joint_names: Sequence[str],
    torque_limit: Array,
    path: Path,
    title: str,
    joints: Sequence[str] = ("LKneePitch",),
) -> Path:
    """Fig. 8: torque of chosen joints against limits, f_z against ε and CoP x/y against their bounds."""
    t = arrays["t"]
    meas, pred = arrays["wrench_meas"], arrays["wrench_pred"]
    fig, axes = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
    ax = axes[0]
    for name in joints:
        j = joint_names.index(name)
        ax.plot(t, arrays["torque"][:, j], label=f"{name} Γ", lw=1)
        ax.axhline(torque_limit[j], color="k", ls="--", lw=0.8)
        ax.axhline(-torque_limit[j], color="k", ls="--", lw=0.8)
    ax.set_ylabel("Γ [N·m]")
    ax.legend(fontsize=8)
    for j, c in enumerate(contacts):
        fz_m, fz_p = meas[:, 6 * j + 2], pred[:, 6 * j + 2]
        (line,) = axes[1].plot(t, fz_m, lw=1, label=f"{c.name} measured")
        axes[1].plot(t, fz_p, lw=0.8, ls=":", color=line.get_color(), label=f"{c.name} predicted")
        cop_x, cop_y = cop(meas[:, 6 * j : 6 * j + 6])
        axes[2].plot(t, cop_x, lw=1, color=line.get_color(), label=c.name)
        axes[2].axhline(c.cop_x[0], color=line.get_color(), ls="--", lw=0.7)
        axes[2].axhline(c.cop_x[1], color=line.get_color(), ls="--", lw=0.7)
        axes[3].plot(t, cop_y, lw=1, color=line.get_color(), label=c.name)
        axes[3].axhline(c.cop_y[0], color=line.get_color(), ls="--", lw=0.7)
        axes[3].axhline(c.cop_y[1], color=line.get_color(), ls="--", lw=0.7)
    if contacts:
        axes[1].axhline(contacts[0].fz_max, color="k", ls="--", lw=0.8, label="ε")
    axes[1].set_ylabel("f_z [N]")
    axes[2].set_ylabel("CoP x [m]")
    axes[3].set_ylabel("CoP y [m]")
    axes[3].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[1].legend(fontsize=7, ncol=2)
    axes[2].legend(fontsize=7)
    axes[0].set_title(title)
    return _save(fig, path)


def tracking(arrays: Mapping[str, Array], tasks: Sequence[str], path: Path, title: str) -> Path:
    """Fig. 10 / 13: x_d − x per selected row of each task."""
    t = arrays["t"]
    fig, axes = plt.subplots(len(tasks), 1, figsize=(8, 1.8 * len(tasks) + 1), sharex=True, squeeze=False)
    for ax, name in zip(axes[:, 0], tasks, strict=True):
        err = arrays[f"err/{name}"]
        if err.shape[1] <= 6:
            for r in range(err.shape[1]):
                ax.plot(t, err[:, r], lw=1, label=f"row {r}")
            ax.legend(fontsize=7, ncol=6, loc="upper left")
        else:
            ax.plot(t, np.linalg.norm(err, axis=1), lw=1, label="‖e‖")
        ax.set_ylabel(name, fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[0, 0].set_title(title)
    axes[-1, 0].set_xlabel("t [s]")
    return _save(fig, path)

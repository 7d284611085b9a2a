"""The dynamically consistent priority recursion (eq. 3, 4, 7, 12 as corrected in design.md §3).

Eq. 7 as printed keeps only the first task exact. What works is the Sentis–Khatib recursion with
compensation of the higher tasks. With Ñ_{p(1)}ᵀ = I and Γ_{<1} = 0, for i = 1 … m:

    J̃_{i|p}ᵀ   = Ñ_{p(i)}ᵀ J̃_iᵀ                         (k × d_i)
    Λ_{i|p}    = (J̃_{i|p} W J̃_{i|p}ᵀ)⁺                   (Cholesky, pseudo-inverse for a conflicting task)
    K_i        = J̃_{i|p}ᵀ Λ_{i|p}
    Γ_i        = K_i (ẍ_i − c_i − M_i Γ_{<i})            ← compensation of the higher tasks
    Ñ_{p(i+1)}ᵀ = Ñ_{p(i)}ᵀ − K_i J̃_{i|p} W

so that Γ = Σ_i T_i (ẍ_i − c_i) with T_i = P_m ⋯ P_{i+1} K_i, P_i = I − K_i M_i.
A force task (Remark 1) contributes Γ_i = J̃_{i|p}ᵀ F_i: T_i = P_m ⋯ P_{i+1} J̃_{i|p}ᵀ and P_i = I.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from controller.linalg import Decomposition, spd_inverse

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PriorityMaps:
    """Result of the recursion.

    Attributes:
        t_maps: T_i per task (k × d_i): Γ = Σ T_i u_i with u_i = ẍ_i − c_i (or F_i for a force task).
        lambdas: Λ_{i|p} per task (d_i × d_i).
        full_rank: per task, whether Λ_{i|p}⁻¹ was invertible (False: the task conflicts with higher ones).
    """

    t_maps: tuple[Array, ...]
    lambdas: tuple[Array, ...]
    full_rank: tuple[bool, ...]


def priority_maps(
    m_list: Sequence[Array],
    jt_list: Sequence[Array],
    w: Array,
    is_force: Sequence[bool],
    decomposition: Decomposition = "cod",
    scales: Sequence[float] | None = None,
) -> PriorityMaps:
    """Run the recursion.

    Args:
        m_list: M_i = J_i Φ Sᵀ per task (d_i × k), so that ẍ_i = M_i Γ + c_i.
        jt_list: J̃_i per task (d_i × k) — M_i W⁺ (dynamically consistent) or a baseline's variant.
        w: W = S Φ Sᵀ (k × k).
        is_force: per task, whether it is a force-level task.
        decomposition: for the pseudo-inverse of a rank-deficient Λ_{i|p}⁻¹.
        scales: per task, the size of its unconstrained inverse inertia tr(J_i A⁻¹ J_iᵀ): a Λ_{i|p}⁻¹ far
            below it belongs to a task that contacts or higher tasks block entirely, and gets a zero map.
    """
    k = w.shape[0]
    n_t = np.eye(k)  # Ñ_{p(i)}ᵀ
    cores: list[Array] = []
    projections: list[Array | None] = []
    lambdas: list[Array] = []
    ranks: list[bool] = []
    last = len(m_list) - 1
    for i, (m_i, jt_i, force) in enumerate(zip(m_list, jt_list, is_force, strict=True)):
        jtp_t = n_t @ jt_i.T  # J̃_{i|p}ᵀ (k × d)
        w_jtp_t = w @ jtp_t
        lam, full = spd_inverse(jtp_t.T @ w_jtp_t, decomposition, scale=None if scales is None else scales[i])
        k_i = jtp_t @ lam
        if i < last:  # no task below the last one needs its null space
            n_t = n_t - k_i @ w_jtp_t.T  # K_i J̃_{i|p} W  (W symmetric)
        if force:
            cores.append(jtp_t)
            projections.append(None)
        else:
            cores.append(k_i)
            projections.append(k_i @ m_i if i > 0 else None)  # K_i M_i, so P_i = I − K_i M_i
        lambdas.append(lam)
        ranks.append(full)
    # Backward accumulation T_i = P_m ⋯ P_{i+1} core_i.
    t_maps: list[Array] = [np.empty(0)] * len(cores)
    p_acc = np.eye(k)
    for i in range(len(cores) - 1, -1, -1):
        t_maps[i] = p_acc @ cores[i] if i < last else cores[i]
        km = projections[i]
        if km is not None:  # (P_1 is never applied: None)
            p_acc = p_acc - p_acc @ km
    return PriorityMaps(tuple(t_maps), tuple(lambdas), tuple(ranks))

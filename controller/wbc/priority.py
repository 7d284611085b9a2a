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

Computed in stacked form (one Cholesky and a few triangular solves instead of ~7 small products per
task, each costing CPython ~1–2 µs of call overhead):

* The projection J̃_{i|p} = J̃_i Ñ_{p(i)} is block Gram–Schmidt of the rows of J̃ in the W inner product,
  i.e. the block Cholesky of G = J̃ W J̃ᵀ = Rᵀ R (R upper triangular, R_ii its diagonal blocks):
  Λ_{i|p}⁻¹ = R_iiᵀ R_ii, and with Ĵ = R⁻ᵀ J̃ (W-orthonormal rows) J̃_{i|p} = R_iiᵀ Ĵ_i,
  K_iᵀ = R_ii⁻¹ Ĵ_i, Λ_{i|p} = (R_iiᵀ R_ii)⁻¹ and Ñ_{p(i)}ᵀ = I − Ĵ_{<i}ᵀ Ĵ_{<i} W. This holds for the
  leading tasks whose Λ_{i|p}⁻¹ passes the tests of :func:`~controller.wbc.linalg.spd_inverse` (its Cholesky
  factor is R_ii); from the first that does not (a conflicting task, a blocked one, and always a posture
  task covering all joints) the recursion above continues from Ñ.
* The compensation Γ_i = core_i (u_i − M_i Σ_{j<i} Γ_j) is the unit lower-triangular system
  (I + L) y = u with L_ij = M_i core_j for j < i (0 on a force task's rows), Γ = 𝒞 y, so
  T = [T_1 … T_m] = 𝒞 (I + L)⁻¹: one triangular solve replaces the backward product of the P_i.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

from controller.errors import WbcError
from controller.wbc.linalg import Decomposition, spd_inverse

Array = NDArray[np.float64]

#: Rank threshold of the Λ_{i|p}⁻¹ tests, the default of :func:`~controller.wbc.linalg.spd_inverse`.
RCOND = 1e-10


@dataclass(frozen=True)
class PriorityMaps:
    """Result of the recursion.

    Attributes:
        t_all: T = [T_1 … T_m] (k × Σd): Γ = Σ T_i u_i with u_i = ẍ_i − c_i (or F_i for a force task).
        lambdas: Λ_{i|p} per task (d_i × d_i).
        full_rank: per task, whether Λ_{i|p}⁻¹ was invertible (False: the task conflicts with higher ones).
        stacked: how many leading tasks the stacked Cholesky resolved (the others: the recursion).
    """

    t_all: Array
    lambdas: tuple[Array, ...]
    full_rank: tuple[bool, ...]
    stacked: int


def priority_maps(
    m_all: Array,
    jt_all: Array,
    slices: Sequence[slice],
    w: Array,
    is_force: Sequence[bool],
    decomposition: Decomposition = "cod",
    scales: Sequence[float] | None = None,
) -> PriorityMaps:
    """Run the recursion.

    Args:
        m_all: M = J Φ Sᵀ stacked over the tasks (Σd × k), so that ẍ_i = M_i Γ + c_i.
        jt_all: J̃ stacked (Σd × k) — M W⁺ (dynamically consistent) or a baseline's variant.
        slices: each task's rows in the stacks, in priority order.
        w: W = S Φ Sᵀ (k × k), symmetric.
        is_force: per task, whether it is a force-level task.
        decomposition: for the pseudo-inverse of a rank-deficient Λ_{i|p}⁻¹.
        scales: per task, the size of its unconstrained inverse inertia tr(J_i A⁻¹ J_iᵀ): a Λ_{i|p}⁻¹ far
            below it belongs to a task that contacts or higher tasks block entirely, and gets a zero map.

    Raises:
        WbcError: If LAPACK reports an error, or a matrix is not finite.
    """
    k, n, count = w.shape[0], jt_all.shape[0], len(slices)
    if count == 0:
        return PriorityMaps(np.zeros((k, 0)), (), (), 0)
    bounds = tuple((s.start, s.stop) for s in slices)
    stacked, chol = _stacked_prefix(jt_all @ w @ jt_all.T, bounds, scales)
    cores = np.empty((k, n))  # 𝒞 = [core_1 … core_m]: K_i, or J̃_{i|p}ᵀ for a force task
    lambdas: list[Array] = []
    ranks: list[bool] = []
    n_t: Array = np.eye(k)  # Ñ_{p(i)}ᵀ
    if stacked:
        rows = bounds[stacked - 1][1]
        jhat = _checked(lapack.dtrtrs(chol, jt_all[:rows], lower=0, trans=1), "dtrtrs")  # Ĵ = R⁻ᵀ J̃
        r_blocks = chol * _block_upper_mask(bounds[:stacked])  # blockdiag(R_ii)
        cores[:, :rows] = _checked(lapack.dtrtrs(r_blocks, jhat, lower=0), "dtrtrs").T  # K_iᵀ = R_ii⁻¹ Ĵ_i
        lam_blocks = _checked(lapack.dpotrs(r_blocks, np.eye(rows), lower=0), "dpotrs")  # blockdiag(Λ_{i|p})
        for i in range(stacked):
            s = slices[i]
            lambdas.append(lam_blocks[s, s])
            ranks.append(True)
            if is_force[i]:
                cores[:, s] = jhat[s].T @ r_blocks[s, s]  # J̃_{i|p}ᵀ = Ĵ_iᵀ R_ii
        if stacked < count:
            n_t -= jhat.T @ (jhat @ w)  # Ñ_{p(i)}ᵀ = I − Ĵ_{<i}ᵀ Ĵ_{<i} W
    for i in range(stacked, count):
        s = slices[i]
        jtp_t = n_t @ jt_all[s].T  # J̃_{i|p}ᵀ (k × d)
        w_jtp_t = w @ jtp_t
        lam, full = spd_inverse(jtp_t.T @ w_jtp_t, decomposition, scale=None if scales is None else scales[i])
        k_i = jtp_t @ lam
        if i < count - 1:  # no task below the last one needs its null space
            n_t = n_t - k_i @ w_jtp_t.T  # K_i J̃_{i|p} W  (W symmetric)
        cores[:, s] = jtp_t if is_force[i] else k_i
        lambdas.append(lam)
        ranks.append(full)
    # T = 𝒞 (I + L)⁻¹  ⇔  (I + L)ᵀ Tᵀ = 𝒞ᵀ; L is strictly lower triangular, so unitdiag supplies the I.
    lower = (m_all @ cores) * _compensation_mask(bounds, tuple(bool(f) for f in is_force))
    t_all = np.ascontiguousarray(
        _checked(lapack.dtrtrs(lower, cores.T, lower=1, trans=1, unitdiag=1), "dtrtrs").T
    )
    return PriorityMaps(t_all, tuple(lambdas), tuple(ranks), stacked)


def _stacked_prefix(
    gram: Array, bounds: tuple[tuple[int, int], ...], scales: Sequence[float] | None
) -> tuple[int, Array]:
    """How many leading tasks the Cholesky G = Rᵀ R resolves, and R over their rows.

    A task is taken while its block R_ii would pass :func:`~controller.wbc.linalg.spd_inverse`'s tests on
    Λ_{i|p}⁻¹ = R_iiᵀ R_ii: the largest diagonal entry above ``RCOND`` × its scale, then a clean pivot ratio.
    """
    chol, info = lapack.dpotrf(gram, lower=0, clean=0)
    if info < 0:
        raise WbcError(f"LAPACK dpotrf failed with info={info}")
    if info > 0:  # the leading minor of order info is not positive definite: keep the tasks above it
        count = sum(1 for _, stop in bounds if stop < info)
        if count == 0:
            return 0, chol
        rows = bounds[count - 1][1]
        chol, info = lapack.dpotrf(gram[:rows, :rows], lower=0, clean=0)
        if info != 0:
            return 0, chol
        bounds = bounds[:count]
    rows = bounds[-1][1]
    r_blocks = chol[:rows, :rows] * _block_upper_mask(bounds)
    diag_g = np.einsum("ij,ij->j", r_blocks, r_blocks).tolist()  # diag(R_iiᵀ R_ii) = diag(Λ_{i|p}⁻¹)
    diag_r = np.diagonal(chol).tolist()
    ratio = math.sqrt(RCOND)
    for i, (start, stop) in enumerate(bounds):
        g_i, r_i = diag_g[start:stop], diag_r[start:stop]
        if not math.isfinite(sum(r_i)):
            raise WbcError("cannot factor J̃ W J̃ᵀ with non-finite entries (NaN or inf)")
        if scales is not None and max(g_i) <= RCOND * scales[i]:
            return i, chol[: bounds[i][0], : bounds[i][0]]
        if not min(r_i) > ratio * max(r_i):
            return i, chol[: bounds[i][0], : bounds[i][0]]
    return len(bounds), chol[:rows, :rows]


def _checked(result: tuple[Array, int], routine: str) -> Array:
    x, info = result
    if info != 0:
        raise WbcError(f"LAPACK {routine} failed with info={info}")
    return x


_BLOCK_MASKS: dict[tuple[tuple[int, int], ...], Array] = {}
_COMPENSATION_MASKS: dict[tuple[tuple[tuple[int, int], ...], tuple[bool, ...]], Array] = {}


def _block_upper_mask(bounds: tuple[tuple[int, int], ...]) -> Array:
    """0/1 mask of the upper triangles of the diagonal blocks (cached per task layout)."""
    mask = _BLOCK_MASKS.get(bounds)
    if mask is None:
        rows = bounds[-1][1]
        mask = np.zeros((rows, rows))
        for start, stop in bounds:
            mask[start:stop, start:stop] = np.triu(np.ones((stop - start, stop - start)))
        _BLOCK_MASKS[bounds] = mask
    return mask


def _compensation_mask(bounds: tuple[tuple[int, int], ...], is_force: tuple[bool, ...]) -> Array:
    """0/1 mask of L's blocks: rows of motion task i, columns of every task j < i (cached per layout)."""
    key = (bounds, is_force)
    mask = _COMPENSATION_MASKS.get(key)
    if mask is None:
        n = bounds[-1][1]
        mask = np.zeros((n, n))
        for (start, stop), force in zip(bounds, is_force, strict=True):
            if not force:
                mask[start:stop, :start] = 1.0
        _COMPENSATION_MASKS[key] = mask
    return mask

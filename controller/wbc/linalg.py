"""Rank-revealing factorisations for the dynamically consistent inverses (paper section III-B-1).

The paper replaces the SVD of the conventional OS-WBC by a complete orthogonal decomposition (COD,
eq. 16) built on Householder QR with column pivoting:

    Y = Q R Vᵀ = [Q₁ Q₂] [R₁ 0; 0 0] [V₁ᵀ; V₂ᵀ]                          (16)
    Y⁺ = V₁ R₁⁻¹ Q₁ᵀ,       null(Y) = range(V₂)

Here the COD is written as Y P = Q₁ [R₁₁ R₁₂] (LAPACK ``dgeqp3``) followed by a QR of [R₁₁ R₁₂]ᵀ
(``dgeqrf``/``dorgqr``), so that Y = Q₁ L Zᵀ with L = Uᵀ lower triangular and V = P Z. Raw LAPACK is
used because scipy's ``qr(pivoting=True)`` costs ~3× more per call on the 28 × 28 matrices we factor
(design.md §3). An SVD twin with the same interface is kept for comparison (``decomposition="svd"``).

The dynamically consistent inverse of eq. 17–20, Ȳ = {I − V₂(V₂ᵀ W V₂)⁺ V₂ᵀ W} Y⁺, is provided as
:func:`dc_inverse` for reference and tests; the controller uses the closed form J̃ = J Φ Sᵀ W⁺ it
reduces to (design.md §3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

from controller.errors import WbcError

Array = NDArray[np.float64]
Decomposition = Literal["cod", "svd"]
DECOMPOSITIONS: tuple[str, ...] = ("cod", "svd")

#: Relative rank threshold: |R_ii| / |R_00| (COD) or σ_i / σ_0 (SVD) below this is treated as zero.
#: The gap between zero and non-zero singular values of W is clean (design.md §3); 1e-9 is safe.
DEFAULT_RTOL = 1e-9


@dataclass(frozen=True)
class RankRevealing:
    """A rank-revealing factorisation Y = U₁ C V₁ᵀ with orthonormal U₁ (m×r), V₁ (n×r), V₂ (n×(n−r)).

    Attributes:
        rank: numerical rank r.
        pinv: Moore–Penrose pseudo-inverse Y⁺ (n × m).
        null_basis: orthonormal basis V₂ of null(Y) (n × (n − r)).
        range_basis: orthonormal basis Q₁ (or U₁) of range(Y) (m × r).
    """

    rank: int
    pinv: Array
    null_basis: Array
    range_basis: Array


def cod(y: Array, rtol: float = DEFAULT_RTOL) -> RankRevealing:
    """Complete orthogonal decomposition (eq. 16) of ``y`` (m × n): pseudo-inverse and null space.

    Args:
        y: the matrix to factor (m × n).
        rtol: relative threshold on the diagonal of the pivoted R for the rank decision.

    Returns:
        The rank, Y⁺ (n × m), an orthonormal basis of null(Y) (n × (n − r)) and of range(Y) (m × r).

    Raises:
        WbcError: If ``y`` has a NaN or infinite entry, or LAPACK reports an error.
    """
    m, n = y.shape
    qr, jpvt, tau, _work, info = lapack.dgeqp3(y)
    if info != 0:
        raise WbcError(f"LAPACK dgeqp3 failed with info={info} on a {m}×{n} matrix")
    _require_finite(qr, m, n)  # all of it: a wide matrix's column that is never a pivot stays out of diag(R)
    diag = np.abs(np.diagonal(qr))
    if diag.size == 0 or diag[0] == 0.0:
        return RankRevealing(0, np.zeros((n, m)), np.eye(n), np.zeros((m, 0)))
    r = int(np.count_nonzero(diag > rtol * diag[0]))
    q_full, _w, info = lapack.dorgqr(qr[:, : min(m, n)], tau)
    if info != 0:
        raise WbcError(f"LAPACK dorgqr failed with info={info}")
    q1 = q_full[:, :r]  # (m × r) orthonormal basis of range(Y)
    r_top = qr[:r, :] * _upper_mask(r, n)  # [R₁₁ R₁₂] (r × n), in pivoted column order
    # Second QR: [R₁₁ R₁₂]ᵀ = Z U  →  Y P = Q₁ Uᵀ Zᵀ, i.e. Y = Q₁ L (P Z)ᵀ with L = Uᵀ.
    zr, tau2, _work2, info = lapack.dgeqrf(r_top.T)
    if info != 0:
        raise WbcError(f"LAPACK dgeqrf failed with info={info}")
    z_full, _w2, info = lapack.dorgqr(_pad_columns(zr, n), tau2)
    if info != 0:
        raise WbcError(f"LAPACK dorgqr failed with info={info}")
    perm = jpvt - 1  # LAPACK pivots are 1-based
    v = np.empty_like(z_full)
    v[perm, :] = z_full  # V = P Z
    v1, v2 = v[:, :r], v[:, r:]
    # Y⁺ = V₁ L⁻¹ Q₁ᵀ = V₁ (Uᵀ)⁻¹ Q₁ᵀ  (eq. 17, with R₁ = L); dtrtrs reads only U's upper triangle.
    l_inv_q1t, info = lapack.dtrtrs(zr[:r, :r], q1.T, lower=0, trans=1)
    if info != 0:
        raise WbcError(f"LAPACK dtrtrs failed with info={info}")
    return RankRevealing(r, v1 @ l_inv_q1t, v2, q1)


def cod_symmetric(w: Array, rtol: float = DEFAULT_RTOL) -> RankRevealing:
    """COD of a symmetric positive semi-definite matrix (the W = S Φ Sᵀ of eq. 2/6), at half the cost.

    For symmetric W the row space equals the column space, so the pivoted QR W P = Q R alone reveals
    both: W = Q₁ C Q₁ᵀ with C = Q₁ᵀ W Q₁ (r × r, positive definite), i.e. eq. 16 with V₁ = Q₁, V₂ = Q₂.
    Then W⁺ = Q₁ C⁻¹ Q₁ᵀ (C inverted by Cholesky) and N_w = Q₂ spans null(W). Raises :class:`WbcError`
    as :func:`cod` does.
    """
    n = w.shape[0]
    qr, _jpvt, tau, _work, info = lapack.dgeqp3(w)
    if info != 0:
        raise WbcError(f"LAPACK dgeqp3 failed with info={info} on a {n}×{n} matrix")
    diag = np.abs(np.diagonal(qr))
    _require_finite(diag, n, n)
    if n == 0 or diag[0] == 0.0:
        return RankRevealing(0, np.zeros((n, n)), np.eye(n), np.zeros((n, 0)))
    r = int(np.count_nonzero(diag > rtol * diag[0]))
    q_full, _w, info = lapack.dorgqr(qr, tau)
    if info != 0:
        raise WbcError(f"LAPACK dorgqr failed with info={info}")
    q1 = q_full[:, :r]
    q1t = q1.T
    chol, info = lapack.dpotrf(q1t @ w @ q1, lower=False, clean=False)
    if info == 0:
        c_inv_q1t, info = lapack.dpotrs(chol, q1t, lower=False)
    if info != 0:  # C is positive definite by construction; fall back to the general COD if rounding says no
        return cod(w, rtol)
    return RankRevealing(r, q1 @ c_inv_q1t, q_full[:, r:], q1)


def _require_finite(values: Array, m: int, n: int) -> None:
    """Raise a clear error when ``values`` computed from an m × n matrix have a NaN or infinite entry.

    Householder QR carries any non-finite input entry of a square matrix into the diagonal of R (the residual
    norm of its column), so this ~1 µs test on R's diagonal sees every non-finite input; a wide matrix's
    non-finite column need never become a pivot (its norm loses every comparison), so there the whole
    factored array is tested (the first reflection spreads it into R's first row). Without the test NaN
    input gave a NaN "pseudo-inverse" of some rank and infinite input a LAPACK argument error.
    """
    if not math.isfinite(float(values.sum())):
        raise WbcError(
            f"cannot factor a {m}×{n} matrix with non-finite entries (NaN or inf): the robot state or the "
            "model it was computed from is not finite"
        )


_EYES: dict[int, Array] = {}
_MASKS: dict[tuple[int, int], Array] = {}


def _eye(d: int) -> Array:
    """Cached identity (read-only use: LAPACK copies its right-hand side)."""
    eye = _EYES.get(d)
    if eye is None:
        eye = np.eye(d)
        _EYES[d] = eye
    return eye


def _upper_mask(r: int, n: int) -> Array:
    """Cached 0/1 mask of the upper trapezoid of an r × n matrix (np.triu costs ~6 µs per call)."""
    key = (r, n)
    mask = _MASKS.get(key)
    if mask is None:
        mask = np.triu(np.ones((r, n)))
        _MASKS[key] = mask
    return mask


def _pad_columns(a: Array, n: int) -> Array:
    """Return ``a`` (n × r) padded with zero columns to n × n, so dorgqr yields the full orthogonal Z."""
    rows, cols = a.shape
    if cols == n:
        return a
    out = np.zeros((rows, n))
    out[:, :cols] = a
    return out


def svd_rank_revealing(y: Array, rtol: float = DEFAULT_RTOL) -> RankRevealing:
    """The SVD twin of :func:`cod` (the conventional OS-WBC route the paper compares against).

    Raises:
        WbcError: If ``y`` has a NaN or infinite entry (as :func:`cod` does: numpy's SVD fails on NaN and
            returns NaN singular values, hence rank 0, for inf), or the SVD does not converge.
    """
    m, n = y.shape
    try:
        u, s, vt = np.linalg.svd(y, full_matrices=True)
    except np.linalg.LinAlgError as exc:
        _require_finite(np.array([y.sum()]), m, n)
        raise WbcError(f"the SVD of a {m}×{n} matrix did not converge") from exc
    _require_finite(s, m, n)
    if s.size == 0 or s[0] == 0.0:
        return RankRevealing(0, np.zeros((n, m)), np.eye(n), np.zeros((m, 0)))
    r = int(np.count_nonzero(s > rtol * s[0]))
    v1 = vt[:r].T
    pinv = (v1 / s[:r]) @ u[:, :r].T
    return RankRevealing(r, pinv, vt[r:].T.copy(), u[:, :r].copy())


def rank_revealing(
    y: Array, decomposition: Decomposition = "cod", rtol: float = DEFAULT_RTOL, symmetric: bool = False
) -> RankRevealing:
    """Factor ``y`` with the selected decomposition ("cod" or "svd"); ``symmetric`` for a PSD ``y``."""
    if decomposition == "cod":
        return cod_symmetric(y, rtol) if symmetric else cod(y, rtol)
    if decomposition == "svd":
        return svd_rank_revealing(y, rtol)
    raise WbcError(f"unknown decomposition {decomposition!r}; allowed: {', '.join(DECOMPOSITIONS)}")


def spd_inverse(
    m: Array, decomposition: Decomposition = "cod", rcond: float = 1e-10, scale: float | None = None
) -> tuple[Array, bool]:
    """Inverse of a symmetric positive semi-definite matrix, pseudo-inverse when it is singular.

    Cholesky is tried first (the common, well-conditioned case, e.g. Λ_{i|p}⁻¹ of a feasible task); when
    the matrix is rank deficient (a conflicting task, scenario #3) the rank-revealing pseudo-inverse is used.

    Args:
        m: the matrix (d × d).
        decomposition: factorisation of the rank-deficient case.
        rcond: relative threshold of the rank decisions.
        scale: the size ``m`` would have if nothing were removed from it (e.g. the trace of the unprojected
            Λ_i⁻¹); when its own largest diagonal entry is below ``rcond · scale`` it is treated as zero. The
            relative test alone cannot see a matrix that is uniformly tiny: a task completely blocked by its
            contacts or by higher tasks has Λ_{i|p}⁻¹ ~ 1e-31 and would be inverted to ~1e31.

    Returns:
        (inverse, full_rank): the (pseudo-)inverse and whether Cholesky succeeded with a good pivot ratio.

    Raises:
        WbcError: If ``m`` has a NaN or infinite entry (from the rank-revealing fallback).
    """
    d = m.shape[0]
    if d == 0:
        return np.zeros((0, 0)), True
    # The scalar tests run on Python floats: on d ≤ 20 entries that costs ~1 µs against ~5 µs of numpy
    # reductions (7 calls a snapshot). The sums exclude NaN and inf, which Python's min/max would not.
    if scale is not None:
        entries = m.diagonal().tolist()
        if max(entries) <= rcond * scale and math.isfinite(sum(entries)):
            return np.zeros((d, d)), False
    c, info = lapack.dpotrf(m, lower=False, clean=False)
    if info == 0:
        diag = c.diagonal().tolist()
        if min(diag) > math.sqrt(rcond) * max(diag) and math.isfinite(sum(diag)):
            inv, info = lapack.dpotrs(c, _eye(d), lower=False)
            if info == 0:
                return inv, True
    sym = 0.5 * (m + m.T)
    return rank_revealing(sym, decomposition, rtol=rcond, symmetric=True).pinv, False


def dc_inverse(y: Array, weight: Array, decomposition: Decomposition = "cod") -> Array:
    """Dynamically consistent (weighted) inverse Ȳ of eq. 17–20 with weighting matrix W = ``weight``.

    Ȳ = {I − V₂ (V₂ᵀ W V₂)⁺ V₂ᵀ W} Y⁺ minimises ½ αᵀ W α over all least-squares solutions of Y α = β.
    """
    fac = rank_revealing(y, decomposition)
    v2 = fac.null_basis
    if v2.shape[1] == 0:
        return fac.pinv
    wv2 = weight @ v2
    inner = rank_revealing(v2.T @ wv2, decomposition).pinv
    return fac.pinv - v2 @ (inner @ (wv2.T @ fac.pinv))

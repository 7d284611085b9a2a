"""Contact-constrained operational-space terms (eq. 2–8) → one immutable :class:`DynamicsSnapshot`.

This is the non-RT thread's work (Fig. 1). At a configuration q (design.md §3):

    Λ_c = (J_c A⁻¹ J_cᵀ)⁻¹,  J̄_c = A⁻¹ J_cᵀ Λ_c,  Φ = A⁻¹ − J̄_c Λ_c⁻¹ J̄_cᵀ   (= A⁻¹ N_cᵀ, PSD)
    W = S Φ Sᵀ  (rank n − c; null space N_w of dimension c − 6, from the COD)
    M_i = J_i Φ Sᵀ,  J̃_i = M_i W⁺                                                 (eq. 3)
    c_i = J̇_i q̇ − J_i Φ h − J_i J̄_c J̇_c q̇     (h = b + g; so that ẍ_i = M_i Γ + c_i)
    D = J̄_cᵀ Sᵀ N_w,  T_w = N_w D⁺           (eq. 6, the typo-free reading: Γ_c = T_w F_c^opt)
    F_c = J̄_cᵀ Sᵀ Γ − μ_c − p_c,  μ_c + p_c = J̄_cᵀ h − Λ_c J̇_c q̇                 (eq. 8)

The velocity-dependent parts (h, J̇ q̇) are *not* frozen in the snapshot: the snapshot stores the
matrices that multiply them (J_i Φ, J_i J̄_c, J̄_cᵀ, Λ_c) so that the RT tick refreshes c_i and μ_c
every tick (design.md §3, "fresh velocity terms").
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

from controller.errors import WbcError
from controller.wbc.contacts import PlaneContact, grasp_map
from controller.wbc.kinematics import Kinematics
from controller.wbc.linalg import Decomposition, rank_revealing, spd_inverse
from controller.wbc.priority import priority_maps
from controller.wbc.tasks.task import Task

Array = NDArray[np.float64]

#: How the task-space torque map J̃ is obtained: the paper's dynamically consistent inverse, or the
#: plain pseudo-inverse baseline of section IV-A-3.
RESOLUTIONS: tuple[str, ...] = ("dynamically_consistent", "pseudo_inverse")


@dataclass(frozen=True)
class DynamicsSnapshot:
    """Contact-constrained dynamics parameters computed at one configuration (immutable).

    All task quantities are stacked over the tasks in priority order; ``task_slices[i]`` gives task i's
    rows. k actuated joints, n = k + 6, c contact DoF, Σd task rows.

    Attributes:
        tick: RT tick of the state this snapshot was computed from.
        q: that configuration (nq,).
        jbar_c_t: J̄_cᵀ (c × n).
        lambda_c: Λ_c (c × c).
        jbar_c_t_s: J̄_cᵀ Sᵀ (c × k): maps Γ to the contact wrench (eq. 8).
        j_phi: J_i Φ stacked (Σd × n).
        j_jbar_c: J_i J̄_c stacked (Σd × c).
        s_phi: S Φ (k × n): the actuated rows of Φ; W = S Φ Sᵀ is its right k columns (joint_limits.py).
        t_tasks: T_i stacked by columns (k × Σd): Γ = t_tasks u + t_w F_c^opt.
        t_w: T_w = N_w D⁺ (k × c).
        grasp: G of eq. 14 (6 × c), at the contact placements of q.
        lambdas: Λ_{i|p} per task.
        task_full_rank: per task, False when it conflicts with the higher ones.
        w_rank: rank of W (n − c expected).
        compute_ns: wall time of the computation [ns].
        qp_terms: the QP's weight-independent matrices at this snapshot (``qp_terms.QpTerms``), added
            on the non-RT side by ``WholeBodyController.snapshot``; () when not computed.
        native: the native core's own copy of this snapshot (``controller._native.DynamicsSnapshot``, with its
            QP terms) when the native backend computed or adopted it; None otherwise. It never crosses
            processes (``snapshot_codec.LOCAL_FIELDS``).
    """

    tick: int
    q: Array
    task_slices: tuple[slice, ...]
    jbar_c_t: Array
    lambda_c: Array
    jbar_c_t_s: Array
    j_phi: Array
    j_jbar_c: Array
    s_phi: Array
    t_tasks: Array
    t_w: Array
    grasp: Array
    lambdas: tuple[Array, ...]
    task_full_rank: tuple[bool, ...]
    w_rank: int
    compute_ns: int
    qp_terms: tuple[Array, ...] = ()
    native: Any = field(default=None, compare=False, repr=False)


def task_slices(tasks: Sequence[Task]) -> tuple[slice, ...]:
    """Row slices of each task in the stacked task vector."""
    out, start = [], 0
    for t in tasks:
        out.append(slice(start, start + t.dim))
        start += t.dim
    return tuple(out)


def _spd_inverse_strict(m: Array, what: str) -> Array:
    c, info = lapack.dpotrf(m, lower=False, clean=False)
    if info == 0:
        inv, info = lapack.dpotrs(c, np.eye(m.shape[0]), lower=False)
    if info != 0:
        raise WbcError(f"{what} is not positive definite (LAPACK info={info}): check the contacts/model")
    return inv


def compute_snapshot(
    kin: Kinematics,
    q: Array,
    tasks: Sequence[Task],
    contacts: Sequence[PlaneContact],
    tick: int = 0,
    decomposition: Decomposition = "cod",
    resolution: str = "dynamically_consistent",
) -> DynamicsSnapshot:
    """Compute the snapshot at configuration ``q`` with this thread's ``kin``.

    Args:
        kin: a :class:`Kinematics` owned by the calling thread.
        q: configuration (nq,).
        tasks: the tasks, in priority order.
        contacts: the active plane contacts.
        tick: the RT tick of ``q`` (stored, for the snapshot age).
        decomposition: "cod" (the paper) or "svd" (the conventional route) for W and rank-deficient Λ.
        resolution: "dynamically_consistent" (the paper) or "pseudo_inverse" (section IV-A-3 baseline).
    """
    start = time.perf_counter_ns()
    if resolution not in RESOLUTIONS:
        raise WbcError(f"unknown resolution {resolution!r}; allowed: {', '.join(RESOLUTIONS)}")
    a_inv = kin.update_dynamics(q)  # A⁻¹ (n × n), by Pinocchio's O(n) algorithm
    nv = a_inv.shape[0]

    # ---- contact space (eq. 2, 8) ----
    if contacts:
        j_c = np.vstack([kin.contact_jacobian(c.frame_id) for c in contacts])  # (c × n), LOCAL
        a_inv_jct = a_inv @ j_c.T
        lambda_c = _spd_inverse_strict(j_c @ a_inv_jct, "J_c A⁻¹ J_cᵀ (contacts redundant?)")
        jbar_c = a_inv_jct @ lambda_c  # (n × c)
        phi = a_inv - jbar_c @ a_inv_jct.T  # A⁻¹ − J̄_c Λ_c⁻¹ J̄_cᵀ = A⁻¹ − A⁻¹J_cᵀ Λ_c J_c A⁻¹
        grasp = grasp_map([kin.placement(c.frame_id) for c in contacts])
    else:
        jbar_c = np.zeros((nv, 0))
        lambda_c = np.zeros((0, 0))
        phi = a_inv
        grasp = np.zeros((6, 0))
    phi = 0.5 * (phi + phi.T)
    w = phi[6:, 6:]  # W = S Φ Sᵀ (k × k)
    fac = rank_revealing(w, decomposition, symmetric=True)
    w_pinv, n_w = fac.pinv, fac.null_basis

    # ---- tasks (eq. 3) ----
    j_all = np.vstack([t.jacobian(kin) for t in tasks]) if tasks else np.zeros((0, nv))
    j_phi = j_all @ phi
    m_all = j_phi[:, 6:]  # M = J Φ Sᵀ
    if resolution == "dynamically_consistent":
        jt_all = m_all @ w_pinv  # J̃ = J Φ Sᵀ W⁺ = J · (dynamically consistent inverse of S N_c)
    else:
        # Baseline: the plain Moore–Penrose inverse of S N_c in place of the dynamically consistent one.
        n_c = np.eye(nv) - jbar_c @ j_c if contacts else np.eye(nv)
        jt_all = j_all @ rank_revealing(n_c[6:], decomposition).pinv
    slices = task_slices(tasks)
    maps = priority_maps(
        m_all,
        jt_all,
        slices,
        w,
        [t.is_force for t in tasks],
        decomposition,
        scales=_free_inverse_inertia_traces(j_all, a_inv, slices),
    )
    k = w.shape[0]
    t_tasks = maps.t_all

    # ---- contact wrench distribution (eq. 6, corrected) ----
    jbar_c_t_s = jbar_c[6:].T  # J̄_cᵀ Sᵀ (c × k)
    if n_w.shape[1] > 0:
        d = jbar_c_t_s @ n_w  # (c × (c − 6)), range(D) = ker G
        dtd_inv, _ = spd_inverse(d.T @ d, decomposition)
        t_w = n_w @ (dtd_inv @ d.T)  # N_w D⁺
    else:
        t_w = np.zeros((k, jbar_c.shape[1]))

    return DynamicsSnapshot(
        tick=tick,
        q=q.copy(),
        task_slices=slices,
        jbar_c_t=jbar_c.T.copy(),
        lambda_c=lambda_c,
        jbar_c_t_s=jbar_c_t_s.copy(),
        j_phi=j_phi,
        j_jbar_c=j_all @ jbar_c,
        s_phi=phi[6:].copy(),
        t_tasks=t_tasks,
        t_w=t_w,
        grasp=grasp,
        lambdas=maps.lambdas,
        task_full_rank=maps.full_rank,
        w_rank=fac.rank,
        compute_ns=time.perf_counter_ns() - start,
    )


def _free_inverse_inertia_traces(j_all: Array, a_inv: Array, slices: tuple[slice, ...]) -> list[float]:
    """tr(J_i A⁻¹ J_iᵀ) per task: the size of its inverse inertia without contacts or higher tasks."""
    if not slices:
        return []
    rows = np.einsum("ij,ij->i", j_all @ a_inv, j_all)
    return np.add.reduceat(rows, [s.start for s in slices]).tolist()

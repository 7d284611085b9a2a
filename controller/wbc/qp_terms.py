"""The task-oriented QP's matrices that change with the snapshot but not with the weights.

When a new :class:`~controller.wbc.dynamics.DynamicsSnapshot` arrives, the QP (``qp.py``) needs, from its
affine maps (eq. 12, 13 through the snapshot):

    T   = [T_i (amendable columns) | T_w]        Γ(ρ) = T ρ + γ₀                 (k × n_var)
    E   = J̄_cᵀ Sᵀ T                              F_c(ρ) = E ρ + f₀               (c × n_var)
    P E = S_fᵀ S_f E,   Eᵀ P E                   the contact cost ½ h_{m+1} ‖S_f F_c(ρ)‖²
    C_c E                                         the contact rows of eq. 15 in ρ
    W T                                           S q̈(ρ) = W T ρ + … (the joint-limit rows, joint_limits.py)

about ten small matrix products (~60 µs of CPython here). They depend on the snapshot and the
task/contact structure only, so the non-RT side computes them with the snapshot
(``WholeBodyController.snapshot``) and the RT tick only adds the weights: H = diag(h) + h_{m+1} Eᵀ P E.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from controller.wbc.dynamics import DynamicsSnapshot

Array = NDArray[np.float64]


class QpTerms(NamedTuple):
    """Weight-independent QP matrices of one snapshot (n_var = amendable task rows + c).

    Attributes:
        t_rho: T (k × n_var): Γ(ρ) = T ρ + γ₀ [N·m per unit of ρ].
        e: E = J̄_cᵀ Sᵀ T (c × n_var): F_c(ρ) = E ρ + f₀.
        pe: S_fᵀ S_f E (c × n_var).
        epe: Eᵀ S_fᵀ S_f E (n_var × n_var), exactly symmetric.
        c_contact: C_c E (rows of eq. 15 × n_var).
        wt: W T (k × n_var), W = S Φ Sᵀ: the joint accelerations' part in ρ.
    """

    t_rho: Array
    e: Array
    pe: Array
    epe: Array
    c_contact: Array
    wt: Array


def qp_terms(snap: DynamicsSnapshot, amend: NDArray[np.intp], cc: Array, pf: Array) -> QpTerms:
    """The :class:`QpTerms` of ``snap``.

    Args:
        snap: The snapshot.
        amend: Indices of the amendable task rows (QP variables) in the stacked task vector.
        cc: C_c, the stacked contact rows of eq. 15 (n_cc × c).
        pf: S_fᵀ S_f (c × c), the selection of the contact cost.
    """
    t_rho = np.hstack([snap.t_tasks[:, amend], snap.t_w])
    e = snap.jbar_c_t_s @ t_rho
    pe = pf @ e
    epe = e.T @ pe
    k = t_rho.shape[0]
    wt = snap.s_phi[:, -k:] @ t_rho if k else np.zeros((0, t_rho.shape[1]))
    return QpTerms(t_rho, e, pe, 0.5 * (epe + epe.T), cc @ e, wt)  # Eᵀ P E exactly symmetric for H

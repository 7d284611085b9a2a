"""Joint-space terms of the QP-based baselines (section V): eq. 1 and J_c q̈ + J̇_c q̇ = 0 over y = (q̈, F_c).

The baselines optimise joint accelerations q̈ (n), torques Γ (k) and contact wrenches F_c (c) as the paper's
eq. 22 does. Γ is eliminated with the actuated rows of eq. 1 (S selects rows 6 … n − 1):

    Γ(y) = T y + h_a,   T = [A_a  J_{c,a}ᵀ]    (the actuated rows of A, of h = b + g and of J_cᵀ)

which leaves the decision vector y = (q̈, F_c) (n + c) and

    [A_u  J_{c,u}ᵀ] y = −h_u          (the 6 un-actuated rows of eq. 1)
    [J_c  0]        y = −J̇_c q̇        (stationary contacts)
    [0    C_c]      y ≤ d_c            (eq. 15, ``contacts.stacked_rows``)
    Γ_min − h_a ≤ T y ≤ Γ_max − h_a   (torque limits)
    ẍ_i = [J_i 0] y + J̇_i q̇           (task i, J̇_i q̇ from the shared ``TaskStack``)

The equalities are then eliminated (:meth:`JointSpaceTerms.update`): with one QR of their transpose,
y = y₀ + Z z, Z a basis of their null space (n + c − 6 − c = k columns; orthonormal with F_c counted in
units of 100 N) and y₀ a particular solution, so the QPs run over z (k) with inequality rows C Z z within
the bounds shifted by C y₀.

Everything is refreshed on the RT tick from joint-space dynamics (A by the CRBA, J by Pinocchio): these
methods have no contact-constrained operational-space terms to delegate to a non-RT thread (paper Remark 4).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray
from scipy.linalg import solve_triangular

from controller.wbc.contacts import PlaneContact, stacked_rows, tangential_selection
from controller.wbc.kinematics import Kinematics
from controller.wbc.tasks import Task

Array = NDArray[np.float64]

#: "No bound" for proxsuite's inequality vectors.
INF = 1e20
#: σ: the contact wrench unit of the reduced coordinates z [N] (see :meth:`JointSpaceTerms._reduce`).
FORCE_UNIT = 100.0


class JointSpaceTerms:
    """Preallocated matrices of eq. 1, the contact constraint, eq. 15 and the torque limits over y = (q̈, F_c).

    Attributes (after :meth:`update`):
        n, c, k: generalised velocities, contact DoF, actuated joints.
        n_var: n + c.
        eq, eq_rhs: the 6 + c equality rows and their right-hand side.
        ineq, lower, upper: the 11N contact rows, then the k torque rows (``torque_map`` = T).
        task_jacobian: J_i stacked over the tasks (Σd × n).
        h_a: the actuated rows of b + g (k,) [N·m].
        wrench_select: [0 S_f] (5N × n_var): the tangential wrench of eq. 10/11.
        y0, basis: y = y₀ + Z z solves every equality for any z; Z (n_var × n_z).
        ineq_z, lower_z, upper_z: the inequality rows over z: lower_z ≤ C Z z ≤ upper_z.
        task_jacobian_z, task_offset: ẍ_i = J_i Z_q̈ z + J_i y₀,q̈ + J̇_i q̇ (Z_q̈, y₀,q̈: the q̈ rows).
    """

    def __init__(self, model: pin.Model, tasks: Sequence[Task], contacts: Sequence[PlaneContact]) -> None:
        self.kin = Kinematics(model)  # its own Pinocchio data: A and the Jacobians at q, on the RT thread
        self.tasks = tuple(tasks)
        self.contacts = tuple(contacts)
        n = model.nv
        c = 6 * len(self.contacts)
        self.n, self.c, self.k = n, c, n - 6
        self.n_var = n + c
        self.n_eq = 6 + c
        cc, dc = stacked_rows(self.contacts)
        self.contact_rows, self.contact_bounds = cc, dc
        self.n_cc = cc.shape[0]
        self.n_in = self.n_cc + self.k
        self.eq = np.zeros((self.n_eq, self.n_var))
        self.eq_rhs = np.zeros(self.n_eq)
        self.ineq = np.zeros((self.n_in, self.n_var))
        self.ineq[: self.n_cc, n:] = cc
        self.lower = np.full(self.n_in, -INF)
        self.upper = np.full(self.n_in, INF)
        self.upper[: self.n_cc] = dc
        self.torque_map = self.ineq[self.n_cc :]  # a view: T (k × n_var)
        self.h_a = np.zeros(self.k)
        self.task_jacobian = np.zeros((sum(t.dim for t in self.tasks), n))
        self._task_rows = []
        start = 0
        for t in self.tasks:
            self._task_rows.append(slice(start, start + t.dim))
            start += t.dim
        self.n_z = self.n_var - self.n_eq  # = k
        self.y0 = np.zeros(self.n_var)
        self.basis = np.zeros((self.n_var, self.n_z))
        self._y0_scaled = np.zeros(self.n_var)
        self._basis_scaled = np.zeros((self.n_var, self.n_z))
        self.ineq_z = np.zeros((self.n_in, self.n_z))
        self.lower_z = np.zeros(self.n_in)
        self.upper_z = np.zeros(self.n_in)
        self.task_jacobian_z = np.zeros((self.task_jacobian.shape[0], self.n_z))
        self.task_offset = np.zeros(self.task_jacobian.shape[0])
        sf = tangential_selection(len(self.contacts))
        self.wrench_select = np.zeros((sf.shape[0], self.n_var))
        self.wrench_select[:, n:] = sf

    def update(self, q: Array, h: Array, contact_drift: Array, tau_lo: Array, tau_hi: Array) -> None:
        """Fill every matrix at (q, q̇).

        Args:
            q: configuration (nq,).
            h: b + g at (q, q̇) (n,) [N, N·m].
            contact_drift: J̇_c q̇ (c,), LOCAL, as the proposed controller's.
            tau_lo, tau_hi: torque limits (k,) [N·m].
        """
        kin, n = self.kin, self.n
        a = kin.update_joint_space(q)
        eq = self.eq
        eq[:6, :n] = a[:6]
        eq[:6, n:] = 0.0
        self.eq_rhs[:6] = -h[:6]
        t = self.torque_map
        t[:, :n] = a[6:]
        if self.contacts:
            j_c = np.vstack([kin.contact_jacobian(ct.frame_id) for ct in self.contacts])  # (c × n), LOCAL
            eq[:6, n:] = j_c[:, :6].T
            eq[6:, :n] = j_c
            self.eq_rhs[6:] = -contact_drift
            t[:, n:] = j_c[:, 6:].T
        self.h_a = h[6:]
        self.lower[self.n_cc :] = tau_lo - self.h_a
        self.upper[self.n_cc :] = tau_hi - self.h_a
        for task, rows in zip(self.tasks, self._task_rows, strict=True):
            self.task_jacobian[rows] = task.jacobian(kin)
        self._reduce()

    def _reduce(self) -> None:
        """y = y₀ + Z z from one complete QR of the equality rows' transpose (eq. 1 and J_c q̈ = −J̇_c q̇).

        The QR runs on y scaled to ŷ = D⁻¹y, D = diag(1, …, 1, σ, …, σ) with σ = :data:`FORCE_UNIT` on F_c:
        an orthonormal basis in plain (q̈ [rad/s²], F_c [N]) units is nearly all force (a unit of q̈ costs
        ~10² N), and the tasks, seen through it, shrink by ~10² — measured: the HQP's top task then missed by
        4.5·10⁻⁵ at the solver's tolerance, against 10⁻⁷ with the scaling.
        """
        m, n = self.n_eq, self.n
        scaled = self.eq.copy()
        scaled[:, n:] *= FORCE_UNIT  # E D
        q_full, r = np.linalg.qr(scaled.T, mode="complete")  # (E D)ᵀ = [Q₁ Q₂] [R₁; 0]
        self._basis_scaled = q_full[:, m:]
        self._y0_scaled = q_full[:, :m] @ solve_triangular(r[:m], self.eq_rhs, trans="T")  # Q₁ R₁⁻ᵀ f
        self.basis = self._basis_scaled.copy()
        self.basis[n:] *= FORCE_UNIT  # Z = D Ẑ
        self.y0 = self._y0_scaled.copy()
        self.y0[n:] *= FORCE_UNIT
        np.matmul(self.ineq, self.basis, out=self.ineq_z)
        shift = self.ineq @ self.y0
        np.subtract(self.lower, shift, out=self.lower_z)
        np.subtract(self.upper, shift, out=self.upper_z)
        np.matmul(self.task_jacobian, self.basis[:n], out=self.task_jacobian_z)
        np.matmul(self.task_jacobian, self.y0[:n], out=self.task_offset)

    def lift(self, z: Array) -> Array:
        """y = y₀ + Z z."""
        return self.y0 + self.basis @ z

    def project(self, y: Array) -> Array:
        """z = Ẑᵀ (D⁻¹y − ŷ₀): the coordinates of the feasible y nearest to a given one (a warm start)."""
        scaled = y.copy()
        scaled[self.n :] /= FORCE_UNIT
        return self._basis_scaled.T @ (scaled - self._y0_scaled)

    def torque(self, y: Array) -> Array:
        """Γ(y) = T y + h_a (k,) [N·m]."""
        return self.torque_map @ y + self.h_a

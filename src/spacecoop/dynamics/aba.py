"""Articulated-body algorithm (ABA) of the free-floating tree in ground coordinates.

Forward dynamics of the open tree in O(n) (R. Featherstone, *Rigid Body Dynamics
Algorithms*, Springer 2008, Table 7.1, with the floating base of Section 9.3), instead of
building the mass matrix (CRBA) and factorising it. Every spatial quantity is referred to the
inertial origin (see :mod:`.kernels`), so no coordinate transform appears anywhere: an
articulated inertia is handed to the parent by adding it.

Writing each body's acceleration as ``A_k = Ab_k + a_k`` with ``Ab_k`` the
velocity-product acceleration of :func:`.kernels.velocities` (what the body would have at
zero generalized accelerations), the Newton-Euler force is ``F_k = I_k a_k + p_k`` with the
bias ``p_k = I_k Ab_k + V_k x* I_k V_k`` (:func:`.kernels.body_forces` at ``A = Ab``), and
``a_k = a_parent + s_k theta_ddot_k``: the recursion of Table 7.1 then has no ``c_k`` term.

1. inward, ``k = n .. 1``: ``U = IA_k s``, ``D = s^T U``, ``u = tau_k - s^T pA_k``;
   ``IA_parent += IA_k - U U^T / D``, ``pA_parent += pA_k + U u / D``;
2. base: ``IA_0 a_0 = S0^-T tau_b - pA_0`` (6x6, symmetric positive definite), and
   ``nu_b_dot = S0^-1 a_0``;
3. outward: ``theta_ddot_k = (u - U^T a_parent) / D``, ``a_k = a_parent + s_k theta_ddot_k``.

The mass matrix of Eq. 14 never appears; the result equals ``M^-1 (tau - C)`` of
:func:`.entry.forward_dynamics_entry` to round-off. The closed chain (Eq. 14-16) still
needs ``M``'s factor for its constraint solve (:mod:`.closed_chain_kernels`).
"""

from __future__ import annotations

from .._jit import borrowing
from .factor import chol6_solve
from .kernels import body_forces, velocities
from .layout import MI_NB, V_BASE, parent


@borrowing
def _spatial_inertia(m, h, Ib, IA):
    """The 6x6 (linear first) of the spatial inertia ``(m, h, Ib)``:
    ``[[m E, -[h]x], [[h]x, Ib]]``."""
    hx, hy, hz = h[0], h[1], h[2]
    for i in range(3):
        for j in range(3):
            IA[i, j] = 0.0
            IA[i + 3, j + 3] = Ib[i, j]
        IA[i, i] = m
    IA[0, 3] = 0.0
    IA[0, 4] = hz
    IA[0, 5] = -hy
    IA[1, 3] = -hz
    IA[1, 4] = 0.0
    IA[1, 5] = hx
    IA[2, 3] = hy
    IA[2, 4] = -hx
    IA[2, 5] = 0.0
    for i in range(3):
        for j in range(3):
            IA[i + 3, j] = IA[j, i + 3]


@borrowing
def aba(mi, q, v, tau, vw, IA, U, Du, out):
    """``nu_dot`` of the open tree under generalized forces ``tau`` into ``out`` (nv).

    ``vw`` the views of :func:`.kernels.views`, filled by ``prepare`` for this ``q``; ``IA``
    (nb+1, 6, 6), ``U`` (nb+1, 6) and ``Du`` (2, nb+1) are scratch (articulated inertias,
    ``U`` and ``1/D``, ``u`` per joint). Returns False if the base's articulated inertia is
    not positive definite (a malformed model).
    """
    nb = mi[MI_NB]
    S, V, F, Ab, Im, Ih, Ib, sc = vw.S, vw.V, vw.F, vw.Ab, vw.Im, vw.Ih, vw.Ib, vw.sc
    velocities(mi, q, v, S, V, Ab)
    body_forces(mi, V, Ab, Im, Ih, Ib, F, sc)  # pA_k = I_k Ab_k + V_k x* I_k V_k
    for b in range(nb + 1):
        _spatial_inertia(Im[b], Ih[b], Ib[b], IA[b])
    Dinv, uu = Du[0], Du[1]
    for k in range(nb - 1, -1, -1):
        b = k + 1
        par = parent(mi, k)
        s = S[b]
        Ik = IA[b]
        Ub = U[b]
        d = 0.0
        u = tau[V_BASE + k]
        for i in range(6):
            acc = 0.0
            for j in range(6):
                acc += Ik[i, j] * s[j]
            Ub[i] = acc
            d += s[i] * acc
            u -= s[i] * F[b, i]
        di = 1.0 / d
        Dinv[b] = di
        uu[b] = u
        ud = u * di
        Ip = IA[par]
        for i in range(6):
            ui = Ub[i] * di
            for j in range(6):
                Ip[i, j] += Ik[i, j] - ui * Ub[j]
            F[par, i] += F[b, i] + Ub[i] * ud
    # base: IA_0 a_0 = S0^-T tau_b - pA_0, S0^-T [f; n_b] = [f; n_b + p_b x f]
    px, py, pz = q[0], q[1], q[2]
    fx, fy, fz = tau[0], tau[1], tau[2]
    a0 = sc[0:6].reshape((6, 1))
    a0[0, 0] = fx - F[0, 0]
    a0[1, 0] = fy - F[0, 1]
    a0[2, 0] = fz - F[0, 2]
    a0[3, 0] = tau[3] + py * fz - pz * fy - F[0, 3]
    a0[4, 0] = tau[4] + pz * fx - px * fz - F[0, 4]
    a0[5, 0] = tau[5] + px * fy - py * fx - F[0, 5]
    if not chol6_solve(IA[0], a0, 1):
        return False
    A = vw.A
    for i in range(6):
        A[0, i] = a0[i, 0]
    # nu_b_dot = S0^-1 a_0 = [a_lin - p_b x a_ang; a_ang]
    wx, wy, wz = a0[3, 0], a0[4, 0], a0[5, 0]
    out[0] = a0[0, 0] - (py * wz - pz * wy)
    out[1] = a0[1, 0] - (pz * wx - px * wz)
    out[2] = a0[2, 0] - (px * wy - py * wx)
    out[3] = wx
    out[4] = wy
    out[5] = wz
    for k in range(nb):
        b = k + 1
        par = parent(mi, k)
        Ub = U[b]
        acc = uu[b]
        for i in range(6):
            acc -= Ub[i] * A[par, i]
        qdd = acc * Dinv[b]
        out[V_BASE + k] = qdd
        for i in range(6):
            A[b, i] = A[par, i] + S[b, i] * qdd
    return True

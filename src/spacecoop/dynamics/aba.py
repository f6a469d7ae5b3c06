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

This is the per-call forward dynamics only (:func:`.percall.forward_dynamics`), so it is
written for that call's cost rather than built from the plant's kernels: it carves its own
scratch (the kernel frames and one record per body, :data:`.layout.AB_SIZE`, three
reshapes instead of the 25 views of :func:`.kernels.views`), computes joint axes,
velocities, world inertias and the bias forces in one outward pass straight into the
articulated inertias, and keeps those as packed lower triangles (21 of 36 entries updated
per body). It shares the plant's arithmetic through the inlined pieces of
:mod:`.kernels` (:func:`.kernels.fk`, ``world_inertia``, ``joint_axis``,
``velocity_step``, ``cross_force_add``), which the plant's kernels call unchanged.
"""

from __future__ import annotations

from .._jit import borrowing
from .factor import chol6_solve
from .kernels import (
    base_bias,
    base_motion,
    cross_force_add,
    fk,
    joint_axis,
    velocity_step,
    world_inertia,
)
from .layout import (
    AB_A,
    AB_AB,
    AB_BASE,
    AB_DINV,
    AB_IA,
    AB_PA,
    AB_S,
    AB_SIZE,
    AB_U,
    AB_UU,
    AB_V,
    MI_NB,
    TRI6,
    V_BASE,
    base_position,
    parent,
    tri,
)


@borrowing
def _sym_times(P, x, out):
    """``out = A x`` for the symmetric 6x6 ``A`` stored as its packed lower triangle ``P``
    (:func:`.layout.tri`). Written out: as two loops over the triangle, numba's code took
    2.5x as long."""
    x0, x1, x2, x3, x4, x5 = x[0], x[1], x[2], x[3], x[4], x[5]
    a00 = P[tri(0, 0)]
    a10, a11 = P[tri(1, 0)], P[tri(1, 1)]
    a20, a21, a22 = P[tri(2, 0)], P[tri(2, 1)], P[tri(2, 2)]
    a30, a31, a32, a33 = P[tri(3, 0)], P[tri(3, 1)], P[tri(3, 2)], P[tri(3, 3)]
    a40, a41, a42, a43, a44 = (
        P[tri(4, 0)], P[tri(4, 1)], P[tri(4, 2)], P[tri(4, 3)], P[tri(4, 4)]
    )  # fmt: skip
    a50, a51, a52, a53, a54, a55 = (
        P[tri(5, 0)], P[tri(5, 1)], P[tri(5, 2)], P[tri(5, 3)], P[tri(5, 4)], P[tri(5, 5)]
    )  # fmt: skip
    out[0] = a00 * x0 + a10 * x1 + a20 * x2 + a30 * x3 + a40 * x4 + a50 * x5
    out[1] = a10 * x0 + a11 * x1 + a21 * x2 + a31 * x3 + a41 * x4 + a51 * x5
    out[2] = a20 * x0 + a21 * x1 + a22 * x2 + a32 * x3 + a42 * x4 + a52 * x5
    out[3] = a30 * x0 + a31 * x1 + a32 * x2 + a33 * x3 + a43 * x4 + a53 * x5
    out[4] = a40 * x0 + a41 * x1 + a42 * x2 + a43 * x3 + a44 * x4 + a54 * x5
    out[5] = a50 * x0 + a51 * x1 + a52 * x2 + a53 * x3 + a54 * x4 + a55 * x5


@borrowing
def _first_pass(mf, mi, q, v, Rw, pw, W):
    """Outward: each body's joint axis, velocity, velocity-product acceleration ``Ab``, its
    spatial inertia as the initial articulated inertia ``IA`` (packed lower triangle) and
    the bias ``pA = I Ab + V x* (I V)``, in one pass over the bodies (the per-call FD needs
    none of the other views of :func:`.kernels.views`)."""
    for b in range(mi[MI_NB] + 1):
        R, p, w = Rw[b], pw[b], W[b]
        m, hx, hy, hz, i00, i11, i22, i01, i02, i12 = world_inertia(mf, b, R, p)
        V = w[AB_V : AB_V + 6]
        Ab = w[AB_AB : AB_AB + 6]
        if b == 0:
            base_motion(q, v, V)
            base_bias(v, Ab)
        else:
            s = w[AB_S : AB_S + 6]
            joint_axis(R, p, s)
            wp = W[parent(mi, b - 1)]
            velocity_step(wp[AB_V : AB_V + 6], wp[AB_AB : AB_AB + 6], s, v[V_BASE + b - 1], V, Ab)
        # I = [[m E, -[h]x], [[h]x, Ib]] (linear first), lower triangle
        P = w[AB_IA : AB_IA + TRI6]
        P[tri(0, 0)] = m
        P[tri(1, 0)] = 0.0
        P[tri(1, 1)] = m
        P[tri(2, 0)] = 0.0
        P[tri(2, 1)] = 0.0
        P[tri(2, 2)] = m
        P[tri(3, 0)] = 0.0
        P[tri(3, 1)] = -hz
        P[tri(3, 2)] = hy
        P[tri(3, 3)] = i00
        P[tri(4, 0)] = hz
        P[tri(4, 1)] = 0.0
        P[tri(4, 2)] = -hx
        P[tri(4, 3)] = i01
        P[tri(4, 4)] = i11
        P[tri(5, 0)] = -hy
        P[tri(5, 1)] = hx
        P[tri(5, 2)] = 0.0
        P[tri(5, 3)] = i02
        P[tri(5, 4)] = i12
        P[tri(5, 5)] = i22
        pA = w[AB_PA : AB_PA + 6]
        IV = w[AB_A : AB_A + 6]  # the acceleration slot is free until the outward pass
        _sym_times(P, Ab, pA)
        _sym_times(P, V, IV)
        cross_force_add(V, IV, pA)


@borrowing
def aba(mf, mi, q, v, tau, wa, out):
    """``nu_dot`` of the open tree under generalized forces ``tau`` into ``out`` (nv).

    ``wa`` is scratch of :func:`.layout.aba_size`: the kernel frames of :func:`.kernels.fk`,
    one record per body (:data:`.layout.AB_SIZE`: axis, velocity, ``Ab``, ``pA``,
    acceleration, ``IA`` as a packed lower triangle, ``U``, ``1/D``, ``u``) and the base's
    6x6 solve. Articulated inertias are symmetric: only their lower triangles (21 of 36
    entries) are updated. Returns False if the base's articulated inertia is not positive
    definite (a malformed model).
    """
    n1 = mi[MI_NB] + 1
    o = 12 * n1
    Rw = wa[: 9 * n1].reshape((n1, 3, 3))
    pw = wa[9 * n1 : o].reshape((n1, 3))
    W = wa[o : o + AB_SIZE * n1].reshape((n1, AB_SIZE))
    X = wa[o + AB_SIZE * n1 : o + AB_SIZE * n1 + AB_BASE].reshape((6, 7))
    fk(mf, mi, q, Rw, pw)
    _first_pass(mf, mi, q, v, Rw, pw, W)
    for k in range(n1 - 2, -1, -1):
        w = W[k + 1]
        s = w[AB_S : AB_S + 6]
        P = w[AB_IA : AB_IA + TRI6]
        Ub = w[AB_U : AB_U + 6]
        pA = w[AB_PA : AB_PA + 6]
        _sym_times(P, s, Ub)
        d = 0.0
        u = tau[V_BASE + k]
        for i in range(6):
            d += s[i] * Ub[i]
            u -= s[i] * pA[i]
        di = 1.0 / d
        w[AB_DINV] = di
        w[AB_UU] = u
        ud = u * di
        wp = W[parent(mi, k)]
        Pp = wp[AB_IA : AB_IA + TRI6]
        pAp = wp[AB_PA : AB_PA + 6]
        e = 0  # = tri(i, j): the triangle is stored row by row
        for i in range(6):
            ui = Ub[i] * di
            for j in range(i + 1):
                Pp[e] += P[e] - ui * Ub[j]
                e += 1
            pAp[i] += pA[i] + Ub[i] * ud
    # base: IA_0 a_0 = S0^-T tau_b - pA_0, S0^-T [f; n_b] = [f; n_b + p_b x f]
    w0 = W[0]
    A0 = X[:, 0:6]
    a0 = X[:, 6:7]
    for i in range(6):
        for j in range(i + 1):
            A0[i, j] = w0[AB_IA + tri(i, j)]  # chol6_solve reads the lower triangle only
    F0 = w0[AB_PA : AB_PA + 6]
    px, py, pz = base_position(q)
    fx, fy, fz = tau[0], tau[1], tau[2]
    a0[0, 0] = fx - F0[0]
    a0[1, 0] = fy - F0[1]
    a0[2, 0] = fz - F0[2]
    a0[3, 0] = tau[3] + py * fz - pz * fy - F0[3]
    a0[4, 0] = tau[4] + pz * fx - px * fz - F0[4]
    a0[5, 0] = tau[5] + px * fy - py * fx - F0[5]
    if not chol6_solve(A0, a0, 1):
        return False
    for i in range(6):
        w0[AB_A + i] = a0[i, 0]
    # nu_b_dot = S0^-1 a_0 = [a_lin - p_b x a_ang; a_ang]
    wx, wy, wz = a0[3, 0], a0[4, 0], a0[5, 0]
    out[0] = a0[0, 0] - (py * wz - pz * wy)
    out[1] = a0[1, 0] - (pz * wx - px * wz)
    out[2] = a0[2, 0] - (px * wy - py * wx)
    out[3] = wx
    out[4] = wy
    out[5] = wz
    for k in range(n1 - 1):
        w = W[k + 1]
        Ap = W[parent(mi, k)][AB_A : AB_A + 6]
        Ub = w[AB_U : AB_U + 6]
        acc = w[AB_UU]
        for i in range(6):
            acc -= Ub[i] * Ap[i]
        qdd = acc * w[AB_DINV]
        out[V_BASE + k] = qdd
        for i in range(6):
            w[AB_A + i] = Ap[i] + w[AB_S + i] * qdd
    return True

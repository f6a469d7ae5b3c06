"""Compiled entry points: one call from Python per quantity, everything else inside numba.

Each entry takes the packed model ``(mf, mi)``, the state, preallocated outputs and the
scratch array ``ws``; it returns nothing or a success flag. Mass matrix, bias, inverse and
forward dynamics and the GJM are called through the per-call API (:mod:`.percall`, which the
typed wrappers of :mod:`.tree` and :mod:`.kinematics` run too); what stays here is the
kinematics and momentum entries, the shared pieces (``prepare_views``, ``tree_terms``,
``gjm_into``) and the CRBA + L^T L forward dynamics, kept as the cross-check of the ABA.
"""

from __future__ import annotations

from .._jit import borrowing, kernel
from .factor import chol6_solve, ltl, ltl_solve
from .kernels import (
    axes_and_inertias,
    base_columns,
    body_forces,
    composite_inertias,
    crba,
    ee_origin,
    fk,
    inertia_times,
    project_forces,
    velocities,
    views,
)
from .layout import MI_NA, MI_NB, arm_end, arm_first, base_position


@borrowing
def prepare_views(mf, mi, q, kdata):
    """Forward kinematics, joint axes and world inertias into the views ``kdata``."""
    Rw, pw, S, Im, Ih, Ib = kdata.Rw, kdata.pw, kdata.S, kdata.Im, kdata.Ih, kdata.Ib
    fk(mf, mi, q, Rw, pw)
    axes_and_inertias(mf, mi, Rw, pw, S, Im, Ih, Ib)


@kernel
def prepare(mf, mi, q, ws):
    """Carve the views out of ``ws`` and fill them as :func:`prepare_views`; return them."""
    kdata = views(mi[MI_NB], mi[MI_NA], ws)
    prepare_views(mf, mi, q, kdata)
    return kdata


@borrowing
def tree_terms(mf, mi, q, v, kdata):
    """Mass matrix (in kdata's M, factorised in place as L^T L) and bias (in kdata's bias).

    Returns False if the mass matrix is not positive definite.
    """
    S, V, F, Ab, Im, Ih, Ib = kdata.S, kdata.V, kdata.F, kdata.Ab, kdata.Im, kdata.Ih, kdata.Ib
    Cm, Ch, Cb, M, bias, sc = kdata.Cm, kdata.Ch, kdata.Cb, kdata.M, kdata.bias, kdata.sc
    velocities(mi, q, v, S, V, Ab)
    body_forces(mi, V, Ab, Im, Ih, Ib, F, sc)
    project_forces(mi, q, S, F, bias)
    composite_inertias(mi, Im, Ih, Ib, Cm, Ch, Cb)
    crba(mi, q, S, Cm, Ch, Cb, M, sc)
    return ltl(mi, M)


@kernel
def forward_dynamics_entry(mf, mi, q, v, tau, out, ws):
    """Accelerations of the open tree under generalized forces ``tau`` by the mass matrix
    (CRBA + sparse L^T L solve): the route the closed chain builds on, kept beside
    :func:`aba_entry` as its cross-check (``tests/test_percall.py``)."""
    kdata = prepare(mf, mi, q, ws)
    if not tree_terms(mf, mi, q, v, kdata):
        return False
    M, bias = kdata.M, kdata.bias
    for i in range(out.shape[0]):
        out[i] = tau[i] - bias[i]
    ltl_solve(mi, M, out)
    return True


@kernel
def momentum_entry(mf, mi, q, v, out, ws):
    """Total linear and angular momentum about the inertial origin, ``sum_k I_k V_k``."""
    kdata = prepare(mf, mi, q, ws)
    S, V, Ab, Im, Ih, Ib, sc = kdata.S, kdata.V, kdata.Ab, kdata.Im, kdata.Ih, kdata.Ib, kdata.sc
    velocities(mi, q, v, S, V, Ab)
    tmp = sc[0:6]
    for i in range(6):
        out[i] = 0.0
    for b in range(mi[MI_NB] + 1):
        inertia_times(Im[b], Ih[b], Ib[b], V[b], tmp)
        for i in range(6):
            out[i] += tmp[i]


@borrowing
def momentum_matrices_into(mi, q, kdata, H1, H2):
    """``H1`` (6x6) and ``H2`` (6xn) of Eq. 1-7: momentum about O = H1 nu_b + H2 qd."""
    S, Im, Ih, Ib, Cm, Ch, Cb, sc = (
        kdata.S,
        kdata.Im,
        kdata.Ih,
        kdata.Ib,
        kdata.Cm,
        kdata.Ch,
        kdata.Cb,
        kdata.sc,
    )
    composite_inertias(mi, Im, Ih, Ib, Cm, Ch, Cb)
    base_columns(q, Cm[0], Ch[0], Cb[0], H1, sc)
    col = sc[12:18]
    for k in range(mi[MI_NB]):
        inertia_times(Cm[k + 1], Ch[k + 1], Cb[k + 1], S[k + 1], col)
        for i in range(6):
            H2[i, k] = col[i]


@borrowing
def gjm_into(mf, mi, q, kdata, H1, H2, Jbm, Jg):
    """Base Jacobian ``J_bm = -H1^-1 H2`` and GJM ``J_g = J_m + J_o J_bm`` (Eq. 8-9).

    ``H1`` is destroyed. ``Jg`` stacks one 6-row block per arm: the end-effector twist
    ``[v_e; w_e]`` (velocity of the end-effector origin, inertial frame).
    Returns False if H1 is singular.
    """
    nb = mi[MI_NB]
    na = mi[MI_NA]
    Rw, pw, S, Cm, Ch, Cb = kdata.Rw, kdata.pw, kdata.S, kdata.Cm, kdata.Ch, kdata.Cb
    momentum_matrices_into(mi, q, kdata, H1, H2)
    # H1 = C0 S0, so H1^-1 = S0^-1 C0^-1 with S0^-1 = [[E, -[p_b]x], [0, E]]
    for i in range(6):
        for k in range(nb):
            Jbm[i, k] = -H2[i, k]
    A = kdata.sc[18:54].reshape((6, 6))
    for i in range(6):
        for j in range(6):
            A[i, j] = 0.0
    # rebuild C0 as a 6x6 (linear-first) to factorise it
    m, h, Ib0 = Cm[0], Ch[0], Cb[0]
    A[0, 0] = m
    A[1, 1] = m
    A[2, 2] = m
    # top-right: -[h]x ; bottom-left: [h]x
    A[0, 4] = h[2]
    A[0, 5] = -h[1]
    A[1, 3] = -h[2]
    A[1, 5] = h[0]
    A[2, 3] = h[1]
    A[2, 4] = -h[0]
    for i in range(3):
        for j in range(3):
            A[i + 3, j] = A[j, i + 3]
            A[i + 3, j + 3] = Ib0[i, j]
    if not chol6_solve(A, Jbm, nb):
        return False
    px, py, pz = base_position(q)
    for k in range(nb):
        wx, wy, wz = Jbm[3, k], Jbm[4, k], Jbm[5, k]
        Jbm[0, k] -= py * wz - pz * wy
        Jbm[1, k] -= pz * wx - px * wz
        Jbm[2, k] -= px * wy - py * wx
    pe = kdata.sc[54:57]
    for a in range(na):
        last = arm_end(mi, a)  # first link of the next arm = last link (0-based) + 1
        ee_origin(mf, mi, Rw, pw, a, pe)
        ex, ey, ez = pe[0], pe[1], pe[2]
        rx, ry, rz = ex - px, ey - py, ez - pz
        first = arm_first(mi, a)
        r0 = 6 * a
        for k in range(nb):
            wx, wy, wz = Jbm[3, k], Jbm[4, k], Jbm[5, k]
            # J_o J_bm: [v_b + w x (p_e - p_b); w]
            jx = Jbm[0, k] + wy * rz - wz * ry
            jy = Jbm[1, k] + wz * rx - wx * rz
            jz = Jbm[2, k] + wx * ry - wy * rx
            if first <= k < last:
                s = S[k + 1]
                # J_m column: velocity at p_e of the joint twist: [s_v + s_w x p_e; s_w]
                jx += s[0] + s[4] * ez - s[5] * ey
                jy += s[1] + s[5] * ex - s[3] * ez
                jz += s[2] + s[3] * ey - s[4] * ex
                wx += s[3]
                wy += s[4]
                wz += s[5]
            Jg[r0, k] = jx
            Jg[r0 + 1, k] = jy
            Jg[r0 + 2, k] = jz
            Jg[r0 + 3, k] = wx
            Jg[r0 + 4, k] = wy
            Jg[r0 + 5, k] = wz
    return True


@kernel
def kinematics_entry(mf, mi, q, Rw_out, pw_out, S_out, ws):
    """Kernel-frame poses and joint axes (world, at O) for the typed kinematics layer."""
    kdata = prepare(mf, mi, q, ws)
    Rw, pw, S = kdata.Rw, kdata.pw, kdata.S
    Rw_out[:] = Rw
    pw_out[:] = pw
    S_out[:] = S

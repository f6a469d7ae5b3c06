"""Compiled closed-chain dynamics: the target held rigidly by every end effector.

Formulation (paper Eq. 10-16, solved exactly rather than through the reduced Eq. 20-21):
the target is merged into arm 1's last body (:mod:`.compiled`), and the grasp of every other
arm a closes a 6-D loop: the spatial velocity of arm a's last body equals that of arm 1's
last body, ``J_c nu = V_a - V_1 = 0``. In inertial-origin coordinates the base columns of
``J_c`` cancel, so ``J_c`` holds only the two arms' joint axes. The constrained accelerations
solve the KKT system by the Schur complement

    M nu_dot = tau - C + J_c^T lam,   J_c nu_dot = gamma,
    (J_c M^-1 J_c^T) lam = gamma - J_c M^-1 (tau - C),

with ``M = L^T L`` from the tree factorisation. Constraint drift is stabilised by Baumgarte's
method: ``gamma = -Jdot_c nu - 2 alpha (J_c nu) - beta^2 e`` with ``e`` the 6-D grasp pose
error (first order, at the inertial origin). ``lam`` (per loop, a force at O) acts with +
on arm a's chain and - on arm 1's (the target's) chain, so the wrench end effector a applies
to the target is ``-lam_a``; arm 1's follows from the target's Newton-Euler equation.
"""

from __future__ import annotations

import math

from .._jit import borrowing
from .dense import cholesky_solve
from .entry import tree_terms
from .factor import ltl_solve
from .kernels import accelerations, ee_origin, inertia_times, target_origin
from .layout import (
    B_COM,
    B_ICOM,
    B_MASS,
    C_P,
    C_R,
    CLF_SIZE,
    MI_NA,
    MI_NB,
    MI_TARGET,
    T_RG,
    V_BASE,
    arm_end,
    arm_first,
    m3,
    nv_of,
    target_offset,
    v3,
)
from .rotations import rotation_error


@borrowing
def grasp_error(mi, Rw, pw, clf, a, e):
    """6-D pose error of loop ``a`` (arm index >= 1) at the inertial origin, into ``e[:6]``
    (``e`` has 15 entries: 6:15 hold the desired attitude as scratch).

    ``clf[12 a : 12 a + 12]`` is arm a's last kernel frame in arm 1's last kernel frame at
    the grasp (rotation row-major, then translation). Returns the position error norm [m].
    """
    l0 = arm_end(mi, 0)
    la = arm_end(mi, a)
    o = CLF_SIZE * a
    # desired pose of arm a's last frame: R_d = R_0 C_R, p_d = p_0 + R_0 C_p
    ex = pw[la, 0] - pw[l0, 0]
    ey = pw[la, 1] - pw[l0, 1]
    ez = pw[la, 2] - pw[l0, 2]
    for j in range(3):
        ex -= Rw[l0, 0, j] * clf[v3(o + C_P, j)]
        ey -= Rw[l0, 1, j] * clf[v3(o + C_P, j)]
        ez -= Rw[l0, 2, j] * clf[v3(o + C_P, j)]
    Rd = e[6:15].reshape((3, 3))
    for j in range(3):
        for c in range(3):
            rd = Rw[l0, j, 0] * clf[m3(o + C_R, 0, c)] + Rw[l0, j, 1] * clf[m3(o + C_R, 1, c)]
            rd += Rw[l0, j, 2] * clf[m3(o + C_R, 2, c)]
            Rd[j, c] = rd
    # rotation error R_a R_d^T, small-angle vee of its skew part
    phx, phy, phz = rotation_error(Rw[la], Rd)
    px, py, pz = pw[la, 0], pw[la, 1], pw[la, 2]
    # point error at p_a -> spatial vector at O: [dp + p_a x dphi; dphi]
    e[0] = ex + py * phz - pz * phy
    e[1] = ey + pz * phx - px * phz
    e[2] = ez + px * phy - py * phx
    e[3] = phx
    e[4] = phy
    e[5] = phz
    return math.sqrt(ex * ex + ey * ey + ez * ez)


@borrowing
def _store6(zi, y, i, b, d, acc):
    """Scale the six accumulated columns (and, in the first block, ``y``) by ``d`` and store
    them in row ``i`` (the last step of one row of the L^-T multi-solve).

    Deliberately unrolled over the six columns of a loop (``acc`` = the six accumulators and
    y's), as :func:`_dot6`: the accumulators stay in registers."""
    a0, a1, a2, a3, a4, a5, ay = acc
    zi[b] = a0 * d
    zi[b + 1] = a1 * d
    zi[b + 2] = a2 * d
    zi[b + 3] = a3 * d
    zi[b + 4] = a4 * d
    zi[b + 5] = a5 * d
    if b == 0:
        y[i] = ay * d


@borrowing
def _dot6(L, Z, y, i, b, k0, k1, acc):
    """Accumulators ``acc`` (six columns, then y's) minus ``sum_{k0 <= k < k1} L[k, i]
    (Z[k, b:b+6], y[k])``; deliberately unrolled over the six columns (registers)."""
    a0, a1, a2, a3, a4, a5, ay = acc
    for k in range(max(k0, 0), k1):
        lki = L[k, i]
        zk = Z[k]
        a0 -= lki * zk[b]
        a1 -= lki * zk[b + 1]
        a2 -= lki * zk[b + 2]
        a3 -= lki * zk[b + 3]
        a4 -= lki * zk[b + 4]
        a5 -= lki * zk[b + 5]
        ay -= lki * y[k]
    return a0, a1, a2, a3, a4, a5, ay


@borrowing
def _upper_solve_multi(mi, L, rinv, y, Z):
    """``L^T X = X`` in place for the column ``y`` and the columns of ``Z`` (nv x nc).

    ``rinv`` holds ``1 / L[i, i]``. Dot-product form: ``x_i`` is its right-hand side minus
    the contributions of its descendants (later coordinates of its arm; for a base
    coordinate, every arm coordinate and the later base ones), accumulated in registers
    for a block of six columns (one loop) and ``y``. The arms' chains are independent.
    """
    b = 0
    na = mi[MI_NA]
    nc = Z.shape[1]
    for b in range(0, nc, 6):
        b = max(b, 0)
        for arm in range(na):
            c = max(6 + arm_first(mi, arm), 0)
            e = max(6 + arm_end(mi, arm), c)
            for i in range(e - 1, c - 1, -1):
                zi = Z[i]
                acc = _dot6(
                    L, Z, y, i, b, i + 1, e,
                    (zi[b], zi[b + 1], zi[b + 2], zi[b + 3], zi[b + 4], zi[b + 5], y[i]),
                )  # fmt: skip
                _store6(zi, y, i, b, rinv[i], acc)
        for i in range(5, -1, -1):
            zi = Z[i]
            acc = _dot6(
                L, Z, y, i, b, i + 1, 6,
                (zi[b], zi[b + 1], zi[b + 2], zi[b + 3], zi[b + 4], zi[b + 5], y[i]),
            )  # fmt: skip
            for arm in range(na):
                acc = _dot6(L, Z, y, i, b, 6 + arm_first(mi, arm), 6 + arm_end(mi, arm), acc)
            _store6(zi, y, i, b, rinv[i], acc)


@borrowing
def _lower_solve(mi, L, rinv, x):
    """``L x = x`` in place with ``rinv = 1 / diag(L)`` (base chain first, then each arm)."""
    for i in range(6):
        acc = x[i]
        for j in range(i):
            acc -= L[i, j] * x[j]
        x[i] = acc * rinv[i]
    for arm in range(mi[MI_NA]):
        c = 6 + arm_first(mi, arm)
        for i in range(c, 6 + arm_end(mi, arm)):
            acc = x[i]
            for j in range(6):
                acc -= L[i, j] * x[j]
            for j in range(c, i):
                acc -= L[i, j] * x[j]
            x[i] = acc * rinv[i]


@borrowing
def constrained_dynamics(model, q, v, tau, alpha, beta, kdata, out, lam):
    """Closed-chain accelerations ``out`` (nv) and loop forces ``lam`` (6 (m-1)), Eq. 14-16.

    ``model`` is the :class:`.layout.PackedModel` ``(mf, mi, clf)``.

    ``kdata`` are the views of :func:`.kernels.views`, already filled by ``prepare`` for this
    ``q``. Returns 0 on success, 1 if the mass matrix is not positive definite, 2 if the
    constraint Jacobian is singular (the Schur complement is not positive definite).
    ``nu_dot`` is also left in kdata's ``nu_dot``; kdata's ``Jc`` and ``Y`` are scratch.
    """
    mf, mi, clf = model
    nb = mi[MI_NB]
    na = mi[MI_NA]
    nv = nv_of(nb)
    Rw, pw, S, V, Ab = kdata.Rw, kdata.pw, kdata.S, kdata.V, kdata.Ab
    M, nu_dot = kdata.M, kdata.nu_dot
    Jc, Y, Sc, lam_rhs = kdata.Jc, kdata.Y, kdata.Sc, kdata.lam_rhs
    sc = kdata.sc
    if not tree_terms(mf, mi, q, v, kdata):
        return 1
    bias = kdata.bias
    if na < 2:
        for i in range(nv):
            out[i] = tau[i] - bias[i]
        ltl_solve(mi, M, out)
        for i in range(nv):
            nu_dot[i] = out[i]
        return 0
    # With M = L^T L and y = L^-T (tau - C), Z = L^-T J_c^T (nv x nc):
    #   J_c M^-1 J_c^T = Z^T Z,  J_c M^-1 (tau - C) = Z^T y,  nu_dot = L^-1 (y + Z lam).
    # J_c^T's rows are the joint axes (base rows 0): +S on arm a's chain, -S on arm 1's.
    rinv = Y[0]
    for i in range(nv):
        rinv[i] = 1.0 / M[i, i]
    y = nu_dot
    for i in range(nv):
        y[i] = tau[i] - bias[i]
    nc = 6 * (na - 1)
    Z = Jc.reshape((nv, nc))  # Z[k, r]: the constraint columns, row k contiguous
    for k in range(nv):
        for r in range(nc):
            Z[k, r] = 0.0
    first0 = arm_first(mi, 0)
    l0 = arm_end(mi, 0)
    e = sc[0:15]
    for a in range(1, na):
        r0 = 6 * (a - 1)
        la = arm_end(mi, a)
        firsta = arm_first(mi, a)
        for k in range(firsta, la):
            for r in range(6):
                Z[V_BASE + k, r0 + r] = S[k + 1, r]
        for k in range(first0, l0):
            for r in range(6):
                Z[V_BASE + k, r0 + r] = -S[k + 1, r]
        grasp_error(mi, Rw, pw, clf, a, e)
        for r in range(6):
            vrel = V[la, r] - V[l0, r]
            lam_rhs[r0 + r] = -(Ab[la, r] - Ab[l0, r]) - 2.0 * alpha * vrel - beta * beta * e[r]
    _upper_solve_multi(mi, M, rinv, y, Z)
    for r in range(nc):
        for c in range(r + 1):
            Sc[r, c] = 0.0
    for k in range(nv):
        zk = Z[k]
        yk = y[k]
        for r in range(nc):
            zr = zk[r]
            lam_rhs[r] -= zr * yk
            for c in range(r + 1):
                Sc[r, c] += zr * zk[c]
    for r in range(nc):
        for c in range(r):
            Sc[c, r] = Sc[r, c]
    if not cholesky_solve(Sc, lam_rhs):
        return 2
    for r in range(nc):
        lam[r] = lam_rhs[r]
    for k in range(nv):
        zk = Z[k]
        acc = y[k]
        for r in range(nc):
            acc += zk[r] * lam_rhs[r]
        y[k] = acc
    _lower_solve(mi, M, rinv, y)
    for i in range(nv):
        out[i] = y[i]
    return 0


@borrowing
def target_rotation(mf, mi, Rw, Rt):
    """Target attitude ``R_t = R_l0 R_g`` (arm 1's last kernel frame times the grasp)."""
    nb = mi[MI_NB]
    l0 = arm_end(mi, 0)
    ot = target_offset(nb, mi[MI_NA])
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                acc += Rw[l0, i, k] * mf[m3(ot + T_RG, k, j)]
            Rt[i, j] = acc


@borrowing
def ee_origins(mf, mi, Rw, pw, pe):
    """End-effector origins ``pe`` (m, 3), inertial frame, from the kernel frames ``Rw``,
    ``pw`` of the forward kinematics (:func:`.kernels.ee_origin` of every arm)."""
    for arm in range(mi[MI_NA]):
        ee_origin(mf, mi, Rw, pw, arm, pe[arm])


@borrowing
def grasp_wrenches(mf, mi, q, a, lam, kdata, W, pe, pt, Vt):
    """Wrench each end effector applies to the target, about its origin, inertial frame.

    Call right after :func:`constrained_dynamics` (same ``kdata``) with its ``a`` and ``lam``.
    Fills ``W`` (m, 6) [force; moment about the EE origin], ``pe`` (m, 3) the EE origins,
    ``pt`` (3) the target origin and ``Vt`` (6) the target twist [v of its origin; w].
    """
    nb = mi[MI_NB]
    na = mi[MI_NA]
    Rw, pw, S, V, A, Ab, sc = kdata.Rw, kdata.pw, kdata.S, kdata.V, kdata.A, kdata.Ab, kdata.sc
    accelerations(mi, q, a, S, Ab, A)
    l0 = arm_end(mi, 0)
    ee_origins(mf, mi, Rw, pw, pe)
    # target Newton-Euler at O: sum of EE wrenches = I_t A_t + V_t x* (I_t V_t)
    ot = target_offset(nb, na)
    mt = mf[ot + B_MASS]
    for i in range(6):
        W[0, i] = 0.0
    target_origin(mf, mi, Rw, pw, pt)
    for i in range(3):
        Vt[i] = V[l0, i]
        Vt[3 + i] = V[l0, 3 + i]
    wx, wy, wz = V[l0, 3], V[l0, 4], V[l0, 5]
    Vt[0] += wy * pt[2] - wz * pt[1]
    Vt[1] += wz * pt[0] - wx * pt[2]
    Vt[2] += wx * pt[1] - wy * pt[0]
    if mi[MI_TARGET] == 1 and mt > 0.0:
        h = sc[6:9]
        Ibt = sc[9:18].reshape((3, 3))
        Rt = sc[18:27].reshape((3, 3))
        # CoM c = p_t + R_t com
        target_rotation(mf, mi, Rw, Rt)
        oc = ot + B_COM
        cx = pt[0] + Rt[0, 0] * mf[v3(oc, 0)] + Rt[0, 1] * mf[v3(oc, 1)] + Rt[0, 2] * mf[v3(oc, 2)]
        cy = pt[1] + Rt[1, 0] * mf[v3(oc, 0)] + Rt[1, 1] * mf[v3(oc, 1)] + Rt[1, 2] * mf[v3(oc, 2)]
        cz = pt[2] + Rt[2, 0] * mf[v3(oc, 0)] + Rt[2, 1] * mf[v3(oc, 1)] + Rt[2, 2] * mf[v3(oc, 2)]
        c = (cx, cy, cz)
        cc = cx * cx + cy * cy + cz * cz
        h[0] = mt * cx
        h[1] = mt * cy
        h[2] = mt * cz
        for i in range(3):
            for j in range(3):
                acc = 0.0
                for k in range(3):
                    for m in range(3):
                        acc += Rt[i, k] * mf[m3(ot + B_ICOM, k, m)] * Rt[j, m]
                acc -= mt * c[i] * c[j]
                if i == j:
                    acc += mt * cc
                Ibt[i, j] = acc
        f1 = sc[27:33]
        f2 = sc[33:39]
        inertia_times(mt, h, Ibt, V[l0], f1)
        inertia_times(mt, h, Ibt, A[l0], f2)
        vx, vy, vz = V[l0, 0], V[l0, 1], V[l0, 2]
        W[0, 0] = f2[0] + wy * f1[2] - wz * f1[1]
        W[0, 1] = f2[1] + wz * f1[0] - wx * f1[2]
        W[0, 2] = f2[2] + wx * f1[1] - wy * f1[0]
        W[0, 3] = f2[3] + wy * f1[5] - wz * f1[4] + vy * f1[2] - vz * f1[1]
        W[0, 4] = f2[4] + wz * f1[3] - wx * f1[5] + vz * f1[0] - vx * f1[2]
        W[0, 5] = f2[5] + wx * f1[4] - wy * f1[3] + vx * f1[1] - vy * f1[0]
    for arm in range(1, na):
        r0 = 6 * (arm - 1)
        for i in range(6):
            W[arm, i] = -lam[r0 + i]
            W[0, i] += lam[r0 + i]
    # moments about O -> about each EE origin: n_e = n_O - p_e x f
    for arm in range(na):
        fx, fy, fz = W[arm, 0], W[arm, 1], W[arm, 2]
        px, py, pz = pe[arm, 0], pe[arm, 1], pe[arm, 2]
        W[arm, 3] -= py * fz - pz * fy
        W[arm, 4] -= pz * fx - px * fz
        W[arm, 5] -= px * fy - py * fx


@borrowing
def internal_force(W, pe, pt, out):
    """Internal component of the stacked EE wrenches, Eq. 17-19, into ``out`` (m, 6).

    With ``Xi = blockdiag(Theta)``, ``Theta = [[0, E], [E, 0]]``, every block satisfies
    ``J_a^T Theta J_a = Theta``, so ``J_te^T Xi J_te = m Theta`` and the external part is
    the equal share ``f_E,a = [F_t / m; (N_t - r_a x F_t) / m]`` of the net wrench
    ``(F_t, N_t)`` about the target origin (``r_a = p_a - p_t``); ``f_I = f - f_E``.
    """
    na = W.shape[0]
    Fx = Fy = Fz = Nx = Ny = Nz = 0.0
    for a in range(na):
        rx, ry, rz = pe[a, 0] - pt[0], pe[a, 1] - pt[1], pe[a, 2] - pt[2]
        fx, fy, fz = W[a, 0], W[a, 1], W[a, 2]
        Fx += fx
        Fy += fy
        Fz += fz
        Nx += W[a, 3] + ry * fz - rz * fy
        Ny += W[a, 4] + rz * fx - rx * fz
        Nz += W[a, 5] + rx * fy - ry * fx
    inv = 1.0 / na
    # Eq. 17: f_E = J_te^{T+} J_te^T f (the equal share of the net wrench); Eq. 18: f_I = f - f_E
    for a in range(na):
        rx, ry, rz = pe[a, 0] - pt[0], pe[a, 1] - pt[1], pe[a, 2] - pt[2]
        out[a, 0] = W[a, 0] - Fx * inv
        out[a, 1] = W[a, 1] - Fy * inv
        out[a, 2] = W[a, 2] - Fz * inv
        out[a, 3] = W[a, 3] - (Nx - (ry * Fz - rz * Fy)) * inv
        out[a, 4] = W[a, 4] - (Ny - (rz * Fx - rx * Fz)) * inv
        out[a, 5] = W[a, 5] - (Nz - (rx * Fy - ry * Fx)) * inv

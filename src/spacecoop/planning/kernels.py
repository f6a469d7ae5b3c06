"""Compiled joint-reference planner: GJM resolved rates with closed-loop correction.

The joint rates solve ``J_g theta_dot = J_te V_t,d + K e`` (Eq. 8-9 stacked for all arms),
where ``e`` stacks each end effector's pose error with respect to the pose the grasp
prescribes on the desired target pose; the base moves with ``nu_b = J_bm theta_dot``
(zero momentum). Configuration and base pose are integrated together by RK4.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import kernel
from ..dynamics.entry import gjm_into, prepare_views
from ..dynamics.kernels import configuration_rate, views
from .trajectories import FRAME_BASE, base_held_jacobian, desired_pose

OK, SINGULAR, NOT_FINITE = 0, 1, 2


@kernel
def rates(mf, mi, q, t, hp, p0, R0, G, clik, vw, H1, H2, Jbm, Jg, rhs, qd, vb, err):
    """Joint rates ``qd`` and base twist ``vb`` of the reference at configuration ``q``.

    ``hp`` the packed trajectory (:mod:`.trajectories`); ``p0``/``R0`` the target's start pose;
    ``G`` (m, 4, 4) the target frame in each end-effector frame; ``clik`` the correction gain
    [1/s]. In the base frame the rows of ``J_g`` become the base-held ``J_m`` (the reference
    is relative to the base).
    """
    nb = mi[0]
    na = mi[1]
    prepare_views(mf, mi, q, vw)
    if not gjm_into(mf, mi, q, vw, H1, H2, Jbm, Jg):
        return SINGULAR
    Rw, pw = vw[0], vw[1]
    pd = np.empty(3)
    Rtd = np.empty((3, 3))
    vd = np.empty(3)
    wd = np.empty(3)
    desired_pose(hp, t, q, p0, R0, pd, Rtd, vd, wd)
    Re = np.empty((3, 3))
    Rd = np.empty((3, 3))
    pe = np.empty(3)
    ped = np.empty(3)
    err[0] = 0.0
    for a in range(na):
        last = mi[5 + nb + a]
        o = 13 + 37 * nb + 12 * a
        for i in range(3):
            for j in range(3):
                acc = 0.0
                for k in range(3):
                    acc += Rw[last, i, k] * mf[o + 3 * k + j]
                Re[i, j] = acc
            acc = pw[last, i]
            for k in range(3):
                acc += Rw[last, i, k] * mf[o + 9 + k]
            pe[i] = acc
        if int(hp[1]) == FRAME_BASE:
            base_held_jacobian(Jg, Jbm, 6 * a, pe, q)
        # desired EE pose: T_t,d G^-1
        for i in range(3):
            for j in range(3):
                acc = 0.0
                for k in range(3):
                    acc += Rtd[i, k] * G[a, j, k]  # R_t,d R_G^T
                Rd[i, j] = acc
        for i in range(3):
            acc = pd[i]
            for j in range(3):
                # -R_d R_G^T ... : p_e,d = p_d - (R0 R_G^T) p_G
                acc -= Rd[i, j] * G[a, j, 3]
            ped[i] = acc
        # rotation error: vee of the skew part of R_d R_e^T
        e01 = e02 = e10 = e12 = e20 = e21 = 0.0
        for i in range(3):
            for j in range(3):
                if i == j:
                    continue
                acc = 0.0
                for k in range(3):
                    acc += Rd[i, k] * Re[j, k]
                if i == 0 and j == 1:
                    e01 = acc
                elif i == 0 and j == 2:
                    e02 = acc
                elif i == 1 and j == 0:
                    e10 = acc
                elif i == 1 and j == 2:
                    e12 = acc
                elif i == 2 and j == 0:
                    e20 = acc
                else:
                    e21 = acc
        r0 = 6 * a
        ex, ey, ez = ped[0] - pe[0], ped[1] - pe[1], ped[2] - pe[2]
        err[0] = max(err[0], math.sqrt(ex * ex + ey * ey + ez * ez))
        # feedforward EE twist v_e = v_t,d + w_t,d x (p_e,d - p_t,d), w_e = w_t,d
        lx, ly, lz = ped[0] - pd[0], ped[1] - pd[1], ped[2] - pd[2]
        rhs[r0] = vd[0] + (wd[1] * lz - wd[2] * ly) + clik * (ped[0] - pe[0])
        rhs[r0 + 1] = vd[1] + (wd[2] * lx - wd[0] * lz) + clik * (ped[1] - pe[1])
        rhs[r0 + 2] = vd[2] + (wd[0] * ly - wd[1] * lx) + clik * (ped[2] - pe[2])
        rhs[r0 + 3] = wd[0] + clik * 0.5 * (e21 - e12)
        rhs[r0 + 4] = wd[1] + clik * 0.5 * (e02 - e20)
        rhs[r0 + 5] = wd[2] + clik * 0.5 * (e10 - e01)
    sol = np.linalg.lstsq(Jg, rhs)[0] if Jg.shape[0] != Jg.shape[1] else np.linalg.solve(Jg, rhs)
    for j in range(nb):
        if not math.isfinite(sol[j]):
            return NOT_FINITE
        qd[j] = sol[j]
    for i in range(6):
        acc = 0.0
        for j in range(nb):
            acc += Jbm[i, j] * sol[j]
        vb[i] = acc
    return OK


@kernel
def plan(mf, mi, q0, t, hp, p0, R0, G, clik, n_sub, ws, Q, QD, QDD, VB, SMIN, check_every, tol):
    """Integrate the reference over the sample times ``t``; fill Q (K, nq), QD, VB.

    Every ``check_every`` samples the smallest singular value of J_g relative to its largest
    is stored in SMIN (others are left at 1). ``QDD`` receives the joint accelerations as the
    derivative of the rates along the planned flow, by a central difference over +-eps in
    time and configuration (eps = 1e-6 s: truncation ~eps^2, round-off ~1e-16/eps).
    The run stops with NOT_FINITE when an end effector strays more than ``tol`` [m] from its
    grasp-consistent pose (the rates no longer follow the trajectory: a singularity).
    Returns (samples done, status).
    """
    nb = mi[0]
    na = mi[1]
    nq = 7 + nb
    vw = views(nb, na, ws)
    H1 = np.empty((6, 6))
    H2 = np.empty((6, nb))
    Jbm = np.empty((6, nb))
    Jg = np.empty((6 * na, nb))
    rhs = np.empty(6 * na)
    qd = np.empty(nb)
    vb = np.empty(6)
    k1 = np.empty(nq)
    k2 = np.empty(nq)
    k3 = np.empty(nq)
    k4 = np.empty(nq)
    qt = np.empty(nq)
    q = q0.copy()
    err = np.zeros(1)
    qa = np.empty(nb)
    va = np.empty(6)
    qb = np.empty(nb)
    vbb = np.empty(6)
    eps = 1e-6
    K = t.shape[0]
    for k in range(K):
        s = rates(mf, mi, q, t[k], hp, p0, R0, G, clik, vw, H1, H2, Jbm, Jg, rhs, qd, vb, err)
        if s != OK:
            return k, s
        if not err[0] <= tol:
            return k, NOT_FINITE
        # theta_ddot = d/dt theta_dot(q(t), t) along the flow: central difference
        configuration_rate(q, vb, qd, k1)
        for i in range(nq):
            qt[i] = q[i] + eps * k1[i]
        s = rates(
            mf, mi, qt, t[k] + eps, hp, p0, R0, G, clik, vw, H1, H2, Jbm, Jg, rhs, qa, va, err
        )
        if s != OK:
            return k, s
        for i in range(nq):
            qt[i] = q[i] - eps * k1[i]
        s = rates(
            mf, mi, qt, t[k] - eps, hp, p0, R0, G, clik, vw, H1, H2, Jbm, Jg, rhs, qb, vbb, err
        )
        if s != OK:
            return k, s
        for j in range(nb):
            QDD[k, j] = (qa[j] - qb[j]) / (2.0 * eps)
        if k % check_every == 0:
            sv = np.linalg.svd(Jg)[1]
            SMIN[k] = sv[-1] / sv[0]
        for i in range(nq):
            Q[k, i] = q[i]
        for j in range(nb):
            QD[k, j] = qd[j]
        for i in range(6):
            VB[k, i] = vb[i]
        if k == K - 1:
            break
        h = (t[k + 1] - t[k]) / n_sub
        tk = t[k]
        for sub in range(n_sub):
            ts = tk + sub * h
            if sub > 0:
                s = rates(mf, mi, q, ts, hp, p0, R0, G, clik, vw, H1, H2, Jbm, Jg, rhs, qd, vb, err)
                if s != OK:
                    return k, s
            configuration_rate(q, vb, qd, k1)
            for i in range(nq):
                qt[i] = q[i] + 0.5 * h * k1[i]
            s = rates(
                mf, mi, qt, ts + 0.5 * h, hp, p0, R0, G, clik, vw, H1, H2, Jbm, Jg, rhs, qd, vb, err
            )
            if s != OK:
                return k, s
            configuration_rate(qt, vb, qd, k2)
            for i in range(nq):
                qt[i] = q[i] + 0.5 * h * k2[i]
            s = rates(
                mf, mi, qt, ts + 0.5 * h, hp, p0, R0, G, clik, vw, H1, H2, Jbm, Jg, rhs, qd, vb, err
            )
            if s != OK:
                return k, s
            configuration_rate(qt, vb, qd, k3)
            for i in range(nq):
                qt[i] = q[i] + h * k3[i]
            s = rates(
                mf, mi, qt, ts + h, hp, p0, R0, G, clik, vw, H1, H2, Jbm, Jg, rhs, qd, vb, err
            )
            if s != OK:
                return k, s
            configuration_rate(qt, vb, qd, k4)
            for i in range(nq):
                q[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            nrm = math.sqrt(q[3] ** 2 + q[4] ** 2 + q[5] ** 2 + q[6] ** 2)
            for i in range(3, 7):
                q[i] /= nrm
    return K, OK

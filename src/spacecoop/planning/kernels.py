"""Compiled joint-reference planner: GJM resolved rates with closed-loop correction.

The joint rates solve ``J_g theta_dot = J_te V_t,d + K e`` (Eq. 8-9 stacked for all arms),
where ``e`` stacks each end effector's pose error with respect to the pose the grasp
prescribes on the desired target pose; the base moves with ``nu_b = J_bm theta_dot``
(zero momentum). With more joints than task rows (7-joint arms) the rates are
``J_g^+ rhs + (E - J_g^+ J_g) k_n (theta_0 - theta)``: least norm, plus a pull to the start
posture in the null space. Configuration and base pose are integrated together by RK4.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._jit import kernel
from ..dynamics.entry import gjm_into, prepare_views
from ..dynamics.integrate import register_rate, rk4
from ..dynamics.kernels import configuration_rate, ee_origin, ee_rotation, views
from ..dynamics.layout import MI_NA, MI_NB, Data, PackedModel, nq_of
from ..dynamics.rotations import rotation_error
from .trajectories import FRAME_BASE, TP_FRAME, base_held_jacobian, desired_pose

OK, SINGULAR, NOT_FINITE = 0, 1, 2


class PlanModel(NamedTuple):
    """Constants of one planning run."""

    model: PackedModel  # the compiled system planned on
    hp: np.ndarray  # the packed trajectory (planning/trajectories.py; Eq. 50 for the paper)
    p0: np.ndarray  # (3,) target start position
    R0: np.ndarray  # (3, 3) target start attitude
    G: np.ndarray  # (m, 4, 4) target frame in each end-effector frame
    clik: float  # pose-error correction gain [1/s]
    n_sub: int  # RK4 steps per sample interval
    check_every: int  # samples between singular-value checks of J_g
    tol: float  # largest end-effector position error [m] before the run stops
    posture: np.ndarray  # (n,) joint angles the null-space term pulls redundant arms to
    posture_gain: float  # [1/s]; the term acts only when J_g has more columns than rows


class PlanData(NamedTuple):
    """Scratch of the planner (one per run or thread)."""

    kdata: Data
    H1: np.ndarray  # (6, 6)
    H2: np.ndarray  # (6, n)
    Jbm: np.ndarray  # (6, n)
    Jg: np.ndarray  # (6m, n)
    rhs: np.ndarray  # (6m,)
    err: np.ndarray  # (1,) largest end-effector position error of the last rates call
    qd: np.ndarray  # (n,) joint rates of the last configuration_rates call
    vb: np.ndarray  # (6,) base twist of the last configuration_rates call


def plan_data(nb: int, na: int, ws: np.ndarray) -> PlanData:
    """Fresh planner scratch for ``nb`` joints and ``na`` arms over the flat array ``ws``."""
    return PlanData(
        views(nb, na, ws), np.empty((6, 6)), np.empty((6, nb)), np.empty((6, nb)),
        np.empty((6 * na, nb)), np.empty(6 * na), np.zeros(1), np.empty(nb), np.empty(6),
    )  # fmt: skip


@kernel
def rates(pm, d, q, t, qd, vb):
    """Joint rates ``qd`` and base twist ``vb`` of the reference at configuration ``q``.

    ``pm.hp`` the packed trajectory (:mod:`.trajectories`); ``pm.p0``/``pm.R0`` the target's
    start pose; ``pm.G`` (m, 4, 4) the target frame in each end-effector frame; ``pm.clik`` the
    correction gain [1/s]. Eq. 8-9 stacked for all arms, solved for ``qd``. In the base frame
    the rows of ``J_g`` become the base-held ``J_m`` (the reference is relative to the base).
    """
    mf, mi, _ = pm.model
    hp, p0, R0, G, clik = pm.hp, pm.p0, pm.R0, pm.G, pm.clik
    kdata, Jbm, Jg, rhs, err = d.kdata, d.Jbm, d.Jg, d.rhs, d.err
    nb = mi[MI_NB]
    na = mi[MI_NA]
    prepare_views(mf, mi, q, kdata)
    if not gjm_into(mf, mi, q, kdata, d.H1, d.H2, Jbm, Jg):
        return SINGULAR
    Rw, pw = kdata.Rw, kdata.pw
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
        ee_rotation(mf, mi, Rw, a, Re)
        ee_origin(mf, mi, Rw, pw, a, pe)
        if int(hp[TP_FRAME]) == FRAME_BASE:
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
        ex_r, ey_r, ez_r = rotation_error(Rd, Re)
        r0 = 6 * a
        ex, ey, ez = ped[0] - pe[0], ped[1] - pe[1], ped[2] - pe[2]
        err[0] = max(err[0], math.sqrt(ex * ex + ey * ey + ez * ez))
        # feedforward EE twist v_e = v_t,d + w_t,d x (p_e,d - p_t,d), w_e = w_t,d
        lx, ly, lz = ped[0] - pd[0], ped[1] - pd[1], ped[2] - pd[2]
        rhs[r0] = vd[0] + (wd[1] * lz - wd[2] * ly) + clik * (ped[0] - pe[0])
        rhs[r0 + 1] = vd[1] + (wd[2] * lx - wd[0] * lz) + clik * (ped[1] - pe[1])
        rhs[r0 + 2] = vd[2] + (wd[0] * ly - wd[1] * lx) + clik * (ped[2] - pe[2])
        # (clik * 0.5) d as before: scaling by 0.5 is exact, so this is clik (0.5 d) bit for bit
        rhs[r0 + 3] = wd[0] + clik * ex_r
        rhs[r0 + 4] = wd[1] + clik * ey_r
        rhs[r0 + 5] = wd[2] + clik * ez_r
    if Jg.shape[0] == Jg.shape[1]:
        sol = np.linalg.solve(Jg, rhs)
    else:
        # redundant arms (7 joints): least-norm rates plus a pull to the posture inside the
        # null space of J_g, which leaves every end-effector twist unchanged
        Jp = np.linalg.pinv(Jg)
        sol = Jp @ rhs
        if pm.posture_gain > 0.0:
            z = np.empty(nb)
            for j in range(nb):
                z[j] = pm.posture_gain * (pm.posture[j] - q[7 + j])
            sol = sol + z - Jp @ (Jg @ z)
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
def configuration_rates(pm, d, q, t, out):
    """``q_dot`` of the reference flow at ``(q, t)`` into ``out`` (nq): the RK4 right-hand
    side; leaves the joint rates and base twist in ``d.qd``, ``d.vb``."""
    s = rates(pm, d, q, t, d.qd, d.vb)
    if s != OK:
        return s
    configuration_rate(q, d.vb, d.qd, out)
    return OK


register_rate(PlanModel, configuration_rates)


@kernel
def plan(pm, d, q0, k0, t, out):
    """Integrate the reference over the sample times ``t`` from configuration ``q0`` at
    ``t[0]``; fill ``out = (Q (K, nq), QD, QDD, VB, SMIN)``.

    ``k0`` is the run sample of ``t[0]`` (a run planned window by window passes each
    window's first sample): every ``check_every`` run samples the smallest singular value of
    J_g relative to its largest is stored in SMIN (others are left at 1). ``QDD`` receives
    the joint accelerations as the derivative of the rates along the planned flow, by a
    central difference over +-eps in time and configuration (eps = 1e-6 s: truncation
    ~eps^2, round-off ~1e-16/eps).
    The run stops with NOT_FINITE when an end effector strays more than ``tol`` [m] from its
    grasp-consistent pose (the rates no longer follow the trajectory: a singularity).
    Returns (samples done, status).
    """
    Q, QD, QDD, VB, SMIN = out
    mi = pm.model.mi
    n_sub, check_every, tol = pm.n_sub, pm.check_every, pm.tol
    Jg, err = d.Jg, d.err
    nb = mi[MI_NB]
    nq = nq_of(nb)
    qd, vb = d.qd, d.vb
    Kst = np.empty((4, nq))
    k1 = Kst[0]
    qt = np.empty(nq)
    q = q0.copy()
    qa = np.empty(nb)
    va = np.empty(6)
    qb = np.empty(nb)
    vbb = np.empty(6)
    eps = 1e-6
    K = t.shape[0]
    for k in range(K):
        s = rates(pm, d, q, t[k], qd, vb)
        if s != OK:
            return k, s
        if not err[0] <= tol:
            return k, NOT_FINITE
        # theta_ddot = d/dt theta_dot(q(t), t) along the flow: central difference
        configuration_rate(q, vb, qd, k1)
        for i in range(nq):
            qt[i] = q[i] + eps * k1[i]
        s = rates(pm, d, qt, t[k] + eps, qa, va)
        if s != OK:
            return k, s
        for i in range(nq):
            qt[i] = q[i] - eps * k1[i]
        s = rates(pm, d, qt, t[k] - eps, qb, vbb)
        if s != OK:
            return k, s
        for j in range(nb):
            QDD[k, j] = (qa[j] - qb[j]) / (2.0 * eps)
        if (k0 + k) % check_every == 0:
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
                s = rates(pm, d, q, ts, qd, vb)
                if s != OK:
                    return k, s
            configuration_rate(q, vb, qd, Kst[0])
            s = rk4(pm, d, q, ts, h, Kst, qt)
            if s != OK:
                return k, s
    return K, OK

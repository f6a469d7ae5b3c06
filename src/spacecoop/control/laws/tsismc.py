"""TDE + task-space integral sliding mode (``tsismc``, spacecoop's own): the surface on the
6-D target pose error.

The paper's surface (Eq. 29) puts one integral sliding variable on each of the n joints, but
the closed chain has only 6 degrees of freedom; this law puts the surface where the plant can
act and where Eq. 51 measures, on the target pose. Measured on the controller's model: the
target pose ``(p_t, R_t)``, its twist ``V_t`` (from the measured base twist and joint rates
along arm 1), the end-effector origins and the GJM ``J_g`` (Eq. 9). With the desired pose
``(p_d, R_d)``, twist ``V_d`` and the planned ``theta_ddot_d``:

    e = [p_d - p_t; log(R_d R_t^T)],   e_dot = V_d - V_t             (the e of Eq. 51)
    s = e_dot + K1 e + K2 int e - e_dot(0) - K1 e(0)                 (Eq. 29 on the task axes)
    a = K1 e_dot + K2 e + G sat(s / Phi)                             (per axis)
    theta_ddot* = theta_ddot_d + J_g^-1 J_te a                       (J_te: grasp map, Eq. 16)
    tau* = Hbar theta_ddot* + N_hat,   N_hat = tau_p(t - delta) - Hbar theta_ddot(t - delta)
    tau_p = J_g^T J_te^{T+} J_te^T J_g^-T tau*                       (internal part removed)

``J_te^{T+} = Xi J_te (J_te^T Xi J_te)^-1`` is the wrench distribution of Eq. 17-19; the PI of
Eq. 39 (:mod:`spacecoop.control.loop`) alone sets the internal force. What it replaces and
why, and the Lyapunov argument that replaces Eq. 31-32 and 40-48: ``docs/laws/tsismc.md``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..._jit import exact, inlined, kernel
from ...dynamics.closed_chain_kernels import target_rotation
from ...dynamics.compiled import CompiledModel
from ...dynamics.dense import lu_factor, lu_solve
from ...dynamics.entry import gjm_into, prepare_views
from ...dynamics.kernels import ee_origin, target_origin, views
from ...dynamics.layout import (
    MI_NA,
    MI_NB,
    arm_end,
    arm_first,
    base_angular_velocity,
    base_position,
    base_velocity,
    joint_rate,
    nq_of,
)
from ...model.system import System
from ...sim.kernels import OK, SINGULAR_GJM
from ..keys import Choice, Count, Key, PerAxis, PerJoint, Values
from ..law import Law, LogLayout
from .tde import HBAR_PAPER

#: Task axes: x, y, z [m], rx, ry, rz [rad], the columns of Eq. 51.
AXES = ("x", "y", "z", "rx", "ry", "rz")
#: Table 3's K1 and K2 of joints 1 and 3-6 (20 1/s, 25 1/s^2) on every task axis: the pose
#: error then has the dynamics each of those joints' error has on the paper's surface.
K1_TASK = (20.0,) * 6
K2_TASK = (25.0,) * 6
#: Boundary layer Phi [m/s, rad/s] and switching gain G [m/s^2, rad/s^2]: inside the layer
#: s is pulled in at G / Phi = 200 1/s, whose product with delta = 1 ms is 0.2: well inside
#: the stability of a loop that acts one delta late.
PHI_TASK = (0.005,) * 6
G_TASK = (1.0,) * 6


class TSISMCParams(NamedTuple):
    """Compiled parameters of TDE + task-space ISMC."""

    hbar: np.ndarray  # (n,) diagonal of Hbar [kg m^2] (Eq. 25)
    k1: np.ndarray  # (6,) K1 [1/s]
    k2: np.ndarray  # (6,) K2 [1/s^2]
    g: np.ndarray  # (6,) switching gain G [m/s^2, rad/s^2]
    phi: np.ndarray  # (6,) boundary layer Phi [m/s, rad/s]
    delay: int  # delta in control periods


class TSISMCState(NamedTuple):
    """Compiled state of TDE + task-space ISMC; histories are rings of D = delay + 2 rows,
    the rest is fixed-size scratch (nothing is allocated in the loop)."""

    int_e: np.ndarray  # (6,) trapezoidal integral of e
    e0: np.ndarray  # (6,) e(0)
    ed0: np.ndarray  # (6,) e_dot(0)
    e_prev: np.ndarray  # (6,) e at the previous sample
    hqd: np.ndarray  # (D, n) theta_dot history
    htau: np.ndarray  # (D, n) tau_p history
    e: np.ndarray  # (6,) scratch: pose error
    ed: np.ndarray  # (6,) scratch: twist error
    a: np.ndarray  # (6,) scratch: task acceleration correction
    vt: np.ndarray  # (6,) scratch: measured target twist
    pt: np.ndarray  # (3,) scratch: target origin
    rt: np.ndarray  # (3, 3) scratch: target attitude
    pe: np.ndarray  # (m, 3) scratch: end-effector origins
    w: np.ndarray  # (6m,) scratch: end-effector wrenches / twists
    x: np.ndarray  # (n,) scratch: joint vector
    lu: np.ndarray  # (n, n) scratch: LU factors of J_g
    piv: np.ndarray  # (n,) int scratch: row swaps of the LU


@exact
def target_motion_into(mf, mi, x, kdata, pt, Rt, Vt, pe):
    """Target origin ``pt``, attitude ``Rt`` and twist ``Vt = [v of its origin; w]`` and the
    end-effector origins ``pe`` at the measured state ``x`` (views ``kdata`` prepared at it).

    The twist follows arm 1 from the measured base twist (``x``'s ``[v_b; w_b]``, v of the
    base origin), as the plant's target frame does; it needs no zero-momentum assumption.
    """
    nb = mi[MI_NB]
    na = mi[MI_NA]
    Rw, pw, S = kdata.Rw, kdata.pw, kdata.S
    for a in range(na):
        ee_origin(mf, mi, Rw, pw, a, pe[a])  # inlined: this kernel's floating-point options
    l0 = arm_end(mi, 0)
    target_origin(mf, mi, Rw, pw, pt)
    target_rotation(mf, mi, Rw, Rt)
    wx = base_angular_velocity(x, nb, 0)
    wy = base_angular_velocity(x, nb, 1)
    wz = base_angular_velocity(x, nb, 2)
    bx, by, bz = base_position(x)
    rx, ry, rz = pt[0] - bx, pt[1] - by, pt[2] - bz
    vx = base_velocity(x, nb, 0) + wy * rz - wz * ry
    vy = base_velocity(x, nb, 1) + wz * rx - wx * rz
    vz = base_velocity(x, nb, 2) + wx * ry - wy * rx
    for k in range(arm_first(mi, 0), l0):
        s = S[k + 1]
        qd = joint_rate(x, nb, k)
        # joint twist at O moved to the target origin: [s_v + s_w x p_t; s_w]
        vx += (s[0] + s[4] * pt[2] - s[5] * pt[1]) * qd
        vy += (s[1] + s[5] * pt[0] - s[3] * pt[2]) * qd
        vz += (s[2] + s[3] * pt[1] - s[4] * pt[0]) * qd
        wx += s[3] * qd
        wy += s[4] * qd
        wz += s[5] * qd
    Vt[0], Vt[1], Vt[2], Vt[3], Vt[4], Vt[5] = vx, vy, vz, wx, wy, wz


@exact
def attitude_error_into(Rd, Rt, e):
    """``e[3:6] = log(R_d R_t^T)``, the rotation vector of the attitude error (inertial axes,
    angle in [0, pi]); ``Rd`` and ``Rt`` (3, 3)."""
    r00 = Rd[0, 0] * Rt[0, 0] + Rd[0, 1] * Rt[0, 1] + Rd[0, 2] * Rt[0, 2]
    r01 = Rd[0, 0] * Rt[1, 0] + Rd[0, 1] * Rt[1, 1] + Rd[0, 2] * Rt[1, 2]
    r02 = Rd[0, 0] * Rt[2, 0] + Rd[0, 1] * Rt[2, 1] + Rd[0, 2] * Rt[2, 2]
    r10 = Rd[1, 0] * Rt[0, 0] + Rd[1, 1] * Rt[0, 1] + Rd[1, 2] * Rt[0, 2]
    r11 = Rd[1, 0] * Rt[1, 0] + Rd[1, 1] * Rt[1, 1] + Rd[1, 2] * Rt[1, 2]
    r12 = Rd[1, 0] * Rt[2, 0] + Rd[1, 1] * Rt[2, 1] + Rd[1, 2] * Rt[2, 2]
    r20 = Rd[2, 0] * Rt[0, 0] + Rd[2, 1] * Rt[0, 1] + Rd[2, 2] * Rt[0, 2]
    r21 = Rd[2, 0] * Rt[1, 0] + Rd[2, 1] * Rt[1, 1] + Rd[2, 2] * Rt[1, 2]
    r22 = Rd[2, 0] * Rt[2, 0] + Rd[2, 1] * Rt[2, 1] + Rd[2, 2] * Rt[2, 2]
    # vee of the skew part: sin(angle) * axis
    ax = 0.5 * (r21 - r12)
    ay = 0.5 * (r02 - r20)
    az = 0.5 * (r10 - r01)
    sn = math.sqrt(ax * ax + ay * ay + az * az)
    cs = 0.5 * (r00 + r11 + r22 - 1.0)
    ang = math.atan2(sn, cs)
    # angle / sin(angle), -> 1 (+ angle^2 / 6) as the error vanishes
    fac = ang / sn if sn > 1e-8 else 1.0 + ang * ang / 6.0
    e[3] = fac * ax
    e[4] = fac * ay
    e[5] = fac * az


@inlined
def _measure(c, x, st, n):
    """Kinematics, GJM (into ``c.Jg``), target motion and the LU of ``J_g`` at ``x``;
    False if ``J_g`` is singular."""
    mf, mi, _ = c.model
    q = x[: nq_of(n)]
    prepare_views(mf, mi, q, c.kin)
    Jg = c.Jg
    if not gjm_into(mf, mi, q, c.kin, c.H1, c.H2, c.Jbm, Jg):
        return False
    target_motion_into(mf, mi, x, c.kin, st.pt, st.rt, st.vt, st.pe)
    lu = st.lu
    for i in range(n):
        for j in range(n):
            lu[i, j] = Jg[i, j]
    return lu_factor(lu, st.piv)


@inlined
def _task_acceleration(p, st, k, kg, h, ref, log, o_s, o_e):
    """Eq. 51's ``e``, ``e_dot``, the surface ``s`` (Eq. 29 on the task axes) and the task
    acceleration correction ``a`` into ``st.a``; ``s`` and ``e`` into the log row."""
    e, ed, a = st.e, st.ed, st.a
    for i in range(3):
        e[i] = ref.x_p[k, i] - st.pt[i]
    attitude_error_into(ref.x_r[k].reshape((3, 3)), st.rt, e)
    for i in range(6):
        ed[i] = ref.x_v[k, i] - st.vt[i]
    if kg == 0:
        for i in range(6):
            st.e0[i] = e[i]
            st.ed0[i] = ed[i]
            st.int_e[i] = 0.0
    else:
        for i in range(6):
            st.int_e[i] += 0.5 * h * (e[i] + st.e_prev[i])  # trapezoidal integral of e
    for i in range(6):
        st.e_prev[i] = e[i]
        k1 = p.k1[i]
        k2 = p.k2[i]
        # grouped so that s(0) = 0 exactly
        s = (ed[i] - st.ed0[i]) + k1 * (e[i] - st.e0[i]) + k2 * st.int_e[i]
        y = s / p.phi[i]
        sat = y if abs(y) <= 1.0 else (1.0 if y > 0 else -1.0)
        a[i] = k1 * ed[i] + k2 * e[i] + p.g[i] * sat
        log[o_s + i] = s
        log[o_e + i] = e[i]


@inlined
def rigid_twist_rates(a, pe, pt, w):
    """``J_te a`` into ``w`` (6m,): the end-effector twists (rates) of a rigid target moving
    with the twist (acceleration) ``a`` (6,) about its origin ``pt``, the end effectors at
    ``pe`` (m, 3) (grasp map, Eq. 16)."""
    for b in range(pe.shape[0]):
        rx, ry, rz = pe[b, 0] - pt[0], pe[b, 1] - pt[1], pe[b, 2] - pt[2]
        r0 = 6 * b
        w[r0] = a[0] + a[4] * rz - a[5] * ry
        w[r0 + 1] = a[1] + a[5] * rx - a[3] * rz
        w[r0 + 2] = a[2] + a[3] * ry - a[4] * rx
        w[r0 + 3] = a[3]
        w[r0 + 4] = a[4]
        w[r0 + 5] = a[5]


@inlined
def _tde_torque(p, st, k, kg, h, ref, log, o_n, n):
    """``tau* = Hbar theta_ddot* + N_hat`` into ``st.x`` (Eq. 25's ``N_hat`` into the log
    row), with ``theta_ddot* = theta_ddot_d + J_g^-1 J_te a`` from ``st.w``."""
    D = st.hqd.shape[0]
    d = p.delay
    have = kg - d >= 0
    s1 = (kg - d) % D
    s2 = (kg - d + 1) % D
    for j in range(n):
        hb = p.hbar[j]
        if have:
            # Eq. 25 with the acceleration over the period tau_p(t - delta) acted
            nhat = st.htau[s1, j] - hb * (st.hqd[s2, j] - st.hqd[s1, j]) / h
        else:
            # warm start from the nominal model until delta of history exists
            nhat = ref.tau_ff[k, j] - hb * ref.qdd[k, j]
        st.x[j] = hb * (ref.qdd[k, j] + st.w[j]) + nhat
        log[o_n + j] = nhat


@inlined
def _target_wrench(st):
    """``J_te^T f``: the end-effector wrenches ``f`` in ``st.x`` reduced to the net wrench on
    the target (force, moment about ``p_t``)."""
    pe, pt, xv = st.pe, st.pt, st.x
    fx = fy = fz = mx = my = mz = 0.0
    for b in range(pe.shape[0]):
        r0 = 6 * b
        rx, ry, rz = pe[b, 0] - pt[0], pe[b, 1] - pt[1], pe[b, 2] - pt[2]
        ux, uy, uz = xv[r0], xv[r0 + 1], xv[r0 + 2]
        fx += ux
        fy += uy
        fz += uz
        mx += xv[r0 + 3] + ry * uz - rz * uy
        my += xv[r0 + 4] + rz * ux - rx * uz
        mz += xv[r0 + 5] + rx * uy - ry * ux
    return fx, fy, fz, mx, my, mz


@inlined
def _distribute(st, fx, fy, fz, mx, my, mz):
    """``J_te^{T+}`` of the net wrench into ``st.w``: each arm 1/m of the force and of the
    moment about ``p_t``."""
    pe, pt, w = st.pe, st.pt, st.w
    na = pe.shape[0]
    inv = 1.0 / na
    for b in range(na):
        rx, ry, rz = pe[b, 0] - pt[0], pe[b, 1] - pt[1], pe[b, 2] - pt[2]
        r0 = 6 * b
        w[r0] = inv * fx
        w[r0 + 1] = inv * fy
        w[r0 + 2] = inv * fz
        w[r0 + 3] = inv * (mx - (ry * fz - rz * fy))
        w[r0 + 4] = inv * (my - (rz * fx - rx * fz))
        w[r0 + 5] = inv * (mz - (rx * fy - ry * fx))


@exact
def tsismc_law(c, k, kg, x, ref, tau, log):
    """The torque ``tau_p`` of the module docstring at sample ``k`` (run sample ``kg``).
    Leaves the GJM at ``x`` in ``c.Jg`` (registered with ``fills_gjm``, so the loop does not
    compute it again) and returns a status."""
    p = c.params
    st = c.state
    n = tau.shape[0]
    h = c.dt
    if not _measure(c, x, st, n):
        return SINGULAR_GJM
    slot = kg % st.hqd.shape[0]
    for j in range(n):
        st.hqd[slot, j] = joint_rate(x, n, j)
    o_s, o_e, o_f, o_n, o_t, _, _ = _log_columns(n)
    _task_acceleration(p, st, k, kg, h, ref, log, o_s, o_e)
    rigid_twist_rates(st.a, st.pe, st.pt, st.w)
    lu_solve(st.lu, st.piv, st.w, False)  # J_g^-1 J_te a
    _tde_torque(p, st, k, kg, h, ref, log, o_n, n)
    # the end-effector wrench of tau*, reduced to the net wrench on the target (J_te^T)
    lu_solve(st.lu, st.piv, st.x, True)
    fx, fy, fz, mx, my, mz = _target_wrench(st)
    log[o_f], log[o_f + 1], log[o_f + 2] = fx, fy, fz
    log[o_f + 3], log[o_f + 4], log[o_f + 5] = mx, my, mz
    _distribute(st, fx, fy, fz, mx, my, mz)
    Jg, w = c.Jg, st.w
    for j in range(n):  # tau_p = J_g^T J_te^{T+} J_te^T f
        acc = 0.0
        for r in range(w.shape[0]):
            acc += Jg[r, j] * w[r]
        tau[j] = acc
        st.htau[slot, j] = acc
        log[o_t + j] = acc
    return OK


def _columns(n: int) -> tuple[int, ...]:
    """First columns of ``s``, ``e``, ``F``, ``N_hat``, ``tau_p``, ``tau_I`` and ``e_f`` in a
    tsismc log row: the one place both :func:`tsismc_law` (compiled, :func:`_log_columns`)
    and :func:`tsismc_log_layout` read."""
    o_s = 0
    o_e = o_s + 6
    o_f = o_e + 6
    o_n = o_f + 6
    o_t = o_n + n
    o_ti = o_t + n
    return o_s, o_e, o_f, o_n, o_t, o_ti, o_ti + n


_log_columns = inlined(_columns)


def tsismc_log_layout(n: int, m: int) -> LogLayout:
    """Logged internals of tsismc: name -> (column, shape, unit); tau_I and e_f are written
    by the closed loop."""
    o_s, o_e, o_f, o_n, o_t, o_ti, o_ef = _columns(n)
    return {
        "s": (o_s, (6,), "m/s, rad/s"),
        "e": (o_e, (6,), "m, rad"),
        "F": (o_f, (6,), "N, N m"),
        "N_hat": (o_n, (n,), "N m"),
        "tau_p": (o_t, (n,), "N m"),
        "tau_I": (o_ti, (n,), "N m"),
        "e_f": (o_ef, (6 * m,), "N, N m"),
    }


@kernel
def _task_reference(mf, mi, X, kdata, P, R, V, pe):
    """Target pose and twist of the states ``X`` (K, nq + nv) by :func:`target_motion_into`."""
    n = mi[MI_NB]
    for k in range(X.shape[0]):
        x = X[k]
        prepare_views(mf, mi, x[: nq_of(n)], kdata)
        target_motion_into(mf, mi, x, kdata, P[k], R[k], V[k], pe)


def target_motion(model: CompiledModel, states: np.ndarray) -> tuple[np.ndarray, ...]:
    """Target position (K, 3), attitude (K, 3, 3) and twist (K, 6) of the states ``[q; nu]``
    (K, nq + nv) on ``model``, as :func:`tsismc_law` measures them."""
    X = np.ascontiguousarray(states, dtype=float)
    K_ = X.shape[0]
    P, R, V = np.zeros((K_, 3)), np.zeros((K_, 3, 3)), np.zeros((K_, 6))
    kdata = views(model.n_joints, model.n_arms, model.new_workspace())
    _task_reference(model.mf, model.mi, X, kdata, P, R, V, np.zeros((model.n_arms, 3)))
    return P, R, V


#: The case keys of tsismc: the joint-space TDE's Hbar and delay, the task-space surface.
TSISMC_KEYS: dict[str, Key] = {
    "gains.Hbar": PerJoint("kg m^2", HBAR_PAPER, doc="diagonal of Hbar of the joint TDE, Eq. 25"),
    "gains.K1": PerAxis("1/s", K1_TASK, doc="K1 of the task-space surface (Eq. 29 on Eq. 51's e)"),
    "gains.K2": PerAxis("1/s^2", K2_TASK, doc="K2 of the task-space surface"),
    "gains.G": PerAxis("m/s^2, rad/s^2", G_TASK, doc="switching gain, a target acceleration"),
    "gains.Phi": PerAxis("m/s, rad/s", PHI_TASK, doc="boundary layer of sat(s / Phi)"),
    "delay_steps": Count(1, doc="delta in control periods"),
    "estimator": Choice(
        ("velocity",),
        "velocity",
        doc=("theta_ddot(t - delta) from the forward difference of joint rates (the only one)"),
    ),
}


def tsismc_params(v: Values) -> TSISMCParams:
    """The tsismc parameter bundle."""
    return TSISMCParams(
        np.array(v["gains.Hbar"]), np.array(v["gains.K1"]), np.array(v["gains.K2"]),
        np.array(v["gains.G"]), np.array(v["gains.Phi"]), int(v["delay_steps"]),
    )  # fmt: skip


def tsismc_state(v: Values) -> tuple[TSISMCState, int]:
    """A fresh tsismc state (histories of D = delay + 2 rows, fixed-size scratch)."""
    n, m = v.n, v.m
    D = int(v["delay_steps"]) + 2
    z = np.zeros
    state = TSISMCState(
        int_e=z(6), e0=z(6), ed0=z(6), e_prev=z(6), hqd=z((D, n)), htau=z((D, n)), e=z(6),
        ed=z(6), a=z(6), vt=z(6), pt=z(3), rt=z((3, 3)), pe=z((m, 3)), w=z(6 * m), x=z(n),
        lu=z((n, n)), piv=np.zeros(n, dtype=np.int64),
    )  # fmt: skip
    return state, D


def _square(n: int, m: int, model: System | None = None) -> str:
    """Refuse arms without 6 joints: the law inverts each arm's square GJM block (its
    buffers are sized so; a 7-joint arm needs a null-space version not written)."""
    use = "use a joint-space law (afismc, pismc, ismc_*) for it"
    if model is not None:
        wide = [a for a in model.arms if a.n_joints != 6]
        if wide:
            a = wide[0]
            return (f"needs 6 joints per arm (it inverts the square GJM); arm {a.name!r} "
                    f"of {model.name!r} has {a.n_joints}: {use}")  # fmt: skip
    if 6 * m != n:
        return (f"needs 6 joints per arm (it inverts the square GJM); the system has {n} "
                f"joints on {m} arms: {use}")  # fmt: skip
    return ""


#: TDE + integral sliding mode on the 6-D target pose error (module docstring), plus the PI
#: internal-force loop (Eq. 39), ``tau = tau_p + tau_I``. Desired pose: the reference's target
#: pose (what Eq. 51 compares with); desired twist: the target twist of the planned motion
#: (:func:`target_motion`); the desired acceleration enters through ``theta_ddot_d``.
TSISMC = Law(
    name="tsismc", function=tsismc_law, params_type=TSISMCParams, keys=TSISMC_KEYS,
    params=tsismc_params, state=tsismc_state, logs=lambda v: tsismc_log_layout(v.n, v.m),
    fills_gjm=True, reference="task", refuse=_square,
    doc="TDE + integral sliding mode on the target pose (docs/laws/tsismc.md)",
)  # fmt: skip

"""TDE + task-space integral sliding mode (``tsismc``): the surface on the 6-D target pose error.

The paper's surface (Eq. 29) puts one integral sliding variable on each of the n joints, but
the closed chain has only 6 degrees of freedom: the part of ``s`` that violates the loop
closure can never be removed, and the TDE of Eq. 25 integrates the torque asked for along the
internal-force directions without feedback (``docs/long_horizon.md``, stages 1 and 2). This
law puts the surface where the plant can act and where Eq. 51 measures: on the target pose.

Measured (the controller's model, whose kinematics are the plant's): the target pose ``(p_t,
R_t)`` by forward kinematics of arm 1 and its grasp, the target twist ``V_t = [v_t; w_t]``
from the measured base twist and joint rates along arm 1 (no zero-momentum assumption), the
end-effector origins ``p_e,a`` (``r_a = p_e,a - p_t``) and the GJM ``J_g`` (Eq. 9). With the
desired pose ``(p_d, R_d)`` and twist ``V_d`` (:meth:`TDETSISMC.compiled`) and the planned joint
acceleration ``theta_ddot_d``:

    e = [p_d - p_t; log(R_d R_t^T)],   e_dot = V_d - V_t             (the e of Eq. 51)
    s = e_dot + K1 e + K2 int e - e_dot(0) - K1 e(0)                 (Eq. 29 on the task axes)
    a = K1 e_dot + K2 e + G sat(s / Phi)                             (per axis)
    theta_ddot* = theta_ddot_d + J_g^-1 J_te a                       (J_te: grasp map, Eq. 16)
    tau* = Hbar theta_ddot* + N_hat,   N_hat = tau_p(t - delta) - Hbar theta_ddot(t - delta)
    tau_p = J_g^T J_te^{T+} J_te^T J_g^-T tau*                       (internal part removed)

``N_hat`` is the paper's joint-space TDE (Eq. 25, Table 3's Hbar, the "velocity" estimator of
:class:`~spacecoop.control.tde.TDE`, the nominal-model warm start), fed ``tau_p`` of the
previous period as the last line made it (``tau_I`` is not fed back: it only loads the
grasp). ``J_te^{T+} = Xi J_te (J_te^T Xi J_te)^-1`` is the wrench distribution of Eq. 17-19:
the last line keeps of ``tau*`` the torques of the end-effector wrench ``f = J_g^-T tau*``
that act on the target (``J_te^T f``) and drops those that only squeeze it, ``(E - J_te^{T+}
J_te^T) f``, which move nothing. The PI loop of Eq. 39 (``tau_I = J_g^T u``,
the algebraic mode of :mod:`.closed_loop`) alone sets the internal force.

What it replaces and why. Eq. 29-30 and 38 (surface and torque): the per-joint surface has a
closure-inconsistent part that no torque removes (stage 1); here ``s`` is 6-D and every target
twist is realisable while ``J_g`` is regular, and ``J_g^-1 J_te a`` is a joint acceleration
of the closed chain (``(E - J_te J_te^+) J_g`` maps it to zero). Eq. 25's TDE integrates
``tau_p`` from one period to the next; the internal-force directions get no feedback from
the motion, so whatever ``tau_p`` asks there accumulates (stage 2). Here ``tau_p`` has no
component along them at any sample, so the TDE's memory has none either. A task-space TDE
(a constant task inertia instead of Hbar) was tried first and rejected: the task inertia of
the paper's arms changes by a factor of 7 along the first second of Eq. 50 (eigenvalues of
``M_x(t)^-1 M_x(0)`` from 0.13 to 6.8), beyond the factor 2 the TDE's condition (Eq. 26)
tolerates, and the loop diverged at 0.47 s; the joint-space Hbar of Table 3 does not.

Lyapunov argument (replaces Eq. 31-32 and 40-48). Let ``P_m = J_g^T J_te^{T+} J_te^T J_g^-T``,
the oblique projector onto the torques that move the target, null on the internal-force
torques ``J_g^T f_I``. Eq. 21 projected by ``P_m``: ``P_m (H theta_ddot + N) = P_m (tau_p -
tau_f - tau_d)``, since ``P_m J_g^T f_I = 0`` and ``P_m tau_I = 0``; ``P_m tau_p = tau_p``.
With the TDE, ``P_m Hbar (theta_ddot - theta_ddot*) = P_m eps``, ``eps = N_bar(t) -
N_bar(t - delta)`` the TDE error of Eq. 26-28 (bounded for delta small when ``|E -
H^-1 Hbar| < 1``). ``theta_ddot`` and ``theta_ddot*`` satisfy the loop constraint to within
``O(|e|, |e_dot|)`` (the planned ``theta_ddot_d`` is the closed chain's at the reference), and
``P_m Hbar`` is invertible on the joint accelerations of the closed chain (``v^T Hbar v > 0``
while ``v`` is orthogonal to the internal torques), so ``J_g (theta_ddot - theta_ddot*) =
J_te (A_t - A_d - a) + O(|e|, |e_dot|)``, ``A_d`` the target acceleration of the planned
motion: the target follows ``A_t = A_d + a + eps_x`` with ``eps_x`` the TDE error and the
linearisation rest seen in task space. Then ``s_dot = A_d - A_t + K1 e_dot + K2 e =
-G sat(s / Phi) - eps_x``. With ``V = s^T s / 2``: outside the boundary
layer ``V_dot <= sum_i |s_i| (|eps_x,i| - G_i) < 0`` when ``G_i`` bounds the estimation
error; inside it ``V_dot <= -min_i(G_i / Phi_i) |s|^2 + |s| |eps_x|``, so ``|s|`` ends within
``max_i(Phi_i / G_i) |eps_x|``. On the surface ``e_ddot + K1 e_dot + K2 e = s_dot`` (Hurwitz
for ``K1, K2 > 0``), so the pose error is bounded by ``s``. All of it lives in the 6-D space
the closed chain moves in: the paper's Eq. 31-32 fail for the per-joint surface because the
inconsistent part ``B^T s_dot`` does not depend on the torque.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from .._jit import exact, inlined, kernel
from ..dynamics.closed_chain_kernels import target_rotation
from ..dynamics.compiled import CompiledModel
from ..dynamics.dense import lu_factor, lu_solve
from ..dynamics.entry import gjm_into, prepare_views
from ..dynamics.kernels import ee_origin, target_origin, views
from ..dynamics.layout import (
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
from ..planning.joint_reference import ReferencePlan
from ..sim.kernels import OK
from .base import CompiledLaw
from .closed_loop import SINGULAR_GJM, register_law
from .gains import per_joint
from .packed import PackedController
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
def target_motion_into(mf, mi, x, vw, pt, Rt, Vt, pe):
    """Target origin ``pt``, attitude ``Rt`` and twist ``Vt = [v of its origin; w]`` and the
    end-effector origins ``pe`` at the measured state ``x`` (views ``vw`` prepared at it).

    The twist follows arm 1 from the measured base twist (``x``'s ``[v_b; w_b]``, v of the
    base origin), as the plant's target frame does; it needs no zero-momentum assumption.
    """
    nb = mi[MI_NB]
    na = mi[MI_NA]
    Rw, pw, S = vw.Rw, vw.pw, vw.S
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


@exact
def tsismc_law(c, k, kg, x, ref, tau, log):
    """The torque ``tau_p`` of the module docstring at sample ``k`` (run sample ``kg``).
    Leaves the GJM at ``x`` in ``c.Jg`` (registered with ``fills_gjm``, so the loop does not
    compute it again) and returns a status."""
    p = c.params
    st = c.state
    mf, mi, _ = c.model
    n = tau.shape[0]
    na = st.pe.shape[0]
    nq = nq_of(n)
    h = c.dt
    q = x[:nq]
    prepare_views(mf, mi, q, c.vw)
    Jg = c.Jg
    if not gjm_into(mf, mi, q, c.vw, c.H1, c.H2, c.Jbm, Jg):
        return SINGULAR_GJM
    pt, pe, e, ed, a, w, xv, lu = st.pt, st.pe, st.e, st.ed, st.a, st.w, st.x, st.lu
    target_motion_into(mf, mi, x, c.vw, pt, st.rt, st.vt, pe)
    for i in range(n):
        for j in range(n):
            lu[i, j] = Jg[i, j]
    if not lu_factor(lu, st.piv):
        return SINGULAR_GJM
    D = st.hqd.shape[0]
    slot = kg % D
    for j in range(n):
        st.hqd[slot, j] = joint_rate(x, n, j)
    # Eq. 51's e: position, then the rotation vector of R_d R_t^T
    for i in range(3):
        e[i] = ref.x_p[k, i] - pt[i]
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
    o_s, o_e, o_f, o_n, o_t, _, _ = _log_columns(n)
    for i in range(6):
        st.e_prev[i] = e[i]
        k1 = p.k1[i]
        k2 = p.k2[i]
        # Eq. 29 on the task axes, grouped so that s(0) = 0 exactly
        s = (ed[i] - st.ed0[i]) + k1 * (e[i] - st.e0[i]) + k2 * st.int_e[i]
        y = s / p.phi[i]
        sat = y if abs(y) <= 1.0 else (1.0 if y > 0 else -1.0)
        a[i] = k1 * ed[i] + k2 * e[i] + p.g[i] * sat
        log[o_s + i] = s
        log[o_e + i] = e[i]
    # J_te a: the end-effector twist rates of a rigid target moving with a
    for b in range(na):
        rx, ry, rz = pe[b, 0] - pt[0], pe[b, 1] - pt[1], pe[b, 2] - pt[2]
        r0 = 6 * b
        w[r0] = a[0] + a[4] * rz - a[5] * ry
        w[r0 + 1] = a[1] + a[5] * rx - a[3] * rz
        w[r0 + 2] = a[2] + a[3] * ry - a[4] * rx
        w[r0 + 3] = a[3]
        w[r0 + 4] = a[4]
        w[r0 + 5] = a[5]
    lu_solve(lu, st.piv, w, False)  # J_g^-1 J_te a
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
        xv[j] = hb * (ref.qdd[k, j] + w[j]) + nhat
        log[o_n + j] = nhat
    # the end-effector wrench of tau*, reduced to the net wrench on the target (J_te^T)
    lu_solve(lu, st.piv, xv, True)
    fx = fy = fz = mx = my = mz = 0.0
    for b in range(na):
        r0 = 6 * b
        rx, ry, rz = pe[b, 0] - pt[0], pe[b, 1] - pt[1], pe[b, 2] - pt[2]
        ux, uy, uz = xv[r0], xv[r0 + 1], xv[r0 + 2]
        fx += ux
        fy += uy
        fz += uz
        mx += xv[r0 + 3] + ry * uz - rz * uy
        my += xv[r0 + 4] + rz * ux - rx * uz
        mz += xv[r0 + 5] + rx * uy - ry * ux
    wrench = (fx, fy, fz, mx, my, mz)
    for i in range(6):
        log[o_f + i] = wrench[i]
    # J_te^{T+} of that wrench: each arm 1/m of the force and of the moment about p_t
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
    nr = 6 * na
    for j in range(n):
        acc = 0.0
        for r in range(nr):
            acc += Jg[r, j] * w[r]
        tau[j] = acc
        st.htau[slot, j] = acc
        log[o_t + j] = acc
    return OK


register_law(TSISMCParams, tsismc_law, fills_gjm=True)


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


def tsismc_log_layout(n: int, m: int) -> dict[str, tuple[int, tuple[int, ...], str]]:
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
def _task_reference(mf, mi, X, vw, P, R, V, pe):
    """Target pose and twist of the states ``X`` (K, nq + nv) by :func:`target_motion_into`."""
    n = mi[MI_NB]
    for k in range(X.shape[0]):
        x = X[k]
        prepare_views(mf, mi, x[: nq_of(n)], vw)
        target_motion_into(mf, mi, x, vw, P[k], R[k], V[k], pe)


def target_motion(model: CompiledModel, states: np.ndarray) -> tuple[np.ndarray, ...]:
    """Target position (K, 3), attitude (K, 3, 3) and twist (K, 6) of the states ``[q; nu]``
    (K, nq + nv) on ``model``, as :func:`tsismc_law` measures them."""
    X = np.ascontiguousarray(states, dtype=float)
    K_ = X.shape[0]
    P, R, V = np.zeros((K_, 3)), np.zeros((K_, 3, 3)), np.zeros((K_, 6))
    vw = views(model.n_joints, model.n_arms, model.new_workspace())
    _task_reference(model.mf, model.mi, X, vw, P, R, V, np.zeros((model.n_arms, 3)))
    return P, R, V


def _six(value: Any, name: str) -> np.ndarray:
    """A task-space gain as a (6,) array, > 0 on every axis, or a ValueError naming it."""
    arr = per_joint(value, 6, f"{name} (one per task axis x, y, z, rx, ry, rz)", positive=False)
    if np.any(arr <= 0):
        raise ValueError(f"{name} must be > 0 on every task axis; got {arr.tolist()}")
    return arr


@dataclass
class TDETSISMC(PackedController):
    """TDE + integral sliding mode on the 6-D target pose error (see the module docstring),
    plus the PI internal-force loop (Eq. 39), ``tau = tau_p + tau_I``.

    Parameters
    ----------
    hbar : float or n floats
        Diagonal of Hbar [kg m^2] of the joint-space TDE (Table 3 by default).
    k1, k2 : float or 6 floats
        Surface gains per task axis x, y, z, rx, ry, rz [1/s], [1/s^2]; default Table 3's 20
        and 25 (those of joints 1 and 3-6) on every axis.
    g : float or 6 floats
        Switching gain [m/s^2, rad/s^2], a target acceleration.
    phi : float or 6 floats
        Boundary layer of ``sat(s / Phi)`` [m/s, rad/s]; default 0.005 with G = 1, i.e.
        G / Phi = 200 1/s (see :data:`PHI_TASK`).
    delay_steps : int
        ``delta`` in control periods (>= 1).
    tau_max : float or n floats, optional
        Torque limits (clipped and counted), off by default.
    """

    hbar: float | tuple[float, ...] = HBAR_PAPER
    k1: float | tuple[float, ...] = K1_TASK
    k2: float | tuple[float, ...] = K2_TASK
    g: float | tuple[float, ...] = G_TASK
    phi: float | tuple[float, ...] = PHI_TASK
    delay_steps: int = 1
    tau_max: float | tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.delay_steps, (int, np.integer)) or self.delay_steps < 1:
            raise ValueError(
                "TDETSISMC.delay_steps must be a whole number of control periods >= 1; got "
                f"{self.delay_steps!r}"
            )
        for attr, name in (("k1", "K1"), ("k2", "K2"), ("g", "G"), ("phi", "Phi")):
            _six(getattr(self, attr), name)
        super().__post_init__()

    def _bundles(self, n: int, m: int) -> tuple[Any, Any, int]:
        D = self.delay_steps + 2
        params = TSISMCParams(
            per_joint(self.hbar, n, "Hbar"), _six(self.k1, "K1"), _six(self.k2, "K2"),
            _six(self.g, "G"), _six(self.phi, "Phi"), int(self.delay_steps),
        )  # fmt: skip
        z = np.zeros
        state = TSISMCState(
            int_e=z(6), e0=z(6), ed0=z(6), e_prev=z(6), hqd=z((D, n)), htau=z((D, n)), e=z(6),
            ed=z(6), a=z(6), vt=z(6), pt=z(3), rt=z((3, 3)), pe=z((m, 3)), w=z(6 * m), x=z(n),
            lu=z((n, n)), piv=np.zeros(n, dtype=np.int64),
        )  # fmt: skip
        return params, state, D

    def _logs(self, n: int, m: int) -> dict[str, tuple[int, tuple[int, ...], str]]:
        return tsismc_log_layout(n, m)

    def compiled(self, plant: CompiledModel, dt: float, t: np.ndarray) -> CompiledLaw:
        """The law with the task-space reference rows added to the joint ones.

        Desired pose: the reference's target pose (what Eq. 51 compares with). Desired twist:
        the target twist of the planned motion (joint rates and the planned base twist,
        :func:`target_motion`), inertial whatever the trajectory's frame. The desired
        acceleration enters through the planned ``theta_ddot_d``.
        """
        law = super().compiled(plant, dt, t)
        if 6 * law.model.n_arms != law.model.n_joints:
            raise ValueError(
                "controller tsismc needs 6 joints per arm (a square GJM); the model has "
                f"{law.model.n_joints} joints on {law.model.n_arms} arms"
            )
        model, plan = law.model, self.reference
        if isinstance(plan, ReferencePlan):  # planned window by window: task rows per segment
            joint_rows = law.rows
            assert joint_rows is not None  # PackedController.compiled gives a plan's rows

            def rows(k0: int, count: int) -> Any:
                return _with_task_rows(joint_rows(k0, count), plan.rows(k0, count), model)

            law.rows = rows
        else:
            K_ = np.asarray(t).size
            law.ref = _with_task_rows(law.ref, plan, model, K_)
        return law


def _with_task_rows(joint: Any, ref: Any, model: CompiledModel, count: int | None = None) -> Any:
    """``joint`` (a :class:`.closed_loop.Ref`) with the task-space rows of the first ``count``
    samples of ``ref`` (a :class:`~spacecoop.planning.JointReference`; all of them by
    default): the target pose and twist of the planned motion."""
    K_ = ref.t.size if count is None else count
    X = np.concatenate([ref.base[:K_], ref.q[:K_], ref.base_twist[:K_], ref.qd[:K_]], axis=1)
    _, _, V = target_motion(model, X)
    R = _rotations(np.asarray(ref.target_quaternion[:K_], dtype=float))
    return joint._replace(
        x_p=np.ascontiguousarray(ref.target_position[:K_], dtype=float),
        x_r=np.ascontiguousarray(R), x_v=V,
    )  # fmt: skip


def _rotations(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices, row by row (K, 9), of unit quaternions (K, 4) (w, x, y, z):
    vectorised over the samples (a per-sample Python loop made the task rows cost ~20 % of
    a 10-s run), elementwise the same operations as the scalar formula."""
    w, x, y, z = quat.T
    return np.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ], axis=1)  # fmt: skip

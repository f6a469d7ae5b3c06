"""Compiled simulation loop: plant derivative, fixed-step integrators, sampling, checks.

State ``x = [q (7 + n); nu (6 + n)]`` (see :mod:`spacecoop.dynamics.tree`). The control
torque is held constant over each control period (zero-order hold); the period is split
into ``n_sub`` integrator steps.
"""

from __future__ import annotations

import math

from .._jit import borrowing
from ..dynamics.closed_chain_kernels import (
    constrained_dynamics,
    grasp_wrenches,
    internal_force,
    loop_error,
    target_rotation,
)
from ..dynamics.entry import prepare_views
from ..dynamics.kernels import configuration_rate, inertia_times

OK, BAD_TORQUE, BLOWUP, LOOP_OPEN, SINGULAR, NOT_PD = 0, 1, 2, 3, 4, 5


@borrowing
def friction_torque(kind, fp, qd, out):
    """``tau_f`` of Eq. 52a (kind 1) or 52b (kind 2) into ``out``; kind 0 gives zeros."""
    n = qd.shape[0]
    for j in range(n):
        w = qd[j]
        if kind == 1:
            out[j] = fp[j, 0] * w
        elif kind == 2:
            out[j] = fp[j, 0] * w + (fp[j, 1] + fp[j, 2] / math.cosh(fp[j, 4] * w)) * math.tanh(
                fp[j, 3] * w
            )
        else:
            out[j] = 0.0


@borrowing
def disturbance_torque(t, amp, dw, dph, out):
    """``tau_d(t)`` of Eq. 53 into ``out``."""
    s = 0.0
    for i in range(dw.shape[0]):
        s += math.sin(dw[i] * t + dph[i])
    for j in range(out.shape[0]):
        out[j] = amp[j] * s


@borrowing
def derivative(mf, mi, clf, x, t, tau, alpha, beta, fk_, fp, amp, dw, dph, vw, gen, lam, dx):
    """``dx = f(x)`` of the closed chain under joint torques ``tau``; returns a status code."""
    nb = mi[0]
    nq = 7 + nb
    nv = 6 + nb
    q = x[:nq]
    v = x[nq:]
    prepare_views(mf, mi, q, vw)
    tf = gen[nv : nv + nb]
    td = gen[nv + nb : nv + 2 * nb]
    friction_torque(fk_, fp, v[6:], tf)
    disturbance_torque(t, amp, dw, dph, td)
    g = gen[:nv]
    for i in range(6):
        g[i] = 0.0
    for j in range(nb):
        g[6 + j] = tau[j] - tf[j] - td[j]
    a = dx[nq:]
    status = constrained_dynamics(mf, mi, clf, q, v, g, alpha, beta, vw, a, lam)
    if status == 1:
        return NOT_PD
    if status == 2:
        return SINGULAR
    configuration_rate(q, v[:6], v[6:], dx[:nq])
    return OK


@borrowing
def rot_to_quat(R, out):
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method), w >= 0."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        w, x, y, z = (
            0.25 * s,
            (R[2, 1] - R[1, 2]) / s,
            (R[0, 2] - R[2, 0]) / s,
            (R[1, 0] - R[0, 1]) / s,
        )
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        w, x, y, z = (
            (R[2, 1] - R[1, 2]) / s,
            0.25 * s,
            (R[0, 1] + R[1, 0]) / s,
            (R[0, 2] + R[2, 0]) / s,
        )
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        w, x, y, z = (
            (R[0, 2] - R[2, 0]) / s,
            (R[0, 1] + R[1, 0]) / s,
            0.25 * s,
            (R[1, 2] + R[2, 1]) / s,
        )
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        w, x, y, z = (
            (R[1, 0] - R[0, 1]) / s,
            (R[0, 2] + R[2, 0]) / s,
            (R[1, 2] + R[2, 1]) / s,
            0.25 * s,
        )
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    out[0], out[1], out[2], out[3] = w, x, y, z


@borrowing
def record(mf, mi, clf, x, lam, vw, W, WI, pt, qt, Vt, h, pe):
    """Outputs at a sample, from the derivative evaluation just done at ``x`` (same views).

    Fills wrenches ``W`` and internal force ``WI`` (m, 6), target position/quaternion/twist,
    momentum ``h`` (6); returns the largest grasp position error [m].
    """
    nb = mi[0]
    na = mi[1]
    nq = 7 + nb
    q = x[:nq]
    Rw, pw, V, Im, Ih, Ib, sc = vw[0], vw[1], vw[3], vw[7], vw[8], vw[9], vw[24]
    a = vw[15]  # constrained_dynamics leaves nu_dot in t2
    grasp_wrenches(mf, mi, q, a, lam, vw, W, pe, pt, Vt)
    internal_force(W, pe, pt, WI)
    tmp = sc[40:46]
    for i in range(6):
        h[i] = 0.0
    for b in range(nb + 1):
        inertia_times(Im[b], Ih[b], Ib[b], V[b], tmp)
        for i in range(6):
            h[i] += tmp[i]
    Rt = sc[46:55].reshape((3, 3))
    target_rotation(mf, mi, Rw, Rt)
    rot_to_quat(Rt, qt)
    err = 0.0
    e = sc[55:61]
    for arm in range(1, na):
        err = max(err, loop_error(mi, Rw, pw, clf, arm, e))
    return err


@borrowing
def _axpy(out, x, h, k):
    for i in range(out.shape[0]):
        out[i] = x[i] + h * k[i]


@borrowing
def step(
    mf, mi, clf, x, t, h, tau, alpha, beta, fk_, fp, amp, dw, dph, vw, gen, lam, K, xt, method
):
    """One integrator step of size ``h`` in place (``K``: (4, nx) stage buffer, ``K[0]``
    already holds f(x, t)). ``method`` 0: classic RK4; 1: Heun (explicit trapezoid, RK2).
    Renormalises the base quaternion. Returns a status code."""
    nx = x.shape[0]
    if method == 0:
        _axpy(xt, x, 0.5 * h, K[0])
        s = derivative(
            mf,
            mi,
            clf,
            xt,
            t + 0.5 * h,
            tau,
            alpha,
            beta,
            fk_,
            fp,
            amp,
            dw,
            dph,
            vw,
            gen,
            lam,
            K[1],
        )
        if s != OK:
            return s
        _axpy(xt, x, 0.5 * h, K[1])
        s = derivative(
            mf,
            mi,
            clf,
            xt,
            t + 0.5 * h,
            tau,
            alpha,
            beta,
            fk_,
            fp,
            amp,
            dw,
            dph,
            vw,
            gen,
            lam,
            K[2],
        )
        if s != OK:
            return s
        _axpy(xt, x, h, K[2])
        s = derivative(
            mf, mi, clf, xt, t + h, tau, alpha, beta, fk_, fp, amp, dw, dph, vw, gen, lam, K[3]
        )
        if s != OK:
            return s
        for i in range(nx):
            x[i] += h / 6.0 * (K[0, i] + 2.0 * K[1, i] + 2.0 * K[2, i] + K[3, i])
    else:
        _axpy(xt, x, h, K[0])
        s = derivative(
            mf, mi, clf, xt, t + h, tau, alpha, beta, fk_, fp, amp, dw, dph, vw, gen, lam, K[1]
        )
        if s != OK:
            return s
        for i in range(nx):
            x[i] += 0.5 * h * (K[0, i] + K[1, i])
    nrm = math.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5] + x[6] * x[6])
    for i in range(3, 7):
        x[i] /= nrm
    return OK

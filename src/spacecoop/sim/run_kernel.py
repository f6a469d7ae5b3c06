"""The compiled run loop: control law, internal-force loop, integration and recording.

Sample k (global index ``k0 + k``) holds the state at ``t_k``, the torque applied over
``[t_k, t_k + dt)`` (zero-order hold) and the wrenches under that torque.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import kernel
from ..control.kernels import (
    KIND_PACKED,
    PI_ALGEBRAIC,
    PI_OFF,
    control_law,
    gjm_transpose_times,
    limit_torques,
    pi_update,
)
from ..dynamics.closed_chain_kernels import grasp_wrenches, internal_force
from ..dynamics.kernels import views
from .kernels import BAD_TORQUE, BLOWUP, LOOP_OPEN, OK, derivative, record, step


@kernel
def run(
    mf, mi, clf, x, k0, dt, n_sub, n_steps, method, alpha, beta,
    fk_, fp, amp, dw, dph,
    ckind, cmf, cmi, cclf, cp, cs, ref, wi_prev,
    loop_tol, blowup, ws, cws,
    T, X, TAU, W, WI, PT, QT, VT, H, LC, LOG,
):  # fmt: skip
    """Run ``n_steps`` control periods from ``x`` (modified in place); fill the sample arrays.

    ``ref`` is the whole reference table (indexed by the global sample); ``wi_prev`` (6m)
    carries the last measured internal force across calls. Returns ``(k_done, status)``.
    """
    nb = mi[0]
    na = mi[1]
    nx = x.shape[0]
    nm = 6 * na
    gen = np.zeros(6 + 3 * nb)
    lam = np.zeros(6 * max(na - 1, 0))
    Kst = np.zeros((4, nx))
    xt = np.zeros(nx)
    pe = np.zeros((na, 3))
    pt = np.zeros(3)
    Vt = np.zeros(6)
    Wg = np.zeros((na, 6))
    WIg = np.zeros((na, 6))
    tau = np.zeros(nb)
    u = np.zeros(nm)
    ef = np.zeros(nm)
    g = np.zeros(nm)
    Jg = np.zeros((nm, nb))
    H1 = np.zeros((6, 6))
    H2 = np.zeros((6, nb))
    Jbm = np.zeros((6, nb))
    vw = views(nb, na, ws)
    cvw = views(cmi[0], cmi[1], cws)
    packed = ckind == KIND_PACKED
    h = dt / n_sub
    for k in range(n_steps):
        kg = k0 + k
        t = kg * dt
        s = control_law(
            ckind, cmf, cmi, cclf, cp, cs, kg, t, dt, x, ref, cvw, Jg, H1, H2, Jbm, tau, LOG[k]
        )
        if s != OK:
            return k, s
        for j in range(nb):
            if not math.isfinite(tau[j]):
                return k, BAD_TORQUE
        reuse = False
        if packed and int(cp[5]) != PI_OFF:
            if int(cp[5]) == PI_ALGEBRAIC:
                # the internal force tau_p alone would produce at this instant
                s = derivative(
                    mf, mi, clf, x, t, tau, alpha, beta, fk_, fp, amp, dw, dph, vw, gen, lam,
                    Kst[0],
                )  # fmt: skip
                if s != OK:
                    return k, s
                grasp_wrenches(mf, mi, x[: 7 + nb], vw[15], lam, vw, Wg, pe, pt, Vt)
                internal_force(Wg, pe, pt, WIg)
                for a in range(na):
                    for i in range(6):
                        g[6 * a + i] = WIg[a, i]
            else:
                for c in range(nm):
                    g[c] = wi_prev[c]
            pi_update(cp, cs, g, dt, u, ef)
            if int(cp[5]) == PI_ALGEBRAIC:
                # keep u internal at the current geometry (pe, pt of the evaluation above):
                # then J_g^T u moves nothing and adds exactly u to the internal force
                for a in range(na):
                    for i in range(6):
                        Wg[a, i] = u[6 * a + i]
                internal_force(Wg, pe, pt, WIg)
                for a in range(na):
                    for i in range(6):
                        u[6 * a + i] = WIg[a, i]
            for j in range(nb):
                LOG[k, 3 * nb + j] = tau[j]
            gjm_transpose_times(Jg, u, tau, True)
            for j in range(nb):
                LOG[k, 3 * nb + j] = tau[j] - LOG[k, 3 * nb + j]
            for c in range(nm):
                LOG[k, 4 * nb + c] = ef[c]
            # with the controller's kinematics equal to the plant's, J_g^T u = J_m^T u is an
            # internal load: accelerations and the other wrenches are those under tau_p, so
            # the evaluation above is the first RK4 stage (saves one derivative per period)
            reuse = int(cp[5]) == PI_ALGEBRAIC and cp[11] == 1.0 and cp[9] == 0.0
        if packed and not reuse:
            limit_torques(cp, cs, tau)
        if not reuse:
            s = derivative(
                mf, mi, clf, x, t, tau, alpha, beta, fk_, fp, amp, dw, dph, vw, gen, lam, Kst[0]
            )
            if s != OK:
                return k, s
        err = record(mf, mi, clf, x, lam, vw, W[k], WI[k], PT[k], QT[k], VT[k], H[k], pe)
        if reuse:
            for a in range(na):
                for i in range(6):
                    W[k, a, i] += u[6 * a + i]
                    WI[k, a, i] += u[6 * a + i]
        for a in range(na):
            for i in range(6):
                wi_prev[6 * a + i] = WI[k, a, i]
        T[k] = t
        for i in range(nx):
            X[k, i] = x[i]
        for j in range(nb):
            TAU[k, j] = tau[j]
        LC[k] = err
        if not err <= loop_tol:
            return k + 1, LOOP_OPEN
        for sub in range(n_sub):
            if sub > 0:
                s = derivative(
                    mf,
                    mi,
                    clf,
                    x,
                    t + sub * h,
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
                    Kst[0],
                )
                if s != OK:
                    return k + 1, s
            s = step(
                mf,
                mi,
                clf,
                x,
                t + sub * h,
                h,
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
                Kst,
                xt,
                method,
            )
            if s != OK:
                return k + 1, s
        for i in range(nx):
            if not (math.isfinite(x[i]) and abs(x[i]) < blowup):
                return k + 1, BLOWUP
    return n_steps, OK

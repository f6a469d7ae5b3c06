"""Compiled control laws, dispatched on an integer kind inside the simulation loop.

Every law reads the sampled measurement (state ``x`` at ``t_k``), the reference table
``ref`` (row k: ``theta_d, theta_dot_d, theta_ddot_d, tau_ff``, each n wide), may update its
own state ``cs``, writes the trajectory torques into ``tau`` and its internals into ``log``
(one row of the result's controller datasets). ``cmf, cmi, cclf`` are the controller's own
model (it may differ from the plant's); laws that need the GJM leave it in ``Jg``.

Packed parameters ``cp`` (see :mod:`.packing` for the writer)::

    header (16): n, switching (0 sign, 1 sat, 2 fuzzy, 3 none), Phi, delay d, estimator
                 (0 velocity, 1 position), PI mode (0 off, 1 algebraic, 2 causal), fuzzy
                 sets p, fuzzy width sigma, arms m, torque limit on, family (0 TDE,
                 1 CTC, 2 PD), reserved...
    Hbar (n), K1 (n), K2 (n), G (n), Lambda1 (n), Lambda2 (n), tau_max (n),
    centres (p), Kp (6m), Ki (6m), f_Id (6m)

State ``cs``: integral of e (n), e(0) (n), e_dot(0) (n), previous e (n), fuzzy weights r
(n x p), PI integral z (6m), histories of theta, theta_dot, tau_p (3 x D x n, D = d + 2),
torque-limit hits (1).

Kinds: -1 given torque (``cp[:n]``, the Python-controller path), 0 zero torque,
1 joint PD (``cp = [Kp (n), Kd (n)]``, tracks ``ref``), 2 the packed family above.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import kernel
from ..dynamics.closed_chain_kernels import constrained_dynamics
from ..dynamics.entry import gjm_into, prepare_views

KIND_GIVEN, KIND_ZERO, KIND_PD, KIND_PACKED = -1, 0, 1, 2
SW_SIGN, SW_SAT, SW_FUZZY, SW_NONE = 0, 1, 2, 3
PI_OFF, PI_ALGEBRAIC, PI_CAUSAL = 0, 1, 2
FAMILY_TDE, FAMILY_CTC, FAMILY_PD = 0, 1, 2
HEADER = 16
BAD_KIND, SINGULAR_GJM = 9, 10


@kernel
def offsets(cp):
    """Offsets of the packed blocks (see module docstring)."""
    n = int(cp[0])
    p = int(cp[6])
    m = int(cp[8])
    o_hbar = HEADER
    o_c = HEADER + 7 * n
    o_kp = o_c + p
    return n, p, m, o_hbar, o_c, o_kp


@kernel
def state_offsets(cp):
    """Offsets in the state array: int e, e0, ed0, e_prev, r, z, hist, hits; and D."""
    n = int(cp[0])
    p = int(cp[6])
    m = int(cp[8])
    d = int(cp[3])
    D = d + 2
    o_r = 4 * n
    o_z = o_r + n * p
    o_h = o_z + 6 * m
    o_hits = o_h + 3 * D * n
    return o_r, o_z, o_h, o_hits, D


def state_size(n: int, p: int, m: int, d: int) -> int:
    """Length of ``cs`` for the packed family."""
    return 4 * n + n * p + 6 * m + 3 * (d + 2) * n + 1


@kernel
def fuzzy_basis(s, centres, sigma, out):
    """Normalised Gaussian basis of Eq. 35-36 for one joint's sliding variable ``s``.

    ``mu_l = exp(-(s - c_l)^2 / (2 sigma^2))``, ``P_l = mu_l / sum mu``. The sum is
    computed relative to the largest membership so that it never underflows to zero far
    outside the centres (there the basis tends to the outermost set, one-hot).
    """
    p = centres.shape[0]
    best = 1e300
    for l in range(p):
        z = (s - centres[l]) / sigma
        q = 0.5 * z * z
        out[l] = q
        if q < best:
            best = q
    tot = 0.0
    for l in range(p):
        out[l] = math.exp(-(out[l] - best))
        tot += out[l]
    for l in range(p):
        out[l] /= tot


@kernel
def tde_law(cp, cs, kg, dt, x, ref, tau, log):
    """TDE + integral sliding mode with sign/sat/fuzzy switching (Eq. 23-38).

    ``tau_p = Hbar (theta_ddot_d + K1 e_dot + K2 e) + N_hat + switching``, with the integral
    sliding surface ``s = e_dot + K1 e + K2 int e - K1 e(0) - e_dot(0)`` (Eq. 29, s(0) = 0)
    and the TDE ``N_hat = tau_p(t - delta) - Hbar theta_ddot(t - delta)`` (Eq. 25).
    """
    n, p, m, oh, oc, okp = offsets(cp)
    o_r, o_z, o_h, o_hits, D = state_offsets(cp)
    sw = int(cp[1])
    phi = cp[2]
    d = int(cp[3])
    est = int(cp[4])
    nq = 7 + n
    slot = kg % D
    for j in range(n):
        cs[o_h + slot * n + j] = x[7 + j]  # theta history
        cs[o_h + (D + slot) * n + j] = x[nq + 6 + j]  # theta_dot history
    have = kg - d >= 0 if est == 0 else kg - d - 1 >= 0
    s1 = (kg - d) % D
    s0 = (kg - d - 1) % D
    s2 = (kg - d + 1) % D
    for j in range(n):
        thd = ref[kg, j]
        thdd = ref[kg, n + j]
        thddd = ref[kg, 2 * n + j]
        e = thd - x[7 + j]
        ed = thdd - x[nq + 6 + j]
        if kg == 0:
            cs[n + j] = e
            cs[2 * n + j] = ed
            cs[j] = 0.0
        else:
            cs[j] += 0.5 * dt * (e + cs[3 * n + j])  # trapezoidal integral of e
        cs[3 * n + j] = e
        hbar = cp[oh + j]
        k1 = cp[oh + n + j]
        k2 = cp[oh + 2 * n + j]
        # grouped so that s(0) = 0 exactly, not to round-off (Eq. 29)
        s = (ed - cs[2 * n + j]) + k1 * (e - cs[n + j]) + k2 * cs[j]
        if have:
            if est == 0:
                # forward difference over the period the torque acted (zero-order hold)
                acc = (cs[o_h + (D + s2) * n + j] - cs[o_h + (D + s1) * n + j]) / dt
                told = cs[o_h + (2 * D + s1) * n + j]
            else:
                th2 = cs[o_h + s2 * n + j]
                th1 = cs[o_h + s1 * n + j]
                th0 = cs[o_h + s0 * n + j]
                acc = (th2 - 2.0 * th1 + th0) / (dt * dt)
                told = 0.5 * (cs[o_h + (2 * D + s0) * n + j] + cs[o_h + (2 * D + s1) * n + j])
            nhat = told - hbar * acc
        else:
            # warm start from the nominal model until delta of history exists
            nhat = ref[kg, 3 * n + j] - hbar * thddd
        u = hbar * (thddd + k1 * ed + k2 * e) + nhat
        if sw == SW_SIGN:
            g = cp[oh + 3 * n + j]
            u += g * (1.0 if s > 0 else (-1.0 if s < 0 else 0.0))
        elif sw == SW_SAT:
            g = cp[oh + 3 * n + j]
            y = s / phi
            u += g * (y if abs(y) <= 1.0 else (1.0 if y > 0 else -1.0))
        elif sw == SW_FUZZY:
            l1 = cp[oh + 4 * n + j]
            l2 = cp[oh + 5 * n + j]
            P = log[4 * n + 6 * m + n * p : 4 * n + 6 * m + n * p + p]  # scratch tail
            fuzzy_basis(s, cp[oc : oc + p], cp[7], P)
            f = 0.0
            for l in range(p):
                f += cs[o_r + j * p + l] * P[l]
            u += l1 * f + l2 * s
            # adaptive law r_dot = s P(s) (Eq. 37 / 38b), explicit Euler at the period
            for l in range(p):
                cs[o_r + j * p + l] += dt * s * P[l]
                log[4 * n + 6 * m + j * p + l] = cs[o_r + j * p + l]
        tau[j] = u
        cs[o_h + (2 * D + slot) * n + j] = u
        log[j] = s
        log[n + j] = nhat
        log[2 * n + j] = u


@kernel
def ctc_law(cp, cmf, cmi, cclf, kg, x, ref, cvw, tau, log):
    """Computed torque on the controller's nominal closed chain (baseline).

    ``theta_ddot* = theta_ddot_d + Kd e_dot + Kp e`` (Kd, Kp in the K1, K2 slots); the
    joint accelerations are affine in the torques, ``theta_ddot = A tau + b``, with ``A`` and
    ``b`` from n + 1 closed-chain solves of the nominal model, and ``tau_p`` is the
    least-squares (minimum-norm) solution, which carries no internal force.
    """
    n = tau.shape[0]
    nq = 7 + n
    nv = 6 + n
    oh = HEADER
    q = x[:nq]
    v = x[nq:]
    prepare_views(cmf, cmi, q, cvw)
    g = np.zeros(nv)
    a = np.zeros(nv)
    lam = np.zeros(6 * max(cmi[1] - 1, 0))
    b = np.zeros(n)
    A = np.zeros((n, n))
    if constrained_dynamics(cmf, cmi, cclf, q, v, g, 0.0, 0.0, cvw, a, lam) != 0:
        return SINGULAR_GJM
    for i in range(n):
        b[i] = a[6 + i]
    for j in range(n):
        g[6 + j] = 1.0
        if constrained_dynamics(cmf, cmi, cclf, q, v, g, 0.0, 0.0, cvw, a, lam) != 0:
            return SINGULAR_GJM
        g[6 + j] = 0.0
        for i in range(n):
            A[i, j] = a[6 + i] - b[i]
    rhs = np.zeros(n)
    for i in range(n):
        e = ref[kg, i] - x[7 + i]
        ed = ref[kg, n + i] - x[nq + 6 + i]
        rhs[i] = ref[kg, 2 * n + i] + cp[oh + n + i] * ed + cp[oh + 2 * n + i] * e - b[i]
        log[i] = e
    sol = np.linalg.lstsq(A, rhs, 1e-10)[0]
    for i in range(n):
        tau[i] = sol[i]
        log[2 * n + i] = sol[i]
    return 0


@kernel
def gjm_transpose_times(Jg, u, out, add):
    """``out (+)= J_g^T u``."""
    nr, n = Jg.shape
    for j in range(n):
        acc = 0.0
        for r in range(nr):
            acc += Jg[r, j] * u[r]
        out[j] = out[j] + acc if add else acc


@kernel
def pi_update(cp, cs, g, dt, u, ef):
    """Internal-force PI of Eq. 39; ``g`` the internal force the loop sees, ``u`` the
    internal wrench to apply (``tau_I = J_g^T u``), ``ef`` the resulting error.

    Algebraic mode: ``g`` is the internal force that ``tau_p`` alone produces; since an
    internal ``u`` adds to it exactly (rigid grasp), the loop ``u = f_Id + Kp e + Ki int e``
    with ``e = f_Id - (g + u)`` is solved in closed form (backward-Euler integral).
    Causal mode: ``g`` is the previous sample's measured internal force.
    """
    n, p, m, oh, oc, okp = offsets(cp)
    o_r, o_z, o_h, o_hits, D = state_offsets(cp)
    mode = int(cp[5])
    nm = 6 * m
    for c in range(nm):
        kp = cp[okp + c]
        ki = cp[okp + nm + c]
        fd = cp[okp + 2 * nm + c]
        z = cs[o_z + c]
        if mode == PI_ALGEBRAIC:
            uc = (fd + (kp + ki * dt) * (fd - g[c]) + ki * z) / (1.0 + kp + ki * dt)
            e = fd - g[c] - uc
            cs[o_z + c] = z + dt * e
        else:
            e = fd - g[c]
            cs[o_z + c] = z + dt * e
            uc = fd + kp * e + ki * cs[o_z + c]
        u[c] = uc
        ef[c] = e


@kernel
def limit_torques(cp, cs, tau):
    """Clip to +-tau_max when the limit is on; count the clipped samples in the state."""
    if cp[9] == 0.0:
        return
    n, p, m, oh, oc, okp = offsets(cp)
    o_r, o_z, o_h, o_hits, D = state_offsets(cp)
    hit = False
    for j in range(n):
        tm = cp[oh + 6 * n + j]
        if tau[j] > tm:
            tau[j] = tm
            hit = True
        elif tau[j] < -tm:
            tau[j] = -tm
            hit = True
    if hit:
        cs[o_hits] += 1.0


@kernel
def control_law(kind, cmf, cmi, cclf, cp, cs, kg, t, dt, x, ref, cvw, Jg, H1, H2, Jbm, tau, log):
    """Trajectory torques ``tau`` (tau_p) of law ``kind`` at global sample ``kg``.

    For the packed family the controller model's GJM at the measured state is left in
    ``Jg`` (the internal-force loop uses it). Returns 0 or an error code.
    """
    n = tau.shape[0]
    nq = 7 + n
    if kind == KIND_GIVEN:
        for j in range(n):
            tau[j] = cp[j]
    elif kind == KIND_ZERO:
        for j in range(n):
            tau[j] = 0.0
    elif kind == KIND_PD:
        for j in range(n):
            e = ref[kg, j] - x[7 + j]
            ed = ref[kg, n + j] - x[nq + 6 + j]
            tau[j] = cp[j] * e + cp[n + j] * ed
            log[j] = e
    elif kind == KIND_PACKED:
        family = int(cp[10])
        if family == FAMILY_TDE:
            tde_law(cp, cs, kg, dt, x, ref, tau, log)
        elif family == FAMILY_CTC:
            s = ctc_law(cp, cmf, cmi, cclf, kg, x, ref, cvw, tau, log)
            if s != 0:
                return s
        elif family == FAMILY_PD:
            oh = HEADER
            for j in range(n):
                e = ref[kg, j] - x[7 + j]
                ed = ref[kg, n + j] - x[nq + 6 + j]
                tau[j] = cp[oh + 2 * n + j] * e + cp[oh + n + j] * ed
                log[2 * n + j] = tau[j]
        else:
            return BAD_KIND
        if int(cp[5]) != PI_OFF:
            q = x[:nq]
            prepare_views(cmf, cmi, q, cvw)
            if not gjm_into(cmf, cmi, q, cvw, H1, H2, Jbm, Jg):
                return SINGULAR_GJM
    else:
        return BAD_KIND
    return 0


def log_layout(n: int, p: int, m: int) -> dict[str, tuple[int, tuple[int, ...], str]]:
    """Logged internals of the packed family: name -> (offset, shape, unit)."""
    return {
        "s": (0, (n,), "rad/s"),
        "N_hat": (n, (n,), "N m"),
        "tau_p": (2 * n, (n,), "N m"),
        "tau_I": (3 * n, (n,), "N m"),
        "e_f": (4 * n, (6 * m,), "N, N m"),
        "r": (4 * n + 6 * m, (n, p), "N m s/rad"),
    }


def log_width(n: int, p: int, m: int) -> int:
    """Log row width including the fuzzy scratch tail (p floats)."""
    return 4 * n + 6 * m + n * p + p

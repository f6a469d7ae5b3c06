"""Compiled kernels of the free-floating tree: kinematics, momentum, GJM, RNEA, CRBA.

Everything here is numba ``nopython`` code on flat arrays (see :mod:`.layout`); nothing
allocates: callers pass a scratch array ``ws`` from which :func:`views` carves the per-body
buffers. The sparse ``L^T L`` factorisation of the mass matrix is in :mod:`.factor`.

Conventions
-----------
All spatial quantities are expressed in the inertial frame and referred to the inertial
origin O (Featherstone's "ground coordinates"), linear part first:

* motion  ``V = [v_O; w]`` -- ``v_O`` is the velocity of the body point at O, so the
  velocity of a point p is ``v_O + w x p``;
* force   ``F = [f; n_O]`` -- ``n_O`` is the moment about O;
* a revolute joint of axis ``z`` through ``p`` has ``s = [p x z; z]``.

In these coordinates velocities and accelerations propagate without transforms
(``V_k = V_parent + s_k qd_k``), which is what makes the kernels short. The base's
generalized velocity is ``nu_b = [v_b; w]``: the velocity of the base frame origin and the
angular velocity, both in the inertial frame (paper Section 2). Its acceleration
``[dv_b/dt; dw/dt]`` is the classical one, so the base position integrates as ``p' = v_b``.

A spatial inertia is kept as ``(m, h, Ib)`` with ``h = m c`` (c the CoM) and
``Ib = I_c + m (|c|^2 E - c c^T)`` the rotational inertia about O:
``I V = [m v - h x w; h x v + Ib w]``.
"""

from __future__ import annotations

import math

from .._jit import borrowing, inlined, kernel

# the L^T L factorisation lives in .factor; re-exported so ``kernels.ltl`` etc. keep working
from .factor import (  # noqa: F401
    chain_start,
    dof_parent,
    ltl,
    ltl_solve,
    ltl_solve_lower,
    ltl_solve_upper,
)
from .layout import (
    A_PEE,
    A_REE,
    B_COM,
    B_ICOM,
    B_MASS,
    L_PTREE,
    L_RTREE,
    MI_NA,
    MI_NB,
    Q_BASE,
    Q_QUAT,
    T_PG,
    V_ANG,
    V_BASE,
    Data,
    arm_end,
    arm_offset,
    base_position,
    base_quaternion,
    body_inertia_offset,
    joint_angle,
    link_offset,
    m3,
    nv_of,
    parent,
    target_offset,
    v3,
)
from .rotations import quat_to_rot

#: Compiled into each caller (:data:`.._jit.inlined`): reference counted in :func:`views`,
#: not in :func:`views_borrowed`.
_inlined = inlined


@_inlined
def _carve(nb, na, ws):
    """Carve the per-call buffers out of ``ws`` (see :func:`.layout.ws_size`) as a
    :class:`.layout.Data`.

    Buffers of one shape are carved with a single reshape (each reshape costs ~20 ns in
    numba, and this runs once per kernel call).
    """
    n1 = nb + 1
    nv = nv_of(nb)
    nc = 6 * max(na - 1, 0)
    o = 0
    B33 = ws[o : o + 27 * n1].reshape((3, n1, 3, 3))
    o += 27 * n1
    B6 = ws[o : o + 30 * n1].reshape((5, n1, 6))
    o += 30 * n1
    B3 = ws[o : o + 9 * n1].reshape((3, n1, 3))
    o += 9 * n1
    B1 = ws[o : o + 2 * n1].reshape((2, n1))
    o += 2 * n1
    M = ws[o : o + nv * nv].reshape((nv, nv))
    o += nv * nv
    T = ws[o : o + 2 * nv].reshape((2, nv))
    o += 2 * nv
    JY = ws[o : o + 2 * nc * nv].reshape((2, nc, nv))
    o += 2 * nc * nv
    Sc = ws[o : o + nc * nc].reshape((nc, nc))
    o += nc * nc
    lam_rhs = ws[o : o + nc]
    o += nc
    sc = ws[o : o + 64]
    Rw, Ib, Cb = B33[0], B33[1], B33[2]
    S, V, A, F, Ab = B6[0], B6[1], B6[2], B6[3], B6[4]
    pw, Ih, Ch = B3[0], B3[1], B3[2]
    Im, Cm = B1[0], B1[1]
    return Data(
        Rw, pw, S, V, A, F, Ab, Im, Ih, Ib, Cm, Ch, Cb, M,
        T[0], T[1], JY[0], JY[1], Sc, lam_rhs, sc,
    )  # fmt: skip


@kernel
def views(nb, na, ws):
    """The :class:`.layout.Data` views of ``ws`` (reference counted: callable from Python
    and from any kernel; the views keep ``ws`` alive)."""
    return _carve(nb, na, ws)


@borrowing
def views_borrowed(nb, na, ws):
    """:func:`views` without reference counting, for ``@borrowing`` callers only (the per-call
    entry points of :mod:`.percall`): carving the 25 views with their incref/decref pairs
    cost about as much as the forward kinematics. Never call it from Python or a
    reference-counted kernel (the views would not hold ``ws``)."""
    return _carve(nb, na, ws)


@borrowing
def configuration_rate(q, vb, qd, out):
    """``q_dot = [v_b; 0.5 [0; w] (x) quat; theta_dot]`` into ``out`` (nq).

    ``vb = [v_b; w]`` is the base twist (w in the inertial frame, so the quaternion rate
    multiplies from the left) and ``qd`` the joint rates.
    """
    out[0] = vb[0]
    out[1] = vb[1]
    out[2] = vb[2]
    qw, qx, qy, qz = base_quaternion(q)
    wx, wy, wz = vb[V_ANG], vb[V_ANG + 1], vb[V_ANG + 2]
    out[Q_QUAT] = 0.5 * (-wx * qx - wy * qy - wz * qz)
    out[Q_QUAT + 1] = 0.5 * (qw * wx + wy * qz - wz * qy)
    out[Q_QUAT + 2] = 0.5 * (qw * wy + wz * qx - wx * qz)
    out[Q_QUAT + 3] = 0.5 * (qw * wz + wx * qy - wy * qx)
    for j in range(qd.shape[0]):
        out[Q_BASE + j] = qd[j]


@borrowing
def fk(mf, mi, q, Rw, pw):
    """Kernel-frame poses of the base (row 0) and every link, inertial frame."""
    nb = mi[MI_NB]
    quat_to_rot(*base_quaternion(q), Rw[0])
    pw[0, 0] = q[0]
    pw[0, 1] = q[1]
    pw[0, 2] = q[2]
    for k in range(nb):
        par = parent(mi, k)
        o = link_offset(k) + L_RTREE
        op = link_offset(k) + L_PTREE
        c = math.cos(joint_angle(q, k))
        s = math.sin(joint_angle(q, k))
        for i in range(3):
            r0 = Rw[par, i, 0]
            r1 = Rw[par, i, 1]
            r2 = Rw[par, i, 2]
            # row i of R_parent R_tree
            j0 = r0 * mf[m3(o, 0, 0)] + r1 * mf[m3(o, 1, 0)] + r2 * mf[m3(o, 2, 0)]
            j1 = r0 * mf[m3(o, 0, 1)] + r1 * mf[m3(o, 1, 1)] + r2 * mf[m3(o, 2, 1)]
            j2 = r0 * mf[m3(o, 0, 2)] + r1 * mf[m3(o, 1, 2)] + r2 * mf[m3(o, 2, 2)]
            Rw[k + 1, i, 0] = c * j0 + s * j1
            Rw[k + 1, i, 1] = c * j1 - s * j0
            Rw[k + 1, i, 2] = j2
            pw[k + 1, i] = pw[par, i] + r0 * mf[v3(op, 0)] + r1 * mf[v3(op, 1)] + r2 * mf[v3(op, 2)]


@_inlined
def _point_of(Rw, pw, body, mf, o, p):
    """``p = pw[body] + Rw[body] mf[o:o+3]``: a point fixed on kernel body ``body`` at the
    body-frame offset stored at ``mf[o]``, inertial."""
    for i in range(3):
        acc = pw[body, i]
        for j in range(3):
            acc += Rw[body, i, j] * mf[v3(o, j)]
        p[i] = acc


@_inlined
def ee_origin(mf, mi, Rw, pw, a, p):
    """Origin of arm ``a``'s end-effector frame (inertial) into ``p`` (3), from the kernel
    frames of :func:`fk`. Compiled into each caller, with its floating-point options."""
    # the arm's last link's body index and its end-effector offset
    _point_of(Rw, pw, arm_end(mi, a), mf, arm_offset(mi[MI_NB], a) + A_PEE, p)


@_inlined
def target_origin(mf, mi, Rw, pw, p):
    """Origin of the target frame (inertial) into ``p`` (3): arm 1's last kernel frame and
    its grasp offset, as :func:`ee_origin` does for an end effector."""
    _point_of(Rw, pw, arm_end(mi, 0), mf, target_offset(mi[MI_NB], mi[MI_NA]) + T_PG, p)


@_inlined
def ee_rotation(mf, mi, Rw, a, R):
    """Attitude of arm ``a``'s end-effector frame (inertial) into ``R`` (3, 3)."""
    last = arm_end(mi, a)
    o = arm_offset(mi[MI_NB], a) + A_REE
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                acc += Rw[last, i, k] * mf[m3(o, k, j)]
            R[i, j] = acc


@_inlined
def world_inertia(mf, b, R, p):
    """World spatial inertia of body ``b`` from its kernel frame ``(R, p)``, as the tuple
    ``(m, h_x, h_y, h_z, Ib_00, Ib_11, Ib_22, Ib_01, Ib_02, Ib_12)`` (``h = m c``, ``Ib``
    about O, symmetric). Compiled into each caller (numba IR inlining), with its
    floating-point options: as a function of its own LLVM does not inline it (one call per
    body). The small helpers below (``joint_axis``, ``velocity_step``, ...) are plain
    kernels, which LLVM does inline; IR-inlining them too cost ~2 s more of the 21 s compile
    of the dynamics (``benchmarks/bench_dynamics.py``'s ``compile_s``)."""
    o = body_inertia_offset(b)
    m = mf[o + B_MASS]
    oc = o + B_COM
    oi = o + B_ICOM
    cx = p[0] + R[0, 0] * mf[v3(oc, 0)] + R[0, 1] * mf[v3(oc, 1)] + R[0, 2] * mf[v3(oc, 2)]
    cy = p[1] + R[1, 0] * mf[v3(oc, 0)] + R[1, 1] * mf[v3(oc, 1)] + R[1, 2] * mf[v3(oc, 2)]
    cz = p[2] + R[2, 0] * mf[v3(oc, 0)] + R[2, 1] * mf[v3(oc, 1)] + R[2, 2] * mf[v3(oc, 2)]
    cc = cx * cx + cy * cy + cz * cz
    # Ib = R Icom R^T + m (|c|^2 E - c c^T); T = R Icom first (27 products), then T R^T
    t00 = R[0, 0] * mf[m3(oi, 0, 0)] + R[0, 1] * mf[m3(oi, 1, 0)] + R[0, 2] * mf[m3(oi, 2, 0)]
    t01 = R[0, 0] * mf[m3(oi, 0, 1)] + R[0, 1] * mf[m3(oi, 1, 1)] + R[0, 2] * mf[m3(oi, 2, 1)]
    t02 = R[0, 0] * mf[m3(oi, 0, 2)] + R[0, 1] * mf[m3(oi, 1, 2)] + R[0, 2] * mf[m3(oi, 2, 2)]
    t10 = R[1, 0] * mf[m3(oi, 0, 0)] + R[1, 1] * mf[m3(oi, 1, 0)] + R[1, 2] * mf[m3(oi, 2, 0)]
    t11 = R[1, 0] * mf[m3(oi, 0, 1)] + R[1, 1] * mf[m3(oi, 1, 1)] + R[1, 2] * mf[m3(oi, 2, 1)]
    t12 = R[1, 0] * mf[m3(oi, 0, 2)] + R[1, 1] * mf[m3(oi, 1, 2)] + R[1, 2] * mf[m3(oi, 2, 2)]
    t20 = R[2, 0] * mf[m3(oi, 0, 0)] + R[2, 1] * mf[m3(oi, 1, 0)] + R[2, 2] * mf[m3(oi, 2, 0)]
    t21 = R[2, 0] * mf[m3(oi, 0, 1)] + R[2, 1] * mf[m3(oi, 1, 1)] + R[2, 2] * mf[m3(oi, 2, 1)]
    t22 = R[2, 0] * mf[m3(oi, 0, 2)] + R[2, 1] * mf[m3(oi, 1, 2)] + R[2, 2] * mf[m3(oi, 2, 2)]
    i00 = t00 * R[0, 0] + t01 * R[0, 1] + t02 * R[0, 2] + m * (cc - cx * cx)
    i11 = t10 * R[1, 0] + t11 * R[1, 1] + t12 * R[1, 2] + m * (cc - cy * cy)
    i22 = t20 * R[2, 0] + t21 * R[2, 1] + t22 * R[2, 2] + m * (cc - cz * cz)
    i01 = t00 * R[1, 0] + t01 * R[1, 1] + t02 * R[1, 2] - m * cx * cy
    i02 = t00 * R[2, 0] + t01 * R[2, 1] + t02 * R[2, 2] - m * cx * cz
    i12 = t10 * R[2, 0] + t11 * R[2, 1] + t12 * R[2, 2] - m * cy * cz
    return m, m * cx, m * cy, m * cz, i00, i11, i22, i01, i02, i12


@borrowing
def line_motion(px, py, pz, zx, zy, zz, s):
    """``s = [p x z; z]`` into ``s`` (6): the motion of a unit rotation about the line along
    ``z`` through ``p`` (a revolute joint's subspace, a base column of ``S0``)."""
    s[0] = py * zz - pz * zy
    s[1] = pz * zx - px * zz
    s[2] = px * zy - py * zx
    s[3] = zx
    s[4] = zy
    s[5] = zz


@borrowing
def joint_axis(R, p, s):
    """Motion subspace ``s = [p x z; z]`` of the revolute joint about the local z axis of the
    kernel frame ``(R, p)`` into ``s`` (6)."""
    line_motion(p[0], p[1], p[2], R[0, 2], R[1, 2], R[2, 2], s)


@borrowing
def axes_and_inertias(mf, mi, Rw, pw, S, Im, Ih, Ib):
    """Joint motion subspaces ``S[k]`` (row 0 unused) and world spatial inertias."""
    nb = mi[MI_NB]
    for b in range(nb + 1):
        m, hx, hy, hz, i00, i11, i22, i01, i02, i12 = world_inertia(mf, b, Rw[b], pw[b])
        Im[b] = m
        Ih[b, 0] = hx
        Ih[b, 1] = hy
        Ih[b, 2] = hz
        Ib[b, 0, 0] = i00
        Ib[b, 1, 1] = i11
        Ib[b, 2, 2] = i22
        Ib[b, 0, 1] = i01
        Ib[b, 1, 0] = i01
        Ib[b, 0, 2] = i02
        Ib[b, 2, 0] = i02
        Ib[b, 1, 2] = i12
        Ib[b, 2, 1] = i12
        if b > 0:
            joint_axis(Rw[b], pw[b], S[b])


@borrowing
def inertia_times(m, h, Ib, X, out):
    """``out = I X`` for the spatial inertia ``(m, h, Ib)`` and a motion vector ``X``."""
    vx, vy, vz, wx, wy, wz = X[0], X[1], X[2], X[3], X[4], X[5]
    hx, hy, hz = h[0], h[1], h[2]
    out[0] = m * vx - (hy * wz - hz * wy)
    out[1] = m * vy - (hz * wx - hx * wz)
    out[2] = m * vz - (hx * wy - hy * wx)
    out[3] = hy * vz - hz * vy + Ib[0, 0] * wx + Ib[0, 1] * wy + Ib[0, 2] * wz
    out[4] = hz * vx - hx * vz + Ib[1, 0] * wx + Ib[1, 1] * wy + Ib[1, 2] * wz
    out[5] = hx * vy - hy * vx + Ib[2, 0] * wx + Ib[2, 1] * wy + Ib[2, 2] * wz


@borrowing
def base_motion(q, v, V0):
    """Spatial velocity at O of the base from ``nu_b = [v_b; w]``: ``[v_b + p_b x w; w]``."""
    px, py, pz = base_position(q)
    wx, wy, wz = v[3], v[4], v[5]
    V0[0] = v[0] + py * wz - pz * wy
    V0[1] = v[1] + pz * wx - px * wz
    V0[2] = v[2] + px * wy - py * wx
    V0[3] = wx
    V0[4] = wy
    V0[5] = wz


@borrowing
def base_bias(v, Ab0):
    """Velocity-product acceleration of the base, ``Ab_0 = [v_b x w; 0]`` (the derivative of
    the base map), into ``Ab0`` (6)."""
    vx, vy, vz, wx, wy, wz = v[0], v[1], v[2], v[3], v[4], v[5]
    Ab0[0] = vy * wz - vz * wy
    Ab0[1] = vz * wx - vx * wz
    Ab0[2] = vx * wy - vy * wx
    Ab0[3] = 0.0
    Ab0[4] = 0.0
    Ab0[5] = 0.0


@borrowing
def velocity_step(Vp, Abp, s, qd, Vb, Abb):
    """One body outward: ``V_b = V_parent + s qd`` and ``Ab_b = Ab_parent + (V_parent x s)
    qd`` into ``Vb``, ``Abb`` (6 each)."""
    for i in range(6):
        Vb[i] = Vp[i] + s[i] * qd
    # crm(Vp) s: [w x s_v + v x s_w; w x s_w]
    pvx, pvy, pvz, pwx, pwy, pwz = Vp[0], Vp[1], Vp[2], Vp[3], Vp[4], Vp[5]
    a0 = pwy * s[2] - pwz * s[1] + pvy * s[5] - pvz * s[4]
    a1 = pwz * s[0] - pwx * s[2] + pvz * s[3] - pvx * s[5]
    a2 = pwx * s[1] - pwy * s[0] + pvx * s[4] - pvy * s[3]
    a3 = pwy * s[5] - pwz * s[4]
    a4 = pwz * s[3] - pwx * s[5]
    a5 = pwx * s[4] - pwy * s[3]
    Abb[0] = Abp[0] + a0 * qd
    Abb[1] = Abp[1] + a1 * qd
    Abb[2] = Abp[2] + a2 * qd
    Abb[3] = Abp[3] + a3 * qd
    Abb[4] = Abp[4] + a4 * qd
    Abb[5] = Abp[5] + a5 * qd


@borrowing
def velocities(mi, q, v, S, V, Ab):
    """Body spatial velocities ``V`` and velocity-product accelerations ``Ab``.

    ``Ab[k]`` is the spatial acceleration of body k when every generalized acceleration is
    zero: ``Ab_0 = [v_b x w; 0]`` (the derivative of the base map) and
    ``Ab_k = Ab_parent + (V_parent x s_k) qd_k``.
    """
    nb = mi[MI_NB]
    base_motion(q, v, V[0])
    base_bias(v, Ab[0])
    for k in range(nb):
        par = parent(mi, k)
        b = k + 1
        velocity_step(V[par], Ab[par], S[b], v[V_BASE + k], V[b], Ab[b])


@borrowing
def accelerations(mi, q, a, S, Ab, A):
    """Body spatial accelerations for generalized accelerations ``a`` (velocity terms in Ab)."""
    nb = mi[MI_NB]
    base_motion(q, a, A[0])
    for i in range(6):
        A[0, i] += Ab[0, i]
    for k in range(nb):
        par = parent(mi, k)
        b = k + 1
        for i in range(6):
            A[b, i] = A[par, i] + S[b, i] * a[V_BASE + k] + (Ab[b, i] - Ab[par, i])


@borrowing
def body_forces(mi, V, A, Im, Ih, Ib, F, sc):
    """Newton-Euler force on each body: ``F = I A + V x* (I V)`` (world coordinates)."""
    nb = mi[MI_NB]
    tmp = sc[0:6]
    for b in range(nb + 1):
        inertia_times(Im[b], Ih[b], Ib[b], V[b], tmp)
        inertia_times(Im[b], Ih[b], Ib[b], A[b], F[b])
        cross_force_add(V[b], tmp, F[b])


@borrowing
def cross_force_add(V, h, F):
    """``F += V x* h`` for a motion vector ``V`` and a force ``h`` (6 each):
    ``crf(V) h = [w x f; w x n + v x f]``."""
    vx, vy, vz, wx, wy, wz = V[0], V[1], V[2], V[3], V[4], V[5]
    fx, fy, fz, nx, ny, nz = h[0], h[1], h[2], h[3], h[4], h[5]
    F[0] += wy * fz - wz * fy
    F[1] += wz * fx - wx * fz
    F[2] += wx * fy - wy * fx
    F[3] += wy * nz - wz * ny + vy * fz - vz * fy
    F[4] += wz * nx - wx * nz + vz * fx - vx * fz
    F[5] += wx * ny - wy * nx + vx * fy - vy * fx


@borrowing
def project_forces(mi, q, S, F, tau):
    """Accumulate body forces towards the root and project them on the joints.

    ``tau_k = s_k . F_k`` (subtree force); the base gets the force and the moment about the
    base origin, ``S0^T F_0 = [f; n_O - p_b x f]``. ``F`` is overwritten by subtree sums.
    """
    nb = mi[MI_NB]
    for k in range(nb - 1, -1, -1):
        b = k + 1
        par = parent(mi, k)
        acc = 0.0
        for i in range(6):
            acc += S[b, i] * F[b, i]
            F[par, i] += F[b, i]
        tau[V_BASE + k] = acc
    px, py, pz = base_position(q)
    fx, fy, fz = F[0, 0], F[0, 1], F[0, 2]
    tau[0] = fx
    tau[1] = fy
    tau[2] = fz
    tau[3] = F[0, 3] - (py * fz - pz * fy)
    tau[4] = F[0, 4] - (pz * fx - px * fz)
    tau[5] = F[0, 5] - (px * fy - py * fx)


@borrowing
def composite_inertias(mi, Im, Ih, Ib, Cm, Ch, Cb):
    """Composite (subtree) inertias; ``C[0]`` is the whole system's."""
    nb = mi[MI_NB]
    for b in range(nb + 1):
        Cm[b] = Im[b]
        for i in range(3):
            Ch[b, i] = Ih[b, i]
            for j in range(3):
                Cb[b, i, j] = Ib[b, i, j]
    for k in range(nb - 1, -1, -1):
        b = k + 1
        par = parent(mi, k)
        Cm[par] += Cm[b]
        for i in range(3):
            Ch[par, i] += Ch[b, i]
            for j in range(3):
                Cb[par, i, j] += Cb[b, i, j]


@borrowing
def base_columns(q, Cm0, Ch0, Cb0, H1, sc):
    """``H1 = C_0 S0``: momentum about O per unit base velocity (6x6, column j = C_0 S0 e_j)."""
    px, py, pz = base_position(q)
    col = sc[0:6]
    out = sc[6:12]
    for j in range(6):
        for i in range(6):
            col[i] = 0.0
        if j < 3:
            col[j] = 1.0
        else:
            # S0 e_j = [p_b x e_j; e_j]
            ex = 1.0 if j == 3 else 0.0
            ey = 1.0 if j == 4 else 0.0
            ez = 1.0 if j == 5 else 0.0
            line_motion(px, py, pz, ex, ey, ez, col)
        inertia_times(Cm0, Ch0, Cb0, col, out)
        for i in range(6):
            H1[i, j] = out[i]


@borrowing
def crba(mi, q, S, Cm, Ch, Cb, M, sc):
    """Joint-space mass matrix of the free-floating tree by CRBA (composites given)."""
    nb = mi[MI_NB]
    px, py, pz = base_position(q)
    nv = M.shape[0]
    for i in range(nv):
        for j in range(nv):
            M[i, j] = 0.0
    Fi = sc[12:18]
    for k in range(nb):
        b = k + 1
        inertia_times(Cm[b], Ch[b], Cb[b], S[b], Fi)
        acc = 0.0
        for i in range(6):
            acc += S[b, i] * Fi[i]
        d = V_BASE + k  # row and column of joint k; body j (1-based) is joint j - 1
        M[d, d] = acc
        j = parent(mi, k)
        while j > 0:
            acc = 0.0
            for i in range(6):
                acc += S[j, i] * Fi[i]
            M[d, V_BASE - 1 + j] = acc
            M[V_BASE - 1 + j, d] = acc
            j = parent(mi, j - 1)
        fx, fy, fz = Fi[0], Fi[1], Fi[2]
        bcol = (
            fx,
            fy,
            fz,
            Fi[3] - (py * fz - pz * fy),
            Fi[4] - (pz * fx - px * fz),
            Fi[5] - (px * fy - py * fx),
        )
        for i in range(6):
            M[i, d] = bcol[i]
            M[d, i] = bcol[i]
    # base block: S0^T C0 S0, column by column
    H1 = sc[18:54].reshape((6, 6))
    base_columns(q, Cm[0], Ch[0], Cb[0], H1, sc)
    for j in range(6):
        fx, fy, fz = H1[0, j], H1[1, j], H1[2, j]
        M[0, j] = fx
        M[1, j] = fy
        M[2, j] = fz
        M[3, j] = H1[3, j] - (py * fz - pz * fy)
        M[4, j] = H1[4, j] - (pz * fx - px * fz)
        M[5, j] = H1[5, j] - (px * fy - py * fx)

"""Compiled plant: derivative, fixed-step integrators, sampling, checks, open-loop run.

State ``x = [q (7 + n); nu (6 + n)]`` (see :mod:`spacecoop.dynamics.tree`). The control
torque is held constant over each control period (zero-order hold); the period is split
into ``n_sub`` integrator steps.

The plant is two bundles, as Pinocchio's ``Model``/``Data`` and MuJoCo's ``mjModel``/
``mjData``: :class:`PlantModel` (constants: the compiled system, friction, disturbance,
Baumgarte gains, integrator settings, safety limits) and :class:`PlantData` (scratch, one
per run or thread). Outputs of a run segment go to a :class:`Samples` bundle of views of the
result arrays. Nothing here knows a control law: closed loops are composed in
:mod:`spacecoop.control.loop` from :func:`derivative`, :func:`sample` and
:func:`advance`; :func:`run_torques` is the open loop (given torques per period).

Sample k holds the state at ``t_k``, the torque applied over ``[t_k, t_k + dt)``
(zero-order hold) and the wrenches under that torque.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._jit import borrowing
from ..dynamics.closed_chain_kernels import (
    constrained_dynamics,
    grasp_error,
    grasp_wrenches,
    internal_force,
    target_rotation,
)
from ..dynamics.entry import prepare_views
from ..dynamics.integrate import register_rate, rk4
from ..dynamics.kernels import configuration_rate, inertia_times, views
from ..dynamics.layout import MI_NA, MI_NB, V_BASE, Data, PackedModel, nq_of, nv_of
from ..dynamics.rotations import normalise_base_quaternion, rot_to_quat

#: Status codes of a run segment, the plant's and the controller side's (the controller side
#: returns them through :class:`~spacecoop.sim.protocol.CompiledController`); the reasons
#: :func:`spacecoop.sim.simulate` reports are in :data:`spacecoop.sim.loop.REASONS`.
OK, BAD_TORQUE, BLOWUP, GRASP_OPEN, SINGULAR, NOT_PD = 0, 1, 2, 3, 4, 5
#: The controller model's GJM or closed chain is singular at the measured state.
SINGULAR_GJM = 10
#: The reference could not be planned for a segment (set outside the compiled loop).
BAD_REFERENCE = 11
INTEGRATORS = {"rk4": 0, "heun": 1}
RK4, HEUN = INTEGRATORS["rk4"], INTEGRATORS["heun"]


class PlantModel(NamedTuple):
    """Constants of a simulated plant for one run (never written by the kernels)."""

    model: PackedModel  # the plant's compiled system
    friction: int  # FRICTION_* of .forces
    fp: np.ndarray  # (n, 5) friction parameters
    amp: np.ndarray  # (n,) disturbance amplitudes (Eq. 53)
    dw: np.ndarray  # (k,) disturbance frequencies [rad/s]
    dph: np.ndarray  # (k,) disturbance phases [rad]
    alpha: float  # Baumgarte gains [1/s]
    beta: float
    dt: float  # control period [s] (zero-order hold)
    n_sub: int  # integrator steps per period
    method: int  # RK4 or HEUN
    grasp_tol: float  # largest grasp position error [m]
    blowup: float  # largest absolute state entry


class PlantData(NamedTuple):
    """Scratch of the plant kernels (one per run or thread)."""

    kdata: Data  # tree and closed-chain scratch
    gen: np.ndarray  # (6 + 3 n,) generalized forces, friction and disturbance torques
    lam: np.ndarray  # (6 (m - 1),) loop forces of the last derivative
    K: np.ndarray  # (4, nx) integrator stages; K[0] = f(x, t) of the last derivative
    xt: np.ndarray  # (nx,) stage state
    tau: np.ndarray  # (n,) the torque held over the current period
    pe: np.ndarray  # (m, 3) end-effector origins of the last record
    pt: np.ndarray  # (3,) target origin
    Vt: np.ndarray  # (6,) target twist


class Samples(NamedTuple):
    """Per-sample outputs of a run segment (views of the result arrays, first axis k)."""

    t: np.ndarray  # (K,)
    x: np.ndarray  # (K, nx)
    tau: np.ndarray  # (K, n)
    W: np.ndarray  # (K, m, 6) end-effector wrenches
    WI: np.ndarray  # (K, m, 6) internal force
    pt: np.ndarray  # (K, 3) target position
    qt: np.ndarray  # (K, 4) target quaternion
    Vt: np.ndarray  # (K, 6) target twist
    h: np.ndarray  # (K, 6) momentum
    lc: np.ndarray  # (K,) loop closure error
    log: np.ndarray  # (K, w) controller internals


def plant_data(nb: int, na: int, ws: np.ndarray) -> PlantData:
    """Fresh plant scratch for ``nb`` joints and ``na`` arms over the flat array ``ws``."""
    nx = 13 + 2 * nb
    return PlantData(
        views(nb, na, ws), np.zeros(6 + 3 * nb), np.zeros(6 * max(na - 1, 0)),
        np.zeros((4, nx)), np.zeros(nx), np.zeros(nb), np.zeros((na, 3)), np.zeros(3),
        np.zeros(6),
    )  # fmt: skip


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
def derivative(pm, pd, x, t, tau, dx):
    """``dx = f(x, t)`` of the closed chain under joint torques ``tau`` (Eq. 14-16, 20);
    returns a status code. Leaves the loop forces in ``pd.lam`` and ``nu_dot`` in
    ``pd.kdata.nu_dot`` for :func:`record`."""
    mf, mi, clf = pm.model
    nb = mi[MI_NB]
    nq = nq_of(nb)
    nv = nv_of(nb)
    q = x[:nq]
    v = x[nq:]
    kdata = pd.kdata
    gen = pd.gen
    prepare_views(mf, mi, q, kdata)
    tf = gen[nv : nv + nb]
    td = gen[nv + nb : nv + 2 * nb]
    friction_torque(pm.friction, pm.fp, v[V_BASE:], tf)
    disturbance_torque(t, pm.amp, pm.dw, pm.dph, td)
    g = gen[:nv]
    for i in range(V_BASE):
        g[i] = 0.0
    # Eq. 20: the plant sees tau - tau_f - tau_d
    for j in range(nb):
        g[V_BASE + j] = tau[j] - tf[j] - td[j]
    a = dx[nq:]
    status = constrained_dynamics(pm.model, q, v, g, pm.alpha, pm.beta, kdata, a, pd.lam)
    if status == 1:
        return NOT_PD
    if status == 2:
        return SINGULAR
    configuration_rate(q, v[:V_BASE], v[V_BASE:], dx[:nq])
    return OK


@borrowing
def record(pm, pd, x, out, k):
    """Outputs of sample ``k`` from the derivative evaluation just done at ``x``.

    Fills wrenches and internal force (Eq. 17-19), target position, quaternion and twist,
    momentum of ``out`` at row ``k``; returns the largest grasp position error [m].
    """
    mf, mi, clf = pm.model
    nb = mi[MI_NB]
    na = mi[MI_NA]
    nq = nq_of(nb)
    q = x[:nq]
    kdata = pd.kdata
    Rw, pw, V, Im, Ih, Ib, sc = kdata.Rw, kdata.pw, kdata.V, kdata.Im, kdata.Ih, kdata.Ib, kdata.sc
    a = kdata.nu_dot  # constrained_dynamics leaves nu_dot in nu_dot
    W = out.W[k]
    pe = pd.pe
    grasp_wrenches(mf, mi, q, a, pd.lam, kdata, W, pe, pd.pt, pd.Vt)
    internal_force(W, pe, pd.pt, out.WI[k])
    for i in range(3):
        out.pt[k, i] = pd.pt[i]
    for i in range(6):
        out.Vt[k, i] = pd.Vt[i]
    h = out.h[k]
    tmp = sc[40:46]
    for i in range(6):
        h[i] = 0.0
    for b in range(nb + 1):
        inertia_times(Im[b], Ih[b], Ib[b], V[b], tmp)
        for i in range(6):
            h[i] += tmp[i]
    Rt = sc[46:55].reshape((3, 3))
    target_rotation(mf, mi, Rw, Rt)
    rot_to_quat(Rt, out.qt[k])
    err = 0.0
    e = sc[0:15]  # free again: grasp_wrenches is done with sc[6:39]
    for arm in range(1, na):
        err = max(err, grasp_error(mi, Rw, pw, clf, arm, e))
    return err


@borrowing
def sample(pm, pd, x, t, tau, out, k):
    """Store sample ``k`` (time, state, torque and the outputs of :func:`record`); return
    the loop-closure error [m]. Call right after :func:`derivative` at ``(x, t)``."""
    err = record(pm, pd, x, out, k)
    out.t[k] = t
    for i in range(x.shape[0]):
        out.x[k, i] = x[i]
    for j in range(tau.shape[0]):
        out.tau[k, j] = tau[j]
    out.lc[k] = err
    return err


@borrowing
def _axpy(out, x, h, k):
    for i in range(out.shape[0]):
        out[i] = x[i] + h * k[i]


@borrowing
def plant_rate(pm, pd, x, t, dx):
    """:func:`derivative` under the held torque ``pd.tau`` (the RK4 right-hand side)."""
    return derivative(pm, pd, x, t, pd.tau, dx)


register_rate(PlantModel, plant_rate)


@borrowing
def step(pm, pd, x, t, h, tau):
    """One integrator step of size ``h`` in place (``pd.K[0]`` already holds f(x, t)).

    ``pm.method`` RK4: classic Runge-Kutta (:func:`spacecoop.dynamics.integrate.rk4`, the
    planner's too); HEUN: explicit trapezoid (RK2). Renormalises the base quaternion.
    Returns a status code.
    """
    for j in range(tau.shape[0]):
        pd.tau[j] = tau[j]
    if pm.method == RK4:
        return rk4(pm, pd, x, t, h, pd.K, pd.xt)
    nx = x.shape[0]
    K = pd.K
    xt = pd.xt
    _axpy(xt, x, h, K[0])
    s = derivative(pm, pd, xt, t + h, tau, K[1])
    if s != OK:
        return s
    for i in range(nx):
        x[i] += 0.5 * h * (K[0, i] + K[1, i])
    normalise_base_quaternion(x)
    return OK


@borrowing
def advance(pm, pd, x, t, tau):
    """Integrate one control period from ``t`` under the held ``tau`` (``pd.K[0]`` holds
    f(x, t)); then check the state. Returns a status code."""
    h = pm.dt / pm.n_sub
    for sub in range(pm.n_sub):
        if sub > 0:
            s = derivative(pm, pd, x, t + sub * h, tau, pd.K[0])
            if s != OK:
                return s
        s = step(pm, pd, x, t + sub * h, h, tau)
        if s != OK:
            return s
    for i in range(x.shape[0]):
        if not (math.isfinite(x[i]) and abs(x[i]) < pm.blowup):
            return BLOWUP
    return OK


@borrowing
def run_torques(pm, pd, x, k0, taus, out):
    """Open loop: hold ``taus[k]`` over period ``k0 + k`` for every row of ``taus``, from
    ``x`` (advanced in place); fill ``out``. Returns ``(periods done, status)``."""
    for k in range(taus.shape[0]):
        t = (k0 + k) * pm.dt
        tau = taus[k]
        for j in range(tau.shape[0]):
            if not math.isfinite(tau[j]):
                return k, BAD_TORQUE
        s = derivative(pm, pd, x, t, tau, pd.K[0])
        if s != OK:
            return k, s
        err = sample(pm, pd, x, t, tau, out, k)
        if not err <= pm.grasp_tol:
            return k + 1, GRASP_OPEN
        s = advance(pm, pd, x, t, tau)
        if s != OK:
            return k + 1, s
    return taus.shape[0], OK

"""Computed-torque control (CTC) on the controller's nominal closed-chain model (baseline)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..._jit import kernel
from ...dynamics.closed_chain_kernels import constrained_dynamics
from ...dynamics.entry import prepare_views
from ...dynamics.layout import MI_NA, V_BASE, joint_angle, joint_rate, nq_of, nv_of
from ...sim.kernels import SINGULAR_GJM
from ..keys import Values
from ..law import Law
from .pd import baseline_log_layout, pd_gains

#: CTC gains: critically damped at 10 rad/s.
KP_CTC, KD_CTC = 100.0, 20.0


class CTCParams(NamedTuple):
    """Compiled parameters of computed torque."""

    kp: np.ndarray  # (n,) [1/s^2]
    kd: np.ndarray  # (n,) [1/s]
    log_e: int  # log column of e
    log_tau: int  # log column of tau_p


@kernel
def ctc_law(c, k, kg, x, ref, tau, log):
    """``theta_ddot* = theta_ddot_d + Kd e_dot + Kp e`` on the nominal closed chain.

    The joint accelerations are affine in the torques, ``theta_ddot = A tau + b``, with ``A``
    and ``b`` from n + 1 closed-chain solves of the nominal model (Eq. 14-16 without
    Baumgarte terms), and ``tau_p`` is the least-squares (minimum-norm) solution, which
    carries no internal force.
    """
    p = c.params
    mf, mi, clf = c.model
    kdata = c.kin
    n = tau.shape[0]
    nq = nq_of(n)
    nv = nv_of(n)
    q = x[:nq]
    v = x[nq:]
    prepare_views(mf, mi, q, kdata)
    g = np.zeros(nv)
    a = np.zeros(nv)
    lam = np.zeros(6 * max(mi[MI_NA] - 1, 0))
    b = np.zeros(n)
    A = np.zeros((n, n))
    if constrained_dynamics(c.model, q, v, g, 0.0, 0.0, kdata, a, lam) != 0:
        return SINGULAR_GJM
    for i in range(n):
        b[i] = a[V_BASE + i]
    for j in range(n):
        g[V_BASE + j] = 1.0
        if constrained_dynamics(c.model, q, v, g, 0.0, 0.0, kdata, a, lam) != 0:
            return SINGULAR_GJM
        g[V_BASE + j] = 0.0
        for i in range(n):
            A[i, j] = a[V_BASE + i] - b[i]
    rhs = np.zeros(n)
    for i in range(n):
        e = ref.q[k, i] - joint_angle(x, i)
        ed = ref.qd[k, i] - joint_rate(x, n, i)
        rhs[i] = ref.qdd[k, i] + p.kd[i] * ed + p.kp[i] * e - b[i]
        log[p.log_e + i] = e
    sol = np.linalg.lstsq(A, rhs, 1e-10)[0]
    for i in range(n):
        tau[i] = sol[i]
        log[p.log_tau + i] = sol[i]
    return 0


def ctc_params(v: Values) -> CTCParams:
    """The computed-torque parameter bundle."""
    lay = baseline_log_layout(v.n, v.m)
    return CTCParams(np.array(v["gains.Kp"]), np.array(v["gains.Kd"]), lay["e"][0],
                     lay["tau_p"][0])  # fmt: skip


#: Computed-torque control (CTC) on the controller's nominal closed-chain model: ``tau_p``
#: is the minimum-norm torque that makes the nominal closed chain follow ``theta_ddot_d + Kd
#: e_dot + Kp e`` (least squares over the loop-consistent accelerations); its accuracy
#: depends entirely on the model (paper Section 1). Defaults Kp = 100, Kd = 20 (critically
#: damped, 10 rad/s).
CTC = Law(
    name="ctc", function=ctc_law, params_type=CTCParams,
    keys=pd_gains(KP_CTC, KD_CTC, "1/s^2", "1/s", True), params=ctc_params,
    state=lambda v: ((), 0), logs=lambda v: baseline_log_layout(v.n, v.m),
    doc="computed torque on the nominal closed chain, with the PI of Eq. 39 (baseline)",
)  # fmt: skip

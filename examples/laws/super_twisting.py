"""TDE + super-twisting integral sliding mode: a control law of the user's own, in its own file.

A case runs it with ``[controller] kind = "super_twisting.py:super_twisting"`` (the path
relative to the case file); ``spacecoop run``, ``reproduce`` and ``study`` compile it into the
same loop as the built-in laws. Nothing of it lives in the spacecoop package: it imports the
declaration (:class:`spacecoop.control.Law` and its keys), the decorator that compiles a law
(:data:`spacecoop.control.law_kernel`) and the paper's TDE and surface
(:mod:`spacecoop.control.laws.tde`).

The law. On the paper's integral sliding surface (Eq. 29, ``e = theta_d - theta``),

    s = e_dot + K1 e + K2 int e - K1 e(0) - e_dot(0),

the TDE torque of Eq. 30 without its switching term, plus a super-twisting term scaled by
the TDE's own inertia ``Hbar`` (per joint ``j``):

    tau_p = Hbar (theta_ddot_d + K1 e_dot + K2 e) + N_hat + Hbar (k1 |s|^(1/2) sgn(s) + v),
    v' = k2 sgn(s),  |v| <= v_max      (explicit Euler at the control period).

It is continuous (the discontinuity sits under the integral), so it does not chatter as
``G sgn(s)`` does, and it needs no boundary layer (``sat(s / Phi)`` trades that for
accuracy). With the TDE, Eq. 27 gives ``Hbar theta_ddot = Hbar theta_ddot* + Delta``
(``Delta`` the TDE error, Eq. 26-28), so per joint

    s' = -k1 |s|^(1/2) sgn(s) + w + d,   w' = -k2 sgn(s),   w = -v,   d = Delta / Hbar,

the super-twisting algorithm of Levant (1993) in its standard form. Gain condition: if the
perturbation is Lipschitz, ``|d'| <= L``, then ``s = s' = 0`` is reached in finite time
and held (second-order sliding) for

    k2 > L   and   k1^2 >= 4 L (k2 + L) / (k2 - L)

(A. Levant, "Sliding order and sliding accuracy in sliding mode control", Int. J. Control
58(6), 1993, 1247-1263, with unit control gain; the usual choice ``k1 = 1.5 sqrt(L)``,
``k2 = 1.1 L``: A. Levant, "Robust exact differentiation via sliding mode technique",
Automatica 34(3), 1998, 379-384). The TDE error of a delay ``delta`` changes as fast as
the plant's ``N_bar`` does over ``delta`` (Eq. 26), so ``L`` grows with the motion's jerk
and with the delay. Sampled at ``h``, the second-order sliding ends within ``|s| = O(h^2)``,
``|s'| = O(h)`` instead of exactly zero (A. Levant, "Principles of 2-sliding mode design",
Automatica 43(4), 2007, 576-586).

The integral is bounded, ``|v| <= v_max`` (an anti-windup clamp). On the closed chain the
per-joint surface has a part that violates the loop closure, which no torque can remove
(``docs/laws/pismc.md``): there ``sgn(s)`` does not average to zero and ``v`` would grow
without bound, each of its steps a torque along the internal-force directions. Measured on
case A over 10 s (x position RMS): k1 = 2, k2 = 1 with v bounded at 1 rad/s^2, 2.8e-3 m;
the square-root term alone (k2, v_max -> 0), 1.1e-7 m at k1 = 10. The defaults, ``k1 = 20
(rad/s)^(1/2)/s``, ``k2 = 1 rad/s^3`` and ``v_max = 0.01 rad/s^2`` on every joint, satisfy
the gain condition for ``L`` up to 0.98 rad/s^3 (``k1^2 = 400 >= 4 L (1 + L) / (1 - L)``),
and the clamp holds the finite-time result while ``|d| <= v_max``; beyond that the
square-root term alone acts, as a continuous switching term. Measured over 10 s (x, z
position RMS): C3 4.6e-8, 1.2e-7 m; C5 5.4e-8, 1.2e-7 m; B with Stribeck friction 4.0e-6,
8.1e-6 m.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from spacecoop.control import Law, PerJoint, Values, law_kernel
from spacecoop.control.laws.tde import (
    TDE_KEYS,
    TDEParams,
    TDEState,
    tde_joint,
    tde_log_layout,
    tde_params,
    tde_sample,
    tde_state_of,
    tde_store,
    tde_store_applied,
)


class STParams(NamedTuple):
    """Compiled parameters: the TDE and surface, the two super-twisting gains."""

    tde: TDEParams
    k1: np.ndarray  # (n,) [(rad/s)^(1/2) / s]
    k2: np.ndarray  # (n,) [rad/s^3]
    v_max: np.ndarray  # (n,) bound of |v| [rad/s^2]
    log_v: int  # log column of v (n wide)


class STState(NamedTuple):
    """Compiled state: the TDE's histories and the super-twisting integral v."""

    tde: TDEState
    v: np.ndarray  # (n,) [rad/s^2]


@law_kernel
def super_twisting_law(c, k, kg, x, ref, tau, log):
    """``tau_p`` of the module docstring at sample ``k`` (run sample ``kg``)."""
    p = c.params
    st = c.state
    tde_sample(st.tde, kg, x)
    for j in range(tau.shape[0]):
        s, nhat, u = tde_joint(p.tde, st.tde, k, kg, c.dt, x, ref, j)
        sg = 1.0 if s > 0 else (-1.0 if s < 0 else 0.0)
        u += p.tde.hbar[j] * (p.k1[j] * math.sqrt(abs(s)) * sg + st.v[j])
        v = st.v[j] + c.dt * p.k2[j] * sg
        st.v[j] = min(max(v, -p.v_max[j]), p.v_max[j])
        log[p.log_v + j] = st.v[j]
        tde_store(st.tde, kg, j, s, nhat, u, tau, log)
    return 0


@law_kernel
def super_twisting_applied(c, kg, tau):
    """The applied torque into the TDE history (``controller.tde_torque = "applied"``)."""
    tde_store_applied(c.state.tde, kg, tau)


def _logs(v: Values) -> dict[str, tuple[int, tuple[int, ...], str]]:
    logs = tde_log_layout(v.n, v.m)
    col, shape, _ = logs["e_f"]
    logs["v"] = (col + int(np.prod(shape)), (v.n,), "rad/s^2")
    return logs


def _params(v: Values) -> STParams:
    return STParams(tde_params(v), np.array(v["gains.k1"]), np.array(v["gains.k2"]),
                    np.array(v["gains.v_max"]), _logs(v)["v"][0])  # fmt: skip


def _state(v: Values) -> tuple[STState, int]:
    tde, warm = tde_state_of(v)
    return STState(tde, np.zeros(v.n)), warm


super_twisting = Law(
    name="super_twisting",
    function=super_twisting_law,
    params_type=STParams,
    keys={
        **TDE_KEYS,
        "gains.k1": PerJoint("(rad/s)^(1/2)/s", 20.0, doc="super-twisting k1 (|s|^(1/2) term)"),
        "gains.k2": PerJoint("rad/s^3", 1.0, doc="super-twisting k2 (integral of sgn(s))"),
        "gains.v_max": PerJoint("rad/s^2", 0.01, doc="bound of the integral |v| (anti-windup)"),
    },
    params=_params,
    state=_state,
    logs=_logs,
    applied=super_twisting_applied,
    doc="TDE + super-twisting integral sliding mode (Levant 1993) on the surface of Eq. 29",
)

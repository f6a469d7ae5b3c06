"""TDE + adaptive fuzzy integral sliding mode control (Eq. 33-38)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..._jit import exact, inlined
from ..keys import Count, Key, PerJoint, Scalar, Values
from ..law import Law, LogLayout
from . import tde  # kernels by module name: ismc.py does not repeat this module's import list
from .tde import TDE_KEYS, TDEParams, TDEState, tde_log_layout

#: Table 3 (case A); case B uses 400 on every joint, case C 60.
LAMBDA1_PAPER = (360.0, 400.0, 360.0, 360.0, 360.0, 360.0) * 2
LAMBDA2_PAPER = 3.0


#: The fuzzy sets of Eq. 34-36 (Gaussian sets on each joint's s_i). The paper gives neither
#: the number of sets, their centres and widths nor r(0). Defaults: 5 sets centred at -2w,
#: -w, 0, w, 2w with w = ``spacing`` = 0.01 rad/s and width ``sigma`` = 0.01 rad/s, and
#: r(0) = 0. Why: s has units of rad/s and stays within a few 1e-3 rad/s when the paper's
#: accuracies are reached, so the sets resolve that range; beyond it the normalised basis
#: tends to the outermost set, which makes ``r^T P(s)`` a smooth, bounded, sign-like
#: function whose levels the adaptive law learns from r(0) = 0 (no prior compensation).
FUZZY_KEYS: dict[str, Key] = {
    "fuzzy.sets": Count(5, doc="Gaussian sets per joint, Eq. 35"),
    "fuzzy.spacing": Scalar("rad/s", 0.01, doc="distance between set centres"),
    "fuzzy.width": Scalar("rad/s", 0.01, doc="sigma of each set, Eq. 35"),
    "fuzzy.r0": Scalar("N m", 0.0, low=None, doc="initial consequents r(0), Eq. 37"),
}
#: AFISMC's own gains (Eq. 38): Table 3 for case A; case B uses 400 on every joint, case C 60.
AFISMC_KEYS: dict[str, Key] = {
    **TDE_KEYS,
    "gains.Lambda1": PerJoint("N m s/rad", LAMBDA1_PAPER, doc="Lambda1 of Eq. 38 (fuzzy term)"),
    "gains.Lambda2": PerJoint("N m s/rad", LAMBDA2_PAPER, doc="Lambda2 of Eq. 38 (linear term)"),
    **FUZZY_KEYS,
}


def fuzzy_centres(v: Values) -> np.ndarray:
    """Set centres [rad/s], symmetric about 0."""
    return (np.arange(v["fuzzy.sets"]) - (v["fuzzy.sets"] - 1) / 2.0) * v["fuzzy.spacing"]


class AFISMCParams(NamedTuple):
    """Compiled parameters of TDE + AFISMC."""

    tde: TDEParams
    lambda1: np.ndarray  # (n,) Lambda1 [N m s/rad]
    lambda2: np.ndarray  # (n,) Lambda2 [N m s/rad]
    centres: np.ndarray  # (p,) fuzzy set centres [rad/s]
    sigma: float  # fuzzy set width [rad/s]
    log_r: int  # log column of the weights r (n x p)


class AFISMCState(NamedTuple):
    """Compiled state of TDE + AFISMC."""

    tde: TDEState
    r: np.ndarray  # (n, p) fuzzy weights
    P: np.ndarray  # (p,) scratch: the basis at the current s


@inlined
def fuzzy_basis(s, centres, sigma, out):
    """Normalised Gaussian basis of Eq. 35 (memberships) and Eq. 36 (normalisation) for one
    joint's sliding variable ``s``.

    ``mu_l = exp(-(s - c_l)^2 / (2 sigma^2))`` (Eq. 35), ``P_l = mu_l / sum mu`` (Eq. 36).
    The sum is computed relative to the largest membership so that it never underflows to
    zero far outside the centres (there the basis tends to the outermost set, one-hot).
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


@inlined
def fuzzy_term(p, st, j, s, dt, log):
    """Joint ``j``'s switching part of Eq. 38, ``Lambda1 f_hat(s | r) + Lambda2 s`` with
    ``f_hat = r_j^T P(s)`` (Eq. 34); then the adaptive law ``r_j' = s P(s)`` (Eq. 37 / 38b),
    explicit Euler at the period, and ``r_j`` into the log row. ``p``, ``st``: the
    :class:`AFISMCParams` and :class:`AFISMCState` bundles."""
    P = st.P
    npz = p.centres.shape[0]
    fuzzy_basis(s, p.centres, p.sigma, P)
    f = 0.0
    for l in range(npz):
        f += st.r[j, l] * P[l]
    v = p.lambda1[j] * f + p.lambda2[j] * s
    for l in range(npz):
        st.r[j, l] += dt * s * P[l]
        log[p.log_r + j * npz + l] = st.r[j, l]
    return v


@exact
def afismc_law(c, k, kg, x, ref, tau, log):
    """Eq. 38: ``tau_p = Hbar (theta_ddot_d + K1 e_dot + K2 e) + N_hat + Lambda1 f_hat(s | r)
    + Lambda2 s`` with ``f_hat_i = r_i^T P_i(s_i)`` (Eq. 34) and ``r_i' = s_i P_i(s_i)``."""
    p = c.params
    st = c.state
    tde.tde_sample(st.tde, kg, x)
    for j in range(tau.shape[0]):
        s, nhat, u = tde.tde_joint(p.tde, st.tde, k, kg, c.dt, x, ref, j)
        u += fuzzy_term(p, st, j, s, c.dt, log)
        tde.tde_store(st.tde, kg, j, s, nhat, u, tau, log)
    return 0


@exact
def afismc_applied(c, kg, tau):
    """Applied-torque hook (:func:`..loop.register_law`) on the TDE part of the state."""
    tde.tde_store_applied(c.state.tde, kg, tau)


def afismc_logs(v: Values) -> LogLayout:
    """The TDE logs and the consequents ``r`` (n, p) after them."""
    logs = tde_log_layout(v.n, v.m)
    col, shape, _ = logs["e_f"]
    logs["r"] = (col + int(np.prod(shape)), (v.n, v["fuzzy.sets"]), "N m s/rad")
    return logs


def afismc_params(v: Values) -> AFISMCParams:
    """The AFISMC parameter bundle."""
    return AFISMCParams(
        tde.tde_params(v), np.array(v["gains.Lambda1"]), np.array(v["gains.Lambda2"]),
        fuzzy_centres(v), float(v["fuzzy.width"]), afismc_logs(v)["r"][0],
    )  # fmt: skip


def afismc_state(v: Values) -> tuple[AFISMCState, int]:
    """A fresh AFISMC state: the TDE's, the consequents at r(0) and the basis scratch."""
    st, warm = tde.tde_state_of(v)
    p = int(v["fuzzy.sets"])
    return AFISMCState(st, np.full((v.n, p), float(v["fuzzy.r0"])), np.zeros(p)), warm


#: TDE + AFISMC, Eq. 38: ``tau_p = Hbar (theta_ddot_d + K1 e_dot + K2 e) + N_hat + Lambda1
#: f_hat(s | r) + Lambda2 s`` with ``f_hat_i = r_i^T P_i(s_i)`` and ``r_i' = s_i P_i(s_i)``;
#: plus the PI internal-force loop (Eq. 39), ``tau = tau_p + tau_I``.
AFISMC = Law(
    name="afismc", function=afismc_law, params_type=AFISMCParams, keys=AFISMC_KEYS,
    params=afismc_params, state=afismc_state, logs=afismc_logs, applied=afismc_applied,
    doc="TDE + adaptive fuzzy integral sliding mode, Eq. 33-38",
)  # fmt: skip

"""TDE + integral sliding mode control with a sign or saturation switching term (Eq. 30)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..._jit import exact
from ..keys import Key, PerJoint, Scalar, Values
from ..law import Law
from .tde import (
    TDE_KEYS,
    TDEParams,
    tde_joint,
    tde_log_layout,
    tde_params,
    tde_sample,
    tde_state_of,
    tde_store,
    tde_store_applied,
)

#: Table 3 switching gain G = 3 on every joint.
G_PAPER = 3.0
#: Boundary layer of sat(s / Phi) [rad/s]. The paper does not give it; 0.05 is the
#: smallest value that does not chatter at 1 ms on the paper's cases (0.005 does; the
#: report includes a small sweep of case A over Phi).
PHI_DEFAULT = 0.05
SWITCHING = {"sign": 0, "sat": 1}
SW_SIGN, SW_SAT = SWITCHING["sign"], SWITCHING["sat"]


class ISMCParams(NamedTuple):
    """Compiled parameters of TDE + ISMC."""

    tde: TDEParams
    g: np.ndarray  # (n,) switching gain G [N m]
    switching: int  # SW_SIGN or SW_SAT
    phi: float  # boundary layer of sat [rad/s]


@exact
def ismc_law(c, k, kg, x, ref, tau, log):
    """Eq. 30: ``tau_p = Hbar (theta_ddot_d + K1 e_dot + K2 e) + N_hat + G sw(s)``."""
    p = c.params
    st = c.state
    tde_sample(st, kg, x)
    for j in range(tau.shape[0]):
        s, nhat, u = tde_joint(p.tde, st, k, kg, c.dt, x, ref, j)
        g = p.g[j]
        if p.switching == SW_SIGN:
            # Eq. 30 switching term G sgn(s); V = s^T s / 2 (Eq. 31) decreases (Eq. 32)
            # when G_i > |Delta_i|
            u += g * (1.0 if s > 0 else (-1.0 if s < 0 else 0.0))
        else:
            # Eq. 30 with sgn replaced by sat(s / Phi)
            y = s / p.phi
            u += g * (y if abs(y) <= 1.0 else (1.0 if y > 0 else -1.0))
        tde_store(st, kg, j, s, nhat, u, tau, log)
    return 0


@exact
def ismc_applied(c, kg, tau):
    """Applied-torque hook (:func:`..loop.register_law`): the TDE history is the state."""
    tde_store_applied(c.state, kg, tau)


def _keys(switching: str) -> dict[str, Key]:
    keys = {
        **TDE_KEYS,
        "gains.G": PerJoint("N m", G_PAPER, doc="switching gain G, Eq. 30 (Table 3)"),
    }
    if switching == "sat":
        keys["gains.Phi"] = Scalar("rad/s", PHI_DEFAULT, doc="boundary layer of sat(s / Phi)")
    return keys


def _law(switching: str) -> Law:
    def params(v: Values) -> ISMCParams:
        phi = v["gains.Phi"] if switching == "sat" else PHI_DEFAULT
        return ISMCParams(tde_params(v), np.array(v["gains.G"]), SWITCHING[switching], phi)

    return Law(
        name=f"ismc_{switching}", function=ismc_law, params_type=ISMCParams,
        keys=_keys(switching), params=params, state=tde_state_of,
        logs=lambda v: tde_log_layout(v.n, v.m), applied=ismc_applied,
        doc=f"TDE + integral sliding mode with {switching} switching, Eq. 30",
    )  # fmt: skip


#: TDE + ISMC with ``G sgn(s)`` (Eq. 30) and with ``G sat(s / Phi)``.
ISMC_SIGN, ISMC_SAT = _law("sign"), _law("sat")

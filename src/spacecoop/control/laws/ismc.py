"""TDE + integral sliding mode control with a sign or saturation switching term (Eq. 30)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .._jit import exact
from .closed_loop import register_law
from .gains import per_joint, positive_scalar
from .tde import (
    TDEController,
    TDEParams,
    TDEState,
    tde_joint,
    tde_sample,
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
    """Applied-torque hook (:func:`.closed_loop.register_law`): the TDE history is the state."""
    tde_store_applied(c.state, kg, tau)


register_law(ISMCParams, ismc_law, ismc_applied)


@dataclass
class TDEISMC(TDEController):
    """TDE-based ISMC, Eq. 30: ``tau_p = Hbar (theta_ddot_d + K1 e_dot + K2 e) + N_hat +
    G sw(s)``, ``sw = sgn`` or ``sat(. / Phi)``; plus the PI internal-force loop (Eq. 39)
    and ``tau = tau_p + tau_I`` (Eq. 22)."""

    g: float | tuple[float, ...] = G_PAPER
    switching: str = "sign"
    phi: float = PHI_DEFAULT

    def __post_init__(self) -> None:
        if self.switching not in SWITCHING:
            raise ValueError(f"TDEISMC.switching must be 'sign' or 'sat'; got {self.switching!r}")
        positive_scalar(self.phi, "TDEISMC.phi")
        super().__post_init__()

    def _bundles(self, n: int, m: int) -> tuple[ISMCParams, TDEState, int]:
        tde, state, warm = self._tde_bundles(n)
        g = per_joint(self.g, n, "G")
        params = ISMCParams(tde, g, SWITCHING[self.switching], positive_scalar(self.phi, "Phi"))
        return params, state, warm

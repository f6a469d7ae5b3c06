"""TDE + integral sliding mode control with a sign or saturation switching term (Eq. 30)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import kernels as K
from .packed import PackedController, pi_arrays
from .packing import pack, per_joint, positive_scalar
from .tde import ESTIMATORS, TDE, SlidingSurface

#: Table 3 switching gain G = 3 on every joint.
G_PAPER = 3.0
#: Boundary layer of sat(s / Phi) [rad/s]. The paper does not give it; 0.05 is the
#: smallest value that does not chatter at 1 ms on the paper's cases (0.005 does; the
#: report includes a small sweep of case A over Phi).
PHI_DEFAULT = 0.05


@dataclass
class TDEISMC(PackedController):
    """TDE-based ISMC, Eq. 30: ``tau_p = Hbar (theta_ddot_d + K1 e_dot + K2 e) + N_hat +
    G sw(s)``, ``sw = sgn`` or ``sat(. / Phi)``; plus the PI internal-force loop (Eq. 39)
    and ``tau = tau_p + tau_I`` (Eq. 22)."""

    tde: TDE = field(default_factory=TDE)
    surface: SlidingSurface = field(default_factory=SlidingSurface)
    g: float | tuple[float, ...] = G_PAPER
    switching: str = "sign"
    phi: float = PHI_DEFAULT
    tau_max: float | tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if self.switching not in ("sign", "sat"):
            raise ValueError(f"TDEISMC.switching must be 'sign' or 'sat'; got {self.switching!r}")
        positive_scalar(self.phi, "TDEISMC.phi")

    def _pack(self, n: int, m: int, dt: float) -> tuple[np.ndarray, np.ndarray, int]:
        k1, k2 = self.surface.gains(n)
        cp, cs = pack(
            n=n, m=m, family=K.FAMILY_TDE,
            switching=K.SW_SIGN if self.switching == "sign" else K.SW_SAT,
            phi=positive_scalar(self.phi, "Phi"), delay=self.tde.delay_steps,
            estimator=ESTIMATORS[self.tde.estimator], hbar=self.tde.hbar_for(n), k1=k1, k2=k2,
            g=per_joint(self.g, n, "G"),
            tau_max=None if self.tau_max is None else per_joint(self.tau_max, n, "tau_max"),
            **pi_arrays(self.internal, m, dt),
        )  # fmt: skip
        return cp, cs, self.tde.delay_steps + 2

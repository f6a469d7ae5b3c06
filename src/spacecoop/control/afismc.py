"""TDE + adaptive fuzzy integral sliding mode control (Eq. 33-38)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import kernels as K
from .packed import PackedController, pi_arrays
from .packing import pack, per_joint, positive_scalar
from .tde import ESTIMATORS, TDE, SlidingSurface

#: Table 3 (case A); case B uses 400 on every joint, case C 60.
LAMBDA1_PAPER = (360.0, 400.0, 360.0, 360.0, 360.0, 360.0) * 2
LAMBDA2_PAPER = 3.0


@dataclass(frozen=True)
class FuzzySets:
    """Single-input fuzzy system of each joint (Eq. 34-36): Gaussian sets on s_i.

    The paper gives neither the number of sets, their centres and widths nor r(0). Defaults:
    5 sets centred at -2w, -w, 0, w, 2w with w = ``spacing`` = 0.01 rad/s and width
    ``sigma`` = 0.01 rad/s, and r(0) = 0. Why: s has units of rad/s and stays within a few
    1e-3 rad/s when the paper's accuracies are reached, so the sets resolve that range; beyond
    it the normalised basis tends to the outermost set, which makes ``r^T P(s)`` a smooth,
    bounded, sign-like function whose levels the adaptive law learns from r(0) = 0 (no
    prior compensation).
    """

    sets: int = 5
    spacing: float = 0.01
    width: float = 0.01
    r0: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.sets, (int, np.integer)) or self.sets < 1:
            raise ValueError(f"FuzzySets.sets must be a whole number >= 1; got {self.sets!r}")
        positive_scalar(self.spacing, "FuzzySets.spacing")
        positive_scalar(self.width, "FuzzySets.width")
        if not np.isfinite(self.r0):
            raise ValueError(f"FuzzySets.r0 must be finite; got {self.r0!r}")

    def centres(self) -> np.ndarray:
        """Set centres [rad/s], symmetric about 0."""
        return (np.arange(self.sets) - (self.sets - 1) / 2.0) * self.spacing


@dataclass
class TDEAFISMC(PackedController):
    """TDE-based AFISMC, Eq. 38: ``tau_p = Hbar (theta_ddot_d + K1 e_dot + K2 e) + N_hat +
    Lambda1 f_hat(s | r) + Lambda2 s`` with ``f_hat_i = r_i^T P_i(s_i)`` and ``r_i' = s_i
    P_i(s_i)``; plus the PI internal-force loop (Eq. 39), ``tau = tau_p + tau_I``."""

    tde: TDE = field(default_factory=TDE)
    surface: SlidingSurface = field(default_factory=SlidingSurface)
    lambda1: float | tuple[float, ...] = LAMBDA1_PAPER
    lambda2: float | tuple[float, ...] = LAMBDA2_PAPER
    fuzzy: FuzzySets = field(default_factory=FuzzySets)
    tau_max: float | tuple[float, ...] | None = None

    def _pack(self, n: int, m: int, dt: float) -> tuple[np.ndarray, np.ndarray, int]:
        k1, k2 = self.surface.gains(n)
        cp, cs = pack(
            n=n, m=m, family=K.FAMILY_TDE, switching=K.SW_FUZZY, delay=self.tde.delay_steps,
            estimator=ESTIMATORS[self.tde.estimator], hbar=self.tde.hbar_for(n), k1=k1, k2=k2,
            lambda1=per_joint(self.lambda1, n, "Lambda1"),
            lambda2=per_joint(self.lambda2, n, "Lambda2"),
            centres=self.fuzzy.centres(), sigma=float(self.fuzzy.width), r0=float(self.fuzzy.r0),
            tau_max=None if self.tau_max is None else per_joint(self.tau_max, n, "tau_max"),
            **pi_arrays(self.internal, m, dt),
        )  # fmt: skip
        return cp, cs, self.tde.delay_steps + 2

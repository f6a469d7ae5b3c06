"""Time-delay estimation (Eq. 23-25) and the integral sliding surface (Eq. 29): the parts
shared by the ISMC and AFISMC controllers."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .packing import per_joint

#: Table 3: Hbar = diag(hbar, hbar), hbar = diag(0.26, 0.57, 0.15, 0.25, 0.02, 0.02).
HBAR_PAPER = (0.26, 0.57, 0.15, 0.25, 0.02, 0.02) * 2
#: Table 3 K1, K2 (velocity and position gains of the sliding surface).
K1_PAPER = (20.0, 30.0, 20.0, 20.0, 20.0, 20.0) * 2
K2_PAPER = (25.0, 35.0, 25.0, 25.0, 25.0, 25.0) * 2
ESTIMATORS = {"velocity": 0, "position": 1}


@dataclass(frozen=True)
class TDE:
    """Time-delay estimation ``N_hat(t) = tau_p(t - delta) - Hbar theta_ddot(t - delta)``.

    Parameters
    ----------
    hbar : sequence of float
        Diagonal of ``Hbar`` [kg m^2] (Table 3 by default).
    delay_steps : int
        ``delta`` in control periods (>= 1; cases A/B: 1, case C: 3 and 5).
    estimator : {"velocity", "position"}
        How ``theta_ddot(t - delta)`` is estimated from measured samples (accelerations are not
        measured). "velocity": the forward difference ``(theta_dot(t-delta+h) -
        theta_dot(t-delta)) / h`` -- the mean acceleration over the period in which
        ``tau_p(t - delta)`` acted under zero-order hold, so the pair is consistent (the
        backward pairing diverges at delta = 5 ms). "position": the second difference of
        the angles centred at ``t - delta``, paired with the mean of the two torques that
        acted around it. Before delta of history exists, ``N_hat`` starts from the
        controller's nominal model (its closed-chain inverse dynamics on the reference).
    """

    hbar: tuple[float, ...] = HBAR_PAPER
    delay_steps: int = 1
    estimator: str = "velocity"

    def __post_init__(self) -> None:
        if not isinstance(self.delay_steps, (int, np.integer)) or self.delay_steps < 1:
            raise ValueError(
                "TDE.delay_steps must be a whole number of control periods >= 1; got "
                f"{self.delay_steps!r}"
            )
        if self.estimator not in ESTIMATORS:
            raise ValueError(
                f"TDE.estimator must be one of {sorted(ESTIMATORS)}; got {self.estimator!r}"
            )

    def hbar_for(self, n: int) -> np.ndarray:
        return per_joint(self.hbar, n, "TDE.hbar")


def delay_steps_of(delay_s: float, dt: float) -> int:
    """``delta`` [s] as a whole number of control periods ``dt``, or a ValueError."""
    k = delay_s / dt
    if not (np.isfinite(k) and k >= 1 - 1e-9 and abs(k - round(k)) < 1e-9 * max(1.0, k)):
        raise ValueError(
            f"delay {delay_s} s must be a whole number (>= 1) of control periods of {dt} s"
        )
    return int(round(k))


@dataclass(frozen=True)
class SlidingSurface:
    """Integral sliding surface of Eq. 29: ``s = e_dot + K1 e + K2 int e - K1 e(0) - e_dot(0)``
    with ``e = theta_d - theta``, so ``s(0) = 0`` and there is no reaching phase."""

    k1: tuple[float, ...] = K1_PAPER
    k2: tuple[float, ...] = K2_PAPER

    def gains(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        return per_joint(self.k1, n, "K1"), per_joint(self.k2, n, "K2")

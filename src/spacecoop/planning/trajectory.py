"""Target trajectories in closed form: pose, twist and acceleration."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .trajectories import KIND_HELIX, _pack, check_frame


@dataclass(frozen=True)
class PaperHelix:
    """The spiral of Eq. 50, used relative to the target's start pose, constant attitude.

    ``rate = 0`` gives the closed circle; ``frame = "base"`` draws it in the base frame (see
    :mod:`.trajectories`).

    ``x(t) = [A sin(w t), c t, A cos(w t) + z0]`` with A = 0.1 m, w = 2 rad/s, c = 0.01 m/s,
    z0 = 0.5 m (paper Section 4). As this project reads it, the reference is
    ``x_d(t) = x_t(0) + x(t) - x(0)``: the target starts on its trajectory, whatever its
    initial position, and keeps its initial attitude.
    """

    amplitude: float = 0.1
    omega: float = 2.0
    rate: float = 0.01
    z0: float = 0.5
    frame: str = "inertial"

    def __post_init__(self) -> None:
        for name in ("amplitude", "omega", "rate", "z0"):
            if not np.isfinite(getattr(self, name)):
                raise ValueError(f"PaperHelix.{name} must be finite; got {getattr(self, name)!r}")
        check_frame("PaperHelix", self.frame)

    def pack(self, p_rel0: np.ndarray, R_rel0: np.ndarray) -> np.ndarray:
        """Packed for the compiled planner (:mod:`.trajectories`; z0 only offsets Eq. 50's
        curve, which is used relative to the start pose)."""
        par = [self.amplitude, self.omega, self.rate]
        return _pack(KIND_HELIX, self.frame, par, p_rel0, R_rel0)

    def displacement(self, t: np.ndarray | float) -> np.ndarray:
        """``x(t) - x(0)`` [m], shape (..., 3)."""
        t = np.asarray(t, dtype=float)
        A, w, c = self.amplitude, self.omega, self.rate
        return np.stack([A * np.sin(w * t), c * t, A * (np.cos(w * t) - 1.0)], axis=-1)

    def velocity(self, t: np.ndarray | float) -> np.ndarray:
        """``x'(t)`` [m/s], shape (..., 3)."""
        t = np.asarray(t, dtype=float)
        A, w, c = self.amplitude, self.omega, self.rate
        return np.stack([A * w * np.cos(w * t), c + 0 * t, -A * w * np.sin(w * t)], axis=-1)

    def acceleration(self, t: np.ndarray | float) -> np.ndarray:
        """``x''(t)`` [m/s^2], shape (..., 3)."""
        t = np.asarray(t, dtype=float)
        A, w = self.amplitude, self.omega
        return np.stack([-A * w * w * np.sin(w * t), 0 * t, -A * w * w * np.cos(w * t)], axis=-1)

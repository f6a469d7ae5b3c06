"""Joint friction (Eq. 52a, 52b) and disturbance torques (Eq. 53), zero by default.

Each is a small frozen dataclass that packs itself into arrays for the compiled loop
(:func:`spacecoop.sim.kernels.friction_torque`, :func:`~spacecoop.sim.kernels.disturbance_torque`).
Friction opposes motion: the plant sees ``tau - tau_f(theta_dot) - tau_d(t)`` (Eq. 20).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

FRICTION_NONE, FRICTION_LINEAR, FRICTION_STRIBECK = 0, 1, 2


def _per_joint(value: float | tuple[float, ...] | np.ndarray, n: int, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim > 1 or (arr.ndim == 1 and arr.size != n):
        raise ValueError(f"{name} must be a scalar or one value per joint ({n}); got {value!r}")
    a = np.broadcast_to(arr, (n,)).copy()
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ValueError(f"{name} must be finite and >= 0 (scalar or one per joint); got {value!r}")
    return a


@dataclass(frozen=True)
class NoFriction:
    """Frictionless joints (paper case A)."""

    kind: str = field(default="none", init=False)

    def pack(self, n: int) -> tuple[int, np.ndarray]:
        return FRICTION_NONE, np.zeros((n, 5))


@dataclass(frozen=True)
class LinearFriction:
    """Viscous friction ``tau_f = c theta_dot`` (Eq. 52a, paper: c = 0.1 N m s/rad)."""

    coefficient: float | tuple[float, ...] = 0.1
    kind: str = field(default="linear", init=False)

    def pack(self, n: int) -> tuple[int, np.ndarray]:
        p = np.zeros((n, 5))
        p[:, 0] = _per_joint(self.coefficient, n, "LinearFriction.coefficient")
        return FRICTION_LINEAR, p


@dataclass(frozen=True)
class StribeckFriction:
    """Stribeck friction, Eq. 52b (constants of the paper, Section 4.2, after its ref. [44]).

    ``tau_f = f_v theta_dot + (f_c + f_cs sech(beta theta_dot)) tanh(alpha theta_dot)``.

    The sign function of a Coulomb term is replaced in Eq. 52b itself by ``tanh(alpha
    theta_dot)``, which is smooth through zero velocity; no event handling is needed and the
    fixed-step integrator does not chatter provided the friction's slope at zero,
    ``(f_c + f_cs) alpha`` = 15.3 N m s/rad with the paper's numbers, times the step over
    the smallest joint inertia stays inside RK4's stability region (|h lambda| < 2.78:
    h = 1 ms and 0.02 kg m^2 give 0.77).
    """

    fv: float = 0.00986
    fc: float = 0.743
    fcs: float = 3.99
    alpha: float = 3.24
    beta: float = 0.799
    kind: str = field(default="stribeck", init=False)

    def pack(self, n: int) -> tuple[int, np.ndarray]:
        p = np.zeros((n, 5))
        for i, (name, v) in enumerate(
            [("fv", self.fv), ("fc", self.fc), ("fcs", self.fcs), ("alpha", self.alpha),
             ("beta", self.beta)]
        ):  # fmt: skip
            p[:, i] = _per_joint(v, n, f"StribeckFriction.{name}")
        return FRICTION_STRIBECK, p


Friction = NoFriction | LinearFriction | StribeckFriction


@dataclass(frozen=True)
class SinusoidalDisturbance:
    """Joint disturbance ``tau_d,j(t) = A_j sum_i sin(w_i t + phi_i)`` (Eq. 53 form).

    Parameters
    ----------
    amplitudes : sequence of float
        ``A_j`` per joint [N m]; empty means no disturbance.
    frequencies : sequence of float
        ``w_i`` [rad/s].
    phases : sequence of float
        ``phi_i`` [rad], default zeros.
    """

    amplitudes: tuple[float, ...] = ()
    frequencies: tuple[float, ...] = ()
    phases: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        for name in ("amplitudes", "frequencies", "phases"):
            vals = tuple(float(x) for x in getattr(self, name))
            if not all(np.isfinite(vals)):
                raise ValueError(f"SinusoidalDisturbance.{name} must be finite; got {vals}")
            object.__setattr__(self, name, vals)
        if any(a != 0.0 for a in self.amplitudes) and not self.frequencies:
            raise ValueError(
                "SinusoidalDisturbance.frequencies must be given when amplitudes are nonzero"
            )
        if self.phases and len(self.phases) != len(self.frequencies):
            raise ValueError(
                "SinusoidalDisturbance.phases must have one entry per frequency; got "
                f"{len(self.phases)} phases for {len(self.frequencies)} frequencies"
            )

    @classmethod
    def paper(cls, n_arms: int = 2) -> SinusoidalDisturbance:
        """Eq. 53: 0.03 N m on joints 1-3 and 0.02 N m on joints 4-6 of every arm, times
        ``sin(2 pi t) + sin(0.5 pi t)``."""
        return cls(
            amplitudes=(0.03, 0.03, 0.03, 0.02, 0.02, 0.02) * n_arms,
            frequencies=(2 * np.pi, 0.5 * np.pi),
        )

    def pack(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        amp = np.zeros(n)
        if self.amplitudes:
            if len(self.amplitudes) != n:
                raise ValueError(
                    f"SinusoidalDisturbance.amplitudes must have one entry per joint ({n}); "
                    f"got {len(self.amplitudes)}"
                )
            amp[:] = self.amplitudes
        w = np.asarray(self.frequencies, dtype=float)
        ph = np.asarray(self.phases, dtype=float) if self.phases else np.zeros_like(w)
        return amp, w, ph

    def torque(self, t: float, n: int) -> np.ndarray:
        """Disturbance torques at time ``t`` (for checks and plots)."""
        amp, w, ph = self.pack(n)
        return amp * float(np.sum(np.sin(w * t + ph)))

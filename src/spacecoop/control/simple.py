"""Simple controllers: zero torque (passive plant) and joint PD."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..dynamics.compiled import CompiledModel
from .base import CompiledLaw, Measurement
from .kernels import KIND_PD, KIND_ZERO


@dataclass
class ZeroTorque:
    """No actuation: every joint torque is zero."""

    def reset(self, model: CompiledModel, dt: float) -> None:
        self._n = model.n_joints

    def step(self, meas: Measurement) -> np.ndarray:
        return np.zeros(self._n)

    def compiled(self, model: CompiledModel, dt: float, t: np.ndarray) -> CompiledLaw:
        return CompiledLaw(KIND_ZERO, model, np.zeros(1), np.zeros(1), np.zeros((t.size, 1)))


@dataclass
class JointPD:
    """Joint PD about a fixed posture: ``tau = Kp (theta_0 - theta) - Kd theta_dot``.

    Parameters
    ----------
    kp, kd : float or sequence of float
        Gains [N m/rad], [N m s/rad], scalar or one per joint.
    posture : sequence of float, optional
        Held joint angles [rad]; default the model's initial configuration.
    """

    kp: float | tuple[float, ...] = 50.0
    kd: float | tuple[float, ...] = 10.0
    posture: tuple[float, ...] | None = None

    def _gains(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        kp = np.broadcast_to(np.asarray(self.kp, dtype=float), (n,))
        kd = np.broadcast_to(np.asarray(self.kd, dtype=float), (n,))
        for name, g in (("kp", kp), ("kd", kd)):
            if not np.all(np.isfinite(g)) or np.any(g < 0):
                raise ValueError(f"JointPD.{name} must be finite and >= 0; got {g.tolist()}")
        return kp, kd, np.asarray(self.posture if self.posture is not None else [], dtype=float)

    def reset(self, model: CompiledModel, dt: float) -> None:
        self._kp, self._kd, post = self._gains(model.n_joints)
        self._post = post if post.size else model.initial_configuration()[7:]

    def step(self, meas: Measurement) -> np.ndarray:
        return self._kp * (self._post - meas.q) - self._kd * meas.qd

    def compiled(self, model: CompiledModel, dt: float, t: np.ndarray) -> CompiledLaw:
        self.reset(model, dt)
        n = model.n_joints
        ref = np.zeros((t.size, 2 * n))
        ref[:, :n] = self._post
        return CompiledLaw(
            KIND_PD, model, np.concatenate([self._kp, self._kd]), np.zeros(1), ref,
            log={"e": (0, (n,), "rad")},
        )  # fmt: skip

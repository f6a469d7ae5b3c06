"""Joint PD, ``tau_p = Kp e + Kd e_dot`` with ``e = theta_d - theta``: one compiled law for
the posture controller :class:`JointPD` (fixed ``theta_d``, no internal-force loop) and the
baseline :class:`TrackingPD` (the planned reference, with the PI loop of Eq. 39)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from .._jit import exact
from ..dynamics.compiled import CompiledModel
from ..dynamics.layout import Q_BASE, joint_angle, joint_rate
from .base import CompiledLaw, Measurement
from .closed_loop import Ref, register_law
from .gains import per_joint
from .packed import PackedController, controller_bundle, open_loop

#: Tracking-PD baseline gains: critically damped at 10 rad/s is Kp = 100, Kd = 20; Kp = 200
#: is stiffer (the README's "baselines" row).
KP_TRACKING, KD_TRACKING = 200.0, 20.0
#: Posture PD gains (a passive-looking hold, used by the plant tests and benchmarks).
KP_POSTURE, KD_POSTURE = 50.0, 10.0


class PDParams(NamedTuple):
    """Compiled parameters of the joint PD."""

    kp: np.ndarray  # (n,) [N m/rad]
    kd: np.ndarray  # (n,) [N m s/rad]
    log_e: int  # log column of e (n wide), -1: not logged
    log_tau: int  # log column of tau_p (n wide), -1: not logged


@exact
def pd_law(c, k, kg, x, ref, tau, log):
    """``tau_p = Kp e + Kd e_dot`` on the reference rows."""
    p = c.params
    n = tau.shape[0]
    for j in range(n):
        e = ref.q[k, j] - joint_angle(x, j)
        ed = ref.qd[k, j] - joint_rate(x, n, j)
        tau[j] = p.kp[j] * e + p.kd[j] * ed
        if p.log_e >= 0:
            log[p.log_e + j] = e
        if p.log_tau >= 0:
            log[p.log_tau + j] = tau[j]
    return 0


register_law(PDParams, pd_law)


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

    kp: float | tuple[float, ...] = KP_POSTURE
    kd: float | tuple[float, ...] = KD_POSTURE
    posture: tuple[float, ...] | None = None

    def _gains(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        kp = per_joint(self.kp, n, "JointPD.kp", positive=False)
        kd = per_joint(self.kd, n, "JointPD.kd", positive=False)
        return kp, kd, np.asarray(self.posture if self.posture is not None else [], dtype=float)

    def check(self, plant: CompiledModel, dt: float) -> None:
        """Validate the gains and the posture for ``plant``'s joints (the constructor does
        not know them)."""
        n = plant.n_joints
        post = self._gains(n)[2]
        if post.size and post.shape != (n,):
            raise ValueError(f"JointPD.posture must have {n} angles; got {post.size}")

    def reset(self, model: CompiledModel, dt: float) -> None:
        self._kp, self._kd, post = self._gains(model.n_joints)
        self._post = post if post.size else model.initial_configuration()[Q_BASE:]

    def step(self, meas: Measurement) -> np.ndarray:
        return self._kp * (self._post - meas.q) - self._kd * meas.qd

    def compiled(self, model: CompiledModel, dt: float, t: np.ndarray) -> CompiledLaw:
        self.reset(model, dt)
        n, m = model.n_joints, model.n_arms
        post = self._post

        def rows(k0: int, count: int) -> Ref:  # made per segment: no table of the whole run
            z = np.zeros((count, n))
            return Ref(np.tile(post, (count, 1)), z, z, z)

        c = controller_bundle(PDParams(self._kp, self._kd, 0, -1), (), open_loop(n, m), model, dt)
        return CompiledLaw(c, None, model, log={"e": (0, (n,), "rad")}, rows=rows)


@dataclass
class TrackingPD(PackedController):
    """Joint PD on the planned reference, ``tau_p = Kp e + Kd e_dot`` (no model), with the
    PI internal-force loop."""

    kp: float | tuple[float, ...] = KP_TRACKING
    kd: float | tuple[float, ...] = KD_TRACKING

    def _bundles(self, n: int, m: int) -> tuple[Any, Any, int]:
        kp, kd = per_joint(self.kp, n, "Kp"), per_joint(self.kd, n, "Kd")
        return PDParams(kp, kd, -1, self._logs(n, m)["tau_p"][0]), (), 0

    def _logs(self, n: int, m: int) -> dict[str, tuple[int, tuple[int, ...], str]]:
        return baseline_log_layout(n, m)


def baseline_log_layout(n: int, m: int) -> dict[str, tuple[int, tuple[int, ...], str]]:
    """Logged internals of the baselines: tracking error, tau_p and the PI loop's signals."""
    return {
        "e": (0, (n,), "rad"),
        "tau_p": (n, (n,), "N m"),
        "tau_I": (2 * n, (n,), "N m"),
        "e_f": (3 * n, (6 * m,), "N, N m"),
    }

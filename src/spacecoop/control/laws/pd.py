"""Joint PD, ``tau_p = Kp e + Kd e_dot`` with ``e = theta_d - theta``: one compiled law for
the posture controller :class:`JointPD` (kind ``pd``: fixed ``theta_d``, no internal-force
loop) and the tracking baseline (kind ``pd_track``: the planned reference, with the PI loop
of Eq. 39)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from ..._jit import exact
from ...dynamics.compiled import CompiledModel
from ...dynamics.layout import Q_BASE, joint_angle, joint_rate
from ...sim.protocol import Measurement
from ..compiled_law import CompiledLaw
from ..keys import Key, PerJoint, Values, per_joint
from ..law import Law, LogLayout, control_data, open_loop
from ..loop import Ref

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

        c = control_data(PDParams(self._kp, self._kd, 0, -1), (), open_loop(n, m), model, dt)
        return CompiledLaw(c, None, model, log={"e": (0, (n,), "rad")}, rows=rows)


def baseline_log_layout(n: int, m: int) -> LogLayout:
    """Logged internals of the baselines: tracking error, tau_p and the PI loop's signals."""
    return {
        "e": (0, (n,), "rad"),
        "tau_p": (n, (n,), "N m"),
        "tau_I": (2 * n, (n,), "N m"),
        "e_f": (3 * n, (6 * m,), "N, N m"),
    }


def pd_gains(kp: float, kd: float, unit_p: str, unit_d: str, strict: bool) -> dict[str, Key]:
    """``gains.Kp`` and ``gains.Kd`` per joint, >= 0 (> 0 with ``strict``)."""
    return {
        "gains.Kp": PerJoint(unit_p, kp, strict=strict, doc="proportional gain"),
        "gains.Kd": PerJoint(unit_d, kd, strict=strict, doc="derivative gain"),
    }


def _posture(law: Law, model: Any, reference: Any, v: Values) -> JointPD:
    return JointPD(kp=tuple(v["gains.Kp"]), kd=tuple(v["gains.Kd"]))


#: The posture PD (:class:`JointPD`): holds the initial configuration, no internal force.
PD = Law(
    name="pd", function=pd_law, params_type=PDParams,
    keys=pd_gains(KP_POSTURE, KD_POSTURE, "N m/rad", "N m s/rad", False),
    params=lambda v: PDParams(np.array(v["gains.Kp"]), np.array(v["gains.Kd"]), 0, -1),
    state=lambda v: ((), 0), logs=lambda v: {"e": (0, (v.n,), "rad")}, reference="posture",
    internal_force=False, factory=_posture, doc="joint PD about the initial posture",
)  # fmt: skip

#: Joint PD on the planned reference, ``tau_p = Kp e + Kd e_dot`` (no model), with the PI
#: internal-force loop: the tracking baseline.
PD_TRACK = Law(
    name="pd_track", function=pd_law, params_type=PDParams,
    keys=pd_gains(KP_TRACKING, KD_TRACKING, "N m/rad", "N m s/rad", True),
    params=lambda v: PDParams(np.array(v["gains.Kp"]), np.array(v["gains.Kd"]), -1,
                              baseline_log_layout(v.n, v.m)["tau_p"][0]),
    state=lambda v: ((), 0), logs=lambda v: baseline_log_layout(v.n, v.m),
    doc="joint PD on the planned reference, with the PI of Eq. 39 (baseline)",
)  # fmt: skip

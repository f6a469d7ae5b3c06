"""Baselines to compare the paper's controllers against: computed torque on the nominal
model and joint PD, both tracking the planned joint reference, both with the PI
internal-force loop of Eq. 39."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import kernels as K
from .packed import PackedController, pi_arrays
from .packing import pack, per_joint


@dataclass
class ComputedTorque(PackedController):
    """Computed-torque control (CTC) on the controller's nominal closed-chain model.

    ``tau_p`` is the minimum-norm torque that makes the nominal closed chain follow
    ``theta_ddot_d + Kd e_dot + Kp e`` (least squares over the loop-consistent
    accelerations); its accuracy depends entirely on the model (paper Section 1).
    Defaults Kp = 100, Kd = 20 (critically damped, 10 rad/s).
    """

    kp: float | tuple[float, ...] = 100.0
    kd: float | tuple[float, ...] = 20.0

    def _pack(self, n: int, m: int, dt: float) -> tuple[np.ndarray, np.ndarray, int]:
        cp, cs = pack(
            n=n, m=m, family=K.FAMILY_CTC, k1=per_joint(self.kd, n, "Kd"),
            k2=per_joint(self.kp, n, "Kp"), **pi_arrays(self.internal, m, dt),
        )  # fmt: skip
        return cp, cs, 0


@dataclass
class TrackingPD(PackedController):
    """Joint PD on the planned reference, ``tau_p = Kp e + Kd e_dot`` (no model)."""

    kp: float | tuple[float, ...] = 200.0
    kd: float | tuple[float, ...] = 20.0

    def _pack(self, n: int, m: int, dt: float) -> tuple[np.ndarray, np.ndarray, int]:
        cp, cs = pack(
            n=n, m=m, family=K.FAMILY_PD, k1=per_joint(self.kd, n, "Kd"),
            k2=per_joint(self.kp, n, "Kp"), **pi_arrays(self.internal, m, dt),
        )  # fmt: skip
        return cp, cs, 0

"""Simple controllers: zero torque (passive plant) and joint PD (:mod:`.pd`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .._jit import exact
from ..dynamics.compiled import CompiledModel
from .base import CompiledLaw, Measurement
from .closed_loop import reference_rows, register_law
from .packed import controller_bundle, open_loop
from .pd import JointPD

__all__ = ["JointPD", "ZeroParams", "ZeroTorque", "zero_law"]


class ZeroParams(NamedTuple):
    """The zero law has no parameters; the bundle names the law."""

    n: int  # joints


@exact
def zero_law(c, k, kg, x, ref, tau, log):
    """Every joint torque zero."""
    for j in range(tau.shape[0]):
        tau[j] = 0.0
    return 0


register_law(ZeroParams, zero_law)


@dataclass
class ZeroTorque:
    """No actuation: every joint torque is zero."""

    def reset(self, model: CompiledModel, dt: float) -> None:
        self._n = model.n_joints

    def step(self, meas: Measurement) -> np.ndarray:
        return np.zeros(self._n)

    def compiled(self, model: CompiledModel, dt: float, t: np.ndarray) -> CompiledLaw:
        n, m = model.n_joints, model.n_arms
        c = controller_bundle(ZeroParams(n), (), open_loop(n, m), model, dt)
        return CompiledLaw(c, None, model, rows=lambda k0, count: reference_rows(count, n))

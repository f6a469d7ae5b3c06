"""Zero torque: the passive plant."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from ..._jit import exact
from ...dynamics.compiled import CompiledModel
from ...sim.protocol import Measurement
from ..compiled_law import CompiledLaw
from ..keys import Values
from ..law import Law, control_data, open_loop
from ..loop import reference_rows

__all__ = ["ZERO", "ZeroParams", "ZeroTorque", "zero_law"]


class ZeroParams(NamedTuple):
    """The zero law has no parameters; the bundle names the law."""

    n: int  # joints


@exact
def zero_law(c, k, kg, x, ref, tau, log):
    """Every joint torque zero."""
    for j in range(tau.shape[0]):
        tau[j] = 0.0
    return 0


@dataclass
class ZeroTorque:
    """No actuation: every joint torque is zero."""

    def reset(self, model: CompiledModel, dt: float) -> None:
        self._n = model.n_joints

    def step(self, meas: Measurement) -> np.ndarray:
        return np.zeros(self._n)

    def compiled(self, model: CompiledModel, dt: float, t: np.ndarray) -> CompiledLaw:
        n, m = model.n_joints, model.n_arms
        c = control_data(ZeroParams(n), (), open_loop(n, m), model, dt)
        return CompiledLaw(c, None, model, rows=lambda k0, count: reference_rows(count, n))


def _zero(law: Law, model: Any, reference: Any, v: Values) -> ZeroTorque:
    return ZeroTorque()


#: No actuation (:class:`ZeroTorque`).
ZERO = Law(
    name="zero", function=zero_law, params_type=ZeroParams, keys={},
    params=lambda v: ZeroParams(v.n), state=lambda v: ((), 0), logs=lambda v: {},
    reference="none", internal_force=False, factory=_zero, doc="every joint torque zero",
)  # fmt: skip

"""What the simulator knows of a controller: the :class:`Controller` protocol, the
:class:`Measurement` it is given, and the :class:`CompiledController` form that runs a whole
segment of the closed loop in compiled code (built-in laws, :mod:`spacecoop.control`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..dynamics.compiled import CompiledModel
from .kernels import PlantData, PlantModel, Samples


@dataclass(frozen=True)
class Measurement:
    """What the controller sees at a control sample (SI, inertial frame).

    Attributes
    ----------
    t : float
        Sample time [s].
    q, qd : ndarray, shape (n,)
        Joint angles [rad] and rates [rad/s], arm 1 first.
    base_position : ndarray, shape (3,)
    base_quaternion : ndarray, shape (4,)
        w, x, y, z.
    base_twist : ndarray, shape (6,)
        [v of the base origin; w].
    wrenches : ndarray, shape (m, 6)
        Wrist force/torque sensors: wrench each end effector applies to the target, moment
        about the end-effector origin, from the previous sample (the sensors read before the
        new command acts).
    """

    t: float
    q: np.ndarray
    qd: np.ndarray
    base_position: np.ndarray
    base_quaternion: np.ndarray
    base_twist: np.ndarray
    wrenches: np.ndarray


class CompiledController(Protocol):
    """A control law bound to its parameters, state and reference, run by the simulator one
    segment of samples at a time (:func:`spacecoop.sim.simulate`)."""

    log: dict[str, tuple[int, tuple[int, ...], str]]

    @property
    def log_size(self) -> int:
        """Width of the controller's log row."""
        ...

    def run(
        self, pm: PlantModel, pd: PlantData, x: np.ndarray, k0: int, out: Samples
    ) -> tuple[int, int]:
        """Run ``out.t.size`` periods from run sample ``k0``; ``(periods done, status)``."""
        ...


@runtime_checkable
class Controller(Protocol):
    """Joint-torque controller: ``reset`` before a run, ``step`` at every control sample."""

    def reset(self, model: CompiledModel, dt: float) -> None:
        """Prepare for a run on ``model`` with control period ``dt`` [s]."""

    def step(self, meas: Measurement) -> np.ndarray:
        """Joint torques [N m] to hold over the coming period."""
        ...


def config_of(obj: Any) -> dict[str, Any]:
    """A TOML-serialisable description of a controller: its ``config()`` if it has one, else
    its class and its plain fields (numbers, strings, lists)."""
    if callable(getattr(obj, "config", None)):
        return dict(obj.config())
    out: dict[str, Any] = {"class": type(obj).__name__}
    for k, v in getattr(obj, "__dict__", {}).items():
        if k.startswith("_"):
            continue
        if isinstance(v, np.ndarray):
            v = v.tolist()
        if isinstance(v, (int, float, str, bool, list, tuple)):
            out[k] = list(v) if isinstance(v, tuple) else v
    return out

"""The one protocol every controller implements, and the compiled form of built-in laws.

A controller maps what a real robot measures (:class:`Measurement`) to joint torques. Any
object with ``reset`` and ``step`` is a controller and runs in the simulation loop one
control period at a time from Python. Built-in controllers also provide ``compiled``,
returning a :class:`CompiledLaw` that the loop runs entirely inside numba (no Python per
step); both paths give the same result.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..dynamics.compiled import CompiledModel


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


@dataclass
class CompiledLaw:
    """A control law packed for the compiled loop (:mod:`.kernels`).

    Attributes
    ----------
    kind : int
        Law code of :func:`.kernels.control_law`.
    model : CompiledModel
        The controller's own model (may differ from the plant's: model uncertainty).
    params : ndarray
        Gains, packed.
    state : ndarray
        Internal state, updated in place by the loop.
    ref : ndarray, shape (K, r)
        Reference row per sample.
    log : dict[str, tuple[int, tuple[int, ...], str]]
        Logged internals: name -> (offset in the log row, shape per sample, unit).
    width : int
        Log row width when the law needs scratch space beyond its logged entries.
    """

    kind: int
    model: CompiledModel
    params: np.ndarray
    state: np.ndarray
    ref: np.ndarray
    log: dict[str, tuple[int, tuple[int, ...], str]] = field(default_factory=dict)
    width: int = 0

    @property
    def log_size(self) -> int:
        """Width of one log row: the logged entries, or ``width`` if larger (scratch)."""
        used = max((o + int(np.prod(s)) for o, s, _ in self.log.values()), default=0)
        return max(used, self.width)


@runtime_checkable
class Controller(Protocol):
    """Joint-torque controller: ``reset`` before a run, ``step`` at every control sample."""

    def reset(self, model: CompiledModel, dt: float) -> None:
        """Prepare for a run on ``model`` with control period ``dt`` [s]."""

    def step(self, meas: Measurement) -> np.ndarray:
        """Joint torques [N m] to hold over the coming period."""
        ...


def config_of(obj: Any) -> dict[str, Any]:
    """A TOML-serialisable description of a controller (its class and dataclass fields)."""
    out: dict[str, Any] = {"class": type(obj).__name__}
    for k, v in getattr(obj, "__dict__", {}).items():
        if k.startswith("_"):
            continue
        if isinstance(v, np.ndarray):
            v = v.tolist()
        if isinstance(v, (int, float, str, bool, list, tuple)):
            out[k] = list(v) if isinstance(v, tuple) else v
    return out

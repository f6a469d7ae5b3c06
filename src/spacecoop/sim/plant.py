"""The simulated plant: a system, its closed chain, friction, disturbance and safety limits."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..dynamics.closed_chain import BAUMGARTE
from ..dynamics.compiled import CompiledModel, compile_system
from ..model.system import System
from .forces import Friction, NoFriction, SinusoidalDisturbance


@dataclass(frozen=True)
class Plant:
    """What the simulator integrates (the "real robot").

    Parameters
    ----------
    system : System
        The plant's own description (may differ from the controller's model).
    friction : NoFriction | LinearFriction | StribeckFriction
        Joint friction (Eq. 52), zero by default.
    disturbance : SinusoidalDisturbance
        Joint disturbance torques (Eq. 53), zero by default.
    baumgarte : (float, float)
        Constraint stabilisation gains (alpha, beta) [1/s], see
        :data:`spacecoop.dynamics.closed_chain.BAUMGARTE`.
    loop_tolerance : float
        Largest grasp position error [m] before the run is stopped as diverged (1 mm: the
        loops are held to ~1e-12 m in normal runs, so this only triggers on a real failure).
    blowup : float
        Largest absolute state entry before the run is stopped as diverged.
    """

    system: System
    friction: Friction = field(default_factory=NoFriction)
    disturbance: SinusoidalDisturbance = field(default_factory=SinusoidalDisturbance)
    baumgarte: tuple[float, float] = BAUMGARTE
    loop_tolerance: float = 1e-3
    blowup: float = 1e6
    model: CompiledModel = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("loop_tolerance", "blowup"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"Plant.{name} must be a positive number; got {v!r}")
        if len(self.baumgarte) != 2 or not all(np.isfinite(b) and b >= 0 for b in self.baumgarte):
            raise ValueError(f"Plant.baumgarte must be two numbers >= 0; got {self.baumgarte!r}")
        # pack once now so that a bad friction or disturbance fails here, not in simulate
        self.friction.pack(self.system.n_joints)
        self.disturbance.pack(self.system.n_joints)
        object.__setattr__(self, "model", compile_system(self.system, target=True))

    def config(self) -> dict[str, Any]:
        """TOML-serialisable description."""
        return {
            "system": self.system.name,
            "friction": {"kind": self.friction.kind, **_fields(self.friction)},
            "disturbance": _fields(self.disturbance),
            "baumgarte": list(self.baumgarte),
            "loop_tolerance_m": self.loop_tolerance,
        }


def _fields(obj: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in obj.__dict__.items():
        if k == "kind":
            continue
        out[k] = list(v) if isinstance(v, tuple) else v
    return out

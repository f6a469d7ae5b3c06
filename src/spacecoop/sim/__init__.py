"""Plant, integrators, simulation loop and results."""

from .forces import LinearFriction, NoFriction, SinusoidalDisturbance, StribeckFriction
from .loop import SimulationDiverged, simulate
from .plant import Plant
from .result import SimulationResult

__all__ = [
    "LinearFriction",
    "NoFriction",
    "Plant",
    "SimulationDiverged",
    "SimulationResult",
    "SinusoidalDisturbance",
    "StribeckFriction",
    "simulate",
]

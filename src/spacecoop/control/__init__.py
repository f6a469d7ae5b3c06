"""Controllers: one protocol, compiled built-in laws."""

from .base import CompiledLaw, Controller, Measurement
from .simple import JointPD, ZeroTorque

__all__ = ["CompiledLaw", "Controller", "JointPD", "Measurement", "ZeroTorque"]

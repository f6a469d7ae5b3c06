"""System description of free-floating multi-arm space robots: data classes, TOML I/O, presets.

Examples
--------
>>> from spacecoop.model import load_preset
>>> system = load_preset("paper")
>>> system.n_arms, system.n_joints
(2, 12)
"""

from .io import dumps_system, load_system, loads_system, save_system
from .presets import load_preset, preset_names
from .system import (
    CONVENTIONS,
    Arm,
    Base,
    DHRow,
    Link,
    System,
    Target,
    ValidationError,
    rigid_transform,
)

__all__ = [
    "CONVENTIONS",
    "Arm",
    "Base",
    "DHRow",
    "Link",
    "System",
    "Target",
    "ValidationError",
    "dumps_system",
    "load_preset",
    "load_system",
    "loads_system",
    "preset_names",
    "rigid_transform",
    "save_system",
]

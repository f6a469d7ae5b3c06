"""System description of free-floating multi-arm space robots: data classes, TOML I/O, presets.

Examples
--------
>>> from spacecoop.model import load_preset
>>> system = load_preset("paper")
>>> system.n_arms, system.n_joints
(2, 12)
"""

from .dh import dh_arm, dh_split
from .io import dumps_system, load_system, loads_system, save_system
from .presets import load_preset, preset_names
from .system import (
    CONVENTIONS,
    Arm,
    Base,
    DHRow,
    Joint,
    Link,
    RootBody,
    System,
    Target,
    ValidationError,
    rigid_transform,
)
from .urdf import urdf_arm

__all__ = [
    "CONVENTIONS",
    "Arm",
    "Base",
    "DHRow",
    "Joint",
    "Link",
    "RootBody",
    "System",
    "Target",
    "ValidationError",
    "dh_arm",
    "dh_split",
    "dumps_system",
    "load_preset",
    "load_system",
    "loads_system",
    "preset_names",
    "rigid_transform",
    "save_system",
    "urdf_arm",
]

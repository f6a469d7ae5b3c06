"""Spatial algebra, kinematics and dynamics of free-floating multi-arm systems."""

from . import percall
from .compiled import CompiledModel, compile_system
from .kinematics import (
    end_effector_poses,
    generalized_jacobian,
    gjm,
    jacobians,
    link_poses,
    momentum,
    momentum_matrices,
    target_pose,
)
from .tree import bias_forces, forward_dynamics, inverse_dynamics, mass_matrix

__all__ = [
    "CompiledModel",
    "compile_system",
    "bias_forces",
    "end_effector_poses",
    "forward_dynamics",
    "generalized_jacobian",
    "gjm",
    "inverse_dynamics",
    "jacobians",
    "link_poses",
    "mass_matrix",
    "momentum",
    "momentum_matrices",
    "percall",
    "target_pose",
]

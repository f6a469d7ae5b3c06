"""References: the target trajectory of Eq. 50 and the joint references of Eq. 8-9."""

from .initial import consistent_rate_error, perturbed_start
from .joint_reference import (
    JointLimitError,
    JointReference,
    ReferencePlan,
    SingularReference,
    initial_state,
    plan_joint_reference,
)
from .trajectory import PaperHelix

__all__ = [
    "JointLimitError",
    "JointReference",
    "PaperHelix",
    "ReferencePlan",
    "SingularReference",
    "consistent_rate_error",
    "initial_state",
    "perturbed_start",
    "plan_joint_reference",
]

"""References: the target trajectory of Eq. 50 and the joint references of Eq. 8-9."""

from .joint_reference import (
    JointReference,
    ReferencePlan,
    SingularReference,
    initial_state,
    plan_joint_reference,
)
from .trajectory import PaperHelix

__all__ = [
    "JointReference",
    "PaperHelix",
    "ReferencePlan",
    "SingularReference",
    "initial_state",
    "plan_joint_reference",
]

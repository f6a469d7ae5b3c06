"""Baselines to compare the paper's controllers against: computed torque on the nominal
model (:mod:`.ctc`) and joint PD (:mod:`.pd`), both tracking the planned joint reference,
both with the PI internal-force loop of Eq. 39."""

from .ctc import ComputedTorque
from .pd import TrackingPD

__all__ = ["ComputedTorque", "TrackingPD"]

"""Estimators over simulated ToA ranges: EKFs (filterpy) and factor-graph smoothers (gtsam).

This is the only package that loads filterpy or gtsam.
"""

from dyncrb.estimation.ekf import (
    NEIGHBOUR_MODES,
    UPDATE_FORMS,
    FilterRecord,
    JointEKF,
    LocalEKF,
    joseph_update,
    propagate_step,
)
from dyncrb.estimation.neighbourhood import NeighbourhoodEKF

__all__ = [
    "NEIGHBOUR_MODES",
    "UPDATE_FORMS",
    "FilterRecord",
    "JointEKF",
    "LocalEKF",
    "NeighbourhoodEKF",
    "joseph_update",
    "propagate_step",
]

"""Performance bounds: Fisher information and instantaneous CRBs."""

from dyncrb.bounds.crb import (
    RCRB_CONVENTIONS,
    InstantaneousBound,
    crb_neighbours_known,
    rcrb_from_trace,
    trace_inverse_3x3,
)
from dyncrb.bounds.fim import identifiability, joint_fim, per_satellite_fim, range_jacobian

__all__ = [
    "RCRB_CONVENTIONS",
    "InstantaneousBound",
    "crb_neighbours_known",
    "identifiability",
    "joint_fim",
    "per_satellite_fim",
    "range_jacobian",
    "rcrb_from_trace",
    "trace_inverse_3x3",
]

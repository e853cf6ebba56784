"""Performance bounds: Fisher information, instantaneous CRBs and posterior CRBs."""

from dyncrb.bounds.crb import (
    RCRB_CONVENTIONS,
    InstantaneousBound,
    crb_neighbours_known,
    rcrb_from_trace,
    trace_inverse_3x3,
)
from dyncrb.bounds.dynamic import (
    PerSatelliteBound,
    per_satellite_pcrb,
    per_satellite_position_rcrb,
)
from dyncrb.bounds.fim import identifiability, joint_fim, per_satellite_fim, range_jacobian
from dyncrb.bounds.gauge import gauge_analysis
from dyncrb.bounds.graph import joint_pcrb_graph
from dyncrb.bounds.joint import (
    GAUGES,
    JointBound,
    gauge_modes,
    joint_pcrb_dense,
    joint_pcrb_sparse,
    step_transition_matrices,
)
from dyncrb.bounds.pcrb import (
    covariance_bound,
    information_from_covariance,
    noise_factor,
    pcrb_information,
    predict_information,
    white_acceleration_factor,
    white_acceleration_q,
)

__all__ = [
    "GAUGES",
    "RCRB_CONVENTIONS",
    "InstantaneousBound",
    "JointBound",
    "PerSatelliteBound",
    "covariance_bound",
    "crb_neighbours_known",
    "gauge_analysis",
    "gauge_modes",
    "identifiability",
    "information_from_covariance",
    "joint_fim",
    "joint_pcrb_dense",
    "joint_pcrb_graph",
    "joint_pcrb_sparse",
    "noise_factor",
    "pcrb_information",
    "per_satellite_fim",
    "per_satellite_pcrb",
    "per_satellite_position_rcrb",
    "predict_information",
    "range_jacobian",
    "rcrb_from_trace",
    "step_transition_matrices",
    "trace_inverse_3x3",
    "white_acceleration_factor",
    "white_acceleration_q",
]

"""Measurement models (time-of-arrival ranges)."""

from dyncrb.measurement.range import (
    TIMING_FORMULAS,
    gamma_from_sigma,
    range_sigma_from_timing,
    sigma_from_gamma,
    simulate_ranges,
    timing_sigma_from_link,
)

__all__ = [
    "TIMING_FORMULAS",
    "gamma_from_sigma",
    "range_sigma_from_timing",
    "sigma_from_gamma",
    "simulate_ranges",
    "timing_sigma_from_link",
]

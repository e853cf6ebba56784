"""Orbit propagation (numerical two-body + J2, analytic secular J2), elements and frames."""

from dyncrb.propagation.elements import (
    circular_to_rv,
    nonsingular_to_rv,
    rotation_z,
    rv_to_elements,
)
from dyncrb.propagation.initial import (
    INITIALISATIONS,
    initial_states,
    mean_element_states,
    osculating_circular_states,
)
from dyncrb.propagation.j2 import acceleration_j2, gravity_gradient_j2, propagate_numerical
from dyncrb.propagation.secular import (
    propagate_secular,
    propagate_secular_states,
    secular_rates,
    state_to_mean_elements,
)
from dyncrb.propagation.trajectory import Trajectory

PROPAGATORS = ("numerical", "analytic")

__all__ = [
    "INITIALISATIONS",
    "PROPAGATORS",
    "Trajectory",
    "acceleration_j2",
    "circular_to_rv",
    "gravity_gradient_j2",
    "initial_states",
    "mean_element_states",
    "nonsingular_to_rv",
    "osculating_circular_states",
    "propagate_numerical",
    "propagate_secular",
    "propagate_secular_states",
    "rotation_z",
    "rv_to_elements",
    "secular_rates",
    "state_to_mean_elements",
]

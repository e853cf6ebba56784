"""From a scenario to states: propagation and the candidate links.

This is the shared front end of every dyncrb job: :func:`propagate_scenario` propagates every
satellite of a scenario in one vectorised call; the measurement geometry along the trajectory
(active links, station positions in the propagation frame, visible station-satellite pairs) is
:meth:`dyncrb.measurement.RangeModel.from_scenario`.
"""

from __future__ import annotations

from dyncrb._typing import IntArray
from dyncrb._validation import ParameterError
from dyncrb.constellation.walker import Constellation
from dyncrb.propagation.initial import initial_states
from dyncrb.propagation.j2 import propagate_numerical
from dyncrb.propagation.secular import propagate_secular
from dyncrb.propagation.trajectory import Trajectory
from dyncrb.scenario import Scenario
from dyncrb.topology.links import plus_grid_links


def propagate_scenario(
    scenario: Scenario, *, model: str | None = None, init: str | None = None
) -> Trajectory:
    """Propagate all satellites of ``scenario`` over its time grid.

    Parameters
    ----------
    scenario : Scenario
    model : {"numerical", "analytic"}, optional
        Overrides ``scenario.propagation.model``.
    init : {"osculating", "mean"}, optional
        Overrides ``scenario.propagation.init`` (numerical model only; the analytic model
        propagates the nominal mean elements).
    """
    model = scenario.propagation.model if model is None else model
    init = scenario.propagation.init if init is None else init
    const = scenario.constellation
    t = scenario.t_s
    if model == "numerical":
        r0, v0 = initial_states(const, init)
        return propagate_numerical(r0, v0, t, rtol=scenario.propagation.rtol)
    if model == "analytic":
        el = const.mean_elements()
        return propagate_secular(el["a_m"], el["inc_rad"], el["raan_rad"], el["u_rad"], t)
    raise ParameterError(f"model = {model!r} is not one of 'numerical', 'analytic'")


def candidate_links(constellation: Constellation, topology: str = "plus_grid") -> IntArray:
    """Candidate links of a topology (only ``"plus_grid"`` so far)."""
    if topology != "plus_grid":
        raise ParameterError(f"topology = {topology!r} is not one of 'plus_grid'")
    return plus_grid_links(constellation)


__all__ = ["candidate_links", "propagate_scenario"]

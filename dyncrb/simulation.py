"""From a scenario to states: propagation and the candidate links.

This is the shared front end of every dyncrb job: :func:`propagate_scenario` propagates every
satellite of a scenario in one vectorised call; the measurement geometry along the trajectory
(active links, station positions in the propagation frame, visible station-satellite pairs) is
:meth:`dyncrb.measurement.RangeModel.from_scenario`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dyncrb._typing import FloatArray, IntArray
from dyncrb._validation import ParameterError
from dyncrb.constellation.real import CatalogueConstellation
from dyncrb.propagation.initial import initial_states
from dyncrb.propagation.j2 import propagate_numerical
from dyncrb.propagation.secular import propagate_secular
from dyncrb.propagation.trajectory import Trajectory
from dyncrb.scenario import Scenario
from dyncrb.topology.links import (
    LinkConstraints,
    nearest_visible_links,
    plus_grid_links,
    plus_grid_links_from_assignment,
)


def initial_scenario_states(scenario: Scenario, init: str | None = None
                            ) -> tuple[FloatArray, FloatArray]:
    """Initial positions [m] and velocities [m/s] of every satellite, shape (n_sats, 3) each.

    Walker shells: the scenario's initialisation (``osculating`` circular states or ``mean``
    elements); a catalogue: SGP4 at the epoch, converted from TEME to the propagation frame.
    """
    const = scenario.constellation
    if scenario.constellation_source.is_catalogue:
        return const.initial_states()
    return initial_states(const, scenario.propagation.init if init is None else init)


def propagate_scenario(
    scenario: Scenario, *, model: str | None = None, init: str | None = None
) -> Trajectory:
    """Propagate all satellites of ``scenario`` over its time grid.

    Parameters
    ----------
    scenario : Scenario
    model : {"numerical", "analytic", "sgp4"}, optional
        Overrides ``scenario.propagation.model``.  ``sgp4`` (catalogue sources only) is SGP4
        itself in the propagation frame; ``analytic`` is for Walker shells only.
    init : {"osculating", "mean"}, optional
        Overrides ``scenario.propagation.init`` (numerical model of Walker shells only; the
        analytic model propagates the nominal mean elements).
    """
    model = scenario.propagation.model if model is None else model
    init = scenario.propagation.init if init is None else init
    const = scenario.constellation
    t = scenario.t_s
    catalogue = scenario.constellation_source.is_catalogue
    if model == "numerical":
        r0, v0 = initial_scenario_states(scenario, init)
        return propagate_numerical(r0, v0, t, rtol=scenario.propagation.rtol)
    if model == "sgp4":
        if not catalogue:
            raise ParameterError("model = 'sgp4' needs catalogue satellites (a TLE or OMM "
                                 "source); Walker shells have no SGP4 elements")
        r, v = const.sgp4_states(t)
        return Trajectory(t_s=t, r_m=r, v_m_s=v)
    if model == "analytic":
        if catalogue:
            raise ParameterError("model = 'analytic' propagates nominal Walker elements; for "
                                 "catalogue satellites use 'numerical' or 'sgp4'")
        el = const.mean_elements()
        return propagate_secular(el["a_m"], el["inc_rad"], el["raan_rad"], el["u_rad"], t)
    raise ParameterError(f"model = {model!r} is not one of 'numerical', 'analytic', 'sgp4'")


def candidate_links(
    constellation: Any,
    topology: str = "plus_grid",
    *,
    r0_m: FloatArray | None = None,
    constraints: LinkConstraints | None = None,
) -> IntArray:
    """Candidate inter-satellite links of a topology, shape (n_links, 2), rows ``i < j``.

    Parameters
    ----------
    constellation : Constellation or CatalogueConstellation
    topology : {"plus_grid", "nearest"}
        ``plus_grid``: Walker shells, :func:`~dyncrb.topology.links.plus_grid_links`; a
        catalogue, +grid inside every shell found
        (:func:`~dyncrb.topology.links.plus_grid_links_from_assignment`, with the arguments
        of latitude of the SGP4 mean elements at the epoch), and the satellites in no shell
        linked to their nearest visible neighbours *among themselves* (the shells' heads are
        all taken by the +grid).  ``nearest``: every satellite to its nearest visible
        neighbours, across shells (:func:`~dyncrb.topology.links.nearest_visible_links`).
    r0_m : ndarray, shape (n_sats, 3), optional
        Positions at the epoch [m]; needed by the nearest-neighbour links.
    constraints : LinkConstraints, optional
        Line of sight, range and heads of the nearest-neighbour links (default: the
        :class:`~dyncrb.topology.links.LinkConstraints` defaults).
    """
    if topology not in ("plus_grid", "nearest"):
        raise ParameterError(f"topology = {topology!r} is not one of 'plus_grid', 'nearest'")
    cons = LinkConstraints() if constraints is None else constraints
    catalogue = isinstance(constellation, CatalogueConstellation)
    if topology == "plus_grid" and not catalogue:
        return plus_grid_links(constellation)
    if r0_m is None and (topology == "nearest" or np.any(constellation.shell < 0)):
        raise ParameterError(f"topology = {topology!r} needs the positions at the epoch "
                             "(r0_m) for its nearest-neighbour links")
    if topology == "nearest":
        return nearest_visible_links(np.asarray(r0_m, dtype=float), cons)
    u = constellation.catalogue.mean_elements_at(constellation.epoch).u_rad
    grid = plus_grid_links_from_assignment(constellation.assignment, u)
    stray = np.flatnonzero(constellation.shell < 0)
    if stray.size < 2:
        return grid
    near = stray[nearest_visible_links(np.asarray(r0_m, dtype=float)[stray], cons)]
    links = np.concatenate([grid, np.sort(near, axis=1)]).astype(np.int64)
    return links[np.lexsort((links[:, 1], links[:, 0]))]


__all__ = ["candidate_links", "initial_scenario_states", "propagate_scenario"]

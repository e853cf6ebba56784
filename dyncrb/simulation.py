"""From a scenario to states and geometry: propagation, station positions, links, visibility.

This is the shared front end of every dyncrb job: :func:`propagate_scenario` propagates every
satellite of a scenario in one vectorised call, :func:`scenario_geometry` derives everything the
bounds need at every epoch (active links, station positions in the propagation frame, visible
station-satellite pairs).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dyncrb._typing import BoolArray, FloatArray, IntArray
from dyncrb._validation import ParameterError
from dyncrb.constellation.walker import Constellation
from dyncrb.propagation.frames import earth_rotation_angle_rad, ecef_to_inertial, era_series_rad
from dyncrb.propagation.initial import initial_states
from dyncrb.propagation.j2 import propagate_numerical
from dyncrb.propagation.secular import propagate_secular
from dyncrb.propagation.trajectory import Trajectory
from dyncrb.scenario import Scenario
from dyncrb.topology.links import link_mask, plus_grid_links
from dyncrb.topology.visibility import ground_visibility, max_ground_range_m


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


@dataclass(frozen=True, slots=True)
class Geometry:
    """Time-varying measurement geometry of a scenario.

    Attributes
    ----------
    era_rad : ndarray, shape (n_times,)
        Earth rotation angle at each epoch.
    links : ndarray of int, shape (n_links, 2)
        Candidate inter-satellite links.
    link_active : ndarray of bool, shape (n_times, n_links)
    link_length_m : ndarray, shape (n_times, n_links)
    r_gs_m, up_gs : ndarray, shape (n_times, n_gs, 3)
        Station positions [m] and local-up unit vectors in the propagation frame.
    gs_visible : tuple of int arrays
        ``(t_idx, sat_idx, gs_idx)`` of visible station-satellite pairs.
    """

    era_rad: FloatArray
    links: IntArray
    link_active: BoolArray
    link_length_m: FloatArray
    r_gs_m: FloatArray
    up_gs: FloatArray
    gs_visible: tuple[IntArray, IntArray, IntArray]

    def gs_visible_count(self, n_times: int, n_sats: int) -> IntArray:
        """Number of stations seeing each satellite, shape (n_times, n_sats)."""
        t, s, _ = self.gs_visible
        flat = np.bincount(t * n_sats + s, minlength=n_times * n_sats)
        return flat.reshape(n_times, n_sats)


def candidate_links(constellation: Constellation, topology: str = "plus_grid") -> IntArray:
    """Candidate links of a topology (only ``"plus_grid"`` so far)."""
    if topology != "plus_grid":
        raise ParameterError(f"topology = {topology!r} is not one of 'plus_grid'")
    return plus_grid_links(constellation)


def scenario_geometry(scenario: Scenario, trajectory: Trajectory) -> Geometry:
    """Links, station positions and station visibility at every epoch of ``trajectory``."""
    const = scenario.constellation
    links = candidate_links(const, scenario.topology)
    active, length = link_mask(trajectory.r_m, links, scenario.links)
    era = era_series_rad(earth_rotation_angle_rad(scenario.time.astropy_epoch()),
                         trajectory.t_s)
    st = scenario.ground.stations
    n_t = trajectory.n_times
    if st.n_stations:
        r_gs = ecef_to_inertial(st.ecef_m(), era)
        up = ecef_to_inertial(st.up_ecef(), era)
        max_range = None
        if scenario.ground.visibility == "range":
            max_range = max_ground_range_m(scenario.shells[0].altitude_m,
                                           scenario.ground.elevation_mask_rad,
                                           scenario.ground.earth_radius_m)
        vis = ground_visibility(trajectory.r_m, era, st.ecef_m(), st.up_ecef(),
                                elevation_mask_rad=scenario.ground.elevation_mask_rad,
                                mode=scenario.ground.visibility, max_range_m=max_range)
    else:
        r_gs = np.zeros((n_t, 0, 3))
        up = np.zeros((n_t, 0, 3))
        e = np.zeros(0, dtype=np.int64)
        vis = (e, e.copy(), e.copy())
    return Geometry(era_rad=era, links=links, link_active=active, link_length_m=length,
                    r_gs_m=r_gs, up_gs=up, gs_visible=vis)


__all__ = ["Geometry", "candidate_links", "initial_scenario_states", "propagate_scenario",
           "scenario_geometry"]

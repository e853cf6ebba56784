"""The bounds on a whole, real constellation: ``dyncrb study constellation``.

:func:`run_constellation_study` takes any scenario (Walker shells, or a TLE / OMM catalogue
whose shells, planes and slots are found automatically) and computes over its span:

* the paper's instantaneous per-satellite bound (neighbours known), anchored and anchorless;
* the per-satellite PCRB (two-body + J2) for every process-noise intensity ``q``;
* the exact joint PCRB with Q = 0 of every shell, anchored (absolute) and anchorless (relative:
  the error component orthogonal to each shell's unobservable rotation about the Earth's axis),
  by :func:`dyncrb.bounds.graph.joint_pcrb_graph` -- shells are joined by no link, so the
  joint information is block diagonal over shells and each shell is its own gauge;
* for a catalogue, the difference between SGP4 and the two-body + J2 model started from the
  same state (the model mismatch an on-board filter would face).

Statistics over satellites are the **mean, median and maximum over satellites of
sqrt(tr P_pos)** at the last epoch (not ``sqrt(mean tr P_pos)``, which is larger); the
instantaneous bound also gets its mean over all epochs and satellites.

Links.  Inside a shell: +grid from the identified planes and slots
(:func:`dyncrb.topology.links.plus_grid_links_from_assignment`).  Satellites in no shell are
kept (unless dropped) with links to their nearest visible neighbours *among themselves*
(:func:`dyncrb.topology.links.nearest_visible_links`): every shell satellite's four heads are
taken by the +grid.  ``[links] topology = "nearest"`` links every satellite to its nearest
visible neighbours instead, across shells.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dyncrb._json import clean_json
from dyncrb._progress import Stages
from dyncrb._typing import FloatArray, IntArray
from dyncrb._validation import ParameterError, check_range
from dyncrb.constants import GM_EARTH_M3_S2
from dyncrb.constellation.real import CatalogueConstellation
from dyncrb.scenario import Scenario

CASES = ("anchored", "anchorless")
STATISTIC = ("mean, median and max over satellites of sqrt(tr P_pos) [m] at the last epoch; "
             "n_singular: satellites whose bound is infinite there")


@dataclass
class ConstellationStudy:
    """Results of :func:`run_constellation_study` (bounds [m], shape (n_times, n_sats)).

    Attributes
    ----------
    t_s : ndarray, shape (n_times,)
    sat_ids, names : list of str
    shell : ndarray of int, shape (n_sats,)
        Shell of every satellite (``-1``: in no shell).
    shells : list of dict
        The shells found (or given): inclination, altitude, planes, satellites per plane ...
    instantaneous, joint_q0 : dict of case -> ndarray
    per_satellite : dict of q -> dict of case -> ndarray
    links_per_epoch : ndarray, shape (n_times,)
        Active inter-satellite links.
    raan_deg, u_deg : ndarray, shape (n_sats,)
        RAAN and argument of latitude at the epoch (osculating, propagation frame).
    lat_deg, lon_deg : ndarray, shape (n_sats,)
        Sub-satellite points at the last epoch.
    sgp4_vs_j2_km : ndarray, shape (n_times,), optional
        Largest position difference over satellites between SGP4 and two-body + J2 [km].
    sgp4_vs_j2_last_km : ndarray, shape (n_sats,), optional
        That difference of every satellite at the last epoch [km].
    info : dict
    """

    t_s: FloatArray
    sat_ids: list[str]
    names: list[str]
    shell: IntArray
    shells: list[dict[str, Any]]
    instantaneous: dict[str, FloatArray]
    per_satellite: dict[float, dict[str, FloatArray]]
    joint_q0: dict[str, FloatArray] | None
    links_per_epoch: FloatArray
    raan_deg: FloatArray
    u_deg: FloatArray
    lat_deg: FloatArray
    lon_deg: FloatArray
    sgp4_vs_j2_km: FloatArray | None = None
    sgp4_vs_j2_last_km: FloatArray | None = None
    unassigned_reasons: dict[str, int] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)


def _walker_shell_index(const: Any) -> IntArray:
    return np.repeat(np.arange(len(const.shells)), [sh.n_sats for sh in const.shells])


def _shell_table(const: Any) -> list[dict[str, Any]]:
    if isinstance(const, CatalogueConstellation):
        return [f.to_dict() for f in const.shell_fits]
    out = []
    for sh in const.shells:
        out.append({"name": sh.name, "inclination_deg": math.degrees(sh.inclination_rad),
                    "altitude_km": sh.altitude_m / 1e3, "n_planes": sh.n_planes,
                    "sats_per_plane": sh.sats_per_plane, "slots_per_plane": sh.sats_per_plane,
                    "n_assigned": sh.n_sats, "phasing_F": sh.phasing, "phasing_coherence": 1.0,
                    "fill_fraction": 1.0, "n_planes_occupied": sh.n_planes,
                    "raan_grid": True})
    return out


def mean_period_s(scenario: Scenario) -> float:
    """Period [s] at the mean semi-major axis of the scenario's shells."""
    const = scenario.constellation
    if isinstance(const, CatalogueConstellation):
        return float(const.mean_period_s())
    a = np.concatenate([np.full(sh.n_sats, sh.semi_major_axis_m) for sh in const.shells])
    return 2.0 * math.pi * math.sqrt(float(np.mean(a)) ** 3 / GM_EARTH_M3_S2)


def with_span(scenario: Scenario, *, orbits: float | None = None,
              duration_s: float | None = None) -> Scenario:
    """The scenario over ``orbits`` orbital periods or over ``duration_s`` seconds.

    The period is that of the mean semi-major axis (:func:`mean_period_s`).  At most one of
    the two may be given; neither leaves the scenario unchanged.

    Parameters
    ----------
    scenario : Scenario
        Walker or catalogue scenario; its time step and epoch are kept.
    orbits : float, optional
        Span in orbital periods, in ``(0, 100]``; the duration is
        ``max(step_s, orbits * mean_period_s(scenario))`` [s].
    duration_s : float, optional
        Span [s], in ``[step_s, 400 days]`` (checked by the scenario's time grid).

    Returns
    -------
    Scenario
        A copy with the new ``[time].duration_s`` (``scenario`` itself when neither is given).

    Raises
    ------
    ParameterError
        When both ``orbits`` and ``duration_s`` are given, or either lies outside its range.
    """
    if orbits is not None and duration_s is not None:
        raise ParameterError("give --orbits or --duration-s, not both")
    if orbits is not None:
        check_range("orbits", orbits, low=0.0, low_inclusive=False, high=100.0)
        return scenario.with_time(duration_s=max(scenario.time.step_s,
                                                 orbits * mean_period_s(scenario)))
    if duration_s is not None:
        return scenario.with_time(duration_s=duration_s)
    return scenario


def run_constellation_study(
    scenario: Scenario,
    *,
    orbits: float | None = None,
    duration_s: float | None = None,
    step_s: float | None = None,
    q_values: tuple[float, ...] = (0.0, 1e-8),
    joint: bool = True,
    workers: int | None = None,
    progress: bool = True,
) -> ConstellationStudy:
    """Run the constellation study (see the module docstring).

    Parameters
    ----------
    scenario : Scenario
        Walker or catalogue scenario.
    orbits : float, optional
        Span in periods of the mean semi-major axis (default: the scenario's span).
    duration_s : float, optional
        Span [s], instead of ``orbits``.
    step_s : float, optional
        Time step [s] (default: the scenario's).
    q_values : tuple of float
        White-acceleration intensities [m^2/s^3] of the per-satellite PCRB.
    joint : bool
        Compute the exact joint Q = 0 bound of every shell.
    workers : int, optional
        Processes for the joint bound (at most 2: anchored and anchorless run side by side;
        default: the CPU count).
    progress : bool
        Print progress to stderr.
    """
    from dyncrb.bounds.crb import crb_neighbours_known
    from dyncrb.bounds.dynamic import per_satellite_position_rcrb
    from dyncrb.bounds.joint import step_transition_matrices
    from dyncrb.bounds.pcrb import white_acceleration_factor
    from dyncrb.measurement import RangeModel
    from dyncrb.propagation.elements import rv_to_elements
    from dyncrb.propagation.frames import inertial_to_geodetic
    from dyncrb.propagation.j2 import propagate_numerical
    from dyncrb.propagation.trajectory import Trajectory
    from dyncrb.simulation import initial_scenario_states

    t_start = time.perf_counter()
    for q in q_values:
        check_range("q_m2_s3", q, low=0.0, high=1.0, unit="m^2/s^3")
    sc = scenario if step_s is None else scenario.with_time(step_s=step_s)
    sc = with_span(sc, orbits=orbits, duration_s=duration_s)
    const = sc.constellation
    catalogue = isinstance(const, CatalogueConstellation)
    t = sc.t_s
    st = Stages(5 + int(joint) + int(catalogue), enabled=progress)
    timings: dict[str, float] = {}

    with st.stage(f"propagating {const.n_sats} satellites with STMs over {t.size} epochs "
                  "(two-body + J2)"):
        r0, v0 = initial_scenario_states(sc)
        traj = propagate_numerical(r0, v0, t, rtol=sc.propagation.rtol, with_stm=True)
        Phi = step_transition_matrices(traj.stm)
        # the step STMs are all that is needed from here (1.5 GB less for 9341 satellites)
        traj = Trajectory(t_s=traj.t_s, r_m=traj.r_m, v_m_s=traj.v_m_s)
    sgp4_diff = sgp4_last = None
    if catalogue:
        with st.stage("SGP4 over the span, difference to two-body + J2"):
            r_sgp4, _ = const.sgp4_states(t)
            dr = np.linalg.norm(r_sgp4 - traj.r_m, axis=-1) / 1e3  # (n_t, n) [km]
            sgp4_diff = dr.max(axis=1)
            sgp4_last = dr[-1]
            del r_sgp4, dr
    with st.stage("links, stations and instantaneous bounds"):
        model = RangeModel.from_scenario(sc, traj)
        links = model.links
        F = {"anchored": model.position_fim(traj.r_m),
             "anchorless": model.without_stations().position_fim(traj.r_m)}
        conv = sc.measurement.rcrb_convention
        inst = {k: crb_neighbours_known(v).rcrb_m(conv) for k, v in F.items()}
    with st.stage(f"per-satellite PCRB for q = {', '.join(f'{q:g}' for q in q_values)}"):
        t0 = time.perf_counter()
        per_sat = {}
        F_both = np.stack([F[k] for k in CASES], axis=1)  # both cases in one pass
        for q in q_values:
            G = white_acceleration_factor(sc.time.step_s, q) if q > 0 else None
            x = per_satellite_position_rcrb(t, Phi, F_both, G=G)
            per_sat[q] = {k: x[:, c] for c, k in enumerate(CASES)}
        del F_both
        timings["per_satellite_pcrb_s"] = time.perf_counter() - t0
    joint0 = None
    if joint:
        # plane labels as the ordering hint (+grid shells are rings of planes)
        levels = (np.asarray(const.assignment.plane) if catalogue else
                  np.concatenate([sh.plane_slot()[0] for sh in const.shells]))
        del F  # the per-satellite FIMs are not needed any more (0.8 GB for 9341 satellites)
        _JOINT_INPUTS.update(t=t, r=traj.r_m, v=traj.v_m_s, Phi=Phi, model=model,
                             levels=levels, reporter=_epoch_reporter(progress, t.size))
        n_proc = max(1, min(2, workers if workers is not None else (os.cpu_count() or 1)))
        with st.stage(f"exact joint PCRB, Q = 0, every shell ({t.size} epochs x 2, "
                      f"{n_proc} process{'es' if n_proc > 1 else ''})"):
            try:
                if n_proc > 1:
                    from dyncrb._pool import fork_pool

                    # fork: the children share the parent's arrays (copy on write)
                    with fork_pool(n_proc) as pool:
                        done = pool.map(_joint_case, CASES)
                else:
                    done = [_joint_case(c) for c in CASES]
            finally:
                _JOINT_INPUTS.clear()
            joint0 = {}
            for case, (x, dt) in zip(CASES, done, strict=True):
                joint0[case] = x
                timings[f"joint_q0_{case}_s"] = dt
    with st.stage("geometry for the figures"):
        el = rv_to_elements(traj.r_m[0], traj.v_m_s[0], GM_EARTH_M3_S2)
        lat, lon = inertial_to_geodetic(traj.r_m[-1:], model.era_rad[-1:])
        links_per_epoch = model.link_active.sum(axis=1).astype(float)
    with st.stage("done"):
        pass
    if catalogue:
        shell = np.asarray(const.shell)
        names = list(const.names)
    else:
        shell = _walker_shell_index(const)
        names = [""] * const.n_sats
    info = {"n_sats": const.n_sats, "n_epochs": int(t.size), "step_s": sc.time.step_s,
            "duration_s": sc.time.duration_s, "epoch": sc.time.epoch,
            "orbit_period_s": mean_period_s(sc), "q_values_m2_s3": list(q_values),
            "n_links_candidate": int(links.shape[0]), "timings_s": timings,
            "stage_timings_s": st.timings_s, "runtime_s": time.perf_counter() - t_start,
            "n_dropped": int(getattr(const, "n_dropped", 0))}
    return ConstellationStudy(
        t_s=t, sat_ids=list(const.sat_ids), names=names, shell=shell,
        shells=_shell_table(const), instantaneous=inst, per_satellite=per_sat,
        joint_q0=joint0, links_per_epoch=links_per_epoch,
        raan_deg=np.degrees(el["raan_rad"]), u_deg=np.degrees(el["u_rad"]),
        lat_deg=np.degrees(np.asarray(lat)[0]), lon_deg=np.degrees(np.asarray(lon)[0]),
        sgp4_vs_j2_km=sgp4_diff, sgp4_vs_j2_last_km=sgp4_last, info=info,
        unassigned_reasons=const.assignment.reason_counts() if catalogue else {})


#: inputs of the joint bound, set by the parent before the worker processes fork
_JOINT_INPUTS: dict[str, Any] = {}


def _joint_case(case: str) -> tuple[FloatArray, float]:
    """The exact joint Q = 0 bound of one case (``anchored``: absolute; ``anchorless``:
    relative to each shell's rotation about z), ``sqrt(tr P_pos)`` (n_times, n_sats)."""
    from dyncrb.bounds.graph import joint_pcrb_graph

    t0 = time.perf_counter()
    g = _JOINT_INPUTS
    m = g["model"] if case == "anchored" else g["model"].without_stations()
    D, L = m.information_blocks(g["r"])
    jb = joint_pcrb_graph(g["t"], g["r"], g["v"], g["Phi"], m.links, D, L,
                          gauge="none" if case == "anchored" else "rotation_z",
                          levels=g["levels"], progress=g["reporter"](case),
                          position_only=True)
    del D, L
    return jb.position_rcrb_m(), time.perf_counter() - t0


def _epoch_reporter(enabled: bool, n_t: int) -> Any:
    """A ``progress(k, n)`` callback printing every 10 % of the epochs of a joint bound."""
    import sys

    def make(case: str) -> Any:
        if not enabled:
            return None
        t0 = time.perf_counter()
        step = max(1, n_t // 10)

        def report(k: int, n: int) -> None:
            if k % step == 0 or k == n:
                sys.stderr.write(f"\n    joint PCRB ({case}): epoch {k}/{n}, "
                                 f"{time.perf_counter() - t0:.0f} s")
                sys.stderr.flush()

        return report

    return make


def _stats(last: FloatArray) -> dict[str, Any]:
    fin = last[np.isfinite(last)]
    if fin.size == 0:
        return {"mean_m": None, "median_m": None, "max_m": None, "n_singular": int(last.size)}
    return {"mean_m": float(fin.mean()), "median_m": float(np.median(fin)),
            "max_m": float(fin.max()), "n_singular": int(last.size - fin.size)}


def _by_shell(x: FloatArray, shell: IntArray, n_shells: int) -> dict[str, Any]:
    """Overall and per-shell statistics of the last epoch of ``x`` (n_times, n_sats)."""
    last = x[-1]
    out = _stats(last)
    out["per_shell"] = [_stats(last[shell == k]) for k in range(n_shells)]
    if np.any(shell < 0):
        out["unassigned"] = _stats(last[shell < 0])
    return out


def constellation_summary(res: ConstellationStudy, scenario: Scenario) -> dict[str, Any]:
    """JSON summary of a :class:`ConstellationStudy` (keys documented in docs/)."""
    n_sh = len(res.shells)
    inst = {}
    for k in CASES:
        x = res.instantaneous[k]
        fin = x[np.isfinite(x)]
        d = _by_shell(x, res.shell, n_sh)
        d["span_mean_m"] = float(fin.mean()) if fin.size else None
        inst[k] = d
    out: dict[str, Any] = {
        "statistic": STATISTIC,
        "n_satellites": len(res.sat_ids),
        "shells": res.shells,
        "unassigned": int(np.sum(res.shell < 0)),
        "unassigned_reasons": res.unassigned_reasons,
        "dropped": res.info.get("n_dropped", 0),
        "links_per_epoch": float(np.mean(res.links_per_epoch)),
        "instantaneous": inst,
        "per_satellite_pcrb": {f"{q:g}": {k: _by_shell(v[k], res.shell, n_sh) for k in CASES}
                               for q, v in res.per_satellite.items()},
        "joint_pcrb_q0": None if res.joint_q0 is None else {
            "anchored": _by_shell(res.joint_q0["anchored"], res.shell, n_sh),
            "anchorless_relative": _by_shell(res.joint_q0["anchorless"], res.shell, n_sh)},
        "sgp4_vs_j2_max_km": None if res.sgp4_vs_j2_km is None
        else float(np.max(res.sgp4_vs_j2_km)),
        "sgp4_vs_j2_last_epoch_km": None if res.sgp4_vs_j2_last_km is None else {
            "median": float(np.median(res.sgp4_vs_j2_last_km)),
            "p90": float(np.percentile(res.sgp4_vs_j2_last_km, 90)),
            "max": float(np.max(res.sgp4_vs_j2_last_km))},
        "runtime_s": res.info["runtime_s"],
        "info": res.info,
        "scenario": scenario.to_dict(),
    }
    return clean_json(out)


__all__ = ["ConstellationStudy", "constellation_summary", "mean_period_s",
           "run_constellation_study", "with_span"]

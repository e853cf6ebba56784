"""Static vs dynamic bounds: the paper's instantaneous bound against the posterior CRB.

:func:`run_static_vs_dynamic` computes, for one scenario over one or more orbits:

* the paper's instantaneous per-satellite bound (neighbours known), anchored and anchorless;
* the per-satellite PCRB (neighbours known, two-body + J2 dynamics) for every process-noise
  intensity ``q`` of the sweep, anchored and anchorless;
* the exact joint PCRB of the whole constellation with Q = 0 (plane-banded sparse path):
  anchored (absolute) and anchorless (relative: the error component orthogonal to the
  unobservable rotation about the Earth's axis);
* on a sub-constellation (the first ``dense_planes`` planes, every ``dense_step_s``), the joint
  PCRB for every ``q`` by the exact dense path, beside the per-satellite PCRB of the same
  sub-constellation, for the joint/per-satellite ratio with process noise;
* the gauge analysis of the accumulated anchorless information (weakest modes and their overlap
  with rigid rotations and translations).

All bounds use a flat prior (no information at t = 0) and ``sqrt(tr P_pos)`` [m].
"""

from __future__ import annotations

import resource
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dyncrb._digest import array_digest
from dyncrb._json import clean_json
from dyncrb._progress import Stages
from dyncrb._typing import FloatArray
from dyncrb._validation import ParameterError, check_int, check_range
from dyncrb.bounds.crb import crb_neighbours_known
from dyncrb.bounds.dynamic import per_satellite_pcrb
from dyncrb.bounds.fim import per_satellite_fim
from dyncrb.bounds.gauge import gauge_analysis
from dyncrb.bounds.joint import (
    joint_pcrb_dense,
    joint_pcrb_sparse,
    step_transition_matrices,
)
from dyncrb.bounds.pcrb import white_acceleration_factor
from dyncrb.measurement.model import RangeModel
from dyncrb.propagation.initial import initial_states
from dyncrb.propagation.j2 import propagate_numerical
from dyncrb.scenario import Scenario

ORBIT_S = 5730.0  # the paper's orbit length


@dataclass
class StaticVsDynamic:
    """Results of :func:`run_static_vs_dynamic` (bounds in metres, shape (n_times, n_sats))."""

    t_s: FloatArray
    instantaneous: dict[str, FloatArray]
    per_satellite: dict[float, dict[str, FloatArray]]
    joint_q0: dict[str, FloatArray]
    sub_t_s: FloatArray
    sub_per_satellite: dict[float, dict[str, FloatArray]]
    sub_joint: dict[float, dict[str, FloatArray]]
    gauge: dict[str, Any]
    info: dict[str, Any] = field(default_factory=dict)


def _per_sat(t: FloatArray, Phi: FloatArray, F: FloatArray, q: float, dt: float) -> FloatArray:
    G = white_acceleration_factor(dt, q) if q > 0 else None
    return per_satellite_pcrb(t, Phi, F, G=G).position_rcrb_m()


def _q0_cache_path(folder: Path, traj: Any, Phi: FloatArray, m: RangeModel) -> Path:
    """Where the finished Q = 0 joint bound of these inputs is kept (a digest of the states,
    STMs, links, stations and noise in the name)."""
    key = array_digest((traj.r_m, traj.v_m_s, Phi, m.links, m.link_active, m.gs_t, m.gs_sat,
                        m.gs_idx), (m.sigma_m, m.sigma_gs_m, 1))[:16]
    return folder / f"joint_q0_{key}.npz"


def run_static_vs_dynamic(
    scenario: Scenario,
    *,
    orbits: float = 1.0,
    q_values: tuple[float, ...] = (0.0, 1e-8, 1e-6),
    dense_planes: int = 8,
    dense_step_s: float = 60.0,
    gauge_analysis_on: str = "full",
    progress: bool = True,
    dense_q_values: tuple[float, ...] | None = None,
    dense_cases: tuple[str, ...] = ("anchored", "anchorless"),
    checkpoint_dir: Path | None = None,
    dense_switch_rcond: float | None = None,
) -> StaticVsDynamic:
    """Run the static-vs-dynamic comparison (see the module docstring).

    Parameters
    ----------
    scenario : Scenario
        A single-shell scenario with +grid links (e.g. the built-in Starlink Phase 1).
    orbits : float
        Span in orbits of 5730 s (> 0, <= 20).
    q_values : tuple of float
        White-acceleration intensities [m^2/s^3] (>= 0) of the sweep.
    dense_planes : int
        Planes of the sub-constellation used for the dense joint PCRB with process noise.
    dense_step_s : float
        Time step of the sub-constellation runs [s] (a multiple of the scenario's step).
    gauge_analysis_on : {"full", "sub", "none"}
        Where to run the eigen-analysis: the full constellation (a dense eigendecomposition of
        a 6n x 6n matrix: about a minute for Starlink), the sub-constellation, or nowhere.
    progress : bool
        Print progress to stderr.
    dense_q_values : tuple of float, optional
        The ``q`` of the dense joint runs (default: ``q_values``); each must be in
        ``q_values`` (the per-satellite bound beside it).
    dense_cases : tuple of {"anchored", "anchorless"}
        The cases of the dense joint runs.
    checkpoint_dir : Path, optional
        Where each dense run keeps its checkpoint (``dense_q<q>_<case>.npz``, every 20
        epochs): an interrupted study rerun with the same folder resumes them.
    dense_switch_rcond : float, optional
        The reciprocal condition at which the dense runs switch from the information to the
        covariance form (``switch_rcond`` of :func:`~dyncrb.bounds.joint.joint_pcrb_dense`;
        default its own, 1e-6 anchored).  A lower one switches earlier (the information
        epochs are 10 times slower at full scale) and starts the covariance form with about
        the rounding over it (1e-9: about 1e-7 relative).
    """
    check_range("orbits", orbits, low=0.0, low_inclusive=False, high=20.0)
    for q in q_values:
        check_range("q_m2_s3", q, low=0.0, high=1.0, unit="m^2/s^3")
    dense_q = tuple(q_values) if dense_q_values is None else tuple(dense_q_values)
    for q in dense_q:
        if q not in q_values:
            raise ParameterError(f"dense q = {q:g} is not one of the study's q values "
                                 f"({', '.join(f'{v:g}' for v in q_values)})")
    if dense_switch_rcond is not None:
        check_range("dense_switch_rcond", dense_switch_rcond, low=0.0, high=1.0,
                    low_inclusive=False, high_inclusive=False)
    for c in dense_cases:
        if c not in ("anchored", "anchorless"):
            raise ParameterError(f"dense case {c!r} is not one of anchored, anchorless")
    if len(scenario.shells) != 1:
        raise ParameterError("the static-vs-dynamic study needs a single-shell scenario")
    P = scenario.shells[0].n_planes
    S = scenario.shells[0].sats_per_plane
    check_int("dense_planes", dense_planes, low=1, high=P)
    step = scenario.time.step_s
    stride = round(dense_step_s / step)
    if stride < 1 or abs(stride * step - dense_step_s) > 1e-9:
        raise ParameterError(f"dense_step_s = {dense_step_s:g} must be a positive multiple of "
                             f"the scenario step {step:g} s")
    if gauge_analysis_on not in ("full", "sub", "none"):
        raise ParameterError(f"gauge_analysis_on = {gauge_analysis_on!r} is not one of "
                             "'full', 'sub', 'none'")
    sc = scenario.with_time(duration_s=orbits * ORBIT_S)
    const = sc.constellation
    t = sc.t_s
    st = Stages(7, enabled=progress)
    timings: dict[str, Any] = {}

    with st.stage(f"propagating {const.n_sats} satellites with STMs over {t.size} epochs"):
        r0, v0 = initial_states(const, sc.propagation.init)
        traj = propagate_numerical(r0, v0, t, rtol=sc.propagation.rtol, with_stm=True)
        Phi = step_transition_matrices(traj.stm)
    with st.stage("links, stations and instantaneous bounds"):
        model = {"anchored": RangeModel.from_scenario(sc, traj)}
        model["anchorless"] = model["anchored"].without_stations()
        F = {k: per_satellite_fim(model[k], traj.r_m) for k in ("anchorless", "anchored")}
        inst = {k: crb_neighbours_known(v).rcrb_m("total") for k, v in F.items()}
    with st.stage(f"per-satellite PCRB for q = {', '.join(f'{q:g}' for q in q_values)}"):
        per_sat = {q: {k: _per_sat(t, Phi, F[k], q, step) for k in F} for q in q_values}
    joint0: dict[str, FloatArray] = {}
    final_info = None
    # a finished Q = 0 joint bound is kept beside the dense checkpoints (a long run resumed in
    # another session does not redo it), unless the gauge analysis needs its final information
    q0_cache = (None if checkpoint_dir is None or gauge_analysis_on == "full" else
                _q0_cache_path(Path(checkpoint_dir), traj, Phi, model["anchored"]))
    with st.stage(f"joint PCRB, Q = 0, full constellation ({t.size} epochs x 2)"):
        if q0_cache is not None and q0_cache.is_file():
            with np.load(q0_cache) as f:
                joint0 = {"anchored": f["anchored"], "anchorless": f["anchorless"]}
            timings["joint_q0_from"] = str(q0_cache)
        else:
            t0 = time.perf_counter()
            jb = joint_pcrb_sparse(const, model["anchored"], traj.r_m, traj.v_m_s, Phi)
            joint0["anchored"] = jb.position_rcrb_m()
            timings["joint_q0_anchored_s"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            jb = joint_pcrb_sparse(const, model["anchorless"], traj.r_m, traj.v_m_s, Phi,
                                   gauge="rotation_z",
                                   keep_final_information=gauge_analysis_on == "full")
            joint0["anchorless"] = jb.position_rcrb_m()
            final_info = jb.final_information
            timings["joint_q0_anchorless_s"] = time.perf_counter() - t0
            if q0_cache is not None:
                q0_cache.parent.mkdir(parents=True, exist_ok=True)
                tmp = q0_cache.with_name(q0_cache.name + ".partial")
                with open(tmp, "wb") as fh:
                    np.savez(fh, **joint0)
                tmp.replace(q0_cache)

    # sub-constellation: the first dense_planes planes, every stride-th epoch
    n_sub = dense_planes * S
    keep = np.arange(0, t.size, stride)
    sub = {k: m.subset(sats=np.arange(n_sub), epochs=keep) for k, m in model.items()}
    r_sub, v_sub = traj.r_m[keep, :n_sub], traj.v_m_s[keep, :n_sub]
    stm_sub = traj.stm[keep, :n_sub]
    Phi_sub = step_transition_matrices(stm_sub)
    t_sub = t[keep]
    dt_sub = stride * step
    F_sub = {k: per_satellite_fim(sub[k], r_sub) for k in ("anchorless", "anchored")}
    sub_per = {q: {k: _per_sat(t_sub, Phi_sub, F_sub[k], q, dt_sub) for k in F_sub}
               for q in q_values}
    sub_joint: dict[float, dict[str, FloatArray]] = {}
    sub_final = None
    dense_s: list[float] = []
    dense_singular: dict[str, int] = {}
    dense_switch: dict[str, int | None] = {}
    with st.stage(f"joint PCRB, dense, sub-constellation of {n_sub} satellites, "
                  f"{t_sub.size} epochs, {len(dense_q)} q values x {len(dense_cases)}"):
        t0 = time.perf_counter()
        for q in dense_q:
            G = white_acceleration_factor(dt_sub, q) if q > 0 else None
            sub_joint[q] = {}
            for case in dense_cases:
                ck = (None if checkpoint_dir is None
                      else Path(checkpoint_dir) / f"dense_q{q:g}_{case}.npz")
                jb = joint_pcrb_dense(sub[case], r_sub, v_sub, Phi_sub, G_sat=G,
                                      gauge="rotation_z" if case == "anchorless" else "none",
                                      progress=_epoch_reporter(progress, q, case, t0),
                                      checkpoint=ck, switch_rcond=dense_switch_rcond)
                sub_joint[q][case] = jb.position_rcrb_m()
                finite = np.flatnonzero(~jb.singular)
                sec = np.asarray(jb.info["s_per_epoch"])
                dense_s.extend(sec[finite[3:]].tolist())
                dense_singular[f"{q:g}/{case}"] = int(jb.singular.sum())
                dense_switch[f"{q:g}/{case}"] = jb.info["covariance_from_epoch"]
                if q == 0.0 and case == "anchorless":
                    sub_final = jb.final_information
        timings["sub_joint_dense_s"] = time.perf_counter() - t0
        timings["sub_joint_dense_per_epoch_s"] = timings["sub_joint_dense_s"] / max(
            1, len(dense_cases) * len(dense_q) * t_sub.size)
    gauge: dict[str, Any] = {}
    with st.stage(f"gauge analysis ({gauge_analysis_on})"):
        if gauge_analysis_on == "full" and final_info is not None:
            gauge = gauge_analysis(final_info, traj.r_m[-1], traj.v_m_s[-1])
            gauge["on"] = f"full constellation ({const.n_sats} satellites)"
        elif gauge_analysis_on == "sub" and sub_final is not None:
            gauge = gauge_analysis(sub_final, r_sub[-1], v_sub[-1])
            gauge["on"] = f"sub-constellation ({n_sub} satellites)"
    with st.stage("done"):
        pass
    info = {"n_sats": const.n_sats, "n_epochs": int(t.size), "step_s": step,
            "orbits": orbits, "q_values_m2_s3": list(q_values), "n_sub_sats": n_sub,
            "sub_step_s": dt_sub, "sub_epochs": int(t_sub.size), "timings_s": timings,
            "dense_q_values_m2_s3": list(dense_q), "dense_cases": list(dense_cases),
            # the median over the epochs at which the bound is finite, after the first three
            "dense_s_per_epoch": float(np.median(dense_s)) if dense_s else None,
            "dense_singular_epochs": dense_singular,
            "dense_covariance_from_epoch": dense_switch,
            "dense_switch_rcond": dense_switch_rcond,
            "dense_peak_rss_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2,
            "stage_timings_s": st.timings_s}
    return StaticVsDynamic(t_s=t, instantaneous=inst, per_satellite=per_sat, joint_q0=joint0,
                           sub_t_s=t_sub, sub_per_satellite=sub_per, sub_joint=sub_joint,
                           gauge=gauge, info=info)


def _epoch_reporter(enabled: bool, q: float, case: str, t0: float) -> Any:
    """Per-epoch progress of a dense run (minutes per epoch on the full constellation)."""
    if not enabled:
        return None

    def report(k: int, n: int) -> None:
        sys.stderr.write(f"\n    dense joint PCRB q = {q:g} ({case}): epoch {k}/{n}, "
                         f"{time.perf_counter() - t0:.0f} s")
        sys.stderr.flush()

    return report


def _final_stats(x: FloatArray) -> dict[str, float | None]:
    last = x[-1]
    fin = last[np.isfinite(last)]
    if fin.size == 0:
        return {"mean_m": None, "median_m": None, "max_m": None, "n_singular": int(last.size)}
    return {"mean_m": float(fin.mean()), "median_m": float(np.median(fin)),
            "max_m": float(fin.max()), "n_singular": int(last.size - fin.size)}


def _ratio(a: FloatArray, b: FloatArray) -> float | None:
    num, den = a[-1], b[-1]
    ok = np.isfinite(num) & np.isfinite(den) & (den > 0)
    return float(np.mean(num[ok]) / np.mean(den[ok])) if ok.any() else None


def static_vs_dynamic_summary(res: StaticVsDynamic, scenario: Scenario) -> dict[str, Any]:
    """JSON summary (keys documented in docs/dynamic_bounds.md and docs/user_guide.md)."""
    cases = ("anchored", "anchorless")
    out: dict[str, Any] = {
        "bound": "sqrt(tr P_pos) [m], flat prior; anchorless joint = relative (orthogonal to "
                 "the rotation about z)",
        "statistic": "mean_m: the mean over satellites of sqrt(tr P_pos) at the last epoch "
                     "(instantaneous: over satellites and epochs); the Monte Carlo summaries "
                     "report sqrt(mean tr P_pos) instead, which is larger",
        "instantaneous": {k: {"mean_m": float(np.mean(res.instantaneous[k][np.isfinite(
            res.instantaneous[k])]))} for k in cases},
        "per_satellite_pcrb": {f"{q:g}": {k: _final_stats(res.per_satellite[q][k])
                                          for k in cases} for q in res.per_satellite},
        "joint_pcrb_q0": {k: _final_stats(res.joint_q0[k]) for k in cases},
        "joint_over_per_satellite_q0": {
            k: _ratio(res.joint_q0[k], res.per_satellite[0.0][k]) if 0.0 in res.per_satellite
            else None for k in cases},
        "sub_constellation": {
            "n_sats": res.info["n_sub_sats"], "step_s": res.info["sub_step_s"],
            "per_satellite_pcrb": {f"{q:g}": {k: _final_stats(res.sub_per_satellite[q][k])
                                              for k in cases} for q in res.sub_per_satellite},
            "joint_pcrb": {f"{q:g}": {k: _final_stats(v) for k, v in res.sub_joint[q].items()}
                           for q in res.sub_joint},
            "joint_over_per_satellite": {
                f"{q:g}": {k: _ratio(v, res.sub_per_satellite[q][k])
                           for k, v in res.sub_joint[q].items()} for q in res.sub_joint},
        },
        "instantaneous_over_per_satellite_pcrb_q0": {
            k: float(np.mean(res.instantaneous[k][-1]) / np.mean(res.per_satellite[0.0][k][-1]))
            if 0.0 in res.per_satellite else None for k in cases},
        "gauge": {key: val for key, val in res.gauge.items() if key != "eigenvalues_rel_all"},
        "info": res.info,
        "scenario": scenario.to_dict(),
    }
    return clean_json(out)


__all__ = ["StaticVsDynamic", "run_static_vs_dynamic", "static_vs_dynamic_summary"]

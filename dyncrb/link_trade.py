"""Link trade study: range precision, terminal duty cycles and ranging modes against the bounds.

The paper ends with two open questions: how the bound depends on the link hardware (it takes one
range precision, ``gamma = 298605 km^-2``, sigma = 1.83 m) and on equipment duty cycles (Dave et
al. 2020).  This study answers both on a scenario, for each point:

* the paper's instantaneous per-satellite bound (mean over satellites and epochs of the finite
  values, the paper's "orbit mean"), anchored and anchorless;
* the per-satellite PCRB (neighbours known, Q = 0, flat prior) after the span;
* the exact joint Q = 0 PCRB after the span (:func:`~dyncrb.bounds.graph.joint_pcrb_graph`),
  anchored and anchorless (relative: the rotation about z removed);

over three sweeps:

``sigma_sweep``
    The inter-satellite range sigma over three decades (1 cm ... 10 m; the stations' sigma keeps
    its ratio).  With a flat prior and Q = 0 every bound scales exactly as sigma (the
    information scales as ``1 / sigma^2``); the study computes every point, and its tests check
    the scaling.
``duty_cycle``
    Each satellite's terminals on a fraction ``d`` of the time (1, 0.75, 0.5, 0.25), with 4 or 3
    terminals for the 4 +grid links, by a round-robin schedule or at random
    (:meth:`~dyncrb.measurement.model.RangeModel.with_duty_cycle`), in slots of ``slot_s``.
``clock_modes``
    With clock states (:mod:`dyncrb.clocks`, :mod:`dyncrb.measurement.clock`): the per-satellite
    PCRB on the whole scenario and the joint PCRB with clocks on a sub-constellation (the first
    ``clock_planes`` planes: the joint bound with clocks is dense), for ``synchronised``,
    ``two_way``, ``one_way`` and ``dual_one_way`` ranging and one oscillator.

Terminals
---------
:data:`TERMINALS` holds range precisions of inter-satellite links with their sources: published
in-orbit or laboratory precisions, and the paper's link, whose precision follows from its link
constant through :func:`~dyncrb.measurement.range.timing_sigma_from_link` (the literal formula
the paper uses; the product ``B T_s F_c^2 SNR`` is what it fixes).  A terminal given by its
link parameters (bandwidth, signal duration, centre frequency, SNR) is
:meth:`Terminal.from_link`; ``dyncrb study link-trade --terminal NAME:B:T:F:SNR`` adds one.
Each terminal's point on the sigma curve is reported with its bounds.

Every point is written to ``OUT/points/<name>.json`` when it is done, so an interrupted run
resumes where it stopped.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dyncrb._digest import array_digest
from dyncrb._progress import Stages, note
from dyncrb._typing import FloatArray
from dyncrb._validation import ParameterError, check_int, check_range
from dyncrb.constants import SPEED_OF_LIGHT_M_S
from dyncrb.measurement.range import timing_sigma_from_link
from dyncrb.scenario import Scenario

SIGMA_SWEEP_M = tuple(float(x) for x in np.geomspace(0.01, 10.0, 7))  # 1 cm ... 10 m
DUTY_FRACTIONS = (1.0, 0.75, 0.5, 0.25)
DUTY_SCHEDULES = ("round_robin", "random")
TERMINAL_COUNTS = (4, 3)
CLOCK_MODES = ("synchronised", "two_way", "one_way", "dual_one_way", "one_way_alternating")
CASES = ("anchored", "anchorless")
# the clocks start unsynchronised, as in the Monte Carlo harness: 1 ms and 3.3e-8
CLOCK_PRIOR = (3e5, 10.0)


@dataclass(frozen=True)
class Terminal:
    """One inter-satellite link terminal (or link) by its range precision.

    Attributes
    ----------
    name : str
    band : str
        ``"optical"``, ``"Ka"`` or ``"model"`` (the paper's assumed link).
    sigma_m : float
        One-sigma range precision [m].
    how : str
        ``"published"`` (a measured or reported precision) or ``"link"`` (from link
        parameters through :func:`~dyncrb.measurement.range.timing_sigma_from_link`).
    source : str
    """

    name: str
    band: str
    sigma_m: float
    how: str
    source: str

    @classmethod
    def from_link(cls, name: str, bandwidth_hz: float, duration_s: float, carrier_hz: float,
                  snr: float, *, formula: str = "variance", band: str = "custom",
                  source: str = "user link parameters") -> Terminal:
        """A terminal whose precision is ``c sigma_T`` with ``sigma_T`` from
        :func:`~dyncrb.measurement.range.timing_sigma_from_link` (bandwidth ``B`` [Hz], signal
        duration ``T_s`` [s], centre frequency ``F_c`` [Hz], linear SNR)."""
        st = timing_sigma_from_link(bandwidth_hz, duration_s, carrier_hz, snr, formula=formula)
        return cls(name=name, band=band, sigma_m=SPEED_OF_LIGHT_M_S * st, how="link",
                   source=f"{source}: B = {bandwidth_hz:g} Hz, T_s = {duration_s:g} s, "
                          f"F_c = {carrier_hz:g} Hz, SNR = {snr:g}, formula {formula!r}")


# The paper: 1 / (B T_s F_c^2 SNR) <= 4.81e-7 "s" with its literal formula gives 1.83 m; only the
# product enters, so the link is B T_s F_c^2 SNR = 1 / 4.81e-7 (one factor carries it).
_PAPER_PRODUCT = 1.0 / 4.81e-7

TERMINALS: dict[str, Terminal] = {
    "paper": Terminal.from_link(
        "paper", _PAPER_PRODUCT, 1.0, 1.0, 1.0, formula="paper", band="model",
        source="Turner & Rajan, the link requirement 1/(B T_s F_c^2 SNR) <= 4.81e-7 behind "
               "gamma = 298605 km^-2 (../shared/paper/)"),
    "bds3_ka": Terminal(
        "bds3_ka", "Ka", 0.10, "published",
        "BeiDou-3 Ka-band inter-satellite link, in-orbit ranging precision within 10 cm "
        "(thermal noise; group-delay drift < 1 cm/day): Zhou et al., 'In-orbit performance "
        "assessment of BeiDou intersatellite link ranging', GPS Solutions 22:119 (2018)"),
    "bds_ka_ccfd": Terminal(
        "bds_ka_ccfd", "Ka", 0.019, "published",
        "BeiDou inter-satellite link, co-frequency co-time full-duplex two-way measurement: "
        "1-sigma ranging 1.9 cm at C/N0 = 61.6 dB-Hz (analysis and experiment), Sensors "
        "25(11):3538 (2025), doi:10.3390/s25113538"),
    "optical_dsss_1pw": Terminal(
        "optical_dsss_1pw", "optical", 0.42, "published",
        "Laser ranging with direct-sequence spread-spectrum modulation at 1 pW received "
        "power: 42 cm at 3 Hz (LISA weak-light demonstration), Esteban et al., Optics "
        "Express 19(17):15937 (2011)"),
}


def terminal(name: str) -> Terminal:
    """The preset ``name`` (:data:`TERMINALS`)."""
    try:
        return TERMINALS[name]
    except KeyError:
        raise ParameterError(f"terminal = {name!r} is not one of {', '.join(TERMINALS)}"
                             ) from None


def parse_terminal(text: str) -> Terminal:
    """``NAME:B:T:F:SNR`` (bandwidth [Hz], signal duration [s], centre frequency [Hz], linear
    SNR) as a :class:`Terminal` from its link parameters."""
    parts = text.split(":")
    if len(parts) != 5 or not parts[0]:
        raise ParameterError(f"--terminal {text!r} must be NAME:B_HZ:T_S:F_HZ:SNR")
    try:
        B, T, F, S = (float(p) for p in parts[1:])
    except ValueError:
        raise ParameterError(f"--terminal {text!r}: B, T, F and SNR must be numbers") from None
    return Terminal.from_link(parts[0], B, T, F, S)


@dataclass
class _Context:
    """What every point shares: the trajectory, its STMs and the base range model."""

    scenario: Scenario
    t: FloatArray
    r: FloatArray
    v: FloatArray
    Phi: FloatArray
    model: Any
    levels: Any
    conv: str


def _context(sc: Scenario) -> _Context:
    from dyncrb.bounds.joint import step_transition_matrices
    from dyncrb.measurement.model import RangeModel
    from dyncrb.propagation.j2 import propagate_numerical
    from dyncrb.simulation import initial_scenario_states

    r0, v0 = initial_scenario_states(sc)
    traj = propagate_numerical(r0, v0, sc.t_s, rtol=sc.propagation.rtol, with_stm=True)
    Phi = step_transition_matrices(traj.stm)
    const = sc.constellation
    levels = (np.asarray(const.assignment.plane) if hasattr(const, "assignment") else
              np.concatenate([sh.plane_slot()[0] for sh in const.shells]))
    return _Context(scenario=sc, t=sc.t_s, r=traj.r_m, v=traj.v_m_s, Phi=Phi,
                    model=RangeModel.from_scenario(sc, traj), levels=levels,
                    conv=sc.measurement.rcrb_convention)


def _mean_finite(x: FloatArray) -> float | None:
    fin = np.asarray(x)[np.isfinite(x)]
    return float(fin.mean()) if fin.size else None


def _point(ctx: _Context, model: Any) -> dict[str, Any]:
    """The three bounds, anchored and anchorless, for one range model (mean over satellites
    of ``sqrt(tr P_pos)`` [m]; instantaneous: over satellites and epochs)."""
    from dyncrb.bounds.crb import crb_neighbours_known
    from dyncrb.bounds.dynamic import per_satellite_position_rcrb
    from dyncrb.bounds.graph import joint_pcrb_graph

    out: dict[str, Any] = {"instantaneous_m": {}, "per_satellite_pcrb_m": {},
                           "joint_pcrb_q0_m": {}, "links_per_epoch": float(
                               model.link_active.sum(axis=1).mean())}
    for case in CASES:
        m = model if case == "anchored" else model.without_stations()
        D, L = m.information_blocks(ctx.r)
        out["instantaneous_m"][case] = _mean_finite(crb_neighbours_known(D).rcrb_m(ctx.conv))
        ps = per_satellite_position_rcrb(ctx.t, ctx.Phi, D)
        out["per_satellite_pcrb_m"][case] = _mean_finite(ps[-1])
        jb = joint_pcrb_graph(ctx.t, ctx.r, ctx.v, ctx.Phi, m.links, D, L,
                              gauge="none" if case == "anchored" else "rotation_z",
                              levels=ctx.levels, position_only=True)
        out["joint_pcrb_q0_m"][case] = _mean_finite(jb.position_rcrb_m()[-1])
    return out


def _clock_point(ctx: _Context, mode: str, clock_name: str, planes: int) -> dict[str, Any]:
    """Per-satellite PCRB with clocks on the whole scenario and the joint PCRB with clocks
    on the first ``planes`` planes (Q = 0 for the orbits), anchored and anchorless (joint:
    relative, the rotation about z and the clocks' common offset and drift removed)."""
    from dyncrb.bounds.clock_crb import (
        joint_pcrb_with_clock,
        per_satellite_fim_with_clock,
        per_satellite_pcrb_with_clock,
    )
    from dyncrb.bounds.dynamic import per_satellite_position_rcrb
    from dyncrb.bounds.graph import joint_pcrb_graph
    from dyncrb.clocks import clock_preset

    sub = np.flatnonzero(np.isin(ctx.levels, np.unique(ctx.levels)[:planes]))
    r_s, v_s, Phi_s = ctx.r[:, sub], ctx.v[:, sub], ctx.Phi[:, sub]
    out: dict[str, Any] = {"sub_constellation_sats": int(sub.size)}
    for case in CASES:
        model = ctx.model if case == "anchored" else ctx.model.without_stations()
        msub = model.subset(sats=sub)
        gauge = "none" if case == "anchored" else "rotation_z"
        sfx = "" if case == "anchored" else "_anchorless"
        if mode == "synchronised":
            out["per_satellite_pcrb_m" + sfx] = _mean_finite(
                per_satellite_position_rcrb(ctx.t, ctx.Phi, model.position_fim(ctx.r))[-1])
            Ds, Ls = msub.information_blocks(r_s)
            jb = joint_pcrb_graph(ctx.t, r_s, v_s, Phi_s, msub.links, Ds, Ls, gauge=gauge,
                                  levels=ctx.levels[sub], position_only=True)
            out["joint_pcrb_m" + sfx] = _mean_finite(jb.position_rcrb_m()[-1])
            continue
        clk = clock_preset(clock_name)
        F4 = per_satellite_fim_with_clock(model, ctx.r, mode)
        ps = per_satellite_pcrb_with_clock(ctx.t, ctx.Phi, F4, clk,
                                           clock_prior_sigma=CLOCK_PRIOR)
        out["per_satellite_pcrb_m" + sfx] = _mean_finite(ps.position_rcrb_m()[-1])
        jc = joint_pcrb_with_clock(msub, r_s, Phi_s, clk, mode, clock_prior_sigma=CLOCK_PRIOR,
                                   gauge=gauge, v_m_s=v_s)
        out["joint_pcrb_m" + sfx] = _mean_finite(jc.position_rcrb_m()[-1])
    return out


class _Points:
    """Finished points on disk (``OUT/points/<name>.json``), keyed by the inputs' digest."""

    def __init__(self, folder: Path, key: str) -> None:
        self.folder = folder
        self.key = key
        folder.mkdir(parents=True, exist_ok=True)

    def get(self, name: str) -> dict[str, Any] | None:
        p = self.folder / f"{name}.json"
        if not p.is_file():
            return None
        try:
            d = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        return d["result"] if d.get("key") == self.key else None

    def put(self, name: str, result: dict[str, Any]) -> None:
        p = self.folder / f"{name}.json"
        tmp = p.with_name(p.name + ".partial")
        tmp.write_text(json.dumps({"key": self.key, "result": result}, indent=1),
                       encoding="utf-8")
        os.replace(tmp, p)


def run_link_trade(
    scenario: Scenario,
    out_dir: str | Path,
    *,
    sigmas_m: tuple[float, ...] = SIGMA_SWEEP_M,
    fractions: tuple[float, ...] = DUTY_FRACTIONS,
    terminal_counts: tuple[int, ...] = TERMINAL_COUNTS,
    slot_s: float = 60.0,
    clock: str = "tcxo",
    clock_planes: int = 6,
    terminals: tuple[Terminal, ...] = (),
    seed: int = 0,
    workers: int = 1,
    progress: bool = True,
) -> dict[str, Any]:
    """Run the link trade study (module docstring) and return its summary.

    Parameters
    ----------
    scenario : Scenario
        The constellation, span, links, stations and base range precision.
    out_dir : path
        Output folder; finished points go to ``out_dir/points`` (resumable).
    sigmas_m : tuple of float
        Range sigmas of the sweep [m] (> 0).
    fractions : tuple of float
        Terminal duty cycles (0, 1].
    terminal_counts : tuple of int
        Terminals per satellite (1 ... 64).
    slot_s : float
        Length of a schedule slot [s] (rounded to whole epochs, at least one).
    clock : str
        Oscillator preset of the clock modes (:data:`dyncrb.clocks.PRESETS`).
    clock_planes : int
        Planes of the sub-constellation of the joint bound with clocks.
    terminals : tuple of Terminal
        Terminals besides :data:`TERMINALS`.
    seed : int
        Seed of the random duty-cycle patterns.
    workers : int
        Processes computing points at once (1 ... 64; more than one forks the process, so
        the children share the trajectory and its STMs copy-on-write; POSIX only). The
        points do not depend on it.
    progress : bool
        Print progress to stderr.
    """
    from dyncrb.clocks import clock_preset

    for s in sigmas_m:
        check_range("sigma_m", s, low=0.0, low_inclusive=False, unit="m")
    for d in fractions:
        check_range("duty fraction", d, low=0.0, low_inclusive=False, high=1.0)
    for T in terminal_counts:
        check_int("terminals", T, low=1, high=64)
    check_range("slot_s", slot_s, low=0.0, low_inclusive=False, unit="s")
    clock_preset(clock)
    check_int("clock_planes", clock_planes, low=1)
    check_int("seed", seed, low=0)
    check_int("workers", workers, low=1, high=64)
    out = Path(out_dir)
    t_start = time.perf_counter()
    all_terms = (*TERMINALS.values(), *terminals)
    n_points = (len(sigmas_m) + len(all_terms) + len(fractions) * len(terminal_counts)
                * len(DUTY_SCHEDULES) + len(CLOCK_MODES))
    st = Stages(2, enabled=progress)
    with st.stage(f"propagating {scenario.constellation.n_sats} satellites with STMs over "
                  f"{scenario.t_s.size} epochs"):
        ctx = _context(scenario)
    key = array_digest((ctx.t, ctx.r, ctx.model.links, ctx.model.link_active, ctx.model.gs_t,
                        ctx.model.gs_sat),
                       (ctx.model.sigma_m, ctx.model.sigma_gs_m, slot_s, seed, clock,
                        clock_planes, 2))[:16]
    pts = _Points(out / "points", key)

    base_sigma = ctx.model.sigma_m
    slot = max(1, round(slot_s / scenario.time.step_s))
    tasks: list[tuple[str, Any]] = []
    for s in sigmas_m:
        tasks.append((f"sigma_{s:.6g}", lambda s=s: _point(ctx, ctx.model.with_sigma(s))))
    for term in all_terms:
        tasks.append((f"terminal_{term.name}",
                      lambda term=term: _point(ctx, ctx.model.with_sigma(term.sigma_m))))
    duty_keys = []
    for T in terminal_counts:
        for sched in DUTY_SCHEDULES:
            for d in fractions:
                def fn(d: float = d, sched: str = sched, T: int = T) -> dict[str, Any]:
                    rng = np.random.default_rng(np.random.SeedSequence(
                        [seed, T, round(d * 1e6)]))
                    m = ctx.model.with_duty_cycle(d, schedule=sched, terminals=T,
                                                  slot_epochs=slot, rng=rng)
                    r = _point(ctx, m)
                    r["max_links_per_satellite"] = int(_max_links(m))
                    return r
                duty_keys.append((d, sched, T))
                tasks.append((f"duty_{sched}_T{T}_d{d:g}", fn))
    for mode in CLOCK_MODES:
        tasks.append((f"clock_{mode}",
                      lambda mode=mode: _clock_point(ctx, mode, clock, clock_planes)))
    assert len(tasks) == n_points
    n_proc = max(1, min(workers, n_points))
    with st.stage(f"{n_points} points ({n_proc} process{'es' if n_proc > 1 else ''})"):
        res = _run_points(tasks, pts, n_proc, progress)
    it = iter(tasks)
    sweep = [res[next(it)[0]] for _ in sigmas_m]
    term_rows = [{"name": term.name, "band": term.band, "sigma_m": term.sigma_m,
                  "how": term.how, "source": term.source, **res[next(it)[0]]}
                 for term in all_terms]
    duty = [{"fraction": d, "schedule": sched, "terminals": T, **res[next(it)[0]]}
            for d, sched, T in duty_keys]
    modes = {mode: res[next(it)[0]] for mode in CLOCK_MODES}
    summary = _summary(scenario, ctx, sigmas_m, sweep, term_rows, duty, modes, clock,
                       clock_planes, slot, base_sigma)
    summary["runtime_s"] = time.perf_counter() - t_start
    return summary


_TASKS: list[tuple[str, Any]] = []  # the points of the running study, for forked workers


def _run_task(i: int) -> tuple[str, dict[str, Any]]:
    name, fn = _TASKS[i]
    t0 = time.perf_counter()
    res = fn()
    res["s"] = time.perf_counter() - t0
    return name, res


def _run_points(tasks: list[tuple[str, Any]], pts: _Points, n_proc: int,
                progress: bool) -> dict[str, dict[str, Any]]:
    """Compute the points not on disk yet, ``n_proc`` at a time (forked workers: the tasks
    are closures over the shared context), and store each one as soon as it is done."""
    out: dict[str, dict[str, Any]] = {}
    todo = []
    for i, (name, _) in enumerate(tasks):
        res = pts.get(name)
        if res is None:
            todo.append(i)
        else:
            out[name] = res
            note(f"    point {len(out)}/{len(tasks)}: {name} (resumed)", enabled=progress)

    def keep(name: str, res: dict[str, Any]) -> None:
        pts.put(name, res)
        out[name] = res
        note(f"    point {len(out)}/{len(tasks)}: {name} ({res['s']:.1f} s)",
             enabled=progress)

    _TASKS[:] = tasks
    try:
        if n_proc == 1 or len(todo) <= 1:
            for i in todo:
                keep(*_run_task(i))
        else:
            from dyncrb._pool import fork_pool

            with fork_pool(min(n_proc, len(todo))) as pool:
                for name, res in pool.imap_unordered(_run_task, todo):
                    keep(name, res)
    finally:
        _TASKS.clear()
    return out


def _max_links(model: Any) -> int:
    """The most links one satellite holds at one epoch (all epochs in one sparse product)."""
    import scipy.sparse as sp

    L = model.links.shape[0]
    if L == 0:
        return 0
    inc = sp.csr_matrix((np.ones(2 * L), (model.links.T.ravel(), np.tile(np.arange(L), 2))),
                        shape=(model.n_sats, L))
    return int((inc @ model.link_active.T.astype(float)).max())


def _summary(sc: Scenario, ctx: _Context, sigmas: tuple[float, ...], sweep: list[dict],
             term_rows: list[dict], duty: list[dict], modes: dict[str, dict], clock: str,
             planes: int, slot: int, base_sigma: float) -> dict[str, Any]:
    def col(rows: list[dict], key: str, case: str) -> list[float | None]:
        return [r[key][case] for r in rows]

    sub_sats = next(iter(modes.values()))["sub_constellation_sats"]

    return {
        "scenario": sc.name,
        "n_sats": int(ctx.model.n_sats),
        "n_epochs": int(ctx.t.size),
        "step_s": float(sc.time.step_s),
        "duration_s": float(ctx.t[-1] - ctx.t[0]),
        "base_sigma_m": float(base_sigma),
        "statistic": "mean over satellites of sqrt(tr P_pos) after the span (instantaneous: "
                     "over satellites and epochs, finite values); anchorless joint: relative "
                     "(rotation about z removed); q = 0, flat prior",
        "sigma_sweep": {
            "sigma_m": list(sigmas),
            **{f"{k}_{case}": col(sweep, f"{k}_m", case)
               for k in ("instantaneous", "per_satellite_pcrb", "joint_pcrb_q0")
               for case in CASES},
            "instantaneous_m": col(sweep, "instantaneous_m", "anchored"),
            "per_satellite_pcrb_m": col(sweep, "per_satellite_pcrb_m", "anchored"),
            "joint_pcrb_q0_m": col(sweep, "joint_pcrb_q0_m", "anchored"),
        },
        "presets": term_rows,
        "duty_cycle": {
            "fraction": [r["fraction"] for r in duty],
            "schedule": [r["schedule"] for r in duty],
            "terminals": [r["terminals"] for r in duty],
            "slot_epochs": slot,
            "links_per_epoch": [r["links_per_epoch"] for r in duty],
            "max_links_per_satellite": [r["max_links_per_satellite"] for r in duty],
            **{f"{k}_{case}": col(duty, f"{k}_m", case)
               for k in ("instantaneous", "per_satellite_pcrb", "joint_pcrb_q0")
               for case in CASES},
            "per_satellite_pcrb_m": col(duty, "per_satellite_pcrb_m", "anchored"),
            "joint_pcrb_q0_m": col(duty, "joint_pcrb_q0_m", "anchored"),
        },
        "clock_modes": {
            mode: {k: v[k] for k in ("per_satellite_pcrb_m", "joint_pcrb_m",
                                     "per_satellite_pcrb_m_anchorless",
                                     "joint_pcrb_m_anchorless")}
            for mode, v in modes.items()},
        "clock_modes_info": {
            "clock": clock, "clock_prior_sigma": list(CLOCK_PRIOR),
            "per_satellite": f"all {ctx.model.n_sats} satellites",
            "joint_planes": planes, "joint_sats": sub_sats,
            "joint": f"sub-constellation of the first {planes} planes ({sub_sats} "
                     "satellites), dense information form; anchorless: relative",
        },
    }


def scaling_check(summary: dict[str, Any]) -> dict[str, float]:
    """Per bound and case, the largest relative deviation of the sigma sweep from exact
    proportionality to sigma (flat prior, Q = 0: exact in arithmetic).  Measured: rounding
    (1e-15) for the instantaneous and per-satellite bounds, about 1e-13 for the anchored
    joint bound after a span, about 1e-6 for the relative (anchorless) joint bound (its
    inverse's accuracy, limited by the weak x/y rotation modes)."""
    sw = summary["sigma_sweep"]
    s = np.asarray(sw["sigma_m"])
    out: dict[str, float] = {}
    for k in ("instantaneous", "per_satellite_pcrb", "joint_pcrb_q0"):
        for case in CASES:
            v = np.asarray([math.nan if x is None else x for x in sw[f"{k}_{case}"]])
            ratio = v / s
            if np.isfinite(ratio).all():
                out[f"{k}_{case}"] = float(np.max(np.abs(ratio / ratio[0] - 1.0)))
    return out


__all__ = ["CLOCK_MODES", "DUTY_FRACTIONS", "DUTY_SCHEDULES", "SIGMA_SWEEP_M",
           "TERMINALS", "TERMINAL_COUNTS", "Terminal", "parse_terminal", "run_link_trade",
           "scaling_check", "terminal"]

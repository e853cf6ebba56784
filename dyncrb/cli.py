"""Command-line interface: ``dyncrb paper``, ``study ...``, ``montecarlo`` and ``simulate``.

The CLI is thin: it parses arguments, calls the library and writes results.  Every user error
(bad scenario value, unknown option value, missing file) is printed as one line
``dyncrb: error: ...`` with exit code 2.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

if "numpy" not in sys.modules and sys.argv[1:2] == ["simulate"]:
    # A short process that fills a few hundred MB once: numpy's transparent-hugepage advice
    # makes each fresh 2 MB page a compaction stall on kernels with THP defrag on madvise
    # (0.5-1 s of a 1.3 s run measured here); the advice only pays off for long dense work.
    # numpy reads this variable once, at import.
    os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0")

from dyncrb import __version__
from dyncrb._validation import ParameterError


def _add_scenario(p: argparse.ArgumentParser, *, catalogue: bool = True) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--scenario", type=Path, default=None, metavar="FILE",
        help="scenario TOML file (default: the built-in models/starlink_phase1.toml)",
    )
    if not catalogue:
        return
    g.add_argument("--tle", type=Path, default=None, metavar="FILE",
                   help="satellites from a TLE file (two- or three-line sets), with the "
                   "built-in scenario's other settings and one orbit of the mean semi-major "
                   "axis")
    g.add_argument("--omm", type=Path, default=None, metavar="FILE",
                   help="satellites from a CCSDS OMM file (CSV, XML or JSON), as --tle")
    p.add_argument("--epoch", default=None, metavar="ISO",
                   help="epoch of the initial states, ISO-8601 UTC (default: the scenario's; "
                   "for a catalogue, its latest element epoch rounded down to the minute)")
    p.add_argument("--drop-unassigned", action="store_true",
                   help="catalogue: drop the satellites that belong to no shell (default: "
                   "keep them, with line-of-sight links to their nearest neighbours)")


def _report_catalogue(sc: object, quiet: bool) -> None:
    """One stderr line per catalogue note (duplicates dropped ...) and the shells found."""
    if not sc.constellation_source.is_catalogue:  # type: ignore[attr-defined]
        return
    const = sc.constellation  # type: ignore[attr-defined]
    for note in const.catalogue.notes:
        print(f"dyncrb: note: {const.source}: {note}", file=sys.stderr)
    if not quiet:
        reasons = ", ".join(f"{k.lower().replace('_', ' ')} {v}" for k, v in
                            const.assignment.reason_counts().items())
        print(f"dyncrb: {const.n_sats} satellites from {const.source} at {sc.time.epoch} UTC "
              f"(epoch): {len(const.shell_fits)} shells, {const.n_unassigned} in no shell"
              f"{' (' + reasons + ')' if reasons else ''}"
              f"{f', {const.n_dropped} dropped' if const.n_dropped else ''}",
              file=sys.stderr)


def _add_span(p: argparse.ArgumentParser) -> None:
    span = p.add_mutually_exclusive_group()
    span.add_argument("--orbits", type=float, default=None, metavar="N",
                      help="span in periods of the mean semi-major axis (default: the "
                      "scenario's span; one orbit for --tle / --omm)")
    span.add_argument("--duration-s", type=float, default=None, metavar="S",
                      help="span [s] instead of --orbits")


def _load_scenario(args: argparse.Namespace) -> object:
    """The scenario named by --scenario / --tle / --omm, with --epoch applied."""
    sc = _load_scenario_only(args)
    _report_catalogue(sc, bool(getattr(args, "quiet", False)))
    return sc


def _load_scenario_only(args: argparse.Namespace) -> object:
    from dyncrb.scenario import catalogue_scenario, load_scenario, with_epoch

    drop = bool(getattr(args, "drop_unassigned", False))
    for kind in ("tle", "omm"):
        path = getattr(args, kind, None)
        if path is not None:
            return catalogue_scenario(path, kind, epoch=getattr(args, "epoch", None),
                                      drop_unassigned=drop)
    sc = load_scenario(args.scenario)
    if getattr(args, "epoch", None) is not None:
        sc = with_epoch(sc, args.epoch)
    if drop and sc.constellation_source.is_catalogue and \
            not sc.constellation_source.drop_unassigned:
        import dataclasses

        sc = sc.replace(constellation_source=dataclasses.replace(sc.constellation_source,
                                                                 drop_unassigned=True))
    return sc


def _add_montecarlo_options(p: argparse.ArgumentParser) -> None:
    from dyncrb.montecarlo.estimators import REGISTRY
    from dyncrb.montecarlo.problem import (
        MP_SOLVERS,
        NEIGHBOURS,
        PROCESS_NOISE_RULES,
        RELINEARISATIONS,
    )

    p.add_argument("--estimator", choices=tuple(REGISTRY), required=True,
                   help="; ".join(f"{name}: {e.help}" for name, e in REGISTRY.items()))
    p.add_argument("--trials", type=int, required=True, metavar="N", help="number of trials")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    _add_scenario(p, catalogue=False)
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="root seed; trial k uses SeedSequence(S).spawn(N)[k] (default 0)")
    p.add_argument("--workers", type=int, default=None, metavar="K",
                   help="local worker processes (default: the CPU count)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask distributed scheduler address, e.g. tcp://host:8786")
    p.add_argument("--q", type=float, default=0.0, metavar="Q_M2_S3",
                   help="white-acceleration PSD of truth and estimator [m^2/s^3] "
                   "(1e-12 km^2/s^3 = 1e-6 m^2/s^3; default 0)")
    p.add_argument("--neighbours", choices=NEIGHBOURS, default="consistent",
                   help="ekf-local: neighbours' estimates taken as exact (naive), with their "
                   "uncertainty added to the range noise (reff), neighbourhood filters restarted "
                   "by covariance intersection (consistent, default), or the true positions")
    p.add_argument("--anchorless", action="store_true", help="no ground-station ranges")
    p.add_argument("--prior-sigma-m", type=float, default=1000.0,
                   help="initial position sigma per axis [m] (default 1000)")
    p.add_argument("--prior-sigma-m-s", type=float, default=1.0,
                   help="initial velocity sigma per axis [m/s] (default 1)")
    p.add_argument("--outages", type=float, default=0.0, metavar="P",
                   help="probability that a scheduled range is lost (default 0); "
                        "distributed: links that come and go make its Chebyshev iteration "
                        "diverge (docs/distributed.md), --mp-solver jacobi is stable but slow")
    p.add_argument("--duration-s", type=float, default=None,
                   help="span [s] (default: the scenario's)")
    p.add_argument("--window-epochs", type=int, default=0,
                   help="fg-batch/fg-incremental: epochs per window (0: the whole span); "
                   "ekf-local consistent: epochs between restarts (0: 10)")
    p.add_argument("--rounds", type=int, default=10,
                   help="distributed: solver rounds (messages per link and direction) per "
                   "epoch (default 10); chebyshev and jacobi take one step more, carried by "
                   "the epoch's range exchange")
    p.add_argument("--mp-solver", choices=MP_SOLVERS, default="chebyshev",
                   help="distributed: message-passing solver (default chebyshev)")
    p.add_argument("--replicas", type=int, default=128,
                   help="distributed: error replicas behind its covariance (default 128)")
    p.add_argument("--message-loss", type=float, default=0.0, metavar="P",
                   help="distributed: probability that a solver message is lost (default 0)")
    p.add_argument("--process-noise", choices=PROCESS_NOISE_RULES, default="congruence",
                   help="distributed, with --q > 0: how the information forgets: congruence "
                   "(default; every marginal grows by Q, correlations kept) or factors (unary "
                   "and link factors, each forgotten with its share of Q; docs/distributed.md)")
    p.add_argument("--relinearise-ratio", type=float, default=2.0, metavar="R",
                   help="distributed: relinearise at 250 s x R^j after the first epoch "
                   "(default 2, the doubling; sqrt(2) for the slower full constellation, "
                   "docs/distributed.md; with --q > 0 only --relinearisation carried)")
    p.add_argument("--relinearisation", choices=RELINEARISATIONS, default=None,
                   help="distributed: how it relinearises: rebuild (the Q = 0 Gauss-Newton "
                   "rebuild; the default without clock states, none with --q > 0) or carried "
                   "(rows and offsets corrected along the estimate propagated back, carried by "
                   "the filter's own transformations: with process noise too; the default "
                   "with clock states; docs/distributed.md)")
    p.add_argument("--relinearise-s", type=float, default=None, metavar="S",
                   help="ekf-joint with --q 0: re-run the filter over every earlier range, "
                   "linearised along its current estimate, at S x 2^j seconds after the first "
                   "epoch (default: never)")
    p.add_argument("--ranging", default=None, metavar="MODE",
                   help="ranging mode: synchronised (clock free, the paper's), or with clock "
                   "states two_way, one_way, dual_one_way (default: the scenario's "
                   "[measurement] ranging, else synchronised)")
    p.add_argument("--clock", default=None, metavar="PRESET",
                   help="satellite oscillator with clock states: tcxo, tcxo_high, ocxo, "
                   "rubidium, cesium (default: the scenario's [measurement] clock, else tcxo)")
    p.add_argument("--clock-prior-sigma-m", type=float, default=3e5,
                   help="with clock states: initial clock offset sigma c dt [m] (default 3e5)")
    p.add_argument("--clock-prior-sigma-m-s", type=float, default=10.0,
                   help="with clock states: initial clock drift sigma [m/s] (default 10)")
    p.add_argument("--t-converged-s", type=float, default=None,
                   help="start of the efficiency window [s] (default 1000, or half the span "
                   "when the span is shorter)")
    p.add_argument("--t-nees-s", type=float, default=None,
                   help="start of the ANEES window [s] (default: --t-converged-s)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figure")
    p.add_argument("--bound-cache", type=Path, default=None, metavar="DIR",
                   help="where bounds are cached by what they depend on (default: "
                   "$DYNCRB_CACHE_DIR, else ~/.cache/dyncrb/bounds)")
    p.add_argument("--no-bound-cache", action="store_true",
                   help="compute the bounds without the cache")
    p.add_argument("--force", action="store_true",
                   help="replace a run of other settings in --out (default: refuse, naming "
                   "the settings that differ)")
    p.add_argument("--quiet", action="store_true", help="no progress output")


class _Parser(argparse.ArgumentParser):
    """argparse with negative numbers in exponent form (``--q -1e-6``) read as values: the
    stock parser takes only ``-1`` and ``-.5`` for numbers, and ``-1e-6`` for an option."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?$")


def _build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The whole parser; with ``command`` (the sub-command the arguments name), the options
    of the other sub-commands that would import heavy modules (the Monte Carlo estimators'
    registry) are left out, so that ``dyncrb simulate`` starts fast."""
    parser = _Parser(
        prog="dyncrb",
        description="Dynamic performance bounds for cooperative localisation of satellite "
        "mega-constellations.",
    )
    parser.add_argument("--version", action="version", version=f"dyncrb {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser(
        "paper", help="reproduce Turner & Rajan's instantaneous CRB (summary.json + figures)",
        description="Reproduce the paper's instantaneous per-satellite CRB over the scenario's "
        "time grid, anchorless and anchored; write DIR/summary.json, DIR/rcrb.npz and the "
        "figures as PNG.",
    )
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    _add_scenario(p, catalogue=False)
    p.add_argument("--quick", action="store_true",
                   help="60 s steps instead of the scenario's (smoke test; figures differ)")
    p.add_argument("--no-figures", action="store_true", help="skip rendering the PNG figures")
    p.add_argument("--no-joint", action="store_true",
                   help="skip the rank analysis of the joint instantaneous problem")
    p.add_argument("--quiet", action="store_true", help="no progress output")

    st = sub.add_parser(
        "study", help="study scripts (static-vs-dynamic, constellation, estimators)",
        description="Studies comparing bounds; each writes DIR/summary.json and figures.",
    )
    st_sub = st.add_subparsers(dest="study", metavar="STUDY", required=True)
    sd = st_sub.add_parser(
        "static-vs-dynamic",
        help="instantaneous CRB vs per-satellite PCRB vs joint PCRB, anchored and anchorless",
        description="Compare the paper's instantaneous per-satellite bound with the posterior "
        "CRB (two-body + J2), per satellite and jointly over the constellation, anchored and "
        "anchorless, with a sweep over the white-acceleration intensity q.",
    )
    sd.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    _add_scenario(sd, catalogue=False)
    sd.add_argument("--orbits", type=float, default=1.0, help="span in orbits (default 1)")
    sd.add_argument("--q", type=float, nargs="+", default=[0.0, 1e-8, 1e-6],
                    metavar="Q_M2_S3",
                    help="white-acceleration PSDs [m^2/s^3] (default: 0 1e-8 1e-6)")
    sd.add_argument("--dense-planes", type=int, default=6,
                    help="planes of the sub-constellation for the dense joint PCRB with q > 0")
    sd.add_argument("--dense-step-s", type=float, default=60.0,
                    help="time step of the sub-constellation runs [s] (default 60)")
    sd.add_argument("--gauge-on", choices=("full", "sub", "none"), default="full",
                    help="where to run the eigen-analysis (default: full constellation)")
    sd.add_argument("--dense-q", type=float, nargs="+", default=None, metavar="Q_M2_S3",
                    help="q values of the dense joint runs (default: all of --q)")
    sd.add_argument("--dense-cases", nargs="+", choices=("anchored", "anchorless"),
                    default=["anchored", "anchorless"],
                    help="cases of the dense joint runs (default: both)")
    sd.add_argument("--dense-switch-rcond", type=float, default=None, metavar="R",
                    help="reciprocal condition of the scaled information at which the dense "
                    "runs switch to the covariance form, in (0, 1) (default 1e-6 anchored, "
                    "1e-12 with the rotation gauge; lower: earlier, with about 1e-16 / R "
                    "relative rounding)")
    sd.add_argument("--quick", action="store_true",
                    help="120 s steps, 4-plane sub-constellation at 240 s, gauge on the sub")
    sd.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    sd.add_argument("--quiet", action="store_true", help="no progress output")

    sc_ = st_sub.add_parser(
        "constellation",
        help="the bounds on a whole constellation (Walker, TLE or OMM), shells found "
        "automatically",
        description="For every satellite of a constellation (Walker shells, or a TLE / OMM "
        "catalogue whose shells, planes and slots are found automatically): the paper's "
        "instantaneous bound, the per-satellite PCRB for each q, and the exact joint Q = 0 PCRB "
        "of every shell, anchored and anchorless (relative), over the span; for a catalogue "
        "also SGP4 against two-body + J2. Writes DIR/summary.json and figures.",
    )
    sc_.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    _add_scenario(sc_)
    _add_span(sc_)
    sc_.add_argument("--step-s", type=float, default=None, metavar="S",
                     help="time step [s] (default: the scenario's, 10 s built in)")
    sc_.add_argument("--q", type=float, nargs="+", default=[0.0, 1e-8], metavar="Q_M2_S3",
                     help="white-acceleration PSDs [m^2/s^3] of the per-satellite PCRB "
                     "(default: 0 1e-8)")
    sc_.add_argument("--no-joint", action="store_true",
                     help="skip the exact joint Q = 0 bound of every shell")
    sc_.add_argument("--workers", type=int, default=None, metavar="K",
                     help="processes for the joint bound (1 or 2: anchored and anchorless "
                     "side by side; default: the CPU count, at most 2)")
    sc_.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    sc_.add_argument("--quiet", action="store_true", help="no progress output")

    se = st_sub.add_parser(
        "estimators",
        help="EKFs and gtsam smoothers against their bounds (Walker 12x10 and Starlink)",
        description="Monte Carlo comparison of the estimators with the bounds: centralised "
        "EKF and gtsam batch smoother on the Walker 12 x 10 shell (q = 0 and 1e-6 m^2/s^3), "
        "the decentralised EKFs (naive, R_eff, consistent, true neighbours) on the Walker shell and on "
        "Starlink, and the gtsam smoother on the full constellation over a window. Each case "
        "goes into its own resumable folder DIR/<case>; DIR/summary.json has the table.",
    )
    se.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    se.add_argument("--quick", action="store_true",
                    help="10 minutes of the Walker shell, 8 trials per case (a smoke test)")
    se.add_argument("--trials", type=int, default=200,
                    help="trials of the main cases (default 200)")
    se.add_argument("--workers", type=int, default=None, metavar="K",
                    help="local worker processes (default: the CPU count)")
    se.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="Dask distributed scheduler address")
    se.add_argument("--quiet", action="store_true", help="no progress output")

    lt = st_sub.add_parser(
        "link-trade",
        help="bounds vs range precision, terminal duty cycle and ranging mode (with clocks)",
        description="The paper's open questions: for a sweep of the range sigma (three "
        "decades, with published terminals marked), terminal duty cycles (round-robin and "
        "random, 4 or 3 terminals) and the ranging modes with clock states, the instantaneous "
        "bound, the per-satellite PCRB and the joint Q = 0 PCRB after the span, anchored and "
        "anchorless. Writes DIR/summary.json and figures; finished points are kept in "
        "DIR/points (rerun the command to resume).",
    )
    lt.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    _add_scenario(lt, catalogue=False)
    lt.add_argument("--quick", action="store_true",
                    help="a small shell (Walker 12 x 10) over 20 minutes at 60 s: every key "
                    "of the summary and the full sigma range, in minutes")
    lt.add_argument("--orbits", type=float, default=1.0, help="span in orbits (default 1)")
    lt.add_argument("--slot-s", type=float, default=60.0,
                    help="length of a duty-cycle schedule slot [s] (default 60)")
    lt.add_argument("--clock", default="tcxo", metavar="PRESET",
                    help="oscillator of the clock modes (default tcxo)")
    lt.add_argument("--clock-planes", type=int, default=6,
                    help="planes of the sub-constellation of the joint bound with clocks "
                    "(default 6)")
    lt.add_argument("--terminal", action="append", default=[], metavar="NAME:B:T:F:SNR",
                    help="add a terminal by its link parameters: bandwidth [Hz], signal "
                    "duration [s], centre frequency [Hz], linear SNR (repeatable)")
    lt.add_argument("--seed", type=int, default=0, help="seed of the random duty cycles")
    lt.add_argument("--workers", type=int, default=None, metavar="K",
                    help="points computed at once, in forked processes (default: the CPU "
                    "count, at most 4; about 1 GB each on Starlink Phase 1); the results do "
                    "not depend on it")
    lt.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    lt.add_argument("--quiet", action="store_true", help="no progress output")

    mc = sub.add_parser(
        "montecarlo", help="Monte Carlo trials of an estimator, held against its bound",
        description="Simulate ToA ranges, run an estimator in N independent trials (local "
        "processes, or a Dask cluster with --scheduler) and compare its position RMSE(t) with "
        "the matching bound. Each finished trial is saved at once in DIR/trials; running the "
        "same command again resumes an interrupted run. Writes DIR/summary.json and "
        "DIR/rmse_vs_bound.png.",
    )
    if command in (None, "montecarlo"):
        _add_montecarlo_options(mc)

    s = sub.add_parser(
        "simulate", help="propagate the constellation and write states and elements",
        description="Propagate every satellite over the scenario's time grid and write "
        "positions, velocities and osculating elements: CSV (columns time_s, sat_id, x_km, "
        "y_km, z_km, vx_km_s, vy_km_s, vz_km_s, then a_km, e, inc_deg, raan_deg, argp_deg, "
        "nu_deg, u_deg), or NPZ / NetCDF when FILE ends in .npz / .nc.",
    )
    s.add_argument("--out", type=Path, required=True, metavar="FILE",
                   help="output file (.csv, .npz or .nc)")
    _add_scenario(s)
    s.add_argument("--init", choices=("osculating", "mean"), default=None,
                   help="initial states (default: the scenario's)")
    s.add_argument("--model", choices=("numerical", "analytic", "sgp4"), default=None,
                   help="propagation model (default: the scenario's); sgp4 for catalogue "
                   "satellites only")
    s.add_argument("--frame", choices=("inertial", "teme"), default="inertial",
                   help="output frame: dyncrb's inertial frame (default) or, for catalogue "
                   "satellites, SGP4's TEME")
    _add_span(s)
    s.add_argument("--quiet", action="store_true", help="no progress output")
    return parser


def _cmd_paper(args: argparse.Namespace) -> int:
    import numpy as np

    from dyncrb.reproduction import paper_summary, run_paper
    from dyncrb.scenario import load_scenario

    t0 = time.perf_counter()
    sc = load_scenario(args.scenario)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    res = run_paper(sc, quick=args.quick, progress=not args.quiet,
                    joint_analysis=not args.no_joint)
    runtime = time.perf_counter() - t0
    summary = paper_summary(res, runtime_s=runtime)
    _write_summary(out, summary)
    np.savez(  # uncompressed: zlib would add about a second for 14 MB
        out / "rcrb.npz", t_s=res.t_s, sat_id=np.asarray(res.sat_ids),
        rcrb_anchorless_m=res.rcrb_anchorless_m, rcrb_anchored_m=res.rcrb_anchored_m,
        gs_visible_count=res.gs_visible_count,
    )
    if not args.no_figures:
        from dyncrb.plotting import render_paper_figures

        if not args.quiet:
            print("rendering 6 figures:", file=sys.stderr, flush=True)
        paths = render_paper_figures(res, out, progress=not args.quiet)
        summary["figures"] = [p.name for p in paths]
        summary["runtime_with_figures_s"] = time.perf_counter() - t0
        _write_summary(out, summary)
    a, b = summary["anchorless"], summary["anchored"]
    g = summary["ground"]
    print(f"scenario {sc.name}: {res.trajectory.n_sats} satellites, {res.t_s.size} epochs")
    print("RCRB sqrt(tr F^-1) [m]      mean    min     max  singular")
    for label, row in (("anchorless", a), ("anchored", b)):
        vals = " ".join("    n/a" if row[k] is None else f"{row[k]:7.3f}"
                        for k in ("mean_m", "min_m", "max_m"))
        print(f"  {label:22s}{vals} {row['n_singular']:9d}")
    print(f"ground: {g['connected_sats_min']}-{g['connected_sats_max']} satellites connected, "
          f"{g['links_mean']:.1f} links per epoch ({g['links_min']}-{g['links_max']})")
    print(f"wrote {out / 'summary.json'} (run time {runtime:.1f} s without figures)")
    return 0


def _cmd_study_constellation(args: argparse.Namespace) -> int:
    from dyncrb.constellation_study import constellation_summary, run_constellation_study

    t0 = time.perf_counter()
    sc = _load_scenario(args)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    res = run_constellation_study(sc, orbits=args.orbits, duration_s=args.duration_s,
                                  step_s=args.step_s, q_values=tuple(args.q),
                                  joint=not args.no_joint, workers=args.workers,
                                  progress=not args.quiet)
    summary = constellation_summary(res, sc)
    summary["runtime_s"] = time.perf_counter() - t0
    _write_summary(out, summary)
    if not args.no_figures:
        from dyncrb.plotting import render_constellation_figures

        summary["figures"] = [p.name for p in render_constellation_figures(res, out)]
        summary["runtime_with_figures_s"] = time.perf_counter() - t0
        _write_summary(out, summary)
    print(format_constellation_summary(summary))
    print(f"wrote {out / 'summary.json'} ({summary['runtime_s']:.1f} s)")
    return 0


def format_constellation_summary(s: dict) -> str:
    """The shells found and the bounds table (mean over satellites at the last epoch)."""
    lines = [(f"{s['n_satellites']} satellites, {len(s['shells'])} shells, "
              f"{s['unassigned']} in no shell, {s['links_per_epoch']:.0f} links per epoch")]
    lines.append("  shell  inc [deg]  alt [km]  planes  sats/plane  assigned  F")
    for k, sh in enumerate(s["shells"]):
        lines.append(f"  {k:5d}  {sh['inclination_deg']:9.2f}  {sh['altitude_km']:8.1f}  "
                     f"{sh['n_planes']:6d}  {sh['sats_per_plane']:10g}  {sh['n_assigned']:8d}  "
                     f"{sh['phasing_F']}")
    rows = [("instantaneous (paper)", s["instantaneous"]["anchored"],
             s["instantaneous"]["anchorless"])]
    rows += [(f"per-satellite PCRB, q = {q}", v["anchored"], v["anchorless"])
             for q, v in s["per_satellite_pcrb"].items()]
    if s.get("joint_pcrb_q0"):
        j = s["joint_pcrb_q0"]
        rows.append(("joint PCRB, q = 0 (anchorless: relative)", j["anchored"],
                     j["anchorless_relative"]))
    lines.append(f"  {'mean over satellites, last epoch [m]':42s} {'anchored':>10s} "
                 f"{'anchorless':>11s}")
    for label, a, b in rows:
        cells = ["n/a" if v["mean_m"] is None else f"{v['mean_m']:.3f}" for v in (a, b)]
        lines.append(f"  {label:42s} {cells[0]:>10s} {cells[1]:>11s}")
    if s.get("sgp4_vs_j2_max_km") is not None:
        lines.append(f"  SGP4 vs two-body + J2 over the span: max {s['sgp4_vs_j2_max_km']:.2f} km")
    return "\n".join(lines)


def _cmd_study_link_trade(args: argparse.Namespace) -> int:
    from dyncrb.constellation_study import with_span
    from dyncrb.link_trade import parse_terminal, run_link_trade, scaling_check
    from dyncrb.scenario import load_scenario

    _sigterm_as_interrupt()
    terms = tuple(parse_terminal(t) for t in args.terminal)
    if args.quick:
        sc = load_scenario("walker_12x10").with_time(duration_s=1200.0, step_s=60.0)
        planes = min(args.clock_planes, 3)
    else:
        sc = with_span(load_scenario(args.scenario), orbits=args.orbits)
        planes = args.clock_planes
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    workers = args.workers if args.workers is not None else min(4, os.cpu_count() or 1)
    s = run_link_trade(sc, out, slot_s=args.slot_s, clock=args.clock, clock_planes=planes,
                       terminals=terms, seed=args.seed, workers=workers,
                       progress=not args.quiet)
    s["sigma_scaling_rel_dev"] = scaling_check(s)
    _write_summary(out, s)
    if not args.no_figures:
        from dyncrb.plotting.link_trade import render_link_trade_figures

        s["figures"] = [p.name for p in render_link_trade_figures(s, out)]
        _write_summary(out, s)
    print(format_link_trade(s))
    print(f"wrote {out / 'summary.json'} ({s['runtime_s']:.1f} s)")
    return 0


def format_link_trade(s: dict) -> str:
    """The tables of the link trade study (means over satellites after the span [m])."""
    def f(x: float | None) -> str:
        return "n/a" if x is None else f"{x:.4g}"

    lines = [(f"{s['scenario']}: {s['n_sats']} satellites, {s['n_epochs']} epochs at "
             f"{s['step_s']:g} s ({s['statistic']})"),
             (f"  {'sigma [m]':>10s} {'inst. anch':>11s} {'PCRB anch':>10s} {'joint anch':>11s} "
             f"{'joint rel':>10s}")]
    sw = s["sigma_sweep"]
    for k, sig in enumerate(sw["sigma_m"]):
        lines.append(f"  {sig:10.4g} {f(sw['instantaneous_anchored'][k]):>11s} "
                     f"{f(sw['per_satellite_pcrb_anchored'][k]):>10s} "
                     f"{f(sw['joint_pcrb_q0_anchored'][k]):>11s} "
                     f"{f(sw['joint_pcrb_q0_anchorless'][k]):>10s}")
    lines.append("  terminal presets:")
    for p in s["presets"]:
        lines.append(f"  {p['name']:>18s} sigma {p['sigma_m']:.4g} m: joint "
                     f"{f(p['joint_pcrb_q0_m']['anchored'])} m anchored, "
                     f"{f(p['joint_pcrb_q0_m']['anchorless'])} m relative")
    dc = s["duty_cycle"]
    lines.append(f"  {'terminals':>9s} {'schedule':>12s} {'duty':>5s} {'links/ep':>8s} "
                 f"{'PCRB anch':>10s} {'joint anch':>11s} {'joint rel':>10s}")
    for k in range(len(dc["fraction"])):
        lines.append(f"  {dc['terminals'][k]:9d} {dc['schedule'][k]:>12s} "
                     f"{dc['fraction'][k]:5.2f} {dc['links_per_epoch'][k]:8.0f} "
                     f"{f(dc['per_satellite_pcrb_anchored'][k]):>10s} "
                     f"{f(dc['joint_pcrb_q0_anchored'][k]):>11s} "
                     f"{f(dc['joint_pcrb_q0_anchorless'][k]):>10s}")
    lines.append(f"  clock modes ({s['clock_modes_info']['clock']}; joint: "
                 f"{s['clock_modes_info']['joint']}):")
    for mode, v in s["clock_modes"].items():
        lines.append(f"  {mode:>14s}: per-satellite {f(v['per_satellite_pcrb_m'])} / "
                     f"{f(v['per_satellite_pcrb_m_anchorless'])} m, joint "
                     f"{f(v['joint_pcrb_m'])} / {f(v['joint_pcrb_m_anchorless'])} m "
                     "(anchored / anchorless)")
    return "\n".join(lines)


def _cmd_study(args: argparse.Namespace) -> int:
    if args.study == "constellation":
        return _cmd_study_constellation(args)
    if args.study == "link-trade":
        return _cmd_study_link_trade(args)
    if args.study == "estimators":
        from dyncrb.estimator_study import format_study, run_estimator_study

        _sigterm_as_interrupt()
        res = run_estimator_study(args.out, quick=args.quick, trials=args.trials,
                                  workers=args.workers, scheduler=args.scheduler,
                                  progress=not args.quiet)
        print(format_study(res))
        print(f"wrote {args.out / 'summary.json'} ({res['runtime_s']:.1f} s)")
        return 0
    from dyncrb.comparison import run_static_vs_dynamic, static_vs_dynamic_summary
    from dyncrb.scenario import load_scenario

    t0 = time.perf_counter()
    sc = load_scenario(args.scenario)
    planes, step_sub, gauge_on = args.dense_planes, args.dense_step_s, args.gauge_on
    if args.quick:
        sc = sc.with_time(step_s=max(120.0, sc.time.step_s))
        planes, step_sub, gauge_on = min(planes, 4), max(240.0, sc.time.step_s), "sub"
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    res = run_static_vs_dynamic(sc, orbits=args.orbits, q_values=tuple(args.q),
                                dense_planes=planes, dense_step_s=step_sub,
                                gauge_analysis_on=gauge_on, progress=not args.quiet,
                                dense_q_values=None if args.dense_q is None
                                else tuple(args.dense_q),
                                dense_cases=tuple(args.dense_cases),
                                checkpoint_dir=out / "checkpoints",
                                dense_switch_rcond=args.dense_switch_rcond)
    summary = static_vs_dynamic_summary(res, sc)
    summary["runtime_s"] = time.perf_counter() - t0
    _write_summary(out, summary)
    if not args.no_figures:
        from dyncrb.plotting import render_static_vs_dynamic_figures

        summary["figures"] = [p.name for p in render_static_vs_dynamic_figures(res, out)]
        _write_summary(out, summary)
    print(f"{'mean over sats of sqrt(tr P_pos), end [m]':40s} {'anchored':>10s} "
          f"{'anchorless':>11s}")
    rows = [("instantaneous (paper; orbit mean)", summary["instantaneous"])]
    rows += [(f"per-satellite PCRB, q = {q}", v) for q, v in
             summary["per_satellite_pcrb"].items()]
    rows.append(("joint PCRB, q = 0 (anchorless: relative)", summary["joint_pcrb_q0"]))
    for label, v in rows:
        cells = []
        for case in ("anchored", "anchorless"):
            m = v[case]["mean_m"]
            cells.append("n/a" if m is None else f"{m:.3f}")
        print(f"{label:40s} {cells[0]:>10s} {cells[1]:>11s}")
    print(f"wrote {out / 'summary.json'} ({summary['runtime_s']:.1f} s)")
    return 0


def _write_summary(out: Path, summary: dict) -> None:
    """Write ``out/summary.json``; the figures an earlier summary there listed and this one
    does not are removed (a rerun with --no-figures leaves no older run's figure)."""
    path = out / "summary.json"
    if path.is_file():
        try:
            old = json.loads(path.read_text(encoding="utf-8")).get("figures") or []
        except (OSError, ValueError, AttributeError):
            old = []
        keep = set(summary.get("figures") or [])
        for name in old:
            if isinstance(name, str) and name not in keep and "/" not in name:
                (out / name).unlink(missing_ok=True)
    _write_json(path, summary)


def _write_json(path: Path, obj: object) -> None:
    tmp = path.with_name(path.name + ".partial")
    tmp.write_text(json.dumps(obj, indent=2, allow_nan=False, sort_keys=True) + "\n",
                   encoding="utf-8")
    tmp.replace(path)


def _sigterm_as_interrupt() -> None:
    """Let SIGTERM unwind like Ctrl-C, so that worker pools are shut down."""
    import signal

    def handler(_sig: int, _frame: object) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)


def _cmd_montecarlo(args: argparse.Namespace) -> int:
    from dyncrb.montecarlo import MonteCarloConfig, run_montecarlo
    from dyncrb.scenario import load_scenario

    _sigterm_as_interrupt()
    sc = load_scenario(args.scenario)
    if args.duration_s is not None:
        sc = sc.with_time(duration_s=args.duration_s)
    if args.ranging is not None or args.clock is not None:
        sc = sc.with_ranging(args.ranging or sc.measurement.ranging, args.clock)
    cfg = MonteCarloConfig(
        scenario=sc, estimator=args.estimator, trials=args.trials, seed=args.seed,
        q_m2_s3=args.q, prior_sigma_m=args.prior_sigma_m, prior_sigma_m_s=args.prior_sigma_m_s,
        anchored=not args.anchorless, neighbours=args.neighbours,
        outage_probability=args.outages, window_epochs=args.window_epochs,
        rounds=args.rounds, mp_solver=args.mp_solver, replicas=args.replicas,
        message_loss=args.message_loss, process_noise=args.process_noise,
        relinearise_s=args.relinearise_s, relinearise_ratio=args.relinearise_ratio,
        relinearisation=args.relinearisation,
        clock_prior_sigma_m=args.clock_prior_sigma_m,
        clock_prior_sigma_m_s=args.clock_prior_sigma_m_s,
        t_converged_s=(args.t_converged_s if args.t_converged_s is not None
                       else min(1000.0, 0.5 * float(sc.t_s[-1]))), t_nees_s=args.t_nees_s)
    cache: Path | bool | None = (None if args.no_bound_cache
                                 else args.bound_cache if args.bound_cache is not None else True)
    s = run_montecarlo(cfg, args.out, workers=args.workers, scheduler=args.scheduler,
                       progress=not args.quiet, figures=not args.no_figures,
                       bound_cache=cache, force=args.force)
    print(format_montecarlo_summary(s))
    print(f"wrote {args.out / 'summary.json'}")
    return 1 if s.get("failure", {}).get("flag") else 0


def format_montecarlo_summary(s: dict) -> str:
    """A few lines: efficiency against each bound, ANEES, and the failure flag."""
    nb = f" ({s['neighbours']})" if s.get("neighbours") else ""
    lines = [(f"{s['estimator']}{nb}, {s['n_sats']} satellites, {s['n_trials']} trials, "
              f"q = {s['q_m2_s3']:g} m^2/s^3, {'anchored' if s['anchored'] else 'anchorless'}"),
             (f"  after t = {s['t_converged_s']:g} s: RMSE / bound (window; min-max over epochs; "
             "both quadratic means over satellites)")]
    for name, e in s["efficiency"].items():
        if "window_ratio" in e:
            tag = " <- matching" if name == s["matching_bound"] else ""
            lines.append(f"    {name:15s} {e['window_ratio']:8.4f} +- {e['window_ratio_se']:.4f}"
                         f"  ({e['min_ratio']:.3f}-{e['max_ratio']:.3f}){tag}")
    a, ap = s["anees"], s["anees_pos"]
    if a["window_mean"] is not None:
        lines.append(f"  ANEES after t = {s['t_nees_s']:g} s: {a['window_mean']:.4f} "
                     f"(95 % interval {a['interval_95'][0]:.4f}-{a['interval_95'][1]:.4f}); "
                     f"position {ap['window_mean']:.4f} (99 % {ap['interval_99'][0]:.4f}-"
                     f"{ap['interval_99'][1]:.4f})")
    f = s.get("failure")
    if f is not None:
        lines.append(f"  {'FAILURE' if f['flag'] else 'ok'}: {f['explanation']}")
    c = s.get("consistency")
    if c is not None:
        lines.append(f"  {'INCONSISTENT' if c['flag'] else 'consistent'}: {c['explanation']}")
    return "\n".join(lines)


def _cmd_simulate(args: argparse.Namespace) -> int:
    from dyncrb._progress import Stages
    from dyncrb.io import FORMATS, write_trajectory
    from dyncrb.simulation import propagate_scenario

    if args.out.suffix.lower() not in FORMATS:
        raise ParameterError(
            f"--out {str(args.out)!r}: suffix must be one of {', '.join(FORMATS)}"
        )
    sc = _load_scenario(args)
    catalogue = sc.constellation_source.is_catalogue
    from dyncrb.constellation_study import with_span

    sc = with_span(sc, orbits=args.orbits, duration_s=args.duration_s)
    if args.frame == "teme" and not catalogue:
        raise ParameterError("--frame teme needs catalogue satellites (--tle, --omm or a "
                             "catalogue scenario): Walker states have no TEME elements")
    st = Stages(2, enabled=not args.quiet)
    model = args.model or sc.propagation.model
    if args.frame == "teme":
        model = "sgp4"
    init = "mean" if model == "analytic" else (args.init or sc.propagation.init)
    const = sc.constellation
    frame = ("TEME of date (SGP4's output frame)" if args.frame == "teme" else
             "CIRS of the epoch, treated as inertial (dyncrb.propagation.frames)")
    with st.stage(f"propagating {const.n_sats} satellites over {sc.t_s.size} "
                  f"epochs ({model}{'' if catalogue else ', ' + init})"):
        if args.frame == "teme":
            from dyncrb.propagation.trajectory import Trajectory

            r, v = const.teme_states(sc.t_s)
            traj = Trajectory(t_s=sc.t_s, r_m=r, v_m_s=v)
        else:
            traj = propagate_scenario(sc, model=model, init=init)
    attrs = {"scenario": sc.name, "epoch": sc.time.epoch, "time_scale": sc.time.scale,
             "model": model, "frame": frame}
    if catalogue:
        attrs["catalogue"] = sc.constellation_source.path
    else:
        attrs["init"] = init
    with st.stage(f"writing {args.out}"):
        write_trajectory(args.out, traj, const.sat_ids, attrs=attrs,
                         progress=not args.quiet,
                         names=list(const.names) if catalogue else None)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``dyncrb`` command; returns the exit code."""
    import warnings

    words = list(sys.argv[1:] if argv is None else argv)
    command = words[0] if words and not words[0].startswith("-") else None
    parser = _build_parser(command)
    args = parser.parse_args(words)

    def one_line_warning(message: Warning | str, category: type[Warning], *_a: object,
                         **_k: object) -> None:
        print(f"dyncrb: warning: {' '.join(str(message).split())}", file=sys.stderr)

    saved, warnings.showwarning = warnings.showwarning, one_line_warning
    try:
        return _dispatch(args)
    finally:
        warnings.showwarning = saved


def _check_out(args: argparse.Namespace) -> None:
    """The output location, before any work: a folder (for ``simulate`` the file's folder)
    that exists or can be created and can be written to."""
    out = getattr(args, "out", None)
    if out is None:
        return
    out = Path(out)
    if args.command == "simulate" and out.is_dir():
        raise ParameterError(f"--out {str(out)!r} is a folder; give a file name ending in "
                             ".csv, .npz or .nc")
    folder = out.parent if args.command == "simulate" else out
    if folder.exists() and not folder.is_dir():
        raise ParameterError(f"--out {str(folder)!r} is a file, not a folder; give a folder "
                             "path (it is created if missing)")
    # nothing is created here: the nearest existing folder must let the command create it
    base = folder.absolute()
    while not base.exists():
        base = base.parent
    if not base.is_dir():
        raise ParameterError(f"--out {str(folder)!r}: {str(base)!r} is a file, so the folder "
                             "cannot be created")
    if not os.access(base, os.W_OK | os.X_OK):
        raise ParameterError(f"--out {str(folder)!r}: {str(base)!r} is not writable")


def _os_error_line(exc: OSError) -> str:
    """An OSError as ``file: reason`` (not ``[Errno 17] File exists: 'x'``)."""
    if exc.strerror and exc.filename:
        return f"{exc.filename}: {exc.strerror.lower()}"
    return str(exc)


def _dispatch(args: argparse.Namespace) -> int:
    """Run the command; user errors become one line and exit code 2 (a diverged estimator:
    one line and exit code 1)."""
    from dyncrb._validation import EstimatorDiverged

    try:
        _check_out(args)
        if args.command == "paper":
            return _cmd_paper(args)
        if args.command == "study":
            return _cmd_study(args)
        if args.command == "montecarlo":
            return _cmd_montecarlo(args)
        return _cmd_simulate(args)
    except (ParameterError, OSError) as exc:
        # one line, even when the message quotes a multi-line one (e.g. astropy's)
        text = str(exc) if isinstance(exc, ParameterError) else _os_error_line(exc)
        print(f"dyncrb: error: {' '.join(text.split())}", file=sys.stderr)
        return 2
    except EstimatorDiverged as exc:  # the estimator failed, not the input
        print(f"dyncrb: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("dyncrb: interrupted (finished files are complete; partial ones end in "
              ".partial)", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

"""The distributed filter's relinearisation and its clock states, one trial at a time.

1. ``relin``: how it relinearises (Walker 12 x 10, trial ``--trial`` of seed 0, 1 km / 1 m/s
   prior, one orbit): the ``Q = 0`` Gauss-Newton ``rebuild``, the corrections ``carried`` by
   the filter's own transformations (which take process noise too) and ``none``, at each
   ``--q``.
2. ``clocks``: the ranging modes with clock states (``--modes``, ``--clock``, the clock prior
   ``--clock-prior-sigma-m`` / ``--clock-prior-sigma-m-s``, the orbit prior
   ``--prior-sigma-m``), with the mode's default relinearisation and without (``none``), and
   the solver rounds ``--rounds``.

Each row: RMSE over satellites (quadratic mean) at a few epochs and over t >= 1000 s, the
position ANEES over t >= 1000 s, and the seconds of the run; a diverged run says where.

Usage::

    python studies/distributed_relinearisation.py relin [--q 0 1e-6] [--trial 0]
    python studies/distributed_relinearisation.py clocks [--modes two_way dual_one_way
        one_way one_way_alternating] [--clock tcxo] [--rounds 10]

Writes OUT/<part>.json (``--out``, default ``results/distributed_relinearisation``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from _provenance import commit

from dyncrb._validation import ParameterError
from dyncrb.estimation.distributed import DistributedFilter
from dyncrb.montecarlo import MonteCarloConfig, build_problem
from dyncrb.montecarlo.estimators import EstimatorDiverged
from dyncrb.montecarlo.problem import trial_truth_and_measurements
from dyncrb.scenario import load_scenario

EPOCHS_S = (0.0, 500.0, 1000.0, 1500.0, 3000.0)


def _row(name: str, pb, kw: dict, truth, meas, x0, trial: int) -> dict:
    t = pb.model.t_s - pb.model.t_s[0]
    t0 = time.perf_counter()
    try:
        rec = DistributedFilter(pb.model, **kw).run(x0, pb.P0_state, meas, truth=truth,
                                                    rng=np.random.default_rng(trial))
    except EstimatorDiverged as exc:
        return {"variant": name, "diverged": str(exc), "s": time.perf_counter() - t0}
    w = t >= 1000.0
    rms = np.sqrt(rec.pos_err2.mean(axis=1))
    return {"variant": name, "s": time.perf_counter() - t0,
            "rmse_window_m": float(np.sqrt(rec.pos_err2[w].mean())),
            "rmse_at_m": {f"{e:g}": float(rms[int(np.searchsorted(t, e))])
                          for e in EPOCHS_S if e <= t[-1]},
            "rmse_end_m": float(rms[-1]),
            "anees_pos_window": float(rec.nees_pos[w].mean() / rec.dof_pos)}


def _print(rows: list[dict]) -> None:
    for r in rows:
        if "diverged" in r:
            print(f"{r['variant']:40s} {r['diverged']} ({r['s']:.0f} s)")
            continue
        at = "  ".join(f"{k} s: {v:9.3f}" for k, v in r["rmse_at_m"].items())
        print(f"{r['variant']:40s} window {r['rmse_window_m']:9.4f} m  end "
              f"{r['rmse_end_m']:.4f} m  ANEES_pos {r['anees_pos_window']:.3f}  [{at}]  "
              f"{r['s']:.0f} s", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("part", choices=("relin", "clocks"))
    ap.add_argument("--out", type=Path, default=Path("results/distributed_relinearisation"))
    ap.add_argument("--scenario", default="walker_12x10")
    ap.add_argument("--trial", type=int, default=0)
    ap.add_argument("--q", type=float, nargs="+", default=[0.0])
    ap.add_argument("--modes", nargs="+",
                    default=["two_way", "dual_one_way", "one_way", "one_way_alternating"])
    ap.add_argument("--clock", default="tcxo")
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--prior-sigma-m", type=float, default=1000.0)
    ap.add_argument("--clock-prior-sigma-m", type=float, default=300.0)
    ap.add_argument("--clock-prior-sigma-m-s", type=float, default=0.1)
    args = ap.parse_args()
    try:
        sc = load_scenario(args.scenario)
        rows: list[dict] = []
        if args.part == "relin":
            for q in args.q:
                cfg = MonteCarloConfig(scenario=sc, estimator="distributed", seed=0, q_m2_s3=q,
                                       trials=args.trial + 1, prior_sigma_m=args.prior_sigma_m,
                                       prior_sigma_m_s=args.prior_sigma_m / 1000.0)
                pb = build_problem(cfg)
                truth, meas, x0 = trial_truth_and_measurements(pb, args.trial)
                for name, kw in (("rebuild", {"relinearisation": "rebuild"}),
                                 ("carried", {"relinearisation": "carried"}),
                                 ("none", {"relinearise_s": None})):
                    if q > 0 and name == "rebuild":
                        continue  # no batch problem to rebuild with Q > 0
                    rows.append(_row(f"q = {q:g}, {name}", pb, {"q_m2_s3": q, **kw}, truth,
                                     meas, x0, args.trial))
                    _print(rows[-1:])
        else:
            for mode in args.modes:
                cfg = MonteCarloConfig(scenario=sc.with_ranging(mode, args.clock),
                                       estimator="distributed", seed=0, trials=args.trial + 1,
                                       prior_sigma_m=args.prior_sigma_m,
                                       prior_sigma_m_s=args.prior_sigma_m / 1000.0,
                                       clock_prior_sigma_m=args.clock_prior_sigma_m,
                                       clock_prior_sigma_m_s=args.clock_prior_sigma_m_s)
                pb = build_problem(cfg)
                truth, meas, x0 = trial_truth_and_measurements(pb, args.trial)
                base = {"clock": pb.clock, "ranging": mode, "rounds": args.rounds}
                for name, kw in (("carried", {}), ("none", {"relinearise_s": None})):
                    rows.append(_row(f"{mode} {args.clock}, {name}", pb, {**base, **kw}, truth,
                                     meas, x0, args.trial))
                    _print(rows[-1:])
    except ParameterError as exc:
        print(f"distributed_relinearisation: {exc}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    out = {"commit": commit(), "args": {k: str(v) for k, v in vars(args).items()}, "rows": rows}
    (args.out / f"{args.part}.json").write_text(json.dumps(out, indent=2), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

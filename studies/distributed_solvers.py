"""The distributed filter's design measurements on Walker 12 x 10 (one trial each).

1. Solvers and settings against the centralised EKF on the same trial (seed 0, 1 km / 1 m/s
   prior, q = 0, one orbit): RMSE over t >= 1000 s relative to the EKF's, position ANEES,
   seconds per trial.
2. GBP's belief covariances on the filter's own information (the information matrix the
   satellites hold at a few epochs) against its exact marginals: how wrong loopy GBP's
   covariances are where it matters.

Usage: python studies/distributed_solvers.py [--out results/distributed_solvers]
Writes OUT/solvers.json and prints the tables.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from dyncrb._validation import ParameterError
from dyncrb.estimation import distributed as D
from dyncrb.estimation.ekf import JointEKF
from dyncrb.estimation.message_passing import gbp_solve
from dyncrb.montecarlo import MonteCarloConfig, build_problem
from dyncrb.montecarlo.estimators import EstimatorDiverged
from dyncrb.montecarlo.problem import trial_truth_and_measurements
from dyncrb.scenario import load_scenario

VARIANTS = {
    "chebyshev (default)": {},
    "chebyshev, no relinearisation": {"relinearise_s": None},
    "chebyshev, restarted every epoch": {"cycle": 1},
    "jacobi": {"solver": "jacobi"},
    "gbp (loading 0.3)": {"solver": "gbp"},
    "chebyshev, 30 rounds": {"rounds": 30},
    "chebyshev, message loss 0.1": {"message_loss": 0.1},
}


def _window(rec, t, t0=1000.0):
    w = t >= t0
    return float(np.sqrt(rec.pos_err2[w].mean())), float(rec.nees_pos[w].mean() / rec.dof_pos)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/distributed_solvers"))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    sc = load_scenario("walker_12x10")
    cfg = MonteCarloConfig(scenario=sc, estimator="distributed", trials=1, seed=0)
    pb = build_problem(cfg)
    truth, meas, x0 = trial_truth_and_measurements(pb, 0)
    t = pb.model.t_s
    t0 = time.perf_counter()
    ekf = JointEKF(pb.model).run(x0, pb.P0, meas, truth=truth)
    ekf_rmse, ekf_anees = _window(ekf, t)
    rows = [{"variant": "centralised EKF", "rmse_window_m": ekf_rmse, "ratio_to_ekf": 1.0,
             "anees_pos": ekf_anees, "s": time.perf_counter() - t0}]
    captured = {}
    for name, kw in VARIANTS.items():
        f = D.DistributedFilter(pb.model, **kw)
        if name == "chebyshev (default)":  # keep the information at a few epochs
            solve = f._solve
            count = [0]

            def keep(st, dmask, solve=solve, count=count):
                solve(st, dmask)
                if count[0] in (100, 300, 572):
                    captured[count[0]] = (st.Y.diag.copy(), st.Y.off.copy())
                count[0] += 1
            f._solve = keep
        t0 = time.perf_counter()
        try:
            rec = f.run(x0, pb.P0, meas, truth=truth, rng=np.random.default_rng(1))
        except (EstimatorDiverged, ParameterError, np.linalg.LinAlgError) as exc:  # diverged
            rows.append({"variant": name, "diverged": str(exc),
                         "s": time.perf_counter() - t0})
            print(f"{name:34s} diverged: {exc}", flush=True)
            continue
        rmse, anees = _window(rec, t)
        rows.append({"variant": name, "rmse_window_m": rmse, "ratio_to_ekf": rmse / ekf_rmse,
                     "anees_pos": anees, "s": time.perf_counter() - t0})
        print(f"{name:34s} RMSE(t >= 1000 s) {rmse:8.3f} m = {rmse / ekf_rmse:6.3f} x EKF, "
              f"position ANEES {anees:.3f}, {rows[-1]['s']:.1f} s", flush=True)
    gbp = []
    edges = D.DirectedEdges.of(pb.model.links, pb.model.n_sats)
    for k, (diag, off) in sorted(captured.items()):
        Y = D.BlockSparse(edges, diag, off)
        n = diag.shape[0]
        exact = np.linalg.inv(Y.dense())
        ex = np.array([exact[6 * i:6 * i + 6, 6 * i:6 * i + 6] for i in range(n)])
        for rounds in (100, 1000):
            _, cov, _ = gbp_solve(Y, np.zeros((n, 6, 1)), rounds=rounds)
            r = (np.trace(cov[:, :3, :3], axis1=1, axis2=2)
                 / np.trace(ex[:, :3, :3], axis1=1, axis2=2))
            gbp.append({"epoch": k, "rounds": rounds, "ratio_min": float(r.min()),
                        "ratio_median": float(np.median(r)), "ratio_max": float(r.max()),
                        "sigma_ratio_median": float(np.sqrt(np.median(r)))})
            print(f"epoch {k}: GBP tr P_pos / exact after {rounds} rounds: min {r.min():.3g} "
                  f"median {np.median(r):.3g} max {r.max():.3g}", flush=True)
    out = {"scenario": sc.name, "seed": 0, "trial": 0, "variants": rows, "gbp_marginals": gbp}
    (args.out / "solvers.json").write_text(json.dumps(out, indent=1), encoding="utf-8")
    print(f"wrote {args.out / 'solvers.json'}")


if __name__ == "__main__":
    main()

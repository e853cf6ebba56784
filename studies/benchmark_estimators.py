"""Benchmark of the estimators: why the gtsam smoother hands gtsam linear factors, and what each
estimator costs per epoch.

Questions:
1. How much slower is a gtsam Python ``CustomFactor`` than dyncrb's vectorised linearisation
   handed to gtsam as ``JacobianFactor``s?  Both linearise the same range factors (every link
   and station range of the Walker 12 x 10 shell over ``--epochs`` epochs) at the same point;
   the CustomFactor path is gtsam's own ``NonlinearFactorGraph.linearize``, which calls Python
   once per factor.
2. Time per epoch of the decentralised EKF (Walker 12 x 10 and full Starlink), the distributed
   filter (both, q = 0 and q = 1e-6 m^2/s^3, its defaults: 10 rounds and the exchange step,
   128 replicas), the centralised EKF (Walker 12 x 10), and the gtsam batch smoother (Q = 0 and
   the space-time form).

Output: a table and ``results/benchmarks/estimators.json``.
Run: ``python studies/benchmark_estimators.py [--epochs N]`` on a quiet machine.
"""

from __future__ import annotations

# %%
import argparse
import json
import platform
import time
from pathlib import Path

import gtsam
import numpy as np
from threadpoolctl import threadpool_limits

from dyncrb.estimation.distributed import DistributedFilter
from dyncrb.estimation.ekf import JointEKF, LocalEKF
from dyncrb.estimation.factor_graph import _SpaceTimeProblem, batch_smoother_q0
from dyncrb.estimation.neighbourhood import NeighbourhoodEKF
from dyncrb.measurement import RangeModel, range_geometry
from dyncrb.montecarlo.problem import MonteCarloConfig, build_problem, trial_truth_and_measurements
from dyncrb.scenario import load_scenario


def _problem(name: str, epochs: int, q: float = 0.0):
    sc = load_scenario(name)
    sc = sc.with_time(duration_s=epochs * sc.time.step_s)
    pb = build_problem(MonteCarloConfig(scenario=sc, q_m2_s3=q, t_converged_s=0.0))
    return pb, *trial_truth_and_measurements(pb, 0)


def _custom_range_graph(s: RangeModel, meas, X: np.ndarray) -> tuple[gtsam.NonlinearFactorGraph,
                                                                    gtsam.Values]:
    """The same range factors as Python CustomFactors on Vector6 keys k n + i."""
    n = s.n_sats
    g = gtsam.NonlinearFactorGraph()
    vals = gtsam.Values()
    for k in range(s.n_times):
        for i in range(n):
            vals.insert(k * n + i, X[k, i])
    noise = gtsam.noiseModel.Isotropic.Sigma(1, s.sigma_m)

    def make(z: float):
        def err(f, v, H):
            a, b = v.atVector(f.keys()[0]), v.atVector(f.keys()[1])
            h, grad = range_geometry(a[:3], b[:3])
            if H is not None:
                u = np.zeros((1, 6))
                u[0, :3] = grad
                H[0], H[1] = u, -u
            return np.array([float(h) - z])
        return err

    kk, ll = np.nonzero(s.link_active)
    for k, li in zip(kk, ll, strict=True):
        i, j = s.links[li]
        g.add(gtsam.CustomFactor(noise, [int(k * n + i), int(k * n + j)],
                                 make(float(meas.isl_m[k, li]))))
    return g, vals


def bench_factors(epochs: int) -> dict:
    pb, truth, meas, x0 = _problem("walker_12x10", epochs, 1e-6)
    s = pb.model
    st = _SpaceTimeProblem(s, meas, x0, pb.P0, 1e-6, 1e-11)
    X = truth.copy()
    g, vals = _custom_range_graph(s, meas, X)
    n_f = g.size()
    t0 = time.perf_counter()
    g.linearize(vals)
    t_custom = time.perf_counter() - t0
    t0 = time.perf_counter()
    g_lin = gtsam.GaussianFactorGraph()
    st.range_factors(X, g_lin)  # inter-satellite ranges, then the station ranges
    n_lin = g_lin.size()
    t_vec = time.perf_counter() - t0
    t0 = time.perf_counter()
    lin, _ = st.linearise(X)  # ranges + stations + dynamics (with the STM integration) + prior
    t_all = time.perf_counter() - t0
    return {"range_factors": int(n_f), "custom_linearize_s": t_custom,
            "custom_us_per_factor": 1e6 * t_custom / n_f,
            "vectorised_range_factors": int(n_lin), "vectorised_range_s": t_vec,
            "vectorised_us_per_factor": 1e6 * t_vec / n_lin,
            "vectorised_all_factors": int(lin.size()), "vectorised_all_s": t_all}


def bench_estimators(epochs: int) -> dict:
    out = {}
    for name in ("walker_12x10", "starlink_phase1"):
        pb, truth, meas, x0 = _problem(name, epochs)
        for nb in ("naive", "reff", "consistent"):
            t0 = time.perf_counter()
            filt = (NeighbourhoodEKF(pb.model) if nb == "consistent"
                    else LocalEKF(pb.model, neighbours=nb))
            filt.run(x0, pb.P0, meas, truth=truth)
            out[f"{name}_ekf-local_{nb}_s_per_epoch"] = (time.perf_counter() - t0) / epochs
        for q in (0.0, 1e-6):
            pq, tq, mq, xq = (pb, truth, meas, x0) if q == 0 else _problem(name, epochs, q)
            t0 = time.perf_counter()
            DistributedFilter(pq.model, q_m2_s3=q).run(xq, pq.P0, mq, truth=tq,
                                                       rng=np.random.default_rng(0))
            out[f"{name}_distributed_q{q:g}_s_per_epoch"] = (time.perf_counter() - t0) / epochs
        if name == "walker_12x10":
            t0 = time.perf_counter()
            JointEKF(pb.model).run(x0, pb.P0, meas, truth=truth)
            out[f"{name}_ekf-joint_s_per_epoch"] = (time.perf_counter() - t0) / epochs
            t0 = time.perf_counter()
            batch_smoother_q0(pb.model, x0, pb.P0, meas, truth=truth)
            out[f"{name}_fg-batch-q0_s_per_epoch"] = (time.perf_counter() - t0) / epochs
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--epochs", type=int, default=30)
    args = ap.parse_args()
    with threadpool_limits(1, "blas"):
        res = {"machine": platform.processor() or platform.machine(), "epochs": args.epochs,
               "factors": bench_factors(args.epochs), "estimators": bench_estimators(args.epochs)}
    out = Path("results/benchmarks")
    out.mkdir(parents=True, exist_ok=True)
    (out / "estimators.json").write_text(json.dumps(res, indent=1), encoding="utf-8")
    f = res["factors"]
    print(f"gtsam CustomFactor linearize: {f['range_factors']} range factors in "
          f"{f['custom_linearize_s']:.3f} s ({f['custom_us_per_factor']:.1f} us/factor)")
    print(f"vectorised linearisation + JacobianFactors: {f['vectorised_range_factors']} range "
          f"factors in {f['vectorised_range_s']:.3f} s ({f['vectorised_us_per_factor']:.1f} "
          f"us/factor); all {f['vectorised_all_factors']} factors incl. dynamics in "
          f"{f['vectorised_all_s']:.3f} s")
    for k, v in res["estimators"].items():
        print(f"{k:45s} {1e3 * v:9.1f} ms")


if __name__ == "__main__":
    main()

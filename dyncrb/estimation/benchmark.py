"""Time and memory of the gtsam batch smoother on a whole constellation over a window."""

from __future__ import annotations

import multiprocessing
import resource
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from dyncrb.scenario import Scenario


def _peak_rss_mib() -> float:
    """This process's peak resident memory [MiB].

    Linux: ``VmHWM`` of ``/proc/self/status``, which starts afresh at ``exec``.  (``ru_maxrss``
    does not: a process spawned from a large parent reports the parent's size, measured as
    1974 MiB against 241 MiB from a small one.)  Elsewhere ``ru_maxrss``.
    """
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _window_run(scenario: Scenario, n_epochs: int, q_m2_s3: float) -> dict[str, Any]:
    from dyncrb.estimation.factor_graph import batch_smoother_q0, batch_smoother_spacetime
    from dyncrb.montecarlo.problem import (
        MonteCarloConfig,
        build_problem,
        trial_truth_and_measurements,
    )

    sc = scenario.with_time(duration_s=n_epochs * scenario.time.step_s)
    cfg = MonteCarloConfig(scenario=sc, estimator="fg-batch", trials=1, q_m2_s3=q_m2_s3,
                           t_converged_s=0.0)
    pb = build_problem(cfg)
    truth, meas, x0 = trial_truth_and_measurements(pb, 0)
    rss0 = _peak_rss_mib()
    t0 = time.perf_counter()
    if q_m2_s3 == 0.0:
        rec = batch_smoother_q0(pb.model, x0, pb.P0, meas, truth=None, covariance=False)
    else:
        rec = batch_smoother_spacetime(pb.model, x0, pb.P0, meas, q_m2_s3=q_m2_s3,
                                       truth=None, covariance=False)
    wall = time.perf_counter() - t0
    err = rec.x - truth
    return {
        "n_sats": int(truth.shape[1]), "n_epochs": int(truth.shape[0]),
        "q_m2_s3": q_m2_s3, "wall_s": wall, "s_per_epoch": wall / truth.shape[0],
        "rmse_m": float(np.sqrt(np.mean(np.sum(err[..., :3] ** 2, axis=-1)))),
        "peak_rss_mib": _peak_rss_mib(),
        "rss_before_mib": rss0,
        "note": "one trial, estimates only (no covariances); peak RSS of a fresh process",
    }


def smoother_window_benchmark(scenario: Scenario, *, n_epochs: int = 30,
                              q_m2_s3: float = 0.0) -> dict[str, Any]:
    """One fg-batch trial over the first ``n_epochs`` epochs, in a fresh process (so that its
    peak resident memory is the smoother's): wall time, time per epoch, peak RSS, RMSE."""
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as pool:
        return pool.submit(_window_run, scenario, n_epochs, q_m2_s3).result()


__all__ = ["smoother_window_benchmark"]

"""Slow statistical checks: Monte Carlo RMSE against the bounds, and ANEES, with tolerances
derived from the number of trials.

A fast 36-satellite Walker shell at 2000 km over 10 minutes (30 epochs).  The prior is 100 m /
0.1 m/s, small enough that the estimators work in their linear regime, where an efficient
estimator's RMSE equals the bound and its ANEES is 1 up to Monte Carlo error:

* efficiency: the window ratio must not be below 1 by more than 4 of its standard errors (a
  bound an estimator beats is a bug), nor above 1 by more than 4 standard errors plus 5 %
  (linearisation and the EKF's Jacobians at the estimate);
* ANEES over the window: inside the 99.9 % chi-square interval of one epoch's ANEES (N dof
  degrees of freedom); the window mean of correlated epochs varies less than one epoch's.
"""

from __future__ import annotations

import pytest

from dyncrb.montecarlo import MonteCarloConfig, chi2_interval, run_montecarlo

TRIALS = 60


@pytest.mark.slow
@pytest.mark.parametrize(("estimator", "neighbours", "q"), [
    ("ekf-joint", "consistent", 0.0),
    ("ekf-joint", "consistent", 1e-6),
    ("fg-batch", "consistent", 0.0),
    ("fg-batch", "consistent", 1e-6),
    ("ekf-local", "truth", 0.0),
    ("ekf-local", "truth", 1e-6),
])
def test_estimator_is_efficient_and_consistent(load_variant, tmp_path, estimator, neighbours,
                                               q, small_shell):
    cfg = MonteCarloConfig(scenario=load_variant(*small_shell(600.0)), estimator=estimator,
                           trials=TRIALS,
                           seed=99, q_m2_s3=q, prior_sigma_m=100.0, prior_sigma_m_s=0.1,
                           neighbours=neighbours, t_converged_s=200.0)
    s = run_montecarlo(cfg, tmp_path, workers=2, progress=False, figures=False)
    e = s["efficiency"][s["matching_bound"]]
    r, se = e["window_ratio"], e["window_ratio_se"]
    assert r > 1.0 - 4.0 * se, f"RMSE below its bound: {r:.4f} +- {se:.4f}"
    assert r < 1.05 + 4.0 * se, f"inefficient: {r:.4f} +- {se:.4f}"
    # (the harness's own flag tests the same at the 1 % level, where a fixed seed may fall in
    # the tail; 4 standard errors is the 6e-5 level)
    for key, dof in (("anees", s["anees"]["dof"]), ("anees_pos", s["anees_pos"]["dof"])):
        lo, hi = chi2_interval(TRIALS * dof, 0.999)
        assert lo < s[key]["window_mean"] < hi, (key, s[key]["window_mean"], lo, hi)

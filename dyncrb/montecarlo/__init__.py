"""Monte Carlo harness: simulated trials of the estimators, held against the bounds."""

from dyncrb.montecarlo.bounds import compute_bounds, matching_bound
from dyncrb.montecarlo.harness import bound_names, run_montecarlo, trial_path
from dyncrb.montecarlo.metrics import chi2_interval, summarise
from dyncrb.montecarlo.problem import (
    ESTIMATORS,
    NEIGHBOURS,
    MonteCarloConfig,
    Problem,
    build_problem,
    run_trial,
)

__all__ = [
    "ESTIMATORS",
    "NEIGHBOURS",
    "MonteCarloConfig",
    "Problem",
    "bound_names",
    "build_problem",
    "chi2_interval",
    "compute_bounds",
    "matching_bound",
    "run_montecarlo",
    "run_trial",
    "summarise",
    "trial_path",
]

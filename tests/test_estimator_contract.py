"""The contract every registered estimator keeps (parametrised over the registry itself).

A tiny case: the small test shell (36 satellites, 20 s steps) over 200 s (11 epochs).
"""

from __future__ import annotations

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from dyncrb._validation import ParameterError
from dyncrb.montecarlo import MonteCarloConfig, bound_names, compute_bounds, matching_bound
from dyncrb.montecarlo.estimators import OPTIONAL_TRIAL_ARRAYS, REGISTRY, TRIAL_ARRAYS
from dyncrb.montecarlo.problem import (
    ESTIMATORS,
    NEIGHBOURS,
    build_problem,
    run_estimator,
    run_trial,
    trial_truth_and_measurements,
)
from dyncrb.scenario import load_scenario

BOUND_NAMES = ("per_satellite", "joint", "joint_smoothed")
CASES = [(name, nb, q) for name, entry in REGISTRY.items()
         for nb in (NEIGHBOURS if "neighbours" in entry.options else ("consistent",))
         for q in (0.0, 1e-6)]
_PROBLEMS: dict = {}


def _record(pb, trial, **kw):
    # one BLAS thread, as run_trial: the numbers do not depend on the thread count then
    with threadpool_limits(limits=1, user_api="blas"):
        return run_estimator(pb, trial, **kw)


@pytest.fixture(scope="module")
def scenario(tmp_path_factory, scenario_text, small_shell):
    path = tmp_path_factory.mktemp("contract") / "scenario.toml"
    path.write_text(scenario_text(*small_shell(200.0)), encoding="utf-8")
    return load_scenario(path)


@pytest.fixture(params=CASES, ids=[f"{e}-{nb}-q{q:g}" for e, nb, q in CASES])
def case(request, scenario):
    name, nb, q = request.param
    cfg = MonteCarloConfig(scenario=scenario, estimator=name, neighbours=nb, q_m2_s3=q,
                           trials=3, seed=5, t_converged_s=100.0)
    key = cfg.fingerprint()
    if key not in _PROBLEMS:
        _PROBLEMS[key] = build_problem(cfg)
    pb = _PROBLEMS[key]
    try:
        rec = _record(pb, 1)
    except ParameterError as exc:  # an estimator may refuse a setting (fg-incremental: q = 0)
        pytest.skip(f"{name} refuses q = {q:g}: {exc}")
    return cfg, pb, rec


def test_registry_names_are_the_estimators_tuple_and_the_cli_choices():
    import argparse

    from dyncrb.cli import _add_montecarlo_options

    assert tuple(REGISTRY) == ESTIMATORS
    parser = argparse.ArgumentParser()
    _add_montecarlo_options(parser)
    act = next(a for a in parser._actions if a.dest == "estimator")
    assert tuple(act.choices) == tuple(REGISTRY)
    for name, entry in REGISTRY.items():
        assert entry.name == name
        assert entry.help
        assert "\n" not in entry.help
        assert f"{name}: {entry.help}" in act.help


def test_record_shapes(case):
    cfg, pb, rec = case
    n_t, n = pb.model.n_times, pb.model.n_sats
    assert rec.x.shape == (n_t, n, 6)
    assert rec.pos_err2.shape == rec.trace_pos.shape == (n_t, n)
    assert rec.nees.shape == rec.nees_pos.shape == (n_t,)
    assert (rec.dof, rec.dof_pos) == (6 * n, 3 * n)
    assert rec.cov is None
    for a in (rec.x, rec.pos_err2, rec.trace_pos, rec.nees, rec.nees_pos):
        assert np.all(np.isfinite(a))
    assert np.all(rec.trace_pos > 0)
    assert np.all(rec.nees > 0)
    assert np.all(rec.nees_pos > 0)
    res = run_trial(cfg, 1, pb)
    assert set(res) == {"trial", *TRIAL_ARRAYS, *OPTIONAL_TRIAL_ARRAYS, "dof", "dof_pos",
                        "wall_s"}
    assert res["pos_err2"].dtype == res["trace_pos"].dtype == np.float32
    np.testing.assert_array_equal(res["pos_err2"], rec.pos_err2.astype(np.float32))
    np.testing.assert_array_equal(res["nees"], rec.nees)


def test_same_seed_and_trial_give_bit_identical_records(case):
    cfg, pb, rec = case
    a, b = run_trial(cfg, 2, pb), run_trial(cfg, 2, build_problem(cfg))
    for k in (*TRIAL_ARRAYS, "dof", "dof_pos"):
        assert np.asarray(a[k]).tobytes() == np.asarray(b[k]).tobytes(), k
    assert not np.array_equal(a["pos_err2"], rec.pos_err2.astype(np.float32))  # trial 1 differs


def test_nees_is_that_of_the_recorded_error_and_covariance(case):
    _cfg, pb, rec = case
    kept = _record(pb, 1, keep_covariance=True)
    for k in ("x", *TRIAL_ARRAYS):  # keeping the covariance changes no number
        assert getattr(kept, k).tobytes() == getattr(rec, k).tobytes(), k
    truth = trial_truth_and_measurements(pb, 1)[0]
    n = pb.model.n_sats
    assert kept.cov is not None
    assert kept.cov.shape == (pb.model.n_times, 6 * n, 6 * n)
    pos = (6 * np.arange(n)[:, None] + np.arange(3)).ravel()
    for k in range(pb.model.n_times):
        e = (kept.x[k] - truth[k]).ravel()
        P = kept.cov[k]
        # equal to rounding: the NEES solves with P, the estimators with their own factors, and
        # the space-time smoother keeps inv(information) (condition ~1e10: 1e-6 relative)
        # symmetric to rounding (the space-time smoother's is the inverse of an information
        # matrix of condition ~1e10, symmetric to ~1e-6 of its largest entry)
        np.testing.assert_allclose(P, P.T, rtol=0, atol=1e-5 * np.abs(P).max())
        np.testing.assert_allclose(kept.pos_err2[k], np.sum(e.reshape(n, 6)[:, :3] ** 2, -1),
                                   rtol=1e-12)
        np.testing.assert_allclose(kept.trace_pos[k],
                                   np.diagonal(P)[pos].reshape(n, 3).sum(-1), rtol=1e-6)
        np.testing.assert_allclose(kept.nees[k], e @ np.linalg.solve(P, e), rtol=1e-5)
        ep = e[pos]
        np.testing.assert_allclose(kept.nees_pos[k], ep @ np.linalg.solve(P[np.ix_(pos, pos)],
                                                                          ep), rtol=1e-5)
        # the largest satellite's own position NEES
        own = [ep[3 * i:3 * i + 3] @ np.linalg.solve(P[np.ix_(pos[3 * i:3 * i + 3],
                                                               pos[3 * i:3 * i + 3])],
                                                      ep[3 * i:3 * i + 3]) for i in range(n)]
        np.testing.assert_allclose(kept.nees_pos_max[k], max(own), rtol=1e-5)


def test_matching_bound_exists_and_has_the_records_shape(case):
    cfg, pb, rec = case
    entry = REGISTRY[cfg.estimator]
    m = matching_bound(cfg.estimator, cfg.neighbours)
    assert m == entry.matching_bound(cfg.neighbours) in BOUND_NAMES
    names = bound_names(cfg)
    assert names[0] == m
    assert len(set(names)) == len(names)
    assert set(names) <= set(BOUND_NAMES)
    b = compute_bounds(pb, (m,))
    assert b[m].shape == rec.trace_pos.shape
    assert np.all(np.isfinite(b[m]))
    assert np.all(b[m] > 0)


def test_built_in_matching_bounds_are_unchanged():
    expected = {("ekf-local", "truth"): "per_satellite", ("fg-batch", "truth"): "joint_smoothed"}
    for name in ("ekf-local", "ekf-joint", "fg-batch", "fg-incremental"):
        for nb in NEIGHBOURS:
            default = "joint_smoothed" if name == "fg-batch" else "joint"
            assert matching_bound(name, nb) == expected.get((name, nb), default)


@pytest.mark.parametrize("name", list(REGISTRY))
def test_every_estimator_reports_its_communication(name, scenario):
    # the variants table (docs/estimators.md) reads estimator_costs of every summary
    entry = REGISTRY[name]
    assert entry.costs is not None
    for nb in (NEIGHBOURS if "neighbours" in entry.options else ("consistent",)):
        costs = entry.costs(MonteCarloConfig(scenario=scenario, estimator=name, neighbours=nb,
                                             trials=1, t_converged_s=100.0))
        b = costs["bytes_per_link_epoch"]
        assert b is None or b["total"] >= 0
        if name == "ekf-local":
            # naive: the estimate (6 numbers) each way; reff: and its position covariance;
            # consistent: estimate and covariance (6 + 21) each way every 10 epochs
            expected = {"naive": 96, "reff": 192, "consistent": 2 * 27 * 8 / 10, "truth": 0}
            assert b["total"] == pytest.approx(expected[nb])


CLOCK_CASES = [(name, nb) for name, entry in REGISTRY.items() if entry.clocks
               for nb in (entry.clock_neighbours or ("consistent",))]


@pytest.mark.parametrize(("name", "nb"), CLOCK_CASES, ids=[f"{e}-{nb}" for e, nb in CLOCK_CASES])
def test_clocked_estimators_record_orbit_states_reproducibly(scenario, name, nb):
    # with clock states (one-way ranging, a quartz clock) every estimator that takes them
    # records the orbit states only, the same for the same seed
    sc = scenario.with_ranging("one_way", "tcxo")
    cfg = MonteCarloConfig(scenario=sc, estimator=name, neighbours=nb, trials=2, seed=5,
                           t_converged_s=100.0, prior_sigma_m=100.0, prior_sigma_m_s=0.1,
                           clock_prior_sigma_m=300.0, clock_prior_sigma_m_s=0.1)
    pb = build_problem(cfg)
    a, b = _record(pb, 1), _record(pb, 1)
    n_t, n = pb.model.n_times, pb.model.n_sats
    assert a.x.shape == (n_t, n, 6)
    assert a.trace_pos.shape == (n_t, n)
    assert np.isfinite(a.x).all()
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.nees_pos, b.nees_pos)


def test_estimators_without_clock_states_refuse_them_in_one_line(scenario):
    sc = scenario.with_ranging("one_way", "tcxo")
    for name, entry in REGISTRY.items():
        if not entry.clocks:
            with pytest.raises(ParameterError, match=f"estimator = '{name}' does not take "
                               "clock states"):
                MonteCarloConfig(scenario=sc, estimator=name, trials=2)

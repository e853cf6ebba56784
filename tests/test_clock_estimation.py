"""Ranges with clock states (dyncrb.measurement.clock), the centralised EKF with clocks and the
Monte Carlo harness in a clocked ranging mode."""

from __future__ import annotations

import numpy as np
import pytest

from dyncrb._validation import ParameterError
from dyncrb.clocks import clock_preset
from dyncrb.measurement.clock import ClockMeasurements, ClockRangeModel


@pytest.fixture(scope="module")
def case(tmp_path_factory, scenario_text, small_shell):
    """The small test shell over 10 minutes, its range model and nominal trajectory."""
    from dyncrb.measurement.model import RangeModel
    from dyncrb.propagation.initial import initial_states
    from dyncrb.propagation.j2 import propagate_numerical
    from dyncrb.scenario import load_scenario

    path = tmp_path_factory.mktemp("clock_est") / "scenario.toml"
    path.write_text(scenario_text(*small_shell(600.0)), encoding="utf-8")
    sc = load_scenario(path)
    r0, v0 = initial_states(sc.constellation, sc.propagation.init)
    traj = propagate_numerical(r0, v0, sc.t_s, rtol=sc.propagation.rtol, with_stm=True)
    return sc, RangeModel.from_scenario(sc, traj), traj


def _states(traj, clock_m):
    n_t, n = traj.r_m.shape[:2]
    x = np.zeros((n_t, n, 8))
    x[..., :3], x[..., 3:6], x[..., 6] = traj.r_m, traj.v_m_s, clock_m
    return x


@pytest.mark.parametrize("mode", ["two_way", "one_way", "dual_one_way", "one_way_alternating"])
def test_rows_are_the_derivatives_of_the_predicted_measurements(case, mode):
    _sc, model, traj = case
    rng = np.random.default_rng(3)
    x = _states(traj, rng.normal(0.0, 50.0, traj.r_m.shape[:2]))[3]
    x[:, 7] = rng.normal(0.0, 1.0, x.shape[0])
    cm = ClockRangeModel(model, mode)
    rows = cm.rows(3, x)
    H = rows.H.toarray()
    eps = 1e-2  # [m]; ranges of thousands of km are linear to 1e-9 m over it
    for col in rng.choice(x.size, 40, replace=False):
        xp, xm = x.copy(), x.copy()
        xp.flat[col] += eps
        xm.flat[col] -= eps
        fd = (cm.rows(3, xp).h_m - cm.rows(3, xm).h_m) / (2 * eps)
        np.testing.assert_allclose(H[:, col], fd, atol=1e-6)
    assert rows.h_m.size == cm.n_families * (model.epoch(3)[0].size + model.epoch(3)[1].size)


def test_simulated_measurements_by_mode(case):
    _sc, model, traj = case
    n_t, n = traj.r_m.shape[:2]
    clock = np.random.default_rng(5).normal(0.0, 100.0, (n_t, n))
    gens = [np.random.default_rng(s) for s in (1, 2)]
    ref = model.simulate(traj.r_m, rng_isl=gens[0], rng_gs=gens[1])
    # two-way: clock free and the same draws as the synchronised ranges of the same streams
    two = ClockRangeModel(model, "two_way").simulate(
        traj.r_m, clock, rng_isl=np.random.default_rng(1), rng_gs=np.random.default_rng(2))
    np.testing.assert_array_equal(two.isl_m[0], ref.isl_m)
    np.testing.assert_array_equal(two.gs_m[0], ref.gs_m)
    # one-way: the clean range plus c dt_rx - c dt_tx; station uplinks plus the satellite's clock
    one = ClockRangeModel(model, "one_way").true_measurements(traj.r_m, clock)
    clean = model.true_ranges(traj.r_m)
    i, j = model.links[:, 0], model.links[:, 1]
    np.testing.assert_allclose(one.isl_m[0], clean.isl_m + clock[:, j] - clock[:, i])
    np.testing.assert_allclose(one.gs_m[0], clean.gs_m + clock[model.gs_t, model.gs_sat])
    # alternating one-way: links[:, 0] transmits at even epochs, links[:, 1] at odd ones
    alt = ClockRangeModel(model, "one_way_alternating").true_measurements(traj.r_m, clock)
    np.testing.assert_allclose(alt.isl_m[0, 0::2], one.isl_m[0, 0::2])
    np.testing.assert_allclose(alt.isl_m[0, 1::2], (clean.isl_m + clock[:, i] - clock[:, j])[1::2])
    np.testing.assert_allclose(alt.gs_m[0], one.gs_m[0])  # stations always transmit
    # dual one-way: the mean of the directions is the range, the half difference the clocks
    dual = ClockRangeModel(model, "dual_one_way").true_measurements(traj.r_m, clock)
    np.testing.assert_allclose(dual.isl_m.mean(axis=0), clean.isl_m)
    np.testing.assert_allclose(0.5 * (dual.isl_m[0] - dual.isl_m[1]),
                               clock[:, j] - clock[:, i], atol=1e-6)
    # and its noise has variance 2 sigma^2 per direction
    noisy = ClockRangeModel(model, "dual_one_way").simulate(
        traj.r_m, clock, rng_isl=np.random.default_rng(8), rng_gs=np.random.default_rng(9))
    e = (noisy.isl_m - dual.isl_m)[:, model.link_active]
    assert abs(e.std() / (np.sqrt(2.0) * model.sigma_m) - 1.0) < 0.05


def test_two_way_clock_ekf_is_the_joint_ekf(case):
    # clock-free rows: the clocks never couple to the orbits, so the orbit estimates and
    # covariances are the 6-state filter's (to rounding)
    from dyncrb.estimation.ekf import ClockJointEKF, JointEKF

    _sc, model, traj = case
    n = model.n_sats
    rng = np.random.default_rng(11)
    truth = _states(traj, 0.0)
    meas = model.simulate(traj.r_m, rng_isl=np.random.default_rng(1),
                          rng_gs=np.random.default_rng(2))
    cmeas = ClockRangeModel(model, "two_way").simulate(
        traj.r_m, np.zeros(traj.r_m.shape[:2]), rng_isl=np.random.default_rng(1),
        rng_gs=np.random.default_rng(2))
    P0 = np.diag([100.0**2] * 3 + [0.1**2] * 3)
    x0 = truth[0, :, :6] + rng.standard_normal((n, 6)) @ np.linalg.cholesky(P0).T
    ref = JointEKF(model).run(x0, P0, meas, truth=truth[..., :6])
    P8 = np.zeros((8, 8))
    P8[:6, :6], P8[6, 6], P8[7, 7] = P0, 300.0**2, 1.0
    x8 = np.concatenate([x0, np.zeros((n, 2))], axis=1)
    got = ClockJointEKF(model, clock_preset("tcxo"), "two_way").run(x8, P8, cmeas,
                                                                    truth=truth)
    np.testing.assert_allclose(got.x, ref.x, rtol=0, atol=1e-6)
    np.testing.assert_allclose(got.trace_pos, ref.trace_pos, rtol=1e-8)
    np.testing.assert_allclose(got.nees_pos, ref.nees_pos, rtol=1e-6)


def test_clock_ekf_checks_its_inputs(case):
    from dyncrb.estimation.ekf import ClockJointEKF

    _sc, model, traj = case
    ekf = ClockJointEKF(model, clock_preset("tcxo"), "one_way")
    meas = model.simulate(traj.r_m, rng_isl=np.random.default_rng(1),
                          rng_gs=np.random.default_rng(2))
    with pytest.raises(ParameterError, match=r"x0 has shape"):
        ekf.run(np.zeros((model.n_sats, 6)), np.eye(8), meas)
    with pytest.raises(ParameterError, match=r"ClockMeasurements"):
        ekf.run(np.zeros((model.n_sats, 8)), np.eye(8), meas)
    with pytest.raises(ParameterError, match=r"ranging = 'three_way'"):
        ClockRangeModel(model, "three_way")


def test_scenario_ranging_and_montecarlo_config(case):
    from dyncrb.montecarlo.problem import MonteCarloConfig

    sc = case[0]
    assert sc.measurement.ranging == "synchronised"
    one = sc.with_ranging("one_way", "ocxo")
    assert (one.measurement.ranging, one.measurement.clock) == ("one_way", "ocxo")
    assert one.to_dict()["measurement"]["ranging"] == "one_way"
    assert "ranging" not in sc.with_ranging("synchronised").to_dict()["measurement"]
    with pytest.raises(ParameterError, match=r"clock = 'sundial'"):
        sc.with_ranging("one_way", "sundial")
    with pytest.raises(ParameterError, match=r"does not take clock states"):
        MonteCarloConfig(scenario=one, estimator="fg-batch", t_converged_s=300.0)
    # clock settings enter the fingerprint only with clocks
    kw = {"estimator": "ekf-joint", "t_converged_s": 300.0}
    base = MonteCarloConfig(scenario=sc, **kw)
    assert base.fingerprint() == MonteCarloConfig(scenario=sc, clock_prior_sigma_m=1.0,
                                                  **kw).fingerprint()
    c1 = MonteCarloConfig(scenario=one, **kw)
    assert c1.fingerprint() != MonteCarloConfig(scenario=one, clock_prior_sigma_m=1.0,
                                                **kw).fingerprint()
    assert c1.fingerprint() != base.fingerprint()


def test_scenario_file_ranging_keys(load_variant):
    sc = load_variant(('rcrb_convention = "total"',
                       'rcrb_convention = "total"\nranging = "dual_one_way"\nclock = "rubidium"'))
    assert (sc.measurement.ranging, sc.measurement.clock) == ("dual_one_way", "rubidium")
    with pytest.raises(ParameterError, match=r"\[measurement\]\.ranging = 'both'"):
        load_variant(('rcrb_convention = "total"', 'rcrb_convention = "total"\nranging = "both"'))


def test_montecarlo_one_way_ekf_is_consistent_with_its_bound(case, tmp_path):
    # a short clocked run of the harness: the EKF with clock states against the joint PCRB
    # with clock states (both computed here), position NEES near its dof
    from dyncrb.montecarlo import MonteCarloConfig, run_montecarlo

    sc = case[0].with_ranging("one_way", "tcxo")
    cfg = MonteCarloConfig(scenario=sc, estimator="ekf-joint", trials=4, prior_sigma_m=100.0,
                           prior_sigma_m_s=0.1, clock_prior_sigma_m=300.0,
                           clock_prior_sigma_m_s=0.1, t_converged_s=300.0)
    s = run_montecarlo(cfg, tmp_path / "mc", workers=1, progress=False, figures=False,
                       bound_cache=None)
    assert s["matching_bound"] == "joint"
    assert 0.8 < s["efficiency"]["joint"]["window_ratio"] < 1.25
    assert 0.7 < s["anees_pos"]["window_mean"] < 1.3


def test_clock_local_ekf_two_way_is_the_local_ekf(case):
    # clock-free rows: the orbit part is LocalEKF's, for each neighbour mode
    from dyncrb.estimation.ekf import ClockLocalEKF, LocalEKF

    _sc, model, traj = case
    n = model.n_sats
    truth = _states(traj, 0.0)
    meas = model.simulate(traj.r_m, rng_isl=np.random.default_rng(1),
                          rng_gs=np.random.default_rng(2))
    cmeas = ClockRangeModel(model, "two_way").simulate(
        traj.r_m, np.zeros(traj.r_m.shape[:2]), rng_isl=np.random.default_rng(1),
        rng_gs=np.random.default_rng(2))
    P0 = np.diag([100.0**2] * 3 + [0.1**2] * 3)
    x0 = truth[0, :, :6] + np.random.default_rng(4).standard_normal((n, 6)) @ np.linalg.cholesky(
        P0).T
    P8 = np.zeros((8, 8))
    P8[:6, :6], P8[6, 6], P8[7, 7] = P0, 300.0**2, 1.0
    x8 = np.concatenate([x0, np.zeros((n, 2))], axis=1)
    for mode in ("naive", "reff", "truth"):
        ref = LocalEKF(model, neighbours=mode).run(x0, P0, meas, truth=truth[..., :6])
        got = ClockLocalEKF(model, clock_preset("tcxo"), "two_way", neighbours=mode).run(
            x8, P8, cmeas, truth=truth)
        np.testing.assert_allclose(got.x, ref.x, rtol=0, atol=1e-6)
        np.testing.assert_allclose(got.trace_pos, ref.trace_pos, rtol=1e-8)
    # the consistent neighbourhood filter: clock states carried, fusion on the orbit block
    from dyncrb.estimation.neighbourhood import NeighbourhoodEKF

    ref = NeighbourhoodEKF(model, window_epochs=5).run(x0, P0, meas, truth=truth[..., :6])
    got = NeighbourhoodEKF(model, window_epochs=5, clock=clock_preset("tcxo"),
                           ranging="two_way").run(x8, P8, cmeas, truth=truth)
    np.testing.assert_allclose(got.x, ref.x, rtol=0, atol=1e-6)
    np.testing.assert_allclose(got.trace_pos, ref.trace_pos, rtol=1e-8)
    with pytest.raises(ParameterError, match="clock and ranging go together"):
        NeighbourhoodEKF(model, clock=clock_preset("tcxo"))


def test_montecarlo_one_way_local_ekf_with_true_neighbours(case, tmp_path):
    # the decentralised EKF with the neighbours' true positions and clocks against the
    # per-satellite PCRB with clocks (its own model)
    from dyncrb.montecarlo import MonteCarloConfig, run_montecarlo

    sc = case[0].with_ranging("one_way", "tcxo")
    kw = {"scenario": sc, "estimator": "ekf-local", "trials": 4, "prior_sigma_m": 100.0,
          "prior_sigma_m_s": 0.1, "clock_prior_sigma_m": 300.0, "clock_prior_sigma_m_s": 0.1,
          "t_converged_s": 300.0}
    cfg = MonteCarloConfig(neighbours="truth", **kw)
    s = run_montecarlo(cfg, tmp_path / "mc", workers=1, progress=False, figures=False,
                       bound_cache=None)
    assert s["matching_bound"] == "per_satellite"
    assert 0.8 < s["efficiency"]["per_satellite"]["window_ratio"] < 1.25
    assert 0.7 < s["anees_pos"]["window_mean"] < 1.3


def test_montecarlo_one_way_consistent_filter_with_clocks(case, tmp_path):
    # the consistent neighbourhood filter with clock states: conservative (covariance
    # intersection) and never better than the joint PCRB with clocks
    from dyncrb.montecarlo import MonteCarloConfig, run_montecarlo

    sc = case[0].with_ranging("one_way", "tcxo")
    cfg = MonteCarloConfig(scenario=sc, estimator="ekf-local", neighbours="consistent",
                           trials=4, prior_sigma_m=100.0, prior_sigma_m_s=0.1,
                           clock_prior_sigma_m=300.0, clock_prior_sigma_m_s=0.1,
                           t_converged_s=300.0)
    s = run_montecarlo(cfg, tmp_path / "mc", workers=1, progress=False, figures=False,
                       bound_cache=None)
    assert s["matching_bound"] == "joint"
    assert s["efficiency"]["joint"]["window_ratio"] > 0.95
    assert s["anees_pos"]["window_mean"] < 1.2


def _linear_clock_truth(traj, rng):
    # the nominal orbits and clocks on their mean (bias + drift x t): a truth the filters'
    # deterministic predictions follow exactly
    x = _states(traj, 0.0)
    b0, d0 = rng.normal(0.0, 300.0, x.shape[1]), rng.normal(0.0, 0.1, x.shape[1])
    t = traj.t_s - traj.t_s[0]
    x[..., 6] = b0[None] + t[:, None] * d0[None]
    x[..., 7] = d0[None]
    return x


def test_relinearised_clock_ekf_is_the_ekf_along_the_truth_and_corrects_a_far_start(case):
    # noise-free one-way ranges: started at the truth, the EKF stays on it, so relinearising
    # along its estimate propagated back (orbits by the reversed flow, clocks by their mean)
    # must give the same estimate and covariance (measured: 1e-4 of its sigma, the
    # integrators); started 1 km / 1 ms off, the relinearised filter (one Gauss-Newton step
    # of the batch problem at 150 and 300 s) ends nearer the truth (measured: 6 % in mean
    # square; after 10 minutes most of the error is the prior's, not linearisation)
    from dyncrb.clocks import clock_preset
    from dyncrb.estimation.ekf import ClockJointEKF

    _sc, model, traj = case
    rng = np.random.default_rng(5)
    truth = _linear_clock_truth(traj, rng)
    cm = ClockRangeModel(model, "one_way")
    meas = cm.true_measurements(traj.r_m, truth[..., 6])
    P0 = np.diag([1000.0**2] * 3 + [1.0] * 3 + [3e5**2, 10.0**2])
    clock = clock_preset("rubidium")
    plain = ClockJointEKF(model, clock, "one_way").run(truth[0], P0, meas, truth=truth)
    f = ClockJointEKF(model, clock, "one_way", relinearise_s=150.0)
    relin = f.run(truth[0], P0, meas, truth=truth)
    assert f.n_relinearised == 2  # 150 s and 300 s in a 600 s span (the next, 600 s, is its end)
    # equal up to the integrators' differences: far below the filter's own sigma
    d = np.linalg.norm(relin.x[..., :3] - plain.x[..., :3], axis=-1)
    sig = np.sqrt(plain.trace_pos)
    assert (d / sig).max() < 1e-4
    np.testing.assert_allclose(relin.trace_pos, plain.trace_pos, rtol=1e-6)
    x0 = truth[0] + rng.standard_normal(truth[0].shape) * np.sqrt(np.diag(P0))
    far = ClockJointEKF(model, clock, "one_way").run(x0, P0, meas, truth=truth)
    fixed = ClockJointEKF(model, clock, "one_way", relinearise_s=150.0).run(x0, P0, meas,
                                                                             truth=truth)
    assert fixed.pos_err2[-1].mean() < far.pos_err2[-1].mean()


def test_later_options_enter_the_fingerprint_only_where_read_and_set(case, tmp_path, capsys):
    # process_noise (distributed) and relinearise_s (ekf-joint) were added after runs were
    # made: at their defaults they leave every fingerprint as it was; set, they change the
    # fingerprint of the estimator that reads them only
    from dyncrb.cli import main
    from dyncrb.montecarlo.problem import MonteCarloConfig

    sc = case[0]
    kw = {"scenario": sc, "t_converged_s": 300.0}
    for est, field, value in (("ekf-joint", "relinearise_s", 250.0),
                              ("distributed", "process_noise", "factors"),
                              ("distributed", "relinearise_ratio", 2.0**0.5)):
        base = MonteCarloConfig(estimator=est, **kw)
        assert field not in base.describe()
        assert MonteCarloConfig(estimator=est, **{field: value}, **kw).describe()[field] == value
        assert MonteCarloConfig(estimator=est, **{field: value}, **kw).fingerprint() \
            != base.fingerprint()
        other = "fg-batch"
        assert MonteCarloConfig(estimator=other, **{field: value}, **kw).fingerprint() \
            == MonteCarloConfig(estimator=other, **kw).fingerprint()
    with pytest.raises(ParameterError, match=r"process_noise = 'exact' is not one of"):
        MonteCarloConfig(estimator="distributed", process_noise="exact", **kw)
    with pytest.raises(ParameterError, match=r"relinearise_s = -1"):
        MonteCarloConfig(estimator="ekf-joint", relinearise_s=-1.0, **kw)
    assert main(["montecarlo", "--estimator", "ekf-joint", "--trials", "1", "--out",
                 str(tmp_path / "mc"), "--relinearise-s", "0", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "relinearise_s = 0" in err[0]


def _clock_case(case, prior_m=100.0, clock_m=300.0, seed=4):
    """Truth with clocks on their mean, 8-state prior and initial estimates of one draw."""
    _sc, model, traj = case
    n = model.n_sats
    rng = np.random.default_rng(seed)
    truth = _linear_clock_truth(traj, rng)
    P8 = np.diag([prior_m**2] * 3 + [(prior_m / 1000.0) ** 2] * 3 + [clock_m**2, 0.1**2])
    x8 = truth[0] + rng.standard_normal((n, 8)) * np.sqrt(np.diag(P8))
    return model, traj, truth, P8, x8


def _filter_epochs(f, st, model, meas, k):
    """The distributed filter's epochs 0 ... k - 1 on its state ``st`` (as its run does,
    without the exchange step)."""
    for m in range(k):
        if m:
            f._predict(st, float(model.t_s[m] - model.t_s[m - 1]), m)
        f._update(st, m, meas)
        f._solve(st, f.edges.active(model.link_active[m]))


def test_distributed_two_way_with_clocks_is_the_filter_without(case):
    # clock-free rows: the clocks never couple to the orbits, so the distributed filter's
    # orbit estimates and replica covariances are those of the 6-state filter (the same
    # draws), through the relinearisations of the offsets too
    from dyncrb.estimation.distributed import DistributedFilter

    model, traj, truth, P8, x8 = _clock_case(case, prior_m=1000.0)
    meas = model.simulate(traj.r_m, rng_isl=np.random.default_rng(1),
                          rng_gs=np.random.default_rng(2))
    cmeas = ClockRangeModel(model, "two_way").simulate(
        traj.r_m, truth[..., 6], rng_isl=np.random.default_rng(1),
        rng_gs=np.random.default_rng(2))
    kw = {"replicas": 16, "relinearise_s": 100.0, "relinearisation": "carried"}
    ref = DistributedFilter(model, **kw).run(x8[:, :6], P8[:6, :6], meas,
                                             truth=truth[..., :6],
                                             rng=np.random.default_rng(0))
    f = DistributedFilter(model, clock=clock_preset("tcxo"), ranging="two_way", **kw)
    assert f.relinearisation_epochs() == [5, 10, 20]
    got = f.run(x8, P8, cmeas, truth=truth, rng=np.random.default_rng(0))
    err = np.sqrt(ref.pos_err2.mean())
    assert err > 10.0  # from a 1 km prior: a filter far from converged, not a trivial case
    np.testing.assert_allclose(got.x, ref.x, rtol=0, atol=1e-6 * err)
    np.testing.assert_allclose(got.trace_pos, ref.trace_pos, rtol=1e-6)
    # messages of 8 numbers per state instead of 6
    assert 3 * f.bytes_per_link_epoch()["total"] == 4 * DistributedFilter(
        model, replicas=16).bytes_per_link_epoch()["total"]


@pytest.mark.parametrize("mode", ["one_way", "dual_one_way", "one_way_alternating"])
def test_distributed_with_clocks_and_many_rounds_is_the_clock_ekf(case, mode):
    # a clock so quiet that its process noise is nothing (the congruence is then the
    # identity): with enough exact rounds the distributed filter is the centralised EKF
    # with clock states, in every ranging mode (the rows' clock signs and families)
    from dyncrb.clocks import ClockModel
    from dyncrb.estimation.distributed import DistributedFilter
    from dyncrb.estimation.ekf import ClockJointEKF

    model, traj, truth, P8, x8 = _clock_case(case, prior_m=10.0, clock_m=10.0)
    model = model.subset(epochs=np.arange(10))
    truth = truth[:10]
    quiet = ClockModel("quiet", h0=1e-40, h_m2=0.0)
    cm = ClockRangeModel(model, mode)
    meas = cm.simulate(traj.r_m[:10], truth[..., 6], rng_isl=np.random.default_rng(1),
                       rng_gs=np.random.default_rng(2))
    ekf = ClockJointEKF(model, quiet, mode).run(x8, P8, meas, truth=truth)
    # (GBP converges more slowly with the alternating directions: 300 rounds leave 7 mm,
    # 1000 rounds 1 um; the others are exact to 1e-9 m from 100 rounds: measured)
    rec = DistributedFilter(model, clock=quiet, ranging=mode, solver="gbp", loading=0.0,
                            rounds=1000, replicas=16, second_order=False,
                            relinearise_s=None).run(x8, P8, meas, truth=truth,
                                                    rng=np.random.default_rng(0))
    err = np.sqrt(ekf.pos_err2.mean())
    diff = np.abs(rec.x[..., :3] - ekf.x[..., :3]).max()
    assert diff < 1e-3 * err
    # and the clocks matter: the same ranges read as two-way give another estimate
    two = DistributedFilter(model, clock=quiet, ranging="two_way", solver="gbp", loading=0.0,
                            rounds=300, replicas=16, second_order=False,
                            relinearise_s=None).run(
        x8, P8, ClockMeasurements(meas.isl_m[:1], meas.gs_m[:1]), truth=truth,
        rng=np.random.default_rng(0))
    assert np.abs(two.x[..., :3] - ekf.x[..., :3]).max() > 100 * diff


def test_distributed_carried_relinearisation_along_the_truth_changes_nothing(case):
    # noise-free one-way ranges and a filter started at the truth (clocks on their mean):
    # every range was linearised on the truth, so correcting the offsets along the estimate
    # propagated back changes nothing (measured: 4e-9 of the filter's sigma, the
    # integrators), through the tcxo's process-noise congruences
    from dyncrb.estimation.distributed import DistributedFilter

    model, traj, truth, P8, _x8 = _clock_case(case, prior_m=1000.0, clock_m=3e5)
    cm = ClockRangeModel(model, "one_way")
    meas = cm.true_measurements(traj.r_m, truth[..., 6])
    kw = {"clock": clock_preset("tcxo"), "ranging": "one_way", "replicas": 64,
          "second_order": False}
    plain = DistributedFilter(model, relinearise_s=None, **kw).run(
        truth[0], P8, meas, truth=truth, rng=np.random.default_rng(0))
    f = DistributedFilter(model, relinearise_s=150.0, **kw)
    assert f.relinearisation == "carried"
    relin = f.run(truth[0], P8, meas, truth=truth, rng=np.random.default_rng(0))
    d = np.linalg.norm(relin.x[..., :3] - plain.x[..., :3], axis=-1)
    assert (d / np.sqrt(plain.trace_pos)).max() < 1e-6
    # (the replicas follow the STMs at the estimates: 1e-7 measured)
    np.testing.assert_allclose(relin.trace_pos, plain.trace_pos, rtol=1e-6)


def test_distributed_carried_relinearisation_is_the_rebuild_at_q0(case):
    # Q = 0, no clocks, from a 1 km prior, at 240 s: the corrections carried by the filter's
    # own transformations (rows, offsets, weights along the estimate propagated back) give
    # the information and the implied estimates x + Y^-1 r of the Gauss-Newton rebuild,
    # estimate and replicas (measured: 0.25 % and 0.9 % of what the relinearisation changes,
    # the information to 1.6e-5 of its change; correcting the offsets alone left 79 % of the
    # estimate's, without the new weights 11 %; what is left is the transport by the STMs
    # along the estimates of the time, which the rebuild takes along the new trajectory)
    import copy

    from dyncrb.estimation.distributed import DistributedFilter, _State

    model, traj, _truth, P8, x8 = _clock_case(case, prior_m=1000.0)
    meas = model.simulate(traj.r_m, rng_isl=np.random.default_rng(1),
                          rng_gs=np.random.default_rng(2))
    f = DistributedFilter(model, replicas=16, relinearise_s=100.0, relinearisation="carried")
    P6 = np.broadcast_to(P8[:6, :6], (model.n_sats, 6, 6)).copy()
    st = _State(f, x8[:, :6], P6, np.random.default_rng(0))
    k = 12
    _filter_epochs(f, st, model, meas, k)
    f._predict(st, float(model.t_s[k] - model.t_s[k - 1]), k)
    f._hear(st, st.pending + st.pending_hi)  # every move taken in: r is y - Y x
    st.pending[:] = st.pending_hi[:] = 0.0

    def implied(s):
        # x + Y^-1 r, estimate and replicas: where exact solves would put them
        n, d, C = s.r.shape
        dx = np.linalg.solve(s.Y.dense(), s.r.reshape(n * d, C)).reshape(n, d, C)
        return np.concatenate([s.x[:, :, None], s.e], axis=2) + dx

    old, a, b = copy.deepcopy(st), copy.deepcopy(st), copy.deepcopy(st)
    f._relinearise_direct(a, k, meas)
    f._relinearise_carried(b, k, meas)
    xa, xb, xo = (implied(s) for s in (a, b, old))
    for col, tol in ((slice(0, 1), 0.01), (slice(1, None), 0.03)):  # estimate, replicas
        change = np.linalg.norm(xo[:, :3, col] - xa[:, :3, col])
        assert change > 0
        assert np.linalg.norm(xb[:, :3, col] - xa[:, :3, col]) < tol * change
    scale = np.abs(a.Y.diag).max()
    assert np.abs(b.Y.diag - a.Y.diag).max() < 1e-3 * scale
    assert np.abs(b.Y.off - a.Y.off).max() < 1e-3 * scale
    assert np.abs(b.Y.diag - a.Y.diag).max() < 1e-3 * np.abs(old.Y.diag - a.Y.diag).max()


def test_distributed_dual_one_way_keeps_orbits_and_clocks_apart(case):
    # the two directions of a dual one-way link: their sum is the clock-free range, their
    # difference the clock difference, so the information has no orbit-clock blocks, and the
    # congruence (tcxo noise) must not create them from the replicas' sample correlations;
    # one-way ranging couples them
    from dyncrb.estimation.distributed import DistributedFilter, _State

    model, traj, truth, P8, x8 = _clock_case(case, prior_m=100.0)
    for mode, apart in (("dual_one_way", True), ("two_way", True), ("one_way", False),
                        ("one_way_alternating", False)):
        cm = ClockRangeModel(model, mode)
        meas = cm.simulate(traj.r_m, truth[..., 6], rng_isl=np.random.default_rng(1),
                           rng_gs=np.random.default_rng(2))
        f = DistributedFilter(model, clock=clock_preset("tcxo"), ranging=mode, replicas=16)
        assert f.decoupled == apart
        st = _State(f, x8, np.broadcast_to(P8, (model.n_sats, 8, 8)).copy(),
                    np.random.default_rng(0))
        _filter_epochs(f, st, model, meas, 6)
        cross = max(np.abs(st.Y.diag[:, :6, 6:]).max(), np.abs(st.Y.off[:, :6, 6:]).max(),
                    np.abs(st.Y.off[:, 6:, :6]).max())
        scale = np.abs(st.Y.diag[:, :3, :3]).max()
        assert (cross < 1e-12 * scale) == apart

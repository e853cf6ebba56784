"""The distributed information filter (dyncrb.estimation.distributed) on the small test shell
(Walker 36/6/1 at 2000 km, 20 s steps)."""

from __future__ import annotations

import numpy as np
import pytest

from dyncrb._validation import ParameterError
from dyncrb.bounds.pcrb import white_acceleration_q
from dyncrb.cli import main
from dyncrb.estimation.distributed import (
    PROCESS_NOISE_RULES,
    RELINEARISATIONS,
    SOLVERS,
    DistributedFilter,
    _State,
    bytes_per_link_epoch,
    relinearisation_epochs,
)
from dyncrb.estimation.ekf import JointEKF
from dyncrb.montecarlo import MonteCarloConfig, build_problem
from dyncrb.montecarlo.estimators import EstimatorDiverged
from dyncrb.montecarlo.problem import MP_SOLVERS, trial_truth_and_measurements
from dyncrb.montecarlo.problem import PROCESS_NOISE_RULES as problem_rules
from dyncrb.montecarlo.problem import RELINEARISATIONS as problem_relins
from dyncrb.scenario import load_scenario

_PROBLEMS: dict = {}


@pytest.fixture(scope="module")
def scenario_path(tmp_path_factory, scenario_text, small_shell):
    path = tmp_path_factory.mktemp("distributed") / "scenario.toml"
    path.write_text(scenario_text(*small_shell(400.0)), encoding="utf-8")
    return path


def _problem(path, *, prior_m: float = 10.0, q: float = 0.0, trial: int = 0):
    key = (str(path), prior_m, q)
    if key not in _PROBLEMS:
        cfg = MonteCarloConfig(scenario=load_scenario(path), estimator="distributed",
                               trials=3, seed=2, q_m2_s3=q, prior_sigma_m=prior_m,
                               prior_sigma_m_s=prior_m / 1000.0, t_converged_s=100.0)
        _PROBLEMS[key] = build_problem(cfg)
    pb = _PROBLEMS[key]
    return (pb, *trial_truth_and_measurements(pb, trial))


def test_with_enough_rounds_it_is_the_centralised_filter(scenario_path):
    pb, truth, meas, x0 = _problem(scenario_path)
    exact = {"solver": "gbp", "loading": 0.0, "rounds": 300, "second_order": False,
                 "relinearise_s": None}
    rec = DistributedFilter(pb.model, replicas=16, **exact).run(
        x0, pb.P0, meas, truth=truth, rng=np.random.default_rng(0))
    ekf = JointEKF(pb.model).run(x0, pb.P0, meas, truth=truth)
    err = np.sqrt(ekf.pos_err2.mean())
    diff = np.abs(rec.x[..., :3] - ekf.x[..., :3]).max()
    assert diff < 1e-6 * 1e3  # mm, against errors of metres
    assert diff < 1e-3 * err
    # and with the default 10 rounds it is not (the test could fail)
    rec10 = DistributedFilter(pb.model, replicas=16, **{**exact, "rounds": 10}).run(
        x0, pb.P0, meas, truth=truth, rng=np.random.default_rng(0))
    assert np.abs(rec10.x[..., :3] - ekf.x[..., :3]).max() > 100 * diff


def test_the_exchange_step_is_delivered_by_the_exchange_and_shortens_the_lag(scenario_path):
    # the range exchange carries a solver step (docs/distributed.md): with many rounds the
    # filter is still the centralised one (the step's moves are all delivered, none twice),
    # and with 10 rounds from a kilometre prior the 11th step brings it closer to it
    kw = {"second_order": False, "relinearise_s": None, "replicas": 8}
    ekfs = {}

    def off(prior_m, **extra):
        pb, truth, meas, x0 = _problem(scenario_path, prior_m=prior_m)
        if prior_m not in ekfs:
            ekfs[prior_m] = JointEKF(pb.model).run(x0, pb.P0, meas, truth=truth)
        ekf = ekfs[prior_m]
        f = DistributedFilter(pb.model, **kw, **extra)
        rec = f.run(x0, pb.P0, meas, truth=truth, rng=np.random.default_rng(0))
        d = np.sqrt(((rec.x[..., :3] - ekf.x[..., :3]) ** 2).sum(-1).mean(-1))
        return d, np.sqrt(ekf.pos_err2.mean()), f

    many, err, f = off(10.0, rounds=300)  # (from 1 km the spectrum's low end needs more)
    assert f.steps_per_epoch == 301
    assert many[1:].max() < 1e-3 * err  # measured: 5.5e-4
    with_step, _, f = off(1000.0)
    without, _, g = off(1000.0, exchange_step=False)
    assert (f.steps_per_epoch, g.steps_per_epoch) == (11, 10)
    # measured: the RMS distance to the centralised estimate over the last half is 0.71 of
    # the distance without the exchange step
    half = slice(with_step.size // 2, None)
    assert np.sqrt(np.mean(with_step[half] ** 2)) < 0.95 * np.sqrt(np.mean(without[half] ** 2))


def test_replica_covariances_estimate_the_centralised_covariances(scenario_path):
    pb, truth, meas, x0 = _problem(scenario_path)
    M, n_t = 1024, 6
    model = pb.model.subset(epochs=np.arange(n_t))
    f = DistributedFilter(model, replicas=M, solver="gbp", loading=0.0, rounds=150,
                          second_order=False, relinearise_s=None)
    rec = f.run(x0, pb.P0, _first(meas, model), truth=truth[:n_t],
                rng=np.random.default_rng(1))
    ekf = JointEKF(model).run(x0, pb.P0, _first(meas, model), truth=truth[:n_t],
                              keep_covariance=True)
    n = model.n_sats
    idx = np.arange(n)
    for k in (0, n_t - 1):
        Pe = ekf.cov[k].reshape(n, 6, n, 6)[idx, :, idx, :]
        ratio = rec.trace_pos[k] / np.trace(Pe[:, :3, :3], axis1=1, axis2=2)
        # a trace of M samples of 3 positions: relative sd at most sqrt(2 / M) = 0.044
        assert np.abs(ratio - 1.0).max() < 5 * np.sqrt(2.0 / M)
        assert abs(ratio.mean() - 1.0) < 5 * np.sqrt(2.0 / M) / np.sqrt(n) + 0.01


def _first(meas, model):
    """The ranges of a model's first epochs (a subset by epochs keeps the first ones)."""
    from dyncrb.measurement.model import Measurements

    k = model.n_times
    return Measurements(isl_m=meas.isl_m[:k], gs_m=meas.gs_m[:model.gs_offsets[-1]])


def test_relinearisation_changes_little_where_the_linearisation_was_good(scenario_path):
    pb, truth, meas, x0 = _problem(scenario_path, prior_m=1.0)
    kw = {"solver": "gbp", "loading": 0.0, "rounds": 200, "replicas": 16, "second_order": False}
    a = DistributedFilter(pb.model, relinearise_s=None, **kw)
    b = DistributedFilter(pb.model, relinearise_s=100.0, **kw)
    assert b.relinearisation_epochs() == [5, 10]  # t = 100, 200 s of 0 ... 380 s
    ra = a.run(x0, pb.P0, meas, truth=truth, rng=np.random.default_rng(2))
    rb = b.run(x0, pb.P0, meas, truth=truth, rng=np.random.default_rng(2))
    err = np.sqrt(ra.pos_err2[-1].mean())
    d = np.abs(ra.x[-1, :, :3] - rb.x[-1, :, :3]).max()
    assert 0.0 < d < 1e-3 * err
    np.testing.assert_allclose(rb.trace_pos[-1], ra.trace_pos[-1], rtol=0.05)


@pytest.fixture(scope="module")
def long_path(tmp_path_factory, scenario_text, small_shell):
    path = tmp_path_factory.mktemp("distributed_long") / "scenario.toml"
    path.write_text(scenario_text(*small_shell(3000.0)), encoding="utf-8")
    return path


def test_relinearisation_recovers_from_a_kilometre_prior(long_path):
    # from a 1 km prior the Q = 0 filter keeps its early linearisation errors for ever unless
    # it relinearises (on Walker 12 x 10 they left it 1.2-1.4 times the centralised error)
    pb, truth, meas, x0 = _problem(long_path, prior_m=1000.0)
    ekf = JointEKF(pb.model).run(x0, pb.P0, meas, truth=truth)
    tail = slice(-20, None)
    rms = lambda r: np.sqrt(r.pos_err2[tail].mean())
    anees = lambda r: float(np.mean(r.nees_pos[tail])) / r.dof_pos
    f = DistributedFilter(pb.model, replicas=64)
    assert f.relinearisation_epochs() == [13, 25, 50, 100]  # 250 ... 2000 s at 20 s steps
    rec = f.run(x0, pb.P0, meas, truth=truth, rng=np.random.default_rng(3))
    # measured: 1.035 times the centralised filter's RMSE over the last 20 epochs (1.07
    # without relinearisation), position ANEES 1.14 (1.26 without)
    assert rms(rec) < 1.1 * rms(ekf)
    assert 0.7 < anees(rec) < 1.3


def test_process_noise_grows_each_marginal_by_exactly_q(scenario_path):
    pb, _truth, _meas, x0 = _problem(scenario_path, q=1e-6)
    f = DistributedFilter(pb.model, q_m2_s3=1e-6, replicas=64)
    st = _State(f, x0, np.broadcast_to(pb.P0, (pb.model.n_sats, 6, 6)).copy(),
                np.random.default_rng(4))
    P = st.covariances()
    st.Y.diag = np.linalg.inv(P)  # isolated satellites whose information is their replicas'
    st.Y.off[:] = 0.0
    Q = white_acceleration_q(20.0, 1e-6)
    f._process_noise(st, Q)
    np.testing.assert_allclose(st.Y.diag, np.linalg.inv(P + Q), rtol=1e-9,
                               atol=1e-12 * np.abs(st.Y.diag).max())


@pytest.mark.parametrize("kw", [{}, {"solver": "jacobi"},
                                {"q_m2_s3": 1e-4, "process_noise": "factors"}])
def test_lossless_rounds_in_lock_step_are_the_synchronised_rounds(scenario_path, kw,
                                                                  monkeypatch):
    # without losses the satellites step in lock step and a round is taken by a faster path
    # (no pending moves on the active edges); it must compute what the general synchronised
    # round computes, to rounding, with links that come and go and with the factors too
    q = kw.get("q_m2_s3", 0.0)
    pb, truth, meas, x0 = _problem(scenario_path, q=q)
    model = pb.model.with_outages(0.05, rng=np.random.default_rng(5))
    assert not model.link_active.all()  # links come and go: moves wait on the inactive ones
    meas = model.simulate(truth[..., :3], rng_isl=np.random.default_rng(6),
                          rng_gs=np.random.default_rng(7))
    runs, calls = [], []
    real = DistributedFilter._lock_step
    for fast in (True, False):
        if fast:
            monkeypatch.setattr(DistributedFilter, "_lock_step",
                                lambda *a: calls.append(1) or real(*a))
        else:
            monkeypatch.setattr(DistributedFilter, "_in_lock_step", lambda *a: False)
        runs.append(DistributedFilter(model, replicas=8, **kw).run(
            x0, pb.P0, meas, truth=truth, rng=np.random.default_rng(4)))
    fast_rec, general = runs
    assert len(calls) > 0.9 * model.n_times * DistributedFilter(model).rounds  # nearly always
    k = slice(0, 12)  # (later, links that come and go make this filter lag: rounding grows)
    err = np.sqrt(general.pos_err2[k].mean())
    np.testing.assert_allclose(fast_rec.x[k], general.x[k], rtol=0, atol=1e-8 * err)
    np.testing.assert_allclose(fast_rec.trace_pos[k], general.trace_pos[k], rtol=1e-8)


@pytest.mark.parametrize("solver", ["chebyshev", "jacobi"])
def test_with_losses_each_satellite_has_the_lossless_iterate_of_its_step_count(
        scenario_path, solver):
    # the synchroniser: within an epoch a satellite that took s steps under losses holds
    # exactly the lossless iteration's s-th iterate (estimate and replicas)
    import copy

    pb, _truth, meas, x0 = _problem(scenario_path, prior_m=1000.0)
    P0 = np.broadcast_to(pb.P0, (pb.model.n_sats, 6, 6)).copy()
    lossy = DistributedFilter(pb.model, replicas=8, message_loss=0.3, solver=solver)
    st = _State(lossy, x0, P0, np.random.default_rng(3))
    dmask = lossy.edges.active(pb.model.link_active[0])
    lossy._exchange(st, dmask)
    lossy._update(st, 0, meas)
    start = copy.deepcopy(st)
    lossy._solve(st, dmask)
    steps = st.rounds_stepped[-1]
    assert steps.min() < steps.max() <= lossy.rounds  # losses delayed some satellites
    for m in np.unique(steps):
        ref = copy.deepcopy(start)
        if m:
            DistributedFilter(pb.model, replicas=8, rounds=int(m), solver=solver)._solve(
                ref, dmask)
        sel = steps == m
        moved = np.abs(ref.x[sel] - start.x[sel]).max() if m else 1.0
        np.testing.assert_allclose(st.x[sel], ref.x[sel], rtol=0, atol=1e-9 * moved)
        np.testing.assert_allclose(st.e[sel], ref.e[sel], rtol=0,
                                   atol=1e-9 * max(moved, np.abs(ref.e[sel]).max()))


def test_with_losses_and_many_rounds_it_is_still_the_centralised_filter(scenario_path):
    # what a lost message does not deliver stays pending, across epochs and updates: with
    # enough rounds the lossy filter is the centralised one
    # (a move still held when the next ranges change the link blocks is corrected for the
    # change; without that correction this run stays 0.1 m off, with it 1-2 mm)
    pb, truth, meas, x0 = _problem(scenario_path)
    kw = {"rounds": 1000, "second_order": False, "relinearise_s": None, "replicas": 8}
    ekf = JointEKF(pb.model).run(x0, pb.P0, meas, truth=truth)
    rec = DistributedFilter(pb.model, message_loss=0.3, **kw).run(
        x0, pb.P0, meas, truth=truth, rng=np.random.default_rng(0))
    err = np.sqrt(ekf.pos_err2.mean())
    diff = np.abs(rec.x[..., :3] - ekf.x[..., :3]).max(axis=(1, 2))
    assert diff[0] < 1e-2 * err
    assert diff[1:].max() < 1e-3 * err


def test_lost_messages_delay_the_filter_reproducibly_and_it_does_not_diverge(scenario_path):
    # from a 1 km prior, where an unsynchronised Chebyshev iteration diverged under 10 %
    # losses (docs/distributed.md); the same stream gives the same run
    pb, truth, meas, x0 = _problem(scenario_path, prior_m=1000.0)

    def run(p, solver="chebyshev"):
        return DistributedFilter(pb.model, replicas=16, message_loss=p, solver=solver).run(
            x0, pb.P0, meas, truth=truth, rng=np.random.default_rng(5))

    a, b = run(0.1), run(0.1)
    np.testing.assert_array_equal(a.x, b.x)
    # the replicas keep the covariance honest under losses (NEES of 3 positions)
    assert np.all(np.isfinite(a.nees_pos))
    assert 0.5 < a.nees_pos.mean() / a.dof_pos < 1.5
    assert np.all(np.isfinite(run(0.1, "jacobi").nees_pos))


def test_a_diverged_run_says_so_in_one_line(scenario_path, tmp_path, capsys, monkeypatch):
    # a solver step that throws every satellite 5000 km out stands for a diverging iteration
    def wild(self, st, dmask):
        st.x = st.x.copy()
        st.x[:, :3] *= 1.0 + 5e6 / np.linalg.norm(st.x[:, :3], axis=1, keepdims=True)
    monkeypatch.setattr(DistributedFilter, "_solve", wild)
    pb, truth, meas, x0 = _problem(scenario_path)
    with pytest.raises(EstimatorDiverged, match="diverged at epoch 0"):
        DistributedFilter(pb.model, replicas=8).run(x0, pb.P0, meas, truth=truth)
    assert main(["montecarlo", "--estimator", "distributed", "--trials", "1", "--workers", "1",
                 "--out", str(tmp_path / "mc"), "--scenario", str(scenario_path),
                 "--t-converged-s", "100", "--quiet", "--no-figures"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "distributed filter diverged at epoch 0" in err[0]
    assert "message_loss 0" in err[0]


def test_schedule_and_message_sizes():
    t = np.arange(0.0, 5730.0, 10.0)
    assert relinearisation_epochs(t, 250.0) == [25, 50, 100, 200, 400]
    assert relinearisation_epochs(t, None) == []
    assert relinearisation_epochs(t, 250.0, 1e-6) == []
    # a denser schedule: 250 * sqrt(2)^j s (the first epoch at or after each)
    assert relinearisation_epochs(t, 250.0, 0.0, 2.0**0.5) == [25, 36, 50, 71, 100, 142, 200,
                                                                283, 400, 566]
    cheb = bytes_per_link_epoch(10, "chebyshev", 128)
    # each direction: the range exchange (estimate and the exchange step's move) and 10 rounds
    # of 6 x 129 float64
    assert cheb["range_exchange"] == 2 * 2 * 6 * 129 * 8
    assert cheb["solver"] == 2 * 10 * 6 * 129 * 8
    assert cheb["total"] == 2 * 12 * 6 * 129 * 8 == 148_608
    assert cheb["estimate_only_total"] == 2 * 12 * 6 * 8
    plain = bytes_per_link_epoch(10, "chebyshev", 128, exchange_step=False)
    assert plain["total"] == 2 * 11 * 6 * 129 * 8 == 136_224
    gbp = bytes_per_link_epoch(10, "gbp", 128)
    assert gbp["solver"] == 2 * 10 * (21 + 6 * 129) * 8
    assert gbp["range_exchange"] == 2 * 2 * 6 * 129 * 8  # GBP's move travels with it
    # on lossy links a message, the exchange included, carries the last two moves and the
    # sender's step count
    lossy = bytes_per_link_epoch(10, "chebyshev", 128, 0.1)
    assert lossy["solver"] == 2 * 10 * (2 * 6 * 129 + 1) * 8
    assert lossy["range_exchange"] == 2 * (6 * 129 + 2 * 6 * 129 + 1) * 8
    with pytest.raises(ParameterError, match="solver = 'cg' is not one of"):
        bytes_per_link_epoch(10, "cg", 128)
    with pytest.raises(ParameterError, match="message_loss"):
        bytes_per_link_epoch(10, "jacobi", 128, 1.0)


def test_the_light_solver_list_is_the_filters():
    # montecarlo.problem cannot import the estimator (filterpy), so it keeps its own copy
    assert MP_SOLVERS == SOLVERS
    assert problem_rules == PROCESS_NOISE_RULES
    assert problem_relins == RELINEARISATIONS


@pytest.mark.parametrize(("kw", "expected"), [
    ({"rounds": 0}, "rounds = 0"),
    ({"solver": "cg"}, "solver = 'cg' is not one of chebyshev, jacobi, gbp"),
    ({"replicas": 4}, "replicas = 4"),
    ({"relinearise_ratio": 1.0}, "relinearise_ratio = 1"),
    ({"message_loss": 1.0}, "message_loss = 1"),
    ({"relinearisation": "batch"}, "relinearisation = 'batch' is not one of rebuild, carried"),
    ({"process_noise": "factors", "q_m2_s3": 1e-6, "relinearisation": "carried"},
     "relinearisation = 'carried' does not take process_noise = 'factors'"),
])
def test_bad_settings_are_refused(scenario_path, kw, expected):
    pb, *_ = _problem(scenario_path)
    with pytest.raises(ParameterError, match=expected.replace("(", r"\(")):
        DistributedFilter(pb.model, **kw)


def test_cli_refuses_bad_rounds_in_one_line(scenario_path, tmp_path, capsys):
    assert main(["montecarlo", "--estimator", "distributed", "--trials", "1", "--out",
                 str(tmp_path / "mc"), "--scenario", str(scenario_path), "--rounds", "0",
                 "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "rounds = 0" in err[0]


def _assemble(U, F, links):
    n = U.shape[0]
    Y = np.zeros((n, 6, n, 6))
    idx = np.arange(n)
    Y[idx, :, idx, :] = U
    for e, (i, j) in enumerate(links):
        Y[i, :, i, :] += F[e, :6, :6]
        Y[j, :, j, :] += F[e, 6:, 6:]
        Y[i, :, j, :] += F[e, :6, 6:]
        Y[j, :, i, :] += F[e, 6:, :6]
    return Y.reshape(6 * n, 6 * n)


def _psd(rng, d, rank):
    A = rng.standard_normal((d, rank))
    return A @ A.T


def test_factor_forgetting_is_conservative_and_exact_for_one_factor_per_satellite():
    from dyncrb.estimation.distributed import forget_factors

    rng = np.random.default_rng(3)
    Q = white_acceleration_q(10.0, 1e-2)
    # a ring of four satellites, rank-deficient link factors (ranges), unary factors
    links = np.array([[0, 1], [1, 2], [2, 3], [3, 0]])
    U = np.stack([_psd(rng, 6, 6) for _ in range(4)])
    F = np.stack([_psd(rng, 12, 4) for _ in range(4)])
    Pi = np.linalg.inv(np.eye(6) + 0.1 * rng.standard_normal((4, 6, 6)))
    U2, F2 = forget_factors(U, F, links, Pi, Q)
    Y = _assemble(U, F, links)
    Pib = np.zeros((24, 24))
    for i in range(4):
        Pib[6 * i:6 * i + 6, 6 * i:6 * i + 6] = Pi[i]
    Yt = Pib.T @ Y @ Pib
    exact = np.linalg.inv(np.linalg.inv(Yt) + np.kron(np.eye(4), Q))
    approx = _assemble(U2, F2, links)
    # every factor stays positive semi-definite, the sum never exceeds the exact prediction
    assert np.linalg.eigvalsh(F2).min() > -1e-9 * np.abs(F2).max()
    assert np.linalg.eigvalsh(U2).min() > -1e-9 * np.abs(U2).max()
    gap = np.linalg.eigvalsh(exact - approx)
    assert gap.min() > -1e-9 * np.abs(exact).max()
    assert gap.max() > 1e-3 * np.abs(exact).max()  # and it is not exact here (could fail)
    # one factor per satellite (a single link, no unary information): exact
    one = np.array([[0, 1]])
    F1 = _psd(rng, 12, 5)[None]
    U1 = np.zeros((2, 6, 6))
    I2 = np.broadcast_to(np.eye(6), (2, 6, 6))
    _, F1b = forget_factors(U1, F1, one, I2, Q)
    exact1 = F1[0] @ np.linalg.inv(np.eye(12) + np.kron(np.eye(2), Q) @ F1[0])
    np.testing.assert_allclose(F1b[0], exact1, rtol=0, atol=1e-10 * np.abs(exact1).max())


def test_factor_forgetting_beats_the_congruence_and_keeps_y_the_sum_of_its_factors(
        scenario_path):
    # q > 0 on the small shell: the filter's Y is the sum of its factors after every epoch,
    # and with many rounds the factor rule is closer to the centralised EKF than the
    # congruence (the gap it was built to close; docs/distributed.md)
    q = 1e-4
    pb, truth, meas, x0 = _problem(scenario_path, q=q)
    kw = {"q_m2_s3": q, "replicas": 16, "rounds": 100, "second_order": False}
    ekf = JointEKF(pb.model, q_m2_s3=q).run(x0, pb.P0, meas, truth=truth)
    seen = []

    held = []

    class Checked(DistributedFilter):
        def _forget_factors(self, st, Pi, Q):
            super()._forget_factors(st, Pi, Q)
            Y = st.Y.dense()
            seen.append(np.abs(Y - _assemble(st.U, st.F, self.edges.links)).max()
                        / np.abs(Y).max())

        def _solve(self, st, dmask):
            # every satellite's residual is the sum of its views of its factors' residuals,
            # through the ranges, moves and take-ins of an epoch (and the carry at the next)
            super()._solve(st, dmask)
            parts = st.Ru + self.edges.gather(st.R[:, :6])
            held.append(np.abs(st.r - parts).max() / np.abs(st.r).max())

    off = {}
    for rule, cls in (("factors", Checked), ("congruence", DistributedFilter)):
        rec = cls(pb.model, process_noise=rule, **kw).run(
            x0, pb.P0, meas, truth=truth, rng=np.random.default_rng(0))
        off[rule] = np.sqrt(((rec.x[..., :3] - ekf.x[..., :3]) ** 2).sum(-1).mean())
    assert len(seen) == pb.model.n_times - 1
    assert max(seen) < 1e-12
    assert len(held) == pb.model.n_times
    assert max(held) < 1e-9
    assert off["factors"] < 0.8 * off["congruence"]
    with pytest.raises(ParameterError, match="process_noise = 'exact'"):
        DistributedFilter(pb.model, q_m2_s3=q, process_noise="exact")

"""Measurement simulator, EKFs and the factor-graph smoother against filterpy and the bounds."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter

from dyncrb._validation import ParameterError
from dyncrb.bounds.dynamic import per_satellite_pcrb
from dyncrb.bounds.fim import per_satellite_fim
from dyncrb.bounds.joint import joint_pcrb_dense, step_transition_matrices
from dyncrb.bounds.pcrb import white_acceleration_q
from dyncrb.estimation.ekf import JointEKF, LocalEKF, joseph_update, propagate_step
from dyncrb.estimation.factor_graph import batch_smoother_q0
from dyncrb.measurement.simulate import simulate_truth, trial_generators
from dyncrb.montecarlo.bounds import compute_bounds
from dyncrb.montecarlo.problem import MonteCarloConfig, build_problem, trial_truth_and_measurements


@pytest.fixture
def small_problem(load_variant, small_shell):
    def make(**kw):
        cfg = MonteCarloConfig(scenario=load_variant(*small_shell(600.0)), t_converged_s=0.0, **kw)
        return build_problem(cfg)
    return make


def test_trial_streams_are_the_spawned_children():
    ss = np.random.SeedSequence(7).spawn(5)
    for k in (0, 3):
        ref = [np.random.default_rng(c).standard_normal(4) for c in ss[k].spawn(6)]
        got = [g.standard_normal(4) for g in trial_generators(7, k).values()]
        for a, b in zip(ref, got, strict=True):
            np.testing.assert_array_equal(a, b)
        # "estimator" came fifth and "clock" sixth: the earlier ones are those of spawn(4) and
        # spawn(5), as before
        for n_before in (4, 5):
            before = [np.random.default_rng(c).standard_normal(4)
                      for c in np.random.SeedSequence(7).spawn(5)[k].spawn(n_before)]
            for a, b in zip(before, got[:n_before], strict=True):
                np.testing.assert_array_equal(a, b)
    a = trial_generators(7, 0)["isl"].standard_normal(8)
    b = trial_generators(7, 1)["isl"].standard_normal(8)
    assert not np.allclose(a, b)


def test_range_noise_has_the_scheduled_sigma(small_problem):
    pb = small_problem()
    s = pb.model
    g = trial_generators(3, 0)
    clean = s.true_ranges(pb.nominal.r_m)
    m = s.simulate(pb.nominal.r_m, rng_isl=g["isl"], rng_gs=g["gs"])
    res = (m.isl_m - clean.isl_m)[s.link_active]
    n = res.size
    assert n > 1000
    assert abs(res.mean()) < 4 * s.sigma_m / np.sqrt(n)
    assert abs(res.std() / s.sigma_m - 1) < 4 / np.sqrt(2 * n)
    assert np.all(np.isnan(m.isl_m[~s.link_active]))
    assert s.gs_t.size > 0
    assert np.all(np.diff(s.gs_t) >= 0)


def test_outages_drop_the_requested_fraction(small_problem):
    base = small_problem().model
    out = base.with_outages(0.3, rng=np.random.default_rng(1))
    n = base.n_measurements()
    kept = out.n_measurements() / n
    assert abs(kept - 0.7) < 4 * np.sqrt(0.21 / n)
    assert not np.any(out.link_active & ~base.link_active)
    k = int(out.gs_t[len(out.gs_t) // 2])
    sl = slice(out.gs_offsets[k], out.gs_offsets[k + 1])
    assert np.all(out.gs_t[sl] == k)


def test_truth_kicks_have_the_process_noise_covariance(small_problem):
    # 400 copies of one satellite: the deviation after 10 steps has covariance
    # sum_k Phi(t_10, t_k) Q Phi(t_10, t_k)^T
    pb = small_problem()
    x0 = np.repeat(pb.nominal.states()[0, :1], 400, axis=0)
    t = np.arange(11) * 20.0
    q = 1e-4
    tr = simulate_truth(x0[:, :3], x0[:, 3:], t, q_m2_s3=q, rng=np.random.default_rng(5))
    dev = tr.states()[-1] - tr.states()[-1].mean(axis=0)
    x, P = x0[:1], np.zeros((6, 6))
    for _ in range(10):
        x, Phi = propagate_step(x, 20.0)
        P = Phi[0] @ P @ Phi[0].T + white_acceleration_q(20.0, q)
    S = dev.T @ dev / (dev.shape[0] - 1)
    for a in (0, 3):  # position and velocity variances along x, relative error ~ sqrt(2/400)
        assert abs(S[a, a] / P[a, a] - 1) < 4 * np.sqrt(2 / 400)


def test_sparse_joseph_update_equals_filterpy(small_problem):
    pb = small_problem()
    _truth, meas, x0 = trial_truth_and_measurements(pb, 0)
    a = JointEKF(pb.model, update_form="sparse")
    b = JointEKF(pb.model, update_form="filterpy")
    rng = np.random.default_rng(2)
    A = rng.standard_normal((a.dim_x, a.dim_x))
    P = A @ A.T + np.eye(a.dim_x)
    for f in (a, b):
        f.x = x0.ravel().copy()
        f.P = P.copy()
        f.update_epoch(3, meas)
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-6)  # metres, states ~1e7 m
    np.testing.assert_allclose(a.P, b.P, rtol=1e-8, atol=1e-8 * np.abs(P).max())


def test_batched_local_update_equals_filterpy_per_satellite():
    rng = np.random.default_rng(4)
    n, m = 5, 3
    x = rng.standard_normal((n, 6))
    A = rng.standard_normal((n, 6, 6))
    P = A @ np.swapaxes(A, -1, -2) + np.eye(6)
    H = rng.standard_normal((n, m, 6))
    y = rng.standard_normal((n, m))
    R = np.broadcast_to(np.diag([0.5, 1.0, 2.0]), (n, m, m)).copy()
    xb, Pb = joseph_update(x, P, H, y, R)
    for i in range(n):
        f = ExtendedKalmanFilter(6, m)
        f.x, f.P = x[i].copy(), P[i].copy()
        f.update(y[i], lambda _x, i=i: H[i], lambda _x: np.zeros(m), R=R[i])
        np.testing.assert_allclose(xb[i], f.x, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(Pb[i], f.P, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("q", [0.0, 1e-6])
def test_local_ekf_with_true_neighbours_has_the_per_satellite_pcrb(small_problem, q):
    # the filter's covariance is the PCRB up to linearising at the estimate instead of the truth
    pb = small_problem(q_m2_s3=q)
    truth, meas, x0 = trial_truth_and_measurements(pb, 0)
    rec = LocalEKF(pb.model, neighbours="truth", q_m2_s3=q).run(x0, pb.P0, meas,
                                                                     truth=truth)
    bound = compute_bounds(pb, ("per_satellite",))["per_satellite"]
    np.testing.assert_allclose(rec.trace_pos, bound, rtol=2e-3)


def test_joint_ekf_covariance_is_the_joint_pcrb(small_problem):
    pb = small_problem(q_m2_s3=1e-6)
    truth, meas, x0 = trial_truth_and_measurements(pb, 1)
    rec = JointEKF(pb.model, q_m2_s3=1e-6).run(x0, pb.P0, meas, truth=truth)
    bound = compute_bounds(pb, ("joint",))["joint"]
    # with errors of 50-500 m (this short span), the Jacobians at the estimate differ from
    # those at the truth enough to move the weakly observed directions by up to 4 % (measured,
    # also when starting from the true state); at the last epoch (33 m RMSE) they agree
    np.testing.assert_allclose(rec.trace_pos[-1], bound[-1], rtol=2e-3)
    np.testing.assert_allclose(rec.trace_pos, bound, rtol=0.1)
    assert rec.dof == 6 * pb.model.n_sats


def test_naive_local_ekf_diverges_but_true_neighbours_converge(small_problem):
    pb = small_problem()
    truth, meas, x0 = trial_truth_and_measurements(pb, 0)
    naive = LocalEKF(pb.model, neighbours="naive").run(x0, pb.P0, meas, truth=truth)
    ref = LocalEKF(pb.model, neighbours="truth").run(x0, pb.P0, meas, truth=truth)
    rmse_naive = np.sqrt(naive.pos_err2[-1].mean())
    rmse_ref = np.sqrt(ref.pos_err2[-1].mean())
    assert rmse_ref < 20.0
    assert rmse_naive > 300.0  # kilometre-level errors remain from the 1 km prior
    assert naive.nees[-1] / naive.dof > 100.0  # and the filter does not know it


def test_gauss_newton_iterates_to_convergence():
    # r(x) = x^2 - 2 per coordinate from x = 10: the first steps are large, so the ratio
    # test must not stop early; it stops when the next step is estimated below tol
    import gtsam

    from dyncrb.estimation.factor_graph import _gauss_newton

    calls = []

    def lin(x):
        calls.append(x.copy())
        g = gtsam.GaussianFactorGraph()
        r = x[0] ** 2 - 2.0
        g.add(gtsam.JacobianFactor(0, np.diag(2.0 * x[0]), -r,
                                   gtsam.noiseModel.Unit.Create(6)))
        return g, float(r @ r)

    x, _, it = _gauss_newton(lin, np.full((1, 6), 10.0), max_iter=20, tol_m=1e-9)
    np.testing.assert_allclose(x[0], np.sqrt(2.0), rtol=0, atol=1e-9)
    steps = [np.abs(b - a)[:, :3].max() for a, b in itertools.pairwise(calls)]
    assert it >= 5
    assert steps[0] > 1.0
    # it stopped on the ratio test, one elimination earlier than on the step size alone
    assert steps[-1] > 1e-9
    assert steps[-1] ** 2 / steps[-2] < 1e-9


def test_batch_smoother_covariance_is_the_smoothing_bound(small_problem):
    pb = small_problem()
    truth, meas, x0 = trial_truth_and_measurements(pb, 2)
    rec = batch_smoother_q0(pb.model, x0, pb.P0, meas, truth=truth)
    bound = compute_bounds(pb, ("joint_smoothed",))["joint_smoothed"]
    np.testing.assert_allclose(rec.trace_pos, bound, rtol=2e-3)
    # one trial: the error is of the size of the bound, and its NEES of the size of the dof
    assert np.sqrt(rec.pos_err2.mean()) < 3.0 * np.sqrt(bound.mean())
    assert 0.3 < np.mean(rec.nees) / rec.dof < 3.0


def test_smoothing_bound_equals_the_batch_information(small_problem):
    # brute force: the stacked information of all epochs' states, inverted
    from dyncrb.bounds.joint import joint_information_dense
    from dyncrb.bounds.smoothing import joint_smoothing_bound

    pb = small_problem()
    nom = pb.nominal
    k_use = 6
    s = pb.model.subset(epochs=np.arange(k_use)).without_stations()
    r = nom.r_m[:k_use]
    Phi = step_transition_matrices(nom.stm[:k_use])
    t = nom.t_s[:k_use]
    n = nom.n_sats
    q = 1e-6
    Q = white_acceleration_q(float(t[1] - t[0]), q)
    G = np.linalg.cholesky(Q)
    J0 = np.broadcast_to(np.linalg.inv(pb.P0), (n, 6, 6))
    got = joint_smoothing_bound(s, r, Phi, G_sat=G, J0_diag=J0)
    d = 6 * n
    D, L = s.information_blocks(r)
    J = np.zeros((k_use * d, k_use * d))
    J[:d, :d] += joint_information_dense(np.array(J0), np.zeros((len(s.links), 6, 6)), s.links)
    Qi = np.kron(np.eye(n), np.linalg.inv(Q))
    for k in range(k_use):
        Dm = np.zeros((n, 6, 6))
        Dm[:, :3, :3] = D[k]
        Lm = np.zeros((len(s.links), 6, 6))
        Lm[:, :3, :3] = L[k]
        J[k * d:(k + 1) * d, k * d:(k + 1) * d] += joint_information_dense(Dm, Lm, s.links)
        if k < k_use - 1:
            F = np.zeros((n, 6, n, 6))
            F[np.arange(n), :, np.arange(n), :] = Phi[k]
            A = np.hstack([-F.reshape(d, d), np.eye(d)])
            J[k * d:(k + 2) * d, k * d:(k + 2) * d] += A.T @ Qi @ A
    P = np.linalg.inv(J)
    ref = np.array([[np.trace(P[k * d + 6 * i:k * d + 6 * i + 3, k * d + 6 * i:k * d + 6 * i + 3])
                     for i in range(n)] for k in range(k_use)])
    # the stacked information has condition number ~5e10 (Q^-1 on velocities vs the 1 km
    # prior), so the brute-force inverse itself is good to ~eps * cond = 1e-5
    np.testing.assert_allclose(got, ref, rtol=1e-5)
    # the checkpointed backward pass (segments of 2 epochs, recomputed) gives the same
    low_mem = joint_smoothing_bound(s, r, Phi, G_sat=G, J0_diag=J0, max_store_bytes=0)
    np.testing.assert_allclose(low_mem, got, rtol=1e-10)
    # and at the last epoch it is the filtering PCRB
    f = joint_pcrb_dense(s, r, nom.v_m_s[:k_use], Phi, G_sat=G, J0_diag=np.array(J0))
    np.testing.assert_allclose(got[-1], np.trace(f.cov[-1, :, :3, :3], axis1=-2, axis2=-1),
                               rtol=1e-8)


def test_per_satellite_pcrb_input_is_the_range_model(small_problem):
    # the bound used by the harness is the per-satellite PCRB of the model's ranges
    pb = small_problem()
    s = pb.model
    fim = per_satellite_fim(s, pb.nominal.r_m)
    b = per_satellite_pcrb(s.t_s, step_transition_matrices(pb.nominal.stm), fim,
                           J0=np.linalg.inv(pb.P0))
    np.testing.assert_allclose(compute_bounds(pb, ("per_satellite",))["per_satellite"],
                               np.trace(b.cov[..., :3, :3], axis1=-2, axis2=-1), rtol=1e-12)


def test_incremental_smoother_newest_state_has_the_joint_filtering_bound(small_problem):
    from dyncrb.estimation.factor_graph import incremental_smoother

    pb = small_problem(q_m2_s3=1e-6)
    truth, meas, x0 = trial_truth_and_measurements(pb, 0)
    rec = incremental_smoother(pb.model, x0, pb.P0, meas, q_m2_s3=1e-6, truth=truth,
                               lag_epochs=4)
    bound = compute_bounds(pb, ("joint",))["joint"]
    # marginalised factors keep their old linearisation points; at 30 m errors the covariance
    # of the newest states agrees with the bound to the same level as the joint EKF's
    np.testing.assert_allclose(rec.trace_pos[-1], bound[-1], rtol=5e-3)
    assert 0.3 < np.mean(rec.nees[-5:]) / rec.dof < 3.0


def test_incremental_smoother_refuses_deterministic_dynamics(small_problem):
    from dyncrb.estimation.factor_graph import incremental_smoother

    pb = small_problem()
    _, meas, x0 = trial_truth_and_measurements(pb, 0)
    with pytest.raises(ValueError, match="q > 0"):
        incremental_smoother(pb.model, x0, pb.P0, meas, q_m2_s3=0.0)
    uneven = pb.model.subset(epochs=np.array([0, 1, 3]))
    with pytest.raises(ParameterError, match="fg-incremental needs a uniform time grid"):
        incremental_smoother(uneven, x0, pb.P0, meas, q_m2_s3=1e-6)


def test_smoothers_check_their_inputs_as_the_filters(small_problem):
    from dyncrb.estimation.factor_graph import run_smoother

    pb = small_problem()
    truth, meas, x0 = trial_truth_and_measurements(pb, 0)
    with pytest.raises(ParameterError, match="x0"):
        run_smoother("fg-batch", pb.model, x0[:-1], pb.P0, meas, q_m2_s3=0.0)
    with pytest.raises(ParameterError, match="truth"):
        run_smoother("fg-batch", pb.model, x0, pb.P0, meas, q_m2_s3=0.0, truth=truth[:-1])
    with pytest.raises(ParameterError, match=r"P0 has shape \(2, 6, 6\)"):
        run_smoother("fg-batch", pb.model, x0, np.stack([pb.P0] * 2), meas, q_m2_s3=0.0)


# --- the consistent decentralised filter (neighbourhood EKFs, covariance intersection) ---

def test_neighbour_table_lists_each_link_at_both_ends():
    from dyncrb.estimation.neighbourhood import neighbour_table

    links = np.array([[0, 1], [1, 2], [2, 0], [3, 1]])
    table, slot = neighbour_table(links, 5)
    assert table.shape == (5, 3)
    assert sorted(table[1][table[1] >= 0]) == [0, 2, 3]
    assert np.all(table[4] == -1)
    for a, (i, j) in enumerate(links):
        assert table[i, slot[a, 0]] == j
        assert table[j, slot[a, 1]] == i


def test_intersection_restart_bounds_any_joint_covariance(small_problem):
    # covariance intersection: blockdiag(P_s / w_s) >= any joint with those marginals
    from dyncrb.estimation.neighbourhood import NeighbourhoodEKF

    pb = small_problem(anchored=False)
    f = NeighbourhoodEKF(pb.model, self_weight=0.3, restart="intersection")
    n = pb.model.n_sats
    members = np.concatenate([[0], f.table[0][f.table[0] >= 0]])
    rng = np.random.default_rng(11)
    for _ in range(20):
        A = rng.standard_normal((6 * members.size, 6 * members.size))
        A[:, :6] *= 10.0  # strongly correlated, unequal scales
        M = A @ A.T
        P = np.broadcast_to(np.eye(6), (n, 6, 6)).copy()
        for b, s in enumerate(members):
            P[s] = M[6 * b:6 * b + 6, 6 * b:6 * b + 6]
        Pa = f._restart(P, first=False)[0]
        D = Pa[:M.shape[0], :M.shape[0]] - M
        assert np.linalg.eigvalsh(0.5 * (D + D.T)).min() > -1e-9 * np.abs(M).max()
    # the first window keeps the (independent) priors as they are
    Pa = f._restart(P, first=True)[0]
    np.testing.assert_allclose(Pa[:6, :6], P[0])


def _fused(f, Pa, nbrs, e):
    """Satellite 0's joint state after ``f._fuse`` with errors ``e`` (own joint state, then the
    neighbours' own states) and every other state zero."""
    n, S = f.table.shape
    D = 6 * (1 + S)
    xo, xn = np.zeros((n, 6)), np.zeros((n, S, 6))
    xo[0] = e[:6]
    xn[0] = e[6:D].reshape(S, 6)
    for b, j in enumerate(nbrs):
        xo[j] = e[D + 6 * b:D + 6 * b + 6]
    a, c, P = f._fuse(xo, xn, Pa)
    return np.concatenate([a[0], c[0].ravel()]), P[0]


def test_fusion_restart_is_consistent_for_any_cross_correlation(small_problem):
    # covariance intersection of the joint state with each neighbour's broadcast estimate:
    # the fused estimate is linear in the errors, e_f = T e; for any joint covariance M of
    # (own joint state, neighbours' estimates) with the filters' marginals, T M T^T <= P_f
    from dyncrb.estimation.neighbourhood import _STALE, NeighbourhoodEKF

    pb = small_problem(anchored=False)
    f = NeighbourhoodEKF(pb.model, restart="fusion")
    n, S = f.table.shape
    nbrs = f.table[0][f.table[0] >= 0]
    slots = np.flatnonzero(f.table[0] >= 0)
    D = 6 * (1 + S)
    rng = np.random.default_rng(12)
    for trial in range(10):
        m = D + 6 * nbrs.size  # sat 0's joint state, then its neighbours' own states
        A = rng.standard_normal((m, m)) * rng.uniform(1.0, 30.0, m)
        M = A @ A.T
        if trial % 2:  # a neighbour's copy and its own estimate nearly the same error
            M[D:D + 6, D:D + 6] = M[6:12, 6:12] + 1e-3 * np.eye(6)
        Pa = np.broadcast_to(np.eye(D), (n, D, D)).copy()
        Pa[0] = M[:D, :D]
        for b, j in enumerate(nbrs):
            Pa[j, :6, :6] = M[D + 6 * b:D + 6 * b + 6, D + 6 * b:D + 6 * b + 6]
        base, P_f = _fused(f, Pa, nbrs, np.zeros(m))
        T = np.stack([_fused(f, Pa, nbrs, e)[0] - base for e in np.eye(m)], axis=1)
        # only the used slots are fused; unused ones keep their (arbitrary) blocks
        keep = np.concatenate([np.arange(6)] + [6 * (1 + s) + np.arange(6) for s in slots])
        true = (T @ M @ T.T)[np.ix_(keep, keep)]
        gap = P_f[np.ix_(keep, keep)] - true
        assert np.linalg.eigvalsh(0.5 * (gap + gap.T)).min() > -1e-9 * np.abs(true).max()
        # where no copy is stale, it never loses own information (w = 1 is a candidate)
        stale = any(np.trace(M[6 * (1 + s):6 * (1 + s) + 3, 6 * (1 + s):6 * (1 + s) + 3])
                    > _STALE * np.trace(M[D + 6 * b:D + 6 * b + 3, D + 6 * b:D + 6 * b + 3])
                    for b, s in enumerate(slots))
        if not stale:
            assert np.linalg.slogdet(P_f[:6, :6])[1] <= np.linalg.slogdet(M[:6, :6])[1] + 1e-9


def test_one_window_of_a_linked_pair_is_the_centralised_ekf(small_problem):
    # two satellites, one link, no stations, no restart: each end's neighbourhood filter is the
    # joint EKF of the pair (up to the linear propagation of the copy's correction)
    from dyncrb.estimation.neighbourhood import NeighbourhoodEKF

    pb = small_problem(anchored=False, prior_sigma_m=100.0, prior_sigma_m_s=0.1)
    s = pb.model
    a = int(np.argmax(s.link_active.sum(axis=0)))
    pair = s.links[a]
    sched = s.subset(sats=pair)
    assert sched.links.tolist() == [[0, 1]]
    truth = pb.nominal.states()[:, pair]
    g = trial_generators(1, 0)
    meas = sched.simulate(truth[..., :3], rng_isl=g["isl"], rng_gs=g["gs"])
    x0 = truth[0] + g["prior"].standard_normal((2, 6)) * np.sqrt(np.diag(pb.P0))
    ref = JointEKF(sched).run(x0, pb.P0, meas, truth=truth)
    got = NeighbourhoodEKF(sched, window_epochs=10_000).run(x0, pb.P0, meas, truth=truth)
    # the copy's STM is taken on the frozen reference, ~100 m from the estimate: relative
    # differences of order 100 m / 7000 km = 1.4e-5
    np.testing.assert_allclose(got.trace_pos, ref.trace_pos, rtol=1e-5)
    err = np.sqrt(ref.pos_err2)
    np.testing.assert_allclose(np.sqrt(got.pos_err2), err, rtol=1e-4, atol=1e-3)


@pytest.mark.parametrize("restart", ["fusion", "intersection"])
def test_consistent_local_filter_is_conservative_where_reff_is_not(small_problem, restart):
    from scipy.stats import chi2

    from dyncrb.estimation.neighbourhood import NeighbourhoodEKF

    pb = small_problem()
    n_tr = 4
    nees, err0, err1, nees_reff = [], [], [], []
    for k in range(n_tr):
        truth, meas, x0 = trial_truth_and_measurements(pb, k)
        rec = NeighbourhoodEKF(pb.model, window_epochs=5, restart=restart).run(
            x0, pb.P0, meas, truth=truth)
        nees.append(rec.nees_pos)
        err0.append(rec.pos_err2[0].mean())
        err1.append(rec.pos_err2[-1].mean())
        reff = LocalEKF(pb.model, neighbours="reff").run(x0, pb.P0, meas, truth=truth)
        nees_reff.append(reff.nees_pos[-1] / reff.dof_pos)
    dof = n_tr * rec.dof_pos
    # the NEES summed over trials at each epoch stays below its 99.9 % chi-square quantile
    assert np.all(np.sum(nees, axis=0) < chi2.ppf(0.999, dof))
    assert np.mean(err1) < 0.5 * np.mean(err0)  # and the errors come down: it is stable
    assert min(nees_reff) > 100.0  # the R_eff variant claims far more than it knows


def test_second_order_range_terms_match_monte_carlo():
    # a 390-km cross-plane link with kilometre errors: E|d| and var|d| by sampling
    from dyncrb.estimation.neighbourhood import range_second_order

    rng = np.random.default_rng(8)
    d0 = np.array([390e3, 0.0, 0.0])
    A = rng.standard_normal((3, 3)) * 4000.0
    P = A @ A.T
    samples = np.linalg.norm(d0 + rng.multivariate_normal(np.zeros(3), P, 400_000), axis=1)
    u = d0 / np.linalg.norm(d0)
    bias, extra = range_second_order(u[None], np.array([390e3]), P[None])
    se_mean = samples.std() / np.sqrt(samples.size)
    assert bias[0] > 8 * se_mean  # the term is resolved by the sample
    assert abs(samples.mean() - 390e3 - bias[0]) < 4 * se_mean
    var = u @ P @ u + extra[0]
    assert abs(samples.var() / var - 1) < 4 * np.sqrt(2 / samples.size) + 1e-3


def test_local_ekf_points_to_the_consistent_filter(small_problem):
    from dyncrb._validation import ParameterError

    with pytest.raises(ParameterError, match="NeighbourhoodEKF"):
        LocalEKF(small_problem().model, neighbours="consistent")

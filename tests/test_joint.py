"""Joint and per-satellite PCRB on a small Walker shell: exact paths, orderings, gauge."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from dyncrb import ParameterError
from dyncrb.bounds.dynamic import per_satellite_pcrb
from dyncrb.bounds.fim import per_satellite_fim
from dyncrb.bounds.gauge import gauge_analysis
from dyncrb.bounds.joint import (
    joint_pcrb_dense,
    joint_pcrb_sparse,
    step_transition_matrices,
)
from dyncrb.bounds.pcrb import (
    covariance_bound,
    information_from_covariance,
    white_acceleration_factor,
)
from dyncrb.constellation import Constellation, WalkerShell, geodetic_to_ecef
from dyncrb.measurement import RangeModel
from dyncrb.propagation import initial_states, propagate_numerical
from dyncrb.propagation.frames import ecef_to_inertial
from dyncrb.topology import LinkConstraints, ground_visibility, link_mask, plus_grid_links

GAMMA = 0.298605  # 1/m^2
SIGMA = 1.0 / math.sqrt(GAMMA)  # m


def _case(j2: float | None = None, duration_s: float = 1800.0, step_s: float = 60.0):
    """Walker 100/10/1 over ``duration_s``; the anchorless range model with sigma SIGMA."""
    const = Constellation([WalkerShell(10, 10, 1, 550e3, math.radians(53.0))])
    r0, v0 = initial_states(const, "osculating")
    t = np.arange(0.0, duration_s, step_s)
    kw = {} if j2 is None else {"j2": j2}
    tr = propagate_numerical(r0, v0, t, with_stm=True, **kw)
    links = plus_grid_links(const)
    act, _ = link_mask(tr.r_m, links, LinkConstraints())
    model = RangeModel.from_arrays(t, links, act, const.n_sats, SIGMA)
    return const, t, tr, step_transition_matrices(tr.stm), model


@pytest.fixture(scope="module")
def case():
    return _case()


@pytest.fixture(scope="module")
def stations(case):
    """The anchored range model of ``case``: six stations, 10 deg mask."""
    _, t, tr, _, model = case
    lat = np.radians([40.0, -35.0, 10.0, 55.0, -20.0, 30.0])
    lon = np.radians([-100.0, 150.0, 20.0, -5.0, -60.0, 80.0])
    ecef = geodetic_to_ecef(lat, lon, np.zeros(6))
    up = ecef / np.linalg.norm(ecef, axis=1, keepdims=True)
    era = 7.292115e-5 * t
    vis = ground_visibility(tr.r_m, era, ecef, up, elevation_mask_rad=math.radians(10.0))
    return RangeModel.from_arrays(t, model.links, model.link_active, model.n_sats, SIGMA,
                                  gs_visible=vis, r_gs_m=ecef_to_inertial(ecef, era))


def test_sparse_equals_dense_anchored(case, stations):
    const, _t, tr, Phi, _ = case
    sp = joint_pcrb_sparse(const, stations, tr.r_m, tr.v_m_s, Phi)
    de = joint_pcrb_dense(stations, tr.r_m, tr.v_m_s, Phi)
    assert np.array_equal(sp.singular, de.singular)
    ok = ~sp.singular
    assert ok.sum() > 20
    assert_allclose(sp.cov[ok][..., :3, :3], de.cov[ok][..., :3, :3], rtol=1e-6,
                    atol=1e-9 * np.abs(de.cov[ok][..., :3, :3]).max())


def test_sparse_equals_dense_anchorless_gauge(case):
    const, _t, tr, Phi, model = case
    sp = joint_pcrb_sparse(const, model, tr.r_m, tr.v_m_s, Phi, gauge="rotation_z")
    de = joint_pcrb_dense(model, tr.r_m, tr.v_m_s, Phi, gauge="rotation_z")
    assert np.array_equal(sp.singular, de.singular)  # one rule (pcrb.SINGULAR_RCOND)
    ok = ~sp.singular & ~de.singular
    assert ok[-10:].all()
    # the weak x/y-rotation modes (scaled eigenvalues ~1e-10 of the largest) cost digits:
    # both paths agree to the conditioning, ~1e-5
    assert_allclose(sp.position_rcrb_m()[ok], de.position_rcrb_m()[ok], rtol=1e-4)
    # without a gauge the anchorless absolute bound is infinite (rotation about z)
    sp0 = joint_pcrb_sparse(const, model, tr.r_m, tr.v_m_s, Phi)
    assert sp0.singular.all()
    assert np.isinf(sp0.position_rcrb_m()).all()


def test_sparse_rejects_a_weak_mode_as_gauge(case):
    const, _t, tr, Phi, model = case
    with pytest.raises(ParameterError, match="not a gauge"):
        joint_pcrb_sparse(const, model, tr.r_m, tr.v_m_s, Phi, gauge="rotations")


@pytest.mark.parametrize("q", [0.0, 1e-10])
def test_joint_bound_dominates_per_satellite_bound(case, stations, q):
    # Loewner order on every satellite's position block: neighbours known is optimistic
    const, t, tr, Phi, _ = case
    G = white_acceleration_factor(60.0, q)
    F = per_satellite_fim(stations, tr.r_m)
    P0 = np.diag([1e6] * 3 + [1.0] * 3)  # 1 km, 1 m/s prior
    J0 = np.broadcast_to(information_from_covariance(P0), (const.n_sats, 6, 6))
    ps = per_satellite_pcrb(t, Phi, F, G=G, J0=J0)
    de = joint_pcrb_dense(stations, tr.r_m, tr.v_m_s, Phi, G_sat=G, J0_diag=J0)
    for k in (5, 15, len(t) - 1):
        diff = de.cov[k, :, :3, :3] - ps.cov[k, :, :3, :3]
        scale = np.abs(de.cov[k, :, :3, :3]).max()
        assert np.linalg.eigvalsh(diff).min() > -1e-9 * scale
    assert np.all(de.position_rcrb_m()[-1] > ps.position_rcrb_m()[-1])


def test_anchored_below_anchorless_per_satellite(case, stations):
    _const, t, tr, Phi, model = case
    free = per_satellite_pcrb(t, Phi, per_satellite_fim(model, tr.r_m))
    anch = per_satellite_pcrb(t, Phi, per_satellite_fim(stations, tr.r_m))
    ok = ~free.singular & ~anch.singular
    d = free.cov[ok] - anch.cov[ok]
    assert np.linalg.eigvalsh(d).min() > -1e-8 * np.abs(free.cov[ok]).max()


def test_bound_falls_as_gamma_grows(case):
    const, t, tr, Phi, model = case
    b = []
    for g in (GAMMA, 4 * GAMMA):
        m = RangeModel.from_arrays(t, model.links, model.link_active, model.n_sats,
                                   1.0 / math.sqrt(g))
        b.append(joint_pcrb_sparse(const, m, tr.r_m, tr.v_m_s, Phi,
                                   gauge="rotation_z").position_rcrb_m()[-1])
    # Q = 0 and a flat prior: J is proportional to gamma, the bound to 1/sqrt(gamma)
    assert_allclose(b[1], b[0] / 2, rtol=1e-4)
    G = white_acceleration_factor(60.0, 1e-10)
    F1 = per_satellite_fim(model, tr.r_m)
    p1 = per_satellite_pcrb(t, Phi, F1, G=G).position_rcrb_m()[-1]
    p2 = per_satellite_pcrb(t, Phi, 4 * F1, G=G).position_rcrb_m()[-1]
    assert np.all(p2 < p1)


def test_no_measurements_gives_propagated_prior(case):
    const, t, tr, Phi, _model = case
    P0 = np.diag([1e4, 2e4, 3e4, 1.0, 2.0, 0.5])
    zero = np.zeros((t.size, const.n_sats, 3, 3))
    ps = per_satellite_pcrb(t, Phi, zero, J0=information_from_covariance(P0))
    k = t.size - 1
    stm = tr.stm[k]
    expect = stm @ P0 @ np.swapaxes(stm, -1, -2)
    assert_allclose(ps.cov[k], expect, rtol=1e-7, atol=1e-9 * np.abs(expect).max())
    assert_allclose(covariance_bound(ps.information[k])[0], expect, rtol=1e-7,
                    atol=1e-9 * np.abs(expect).max())


@pytest.mark.parametrize(("j2", "n_weak", "expect"),
                         [(None, 1, ["rotation_z"]),
                          (0.0, 3, ["rotation_x", "rotation_y", "rotation_z"])])
def test_gauge_modes_over_one_orbit(j2, n_weak, expect):
    # anchorless, one orbit: with J2 the weakest mode is the rotation about z; with two-body
    # dynamics the three weakest span all three rotations; translations are observable
    const, _t, tr, Phi, model = _case(j2=j2, duration_s=5730.0, step_s=60.0)
    jb = joint_pcrb_sparse(const, model, tr.r_m, tr.v_m_s, Phi,
                           gauge="rotation_z" if n_weak == 1 else "rotations",
                           keep_final_information=True)
    ga = gauge_analysis(jb.final_information, tr.r_m[-1], tr.v_m_s[-1])
    sub = ga["subspace_overlap"][f"weakest_{n_weak}"]
    for name in expect:
        assert sub[name] > 0.99
    for name in ("translation_x", "translation_y", "translation_z"):
        assert ga["subspace_overlap"]["weakest_3"][name] < 1e-3
    if n_weak == 1:
        assert ga["overlap"]["rotation_z"][0] > 0.99
        # the rotations about x and y are the next, weak but observable, modes
        assert ga["eigenvalues_rel"][1] > 1e3 * abs(ga["eigenvalues_rel"][0])


def _max_rel(a, b):
    ra, rb = a.position_rcrb_m(), b.position_rcrb_m()
    fin = np.isfinite(ra)
    assert np.array_equal(fin, np.isfinite(rb))
    return float((np.abs(rb[fin] - ra[fin]) / ra[fin]).max())


@pytest.mark.parametrize("q", [0.0, 1e-6])
@pytest.mark.parametrize("prior", ["flat", "finite"])
def test_covariance_form_equals_information_form_anchored(case, stations, q, prior):
    # the fast covariance-form path against the information-form reference, from the epoch
    # at which it takes over (the information must be well conditioned by then)
    _, _, tr, Phi, _ = case
    n = tr.r_m.shape[1]
    G = white_acceleration_factor(60.0, q) if q else None
    J0 = None if prior == "flat" else np.broadcast_to(
        np.diag([1e-6] * 3 + [1.0] * 3), (n, 6, 6)).copy()
    kw = {"G_sat": G, "J0_diag": J0}
    ref = joint_pcrb_dense(stations, tr.r_m, tr.v_m_s, Phi, method="information", **kw)
    fast = joint_pcrb_dense(stations, tr.r_m, tr.v_m_s, Phi, **kw)
    k0 = fast.info["covariance_from_epoch"]
    assert k0 is not None  # it did take over ...
    assert k0 < len(tr.r_m) - 5  # ... with epochs to spare
    assert ref.info["covariance_from_epoch"] is None
    assert _max_rel(ref, fast) < 1e-8
    np.testing.assert_allclose(fast.final_information, ref.final_information,
                               rtol=0, atol=1e-7 * np.abs(ref.final_information).max())


@pytest.mark.parametrize("q", [0.0, 1e-6])
def test_covariance_form_of_the_anchorless_relative_bound(q):
    # without stations the rotation about z is exactly unobservable with J2; the covariance
    # form carries the projected covariance, J^+.  The information stays ill conditioned
    # (weak x/y rotations), so the reference is accurate only to the rounding over its
    # condition: the two forms must agree as well as the reference agrees with itself when
    # the satellites are numbered in another order
    _, _, tr, Phi, model = _case(j2=1.08262668e-3)
    G = white_acceleration_factor(60.0, q) if q else None
    kw = {"G_sat": G, "gauge": "rotation_z"}
    ref = joint_pcrb_dense(model, tr.r_m, tr.v_m_s, Phi, method="information", **kw)
    fast = joint_pcrb_dense(model, tr.r_m, tr.v_m_s, Phi, **kw)
    k0 = fast.info["covariance_from_epoch"]
    assert k0 is not None
    perm = np.random.default_rng(1).permutation(model.n_sats)
    back = np.argsort(perm)
    other = joint_pcrb_dense(model.subset(sats=perm), tr.r_m[:, perm], tr.v_m_s[:, perm],
                             Phi[:, perm], method="information", **kw)
    ra, rf = ref.position_rcrb_m()[k0:], fast.position_rcrb_m()[k0:]
    ro = other.position_rcrb_m()[k0:, back]
    self_noise = np.max(np.abs(ro - ra) / ra)
    assert np.max(np.abs(rf - ra) / ra) <= 3.0 * max(self_noise, 1e-12)
    assert np.max(np.abs(rf[-1] - ra[-1]) / ra[-1]) < 1e-5


@pytest.mark.parametrize(("d", "with_phi", "with_g"),
                         [(6, True, True), (8, True, True), (6, False, True), (6, True, False)])
def test_dense_information_prediction_against_the_formula(d, with_phi, with_g):
    # (F J^-1 F^T + G G^T)^-1 for block-diagonal F and G, in place kernels against the
    # explicit dense formula (invertible J), and J itself unchanged
    from dyncrb.bounds.joint import _predict_dense_blockdiag

    rng = np.random.default_rng(d)
    n = 25
    N = d * n
    A = rng.standard_normal((N, N))
    J = A @ A.T + N * np.eye(N)
    J0 = J.copy()
    Phi = rng.standard_normal((n, d, d)) + 3 * np.eye(d) if with_phi else None
    G = rng.standard_normal((d, 3)) * 0.3 if with_g else None
    F = np.eye(N) if Phi is None else np.zeros((N, N))
    Gf = np.zeros((N, 3 * n))
    for i in range(n):
        if Phi is not None:
            F[d * i:d * i + d, d * i:d * i + d] = Phi[i]
        if G is not None:
            Gf[d * i:d * i + d, 3 * i:3 * i + 3] = G
    ref = np.linalg.inv(F @ np.linalg.inv(J) @ F.T + Gf @ Gf.T)
    got = _predict_dense_blockdiag(J, Phi, G)
    assert_allclose(got, ref, rtol=0, atol=1e-9 * np.abs(ref).max())
    assert np.array_equal(got, got.T)
    assert np.array_equal(J, J0)


def test_dense_kernels_against_numpy():
    from dyncrb.bounds import dense_kernels as K

    rng = np.random.default_rng(0)
    n = 40
    N = 6 * n
    A = rng.standard_normal((N, N))
    P = A @ A.T + N * np.eye(N)
    Phi = rng.standard_normal((n, 6, 6)) + 3 * np.eye(6)
    F = np.zeros((N, N))
    for i in range(n):
        F[6 * i:6 * i + 6, 6 * i:6 * i + 6] = Phi[i]
    P1 = P.copy()
    K.congruence_blockdiag(P1, Phi, chunk=7)
    assert_allclose(P1, F @ P @ F.T, rtol=0, atol=1e-13 * np.abs(P1).max())
    # 8 x 8 blocks (clock states)
    Phi8 = rng.standard_normal((30, 8, 8)) + 3 * np.eye(8)
    F8 = np.zeros((240, 240))
    for i in range(30):
        F8[8 * i:8 * i + 8, 8 * i:8 * i + 8] = Phi8[i]
    P8 = P[:240, :240].copy()
    K.congruence_blockdiag(P8, Phi8, chunk=7)
    assert_allclose(P8, F8 @ P[:240, :240] @ F8.T, rtol=0, atol=1e-13 * np.abs(P8).max())
    U, _ = np.linalg.qr(rng.standard_normal((N, 2)))
    P2 = P.copy()
    K.project_out(P2, U)
    Pi = np.eye(N) - U @ U.T
    assert_allclose(P2, Pi @ P @ Pi, rtol=0, atol=1e-13 * np.abs(P2).max())
    m = 70
    sa = rng.integers(0, n, m)
    sb = rng.integers(-1, n, m)
    sb[sb == sa] = -1  # stations where the two ends would coincide
    u = rng.standard_normal((m, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    var = rng.uniform(1.0, 3.0, m)
    H = np.zeros((m, N))
    for row in range(m):
        H[row, 6 * sa[row]:6 * sa[row] + 3] += u[row]
        if sb[row] >= 0:
            H[row, 6 * sb[row]:6 * sb[row] + 3] -= u[row]
    expect = np.linalg.inv(np.linalg.inv(P) + H.T @ np.diag(1.0 / var) @ H)
    P3 = P.copy()
    K.range_update(P3, sa, sb, u, var)
    assert_allclose(P3, expect, rtol=0, atol=1e-11 * np.abs(expect).max())
    assert np.array_equal(P3, P3.T)


def test_dense_method_is_checked(case):
    _, _, tr, Phi, model = case
    with pytest.raises(ParameterError, match="method = 'bogus'"):
        joint_pcrb_dense(model, tr.r_m, tr.v_m_s, Phi, method="bogus")


@pytest.mark.parametrize("interrupt_at", [4, 20])  # in the information form, in the covariance
def test_dense_checkpoint_resumes_an_interrupted_run(case, stations, tmp_path, interrupt_at):
    _, _, tr, Phi, _ = case
    G = white_acceleration_factor(60.0, 1e-6)
    args = (stations, tr.r_m, tr.v_m_s, Phi)
    whole = joint_pcrb_dense(*args, G_sat=G)
    assert 4 < whole.info["covariance_from_epoch"] < 20
    path = tmp_path / "bound.npz"

    def stop(k, n):
        if k == interrupt_at:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        joint_pcrb_dense(*args, G_sat=G, checkpoint=path, checkpoint_every=3, progress=stop)
    assert path.exists()
    done = []
    resumed = joint_pcrb_dense(*args, G_sat=G, checkpoint=path, checkpoint_every=3,
                               progress=lambda k, n: done.append(k))
    assert done[0] == 3 * (interrupt_at // 3) + 1  # nothing finished was computed again
    assert_allclose(resumed.cov, whole.cov, rtol=1e-12)
    assert resumed.info["covariance_from_epoch"] == whole.info["covariance_from_epoch"]
    assert_allclose(resumed.final_information, whole.final_information, rtol=1e-12)
    # a finished run returns from its checkpoint; other inputs are refused
    again = joint_pcrb_dense(*args, G_sat=G, checkpoint=path, progress=lambda k, n: done.append(-k))
    assert all(d > 0 for d in done)  # no epoch was computed again
    assert_allclose(again.cov, whole.cov, rtol=1e-12)
    with pytest.raises(ParameterError, match="other inputs"):
        joint_pcrb_dense(*args, G_sat=2.0 * G, checkpoint=path)


def test_dense_checkpoint_resumes_with_another_switch_threshold(case, stations, tmp_path):
    # the threshold acts only through the switch epoch: a checkpoint still in information
    # form resumes with a lower one (and switches at once), one that switched below a higher
    # threshold is refused
    _, _, tr, Phi, _ = case
    G = white_acceleration_factor(60.0, 1e-6)
    args = (stations, tr.r_m, tr.v_m_s, Phi)
    whole = joint_pcrb_dense(*args, G_sat=G)
    s = whole.info["covariance_from_epoch"]
    rc = np.asarray(whole.info["rcond_per_epoch"][:s + 1], dtype=float)
    path = tmp_path / "bound.npz"

    def stop(k, n):
        if k == s - 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        joint_pcrb_dense(*args, G_sat=G, checkpoint=path, checkpoint_every=1, progress=stop)
    low = float(rc[s - 3])  # reached before the checkpoint's last epoch
    resumed = joint_pcrb_dense(*args, G_sat=G, checkpoint=path, switch_rcond=low)
    assert resumed.info["covariance_from_epoch"] == s - 1  # the first epoch after the resume
    early = joint_pcrb_dense(*args, G_sat=G, switch_rcond=low)
    assert early.info["covariance_from_epoch"] == s - 3
    # the three paths agree to about the rounding over the threshold
    for other in (resumed, early):
        assert_allclose(other.cov, whole.cov, rtol=1e-16 / low * 1e3)
    # the finished checkpoint switched at epoch s - 1, below a threshold above rc[s - 1]
    with pytest.raises(ParameterError, match="switched to the covariance form at epoch"):
        joint_pcrb_dense(*args, G_sat=G, checkpoint=path, switch_rcond=float(rc[s - 1]) * 2)


def test_one_singular_rule_across_paths():
    # Walker 60/6/1 without stations at 10 s (flat prior): the information stays singular for
    # minutes and then nearly so (the x/y rotations are weak).  The banded, graph and dense
    # paths must call the same epochs singular and agree where they are not; before one rule
    # (an eigenvalue test of the scaled information), the banded path reported bounds from
    # 610 s and the dense one from 1270 s, 1.2 % apart where both were finite.
    from dyncrb.bounds.graph import joint_pcrb_graph

    const = Constellation([WalkerShell(6, 10, 1, 550e3, math.radians(53.0))])
    r0, v0 = initial_states(const, "osculating")
    t = np.arange(0.0, 1500.0, 10.0)
    tr = propagate_numerical(r0, v0, t, with_stm=True)
    links = plus_grid_links(const)
    act, _ = link_mask(tr.r_m, links, LinkConstraints())
    model = RangeModel.from_arrays(t, links, act, const.n_sats, SIGMA)
    Phi = step_transition_matrices(tr.stm)
    sp = joint_pcrb_sparse(const, model, tr.r_m, tr.v_m_s, Phi, gauge="rotation_z")
    de = joint_pcrb_dense(model, tr.r_m, tr.v_m_s, Phi, gauge="rotation_z")
    gr = joint_pcrb_graph(t, tr.r_m, tr.v_m_s, Phi, model.links,
                          *model.information_blocks(tr.r_m), gauge="rotation_z")
    assert de.singular[:100].all()  # the singular phase is long
    assert not de.singular[-20:].any()  # and ends inside the span
    assert np.array_equal(sp.singular, de.singular)
    assert np.array_equal(gr.singular, de.singular)
    ok = ~de.singular
    ref = de.position_rcrb_m()[ok]
    # at the threshold (scaled eigenvalue 1e-12) an inverse keeps about four digits
    assert_allclose(sp.position_rcrb_m()[ok], ref, rtol=1e-3)
    assert_allclose(gr.position_rcrb_m()[ok], ref, rtol=1e-3)

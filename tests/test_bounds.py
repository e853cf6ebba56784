"""Fisher information and instantaneous CRB: closed forms, properties, brute force, rank."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from dyncrb.bounds import (
    crb_neighbours_known,
    identifiability,
    joint_fim,
    per_satellite_fim,
    range_jacobian,
    rcrb_from_trace,
    trace_inverse_3x3,
)
from dyncrb.measurement import RangeModel
from dyncrb.propagation import initial_states, propagate_numerical
from dyncrb.topology import plus_grid_links

GAMMA = 298605.0e-6  # 1/m^2 (298605 km^-2: sigma = 1.83 m)


def _model(r, links, active, gamma=GAMMA, gs_visible=None, r_gs=None):
    """The range model of positions ``r`` (n_t, n, 3) with range information ``gamma``."""
    return RangeModel.from_arrays(np.arange(r.shape[0]) * 10.0, np.asarray(links), active,
                                  r.shape[1], 1.0 / math.sqrt(gamma), gs_visible=gs_visible,
                                  r_gs_m=r_gs)


def _fim(r, links, active, gamma=GAMMA, gs_visible=None, r_gs=None):
    return per_satellite_fim(_model(r, links, active, gamma, gs_visible, r_gs), r)


def _spd(rng, n):
    A = rng.normal(size=(n, 3, 3))
    return A @ np.swapaxes(A, -1, -2) + 0.1 * np.eye(3)


def test_orthogonal_links_closed_form():
    # three orthogonal unit links: F = gamma I, so sqrt(tr F^-1) = sqrt(3) sigma and the
    # per-axis convention gives exactly sigma
    r = np.array([[[0.0, 0, 0], [1e6, 0, 0], [0, 1e6, 0], [0, 0, 1e6]]])
    links = np.array([[0, 1], [0, 2], [0, 3]])
    F = _fim(r, links, np.ones((1, 3), bool))
    assert_allclose(F[0, 0], GAMMA * np.eye(3), rtol=1e-14)
    b = crb_neighbours_known(F[:, :1])
    sigma = 1 / math.sqrt(GAMMA)
    assert abs(sigma - 1.83) < 0.005
    assert_allclose(b.rcrb_m("total"), math.sqrt(3) * sigma, rtol=1e-12)
    assert_allclose(b.rcrb_m("per_axis"), sigma, rtol=1e-12)


def test_trace_inverse_matches_numpy(rng):
    F = _spd(rng, 200)
    tr, sing = trace_inverse_3x3(F)
    assert not sing.any()
    assert_allclose(tr, np.trace(np.linalg.inv(F), axis1=-2, axis2=-1), rtol=1e-10)


def test_singular_fim_gives_inf_with_flag():
    # two links only (coplanar): rank 2, no bound in the third direction
    r = np.array([[[0.0, 0, 0], [1e6, 0, 0], [0, 1e6, 0]]])
    F = _fim(r, np.array([[0, 1], [0, 2]]), np.ones((1, 2), bool))
    b = crb_neighbours_known(F)
    assert b.singular[0, 0]
    assert np.isinf(b.rcrb_m()[0, 0])
    # a satellite with no links at all
    F0 = np.zeros((2, 4, 3, 3))
    b0 = crb_neighbours_known(F0)
    assert b0.singular.all()
    assert np.isinf(b0.trace_crb_m2).all()


def test_unknown_convention_is_rejected():
    from dyncrb import ParameterError

    with pytest.raises(ParameterError, match="convention"):
        rcrb_from_trace(np.ones(3), "rms")


def _brute_force_fim(r, links, active, gamma, gs_triplets=None, r_gs=None):
    """The paper's equations written out, one satellite and one epoch at a time."""
    n_t, n, _ = r.shape
    F = np.zeros((n_t, n, 3, 3))
    for t in range(n_t):
        for i in range(n):
            neigh = []
            for k, (a, b) in enumerate(links):
                if active[t, k] and i in (a, b):
                    neigh.append(r[t, b if i == a else a])
            if gs_triplets is not None:
                for tt, s, g in zip(*gs_triplets, strict=True):
                    if tt == t and s == i:
                        neigh.append(r_gs[t, g])
            for xj in neigh:
                dx = r[t, i] - xj
                d2 = dx @ dx
                for p in range(3):
                    for q in range(3):
                        F[t, i, p, q] += gamma * dx[p] * dx[q] / d2
    return F


def test_vectorised_fim_matches_brute_force_loop(tiny_walker, rng):
    r0, v0 = initial_states(tiny_walker, "osculating")
    tr = propagate_numerical(r0, v0, np.array([0.0, 600.0, 1200.0]))
    links = plus_grid_links(tiny_walker)
    active = rng.random((3, links.shape[0])) < 0.8
    r_gs = rng.normal(size=(3, 2, 3)) * 6.4e6
    trip = (np.array([0, 1, 1, 2]), np.array([0, 3, 7, 19]), np.array([1, 0, 1, 0]))
    F = _fim(tr.r_m, links, active, gs_visible=trip, r_gs=r_gs)
    F_ref = _brute_force_fim(tr.r_m, links, active, GAMMA, trip, r_gs)
    assert_allclose(F, F_ref, rtol=1e-12, atol=1e-15)  # entries ~0.3 m^-2: eps-level atol
    tr_ref = np.array([[np.trace(np.linalg.inv(f)) if np.linalg.matrix_rank(f) == 3 else np.inf
                        for f in ft] for ft in F_ref])
    assert_allclose(crb_neighbours_known(F).trace_crb_m2, tr_ref, rtol=1e-9)


unit_vectors = st.lists(
    st.tuples(*[st.floats(-1, 1, allow_nan=False)] * 3).filter(
        lambda v: math.sqrt(sum(x * x for x in v)) > 0.1), min_size=1, max_size=8)


@settings(max_examples=40, deadline=None)
@given(vs=unit_vectors, extra=unit_vectors)
def test_fim_psd_and_adding_links_never_raises_the_bound(vs, extra):
    pts = np.array(vs) * 1e6
    more = np.array(extra) * 1e6
    r = np.concatenate([[np.zeros(3)], pts, more])[None]
    n1 = len(pts)
    links_a = np.array([[0, k + 1] for k in range(n1)])
    links_b = np.array([[0, k + 1] for k in range(n1 + len(more))])
    Fa = _fim(r, links_a, np.ones((1, n1), bool))[0, 0]
    Fb = _fim(r, links_b, np.ones((1, len(links_b)), bool))[0, 0]
    assert_allclose(Fa, Fa.T, atol=1e-15)
    assert np.linalg.eigvalsh(Fa).min() > -1e-12
    # Loewner order: F_b - F_a is PSD, so the bound with more links is no larger
    assert np.linalg.eigvalsh(Fb - Fa).min() > -1e-12
    ta, _ = trace_inverse_3x3(Fa)
    tb, _ = trace_inverse_3x3(Fb)
    assert tb <= ta * (1 + 1e-9) or np.isinf(ta)


@settings(max_examples=30, deadline=None)
@given(angles=st.tuples(*[st.floats(0, 2 * math.pi)] * 3),
       vs=unit_vectors.filter(lambda v: len(v) >= 3))
def test_bound_is_rotation_invariant(angles, vs):
    from scipy.spatial.transform import Rotation

    R = Rotation.from_euler("zyx", angles).as_matrix()
    pts = np.concatenate([[np.zeros(3)], np.array(vs) * 1e6])[None]
    links = np.array([[0, k + 1] for k in range(len(vs))])
    act = np.ones((1, len(vs)), bool)
    t1 = crb_neighbours_known(_fim(pts, links, act)).trace_crb_m2
    t2 = crb_neighbours_known(_fim(pts @ R.T, links, act)).trace_crb_m2
    if np.isfinite(t1[0, 0]) and t1[0, 0] < 1e6:
        assert_allclose(t2[:, :1], t1[:, :1], rtol=1e-6)


def test_bound_scales_with_gamma(tiny_walker):
    r0, _ = initial_states(tiny_walker, "osculating")
    links = plus_grid_links(tiny_walker)
    act = np.ones((1, links.shape[0]), bool)
    b1 = crb_neighbours_known(_fim(r0[None], links, act)).rcrb_m()
    b4 = crb_neighbours_known(_fim(r0[None], links, act, 4 * GAMMA)).rcrb_m()
    assert_allclose(b4, b1 / 2, rtol=1e-12)


def test_anchored_below_anchorless_loewner(tiny_walker, rng):
    r0, _ = initial_states(tiny_walker, "osculating")
    links = plus_grid_links(tiny_walker)
    act = np.ones((1, links.shape[0]), bool)
    F_free = _fim(r0[None], links, act)
    r_gs = rng.normal(size=(1, 3, 3)) * 6.4e6
    trip = (np.zeros(6, int), np.array([0, 0, 4, 9, 9, 9]), np.array([0, 1, 2, 0, 1, 2]))
    F_anch = _fim(r0[None], links, act, gs_visible=trip, r_gs=r_gs)
    # the stations add their own information to the links'
    assert_allclose(F_anch - F_free, _fim(r0[None], links, np.zeros_like(act),
                                          gs_visible=trip, r_gs=r_gs), rtol=1e-12, atol=1e-15)
    C_free = np.linalg.inv(F_free[0])
    C_anch = np.linalg.inv(F_anch[0])
    assert np.linalg.eigvalsh(C_free - C_anch).min() > -1e-9 * np.abs(C_free).max()
    assert np.all(crb_neighbours_known(F_anch).trace_crb_m2
                  <= crb_neighbours_known(F_free).trace_crb_m2 * (1 + 1e-12))


def test_joint_fim_blocks_and_gauge_null_space(tiny_walker):
    r0, _ = initial_states(tiny_walker, "osculating")
    links = plus_grid_links(tiny_walker)
    n = tiny_walker.n_sats
    act = np.ones((1, links.shape[0]), bool)
    J = joint_fim(_model(r0[None], links, act), 0, r0).toarray()
    F = _fim(r0[None], links, act)[0]
    # the diagonal blocks of the joint FIM are the paper's per-satellite FIMs
    for i in range(n):
        assert_allclose(J[3 * i:3 * i + 3, 3 * i:3 * i + 3], F[i], rtol=1e-13, atol=1e-15)
    # rigid translations and rotations are unobservable from ranges (anchorless)
    scale = np.abs(J).max()
    for e in np.eye(3):
        assert np.abs(J @ np.tile(e, n)).max() < 1e-12 * scale
        rot = np.cross(e, r0).ravel() / 7e6
        assert np.abs(J @ rot).max() < 1e-9 * scale


def test_identifiability_rank_matches_svd(tiny_walker, rng):
    r0, _ = initial_states(tiny_walker, "osculating")
    links = plus_grid_links(tiny_walker)
    Jr = range_jacobian(_model(r0[None], links, np.ones((1, links.shape[0]), bool)), 0, r0)
    info = identifiability(Jr)
    assert info["rank"] == np.linalg.matrix_rank(Jr.toarray())
    assert info["n_measurements"] == links.shape[0] == 40
    assert info["n_unknowns"] == 60
    # with stations: more rows than the 3 per satellite they can fix
    r_gs = rng.normal(size=(30, 3)) * 6.4e6
    pairs = (np.zeros(30, int), rng.integers(0, 20, 30), np.arange(30))
    Jg = range_jacobian(_model(r0[None], links, np.ones((1, links.shape[0]), bool),
                               gs_visible=pairs, r_gs=r_gs[None]), 0, r0)
    assert Jg.shape == (70, 60)
    assert identifiability(Jg)["rank"] == np.linalg.matrix_rank(Jg.toarray())


def test_joint_instantaneous_starlink_not_identifiable(starlink):
    # 3168 ranges for 4752 unknowns: at least 1584 unobservable directions at any instant
    r0, _ = initial_states(starlink, "osculating")
    links = plus_grid_links(starlink)
    model = _model(r0[None], links, np.ones((1, links.shape[0]), bool))
    info = identifiability(range_jacobian(model, 0, r0))
    assert info["n_measurements"] == 3168
    assert info["n_unknowns"] == 4752
    assert info["rank"] == 3168
    assert info["null_space_dim"] == 1584


def test_simulated_ranges_are_reproducible_and_have_sigma():
    from dyncrb.measurement import simulate_ranges

    d = np.full(200_000, 2.0e6)
    a = simulate_ranges(d, 1.83, rng=np.random.default_rng(7))
    b = simulate_ranges(d, 1.83, rng=np.random.default_rng(7))
    assert np.array_equal(a, b)
    # sample std of 2e5 draws: relative standard error 1/sqrt(2 n) = 0.16 %; 5 sigma
    assert abs(np.std(a - d) / 1.83 - 1) < 5 * (1 / math.sqrt(2 * d.size))
    assert abs(np.mean(a - d)) < 5 * 1.83 / math.sqrt(d.size)

"""Joint Q = 0 PCRB of any link graph (``joint_pcrb_graph``) against the dense exact path.

Every topology -- one +grid Walker shell, two shells without cross links, a shell with uneven
planes, a nearest-visible graph across two shells, a graph with an isolated satellite -- is
compared, anchored and anchorless, with a flat prior and with finite priors, against
``joint_pcrb_dense`` run on each connected component (the information is block diagonal over
components, and the gauge is per component), to < 1e-8 relative on every 6 x 6 diagonal block
at every epoch where both are finite, with equal singular flags.

The cases are chosen well conditioned so that 1e-8 tests the algorithm, not float64: shells at
1000-1300 km (dense enough for line of sight), 300 s steps, J2 a hundred times the Earth's (the
rotations about x and y, observed only through J2, otherwise make the anchorless information's
scaled condition number 1e9-1e13 and both exact paths agree only to 1e-5; the rotation about z
stays exactly unobservable for any J2), and station ranges ten times as precise as the links.

Known limit (studies/accuracy_graph_joint.py, against a longdouble reference from the same
float64 inputs): in the anchorless flat-prior cases the first invertible epoch (k = 2: three
range epochs over 600 s; x/y rotations and translations seen only through the dynamics) has a
scaled condition number of 5.4e8, not below 1e8 as assumed above.  There both float64 paths
are 1e-9 to 9e-9 off the accurate bound (either sign; 1-ulp perturbations of the scaled J alone
move it by 1.3e-9), so graph and dense differ by up to ~1.4e-8 (two_shells).  From k = 3 on
both agree with the reference to ~1e-11.  So at that one epoch of those cases the comparison
is held to the float64 limit of its conditioning, ``FIRST_EPOCH_RTOL`` (5.4e8 x 1.1e-16 =
6e-8, rounded up to 1e-7), and to 1e-8 everywhere else.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
import scipy.sparse as sp
from numpy.testing import assert_allclose
from scipy.sparse import csgraph

from dyncrb import ParameterError
from dyncrb.bounds.banded import BlockTridiagonal, CyclicBlockTridiagonal
from dyncrb.bounds.graph import joint_pcrb_graph
from dyncrb.bounds.joint import joint_pcrb_dense, joint_pcrb_sparse, step_transition_matrices
from dyncrb.bounds.pcrb import covariance_bound, information_from_covariance
from dyncrb.constellation import Constellation, WalkerShell, geodetic_to_ecef
from dyncrb.measurement import RangeModel
from dyncrb.propagation import initial_states, propagate_numerical
from dyncrb.propagation.frames import ecef_to_inertial
from dyncrb.propagation.j2 import J2_EARTH
from dyncrb.topology import (
    LinkConstraints,
    ground_visibility,
    link_mask,
    nearest_visible_links,
    plus_grid_links,
)

SIGMA_M = 1.0 / math.sqrt(0.298605)  # the paper's gamma = 298605 km^-2 (sigma = 1.83 m)
SIGMA_GS_M = SIGMA_M / math.sqrt(10.0)  # station ranges 10x more informative
RTOL = 1e-8
#: the first invertible epoch of an unanchored flat-prior component: scaled condition 5.4e8,
#: float64 limit ~6e-8 (module docstring; studies/accuracy_graph_joint.py)
FIRST_EPOCH_RTOL = 1e-7
STEP_S = 300.0
N_T = 8
SHELL_A = WalkerShell(8, 8, 1, 1000e3, math.radians(53.0), name="A")
SHELL_B = WalkerShell(7, 7, 2, 1300e3, math.radians(70.0), raan0_rad=0.3, name="B")
LONE = WalkerShell(1, 1, 0, 1500e3, math.radians(30.0), raan0_rad=1.0, name="lone")


@dataclass
class Case:
    t: np.ndarray
    r: np.ndarray
    v: np.ndarray
    Phi: np.ndarray
    links: np.ndarray
    act: np.ndarray
    vis: tuple[np.ndarray, np.ndarray, np.ndarray]
    r_gs: np.ndarray
    levels: np.ndarray | None
    const: Constellation


def _build(shells, *, drop=(), topology="plus_grid") -> Case:
    const = Constellation(shells)
    r0, v0 = initial_states(const, "osculating")
    n0 = const.n_sats
    keep = np.setdiff1d(np.arange(n0), np.asarray(drop, dtype=int))
    t = np.arange(N_T) * STEP_S
    tr = propagate_numerical(r0[keep], v0[keep], t, with_stm=True, j2=100 * J2_EARTH)
    plane = np.concatenate([k * 1000 + sh.plane_slot()[0]
                            for k, sh in enumerate(const.shells)])[keep]
    if topology == "plus_grid":
        new = np.full(n0, -1)
        new[keep] = np.arange(keep.size)
        links = new[plus_grid_links(const)]
        links = links[(links >= 0).all(axis=1)]
    else:
        links = nearest_visible_links(tr.r_m[0], LinkConstraints(max_heads=4))
    act, _ = link_mask(tr.r_m, links, LinkConstraints())
    lat = np.radians([40.0, -35.0, 10.0, 55.0, -20.0, 30.0, 65.0, -60.0])
    lon = np.radians([-100.0, 150.0, 20.0, -5.0, -60.0, 80.0, 120.0, -150.0])
    ecef = geodetic_to_ecef(lat, lon, np.zeros(lat.size))
    up = ecef / np.linalg.norm(ecef, axis=1, keepdims=True)
    era = 7.292115e-5 * t
    vis = ground_visibility(tr.r_m, era, ecef, up, elevation_mask_rad=math.radians(10.0))
    return Case(t, tr.r_m, tr.v_m_s, step_transition_matrices(tr.stm), links, act, vis,
                ecef_to_inertial(ecef, era), plane, const)


@pytest.fixture(scope="module")
def cases():
    return {
        "walker": _build([SHELL_A]),
        "two_shells": _build([SHELL_A, SHELL_B]),
        "uneven": _build([SHELL_A], drop=[3, 17, 18, 40, 63]),
        "nearest": _build([SHELL_A, SHELL_B], topology="nearest"),
        "isolated": _build([SHELL_A, LONE]),
    }


def _components(n, links):
    adj = sp.csr_matrix((np.ones(len(links)), (links[:, 0], links[:, 1])), shape=(n, n))
    nc, lab = csgraph.connected_components(adj, directed=False)
    return [np.flatnonzero(lab == c) for c in range(nc)]


def _rotation_blind_prior(r, v):
    """Block-diagonal prior that carries no information on any rigid rotation about z."""
    u = np.concatenate([np.cross([0.0, 0.0, 1.0], r), np.cross([0.0, 0.0, 1.0], v)], axis=1)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    P0 = information_from_covariance(np.diag([1e4] * 3 + [1e-2] * 3))
    Pi = np.eye(6) - u[:, :, None] * u[:, None, :]
    return Pi @ P0 @ Pi


def _priors(case, prior):
    n = case.r.shape[1]
    if prior == "flat":
        return None
    if prior == "finite":
        return np.broadcast_to(information_from_covariance(np.diag([1e4] * 3 + [1e-2] * 3)),
                               (n, 6, 6)).copy()
    return _rotation_blind_prior(case.r[0], case.v[0])


def _model(case, anchored, *, links=None, act=None, n=None, vis=None):
    """The case's range model (stations only when ``anchored``)."""
    links = case.links if links is None else links
    act = case.act if act is None else act
    n = case.r.shape[1] if n is None else n
    vis = case.vis if vis is None else vis
    return RangeModel.from_arrays(case.t, links, act, n, SIGMA_M, sigma_gs_m=SIGMA_GS_M,
                                  gs_visible=vis if anchored else None,
                                  r_gs_m=case.r_gs if anchored else None)


def _lone_reference(case, sat, anchored, gauge, J0, has_anchor):
    """A satellite without links: its own 6 x 6 recursion, ``J^{-1}`` or, unanchored, the
    constrained ``Pi (Pi J Pi + u u^T)^{-1} Pi`` (the dense path's formula)."""
    D = _model(case, anchored).position_fim(case.r)
    J = np.zeros((6, 6)) if J0 is None else J0[sat].copy()
    out, sing = [], []
    for k in range(case.t.size):
        if k:
            Pinv = np.linalg.inv(case.Phi[k - 1, sat])
            J = Pinv.T @ J @ Pinv
        J[:3, :3] += D[k, sat]
        if gauge == "none" or has_anchor[k]:
            P, s = covariance_bound(J)
        else:
            u = np.concatenate([np.cross([0, 0, 1.0], case.r[k, sat]),
                                np.cross([0, 0, 1.0], case.v[k, sat])])
            u /= np.linalg.norm(u)
            Pi = np.eye(6) - np.outer(u, u)
            P, s = covariance_bound(Pi @ J @ Pi + np.outer(u, u))
            P = P if s else Pi @ P @ Pi
        out.append(P)
        sing.append(bool(s))
    return np.array(out), np.array(sing)


def _reference(case, anchored, gauge, J0, prior_anchors):
    """Dense exact path on every component; the gauge removed where it has no anchor."""
    n_t, n = case.r.shape[:2]
    cov = np.full((n_t, n, 6, 6), np.inf)
    sing = np.zeros((n_t, n), dtype=bool)
    relative = np.zeros((n_t, n), dtype=bool)
    for sats in _components(n, case.links):
        loc = np.full(n, -1)
        loc[sats] = np.arange(sats.size)
        lm = (loc[case.links] >= 0).all(axis=1)
        links = loc[case.links[lm]]
        seen = np.zeros(n_t, dtype=bool)
        ti, si, gi = case.vis
        m = loc[si] >= 0
        sub = _model(case, anchored, links=links, act=case.act[:, lm], n=sats.size,
                     vis=(ti[m], loc[si[m]], gi[m]))
        if anchored:
            seen[np.unique(ti[m])] = True
        has_anchor = np.maximum.accumulate(seen) | prior_anchors
        use_rel = ~has_anchor if gauge != "none" else np.zeros(n_t, dtype=bool)
        if sats.size == 1:
            c1, s1 = _lone_reference(case, sats[0], anchored, gauge, J0, has_anchor)
            cov[:, sats[0]] = np.where(s1[:, None, None], np.inf, c1)
            sing[:, sats[0]] = s1
            relative[:, sats[0]] = use_rel & ~s1
            continue
        args = (sub, case.r[:, sats], case.v[:, sats], case.Phi[:, sats])
        j0 = None if J0 is None else J0[sats]
        abs_ = joint_pcrb_dense(*args, J0_diag=j0)
        rel = joint_pcrb_dense(*args, J0_diag=j0, gauge=gauge) if gauge != "none" else abs_
        for k in range(n_t):
            src = rel if use_rel[k] else abs_
            cov[k, sats] = src.cov[k]
            sing[k, sats] = src.singular[k]
            relative[k, sats] = use_rel[k] and not src.singular[k]
    return cov, sing, relative


def _graph(case, anchored, gauge, J0, *, levels=True):
    D, L = _model(case, anchored).information_blocks(case.r)
    return joint_pcrb_graph(case.t, case.r, case.v, case.Phi, case.links, D, L, J0_diag=J0,
                            gauge=gauge, levels=case.levels if levels else None)


def _max_rel(a, b, ok):
    A, B = a[ok], b[ok]
    return float((np.linalg.norm(A - B, axis=(-2, -1))
                  / np.linalg.norm(B, axis=(-2, -1))).max())


SETUPS = [("anchored", "none", "flat"), ("anchored", "rotation_z", "flat"),
          ("anchored", "none", "finite"), ("anchorless", "rotation_z", "flat"),
          ("anchorless", "rotation_z", "finite"), ("anchorless", "rotation_z", "blind")]


@pytest.mark.parametrize("topology", ["walker", "two_shells", "uneven", "nearest", "isolated"])
@pytest.mark.parametrize(("anchoring", "gauge", "prior"), SETUPS)
def test_graph_equals_dense_on_every_component(cases, topology, anchoring, gauge, prior):
    case = cases[topology]
    assert case.act[0].all()  # components of the measured links = those of the candidates
    anchored = anchoring == "anchored"
    J0 = _priors(case, prior)
    ref, ref_sing, ref_rel = _reference(case, anchored, gauge, J0, prior == "finite")
    gr = _graph(case, anchored, gauge, J0)
    assert np.array_equal(gr.singular_sat, ref_sing)
    assert np.array_equal(gr.singular, ref_sing.any(axis=1))
    assert np.array_equal(gr.gauge_applied, ref_rel)
    ok = ~gr.singular_sat
    assert ok.sum() >= 0.5 * ok.size
    assert np.all(np.isinf(gr.cov[~ok]))
    first = np.zeros_like(ok)
    if prior == "flat" and gauge != "none":
        # the first epoch at which each relative bound is finite
        rel = ok & gr.gauge_applied
        k0 = np.argmax(rel, axis=0)
        cols = np.flatnonzero(rel.any(axis=0))
        first[k0[cols], cols] = True
        if first.any():
            assert _max_rel(gr.cov, ref, first) < FIRST_EPOCH_RTOL
    assert _max_rel(gr.cov, ref, ok & ~first) < RTOL


@pytest.mark.parametrize("anchoring", ["anchored", "anchorless"])
def test_cuthill_mckee_ordering_equals_plane_ordering(cases, anchoring):
    # the ordering changes the time, not the result
    case = cases["uneven"]
    anchored = anchoring == "anchored"
    gauge = "none" if anchored else "rotation_z"
    a = _graph(case, anchored, gauge, None, levels=True)
    b = _graph(case, anchored, gauge, None, levels=False)
    assert np.array_equal(a.singular_sat, b.singular_sat)
    ok = ~a.singular_sat
    assert _max_rel(a.cov, b.cov, ok) < RTOL


@pytest.mark.parametrize(("anchoring", "gauge"), [("anchored", "none"),
                                                  ("anchorless", "rotation_z")])
def test_graph_equals_plane_banded_sparse_path(cases, anchoring, gauge):
    case = cases["walker"]
    spr = joint_pcrb_sparse(case.const, _model(case, anchoring == "anchored"), case.r, case.v,
                            case.Phi, gauge=gauge)
    gr = _graph(case, anchoring == "anchored", gauge, None)
    assert np.array_equal(gr.singular, spr.singular)
    ok = ~gr.singular
    assert ok.sum() > 5
    assert _max_rel(gr.cov, spr.cov, np.broadcast_to(ok[:, None], gr.singular_sat.shape)) < RTOL


def test_lone_unanchored_satellite_is_singular_alone(cases):
    case = cases["isolated"]
    gr = _graph(case, False, "rotation_z", None)
    lone = case.r.shape[1] - 1
    assert gr.singular_sat[:, lone].all()
    assert np.isinf(gr.cov[:, lone]).all()
    assert not gr.singular_sat[-1, :lone].any()
    assert gr.gauge_applied[-1, :lone].all()
    # without a gauge every unanchored component is singular (rotation about z)
    assert _graph(case, False, "none", None).singular_sat.all()


def test_rotations_gauge_with_j2_is_rejected(cases):
    with pytest.raises(ParameterError, match="not a gauge"):
        _graph(cases["walker"], False, "rotations", None)


def test_input_errors(cases):
    case = cases["walker"]
    D, L = _model(case, False).information_blocks(case.r)
    args = (case.t, case.r, case.v, case.Phi, case.links, D, L)
    with pytest.raises(ParameterError, match="gauge"):
        joint_pcrb_graph(*args, gauge="spin")
    with pytest.raises(ParameterError, match="L_meas"):
        joint_pcrb_graph(*args[:6], L[:, :-1])
    with pytest.raises(ParameterError, match="same pair"):
        joint_pcrb_graph(*args[:4], np.concatenate([case.links, case.links[:1]]), D,
                         np.concatenate([L, L[:, :1]], axis=1))
    with pytest.raises(ParameterError, match="levels"):
        joint_pcrb_graph(*args, levels=np.zeros(3, dtype=int))


# ---- block-tridiagonal selected inversion ------------------------------------------------

@pytest.mark.parametrize("cyclic", [False, True])
def test_block_tridiagonal_of_uneven_blocks_inverts_exactly(cyclic):
    rng = np.random.default_rng(4)
    sizes = [3, 5, 2, 4, 6, 1]
    off = np.concatenate([[0], np.cumsum(sizes)])
    N, n = len(sizes), off[-1]
    A = np.zeros((n, n))
    for i in range(N):
        hi = off[min(i + 2, N)]
        A[off[i]:off[i + 1], off[i]:hi] = rng.normal(size=(sizes[i], hi - off[i]))
    if cyclic:
        A[off[0]:off[1], off[N - 1]:] = rng.normal(size=(sizes[0], sizes[-1]))
    A = np.triu(A)
    A = A + A.T + np.diag(np.abs(A).sum(0) + np.abs(A).sum(1) + 1.0)
    blk = [A[off[i]:off[i + 1], off[i]:off[i + 1]] for i in range(N)]
    up = [A[off[i]:off[i + 1], off[i + 1]:off[i + 2]] for i in range(N - 1)]
    f = BlockTridiagonal(blk, up, A[off[0]:off[1], off[N - 1]:] if cyclic else None)
    Ai = np.linalg.inv(A)
    for i, G in enumerate(f.inverse_diagonal_blocks()):
        assert_allclose(G, Ai[off[i]:off[i + 1], off[i]:off[i + 1]], atol=1e-14)
    b = rng.normal(size=(n, 2))
    assert_allclose(f.solve(b), np.linalg.solve(A, b), atol=1e-13)


def test_block_tridiagonal_equals_cyclic_class():
    rng = np.random.default_rng(5)
    N, b = 5, 12
    X = rng.normal(size=(N, b, b))
    diag = X @ np.swapaxes(X, -1, -2) + 8 * b * np.eye(b)
    up = rng.normal(size=(N - 1, b, b))
    corner = rng.normal(size=(b, b))
    ref = CyclicBlockTridiagonal(diag, up, corner).inverse_diagonal_blocks()
    got = BlockTridiagonal(list(diag), list(up), corner).inverse_diagonal_blocks(6)
    idx = np.arange(b // 6)
    ref6 = ref.reshape(N, b // 6, 6, b // 6, 6)[:, idx, :, idx, :].transpose(1, 0, 2, 3)
    assert_allclose(got, ref6.reshape(-1, 6, 6), rtol=1e-12, atol=1e-15)


# ---- nearest-visible topology ------------------------------------------------------------

def test_nearest_visible_links_respect_heads_range_and_sight(cases):
    r = cases["nearest"].r[0]
    c = LinkConstraints(max_heads=3, max_range_m=4000e3)
    links = nearest_visible_links(r, c)
    assert links.shape[0] > 0
    assert np.all(links[:, 0] < links[:, 1])
    assert np.array_equal(links, np.unique(links, axis=0))
    assert np.bincount(links.ravel(), minlength=r.shape[0]).max() <= 3
    act, length = link_mask(r[None], links, c)
    assert act.all()
    assert length.max() <= 4000e3
    # cross-shell links exist (shell A: the first 64 satellites)
    assert np.any((links[:, 0] < 64) & (links[:, 1] >= 64))
    # deterministic
    assert np.array_equal(links, nearest_visible_links(r, c))


def test_nearest_visible_matching_is_the_sequential_greedy():
    rng = np.random.default_rng(7)
    u = rng.normal(size=(300, 3))
    r = u / np.linalg.norm(u, axis=1, keepdims=True) * 7.0e6
    c = LinkConstraints(max_heads=4, max_range_m=2500e3)
    got = nearest_visible_links(r, c, candidates=12)
    from scipy.spatial import cKDTree

    from dyncrb.topology import line_of_sight
    _, nb = cKDTree(r).query(r, k=13)
    i = np.repeat(np.arange(300), 12)
    j = nb[:, 1:].ravel()
    pairs = np.unique(np.sort(np.stack([i, j], 1), axis=1), axis=0)
    d = np.linalg.norm(r[pairs[:, 0]] - r[pairs[:, 1]], axis=1)
    ok = (d <= 2500e3) & line_of_sight(r[pairs[:, 0]], r[pairs[:, 1]], c.earth_radius_m
                                       + c.grazing_height_m)
    pairs, d = pairs[ok], d[ok]
    used = np.zeros(300, dtype=int)
    keep = []
    for k in np.lexsort((pairs[:, 1], pairs[:, 0], d)):  # the sequential definition
        a, b = pairs[k]
        if used[a] < 4 and used[b] < 4:
            keep.append(pairs[k])
            used[a] += 1
            used[b] += 1
    assert np.array_equal(got, np.array(sorted(map(tuple, keep))))


def test_nearest_visible_input_errors():
    with pytest.raises(ParameterError, match="shape"):
        nearest_visible_links(np.zeros((2, 4, 3)), LinkConstraints())
    with pytest.raises(ParameterError, match="max_heads"):
        nearest_visible_links(np.zeros((4, 3)), LinkConstraints(), max_heads=-1)


def test_position_only_keeps_the_same_numbers(cases):
    case = cases["two_shells"]
    D, L = _model(case, True).information_blocks(case.r)
    args = (case.t, case.r, case.v, case.Phi, case.links, D, L)
    full = joint_pcrb_graph(*args, levels=case.levels)
    pos = joint_pcrb_graph(*args, levels=case.levels, position_only=True)
    assert pos.cov.shape == (*full.cov.shape[:2], 3, 3)
    np.testing.assert_array_equal(pos.cov, full.cov[..., :3, :3])
    np.testing.assert_array_equal(pos.position_rcrb_m(), full.position_rcrb_m())
    np.testing.assert_array_equal(pos.singular_sat, full.singular_sat)

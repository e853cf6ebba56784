"""Neighbour-only solvers (dyncrb.estimation.message_passing) on loopy linear-Gaussian graphs.

The graphs are tori of satellites (the +grid's topology) with 6 x 6 blocks.  The "range"
systems have the structure of the filter's information: a rank-one line-of-sight term per
link, ``[[G, -G], [-G, G]]`` in the position blocks, plus a prior; the "random" ones have
random PSD link terms.
"""

from __future__ import annotations

import numpy as np
import pytest

from dyncrb._validation import ParameterError
from dyncrb.estimation.message_passing import (
    BlockSparse,
    DirectedEdges,
    GaussianBP,
    gbp_solve,
    jacobi_sweep,
)


def _torus(P: int, S: int) -> np.ndarray:
    idx = lambda p, s: (p % P) * S + (s % S)
    return np.array([(idx(p, s), idx(p, s + 1)) for p in range(P) for s in range(S)]
                    + [(idx(p, s), idx(p + 1, s)) for p in range(P) for s in range(S)])


def _system(kind: str, P: int = 6, S: int = 5, seed: int = 0) -> BlockSparse:
    rng = np.random.default_rng(seed)
    links = _torus(P, S)
    n = P * S
    g = DirectedEdges.of(links, n)
    diag = np.zeros((n, 6, 6))
    off = np.zeros((links.shape[0], 6, 6))
    for e, (a, b) in enumerate(links):
        if kind == "range":
            u = rng.standard_normal(3)
            u /= np.linalg.norm(u)
            G = np.zeros((6, 6))
            G[:3, :3] = np.outer(u, u) / 1.83**2
        else:
            w = rng.standard_normal((2, 6))
            G = w.T @ w
        diag[a] += G
        diag[b] += G
        off[e] -= G
    for i in range(n):
        A = rng.standard_normal((6, 6))
        diag[i] += (1e-2 * A @ A.T + 1e-2 * np.eye(6)) if kind == "range" else (
            0.05 * A @ A.T + 0.05 * np.eye(6))
    return BlockSparse(g, diag, off)


def _marginals(Y: BlockSparse) -> np.ndarray:
    C = np.linalg.inv(Y.dense())
    n = Y.diag.shape[0]
    return np.array([C[6 * i:6 * i + 6, 6 * i:6 * i + 6] for i in range(n)])


@pytest.mark.parametrize("kind", ["range", "random"])
def test_block_matvec_is_the_dense_product(kind):
    Y = _system(kind)
    x = np.random.default_rng(1).standard_normal((Y.diag.shape[0], 6, 3))
    dense = Y.dense() @ x.reshape(-1, 3)
    np.testing.assert_allclose(Y.matvec(x).reshape(-1, 3), dense, rtol=1e-12, atol=1e-12)
    assert np.allclose(Y.dense(), Y.dense().T)


@pytest.mark.parametrize("kind", ["range", "random"])
def test_loopy_gbp_means_equal_the_centralised_solve(kind):
    Y = _system(kind)
    n = Y.diag.shape[0]
    h = np.random.default_rng(2).standard_normal((n, 6, 4))
    exact = np.linalg.solve(Y.dense(), h.reshape(-1, 4)).reshape(n, 6, 4)
    mean, _cov, _ = gbp_solve(Y, h, rounds=400)
    scale = np.abs(exact).max()
    assert np.abs(mean - exact).max() <= 1e-8 * scale
    # and not before convergence: 5 rounds are far from it (the test could fail)
    early, _, _ = gbp_solve(Y, h, rounds=5)
    assert np.abs(early - exact).max() > 1e-3 * scale


@pytest.mark.parametrize("kind", ["range", "random"])
def test_loopy_gbp_covariances_are_not_the_marginals(kind):
    """What GBP's belief covariances are on a loopy graph, against the exact marginals.

    Measured (6 x 5 torus, 400 rounds, seeds 0-2): the traces of the position blocks are
    0.957-1.031 of the exact ones on the range systems (mean 0.995-0.999) and 0.937-1.067 on
    the random ones: wrong by a few per cent, in both directions, satellite by satellite.  On
    the filter's own information the error is larger (``docs/distributed.md``).  The filter
    takes its covariance from replicas, not from GBP."""
    Y = _system(kind)
    n = Y.diag.shape[0]
    _, cov, _ = gbp_solve(Y, np.zeros((n, 6, 1)), rounds=400)
    exact = _marginals(Y)
    ratio = (np.trace(cov[:, :3, :3], axis1=1, axis2=2)
             / np.trace(exact[:, :3, :3], axis1=1, axis2=2))
    assert np.all(np.isfinite(ratio))
    assert np.abs(ratio - 1.0).max() > 0.02  # loopy: not the exact marginals
    assert ratio.min() < 1.0 < ratio.max()  # too small for some satellites, too large for others
    assert ratio.min() > 0.9
    assert ratio.max() < 1.1


def test_gbp_is_exact_on_a_tree_after_its_diameter():
    rng = np.random.default_rng(3)
    n = 8
    links = np.array([(i, i + 1) for i in range(n - 1)])  # a path: diameter 7
    g = DirectedEdges.of(links, n)
    diag = np.zeros((n, 6, 6))
    off = np.zeros((n - 1, 6, 6))
    for e, (a, b) in enumerate(links):
        w = rng.standard_normal((3, 6))
        G = w.T @ w
        diag[a] += G
        diag[b] += G
        off[e] -= G
    diag += 0.1 * np.eye(6)
    Y = BlockSparse(g, diag, off)
    h = rng.standard_normal((n, 6, 1))
    mean, cov, _ = gbp_solve(Y, h, rounds=n - 1)
    np.testing.assert_allclose(mean.reshape(-1), np.linalg.solve(Y.dense(), h.reshape(-1)),
                               rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(cov, _marginals(Y), rtol=1e-8, atol=1e-10)


def test_gbp_with_lost_messages_converges_to_the_same_means():
    Y = _system("random")
    n = Y.diag.shape[0]
    h = np.random.default_rng(4).standard_normal((n, 6, 1))
    exact = np.linalg.solve(Y.dense(), h.reshape(-1)).reshape(n, 6, 1)
    bp = GaussianBP(Y.edges, 6, 1)
    rng = np.random.default_rng(5)
    for _ in range(800):
        bp.round(Y, h, rng.random(2 * Y.edges.n_links) >= 0.3)  # 30 % of messages lost
    np.testing.assert_allclose(bp.means(Y, h), exact, atol=1e-8 * np.abs(exact).max())


def test_gbp_messages_transform_with_the_receivers_coordinates():
    # solving T^-T Y T^-1 x' = T^-T h gives x' = T x: messages transformed from the converged
    # ones must be a fixed point of the transformed system
    Y = _system("random")
    n = Y.diag.shape[0]
    rng = np.random.default_rng(6)
    h = rng.standard_normal((n, 6, 1))
    _, _, bp = gbp_solve(Y, h, rounds=400)
    T = np.eye(6) + 0.3 * rng.standard_normal((n, 6, 6))
    Ti = np.linalg.inv(T)
    a, b = Y.edges.links[:, 0], Y.edges.links[:, 1]
    Y2 = BlockSparse(Y.edges, np.swapaxes(Ti, 1, 2) @ Y.diag @ Ti,
                     np.swapaxes(Ti[a], 1, 2) @ Y.off @ Ti[b])
    h2 = np.swapaxes(Ti, 1, 2) @ h
    bp.transform(Ti)
    before = bp.means(Y2, h2)
    np.testing.assert_allclose(before, T @ bp_means_exact(Y, h), rtol=1e-7, atol=1e-9)
    bp.round(Y2, h2)
    np.testing.assert_allclose(bp.means(Y2, h2), before, rtol=1e-7, atol=1e-9)


def bp_means_exact(Y: BlockSparse, h: np.ndarray) -> np.ndarray:
    n = Y.diag.shape[0]
    return np.linalg.solve(Y.dense(), h.reshape(n * 6, -1)).reshape(n, 6, -1)


def test_jacobi_converges_on_the_range_system_but_slowly():
    Y = _system("range")
    n = Y.diag.shape[0]
    h = np.random.default_rng(7).standard_normal((n, 6, 1))
    exact = bp_means_exact(Y, h)
    x = np.zeros_like(h)
    Dinv = np.linalg.inv(Y.diag)
    errs = []
    for _ in range(2000):
        x = jacobi_sweep(Y, x, h, omega=0.7, diag_inv=Dinv)
        errs.append(np.linalg.norm(x - exact) / np.linalg.norm(exact))
    assert errs[-1] < errs[99] < errs[9] < 1.0  # monotone progress
    assert errs[-1] < 1e-3


def test_bad_links_are_refused_with_one_line():
    with pytest.raises(ParameterError, match=r"outside 0 \.\. 2"):
        DirectedEdges.of(np.array([[0, 3]]), 3)
    with pytest.raises(ParameterError, match="two different nodes"):
        DirectedEdges.of(np.array([[1, 1]]), 3)
    with pytest.raises(ParameterError, match="damping"):
        GaussianBP(DirectedEdges.of(np.array([[0, 1]]), 2), 6, 1, damping=1.0)

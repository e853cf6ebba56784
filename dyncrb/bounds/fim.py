"""Fisher information of time-of-arrival ranges.

For a range ``d_ij = ||x_i - x_j||`` with noise variance ``1/gamma`` the Fisher information on
the two positions is ``gamma u u^T`` on each diagonal block and ``-gamma u u^T`` off the
diagonal, with ``u = (x_i - x_j) / d_ij`` (the paper's eqs. with exponent s = 2).

* :func:`per_satellite_fim` -- the paper's 3x3 FIM of every satellite at every epoch with the
  positions of its neighbours (and stations) *known*: the sum of ``gamma u u^T`` over its active
  links and visible stations.
* :func:`joint_fim` -- the 3n x 3n FIM of all satellites at one epoch (sparse; satellite-major
  ordering x0 y0 z0 x1 ...), in which a range couples both ends of its link.
* :func:`range_jacobian` -- the sparse Jacobian of all ranges w.r.t. all positions, whose rank
  decides identifiability.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from dyncrb._typing import BoolArray, FloatArray, IntArray
from dyncrb._validation import check_range


def _unit(d: FloatArray) -> FloatArray:
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def per_satellite_fim(
    r_m: FloatArray,
    links: IntArray,
    active: BoolArray,
    gamma_per_m2: float,
    *,
    gs_visible: tuple[IntArray, IntArray, IntArray] | None = None,
    r_gs_m: FloatArray | None = None,
    gamma_gs_per_m2: float | None = None,
    chunk: int = 64,
) -> FloatArray:
    """The paper's per-satellite 3x3 FIM (neighbours' and stations' positions known).

    Parameters
    ----------
    r_m : ndarray, shape (n_times, n_sats, 3)
        Satellite positions [m].
    links : ndarray of int, shape (n_links, 2)
        Candidate inter-satellite links.
    active : ndarray of bool, shape (n_times, n_links)
        Which links measure at each epoch.
    gamma_per_m2 : float
        ``1 / sigma^2`` of an inter-satellite range [1/m^2] (> 0).
    gs_visible : tuple of int arrays, optional
        ``(t_idx, sat_idx, gs_idx)`` of visible station-satellite pairs (anchored case).
    r_gs_m : ndarray, shape (n_times, n_gs, 3), optional
        Station positions in the propagation frame [m].
    gamma_gs_per_m2 : float, optional
        Gamma of a station range; default ``gamma_per_m2``.
    chunk : int
        Epochs per block (memory ~ ``chunk * n_links * 9`` floats).

    Returns
    -------
    ndarray, shape (n_times, n_sats, 3, 3)
        Fisher information [1/m^2].

    .. math::

        \\mathbf F_i = \\gamma \\sum_{j \\in H(i)} \\mathbf u_{ij} \\mathbf u_{ij}^T
    """
    g = check_range("gamma_per_m2", gamma_per_m2, low=0.0, low_inclusive=False,
                    unit="1/m^2")
    n_t, n, _ = r_m.shape
    L = links.shape[0]
    M = sp.csr_matrix(
        (np.ones(2 * L), (links.T.ravel(), np.tile(np.arange(L), 2))), shape=(n, L)
    )
    F = np.empty((n_t, n, 9))
    for t0 in range(0, n_t, chunk):
        sl = slice(t0, min(t0 + chunk, n_t))
        u = _unit(r_m[sl, links[:, 1]] - r_m[sl, links[:, 0]])
        outer = (u[..., :, None] * u[..., None, :]).reshape(-1, L, 9)
        outer *= active[sl, :, None]
        k = outer.shape[0]
        X = outer.transpose(1, 0, 2).reshape(L, k * 9)
        F[sl] = (M @ X).reshape(n, k, 9).transpose(1, 0, 2)
    F *= g
    if gs_visible is not None and len(gs_visible[0]):
        if r_gs_m is None:
            raise ValueError("r_gs_m is required with gs_visible")
        gg = g if gamma_gs_per_m2 is None else check_range(
            "gamma_gs_per_m2", gamma_gs_per_m2, low=0.0, low_inclusive=False, unit="1/m^2")
        ti, si, gi = gs_visible
        u = _unit(r_m[ti, si] - r_gs_m[ti, gi])
        outer = (u[:, :, None] * u[:, None, :]).reshape(-1, 9)
        flat = ti * n + si
        add = np.stack(
            [np.bincount(flat, weights=outer[:, c], minlength=n_t * n) for c in range(9)], -1
        )
        F += gg * add.reshape(n_t, n, 9)
    return F.reshape(n_t, n, 3, 3)


def range_jacobian(
    r_m: FloatArray,
    links: IntArray,
    *,
    gs_pairs: tuple[IntArray, FloatArray] | None = None,
) -> sp.csr_matrix:
    """Jacobian of all ranges at one epoch w.r.t. all satellite positions (sparse).

    Parameters
    ----------
    r_m : ndarray, shape (n_sats, 3)
        Positions [m] at one epoch.
    links : ndarray of int, shape (n_links, 2)
        Active inter-satellite links.
    gs_pairs : (sat_idx, r_gs_m), optional
        Satellite index (n_gs_links,) and station position (n_gs_links, 3) of each station range.

    Returns
    -------
    scipy.sparse.csr_matrix, shape (n_links + n_gs_links, 3 n_sats)
        Row k holds ``u^T`` at satellite i's columns and ``-u^T`` at j's (satellite-major).
    """
    n = r_m.shape[0]
    u = _unit(r_m[links[:, 0]] - r_m[links[:, 1]])
    L = links.shape[0]
    rows = [np.repeat(np.arange(L), 3)] * 2
    cols = [(3 * links[:, 0, None] + np.arange(3)).ravel(),
            (3 * links[:, 1, None] + np.arange(3)).ravel()]
    vals = [u.ravel(), -u.ravel()]
    m = L
    if gs_pairs is not None and len(gs_pairs[0]):
        s_idx, r_gs = gs_pairs
        ug = _unit(r_m[s_idx] - r_gs)
        rows.append(np.repeat(L + np.arange(len(s_idx)), 3))
        cols.append((3 * np.asarray(s_idx)[:, None] + np.arange(3)).ravel())
        vals.append(ug.ravel())
        m += len(s_idx)
    return sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(m, 3 * n)
    )


def joint_fim(
    r_m: FloatArray,
    links: IntArray,
    gamma_per_m2: float,
    *,
    gs_pairs: tuple[IntArray, FloatArray] | None = None,
    gamma_gs_per_m2: float | None = None,
) -> sp.csr_matrix:
    """Joint FIM of all satellite positions at one epoch, ``J^T W J`` (sparse, 3n x 3n).

    See :func:`range_jacobian` for the arguments; ``W`` is ``gamma`` on link rows and
    ``gamma_gs`` on station rows.
    """
    g = check_range("gamma_per_m2", gamma_per_m2, low=0.0, low_inclusive=False, unit="1/m^2")
    gg = g if gamma_gs_per_m2 is None else gamma_gs_per_m2
    J = range_jacobian(r_m, links, gs_pairs=gs_pairs)
    w = np.full(J.shape[0], g)
    w[links.shape[0]:] = gg
    return (J.T @ sp.diags(w) @ J).tocsr()


def identifiability(J: sp.spmatrix, *, rtol: float = 1e-12) -> dict[str, int]:
    """Rank and null-space dimension of a (sparse) range Jacobian ``J`` (m x p).

    The rank is that of the smaller Gram matrix (``J J^T`` when m <= p, else ``J^T J``),
    from its dense eigenvalues; an eigenvalue counts when it exceeds ``rtol`` times the largest
    (singular values of J above ``sqrt(rtol)`` of the largest).  Checked against an SVD of J in
    the tests.

    Returns
    -------
    dict
        ``n_measurements`` (m), ``n_unknowns`` (p), ``rank``, ``null_space_dim`` (p - rank).
    """
    from scipy.linalg import eigvalsh

    m, p = J.shape
    G = (J @ J.T) if m <= p else (J.T @ J)
    lam = eigvalsh(G.toarray()) if min(m, p) else np.zeros(0)
    rank = int(np.sum(lam > rtol * lam.max())) if lam.size else 0
    return {
        "n_measurements": int(m),
        "n_unknowns": int(p),
        "rank": rank,
        "null_space_dim": int(p - rank),
    }


__all__ = ["identifiability", "joint_fim", "per_satellite_fim", "range_jacobian"]

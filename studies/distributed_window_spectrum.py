"""How hard the sliding window's system is for a local solver, against the filter's of today.

A local iterative solver (the distributed filter's Chebyshev iteration) converges at a rate
set by the spectrum of its preconditioned system: every step reduces a mode of eigenvalue
``lambda`` in ``[a, 2]`` by about ``exp(-sqrt(2 a))`` at best, so the smallest eigenvalue
says how many steps the slowest mode needs.  This script computes, along the nominal
trajectory of Walker 12 x 10 with process noise (``--q``), the smallest generalised
eigenvalues ``lambda`` of ``A v = lambda M v`` for

``exact``
    the exact Kalman filter's information (updated at the epoch; what the ranges and
    dynamics determine, whatever a filter keeps) and ``M`` its satellites' own 6 x 6 blocks:
    how weak the constellation's weakest modes are in themselves;
``congruence``
    today's default: the information ``Y`` of the congruence filter (updated, before the
    solve) and ``M`` its satellites' own 6 x 6 blocks;
``factors``
    the factor-wise forgetting (``process_noise="factors"``): the sum of its factors, ``M``
    its satellites' blocks;
``window-L``
    the sliding window over the last ``L`` epochs (``studies/distributed_process_noise.py``,
    rule ``ffwindow-L``): each satellite's ``L`` states with the exact process-noise factors
    between consecutive ones, every epoch's ranges, and the factors predicted to the window's
    first epoch as its prior; ``M`` each satellite's own part (its chain, its range
    information and its block of the prior: ``6 L x 6 L``, block-tridiagonal, solvable by the
    satellite alone).  Every range term ``[[G, -G], [-G, G]] <= 2 diag(G, G)`` and every link
    factor likewise, so ``A <= 2 M`` and the Chebyshev interval is ``[a, 2]`` as today.

The steps to reduce the slowest mode by ``e^-1`` are about ``1 / sqrt(2 lambda_min)``.
For the exact information and the factors, ``--modes`` also reports what the eigenvectors of
the four smallest eigenvalues are: the fraction of their (Euclidean) norm in the span of the
rigid motions of the whole constellation and of each orbital plane
(``studies/distributed_slow_modes.py``'s ``rigid_modes``: translations, rotations, velocity
translations, time shift and scaling).  ``--coarse`` adds, for the three 720-state systems,
the spectrum with an additive coarse correction on those plane motions, ``B = M^-1 + Z (Z^T A
Z)^-1 Z^T`` (``Z`` the planes' rigid motions: what a two-level method would add with sums
around each plane's ring), as the condition number ``kappa = lambda_max / lambda_min`` of ``B
A`` and the Chebyshev steps per e-fold, about ``sqrt(kappa) / 2`` (one level: ``kappa = 2 /
lambda_min``).  The
linear model, exact matrices (dense for the filters, sparse for the window), one thread.

    python studies/distributed_window_spectrum.py [--q 1e-6] [--L 20 40] [--t-s 1000 2000 ...]
        [--out results/distributed_window_spectrum.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from _provenance import commit
from distributed_process_noise import (
    Setup,
    _factor_sum,
    add_ranges,
    congruence_filter,
    exact_filter,
)
from threadpoolctl import threadpool_limits

from dyncrb.estimation.distributed import forget_factors


def block_diag_of(s: Setup, Y: np.ndarray) -> np.ndarray:
    """The satellites' own 6 x 6 blocks of Y, as a dense block-diagonal matrix."""
    return s.blk(s.blocks(Y))


def smallest_generalised(A: np.ndarray, M: np.ndarray, k: int = 4) -> np.ndarray:
    """The ``k`` smallest eigenvalues of ``A v = lambda M v`` (dense, symmetric, M > 0)."""
    return sla.eigh(A, M, eigvals_only=True, subset_by_index=[0, k - 1])


def mode_overlap(s: Setup, k: int, A: np.ndarray, M: np.ndarray, n_modes: int = 4
                 ) -> dict[str, float]:
    """The fraction of the smallest ``n_modes`` eigenvectors' norm (together) in the span of
    the rigid motions of the constellation and of each plane at epoch ``k``."""
    from distributed_slow_modes import captured, rigid_modes

    _, V = sla.eigh(A, M, subset_by_index=[0, n_modes - 1])
    V = V / np.linalg.norm(V, axis=0)
    x = s.x[k]
    glob = rigid_modes(x, [np.ones(s.n, bool)])
    plane = rigid_modes(x, [s.planes == p for p in np.unique(s.planes)])
    return {"global_rigid": float(np.mean([captured(glob, v) for v in V.T])),
            "plane_rigid": float(np.mean([captured(plane, v) for v in V.T]))}


def exact_information(s: Setup, keep: set[int]) -> dict[int, np.ndarray]:
    """The exact Kalman filter's information ``P^-1`` after the ranges of the epochs
    ``keep``."""
    out = {}
    for k, P in exact_filter(s, max(keep)):
        if k in keep:
            Y = np.linalg.inv(P)
            out[k] = 0.5 * (Y + Y.T)
    return out


def factor_predictions(s: Setup, keep: set[int]
                       ) -> tuple[dict[int, np.ndarray], dict[int, np.ndarray]]:
    """The factor rule's information predicted to the epochs ``keep`` (before their ranges)
    and updated at them (after), dense (6 n, 6 n)."""
    n, links = s.n, s.links
    U = np.broadcast_to(np.linalg.inv(s.blocks(s.P0)), (n, 6, 6)).copy()
    Fl = np.zeros((links.shape[0], 12, 12))
    pred, upd = {}, {}
    for k in range(max(keep) + 1):
        if k:
            U, Fl = forget_factors(U, Fl, links, np.linalg.inv(s.Phi[k - 1]), s.Q)
        if k in keep:
            pred[k] = _factor_sum(s, U, Fl)
        add_ranges(s, k, U, Fl)
        if k in keep:
            upd[k] = _factor_sum(s, U, Fl)
    return pred, upd


def window_system(s: Setup, k: int, L: int, Y0: np.ndarray) -> tuple[sp.csr_matrix,
                                                                     sp.csr_matrix]:
    """The window's information ``A`` over epochs ``k - L + 1 .. k`` and its satellite-own
    part ``M`` (satellite-major: index ``(i L + m) 6 + c``), sparse."""
    n = s.n
    first = k - L + 1
    N = 6 * n * L

    def idx(i: int | np.ndarray, m: int) -> np.ndarray:
        return ((np.asarray(i) * L + m) * 6)[..., None] + np.arange(6)

    rows_, cols_, vals_ = [], [], []

    def add(ri: np.ndarray, ci: np.ndarray, B: np.ndarray) -> None:
        rr = np.broadcast_to(ri[..., :, None], B.shape)
        cc = np.broadcast_to(ci[..., None, :], B.shape)
        rows_.append(rr.ravel())
        cols_.append(cc.ravel())
        vals_.append(B.ravel())

    sats = np.arange(n)
    # the prior on the first epoch's states (the factors predicted there)
    Y04 = Y0.reshape(n, 6, n, 6).transpose(0, 2, 1, 3)  # (i, j, 6, 6)
    ii, jj = np.nonzero(np.abs(Y04).sum(axis=(2, 3)) > 0)
    add(idx(ii, 0), idx(jj, 0), Y04[ii, jj])
    Qi = np.linalg.inv(s.Q)
    for m in range(L):
        e = first + m
        H, var = s.H[e]
        G = (H.T / var) @ H  # this epoch's range information, (6 n, 6 n), link-sparse
        G4 = G.reshape(n, 6, n, 6).transpose(0, 2, 1, 3)
        ii, jj = np.nonzero(np.abs(G4).sum(axis=(2, 3)) > 0)
        add(idx(ii, m), idx(jj, m), G4[ii, jj])
        if m:  # process noise between each satellite's states at e - 1 and e
            Phi = s.Phi[e - 1]  # (n, 6, 6)
            PtQ = np.einsum("nba,bc->nac", Phi, Qi)  # Phi^T Q^-1
            add(idx(sats, m - 1), idx(sats, m - 1), PtQ @ Phi)
            add(idx(sats, m - 1), idx(sats, m), -PtQ)
            add(idx(sats, m), idx(sats, m - 1), -np.transpose(PtQ, (0, 2, 1)))
            add(idx(sats, m), idx(sats, m), np.broadcast_to(Qi, (n, 6, 6)))
    r = np.concatenate(rows_)
    c = np.concatenate(cols_)
    v = np.concatenate(vals_)
    A = sp.csr_matrix((v, (r, c)), shape=(N, N))
    own = (r // (6 * L)) == (c // (6 * L))
    M = sp.csr_matrix((v[own], (r[own], c[own])), shape=(N, N))
    return A, M


def smallest_sparse(A: sp.csr_matrix, M: sp.csr_matrix, k: int = 4) -> np.ndarray:
    """The ``k`` smallest eigenvalues of ``A v = lambda M v`` by shift-invert Lanczos about 0
    (``A`` factorised once by a sparse LU)."""
    lu = spla.splu(A.tocsc())
    opinv = spla.LinearOperator(A.shape, matvec=lu.solve, dtype=float)
    lam = spla.eigsh(A, k=k, M=M, sigma=0.0, which="LM", OPinv=opinv,
                     return_eigenvectors=False, tol=1e-10)
    return np.sort(lam)


def check_small(seed: int = 0) -> float:
    """The sparse path against the dense one on a random SPD pencil (largest relative
    difference of the 4 smallest eigenvalues)."""
    rng = np.random.default_rng(seed)
    B = rng.standard_normal((60, 60))
    A = B @ B.T + 1e-3 * np.eye(60)
    M = np.diag(np.diag(A))
    d = smallest_generalised(A, M)
    s_ = smallest_sparse(sp.csr_matrix(A), sp.csr_matrix(M))
    return float(np.max(np.abs(s_ - d) / d))


def two_level(s: Setup, k: int, A: np.ndarray, M: np.ndarray) -> dict[str, float]:
    """Extreme eigenvalues of ``B A`` with ``B = M^-1 + Z (Z^T A Z)^-1 Z^T``, ``Z`` the rigid
    motions of each plane at epoch ``k``, and the condition number."""
    from distributed_slow_modes import rigid_modes

    Z = rigid_modes(s.x[k], [s.planes == p for p in np.unique(s.planes)])
    Z, _ = np.linalg.qr(Z)
    B = np.linalg.inv(M) + Z @ np.linalg.solve(Z.T @ A @ Z, Z.T)
    B = 0.5 * (B + B.T)
    lam = sla.eigh(A, np.linalg.inv(B), eigvals_only=True)  # B A ~ (A, B^-1)
    return {"lambda_min": float(lam[0]), "lambda_max": float(lam[-1]),
            "kappa": float(lam[-1] / lam[0])}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--q", type=float, default=1e-6)
    p.add_argument("--scenario", default="walker_12x10")
    p.add_argument("--L", type=int, nargs="+", default=[20, 40])
    p.add_argument("--t-s", type=float, nargs="+", default=[1000.0, 2000.0, 3000.0, 5000.0])
    p.add_argument("--coarse", action="store_true",
                   help="the spectra with a coarse correction on the planes' rigid motions")
    p.add_argument("--modes", action="store_true",
                   help="what the smallest modes of the exact and factor information are")
    p.add_argument("--out", type=Path, default=Path("results/distributed_window_spectrum.json"))
    a = p.parse_args(argv)
    t0 = time.time()
    print(f"sparse eigensolver against dense on a random pencil: {check_small():.1e}",
          file=sys.stderr)
    s = Setup(a.scenario, a.q)
    ks = [int(np.argmin(np.abs(s.t - t))) for t in a.t_s]
    out: dict[str, dict] = {}
    modes: dict[str, dict] = {}
    coarse: dict[str, dict] = {}
    with threadpool_limits(1):
        exact = exact_information(s, set(ks))
        _, kept = congruence_filter(s, [], set(ks))
        firsts = {k - L + 1 for k in ks for L in a.L}
        fpred, fupd = factor_predictions(s, set(ks) | firsts)
        for k in ks:
            t = float(s.t[k])
            H, var = s.H[k]
            G = (H.T / var) @ H
            row: dict[str, object] = {}
            row["exact"] = smallest_generalised(exact[k], block_diag_of(s, exact[k])).tolist()
            Yc = np.linalg.inv(kept[k][0]) + G  # congruence: predicted, then this epoch
            row["congruence"] = smallest_generalised(Yc, block_diag_of(s, Yc)).tolist()
            Yf = fupd[k]
            row["factors"] = smallest_generalised(Yf, block_diag_of(s, Yf)).tolist()
            if a.coarse:
                coarse[f"{t:g}"] = {
                    "exact": two_level(s, k, exact[k], block_diag_of(s, exact[k])),
                    "congruence": two_level(s, k, Yc, block_diag_of(s, Yc)),
                    "factors": two_level(s, k, Yf, block_diag_of(s, Yf))}
                print(f"t = {t:g} s: two-level {coarse[f'{t:g}']}", file=sys.stderr,
                      flush=True)
            if a.modes:
                modes[f"{t:g}"] = {
                    "exact": mode_overlap(s, k, exact[k], block_diag_of(s, exact[k])),
                    "factors": mode_overlap(s, k, Yf, block_diag_of(s, Yf))}
                print(f"t = {t:g} s: modes {modes[f'{t:g}']}", file=sys.stderr, flush=True)
            for L in a.L:
                A, M = window_system(s, k, L, fpred[k - L + 1])
                row[f"window-{L}"] = smallest_sparse(A, M).tolist()
            out[f"{t:g}"] = row
            print(f"t = {t:g} s: " + ", ".join(f"{n} {v[0]:.3g}" for n, v in row.items())
                  + f" ({time.time() - t0:.0f} s)", file=sys.stderr, flush=True)
    print(f"smallest eigenvalue of (A, M), {a.scenario}, q = {a.q:g} m^2/s^3; steps to reduce "
          "the slowest mode by e^-1: about 1 / sqrt(2 lambda)")
    names = list(next(iter(out.values())))
    print("| t [s] | " + " | ".join(names) + " |")
    print("|---|" + "---|" * len(names))
    for t, row in out.items():
        print(f"| {t} | " + " | ".join(
            f"{row[n][0]:.2e} ({1 / np.sqrt(2 * row[n][0]):.0f})" for n in names) + " |")
    a.out.parent.mkdir(parents=True, exist_ok=True)
    if modes:
        print("fraction of the 4 smallest modes' norm in rigid motions, constellation / planes")
        for t, m in modes.items():
            print(f"t = {t} s: exact {m['exact']['global_rigid']:.3f} / "
                  f"{m['exact']['plane_rigid']:.3f}; factors {m['factors']['global_rigid']:.3f}"
                  f" / {m['factors']['plane_rigid']:.3f}")
    if coarse:
        print("| t [s] | system | one level: kappa (steps) | with the plane coarse correction: "
              "kappa (steps) |")
        print("|---|---|---|---|")
        for t, c in coarse.items():
            for n, v in c.items():
                k1 = 2.0 / out[t][n][0]
                print(f"| {t} | {n} | {k1:.3g} ({np.sqrt(k1) / 2:.0f}) | {v['kappa']:.3g} "
                      f"({np.sqrt(v['kappa']) / 2:.0f}) |")
    a.out.write_text(json.dumps({"q_m2_s3": a.q, "scenario": a.scenario, "smallest": out,
                                 "modes": modes, "coarse": coarse, "commit": commit()},
                                indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

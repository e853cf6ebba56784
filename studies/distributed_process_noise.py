"""What a *local* process-noise prediction costs a distributed information filter, with the
solver taken out: exact solves, the linearised model along the nominal trajectory, and the
actual error covariance of each filter computed exactly (no Monte Carlo).

With ``Q > 0`` the exact predicted information ``(Phi Y^-1 Phi^T + Q)^-1`` of the constellation
is dense.  A distributed filter can only keep an approximation with the sparsity of the links
(or a few hops).  Its gain is then suboptimal, and its actual error covariance follows the
Joseph recursion with the gain it uses (``P <- (I - K H) P (I - K H)^T + K R K^T``,
``P <- Phi P Phi^T + Q``): this script runs that recursion beside the exact Kalman filter
(which is the joint PCRB along the nominal trajectory, Tichavsky et al. 1998) on Walker 12 x 10
(720 states, dense matrices) and prints the ratio ``sqrt(mean over satellites of tr P_pos)`` of
each rule to the bound, pooled over the window ``t >= 1000 s`` (the Monte Carlo harness's
quadratic mean), after one orbit, and its range over epochs.

Rules (``--rules``):

``exact``
    the exact prediction (a check: the ratio is 1).
``congruence``
    :class:`~dyncrb.estimation.distributed.DistributedFilter`'s rule: ``Y <- S^T Y S``,
    ``S`` block-diagonal with ``S_i^T P_i^-1 S_i = (P_i + Q)^-1`` from the satellite's actual
    error covariance ``P_i`` (what its replicas estimate): every marginal grows by ``Q``, every
    correlation is kept.
``window-L``
    a sliding window over the space-time graph: the states of the last ``L`` epochs with the
    exact process-noise factors between them, the older ones marginalised by the congruence.
    Its estimate of the newest state is a Kalman filter over the window started from the
    congruence filter's prediction at the window's first epoch (the marginalisation of
    factors keeps only their own information), so its covariance is computed so, at every
    ``--every``-th epoch of the window.
``fwindow-L``
    the same window with the ``factors`` rule (below) at its tail instead of the congruence:
    the Kalman filter over the last ``L`` epochs started from the factor filter's prediction
    at the window's first epoch.
``ffwindow-L``
    the same window with the ``factors-fused`` filter at its tail: the Kalman filter over the
    last ``L`` epochs started from the fused estimate ``Y^-1 sum eta_F`` of the factors
    predicted to the window's first epoch, weighted by their information ``Y`` (what a
    distributed window can start from, since the fused estimate's carry is local).  Its error
    is the ``factors-fused`` Monte Carlo's draws at that epoch, taken through the window's
    gains with fresh draws of the process and range noise inside the window.
``exact-H`` (H = 1, 2)
    the exact prediction truncated to the blocks of satellites at most ``H`` links apart
    (the sparsification of sparse extended information filters, Thrun et al. 2004).
``woodbury0-H``
    ``Y~ - Y~ B0 Y~`` with ``Y~ = Phi^-T Y Phi^-1`` and the block-diagonal
    ``B0 = (blockdiag(Y~) + Q^-1)^-1`` (the first term of a local expansion of the Woodbury
    form), truncated to ``H`` hops.

``factors``
    the information kept as factors: one unary 6 x 6 factor per satellite (prior and
    stations) and one 12 x 12 factor per link (its accumulated ranges), each propagated by the
    STMs of its satellites and forgotten on its own, ``F <- (F^+ + Q_F)^+``, with the noise
    ``Q_F = blockdiag(Q / w_i)`` of each of its satellites divided by the factor's share
    ``w_i`` of that satellite (shares of a satellite sum to 1, in proportion to
    ``tr(Q F_ii)``).  Treating the factors' predicted errors as independent with these
    inflated noises is covariance intersection on the shared process noise, so the result never
    exceeds the exact predicted information (conservative), every factor stays positive
    semi-definite, and the sparsity of the links is kept exactly; it is exact when all factors
    of a satellite are proportional.  The filter's estimate is propagated (``Phi x``) and
    the factors weight it against the new ranges (the Joseph recursion with the gain
    ``Y^-1 H^T R^-1``).
``factors-fused``
    the same factors, each carrying its own information vector (a Gaussian
    pseudo-measurement of its satellites' states, forgotten with it: ``eta <- (I + F~
    Q_F)^-1 T^-T eta``), and the estimate their fused solve ``Y^-1 sum eta``: what
    :class:`~dyncrb.estimation.distributed.DistributedFilter` with ``process_noise="factors"``
    converges to, since the per-factor carry is local while the propagated estimate of
    ``factors`` needs the global ``Y' Y^-1 r``.  Its error is a Monte Carlo over
    ``--samples`` draws of the linear error recursion (exact solves).

    python studies/distributed_process_noise.py [--q 1e-6] [--rules congruence window-10 ...]
        [--every 20] [--out results/distributed_process_noise.json]

Cost: each rule is 573 epochs of dense 720 x 720 algebra on one thread (about 1 min on a quiet
core; ``window-L`` about ``L`` times that divided by ``--every``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from _provenance import commit
from threadpoolctl import threadpool_limits

from dyncrb.bounds.joint import step_transition_matrices
from dyncrb.bounds.pcrb import white_acceleration_q
from dyncrb.estimation.distributed import forget_factors
from dyncrb.montecarlo.problem import MonteCarloConfig, build_problem
from dyncrb.scenario import load_scenario

RULES_HELP = ("exact, congruence, window-L, fwindow-L, ffwindow-L, exact-H, woodbury0-H, "
              "factors, factors-fused (module docstring)")


class Setup:
    """The linearised problem along the nominal trajectory (dense, satellite-major)."""

    def __init__(self, scenario: str, q: float, duration_s: float | None = None) -> None:
        sc = load_scenario(scenario)
        if duration_s is not None:
            sc = sc.with_time(duration_s=duration_s)
        pb = build_problem(MonteCarloConfig(scenario=sc, estimator="ekf-joint", trials=1,
                                            q_m2_s3=q,
                                            t_converged_s=min(1000.0, 0.5 * float(sc.t_s[-1]))))
        nom, model = pb.nominal, pb.model
        assert nom.stm is not None
        self.t = nom.t_s
        self.n = nom.n_sats
        self.x = np.concatenate([nom.r_m, nom.v_m_s], axis=2)  # (n_t, n, 6) nominal states
        self.planes = sc.constellation.shells[0].plane_slot()[0]
        self.N = 6 * self.n
        self.Phi = step_transition_matrices(nom.stm)  # epoch k - 1 -> k: Phi[k - 1]
        self.Q = white_acceleration_q(float(self.t[1] - self.t[0]), q)
        self.Qb = self.blk(np.broadcast_to(self.Q, (self.n, 6, 6)))
        self.P0 = self.blk(np.broadcast_to(pb.P0, (self.n, 6, 6)))
        self.H = []
        for k in range(self.t.size):
            rows = model.range_rows(k, nom.r_m[k])
            var = np.full(rows.h_m.size, model.sigma_m**2)
            var[rows.n_links:] = model.sigma_gs_m**2
            self.H.append((rows.sparse(self.n, dim=6).toarray(), var))
        adj = np.eye(self.n, dtype=int)
        adj[model.links[:, 0], model.links[:, 1]] = 1
        adj[model.links[:, 1], model.links[:, 0]] = 1
        self.hops = {1: adj > 0, 2: (adj @ adj) > 0}
        self.links = model.links
        self.rows = [model.range_rows(k, nom.r_m[k]) for k in range(self.t.size)]
        self.sigma = (model.sigma_m, model.sigma_gs_m)
        self.active = model.link_active

    def blk(self, A: np.ndarray) -> np.ndarray:
        """Block-diagonal (N, N) from (n, 6, 6)."""
        M = np.zeros((self.N, self.N))
        for i in range(self.n):
            M[6 * i:6 * i + 6, 6 * i:6 * i + 6] = A[i]
        return M

    def blocks(self, P: np.ndarray) -> np.ndarray:
        """The (n, 6, 6) diagonal blocks of P."""
        return np.stack([P[6 * i:6 * i + 6, 6 * i:6 * i + 6] for i in range(self.n)])

    def mask(self, hops: int) -> np.ndarray:
        return np.kron(self.hops[hops], np.ones((6, 6), dtype=bool))

    def pos_ms(self, P: np.ndarray) -> float:
        """Mean over satellites of tr P_pos [m^2]."""
        return float(np.diagonal(P).reshape(self.n, 6)[:, :3].sum(1).mean())


def kalman_update(P: np.ndarray, H: np.ndarray, var: np.ndarray) -> np.ndarray:
    """The optimal update of covariance P by ranges with Jacobian H and variances var."""
    S = H @ P @ H.T + np.diag(var)
    K = np.linalg.solve(S, H @ P).T
    P = P - K @ H @ P
    return 0.5 * (P + P.T)


def joseph(Pt: np.ndarray, K: np.ndarray, H: np.ndarray, var: np.ndarray) -> np.ndarray:
    """The actual error covariance after an update with gain K."""
    IKH = np.eye(Pt.shape[0]) - K @ H
    Pt = IKH @ Pt @ IKH.T + (K * var) @ K.T
    return 0.5 * (Pt + Pt.T)


def exact_filter(s: Setup, last: int | None = None):
    """The exact Kalman filter's covariance after each epoch's ranges, ``(k, P)`` for
    ``k = 0 .. last`` (the joint PCRB's recursion along the nominal trajectory)."""
    P = s.P0.copy()
    for k in range(s.t.size if last is None else last + 1):
        if k:
            F = s.blk(s.Phi[k - 1])
            P = F @ P @ F.T + s.Qb
        P = kalman_update(P, *s.H[k])
        yield k, P


def bound(s: Setup, evalk: list[int]) -> dict[int, float]:
    """The exact Kalman filter's mean tr P_pos at the epochs evalk (the joint PCRB)."""
    return {k: s.pos_ms(P) for k, P in exact_filter(s) if k in evalk}


def congruence_filter(s: Setup, evalk: list[int], keep: set[int]
                      ) -> tuple[dict[int, float], dict[int, tuple[np.ndarray, np.ndarray]]]:
    """The congruence filter in covariance form (assumed Pa = Y^-1, actual Pt): its actual
    mean tr P_pos at evalk, and (Pa, Pt) predicted at the epochs ``keep``."""
    Pa, Pt = s.P0.copy(), s.P0.copy()
    out, kept = {}, {}
    for k in range(s.t.size):
        if k:
            F = s.blk(s.Phi[k - 1])
            Pa, Pt = F @ Pa @ F.T, F @ Pt @ F.T
            Pi = s.blocks(Pt)
            Sinv = s.blk(np.linalg.cholesky(Pi + s.Q) @ np.linalg.inv(np.linalg.cholesky(Pi)))
            Pa = Sinv @ Pa @ Sinv.T  # Y <- S^T Y S is P <- S^-1 P S^-T
            Pt = Pt + s.Qb
        if k in keep:
            kept[k] = (Pa.copy(), Pt.copy())
        H, var = s.H[k]
        K = np.linalg.solve(H @ Pa @ H.T + np.diag(var), H @ Pa).T
        Pa = Pa - K @ H @ Pa
        Pa = 0.5 * (Pa + Pa.T)
        Pt = joseph(Pt, K, H, var)
        if k in evalk:
            out[k] = s.pos_ms(Pt)
    return out, kept


def window(s: Setup, L: int, evalk: list[int],
           kept: dict[int, tuple[np.ndarray, np.ndarray]], draws: bool = False, seed: int = 1
           ) -> dict[int, float]:
    """The window-L filter's actual mean tr P_pos at evalk (module docstring): the Kalman
    filter over the last ``L`` epochs from the kept tail, ``(Pa, Pt)`` (assumed and actual
    covariance; Joseph form) or, with ``draws``, ``(Pa, E)`` (assumed covariance and error
    draws, taken through the window's gains with fresh process and range noise: the mean over
    draws of the mean over satellites of the squared position error)."""
    rng = np.random.default_rng(seed)
    LQ = s.blk(np.broadcast_to(np.linalg.cholesky(s.Q), (s.n, 6, 6)))
    out = {}
    for k in evalk:
        first = k - L + 1
        Pa, X = (a.copy() for a in kept[first])
        for m in range(first, k + 1):
            if m > first:
                F = s.blk(s.Phi[m - 1])
                Pa = F @ Pa @ F.T + s.Qb
                X = (F @ X + LQ @ rng.standard_normal(X.shape) if draws
                     else F @ X @ F.T + s.Qb)
            H, var = s.H[m]
            K = np.linalg.solve(H @ Pa @ H.T + np.diag(var), H @ Pa).T
            Pa = Pa - K @ H @ Pa
            Pa = 0.5 * (Pa + Pa.T)
            if draws:
                v = np.sqrt(var)[:, None] * rng.standard_normal((var.size, X.shape[1]))
                X = X - K @ (H @ X - v)
            else:
                X = joseph(X, K, H, var)
        out[k] = (float((X.reshape(s.n, 6, -1)[:, :3] ** 2).sum(1).mean()) if draws
                  else s.pos_ms(X))
    return out


def information_rule(s: Setup, rule: str, evalk: list[int]) -> tuple[dict[int, float], int]:
    """An information-form rule (exact, exact-H, woodbury0-H): actual mean tr P_pos at evalk
    and the number of epochs whose information was not positive definite."""
    Y = np.linalg.inv(s.P0)
    Pt = s.P0.copy()
    Qi = np.linalg.inv(s.Q)
    out, indefinite = {}, 0
    name, _, hops = rule.partition("-")
    for k in range(s.t.size):
        if k:
            F = s.blk(s.Phi[k - 1])
            Fi = s.blk(np.linalg.inv(s.Phi[k - 1]))
            Yt = Fi.T @ Y @ Fi
            if name == "exact":
                Y = np.linalg.inv(np.linalg.inv(Yt) + s.Qb)
            else:  # woodbury0
                Y = Yt - Yt @ s.blk(np.linalg.inv(s.blocks(Yt) + Qi)) @ Yt
            if hops:
                Y = np.where(s.mask(int(hops)), Y, 0.0)
            Y = 0.5 * (Y + Y.T)
            Pt = F @ Pt @ F.T + s.Qb
        H, var = s.H[k]
        Y = Y + (H.T / var) @ H
        if not np.all(np.isfinite(Y)):
            return out, indefinite + s.t.size - k
        if np.linalg.eigvalsh(Y)[0] <= 0:
            indefinite += 1
        Pt = joseph(Pt, np.linalg.solve(Y, H.T / var), H, var)
        if k in evalk:
            out[k] = s.pos_ms(Pt)
    return out, indefinite


def factor_rule(s: Setup, evalk: list[int], keep: set[int] | None = None
                ) -> tuple[dict[int, float], dict[int, tuple[np.ndarray, np.ndarray]]]:
    """The ``factors`` rule (module docstring; the filter's own
    :func:`~dyncrb.estimation.distributed.forget_factors`): actual mean tr P_pos at evalk,
    and the assumed and actual covariances ``(Y^-1, Pt)`` predicted at the epochs ``keep``
    (for ``fwindow-L``)."""
    keep = set() if keep is None else keep
    kept: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    n, links = s.n, s.links
    U = np.broadcast_to(np.linalg.inv(s.blocks(s.P0)), (n, 6, 6)).copy()
    Fl = np.zeros((links.shape[0], 12, 12))
    Pt = s.P0.copy()
    out = {}
    for k in range(s.t.size):
        if k:
            U, Fl = forget_factors(U, Fl, links, np.linalg.inv(s.Phi[k - 1]), s.Q)
            F = s.blk(s.Phi[k - 1])
            Pt = F @ Pt @ F.T + s.Qb
        U_pred, Fl_pred = U.copy(), Fl.copy()
        add_ranges(s, k, U, Fl)
        if k in keep:  # predicted: the factors before this epoch's ranges
            kept[k] = (np.linalg.inv(_factor_sum(s, U_pred, Fl_pred)), Pt.copy())
        Y = _factor_sum(s, U, Fl)
        H, var = s.H[k]
        Pt = joseph(Pt, np.linalg.solve(Y, H.T / var), H, var)
        if k in evalk:
            out[k] = s.pos_ms(Pt)
    return out, kept


def add_ranges(s: Setup, k: int, U: np.ndarray, Fl: np.ndarray) -> None:
    """Epoch ``k``'s ranges into the factors, in place: each active link's into its link
    factor (the rows follow link order), each station range into its satellite's unary
    factor."""
    rows = s.rows[k]
    m = rows.n_links
    if m:
        act = np.flatnonzero(s.active[k])
        g = np.einsum("ma,mb->mab", rows.u[:m], rows.u[:m]) / s.sigma[0] ** 2
        Fl[act, :3, :3] += g
        Fl[act, 6:9, 6:9] += g
        Fl[act, :3, 6:9] -= g
        Fl[act, 6:9, :3] -= g
    gs = rows.sat_a[m:]
    if gs.size:
        g = np.einsum("ma,mb->mab", rows.u[m:], rows.u[m:]) / s.sigma[1] ** 2
        np.add.at(U[:, :3, :3], gs, g)


def _factor_sum(s: Setup, U: np.ndarray, Fl: np.ndarray) -> np.ndarray:
    """The dense information ``Y`` (6n, 6n) of unary and link factors."""
    n, a, b = s.n, s.links[:, 0], s.links[:, 1]
    Y = s.blk(U)
    Y4 = Y.reshape(n, 6, n, 6)
    for (i, j), (ri, rj) in (((a, a), (0, 0)), ((b, b), (6, 6)), ((a, b), (0, 6)),
                             ((b, a), (6, 0))):
        np.add.at(Y4, (i, slice(None), j, slice(None)), Fl[:, ri:ri + 6, rj:rj + 6])
    return Y


def factor_fused_rule(s: Setup, evalk: list[int], samples: int = 256, seed: int = 0,
                      keep: set[int] | None = None
                      ) -> tuple[dict[int, float], dict[int, tuple[np.ndarray, np.ndarray]]]:
    """The ``factors-fused`` rule (module docstring): the factors' information vectors are
    carried with them (:func:`~dyncrb.estimation.distributed.forget_factors` with ``ru``,
    ``rf``) and the estimate is their fused solve ``Y^-1 sum eta_F``.  Its error is linear in
    the prior error, the process noise and the range noise; this runs ``samples`` draws of
    those through the factor recursion (exact solves) and returns the mean over draws of the
    mean over satellites of the squared position error at evalk [m^2], and at the epochs
    ``keep`` the predicted (before that epoch's ranges) assumed covariance ``Y^-1`` and the
    draws of the fused estimate's error, shape (6 n, samples) (for ``ffwindow-L``)."""
    keep = set() if keep is None else keep
    kept: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    n, links = s.n, s.links
    a, b = links[:, 0], links[:, 1]
    rng = np.random.default_rng(seed)
    P0 = s.blocks(s.P0)
    U = np.linalg.inv(P0)
    Fl = np.zeros((links.shape[0], 12, 12))
    eu = np.linalg.solve(P0, np.linalg.cholesky(P0) @ rng.standard_normal((n, 6, samples)))
    ef = np.zeros((links.shape[0], 12, samples))
    LQ = np.linalg.cholesky(s.Q)
    out = {}
    for k in range(s.t.size):
        if k:
            U, Fl, eu, ef = forget_factors(U, Fl, links, np.linalg.inv(s.Phi[k - 1]), s.Q,
                                           eu, ef)
            w = LQ @ rng.standard_normal((n, 6, samples))  # the truth's process noise
            eu = eu - U @ w
            ef = ef - Fl @ np.concatenate([w[a], w[b]], axis=1)
        if k in keep:
            Yp = _factor_sum(s, U, Fl)
            eta = eu.copy()
            np.add.at(eta, a, ef[:, :6])
            np.add.at(eta, b, ef[:, 6:])
            kept[k] = (np.linalg.inv(Yp), np.linalg.solve(Yp, eta.reshape(6 * n, samples)))
        rows = s.rows[k]
        m = rows.n_links
        if m:
            act = np.flatnonzero(s.active[k])
            u = rows.u[:m]
            g = np.einsum("ma,mb->mab", u, u) / s.sigma[0] ** 2
            Fl[act, :3, :3] += g
            Fl[act, 6:9, 6:9] += g
            Fl[act, :3, 6:9] -= g
            Fl[act, 6:9, :3] -= g
            v = u[:, :, None] * (rng.standard_normal((m, 1, samples)) / s.sigma[0])
            ef[act, :3] += v
            ef[act, 6:9] -= v
        gs = rows.sat_a[m:]
        if gs.size:
            u = rows.u[m:]
            np.add.at(U[:, :3, :3], gs, np.einsum("ma,mb->mab", u, u) / s.sigma[1] ** 2)
            np.add.at(eu[:, :3], gs,
                      u[:, :, None] * (rng.standard_normal((gs.size, 1, samples)) / s.sigma[1]))
        Y = _factor_sum(s, U, Fl)
        eta = eu.copy()
        np.add.at(eta, a, ef[:, :6])
        np.add.at(eta, b, ef[:, 6:])
        if k in evalk:
            e = np.linalg.solve(Y, eta.reshape(6 * n, samples)).reshape(n, 6, samples)
            out[k] = float((e[:, :3] ** 2).sum(1).mean())
    return out, kept


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--q", type=float, default=1e-6, help="white-acceleration PSD [m^2/s^3]")
    p.add_argument("--scenario", default="walker_12x10")
    p.add_argument("--rules", nargs="+", default=["exact", "congruence", "window-10"],
                   help=RULES_HELP)
    p.add_argument("--every", type=int, default=20,
                   help="window-L: evaluate every this many epochs of the window")
    p.add_argument("--samples", type=int, default=256,
                   help="factors-fused: Monte Carlo draws of the error")
    p.add_argument("--t-window-s", type=float, default=1000.0)
    p.add_argument("--duration-s", type=float, default=None,
                   help="span [s] (default: the scenario's; shorter for a quick check)")
    p.add_argument("--out", type=Path, default=Path("results/distributed_process_noise.json"))
    a = p.parse_args(argv)
    for r in a.rules:
        head, _, tail = r.partition("-")
        ok = (r in ("exact", "congruence", "factors", "factors-fused")
              or (head in ("window", "fwindow", "ffwindow") and tail.isdigit())
              or (head in ("exact", "woodbury0") and tail in ("1", "2")))
        if not ok:
            print(f"--rules: {r!r} is not one of {RULES_HELP}", file=sys.stderr)
            return 2
    t0 = time.time()
    s = Setup(a.scenario, a.q, a.duration_s)
    win = [k for k in range(s.t.size) if s.t[k] >= a.t_window_s]
    sparse = [k for k in win if k % a.every == 0 or k == s.t.size - 1]
    Ls = sorted({int(r.split("-")[1]) for r in a.rules if r.startswith("window-")})
    results: dict[str, dict] = {}
    with threadpool_limits(1):
        exact = bound(s, win)
        print(f"bound after one orbit {np.sqrt(exact[win[-1]]):.3f} m ({time.time() - t0:.0f} s)",
              file=sys.stderr, flush=True)
        cong = kept = fkept = None
        if "congruence" in a.rules or Ls:
            keep = {k - L + 1 for k in sparse for L in Ls}
            cong, kept = congruence_filter(s, win, keep)
        fLs = sorted({int(r.split("-")[1]) for r in a.rules if r.startswith("fwindow-")})
        fact = None
        if "factors" in a.rules or fLs:
            fact, fkept = factor_rule(s, win, {k - L + 1 for k in sparse for L in fLs})
        ffLs = sorted({int(r.split("-")[1]) for r in a.rules if r.startswith("ffwindow-")})
        fused = ffkept = None
        if "factors-fused" in a.rules or ffLs:
            fused, ffkept = factor_fused_rule(s, win, a.samples,
                                              keep={k - L + 1 for k in sparse for L in ffLs})
        for r in a.rules:
            indefinite = 0
            if r == "congruence":
                act, ks = cong, win
            elif r == "factors":
                act, ks = fact, win
            elif r == "factors-fused":
                act, ks = fused, win
            elif r.startswith("window-"):
                ks = sparse
                act = window(s, int(r.split("-")[1]), ks, kept)
            elif r.startswith("fwindow-"):
                ks = sparse
                act = window(s, int(r.split("-")[1]), ks, fkept)
            elif r.startswith("ffwindow-"):
                ks = sparse
                act = window(s, int(r.split("-")[1]), ks, ffkept, draws=True)
            else:
                act, indefinite = information_rule(s, r, win)
                ks = win
            if len(act) < len(ks):
                results[r] = {"diverged": True, "indefinite_epochs": indefinite}
            else:
                b = np.array([exact[k] for k in ks])
                x = np.array([act[k] for k in ks])
                e = np.sqrt(x / b)
                results[r] = {"pooled_ratio": float(np.sqrt(x.mean() / b.mean())),
                              "ratio_after_one_orbit": float(e[-1]),
                              "ratio_min": float(e.min()), "ratio_max": float(e.max()),
                              "epochs": len(ks), "indefinite_epochs": indefinite}
            print(f"{r}: {results[r]} ({time.time() - t0:.0f} s)", file=sys.stderr, flush=True)
    print(f"q = {a.q:g} m^2/s^3, {a.scenario}, window t >= {a.t_window_s:g} s; joint PCRB "
          f"after one orbit {np.sqrt(exact[win[-1]]):.3f} m (sqrt of mean tr P_pos)")
    print("| rule | RMSE / joint PCRB, pooled | after one orbit | over epochs |")
    print("|---|---|---|---|")
    for r, v in results.items():
        if v.get("diverged"):
            print(f"| {r} | diverges (information indefinite) | | |")
        else:
            print(f"| {r} | {v['pooled_ratio']:.3f} | {v['ratio_after_one_orbit']:.3f} | "
                  f"{v['ratio_min']:.3f}-{v['ratio_max']:.3f} |")
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps({"q_m2_s3": a.q, "scenario": a.scenario,
                                 "bound_after_one_orbit_m": float(np.sqrt(exact[win[-1]])),
                                 "rules": results, "commit": commit()}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

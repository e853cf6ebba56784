"""Where the distributed filter's early lag lives: the spectrum of the information the
satellites hold, and which of its modes carry what the solver has not yet solved.

The filter (``dyncrb/estimation/distributed.py``) holds the joint information ``Y`` and the
residual ``r = y - Y x``; what 10 solver steps per epoch leave unsolved is the increment
``u = Y^-1 r`` (the exact solution of the held information minus the estimate).  For one trial
of Walker 12 x 10 (seed 0, trial 0, prior 1 km / 1 m/s, q = 0) this script keeps ``Y`` and
``r`` at a few epochs and reports, per epoch:

- the position RMS over satellites of the estimate's error, of the exact solution's error and
  of ``u``;
- the extreme generalised eigenvalues of ``(Y, D)``, ``D`` the satellites' own 6 x 6 blocks
  (the spectrum the Chebyshev iteration runs on; ``Y <= 2 D`` exactly);
- the position RMS of the part of ``u`` in the generalised eigenvectors with eigenvalue below
  ``1e-4``, ``1e-3`` and ``1e-2``, and how many there are;
- the fraction of ``|u|^2`` in the span of rigid motions of the whole constellation
  (translations of positions and of velocities, rotations, a time shift and a scaling: 11
  vectors) and of rigid motions of each orbital plane (11 per plane).

The filter runs without the exchange step (10 steps per epoch: the diagnosis that led to
it); ``--exchange-step`` runs the default filter (11).

Usage: python studies/distributed_slow_modes.py [--out results/distributed_slow_modes]
    [--exchange-step]
Writes OUT/slow_modes.json and prints the table (about a minute).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import scipy.linalg as sl

from dyncrb.bounds.joint import rigid_modes as joint_rigid_modes
from dyncrb.constants import GM_EARTH_M3_S2
from dyncrb.estimation.distributed import DistributedFilter
from dyncrb.montecarlo import MonteCarloConfig, build_problem
from dyncrb.montecarlo.problem import trial_generators, trial_truth_and_measurements
from dyncrb.scenario import load_scenario

EPOCHS = (20, 50, 80, 99, 120, 150)
THRESHOLDS = (1e-4, 1e-3, 1e-2)


def rigid_modes(x: np.ndarray, groups: list[np.ndarray]) -> np.ndarray:
    """Columns (6 n, 11 len(groups)): per group of satellites, its translations and rotations
    (:func:`dyncrb.bounds.joint.rigid_modes`), translations of its velocities, the time shift
    ``(v, a)`` (two-body acceleration) and the scaling ``(r, -v / 2)``, zero outside the
    group."""
    n = x.shape[0]
    cols = []
    for g in groups:
        r, v = x[g, :3], x[g, 3:]
        acc = -GM_EARTH_M3_S2 * r / np.linalg.norm(r, axis=1)[:, None] ** 3
        zero = np.zeros_like(r)
        vecs = [m.reshape(-1, 6) for m in joint_rigid_modes(r, v).values()]
        vecs += [np.concatenate([zero, np.broadcast_to(a, r.shape)], 1) for a in np.eye(3)]
        vecs += [np.concatenate([v, acc], 1), np.concatenate([r, -0.5 * v], 1)]
        for m in vecs:
            col = np.zeros((n, 6))
            col[g] = m
            cols.append(col.reshape(-1))
    return np.array(cols).T


def captured(Z: np.ndarray, u: np.ndarray) -> float:
    """Fraction of ``|u|^2`` in the column span of ``Z``."""
    Q, _ = np.linalg.qr(Z)
    return float(np.sum((Q.T @ u) ** 2) / (u @ u))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/distributed_slow_modes"))
    ap.add_argument("--exchange-step", action="store_true",
                    help="the default filter, whose range exchange carries an 11th step")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    cfg = MonteCarloConfig(scenario=load_scenario("walker_12x10"), estimator="distributed",
                           trials=1, seed=0)
    pb = build_problem(cfg)
    truth, meas, x0 = trial_truth_and_measurements(pb, 0)
    n = pb.model.n_sats
    planes, _slots = cfg.scenario.constellation.shells[0].plane_slot()
    f = DistributedFilter(pb.model, exchange_step=args.exchange_step)
    kept: dict[int, tuple] = {}
    solve = f._solve
    count = [0]

    def keep(st, dmask):
        solve(st, dmask)
        if count[0] in EPOCHS:
            kept[count[0]] = (st.Y.dense(), st.Y.diag.copy(), st.r[:, :, 0].copy(),
                              st.x.copy())
        count[0] += 1

    f._solve = keep
    t0 = time.perf_counter()
    f.run(x0, pb.P0_state, meas, truth=truth, rng=trial_generators(0, 0)["estimator"])
    rows = []
    for k in EPOCHS:
        Y, Dblocks, r, x = kept[k]
        u = np.linalg.solve(Y, r.reshape(-1))
        err = x - truth[k]

        def rms(a: np.ndarray) -> float:
            return float(np.sqrt((a.reshape(n, 6)[:, :3] ** 2).sum(1).mean()))

        Dd = sl.block_diag(*Dblocks)
        lam, V = sl.eigh(Y, Dd)  # V^T D V = I
        c = V.T @ Dd @ u
        low = {}
        for thr in THRESHOLDS:
            sel = lam < thr
            low[f"{thr:g}"] = {"n_modes": int(sel.sum()), "rms_m": rms(V[:, sel] @ c[sel])}
        rows.append({
            "epoch": k, "t_s": float(pb.model.t_s[k]),
            "estimate_error_rms_m": rms(err), "exact_error_rms_m": rms(err + u.reshape(n, 6)),
            "unsolved_rms_m": rms(u), "lambda_min": float(lam[0]), "lambda_max": float(lam[-1]),
            "unsolved_below": low,
            "captured_global_rigid": captured(rigid_modes(x, [np.ones(n, bool)]), u),
            "captured_plane_rigid": captured(
                rigid_modes(x, [planes == p for p in np.unique(planes)]), u),
        })
    out = {"scenario": "walker_12x10", "trial": 0, "seed": 0,
           "steps_per_epoch": f.steps_per_epoch, "epochs": rows,
           "wall_s": time.perf_counter() - t0}
    (args.out / "slow_modes.json").write_text(json.dumps(out, indent=1), encoding="utf-8")
    print("| t [s] | estimate | exact | unsolved | lambda_min | lambda_max | "
          + " | ".join(f"unsolved in lambda < {t:g}" for t in THRESHOLDS)
          + " | global rigid | plane rigid |")
    print("|" + "---|" * (8 + len(THRESHOLDS)))
    for r in rows:
        print(f"| {r['t_s']:.0f} | {r['estimate_error_rms_m']:.3g} m | "
              f"{r['exact_error_rms_m']:.3g} m | {r['unsolved_rms_m']:.3g} m | "
              f"{r['lambda_min']:.2e} | {r['lambda_max']:.4f} | "
              + " | ".join(f"{v['rms_m']:.3g} m ({v['n_modes']})"
                           for v in r["unsolved_below"].values())
              + f" | {r['captured_global_rigid']:.3f} | {r['captured_plane_rigid']:.3f} |")


if __name__ == "__main__":
    main()

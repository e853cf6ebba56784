"""Where the clocked centralised EKF's excess NEES comes from (docs/clocks.md).

Question: the centralised EKF with clock states (one-way ranging, TCXO, Walker 12 x 10, q = 0)
reaches its joint PCRB, but its NEES over all orbit states is about 1.11 over t >= 1000 s with
the harness's default priors.  Is that the clock model, the covariance arithmetic with clock
variances of (3e5 m)^2, or the EKF's linearisation at its estimates?

One Monte Carlo trial (the harness's truth, ranges and initial estimate) is filtered by
``ClockJointEKF`` with the chosen priors, or (``--variant linear``) by the same filter with its
rows and STMs evaluated at the truth: an exact linear Kalman filter of the error state, whose
NEES is 1 in expectation whatever the priors.  The NEES is split by state group (positions,
velocities, orbit states, clocks, all) and averaged over every 10th epoch of t >= 1000 s.

Run: ``python studies/clock_ekf_consistency.py --variant {default,clock1m,small,linear}
[--trial 0]`` (about 5 minutes per variant on one core).
"""

from __future__ import annotations

# %%
import argparse
import json

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from dyncrb.estimation.ekf import ClockJointEKF, propagate_step
from dyncrb.montecarlo import MonteCarloConfig
from dyncrb.montecarlo.problem import build_problem, trial_truth_and_measurements
from dyncrb.scenario import load_scenario, models_dir

PRIORS = {  # orbit and clock priors of the variants (MonteCarloConfig fields)
    "default": {},
    "clock1m": {"clock_prior_sigma_m": 1.0, "clock_prior_sigma_m_s": 1e-3},
    "small": {"prior_sigma_m": 1.0, "prior_sigma_m_s": 1e-3, "clock_prior_sigma_m": 1.0,
              "clock_prior_sigma_m_s": 1e-3},
    "linear": {},
}
GROUPS = {"positions": [0, 1, 2], "velocities": [3, 4, 5], "orbit": list(range(6)),
          "clocks": [6, 7], "all": list(range(8))}


class LinearisedAtTruth(ClockJointEKF):
    """``ClockJointEKF`` on the error state ``x - truth`` with rows and STMs at the truth."""

    def __init__(self, *args: object, truth: np.ndarray, **kw: object) -> None:
        super().__init__(*args, **kw)
        self.truth = truth
        self.k = 0

    def _transition(self, x: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        n = x.shape[0]
        _, Phi_o = propagate_step(self.truth[self.k - 1][:, :6], dt_s, rtol=self.rtol)
        Phi_c = self.clock.transition(dt_s)
        Phi = np.zeros((n, 8, 8))
        Phi[:, :6, :6] = Phi_o
        Phi[:, 6:, 6:] = Phi_c
        xn = np.einsum("nij,nj->ni", Phi, x)
        # the true clocks took a noise step the estimate does not know: the error moves by -w
        xn[:, 6:] -= self.truth[self.k][:, 6:] - self.truth[self.k - 1][:, 6:] @ Phi_c.T
        return xn, Phi

    def update_epoch(self, k: int, meas: object) -> None:
        rows = self.ranging.rows(k, self.truth[k])
        z = self.ranging.epoch_measurements(k, meas)
        if z.size:
            self._sparse_update(rows.H, (z - rows.h_m) - rows.H @ self.x, rows.var_m2)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--variant", choices=tuple(PRIORS), default="default")
    ap.add_argument("--trial", type=int, default=0)
    args = ap.parse_args()
    sc = load_scenario(models_dir() / "walker_12x10.toml").with_ranging("one_way", "tcxo")
    cfg = MonteCarloConfig(estimator="ekf-joint", trials=args.trial + 1, scenario=sc,
                           q_m2_s3=0.0, **PRIORS[args.variant])
    pb = build_problem(cfg)
    truth, meas, x0 = trial_truth_and_measurements(pb, args.trial)
    n, d = pb.model.n_sats, 8
    kw = {"q_m2_s3": 0.0, "rtol": cfg.scenario.propagation.rtol}
    if args.variant == "linear":
        f = LinearisedAtTruth(pb.model, pb.clock, pb.ranging.ranging, truth=truth, **kw)
        x_start, offset = x0 - truth[0], np.zeros_like(truth)
    else:
        f = ClockJointEKF(pb.model, pb.clock, pb.ranging.ranging, **kw)
        x_start, offset = x0, truth
    P0 = np.zeros((8, 8))
    P0[:6, :6], P0[6:, 6:] = pb.P0, pb.P0_clock
    f.x = x_start.ravel().copy()
    P = np.zeros((n, d, n, d))
    P[np.arange(n), :, np.arange(n), :] = P0
    f.P = P.reshape(d * n, d * n)
    idx = np.arange(n)
    cols = {g: (d * idx[:, None] + np.array(c)).ravel() for g, c in GROUPS.items()}
    t = pb.model.t_s
    nees: dict[str, list[float]] = {g: [] for g in GROUPS}
    for k in range(t.size):
        if isinstance(f, LinearisedAtTruth):
            f.k = k
        if k:
            f.predict_step(float(t[k] - t[k - 1]))
        f.update_epoch(k, meas)
        if t[k] >= 1000.0 and (k % 10 == 0 or k == t.size - 1):
            e = f.x - offset[k].ravel()
            for g, ix in cols.items():
                Pg = f.P[np.ix_(ix, ix)]
                nees[g].append(float(e[ix] @ cho_solve(cho_factor(Pg), e[ix])) / ix.size)
    res = {"variant": args.variant, "trial": args.trial, "priors": PRIORS[args.variant],
           "nees_per_dof_mean_t_ge_1000s": {g: float(np.mean(v)) for g, v in nees.items()}}
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

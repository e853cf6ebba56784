"""A Monte Carlo run's accuracy at one epoch in the statistics the bound tables use.

The bounds' tables report, over satellites, the mean of ``sqrt(tr P_pos)`` (and its median and
maximum), and the harness the root mean square over satellites and trials.  For a bound that
the harness cannot compute (the full-constellation joint PCRB with process noise, a multi-hour
run of its own, ``docs/joint_dense.md``), this script puts a finished run's errors in the
bound table's statistic, beside its per-satellite RMS over trials:

* ``rms``: ``sqrt(mean over satellites and trials of |e_pos|^2)`` (the harness's RMSE);
* ``mean_sat_rms``: the mean over satellites of ``sqrt(mean over trials of |e_pos|^2)``, the
  analogue of the mean of ``sqrt(tr P_pos)``.  With ``N`` trials a satellite's RMS has
  ``3 N`` degrees of freedom and is biased low (for Gaussian errors with equal variances by
  ``E sqrt(chi2_k / k)``, printed as ``jensen``: 0.979 for 4 trials); the script does not
  correct it;
* the median and maximum over satellites of the same RMS;

and, with ``--reference-mean-m``, the ratio of ``mean_sat_rms`` to a reference bound's mean of
``sqrt(tr P_pos)`` (say which bound).  The harness's own bounds in ``bounds.npz`` are reported
in the same statistics.

    python studies/mc_final_epoch.py RUN_DIR [--t-s T] [--reference-mean-m X]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
from _provenance import commit
from scipy.special import gammaln


def jensen_factor(k: int) -> float:
    """``E sqrt(chi2_k / k)`` (the low bias of an RMS over ``k`` Gaussian components)."""
    return math.sqrt(2.0 / k) * math.exp(gammaln((k + 1) / 2.0) - gammaln(k / 2.0))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run", type=Path, help="a finished `dyncrb montecarlo` output folder")
    p.add_argument("--t-s", type=float, default=None,
                   help="epoch [s] (default: the last); the nearest epoch is taken")
    p.add_argument("--reference-mean-m", type=float, default=None,
                   help="a bound's mean over satellites of sqrt(tr P_pos) at that epoch [m]")
    a = p.parse_args(argv)
    s = json.loads((a.run / "summary.json").read_text(encoding="utf-8"))
    t = np.asarray(s["t_s"], dtype=float)
    k = t.size - 1 if a.t_s is None else int(np.argmin(np.abs(t - a.t_s)))
    files = sorted((a.run / "trials").glob("trial_*.npz"))
    if not files:
        raise SystemExit(f"{a.run}: no trial files")
    e2 = np.stack([np.load(f)["pos_err2"][k] for f in files])  # (trials, sats)
    sat_rms = np.sqrt(e2.mean(axis=0))
    out = {"run": str(a.run), "commit": commit(), "t_s": float(t[k]), "trials": len(files),
           "n_sats": int(e2.shape[1]), "rms_m": float(np.sqrt(e2.mean())),
           "mean_sat_rms_m": float(sat_rms.mean()), "median_sat_rms_m": float(
               np.median(sat_rms)), "max_sat_rms_m": float(sat_rms.max()),
           "jensen": jensen_factor(3 * len(files)), "bounds": {}}
    bfile = a.run / "bounds.npz"
    if bfile.exists():
        b = np.load(bfile)
        for name in b.files:
            if name == "fingerprint":
                continue
            tr = np.asarray(b[name])[k]
            out["bounds"][name] = {"sqrt_mean_tr_m": float(np.sqrt(tr.mean())),
                                   "mean_sqrt_tr_m": float(np.sqrt(tr).mean())}
    if a.reference_mean_m is not None:
        out["reference_mean_m"] = a.reference_mean_m
        out["mean_sat_rms_over_reference"] = out["mean_sat_rms_m"] / a.reference_mean_m
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

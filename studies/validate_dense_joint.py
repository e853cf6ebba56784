"""Validation of the dense joint PCRB's covariance form against its information form.

For one shell (or its first ``--planes`` planes), every combination of q in {1e-6, 0}, anchored
(the scenario's stations) and anchorless relative (rotation about z), flat and finite (1 km,
1 m/s) prior: the largest relative difference of ``sqrt(tr P_pos)`` over the satellites and
the epochs from the one at which the covariance form took over; for the anchorless case also
the information form against itself with the satellites renumbered (its own rounding noise);
for q = 0 with a flat prior on a whole shell, both against the sparse path.

Usage: python studies/validate_dense_joint.py SCENARIO DURATION_S [--planes K]
           [--out results/validate_dense_joint]
Prints one JSON line per case and writes OUT/<scenario>[_<K>planes].json.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from dyncrb.bounds.joint import joint_pcrb_dense, joint_pcrb_sparse, step_transition_matrices
from dyncrb.bounds.pcrb import white_acceleration_factor
from dyncrb.measurement.model import RangeModel
from dyncrb.propagation.initial import initial_states
from dyncrb.propagation.j2 import propagate_numerical
from dyncrb.scenario import load_scenario


def _rel(x: np.ndarray, y: np.ndarray, sel: np.ndarray) -> float | None:
    return float(np.max(np.abs(x[sel] - y[sel]) / y[sel])) if sel.any() else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario")
    ap.add_argument("duration_s", type=float)
    ap.add_argument("--planes", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("results/validate_dense_joint"))
    args = ap.parse_args()
    name, dur, planes = args.scenario, args.duration_s, args.planes
    sc = load_scenario(name).with_time(duration_s=dur)
    const = sc.constellation
    r0, v0 = initial_states(const, sc.propagation.init)
    traj = propagate_numerical(r0, v0, sc.t_s, rtol=sc.propagation.rtol, with_stm=True)
    Phi = step_transition_matrices(traj.stm)
    model = RangeModel.from_scenario(sc, traj)
    r, v = traj.r_m, traj.v_m_s
    if planes:
        sel = np.arange(planes * sc.shells[0].sats_per_plane)
        model = model.subset(sats=sel)
        r, v, Phi = r[:, sel], v[:, sel], Phi[:, sel]
    n = r.shape[1]
    rows = []
    cases = (("anchored", model, "none"), ("anchorless", model.without_stations(), "rotation_z"))
    for q in (1e-6, 0.0):
        G = white_acceleration_factor(sc.time.step_s, q) if q else None
        for case, mm, gauge in cases:
            for prior in ("flat", "finite"):
                J0 = None if prior == "flat" else np.broadcast_to(
                    np.diag([1e-6] * 3 + [1.0] * 3), (n, 6, 6)).copy()
                kw = {"G_sat": G, "J0_diag": J0, "gauge": gauge}
                t0 = time.perf_counter()
                ref = joint_pcrb_dense(mm, r, v, Phi, method="information", **kw)
                t_ref = time.perf_counter() - t0
                t0 = time.perf_counter()
                fast = joint_pcrb_dense(mm, r, v, Phi, **kw)
                t_fast = time.perf_counter() - t0
                ra, rb = ref.position_rcrb_m(), fast.position_rcrb_m()
                k0 = fast.info["covariance_from_epoch"]
                after = np.isfinite(ra)
                after[: len(ra) if k0 is None else k0] = False
                row = {"scenario": name, "planes": planes or None, "n_sats": n, "q_m2_s3": q,
                       "case": case, "prior": prior, "covariance_from_epoch": k0,
                       "cov_vs_info": _rel(rb, ra, after), "information_s": t_ref,
                       "covariance_s": t_fast}
                if case == "anchorless":
                    perm = np.random.default_rng(1).permutation(n)
                    back = np.argsort(perm)
                    other = joint_pcrb_dense(
                        mm.subset(sats=perm), r[:, perm], v[:, perm], Phi[:, perm],
                        method="information", G_sat=G, gauge=gauge,
                        J0_diag=None if J0 is None else J0[perm])
                    row["info_vs_renumbered"] = _rel(other.position_rcrb_m()[:, back], ra,
                                                     after)
                if q == 0 and prior == "flat" and not planes:
                    rs = joint_pcrb_sparse(const, mm, r, v, Phi, gauge=gauge).position_rcrb_m()
                    ok = after & np.isfinite(rs)
                    row["cov_vs_sparse"] = _rel(rb, rs, ok)
                    row["info_vs_sparse"] = _rel(ra, rs, ok)
                rows.append(row)
                print(json.dumps(row), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    tag = name + (f"_{planes}planes" if planes else "")
    (args.out / f"{tag}.json").write_text(json.dumps(rows, indent=1), encoding="utf-8")


if __name__ == "__main__":
    main()

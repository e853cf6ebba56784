"""Benchmark of the dynamic bounds on the full Starlink constellation.

Question: can the exact joint PCRB of all 1584 satellites (9504 states) run at all 573 epochs
of an orbit on a 2-core machine?  Targets: joint PCRB with Q = 0, anchored and anchorless, all
epochs, under 10 minutes; per-satellite PCRB for all satellites and epochs under 5 s.  For
comparison the dense exact path (needed for Q > 0) is timed per epoch on sub-constellations of
increasing size and extrapolated (it scales as (6n)^3) to the full constellation.

Peak memory is the peak of traced allocations (tracemalloc; numpy reports to it).
Output: a table and ``results/benchmarks/dynamic.json``.

Run: ``python studies/benchmark_dynamic.py [--epochs N]`` (default: all 573)
"""

from __future__ import annotations

# %%
import argparse
import json
import os
import platform
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

import dyncrb
from dyncrb.bounds.dynamic import per_satellite_pcrb
from dyncrb.bounds.fim import per_satellite_fim
from dyncrb.bounds.joint import joint_pcrb_dense, joint_pcrb_sparse, step_transition_matrices
from dyncrb.bounds.pcrb import white_acceleration_factor
from dyncrb.propagation import initial_states, propagate_numerical


def _timed(fn):
    tracemalloc.start()
    t0 = time.perf_counter()
    out = fn()
    dt = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return out, dt, peak


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and write results/benchmarks/dynamic.json."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--epochs", type=int, default=573, help="epochs of the joint runs")
    ap.add_argument("--out", type=Path, default=Path("results/benchmarks/dynamic.json"))
    args = ap.parse_args(argv)
    sc = dyncrb.load_scenario()
    const = sc.constellation
    t = sc.t_s[: args.epochs]
    res: dict[str, dict[str, float]] = {}
    print(f"{const.n_sats} satellites x {t.size} epochs; {os.cpu_count()} CPUs", flush=True)
    r0, v0 = initial_states(const, "osculating")
    traj, dt, peak = _timed(lambda: propagate_numerical(r0, v0, t, with_stm=True))
    res["propagation_with_stm"] = {"s": dt, "peak_mib": peak}
    model = dyncrb.RangeModel.from_scenario(sc, traj)
    Phi = step_transition_matrices(traj.stm)
    F = per_satellite_fim(model, traj.r_m)
    for q in (0.0, 1e-8):
        G = white_acceleration_factor(sc.time.step_s, q) if q else None
        _, dt, peak = _timed(lambda G=G: per_satellite_pcrb(t, Phi, F, G=G))
        res[f"per_satellite_pcrb_q{q:g}"] = {"s": dt, "peak_mib": peak}
        print(f"per-satellite PCRB q={q:g}: {dt:.2f} s", flush=True)
    for case, m, gauge in (("anchored", model, "none"),
                           ("anchorless", model.without_stations(), "rotation_z")):
        _, dt, peak = _timed(lambda m=m, gauge=gauge: joint_pcrb_sparse(
            const, m, traj.r_m, traj.v_m_s, Phi, gauge=gauge))
        res[f"joint_pcrb_q0_sparse_{case}"] = {"s": dt, "per_epoch_s": dt / t.size,
                                               "peak_mib": peak}
        print(f"joint PCRB Q=0 sparse {case}: {dt:.1f} s ({dt / t.size:.3f} s/epoch)",
              flush=True)
    S = const.shells[0].sats_per_plane
    n_ep = 6
    for planes in (4, 8, 16):
        n = planes * S
        sub = model.without_stations().subset(sats=np.arange(n), epochs=np.arange(n_ep))
        Gq = white_acceleration_factor(sc.time.step_s, 1e-8)
        _, dt, peak = _timed(lambda n=n, sub=sub, Gq=Gq: joint_pcrb_dense(
            sub, traj.r_m[:n_ep, :n], traj.v_m_s[:n_ep, :n], Phi[: n_ep - 1, :n], G_sat=Gq))
        res[f"joint_pcrb_dense_{n}_sats"] = {"per_epoch_s": dt / n_ep, "peak_mib": peak}
        print(f"dense joint PCRB, {n} satellites: {dt / n_ep:.3f} s/epoch", flush=True)
    n_big = 16 * S
    per_big = res[f"joint_pcrb_dense_{n_big}_sats"]["per_epoch_s"]
    res["joint_pcrb_dense_full_extrapolated"] = {
        "per_epoch_s": per_big * (const.n_sats / n_big) ** 3,
        "note": "(6n)^3 scaling from the largest measured size"}
    targets = {"per_satellite_pcrb_q0": 5.0, "joint_q0_both_cases_all_epochs": 600.0}
    both = (res["joint_pcrb_q0_sparse_anchored"]["s"]
            + res["joint_pcrb_q0_sparse_anchorless"]["s"])
    res["joint_q0_both_cases_all_epochs"] = {"s": both}
    print(f"joint Q=0, anchored + anchorless, {t.size} epochs: {both:.1f} s (target 600 s)")
    print(f"dense path extrapolated to {const.n_sats} satellites: "
          f"{res['joint_pcrb_dense_full_extrapolated']['per_epoch_s']:.0f} s/epoch")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    meta = {"machine": platform.platform(), "cpus": os.cpu_count(), "numpy": np.__version__,
            "n_sats": const.n_sats, "n_epochs": int(t.size)}
    args.out.write_text(json.dumps({"meta": meta, "results": res, "targets_s": targets},
                                   indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


# %%
if __name__ == "__main__":
    sys.exit(main())

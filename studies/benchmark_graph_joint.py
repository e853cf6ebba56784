"""Benchmark of the joint Q = 0 PCRB of any link graph (``joint_pcrb_graph``).

Questions.  (1) On Starlink Phase 1 (72 x 22, one shell), how does the general path compare
with the plane-banded ``joint_pcrb_sparse``, with the plane ordering and with the automatic
Cuthill-McKee ordering?  (2) On a synthetic multi-shell constellation of 9341 satellites (seven
Walker shells of the real shell sizes, uneven planes: 31 satellites dropped at random, +grid
per shell, no cross-shell links), what does an orbit (570 epochs at 10 s) of every shell's
exact joint bound, anchored and anchorless relative, cost?  Target of the integrated study:
both cases, one orbit, 2 cores, well under 20 minutes and < 8 GB.

Timings are wall-clock seconds per epoch over a few epochs, extrapolated linearly (the cost
per epoch does not grow along the orbit: the layout is fixed once every link has measured).
Peak memory: the peak of traced allocations of each call (tracemalloc; numpy reports to it)
and the process's peak RSS.  The machine may be shared: rerun for stable numbers.

Run: ``python studies/benchmark_graph_joint.py [--epochs-p1 N] [--epochs-multi N]``;
writes ``results/benchmarks/graph_joint.json``.
"""

from __future__ import annotations

# %%
import argparse
import json
import math
import os
import platform
import resource
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

import dyncrb
from dyncrb.bounds.graph import _flops, _GraphLayout, joint_pcrb_graph
from dyncrb.bounds.joint import joint_pcrb_sparse, step_transition_matrices
from dyncrb.constellation import Constellation, WalkerShell
from dyncrb.measurement import RangeModel
from dyncrb.propagation import initial_states, propagate_numerical
from dyncrb.propagation.frames import ecef_to_inertial
from dyncrb.topology import LinkConstraints, ground_visibility, link_mask, plus_grid_links

ORBIT_EPOCHS = 570
#: (P, S, inclination deg, altitude km): plausible Starlink-like shells, 9372 before drops
SHELLS = [(72, 22, 53.0, 550), (72, 22, 53.2, 540), (36, 20, 70.0, 570), (6, 58, 97.6, 560),
          (72, 27, 53.0, 480), (72, 21, 43.0, 485), (48, 35, 33.0, 525)]
N_DROP = 31


class _Clock:
    """``progress`` callback recording when each epoch ends."""

    def __init__(self) -> None:
        self.stamps = [time.perf_counter()]

    def __call__(self, k: int, n_t: int) -> None:
        self.stamps.append(time.perf_counter())

    def steady_s(self) -> float:
        """Median seconds per epoch over the second half (the first epochs are singular and
        cheap)."""
        d = np.diff(self.stamps)
        return float(np.median(d[d.size // 2:]))


def _timed(fn):
    tracemalloc.start()
    t0 = time.perf_counter()
    out = fn()
    dt = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return out, dt, peak


def _rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _stations(sc, t, r_m):
    st = sc.ground.stations
    era = 7.292115e-5 * t
    vis = ground_visibility(r_m, era, st.ecef_m(), st.up_ecef(),
                            elevation_mask_rad=sc.ground.elevation_mask_rad)
    return vis, ecef_to_inertial(st.ecef_m(), era)


def _multi_shell(t, seed=0):
    shells = [WalkerShell(P, S, 1, h * 1e3, math.radians(i), raan0_rad=0.1 * k, name=f"s{k}")
              for k, (P, S, i, h) in enumerate(SHELLS)]
    const = Constellation(shells)
    n0 = const.n_sats
    keep = np.sort(np.random.default_rng(seed).permutation(n0)[N_DROP:])
    new = np.full(n0, -1)
    new[keep] = np.arange(keep.size)
    links = new[plus_grid_links(const)]
    links = links[(links >= 0).all(axis=1)]
    plane = np.concatenate([1000 * k + sh.plane_slot()[0]
                            for k, sh in enumerate(shells)])[keep]
    shell = np.repeat(np.arange(len(shells)), [sh.n_sats for sh in shells])[keep]
    r0, v0 = initial_states(const, "osculating")
    return const, keep, links, plane, shell, r0[keep], v0[keep]


def _case_runs(res, key, fn_by_case, n_ep):
    for case, fn in fn_by_case.items():
        clock = _Clock()
        jb, dt, peak = _timed(lambda fn=fn, clock=clock: fn(clock))
        per = clock.steady_s()
        res[f"{key}_{case}"] = {"per_epoch_s": per, "orbit_s": per * ORBIT_EPOCHS,
                                "mean_per_epoch_s": dt / n_ep, "peak_traced_mib": peak,
                                "singular_epochs": int(jb.singular.sum())}
        print(f"  {key} {case}: {per:.3f} s/epoch steady (mean {dt / n_ep:.3f}; "
              f"{int(jb.singular.sum())} of {n_ep} epochs singular) -> "
              f"{per * ORBIT_EPOCHS:.0f} s per orbit; peak traced {peak:.0f} MiB", flush=True)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and write results/benchmarks/graph_joint.json."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--epochs-p1", type=int, default=20, help="epochs on Starlink Phase 1")
    ap.add_argument("--epochs-multi", type=int, default=10, help="epochs on 9341 satellites")
    ap.add_argument("--out", type=Path, default=Path("results/benchmarks/graph_joint.json"))
    args = ap.parse_args(argv)
    res: dict[str, dict[str, float]] = {}
    sc = dyncrb.load_scenario()
    print(f"{os.cpu_count()} CPUs; {platform.platform()}", flush=True)

    # ---- (1) Starlink Phase 1 -----------------------------------------------------------
    const = sc.constellation
    n_ep = args.epochs_p1
    t = sc.t_s[:n_ep]
    r0, v0 = initial_states(const, "osculating")
    traj = propagate_numerical(r0, v0, t, with_stm=True)
    model = RangeModel.from_scenario(sc, traj)
    models = {"anchored": model, "anchorless": model.without_stations()}
    links = model.links
    Phi = step_transition_matrices(traj.stm)
    plane = const.shells[0].plane_slot()[0]
    print(f"Starlink Phase 1: {const.n_sats} satellites, {n_ep} epochs", flush=True)
    blocks = {c: m.information_blocks(traj.r_m) for c, m in models.items()}
    gauge = {"anchored": "none", "anchorless": "rotation_z"}
    _case_runs(res, "p1_sparse_plane_banded", {
        c: (lambda p, c=c: joint_pcrb_sparse(const, models[c], traj.r_m, traj.v_m_s, Phi,
                                             gauge=gauge[c], progress=p))
        for c in gauge}, n_ep)
    for name, lv in (("graph_planes", plane), ("graph_cuthill_mckee", None)):
        _case_runs(res, f"p1_{name}", {
            c: (lambda p, c=c, lv=lv: joint_pcrb_graph(
                t, traj.r_m, traj.v_m_s, Phi, links, *blocks[c], gauge=gauge[c], levels=lv,
                progress=p))
            for c in gauge}, n_ep)
    for name, lv in (("planes", plane), ("cuthill_mckee", None)):
        lay = _GraphLayout(const.n_sats, links, np.ones(len(links), bool),
                           None if lv is None else np.asarray(lv))
        comp = lay.components[0]
        res[f"p1_layout_{name}"] = {"levels": int(comp.sizes.size),
                                    "max_level_sats": int(comp.sizes.max()),
                                    "cyclic": bool(comp.cyclic),
                                    "est_gflop": _flops(comp.sizes, comp.cyclic) / 1e9}
        print(f"  layout {name}: {comp.sizes.size} levels, widest {comp.sizes.max()} sats, "
              f"cyclic {comp.cyclic}, {_flops(comp.sizes, comp.cyclic) / 1e9:.1f} GFLOP",
              flush=True)


    # ---- (2) synthetic multi-shell constellation -----------------------------------------
    n_ep = args.epochs_multi
    t = sc.t_s[:n_ep]
    _, _, links, plane, shell, r0, v0 = _multi_shell(t)
    n = r0.shape[0]
    t0 = time.perf_counter()
    traj = propagate_numerical(r0, v0, t, with_stm=True)
    print(f"multi-shell: {n} satellites in {len(SHELLS)} shells, {links.shape[0]} links, "
          f"{n_ep} epochs (propagation with STMs {time.perf_counter() - t0:.1f} s)", flush=True)
    active, _ = link_mask(traj.r_m, links, LinkConstraints(max_heads=4, max_range_m=5016e3))
    Phi = step_transition_matrices(traj.stm)
    vis, r_gs = _stations(sc, t, traj.r_m)
    m = sc.measurement
    model = RangeModel.from_arrays(t, links, active, n, m.sigma_m, sigma_gs_m=m.sigma_gs_m,
                                   gs_visible=vis, r_gs_m=r_gs)
    blocks = {"anchored": model.information_blocks(traj.r_m),
              "anchorless": model.without_stations().information_blocks(traj.r_m)}
    _case_runs(res, "multi_graph_planes", {
        c: (lambda p, c=c: joint_pcrb_graph(t, traj.r_m, traj.v_m_s, Phi, links, *blocks[c],
                                            gauge=gauge[c], levels=plane, progress=p))
        for c in gauge}, n_ep)
    ever = active.any(axis=0)
    lay = _GraphLayout(n, links, ever, plane)
    res["multi_layout"] = {"components": int(lay.n_comp), "singletons": int(lay.singletons.size)}
    print(f"  {lay.n_comp} components ({lay.singletons.size} lone satellites)", flush=True)
    # per shell (anchored): the breakdown, and the bound on parallel processes over shells
    for k in range(len(SHELLS)):
        sel = np.flatnonzero(shell == k)
        loc = np.full(n, -1)
        loc[sel] = np.arange(sel.size)
        lm = (loc[links] >= 0).all(axis=1)
        D, L = blocks["anchored"]
        sub = lay.components
        orders = sorted({c.ordering for c in sub if shell[c.sats[0]] == k})
        clock = _Clock()
        _, _, peak = _timed(lambda sel=sel, lm=lm, loc=loc, D=D, L=L, c=clock:
                             joint_pcrb_graph(t, traj.r_m[:, sel], traj.v_m_s[:, sel],
                                              Phi[:, sel], loc[links[lm]], D[:, sel], L[:, lm],
                                              levels=plane[sel], progress=c))
        P, S, inc, h = SHELLS[k]
        res[f"multi_shell_{k}_anchored"] = {"sats": int(sel.size),
                                            "per_epoch_s": clock.steady_s(),
                                            "peak_traced_mib": peak, "ordering": orders}
        print(f"  shell {k} ({P}x{S}, {inc} deg, {h} km, {sel.size} sats, {orders}): "
              f"{clock.steady_s():.3f} s/epoch steady", flush=True)
    tot = {c: res[f"multi_graph_planes_{c}"]["orbit_s"] for c in gauge}
    res["multi_orbit_both_cases_serial_s"] = {"s": sum(tot.values())}
    res["multi_orbit_both_cases_2_processes_s"] = {"s": max(tot.values())}
    res["process_peak_rss_mib"] = {"mib": _rss_mib()}
    print(f"one orbit ({ORBIT_EPOCHS} epochs), anchored + anchorless: "
          f"{sum(tot.values()) / 60:.1f} min serial, {max(tot.values()) / 60:.1f} min as two "
          f"processes on 2 cores (target well under 20 min); peak RSS {_rss_mib():.0f} MiB",
          flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    meta = {"machine": platform.platform(), "cpus": os.cpu_count(), "numpy": np.__version__,
            "epochs_p1": args.epochs_p1, "epochs_multi": args.epochs_multi, "n_multi": n}
    args.out.write_text(json.dumps({"meta": meta, "results": res}, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


# %%
if __name__ == "__main__":
    sys.exit(main())

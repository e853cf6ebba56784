"""Benchmark of the foundation: propagation, per-satellite CRB and the whole paper run.

Question: are the vectorised kernels fast enough to make the full Starlink constellation
(1584 satellites x 573 epochs) interactive?  Targets on a 2-core machine: numerical J2 < 3 s,
analytic model < 0.5 s, per-satellite CRB for all epochs and satellites < 1 s, the whole
``dyncrb paper`` without figure rendering < 60 s.

Each kernel is timed ``--repeat`` times in this process (median and min reported); its peak
memory is the peak of traced allocations (``tracemalloc``, which numpy reports to) above the
inputs.  The whole paper run is timed as a separate process; its peak memory is the child's
maximum resident set size.  Output: a table on stdout and ``results/benchmarks/foundation.json``.

Run: ``python studies/benchmark_foundation.py [--repeat 5]``
"""

from __future__ import annotations

# %%
import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import numpy as np

import dyncrb
from dyncrb.bounds import crb_neighbours_known, per_satellite_fim
from dyncrb.measurement import RangeModel
from dyncrb.propagation import initial_states, propagate_numerical, propagate_secular


def _measure(fn: Callable[[], object], repeat: int) -> dict[str, float]:
    times = []
    peak = 0
    for _ in range(repeat):
        tracemalloc.start()
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
        peak = max(peak, tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
    return {"median_s": statistics.median(times), "min_s": min(times),
            "max_s": max(times), "peak_mib": peak / 2**20, "repeat": repeat}


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and write results/benchmarks/foundation.json."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="repetitions of each kernel")
    ap.add_argument("--out", type=Path, default=Path("results/benchmarks/foundation.json"))
    args = ap.parse_args(argv)

    sc = dyncrb.load_scenario()
    const = sc.constellation
    t = sc.t_s
    r0, v0 = initial_states(const, "osculating")
    el = const.mean_elements()
    res: dict[str, dict[str, float]] = {}
    print(f"{const.n_sats} satellites x {t.size} epochs; {os.cpu_count()} CPUs", flush=True)

    res["numerical_j2"] = _measure(lambda: propagate_numerical(r0, v0, t), args.repeat)
    res["analytic_secular_j2"] = _measure(
        lambda: propagate_secular(el["a_m"], el["inc_rad"], el["raan_rad"], el["u_rad"], t),
        args.repeat)
    traj = propagate_numerical(r0, v0, t)
    model = RangeModel.from_scenario(sc, traj)
    free = model.without_stations()

    def crb_anchorless() -> None:
        crb_neighbours_known(per_satellite_fim(free, traj.r_m))

    def crb_anchored() -> None:
        crb_neighbours_known(per_satellite_fim(model, traj.r_m))

    res["per_satellite_crb_anchorless"] = _measure(crb_anchorless, args.repeat)
    res["per_satellite_crb_anchored"] = _measure(crb_anchored, args.repeat)
    res["links_and_visibility"] = _measure(lambda: RangeModel.from_scenario(sc, traj),
                                           args.repeat)

    paper_runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(max(1, args.repeat // 2)):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "dyncrb.cli", "paper", "--out", tmp,
                            "--no-figures", "--quiet"], check=True, stdout=subprocess.DEVNULL)
            paper_runs.append(time.perf_counter() - t0)
    rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024  # KiB -> MiB (Linux)
    res["dyncrb_paper_no_figures"] = {
        "median_s": statistics.median(paper_runs), "min_s": min(paper_runs),
        "max_s": max(paper_runs), "peak_rss_mib": rss, "repeat": len(paper_runs)}

    targets = {"numerical_j2": 3.0, "analytic_secular_j2": 0.5,
               "per_satellite_crb_anchorless": 1.0, "per_satellite_crb_anchored": 1.0,
               "dyncrb_paper_no_figures": 60.0}
    print(f"{'kernel':34s} {'median s':>9s} {'min s':>8s} {'peak MiB':>9s} {'target s':>9s}")
    for k, v in res.items():
        peak = v.get("peak_mib", v.get("peak_rss_mib", float("nan")))
        tgt = targets.get(k)
        print(f"{k:34s} {v['median_s']:9.3f} {v['min_s']:8.3f} {peak:9.1f} "
              f"{'' if tgt is None else f'{tgt:9.1f}'}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    meta = {"machine": platform.platform(), "cpus": os.cpu_count(),
            "python": platform.python_version(), "numpy": np.__version__,
            "dyncrb": dyncrb.__version__, "n_sats": const.n_sats, "n_epochs": int(t.size)}
    args.out.write_text(json.dumps({"meta": meta, "results": res, "targets_s": targets},
                                   indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


# %%
if __name__ == "__main__":
    sys.exit(main())

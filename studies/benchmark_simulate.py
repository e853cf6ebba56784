"""Whole-process time of ``dyncrb simulate`` (one orbit of the built-in 1584-satellite
scenario) against hapsira propagating the same satellites in its own environment.

Question: how long does a user wait for the constellation's trajectory, from the shell prompt
back to the prompt (imports, the IERS epoch, propagation, the output file), and how does that
compare with the standard Python astrodynamics library?  Target (issue 15): at most 2 s for
dyncrb, at least 35x faster than hapsira's whole process.

Both commands run as separate processes, in turn (dyncrb, hapsira, dyncrb, ...), so a drift
in the machine's speed affects both; each run's wall time is measured around the process and
its peak resident memory read from the operating system (``os.wait4``).  hapsira's run
(``studies/hapsira_constellation.py``) starts from dyncrb's initial states, samples the same
epochs and prints its largest position difference to dyncrb (a check that both compute the
same trajectories).  Output: a table on stdout and ``results/benchmarks/simulate.json``.

Run::

    python3 -m venv results/venv-hapsira
    results/venv-hapsira/bin/pip install hapsira "astropy<6"   # hapsira 0.18 needs astropy < 6
    python studies/benchmark_simulate.py [--repeat 3] [--hapsira-python PYTHON]
"""

from __future__ import annotations

# %%
import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def run_process(cmd: list[str]) -> tuple[float, float, str]:
    """Run ``cmd``; its wall time [s], peak RSS [MiB] and standard output."""
    with tempfile.TemporaryFile(mode="w+") as out:
        start = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        text = out.read()
    if proc.returncode != 0:
        raise SystemExit(f"benchmark: {' '.join(cmd)} failed ({proc.returncode}): {text[-500:]}")
    return wall, usage.ru_maxrss / 1024.0, text


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3, help="runs of each command (default 3)")
    ap.add_argument("--hapsira-python", default=str(ROOT / "results/venv-hapsira/bin/python"),
                    help="python of an environment with hapsira (default results/venv-hapsira)")
    ap.add_argument("--out", type=Path, default=ROOT / "results/benchmarks/simulate.json")
    args = ap.parse_args()
    dyncrb_exe = shutil.which("dyncrb", path=str(Path(sys.executable).parent)) or "dyncrb"
    with tempfile.TemporaryDirectory() as tmp:
        states = Path(tmp) / "dyncrb.npz"
        dyncrb_cmd = [dyncrb_exe, "simulate", "--out", str(states), "--quiet"]
        hapsira_cmd = [args.hapsira_python, str(ROOT / "studies/hapsira_constellation.py"),
                       str(states), str(Path(tmp) / "hapsira.npz")]
        run_process(dyncrb_cmd)  # warm-up: the IERS cache and the file system
        runs: dict[str, list[tuple[float, float]]] = {"dyncrb": [], "hapsira": []}
        check = ""
        for k in range(args.repeat):
            states.unlink()
            runs["dyncrb"].append(run_process(dyncrb_cmd)[:2])
            wall, rss, text = run_process(hapsira_cmd)
            runs["hapsira"].append((wall, rss))
            check = text.strip().splitlines()[-1]
            print(f"run {k + 1}/{args.repeat}: dyncrb {runs['dyncrb'][-1][0]:.2f} s, "
                  f"hapsira {wall:.1f} s", flush=True)
    med = {name: statistics.median(w for w, _ in r) for name, r in runs.items()}
    ratios = [h[0] / d[0] for d, h in zip(runs["dyncrb"], runs["hapsira"], strict=True)]
    result = {
        "question": "whole-process time of `dyncrb simulate` (1584 satellites, one orbit at "
                    "10 s, numerical two-body + J2, .npz) against hapsira's whole process",
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                    "python": platform.python_version()},
        "repeat": args.repeat,
        "dyncrb_wall_s": [w for w, _ in runs["dyncrb"]],
        "dyncrb_peak_rss_mib": [m for _, m in runs["dyncrb"]],
        "hapsira_wall_s": [w for w, _ in runs["hapsira"]],
        "hapsira_peak_rss_mib": [m for _, m in runs["hapsira"]],
        "dyncrb_median_s": med["dyncrb"],
        "hapsira_median_s": med["hapsira"],
        "ratio_per_pair": ratios,
        "ratio_median": statistics.median(ratios),
        "hapsira_check": check,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    print(f"dyncrb simulate: median {med['dyncrb']:.2f} s "
          f"(peak RSS {max(m for _, m in runs['dyncrb']):.0f} MiB)")
    print(f"hapsira:         median {med['hapsira']:.1f} s "
          f"(peak RSS {max(m for _, m in runs['hapsira']):.0f} MiB)")
    print(f"ratio (pair by pair, median): {result['ratio_median']:.1f}x; {check}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

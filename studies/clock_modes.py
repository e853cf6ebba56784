"""Clock states and ranging modes on Walker 12 x 10: the per-satellite and the joint PCRB after
one orbit (anchored, Q = 0 for the orbits) for each clock preset and ranging mode.

Usage: python studies/clock_modes.py [--scenario walker_12x10] [--out results/clock_modes]
[--clocks tcxo ocxo rubidium] [--modes two_way one_way dual_one_way]
Prints one JSON line per case and writes OUT/clock_modes.json.  The mean over satellites of
sqrt(tr P_pos) at the last epoch [m].  The clocks start unsynchronised: prior sigma 3e5 m
(1 ms) on c dt and 10 m/s (3e-8) on c ddt/dt.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from dyncrb.bounds.clock_crb import (
    joint_pcrb_with_clock,
    per_satellite_fim_with_clock,
    per_satellite_pcrb_with_clock,
)
from dyncrb.bounds.joint import joint_pcrb_sparse, step_transition_matrices
from dyncrb.clocks import clock_preset
from dyncrb.measurement.model import RangeModel
from dyncrb.propagation.initial import initial_states
from dyncrb.propagation.j2 import propagate_numerical
from dyncrb.scenario import load_scenario

PRIOR = (3e5, 10.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="walker_12x10")
    ap.add_argument("--out", type=Path, default=Path("results/clock_modes"))
    ap.add_argument("--clocks", nargs="+", default=["tcxo", "ocxo", "rubidium"])
    ap.add_argument("--modes", nargs="+", default=["two_way", "one_way", "dual_one_way"])
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    r0, v0 = initial_states(sc.constellation, sc.propagation.init)
    tr = propagate_numerical(r0, v0, sc.t_s, rtol=sc.propagation.rtol, with_stm=True)
    Phi = step_transition_matrices(tr.stm)
    m = RangeModel.from_scenario(sc, tr)
    rows = [{"clock": None, "mode": "synchronised", "joint_pcrb_m": float(joint_pcrb_sparse(
        sc.constellation, m, tr.r_m, tr.v_m_s, Phi).position_rcrb_m()[-1].mean())}]
    print(json.dumps(rows[-1]), flush=True)
    for clk in args.clocks:
        for mode in args.modes:
            t0 = time.perf_counter()
            F4 = per_satellite_fim_with_clock(m, tr.r_m, mode)
            ps = per_satellite_pcrb_with_clock(sc.t_s, Phi, F4, clock_preset(clk),
                                               clock_prior_sigma=PRIOR)
            jb = joint_pcrb_with_clock(m, tr.r_m, Phi, clock_preset(clk), mode,
                                       clock_prior_sigma=PRIOR)
            rows.append({"clock": clk, "mode": mode,
                         "per_satellite_pcrb_m": float(ps.position_rcrb_m()[-1].mean()),
                         "joint_pcrb_m": float(jb.position_rcrb_m()[-1].mean()),
                         "s": time.perf_counter() - t0})
            print(json.dumps(rows[-1]), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "clock_modes.json").write_text(json.dumps(rows, indent=1), encoding="utf-8")


if __name__ == "__main__":
    main()

"""The paper's instantaneous per-satellite bound with the satellite's clock as a nuisance, for
each ranging mode, on the built-in Starlink Phase 1 scenario (the first 10 minutes).

Usage: python studies/clock_instantaneous.py [--scenario starlink_phase1] [--duration-s 600]
Prints the mean over satellites and epochs of sqrt(tr F^-1) [m] (the paper's convention) and
the fraction of singular satellite-epochs, anchored and anchorless.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from dyncrb.bounds.clock_crb import RANGING_MODES, crb_with_clock
from dyncrb.measurement.model import RangeModel
from dyncrb.propagation.initial import initial_states
from dyncrb.propagation.j2 import propagate_numerical
from dyncrb.scenario import load_scenario


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="starlink_phase1")
    ap.add_argument("--duration-s", type=float, default=600.0)
    args = ap.parse_args()
    sc = load_scenario(args.scenario).with_time(duration_s=args.duration_s)
    r0, v0 = initial_states(sc.constellation, sc.propagation.init)
    tr = propagate_numerical(r0, v0, sc.t_s, rtol=sc.propagation.rtol)
    model = RangeModel.from_scenario(sc, tr)
    for case, m in (("anchored", model), ("anchorless", model.without_stations())):
        for mode in RANGING_MODES:
            x = crb_with_clock(m, tr.r_m, mode).rcrb_m("total")
            fin = np.isfinite(x)
            print(json.dumps({"case": case, "ranging": mode, "mean_m": float(x[fin].mean()),
                              "singular_fraction": float(1.0 - fin.mean())}), flush=True)


if __name__ == "__main__":
    main()

"""The ranging modes with clock states of the link trade study, alone: the per-satellite PCRB
with clocks on the whole scenario and the joint PCRB with clocks on its first planes,
anchored and anchorless, for every mode of ``dyncrb.link_trade.CLOCK_MODES``.

``dyncrb study link-trade`` computes these beside its sigma sweep and duty cycles (hours at
full scale); this script computes only them, with the study's own point function, so that
the clock-mode table of the built-in scenario can be produced in one sitting.  Each finished
mode is kept in ``OUT/<mode>.json`` (keyed by the inputs), so a rerun resumes.

Usage::

    python studies/link_trade_clock_modes.py [--scenario starlink_phase1] [--orbits 1]
        [--clock tcxo] [--clock-planes 6] [--out results/link_trade_clock_modes]

The span is the study's, ``--orbits`` mean orbital periods (``with_span``, as ``dyncrb study
link-trade --orbits``); before 2026-12-24 the script ran the scenario's own span, one epoch
shorter on Starlink Phase 1 (573 epochs against 574), 0.3 % higher per satellite.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import _provenance

from dyncrb import link_trade
from dyncrb._digest import array_digest
from dyncrb.constellation_study import with_span
from dyncrb.scenario import load_scenario


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="starlink_phase1")
    ap.add_argument("--orbits", type=float, default=1.0, help="span in orbits (default 1)")
    ap.add_argument("--clock", default="tcxo")
    ap.add_argument("--clock-planes", type=int, default=6)
    ap.add_argument("--out", type=Path, default=Path("results/link_trade_clock_modes"))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    sc = with_span(load_scenario(args.scenario), orbits=args.orbits)
    t0 = time.perf_counter()
    ctx = link_trade._context(sc)
    print(f"propagated {ctx.model.n_sats} satellites over {ctx.t.size} epochs "
          f"({time.perf_counter() - t0:.1f} s)", file=sys.stderr)
    key = array_digest((ctx.t, ctx.r, ctx.model.links, ctx.model.link_active, ctx.model.gs_t,
                        ctx.model.gs_sat),
                       (ctx.model.sigma_m, ctx.model.sigma_gs_m, args.clock,
                        args.clock_planes, link_trade.CLOCK_PRIOR))[:16]
    rows = {}
    for mode in link_trade.CLOCK_MODES:
        path = args.out / f"{mode}.json"
        if path.is_file():
            d = json.loads(path.read_text(encoding="utf-8"))
            if d.get("key") == key:
                rows[mode] = d["result"]
                print(f"{mode}: resumed", file=sys.stderr)
                continue
        t1 = time.perf_counter()
        res = link_trade._clock_point(ctx, mode, args.clock, args.clock_planes)
        res["s"] = time.perf_counter() - t1
        tmp = path.with_name(path.name + ".partial")
        tmp.write_text(json.dumps({"key": key, "result": res}), encoding="utf-8")
        tmp.replace(path)
        rows[mode] = res
        print(f"{mode}: {res['s']:.1f} s", file=sys.stderr)
    out = {"scenario": sc.name, "clock": args.clock, "clock_planes": args.clock_planes,
           "clock_prior_sigma": list(link_trade.CLOCK_PRIOR), "modes": rows,
           "statistic": "mean over satellites of sqrt(tr P_pos) after the span [m]; "
                        "anchorless joint: relative",
           "commit": _provenance.commit(), "peak_rss_gb": _provenance.peak_rss_gb()}
    (args.out / "clock_modes.json").write_text(json.dumps(out, indent=1), encoding="utf-8")
    print("| mode | per-satellite PCRB | joint PCRB (first planes) | s |")
    print("|---|---|---|---|")
    def fmt(v: float | None) -> str:
        return "singular" if v is None else f"{v:.4g}"

    for mode, r in rows.items():
        print(f"| `{mode}` | {fmt(r['per_satellite_pcrb_m'])} / "
              f"{fmt(r['per_satellite_pcrb_m_anchorless'])} | {fmt(r['joint_pcrb_m'])} / "
              f"{fmt(r['joint_pcrb_m_anchorless'])} | {r['s']:.0f} |")


if __name__ == "__main__":
    main()

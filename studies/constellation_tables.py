"""Markdown tables of a ``dyncrb study constellation`` run (for docs/real_constellations.md).

Usage: ``python studies/constellation_tables.py results/snap_full/summary.json``

Prints the shells found, the unassigned satellites and the bounds (mean / median / max over
satellites of sqrt(tr P_pos) at the last epoch, satellites with an infinite bound), overall and
per shell, with the run time of each stage.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def _cell(st: dict | None) -> str:
    if not st or st.get("mean_m") is None:
        return "n/a"
    return (f"{st['mean_m']:.3g} / {st['median_m']:.3g} / {st['max_m']:.3g}"
            + (f" ({st['n_singular']} inf)" if st["n_singular"] else ""))


def tables(s: dict) -> str:
    """The tables of one summary as markdown."""
    d = s.get("sgp4_vs_j2_max_km")
    sgp4 = ("" if d is None else
            f"; SGP4 vs two-body + J2 over the span: max {d:.2f} km")
    out = [(f"{s['n_satellites']} satellites, {len(s['shells'])} shells, {s['unassigned']} in "
           f"no shell ({', '.join(f'{k} {v}' for k, v in s.get('unassigned_reasons', {}).items())}"
           f"), {s['links_per_epoch']:.0f} active links per epoch{sgp4}."), "",
           ("| shell | inc [deg] | alt [km] | P | S (slots) | median per plane | assigned | "
           "fill | F | phasing coherence |"), "|---|---|---|---|---|---|---|---|---|---|"]
    for k, sh in enumerate(s["shells"]):
        out.append(f"| {k} | {sh['inclination_deg']:.2f} | {sh['altitude_km']:.1f} | "
                   f"{sh['n_planes']} | {sh.get('slots_per_plane', sh['sats_per_plane'])} | "
                   f"{sh['sats_per_plane']:g} | {sh['n_assigned']} | "
                   f"{sh.get('fill_fraction', 1.0):.2f} | {sh['phasing_F']} | "
                   f"{sh.get('phasing_coherence', 1.0):.2f} |")
    rows = [("instantaneous (paper)", s["instantaneous"]["anchored"],
             s["instantaneous"]["anchorless"])]
    rows += [(f"per-satellite PCRB, q = {q} m^2/s^3", v["anchored"], v["anchorless"])
             for q, v in s["per_satellite_pcrb"].items()]
    if s.get("joint_pcrb_q0"):
        j = s["joint_pcrb_q0"]
        rows.append(("joint PCRB, q = 0 (anchorless: relative)", j["anchored"],
                     j["anchorless_relative"]))
    out += ["", "Mean / median / max over satellites of sqrt(tr P_pos) [m] at the last epoch:",
            "", "| bound | anchored | anchorless |", "|---|---|---|"]
    out += [f"| {label} | {_cell(a)} | {_cell(b)} |" for label, a, b in rows]
    out += ["", ("Per shell, mean over its satellites [m] at the last epoch "
            "(instantaneous; per-satellite PCRB q = 0; joint q = 0), anchored | anchorless:"), "",
            "| shell | inst. | per-sat | joint | inst. | per-sat | joint (rel.) |",
            "|---|---|---|---|---|---|---|"]
    ps0 = s["per_satellite_pcrb"].get("0")
    for k in range(len(s["shells"])):
        cells = []
        for case, jcase in (("anchored", "anchored"), ("anchorless", "anchorless_relative")):
            for src in (s["instantaneous"][case], ps0[case] if ps0 else None,
                        s["joint_pcrb_q0"][jcase] if s.get("joint_pcrb_q0") else None):
                st = src["per_shell"][k] if src else None
                cells.append("n/a" if not st or st["mean_m"] is None else f"{st['mean_m']:.3g}")
        out.append(f"| {k} | " + " | ".join(cells) + " |")
    if s["unassigned"]:
        cells = []
        for case, jcase in (("anchored", "anchored"), ("anchorless", "anchorless_relative")):
            for src in (s["instantaneous"][case], ps0[case] if ps0 else None,
                        s["joint_pcrb_q0"][jcase] if s.get("joint_pcrb_q0") else None):
                st = src.get("unassigned") if src else None
                cells.append("n/a" if not st or st["mean_m"] is None else f"{st['mean_m']:.3g}")
        out.append("| in no shell | " + " | ".join(cells) + " |")
    info = s["info"]
    out += ["", "Run time [s]: " + ", ".join(f"{k} {v:.1f}" for k, v in
                                             info["stage_timings_s"].items())
            + f"; total {s['runtime_s']:.1f}"]
    return "\n".join(out)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        sys.exit(2)
    print(tables(json.loads(Path(sys.argv[1]).read_text(encoding="utf-8"))))

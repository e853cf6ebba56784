"""Golden regression against the figures printed in Turner & Rajan (the paper's baseline)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dyncrb.reproduction import PAPER_FIGURES, paper_summary, run_paper
from dyncrb.scenario import load_scenario


@pytest.fixture(scope="module")
def summary():
    res = run_paper(load_scenario(), progress=False, joint_analysis=False)
    return paper_summary(res)


def test_anchorless_figures(summary):
    a = summary["anchorless"]
    assert abs(a["mean_m"] / PAPER_FIGURES["anchorless_mean_m"] - 1) < 0.01
    assert abs(a["min_m"] / PAPER_FIGURES["anchorless_min_m"] - 1) < 0.02
    assert abs(a["max_m"] / PAPER_FIGURES["anchorless_max_m"] - 1) < 0.02
    assert a["n_singular"] == 0


def test_anchored_figures(summary):
    a, b = summary["anchorless"], summary["anchored"]
    assert b["mean_m"] < a["mean_m"]
    assert abs(b["mean_m"] / PAPER_FIGURES["anchored_mean_m"] - 1) < 0.015
    assert b["min_m"] < 2.5
    assert b["max_m"] <= a["max_m"] + 1e-9


def test_per_axis_convention_is_sqrt3_lower(summary):
    for case in ("anchorless", "anchored"):
        for key in ("mean_m", "min_m", "max_m"):
            ratio = summary[case][key] / summary["per_axis"][case][key]
            assert abs(ratio - math.sqrt(3)) < 1e-11


def test_s01001_peaks_and_ground_station_dip(summary):
    s = summary["s01001"]
    ext = s["anchored_extrema"]
    # peaks at the highest and lowest latitude (paper: t = 1430 s and 4300 s)
    assert abs(ext["peak_first_half_t_s"] - 1430) <= 30
    assert abs(ext["peak_second_half_t_s"] - 4300) <= 30
    # the dip: pass over southern Chile (paper: t = 4750 s) ...
    assert abs(ext["min_t_s"] - 4750) <= 60
    t = np.array(s["t_s"])
    anch = np.array(s["anchored_m"])
    free = np.array(s["anchorless_m"])
    in_view = np.isin(t, s["gs_visible_t_s"])
    assert in_view.any()
    # ... where the station roughly halves the bound (the paper: "drops by around 50 %")
    assert np.max(anch[in_view] / free[in_view]) < 0.9
    assert np.min(anch[in_view] / free[in_view]) < 0.6
    # and elsewhere anchored == anchorless for this satellite
    np.testing.assert_allclose(anch[~in_view], free[~in_view], rtol=1e-12)


def test_geometry_closed_forms(summary):
    g = summary["geometry"]
    assert abs(g["gs_range_km"] - 812) <= 1
    assert abs(g["gs_range_0deg_km"] - 2704) <= 1
    assert abs(g["max_isl_km"] - 5016) <= 1
    assert g["n_candidate_links"] == 3168
    assert g["active_links_min"] == 3168  # every +grid link is in line of sight all orbit


def test_ground_connectivity_is_reported(summary):
    gr = summary["ground"]
    assert 0 < gr["connected_sats_min"] <= gr["connected_sats_max"] < 1584
    assert gr["links_min"] <= gr["links_mean"] <= gr["links_max"]
    # several stations see the same satellite: more links than connected satellites
    assert gr["links_mean"] > gr["connected_sats_max"]


def test_degenerate_constellation_reports_singular_bounds(tmp_path, write_scenario):
    # 4 planes x 5: the 72 deg in-plane spacing puts every in-plane link below the horizon, so
    # no anchorless FIM has full rank; the run must report that (inf -> null), not crash
    import json

    from dyncrb.cli import main

    sc = write_scenario(("n_planes = 72", "n_planes = 4"),
                        ("sats_per_plane = 22", "sats_per_plane = 5"),
                        ("duration_s = 5730.0", "duration_s = 600.0"))
    out = tmp_path / "out"
    assert main(["paper", "--out", str(out), "--scenario", str(sc), "--quiet",
                 "--no-figures"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["anchorless"]["mean_m"] is None
    assert s["anchorless"]["n_singular"] == 20 * 60
    assert s["geometry"]["active_links_max"] < s["geometry"]["n_candidate_links"]
    assert all(v is None for v in s["s01001"]["anchorless_m"])

"""The static-vs-dynamic study on a small Walker shell (fast) and on Starlink (slow)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from dyncrb.comparison import run_static_vs_dynamic, static_vs_dynamic_summary


@pytest.fixture(scope="module")
def small(tmp_path_factory, scenario_text):
    text = scenario_text(("n_planes = 72", "n_planes = 10"),
                         ("sats_per_plane = 22", "sats_per_plane = 10"),
                         ("step_s = 10.0 ", "step_s = 60.0 "))
    path = tmp_path_factory.mktemp("small") / "small.toml"
    path.write_text(text)
    from dyncrb.scenario import load_scenario

    sc = load_scenario(path)
    res = run_static_vs_dynamic(sc, orbits=0.5, q_values=(0.0, 1e-8), dense_planes=3,
                                dense_step_s=120.0, gauge_analysis_on="full", progress=False)
    return sc, res


def test_summary_keys_and_orderings(small):
    sc, res = small
    s = static_vs_dynamic_summary(res, sc)
    json.dumps(s, allow_nan=False)  # JSON-clean: no inf or NaN
    for case in ("anchored", "anchorless"):
        inst = s["instantaneous"][case]["mean_m"]
        p0 = s["per_satellite_pcrb"]["0"][case]["mean_m"]
        p1 = s["per_satellite_pcrb"]["1e-08"][case]["mean_m"]
        j0 = s["joint_pcrb_q0"][case]["mean_m"]
        # dynamics buy accuracy; process noise costs some of it back; knowing the neighbours
        # is optimistic
        assert p0 < inst
        assert p0 < p1
        assert j0 > p0
        assert s["joint_over_per_satellite_q0"][case] > 1.0
        for q in ("0", "1e-08"):
            assert s["sub_constellation"]["joint_over_per_satellite"][q][case] > 1.0
    assert s["gauge"]["overlap"]["rotation_z"][0] > 0.99


def test_joint_dominates_per_satellite_everywhere(small):
    _, res = small
    for case in ("anchored", "anchorless"):
        j, p = res.joint_q0[case], res.per_satellite[0.0][case]
        ok = np.isfinite(j) & np.isfinite(p)
        assert ok[-1].all()
        assert np.all(j[ok] >= p[ok] * (1 - 1e-9))


@pytest.mark.slow
def test_study_cli_quick_on_starlink(tmp_path):
    out = tmp_path / "sd"
    proc = subprocess.run([sys.executable, "-m", "dyncrb.cli", "study", "static-vs-dynamic",
                           "--out", str(out), "--quick", "--quiet"], capture_output=True,
                          text=True, timeout=900, check=False)
    assert proc.returncode == 0, proc.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["info"]["n_sats"] == 1584
    assert len(s["figures"]) == 4
    for name in s["figures"]:
        assert (out / name).stat().st_size > 10_000

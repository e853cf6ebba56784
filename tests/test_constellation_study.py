"""``dyncrb study constellation`` on a small catalogue: the summary's keys, the figures, and the
orderings the bounds must obey (joint >= per-satellite PCRB <= instantaneous)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from dyncrb.cli import main
from dyncrb.constellation import WalkerShell, walker_tle
from dyncrb.constellation_study import constellation_summary, run_constellation_study
from dyncrb.scenario import catalogue_scenario

SHELLS = (WalkerShell(10, 12, 1, 1100e3, math.radians(53.0), raan0_rad=math.radians(5.0)),
          WalkerShell(8, 10, 2, 1400e3, math.radians(70.0), raan0_rad=math.radians(10.0)))
N_STRAYS = 5


@pytest.fixture(scope="module")
def tle(tmp_path_factory: pytest.TempPathFactory) -> Path:
    text, _ = walker_tle(SHELLS, raan_noise_deg=0.05, u_noise_deg=0.05, n_strays=N_STRAYS,
                         seed=5, first_catalog_number=50001)
    path = tmp_path_factory.mktemp("study") / "small.tle"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def study(tle: Path):
    sc = catalogue_scenario(tle)
    res = run_constellation_study(sc, duration_s=1800.0, step_s=60.0, q_values=(0.0, 1e-8),
                                  workers=1, progress=False)
    return sc, res


def test_bounds_are_ordered(study) -> None:
    _, res = study
    for case in ("anchored", "anchorless"):
        inst = res.instantaneous[case]
        ps = res.per_satellite[0.0][case]
        jt = res.joint_q0[case]
        ok = np.isfinite(inst) & np.isfinite(ps)
        assert ok[-1].sum() > 10
        # dynamics only add information: the per-satellite PCRB never exceeds the paper's bound
        assert np.all(ps[ok] <= inst[ok] * (1 + 1e-9))
        # the neighbours-known bound is optimistic: the absolute joint bound is never below it
        # (anchorless, the joint bound is relative: it leaves out the rotation about z, which
        # the known neighbours pin, so it may be lower); compared where well conditioned
        if case == "anchored":
            ok = np.isfinite(jt) & (ps < 1e4)
            assert ok[-1].sum() > 10
            assert np.all(jt[ok] >= ps[ok] * (1 - 1e-9))
        # process noise only removes information (compared where the information is well
        # conditioned: near-singular epochs, bounds of thousands of km, carry rounding of 1e-4)
        pq = res.per_satellite[1e-8][case]
        ok = np.isfinite(pq) & (ps < 1e4)
        assert ok.sum() > 100
        assert np.all(pq[ok] >= ps[ok] * (1 - 1e-9))
    # stations only add information
    a, b = res.per_satellite[0.0]["anchored"][-1], res.per_satellite[0.0]["anchorless"][-1]
    ok = np.isfinite(a) & np.isfinite(b)
    assert np.all(a[ok] <= b[ok] * (1 + 1e-9))


def test_summary_keys_and_shells(study) -> None:
    sc, res = study
    s = constellation_summary(res, sc)
    assert s["n_satellites"] == sum(sh.n_sats for sh in SHELLS) + N_STRAYS
    assert s["unassigned"] == N_STRAYS
    assert len(s["shells"]) == 2
    for got, want in zip(s["shells"], SHELLS, strict=True):
        assert got["n_planes"] == want.n_planes
        assert got["sats_per_plane"] == want.sats_per_plane
        assert got["n_assigned"] == want.n_sats
        assert got["phasing_F"] == want.phasing
        assert got["inclination_deg"] == pytest.approx(math.degrees(want.inclination_rad),
                                                       abs=0.01)
        assert got["altitude_km"] == pytest.approx(want.altitude_m / 1e3, abs=0.5)
    for key in ("instantaneous", "per_satellite_pcrb", "joint_pcrb_q0", "links_per_epoch",
                "sgp4_vs_j2_max_km", "runtime_s", "statistic"):
        assert key in s
    j = s["joint_pcrb_q0"]
    for case in ("anchored", "anchorless_relative"):
        assert len(j[case]["per_shell"]) == 2
        for st in (j[case], *j[case]["per_shell"]):
            assert set(st) >= {"mean_m", "median_m", "max_m", "n_singular"}
    assert set(s["per_satellite_pcrb"]) == {"0", "1e-08"}
    # the mean over satellites of sqrt(tr P) at the last epoch, as the statistic says
    last = res.joint_q0["anchored"][-1]
    assert j["anchored"]["mean_m"] == pytest.approx(float(np.mean(last[np.isfinite(last)])))
    # SGP4 and two-body + J2 from the same state part by metres to kilometres in 30 min
    assert 1e-3 < s["sgp4_vs_j2_max_km"] < 50.0
    json.dumps(s, allow_nan=False)


def test_cli_study_constellation(tle: Path, tmp_path: Path,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "study"
    assert main(["study", "constellation", "--tle", str(tle), "--duration-s", "600",
                 "--step-s", "120", "--workers", "2", "--out", str(out), "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert sorted(s["figures"]) == sorted(["shells_raan_u.png", "shells_raan_u_by_shell.png",
                                           "bounds_per_shell_anchored.png",
                                           "bounds_per_shell_anchorless.png",
                                           "map_per_satellite_pcrb.png"])
    for name in s["figures"]:
        assert (out / name).stat().st_size > 10_000
    text = capsys.readouterr().out
    assert "joint PCRB, q = 0" in text
    # the same run with one process gives the same joint bound
    out1 = tmp_path / "study1"
    assert main(["study", "constellation", "--tle", str(tle), "--duration-s", "600",
                 "--step-s", "120", "--workers", "1", "--no-figures", "--out", str(out1),
                 "--quiet"]) == 0
    s1 = json.loads((out1 / "summary.json").read_text(encoding="utf-8"))
    assert s1["joint_pcrb_q0"] == s["joint_pcrb_q0"]


def test_cli_study_constellation_no_joint_and_errors(tle: Path, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]
                                                     ) -> None:
    out = tmp_path / "nj"
    assert main(["study", "constellation", "--tle", str(tle), "--orbits", "0.1",
                 "--no-joint", "--no-figures", "--out", str(out), "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert s["joint_pcrb_q0"] is None
    assert main(["study", "constellation", "--tle", str(tle), "--orbits", "-1",
                 "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "orbits" in err[0]

"""Slow: the whole ``dyncrb paper`` on the built-in scenario, figures included, as a user runs it."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from dyncrb.reproduction import PAPER_FIGURES


@pytest.mark.slow
def test_dyncrb_paper_full_run(tmp_path):
    out = tmp_path / "paper"
    proc = subprocess.run([sys.executable, "-m", "dyncrb.cli", "paper", "--out", str(out)],
                          capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr
    s = json.loads((out / "summary.json").read_text())
    assert abs(s["anchorless"]["mean_m"] / PAPER_FIGURES["anchorless_mean_m"] - 1) < 0.01
    assert abs(s["anchored"]["mean_m"] / PAPER_FIGURES["anchored_mean_m"] - 1) < 0.015
    assert s["joint_instantaneous"]["anchorless"]["null_space_dim"] >= 1584
    for name in s["figures"]:
        assert (out / name).stat().st_size > 10_000
    assert len(s["figures"]) == 6
    assert s["runtime_s"] < 120

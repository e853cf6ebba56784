"""Checkable boundaries: the numerical core imports no astropy, matplotlib, gtsam or filterpy."""

from __future__ import annotations

import subprocess
import sys

import pytest

HEAVY = ("astropy", "matplotlib", "gtsam", "filterpy")


def _imported_after(stmt: str) -> list[str]:
    code = (f"import sys; {stmt}; "
            f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    return [m for m in out.stdout.strip().split(",") if m]


@pytest.mark.parametrize("module", ["dyncrb.bounds", "dyncrb.topology", "dyncrb.measurement",
                                    "dyncrb.propagation.j2", "dyncrb.constellation"])
def test_core_modules_import_no_heavy_frameworks(module):
    assert _imported_after(f"import {module}") == []


def test_top_level_import_is_light():
    # astropy loads only when an epoch is parsed, matplotlib only when a figure is drawn,
    # filterpy and gtsam only when an estimator runs
    assert _imported_after("import dyncrb, dyncrb.plotting, dyncrb.montecarlo") == []


def test_estimators_are_the_only_filterpy_and_gtsam_users():
    assert set(_imported_after("import dyncrb.estimation.factor_graph")) >= {"filterpy", "gtsam"}

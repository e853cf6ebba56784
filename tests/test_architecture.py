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


def _modules_after(stmt: str, names: tuple[str, ...]) -> list[str]:
    code = (f"import sys; {stmt}; "
            f"print(','.join(m for m in {names!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    return [m for m in out.stdout.strip().split(",") if m]


def test_scenario_load_does_not_import_astropy_time():
    # a plain ISO UTC epoch is checked without astropy.time (dyncrb simulate never needs it),
    # once the IERS range is cached (the first run reads the table)
    _modules_after("from dyncrb.scenario import load_scenario; load_scenario()", ())
    assert _modules_after("from dyncrb.scenario import load_scenario; load_scenario()",
                          ("astropy.time",)) == []


def test_cli_start_is_lazy():
    # the parser for `dyncrb simulate` builds without the Monte Carlo registry or SciPy's
    # statistics (they cost about a second at start-up)
    stmt = "from dyncrb.cli import _build_parser; _build_parser('simulate')"
    assert _modules_after(stmt, ("dyncrb.montecarlo", "scipy.stats", "dyncrb.bounds")) == []


def test_lazy_top_level_names_resolve():
    import dyncrb

    for name in dyncrb.__all__:
        assert getattr(dyncrb, name) is not None, name
    assert set(dyncrb.__all__) <= set(dir(dyncrb))
    with pytest.raises(AttributeError, match="no attribute 'nonexistent'"):
        _ = dyncrb.nonexistent
    # the three lists agree: __all__, the lazy table and the imports static analysers see
    import ast
    import inspect

    assert set(dyncrb.__all__) == {*dyncrb._EXPORTS, "__version__"}
    tree = ast.parse(inspect.getsource(dyncrb))
    block = next(n for n in tree.body if isinstance(n, ast.If)
                 and getattr(n.test, "id", "") == "TYPE_CHECKING")
    static = {a.name: node.module for node in block.body if isinstance(node, ast.ImportFrom)
              for a in node.names}
    assert static == dyncrb._EXPORTS

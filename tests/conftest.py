"""Shared fixtures: a tiny Walker constellation, a seeded random generator and scenario variants."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from dyncrb.constellation import Constellation, WalkerShell
from dyncrb.scenario import Scenario, default_scenario_path, load_scenario, models_dir

_BASE_TEXT = default_scenario_path().read_text(encoding="utf-8")
_STATIONS_LINE = 'stations = "starlink_ground_stations_2022.csv"'
_STATIONS_CSV = models_dir() / "starlink_ground_stations_2022.csv"


@pytest.fixture(autouse=True, scope="session")
def _bound_cache_in_a_temporary_folder(tmp_path_factory: pytest.TempPathFactory) -> None:
    """The Monte Carlo bound cache of the test session (CLI subprocesses inherit it), not the
    user's ``~/.cache``."""
    import os

    os.environ["DYNCRB_CACHE_DIR"] = str(tmp_path_factory.mktemp("bound_cache"))


def _scenario_text(*replacements: tuple[str, str], stations: str | Path = _STATIONS_CSV) -> str:
    """The built-in scenario with its stations CSV given as ``stations`` (by default the bundled
    file by absolute path) and each ``(old, new)`` edit applied; every ``old`` must be unique."""
    text = _BASE_TEXT.replace(_STATIONS_LINE, f"stations = '{stations}'")
    for old, new in replacements:
        assert text.count(old) == 1, f"{old!r} is not unique in the scenario text"
        text = text.replace(old, new)
    return text


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded generator (tests never touch numpy's global state)."""
    return np.random.default_rng(20221)


@pytest.fixture
def tiny_walker() -> Constellation:
    """A 4-plane x 5-satellite Walker 20/4/1 shell at 550 km, 53 deg."""
    return Constellation([WalkerShell(4, 5, 1, 550e3, math.radians(53.0))])


@pytest.fixture
def starlink() -> Constellation:
    """Starlink Phase 1 as in the paper: 72 x 22, F = 1, 550 km, 53 deg."""
    return Constellation([WalkerShell(72, 22, 1, 550e3, math.radians(53.0))])


@pytest.fixture(scope="session")
def scenario_text() -> Callable[..., str]:
    """``scenario_text(*(old, new), stations=...)``: the built-in scenario text, edited."""
    return _scenario_text


@pytest.fixture
def write_scenario(tmp_path: Path, scenario_text: Callable[..., str]) -> Callable[..., Path]:
    """``write_scenario(*(old, new), stations=...)``: that text written to ``scenario.toml``."""

    def write(*replacements: tuple[str, str], stations: str | Path = _STATIONS_CSV) -> Path:
        path = tmp_path / "scenario.toml"
        path.write_text(scenario_text(*replacements, stations=stations), encoding="utf-8")
        return path

    return write


# a fast test constellation for the estimators: Walker 36/6/1 at 2000 km (links up to 11000 km
# keep the +grid connected), 20 s steps
SMALL_SHELL = (("n_planes = 72", "n_planes = 6"), ("sats_per_plane = 22", "sats_per_plane = 6"),
               ("altitude_km = 550.0", "altitude_km = 2000.0"),
               ("max_range_km = 5016.0", "max_range_km = 11000.0"),
               ("step_s = 10.0", "step_s = 20.0"))


@pytest.fixture(scope="session")
def small_shell() -> Callable[[float], tuple[tuple[str, str], ...]]:
    """``small_shell(duration_s)``: scenario edits for the small test shell over that span."""
    return lambda duration_s: (*SMALL_SHELL,
                               ("duration_s = 5730.0", f"duration_s = {duration_s!r}"))


@pytest.fixture
def load_variant(write_scenario: Callable[..., Path]) -> Callable[..., Scenario]:
    """``load_variant(*(old, new), stations=...)``: the written scenario variant, loaded."""

    def load(*replacements: tuple[str, str], stations: str | Path = _STATIONS_CSV) -> Scenario:
        return load_scenario(write_scenario(*replacements, stations=stations))

    return load

"""The built-in scenario and scenario variants load into frozen dataclasses with the right values."""

from __future__ import annotations

import collections
import dataclasses
import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from dyncrb import Constellation, GroundStations, ParameterError, WalkerShell
from dyncrb.scenario import (
    GroundConfig,
    MeasurementConfig,
    PropagationConfig,
    Scenario,
    TimeGrid,
    default_scenario_path,
    load_scenario,
    models_dir,
)
from dyncrb.topology import LinkConstraints

STATIONS_CSV = models_dir() / "starlink_ground_stations_2022.csv"
GAMMA_LINE = "gamma_per_km2 = 298605.0"

SECOND_SHELL = """
[[shells]]
name = "second"
n_planes = 10
sats_per_plane = 5
phasing = 3
altitude_km = 570.0
inclination_deg = 70.0
"""

ScenarioText = Callable[..., str]
LoadVariant = Callable[..., Scenario]


@pytest.fixture(scope="module")
def builtin() -> Scenario:
    return load_scenario()


def test_default_path_is_the_models_file(builtin: Scenario) -> None:
    assert default_scenario_path().name == "starlink_phase1.toml"
    assert default_scenario_path().is_file()
    assert Path(builtin.source) == default_scenario_path()
    assert load_scenario(default_scenario_path()) == builtin


def test_builtin_types(builtin: Scenario) -> None:
    assert isinstance(builtin, Scenario)
    assert isinstance(builtin.time, TimeGrid)
    assert isinstance(builtin.propagation, PropagationConfig)
    assert isinstance(builtin.links, LinkConstraints)
    assert isinstance(builtin.measurement, MeasurementConfig)
    assert isinstance(builtin.ground, GroundConfig)
    assert isinstance(builtin.ground.stations, GroundStations)
    assert isinstance(builtin.shells, tuple)
    assert all(isinstance(sh, WalkerShell) for sh in builtin.shells)


def test_builtin_constellation(builtin: Scenario) -> None:
    assert builtin.name == "starlink_phase1"
    assert len(builtin.shells) == 1
    sh = builtin.shells[0]
    assert (sh.n_planes, sh.sats_per_plane, sh.phasing) == (72, 22, 1)
    assert sh.altitude_m == 550e3
    assert sh.radius_ref_m == 6378.137e3
    assert sh.semi_major_axis_m == pytest.approx(6928.137e3, rel=1e-15)
    assert math.degrees(sh.inclination_rad) == pytest.approx(53.0, rel=1e-15)
    assert sh.raan0_rad == 0.0
    assert sh.u0_rad == 0.0
    const = builtin.constellation
    assert isinstance(const, Constellation)
    assert const.n_sats == 1584
    assert const.sat_ids[0] == "s01001"
    assert const.sat_ids[22] == "s02001"
    assert const.sat_ids[-1] == "s72022"
    assert const.index("s01001") == 0


def test_builtin_time_grid(builtin: Scenario) -> None:
    assert builtin.time.epoch == "2022-03-01T13:23:48.234"
    assert builtin.time.scale == "utc"
    assert builtin.time.duration_s == 5730.0
    assert builtin.time.step_s == 10.0
    t = builtin.t_s
    assert t.shape == (573,)
    assert t[0] == 0.0
    assert t[-1] == 5720.0
    np.testing.assert_array_equal(np.diff(t), 10.0)
    np.testing.assert_array_equal(builtin.time.t_s, t)


def test_builtin_propagation_and_links(builtin: Scenario) -> None:
    assert builtin.propagation == PropagationConfig(model="numerical", init="osculating",
                                                    rtol=1e-11)
    assert builtin.topology == "plus_grid"
    assert builtin.links.max_heads == 4
    assert builtin.links.grazing_height_m == 80e3
    assert builtin.links.max_range_m == 5016e3
    assert builtin.links.earth_radius_m == 6378.137e3


def test_builtin_measurement(builtin: Scenario) -> None:
    m = builtin.measurement
    # 298605 km^-2 == 0.298605 m^-2
    assert m.gamma_per_m2 == pytest.approx(0.298605, rel=1e-15)
    assert m.gamma_gs_per_m2 == m.gamma_per_m2
    assert m.rcrb_convention == "total"
    assert f"{m.sigma_m:.3g}" == "1.83"
    assert m.sigma_m == pytest.approx(1.0 / math.sqrt(0.298605), rel=1e-15)


def test_builtin_ground(builtin: Scenario) -> None:
    g = builtin.ground
    assert math.degrees(g.elevation_mask_rad) == pytest.approx(40.0, rel=1e-15)
    assert g.visibility == "elevation"
    assert g.earth_radius_m == 6371e3
    assert Path(g.path) == STATIONS_CSV
    st = g.stations
    assert st.n_stations == 87
    assert len(st.names) == len(set(st.names)) == 87
    assert collections.Counter(st.countries) == {
        "USA": 56, "Australia": 16, "New Zealand": 6, "Chile": 5, "UK": 2, "France": 2,
    }
    assert st.names[0] == "North Bend, WA"
    assert math.degrees(st.latitude_rad[0]) == pytest.approx(47.48239, abs=1e-12)
    assert math.degrees(st.longitude_rad[0]) == pytest.approx(-121.76233, abs=1e-12)
    for a in (st.latitude_rad, st.longitude_rad, st.height_m):
        assert a.shape == (87,)
    assert np.all(np.abs(st.latitude_rad) <= math.pi / 2)
    np.testing.assert_array_equal(st.height_m, 0.0)
    r = np.linalg.norm(st.ecef_m(), axis=-1)
    assert np.all((r > 6356e3) & (r < 6379e3))


def test_to_dict_is_json(builtin: Scenario) -> None:
    d = builtin.to_dict()
    json.dumps(d, allow_nan=False)
    assert d["time"]["n_epochs"] == 573
    assert d["shells"][0]["n_planes"] == 72
    assert d["source"] == builtin.source


@pytest.mark.parametrize(
    ("path", "field"),
    [
        ((), "name"),
        (("time",), "step_s"),
        (("shells", 0), "phasing"),
        (("propagation",), "model"),
        (("links",), "max_heads"),
        (("measurement",), "gamma_per_m2"),
        (("ground",), "elevation_mask_rad"),
        (("ground", "stations"), "names"),
        (("constellation",), "shells"),
    ],
)
def test_dataclasses_are_frozen(builtin: Scenario, path: tuple, field: str) -> None:
    obj: object = builtin
    for p in path:
        obj = obj[p] if isinstance(p, int) else getattr(obj, p)  # type: ignore[index]
    before = getattr(obj, field)
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(obj, field, 0)
    assert getattr(obj, field) == before


def test_with_time_gives_a_new_grid(builtin: Scenario) -> None:
    sc = builtin.with_time(duration_s=600.0, step_s=60.0)
    assert sc is not builtin
    assert sc.time.step_s == 60.0
    assert sc.time.duration_s == 600.0
    np.testing.assert_array_equal(sc.t_s, np.arange(10) * 60.0)
    assert sc.time.epoch == builtin.time.epoch
    assert sc.shells == builtin.shells
    assert sc.ground is builtin.ground
    # the original is untouched
    assert builtin.t_s.size == 573
    assert builtin.time.step_s == 10.0
    # one argument keeps the other
    assert builtin.with_time(step_s=30.0).t_s.size == 191
    assert builtin.with_time(duration_s=100.0).t_s.size == 10
    assert builtin.with_time(step_s=30.0).to_dict()["time"]["n_epochs"] == 191


def test_with_time_validates(builtin: Scenario) -> None:
    with pytest.raises(ParameterError, match=r"\[time\]\.step_s = 0 is outside the allowed "
                       r"range \(0, inf\) s"):
        builtin.with_time(step_s=0.0)
    with pytest.raises(ParameterError, match=r"\[time\]\.duration_s = 5 is outside the allowed "
                       r"range \[10, "):
        builtin.with_time(duration_s=5.0)


def test_two_shells(load_variant: LoadVariant) -> None:
    sc = load_variant(("[propagation]", SECOND_SHELL + "\n[propagation]"))
    assert len(sc.shells) == 2
    second = sc.shells[1]
    assert (second.n_planes, second.sats_per_plane, second.phasing) == (10, 5, 3)
    assert second.name == "second"
    assert second.altitude_m == 570e3
    assert second.raan0_rad == 0.0
    const = sc.constellation
    assert const.n_sats == 72 * 22 + 10 * 5 == sum(sh.n_sats for sh in sc.shells)
    np.testing.assert_array_equal(const.shell_offsets(), [0, 1584, 1634])
    assert const.sat_ids[0] == "s01001"
    assert const.index("s2.01001") == 1584
    assert const.sat_ids[-1] == "s2.10005"
    assert const.mean_elements()["a_m"].shape == (1634,)


def test_second_shell_errors_name_the_shell(load_variant: LoadVariant) -> None:
    bad = SECOND_SHELL.replace("phasing = 3", "phasing = 10")
    with pytest.raises(ParameterError, match=r"\[shells\]\[1\]\.phasing = 10 is outside the "
                       r"allowed range \[0, 9\]"):
        load_variant(("[propagation]", bad + "\n[propagation]"))


def test_no_stations(load_variant: LoadVariant) -> None:
    sc = load_variant(stations="")
    st = sc.ground.stations
    assert isinstance(st, GroundStations)
    assert st.n_stations == 0
    assert st.names == ()
    assert st.ecef_m().shape == (0, 3)
    assert sc.ground.path == ""
    assert math.degrees(sc.ground.elevation_mask_rad) == pytest.approx(40.0)


def test_no_ground_table(tmp_path: Path, scenario_text: ScenarioText) -> None:
    text = scenario_text()
    text = text[: text.index("[ground]")]
    path = tmp_path / "scenario.toml"
    path.write_text(text, encoding="utf-8")
    sc = load_scenario(path)
    assert sc.ground.stations.n_stations == 0
    assert sc.ground.visibility == "elevation"


def test_stations_relative_to_scenario_file(tmp_path: Path, load_variant: LoadVariant) -> None:
    (tmp_path / "gs.csv").write_text(
        "name,country,latitude_deg,longitude_deg\nA,X,-10.5,20.25\nB,Y,0,359\n",
        encoding="utf-8")
    sc = load_variant(stations="gs.csv")
    assert sc.ground.stations.names == ("A", "B")
    assert sc.ground.stations.countries == ("X", "Y")
    assert Path(sc.ground.path) == tmp_path.resolve() / "gs.csv"
    np.testing.assert_allclose(np.degrees(sc.ground.stations.latitude_rad), [-10.5, 0.0])


def test_phasing_39_loads(load_variant: LoadVariant) -> None:
    sc = load_variant(("phasing = 1  ", "phasing = 39  "))
    sh = sc.shells[0]
    assert sh.phasing == 39
    assert sh.seam_shift() == 17
    assert sc.constellation.n_sats == 1584


def test_phasing_71_is_the_largest(load_variant: LoadVariant) -> None:
    assert load_variant(("phasing = 1  ", "phasing = 71  ")).shells[0].phasing == 71


def test_range_sigma_instead_of_gamma(load_variant: LoadVariant, builtin: Scenario) -> None:
    sc = load_variant((GAMMA_LINE, "range_sigma_m = 1.83"))
    m = sc.measurement
    assert m.gamma_per_m2 == pytest.approx(1.0 / 1.83**2, rel=1e-15)
    assert m.gamma_gs_per_m2 == m.gamma_per_m2
    assert m.sigma_m == pytest.approx(1.83, rel=1e-15)
    assert m.gamma_per_m2 == pytest.approx(builtin.measurement.gamma_per_m2, rel=1e-5)


def test_gamma_and_sigma_together_rejected(load_variant: LoadVariant) -> None:
    with pytest.raises(
        ParameterError,
        match=r"\[measurement\] needs exactly one of gamma_per_km2 \(> 0\) or range_sigma_m",
    ):
        load_variant((GAMMA_LINE, GAMMA_LINE + "\nrange_sigma_m = 1.83"))


def test_separate_ground_gamma(load_variant: LoadVariant) -> None:
    sc = load_variant((GAMMA_LINE, GAMMA_LINE + "\ngamma_gs_per_km2 = 1000.0"))
    assert sc.measurement.gamma_per_m2 == pytest.approx(0.298605)
    assert sc.measurement.gamma_gs_per_m2 == pytest.approx(1e-3)


def test_integer_values_accepted_for_floats(load_variant: LoadVariant) -> None:
    sc = load_variant(("altitude_km = 550.0", "altitude_km = 550"),
                      ("step_s = 10.0", "step_s = 10"))
    assert sc.shells[0].altitude_m == 550e3
    assert isinstance(sc.time.step_s, float)


def test_optional_tables_default(tmp_path: Path, scenario_text: ScenarioText) -> None:
    text = scenario_text()
    start, end = text.index("[propagation]"), text.index("[measurement]")
    path = tmp_path / "scenario.toml"
    path.write_text(text[:start] + text[end:], encoding="utf-8")
    sc = load_scenario(path)
    assert sc.propagation == PropagationConfig()
    assert sc.links.max_heads == 4
    assert sc.links.max_range_m == math.inf
    assert sc.links.grazing_height_m == 80e3


def test_ground_stations_compare_by_value(tmp_path: Path, builtin: Scenario) -> None:
    again = load_scenario()
    assert again == builtin
    assert again.ground.stations == builtin.ground.stations
    st = builtin.ground.stations
    moved = dataclasses.replace(st, height_m=st.height_m + 1.0)
    assert moved != st
    assert GroundStations.empty() == GroundStations.empty()
    assert GroundStations.empty() != st
    assert builtin.with_time(step_s=60.0) != builtin

"""Frames and time: offline ERA, geodetic conversions and the CIRS-of-epoch approximation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from dyncrb import ParameterError
from dyncrb.constellation import geodetic_to_ecef, load_ground_stations
from dyncrb.propagation.frames import (
    earth_rotation_angle_rad,
    ecef_to_inertial,
    era_series_rad,
    inertial_to_geodetic,
    parse_epoch,
)
from dyncrb.scenario import load_scenario, models_dir

EPOCH = "2022-03-01T13:23:48.234"


@pytest.fixture(autouse=True)
def _no_internet():
    from astropy.utils.data import conf

    with conf.set_temp("allow_internet", False):
        yield


def test_default_epoch_has_zero_earth_rotation_angle():
    era = earth_rotation_angle_rad(EPOCH)
    assert abs(math.remainder(era, 2 * math.pi)) < math.radians(0.01)


def test_epoch_outside_bundled_iers_is_rejected():
    with pytest.raises(ParameterError, match="IERS"):
        parse_epoch("1950-01-01T00:00:00")


def test_geodetic_to_ecef_matches_astropy():
    from astropy import units as u
    from astropy.coordinates import EarthLocation

    st = load_ground_stations(models_dir() / "starlink_ground_stations_2022.csv")
    mine = st.ecef_m()
    loc = EarthLocation.from_geodetic(np.degrees(st.longitude_rad) * u.deg,
                                      np.degrees(st.latitude_rad) * u.deg, 0 * u.m)
    ref = np.stack([loc.x.to_value(u.m), loc.y.to_value(u.m), loc.z.to_value(u.m)], -1)
    assert_allclose(mine, ref, atol=1e-6)


def test_inertial_to_geodetic_inverts_geodetic_to_ecef(rng):
    lat = rng.uniform(-1.5, 1.5, 50)
    lon = rng.uniform(-3.1, 3.1, 50)
    h = rng.uniform(300e3, 1200e3, 50)
    era = np.array([0.7])
    r = ecef_to_inertial(geodetic_to_ecef(lat, lon, h), era)
    lat2, lon2 = inertial_to_geodetic(r, era)
    assert_allclose(lat2[0], lat, atol=1e-8)  # Bowring's one-step formula in LEO
    assert_allclose(np.cos(lon2[0] - lon), 1.0, atol=1e-14)


def test_station_in_propagation_frame_matches_astropy_cirs():
    # dyncrb's frame is the CIRS of the epoch with a uniform Earth rotation; astropy's full
    # ITRS -> CIRS (polar motion included) must agree to tens of metres over one orbit
    from astropy import units as u
    from astropy.coordinates import CIRS, ITRS, CartesianRepresentation
    from astropy.time import Time

    sc = load_scenario()
    st = sc.ground.stations
    ecef = st.ecef_m()[:5]
    era0 = earth_rotation_angle_rad(EPOCH)
    t_s = np.array([0.0, 5730.0])
    mine = ecef_to_inertial(ecef, era_series_rad(era0, t_s))
    for k, dt in enumerate(t_s):
        t = Time(EPOCH, scale="utc") + dt * u.s
        itrs = ITRS(CartesianRepresentation(ecef.T * u.m), obstime=t)
        cirs = itrs.transform_to(CIRS(obstime=t)).cartesian.xyz.to_value(u.m).T
        assert np.max(np.linalg.norm(cirs - mine[k], axis=1)) < 50.0


def test_iers_range_is_cached(tmp_path, monkeypatch):
    # the second call reads the range from the cache file, not the IERS table
    from astropy.utils import iers

    from dyncrb.propagation import frames

    monkeypatch.setenv("DYNCRB_CACHE_DIR", str(tmp_path))
    first = frames.iers_range_mjd()
    assert (tmp_path / "misc" / "iers_b_range.json").is_file()

    def fail(*a, **k):
        raise AssertionError("read the IERS table again")

    monkeypatch.setattr(iers.IERS_B, "open", fail)
    assert frames.iers_range_mjd() == first


@pytest.mark.parametrize(
    "epoch",
    ["2022-03-01T13:23:48.234", "2022-03-01", "2022-03-01 13:23", "2016-12-31T23:59:60",
     "2022-03-01T13:23:48.1234567891", "2022-02-30", "2022-13-01", "1950-01-01",
     "2200-01-01T00:00:00", "garbage", "2022-03-01T25:00:00"],
)
def test_check_epoch_agrees_with_parse_epoch(epoch):
    # the fast check (no astropy.time for plain ISO UTC) accepts and refuses as parse_epoch
    from dyncrb.propagation.frames import check_epoch

    def outcome(fn):
        try:
            fn(epoch)
        except ParameterError as exc:
            return str(exc)
        return "ok"

    assert outcome(check_epoch) == outcome(parse_epoch)


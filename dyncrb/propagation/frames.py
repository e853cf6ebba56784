"""Time and reference frames (the only place besides scenario loading that uses astropy).

The propagation frame
---------------------
dyncrb propagates in the *Celestial Intermediate Reference System of the epoch*, treated as
inertial over the scenario span: its z-axis is the Celestial Intermediate Pole (the Earth's
rotation axis, the axis of the J2 field) and its x-axis is the Celestial Intermediate Origin.
Earth-fixed coordinates (WGS84/ITRS) map into it by a single rotation about z by the Earth
rotation angle,

.. math::

    \\mathbf r_{\\rm inertial}(t) = R_z(\\theta_{\\rm ERA}(t)) \\, \\mathbf r_{\\rm ECEF},
    \\qquad \\theta_{\\rm ERA}(t) = \\theta_{\\rm ERA}(t_0) + \\omega_E (t - t_0),

with ``omega_E`` the ERA rate (IERS Conventions 2010, eq. 5.15).  ``theta_ERA(t0)`` comes from
astropy (``Time.earth_rotation_angle``) using UT1-UTC from the IERS-B table bundled with
``astropy-iers-data``; nothing is downloaded (``iers.conf.auto_download`` is switched off).

Approximations: polar motion is ignored (< 15 m at the surface), and so are precession and
nutation of the CIP during the scenario (about 0.14 arcsec/day, i.e. < 5 m per day at LEO
radius); UT1 is taken as advancing uniformly with UTC over the span (drift < 1 ms/day).  The
frame is therefore consistent with the J2 axis by construction.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from dyncrb._typing import FloatArray
from dyncrb._validation import ParameterError
from dyncrb.constants import OMEGA_EARTH_RAD_S, WGS84_FLATTENING
from dyncrb.propagation.elements import rotation_z


def _offline_iers() -> None:
    from astropy.utils import iers

    iers.conf.auto_download = False
    iers.conf.auto_max_age = None
    iers.conf.iers_degraded_accuracy = "error"


def parse_epoch(epoch: Any, scale: str = "utc") -> Any:
    """Parse an epoch into ``astropy.time.Time``, checking it is inside the bundled IERS table.

    Parameters
    ----------
    epoch : str or astropy.time.Time
        ISO-8601 string (``"2022-03-01T13:23:48.234"``) or a ``Time``.
    scale : str
        Time scale of a string epoch (``"utc"`` by default).

    Raises
    ------
    ParameterError
        When the string is not a valid time or lies outside the bundled IERS-B range (UT1 would
        then be unknown offline).
    """
    from astropy.time import Time

    _offline_iers()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # ERFA 'dubious year' for epochs outside the table
            t = epoch if isinstance(epoch, Time) else Time(str(epoch), scale=scale)
            mjd = float(t.utc.mjd)
    except (ValueError, TypeError) as exc:
        reason = " ".join(str(exc).split())[:200]
        raise ParameterError(
            f"epoch = {epoch!r} is not a valid ISO-8601 time ({reason})"
        ) from None
    lo, hi = iers_range_mjd()
    if not (lo <= mjd <= hi):
        raise ParameterError(
            f"epoch = {epoch!s} is outside the bundled IERS-B range "
            f"[MJD {lo:.0f}, MJD {hi:.0f}]; UT1 is unknown offline"
        )
    return t


def iers_range_mjd() -> tuple[float, float]:
    """First and last MJD of the bundled IERS-B table."""
    from astropy.utils import iers

    _offline_iers()
    b = iers.IERS_B.open()
    return float(b["MJD"][0].value), float(b["MJD"][-1].value)


def earth_rotation_angle_rad(epoch: Any) -> float:
    """Earth rotation angle at ``epoch`` [rad] from astropy with the bundled IERS-B UT1."""
    t = parse_epoch(epoch)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ERFA 'dubious year' warnings for far epochs
        era = t.earth_rotation_angle(0.0)
    return float(era.to_value("rad"))


def era_series_rad(era0_rad: float, t_s: FloatArray) -> FloatArray:
    """Earth rotation angle at ``t_s`` seconds after the epoch [rad], shape (n_times,)."""
    return era0_rad + OMEGA_EARTH_RAD_S * np.asarray(t_s, dtype=float)


def ecef_to_inertial(vec_ecef: FloatArray, era_rad: FloatArray) -> FloatArray:
    """Rotate Earth-fixed vectors (n, 3) into the propagation frame at each ERA (n_times,).

    Returns shape (n_times, n, 3).
    """
    R = rotation_z(np.asarray(era_rad, dtype=float))
    return np.einsum("tij,nj->tni", R, np.asarray(vec_ecef, dtype=float))


def inertial_to_geodetic(r_m: FloatArray, era_rad: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Sub-satellite geodetic latitude and Earth-fixed longitude [rad].

    Parameters
    ----------
    r_m : ndarray, shape (n_times, n_sats, 3)
        Positions in the propagation frame [m].
    era_rad : ndarray, shape (n_times,)
        Earth rotation angle at each epoch.

    Returns
    -------
    lat_rad, lon_rad : ndarray, shape (n_times, n_sats)
        Geodetic latitude (WGS84, Bowring's one-step formula, error < 1e-6 rad in LEO) and
        longitude in ``[-pi, pi)``.
    """
    r = np.asarray(r_m, dtype=float)
    era = np.asarray(era_rad, dtype=float)
    lon = np.arctan2(r[..., 1], r[..., 0]) - era[:, None]
    lon = np.mod(lon + np.pi, 2.0 * np.pi) - np.pi
    p = np.hypot(r[..., 0], r[..., 1])
    f = WGS84_FLATTENING
    e2 = f * (2.0 - f)
    a = 6378137.0
    b = a * (1.0 - f)
    ep2 = e2 / (1.0 - e2)
    theta = np.arctan2(r[..., 2] * a, p * b)
    lat = np.arctan2(
        r[..., 2] + ep2 * b * np.sin(theta) ** 3, p - e2 * a * np.cos(theta) ** 3
    )
    return lat, lon


__all__ = [
    "earth_rotation_angle_rad",
    "ecef_to_inertial",
    "era_series_rad",
    "iers_range_mjd",
    "inertial_to_geodetic",
    "parse_epoch",
]

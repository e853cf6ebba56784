"""Time and reference frames (with scenario and catalogue loading, the only users of astropy).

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

import re
import warnings
from pathlib import Path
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


_ISO_UTC = re.compile(r"\d{4}-\d{2}-\d{2}([T ]\d{2}:\d{2}(:\d{2}(\.\d{1,9})?)?)?")


def check_epoch(epoch: str, scale: str = "utc") -> None:
    """Check that ``epoch`` is a valid time inside the bundled IERS-B range, as
    :func:`parse_epoch` does, without importing ``astropy.time`` for a plain ISO-8601 UTC
    string (a scenario load then costs no astropy import; ``dyncrb simulate`` never needs
    one).  Any other string or scale goes through :func:`parse_epoch` and its errors.

    Parameters
    ----------
    epoch : str
        ISO-8601 time.
    scale : str
        Time scale (``"utc"`` by default).

    Raises
    ------
    ParameterError
        As :func:`parse_epoch`.
    """
    import datetime

    text = str(epoch)
    if scale == "utc" and _ISO_UTC.fullmatch(text):
        try:
            # leap second 23:59:60, 7+ fraction digits and the like: astropy decides below
            dt = datetime.datetime.fromisoformat(text[:26])
        except ValueError:
            dt = None
        if dt is not None:
            mjd = (dt - datetime.datetime(1858, 11, 17)).total_seconds() / 86400.0
            lo, hi = iers_range_mjd()
            if lo + 1.0 <= mjd <= hi - 1.0:  # a day inside the table's ends: no doubt
                return
    parse_epoch(epoch, scale)


def iers_range_mjd() -> tuple[float, float]:
    """First and last MJD of the bundled IERS-B table.

    Reading the table takes about a second; the range is kept in
    ``<cache>/iers_b_range.json`` (the cache folder of :func:`_cache_dir`), keyed by the
    table file's path, size and modification time, so a new astropy-iers-data release is
    read again."""
    import json
    import os

    from astropy_iers_data import IERS_B_FILE  # the file astropy.utils.iers reads; a light import

    src = Path(str(IERS_B_FILE))
    try:
        st = src.stat()
        key = f"{src}|{st.st_size}|{st.st_mtime_ns}"
    except OSError:
        key = ""
    cache = _cache_dir() / "iers_b_range.json"
    if key:
        try:
            d = json.loads(cache.read_text(encoding="utf-8"))
            if d.get("key") == key:
                return float(d["lo"]), float(d["hi"])
        except (OSError, ValueError, KeyError, TypeError):
            pass
    from astropy.utils import iers

    _offline_iers()
    b = iers.IERS_B.open()
    lo, hi = float(b["MJD"][0].value), float(b["MJD"][-1].value)
    if key:
        try:
            cache.parent.mkdir(parents=True, exist_ok=True)
            tmp = cache.with_name(f"{cache.name}.{os.getpid()}.partial")
            tmp.write_text(json.dumps({"key": key, "lo": lo, "hi": hi}), encoding="utf-8")
            os.replace(tmp, cache)
        except OSError:
            pass  # a read-only home: read the table every time
    return lo, hi


def _cache_dir() -> Path:
    """``$DYNCRB_CACHE_DIR/misc`` (inside the bound cache folder), else ``$XDG_CACHE_HOME/dyncrb``,
    else ``~/.cache/dyncrb``."""
    import os

    env = os.environ.get("DYNCRB_CACHE_DIR")
    if env:
        return Path(env) / "misc"
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "dyncrb"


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


def teme_minus_era_angle_rad(epoch: Any, t_s: FloatArray) -> tuple[FloatArray, float]:
    """The angle ``theta = ERA - GMST82`` at ``epoch + t_s`` [rad] and its rate [rad/s].

    ``theta`` rotates TEME of date into CIRS of date about their common pole (see
    :func:`teme_to_inertial`).  Both angles are functions of UT1 alone; UT1 - UTC is taken
    from the bundled IERS-B table at ``epoch`` and held fixed over the span (as
    :func:`era_series_rad` does).  Because ``theta`` changes by only about -7e-12 rad/s (the
    precession in right ascension), an error of 1 s in UT1 moves it by 7e-12 rad (0.05 mm at
    LEO radius).

    Returns
    -------
    theta_rad : ndarray, shape (n_times,)
        In ``(-pi, pi]`` (about -6 mrad in 2026).
    theta_dot_rad_s : float
        Its rate, from the values one day either side of the epoch.
    """
    import erfa

    t = parse_epoch(epoch)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ERFA 'dubious year' warnings for far epochs
        ut1 = t.ut1
        jd1 = float(ut1.jd1)
        jd2 = float(ut1.jd2)
    ts = np.atleast_1d(np.asarray(t_s, dtype=float))
    days = np.concatenate([ts / 86400.0, [-1.0, 1.0]])
    theta = erfa.era00(jd1, jd2 + days) - erfa.gmst82(jd1, jd2 + days)
    theta = np.mod(theta + np.pi, 2.0 * np.pi) - np.pi
    rate = float(theta[-1] - theta[-2]) / (2.0 * 86400.0)
    return theta[:-2], rate


def teme_to_inertial(
    r_teme_m: FloatArray, v_teme_m_s: FloatArray, epoch: Any, t_s: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """SGP4's TEME of date to the propagation frame (CIRS of the scenario epoch).

    TEME (True Equator, Mean Equinox; Vallado et al. 2006, "Revisiting Spacetrack Report #3",
    AIAA 2006-6753) has the true pole of date as z-axis and is tied to the Earth by the
    IAU-1982 Greenwich mean sidereal time, ``r_TEME = R_z(GMST82) r_PEF``.  CIRS of date has the
    same pole (the CIP) and ``r_CIRS = R_z(ERA) r_TIRS``; the pseudo-Earth-fixed and terrestrial
    intermediate frames coincide when polar motion is left out of both.  So at each time

    .. math::

        \\mathbf r = R_z(\\theta)\\,\\mathbf r_{\\rm TEME}, \\quad
        \\mathbf v = R_z(\\theta)\\,\\mathbf v_{\\rm TEME}
            + \\dot\\theta\\,\\hat z \\times \\mathbf r, \\quad
        \\theta = \\theta_{\\rm ERA}(t) - \\theta_{\\rm GMST82}(t)

    (active rotation; ``theta`` from ERFA ``era00`` and ``gmst82`` in one vectorised call,
    :func:`teme_minus_era_angle_rad`).  This is exactly the rotation astropy applies between
    ``TEME(obstime=t)`` and ``CIRS(obstime=t)`` (it takes TEME's pole to be the CIP): the two
    agree to the TIO locator s' (12 microarcsec in 2026, 0.4 mm at LEO radius).

    Parameters
    ----------
    r_teme_m : ndarray, shape (n_times, n_sats, 3)
        Positions in TEME of date [m] (e.g. ``Catalogue.propagate_teme``).
    v_teme_m_s : ndarray, shape (n_times, n_sats, 3)
        Velocities in TEME [m/s].
    epoch : str or astropy.time.Time
        Scenario epoch (UTC; inside the bundled IERS-B table).
    t_s : ndarray, shape (n_times,)
        Offsets of the rows from ``epoch`` [s].

    Returns
    -------
    r_m, v_m_s : ndarray, shape (n_times, n_sats, 3)
        Positions [m] and velocities [m/s] in the propagation frame.

    Notes
    -----
    Accuracy and assumptions:

    * The result is CIRS *of date* at each ``t``, used as the propagation frame, which is CIRS of
      the epoch held fixed: the frame drift (precession-nutation of the CIP between the epoch and
      ``t``, about 0.1 arcsec per day, i.e. 1-3 m per day at LEO radius) is not applied -- the
      same approximation :func:`ecef_to_inertial` makes for the ground stations, so satellite to
      station geometry stays exact.  Against astropy's full chain to CIRS of the epoch
      (``tests/test_catalogue.py``, January 2026, Starlink) the difference grows linearly from
      0.4 mm to 3.0 m in position and 3.4 mm/s in velocity after one day.
    * TEME itself is only defined through SGP4: its pole (IAU-1980 nutation) differs from the
      CIP by up to about 50 mas (1.6 m at LEO radius), far below SGP4's own error (~1 km).
    * UT1 - UTC fixed at its epoch value (see :func:`teme_minus_era_angle_rad`; negligible).
    """
    r = np.asarray(r_teme_m, dtype=float)
    v = np.asarray(v_teme_m_s, dtype=float)
    ts = np.atleast_1d(np.asarray(t_s, dtype=float))
    if r.ndim != 3 or r.shape[-1] != 3 or r.shape[0] != ts.size or v.shape != r.shape:
        raise ParameterError(
            f"teme_to_inertial: r_teme_m {r.shape} and v_teme_m_s {v.shape} must both have "
            f"shape (n_times, n_sats, 3) with n_times = len(t_s) = {ts.size}"
        )
    theta, rate = teme_minus_era_angle_rad(epoch, ts)
    rot = rotation_z(theta)  # (n_times, 3, 3)
    # d/dt R_z(theta) = theta_dot * [z]x R_z(theta); row vectors, so multiply by transposes
    skew = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    rot_dot = rate * (skew @ rot)
    r_out = np.matmul(r, rot.transpose(0, 2, 1))
    v_out = np.matmul(v, rot.transpose(0, 2, 1))
    v_out += np.matmul(r, rot_dot.transpose(0, 2, 1))
    return r_out, v_out


__all__ = [
    "check_epoch",
    "earth_rotation_angle_rad",
    "ecef_to_inertial",
    "era_series_rad",
    "iers_range_mjd",
    "inertial_to_geodetic",
    "parse_epoch",
    "teme_minus_era_angle_rad",
    "teme_to_inertial",
]

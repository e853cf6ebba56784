"""Synthetic TLE catalogues of Walker constellations (for round-trip tests of identification).

:func:`walker_tle` writes every satellite of a list of :class:`~dyncrb.constellation.WalkerShell`
as a three-line element set (name line, TLE line 1, line 2): a ``Satrec`` is initialised with
``sgp4init`` (WGS72, the constants ``Satrec.twoline2rv`` reads with) at the given epoch and
written with ``sgp4.exporter.export_tle``.  Optionally Gaussian noise is added to the RAAN and
the argument of latitude, and stray satellites (orbit-raising below a shell, eccentric, off the
shell inclination) are mixed in at random positions.  ``sgp4`` is imported only when called.
"""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dyncrb._typing import IntArray
from dyncrb._validation import ParameterError, check_int, check_range
from dyncrb.constellation.walker import WalkerShell

STRAY_KINDS = ("raising", "eccentric", "inclination")
"""Kinds of stray satellites :func:`walker_tle` mixes in, in the order they are cycled."""

_DEFAULT_EPOCH = _dt.datetime(2026, 1, 12, tzinfo=_dt.UTC)
_JD_1949_12_31 = 2433281.5  # sgp4init epoch origin (days since 1949 December 31 00:00 UT)


@dataclass(frozen=True, slots=True, eq=False)
class SyntheticTruth:
    """Ground truth of a :func:`walker_tle` catalogue, one entry per element set in file order.

    Attributes
    ----------
    shell, plane, slot : ndarray of int, shape (n,)
        Index into the ``shells`` argument and the 0-based Walker plane and slot
        (:meth:`WalkerShell.plane_slot`); ``-1`` for a stray.
    stray : ndarray of str, shape (n,)
        ``""`` for a shell member, else one of :data:`STRAY_KINDS`.
    catalog_number : ndarray of int, shape (n,)
        NORAD catalogue number written in the TLE.
    """

    shell: IntArray
    plane: IntArray
    slot: IntArray
    stray: np.ndarray
    catalog_number: IntArray


def _kozai_mean_motion(a_m: float, ecc: float, inc_rad: float) -> float:
    """Kozai mean motion [rad/min] whose SGP4 (WGS72) mean semi-major axis is ``a_m``."""
    from sgp4.api import WGS72, Satrec

    sat = Satrec()
    sat.sgp4init(WGS72, "i", 1, 27000.0, 0.0, 0.0, 0.0, ecc, 0.0, inc_rad, 0.0, 0.06, 0.0)
    r_km, xke = sat.radiusearthkm, sat.xke
    n = xke * (a_m / 1e3 / r_km) ** -1.5
    for _ in range(6):  # fixed point: the Kozai -> Brouwer correction is ~1e-3 relative
        sat.sgp4init(WGS72, "i", 1, 27000.0, 0.0, 0.0, 0.0, ecc, 0.0, inc_rad, 0.0, n, 0.0)
        n *= (sat.a * r_km * 1e3 / a_m) ** 1.5
    return n


def _mean_anomaly(nu: np.ndarray, e: np.ndarray) -> np.ndarray:
    E = 2.0 * np.arctan2(np.sqrt(1.0 - e) * np.sin(nu / 2), np.sqrt(1.0 + e) * np.cos(nu / 2))
    return np.mod(E - e * np.sin(E), 2.0 * np.pi)


def walker_tle(
    shells: Sequence[WalkerShell],
    *,
    epoch: _dt.datetime = _DEFAULT_EPOCH,
    raan_noise_deg: float = 0.0,
    u_noise_deg: float = 0.0,
    n_strays: int = 0,
    seed: int = 0,
    eccentricity: float = 1e-4,
    argp_deg: float = 90.0,
    first_catalog_number: int = 1,
) -> tuple[str, SyntheticTruth]:
    """Write Walker shells (and optional strays) as TLE text with their ground truth.

    Parameters
    ----------
    shells : sequence of WalkerShell
        The shells; satellites are written shell by shell, plane-major (the order of
        :class:`~dyncrb.constellation.Constellation`), with the strays inserted at random
        positions.
    epoch : datetime
        Element epoch (UTC; a naive datetime is taken as UTC).  Every set has this epoch.
    raan_noise_deg, u_noise_deg : float
        Standard deviation of the Gaussian noise added to every member's RAAN and argument of
        latitude [deg], >= 0.
    n_strays : int
        Stray satellites, cycling through :data:`STRAY_KINDS`: ``raising`` at a shell's
        inclination 10-200 km below it (and at least 5 km from every shell of that
        inclination), ``eccentric`` at a shell's semi-major axis and inclination with
        eccentricity 0.01-0.03, ``inclination`` at a shell's altitude, 0.5-3 deg off its
        inclination (and at least 0.3 deg from every shell).  Random RAAN and argument of
        latitude.
    seed : int
        Seed of the noise and the strays.
    eccentricity : float
        Eccentricity of the members (near-circular), in ``[0, 0.01]``.
    argp_deg : float
        Argument of perigee of the members [deg]; the mean anomaly is solved from the true
        anomaly ``u - argp`` so that the argument of latitude is exact.
    first_catalog_number : int
        Catalogue number of the first set; numbers run sequentially in file order.

    Returns
    -------
    text : str
        Three-line element sets (name, line 1, line 2), newline-terminated.
    truth : SyntheticTruth
        Shell, plane, slot and stray kind of every set.

    Notes
    -----
    The Walker altitude sets the mean motion: the Kozai mean motion is solved (fixed point
    through ``sgp4init``) so that the SGP4 mean semi-major axis ``satrec.a * radiusearthkm``
    equals ``WalkerShell.semi_major_axis_m`` (to the 8 decimals of the TLE mean motion, a few
    millimetres).  Angles are written with 4 decimals of a degree, as TLEs do.  Mean motion
    derivatives and BSTAR are zero.
    """
    from sgp4.api import WGS72, Satrec, jday
    from sgp4.exporter import export_tle

    shells = tuple(shells)
    if not shells or not all(isinstance(s, WalkerShell) for s in shells):
        raise ParameterError("shells must be a non-empty sequence of WalkerShell")
    check_range("raan_noise_deg", raan_noise_deg, low=0.0, high=10.0, unit="deg")
    check_range("u_noise_deg", u_noise_deg, low=0.0, high=10.0, unit="deg")
    check_int("n_strays", n_strays, low=0, high=10_000)
    check_range("eccentricity", eccentricity, low=0.0, high=0.01)
    check_range("argp_deg", argp_deg, low=0.0, high=360.0, high_inclusive=False, unit="deg")
    n_members = sum(s.n_sats for s in shells)
    check_int("first_catalog_number", first_catalog_number, low=1,
              high=99_999 - n_members - n_strays + 1)
    if epoch.tzinfo is not None:
        epoch = epoch.astimezone(_dt.UTC)
    jd, fr = jday(epoch.year, epoch.month, epoch.day, epoch.hour, epoch.minute,
                  epoch.second + epoch.microsecond * 1e-6)
    epoch_days = (jd - _JD_1949_12_31) + fr
    rng = np.random.default_rng(seed)
    deg = math.pi / 180.0

    # --- members: (a, e, inc, raan, u, n_kozai) per satellite
    rows = []  # (shell, plane, slot, kind, a, e, inc, raan, u)
    for k, sh in enumerate(shells):
        raan, u = sh.raan_u()
        raan = np.mod(raan + rng.normal(0.0, raan_noise_deg * deg, raan.size), 2 * math.pi)
        u = np.mod(u + rng.normal(0.0, u_noise_deg * deg, u.size), 2 * math.pi)
        plane, slot = sh.plane_slot()
        rows.extend((k, int(p), int(s), "", sh.semi_major_axis_m, eccentricity,
                     sh.inclination_rad, float(r), float(uu))
                    for p, s, r, uu in zip(plane, slot, raan, u, strict=True))
    # --- strays
    strays = []
    for i in range(n_strays):
        kind = STRAY_KINDS[i % len(STRAY_KINDS)]
        for _ in range(1000):
            sh = shells[int(rng.integers(len(shells)))]
            a, e, inc = sh.semi_major_axis_m, eccentricity, sh.inclination_rad
            if kind == "raising":
                a -= rng.uniform(10e3, 200e3)
                ok = all(abs(a - o.semi_major_axis_m) >= 5e3
                         for o in shells if abs(o.inclination_rad - inc) < 0.1 * deg)
            elif kind == "eccentric":
                e = rng.uniform(0.01, 0.03)
                ok = True
            else:
                inc += rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 3.0) * deg
                ok = 0.0 <= inc <= math.pi and all(
                    abs(o.inclination_rad - inc) >= 0.3 * deg for o in shells)
            if ok:
                break
        else:  # pragma: no cover - only with shells filling every altitude / inclination
            raise ParameterError(f"n_strays = {n_strays}: no room for a {kind} stray")
        strays.append((-1, -1, -1, kind, a, e, inc, rng.uniform(0, 2 * math.pi),
                       rng.uniform(0, 2 * math.pi)))
    n = n_members + n_strays
    is_stray = np.zeros(n, dtype=bool)
    is_stray[rng.choice(n, n_strays, replace=False)] = True
    src = np.empty(n, dtype=np.int64)  # index into rows + strays of every file position
    src[~is_stray] = np.arange(n_members)
    src[is_stray] = n_members + np.arange(n_strays)
    table = rows + strays
    cols = list(zip(*(table[j] for j in src), strict=True))
    sh_, pl_, sl_, kind_ = (np.array(c) for c in cols[:4])
    a, e, inc, raan, u = (np.array(c, dtype=float) for c in cols[4:])
    argp = np.full(n, argp_deg * deg)
    mo = _mean_anomaly(np.mod(u - argp, 2 * math.pi), e)
    cache: dict[tuple[float, float, float], float] = {}
    lines = []
    catnum = first_catalog_number + np.arange(n)
    for i in range(n):
        key = (float(a[i]), float(e[i]), float(inc[i]))
        if key not in cache:
            cache[key] = _kozai_mean_motion(*key)
        sat = Satrec()
        sat.sgp4init(WGS72, "i", int(catnum[i]), epoch_days, 0.0, 0.0, 0.0, float(e[i]),
                     float(argp[i]), float(inc[i]), float(mo[i]), cache[key], float(raan[i]))
        l1, l2 = export_tle(sat)
        name = (f"SYN-{kind_[i].upper()}-{i:05d}" if kind_[i]
                else f"SYN-{sh_[i]}-{pl_[i]:03d}-{sl_[i]:03d}")
        lines.extend((f"{name:<24}", l1, l2))
    truth = SyntheticTruth(
        shell=sh_.astype(np.int64), plane=pl_.astype(np.int64), slot=sl_.astype(np.int64),
        stray=kind_.astype(str), catalog_number=catnum.astype(np.int64),
    )
    return "\n".join(lines) + "\n", truth


__all__ = ["STRAY_KINDS", "SyntheticTruth", "walker_tle"]

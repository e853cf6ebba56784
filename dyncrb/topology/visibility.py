"""Closed-form visibility limits and ground-station visibility.

Geometry on a spherical Earth of radius ``R`` (the paper uses ``R_E = 6371 km``):

* maximum inter-satellite line-of-sight range, the chord grazing a shell of height ``h_g``
  (ionosphere, 80 km): ``x = 2 sqrt((R + a)^2 - (R + h_g)^2)`` (5016 km at a = 550 km with
  R = 6378 km -- the paper's number, although its text says R_E = 6371 km, giving 5014 km);
* maximum slant range from a ground station to a satellite at altitude ``a`` seen at elevation
  ``eps`` (law of cosines, Cakaj 2011): ``d = R [sqrt(((R + a)/R)^2 - cos^2 eps) - sin eps]``
  (812 km at 40 deg, 2704 km at 0 deg);
* the coverage circle's Earth-central half-angle ``lambda = arccos(R cos eps / (R + a)) - eps``.

Ground visibility at run time uses the *geometric elevation* of the satellite above the
station's local geodetic horizon (WGS84 normal), or, in ``"range"`` mode, the paper's criterion
``slant range <= d(eps)`` for the nominal altitude.
"""

from __future__ import annotations

import math

import numpy as np

from dyncrb._typing import FloatArray, IntArray
from dyncrb._validation import ParameterError, check_range
from dyncrb.constants import R_EARTH_EQUATORIAL_M, R_EARTH_MEAN_M

GROUND_VISIBILITY_MODES = ("elevation", "range")


def max_isl_range_m(
    altitude_m: float, grazing_height_m: float = 80e3,
    earth_radius_m: float = R_EARTH_EQUATORIAL_M,
) -> float:
    """Longest line-of-sight chord between two satellites at ``altitude_m`` [m].

    The default radius is the equatorial one: the paper's 5016 km (550 km, 80 km grazing) needs
    R = 6378 km, although its text states R_E = 6371 km (which gives 5014 km).
    """
    check_range("altitude_m", altitude_m, low=0.0, low_inclusive=False, unit="m")
    check_range("grazing_height_m", grazing_height_m, low=0.0, high=altitude_m, unit="m")
    r = earth_radius_m + altitude_m
    g = earth_radius_m + grazing_height_m
    return 2.0 * math.sqrt(r * r - g * g)


def max_ground_range_m(
    altitude_m: float, elevation_rad: float, earth_radius_m: float = R_EARTH_MEAN_M
) -> float:
    """Slant range [m] to a satellite at ``altitude_m`` seen at elevation ``elevation_rad``."""
    check_range("altitude_m", altitude_m, low=0.0, low_inclusive=False, unit="m")
    check_range("elevation_rad", elevation_rad, low=0.0, high=math.pi / 2,
                high_inclusive=False, unit="rad")
    ratio = (earth_radius_m + altitude_m) / earth_radius_m
    return earth_radius_m * (
        math.sqrt(ratio**2 - math.cos(elevation_rad) ** 2) - math.sin(elevation_rad)
    )


def coverage_half_angle_rad(
    altitude_m: float, elevation_rad: float, earth_radius_m: float = R_EARTH_MEAN_M
) -> float:
    """Earth-central half-angle of a station's coverage circle [rad]."""
    check_range("elevation_rad", elevation_rad, low=0.0, high=math.pi / 2,
                high_inclusive=False, unit="rad")
    c = earth_radius_m * math.cos(elevation_rad) / (earth_radius_m + altitude_m)
    return math.acos(c) - elevation_rad


def ground_visibility(
    r_sat_m: FloatArray,
    r_gs_m: FloatArray,
    up_gs: FloatArray,
    *,
    elevation_mask_rad: float,
    mode: str = "elevation",
    max_range_m: float | None = None,
    chunk: int = 64,
) -> tuple[IntArray, IntArray, IntArray]:
    """Which satellites each ground station sees at each epoch.

    Parameters
    ----------
    r_sat_m : ndarray, shape (n_times, n_sats, 3)
        Satellite positions [m] in the propagation frame.
    r_gs_m, up_gs : ndarray, shape (n_times, n_gs, 3)
        Station positions [m] and local-up unit vectors in the same frame.
    elevation_mask_rad : float
        Minimum elevation [rad], in ``[0, pi/2)``.
    mode : {"elevation", "range"}
        ``"elevation"``: geometric elevation >= mask.  ``"range"``: slant range <=
        ``max_range_m`` and the satellite above the horizon (the paper's criterion).
    max_range_m : float, optional
        Needed in ``"range"`` mode.
    chunk : int
        Epochs per vectorised block (memory ~ ``chunk * n_sats * n_gs`` floats).

    Returns
    -------
    t_idx, sat_idx, gs_idx : ndarray of int, shape (n_visible,)
        Index triplets of the visible (epoch, satellite, station) pairs, sorted by epoch.
    """
    check_range("elevation_mask_rad", elevation_mask_rad, low=0.0, high=math.pi / 2,
                high_inclusive=False, unit="rad")
    if mode not in GROUND_VISIBILITY_MODES:
        raise ParameterError(
            f"mode = {mode!r} is not one of {', '.join(GROUND_VISIBILITY_MODES)}"
        )
    if mode == "range" and (max_range_m is None or max_range_m <= 0):
        raise ParameterError("max_range_m must be a positive range in 'range' mode")
    n_t = r_sat_m.shape[0]
    sin_mask = math.sin(elevation_mask_rad)
    out_t, out_s, out_g = [], [], []
    # batched matrix products instead of an (n_times, n_sats, n_gs, 3) difference array:
    # d.up = r.up - g.up and |d|^2 = |r|^2 + |g|^2 - 2 r.g
    for t0 in range(0, n_t, chunk):
        sl = slice(t0, min(t0 + chunk, n_t))
        r = r_sat_m[sl]
        g = r_gs_m[sl]
        up = up_gs[sl]
        up_dot = r @ up.transpose(0, 2, 1) - np.einsum("tgi,tgi->tg", g, up)[:, None, :]
        rg = r @ g.transpose(0, 2, 1)
        d2 = (np.einsum("tni,tni->tn", r, r)[:, :, None]
              + np.einsum("tgi,tgi->tg", g, g)[:, None, :] - 2.0 * rg)
        rng = np.sqrt(np.maximum(d2, 0.0))
        if mode == "elevation":
            vis = up_dot >= sin_mask * rng
        else:
            vis = (up_dot > 0.0) & (rng <= max_range_m)
        t, s, gi = np.nonzero(vis)
        out_t.append(t + t0)
        out_s.append(s)
        out_g.append(gi)
    cat = (np.concatenate(x).astype(np.int64) for x in (out_t, out_s, out_g))
    return tuple(cat)  # type: ignore[return-value]


__all__ = [
    "GROUND_VISIBILITY_MODES",
    "coverage_half_angle_rad",
    "ground_visibility",
    "max_ground_range_m",
    "max_isl_range_m",
]

"""Physical constants used by dyncrb, in SI units.

Every value is a plain ``float`` in SI units (m, s, rad).  Sources:

* ``GM_EARTH_M3_S2`` -- EGM96 / WGS84 (G) value, 398600.4418 km^3/s^2.
* ``J2_EARTH`` -- 1.08262668e-3, the EGM96 normalised C20 converted to J2, with reference radius
  ``R_EARTH_EQUATORIAL_M`` (WGS84 semi-major axis, 6378.137 km).
* ``R_EARTH_MEAN_M`` -- 6371 km, the mean radius the paper (Turner & Rajan) uses for its geometric
  closed forms (line-of-sight limit, ground-station range).
* ``OMEGA_EARTH_RAD_S`` -- rate of the Earth rotation angle (IERS Conventions 2010, eq. 5.15):
  2 pi * 1.00273781191135448 rad per UT1 day.
* ``WGS84_FLATTENING`` -- 1 / 298.257223563.
* ``SPEED_OF_LIGHT_M_S`` -- 299792458 m/s (exact).
"""

from __future__ import annotations

import math

GM_EARTH_M3_S2: float = 3.986004418e14
J2_EARTH: float = 1.08262668e-3
R_EARTH_EQUATORIAL_M: float = 6378137.0
R_EARTH_MEAN_M: float = 6371000.0
OMEGA_EARTH_RAD_S: float = 2.0 * math.pi * 1.00273781191135448 / 86400.0
WGS84_FLATTENING: float = 1.0 / 298.257223563
SPEED_OF_LIGHT_M_S: float = 299792458.0

__all__ = [
    "GM_EARTH_M3_S2",
    "J2_EARTH",
    "OMEGA_EARTH_RAD_S",
    "R_EARTH_EQUATORIAL_M",
    "R_EARTH_MEAN_M",
    "SPEED_OF_LIGHT_M_S",
    "WGS84_FLATTENING",
]

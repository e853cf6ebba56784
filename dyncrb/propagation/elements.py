"""Conversions between Cartesian states and orbital elements (vectorised, SI units).

All functions broadcast over leading axes: positions and velocities have shape ``(..., 3)``,
elements shape ``(...,)``.  Angles in radians, lengths in metres, velocities in m/s.
"""

from __future__ import annotations

import numpy as np

from dyncrb._typing import FloatArray


def rotation_z(angle_rad: FloatArray) -> FloatArray:
    """Rotation matrices about z by ``angle_rad`` (active, right-handed), shape (..., 3, 3)."""
    c = np.cos(angle_rad)
    s = np.sin(angle_rad)
    z = np.zeros_like(c)
    o = np.ones_like(c)
    return np.stack(
        [np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2
    )


def nonsingular_to_rv(
    a_m: FloatArray,
    ex: FloatArray,
    ey: FloatArray,
    inc_rad: FloatArray,
    raan_rad: FloatArray,
    u_rad: FloatArray,
    gm_m3_s2: float,
) -> tuple[FloatArray, FloatArray]:
    """Near-circular (nonsingular) elements to position and velocity.

    Parameters
    ----------
    a_m : ndarray
        Semi-major axis [m].
    ex, ey : ndarray
        Eccentricity vector in the orbital frame whose x-axis is the ascending node:
        ``ex = e cos(omega)``, ``ey = e sin(omega)``.
    inc_rad, raan_rad : ndarray
        Inclination and right ascension of the ascending node [rad].
    u_rad : ndarray
        *True* argument of latitude ``omega + nu`` [rad].
    gm_m3_s2 : float
        Gravitational parameter [m^3/s^2].

    Returns
    -------
    r_m, v_m_s : ndarray, shape (..., 3)
        Position [m] and velocity [m/s].

    Notes
    -----
    With ``p = a (1 - e^2)``: ``r = p / (1 + ex cos u + ey sin u)``, radial velocity
    ``sqrt(mu/p) (ex sin u - ey cos u)`` and transverse velocity ``sqrt(mu/p) (1 + ex cos u +
    ey sin u)``.  Exact (no small-e approximation); regular at e = 0.
    """
    a, ex, ey, inc, raan, u = np.broadcast_arrays(
        *(np.asarray(x, dtype=float) for x in (a_m, ex, ey, inc_rad, raan_rad, u_rad))
    )
    p = a * (1.0 - ex * ex - ey * ey)
    cu, su = np.cos(u), np.sin(u)
    k = 1.0 + ex * cu + ey * su
    r = p / k
    sq = np.sqrt(gm_m3_s2 / p)
    vr = sq * (ex * su - ey * cu)
    vt = sq * k
    cO, sO, ci, si = np.cos(raan), np.sin(raan), np.cos(inc), np.sin(inc)
    # radial and transverse unit vectors
    er = np.stack([cO * cu - sO * su * ci, sO * cu + cO * su * ci, su * si], -1)
    et = np.stack([-cO * su - sO * cu * ci, -sO * su + cO * cu * ci, cu * si], -1)
    return r[..., None] * er, vr[..., None] * er + vt[..., None] * et


def circular_to_rv(
    a_m: FloatArray, inc_rad: FloatArray, raan_rad: FloatArray, u_rad: FloatArray,
    gm_m3_s2: float,
) -> tuple[FloatArray, FloatArray]:
    """Circular orbit (two-body circular speed) at argument of latitude ``u``.

    The circular case of :func:`nonsingular_to_rv` (``ex = ey = 0``).  The element arrays
    broadcast against each other, to a shape ``(...)``.

    Parameters
    ----------
    a_m : ndarray
        Orbit radius (semi-major axis) [m].
    inc_rad, raan_rad : ndarray
        Inclination and right ascension of the ascending node [rad].
    u_rad : ndarray
        Argument of latitude, measured from the ascending node [rad].
    gm_m3_s2 : float
        Gravitational parameter [m^3/s^2].

    Returns
    -------
    r_m, v_m_s : ndarray, shape (..., 3)
        Position [m] and velocity [m/s]: radius ``a``, speed ``sqrt(mu / a)`` along the
        transverse direction.
    """
    z = np.zeros_like(np.asarray(a_m, dtype=float))
    return nonsingular_to_rv(a_m, z, z, inc_rad, raan_rad, u_rad, gm_m3_s2)


def _wrap(angle: FloatArray) -> FloatArray:
    """Angle in [0, 2 pi) (np.mod alone can return 2 pi for tiny negative inputs)."""
    a = np.mod(angle, 2.0 * np.pi)
    return np.where(a >= 2.0 * np.pi, 0.0, a)


def rv_to_elements(r_m: FloatArray, v_m_s: FloatArray, gm_m3_s2: float) -> dict[str, FloatArray]:
    """Osculating elements from Cartesian states.

    Parameters
    ----------
    r_m : ndarray, shape (..., 3)
        Positions [m].
    v_m_s : ndarray, shape (..., 3)
        Velocities [m/s], broadcast against ``r_m``.
    gm_m3_s2 : float
        Gravitational parameter [m^3/s^2].

    Returns
    -------
    dict of ndarray, shape (...,)
        ``a_m`` (semi-major axis [m]; negative for a hyperbolic state), ``e`` (eccentricity),
        ``inc_rad`` (inclination, in ``[0, pi]``), ``raan_rad``, ``argp_rad`` (argument of
        perigee), ``nu_rad`` (true anomaly), ``u_rad`` (argument of latitude,
        ``argp + nu``), ``ex``/``ey`` (eccentricity vector in the node frame,
        ``e cos(argp)``, ``e sin(argp)``).  The angles other than the inclination are in
        ``[0, 2 pi)`` [rad].  For ``e < 1e-12`` the perigee is undefined and ``argp = 0``,
        ``nu = u``; for equatorial orbits the node is taken on the x-axis.
    """
    r = np.asarray(r_m, dtype=float)
    v = np.asarray(v_m_s, dtype=float)
    r, v = np.broadcast_arrays(r, v)
    # component arithmetic: np.cross / einsum / stack on (..., 3) arrays cost 3-5x more here
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    vx, vy, vz = v[..., 0], v[..., 1], v[..., 2]
    rn = np.sqrt(x * x + y * y + z * z)
    v2 = vx * vx + vy * vy + vz * vz
    hx, hy, hz = y * vz - z * vy, z * vx - x * vz, x * vy - y * vx  # h = r x v
    hxy = np.hypot(hx, hy)
    hn = np.hypot(hxy, hz)
    inc = np.arccos(np.clip(hz / hn, -1.0, 1.0))
    equatorial = hxy < 1e-12 * hn  # node on the x-axis
    raan = np.where(equatorial, 0.0, np.arctan2(hx, -hy))
    a = 1.0 / (2.0 / rn - v2 / gm_m3_s2)
    # eccentricity vector e = (v x h) / GM - r / |r|
    ex_ = (vy * hz - vz * hy) / gm_m3_s2 - x / rn
    ey_ = (vz * hx - vx * hz) / gm_m3_s2 - y / rn
    ez_ = (vx * hy - vy * hx) / gm_m3_s2 - z / rn
    # cos/sin of the node and the inclination straight from h (no trigonometric calls)
    with np.errstate(invalid="ignore", divide="ignore"):
        cO = np.where(equatorial, 1.0, -hy / hxy)
        sO = np.where(equatorial, 0.0, hx / hxy)
    ci, si = hz / hn, hxy / hn
    # node = (cO, sO, 0); perp = (-sO ci, cO ci, si), in-plane, 90 deg ahead of the node
    u = np.arctan2(ci * (cO * y - sO * x) + si * z, cO * x + sO * y)
    ex = cO * ex_ + sO * ey_
    ey = ci * (cO * ey_ - sO * ex_) + si * ez_
    e = np.hypot(ex, ey)
    argp = np.where(e < 1e-12, 0.0, np.arctan2(ey, ex))
    return {
        "a_m": a,
        "e": e,
        "inc_rad": inc,
        "raan_rad": _wrap(raan),
        "argp_rad": _wrap(argp),
        "nu_rad": _wrap(u - argp),
        "u_rad": _wrap(u),
        "ex": ex,
        "ey": ey,
    }


__all__ = ["circular_to_rv", "nonsingular_to_rv", "rotation_z", "rv_to_elements"]

"""Analytic secular-J2 propagation of near-circular mean elements.

Model
-----
First-order secular J2 theory (Brouwer/Kozai, circular limit e -> 0) with mean semi-major axis
``a``, inclination ``i``, node ``Omega`` and mean argument of latitude ``u``:

.. math::

    n = \\sqrt{\\mu / a^3}, \\quad
    \\dot\\Omega = -\\tfrac32 n J_2 (R/a)^2 \\cos i, \\quad
    \\dot u = n \\left[1 + \\tfrac34 J_2 (R/a)^2 (3\\cos^2 i - 1)
              + \\tfrac34 J_2 (R/a)^2 (5\\cos^2 i - 1)\\right]

(``u`` rate = mean-anomaly rate + perigee rate).  Positions lie on circles of radius ``a``;
short-period J2 oscillations (a few km in LEO) are *not* modelled, so this model describes the
*mean* motion: it agrees with the numerical propagator started from mean-element states to the
short-period amplitude, without secular divergence.  Velocities include the nodal rotation.
"""

from __future__ import annotations

import numpy as np

from dyncrb._typing import FloatArray
from dyncrb._validation import check_finite_array
from dyncrb.constants import GM_EARTH_M3_S2, J2_EARTH, R_EARTH_EQUATORIAL_M
from dyncrb.propagation.trajectory import Trajectory


def secular_rates(
    a_m: FloatArray,
    inc_rad: FloatArray,
    *,
    gm_m3_s2: float = GM_EARTH_M3_S2,
    j2: float = J2_EARTH,
    radius_m: float = R_EARTH_EQUATORIAL_M,
) -> tuple[FloatArray, FloatArray]:
    """Secular rates ``(dOmega/dt, du/dt)`` [rad/s] of circular mean orbits."""
    a = np.asarray(a_m, dtype=float)
    ci = np.cos(np.asarray(inc_rad, dtype=float))
    n = np.sqrt(gm_m3_s2 / a**3)
    eps = j2 * (radius_m / a) ** 2
    raan_dot = -1.5 * n * eps * ci
    u_dot = n * (1.0 + 0.75 * eps * (3.0 * ci * ci - 1.0) + 0.75 * eps * (5.0 * ci * ci - 1.0))
    return raan_dot, u_dot


def propagate_secular(
    a_m: FloatArray,
    inc_rad: FloatArray,
    raan0_rad: FloatArray,
    u0_rad: FloatArray,
    t_s: FloatArray,
    *,
    gm_m3_s2: float = GM_EARTH_M3_S2,
    j2: float = J2_EARTH,
    radius_m: float = R_EARTH_EQUATORIAL_M,
) -> Trajectory:
    """Closed-form mean motion of circular orbits under secular J2.

    Parameters
    ----------
    a_m, inc_rad, raan0_rad, u0_rad : ndarray, shape (n_sats,)
        Mean semi-major axis [m], inclination, RAAN and argument of latitude at t = 0 [rad].
    t_s : ndarray, shape (n_times,)
        Epochs [s].

    Returns
    -------
    Trajectory
        Positions [m] and velocities [m/s], shape (n_times, n_sats, 3).
    """
    a = check_finite_array("a_m", a_m).ravel()
    inc = check_finite_array("inc_rad", inc_rad).ravel()
    raan0 = check_finite_array("raan0_rad", raan0_rad).ravel()
    u0 = check_finite_array("u0_rad", u0_rad).ravel()
    t = check_finite_array("t_s", t_s).ravel()
    raan_dot, u_dot = secular_rates(a, inc, gm_m3_s2=gm_m3_s2, j2=j2, radius_m=radius_m)
    raan = raan0[None, :] + raan_dot[None, :] * t[:, None]
    u = u0[None, :] + u_dot[None, :] * t[:, None]
    cO, sO, ci, si = np.cos(raan), np.sin(raan), np.cos(inc), np.sin(inc)
    cu, su = np.cos(u), np.sin(u)
    er = np.stack([cO * cu - sO * su * ci, sO * cu + cO * su * ci, su * si], -1)
    et = np.stack([-cO * su - sO * cu * ci, -sO * su + cO * cu * ci, cu * si], -1)
    ez = np.array([0.0, 0.0, 1.0])
    r = a[None, :, None] * er
    v = (a * u_dot)[None, :, None] * et + raan_dot[None, :, None] * np.cross(ez, r)
    return Trajectory(t_s=t, r_m=r, v_m_s=v)


__all__ = ["propagate_secular", "secular_rates"]

"""Numerical two-body + J2 propagation of a whole constellation in one vectorised call.

Model
-----
Point-mass gravity plus the zonal J2 term in a quasi-inertial Earth-centred frame whose z-axis
is the Earth's rotation axis (see :mod:`dyncrb.propagation.frames`):

.. math::

    \\ddot{\\mathbf r} = -\\frac{\\mu}{r^3}\\mathbf r
      + \\frac{3}{2} J_2 \\frac{\\mu R^2}{r^5}
        \\begin{bmatrix} x(5z^2/r^2 - 1) \\\\ y(5z^2/r^2 - 1) \\\\ z(5z^2/r^2 - 3) \\end{bmatrix}

No drag, no third bodies, no higher harmonics.  The states of all satellites are stacked into one
vector and integrated with SciPy's DOP853 (8th-order Dormand-Prince with 7th-order dense
output); the step size is shared, so the cost is that of one satellite times a vectorised RHS.
Optionally the variational equations ``dPhi/dt = A(r) Phi`` are integrated alongside, giving the
state-transition matrix of every satellite.

Units: metres, seconds.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp
from threadpoolctl import threadpool_limits

from dyncrb._typing import FloatArray
from dyncrb._validation import ParameterError, check_finite_array, check_range
from dyncrb.constants import GM_EARTH_M3_S2, J2_EARTH, R_EARTH_EQUATORIAL_M
from dyncrb.propagation.trajectory import Trajectory


def acceleration_j2(
    r_m: FloatArray,
    gm_m3_s2: float = GM_EARTH_M3_S2,
    j2: float = J2_EARTH,
    radius_m: float = R_EARTH_EQUATORIAL_M,
) -> FloatArray:
    """Two-body + J2 acceleration [m/s^2] at positions ``r_m`` [m], shape (..., 3).

    .. math::

        \\mathbf a = -\\frac{\\mu}{r^3}\\mathbf r + \\frac{3}{2} J_2 \\frac{\\mu R^2}{r^5}
        \\left(x (5z^2/r^2 - 1), y (5z^2/r^2 - 1), z (5z^2/r^2 - 3)\\right)

    Parameters
    ----------
    r_m : ndarray, shape (..., 3)
        Positions [m] in an Earth-centred frame whose z-axis is the rotation axis (any leading
        shape, e.g. (n_sats, 3)).
    gm_m3_s2 : float
        Gravitational parameter ``mu`` [m^3/s^2]; default ``GM_EARTH_M3_S2``.
    j2 : float
        Second zonal harmonic ``J2`` (dimensionless); default ``J2_EARTH``.
    radius_m : float
        Reference radius ``R`` of ``j2`` [m]; default ``R_EARTH_EQUATORIAL_M``.

    Returns
    -------
    ndarray, shape (..., 3)
        Acceleration [m/s^2].

    References
    ----------
    D. A. Vallado, *Fundamentals of Astrodynamics and Applications*, 4th ed., Microcosm Press,
    2013 (the J2 zonal acceleration in Cartesian coordinates).
    """
    r = np.asarray(r_m, dtype=float)
    z = r[..., 2]
    r2 = np.einsum("...i,...i->...", r, r)
    rn = np.sqrt(r2)
    inv_r3 = 1.0 / (r2 * rn)
    k = 1.5 * j2 * gm_m3_s2 * radius_m**2 * inv_r3 / r2
    w = 5.0 * z * z / r2
    acc = (-gm_m3_s2 * inv_r3 + k * (w - 1.0))[..., None] * r
    acc[..., 2] -= 2.0 * k * z
    return acc


def gravity_gradient_j2(
    r_m: FloatArray,
    gm_m3_s2: float = GM_EARTH_M3_S2,
    j2: float = J2_EARTH,
    radius_m: float = R_EARTH_EQUATORIAL_M,
) -> FloatArray:
    """Jacobian ``d a / d r`` [1/s^2] of :func:`acceleration_j2`, shape (..., 3, 3).

    Parameters
    ----------
    r_m : ndarray, shape (..., 3)
        Positions [m], as for :func:`acceleration_j2`.
    gm_m3_s2 : float
        Gravitational parameter ``mu`` [m^3/s^2]; default ``GM_EARTH_M3_S2``.
    j2 : float
        Second zonal harmonic ``J2``; default ``J2_EARTH``.
    radius_m : float
        Reference radius ``R`` of ``j2`` [m]; default ``R_EARTH_EQUATORIAL_M``.

    Returns
    -------
    ndarray, shape (..., 3, 3)
        Gravity gradient ``G[..., i, j] = d a_i / d x_j`` [1/s^2] (symmetric): the lower-left
        block of the state Jacobian ``A(r)`` of the variational equations.

    Notes
    -----
    Writing ``a_i = -mu x_i / r^3 + k (x_i g - 2 delta_iz z r^-5)`` with
    ``k = 3/2 J2 mu R^2`` and ``g = 5 z^2 r^-7 - r^-5``:
    ``da_i/dx_j = -mu/r^3 (delta_ij - 3 x_i x_j / r^2)
    + k (delta_ij g + x_i dg/dx_j - 2 delta_iz (delta_jz r^-5 - 5 z x_j r^-7))``.

    References
    ----------
    D. A. Vallado, *Fundamentals of Astrodynamics and Applications*, 4th ed., Microcosm Press,
    2013 (the J2 zonal acceleration in Cartesian coordinates).
    """
    r = np.asarray(r_m, dtype=float)
    z = r[..., 2]
    r2 = np.einsum("...i,...i->...", r, r)
    rn = np.sqrt(r2)
    r5 = r2 * r2 * rn
    r7 = r5 * r2
    r9 = r7 * r2
    k = 1.5 * j2 * gm_m3_s2 * radius_m**2
    eye = np.eye(3)
    outer = r[..., :, None] * r[..., None, :]
    G = (-gm_m3_s2 / (r2 * rn))[..., None, None] * (eye - 3.0 * outer / r2[..., None, None])
    g = 5.0 * z * z / r7 - 1.0 / r5
    dg = (5.0 / r7 - 35.0 * z * z / r9)[..., None] * r
    dg[..., 2] += 10.0 * z / r7
    J = g[..., None, None] * eye + r[..., :, None] * dg[..., None, :]
    J[..., 2, :] += 10.0 * (z / r7)[..., None] * r
    J[..., 2, 2] -= 2.0 / r5
    return G + k * J


def propagate_numerical(
    r0_m: FloatArray,
    v0_m_s: FloatArray,
    t_s: FloatArray,
    *,
    gm_m3_s2: float = GM_EARTH_M3_S2,
    j2: float = J2_EARTH,
    radius_m: float = R_EARTH_EQUATORIAL_M,
    rtol: float = 1e-11,
    atol_m: float = 1e-6,
    with_stm: bool = False,
) -> Trajectory:
    """Propagate many satellites with two-body + J2 in one integration.

    Parameters
    ----------
    r0_m, v0_m_s : ndarray, shape (n_sats, 3)
        Initial positions [m] and velocities [m/s] at ``t = t_s[0]``.
    t_s : ndarray, shape (n_times,)
        Output epochs [s], strictly increasing; integration starts at ``t_s[0]``.
    gm_m3_s2, j2, radius_m : float
        Gravitational parameter, J2 coefficient and its reference radius.
    rtol : float
        Relative tolerance of DOP853, in ``[1e-14, 1e-3]``.
    atol_m : float
        Absolute tolerance [m, and m/s for velocities].
    with_stm : bool
        Also integrate the variational equations and return ``stm`` of shape
        (n_times, n_sats, 6, 6).

    Returns
    -------
    Trajectory
        Positions and velocities at ``t_s``; the same bits whatever the caller's BLAS
        thread count (the integration runs with one BLAS thread).
    """
    r0 = check_finite_array("r0_m", r0_m, shape_tail=(3,)).reshape(-1, 3)
    v0 = check_finite_array("v0_m_s", v0_m_s, shape_tail=(3,)).reshape(-1, 3)
    if r0.shape != v0.shape:
        raise ParameterError(f"r0_m has shape {r0.shape} but v0_m_s has shape {v0.shape}")
    t = check_finite_array("t_s", t_s).ravel()
    if t.size == 0:
        raise ParameterError("t_s is empty; give at least one epoch")
    if t.size > 1 and np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0))
        raise ParameterError(
            f"t_s must be strictly increasing, but t_s[{k + 1}] = {t[k + 1]:g} s follows "
            f"t_s[{k}] = {t[k]:g} s"
        )
    rn = np.linalg.norm(r0, axis=-1)
    if np.any(rn <= radius_m * 0.5):
        i = int(np.argmin(rn))
        raise ParameterError(
            f"r0_m[{i}] has radius {rn[i]:.1f} m, below half the reference radius; "
            "positions must be in metres, outside the Earth"
        )
    check_range("rtol", rtol, low=1e-14, high=1e-3)
    check_range("atol_m", atol_m, low=0.0, low_inclusive=False)
    n = r0.shape[0]
    width = 42 if with_stm else 6

    def rhs(_t: float, y: FloatArray) -> FloatArray:
        Y = y.reshape(n, width)
        out = np.empty_like(Y)
        out[:, 0:3] = Y[:, 3:6]
        out[:, 3:6] = acceleration_j2(Y[:, 0:3], gm_m3_s2, j2, radius_m)
        if with_stm:
            phi = Y[:, 6:].reshape(n, 6, 6)
            G = gravity_gradient_j2(Y[:, 0:3], gm_m3_s2, j2, radius_m)
            dphi = np.empty_like(phi)
            dphi[:, 0:3, :] = phi[:, 3:6, :]
            dphi[:, 3:6, :] = G @ phi[:, 0:3, :]
            out[:, 6:] = dphi.reshape(n, 36)
        return out.ravel()

    y0 = np.empty((n, width))
    y0[:, 0:3] = r0
    y0[:, 3:6] = v0
    if with_stm:
        y0[:, 6:] = np.eye(6).ravel()
    if t.size == 1:
        Y = y0[None]
    else:
        # one BLAS thread: the stage sums of DOP853 are matrix-vector products over the whole
        # state, and with several threads their last bits depend on the thread count, which
        # would change the digests that key the caches and checkpoints (measured: 5e-8 m
        # between 1 and 2 threads); one thread is also faster here (0.85-2.4 s against 6 s
        # for 1584 satellites with STMs over one orbit, the machine loaded)
        with threadpool_limits(limits=1, user_api="blas"):
            sol = solve_ivp(
                rhs, (t[0], t[-1]), y0.ravel(), method="DOP853", t_eval=t, rtol=rtol,
                atol=atol_m
            )
        if not sol.success:  # pragma: no cover - DOP853 fails only on absurd input
            raise RuntimeError(f"numerical propagation failed: {sol.message}")
        Y = sol.y.T.reshape(t.size, n, width)
    stm = Y[:, :, 6:].reshape(t.size, n, 6, 6).copy() if with_stm else None
    return Trajectory(t_s=t, r_m=Y[:, :, 0:3].copy(), v_m_s=Y[:, :, 3:6].copy(), stm=stm)


def propagate_back(x: FloatArray, t_s: FloatArray, *, rtol: float = 1e-11
                   ) -> tuple[FloatArray, FloatArray]:
    """States ``x`` (n, 6) [m, m/s] at the last of the epochs ``t_s`` (increasing) propagated
    back to every epoch, with their STMs.

    The two-body + J2 flow is time-reversible: the backward flow is the forward one from
    ``(r, -v)``, ``x(t_k - tau) = R x'(tau)``, ``Phi = R Phi' R``, ``R = diag(I, -I)``.

    Parameters
    ----------
    x : ndarray, shape (n, 6)
        States at ``t_s[-1]`` in the propagation frame.
    t_s : ndarray, shape (k + 1,)
        The epochs [s], increasing.
    rtol : float, default 1e-11
        Relative tolerance of the integrator.

    Returns
    -------
    states : ndarray, shape (k + 1, n, 6)
        The states at each epoch of ``t_s`` (epoch-major, in the order of ``t_s``).
    stm : ndarray, shape (k + 1, n, 6, 6)
        ``d x(t_m) / d x(t_k)`` for each epoch ``m`` (the identity at the last).
    """
    t_s = np.asarray(t_s, dtype=float)
    tr = propagate_numerical(x[:, :3], -x[:, 3:6], t_s[-1] - t_s[::-1], rtol=rtol,
                             with_stm=True)
    assert tr.stm is not None
    sgn = np.array([1.0, 1, 1, -1, -1, -1])
    states = np.concatenate([tr.r_m, -tr.v_m_s], axis=-1)[::-1]
    return states, tr.stm[::-1] * sgn[:, None] * sgn[None, :]


__all__ = ["acceleration_j2", "gravity_gradient_j2", "propagate_back", "propagate_numerical"]

"""Per-satellite posterior CRB: the dynamic counterpart of the paper's bound.

Each satellite's 6-state (position, velocity) is estimated from its own ranges with the
neighbours' and stations' positions *known*, as in the paper, but the information is carried
from epoch to epoch through the two-body + J2 dynamics (its state-transition matrix) with
optional white-acceleration process noise.  All satellites are processed at once: arrays of
shape (n_sats, 6, 6) per epoch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dyncrb._typing import BoolArray, FloatArray
from dyncrb.bounds.pcrb import _sym, covariance_bound, pcrb_information, predict_information


@dataclass(frozen=True, slots=True)
class PerSatelliteBound:
    """Per-satellite PCRB at every epoch.

    Attributes
    ----------
    t_s : ndarray, shape (n_times,)
    information : ndarray, shape (n_times, n_sats, d, d)
        ``J_k`` [1/m^2, s^2/m^2 ...] including the measurements of epoch k; ``d = 6`` for the
        orbit states ``[r, v]``, 8 with clock states
        (:func:`~dyncrb.bounds.clock_crb.per_satellite_pcrb_with_clock`).
    cov : ndarray, shape (n_times, n_sats, d, d)
        ``J_k^{-1}``; ``inf`` where singular (:data:`~dyncrb.bounds.pcrb.SINGULAR_RCOND`).
    singular : ndarray of bool, shape (n_times, n_sats)
    """

    t_s: FloatArray
    information: FloatArray
    cov: FloatArray
    singular: BoolArray

    def position_rcrb_m(self) -> FloatArray:
        """``sqrt(tr P_pos)`` [m], shape (n_times, n_sats)."""
        return np.sqrt(np.trace(self.cov[..., :3, :3], axis1=-2, axis2=-1))


def position_information(fim_pos: FloatArray) -> FloatArray:
    """Embed 3 x 3 position FIMs into 6 x 6 state information (velocity unobserved)."""
    J = np.zeros((*fim_pos.shape[:-2], 6, 6))
    J[..., :3, :3] = fim_pos
    return J


def per_satellite_pcrb(
    t_s: FloatArray,
    Phi: FloatArray,
    fim_pos: FloatArray,
    *,
    G: FloatArray | None = None,
    J0: FloatArray | None = None,
) -> PerSatelliteBound:
    """PCRB of every satellite with its neighbours' positions known.

    Parameters
    ----------
    t_s : ndarray, shape (n_times,)
    Phi : ndarray, shape (n_times - 1, n_sats, 6, 6)
        STMs from epoch k to k + 1.
    fim_pos : ndarray, shape (n_times, n_sats, 3, 3)
        The paper's per-satellite position FIM at every epoch
        (:func:`dyncrb.bounds.fim.per_satellite_fim`).
    G : ndarray, shape (6, r), optional
        Process-noise factor ``Q = G G^T`` per step (e.g.
        :func:`dyncrb.bounds.pcrb.white_acceleration_factor`); ``None`` for Q = 0.
    J0 : ndarray, shape (n_sats, 6, 6) or (6, 6), optional
        Prior information (default flat: zeros).
    """
    n_sats = fim_pos.shape[1]
    J0 = np.zeros((n_sats, 6, 6)) if J0 is None else np.broadcast_to(J0, (n_sats, 6, 6))
    J = pcrb_information(J0, Phi, position_information(fim_pos), G)
    cov, singular = covariance_bound(J)
    return PerSatelliteBound(t_s=np.asarray(t_s, dtype=float), information=J, cov=cov,
                             singular=singular)


def per_satellite_position_rcrb(
    t_s: FloatArray,
    Phi: FloatArray,
    fim_pos: FloatArray,
    *,
    G: FloatArray | None = None,
    J0: FloatArray | None = None,
) -> FloatArray:
    """``sqrt(tr P_pos)`` [m] of :func:`per_satellite_pcrb`, epoch by epoch, in O(n_sats) memory.

    The same recursion and inversion as :func:`per_satellite_pcrb` (results bit-identical
    to its ``position_rcrb_m()``), but the information and covariance of every epoch are not
    kept: for 9341 satellites over one orbit that is 3 GB less per call.  Several cases that
    share the dynamics (anchored and anchorless, say) can go in one call along batch axes.

    Parameters
    ----------
    t_s : ndarray, shape (n_times,)
    Phi : ndarray, shape (n_times - 1, n_sats, 6, 6)
        STMs from epoch k to k + 1.
    fim_pos : ndarray, shape (n_times, ..., n_sats, 3, 3)
        Position FIMs [1/m^2]; the axes between epochs and satellites are batch axes.
    G, J0 :
        As :func:`per_satellite_pcrb` (``J0`` broadcast against ``(..., n_sats, 6, 6)``).

    Returns
    -------
    ndarray, shape (n_times, ..., n_sats)
        ``inf`` where the information is singular.
    """
    fim = np.asarray(fim_pos, dtype=float)
    n_t = fim.shape[0]
    if Phi.shape[0] != n_t - 1 or np.asarray(t_s).shape[0] != n_t:
        from dyncrb._validation import ParameterError

        raise ParameterError(f"Phi has {Phi.shape[0]} steps and t_s {np.asarray(t_s).shape[0]} "
                             f"epochs for {n_t} epochs of fim_pos; need n_times - 1 and n_times")
    batch = fim.shape[1:-2]
    J = np.zeros((*batch, 6, 6)) if J0 is None else np.broadcast_to(J0, (*batch, 6, 6))
    out = np.empty((n_t, *batch))
    for k in range(n_t):  # sequential in time; vectorised over cases and satellites
        Jm = position_information(fim[k])
        if k == 0:
            J = _sym(J + Jm)
        else:
            J = predict_information(J, Phi[k - 1], G, F_inv=np.linalg.inv(Phi[k - 1])) + Jm
        P, _ = covariance_bound(J)
        out[k] = np.sqrt(np.trace(P[..., :3, :3], axis1=-2, axis2=-1))
    return out


__all__ = ["PerSatelliteBound", "per_satellite_pcrb", "per_satellite_position_rcrb",
           "position_information"]

"""Observability and gauge analysis of accumulated anchorless information.

Ranges are invariant under rigid motions of the whole constellation.  With dynamics, a rigid
motion stays unobservable only if the flow carries it along: translations are not (gravity
fixes the Earth's centre), rotations about a symmetry axis of the gravity field are.  Hence
with two-body dynamics all three rotations are unobservable, with J2 only the rotation about the
Earth's axis, and the rotations about x and y become *weak* modes whose information grows only
through the small J2 asymmetry.

The analysis works on a dimensionless version of the information: velocities are expressed in
metres through the mean motion (``v / n``), so that position and velocity directions are
commensurable, and the eigen-spectrum is reported relative to the largest eigenvalue.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dyncrb._typing import FloatArray
from dyncrb.bounds.joint import rigid_modes
from dyncrb.constants import GM_EARTH_M3_S2


def _state_scaling(r_m: FloatArray) -> FloatArray:
    """Per-state scale t with x_scaled = x / t: 1 for positions, 1/n for velocities."""
    a = float(np.mean(np.linalg.norm(r_m, axis=-1)))
    n = np.sqrt(GM_EARTH_M3_S2 / a**3)
    t = np.ones((r_m.shape[0], 6))
    t[:, 3:] = n  # velocity [m/s] / n [1/s] -> metres
    return t.ravel()


def gauge_analysis(J: FloatArray, r_m: FloatArray, v_m_s: FloatArray, *,
                   n_modes: int = 6) -> dict[str, Any]:
    """Weakest modes of an information matrix and their overlap with rigid motions.

    Parameters
    ----------
    J : ndarray, shape (6 n, 6 n)
        Information on the states at the epoch of ``r_m, v_m_s`` (satellite-major).
    r_m, v_m_s : ndarray, shape (n, 3)
        True states at that epoch.
    n_modes : int
        How many of the weakest modes to report.

    Returns
    -------
    dict
        ``eigenvalues_rel`` (the ``n_modes`` smallest eigenvalues of the scaled information
        over its largest), ``overlap`` (dict rigid-mode name -> list over the weak modes of
        ``|<e_k, m>|``, the cosine between the weak eigenvector and the rigid mode), and
        ``subspace_overlap`` (rigid-mode name -> norm of the projection of the mode onto the
        span of the ``n_rot`` weakest eigenvectors, for n_rot = 1 and 3).
    """
    t = _state_scaling(r_m)
    # x_s = x / t  =>  J_s = diag(t) J diag(t)
    Js = J * t[:, None] * t[None, :]
    Js = 0.5 * (Js + Js.T)
    w, V = np.linalg.eigh(Js)
    rel = w / w[-1]
    modes = {}
    for name, m in rigid_modes(r_m, v_m_s).items():
        ms = m / t
        modes[name] = ms / np.linalg.norm(ms)
    overlap = {name: [float(abs(V[:, k] @ m)) for k in range(n_modes)]
               for name, m in modes.items()}
    sub = {}
    for k in (1, 3):
        B = V[:, :k]
        sub[f"weakest_{k}"] = {name: float(np.linalg.norm(B.T @ m)) for name, m in modes.items()}
    return {
        "eigenvalues_rel": rel[:n_modes].tolist(),
        "eigenvalues_rel_all": rel,
        "overlap": overlap,
        "subspace_overlap": sub,
    }


__all__ = ["gauge_analysis"]

"""The bounds a Monte Carlo run is held against, with the run's prior and process noise.

* ``per_satellite``: the per-satellite PCRB (neighbours' positions known), the bound of the
  decentralised filter with true neighbours;
* ``joint``: the joint filtering PCRB of all satellites, the bound of every causal estimator
  of the same ranges (the centralised EKF, the incremental smoother's newest state, and the
  decentralised filters with estimated neighbours);
* ``joint_smoothed``: the joint fixed-interval smoothing bound (all ranges of the span), the
  bound of the batch smoother's estimate at every epoch.

All use the run's range model, the same block-diagonal Gaussian prior ``P0`` as the
estimators, the STMs along the nominal trajectory and the same ``Q``.  Values are ``tr P_pos`` [m^2] per satellite and epoch.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dyncrb._typing import FloatArray
from dyncrb.bounds.dynamic import per_satellite_pcrb
from dyncrb.bounds.fim import per_satellite_fim
from dyncrb.bounds.joint import joint_pcrb_dense, joint_pcrb_sparse, step_transition_matrices
from dyncrb.bounds.pcrb import white_acceleration_factor
from dyncrb.bounds.smoothing import joint_smoothing_bound
from dyncrb.montecarlo.estimators import get_estimator
from dyncrb.montecarlo.problem import Problem

DENSE_LIMIT = 400  # satellites: the dense joint path is O((6n)^3) per epoch


def matching_bound(estimator: str, neighbours: str) -> str:
    """Name of the bound an estimator is held against (see the module docstring); the
    registry's :meth:`~dyncrb.montecarlo.estimators.EstimatorEntry.matching_bound`."""
    return get_estimator(estimator).matching_bound(neighbours)


def compute_bounds(pb: Problem, names: tuple[str, ...], *, progress: Any = None
                   ) -> dict[str, FloatArray]:
    """The bounds ``names`` for problem ``pb``: ``tr P_pos`` [m^2], shape (n_t, n_sats)."""
    cfg = pb.config
    sc = cfg.scenario
    nom = pb.nominal
    model = pb.model
    t = nom.t_s
    assert nom.stm is not None
    Phi = step_transition_matrices(nom.stm)
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    G = white_acceleration_factor(dt, cfg.q_m2_s3) if cfg.q_m2_s3 > 0 else None
    J0 = np.linalg.inv(pb.P0)
    n = nom.n_sats
    out: dict[str, FloatArray] = {}
    if "per_satellite" in names:
        fim = per_satellite_fim(model, nom.r_m)
        b = per_satellite_pcrb(t, Phi, fim, G=G, J0=J0)
        out["per_satellite"] = np.trace(b.cov[..., :3, :3], axis1=-2, axis2=-1)
    if "joint" in names:
        J0d = np.broadcast_to(J0, (n, 6, 6)).copy()
        if G is None and len(sc.shells) == 1:
            jb = joint_pcrb_sparse(sc.constellation, model, nom.r_m, nom.v_m_s, Phi,
                                   J0_diag=J0d, progress=progress)
        elif n <= DENSE_LIMIT:
            jb = joint_pcrb_dense(model, nom.r_m, nom.v_m_s, Phi, G_sat=G, J0_diag=J0d,
                                  progress=progress)
        else:
            jb = None
        if jb is not None:
            out["joint"] = np.trace(jb.cov[..., :3, :3], axis1=-2, axis2=-1)
    if "joint_smoothed" in names and n <= DENSE_LIMIT:
        out["joint_smoothed"] = joint_smoothing_bound(
            model, nom.r_m, Phi, G_sat=G, J0_diag=np.broadcast_to(J0, (n, 6, 6)))
    return out


__all__ = ["DENSE_LIMIT", "compute_bounds", "matching_bound"]

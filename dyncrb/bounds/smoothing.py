"""Joint fixed-interval smoothing bound (two-filter form), dense, any Q.

The batch smoother estimates every epoch's state from *all* ranges of the span, so its bound is
the smoothing CRB, not the filtering PCRB.  For the linear-Gaussian model along the nominal
trajectory (the same approximation as the PCRB) the smoothed information splits into a forward
and a backward part (Fraser & Potter 1969):

.. math::

    J_{k|N} = J^f_k + J^b_k ,\\qquad
    J^f_{k+1} = (\\Phi_k (J^f_k)^{-1} \\Phi_k^T + Q)^{-1} + J^m_{k+1},\\qquad
    J^b_k = \\Phi_k^T \\big((J^b_{k+1} + J^m_{k+1})^{-1} + Q\\big)^{-1} \\Phi_k ,

with ``J^f_0 = J_0 + J^m_0`` (prior and the first ranges), ``J^b_{N-1} = 0`` and ``J^m_k`` the
range information of epoch k.  Both recursions are evaluated without inverting Q or J (the
Woodbury form of :mod:`dyncrb.bounds.pcrb`).  The backward pass stores its matrices only at
``~sqrt(n_t)`` checkpoints and recomputes each segment during the forward pass, so memory is
``O(sqrt(n_t) (6n)^2)`` instead of ``O(n_t (6n)^2)``.

At the last epoch the smoothing bound equals the filtering PCRB; before it, it is lower.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from dyncrb._typing import BoolArray, FloatArray, IntArray
from dyncrb.bounds.joint import (
    _predict_dense_blockdiag,
    joint_information_dense,
    measurement_blocks,
    position_information_dense,
)
from dyncrb.bounds.pcrb import covariance_bound


def _congruence_blockdiag(M: FloatArray, Phi: FloatArray) -> FloatArray:
    """``Phi^T M Phi`` for block-diagonal ``Phi`` (n, 6, 6) and dense ``M`` (6n, 6n)."""
    n = Phi.shape[0]
    out = np.einsum("ica,icjd,jdb->iajb", Phi, M.reshape(n, 6, n, 6), Phi, optimize=True)
    out = out.reshape(6 * n, 6 * n)
    return 0.5 * (out + out.T)


def _backward(J_next: FloatArray, Phi: FloatArray, G_sat: FloatArray | None) -> FloatArray:
    """Information on x_k from information ``J_next`` on x_{k+1} through one step."""
    n = Phi.shape[0]
    if G_sat is not None:
        eye = np.broadcast_to(np.eye(6), (n, 6, 6))
        J_next = _predict_dense_blockdiag(J_next, eye, G_sat)  # (J^-1 + Q)^-1
    return _congruence_blockdiag(J_next, Phi)


def _deterministic_pass(n_t: int, n: int, Phi: FloatArray, Jm: Callable[[int], FloatArray],
                        J0: FloatArray, on_epoch: Callable[[int, FloatArray, FloatArray], None]
                        ) -> None:
    """Q = 0: every state is a function of x_0, so ``J_{k|N} = C_k^-T J_{0|N} C_k^-1`` with
    the cumulative STM ``C_k`` and ``J_{0|N} = J_0 + sum_k C_k^T J^m_k C_k``."""
    cum = np.empty((n_t, n, 6, 6))
    cum[0] = np.eye(6)
    for k in range(1, n_t):
        cum[k] = Phi[k - 1] @ cum[k - 1]
    J = J0.copy()
    for k in range(n_t):
        J += _congruence_blockdiag(Jm(k), cum[k])
    P0, sing = covariance_bound(J)
    if sing:
        return
    inv = np.linalg.inv(cum)
    for k in range(n_t):
        Ck_t = np.swapaxes(cum[k], -1, -2)
        on_epoch(k, _congruence_blockdiag(J, inv[k]), _congruence_blockdiag(P0, Ck_t))


def joint_smoothing_bound(
    t_s: FloatArray,
    r_m: FloatArray,
    Phi: FloatArray,
    links: IntArray,
    link_active: BoolArray,
    gamma_per_m2: float,
    *,
    G_sat: FloatArray | None = None,
    gs_visible: tuple[IntArray, IntArray, IntArray] | None = None,
    r_gs_m: FloatArray | None = None,
    gamma_gs_per_m2: float | None = None,
    J0_diag: FloatArray | None = None,
) -> FloatArray:
    """``tr P_pos`` [m^2] of the joint smoothing bound, shape (n_t, n_sats).

    Parameters as :func:`dyncrb.bounds.joint.joint_pcrb_dense`; ``inf`` where the smoothed
    information is singular.
    """
    n_t, n = r_m.shape[:2]
    out = np.full((n_t, n), np.inf)
    idx = np.arange(n)

    def record(k: int, _J: FloatArray, P: FloatArray) -> None:
        out[k] = np.trace(P.reshape(n, 6, n, 6)[idx, :3, idx, :3], axis1=-2, axis2=-1)

    smoothed_information_pass(r_m, Phi, links, link_active, gamma_per_m2, record, G_sat=G_sat,
                              gs_visible=gs_visible, r_gs_m=r_gs_m,
                              gamma_gs_per_m2=gamma_gs_per_m2, J0_diag=J0_diag)
    return out


def smoothed_information_pass(
    r_m: FloatArray,
    Phi: FloatArray,
    links: IntArray,
    link_active: BoolArray,
    gamma_per_m2: float,
    on_epoch: Callable[[int, FloatArray, FloatArray], None],
    *,
    G_sat: FloatArray | None = None,
    gs_visible: tuple[IntArray, IntArray, IntArray] | None = None,
    r_gs_m: FloatArray | None = None,
    gamma_gs_per_m2: float | None = None,
    J0_diag: FloatArray | None = None,
) -> None:
    """Call ``on_epoch(k, J_s, P_s)`` with the smoothed information ``J_{k|N}`` (6n x 6n) and
    its inverse at every epoch where it is not singular (Jacobians at ``r_m`` and ``Phi``)."""
    n_t, n = r_m.shape[:2]
    D, L = measurement_blocks(r_m, links, link_active, gamma_per_m2, gs_visible, r_gs_m,
                              gamma_gs_per_m2)

    def Jm(k: int) -> FloatArray:
        return position_information_dense(D[k], L[k], links)

    D0 = np.zeros((n, 6, 6)) if J0_diag is None else np.asarray(J0_diag, dtype=float)
    if G_sat is None:
        _deterministic_pass(n_t, n, Phi, Jm, joint_information_dense(
            D0, np.zeros((links.shape[0], 6, 6)), links), on_epoch)
        return
    # backward pass, keeping checkpoints every `seg` epochs
    seg = max(1, math.isqrt(n_t))
    checkpoints: dict[int, FloatArray] = {}
    Jb = np.zeros((6 * n, 6 * n))
    for k in range(n_t - 1, -1, -1):
        if k % seg == 0:
            checkpoints[k] = Jb
        if k:
            Jb = _backward(Jb + Jm(k), Phi[k - 1], G_sat)
    Jf = joint_information_dense(D0, np.zeros((links.shape[0], 6, 6)), links)
    for start in range(0, n_t, seg):
        stop = min(start + seg, n_t)
        # recompute the backward information of this segment from the next checkpoint
        if stop == n_t:
            seg_b = {n_t - 1: np.zeros((6 * n, 6 * n))}
            top = n_t - 1
        else:
            seg_b = {stop: checkpoints[stop]}
            top = stop
        for k in range(top - 1, start - 1, -1):
            seg_b[k] = _backward(seg_b[k + 1] + Jm(k + 1), Phi[k], G_sat)
        for k in range(start, stop):
            if k:
                Jf = _predict_dense_blockdiag(Jf, Phi[k - 1], G_sat)
            Jf = Jf + Jm(k)
            Js = Jf + seg_b[k]
            P, sing = covariance_bound(Js)
            if not sing:
                on_epoch(k, Js, P)


__all__ = ["joint_smoothing_bound", "smoothed_information_pass"]

"""Joint posterior CRB of a whole constellation: every satellite's 6-state unknown at once.

A range couples both ends of its link, stations anchor the satellites they see.  With
deterministic dynamics (Q = 0) the transition matrix of the constellation is block diagonal (one
6 x 6 STM per satellite), so the information

.. math::

    J_{k+1} = \\Phi_k^{-T} J_k \\Phi_k^{-1} + \\sum_{\\rm ranges} H^T R^{-1} H

keeps the sparsity of the link graph: 6 x 6 blocks on the diagonal and on every linked pair.
For a +grid Walker shell, ordered plane by plane, that is block tridiagonal in the planes with a
corner block from the seam, and :class:`~dyncrb.bounds.banded.CyclicBlockTridiagonal` gives the
diagonal blocks of ``J^{-1}`` -- the per-satellite bounds -- in ``O(P (6 S)^3)`` per epoch
instead of a dense ``(6 n)^3`` inverse.

Gauge.  Without stations, rigid rotations of the whole constellation about the symmetry axes of
the dynamics (the z-axis with J2; all three axes for two-body motion) change no range and are
carried along by the flow, so they lie exactly in the null space of ``J``.  The *absolute* bound
is then infinite.  dyncrb reports the bound on the error component orthogonal to those modes
(the constrained CRB, ``J^+``, in the spirit of the anchorless CRB of Rajan et al.): with the
gauge pinned by fixing ``r`` coordinates (a generalised inverse ``G``), ``J^+ = \\Pi G \\Pi``
with ``\\Pi = I - U U^T`` the projector away from the orthonormal gauge modes ``U``.

For Q > 0 the information fills in; :func:`joint_pcrb_dense` is the exact dense path (covariance
form, ``O((6n)^2 m)`` per epoch), for sub-constellations or coarse epochs.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.linalg import blas, cholesky, qr, solve_triangular

from dyncrb._digest import array_digest
from dyncrb._typing import BoolArray, FloatArray, IntArray
from dyncrb._validation import ParameterError, check_int, check_range
from dyncrb.bounds.banded import CyclicBlockTridiagonal, NotPositiveDefiniteError
from dyncrb.bounds.dense_kernels import (
    add_diagonal_blocks,
    congruence_blockdiag,
    project_out,
    range_update,
    symmetrise_from_upper,
)
from dyncrb.bounds.pcrb import (
    SINGULAR_RCOND,
    covariance_bound_conditioned,
    gauge_weights,
    singular_by_rule,
)
from dyncrb.constellation.walker import Constellation
from dyncrb.measurement.model import RangeModel

GAUGES = ("none", "rotation_z", "rotations")


def _check_states(model: RangeModel, r_m: FloatArray, v_m_s: FloatArray, Phi: FloatArray
                  ) -> None:
    n_t, n = model.n_times, model.n_sats
    for name, a, shape in (("r_m", r_m, (n_t, n, 3)), ("v_m_s", v_m_s, (n_t, n, 3)),
                           ("Phi", Phi, (n_t - 1, n, 6, 6))):
        if np.shape(a) != shape:
            raise ParameterError(f"{name} has shape {np.shape(a)}; expected {shape} for the "
                                 f"model's {n_t} epochs and {n} satellites")


def gauge_modes(r_m: FloatArray, v_m_s: FloatArray, gauge: str) -> FloatArray:
    """Orthonormal gauge (rigid-rotation) modes of a constellation state.

    Parameters
    ----------
    r_m, v_m_s : ndarray, shape (n_sats, 3)
    gauge : {"none", "rotation_z", "rotations"}

    Returns
    -------
    ndarray, shape (6 n_sats, r)
        Columns ``[w x r_i, w x v_i]_i`` for the rotation axes ``w``, orthonormalised
        (satellite-major state order ``r_0, v_0, r_1, ...``).
    """
    if gauge not in GAUGES:
        raise ParameterError(f"gauge = {gauge!r} is not one of {', '.join(GAUGES)}")
    axes = {"none": [], "rotation_z": [np.array([0.0, 0.0, 1.0])], "rotations": list(np.eye(3))}
    cols = [np.concatenate([np.cross(w, r_m), np.cross(w, v_m_s)], axis=1).ravel()
            for w in axes[gauge]]
    if not cols:
        return np.zeros((6 * r_m.shape[0], 0))
    Q, _ = np.linalg.qr(np.stack(cols, axis=1))
    return Q


def rigid_modes(r_m: FloatArray, v_m_s: FloatArray) -> dict[str, FloatArray]:
    """Unit vectors of the six rigid motions (translations and rotations), shape (6 n,) each."""
    out = {}
    for k, name in enumerate("xyz"):
        e = np.eye(3)[k]
        t = np.concatenate([np.broadcast_to(e, r_m.shape), np.zeros_like(v_m_s)], 1).ravel()
        out[f"translation_{name}"] = t / np.linalg.norm(t)
        rot = np.concatenate([np.cross(e, r_m), np.cross(e, v_m_s)], axis=1).ravel()
        out[f"rotation_{name}"] = rot / np.linalg.norm(rot)
    return out


@dataclass(frozen=True, slots=True)
class JointBound:
    """Joint PCRB of every satellite at every epoch.

    Attributes
    ----------
    t_s : ndarray, shape (n_times,)
    cov : ndarray, shape (n_times, n_sats, 6, 6)
        Diagonal 6 x 6 blocks of the bound (``J^{-1}``, or ``J^+`` under a gauge) [m, m/s];
        ``inf`` where the information is still singular.
    gauge : str
        Gauge removed (``"none"`` for the absolute bound).
    singular : ndarray of bool, shape (n_times,)
        Whether any satellite's bound is singular at that epoch.
    final_information : ndarray, shape (6 n, 6 n), optional
        The information at the last epoch (dense), when requested.
    singular_sat : ndarray of bool, shape (n_times, n_sats), optional
        Per satellite (its connected component singular); set by
        :func:`~dyncrb.bounds.graph.joint_pcrb_graph`, ``None`` from the single-shell paths
        (there every satellite shares ``singular``).
    gauge_applied : ndarray of bool, shape (n_times, n_sats), optional
        Where the bound is relative (the satellite's component has no anchor and the gauge
        was removed from it); set by :func:`~dyncrb.bounds.graph.joint_pcrb_graph`.
    info : dict
        How it was computed (:func:`joint_pcrb_dense`: method, the epoch from which the
        covariance form ran, seconds per epoch); empty from the other paths.
    """

    t_s: FloatArray
    cov: FloatArray
    gauge: str
    singular: BoolArray
    final_information: FloatArray | None = None
    singular_sat: BoolArray | None = None
    gauge_applied: BoolArray | None = None
    info: dict[str, Any] = field(default_factory=dict)

    def position_rcrb_m(self) -> FloatArray:
        """``sqrt(tr P_pos)`` [m] per satellite and epoch, shape (n_times, n_sats)."""
        return np.sqrt(np.trace(self.cov[..., :3, :3], axis1=-2, axis2=-1))


class _PlaneLayout:
    """Where each satellite, in-plane link and cross-plane link sits in the plane blocks."""

    def __init__(self, constellation: Constellation, links: IntArray) -> None:
        if len(constellation.shells) != 1:
            raise ParameterError("the sparse joint PCRB needs a single Walker shell; use "
                                 "joint_pcrb_dense for several shells")
        sh = constellation.shells[0]
        P, S = sh.n_planes, sh.sats_per_plane
        if P < 3:
            raise ParameterError(f"n_planes = {P}: the plane-banded joint PCRB needs >= 3 "
                                 "planes; use joint_pcrb_dense")
        self.P, self.S, self.b = P, S, 6 * S
        pl = links // S
        i, j = links[:, 0], links[:, 1]
        same = pl[:, 0] == pl[:, 1]
        fwd = pl[:, 1] == pl[:, 0] + 1
        seam = (pl[:, 0] == 0) & (pl[:, 1] == P - 1)
        if not np.all(same | fwd | seam):
            raise ParameterError("links join non-adjacent planes; use joint_pcrb_dense")
        self.kind = np.where(same, 0, np.where(fwd, 1, 2))
        self.block = np.where(seam, 0, pl[:, 0])
        self.li = i % S
        self.lj = j % S
        self.links = links

    def assemble(self, D: FloatArray, L: FloatArray) -> tuple[FloatArray, ...]:
        """Plane blocks from satellite diag blocks D (n,6,6) and link blocks L (n_links,6,6)."""
        P, S, b = self.P, self.S, self.b
        diag = np.zeros((P, S, 6, S, 6))
        idx = np.arange(S)
        diag[:, idx, :, idx, :] = D.reshape(P, S, 6, 6).transpose(1, 0, 2, 3)
        upper = np.zeros((P - 1, S, 6, S, 6))
        corner = np.zeros((S, 6, S, 6))
        k0, k1, k2 = (self.kind == c for c in range(3))
        np.add.at(diag, (self.block[k0], self.li[k0], slice(None), self.lj[k0]), L[k0])
        np.add.at(diag, (self.block[k0], self.lj[k0], slice(None), self.li[k0]),
                  np.swapaxes(L[k0], -1, -2))
        np.add.at(upper, (self.block[k1], self.li[k1], slice(None), self.lj[k1]), L[k1])
        # seam link (i in plane 0, j in plane P-1): corner = A[plane 0, plane P-1]
        np.add.at(corner, (self.li[k2], slice(None), self.lj[k2]), L[k2])
        return (diag.reshape(P, b, b), upper.reshape(P - 1, b, b), corner.reshape(b, b))


def _pinned_coordinates(U: FloatArray) -> IntArray:
    """Coordinates whose pinning removes the gauge: QR with column pivoting of U^T."""
    if U.shape[1] == 0:
        return np.zeros(0, dtype=np.int64)
    _, _, piv = qr(U.T, pivoting=True, mode="economic")
    return np.sort(piv[: U.shape[1]])


def _invert_blocks(layout: _PlaneLayout, diag: FloatArray, upper: FloatArray,
                   corner: FloatArray, U: FloatArray, sc: FloatArray, J_diag: FloatArray
                   ) -> FloatArray | None:
    """Diagonal 6x6 blocks of J^{-1} (no gauge) or of J^+ (gauge modes U), shape (n, 6, 6);
    ``None`` when singular (:func:`_pinned_inverse_blocks`).

    ``diag``, ``upper``, ``corner`` are the plane blocks of the unit-diagonal ``S J S``
    (``sc``, shape (6 n,), the diagonal of ``S``): the factorisation of the scaled matrix keeps
    the digits that the units of positions and velocities would cost."""
    P, S, b = layout.P, layout.S, layout.b
    n = P * S
    pins = _pinned_coordinates(U / sc[:, None])  # a null vector of S J S is S^-1 U
    if pins.size:
        diag, upper, corner = diag.copy(), upper.copy(), corner.copy()
        for k in pins:
            blk, loc = divmod(int(k), b)
            diag[blk, loc, :] = 0.0
            diag[blk, :, loc] = 0.0
            diag[blk, loc, loc] = 1.0
            if blk < P - 1:
                upper[blk, loc, :] = 0.0
            if blk > 0:
                upper[blk - 1, :, loc] = 0.0
            if blk == 0:
                corner[loc, :] = 0.0
            if blk == P - 1:
                corner[:, loc] = 0.0
    fact = CyclicBlockTridiagonal(diag, upper, corner)
    Gd = fact.inverse_diagonal_blocks()  # (P, b, b), scaled
    idx = np.arange(S)
    G = Gd.reshape(P, S, 6, S, 6)[:, idx, :, idx, :].transpose(1, 0, 2, 3).reshape(n, 6, 6)
    return _pinned_inverse_blocks(G, fact.solve, sc, pins, U, J_diag)


def _pinned_inverse_blocks(G: FloatArray, solve: Any, sc: FloatArray, pins: IntArray,
                           U: FloatArray, J_diag: FloatArray, rcond: float = SINGULAR_RCOND
                           ) -> FloatArray | None:
    """Diagonal 6x6 blocks of ``J^{-1}`` (no modes) or ``J^+`` (gauge modes ``U``) from a
    factorisation of the unit-diagonal ``S J S`` with the coordinates ``pins`` pinned
    (:func:`_pinned_coordinates`); ``None`` where the singularity rule
    (:func:`~dyncrb.bounds.pcrb.singular_by_rule`) says singular.  Shared by the banded
    (:func:`joint_pcrb_sparse`) and the graph-ordered
    (:func:`~dyncrb.bounds.graph.joint_pcrb_graph`) paths.

    Parameters
    ----------
    G : ndarray, shape (n, 6, 6)
        Diagonal blocks of the pinned scaled matrix's inverse (overwritten).
    solve : callable
        ``y -> (pinned S J S)^{-1} y`` for ``y`` of shape (6 n,) or (6 n, r).
    sc : ndarray, shape (6 n,)
        The diagonal of ``S``.
    pins : ndarray of int
        Pinned coordinates (empty without modes).
    U : ndarray, shape (6 n, r)
        Orthonormal gauge modes (r may be 0).
    J_diag : ndarray, shape (6 n,)
        Diagonal of ``J``.
    rcond : float
        The rule's threshold on the smallest scaled eigenvalue.
    """
    n = G.shape[0]
    # zero the pinned coordinates: S G S is then a generalised inverse of J
    G[pins // 6, pins % 6, :] = 0.0
    G[pins // 6, :, pins % 6] = 0.0
    s6 = sc.reshape(n, 6)
    G = s6[:, :, None] * G * s6[:, None, :]

    def apply_pinv(y: FloatArray) -> FloatArray:
        if not pins.size:
            return sc * solve(sc * y)
        y = sc * (y - U @ (U.T @ y))
        y[pins] = 0.0
        g = solve(y)
        g[pins] = 0.0
        g = sc * g
        return g - U @ (U.T @ g)

    if pins.size:
        # J^+ = Pi G Pi with G = S G_s S a generalised inverse of J
        GU = solve(U * sc[:, None])
        GU[pins] = 0.0
        GU = GU * sc[:, None]
        UtGU = U.T @ GU
        Ub = U.reshape(n, 6, -1)
        GUb = GU.reshape(n, 6, -1)
        corr = (-Ub @ np.swapaxes(GUb, -1, -2) - GUb @ np.swapaxes(Ub, -1, -2)
                + Ub @ UtGU @ np.swapaxes(Ub, -1, -2))
        G = G + corr
        G = 0.5 * (G + np.swapaxes(G, -1, -2))
    # the rule every path applies (pcrb.SINGULAR_RCOND)
    if singular_by_rule(np.diagonal(G, axis1=1, axis2=2).reshape(-1), J_diag, U,
                        apply_pinv, rcond=rcond)[0]:
        return None
    return G


def rayleigh_quotient_scaled(D: FloatArray, L: FloatArray, links: IntArray,
                             u: FloatArray) -> float:
    """``u^T J u / (u^T diag(J) u)`` for the block-sparse J (scale-free, 0 = unobservable).

    ``J`` is given by its blocks as in :func:`joint_information_dense` (``D`` on the diagonal,
    ``L`` at block ``(i, j)`` and ``L^T`` at ``(j, i)`` of every link) and never formed;
    ``diag(J)`` is its diagonal (that of the ``D`` blocks).  Dividing by ``u^T diag(J) u``
    makes the quotient independent of the units of the position and velocity entries; a
    direction that carries no information gives 0.

    Parameters
    ----------
    D : ndarray, shape (n_sats, 6, 6)
        Diagonal 6 x 6 blocks of the information [1/m^2, s/m^2, s^2/m^2].
    L : ndarray, shape (n_links, 6, 6)
        Off-diagonal blocks, one per link (row satellite ``links[l, 0]``, column
        ``links[l, 1]``), in the units of ``D``.
    links : ndarray of int, shape (n_links, 2)
        The links ``(i, j)``.
    u : ndarray, shape (6 n_sats,)
        The direction, satellite-major ``[r_0, v_0, r_1, ...]`` (e.g. a column of
        :func:`gauge_modes`).

    Returns
    -------
    float
        The quotient [1]; 0.0 where ``u^T diag(J) u <= 0``.
    """
    ub = u.reshape(-1, 6)
    quad = np.einsum("ni,nij,nj->", ub, D, ub) + 2.0 * np.einsum(
        "li,lij,lj->", ub[links[:, 0]], L, ub[links[:, 1]])
    dg = np.einsum("ni,nii,ni->", ub, D, ub)
    return float(quad / dg) if dg > 0 else 0.0


def _has_null_rigid_mode(D: FloatArray, L: FloatArray, links: IntArray, r: FloatArray,
                         v: FloatArray, U: FloatArray, *, tol: float = 1e-12) -> bool:
    """Whether a rigid rotation outside the gauge ``U`` carries (numerically) no information."""
    for name, u in rigid_modes(r, v).items():
        if not name.startswith("rotation"):
            continue
        if U.shape[1]:
            u = u - U @ (U.T @ u)
            nu = np.linalg.norm(u)
            if nu < 1e-6:
                continue  # this rotation is part of the removed gauge
            u = u / nu
        if abs(rayleigh_quotient_scaled(D, L, links, u)) < tol:
            return True
    return False


def step_transition_matrices(stm: FloatArray) -> FloatArray:
    """STMs from epoch k to k + 1 from cumulative ones ``Phi(t_k, t_0)``.

    ``Phi_k = Phi(t_{k+1}, t_0) Phi(t_k, t_0)^{-1}``; shape (n_t, n, 6, 6) -> (n_t - 1, n, 6, 6).
    """
    A = stm[:-1]
    B = stm[1:]
    # Phi_k^T = A^-T B^T
    return np.swapaxes(np.linalg.solve(np.swapaxes(A, -1, -2), np.swapaxes(B, -1, -2)), -1, -2)


def joint_pcrb_sparse(
    constellation: Constellation,
    model: RangeModel,
    r_m: FloatArray,
    v_m_s: FloatArray,
    Phi: FloatArray,
    *,
    J0_diag: FloatArray | None = None,
    gauge: str = "none",
    progress: Any = None,
    keep_final_information: bool = False,
) -> JointBound:
    """Exact joint PCRB with deterministic dynamics (Q = 0) over all epochs, plane-banded.

    Parameters
    ----------
    constellation : Constellation
        A single Walker shell with links between adjacent planes only (+grid).
    model : RangeModel
        The ranges taken at the model's epochs ``model.t_s`` (``model.without_stations()`` for
        the anchorless case) and their noise.
    r_m, v_m_s : ndarray, shape (n_t, n, 3)
        True states [m, m/s] at the model's epochs.
    Phi : ndarray, shape (n_t - 1, n, 6, 6)
        Per-satellite STMs from epoch k to k + 1 (:func:`step_transition_matrices`).
    J0_diag : ndarray, shape (n, 6, 6), optional
        Block-diagonal prior information at t_0 (independent satellites); default flat (0).
    gauge : {"none", "rotation_z", "rotations"}
        Rigid rotations to remove (anchorless: "rotation_z" with J2, "rotations" without).
    progress : callable, optional
        Called as ``progress(k, n_t)`` after each epoch.
    keep_final_information : bool
        Also return the last epoch's information as a dense matrix (for gauge analysis).

    Returns
    -------
    JointBound
    """
    from threadpoolctl import threadpool_limits

    _check_states(model, r_m, v_m_s, Phi)
    layout = _PlaneLayout(constellation, model.links)
    with threadpool_limits(limits=1, user_api="blas"):
        # many small (6S x 6S) BLAS calls: a multi-threaded BLAS spends more time waking its
        # threads than computing (measured 15x slower on 2 cores)
        return _joint_pcrb_sparse(layout, model, r_m, v_m_s, Phi, J0_diag, gauge, progress,
                                  keep_final_information)


def _joint_pcrb_sparse(layout: _PlaneLayout, model: RangeModel, r_m: FloatArray,
                       v_m_s: FloatArray, Phi: FloatArray, J0_diag: FloatArray | None,
                       gauge: str, progress: Any, keep_final_information: bool) -> JointBound:
    n_t, n = r_m.shape[:2]
    t_s, links = model.t_s, model.links
    D_meas, L_meas = model.information_blocks(r_m)
    D = np.zeros((n, 6, 6)) if J0_diag is None else np.array(J0_diag, dtype=float)
    L = np.zeros((links.shape[0], 6, 6))
    cov = np.full((n_t, n, 6, 6), np.inf)
    singular = np.zeros(n_t, dtype=bool)
    for k in range(n_t):
        if k:
            Pi = np.linalg.inv(Phi[k - 1])  # (n, 6, 6)
            PiT = np.swapaxes(Pi, -1, -2)
            D = PiT @ D @ Pi
            L = PiT[links[:, 0]] @ L @ Pi[links[:, 1]]
        D[:, :3, :3] += D_meas[k]
        L[:, :3, :3] += L_meas[k]
        D = 0.5 * (D + np.swapaxes(D, -1, -2))
        U = gauge_modes(r_m[k], v_m_s[k], gauge)
        for c in range(U.shape[1]):
            q = rayleigh_quotient_scaled(D, L, links, U[:, c])
            if q > 1e-9:
                raise ParameterError(
                    f"gauge = {gauge!r}: mode {c} carries information (scaled Rayleigh quotient "
                    f"{q:.2g} at t = {t_s[k]:g} s), so it is not a gauge of this problem; the "
                    "sparse path removes exactly unobservable modes only (use "
                    "joint_pcrb_dense for a constrained bound on weak modes)")
        if _has_null_rigid_mode(D, L, links, r_m[k], v_m_s[k], U):
            singular[k] = True  # an exactly unobservable rotation not removed by the gauge
        else:
            dg = np.diagonal(D, axis1=1, axis2=2)
            s6 = 1.0 / np.sqrt(np.where(dg > 0, dg, 1.0))
            Ds = s6[:, :, None] * D * s6[:, None, :]
            Ls = s6[links[:, 0], :, None] * L * s6[links[:, 1], None, :]
            try:
                G = _invert_blocks(layout, *layout.assemble(Ds, Ls), U, s6.reshape(-1),
                                   dg.reshape(-1))
            except NotPositiveDefiniteError:
                G = None
            singular[k] = G is None
            if G is not None:
                cov[k] = G
        if progress is not None:
            progress(k + 1, n_t)
    final = joint_information_dense(D, L, links) if keep_final_information else None
    return JointBound(t_s=t_s, cov=cov, gauge=gauge, singular=singular,
                      final_information=final)


def joint_information_dense(
    D: FloatArray, L: FloatArray, links: IntArray
) -> FloatArray:
    """Dense 6n x 6n information from satellite blocks D (n,6,6) and link blocks L.

    Block ``(i, i)`` is ``D[i]``; a link ``(i, j) = links[l]`` puts ``L[l]`` at block
    ``(i, j)`` and ``L[l]^T`` at block ``(j, i)``.

    Parameters
    ----------
    D : ndarray, shape (n_sats, 6, 6)
        Diagonal 6 x 6 blocks, one per satellite (information [1/m^2, s/m^2, s^2/m^2]).
    L : ndarray, shape (n_links, 6, 6)
        Off-diagonal blocks, one per link (row satellite ``links[l, 0]``, column
        ``links[l, 1]``), in the units of ``D``.
    links : ndarray of int, shape (n_links, 2)
        The links ``(i, j)``, ``i != j``, each pair at most once (a repeated pair is added
        once).

    Returns
    -------
    ndarray, shape (6 n_sats, 6 n_sats)
        The information, satellite-major ``[r_0, v_0, r_1, ...]``, in the units of ``D``.
    """
    n = D.shape[0]
    J = np.zeros((n, 6, n, 6))
    idx = np.arange(n)
    J[idx, :, idx, :] = D
    J[links[:, 0], :, links[:, 1], :] += L
    J[links[:, 1], :, links[:, 0], :] += np.swapaxes(L, -1, -2)
    return J.reshape(6 * n, 6 * n)


def position_information_dense(D: FloatArray, L: FloatArray, links: IntArray) -> FloatArray:
    """Dense 6n x 6n information of one epoch's ranges from its position blocks.

    The position blocks ``D`` (n, 3, 3) and ``L`` (n_links, 3, 3) are those of
    :meth:`~dyncrb.measurement.model.RangeModel.information_blocks` at that epoch; they fill
    the position rows and columns of every 6 x 6 block of :func:`joint_information_dense`,
    and the velocity entries are zero (the ranges do not see the velocities).

    Parameters
    ----------
    D : ndarray, shape (n_sats, 3, 3)
        Diagonal position blocks [1/m^2] (links and visible stations).
    L : ndarray, shape (n_links, 3, 3)
        Off-diagonal position blocks ``-gamma u u^T`` of every link [1/m^2] (zero where the
        link is inactive), row satellite ``links[l, 0]``, column ``links[l, 1]``.
    links : ndarray of int, shape (n_links, 2)
        The model's candidate links ``(i, j)``.

    Returns
    -------
    ndarray, shape (6 n_sats, 6 n_sats)
        Range information [1/m^2] in the position entries, zero elsewhere; satellite-major
        ``[r_0, v_0, r_1, ...]``.
    """
    Dm = np.zeros((D.shape[0], 6, 6))
    Dm[:, :3, :3] = D
    Lm = np.zeros((links.shape[0], 6, 6))
    Lm[:, :3, :3] = L
    return joint_information_dense(Dm, Lm, links)


DENSE_METHODS = ("covariance", "information")
SWITCH_RCOND = 1e-6
SWITCH_RCOND_PROJECTED = 1e-12


def joint_pcrb_dense(
    model: RangeModel,
    r_m: FloatArray,
    v_m_s: FloatArray,
    Phi: FloatArray,
    *,
    G_sat: FloatArray | None = None,
    J0_diag: FloatArray | None = None,
    gauge: str = "none",
    progress: Any = None,
    method: str = "covariance",
    keep_final_information: bool = True,
    switch_rcond: float | None = None,
    checkpoint: str | Path | None = None,
    checkpoint_every: int = 20,
    checkpoint_interval_s: float = 600.0,
) -> JointBound:
    """Exact joint PCRB with dense matrices, any Q: the full-constellation path with process
    noise.

    The recursion is Tichavský et al. (1998) for linear(ised) Gaussian dynamics and ranges,
    ``J_{k+1} = (Phi_k J_k^{-1} Phi_k^T + Q)^{-1} + H_{k+1}^T R^{-1} H_{k+1}``, evaluated in
    two forms:

    ``method="covariance"`` (default)
        Information form while the information is singular (a flat prior's first epochs:
        the Woodbury prediction below, and the singularity test and inverse of
        :func:`~dyncrb.bounds.pcrb.covariance_bound`, as the ``"information"`` path), then,
        from the first epoch at which the bound is finite, covariance form: the prediction
        ``Phi P Phi^T + Q`` is block-diagonal work, ``O(n^2)``, and the update of an epoch's
        ``m`` ranges is ``P - P H^T (H P H^T + R)^{-1} H P`` (``P H^T`` gathered from the two
        3-blocks of every range row, a Cholesky of ``m x m``, one triangular solve and one
        ``syrk``: ``O(n m^2 + n^2 m)``), all in place (:mod:`dyncrb.bounds.dense_kernels`).
        Under a gauge whose modes ``U`` are exactly unobservable (the rotation about z
        without stations: every range and the J2 flow are invariant under it) the
        covariance form carries the projected covariance ``Pi P Pi`` (``Pi = I - U U^T`` at
        each epoch), which is ``J^+``, the same constrained bound; if the modes are not null
        in the information at the switch (stations, or x/y rotations with J2) the bound
        stays in information form (``(Pi J Pi)^+`` is then not the projected covariance).
    ``method="information"``
        The reference path: information form at every epoch (Woodbury prediction over the
        noise factor, in place; one Cholesky inverse per epoch with the singularity rule;
        for a gauge the projections ``Pi J Pi`` and ``Pi P Pi`` as rank-2r updates).

    ``G_sat`` (6 x r, the same for every satellite and step, e.g.
    :func:`~dyncrb.bounds.pcrb.white_acceleration_factor`) gives the process noise
    ``Q = blockdiag(G G^T)``; ``None`` means Q = 0.  Other parameters as
    :func:`joint_pcrb_sparse`.  With a gauge the result is the constrained CRB for errors
    orthogonal to the gauge modes ``U``, ``(Pi J Pi)^+`` (``= J^+`` when ``U`` is exactly
    unobservable); unlike the sparse path this also accepts weak, not exactly null, modes
    (e.g. ``"rotations"`` with J2: the bound on the constellation's shape).

    Parameters
    ----------
    method : {"covariance", "information"}
        As above.
    switch_rcond : float, optional
        The covariance form takes over at the first epoch at which the reciprocal condition
        number of the (unit-diagonal scaled) information is at least this.  The covariance
        form keeps the error of the inverse it starts from (with Q = 0 nothing forgets it),
        about the rounding over this number.  Default :data:`SWITCH_RCOND` (1e-6: about
        1e-10), where the information becomes well conditioned (stations); for exactly null
        gauge modes :data:`SWITCH_RCOND_PROJECTED` (1e-12): the anchorless information stays
        ill conditioned (weak x/y rotations with J2, reciprocal condition 1e-12 ... 5e-10 over
        the first 25 minutes of Walker 12 x 10), so the information form itself is only
        accurate to the rounding over that, and the covariance form started there agrees
        with it as well as it agrees with itself for another ordering of the satellites
        (measured, and tested).  A checkpoint still in information form resumes with
        another threshold (:func:`_check_switch_path`).
    checkpoint : path, optional
        A file (``.npz``) to which the run writes its state every ``checkpoint_every``
        epochs and at the end (atomically: a partial file renamed over it).  A run given an
        existing checkpoint of the same inputs resumes after its last epoch (a finished one
        returns at once); one of other inputs is refused (:class:`ParameterError`).
    checkpoint_every : int
        Epochs between checkpoints (>= 1).
    checkpoint_interval_s : float
        Also write a checkpoint once this many seconds of work have passed since the last
        one (> 0; the information-form epochs of a full constellation take minutes each).
    keep_final_information : bool
        Return the last epoch's information in :attr:`JointBound.final_information` (in
        covariance form one more inverse at the end: ``P^{-1}``, or ``(P + U U^T)^{-1} -
        U U^T`` under a gauge).

    Returns
    -------
    JointBound
        With ``info``: ``{"method", "covariance_from_epoch", "s_per_epoch",
        "rcond_per_epoch"}`` (the epoch at which the covariance form took over, ``None`` if
        never; seconds per epoch; the reciprocal condition number of the scaled information
        at the information-form epochs, ``None`` at the others).

    References
    ----------
    P. Tichavský, C. H. Muravchik, A. Nehorai, "Posterior Cramér-Rao bounds for
    discrete-time nonlinear filtering", IEEE Trans. Signal Process. 46 (1998) 1386-1396.
    """
    if method not in DENSE_METHODS:
        raise ParameterError(f"method = {method!r} is not one of {', '.join(DENSE_METHODS)}")
    _check_states(model, r_m, v_m_s, Phi)
    n_t, n = r_m.shape[:2]
    links = model.links
    D_meas, L_meas = model.information_blocks(r_m)
    D0 = np.zeros((n, 6, 6)) if J0_diag is None else np.asarray(J0_diag, dtype=float)
    J: FloatArray | None = joint_information_dense(D0, np.zeros((links.shape[0], 6, 6)), links)
    cov = np.full((n_t, n, 6, 6), np.inf)
    singular = np.zeros(n_t, dtype=bool)
    idx = np.arange(n)
    Q = None if G_sat is None else G_sat @ G_sat.T
    P: FloatArray | None = None  # the covariance, once the covariance form has taken over
    U = np.zeros((6 * n, 0))
    switched: int | None = None
    projected = False  # covariance form of Pi x (gauge modes exactly null)
    seconds = np.zeros(n_t)
    rconds = np.full(n_t, np.nan)  # of the information-form epochs
    start = 0
    ck = None
    if checkpoint is not None:
        check_int("checkpoint_every", checkpoint_every, low=1)
        check_range("checkpoint_interval_s", checkpoint_interval_s, low=0.0,
                    low_inclusive=False, unit="s")
        ck = _Checkpoint(Path(checkpoint), _inputs_key(
            model, r_m, v_m_s, Phi, G_sat, D0, gauge, method))
        state = ck.load()
        if state is not None:
            _check_switch_path(Path(checkpoint), state, switch_rcond if switch_rcond is not None
                               else SWITCH_RCOND if gauge == "none" else None, method)
            start = int(state["k"]) + 1
            cov[:start] = state["cov"]
            singular[:start] = state["singular"]
            seconds[:start] = state["seconds"]
            rconds[:start] = state["rconds"]
            switched = None if int(state["switched"]) < 0 else int(state["switched"])
            projected = bool(state["projected"])
            if switched is None:
                J, P = state["matrix"], None
            else:
                J, P = None, state["matrix"]
    last_save = time.perf_counter()
    for k in range(start, n_t):
        t0 = time.perf_counter()
        U = gauge_modes(r_m[k], v_m_s[k], gauge)
        if P is None:
            assert J is not None
            if k:
                J = _predict_dense_blockdiag(J, Phi[k - 1], G_sat)
            J = J + position_information_dense(D_meas[k], L_meas[k], links)
            if U.shape[1]:
                # constrained CRB for errors orthogonal to U: (Pi J Pi)^+ = (Pi J Pi + U U^T)^-1
                # - U U^T; equal to J^+ when U spans null(J)
                # (the modes are given the weight of a unit-diagonal scaling of J, so that
                # the test of the scaled matrix's conditioning is about J off the modes)
                # Pi J Pi and Pi Pk Pi by rank-2r updates (syr2k), not dense products
                w = gauge_weights(np.diagonal(J), U)
                M = np.array(J, dtype=float, order="C", copy=True)
                project_out(M, U)
                M += (U * w) @ U.T
                Pk, sing, rc = covariance_bound_conditioned(M)
                del M
                if not sing:
                    Pk = np.ascontiguousarray(Pk)
                    project_out(Pk, U)
            else:
                Pk, sing, rc = covariance_bound_conditioned(J)
            singular[k] = bool(sing)
            rconds[k] = rc
            if not sing:
                Pb = Pk.reshape(n, 6, n, 6)
                cov[k] = Pb[idx, :, idx, :]
                null = method == "covariance" and bool(U.shape[1]) and _modes_null(J, U)
                need = (switch_rcond if switch_rcond is not None
                        else (SWITCH_RCOND_PROJECTED if null else SWITCH_RCOND))
                if method == "covariance" and k < n_t - 1 and rc >= need:
                    P, projected = _covariance_start(J, Pk, U, need, null)
                    if P is not None:
                        switched = k
                        J = None
        else:
            congruence_blockdiag(P, Phi[k - 1])
            if Q is not None:
                add_diagonal_blocks(P, Q)
            if projected:
                project_out(P, U)
            rows = model.range_rows(k, r_m[k])
            var = np.where(rows.sat_b >= 0, model.sigma_m**2, model.sigma_gs_m**2)
            range_update(P, rows.sat_a, rows.sat_b, rows.u, var)
            cov[k] = _diagonal_blocks(P, None if projected else U)
        seconds[k] = time.perf_counter() - t0
        if ck is not None and ((k + 1) % checkpoint_every == 0 or k == n_t - 1
                               or time.perf_counter() - last_save >= checkpoint_interval_s):
            last_save = time.perf_counter()
            ck.save(k=k, cov=cov[:k + 1], singular=singular[:k + 1], seconds=seconds[:k + 1],
                    rconds=rconds[:k + 1],
                    switched=-1 if switched is None else switched, projected=projected,
                    matrix=J if P is None else P)
        if progress is not None:
            progress(k + 1, n_t)
    U = gauge_modes(r_m[-1], v_m_s[-1], gauge)
    final = J
    if P is not None and keep_final_information:
        final = np.linalg.inv(P + U @ U.T) - U @ U.T if projected else np.linalg.inv(P)
        final = 0.5 * (final + final.T)
    return JointBound(t_s=model.t_s, cov=cov, gauge=gauge, singular=singular,
                      final_information=final if keep_final_information else None,
                      info={"method": method, "covariance_from_epoch": switched,
                            "s_per_epoch": seconds.tolist(),
                            "rcond_per_epoch": [None if np.isnan(x) else float(x)
                                                for x in rconds]})


def _inputs_key(model: RangeModel, r_m: FloatArray, v_m_s: FloatArray, Phi: FloatArray,
                G_sat: FloatArray | None, D0: FloatArray, gauge: str, method: str) -> str:
    """A digest of everything a dense joint bound depends on (the checkpoint's key).

    The switch threshold is not part of it: it acts only through the epoch at which the
    covariance form takes over, which the checkpoint's reciprocal conditions tell
    (:func:`_check_switch_path`).  (The ``None`` in its former place keeps the keys of
    checkpoints written before.)"""
    return array_digest(
        (r_m, v_m_s, Phi, D0, model.links, model.link_active, model.gs_t, model.gs_sat,
         model.gs_idx, model.r_gs_m, np.zeros(0) if G_sat is None else G_sat),
        (gauge, method, None, model.sigma_m, model.sigma_gs_m))


def _check_switch_path(path: Path, state: dict[str, Any], need: float | None,
                       method: str) -> None:
    """Refuse a checkpoint that switched to the covariance form at a worse conditioned epoch
    than the threshold ``need`` asks (its start would carry more rounding than asked for).

    One still in information form resumes with any threshold: it switches at the first
    epoch after the checkpoint that reaches it, so at least as well conditioned as the
    threshold asks (possibly later than a run with that threshold from the start, which
    agrees with it to about the rounding over the threshold).  ``need = None`` (the default
    threshold of a gauge, chosen per epoch from the modes): not checked."""
    switched = int(state["switched"])
    if method != "covariance" or need is None or switched < 0:
        return
    rc = float(np.asarray(state["rconds"], dtype=float)[switched])
    if rc >= need:
        return
    raise ParameterError(
        f"checkpoint {path} switched to the covariance form at epoch {switched}, at a "
        f"reciprocal condition of {rc:.3g}, below switch_rcond = {need:g}; remove it, or "
        "resume with the threshold it ran with")


class _Checkpoint:
    """State of a dense joint-bound run in one ``.npz`` file, written atomically."""

    def __init__(self, path: Path, key: str) -> None:
        self.path, self.key = path, key

    def load(self) -> dict[str, Any] | None:
        if not self.path.exists():
            return None
        try:
            with np.load(self.path, allow_pickle=False) as z:
                state = {name: z[name] for name in z.files}
        except (OSError, ValueError) as exc:
            raise ParameterError(f"checkpoint {self.path} cannot be read ({exc}); remove it "
                                 "to start again") from None
        if str(state.get("key")) != self.key:
            raise ParameterError(f"checkpoint {self.path} was written for other inputs "
                                 "(scenario, states, noise, prior, gauge or method); remove it "
                                 "or give another path")
        return state

    def save(self, **state: Any) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.name + ".partial")
        with open(tmp, "wb") as f:
            np.savez(f, key=np.array(self.key), **state)
        os.replace(tmp, self.path)


def _covariance_start(J: FloatArray, Pk: FloatArray, U: FloatArray, switch_rcond: float,
                      null: bool) -> tuple[FloatArray | None, bool]:
    """The covariance with which the covariance form takes over from the information form
    at an epoch whose bound ``Pk`` is finite and accurate, and whether it is the projected
    one.

    Without a gauge: ``J^{-1}`` (= ``Pk``).  With gauge modes ``U`` null in ``J``: the
    projected covariance ``Pi J^+ Pi`` (= ``Pk``), carried projected.  With modes that are
    not null (stations, a finite prior, weak x/y rotations): the full ``J^{-1}`` if ``J`` is
    well enough conditioned (the constrained bound is then the conditional covariance
    ``P - P U (U^T P U)^{-1} U^T P``, :func:`_diagonal_blocks`), else ``None`` (stay in
    information form).
    """
    if null:
        P = np.ascontiguousarray(Pk)
        symmetrise_from_upper(P)
        return P, True
    if U.shape[1]:
        Pf, sing, rc = covariance_bound_conditioned(J)
        if sing or rc < switch_rcond:
            return None, False
        return np.ascontiguousarray(Pf), False
    P = np.ascontiguousarray(Pk)
    symmetrise_from_upper(P)
    return P, False


def _diagonal_blocks(P: FloatArray, U: FloatArray | None) -> FloatArray:
    """The satellites' 6 x 6 diagonal blocks (n, 6, 6) of ``P``, or, with modes ``U``, of the
    conditional covariance ``P - P U (U^T P U)^{-1} U^T P`` (the bound on the error
    orthogonal to ``U``, ``(Pi J Pi)^+``, for a full-rank ``J = P^{-1}``)."""
    n = P.shape[0] // 6
    idx = np.arange(n)
    out = P.reshape(n, 6, n, 6)[idx, :, idx, :].copy()
    if U is None or U.shape[1] == 0:
        return out
    PU = P @ U
    W = np.linalg.solve(U.T @ PU, PU.T).T  # P U (U^T P U)^-1, (6n, r)
    a, b = PU.reshape(n, 6, -1), W.reshape(n, 6, -1)
    return out - b @ np.swapaxes(a, -1, -2)


def _modes_null(J: FloatArray, U: FloatArray, rtol: float = 1e-9) -> bool:
    """Whether the gauge modes ``U`` are (numerically) null in ``J``: ``|U^T J U|`` below
    ``rtol`` times the largest diagonal entry of ``J`` in the modes' own scaling (the
    information each mode would have if its components were independent)."""
    if U.shape[1] == 0:
        return True
    own = np.einsum("ir,i,ir->r", U, np.diagonal(J), U)
    along = np.abs(np.diagonal(U.T @ (J @ U)))
    return bool(np.all(along <= rtol * own))


def _predict_dense_blockdiag(J: FloatArray, Phi: FloatArray | None, G_sat: FloatArray | None
                             ) -> FloatArray:
    """:func:`~dyncrb.bounds.pcrb.predict_information` for a block-diagonal F and G.

    ``Phi`` (n, d, d) or ``None`` for the identity; ``G_sat`` (d, r), the same for every
    satellite.  With ``M = F^-T J F^-1`` and ``B = M G``: ``M - B (I + G^T B)^-1 B^T``,
    evaluated as ``M - Y^T Y`` with ``Y = L^-1 B^T`` and ``L L^T = I + G^T B``: the block
    congruence in place (:func:`~dyncrb.bounds.dense_kernels.congruence_blockdiag`), one
    Cholesky (``potrf``), one triangular solve written over ``B^T`` (``trsm``) and one
    symmetric rank-``n r`` downdate of ``M`` (``syrk``).  ``J`` is not changed; the result is a
    new C-ordered matrix, exactly symmetric.
    """
    d = Phi.shape[-1] if Phi is not None else (6 if G_sat is None else G_sat.shape[0])
    n = J.shape[0] // d
    M = np.array(J, dtype=float, order="C", copy=True)
    if Phi is not None:
        congruence_blockdiag(M, np.swapaxes(np.linalg.inv(Phi), -1, -2))  # F^-T J F^-1
    else:
        symmetrise_from_upper(M)
    if G_sat is None:
        return M
    G_sat = np.asarray(G_sat, dtype=float)
    r = G_sat.shape[1]
    MG = (M.reshape(-1, d) @ G_sat).reshape(d * n, n * r)          # M blockdiag(G)
    S = np.einsum("ba,ibc->iac", G_sat, MG.reshape(n, d, n * r)).reshape(n * r, n * r)
    S = 0.5 * (S + S.T)
    S[np.diag_indices_from(S)] += 1.0
    L = cholesky(S, lower=True, overwrite_a=True, check_finite=False)
    del S
    # Y = L^-1 B^T (n r, d n), Fortran order: written over MG (whose transpose is Fortran)
    Y = solve_triangular(L, MG.T, lower=True, overwrite_b=True, check_finite=False)
    del MG
    blas.dsyrk(-1.0, Y, beta=1.0, c=M.T, trans=1, lower=1, overwrite_c=1)  # upper of M
    symmetrise_from_upper(M)
    return M


__all__ = [
    "DENSE_METHODS",
    "GAUGES",
    "SWITCH_RCOND",
    "SWITCH_RCOND_PROJECTED",
    "JointBound",
    "gauge_modes",
    "joint_information_dense",
    "joint_pcrb_dense",
    "joint_pcrb_sparse",
    "position_information_dense",
    "rayleigh_quotient_scaled",
    "rigid_modes",
    "step_transition_matrices",
]

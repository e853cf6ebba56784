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

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import qr, solve_triangular

from dyncrb._typing import BoolArray, FloatArray, IntArray
from dyncrb._validation import ParameterError
from dyncrb.bounds.banded import CyclicBlockTridiagonal, NotPositiveDefiniteError
from dyncrb.bounds.pcrb import covariance_bound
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
    """

    t_s: FloatArray
    cov: FloatArray
    gauge: str
    singular: BoolArray
    final_information: FloatArray | None = None
    singular_sat: BoolArray | None = None
    gauge_applied: BoolArray | None = None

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
                   corner: FloatArray, U: FloatArray) -> FloatArray:
    """Diagonal 6x6 blocks of J^{-1} (no gauge) or of J^+ (gauge modes U), shape (n, 6, 6)."""
    P, S, b = layout.P, layout.S, layout.b
    n = P * S
    pins = _pinned_coordinates(U)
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
    Gd = fact.inverse_diagonal_blocks()  # (P, b, b)
    idx = np.arange(S)
    G = Gd.reshape(P, S, 6, S, 6)[:, idx, :, idx, :].transpose(1, 0, 2, 3).reshape(n, 6, 6)
    if not pins.size:
        return G
    # zero the pinned coordinates: G is then a generalised inverse of J
    for k in pins:
        G[k // 6, k % 6, :] = 0.0
        G[k // 6, :, k % 6] = 0.0
    GU = fact.solve(U)
    GU[pins] = 0.0
    UtGU = U.T @ GU
    Ub = U.reshape(n, 6, -1)
    GUb = GU.reshape(n, 6, -1)
    corr = (-Ub @ np.swapaxes(GUb, -1, -2) - GUb @ np.swapaxes(Ub, -1, -2)
            + Ub @ UtGU @ np.swapaxes(Ub, -1, -2))
    return G + corr


def rayleigh_quotient_scaled(D: FloatArray, L: FloatArray, links: IntArray,
                             u: FloatArray) -> float:
    """``u^T J u / (u^T diag(J) u)`` for the block-sparse J (scale-free, 0 = unobservable)."""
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
            try:
                cov[k] = _invert_blocks(layout, *layout.assemble(D, L), U)
            except NotPositiveDefiniteError:
                singular[k] = True
        if progress is not None:
            progress(k + 1, n_t)
    final = joint_information_dense(D, L, links) if keep_final_information else None
    return JointBound(t_s=t_s, cov=cov, gauge=gauge, singular=singular,
                      final_information=final)


def joint_information_dense(
    D: FloatArray, L: FloatArray, links: IntArray
) -> FloatArray:
    """Dense 6n x 6n information from satellite blocks D (n,6,6) and link blocks L."""
    n = D.shape[0]
    J = np.zeros((n, 6, n, 6))
    idx = np.arange(n)
    J[idx, :, idx, :] = D
    J[links[:, 0], :, links[:, 1], :] += L
    J[links[:, 1], :, links[:, 0], :] += np.swapaxes(L, -1, -2)
    return J.reshape(6 * n, 6 * n)


def position_information_dense(D: FloatArray, L: FloatArray, links: IntArray) -> FloatArray:
    """Dense 6n x 6n information of one epoch's ranges from its position blocks ``D``
    (n, 3, 3) and ``L`` (n_links, 3, 3)
    (:meth:`~dyncrb.measurement.model.RangeModel.information_blocks` at that epoch)."""
    Dm = np.zeros((D.shape[0], 6, 6))
    Dm[:, :3, :3] = D
    Lm = np.zeros((links.shape[0], 6, 6))
    Lm[:, :3, :3] = L
    return joint_information_dense(Dm, Lm, links)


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
) -> JointBound:
    """Exact joint PCRB with dense matrices, any Q (reference path; ``O((6n)^3)`` per epoch).

    ``G_sat`` (6 x r, the same for every satellite and step, e.g.
    :func:`~dyncrb.bounds.pcrb.white_acceleration_factor`) gives the process noise
    ``Q = blockdiag(G G^T)``; ``None`` means Q = 0.  Other parameters as
    :func:`joint_pcrb_sparse`.  With a gauge the result is the constrained CRB for errors
    orthogonal to the gauge modes ``U``, ``(Pi J Pi)^+`` (``= J^+`` when ``U`` is exactly
    unobservable); unlike the sparse path this also accepts weak, not exactly null, modes
    (e.g. ``"rotations"`` with J2: the bound on the constellation's shape).
    """
    _check_states(model, r_m, v_m_s, Phi)
    n_t, n = r_m.shape[:2]
    links = model.links
    D_meas, L_meas = model.information_blocks(r_m)
    D0 = np.zeros((n, 6, 6)) if J0_diag is None else np.asarray(J0_diag, dtype=float)
    J = joint_information_dense(D0, np.zeros((links.shape[0], 6, 6)), links)
    cov = np.full((n_t, n, 6, 6), np.inf)
    singular = np.zeros(n_t, dtype=bool)
    idx = np.arange(n)
    for k in range(n_t):
        if k:
            J = _predict_dense_blockdiag(J, Phi[k - 1], G_sat)
        J = J + position_information_dense(D_meas[k], L_meas[k], links)
        U = gauge_modes(r_m[k], v_m_s[k], gauge)
        if U.shape[1]:
            # constrained CRB for errors orthogonal to U: (Pi J Pi)^+ = (Pi J Pi + U U^T)^-1
            # - U U^T; equal to J^+ when U spans null(J)
            Pi = np.eye(6 * n) - U @ U.T
            P, sing = covariance_bound(Pi @ J @ Pi + U @ U.T)
            P = Pi @ P @ Pi if not sing else P
        else:
            P, sing = covariance_bound(J)
        singular[k] = bool(sing)
        if not sing:
            Pb = P.reshape(n, 6, n, 6)
            cov[k] = Pb[idx, :, idx, :]
        if progress is not None:
            progress(k + 1, n_t)
    return JointBound(t_s=model.t_s, cov=cov, gauge=gauge, singular=singular,
                      final_information=J)


def _predict_dense_blockdiag(J: FloatArray, Phi: FloatArray | None, G_sat: FloatArray | None
                             ) -> FloatArray:
    """:func:`~dyncrb.bounds.pcrb.predict_information` for a block-diagonal F and G.

    ``Phi`` (n, 6, 6) or ``None`` for the identity; ``G_sat`` (6, r), the same for every
    satellite.  With ``M = F^-T J F^-1`` and ``B = M G``: ``M - B (I + G^T B)^-1 B^T``,
    evaluated as ``M - Y^T Y`` with ``Y = L^-1 B^T`` and ``L L^T = I + G^T B`` (one Cholesky
    and one triangular solve).
    """
    if Phi is None:
        M = J
    else:
        n = Phi.shape[0]
        Pinv = np.linalg.inv(Phi)  # (n, 6, 6)
        M = np.einsum("iab,iajc,jcd->ibjd", Pinv, J.reshape(n, 6, n, 6), Pinv,
                      optimize=True).reshape(J.shape)
        M = 0.5 * (M + M.T)
    if G_sat is None:
        return M
    n = J.shape[0] // 6
    r = G_sat.shape[1]
    MG = np.einsum("iajb,bc->iajc", M.reshape(n, 6, n, 6), G_sat).reshape(6 * n, n * r)
    S = np.einsum("ba,ibjc->iajc", G_sat, MG.reshape(n, 6, n, r)).reshape(n * r, n * r)
    S = 0.5 * (S + S.T)
    S[np.diag_indices_from(S)] += 1.0
    Y = solve_triangular(np.linalg.cholesky(S), MG.T, lower=True, check_finite=False)
    out = M - Y.T @ Y
    return 0.5 * (out + out.T)


__all__ = [
    "GAUGES",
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

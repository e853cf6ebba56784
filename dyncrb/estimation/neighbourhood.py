"""Decentralised filter that stays consistent: neighbourhood EKFs restarted by covariance
intersection.

Why the simple decentralised filters fail
-----------------------------------------
A satellite that ranges to a neighbour ``j`` and takes ``j``'s broadcast estimate as the other
end (the ``naive`` and ``reff`` variants of :class:`~dyncrb.estimation.ekf.LocalEKF`) makes
two errors.  (1) ``j``'s error is a slowly varying *bias* over many epochs, not white noise, so
every epoch re-counts the same information.  (2) ``j``'s error is *correlated* with the
satellite's own, because both were built from the ranges they exchanged: the mode the
inter-satellite links cannot see (the constellation moving together) is counted as known.
Both make the covariances collapse to the decimetre level while the errors stay at
kilometres, and the stations' ranges are then shut out.

The model
---------
Time is cut into windows of ``window_epochs`` epochs.  At the start of a window, satellite ``i``
builds a local joint state: its own state and a copy of each neighbour's (the neighbours'
broadcast estimates, 6 each, up to ``S`` neighbours; dimension ``6 (1 + S)``).  Within the
window it runs an ordinary EKF on that joint state with the ranges it takes itself (its links,
measured against its *copies* of the neighbours, and its station ranges), so (1) is handled
exactly: a neighbour's error is a state, carried by its dynamics (STM of the neighbour's
frozen reference trajectory; process noise added to every copy).  The neighbours' own updates
during the window are not used until the next window starts.

(2) is handled at the restarts by **covariance intersection** (CI; Julier & Uhlmann 1997):
for two estimates with unknown cross-covariance and covariances ``P_a``, ``P_b``, the bound
``blockdiag(P_a / w, P_b / (1 - w))``, ``0 < w < 1``, holds for their joint error, so a
Kalman update with it is consistent whatever the correlation.  Two restarts are offered:

``restart="fusion"`` (the default)
    Each window start fuses every neighbour's broadcast estimate into the satellite's joint
    state (the copy is the part it observes) by CI, one neighbour after the other; the copies
    and their correlation with the own state carry over from window to window.  The weight
    ``w`` of each fusion is chosen on a grid to minimise ``log det`` of the own 6 x 6 block;
    ``w = 1`` (no fusion) is a candidate, so well-localised satellites keep their information
    instead of halving it at every window.  A copy must stay *fresh* (position trace at most
    100 times the neighbour's own), or the one-dimensional ranges leave it to go stale across
    their lines of sight, to tens of kilometres, where the linearisation breaks (measured).
    Windows are short (10 epochs): a restart costs little, and information from the stations
    crosses one link per window.

``restart="intersection"``
    Each window starts from ``blockdiag(P_0 / w_0, ..., P_S / w_S)``, ``sum w_s = 1``: the own
    estimate and the neighbours' broadcast ones, with ``w_0 = self_weight`` and the rest shared
    in proportion to ``1 / tr P_pos``.  Every restart inflates the own covariance by
    ``1 / w_0``: satellites far from the stations drift (Starlink: 17 % at 1-16 km after an
    orbit, against none with ``fusion``).

The first window needs no intersection: the initial errors are independent.  Both variants
are consistent up to linearisation, and conservative (ANEES about 0.3-0.5): CI assumes the
worst correlation.  They stay above the joint PCRB, which assumes every cross-covariance is
known.

The ranges carry the Gaussian second-order terms of ``|d|`` (:func:`range_second_order`):
Starlink's cross-plane links are as short as 390 km, where kilometre errors bend the range by
metres, more than its noise.

Clock states
------------
With a clock model and a ranging mode (:mod:`dyncrb.measurement.clock`) every block is the
8-state ``[r, v, c dt, c ddt/dt]``: the own state and each copy carry their clock, predicted by
the two-state model (with its process noise), and a range's row has the own clock's sign on
the own clock and the other end's sign on the copy's clock (stations' clocks known).  The
fusion weight is chosen on the own orbit block and, where the rows see clocks, the own clock:
with clock-free rows (``two_way``) the orbit states are exactly those of the filter without
clocks (tested).  One-way ranging defeats this filter (measured: kilometres on Walker 12 x 10,
consistent but far from the bound): covariance intersection discards the correlations between
a satellite's clock and its neighbours' that separate the clock differences from the ranges.

Units: metres, seconds; states ``[r, v]`` (``[r, v, c dt, c ddt/dt]`` with clocks) in the
propagation frame.  Cost per epoch ``O(n (d (1 + S))^3)``, ``d`` = 6 or 8; two propagations
(own estimates and the frozen neighbour references).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from dyncrb._typing import FloatArray, IntArray
from dyncrb._validation import ParameterError, check_int, check_range
from dyncrb.clocks import ClockModel
from dyncrb.estimation.ekf import (
    check_clock_run_inputs,
    end_rows,
    joseph_update,
    padded_rows,
    propagate_clock_step,
    propagate_step,
    state_process_noise,
)
from dyncrb.measurement.clock import clock_states
from dyncrb.measurement.model import Measurements, RangeModel, range_geometry
from dyncrb.montecarlo.estimators import FilterRecord, Recorder, check_run_inputs


def range_second_order(u: FloatArray, h: FloatArray, P_d: FloatArray
                       ) -> tuple[FloatArray, FloatArray]:
    """Second-order mean and variance terms of a range ``|d|`` with ``d ~ N(d_hat, P_d)``.

    With the Hessian ``Hs = (I - u u^T) / h`` at ``h = |d_hat|``, ``u = d_hat / h``:
    ``E|d| ~ h + tr(Hs P_d) / 2`` and ``var|d| ~ u^T P_d u + tr(Hs P_d Hs P_d) / 2`` (the
    Gaussian second-order filter).  Returns the mean term and the extra variance, shapes (m,).

    Parameters
    ----------
    u : ndarray, shape (m, 3)
        Unit lines of sight ``d_hat / h`` (dimensionless).
    h : ndarray, shape (m,)
        Predicted ranges ``|d_hat|`` [m] (> 0).
    P_d : ndarray, shape (m, 3, 3)
        Covariances of the line-of-sight vectors ``d`` [m^2].

    Returns
    -------
    bias : ndarray, shape (m,)
        ``tr(Hs P_d) / 2`` [m], to add to the predicted range.
    extra_var : ndarray, shape (m,)
        ``tr(Hs P_d Hs P_d) / 2`` [m^2], to add to the range's noise variance (the first-order
        ``u^T P_d u`` is not included).

    References
    ----------
    M. Athans, R. P. Wishner, A. Bertolini, "Suboptimal state estimation for continuous-time
    nonlinear systems from discrete noisy measurements", IEEE Trans. Automatic Control 13
    (1968) 504-514 (the Gaussian second-order filter); A. Gelb (ed.), *Applied Optimal
    Estimation*, MIT Press, 1974, ch. 6.
    """
    Hs = (np.eye(3) - u[:, :, None] * u[:, None, :]) / h[:, None, None]
    M = Hs @ P_d
    return 0.5 * np.trace(M, axis1=-2, axis2=-1), 0.5 * np.einsum("mab,mba->m", M, M)


def neighbour_table(links: IntArray, n_sats: int) -> tuple[IntArray, IntArray]:
    """Neighbours of every satellite over the link list.

    Returns
    -------
    table : ndarray of int, shape (n_sats, S)
        ``table[i, s]``: the ``s``-th neighbour of ``i`` (``-1`` for unused slots).
    slot : ndarray of int, shape (n_links, 2)
        ``slot[a, 0]``: the slot of ``links[a, 1]`` in ``links[a, 0]``'s table; ``slot[a, 1]``
        the reverse.
    """
    links = np.asarray(links, dtype=np.int64).reshape(-1, 2)
    owner = np.concatenate([links[:, 0], links[:, 1]])
    other = np.concatenate([links[:, 1], links[:, 0]])
    pair = np.unique(owner * n_sats + other)  # sorted by owner, then neighbour
    o, nb = pair // n_sats, pair % n_sats
    counts = np.bincount(o, minlength=n_sats)
    S = int(counts.max()) if counts.size else 0
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    pos = np.arange(o.size) - starts[o]
    table = np.full((n_sats, max(S, 1)), -1, dtype=np.int64)
    table[o, pos] = nb
    # pair is sorted, so each directed link's rank in it gives its slot
    slot = np.stack([pos[np.searchsorted(pair, links[:, 0] * n_sats + links[:, 1])],
                     pos[np.searchsorted(pair, links[:, 1] * n_sats + links[:, 0])]],
                    axis=1).astype(np.int64)
    return table, slot


def _pos_trace(P: FloatArray, c: int) -> FloatArray:
    """``tr`` of the 3 x 3 blocks ``P[:, c:c+3, c:c+3]``."""
    return np.trace(P[:, c:c + 3, c:c + 3], axis1=-2, axis2=-1)


DEFAULT_WINDOW_EPOCHS = 10
DEFAULT_SELF_WEIGHT = 0.5
_FUSION_WEIGHTS = (0.02, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.98, 0.99)
_STALE = 100.0
RESTARTS = ("intersection", "fusion")


class NeighbourhoodEKF:
    """Consistent decentralised EKF (see the module docstring), vectorised over satellites.

    Parameters
    ----------
    model : RangeModel
        The ranges taken at every epoch and their noise.
    window_epochs : int
        Epochs per window between covariance-intersection restarts (1 ... 100000).
    self_weight : float
        ``restart="intersection"`` only: the own estimate's weight, in (0, 1); the neighbours
        share the rest.
    q_m2_s3 : float
        White-acceleration intensity [m^2/s^3] (>= 0).
    second_order : bool
        Add the Gaussian second-order terms of the range to its prediction and variance
        (``h + tr(Hs P_d) / 2`` and ``sigma^2 + tr(Hs P_d Hs P_d) / 2``, with ``Hs`` the range's
        Hessian and ``P_d`` the covariance of the line-of-sight vector).
    restart : {"fusion", "intersection"}
        How a window starts (module docstring).
    rtol : float
        Tolerance of the prediction integrator.
    clock : ClockModel, optional
        Every satellite's clock (:mod:`dyncrb.clocks`): the states become ``[r, v, c dt,
        c ddt/dt]`` (module docstring); needs ``ranging``.
    ranging : {"synchronised", "two_way", "one_way", "dual_one_way", "one_way_alternating"}
        The ranging mode of the measurements (with ``clock``).
    """

    def __init__(self, model: RangeModel, *, window_epochs: int = DEFAULT_WINDOW_EPOCHS,
                 self_weight: float = DEFAULT_SELF_WEIGHT, q_m2_s3: float = 0.0,
                 second_order: bool = True, restart: str = "fusion",
                 rtol: float = 1e-11, clock: ClockModel | None = None,
                 ranging: str | None = None) -> None:
        if restart not in RESTARTS:
            raise ParameterError(f"restart = {restart!r} is not one of {', '.join(RESTARTS)}")
        self.restart = restart
        self.model = model
        self.window = check_int("window_epochs", window_epochs, low=1, high=100000)
        self.w0 = check_range("self_weight", self_weight, low=0.0, high=1.0,
                              low_inclusive=False, high_inclusive=False)
        self.q = check_range("q_m2_s3", q_m2_s3, low=0.0, high=1.0, unit="m^2/s^3")
        self.second_order = bool(second_order)
        self.rtol = rtol
        self.table, self.slot = neighbour_table(model.links, model.n_sats)
        self.S = self.table.shape[1]
        self.clock = clock
        self.ranging, self.d = clock_states(model, clock, ranging)  # d: entries per block
        # the fusion criterion's block: the own orbit states, and the own clock too where
        # rows see clocks (one-way, dual one-way)
        self.criterion_dim = 8 if (self.ranging is not None and self.ranging.clocked) else 6

    def weights(self, P: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Intersection weights ``(w_self (n,), w_neighbours (n, S))`` from the own blocks.

        The own estimate keeps ``self_weight``; the neighbours share the rest in proportion
        to their position information ``1 / tr P_pos``, so a well-localised neighbour (one
        that sees a station) passes on more than a poorly localised one.
        """
        valid = self.table >= 0
        info = 1.0 / np.trace(P[:, :3, :3], axis1=-2, axis2=-1)
        nb_info = np.where(valid, info[np.maximum(self.table, 0)], 0.0)
        share = nb_info / np.maximum(nb_info.sum(axis=1, keepdims=True), 1e-300)
        return np.full(P.shape[0], self.w0), (1.0 - self.w0) * share

    def _restart(self, P: FloatArray, first: bool) -> FloatArray:
        """Joint covariance bound (n, D, D) at a window start from the own blocks ``P``."""
        n, S = self.table.shape
        d = self.d
        D = d * (1 + S)
        valid = self.table >= 0
        if first:
            w_self, w_nb = np.ones(n), np.ones((n, S))
        else:
            w_self, w_nb = self.weights(P)
        Pa = np.zeros((n, 1 + S, d, 1 + S, d))
        idx = np.arange(n)
        Pa[idx, 0, :, 0, :] = P / w_self[:, None, None]
        nbP = np.where(valid[..., None, None], P[np.maximum(self.table, 0)],
                       np.eye(d))  # unused slots: any positive block, never measured
        for s in range(S):
            Pa[idx, 1 + s, :, 1 + s, :] = nbP[:, s] / np.where(valid[:, s], w_nb[:, s],
                                                                1.0)[:, None, None]
        return Pa.reshape(n, D, D)

    def _fuse(self, x_own: FloatArray, x_nb: FloatArray, Pa: FloatArray
              ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Fuse each neighbour's broadcast estimate into the joint state, by covariance
        intersection with the weight (on a grid) that minimises ``log det`` of the own block.

        The joint estimate ``(x_a, P_a)`` and neighbour ``j``'s own estimate ``(x_j, P_j)`` of
        the copy ``H x_a`` have unknown cross-covariance; for any ``w`` in (0, 1] the update
        with ``P_a / w`` and ``P_j / (1 - w)`` is consistent, and ``w = 1`` leaves the joint
        state as it is, so a fusion with a fresh copy never loses own information.

        The weight must also keep the copy fresh: ``tr`` of its position covariance at most
        ``_STALE`` times the neighbour's own.  A copy that only the own ranges update learns
        only their lines of sight; without a refresh it grows stale in the other directions,
        to tens of kilometres, where the range linearisation fails and the filter becomes
        inconsistent (measured on Walker 12 x 10 with 10-epoch windows).

        Cost: ``S x len(_FUSION_WEIGHTS)`` batched updates of the (n, D, D) joint covariances.
        """
        n, S = self.table.shape
        d = self.d
        nb = np.maximum(self.table, 0)
        valid = self.table >= 0
        Pj = Pa[nb, :d, :d]  # (n, S, d, d): the broadcast (pre-fusion) own blocks
        xj = x_own[nb]
        xa = np.concatenate([x_own, x_nb.reshape(n, -1)], axis=1)
        for s in range(S):
            c = d * (1 + s)
            b = slice(c, c + d)
            nu = xj[:, s] - xa[:, b]
            limit = _STALE * _pos_trace(Pj[:, s], 0)
            e = self.criterion_dim
            best_val = np.where(_pos_trace(Pa, c) <= limit, np.linalg.slogdet(Pa[:, :e, :e])[1],
                                np.inf)
            best_P, best_x = Pa, xa
            for w in _FUSION_WEIGHTS:
                A = Pa / w
                Sm = A[:, b, b] + Pj[:, s] / (1.0 - w)
                Kt = np.linalg.solve(Sm, A[:, b, :])  # (n, d, D): K^T
                P_new = A - np.swapaxes(Kt, -1, -2) @ A[:, b, :]
                val = np.linalg.slogdet(P_new[:, :e, :e])[1]
                better = valid[:, s] & (val < best_val) & (_pos_trace(P_new, c) <= limit)
                best_val = np.where(better, val, best_val)
                best_P = np.where(better[:, None, None], P_new, best_P)
                best_x = np.where(better[:, None],
                                  xa + np.einsum("nad,na->nd", Kt, nu), best_x)
            Pa, xa = 0.5 * (best_P + np.swapaxes(best_P, -1, -2)), best_x
        return xa[:, :d], xa[:, d:].reshape(n, S, d), Pa

    def _predict(self, Pa: FloatArray, Phi_own: FloatArray, Phi_ref: FloatArray,
                 dt: float) -> FloatArray:
        """Joint covariances through one step: every block by its STM (``d x d``: with
        clocks the orbit STM and the clock's transition), plus the process noise of every
        block (white acceleration; the clock's)."""
        n, S = self.table.shape
        d = self.d
        F = np.concatenate([Phi_own[:, None], Phi_ref[np.maximum(self.table, 0)]], axis=1)
        P5 = Pa.reshape(n, 1 + S, d, 1 + S, d)
        P5 = np.einsum("nbac,nbcmd,nmed->nbame", F, P5, F, optimize=True)
        Q = state_process_noise(dt, self.q, self.clock)
        if Q is not None:
            b = np.arange(1 + S)
            P5[:, b, :, b, :] += Q
        Pa = P5.reshape(Pa.shape)
        return 0.5 * (Pa + np.swapaxes(Pa, -1, -2))

    def _update(self, k: int, x_own: FloatArray, x_nb: FloatArray, Pa: FloatArray,
                meas: Measurements) -> tuple[FloatArray, FloatArray, FloatArray]:
        """EKF update of every satellite's joint state with its own ranges of epoch ``k``
        (with clocks: the mode's rows, the clock terms on the own clock and the copy's)."""
        n, S = self.table.shape
        d = self.d
        D = d * (1 + S)
        rows = end_rows(self.model, k, meas, None if self.ranging is None
                        else self.ranging.ranging)
        owner, z, var, so, sx = rows.owner, rows.z, rows.var, rows.s_own, rows.s_other
        if owner.size == 0:
            return x_own, x_nb, Pa
        isl = rows.link >= 0
        col = np.full(owner.size, -1)  # the copy's slot in the owner's table; -1: a station
        col[isl] = self.slot[rows.link[isl], rows.end[isl]]
        far = np.empty((owner.size, 3))
        far[isl] = x_nb[owner[isl], col[isl], :3]
        far[~isl] = rows.station_pos
        h, u = range_geometry(x_own[owner, :3], far)
        if self.second_order:
            # Gaussian second-order terms of h = |d| (Hessian (I - u u^T) / h) over the
            # covariance of d: they matter when the errors are not small against the range
            # (kilometres against Starlink's 390-km cross-plane links)
            Pd = Pa[owner, :3, :3].copy()
            c_idx = d * (1 + np.maximum(col, 0))
            r3 = np.arange(3)
            Pcc = Pa[owner[:, None, None], c_idx[:, None, None] + r3[:, None],
                     c_idx[:, None, None] + r3]
            Pic = Pa[owner[:, None, None], r3[:, None], c_idx[:, None, None] + r3]
            Pd[isl] += Pcc[isl] - Pic[isl] - np.swapaxes(Pic[isl], -1, -2)
            bias, extra = range_second_order(u, h, Pd)
            h = h + bias
            var = var + extra
        if self.clock is not None:
            h = h + so * x_own[owner, 6]
            h[isl] += sx[isl] * x_nb[owner[isl], col[isl], 6]
        g = padded_rows(owner, n, D, u, z - h, var)
        c = col[g.order]
        m_isl = c >= 0
        cols = d * (1 + c[m_isl, None]) + np.arange(3)
        g.H[g.row[m_isl, None], g.slot[m_isl, None], cols] = -u[g.order][m_isl]
        if self.clock is not None:
            g.H[g.row, g.slot, 6] = so[g.order]
            g.H[g.row[m_isl], g.slot[m_isl], d * (1 + c[m_isl]) + 6] = sx[g.order][m_isl]
        sats = g.sats
        xa = np.concatenate([x_own[sats], x_nb[sats].reshape(sats.size, -1)], axis=1)
        xa_new, Pa_s = joseph_update(xa, Pa[sats], g.H, g.y, g.R)
        dx = xa_new - xa
        x_own, x_nb, Pa = x_own.copy(), x_nb.copy(), Pa.copy()
        x_own[sats] += dx[:, :d]
        x_nb[sats] += dx[:, d:].reshape(sats.size, S, d)
        Pa[sats] = Pa_s
        return x_own, x_nb, Pa

    def run(self, x0: FloatArray, P0: FloatArray, meas: Measurements, *,
            truth: FloatArray | None = None,
            progress: Callable[[int, int], None] | None = None,
            keep_covariance: bool = False) -> FilterRecord:
        """Filter all epochs from ``x0`` (n, 6), ``P0`` ((n,) 6, 6); returns the own
        estimates, their covariances and (with ``truth``) the per-satellite NEES;
        ``keep_covariance`` keeps the block-diagonal covariances in the record.

        Each epoch after the first propagates the own estimates and the neighbours'
        references frozen at the window start and predicts the joint covariances; every
        ``window_epochs`` epochs a window starts (the first from the independent prior, the
        later ones by covariance intersection, ``restart``); then every satellite updates its
        joint state with its own ranges of the epoch.

        Parameters
        ----------
        x0 : ndarray, shape (n_sats, 6), or (n_sats, 8) with clocks
            Initial estimates [m, m/s] (and ``c dt`` [m], ``c ddt/dt`` [m/s]) at ``t_s[0]``
            (before the first epoch's ranges).
        P0 : ndarray, shape (n_sats, d, d) or (d, d)
            Their covariances [m^2, m^2/s, m^2/s^2] (independent satellites; one for all if
            (d, d)).
        meas : Measurements, or ClockMeasurements with clocks
            The trial's ranges [m].
        truth : ndarray, shape (n_times, n_sats, d), optional
            True states, for the error statistics only (of the orbit part).
        progress : callable, optional
            Called as ``progress(done, total)`` after each epoch.
        keep_covariance : bool, default False
            Keep the block-diagonal of the own covariances, (n_times, 6 n_sats, 6 n_sats), in
            :attr:`~dyncrb.montecarlo.estimators.FilterRecord.cov`.

        Returns
        -------
        FilterRecord
            Own estimates (n_times, n_sats, 6) [m, m/s], squared position errors and
            ``tr P_pos`` [m^2], and the NEES (sums of the satellites' own 6-dof and 3-dof
            NEES).

        Raises
        ------
        ParameterError
            If ``x0``, ``meas`` or ``truth`` does not match the model's shapes.

        References
        ----------
        S. J. Julier, J. K. Uhlmann, "A non-divergent estimation algorithm in the presence of
        unknown correlations", Proc. American Control Conference 1997, vol. 4, 2369-2373
        (covariance intersection).
        """
        s = self.model
        n, S = self.table.shape
        d = self.d
        if self.ranging is None:
            x, P = check_run_inputs(s, x0, P0, meas, truth)
        else:
            x, P = check_clock_run_inputs(self.ranging, x0, P0, meas, truth)
        rec = Recorder(s.t_s, n, None if truth is None else truth[..., :6],
                       keep_covariance=keep_covariance)
        t = s.t_s
        nb = np.maximum(self.table, 0)
        x_ref = x.copy()  # the neighbours' estimates frozen at the window start, propagated
        delta = np.zeros((n, S, d))  # each satellite's correction to its copies
        Pa = np.zeros((n, d * (1 + S), d * (1 + S)))
        for k in range(s.n_times):
            if k:
                dt = float(t[k] - t[k - 1])
                xx = np.concatenate([x, x_ref])
                both, Phi = (propagate_step(xx, dt, rtol=self.rtol) if self.clock is None
                             else propagate_clock_step(xx, dt, self.clock, rtol=self.rtol))
                x, x_ref = both[:n], both[n:]
                Phi_own, Phi_ref = Phi[:n], Phi[n:]
                delta = np.einsum("nsab,nsb->nsa", Phi_ref[nb], delta)
                Pa = self._predict(Pa, Phi_own, Phi_ref, dt)
            if k % self.window == 0:
                if k and self.restart == "fusion":
                    x, x_nb, Pa = self._fuse(x, x_ref[nb] + delta, Pa)
                    x_ref = x.copy()
                    delta = x_nb - x_ref[nb]
                else:
                    if k:
                        P = Pa[:, :d, :d]
                    x_ref = x.copy()
                    delta = np.zeros((n, S, d))
                    Pa = self._restart(P, first=(k == 0))
            x_nb = x_ref[nb] + delta
            x, x_nb, Pa = self._update(k, x, x_nb, Pa, meas)
            delta = x_nb - x_ref[nb]
            rec.record(k, x[:, :6], Pa[:, :6, :6])
            if progress is not None:
                progress(k + 1, s.n_times)
        return rec.result(n)


__all__ = [
    "DEFAULT_SELF_WEIGHT",
    "DEFAULT_WINDOW_EPOCHS",
    "NeighbourhoodEKF",
    "neighbour_table",
    "range_second_order",
]

"""Extended Kalman filters over simulated ToA ranges: decentralised and centralised.

State and model
---------------
Each satellite's state is ``x_i = [r_i, v_i]`` [m, m/s] in the propagation frame.  Prediction
integrates the two-body + J2 flow from the current estimate over one step (DOP853, the
propagator of the bounds) together with its state-transition matrix ``Phi``, and adds the
white-acceleration process noise ``Q`` (:func:`~dyncrb.bounds.pcrb.white_acceleration_q`).
The ranges are ``h = ||r_i - p||`` with ``p`` a neighbour's or a station's position; the
Jacobian row is ``[u^T, 0]`` with ``u = (r_i - p) / h`` (the range model of
:mod:`dyncrb.measurement.model`: :func:`~dyncrb.measurement.model.range_geometry` and
:meth:`~dyncrb.measurement.model.RangeModel.range_rows`).  Covariance updates use the Joseph form
``(I - K H) P (I - K H)^T + K R K^T``, as filterpy's ``ExtendedKalmanFilter.update`` does.

Estimators
----------
:class:`LocalEKF`
    One 6-state filter per satellite, all satellites vectorised (arrays (n_sats, 6, 6)).  The
    ``neighbours`` option says what a satellite takes for a neighbour's position:

    * ``"naive"``: the neighbour's current (predicted) estimate, as if exact.  The estimator
      counterpart of the paper's per-satellite bound; it ignores the neighbours' errors and the
      correlation that exchanging ranges creates, so it is overconfident and can diverge.
    * ``"reff"``: the neighbour's estimate, with its uncertainty along the line of sight
      added to the noise, ``R_eff = sigma^2 + u^T P_j u`` (``P_j`` its position covariance).
      This treats a neighbour's error as white from epoch to epoch, while it is a slowly
      varying bias correlated with the satellite's own error, so the filter stays overconfident
      and, on Starlink, diverges (docs/estimators.md gives the measured behaviour).  Covariance
      intersection of each range was tried and rejected: every rank-1 fusion inflates the
      unobserved directions (radial position, velocity) by ``1 / w``, and the filter diverged
      within minutes.  The consistent decentralised filter is
      :class:`~dyncrb.estimation.neighbourhood.NeighbourhoodEKF` (intersection once per window,
      of full-rank neighbourhood estimates).
    * ``"truth"``: the neighbours' true positions (a reference: this filter has the model of
      the per-satellite PCRB and approaches it).

:class:`JointEKF`
    The centralised filter over the stacked 6n-state of a (sub-)constellation, a subclass of
    filterpy's :class:`~filterpy.kalman.ExtendedKalmanFilter`.  Its ``update`` is filterpy's
    own (``update_form="filterpy"``, dense ``H``) or the same Joseph form evaluated with the
    sparsity of ``H`` (``"sparse"``, the default: each range touches two 3-blocks, which cuts
    the cost from ``O(n^3)`` to ``O(n^2 m)``; the two agree to rounding, see the tests).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from filterpy.kalman import ExtendedKalmanFilter
from scipy.linalg import cho_factor, cho_solve

from dyncrb._typing import FloatArray, IntArray
from dyncrb._validation import ParameterError, check_int, check_range
from dyncrb.bounds.pcrb import white_acceleration_q
from dyncrb.clocks import ClockModel
from dyncrb.measurement.clock import ClockMeasurements, ClockRangeModel, families_at
from dyncrb.measurement.model import Measurements, RangeModel, range_geometry
from dyncrb.montecarlo.estimators import FilterRecord, Recorder, check_run_inputs
from dyncrb.propagation.j2 import propagate_numerical

NEIGHBOUR_MODES = ("naive", "reff", "truth")
UPDATE_FORMS = ("sparse", "filterpy")
MAX_JOINT_SATS = 400


def propagate_step(x: FloatArray, dt_s: float, *, rtol: float = 1e-11
                   ) -> tuple[FloatArray, FloatArray]:
    """Propagate states ``x`` (n, 6) over ``dt_s``; returns the new states and STMs (n, 6, 6).

    Two-body + J2 with its variational equations in one DOP853 integration
    (:func:`~dyncrb.propagation.j2.propagate_numerical`).

    Parameters
    ----------
    x : ndarray, shape (n, 6)
        States ``[r, v]`` [m, m/s] in the propagation frame.
    dt_s : float
        Step [s] (> 0).
    rtol : float, default 1e-11
        Relative tolerance of the integrator, in [1e-14, 1e-3].

    Returns
    -------
    x_new : ndarray, shape (n, 6)
        The states after ``dt_s`` [m, m/s].
    Phi : ndarray, shape (n, 6, 6)
        Each satellite's state-transition matrix over the step (``d x_new / d x``).

    Raises
    ------
    ParameterError
        For ``dt_s <= 0``, non-finite states, a position below half the Earth's radius (not
        in metres) or ``rtol`` out of range.
    """
    tr = propagate_numerical(x[:, :3], x[:, 3:], np.array([0.0, dt_s]), rtol=rtol,
                             with_stm=True)
    assert tr.stm is not None
    return np.concatenate([tr.r_m[-1], tr.v_m_s[-1]], axis=-1), tr.stm[-1]


def propagate_clock_step(x: FloatArray, dt_s: float, clock: ClockModel, *,
                         rtol: float = 1e-11) -> tuple[FloatArray, FloatArray]:
    """Propagate 8-states ``[r, v, c dt, c ddt/dt]`` (n, 8) over ``dt_s``: the orbits by
    :func:`propagate_step`, the clocks by their two-state transition; returns the new states
    and the block-diagonal STMs (n, 8, 8)."""
    xo, Phi_o = propagate_step(x[:, :6], dt_s, rtol=rtol)
    Phi_c = clock.transition(dt_s)
    Phi = np.zeros((x.shape[0], 8, 8))
    Phi[:, :6, :6] = Phi_o
    Phi[:, 6:, 6:] = Phi_c
    return np.concatenate([xo, x[:, 6:] @ Phi_c.T], axis=1), Phi


def state_process_noise(dt_s: float, q_m2_s3: float, clock: ClockModel | None
                        ) -> FloatArray | None:
    """Process noise of one satellite's state over ``dt_s``: the white-acceleration ``Q``
    (6, 6) of ``q_m2_s3``, with ``clock`` the 8 x 8 block-diagonal one with the clock's
    (:meth:`~dyncrb.clocks.ClockModel.process_noise`); ``None`` when it is zero (no clock,
    q = 0)."""
    if clock is None:
        return white_acceleration_q(dt_s, q_m2_s3) if q_m2_s3 else None
    Q = np.zeros((8, 8))
    if q_m2_s3:
        Q[:6, :6] = white_acceleration_q(dt_s, q_m2_s3)
    Q[6:, 6:] = clock.process_noise(dt_s)
    return Q


@dataclass(frozen=True, slots=True)
class EndRows:
    """The range rows of one epoch as each satellite takes them: every link's measurement
    serves both ends (the link's first end, then its second), then the station pairs, family
    after family of the ranging mode.

    Attributes
    ----------
    owner : ndarray of int, shape (m,)
        The satellite taking the row.
    other : ndarray of int, shape (m,)
        The other end (-1: a station).
    link : ndarray of int, shape (m,)
        Index into ``model.links`` (-1: a station).
    end : ndarray of int, shape (m,)
        Which end of the link the owner is (0 or 1; -1 for a station).
    station_pos : ndarray, shape (m_gs, 3)
        Positions [m] of the stations of the station rows, in row order.
    z, var : ndarray, shape (m,)
        Measurements [m] and their variances [m^2] (``sigma^2 / w_f``).
    s_own, s_other : ndarray, shape (m,)
        Clock signs of the owner's clock and of the other end's (zeros without clocks).
    """

    owner: IntArray
    other: IntArray
    link: IntArray
    end: IntArray
    station_pos: FloatArray
    z: FloatArray
    var: FloatArray
    s_own: FloatArray
    s_other: FloatArray


def end_rows(model: RangeModel, k: int, meas: Any, ranging: str | None = None) -> EndRows:
    """The rows of epoch ``k`` for filters in which each satellite updates with its own rows
    (:class:`EndRows`); ``ranging`` ``None`` for clock-free :class:`Measurements`, else the
    mode of the :class:`~dyncrb.measurement.clock.ClockMeasurements` (its families at ``k``,
    :func:`~dyncrb.measurement.clock.families_at`)."""
    a, gs_sat, gs_pos = model.epoch(k)
    i, j = model.links[a, 0], model.links[a, 1]
    sl = slice(int(model.gs_offsets[k]), int(model.gs_offsets[k + 1]))
    if ranging is None:
        fams: tuple[tuple[float, float, float, float], ...] = ((1.0, 0.0, 0.0, 0.0),)
        isl, gsm = meas.isl_m[None, k, a], meas.gs_m[None, sl]
    else:
        fams = families_at(ranging, k)
        isl, gsm = meas.isl_m[:, k, a], meas.gs_m[:, sl]
    cols: list[list[Any]] = [[] for _ in range(9)]
    none = np.full(gs_sat.size, -1)
    for f, (wf, s0, s1, sg) in enumerate(fams):
        for own, oth, e, so, sx in ((i, j, 0, s0, s1), (j, i, 1, s1, s0)):
            for c, v in zip(cols, (own, oth, a, np.full(own.size, e), np.zeros((0, 3)),
                                   isl[f], np.full(own.size, model.sigma_m**2 / wf),
                                   np.full(own.size, so), np.full(own.size, sx)),
                            strict=True):
                c.append(v)
        for c, v in zip(cols, (gs_sat, none, none, none, gs_pos, gsm[f],
                               np.full(gs_sat.size, model.sigma_gs_m**2 / wf),
                               np.full(gs_sat.size, sg), np.zeros(gs_sat.size)), strict=True):
            c.append(v)
    return EndRows(*(np.concatenate(c) for c in cols))


class LocalEKF:
    """Decentralised EKF: one 6-state filter per satellite, vectorised over satellites.

    Parameters
    ----------
    model : RangeModel
        The ranges taken at every epoch and their noise.
    neighbours : {"naive", "reff", "truth"}
        What a satellite uses for a neighbour's position (see the module docstring).
    q_m2_s3 : float
        White-acceleration intensity of the filter's process noise [m^2/s^3] (>= 0).
    rtol : float
        Tolerance of the prediction integrator.
    """

    def __init__(self, model: RangeModel, *, neighbours: str = "reff",
                 q_m2_s3: float = 0.0, rtol: float = 1e-11) -> None:
        if neighbours not in NEIGHBOUR_MODES:
            hint = (" (the consistent decentralised filter is "
                    "dyncrb.estimation.NeighbourhoodEKF)" if neighbours == "consistent" else "")
            raise ParameterError(f"neighbours = {neighbours!r} is not one of "
                                 f"{', '.join(NEIGHBOUR_MODES)}{hint}")
        self.model = model
        self.neighbours = neighbours
        self.q = check_range("q_m2_s3", q_m2_s3, low=0.0, high=1.0, unit="m^2/s^3")
        self.rtol = rtol

    def update(self, k: int, x: FloatArray, P: FloatArray, meas: Measurements,
               truth_r: FloatArray | None) -> tuple[FloatArray, FloatArray]:
        """Measurement update of every satellite at epoch ``k`` (synchronous: neighbours'
        predicted estimates).

        Each satellite updates its own 6-state with the ranges of its active links (both
        ends use a link's range) and its station ranges, in one Joseph-form update per
        satellite (:func:`joseph_update`); the other end is the neighbour's position in
        ``x`` (``"naive"``, ``"reff"``, the latter with its variance along the line of sight
        added to the noise) or in ``truth_r`` (``"truth"``).

        Parameters
        ----------
        k : int
            Epoch index into the model's ``t_s``.
        x : ndarray, shape (n_sats, 6)
            Predicted states [m, m/s] at epoch ``k``.
        P : ndarray, shape (n_sats, 6, 6)
            Their covariances [m^2, m^2/s, m^2/s^2].
        meas : Measurements
            The trial's ranges [m]; the epoch's are ``meas.isl_m[k]`` and its station pairs'.
        truth_r : ndarray, shape (n_sats, 3), or None
            True positions [m] at epoch ``k``, the neighbours' positions for
            ``neighbours="truth"`` (required then); ignored by the other modes.

        Returns
        -------
        x : ndarray, shape (n_sats, 6)
            Updated states [m, m/s] (new arrays; the inputs are not changed).
        P : ndarray, shape (n_sats, 6, 6)
            Updated covariances [m^2, m^2/s, m^2/s^2].

        References
        ----------
        The Joseph form of filterpy's ``ExtendedKalmanFilter.update``
        (https://github.com/rlabbe/filterpy).
        """
        s = self.model
        a, gs_sat, gs_pos = s.epoch(k)
        i, j = s.links[a, 0], s.links[a, 1]
        owner = np.concatenate([i, j])
        other = np.concatenate([j, i])
        ref = truth_r if self.neighbours == "truth" else x[:, :3]
        z_isl = meas.isl_m[k, a]
        isl = (owner, ref[other], np.concatenate([z_isl, z_isl]),
               np.full(owner.size, s.sigma_m**2))
        gs = (gs_sat, gs_pos, meas.gs_m[s.gs_offsets[k]:s.gs_offsets[k + 1]],
              np.full(gs_sat.size, s.sigma_gs_m**2))
        x, P = x.copy(), P.copy()
        both = tuple(np.concatenate([p, q]) for p, q in zip(isl, gs, strict=True))
        return self._grouped_update(x, P, *both, other=other)

    def _grouped_update(self, x: FloatArray, P: FloatArray, owner: IntArray, p: FloatArray,
                        z: FloatArray, var: FloatArray, *, other: IntArray | None = None
                        ) -> tuple[FloatArray, FloatArray]:
        """Update each satellite with its rows (range ``z`` to position ``p``, variance
        ``var``); rows ``:other.size`` are neighbour ranges (for the ``reff`` variant)."""
        if owner.size == 0:
            return x, P
        h, u = range_geometry(x[owner, :3], p)
        var = var.copy()
        if self.neighbours == "reff" and other is not None and other.size:
            m = other.size
            var[:m] += np.einsum("ma,mab,mb->m", u[:m], P[other, :3, :3], u[:m])
        g = padded_rows(owner, x.shape[0], 6, u, z - h, var)
        x[g.sats], P[g.sats] = joseph_update(x[g.sats], P[g.sats], g.H, g.y, g.R)
        return x, P

    def run(self, x0: FloatArray, P0: FloatArray, meas: Measurements, *,
            truth: FloatArray | None = None,
            progress: Callable[[int, int], None] | None = None,
            keep_covariance: bool = False) -> FilterRecord:
        """Filter all epochs.

        Parameters
        ----------
        x0 : ndarray, shape (n_sats, 6)
            Initial estimates at ``t_s[0]`` (before the first epoch's ranges).
        P0 : ndarray, shape (n_sats, 6, 6) or (6, 6)
            Their covariance.
        meas : Measurements
        truth : ndarray, shape (n_t, n_sats, 6), optional
            True states: needed for ``neighbours="truth"`` and for the error statistics.
        progress : callable, optional
            Called as ``progress(done, total)`` after each epoch.
        keep_covariance : bool
            Keep the (block-diagonal) covariances in :attr:`FilterRecord.cov`.
        """
        s = self.model
        x, P = check_run_inputs(s, x0, P0, meas, truth)
        if self.neighbours == "truth" and truth is None:
            raise ParameterError("neighbours = 'truth' needs the true states (truth=...)")
        t = s.t_s
        rec = Recorder(t, s.n_sats, truth, keep_covariance=keep_covariance)
        for k in range(s.n_times):  # sequential in time; vectorised over satellites
            if k:
                dt = float(t[k] - t[k - 1])
                x, Phi = propagate_step(x, dt, rtol=self.rtol)
                P = Phi @ P @ np.swapaxes(Phi, -1, -2)
                if self.q:
                    P = P + white_acceleration_q(dt, self.q)
            x, P = self.update(k, x, P, meas, None if truth is None else truth[k, :, :3])
            rec.record(k, x, P)
            if progress is not None:
                progress(k + 1, s.n_times)
        return rec.result(s.n_sats)


def check_clock_run_inputs(ranging: ClockRangeModel, x0: FloatArray, P0: FloatArray,
                           meas: Any, truth: FloatArray | None
                           ) -> tuple[FloatArray, FloatArray]:
    """Checked inputs of a filter with clock states.

    Parameters
    ----------
    ranging : ClockRangeModel
        The ranges and their mode.
    x0 : ndarray, shape (n_sats, 8)
        Initial 8-states ``[r, v, c dt, c ddt/dt]`` [m, m/s, m, m/s].
    P0 : ndarray, shape (8, 8) or (n_sats, 8, 8)
        Their covariance.
    meas : ClockMeasurements
        With ``isl_m`` of shape ``(n_families, n_times, n_links)``.
    truth : ndarray, shape (n_times, n_sats, 8), optional
        True 8-states.

    Returns
    -------
    x0 : ndarray, shape (n_sats, 8)
    P0 : ndarray, shape (n_sats, 8, 8)
        A copy, broadcast per satellite.

    Raises
    ------
    ParameterError
        A shape or type that does not fit, naming the argument.
    """
    return check_run_inputs(ranging.model, x0, P0, meas, truth, dim=8,
                            meas_shape=(ranging.n_families, *ranging.model.link_active.shape),
                            meas_type=ClockMeasurements)


class ClockLocalEKF(LocalEKF):
    """Decentralised EKF with clock states: one 8-state filter ``[r, v, c dt, c ddt/dt]`` per
    satellite, vectorised over satellites, for ranges taken in a ranging mode
    (:class:`~dyncrb.measurement.clock.ClockRangeModel`).

    Each satellite updates with the rows it takes part in (a link's measurement serves both
    ends, as :class:`LocalEKF`): the row's gradient is ``u`` on its position and its own clock
    sign on its clock; the other end's position and clock are its current estimate
    (``"naive"``; ``"reff"`` adds their variance along the row, ``u^T P_j u + s_j^2 P_j,cc``)
    or the truth (``"truth"``: the model of the per-satellite PCRB with clocks,
    :func:`~dyncrb.bounds.clock_crb.per_satellite_pcrb_with_clock`).  Stations' clocks are
    known.  Clocks predict by the two-state model of ``clock``.

    Parameters
    ----------
    model : RangeModel
    clock : ClockModel
    ranging : {"synchronised", "two_way", "one_way", "dual_one_way"}
    neighbours : {"naive", "reff", "truth"}
    q_m2_s3, rtol
        As :class:`LocalEKF`.
    """

    def __init__(self, model: RangeModel, clock: ClockModel, ranging: str, *,
                 neighbours: str = "reff", q_m2_s3: float = 0.0, rtol: float = 1e-11) -> None:
        super().__init__(model, neighbours=neighbours, q_m2_s3=q_m2_s3, rtol=rtol)
        self.clock = clock
        self.ranging = ClockRangeModel(model, ranging)

    def update(self, k: int, x: FloatArray, P: FloatArray, meas: ClockMeasurements,  # type: ignore[override]
               truth: FloatArray | None) -> tuple[FloatArray, FloatArray]:
        """Measurement update of every satellite at epoch ``k`` (neighbours' predicted
        estimates, or the true 8-states ``truth`` (n, 8) for ``"truth"``).

        The rows are those of the ranging mode's families (each link's measurement serves
        both ends, then the epoch's station pairs), each with variance ``sigma^2 / w_f``;
        a satellite updates with its rows in one Joseph-form update (:func:`joseph_update`).

        Parameters
        ----------
        k : int
            Epoch index into the model's ``t_s``.
        x : ndarray, shape (n_sats, 8)
            Predicted states ``[r, v, c dt, c ddt/dt]`` [m, m/s, m, m/s] at epoch ``k``.
        P : ndarray, shape (n_sats, 8, 8)
            Their covariances (in the squares and products of those units).
        meas : ClockMeasurements
            The trial's ranges [m]: ``isl_m`` (n_families, n_t, n_links), ``gs_m``
            (n_families, n_vis).
        truth : ndarray, shape (n_sats, 8), or None
            True 8-states at epoch ``k``, the neighbours' positions and clocks for
            ``neighbours="truth"`` (required then); ignored by the other modes.

        Returns
        -------
        x : ndarray, shape (n_sats, 8)
            Updated states [m, m/s, m, m/s] (new arrays, or the inputs when the epoch has no
            rows; the inputs are not changed).
        P : ndarray, shape (n_sats, 8, 8)
            Updated covariances.

        References
        ----------
        The Joseph form of filterpy's ``ExtendedKalmanFilter.update``
        (https://github.com/rlabbe/filterpy).
        """
        ref = truth if self.neighbours == "truth" else x
        rows = end_rows(self.model, k, meas, self.ranging.ranging)
        owner_a, oth_a, so_a, sx_a = rows.owner, rows.other, rows.s_own, rows.s_other
        z_a, var_a = rows.z, rows.var
        sat = oth_a >= 0
        p_a = np.empty((owner_a.size, 3))
        p_a[sat] = ref[oth_a[sat], :3]
        p_a[~sat] = rows.station_pos
        pc_a = np.zeros(owner_a.size)
        pc_a[sat] = sx_a[sat] * ref[oth_a[sat], 6]
        if owner_a.size == 0:
            return x, P
        x, P = x.copy(), P.copy()
        h, u = range_geometry(x[owner_a, :3], p_a)
        h = h + so_a * x[owner_a, 6] + pc_a
        if self.neighbours == "reff":
            jo = oth_a[sat]
            var_a = var_a.copy()
            var_a[sat] += (np.einsum("ma,mab,mb->m", u[sat], P[jo, :3, :3], u[sat])
                           + sx_a[sat] ** 2 * P[jo, 6, 6])
        g = padded_rows(owner_a, x.shape[0], 8, u, z_a - h, var_a)
        g.H[g.row, g.slot, 6] = so_a[g.order]
        x[g.sats], P[g.sats] = joseph_update(x[g.sats], P[g.sats], g.H, g.y, g.R)
        return x, P

    def run(self, x0: FloatArray, P0: FloatArray, meas: ClockMeasurements, *,  # type: ignore[override]
            truth: FloatArray | None = None,
            progress: Callable[[int, int], None] | None = None,
            keep_covariance: bool = False) -> FilterRecord:
        """Filter all epochs from ``x0`` (n, 8) with covariances ``P0`` ((n,) 8, 8); the
        record holds the orbit states (its NEES that of the satellites' own orbit blocks).

        Each epoch after the first predicts the orbits (:func:`propagate_step`, plus the
        white-acceleration ``Q`` for ``q_m2_s3 > 0``) and the clocks (the two-state model of
        ``clock``), then updates (:meth:`update`).

        Parameters
        ----------
        x0 : ndarray, shape (n_sats, 8)
            Initial estimates ``[r, v, c dt, c ddt/dt]`` [m, m/s, m, m/s] at ``t_s[0]``
            (before the first epoch's ranges).
        P0 : ndarray, shape (n_sats, 8, 8) or (8, 8)
            Their covariance (one for all satellites if (8, 8)).
        meas : ClockMeasurements
            The trial's ranges [m] in the ranging mode: ``isl_m`` of shape
            (n_families, n_times, n_links).
        truth : ndarray, shape (n_times, n_sats, 8), optional
            True states: needed for ``neighbours="truth"`` and for the error statistics
            (those use the orbit part, ``[..., :6]``).
        progress : callable, optional
            Called as ``progress(done, total)`` after each epoch.
        keep_covariance : bool, default False
            Keep the block-diagonal covariances of the orbit states in
            :attr:`FilterRecord.cov`.

        Returns
        -------
        FilterRecord
            Orbit estimates (n_times, n_sats, 6) [m, m/s], squared position errors and
            ``tr P_pos`` [m^2], and the NEES (sums of the satellites' own 6-dof and 3-dof NEES).

        Raises
        ------
        ParameterError
            If ``x0``, ``meas`` or ``truth`` has the wrong shape or type, or
            ``neighbours="truth"`` comes without ``truth``.
        """
        s = self.model
        n = s.n_sats
        x, P = check_clock_run_inputs(self.ranging, x0, P0, meas, truth)
        if self.neighbours == "truth" and truth is None:
            raise ParameterError("neighbours = 'truth' needs the true states (truth=...)")
        t = s.t_s
        rec = Recorder(t, n, None if truth is None else truth[..., :6],
                       keep_covariance=keep_covariance)
        for k in range(s.n_times):
            if k:
                dt = float(t[k] - t[k - 1])
                x, Phi8 = propagate_clock_step(x, dt, self.clock, rtol=self.rtol)
                P = Phi8 @ P @ np.swapaxes(Phi8, -1, -2)
                P += state_process_noise(dt, self.q, self.clock)
            x, P = self.update(k, x, P, meas, None if truth is None else truth[k])
            rec.record(k, x[:, :6], P[:, :6, :6])
            if progress is not None:
                progress(k + 1, s.n_times)
        return rec.result(n)


@dataclass(frozen=True, slots=True)
class PaddedRows:
    """Range rows grouped by owning satellite for a batched update.

    Row ``m`` of the input sits at ``[row[k], slot[k]]`` with ``k`` its rank in ``order``;
    the owners are ``sats``.  Padding rows have ``H = 0``, ``y = 0`` and unit variance, so they
    change nothing.
    """

    sats: IntArray
    order: IntArray
    row: IntArray
    slot: IntArray
    H: FloatArray
    y: FloatArray
    R: FloatArray


def padded_rows(owner: IntArray, n_sats: int, dim: int, u: FloatArray, innovation: FloatArray,
                var: FloatArray) -> PaddedRows:
    """Group rows by ``owner`` into (n_owners, M, dim) arrays, ``u`` in the first 3 columns.

    ``M`` is the largest number of rows of one owner; the owners' other slots are padding
    (``H = 0``, ``y = 0``, unit variance), so a batched :func:`joseph_update` over the
    owners applies every satellite's rows at once.  Entries of ``H`` beyond the first 3
    columns are left 0 for the caller to fill (clock or neighbour columns).

    Parameters
    ----------
    owner : ndarray of int, shape (m,)
        The satellite (in ``0 .. n_sats - 1``) that each row updates.
    n_sats : int
        Number of satellites.
    dim : int
        State dimension of each owner's update (>= 3).
    u : ndarray, shape (m, 3)
        Each row's gradient on the owner's position (a unit line of sight, dimensionless).
    innovation : ndarray, shape (m,)
        Each row's innovation ``z - h`` [m].
    var : ndarray, shape (m,)
        Each row's noise variance [m^2].

    Returns
    -------
    PaddedRows
        ``sats`` (n_owners,), the owners in increasing order; ``order`` (m,), the stable
        sort of the rows by owner; ``row``, ``slot`` (m,), where the ``k``-th sorted row
        sits; ``H`` (n_owners, M, dim), ``y`` (n_owners, M) [m] and ``R`` (n_owners, M, M)
        [m^2, diagonal].
    """
    order = np.argsort(owner, kind="stable")
    o = owner[order]
    counts = np.bincount(o, minlength=n_sats)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    slot = np.arange(o.size) - starts[o]
    sats = np.flatnonzero(counts)
    row = np.searchsorted(sats, o)
    M = int(counts.max())
    H = np.zeros((sats.size, M, dim))
    H[row, slot, :3] = u[order]
    y = np.zeros((sats.size, M))
    y[row, slot] = innovation[order]
    R = np.zeros((sats.size, M, M))
    R[:, np.arange(M), np.arange(M)] = 1.0
    R[row, slot, slot] = var[order]
    return PaddedRows(sats=sats, order=order, row=row, slot=slot, H=H, y=y, R=R)


def joseph_update(x: FloatArray, P: FloatArray, H: FloatArray, y: FloatArray, R: FloatArray
                  ) -> tuple[FloatArray, FloatArray]:
    """Batched EKF update in Joseph form (the formula of filterpy's ``update``).

    Shapes ``x`` (..., d), ``P`` (..., d, d), ``H`` (..., m, d), innovation ``y`` (..., m),
    ``R`` (..., m, m).

    With ``S = H P H^T + R`` and ``K = P H^T S^-1``: ``x + K y`` and
    ``(I - K H) P (I - K H)^T + K R K^T``, symmetrised.  The leading dimensions ``...``
    broadcast (one update per satellite, all at once).

    Parameters
    ----------
    x : ndarray, shape (..., d)
        Prior states (the filters': [m, m/s], with clocks [m, m/s, m, m/s]).
    P : ndarray, shape (..., d, d)
        Their covariances, in the squares and products of those units.
    H : ndarray, shape (..., m, d)
        Measurement Jacobians (range rows: dimensionless).
    y : ndarray, shape (..., m)
        Innovations ``z - h(x)`` [m].
    R : ndarray, shape (..., m, m)
        Measurement noise covariances [m^2].

    Returns
    -------
    x : ndarray, shape (..., d)
        Posterior states.
    P : ndarray, shape (..., d, d)
        Posterior covariances (symmetric).

    References
    ----------
    filterpy's ``ExtendedKalmanFilter.update`` (https://github.com/rlabbe/filterpy), whose
    Joseph form this is; R. S. Bucy, P. D. Joseph, *Filtering for Stochastic Processes with
    Applications to Guidance*, Interscience, 1968.
    """
    Ht = np.swapaxes(H, -1, -2)
    PHt = P @ Ht
    S = H @ PHt + R
    K = np.swapaxes(np.linalg.solve(S, np.swapaxes(PHt, -1, -2)), -1, -2)
    x = x + (K @ y[..., None])[..., 0]
    IKH = np.eye(P.shape[-1]) - K @ H
    P = IKH @ P @ np.swapaxes(IKH, -1, -2) + K @ R @ np.swapaxes(K, -1, -2)
    return x, 0.5 * (P + np.swapaxes(P, -1, -2))


class JointEKF(ExtendedKalmanFilter):
    """Centralised EKF over all satellites of a range model (filterpy's ExtendedKalmanFilter).

    The state is satellite-major, ``[r_0, v_0, r_1, v_1, ...]`` (6 n).

    Parameters
    ----------
    model : RangeModel
        The ranges taken at every epoch (at most 400 satellites: the covariance is dense).
    q_m2_s3 : float
        White-acceleration intensity of the process noise [m^2/s^3] (>= 0).
    update_form : {"sparse", "filterpy"}
        How the Joseph-form update is evaluated (see the module docstring).
    rtol : float
        Tolerance of the prediction integrator.
    relinearise_s : float or None
        With ``Q = 0``: at ``relinearise_s * 2^j`` after the first epoch, re-run the filter
        over every range before the epoch, linearised along the current estimate propagated
        back (:meth:`relinearise`); None (default): never.
    """

    def __init__(self, model: RangeModel, *, q_m2_s3: float = 0.0,
                 update_form: str = "sparse", rtol: float = 1e-11,
                 relinearise_s: float | None = None) -> None:
        n = check_int("n_sats", model.n_sats, low=1, high=MAX_JOINT_SATS)
        if update_form not in UPDATE_FORMS:
            raise ParameterError(f"update_form = {update_form!r} is not one of "
                                 f"{', '.join(UPDATE_FORMS)}")
        super().__init__(dim_x=self.STATE * n, dim_z=1)
        self.model = model
        self.n_sats = n
        self.q = check_range("q_m2_s3", q_m2_s3, low=0.0, high=1.0, unit="m^2/s^3")
        self.update_form = update_form
        self.rtol = rtol
        self.relinearise_s = (None if relinearise_s is None else
                              check_range("relinearise_s", relinearise_s, low=0.0,
                                          low_inclusive=False, unit="s"))
        self.n_relinearised = 0

    STATE = 6  # entries per satellite

    def _transition(self, x: FloatArray, dt_s: float) -> tuple[FloatArray, FloatArray]:
        """The predicted states (n, STATE) and their STMs (n, STATE, STATE) over ``dt_s``."""
        return propagate_step(x, dt_s, rtol=self.rtol)

    def _process_noise(self, dt_s: float) -> FloatArray | None:
        """One satellite's process noise (STATE, STATE) over ``dt_s`` (``None``: none)."""
        return white_acceleration_q(dt_s, self.q) if self.q else None

    def predict_step(self, dt_s: float) -> None:
        """Nonlinear prediction of the state and ``Phi P Phi^T + Q`` with block-diagonal Phi."""
        n, d = self.n_sats, self.STATE
        x, Phi = self._transition(self.x.reshape(n, d), dt_s)
        self.x = x.ravel()
        self._predict_covariance(Phi, dt_s)
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()

    def _predict_covariance(self, Phi: FloatArray, dt_s: float) -> None:
        """``P <- Phi P Phi^T + Q`` with block-diagonal ``Phi`` (n, STATE, STATE)."""
        n, d = self.n_sats, self.STATE
        N = d * n
        # Phi P Phi^T = Phi (Phi P)^T for symmetric P, as two block-row products
        A = (Phi @ self.P.reshape(n, d, N)).reshape(N, N)
        P = (Phi @ np.ascontiguousarray(A.T).reshape(n, d, N)).reshape(N, N)
        Q = self._process_noise(dt_s)
        if Q is not None:
            idx = np.arange(n)
            P4 = P.reshape(n, d, n, d)
            P4[idx, :, idx, :] += Q
        self.P = 0.5 * (P + P.T)

    def update_epoch(self, k: int, meas: Measurements) -> None:
        """Update with all ranges of epoch ``k``."""
        n = self.n_sats
        rows = self.model.range_rows(k, self.x.reshape(n, 6)[:, :3])
        z, var = self.model.epoch_measurements(k, meas)
        if z.size == 0:
            return
        if self.update_form == "filterpy":
            H = rows.dense(n)
            self.update(z, lambda _x: H, lambda _x: rows.h_m, R=np.diag(var))
            return
        self._sparse_update(rows.sparse(n), z - rows.h_m, var)

    def _linearised(self, k: int, x: FloatArray, meas: Any
                    ) -> tuple[sp.csr_matrix, FloatArray, FloatArray]:
        """Jacobian (sparse), ``z - h(x)`` and variances of epoch ``k``'s measurements at the
        states ``x`` (n, STATE)."""
        rows = self.model.range_rows(k, x[:, :3])
        z, var = self.model.epoch_measurements(k, meas)
        return rows.sparse(self.n_sats), z - rows.h_m, var

    def _back_trajectory(self, k: int) -> tuple[FloatArray, FloatArray]:
        """The current estimate propagated back to every epoch ``0 ... k``: states (k + 1, n,
        STATE) and the step STMs (k, n, STATE, STATE) from epoch ``m`` to ``m + 1`` (orbits by
        :func:`~dyncrb.propagation.j2.propagate_back`, clocks by :meth:`_back_clocks`)."""
        from dyncrb.bounds.joint import step_transition_matrices
        from dyncrb.propagation.j2 import propagate_back

        n, d, t = self.n_sats, self.STATE, self.model.t_s
        x = self.x.reshape(n, d)
        ref = np.empty((k + 1, n, d))
        cum = np.zeros((k + 1, n, d, d))
        ref[..., :6], cum[..., :6, :6] = propagate_back(x[:, :6], t[:k + 1], rtol=self.rtol)
        if d > 6:
            self._back_clocks(ref, cum, x, t[:k + 1])
        return ref, step_transition_matrices(cum)

    def _back_clocks(self, ref: FloatArray, cum: FloatArray, x: FloatArray,
                     t: FloatArray) -> None:
        """Clock states along :meth:`_back_trajectory` (none here)."""
        raise AssertionError("no clock states")

    def relinearise(self, k: int, meas: Any, x0: FloatArray, P0: FloatArray) -> None:
        """Replace the predicted estimate and covariance at epoch ``k`` by those of the
        filter over epochs ``0 ... k - 1`` linearised along the current estimate propagated
        back (:meth:`_back_trajectory`): a linearised Kalman filter from the prior ``x0``,
        ``P0`` (n, STATE) and (n, STATE, STATE), whose rows and STMs are evaluated on that
        trajectory, not on the estimates of the time (kilometres off in the first minutes).
        With Q = 0 this is one Gauss-Newton step of the batch problem at the current
        estimate, so the first minutes' linearisation errors are not kept for ever.

        Parameters
        ----------
        k : int
            The epoch whose predicted estimate is replaced (``0 < k < n_times``).
        meas : Measurements or ClockMeasurements
            The trial's measurements (those before epoch ``k`` are used).
        x0 : ndarray, shape (n_sats, STATE)
            The prior estimates at ``t_s[0]``.
        P0 : ndarray, shape (n_sats, STATE, STATE) or (STATE, STATE)
            Their covariances.
        """
        n, d = self.n_sats, self.STATE
        ref, Phi = self._back_trajectory(k)
        P = np.zeros((n, d, n, d))
        P[np.arange(n), :, np.arange(n), :] = P0
        self.P = P.reshape(d * n, d * n)
        self.x = (x0 - ref[0]).ravel()  # the deviation from the reference
        dt = np.diff(self.model.t_s[:k + 1])
        for m in range(k):
            H, y, var = self._linearised(m, ref[m], meas)
            if y.size:
                self._sparse_update(H, y - H @ self.x, var)
            self.x = (Phi[m] @ self.x.reshape(n, d, 1)).ravel()
            self._predict_covariance(Phi[m], float(dt[m]))
        self.x = ref[k].ravel() + self.x
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()
        self.n_relinearised += 1

    def _sparse_update(self, H: sp.csr_matrix, y: FloatArray, var: FloatArray) -> None:
        """The Joseph-form update with sparse rows ``H`` (m, dim), innovation ``y`` and noise
        variances ``var`` (independent rows)."""
        P = self.P
        HP = np.asarray(H @ P)  # (m, dim); P is symmetric
        S = np.asarray(H @ HP.T) + np.diag(var)
        K = cho_solve(cho_factor(S, check_finite=False), HP, check_finite=False).T  # P H^T S^-1
        self.y = y
        self.x = self.x + K @ self.y
        X = P - K @ HP  # (I - K H) P
        XHt = np.asarray(H @ X.T).T  # (I - K H) P H^T
        P = X - (XHt - K * var) @ K.T  # (I-KH) P (I-KH)^T + K R K^T
        self.P = 0.5 * (P + P.T)
        self.K, self.S = K, S
        self.x_post, self.P_post = self.x.copy(), self.P.copy()

    def _check_inputs(self, x0: FloatArray, P0: FloatArray, meas: Any,
                      truth: FloatArray | None) -> tuple[FloatArray, FloatArray]:
        return check_run_inputs(self.model, x0, P0, meas, truth)

    def run(self, x0: FloatArray, P0: FloatArray, meas: Measurements, *,
            truth: FloatArray | None = None,
            progress: Callable[[int, int], None] | None = None,
            keep_covariance: bool = False) -> FilterRecord:
        """Filter all epochs from ``x0`` (n, STATE) with block-diagonal ``P0`` ((n,) STATE,
        STATE); ``keep_covariance`` keeps the joint covariance of the orbit states in
        :attr:`FilterRecord.cov`.  The record holds the orbit states ``[r, v]``; its NEES is
        that of all orbit states with their marginal covariance.

        ``STATE`` is 6 for :class:`JointEKF` (``[r, v]`` [m, m/s]) and 8 for
        :class:`ClockJointEKF` (``[r, v, c dt, c ddt/dt]`` [m, m/s, m, m/s]).  Each epoch
        after the first predicts (:meth:`predict_step`) and updates with the epoch's ranges
        (:meth:`update_epoch`).

        Parameters
        ----------
        x0 : ndarray, shape (n_sats, STATE)
            Initial estimates at ``t_s[0]`` (before the first epoch's ranges).
        P0 : ndarray, shape (n_sats, STATE, STATE) or (STATE, STATE)
            Their covariances (independent satellites; one for all if (STATE, STATE)).
        meas : Measurements
            The trial's ranges [m] (:class:`~dyncrb.measurement.clock.ClockMeasurements`
            for :class:`ClockJointEKF`).
        truth : ndarray, shape (n_times, n_sats, STATE), optional
            True states, for the error statistics only.
        progress : callable, optional
            Called as ``progress(done, total)`` after each epoch.
        keep_covariance : bool, default False
            Keep the joint covariance of the orbit states, (n_times, 6 n_sats, 6 n_sats), in
            :attr:`FilterRecord.cov`.

        Returns
        -------
        FilterRecord
            Orbit estimates (n_times, n_sats, 6) [m, m/s], squared position errors and
            ``tr P_pos`` [m^2] per satellite, and the joint NEES of the orbit states and of
            the positions (with ``truth``).

        Raises
        ------
        ParameterError
            If ``x0``, ``meas`` or ``truth`` does not match the model's shapes (or, with
            clocks, ``meas`` is not ClockMeasurements of the ranging mode).

        References
        ----------
        filterpy's ``ExtendedKalmanFilter`` (https://github.com/rlabbe/filterpy), whose
        Joseph-form ``update`` this filter uses or reproduces with sparse rows.
        """
        s = self.model
        n, d = self.n_sats, self.STATE
        x0, P0 = self._check_inputs(x0, P0, meas, truth)
        self.x = x0.ravel().copy()
        P = np.zeros((n, d, n, d))
        P[np.arange(n), :, np.arange(n), :] = P0
        self.P = P.reshape(d * n, d * n)
        orbit_truth = None if truth is None else truth[..., :6]
        rec = Recorder(s.t_s, n, orbit_truth, keep_covariance=keep_covariance)
        idx = np.arange(n)
        orb = (d * idx[:, None] + np.arange(6)).ravel()
        pos = (d * idx[:, None] + np.arange(3)).ravel()
        from dyncrb.estimation.distributed import relinearisation_epochs

        relin = set(relinearisation_epochs(s.t_s, self.relinearise_s, self.q))
        self.n_relinearised = 0
        for k in range(s.n_times):
            if k:
                self.predict_step(float(s.t_s[k] - s.t_s[k - 1]))
            if k in relin:
                self.relinearise(k, meas, x0, P0)
            self.update_epoch(k, meas)
            Pb = self.P.reshape(n, d, n, d)[idx, :6, idx, :6]
            P_orb = self.P if d == 6 else self.P[np.ix_(orb, orb)]
            rec.record(k, self.x.reshape(n, d)[:, :6], Pb, self._joint_nees(P_orb, pos),
                       P_joint=P_orb)
            if progress is not None:
                progress(k + 1, s.n_times)
        return rec.result(n)

    def _joint_nees(self, P_orb: FloatArray, pos: IntArray
                    ) -> Callable[[FloatArray], tuple[float, float]]:
        def nees(e: FloatArray) -> tuple[float, float]:
            ef = e.ravel()
            full = float(ef @ cho_solve(cho_factor(P_orb, check_finite=False), ef,
                                          check_finite=False))
            ep = e[:, :3].ravel()
            return full, float(ep @ cho_solve(cho_factor(self.P[np.ix_(pos, pos)]), ep))
        return nees


class ClockJointEKF(JointEKF):
    """Centralised EKF over the 8-states ``[r, v, c dt, c ddt/dt]`` of all satellites, for
    ranges taken in a ranging mode (:class:`~dyncrb.measurement.clock.ClockRangeModel`).

    Orbits predict as :class:`JointEKF` (two-body + J2, white acceleration ``q``); every clock
    follows the two-state model of ``clock`` (:class:`~dyncrb.clocks.ClockModel`: transition
    ``[[1, dt], [0, 1]]``, its exact process noise in range units), independently of the
    others.  Updates are the Joseph form with the mode's rows (clock entries ``+-1``; the
    model is linear in the clocks).  The record holds the orbit states.

    Parameters
    ----------
    model : RangeModel
        The links, their activity, the stations and the noise (at most 400 satellites).
    clock : ClockModel
        Every satellite's oscillator.
    ranging : {"synchronised", "two_way", "one_way", "dual_one_way"}
        How the ranges are taken (:mod:`dyncrb.measurement.clock`).
    q_m2_s3, rtol
        As :class:`JointEKF`.
    """

    STATE = 8

    def __init__(self, model: RangeModel, clock: ClockModel, ranging: str, *,
                 q_m2_s3: float = 0.0, rtol: float = 1e-11,
                 relinearise_s: float | None = None) -> None:
        super().__init__(model, q_m2_s3=q_m2_s3, rtol=rtol, relinearise_s=relinearise_s)
        self.clock = clock
        self.ranging = ClockRangeModel(model, ranging)

    def _linearised(self, k: int, x: FloatArray, meas: Any
                    ) -> tuple[sp.csr_matrix, FloatArray, FloatArray]:
        rows = self.ranging.rows(k, x)
        return rows.H, self.ranging.epoch_measurements(k, meas) - rows.h_m, rows.var_m2

    def _back_clocks(self, ref: FloatArray, cum: FloatArray, x: FloatArray,
                     t: FloatArray) -> None:
        """The clocks back along the two-state model's mean: ``c dt(t_m) = c dt(t_k) -
        c ddt/dt (t_k - t_m)``, drift constant; transition ``[[1, -tau], [0, 1]]``."""
        tau = t[-1] - t
        ref[:, :, 6] = x[None, :, 6] - tau[:, None] * x[None, :, 7]
        ref[:, :, 7] = x[None, :, 7]
        Phc = np.broadcast_to(np.eye(2), (tau.size, 2, 2)).copy()
        Phc[:, 0, 1] = -tau
        cum[:, :, 6:, 6:] = Phc[:, None]

    def _transition(self, x: FloatArray, dt_s: float) -> tuple[FloatArray, FloatArray]:
        return propagate_clock_step(x, dt_s, self.clock, rtol=self.rtol)

    def _process_noise(self, dt_s: float) -> FloatArray | None:
        return state_process_noise(dt_s, self.q, self.clock)

    def update_epoch(self, k: int, meas: ClockMeasurements) -> None:  # type: ignore[override]
        """Update with all measurements of epoch ``k``."""
        rows = self.ranging.rows(k, self.x.reshape(self.n_sats, 8))
        z = self.ranging.epoch_measurements(k, meas)
        if z.size:
            self._sparse_update(rows.H, z - rows.h_m, rows.var_m2)

    def _check_inputs(self, x0: FloatArray, P0: FloatArray, meas: Any,
                      truth: FloatArray | None) -> tuple[FloatArray, FloatArray]:
        return check_clock_run_inputs(self.ranging, x0, P0, meas, truth)


__all__ = [
    "MAX_JOINT_SATS",
    "NEIGHBOUR_MODES",
    "UPDATE_FORMS",
    "ClockJointEKF",
    "ClockLocalEKF",
    "FilterRecord",
    "JointEKF",
    "LocalEKF",
    "PaddedRows",
    "check_clock_run_inputs",
    "joseph_update",
    "padded_rows",
    "propagate_step",
]

"""Factor-graph smoothers with gtsam: batch Gauss-Newton over the span (``fg-batch``) and an
incremental fixed-lag smoother (``fg-incremental``, iSAM2; see :func:`incremental_smoother`).

Design
------
gtsam's nonlinear optimisers call a Python ``CustomFactor`` once per factor and iteration;
with ~10^5 range factors per orbit that callback overhead dominates (measured in
``studies/benchmark_estimators.py``).  dyncrb therefore linearises *all* factors at once with
numpy (ranges, station ranges, dynamics through the STMs, prior) and hands gtsam the
whitened **linear** factors (``JacobianFactor``) to solve: gtsam does what it is best at, the
sparse elimination (COLAMD ordering, multifrontal Cholesky, QR where Cholesky fails) of the
Gauss-Newton system, and Python does one vectorised linearisation per iteration.  Steps are halved while the cost does not
decrease (a backtracking Gauss-Newton).

Two parametrisations:

* ``q = 0`` (deterministic dynamics): the unknowns are the initial states ``x_0`` of all
  satellites (6 n), every epoch's state being ``x_k = phi_k(x_0)``; a range at epoch k has the
  Jacobian ``u^T Phi_k(x_0)[:3]`` on each end.  All ranges of one link over the span make one
  factor (two keys), all station ranges of a satellite one factor (one key).
* ``q > 0``: the unknowns are the states of every satellite at every epoch (keys
  ``k n + i``), with dynamics factors ``Q^{-1/2} (x_{k+1} - f(x_k))`` (Jacobians
  ``[-Q^{-1/2} Phi, Q^{-1/2}]``), one range factor per link and epoch and the prior on ``x_0``.

Gauge: every graph carries the prior on ``x_0``, so anchorless graphs are well posed (the
rotation about the Earth's axis is held by the prior instead of making the system
indeterminate).

Covariances (for the NEES): for ``q = 0`` the inverse Gauss-Newton Hessian of ``x_0`` from
gtsam (``GaussianFactorGraph.hessian``) mapped through the STMs; for ``q > 0`` the smoothed
information of every epoch from the two-filter recursion of
:mod:`dyncrb.bounds.smoothing`, evaluated with the smoother's own final linearisation.
"""

from __future__ import annotations

from typing import Any

import gtsam
import numpy as np
from scipy.linalg import cho_factor, cho_solve

from dyncrb._typing import FloatArray, IntArray
from dyncrb._validation import ParameterError
from dyncrb.bounds.pcrb import white_acceleration_q
from dyncrb.measurement.model import Measurements, RangeModel, range_geometry
from dyncrb.montecarlo.estimators import (
    FilterRecord,
    block_diagonal,
    check_run_inputs,
    nees_blocks,
    quadratic_form,
)
from dyncrb.propagation.j2 import propagate_numerical

SMOOTHERS = ("fg-batch", "fg-incremental")


def _error_arrays(X: FloatArray, truth: FloatArray | None
                  ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray | None]:
    """Squared position errors (NaN without truth), empty NEES series, and the errors."""
    n_t, n = X.shape[:2]
    E = None if truth is None else X - truth
    pos_err2 = np.full((n_t, n), np.nan) if E is None else np.sum(E[..., :3] ** 2, axis=-1)
    return pos_err2, np.full(n_t, np.nan), np.full(n_t, np.nan), E


def _unit(m: int) -> Any:
    return gtsam.noiseModel.Unit.Create(m)


def _groups(keys: np.ndarray) -> list[np.ndarray]:
    """Row indices grouped by equal ``keys`` (stable)."""
    order = np.argsort(keys, kind="stable")
    bounds = np.flatnonzero(np.diff(keys[order])) + 1
    return np.split(order, bounds)


class _BatchProblem:
    """What both batch parametrisations share: the ranges' residuals and the prior factors."""

    def __init__(self, model: RangeModel, meas: Measurements, x_prior: FloatArray,
                 P0: FloatArray, rtol: float) -> None:
        self.s, self.n, self.rtol = model, model.n_sats, rtol
        self.x_prior = x_prior
        self.Linv = np.linalg.inv(np.linalg.cholesky(P0))
        self.k_l, self.l_l = np.nonzero(model.link_active)
        self.z_l = meas.isl_m[self.k_l, self.l_l]
        self.z_g = meas.gs_m

    def link_residuals(self, r: FloatArray) -> tuple[IntArray, IntArray, FloatArray,
                                                     FloatArray, float]:
        """Ends ``i, j``, unit vectors ``u = (r_i - r_j) / h`` (the gradient at ``r_i``),
        whitened residuals and their cost of every link range taken, at positions ``r``
        (n_t, n, 3)."""
        s = self.s
        i, j = s.links[self.l_l, 0], s.links[self.l_l, 1]
        _, _, h, u = s.link_geometry(r)  # in the order of (k_l, l_l)
        b = (self.z_l - h) / s.sigma_m
        return i, j, u, b, float(b @ b)

    def station_residuals(self, r: FloatArray) -> tuple[FloatArray, FloatArray, float]:
        """Unit vectors (station to satellite), whitened residuals and their cost."""
        s = self.s
        hg, ug = s.station_geometry(r)
        bg = (self.z_g - hg) / s.sigma_gs_m
        return ug, bg, float(bg @ bg)

    def add_prior(self, g: gtsam.GaussianFactorGraph, x0: FloatArray) -> float:
        """Whitened prior factors on the initial states (keys 0 ... n - 1); their cost."""
        bp = (self.x_prior - x0) @ self.Linv.T
        u6 = _unit(6)
        for k in range(self.n):
            g.add(gtsam.JacobianFactor(k, self.Linv, bp[k], u6))
        return float(np.sum(bp * bp))


class _Q0Problem(_BatchProblem):
    """Batch least squares over the initial states (deterministic dynamics)."""

    def __init__(self, model: RangeModel, meas: Measurements, x_prior: FloatArray,
                 P0: FloatArray, rtol: float) -> None:
        super().__init__(model, meas, x_prior, P0, rtol)
        self.link_rows = _groups(self.l_l)
        self.gs_rows = _groups(model.gs_sat) if model.gs_sat.size else []

    def trajectory(self, x0: FloatArray) -> Any:
        return propagate_numerical(x0[:, :3], x0[:, 3:], self.s.t_s, rtol=self.rtol,
                                   with_stm=True)

    def linearise(self, x0: FloatArray) -> tuple[gtsam.GaussianFactorGraph, float]:
        s = self.s
        tr = self.trajectory(x0)
        r, Phi = tr.r_m, tr.stm
        g = gtsam.GaussianFactorGraph()
        i, j, u, b, cost = self.link_residuals(r)
        Ai = np.einsum("mc,mcd->md", u, Phi[self.k_l, i, :3, :]) / s.sigma_m
        Aj = -np.einsum("mc,mcd->md", u, Phi[self.k_l, j, :3, :]) / s.sigma_m
        L = s.links
        for rows in self.link_rows:  # one factor per link: all its epochs
            li = int(self.l_l[rows[0]])
            g.add(gtsam.JacobianFactor(int(L[li, 0]), Ai[rows], int(L[li, 1]), Aj[rows],
                                       b[rows], _unit(rows.size)))
        if self.gs_rows:
            ug, bg, cg = self.station_residuals(r)
            cost += cg
            ks = s.gs_sat
            Ag = np.einsum("mc,mcd->md", ug, Phi[s.gs_t, ks, :3, :]) / s.sigma_gs_m
            for rows in self.gs_rows:  # one factor per satellite: all its station ranges
                g.add(gtsam.JacobianFactor(int(ks[rows[0]]), Ag[rows], bg[rows],
                                           _unit(rows.size)))
        return g, cost + self.add_prior(g, x0)


def _solve(g: gtsam.GaussianFactorGraph) -> gtsam.VectorValues:
    """gtsam's multifrontal solution (COLAMD): Cholesky, or QR where Cholesky fails.

    The whitened system spans ~11 orders of magnitude (a 1 km prior against 10 s of process
    noise), where Cholesky can report an indeterminate system; QR is ~9x slower on the
    space-time graph (measured: 2.3 s against 20 s for 60 epochs of Walker 12 x 10).
    """
    try:
        return g.optimize()  # default elimination: EliminatePreferCholesky
    except RuntimeError:
        return g.optimize(gtsam.EliminateQR)


def _gauss_newton(lin: Any, x: FloatArray, *, max_iter: int, tol_m: float
                  ) -> tuple[FloatArray, gtsam.GaussianFactorGraph, int]:
    """Backtracking Gauss-Newton: ``lin(x) -> (linear graph, cost)``; the update is gtsam's
    solution of the linear graph, keyed 0 ... x.size / 6 - 1 in ``x``'s row order.

    It stops when the largest position step is below ``tol_m`` [m], or when the next one is:
    after a step that contracted (``s_k < s_{k-1} / 10``), the next is estimated as
    ``s_k^2 / s_{k-1}`` (the observed rate applied once more; Gauss-Newton converges
    quadratically on these small-residual problems, so the estimate is pessimistic).  Over the
    Walker 12 x 10 orbit this saves the space-time smoother its third elimination: its steps
    were 338 m, 0.082 m and 2.8e-6 m (measured).
    """
    g, cost = lin(x)
    shape = x.shape
    keys = list(range(int(np.prod(shape[:-1]))))
    prev = np.inf
    for it in range(1, max_iter + 1):
        delta = np.asarray(_solve(g).vector(keys)).reshape(shape)
        step = 1.0
        while True:
            x_new = x + step * delta
            g_new, cost_new = lin(x_new)
            if cost_new <= cost * (1 + 1e-12) or step < 1e-3:
                break
            step *= 0.5
        x, g, cost = x_new, g_new, cost_new
        size = float(np.max(np.abs(step * delta[..., :3])))
        if size < tol_m or (it > 1 and size < 0.1 * prev and size * size / prev < tol_m):
            return x, g, it
        prev = size
    return x, g, max_iter


def batch_smoother_q0(model: RangeModel, x0: FloatArray, P0: FloatArray,
                      meas: Measurements, *, truth: FloatArray | None = None,
                      rtol: float = 1e-11, max_iter: int = 10, tol_m: float = 1e-4,
                      covariance: bool = True, keep_covariance: bool = False) -> FilterRecord:
    """Batch smoother with deterministic dynamics (see the module docstring).

    ``covariance=False`` skips the covariances (a dense 6n x 6n inverse) and the NEES;
    ``keep_covariance`` keeps every epoch's joint covariance ``Phi_k P_init Phi_k^T`` in the
    record, ``P_init`` the inverse Gauss-Newton Hessian of the initial states.

    The unknowns are the initial states of all satellites; backtracking Gauss-Newton
    iterations, each a numpy linearisation of all ranges through the STMs and a gtsam
    elimination of the whitened linear factors, run from ``x0``.  The estimate at epoch
    ``k`` is the flow of the solution, ``phi_k(x_0)``.

    Parameters
    ----------
    model : RangeModel
        The ranges taken at every epoch and their noise.
    x0 : ndarray, shape (n_sats, 6)
        Prior mean of the initial states [m, m/s] at ``t_s[0]``, also the first
        linearisation point.
    P0 : ndarray, shape (6, 6)
        Prior covariance of every satellite's initial state [m^2, m^2/s, m^2/s^2] (positive
        definite; the same for all).
    meas : Measurements
        The trial's ranges [m] (``isl_m`` (n_times, n_links), ``gs_m`` (n_vis,)); not
        checked against ``model``.
    truth : ndarray, shape (n_times, n_sats, 6), optional
        True states [m, m/s], for the error statistics only.
    rtol : float, default 1e-11
        Relative tolerance of the integrator of the trajectory and its STMs.
    max_iter : int, default 10
        Largest number of Gauss-Newton iterations.
    tol_m : float, default 1e-4
        Stop when the largest position step (of any initial state) is below this [m], or
        the next is predicted to be.
    covariance : bool, default True
        Compute the covariances and the NEES (``False``: ``trace_pos`` and the NEES are NaN).
    keep_covariance : bool, default False
        Keep every epoch's joint covariance, (n_times, 6 n_sats, 6 n_sats), in
        :attr:`~dyncrb.montecarlo.estimators.FilterRecord.cov` (with ``covariance`` only).

    Returns
    -------
    FilterRecord
        Smoothed estimates (n_times, n_sats, 6) [m, m/s], squared position errors and
        ``tr P_pos`` [m^2] per satellite, and the joint NEES of the states and the positions
        (NaN without ``truth``).

    References
    ----------
    F. Dellaert, M. Kaess, "Factor graphs for robot perception", Foundations and Trends in
    Robotics 6 (2017) 1-139 (Gauss-Newton on a factor graph by sparse elimination, as gtsam
    does it).
    """
    n = model.n_sats
    pb = _Q0Problem(model, meas, x0, P0, rtol)
    x, g, _ = _gauss_newton(pb.linearise, x0.copy(), max_iter=max_iter, tol_m=tol_m)
    if not covariance:
        X = pb.trajectory(x).states()
        pos_err2, nees, nees_pos, _ = _error_arrays(X, truth)
        return FilterRecord(t_s=model.t_s, x=X, pos_err2=pos_err2,
                            trace_pos=np.full(pos_err2.shape, np.nan), nees=nees,
                            nees_pos=nees_pos, dof=6 * n, dof_pos=3 * n)
    Lam, _ = g.hessian()  # keys 0 ... n - 1 in order
    P_init = np.linalg.inv(Lam)
    tr = pb.trajectory(x)
    Phi = tr.stm
    X = tr.states()
    n_t = X.shape[0]
    idx = np.arange(n)
    P4 = P_init.reshape(n, 6, n, 6)
    Pd = P4[idx, :, idx, :]
    blocks = Phi @ Pd[None] @ np.swapaxes(Phi, -1, -2)  # (n_t, n, 6, 6)
    pos_err2, nees, nees_pos, E = _error_arrays(X, truth)
    nees_max = np.full(n_t, np.nan)
    if E is not None:
        for k in range(n_t):
            nees_max[k] = quadratic_form(E[k, :, :3], blocks[k, :, :3, :3]).max()
            y = np.linalg.solve(Phi[k], E[k][..., None])[..., 0].ravel()  # Phi^-1 e
            nees[k] = float(y @ Lam @ y)
            Bp = np.einsum("iab,ibjc->iajc", Phi[k, :, :3, :], P4)
            Pp = np.einsum("iajc,jdc->iajd", Bp, Phi[k, :, :3, :]).reshape(3 * n, 3 * n)
            ep = E[k, :, :3].ravel()
            nees_pos[k] = float(ep @ cho_solve(cho_factor(Pp, check_finite=False), ep,
                                               check_finite=False))
    cov = None
    if keep_covariance:
        Phi_d = block_diagonal(Phi)  # (n_t, 6n, 6n)
        cov = Phi_d @ P_init @ np.swapaxes(Phi_d, -1, -2)
    return FilterRecord(t_s=model.t_s, x=X, pos_err2=pos_err2,
                        trace_pos=np.trace(blocks[..., :3, :3], axis1=-2, axis2=-1),
                        nees=nees, nees_pos=nees_pos, dof=6 * n, dof_pos=3 * n, cov=cov,
                        nees_pos_max=nees_max)


class _SpaceTimeProblem(_BatchProblem):
    """Batch least squares over every epoch's states with white-acceleration process noise."""

    def __init__(self, model: RangeModel, meas: Measurements, x_prior: FloatArray,
                 P0: FloatArray, q: float, rtol: float) -> None:
        super().__init__(model, meas, x_prior, P0, rtol)
        dt = np.diff(model.t_s)
        if np.ptp(dt) > 1e-9 * dt[0]:
            raise ParameterError("fg-batch with q > 0 needs a uniform time grid")
        self.dt = float(dt[0])
        self.W = np.linalg.inv(np.linalg.cholesky(white_acceleration_q(self.dt, q)))
        self.last: tuple[FloatArray | None, FloatArray | None] = (None, None)

    def step(self, X: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Flow and STM of one step from every epoch but the last, (n_t - 1, n, 6[, 6])."""
        n_t, n = X.shape[:2]
        flat = X[:-1].reshape(-1, 6)
        tr = propagate_numerical(flat[:, :3], flat[:, 3:], np.array([0.0, self.dt]),
                                 rtol=self.rtol, with_stm=True)
        f = np.concatenate([tr.r_m[-1], tr.v_m_s[-1]], axis=-1).reshape(n_t - 1, n, 6)
        return f, tr.stm[-1].reshape(n_t - 1, n, 6, 6)

    def range_factors(self, X: FloatArray, g: gtsam.GaussianFactorGraph) -> float:
        """Add the linearised range factors at states ``X`` to ``g``; returns their cost."""
        s, n = self.s, self.n
        r = X[..., :3]
        i, j, u, b, cost = self.link_residuals(r)
        u1 = _unit(1)
        ki = self.k_l * n + i
        kj = self.k_l * n + j
        A = np.zeros((u.shape[0], 1, 6))
        A[:, 0, :3] = u / s.sigma_m
        for m in range(u.shape[0]):  # gtsam's Python API builds one factor per call
            g.add(gtsam.JacobianFactor(int(ki[m]), A[m], int(kj[m]), -A[m], b[m:m + 1], u1))
        if s.gs_t.size:
            ug, bg, cg = self.station_residuals(r)
            cost += cg
            Ag = np.zeros((ug.shape[0], 1, 6))
            Ag[:, 0, :3] = ug / s.sigma_gs_m
            key = s.gs_t * n + s.gs_sat
            for m in range(key.size):
                g.add(gtsam.JacobianFactor(int(key[m]), Ag[m], bg[m:m + 1], u1))
        return cost

    def linearise(self, X: FloatArray) -> tuple[gtsam.GaussianFactorGraph, float]:
        n = self.n
        n_t = X.shape[0]
        g = gtsam.GaussianFactorGraph()
        f, Phi = self.step(X)
        self.last = (X, Phi)  # the STMs at the last linearisation point, for the covariances
        e = np.einsum("ab,kib->kia", self.W, X[1:] - f)  # whitened dynamics residual
        A0 = -np.einsum("ab,kibc->kiac", self.W, Phi)
        cost = float(np.sum(e * e))
        u6 = _unit(6)
        for k in range(n_t - 1):
            for i in range(n):
                g.add(gtsam.JacobianFactor(k * n + i, A0[k, i], (k + 1) * n + i, self.W,
                                           -e[k, i], u6))
        cost += self.range_factors(X, g)
        return g, cost + self.add_prior(g, X[0])


def batch_smoother_spacetime(model: RangeModel, x0: FloatArray, P0: FloatArray,
                             meas: Measurements, *, q_m2_s3: float,
                             truth: FloatArray | None = None, rtol: float = 1e-11,
                             max_iter: int = 10, tol_m: float = 1e-4,
                             covariance: bool = True, keep_covariance: bool = False
                             ) -> FilterRecord:
    """Batch smoother with process noise over every epoch's states (module docstring).

    ``covariance=False`` skips the smoothed covariances (dense, ``O((6n)^3)`` per epoch) and
    the NEES; ``keep_covariance`` keeps every epoch's smoothed covariance (the inverse of the
    smoothed information) in the record.

    The unknowns are every satellite's state at every epoch, tied by dynamics factors with
    the white-acceleration ``Q`` of one step; Gauss-Newton starts from the deterministic fit
    (:func:`batch_smoother_q0` to 1 m) of the same ranges.  The covariances are those of the
    two-filter recursion of :func:`~dyncrb.bounds.smoothing.smoothed_information_pass` at the
    smoother's final linearisation.

    Parameters
    ----------
    model : RangeModel
        The ranges taken at every epoch and their noise (a uniform time grid).
    x0 : ndarray, shape (n_sats, 6)
        Prior mean of the initial states [m, m/s] at ``t_s[0]``, also the first
        linearisation point of the deterministic fit.
    P0 : ndarray, shape (6, 6)
        Prior covariance of every satellite's initial state [m^2, m^2/s, m^2/s^2].
    meas : Measurements
        The trial's ranges [m]; not checked against ``model``.
    q_m2_s3 : float
        White-acceleration intensity of the dynamics factors [m^2/s^3] (> 0: ``Q`` must be
        positive definite).
    truth : ndarray, shape (n_times, n_sats, 6), optional
        True states [m, m/s], for the error statistics only.
    rtol : float, default 1e-11
        Relative tolerance of the integrator.
    max_iter : int, default 10
        Largest number of Gauss-Newton iterations (of each of the two fits).
    tol_m : float, default 1e-4
        Stop when the largest position step is below this [m], or the next is predicted to
        be.
    covariance : bool, default True
        Compute the smoothed covariances and the NEES (``False``: ``trace_pos`` and the
        NEES are NaN).
    keep_covariance : bool, default False
        Keep every epoch's smoothed joint covariance, (n_times, 6 n_sats, 6 n_sats), in
        :attr:`~dyncrb.montecarlo.estimators.FilterRecord.cov` (with ``covariance`` only).

    Returns
    -------
    FilterRecord
        Smoothed estimates (n_times, n_sats, 6) [m, m/s], squared position errors and
        ``tr P_pos`` [m^2] per satellite, and the joint NEES (NaN without ``truth``).

    Raises
    ------
    ParameterError
        If the model's time grid is not uniform.

    References
    ----------
    F. Dellaert, M. Kaess, "Factor graphs for robot perception", Foundations and Trends in
    Robotics 6 (2017) 1-139.
    """
    from dyncrb.bounds.smoothing import smoothed_information_pass

    n = model.n_sats
    pb = _SpaceTimeProblem(model, meas, x0, P0, q_m2_s3, rtol)
    # initial guess: the deterministic (q = 0) fit of the same ranges, a cheap problem over
    # the initial states only; from it Gauss-Newton needs few space-time iterations, each a
    # full elimination of the space-time graph (two over the Walker 12 x 10 orbit, measured,
    # the second certified by the ratio test of _gauss_newton)
    q0 = _Q0Problem(model, meas, x0, P0, rtol)
    x_init, _, _ = _gauss_newton(q0.linearise, x0.copy(), max_iter=max_iter, tol_m=1.0)
    init = q0.trajectory(x_init).states()
    X, _, _ = _gauss_newton(pb.linearise, init, max_iter=max_iter, tol_m=tol_m)
    n_t = X.shape[0]
    pos_err2, nees, nees_pos, E = _error_arrays(X, truth)
    trace_pos = np.full((n_t, n), np.nan)
    if not covariance:
        return FilterRecord(t_s=model.t_s, x=X, pos_err2=pos_err2, trace_pos=trace_pos,
                            nees=nees, nees_pos=nees_pos, dof=6 * n, dof_pos=3 * n)
    Phi = pb.last[1] if pb.last[0] is X else pb.step(X)[1]
    G = np.linalg.cholesky(white_acceleration_q(pb.dt, q_m2_s3))
    idx = np.arange(n)
    cov = np.empty((n_t, 6 * n, 6 * n)) if keep_covariance else None
    nees_max = np.full(n_t, np.nan)

    def on_epoch(k: int, Js: FloatArray, P_pos: FloatArray) -> None:
        own = P_pos.reshape(n, 3, n, 3)[idx, :, idx, :]
        trace_pos[k] = np.trace(own, axis1=-2, axis2=-1)
        if cov is not None:
            cov[k] = np.linalg.inv(Js)
        if E is None:
            return
        nees_max[k] = quadratic_form(E[k, :, :3], own).max()
        ef = E[k].ravel()
        nees[k] = float(ef @ Js @ ef)
        ep = E[k, :, :3].ravel()
        nees_pos[k] = float(ep @ cho_solve(cho_factor(P_pos, check_finite=False), ep,
                                           check_finite=False))

    smoothed_information_pass(model, X[..., :3], Phi, on_epoch, G_sat=G,
                              J0_diag=np.broadcast_to(np.linalg.inv(P0), (n, 6, 6)))
    return FilterRecord(t_s=model.t_s, x=X, pos_err2=pos_err2, trace_pos=trace_pos, nees=nees,
                        nees_pos=nees_pos, dof=6 * n, dof_pos=3 * n, cov=cov,
                        nees_pos_max=nees_max)


def _range_error(z: float, station: np.ndarray | None = None) -> Any:
    """CustomFactor error ``h - z`` of a range between two Vector6 keys (or key and station)."""
    def err(f: Any, v: Any, H: Any) -> FloatArray:
        keys = f.keys()
        a = v.atVector(keys[0])
        b = station if station is not None else v.atVector(keys[1])[:3]
        d, g = range_geometry(a[:3], b)
        h = float(d)
        if H is not None:
            u = np.zeros((1, 6))
            u[0, :3] = g
            H[0] = u
            if station is None:
                H[1] = -u
        return np.array([h - z])
    return err


def incremental_smoother(model: RangeModel, x0: FloatArray, P0: FloatArray,
                         meas: Measurements, *, q_m2_s3: float,
                         truth: FloatArray | None = None, lag_epochs: int = 6,
                         rtol: float = 1e-11, relinearize_threshold: float = 0.01,
                         keep_covariance: bool = False) -> FilterRecord:
    """Incremental fixed-lag smoother (gtsam ``IncrementalFixedLagSmoother``, iSAM2).

    Each epoch adds, for every satellite, its state key ``k n + i`` initialised by propagating
    the previous estimate; a dynamics factor linearised there (the flow over one 10 s step is
    linear to micrometres for kilometre deviations, so it enters as a ``LinearContainerFactor``
    evaluated in C++); and the epoch's ranges as Python ``CustomFactor``s (few per epoch, so
    their callback cost stays small).  States older than ``lag_epochs`` are marginalised.  The
    estimate reported at epoch k is the newest state, a filtering estimate, with each
    satellite's marginal covariance from iSAM2 (its NEES is the sum of the satellites' 6-dof
    NEES).  Needs ``q > 0``: with deterministic dynamics the dynamics factors have no noise.
    ``keep_covariance`` keeps the block-diagonal of those marginals in the record.

    The step ``dt``, of the process noise and of the lag, is the model's (a uniform grid,
    checked).  iSAM2 factorises by QR.

    Parameters
    ----------
    model : RangeModel
        The ranges taken at every epoch and their noise.
    x0 : ndarray, shape (n_sats, 6)
        Prior mean of the initial states [m, m/s] at ``t_s[0]`` (the first epoch's
        estimate before its ranges).
    P0 : ndarray, shape (6, 6)
        Prior covariance of every satellite's initial state [m^2, m^2/s, m^2/s^2].
    meas : Measurements
        The trial's ranges [m]; not checked against ``model``.
    q_m2_s3 : float
        White-acceleration intensity of the dynamics factors [m^2/s^3] (> 0).
    truth : ndarray, shape (n_times, n_sats, 6), optional
        True states [m, m/s], for the error statistics only.
    lag_epochs : int, default 6
        Epochs kept in the smoother before marginalisation (a lag of
        ``(lag_epochs + 0.5) dt`` seconds).
    rtol : float, default 1e-11
        Relative tolerance of the one-step prediction integrator.
    relinearize_threshold : float, default 0.01
        iSAM2's relinearisation threshold (``ISAM2Params.setRelinearizeThreshold``): a
        variable is relinearised when its update exceeds it (in the state's units, m and
        m/s).
    keep_covariance : bool, default False
        Keep the block-diagonal of the marginal covariances, (n_times, 6 n_sats,
        6 n_sats), in :attr:`~dyncrb.montecarlo.estimators.FilterRecord.cov`.

    Returns
    -------
    FilterRecord
        The newest state of every epoch (n_times, n_sats, 6) [m, m/s], squared position
        errors and ``tr P_pos`` [m^2], and the NEES (sums of the satellites' 6-dof and 3-dof
        NEES; NaN without ``truth``).

    Raises
    ------
    ParameterError
        For ``q_m2_s3 <= 0``, or a time grid that is not uniform.

    References
    ----------
    M. Kaess, H. Johannsson, R. Roberts, V. Ila, J. J. Leonard, F. Dellaert, "iSAM2:
    Incremental smoothing and mapping using the Bayes tree", Int. J. Robotics Research 31
    (2012) 216-235.
    """
    from dyncrb.estimation.ekf import propagate_step

    if q_m2_s3 <= 0.0:
        raise ParameterError("fg-incremental needs process noise (q > 0); use fg-batch for "
                             "q = 0")
    s = model
    n, n_t = s.n_sats, s.n_times
    steps = np.diff(s.t_s)
    if steps.size and np.ptp(steps) > 1e-9 * steps[0]:
        raise ParameterError("fg-incremental needs a uniform time grid (its process noise and "
                             "lag use one step)")
    dt = float(steps[0]) if steps.size else 1.0
    params = gtsam.ISAM2Params()
    params.setRelinearizeThreshold(relinearize_threshold)
    params.setFactorization("QR")  # the whitened system spans ~10 orders of magnitude
    smoother = gtsam.IncrementalFixedLagSmoother(lag_epochs * dt + 0.5 * dt, params)
    W = np.linalg.inv(np.linalg.cholesky(white_acceleration_q(dt, q_m2_s3)))
    prior_noise = gtsam.noiseModel.Gaussian.Covariance(np.asarray(P0, dtype=float))
    n_isl = gtsam.noiseModel.Isotropic.Sigma(1, s.sigma_m)
    n_gs = gtsam.noiseModel.Isotropic.Sigma(1, s.sigma_gs_m)
    u6 = _unit(6)
    X = np.empty((n_t, n, 6))
    Pb = np.empty((n_t, n, 6, 6))
    x = np.asarray(x0, dtype=float).copy()
    for k in range(n_t):
        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        stamps = {}
        if k == 0:
            pred = x
            for i in range(n):
                graph.add(gtsam.PriorFactorVector(i, pred[i], prior_noise))
        else:
            pred, Phi = propagate_step(x, dt, rtol=rtol)
            for i in range(n):
                a, b = (k - 1) * n + i, k * n + i
                lin = gtsam.Values()
                lin.insert(a, x[i])
                lin.insert(b, pred[i])
                jf = gtsam.JacobianFactor(a, -W @ Phi[i], b, W, np.zeros(6), u6)
                graph.add(gtsam.LinearContainerFactor(jf, lin))
        for i in range(n):
            values.insert(k * n + i, pred[i])
            stamps[k * n + i] = float(s.t_s[k])
        a_idx, gs_sat, gs_pos = s.epoch(k)
        for li in a_idx:
            i, j = s.links[li]
            graph.add(gtsam.CustomFactor(n_isl, [int(k * n + j), int(k * n + i)],
                                         _range_error(float(meas.isl_m[k, li]))))
        z_gs = meas.gs_m[s.gs_offsets[k]:s.gs_offsets[k + 1]]
        for sat, pos, z in zip(gs_sat, gs_pos, z_gs, strict=True):
            graph.add(gtsam.CustomFactor(n_gs, [int(k * n + sat)], _range_error(float(z), pos)))
        smoother.update(graph, values, stamps)
        est = smoother.calculateEstimate()
        x = np.array([est.atVector(k * n + i) for i in range(n)])
        X[k] = x
        Pb[k] = np.array([smoother.marginalCovariance(k * n + i) for i in range(n)])
    pos_err2, nees, nees_pos, E = _error_arrays(X, truth)
    nees_max = np.full(X.shape[0], np.nan)
    if E is not None:
        full, pos = nees_blocks(E, Pb)
        nees, nees_pos, nees_max = full.sum(axis=1), pos.sum(axis=1), pos.max(axis=1)
    return FilterRecord(t_s=s.t_s, x=X, pos_err2=pos_err2,
                        trace_pos=np.trace(Pb[..., :3, :3], axis1=-2, axis2=-1), nees=nees,
                        nees_pos=nees_pos, dof=6 * n, dof_pos=3 * n,
                        cov=block_diagonal(Pb) if keep_covariance else None,
                        nees_pos_max=nees_max)


def run_smoother(kind: str, model: RangeModel, x0: FloatArray, P0: FloatArray,
                 meas: Measurements, *, q_m2_s3: float, truth: FloatArray | None = None,
                 window_epochs: int = 0, rtol: float = 1e-11,
                 keep_covariance: bool = False) -> FilterRecord:
    """Run the smoother ``kind`` ("fg-batch" or "fg-incremental") over the model's span
    (``keep_covariance``: keep the covariance of the NEES in the record).

    ``"fg-batch"`` is :func:`batch_smoother_q0` for ``q_m2_s3 = 0`` and
    :func:`batch_smoother_spacetime` otherwise; ``"fg-incremental"`` is
    :func:`incremental_smoother`.

    Parameters
    ----------
    kind : {"fg-batch", "fg-incremental"}
        The smoother.
    model : RangeModel
        The ranges taken at every epoch and their noise.
    x0 : ndarray, shape (n_sats, 6)
        Prior mean of the initial states [m, m/s] at ``t_s[0]``.
    P0 : ndarray, shape (6, 6)
        Prior covariance of every satellite's initial state [m^2, m^2/s, m^2/s^2].
    meas : Measurements
        The trial's ranges [m].
    q_m2_s3 : float
        White-acceleration intensity [m^2/s^3] (>= 0; ``"fg-incremental"`` needs > 0).
    truth : ndarray, shape (n_times, n_sats, 6), optional
        True states [m, m/s], for the error statistics only.
    window_epochs : int, default 0
        ``"fg-incremental"``: its lag in epochs (0: 6).  ``"fg-batch"`` smooths the whole
        span and takes only 0.
    rtol : float, default 1e-11
        Relative tolerance of the integrator.
    keep_covariance : bool, default False
        Keep the covariance the NEES uses in
        :attr:`~dyncrb.montecarlo.estimators.FilterRecord.cov`.

    Returns
    -------
    FilterRecord
        The smoother's record (see the three smoothers).

    Raises
    ------
    ParameterError
        For an unknown ``kind``, ``window_epochs != 0`` with ``"fg-batch"``,
        ``q_m2_s3 <= 0`` with ``"fg-incremental"``, ``"fg-batch"`` with ``q_m2_s3 > 0``
        on a non-uniform time grid, or ``x0``, ``P0``, ``meas`` or ``truth`` of the wrong
        shape (the filters' check, :func:`~dyncrb.montecarlo.estimators.check_run_inputs`;
        ``P0`` one (6, 6) matrix for all satellites).
    """
    if kind not in SMOOTHERS:
        raise ParameterError(f"smoother = {kind!r} is not one of {', '.join(SMOOTHERS)}")
    if np.shape(P0) != (6, 6):
        raise ParameterError(f"P0 has shape {np.shape(P0)}; the smoothers take one (6, 6) "
                             "prior covariance for every satellite")
    check_run_inputs(model, x0, P0, meas, truth)
    if kind == "fg-incremental":
        return incremental_smoother(model, x0, P0, meas, q_m2_s3=q_m2_s3, truth=truth,
                                    lag_epochs=window_epochs or 6, rtol=rtol,
                                    keep_covariance=keep_covariance)
    if window_epochs:
        raise ParameterError("fg-batch smooths the whole span; shorten it with --duration-s "
                             "instead of --window-epochs")
    if q_m2_s3 == 0.0:
        return batch_smoother_q0(model, x0, P0, meas, truth=truth, rtol=rtol,
                                 keep_covariance=keep_covariance)
    return batch_smoother_spacetime(model, x0, P0, meas, q_m2_s3=q_m2_s3, truth=truth,
                                    rtol=rtol, keep_covariance=keep_covariance)


__all__ = ["SMOOTHERS", "batch_smoother_q0", "batch_smoother_spacetime", "incremental_smoother",
           "run_smoother"]

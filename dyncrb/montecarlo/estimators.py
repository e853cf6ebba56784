"""The estimator interface of the Monte Carlo harness: protocol, record, recorder and registry.

Adding an estimator to ``dyncrb montecarlo`` means writing one runner (:class:`EstimatorRun`)
that returns a :class:`FilterRecord` and calling :func:`register` with an
:class:`EstimatorEntry`.  The registry is what the configuration's validation
(:class:`~dyncrb.montecarlo.problem.MonteCarloConfig`), the trial dispatch
(:func:`~dyncrb.montecarlo.problem.run_trial`), the matching bound
(:func:`~dyncrb.montecarlo.bounds.matching_bound`), the harness summary and the CLI's
``--estimator`` choices and help read; ``tests/test_estimator_contract.py`` runs its contract on
every registered name.

Why here and not in :mod:`dyncrb.estimation`: importing any module of that package runs its
``__init__``, which loads filterpy, and the registry is read by ``import dyncrb.montecarlo``,
which must stay light (``tests/test_architecture.py``).  This module imports numpy only; the
runners import their estimators when they run.  The estimators import the record type and the
recorder from here.

Record
------
:class:`FilterRecord` holds, per epoch ``t_s`` [s], the estimates ``x`` [m, m/s], the squared
position errors ``pos_err2`` [m^2], the estimator's own ``tr P_pos`` [m^2] and the NEES of the
whole state and of the positions.  The NEES is ``e^T P^-1 e`` with ``e = x_hat - x`` of all
satellites stacked satellite-major (``[r_0, v_0, r_1, ...]``) and ``P`` the estimator's
covariance of that stack: the joint covariance for the centralised estimators, the
block-diagonal of the satellites' own covariances for the decentralised ones (whose NEES is the
sum of the satellites' 6-dof NEES).  Runs asked for ``keep_covariance=True`` keep that ``P``
in ``cov`` (shape (n_t, 6 n, 6 n), for tests: it is dense).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from dyncrb._typing import FloatArray
from dyncrb._validation import EstimatorDiverged, ParameterError

if TYPE_CHECKING:
    from dyncrb.measurement.model import Measurements, RangeModel
    from dyncrb.montecarlo.problem import MonteCarloConfig, Problem

# the per-epoch arrays of a record that the harness stores per trial
TRIAL_ARRAYS = ("pos_err2", "trace_pos", "nees", "nees_pos")
# stored too, but optional when a trial file is read (files of earlier versions lack it)
OPTIONAL_TRIAL_ARRAYS = ("nees_pos_max",)


@dataclass(frozen=True, slots=True)
class FilterRecord:
    """What an estimator run leaves behind for the Monte Carlo statistics.

    Attributes
    ----------
    t_s : ndarray, shape (n_t,)
        Epochs [s].
    x : ndarray, shape (n_t, n_sats, 6)
        Estimates after each epoch's update [m, m/s].
    pos_err2 : ndarray, shape (n_t, n_sats)
        Squared position error ``|r_hat - r|^2`` [m^2] (NaN without truth).
    trace_pos : ndarray, shape (n_t, n_sats)
        The estimator's own ``tr P_pos`` [m^2].
    nees, nees_pos : ndarray, shape (n_t,)
        Normalised estimation error squared of the whole state (``dof`` degrees of freedom)
        and of the positions only (``dof_pos``), see the module docstring (NaN without truth).
    dof, dof_pos : int
        ``6 n_sats`` and ``3 n_sats``.
    nees_pos_max : ndarray, shape (n_t,)
        The largest per-satellite position NEES of the epoch, ``e_i^T (P_ii)_pos^-1 e_i``
        with each satellite's own covariance block (3 degrees of freedom; NaN without
        truth).
    cov : ndarray, shape (n_t, 6 n_sats, 6 n_sats), optional
        The covariance the NEES uses [m^2, m^2/s, m^2/s^2], satellite-major; only for runs
        with ``keep_covariance=True``.
    """

    t_s: FloatArray
    x: FloatArray
    pos_err2: FloatArray
    trace_pos: FloatArray
    nees: FloatArray
    nees_pos: FloatArray
    dof: int
    dof_pos: int
    cov: FloatArray | None = None
    nees_pos_max: FloatArray | None = None

    def trial_arrays(self) -> dict[str, Any]:
        """The arrays the harness stores per trial (errors and traces as float32)."""
        out = {"pos_err2": self.pos_err2.astype(np.float32),
               "trace_pos": self.trace_pos.astype(np.float32),
               "nees": self.nees, "nees_pos": self.nees_pos,
               "dof": self.dof, "dof_pos": self.dof_pos}
        out["nees_pos_max"] = (np.full(self.t_s.size, np.nan) if self.nees_pos_max is None
                               else self.nees_pos_max)
        return out


def nees_blocks(e: FloatArray, P: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Per-block NEES ``e^T P^-1 e`` of the full (..., 6) and the position (..., 3) parts.

    Parameters
    ----------
    e : ndarray, shape (..., 6)
        Errors [m, m/s].
    P : ndarray, shape (..., 6, 6)
        Their covariances [m^2, m^2/s, m^2/s^2].

    Returns
    -------
    full, pos : ndarray, shape (...)
        Dimensionless.
    """
    return quadratic_form(e, P), quadratic_form(e[..., :3], P[..., :3, :3])


def quadratic_form(e: FloatArray, P: FloatArray) -> FloatArray:
    """``e^T P^-1 e`` per block: ``e`` (..., d), ``P`` (..., d, d); shape (...)."""
    return np.einsum("...i,...i->...", e, np.linalg.solve(P, e[..., None])[..., 0])


def block_diagonal(blocks: FloatArray) -> FloatArray:
    """Stack (..., n, 6, 6) of per-satellite blocks as (..., 6 n, 6 n) block-diagonal."""
    *lead, n, d, _ = blocks.shape
    out = np.zeros((*lead, n, d, n, d))
    idx = np.arange(n)
    out[..., idx, :, idx, :] = np.moveaxis(blocks, -3, 0)
    return out.reshape(*lead, n * d, n * d)


class Recorder:
    """Fills a :class:`FilterRecord` epoch by epoch.

    Parameters
    ----------
    t_s : ndarray, shape (n_t,)
        Epochs [s].
    n : int
        Number of satellites.
    truth : ndarray, shape (n_t, n, 6), optional
        True states [m, m/s] (without them errors and NEES stay NaN).
    keep_covariance : bool
        Keep the covariance the NEES uses (:attr:`FilterRecord.cov`).
    """

    def __init__(self, t_s: FloatArray, n: int, truth: FloatArray | None, *,
                 keep_covariance: bool = False) -> None:
        n_t = t_s.size
        self.t_s, self.truth = t_s, truth
        self.x = np.empty((n_t, n, 6))
        self.pos_err2 = np.full((n_t, n), np.nan)
        self.trace_pos = np.empty((n_t, n))
        self.nees = np.full(n_t, np.nan)
        self.nees_pos = np.full(n_t, np.nan)
        self.nees_pos_max = np.full(n_t, np.nan)
        self.cov = np.empty((n_t, 6 * n, 6 * n)) if keep_covariance else None

    def record(self, k: int, x: FloatArray, P_blocks: FloatArray,
               joint_nees: Callable[[FloatArray], tuple[float, float]] | None = None,
               P_joint: FloatArray | None = None) -> None:
        """Record epoch ``k``: estimates ``x`` (n, 6), the satellites' covariances ``P_blocks``
        (n, 6, 6), and for joint estimators the NEES of the stacked error (``joint_nees``) and
        the joint covariance ``P_joint`` (6 n, 6 n; needed only to keep it).

        With truth, the squared position errors, the largest per-satellite position NEES
        and the NEES of the epoch (``joint_nees``, or the sums of the per-satellite NEES
        with ``P_blocks``) are stored too.

        Parameters
        ----------
        k : int
            Epoch index into ``t_s``.
        x : ndarray, shape (n, 6)
            Estimates [m, m/s] after the epoch's update.
        P_blocks : ndarray, shape (n, 6, 6)
            Each satellite's own covariance [m^2, m^2/s, m^2/s^2].
        joint_nees : callable, optional
            ``joint_nees(e) -> (nees, nees_pos)`` for the stacked error ``e`` (n, 6) [m, m/s]
            with the joint covariance; ``None``: the sums of the per-satellite NEES.
        P_joint : ndarray, shape (6 n, 6 n), optional
            The joint covariance, satellite-major, stored with ``keep_covariance``
            (``None``: the block diagonal of ``P_blocks``).

        Returns
        -------
        None
        """
        self.x[k] = x
        self.trace_pos[k] = np.trace(P_blocks[:, :3, :3], axis1=-2, axis2=-1)
        if self.cov is not None:
            self.cov[k] = block_diagonal(P_blocks) if P_joint is None else P_joint
        if self.truth is None:
            return
        e = x - self.truth[k]
        self.pos_err2[k] = np.sum(e[:, :3] ** 2, axis=-1)
        full, pos = nees_blocks(e, P_blocks)
        self.nees_pos_max[k] = float(pos.max())
        if joint_nees is None:
            self.nees[k], self.nees_pos[k] = float(full.sum()), float(pos.sum())
        else:
            self.nees[k], self.nees_pos[k] = joint_nees(e)

    def result(self, n: int) -> FilterRecord:
        """The filled record of ``n`` satellites."""
        return FilterRecord(t_s=self.t_s, x=self.x, pos_err2=self.pos_err2,
                            trace_pos=self.trace_pos, nees=self.nees, nees_pos=self.nees_pos,
                            dof=6 * n, dof_pos=3 * n, cov=self.cov,
                            nees_pos_max=self.nees_pos_max)


def check_run_inputs(model: RangeModel, x0: FloatArray, P0: FloatArray,
                     meas: Any, truth: FloatArray | None, *, dim: int = 6,
                     meas_shape: tuple[int, ...] | None = None, meas_type: type | None = None
                     ) -> tuple[FloatArray, FloatArray]:
    """Checked initial estimates (n, dim) and prior covariances broadcast to (n, dim, dim)
    (``dim = 6``: ``[r, v]`` [m, m/s]; 8 with clock states).

    Parameters
    ----------
    model : RangeModel
        The range model the estimator runs on (``n_sats``, ``n_times``, ``link_active``).
    x0 : array_like, shape (n_sats, 6)
        Initial estimates [m, m/s].
    P0 : array_like, shape (n_sats, 6, 6) or (6, 6)
        Their covariances [m^2, m^2/s, m^2/s^2] (anything that broadcasts to
        (n_sats, 6, 6)).
    meas : Measurements
        The trial's ranges; ``isl_m`` must have the shape of ``model.link_active``,
        (n_times, n_links).
    truth : array_like, shape (n_times, n_sats, 6), or None
        True states [m, m/s].
    dim : int
        Entries of a satellite's state (6, or 8 with clock states); the shapes above with
        ``dim`` for 6.
    meas_shape : tuple of int, optional
        Expected shape of ``meas.isl_m`` (default ``model.link_active.shape``).
    meas_type : type, optional
        The class ``meas`` must be (e.g. ``ClockMeasurements``).

    Returns
    -------
    x0 : ndarray, shape (n_sats, 6)
        ``x0`` as float.
    P0 : ndarray, shape (n_sats, 6, 6)
        ``P0`` broadcast (a writable copy).

    Raises
    ------
    ParameterError
        If ``x0``, ``meas.isl_m`` or ``truth`` has the wrong shape.  (A ``P0`` that does
        not broadcast raises numpy's ``ValueError``.)
    """
    n = model.n_sats
    want = model.link_active.shape if meas_shape is None else meas_shape
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (n, dim):
        raise ParameterError(f"x0 has shape {x0.shape}; expected (n_sats, {dim}) = ({n}, {dim})")
    P0 = np.broadcast_to(np.asarray(P0, dtype=float), (n, dim, dim)).copy()
    if meas_type is not None and not isinstance(meas, meas_type):
        raise ParameterError(f"measurements must be {meas_type.__name__} with isl_m of shape "
                             f"{want}")
    if meas.isl_m.shape != want:
        raise ParameterError(f"measurements have shape {meas.isl_m.shape}; the range model has "
                             f"{want}")
    if truth is not None and np.shape(truth) != (model.n_times, n, dim):
        raise ParameterError(f"truth has shape {np.shape(truth)}; expected (n_times, n_sats, "
                             f"{dim}) = ({model.n_times}, {n}, {dim})")
    return x0, P0


class EstimatorRun(Protocol):
    """One estimator run over a trial.

    Parameters
    ----------
    pb : Problem
        The Monte Carlo problem (its ``config`` gives the options, its ``model`` the ranges).
    meas : Measurements
        The trial's noisy ranges [m].
    x0 : ndarray, shape (n_sats, 6)
        The trial's initial estimate [m, m/s] at ``t_s[0]``.
    P0 : ndarray, shape (6, 6)
        Its prior covariance, the same for every satellite [m^2, m^2/s, m^2/s^2].
    truth : ndarray, shape (n_t, n_sats, 6)
        The trial's true states [m, m/s].
    keep_covariance : bool
        Keep the covariance the NEES uses in the record (tests only: dense).
    rng : numpy Generator, optional
        The trial's ``estimator`` stream, for randomised estimators (the others ignore it).

    Returns
    -------
    FilterRecord
    """

    def __call__(self, pb: Problem, meas: Measurements, x0: FloatArray, P0: FloatArray,
                 truth: FloatArray, *, keep_covariance: bool = False,
                 rng: np.random.Generator | None = None) -> FilterRecord: ...


@dataclass(frozen=True)
class EstimatorEntry:
    """One registered estimator.

    Attributes
    ----------
    name : str
        The ``--estimator`` name.
    run : EstimatorRun
    help : str
        One line for the CLI help.
    bound : str
        Name of the bound it is held against (a key of
        :func:`~dyncrb.montecarlo.bounds.compute_bounds`).
    bound_by_neighbours : mapping of str to str
        Other matching bounds by ``neighbours`` mode (for estimators that read it).
    reported_bounds : tuple of str
        Bounds reported beside the matching one (order of the summary).
    options : tuple of str
        The :class:`~dyncrb.montecarlo.problem.MonteCarloConfig` fields the runner reads
        beyond the shared ones (scenario, seed, prior, anchoring, outages).
    costs : callable, optional
        ``costs(config) -> dict``: what the harness reports of the estimator's own costs
        (a decentralised estimator's rounds and bytes per link and epoch).
    clocks : bool
        Whether it takes clock states (a scenario ranging mode other than
        ``"synchronised"``: 8-state truths and initial estimates, ``P0`` (8, 8) and
        :class:`~dyncrb.measurement.clock.ClockMeasurements`).
    clock_neighbours : tuple of str
        If not empty, the ``neighbours`` modes with which it takes clock states.
    """

    name: str
    run: EstimatorRun
    help: str
    bound: str
    reported_bounds: tuple[str, ...]
    options: tuple[str, ...] = ()
    bound_by_neighbours: Mapping[str, str] = field(default_factory=dict)
    costs: Callable[[MonteCarloConfig], dict[str, Any]] | None = None
    clocks: bool = False
    clock_neighbours: tuple[str, ...] = ()

    def takes_clocks(self, neighbours: str) -> bool:
        """Whether it takes clock states with this ``neighbours`` mode."""
        return self.clocks and (not self.clock_neighbours or "neighbours" not in self.options
                                or neighbours in self.clock_neighbours)

    def matching_bound(self, neighbours: str) -> str:
        """Name of the bound this estimator is held against with ``neighbours``."""
        if "neighbours" in self.options:
            return self.bound_by_neighbours.get(neighbours, self.bound)
        return self.bound

    def bound_names(self, neighbours: str) -> tuple[str, ...]:
        """The bounds reported, the matching one first."""
        m = self.matching_bound(neighbours)
        return (m, *(o for o in self.reported_bounds if o != m))


REGISTRY: dict[str, EstimatorEntry] = {}


def register(entry: EstimatorEntry) -> EstimatorEntry:
    """Add ``entry`` to :data:`REGISTRY` (a name may be registered once)."""
    if entry.name in REGISTRY:
        raise ParameterError(f"estimator {entry.name!r} is already registered")
    REGISTRY[entry.name] = entry
    return entry


def estimator_names() -> tuple[str, ...]:
    """The registered names, in registration order."""
    return tuple(REGISTRY)


def get_estimator(name: str) -> EstimatorEntry:
    """The entry of ``name``; :class:`~dyncrb._validation.ParameterError` if unknown."""
    try:
        return REGISTRY[name]
    except KeyError:
        raise ParameterError(f"estimator = {name!r} is not one of "
                             f"{', '.join(REGISTRY)}") from None


# ---- the built-in estimators (each imports its implementation when it runs) ----

def _run_ekf_local(pb: Problem, meas: Measurements, x0: FloatArray, P0: FloatArray,
                   truth: FloatArray, *, keep_covariance: bool = False,
                   rng: np.random.Generator | None = None) -> FilterRecord:
    cfg = pb.config
    rtol = cfg.scenario.propagation.rtol
    if cfg.neighbours == "consistent":
        from dyncrb.estimation.neighbourhood import DEFAULT_WINDOW_EPOCHS, NeighbourhoodEKF

        return NeighbourhoodEKF(pb.model, window_epochs=cfg.window_epochs
                                or DEFAULT_WINDOW_EPOCHS, q_m2_s3=cfg.q_m2_s3, rtol=rtol,
                                clock=pb.clock,
                                ranging=None if pb.ranging is None else pb.ranging.ranging
                                ).run(x0, P0, meas, truth=truth,
                                      keep_covariance=keep_covariance)
    if pb.ranging is not None:
        from dyncrb.estimation.ekf import ClockLocalEKF

        assert pb.clock is not None
        return ClockLocalEKF(pb.model, pb.clock, pb.ranging.ranging, neighbours=cfg.neighbours,
                             q_m2_s3=cfg.q_m2_s3, rtol=rtol).run(
            x0, P0, meas, truth=truth, keep_covariance=keep_covariance)
    from dyncrb.estimation.ekf import LocalEKF

    return LocalEKF(pb.model, neighbours=cfg.neighbours, q_m2_s3=cfg.q_m2_s3,
                    rtol=rtol).run(x0, P0, meas, truth=truth, keep_covariance=keep_covariance)


def _run_ekf_joint(pb: Problem, meas: Measurements, x0: FloatArray, P0: FloatArray,
                   truth: FloatArray, *, keep_covariance: bool = False,
                   rng: np.random.Generator | None = None) -> FilterRecord:
    from dyncrb.estimation.ekf import ClockJointEKF, JointEKF

    cfg = pb.config
    rtol = cfg.scenario.propagation.rtol
    if pb.ranging is not None:
        assert pb.clock is not None
        return ClockJointEKF(pb.model, pb.clock, pb.ranging.ranging, q_m2_s3=cfg.q_m2_s3,
                             rtol=rtol, relinearise_s=cfg.relinearise_s).run(x0, P0, meas, truth=truth,
                                            keep_covariance=keep_covariance)
    return JointEKF(pb.model, q_m2_s3=cfg.q_m2_s3, rtol=rtol,
                    relinearise_s=cfg.relinearise_s).run(
        x0, P0, meas, truth=truth, keep_covariance=keep_covariance)


def _smoother(kind: str) -> EstimatorRun:
    def run(pb: Problem, meas: Measurements, x0: FloatArray, P0: FloatArray,
            truth: FloatArray, *, keep_covariance: bool = False,
            rng: np.random.Generator | None = None) -> FilterRecord:
        from dyncrb.estimation.factor_graph import run_smoother

        cfg = pb.config
        return run_smoother(kind, pb.model, x0, P0, meas, q_m2_s3=cfg.q_m2_s3, truth=truth,
                            window_epochs=cfg.window_epochs,
                            rtol=cfg.scenario.propagation.rtol,
                            keep_covariance=keep_covariance)
    return run


def _distributed_filter(pb: Problem) -> Any:
    from dyncrb.estimation.distributed import DistributedFilter

    cfg = pb.config
    return DistributedFilter(pb.model, q_m2_s3=cfg.q_m2_s3, rounds=cfg.rounds,
                             solver=cfg.mp_solver, replicas=cfg.replicas,
                             message_loss=cfg.message_loss, process_noise=cfg.process_noise,
                             relinearise_ratio=cfg.relinearise_ratio,
                             rtol=cfg.scenario.propagation.rtol, clock=pb.clock,
                             ranging=None if pb.ranging is None else pb.ranging.ranging,
                             relinearisation=cfg.relinearisation)


def _run_distributed(pb: Problem, meas: Measurements, x0: FloatArray, P0: FloatArray,
                     truth: FloatArray, *, keep_covariance: bool = False,
                     rng: np.random.Generator | None = None) -> FilterRecord:
    return _distributed_filter(pb).run(x0, P0, meas, truth=truth, rng=rng,
                                       keep_covariance=keep_covariance)


def _distributed_costs(cfg: MonteCarloConfig) -> dict[str, Any]:
    from dyncrb.estimation.distributed import (
        DEFAULT_RELINEARISE_S,
        bytes_per_link_epoch,
        default_relinearisation,
        scheduled_relinearisations,
        steps_per_epoch,
    )

    # the filter's defaults: the range exchange carries a step (chebyshev and jacobi)
    relin = cfg.relinearisation or default_relinearisation(cfg.clocked)
    factors = cfg.q_m2_s3 > 0 and cfg.process_noise == "factors"
    out = {"rounds_per_epoch": cfg.rounds,
           "steps_per_epoch": steps_per_epoch(cfg.rounds, cfg.mp_solver),
           "solver": cfg.mp_solver, "replicas": cfg.replicas,
           "message_loss": cfg.message_loss, "process_noise": cfg.process_noise,
           "relinearisation_epochs": scheduled_relinearisations(
               cfg.scenario.t_s, DEFAULT_RELINEARISE_S, cfg.q_m2_s3, cfg.relinearise_ratio,
               relin, factors),
           "bytes_per_link_epoch": bytes_per_link_epoch(
               cfg.rounds, cfg.mp_solver, cfg.replicas, cfg.message_loss,
               shares=factors, state_dim=8 if cfg.clocked else 6)}
    if cfg.relinearisation is not None or cfg.clocked:
        out["relinearisation"] = relin
    return out


_BYTES = 8  # float64 payload

def _local_costs(cfg: MonteCarloConfig) -> dict[str, Any]:
    """What the per-satellite EKFs send over a link (float64 payload beyond the ranging
    packet itself, both directions): ``naive`` the sender's estimate, ``reff`` that and its
    position covariance (6 numbers), ``consistent`` its estimate and covariance at every
    window start (averaged over the window's epochs), ``truth`` nothing (an oracle)."""
    from dyncrb.estimation.neighbourhood import DEFAULT_WINDOW_EPOCHS

    d = 8 if cfg.clocked else 6
    nb = cfg.neighbours
    if nb == "truth":
        return {"neighbours": nb, "messages_per_link_epoch": 0,
                "bytes_per_link_epoch": {"total": 0},
                "note": "oracle: the neighbours' true positions, no messages"}
    if nb == "consistent":
        w = cfg.window_epochs or DEFAULT_WINDOW_EPOCHS
        per = 2 * (d + d * (d + 1) // 2) * _BYTES
        return {"neighbours": nb, "window_epochs": w, "messages_per_link_epoch": 1.0 / w,
                "bytes_per_link_epoch": {"fusion": per / w, "total": per / w},
                "note": f"estimate and covariance ({d} + {d * (d + 1) // 2} numbers) each "
                        f"way at every window start, every {w} epochs; the ranges are "
                        "taken against the satellite's own copies of its neighbours"}
    n = d + (6 if nb == "reff" else 0)
    return {"neighbours": nb, "messages_per_link_epoch": 1,
            "bytes_per_link_epoch": {"range_exchange": 2 * n * _BYTES,
                                     "total": 2 * n * _BYTES},
            "note": "the range exchange carries the sender's estimate"
                    + (" and its position covariance" if nb == "reff" else "")}


def _central_costs(cfg: MonteCarloConfig) -> dict[str, Any]:
    """A centralised estimator: every range goes to one solver, no messages between
    satellites (the downlink of the ranges is not counted)."""
    return {"messages_per_link_epoch": None, "bytes_per_link_epoch": None,
            "note": "centralised: every range is sent to one solver (not counted)"}


register(EstimatorEntry(
    name="ekf-local", run=_run_ekf_local,
    help="one EKF per satellite (see --neighbours)",
    bound="joint", bound_by_neighbours={"truth": "per_satellite"},
    reported_bounds=("per_satellite", "joint"),
    options=("neighbours", "q_m2_s3", "window_epochs"),
    clocks=True, clock_neighbours=("naive", "reff", "truth", "consistent"),
    costs=_local_costs))
register(EstimatorEntry(
    name="ekf-joint", run=_run_ekf_joint, help="centralised EKF (also with clock states)",
    bound="joint", reported_bounds=("joint", "per_satellite"),
    options=("q_m2_s3", "relinearise_s"),
    clocks=True, costs=_central_costs))
register(EstimatorEntry(
    name="distributed", run=_run_distributed,
    help="distributed information filter: message passing over the links, replica "
    "covariances, also with clock states (see --rounds, --mp-solver, --replicas, "
    "--message-loss, --process-noise, --relinearisation)",
    bound="joint", reported_bounds=("joint", "per_satellite"),
    options=("q_m2_s3", "rounds", "mp_solver", "replicas", "message_loss", "process_noise",
             "relinearise_ratio", "relinearisation"),
    clocks=True, costs=_distributed_costs))
register(EstimatorEntry(
    name="fg-batch", run=_smoother("fg-batch"),
    help="gtsam batch factor-graph smoother over the span",
    bound="joint_smoothed", reported_bounds=("joint_smoothed", "joint"),
    options=("q_m2_s3", "window_epochs"), costs=_central_costs))
register(EstimatorEntry(
    name="fg-incremental", run=_smoother("fg-incremental"),
    help="gtsam incremental fixed-lag smoother (iSAM2; needs --q > 0)",
    bound="joint", reported_bounds=("joint", "per_satellite"),
    options=("q_m2_s3", "window_epochs"), costs=_central_costs))


__all__ = [
    "OPTIONAL_TRIAL_ARRAYS",
    "REGISTRY",
    "TRIAL_ARRAYS",
    "EstimatorDiverged",
    "EstimatorEntry",
    "EstimatorRun",
    "FilterRecord",
    "Recorder",
    "block_diagonal",
    "check_run_inputs",
    "estimator_names",
    "get_estimator",
    "nees_blocks",
    "quadratic_form",
    "register",
]

"""One Monte Carlo problem: its configuration, the shared set-up and one trial.

A :class:`MonteCarloConfig` fixes everything that defines the statistics (scenario, estimator,
process noise, prior, schedule, seed).  :func:`build_problem` computes what every trial shares:
the nominal trajectory with its STMs and the range model (which ranges are taken, their noise).  :func:`run_trial` runs one
trial from ``(config, trial)`` alone, so it gives the same numbers on any worker: the truth
(nominal, or with process noise), the noisy ranges, the initial estimate drawn from the prior,
and the estimator's errors and NEES.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from dyncrb._typing import FloatArray
from dyncrb._validation import ParameterError, check_int, check_range
from dyncrb.clocks import ClockModel, clock_preset
from dyncrb.measurement.clock import ClockRangeModel
from dyncrb.measurement.model import RangeModel
from dyncrb.measurement.simulate import simulate_truth, trial_generators
from dyncrb.montecarlo.estimators import FilterRecord, estimator_names, get_estimator
from dyncrb.propagation.initial import initial_states
from dyncrb.propagation.j2 import propagate_numerical
from dyncrb.propagation.trajectory import Trajectory
from dyncrb.scenario import Scenario

# the registered estimators (dyncrb.montecarlo.estimators.REGISTRY) at import time
ESTIMATORS = estimator_names()
NEIGHBOURS = ("naive", "reff", "consistent", "truth")
MP_SOLVERS = ("chebyshev", "jacobi", "gbp")  # dyncrb.estimation.distributed.SOLVERS
# settings read by one estimator only: left out of the others' fingerprints, so that adding
# them did not change the fingerprints (and the resumability) of earlier runs
_OWN_FIELDS = {"distributed": ("rounds", "mp_solver", "replicas", "message_loss")}
# settings read only when the scenario's ranging carries clock states: left out otherwise
_CLOCK_FIELDS = ("clock_prior_sigma_m", "clock_prior_sigma_m_s")
# settings added later, left out of every fingerprint while they have these defaults (runs
# made before them resume), and read by these estimators only
_OMITTED_AT_DEFAULT = {"process_noise": "congruence", "relinearise_s": None,
                       "relinearise_ratio": 2.0, "relinearisation": None}
_LATER_OWN = {"process_noise": ("distributed",), "relinearise_s": ("ekf-joint",),
              "relinearise_ratio": ("distributed",), "relinearisation": ("distributed",)}
PROCESS_NOISE_RULES = ("congruence", "factors")  # dyncrb.estimation.distributed
RELINEARISATIONS = ("rebuild", "carried")  # dyncrb.estimation.distributed
# entropy tag of the outage pattern's stream, distinct from every trial's SeedSequence(seed, (k,))
_OUTAGE_TAG = 0x6F757467


@dataclass(frozen=True)
class MonteCarloConfig:
    """Everything that defines a Monte Carlo run's statistics.

    Attributes
    ----------
    scenario : Scenario
    estimator : str
        A registered name (:data:`~dyncrb.montecarlo.estimators.REGISTRY`; built in:
        ``ekf-local``, ``ekf-joint``, ``fg-batch``, ``fg-incremental``).
    trials : int
        Number of trials (1 ... 100000).
    seed : int
        Root seed: trial ``k`` uses ``SeedSequence(seed).spawn(trials)[k]``.
    q_m2_s3 : float
        White-acceleration intensity [m^2/s^3] of the truth and of the estimator (0 ... 1).
    prior_sigma_m, prior_sigma_m_s : float
        Standard deviations of the initial estimate per axis [m, m/s] (> 0).
    anchored : bool
        Use the scenario's ground stations (False: inter-satellite ranges only).
    neighbours : {"naive", "reff", "consistent", "truth"}
        Neighbour handling of the decentralised EKF (ignored by the others): ``naive``,
        ``reff`` and ``truth`` are :class:`~dyncrb.estimation.ekf.LocalEKF`'s modes;
        ``consistent`` is :class:`~dyncrb.estimation.neighbourhood.NeighbourhoodEKF`.
    outage_probability : float
        Probability that a scheduled range is dropped (one fixed pattern for all trials).
    window_epochs : int
        Epochs per window of the factor-graph smoothers (0: the whole span), or between the
        covariance-intersection restarts of ``ekf-local`` with ``consistent`` neighbours (0:
        :data:`~dyncrb.estimation.neighbourhood.DEFAULT_WINDOW_EPOCHS`).
    rounds, mp_solver, replicas, message_loss
        ``distributed`` only (:class:`~dyncrb.estimation.distributed.DistributedFilter`):
        solver rounds per epoch (1 ... 1000), the solver (``chebyshev``, ``jacobi``, ``gbp``),
        error replicas (8 ... 4096) and the probability that a solver message is lost
        ([0, 1)).
    process_noise : {"congruence", "factors"}
        ``distributed`` only: how its information forgets with ``q_m2_s3 > 0``
        (:class:`~dyncrb.estimation.distributed.DistributedFilter`).
    relinearise_ratio : float
        ``distributed`` only: its relinearisations at ``250 s * ratio^j`` after the first
        epoch, in (1, 100] (default 2).
    relinearisation : {"rebuild", "carried"} or None
        ``distributed`` only: how it relinearises (None: its default, ``"rebuild"``, the
        ``Q = 0`` Gauss-Newton rebuild, none with ``q_m2_s3 > 0``; with clock states
        ``"carried"``, the corrections carried by its own transformations, which takes
        process noise too; :class:`~dyncrb.estimation.distributed.DistributedFilter`).
    relinearise_s : float or None
        ``ekf-joint`` only, with ``q_m2_s3 = 0``: re-run the filter over every earlier range,
        linearised along its current estimate, at ``relinearise_s * 2^j`` after the first
        epoch [s] (:class:`~dyncrb.estimation.ekf.JointEKF`; None: never).
    clock_prior_sigma_m, clock_prior_sigma_m_s : float
        With clock states (the scenario's ``[measurement] ranging`` other than
        ``"synchronised"``): standard deviations of the initial clock offset and drift in
        range units [m, m/s] (default 3e5 m = 1 ms and 10 m/s = 3.3e-8); the clocks start
        unsynchronised.
    t_converged_s : float
        Start of the window over which efficiency is summarised [s].
    t_nees_s : float or None
        Start of the ANEES window [s] (default ``t_converged_s``).
    """

    scenario: Scenario
    estimator: str = "ekf-local"
    trials: int = 100
    seed: int = 0
    q_m2_s3: float = 0.0
    prior_sigma_m: float = 1000.0
    prior_sigma_m_s: float = 1.0
    anchored: bool = True
    neighbours: str = "consistent"
    outage_probability: float = 0.0
    window_epochs: int = 0
    rounds: int = 10
    mp_solver: str = "chebyshev"
    replicas: int = 128
    message_loss: float = 0.0
    process_noise: str = "congruence"
    relinearise_s: float | None = None
    relinearise_ratio: float = 2.0
    relinearisation: str | None = None
    clock_prior_sigma_m: float = 3e5
    clock_prior_sigma_m_s: float = 10.0
    t_converged_s: float = 1000.0
    t_nees_s: float | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        get_estimator(self.estimator)  # ParameterError naming the registered ones
        if self.neighbours not in NEIGHBOURS:
            raise ParameterError(f"neighbours = {self.neighbours!r} is not one of "
                                 f"{', '.join(NEIGHBOURS)}")
        check_int("trials", self.trials, low=1, high=100_000)
        check_int("seed", self.seed, low=0, high=2**63 - 1)
        check_range("q_m2_s3", self.q_m2_s3, low=0.0, high=1.0, unit="m^2/s^3")
        check_range("prior_sigma_m", self.prior_sigma_m, low=0.0, low_inclusive=False,
                    high=1e6, unit="m")
        check_range("prior_sigma_m_s", self.prior_sigma_m_s, low=0.0, low_inclusive=False,
                    high=1e3, unit="m/s")
        check_range("outage_probability", self.outage_probability, low=0.0, high=1.0,
                    high_inclusive=False)
        check_int("window_epochs", self.window_epochs, low=0)
        check_int("rounds", self.rounds, low=1, high=1000)
        if self.mp_solver not in MP_SOLVERS:
            raise ParameterError(f"mp_solver = {self.mp_solver!r} is not one of "
                                 f"{', '.join(MP_SOLVERS)}")
        check_int("replicas", self.replicas, low=8, high=4096)
        check_range("message_loss", self.message_loss, low=0.0, high=1.0,
                    high_inclusive=False)
        if self.process_noise not in PROCESS_NOISE_RULES:
            raise ParameterError(f"process_noise = {self.process_noise!r} is not one of "
                                 f"{', '.join(PROCESS_NOISE_RULES)}")
        check_range("relinearise_ratio", self.relinearise_ratio, low=1.0, high=100.0,
                    low_inclusive=False)
        if self.relinearisation is not None and self.relinearisation not in RELINEARISATIONS:
            raise ParameterError(f"relinearisation = {self.relinearisation!r} is not one of "
                                 f"{', '.join(RELINEARISATIONS)}")
        if self.relinearisation == "rebuild" and self.clocked:
            raise ParameterError("relinearisation = 'rebuild' does not take clock states (it "
                                 "solves the Q = 0 batch problem); use 'carried'")
        if (self.estimator == "distributed" and self.clocked
                and self.process_noise == "factors"):
            raise ParameterError("process_noise = 'factors' does not take clock states; use "
                                 "'congruence'")
        if self.relinearise_s is not None:
            check_range("relinearise_s", self.relinearise_s, low=0.0, low_inclusive=False,
                        unit="s")
        check_range("clock_prior_sigma_m", self.clock_prior_sigma_m, low=0.0,
                    low_inclusive=False, high=1e9, unit="m")
        check_range("clock_prior_sigma_m_s", self.clock_prior_sigma_m_s, low=0.0,
                    low_inclusive=False, high=1e6, unit="m/s")
        entry = get_estimator(self.estimator)
        if self.clocked and not entry.takes_clocks(self.neighbours):
            takes = [e for e in estimator_names() if get_estimator(e).clocks]
            with_n = (f" with neighbours = {self.neighbours!r} (with clocks: "
                      f"{', '.join(entry.clock_neighbours)})" if entry.clocks else "")
            raise ParameterError(
                f"estimator = {self.estimator!r} does not take clock states{with_n} (ranging "
                f"= {self.scenario.measurement.ranging!r}); estimators with clocks: "
                f"{', '.join(takes)}")
        span = float(self.scenario.t_s[-1])
        check_range("t_converged_s", self.t_converged_s, low=0.0, high=span, unit="s")
        if self.t_nees_s is not None:
            check_range("t_nees_s", self.t_nees_s, low=0.0, high=span, unit="s")

    @property
    def clocked(self) -> bool:
        """Whether the satellites carry clock states (the scenario's ranging mode)."""
        return self.scenario.measurement.clocked

    @property
    def nees_from_s(self) -> float:
        """Start of the ANEES window [s]."""
        return self.t_converged_s if self.t_nees_s is None else self.t_nees_s

    def describe(self) -> dict[str, Any]:
        """JSON-ready description (the scenario by its settings)."""
        own = {f for fields in _OWN_FIELDS.values() for f in fields}
        mine = set(_OWN_FIELDS.get(self.estimator, ()))
        if self.clocked:
            mine |= set(_CLOCK_FIELDS)
        own |= set(_CLOCK_FIELDS)
        mine |= {f for f, ests in _LATER_OWN.items() if self.estimator in ests}
        own |= set(_LATER_OWN)
        d = {k: v for k, v in asdict(self).items()
             if k != "scenario" and (k not in own or k in mine)
             and not (k in _OMITTED_AT_DEFAULT and v == _OMITTED_AT_DEFAULT[k])}
        d["scenario"] = self.scenario.to_dict()
        if self.estimator == "ekf-local" and self.neighbours == "consistent":
            # the algorithm behind the name changed (restart by fusion, 10-epoch windows):
            # runs of the earlier one must not resume into it
            d["algorithm"] = "neighbourhood-fusion"
        st = self.scenario.ground.stations
        d["stations_hash"] = hashlib.sha256(np.ascontiguousarray(st.ecef_m()).tobytes()
                                            ).hexdigest()[:16] if st.n_stations else ""
        return d

    def fingerprint(self, *, with_trials: bool = False) -> str:
        """Hash of the settings that define one trial's numbers (not the trial count)."""
        d = self.describe()
        if not with_trials:
            d.pop("trials")
            d.pop("t_converged_s")
            d.pop("t_nees_s")
        d["scenario"].pop("source", None)
        text = json.dumps(d, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:20]


@dataclass(frozen=True)
class Problem:
    """What all trials of a configuration share.

    Attributes
    ----------
    nominal : Trajectory
        The nominal (noise-free) trajectory with cumulative STMs.
    model : RangeModel
        The ranges every trial takes (anchorless and thinned by outages as configured).
    P0 : ndarray, shape (6, 6)
        Prior covariance of every satellite's orbit state.
    clock : ClockModel or None
        With clock states: every satellite's oscillator.
    ranging : ClockRangeModel or None
        With clock states: the ranges in the scenario's ranging mode.
    P0_clock : ndarray, shape (2, 2), or None
        With clock states: prior covariance of ``[c dt, c ddt/dt]`` [m^2, m^2/s^2].
    """

    config: MonteCarloConfig
    nominal: Trajectory
    model: RangeModel
    P0: FloatArray
    clock: ClockModel | None = None
    ranging: ClockRangeModel | None = None
    P0_clock: FloatArray | None = None

    @property
    def truth_states(self) -> FloatArray:
        """Nominal states, shape (n_t, n, 6)."""
        return self.nominal.states()

    @property
    def P0_state(self) -> FloatArray:
        """Prior covariance of a satellite's whole state: ``P0``, or with clock states
        ``blockdiag(P0, P0_clock)`` (8, 8)."""
        if self.P0_clock is None:
            return self.P0
        P = np.zeros((8, 8))
        P[:6, :6], P[6:, 6:] = self.P0, self.P0_clock
        return P


def prior_covariance(sigma_m: float, sigma_m_s: float) -> FloatArray:
    """Diagonal 6 x 6 prior covariance ``diag(s_r^2 I3, s_v^2 I3)``."""
    return np.diag([sigma_m**2] * 3 + [sigma_m_s**2] * 3)


def build_problem(config: MonteCarloConfig) -> Problem:
    """Nominal trajectory (with STMs) and the range model of every trial."""
    sc = config.scenario
    r0, v0 = initial_states(sc.constellation, sc.propagation.init)
    nominal = propagate_numerical(r0, v0, sc.t_s, rtol=sc.propagation.rtol, with_stm=True)
    model = RangeModel.from_scenario(sc, nominal)
    if not config.anchored:
        model = model.without_stations()
    if config.outage_probability > 0:
        rng = np.random.default_rng(np.random.SeedSequence([config.seed, _OUTAGE_TAG]))
        model = model.with_outages(config.outage_probability, rng=rng)
    P0 = prior_covariance(config.prior_sigma_m, config.prior_sigma_m_s)
    if not config.clocked:
        return Problem(config=config, nominal=nominal, model=model, P0=P0)
    return Problem(config=config, nominal=nominal, model=model, P0=P0,
                   clock=clock_preset(sc.measurement.clock),
                   ranging=ClockRangeModel(model, sc.measurement.ranging),
                   P0_clock=np.diag([config.clock_prior_sigma_m**2,
                                     config.clock_prior_sigma_m_s**2]))


_CACHE: dict[str, Problem] = {}


def cached_problem(config: MonteCarloConfig) -> Problem:
    """:func:`build_problem`, computed once per process and configuration."""
    key = config.fingerprint()
    if key not in _CACHE:
        _CACHE.clear()
        _CACHE[key] = build_problem(config)
    return _CACHE[key]


def run_trial(config: MonteCarloConfig, trial: int, problem: Problem | None = None
              ) -> dict[str, Any]:
    """Run trial ``trial`` of ``config``; returns its per-epoch statistics.

    The estimator (:func:`run_estimator`) runs with one BLAS thread, so the numbers do not
    depend on the machine's thread count.

    Parameters
    ----------
    config : MonteCarloConfig
        The run's configuration.
    trial : int
        Trial index, in ``0 .. config.trials - 1``.
    problem : Problem, optional
        The shared set-up of ``config`` (default: :func:`cached_problem`).  It must be built
        from ``config``: the trial's seed and estimator are read from ``problem.config``.

    Returns
    -------
    dict
        ``trial``; ``pos_err2`` and ``trace_pos`` (n_t, n_sats) float32 [m^2]: squared
        position error and the estimator's own ``tr P_pos``; ``nees``, ``nees_pos`` (n_t,) and
        their degrees of freedom ``dof``, ``dof_pos``; ``nees_pos_max`` (n_t,), the largest
        per-satellite position NEES; ``wall_s``, the trial's wall time [s].

    Raises
    ------
    ParameterError
        If ``trial`` is outside ``0 .. config.trials - 1``.
    """
    from threadpoolctl import threadpool_limits

    check_int("trial", trial, low=0, high=config.trials - 1)
    pb = cached_problem(config) if problem is None else problem
    t0 = time.perf_counter()
    with threadpool_limits(limits=1, user_api="blas"):
        # one BLAS thread per trial: trials run in parallel, and small products are faster so
        # (and the numbers do not depend on the machine's thread count)
        record = run_estimator(pb, trial)
    return {"trial": trial, **record.trial_arrays(), "wall_s": time.perf_counter() - t0}


def trial_truth_and_measurements(pb: Problem, trial: int
                                 ) -> tuple[FloatArray, Any, FloatArray]:
    """The true states (n_t, n, 6), the noisy ranges and the initial estimate of one trial.

    With clock states (``pb.ranging``) the states are (n_t, n, 8) and the initial estimate
    (n, 8): the clocks follow their model from zero (the ``clock`` stream), the ranges are
    :class:`~dyncrb.measurement.clock.ClockMeasurements`, and the initial clock estimate is
    the truth plus a draw of ``P0_clock`` (the ``clock`` stream, after the clocks).  The orbit
    parts are the draws of the synchronised trial."""
    cfg = pb.config
    g = trial_generators(cfg.seed, trial)
    nom = pb.nominal
    if cfg.q_m2_s3 > 0:
        tr = simulate_truth(nom.r_m[0], nom.v_m_s[0], nom.t_s, q_m2_s3=cfg.q_m2_s3,
                            rng=g["process"], rtol=cfg.scenario.propagation.rtol)
        truth = tr.states()
    else:
        truth = nom.states()
    L0 = np.linalg.cholesky(pb.P0)
    x0 = truth[0] + g["prior"].standard_normal(truth[0].shape) @ L0.T
    if pb.ranging is None:
        meas = pb.model.simulate(truth[..., :3], rng_isl=g["isl"], rng_gs=g["gs"])
        return truth, meas, x0
    assert pb.clock is not None
    assert pb.P0_clock is not None
    clocks = pb.clock.simulate(nom.t_s, nom.n_sats, rng=g["clock"])
    truth = np.concatenate([truth, clocks], axis=-1)
    meas_c = pb.ranging.simulate(truth[..., :3], truth[..., 6], rng_isl=g["isl"],
                                 rng_gs=g["gs"])
    Lc = np.linalg.cholesky(pb.P0_clock)
    x0c = clocks[0] + g["clock"].standard_normal(clocks[0].shape) @ Lc.T
    return truth, meas_c, np.concatenate([x0, x0c], axis=-1)


def run_estimator(pb: Problem, trial: int, *, keep_covariance: bool = False) -> FilterRecord:
    """The full record of trial ``trial``: its truth, ranges and initial estimate
    (:func:`trial_truth_and_measurements`) through the registered runner of
    ``pb.config.estimator`` (``keep_covariance``: keep the NEES covariance, for tests).

    Parameters
    ----------
    pb : Problem
        The shared set-up of the run; its ``config`` gives the estimator, its options and
        the seed.
    trial : int
        Trial index (>= 0; not checked against ``pb.config.trials``).
    keep_covariance : bool, default False
        Keep the covariance the NEES uses in the record (dense, (n_t, 6 n_sats, 6 n_sats)).

    Returns
    -------
    FilterRecord
        The estimator's record of the trial: estimates (n_t, n_sats, 6) [m, m/s], squared
        position errors and ``tr P_pos`` [m^2], NEES.

    Raises
    ------
    ParameterError
        If ``trial`` is negative or not an integer.
    """
    truth, meas, x0 = trial_truth_and_measurements(pb, trial)
    entry = get_estimator(pb.config.estimator)
    rng = trial_generators(pb.config.seed, trial)["estimator"]
    return entry.run(pb, meas, x0, pb.P0_state, truth, keep_covariance=keep_covariance,
                     rng=rng)


__all__ = [
    "ESTIMATORS",
    "MP_SOLVERS",
    "NEIGHBOURS",
    "MonteCarloConfig",
    "Problem",
    "build_problem",
    "cached_problem",
    "prior_covariance",
    "run_estimator",
    "run_trial",
    "trial_truth_and_measurements",
]

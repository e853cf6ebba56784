"""Simulated time-of-arrival measurements: the schedule, the truth and the noise of one trial.

Model
-----
At epoch ``t_k`` every active inter-satellite link ``(i, j)`` gives one range

.. math:: z_{ij,k} = \\lVert \\mathbf r_j(t_k) - \\mathbf r_i(t_k) \\rVert + v, \\quad
          v \\sim N(0, \\sigma^2),

and every visible station ``g`` gives ``z_{ig,k} = ||r_i - r_g|| + v_g``,
``v_g ~ N(0, sigma_gs^2)``.  Both ends of a link use the *same* measured range (one two-way ToA
exchange per link and epoch).  Noise is white over links, stations and epochs.

Which ranges are taken (:class:`Schedule`) is fixed for a scenario and shared by every trial:
it comes from the nominal geometry (links within range and line of sight, stations above the
elevation mask), optionally thinned by random outages drawn once from their own seed.  Because
the schedule does not change from trial to trial, one bound holds for all trials.

Truth with process noise
------------------------
With a white-acceleration intensity ``q > 0`` the true states follow
``x_{k+1} = f(x_k) + w_k``, ``w_k ~ N(0, Q_k)`` (two-body + J2 flow ``f`` over one step and
:func:`~dyncrb.bounds.pcrb.white_acceleration_q`), the model the posterior CRB assumes.

Randomness
----------
:func:`trial_generators` gives each trial four independent streams (``prior``, ``process``,
``isl``, ``gs``) from ``SeedSequence(seed).spawn(n_trials)[trial]``; the same ``(seed, trial)``
gives the same numbers on any machine and in any order of execution.  Noise arrays are drawn
for every candidate measurement, active or not, so outages never shift the streams.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from dyncrb._typing import BoolArray, FloatArray, IntArray
from dyncrb._validation import ParameterError, check_int, check_range
from dyncrb.bounds.pcrb import white_acceleration_factor
from dyncrb.propagation.j2 import propagate_numerical
from dyncrb.propagation.trajectory import Trajectory

STREAMS = ("prior", "process", "isl", "gs")


def trial_seed_sequence(seed: int, trial: int) -> np.random.SeedSequence:
    """``SeedSequence(seed).spawn(n)[trial]`` for any ``n > trial``, without spawning the rest."""
    s = check_int("seed", seed, low=0)
    k = check_int("trial", trial, low=0)
    return np.random.SeedSequence(s, spawn_key=(k,))


def trial_generators(seed: int, trial: int) -> dict[str, np.random.Generator]:
    """Independent generators ``{"prior", "process", "isl", "gs"}`` of one trial."""
    children = trial_seed_sequence(seed, trial).spawn(len(STREAMS))
    return {name: np.random.default_rng(c) for name, c in zip(STREAMS, children, strict=True)}


@dataclass(frozen=True, slots=True)
class Schedule:
    """Which ranges are measured at every epoch (shared by all trials).

    Attributes
    ----------
    t_s : ndarray, shape (n_t,)
    links : ndarray of int, shape (n_links, 2)
    link_active : ndarray of bool, shape (n_t, n_links)
    r_gs_m : ndarray, shape (n_t, n_gs, 3)
        Station positions in the propagation frame [m].
    gs_t, gs_sat, gs_idx : ndarray of int, shape (n_vis,)
        Visible station-satellite pairs, sorted by epoch.
    gs_offsets : ndarray of int, shape (n_t + 1,)
        Pairs of epoch k are ``gs_offsets[k]:gs_offsets[k + 1]``.
    sigma_m, sigma_gs_m : float
        Range standard deviations [m] (inter-satellite, station).
    n_sats : int
    """

    t_s: FloatArray
    links: IntArray
    link_active: BoolArray
    r_gs_m: FloatArray
    gs_t: IntArray
    gs_sat: IntArray
    gs_idx: IntArray
    gs_offsets: IntArray
    sigma_m: float
    sigma_gs_m: float
    n_sats: int

    @property
    def n_times(self) -> int:
        """Number of epochs."""
        return int(self.t_s.shape[0])

    @property
    def gs_visible(self) -> tuple[IntArray, IntArray, IntArray]:
        """``(t_idx, sat_idx, gs_idx)`` as used by the bounds."""
        return self.gs_t, self.gs_sat, self.gs_idx

    @property
    def anchored(self) -> bool:
        """Whether any station range is scheduled."""
        return bool(self.gs_t.size)

    def n_measurements(self) -> int:
        """Total number of scheduled ranges."""
        return int(self.link_active.sum()) + int(self.gs_t.size)

    def epoch(self, k: int) -> tuple[IntArray, IntArray, FloatArray]:
        """Active link indices, station-pair satellites and station positions of epoch ``k``."""
        sl = slice(int(self.gs_offsets[k]), int(self.gs_offsets[k + 1]))
        return (np.flatnonzero(self.link_active[k]), self.gs_sat[sl],
                self.r_gs_m[k, self.gs_idx[sl]])

    def without_stations(self) -> Schedule:
        """The anchorless schedule (inter-satellite ranges only)."""
        e = np.zeros(0, dtype=np.int64)
        return replace(self, gs_t=e, gs_sat=e.copy(), gs_idx=e.copy(),
                       gs_offsets=np.zeros(self.n_times + 1, dtype=np.int64))

    def with_outages(self, probability: float, *, rng: np.random.Generator) -> Schedule:
        """Drop every scheduled range independently with ``probability`` (a fixed pattern)."""
        p = check_range("outage probability", probability, low=0.0, high=1.0,
                        high_inclusive=False)
        keep_links = self.link_active & (rng.random(self.link_active.shape) >= p)
        keep_gs = rng.random(self.gs_t.shape) >= p
        return _with_pairs(replace(self, link_active=keep_links), self.gs_t[keep_gs],
                           self.gs_sat[keep_gs], self.gs_idx[keep_gs])


def _with_pairs(s: Schedule, t: IntArray, sat: IntArray, g: IntArray) -> Schedule:
    order = np.argsort(t, kind="stable")
    t, sat, g = (np.asarray(a, dtype=np.int64)[order] for a in (t, sat, g))
    offsets = np.searchsorted(t, np.arange(s.n_times + 1), side="left").astype(np.int64)
    return replace(s, gs_t=t, gs_sat=sat, gs_idx=g, gs_offsets=offsets)


def make_schedule(
    t_s: FloatArray,
    links: IntArray,
    link_active: BoolArray,
    n_sats: int,
    sigma_m: float,
    *,
    gs_visible: tuple[IntArray, IntArray, IntArray] | None = None,
    r_gs_m: FloatArray | None = None,
    sigma_gs_m: float | None = None,
) -> Schedule:
    """Build a :class:`Schedule` (see :class:`dyncrb.simulation.Geometry` for the inputs)."""
    t = np.asarray(t_s, dtype=float)
    sig = check_range("sigma_m", sigma_m, low=0.0, low_inclusive=False, unit="m")
    sig_gs = sig if sigma_gs_m is None else check_range("sigma_gs_m", sigma_gs_m, low=0.0,
                                                        low_inclusive=False, unit="m")
    links = np.asarray(links, dtype=np.int64).reshape(-1, 2)
    active = np.asarray(link_active, dtype=bool)
    if active.shape != (t.size, links.shape[0]):
        raise ParameterError(f"link_active has shape {active.shape}; expected "
                             f"(n_times, n_links) = ({t.size}, {links.shape[0]})")
    if gs_visible is None or r_gs_m is None:
        gs_visible = (np.zeros(0, np.int64),) * 3
        r_gs_m = np.zeros((t.size, 0, 3))
    s = Schedule(t_s=t, links=links, link_active=active, r_gs_m=np.asarray(r_gs_m, float),
                 gs_t=np.zeros(0, np.int64), gs_sat=np.zeros(0, np.int64),
                 gs_idx=np.zeros(0, np.int64), gs_offsets=np.zeros(t.size + 1, np.int64),
                 sigma_m=sig, sigma_gs_m=sig_gs, n_sats=int(n_sats))
    return _with_pairs(s, *gs_visible)


@dataclass(frozen=True, slots=True)
class Measurements:
    """The noisy ranges of one trial [m].

    Attributes
    ----------
    isl_m : ndarray, shape (n_t, n_links)
        Inter-satellite ranges; NaN where the schedule takes none.
    gs_m : ndarray, shape (n_vis,)
        Station ranges, aligned with the schedule's ``gs_t, gs_sat, gs_idx``.
    """

    isl_m: FloatArray
    gs_m: FloatArray


def true_ranges(schedule: Schedule, r_m: FloatArray) -> Measurements:
    """Noise-free ranges of a trajectory ``r_m`` (n_t, n_sats, 3) on ``schedule``."""
    r = np.asarray(r_m, dtype=float)
    if r.shape != (schedule.n_times, schedule.n_sats, 3):
        raise ParameterError(f"r_m has shape {r.shape}; expected (n_times, n_sats, 3) = "
                             f"({schedule.n_times}, {schedule.n_sats}, 3)")
    L = schedule.links
    d = np.linalg.norm(r[:, L[:, 1]] - r[:, L[:, 0]], axis=-1)
    isl = np.where(schedule.link_active, d, np.nan)
    g = np.linalg.norm(r[schedule.gs_t, schedule.gs_sat]
                       - schedule.r_gs_m[schedule.gs_t, schedule.gs_idx], axis=-1)
    return Measurements(isl_m=isl, gs_m=g)


def simulate_measurements(
    schedule: Schedule, r_m: FloatArray, *, rng_isl: np.random.Generator,
    rng_gs: np.random.Generator,
) -> Measurements:
    """Noisy ranges of the true trajectory ``r_m`` (n_t, n_sats, 3) [m] on ``schedule``."""
    clean = true_ranges(schedule, r_m)
    n_isl = rng_isl.standard_normal(clean.isl_m.shape)
    n_gs = rng_gs.standard_normal(clean.gs_m.shape)
    return Measurements(isl_m=clean.isl_m + schedule.sigma_m * n_isl,
                        gs_m=clean.gs_m + schedule.sigma_gs_m * n_gs)


def simulate_truth(
    r0_m: FloatArray, v0_m_s: FloatArray, t_s: FloatArray, *, q_m2_s3: float,
    rng: np.random.Generator, rtol: float = 1e-11,
) -> Trajectory:
    """True trajectory: two-body + J2 with white-acceleration kicks ``w_k ~ N(0, Q)`` per step.

    ``q_m2_s3 = 0`` gives the deterministic trajectory (one integration, no draws).  Otherwise
    each step of the grid ``t_s`` (uniform) is integrated from the previous, kicked state.
    """
    q = check_range("q_m2_s3", q_m2_s3, low=0.0, high=1.0, unit="m^2/s^3")
    t = np.asarray(t_s, dtype=float)
    if q == 0.0 or t.size < 2:
        return propagate_numerical(r0_m, v0_m_s, t, rtol=rtol)
    dt = np.diff(t)
    if np.ptp(dt) > 1e-9 * dt[0]:
        raise ParameterError("simulate_truth with process noise needs a uniform time grid")
    G = white_acceleration_factor(float(dt[0]), q)
    x = np.concatenate([np.asarray(r0_m, float), np.asarray(v0_m_s, float)], axis=-1)
    out = np.empty((t.size, *x.shape))
    out[0] = x
    for k in range(t.size - 1):  # sequential in time; vectorised over satellites
        step = propagate_numerical(x[:, :3], x[:, 3:], t[k:k + 2], rtol=rtol)
        x = np.concatenate([step.r_m[-1], step.v_m_s[-1]], axis=-1)
        x = x + rng.standard_normal(x.shape) @ G.T
        out[k + 1] = x
    return Trajectory(t_s=t, r_m=out[..., :3].copy(), v_m_s=out[..., 3:].copy())


__all__ = [
    "STREAMS",
    "Measurements",
    "Schedule",
    "make_schedule",
    "simulate_measurements",
    "simulate_truth",
    "trial_generators",
    "trial_seed_sequence",
    "true_ranges",
]

"""Decentralised filter by message passing over the links: a distributed information filter
whose error covariance is carried by replicas.

Why information form
--------------------
With ``Q = 0`` and block-diagonal state-transition matrices the joint information matrix of
the whole constellation keeps the sparsity of the links: prediction maps its blocks as
``Y_ij <- Phi_i^-T Y_ij Phi_j^-1`` (each satellite with its own STM and its neighbour's), and a
range adds ``u u^T / sigma^2`` to the two diagonal position blocks and subtracts it from their
link block.  So every satellite can hold its own rows of the centralised filter's information
exactly: its diagonal block, its link blocks and its share of the information vector.  What it
cannot do alone is the solve that turns information into an estimate; that is the message
passing, a fixed number of rounds per epoch (:mod:`dyncrb.estimation.message_passing`).

The estimate and its residual
-----------------------------
Satellite ``i`` keeps its estimate ``x_i`` [m, m/s] and the residual ``r_i = (y - Y x)_i`` of
the information vector.  A solver round moves ``x`` towards ``Y^-1 y``; what it has not solved
stays in ``r`` and is carried to the next epoch (``r <- Phi^-T r``, exact for linear dynamics),
so a limited number of rounds delays information but never loses it.  A range linearised at
the current estimates adds ``H^T R^-1 (z - h(x))`` to ``r``.  With unlimited rounds this is the
centralised extended information filter, equal to :class:`~dyncrb.estimation.ekf.JointEKF` to
the solver's tolerance (tests).

A satellite knows a neighbour's estimate as last received; the neighbour's later moves are
*pending* for it and enter its residual (``r_i -= Y_ij Delta_j``) when a message carrying them
arrives.  Every range exchange carries the two ends' estimates (a time-of-arrival range needs a
packet exchange anyway), so both ends linearise a range at the same point.

The range exchange carries a solver step too (``exchange_step``, default on for Chebyshev and
Jacobi): before it, every satellite takes one step on its predicted residual and the exchange
delivers that move, so an epoch has ``rounds + 1`` steps from the same ``rounds + 1`` messages
per link (larger exchange messages, :func:`bytes_per_link_epoch`).  Measured on Walker 12 x 10
(20 trials, q = 0): the pooled RMSE / joint PCRB over t >= 1000 s is 1.151 with 10 steps per
epoch, 1.089 with 11, 1.067 with 12 and 1.041 with 20 (``docs/distributed.md``): the early lag
is set by the steps per epoch.

Lost messages (``message_loss``) are handled by a synchroniser: a satellite takes its next
solver step only when it holds every active neighbour's moves up to its own step count, so the
Chebyshev (or Jacobi) iterates are exactly the lossless ones, reached after more rounds (a
residual that lacks a neighbour's move, fed into the momentum recurrence, makes the iteration
diverge: measured).  Neighbours are never more than one step apart, so a message carrying the
sender's last two moves and its step count always has what the receiver lacks.

Solvers (``solver``)
--------------------
``"chebyshev"`` (default)
    Chebyshev iteration preconditioned by the satellites' own blocks (Saad 2003, Alg. 12.1) on
    the spectrum ``[a, 2]`` of ``D^-1 Y``.  ``Y <= 2 D`` holds exactly, because every range term
    ``[[G, -G], [-G, G]] <= 2 diag(G, G)`` and prediction is a block-diagonal congruence.  One
    polynomial runs over ``cycle`` epochs: its last step is carried (transformed by ``Phi``), so
    its degree grows to ``cycle x rounds``, and every iterate's error is a scaled Chebyshev
    polynomial, at most 1 on ``[0, 2]``: nothing is amplified.  Each round a satellite sends
    its move.
``"jacobi"``
    Damped block Jacobi (``omega``): the same messages, slower.
``"gbp"``
    Gaussian belief propagation on ``Y`` with its diagonal blocks loaded by ``1 + loading``
    (precision messages carried across epochs, information messages from zero each epoch),
    then every satellite moves to its belief mean.  Without the loading the means of loopy
    GBP after a few rounds are far off (hundreds of km in the first epochs, measured) and the
    filter diverges; with it GBP is stable and slower than Chebyshev (measured, see
    ``docs/distributed.md``).

Relinearisation
---------------
A Q = 0 information filter never forgets: ranges linearised while the estimates were still
kilometres off keep their linearisation error for ever, and the local solvers' early lag keeps
the estimates off for longer than the centralised filter's.  Measured on Walker 12 x 10, this
left the filter overconfident (position NEES 1.5-1.9) and 1.2-1.4 times the centralised error
after an orbit.  So at ``relinearise_s * 2^j`` (250, 500, 1000, 2000, 4000 s by default) every
satellite rebuilds its rows of ``Y`` and its residual from the ranges it stored, linearised
along its current estimate and its copies of its neighbours' propagated back to each range's
epoch: one Gauss-Newton step of the batch problem at the current estimate (no messages beyond
the range exchange).  The two-body + J2 flow is time-reversible, so the backward flow is the
forward one from ``(r, -v)``.

The same relinearisation carried (``relinearisation="carried"``; the default with clock
states) takes process noise and clock states, where there is no batch problem to rebuild:
each satellite keeps how its ranges entered (rows, offsets, weights) and how each step
carried its residuals (``T = Phi^-1 S``), and corrects the rows, offsets and weights along
its current estimate propagated back, each correction carried to now by the same ``T``
(:meth:`DistributedFilter._relinearise_carried`).  At ``Q = 0`` it is the rebuild to 0.25 %
of what the relinearisation changes (test); on Walker 12 x 10 (one trial, q = 0) both give
RMSE 1.20-1.21 m over t >= 1000 s against 2.02 m without relinearisation.  Correcting the
offsets alone is not enough (79 % of the change left: the rows matter in the weak modes).

Clock states
------------
With a clock model and a ranging mode (:mod:`dyncrb.measurement.clock`) every satellite's
state is ``[r, v, c dt, c ddt/dt]`` (8): the clocks follow the two-state model
(:func:`~dyncrb.estimation.ekf.propagate_clock_step`), a range's row has the clock signs of
its family on the two ends' clocks (one family, or two for dual one-way), and stations'
clocks are known.  The clocks' process noise is never zero, so the congruence (below) runs
at every step, and the relinearisation is the carried one.  Without clock terms in the rows
(``two_way``), and with dual one-way ranging, whose two directions' clock terms cancel in
the information (their sum is the clock-free range, their difference the clock difference),
the information keeps orbits and clocks apart, and the congruence takes the replicas'
orbit-clock correlations as zero (they are zero; their samples are not): with two-way
ranging the orbits are exactly those of the filter without clocks (test).  The filter keeps
the correlations between a satellite's clock and its neighbours' clocks and positions that
one-way ranges need (which the consistent neighbourhood filter's covariance intersection
discards), but its 10-round solver does not resolve the weak modes of one-way links
(measured on Walker 12 x 10: kilometres; dual one-way 1.10 times the joint bound with clocks,
``docs/clocks.md``).

Error covariance by replicas
----------------------------
A satellite cannot know its marginal covariance ``(Y^-1)_ii`` without a global solve (the GBP
belief covariances of a loopy graph are not the marginals; the tests measure by how much), and
with limited rounds, losses and the approximate process noise below the estimate is not the
centralised filter's anyway.  The filter therefore carries ``M`` *replicas* of its own error:
vectors ``e_s`` with ``e_s(0) ~ N(0, P_0)``, propagated by ``Phi`` plus a draw of ``N(0, Q)`` per
step, updated with the innovation a range would have had, ``sigma xi - H e_s`` (``xi`` standard
normal, one per range: both ends of a link draw the same from a shared seed), and solved by the
*same* linear iteration, round by round, through the same losses.  In the linearised model the
error ``x_hat - x`` follows exactly this recursion with inputs of the same law, so ``P_i = (1/M)
sum_s e_{s,i} e_{s,i}^T`` is an unbiased estimate of the satellite's actual error covariance,
whatever the rounds, losses and approximations.  (The NEES with an estimated covariance has
the mean ``d M / (M - d - 1)``: 1.06 of ``d`` for the 6 states, 1.03 for the 3 positions at the
default ``M = 128``.)  The replicas travel with the estimate: ``1 + M`` columns in every message.
The ranges carry the Gaussian second-order terms of ``|d|``
(:func:`~dyncrb.estimation.neighbourhood.range_second_order`) with the line-of-sight covariance
from the replicas.

Process noise
-------------
With ``Q > 0`` the exact prediction ``(Phi Y^-1 Phi^T + Q)^-1`` is dense.  Truncating it to the
blocks of the links (or two hops) is not even positive definite (measured: the filter diverges
at once, ``studies/distributed_process_noise.py``).  Two local rules are offered.  With
``process_noise="factors"`` the filter keeps ``Y`` as a sum of **factors** that stay local:
one unary 6 x 6 factor per satellite (its prior and station ranges) and one 12 x 12 factor
per link (its accumulated ranges).  Each is propagated by the STMs of its satellites and
forgotten on its own, ``F <- (F^+ + Q_F)^+``, with every satellite's noise ``Q`` divided
among the factors that touch it: ``Q_F = blockdiag(Q / w_i, Q / w_j)``, the shares ``w`` of
one satellite summing to 1 in proportion to ``tr(Q F_ii)``.  Treating the factors' predicted
errors as independent with these inflated noises is covariance intersection on the shared process
noise: the predicted information never exceeds the exact one, every factor stays positive
semi-definite (so ``Y <= 2 D`` still holds for the Chebyshev spectrum), the sparsity of the
links is kept exactly, and it is exact when a satellite's factors are proportional.  Each end
of a link holds its factor (both see the same ranges, linearised at the same point) and needs
the other end's share total: one number per direction and epoch.  Each factor carries its
own residual exactly, ``r_F <- (I + F~ Q_F)^-1 T^-T r_F`` (:func:`forget_factors`; local),
both ends of a link keeping their view of the link factor's residual at the other's position
they know: the filter converges to the factors' fused estimate ``Y^-1 sum eta_F``.

Measured with exact solves on Walker 12 x 10 at q = 1e-6 (the actual error covariance of each
rule, ``studies/distributed_process_noise.py``): RMSE / joint PCRB over t >= 1000 s **1.35**
with the factors, against **2.27** with the congruence ``Y <- S^T Y S`` (the default,
``process_noise="congruence"``: ``S = blockdiag(S_i)``, ``S_i^T P_i^-1 S_i = (P_i + Q)^-1``
from the satellite's replica covariance; every marginal grows by ``Q`` but every correlation
is kept, so the relative positions, which the ranges measure, never lose what the process
noise takes from them).  With exact solves the fused estimate is 1.49.  But with 10 solver
rounds per epoch the factor rule is worse (Walker, 20 trials: 52 times the joint PCRB over
t >= 1000 s, 1.58 late in the orbit, against 2.35 with the congruence): the weakest modes of
the information it leaves are below the Chebyshev interval and take thousands of seconds to
solve from a kilometre prior, so the congruence stays the default.  The rebuild needs
``Q = 0``; the carried relinearisation takes ``Q > 0`` with the congruence (at q = 1e-6 on
Walker 12 x 10 it does not help: RMSE 30.8 m over t >= 1000 s against 29.3 m without, one
trial; there the congruence, not the linearisation, is the loss).

Rounds and bytes
----------------
Per epoch: one range exchange per active link (each end's estimate and replicas, ``6 (1 + M)``
numbers, and the move of the exchange step), then ``rounds`` solver rounds of ``6 (1 + M)``
numbers (GBP: plus a 21-number precision).  :meth:`DistributedFilter.bytes_per_link_epoch`
counts them (float64, both directions).

Units: metres, seconds; states ``[r, v]`` (with clocks ``[r, v, c dt, c ddt/dt]``) in the
propagation frame.

References: Saad (2003), *Iterative methods for sparse linear systems*, ch. 12; Weiss &
Freeman (2001) and Bickson (2008) for GBP; Murai et al. (2022), "Robot Web"; Thrun et al.
(2004) and Eustice et al. (2006) on sparse information filters; Evensen (2009) on ensembles
of error realisations.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.sparse as sp

from dyncrb._typing import FloatArray
from dyncrb._validation import ParameterError, check_int, check_range
from dyncrb.clocks import ClockModel
from dyncrb.estimation.ekf import (
    check_clock_run_inputs,
    propagate_clock_step,
    propagate_step,
    state_process_noise,
)
from dyncrb.estimation.message_passing import BlockSparse, DirectedEdges, GaussianBP
from dyncrb.measurement.clock import clock_states, families_at
from dyncrb.measurement.model import RangeModel, range_geometry
from dyncrb.montecarlo.estimators import (
    EstimatorDiverged,
    FilterRecord,
    Recorder,
    check_run_inputs,
)

SOLVERS = ("chebyshev", "jacobi", "gbp")
RELINEARISATIONS = ("rebuild", "carried")
PROCESS_NOISE_RULES = ("congruence", "factors")
# the synchronised solvers, whose range exchange carries a step (GBP moves after its rounds)
EXCHANGE_STEP_SOLVERS = ("chebyshev", "jacobi")
DEFAULT_ROUNDS = 10
DEFAULT_REPLICAS = 128
DEFAULT_RELINEARISE_S = 250.0
_BYTES = 8  # float64


def _t(a: FloatArray) -> FloatArray:
    return np.swapaxes(a, -1, -2)


def _add_blocks(target: FloatArray, idx: np.ndarray, blocks: FloatArray) -> None:
    """``target[idx] += blocks`` with repeated indices summed (by a sparse sum: far faster
    than ``np.add.at`` for many columns)."""
    if idx.size:
        m = idx.size
        S = sp.csr_matrix((np.ones(m), (idx, np.arange(m))), shape=(target.shape[0], m))
        target += (S @ blocks.reshape(m, -1)).reshape(target.shape)


def _pad(u: FloatArray, d: int = 6, clock_sign: float = 0.0) -> FloatArray:
    """Range Jacobian rows (m, d) of lines of sight ``u`` (m, 3): ``[u^T, 0]``, and with clock
    states (``d = 8``, ``[r, v, c dt, c ddt/dt]``) ``[u^T, 0, s, 0]``, ``s = clock_sign``."""
    out = np.concatenate([u, np.zeros_like(u)] + ([np.zeros((u.shape[0], d - 6))]
                                                  if d > 6 else []), axis=-1)
    if d > 6:
        out[:, 6] = clock_sign
    return out


def _sqrt_psd(Q: FloatArray) -> FloatArray:
    """A square root ``L L^T = Q`` of a positive semi-definite process noise (d, d), singular
    ones too (the orbit's block is zero at q = 0; a clock without random-walk frequency noise
    has a rank-one block): ``V diag(sqrt(lambda))`` of its eigendecomposition."""
    lam, V = np.linalg.eigh(0.5 * (Q + Q.T))
    return V * np.sqrt(np.maximum(lam, 0.0))[None, :]


def _forget(F: FloatArray, Qf: FloatArray, r: FloatArray | None = None
            ) -> tuple[FloatArray, FloatArray | None]:
    """``(F^+ + Qf)^+`` of positive semi-definite factors ``F`` (..., d, d), singular ones
    too: ``F (I + Qf F)^-1``, symmetrised; and the factors' information vectors (or
    residuals) ``r`` (..., d, C) carried with them, ``(I + F Qf)^-1 r``."""
    Minv = np.linalg.inv(np.eye(F.shape[-1]) + Qf @ F)
    out = F @ Minv
    return 0.5 * (out + _t(out)), (None if r is None else _t(Minv) @ r)


class _Linearisation:
    """How the ranges of one epoch entered the information (for
    :meth:`DistributedFilter._relinearise_carried`): the row families ``(w_f, s_0, s_1,
    s_station)``; for the links (in the order of the epoch's active links) and the stations
    (in the model's order) the lines of sight ``u`` (m, 3) of the rows, the offsets in effect
    ``c`` (m,) [m] (the position part: ``h + b - u^T (r_a - r_b)``) and per family the
    weights ``w`` (m,) [1/m^2]."""

    __slots__ = ("families", "gs_c", "gs_u", "gs_w", "link_c", "link_u", "link_w")

    def __init__(self, families: tuple[tuple[float, float, float, float], ...]) -> None:
        self.families = families
        self.link_u: FloatArray | None = None
        self.link_c: FloatArray | None = None
        self.link_w: list[FloatArray] = []
        self.gs_u: FloatArray | None = None
        self.gs_c: FloatArray | None = None
        self.gs_w: list[FloatArray] = []


def _old_innovations(c: FloatArray, u: FloatArray, dr: FloatArray, de: FloatArray,
                     z: FloatArray, w: FloatArray, xi: FloatArray, hc: FloatArray | None,
                     dc: FloatArray | None) -> FloatArray:
    """Innovations (m, 1 + M) of ranges ``z`` under an earlier linearisation: the row ``u``
    (m, 3), the offset ``c`` (m,) and the weight ``w`` (m,), evaluated at the relative
    positions ``dr`` (m, 3) and the replicas' ``de`` (m, 3, M) with the draws ``xi`` (m, M)
    and the clock terms ``hc`` (m,) and ``dc`` (m, M) (none without clocks)."""
    out = np.empty((z.size, 1 + xi.shape[1]))
    out[:, 0] = z - c - np.einsum("ma,ma->m", u, dr)
    out[:, 1:] = xi / np.sqrt(w)[:, None] - np.einsum("ma,mas->ms", u, de)
    if hc is not None and dc is not None:
        out[:, 0] -= hc
        out[:, 1:] -= dc
    return out


def forget_factors(U: FloatArray, F: FloatArray, links: np.ndarray, Pi: FloatArray,
                   Q: FloatArray, ru: FloatArray | None = None, rf: FloatArray | None = None
                   ) -> tuple[FloatArray, ...]:
    """The factor-wise prediction of the information (module docstring, Process noise).

    Parameters
    ----------
    U : ndarray, shape (n, 6, 6)
        Unary factors (prior and station ranges) at the last epoch [1/m^2, s/m^2, s^2/m^2].
    F : ndarray, shape (E, 12, 12)
        Link factors on ``(x_i, x_j)``, ``(i, j) = links[e]``.
    links : ndarray of int, shape (E, 2)
    Pi : ndarray, shape (n, 6, 6)
        Inverses of the satellites' STMs over the step.
    Q : ndarray, shape (6, 6)
        Every satellite's process noise over the step [m^2, m^2/s, m^2/s^2].
    ru, rf : ndarray, shape (n, 6, C) and (E, 12, C), optional
        The factors' information vectors, or their residuals ``eta_F - F x`` at an estimate
        ``x`` (columns: the estimate and any replicas), carried with them when both are given.

    Returns
    -------
    U, F : ndarray
        The predicted factors: propagated, ``F <- T^-T F T^-1`` (``T`` the STMs of the
        factor's satellites), and forgotten, ``F <- (F^+ + Q_F)^+`` with ``Q_F =
        blockdiag(Q / w)`` over the factor's satellites and shares ``w`` of each satellite
        in proportion to ``tr(Q F_ii)`` (summing to 1).  Their sum never exceeds the exact
        ``(Phi Y^-1 Phi^T + Q)^-1`` of their sum ``Y`` (covariance intersection on the
        shared noise), and equals it when a satellite's factors are proportional.
    ru, rf : ndarray
        Only when given: carried exactly as each factor's own prediction carries its
        information vector, ``r <- (I + F~ Q_F)^-1 T^-T r`` (``F~`` the propagated factor):
        a factor read as a Gaussian pseudo-measurement ``(F, eta)`` of its satellites' states
        keeps its mean, and a residual at ``x`` becomes the residual at ``T x`` (since
        ``(I + F~ Q_F)^-1 T^-T F = F' T``), so the moves of an estimate can be taken in after
        the prediction with the new factors.
    """
    a, b = links[:, 0], links[:, 1]
    carry = ru is not None and rf is not None
    U = _t(Pi) @ U @ Pi
    T = np.zeros((a.size, 12, 12))
    T[:, :6, :6], T[:, 6:, 6:] = Pi[a], Pi[b]
    F = _t(T) @ F @ T
    if carry:
        ru, rf = _t(Pi) @ ru, _t(T) @ rf
    su = np.einsum("ab,nba->n", Q, U)
    sa = np.einsum("ab,lba->l", Q, F[:, :6, :6])
    sb = np.einsum("ab,lba->l", Q, F[:, 6:, 6:])
    tot = su.copy()
    np.add.at(tot, a, sa)
    np.add.at(tot, b, sb)
    tot = np.maximum(tot, np.finfo(float).tiny)
    floor = 1e-12  # a factor with a smaller share has nothing left worth keeping
    U, ru = _forget(U, Q / np.maximum(su / tot, floor)[:, None, None], ru if carry else None)
    Qf = np.zeros_like(F)
    Qf[:, :6, :6] = Q / np.maximum(sa / tot[a], floor)[:, None, None]
    Qf[:, 6:, 6:] = Q / np.maximum(sb / tot[b], floor)[:, None, None]
    F, rf = _forget(F, Qf, rf if carry else None)
    return (U, F, ru, rf) if carry else (U, F)


_SWAP = np.r_[6:12, 0:6]  # (x_i, x_j) <-> (x_j, x_i)


def _receiver_first(F: FloatArray) -> FloatArray:
    """Link factors (E, 12, 12) on ``(x_i, x_j)`` in the order of the directed edges'
    receivers (2E, 12, 12): edge ``e < E`` is received by ``j``, ``(x_j, x_i)``; ``e >= E``
    by ``i``."""
    return np.concatenate([F[:, _SWAP][:, :, _SWAP], F])


def _add_link_information(diag: FloatArray, off: FloatArray, r: FloatArray,
                          act: np.ndarray, i: np.ndarray, j: np.ndarray, A: FloatArray,
                          B: FloatArray, w: FloatArray, inn: FloatArray) -> None:
    """Add ranges between ``i`` and ``j`` (links ``act``) with Jacobian rows ``A`` on ``i``
    and ``-B`` on ``j`` (m, 6), weights ``w`` (m,) and innovations ``inn`` (m, C): the
    information ``w A^T A``, ``w B^T B`` on the diagonal, ``-w A^T B`` on the link, and
    ``+-w A^T inn`` to the residuals."""
    wA, wB = w[:, None] * A, w[:, None] * B
    _add_blocks(diag, i, wA[:, :, None] * A[:, None, :])
    _add_blocks(diag, j, wB[:, :, None] * B[:, None, :])
    off[act] -= wA[:, :, None] * B[:, None, :]
    _add_blocks(r, i, wA[:, :, None] * inn[:, None, :])
    _add_blocks(r, j, -wB[:, :, None] * inn[:, None, :])


def _add_station_information(diag: FloatArray, r: FloatArray, sat: np.ndarray,
                             A: FloatArray, w: FloatArray, inn: FloatArray) -> None:
    """Add station ranges of satellites ``sat`` (Jacobian rows ``A`` (m, 6))."""
    wA = w[:, None] * A
    _add_blocks(diag, sat, wA[:, :, None] * A[:, None, :])
    _add_blocks(r, sat, wA[:, :, None] * inn[:, None, :])


def relinearisation_epochs(t_s: FloatArray, first_s: float | None, q_m2_s3: float = 0.0,
                           ratio: float = 2.0) -> list[int]:
    """Indices of the epochs at ``t_s[0] + first_s * ratio^j`` (the first epoch at or after each);
    none for ``first_s = None`` or with process noise (``q_m2_s3 > 0``: the states are not
    functions of the current ones, so there is no batch problem to relinearise).

    Parameters
    ----------
    t_s : ndarray, shape (n_times,)
        Epochs [s], increasing.
    first_s : float or None
        First relinearisation time after ``t_s[0]`` [s] (> 0; the function does not check
        it); then every doubling of it up to ``t_s[-1]``.  ``None``: never.
    q_m2_s3 : float, default 0.0
        White-acceleration intensity of the filter's process noise [m^2/s^3]; ``> 0`` gives
        no relinearisation.
    ratio : float, default 2.0
        Growth of the relinearisation times (> 1; the function does not check it).

    Returns
    -------
    list of int
        Epoch indices, increasing and distinct (two times that fall into the same step give
        one index); empty for ``first_s = None``, ``q_m2_s3 > 0`` or fewer than two epochs.
    """
    t = np.asarray(t_s, dtype=float)
    if first_s is None or q_m2_s3 > 0 or t.size < 2:
        return []
    out: list[int] = []
    first = check_range("first_s", first_s, low=0.0, low_inclusive=False, unit="s")
    j = 0
    # the times first * ratio^j, each with a relative allowance for its rounding (so that
    # 250 * sqrt(2)^2 is the epoch at 500 s)
    while t[0] + (ts := first * ratio**j) * (1.0 - 1e-12) <= t[-1]:
        k = int(np.searchsorted(t, t[0] + ts * (1.0 - 1e-12)))
        if k not in out:
            out.append(k)
        j += 1
    return out


def default_relinearisation(clocked: bool) -> str:
    """How the filter relinearises unless told: ``"carried"`` with clock states (their noise
    is never zero, so there is no batch problem to rebuild), else ``"rebuild"``."""
    return "carried" if clocked else "rebuild"


def scheduled_relinearisations(t_s: FloatArray, first_s: float | None, q_m2_s3: float,
                               ratio: float, relinearisation: str, factors: bool) -> list[int]:
    """The epochs at which the filter relinearises: :func:`relinearisation_epochs`, with
    process noise too for the ``"carried"`` relinearisation, never with the factor-wise
    process noise (``factors``).

    Parameters
    ----------
    t_s : ndarray, shape (n_times,)
        Epochs [s], increasing.
    first_s : float or None
        First relinearisation time after ``t_s[0]`` [s] (None: never).
    q_m2_s3 : float
        White-acceleration intensity of the filter's process noise [m^2/s^3].
    ratio : float
        Growth of the relinearisation times.
    relinearisation : {"rebuild", "carried"}
        How the filter relinearises.
    factors : bool
        Whether the factor-wise process noise is in use (``q > 0`` and ``"factors"``).

    Returns
    -------
    list of int
        Epoch indices, increasing and distinct.
    """
    if factors:
        return []
    return relinearisation_epochs(t_s, first_s, 0.0 if relinearisation == "carried"
                                  else q_m2_s3, ratio)


def steps_per_epoch(rounds: int, solver: str, exchange_step: bool = True) -> int:
    """Solver steps per epoch without losses: the ``rounds`` and, for the solvers of
    :data:`EXCHANGE_STEP_SOLVERS` with ``exchange_step``, the step the range exchange
    carries.

    Parameters
    ----------
    rounds : int
        Solver rounds per epoch.
    solver : {"chebyshev", "jacobi", "gbp"}
        The message-passing solver.
    exchange_step : bool, default True
        Whether the range exchange carries a step (the filter's default).

    Returns
    -------
    int
        Steps per epoch.
    """
    return rounds + int(exchange_step and solver in EXCHANGE_STEP_SOLVERS)


def bytes_per_link_epoch(rounds: int, solver: str, replicas: int,
                         message_loss: float = 0.0, exchange_step: bool = True,
                         shares: bool = False, state_dim: int = 6) -> dict[str, int]:
    """Bytes per active link and epoch, both directions, float64: the range exchange (each
    end's estimate and replicas, and the moves it delivers) and the solver rounds;
    ``estimate_only_total`` is what the same messages would cost without the replicas.  On
    lossy links (``message_loss > 0``) a Chebyshev or Jacobi message, the range exchange
    included, carries the sender's last two moves and its step count (the synchroniser of
    :meth:`DistributedFilter._solve_synchronised`); without losses one move.

    With ``C = 1 + replicas`` columns and ``d`` states per satellite (6, or 8 with clock
    states) a range exchange sends ``d C`` numbers each way for the estimate, plus the moves
    it delivers: ``d C`` for the exchange step (Chebyshev, Jacobi, lossless), ``2 d C + 1`` on
    lossy links (the last two moves and the step count: the moves of lost solver messages,
    and the exchange step's), ``d C`` for GBP (its move after the rounds); a Chebyshev or
    Jacobi round ``d C`` (lossy: ``2 d C + 1``) and a GBP round ``d (d + 1) / 2 + d C`` (the
    symmetric precision message and the information columns); 8 bytes each.

    Parameters
    ----------
    rounds : int
        Solver rounds per epoch.
    solver : {"chebyshev", "jacobi", "gbp"}
        The message-passing solver.
    replicas : int
        Error replicas ``M`` carried beside the estimate.
    message_loss : float, default 0.0
        Probability that a solver message is lost, in [0, 1); only whether it is positive
        matters.
    exchange_step : bool, default True
        Whether the range exchange carries a solver step (Chebyshev and Jacobi; GBP ignores
        it), as :class:`DistributedFilter` does by default.
    shares : bool, default False
        Whether the range exchange carries the sender's share total of the factor-wise
        process noise (``process_noise="factors"`` with ``Q > 0``): one number each way.
    state_dim : int, default 6
        States per satellite: 6, or 8 with clock states.

    Returns
    -------
    dict of str to int
        Bytes per active link and epoch, both directions: ``range_exchange``, ``solver``
        and their sum ``total``, and ``estimate_only_total`` (the same with ``replicas = 0``).

    Raises
    ------
    ParameterError
        For a solver not in :data:`SOLVERS`, negative rounds or replicas, or a loss
        probability outside [0, 1).
    """
    if solver not in SOLVERS:
        raise ParameterError(f"solver = {solver!r} is not one of {', '.join(SOLVERS)}")
    check_int("rounds", rounds, low=0)
    check_int("replicas", replicas, low=0)
    check_range("message_loss", message_loss, low=0.0, high=1.0, high_inclusive=False)
    d = check_int("state_dim", state_dim, low=6, high=8)
    moves = 2 if (message_loss > 0 and solver != "gbp") else 1

    def per(C: int) -> dict[str, int]:
        msg = (d * (d + 1) // 2 + d * C) if solver == "gbp" else (d * C * moves + (moves - 1))
        if solver == "gbp":
            carried = d * C
        elif moves == 2:
            carried = msg
        else:
            carried = d * C if exchange_step else 0
        out = {"range_exchange": 2 * (d * C + carried + int(shares)) * _BYTES,
               "solver": 2 * rounds * msg * _BYTES}
        out["total"] = out["range_exchange"] + out["solver"]
        return out

    out = per(1 + replicas)
    out["estimate_only_total"] = per(1)["total"]
    return out


class DistributedFilter:
    """Distributed information filter with replica covariances (module docstring).

    Parameters
    ----------
    model : RangeModel
        The ranges taken at every epoch and their noise.
    q_m2_s3 : float
        White-acceleration intensity [m^2/s^3] of the filter's process noise (>= 0).
    rounds : int
        Solver rounds (messages per link and direction) per epoch (1 ... 1000).
    solver : {"chebyshev", "jacobi", "gbp"}
        The message-passing solver (module docstring).
    replicas : int
        Error replicas ``M`` behind the covariance (8 ... 4096).
    message_loss : float
        Probability that a solver message is lost, in [0, 1) (range exchanges are not: a
        range exists only if its exchange went through).
    cheb_low : float
        Lower end ``a`` of the Chebyshev spectrum, in (0, 1).
    cycle : int
        Epochs per Chebyshev polynomial (1 ... 100000): ``cycle`` times the steps of an epoch.
    omega : float
        Jacobi relaxation, in (0, 2).
    loading : float
        GBP diagonal loading (>= 0).
    relinearise_s : float or None
        First relinearisation time after the first epoch [s]; then at ``relinearise_s *
        relinearise_ratio^j`` (the rebuild: ``Q = 0`` only; None: never).
    relinearise_ratio : float
        Growth of the relinearisation times, in (1, 100] (default 2: the doubling).
    second_order : bool
        Second-order range terms.
    rtol : float
        Tolerance of the prediction integrator.
    exchange_step : bool
        Chebyshev and Jacobi: take one solver step before the range exchange and deliver its
        move with it (module docstring); GBP: ignored.
    process_noise : {"congruence", "factors"}
        How the information forgets with ``Q > 0`` (module docstring; default the congruence:
        the factors are better with exact solves, but 10 rounds do not solve their system).
    clock : ClockModel, optional
        Every satellite's oscillator (:mod:`dyncrb.clocks`): the states become ``[r, v, c dt,
        c ddt/dt]`` (8 per satellite; module docstring, Clock states).  With ``ranging``.
    ranging : str, optional
        The ranging mode of the measurements (:mod:`dyncrb.measurement.clock`), with
        ``clock``.
    relinearisation : {"rebuild", "carried"}, optional
        How it relinearises (module docstring): the ``Q = 0`` Gauss-Newton ``"rebuild"``
        (the default without clock states; none with ``Q > 0``) or the corrections
        ``"carried"`` by the filter's own transformations (the default with clock states;
        with process noise too, not with ``process_noise="factors"``).
    """

    def __init__(self, model: RangeModel, *, q_m2_s3: float = 0.0,
                 rounds: int = DEFAULT_ROUNDS, solver: str = "chebyshev",
                 replicas: int = DEFAULT_REPLICAS, message_loss: float = 0.0,
                 cheb_low: float = 3e-4, cycle: int = 10, omega: float = 0.7,
                 loading: float = 0.3,
                 relinearise_s: float | None = DEFAULT_RELINEARISE_S,
                 relinearise_ratio: float = 2.0, second_order: bool = True, rtol: float = 1e-11,
                 exchange_step: bool = True, process_noise: str = "congruence",
                 clock: ClockModel | None = None, ranging: str | None = None,
                 relinearisation: str | None = None) -> None:
        if solver not in SOLVERS:
            raise ParameterError(f"solver = {solver!r} is not one of {', '.join(SOLVERS)}")
        if process_noise not in PROCESS_NOISE_RULES:
            raise ParameterError(f"process_noise = {process_noise!r} is not one of "
                                 f"{', '.join(PROCESS_NOISE_RULES)}")
        self.process_noise = process_noise
        self.model = model
        self.q = check_range("q_m2_s3", q_m2_s3, low=0.0, high=1.0, unit="m^2/s^3")
        self.rounds = check_int("rounds", rounds, low=1, high=1000)
        self.solver = solver
        self.M = check_int("replicas", replicas, low=8, high=4096)
        self.p_loss = check_range("message_loss", message_loss, low=0.0, high=1.0,
                                  high_inclusive=False)
        self.cheb_low = check_range("cheb_low", cheb_low, low=0.0, high=1.0,
                                    low_inclusive=False, high_inclusive=False)
        self.cycle = check_int("cycle", cycle, low=1, high=100000)
        self.omega = check_range("omega", omega, low=0.0, high=2.0, low_inclusive=False,
                                 high_inclusive=False)
        self.loading = check_range("loading", loading, low=0.0, high=1e6)
        self.relinearise_s = (None if relinearise_s is None else
                              check_range("relinearise_s", relinearise_s, low=0.0,
                                          low_inclusive=False, unit="s"))
        self.relinearise_ratio = check_range("relinearise_ratio", relinearise_ratio, low=1.0,
                                             high=100.0, low_inclusive=False)
        self.second_order = bool(second_order)
        self.rtol = rtol
        self.exchange_step = bool(exchange_step) and solver in EXCHANGE_STEP_SOLVERS
        self.edges = DirectedEdges.of(model.links, model.n_sats)
        self.clock = clock
        self.ranging, self.d = clock_states(model, clock, ranging)  # d: states per satellite
        self.decoupled = self.ranging is not None and self.ranging.orbits_apart
        if clock is not None and process_noise == "factors":
            raise ParameterError("process_noise = 'factors' does not take clock states; use "
                                 "'congruence'")
        self.factors = self.q > 0 and process_noise == "factors"
        if relinearisation is None:
            relinearisation = default_relinearisation(clock is not None)
        if relinearisation not in RELINEARISATIONS:
            raise ParameterError(f"relinearisation = {relinearisation!r} is not one of "
                                 f"{', '.join(RELINEARISATIONS)}")
        if relinearisation == "rebuild" and clock is not None:
            raise ParameterError("relinearisation = 'rebuild' does not take clock states (it "
                                 "solves the Q = 0 batch problem); use 'carried'")
        if relinearisation == "carried" and self.factors:
            raise ParameterError("relinearisation = 'carried' does not take process_noise = "
                                 "'factors'")
        self.relinearisation = relinearisation

    def _check_diverged(self, x: FloatArray, radius0: FloatArray, k: int) -> None:
        """Raise :class:`EstimatorDiverged` when an estimate's orbit radius changed by half."""
        rn = np.linalg.norm(x[:, :3], axis=1)
        bad = ~np.isfinite(rn) | (np.abs(rn - radius0) > 0.5 * radius0)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise EstimatorDiverged(
                f"distributed filter diverged at epoch {k} (t = {self.model.t_s[k]:g} s): "
                f"satellite {i}'s estimate is at radius {rn[i] / 1e3:.0f} km, started at "
                f"{radius0[i] / 1e3:.0f} km (solver {self.solver}, {self.rounds} rounds, "
                f"message_loss {self.p_loss:g}{self._ranging_note()})")

    def _ranging_note(self) -> str:
        """The ranging mode for a divergence message (with clock states)."""
        if self.ranging is None:
            return ""
        if self.decoupled:
            return f", ranging {self.ranging.ranging}"
        return (f", ranging {self.ranging.ranging}, whose one-way links its solver does not "
                "resolve: docs/clocks.md")

    def relinearisation_epochs(self) -> list[int]:
        """Epoch indices at which the filter relinearises (``relinearise_s * ratio^j``; with
        process noise too where the corrections are carried, module docstring)."""
        return scheduled_relinearisations(self.model.t_s, self.relinearise_s, self.q,
                                          self.relinearise_ratio, self.relinearisation,
                                          self.factors)

    def bytes_per_link_epoch(self) -> dict[str, int]:
        """Bytes per active link and epoch, both directions (float64)."""
        return bytes_per_link_epoch(self.rounds, self.solver, self.M, self.p_loss,
                                    self.exchange_step, shares=self.factors,
                                    state_dim=self.d)

    @property
    def steps_per_epoch(self) -> int:
        """Solver steps per epoch without losses (:func:`steps_per_epoch`)."""
        return steps_per_epoch(self.rounds, self.solver, self.exchange_step)

    # --- the filter -------------------------------------------------------------------------

    def _predict(self, st: _State, dt: float, k: int) -> None:
        """Predict to epoch ``k`` over ``dt`` [s]: estimates, replicas, information,
        residuals and pending moves by the STMs, then the process noise (module docstring)."""
        if self.clock is None:
            x, Phi = propagate_step(st.x, dt, rtol=self.rtol)
        else:
            x, Phi = propagate_clock_step(st.x, dt, self.clock, rtol=self.rtol)
        Pi = np.linalg.inv(Phi)
        st.x = x
        st.e = Phi @ st.e
        Y, g = st.Y, self.edges
        Y.diag = _t(Pi) @ Y.diag @ Pi
        a, b = g.links[:, 0], g.links[:, 1]
        Y.off = _t(Pi[a]) @ Y.off @ Pi[b]
        st.r = _t(Pi) @ st.r
        for name in ("pending", "pending_hi"):  # the moves waiting on edges (few, if any)
            moves = getattr(st, name)
            held = np.flatnonzero(moves.reshape(moves.shape[0], -1).any(axis=1))
            if held.size:
                moves[held] = Phi[g.src[held]] @ moves[held]
        st.step = Phi @ st.step
        if st.bp is not None:
            st.bp.transform(Pi)
        Q = state_process_noise(dt, self.q, self.clock)
        T = Pi
        if Q is not None:
            if self.factors:
                self._forget_factors(st, Pi, Q)
            else:
                T = Pi @ self._process_noise(st, Q)
            # the truth's kick: not a move of any estimate, so nothing pending
            Lq = np.linalg.cholesky(Q) if self.clock is None else _sqrt_psd(Q)
            st.e += Lq @ st.rng.standard_normal((x.shape[0], self.d, self.M))
        if st.T_hist is not None:
            st.T_hist[k] = T  # how this step carried the residuals: r <- T^T r

    def _process_noise(self, st: _State, Q: FloatArray) -> FloatArray:
        """``Y <- S^T Y S`` with ``S = blockdiag(S_i)`` chosen from the satellites' own
        error covariances ``P_i`` (their replicas): ``S_i^T P_i^-1 S_i = (P_i + Q)^-1``, so
        each marginal grows by exactly ``Q`` and the correlations between satellites are
        kept (module docstring); the residuals follow, ``r <- S^T r``.  Returns ``S``
        (n, d, d)."""
        Y = st.Y
        a, b = self.edges.links[:, 0], self.edges.links[:, 1]
        P = st.covariances()
        if self.decoupled:
            # the information keeps orbits and clocks apart (two-way, dual one-way): so must
            # the congruence, whatever the replicas' sample correlations between them
            P[:, :6, 6:] = 0.0
            P[:, 6:, :6] = 0.0
        L = np.linalg.cholesky(P)
        Ln = np.linalg.cholesky(P + Q)
        S = L @ np.linalg.inv(Ln)  # S^T P^-1 S = Ln^-T L^T L^-T L^-1 L Ln^-1 = (P + Q)^-1
        Y.diag = _t(S) @ Y.diag @ S
        Y.diag = 0.5 * (Y.diag + _t(Y.diag))
        Y.off = _t(S[a]) @ Y.off @ S[b]
        st.r = _t(S) @ st.r
        return S

    def _forget_factors(self, st: _State, Pi: FloatArray, Q: FloatArray) -> None:
        """Propagate the unary and link factors by the STM inverses ``Pi`` and forget each on
        its own with its shares of ``Q`` (module docstring), each carrying its residuals
        exactly (:func:`forget_factors`); rebuild ``Y`` and every satellite's residual from
        them.  Both ends of a link carry their own view of its factor's residual: the moves
        each has not yet taken in are taken in later with the new factor, which is exact
        (:func:`forget_factors`, Returns)."""
        Y, g = st.Y, self.edges
        E, C = g.n_links, st.Ru.shape[-1]
        a, b = g.links[:, 0], g.links[:, 1]
        rf = np.concatenate([st.R[:E][:, _SWAP], st.R[E:]], axis=-1)  # link order
        U, F, ru, rf = forget_factors(st.U, st.F, g.links, Pi, Q, st.Ru, rf)
        st.U, st.F, st.Ru = U, F, ru
        st.R = np.concatenate([rf[:, :, :C][:, _SWAP], rf[:, :, C:]])
        st.Fd = _receiver_first(F)
        diag = U.copy()
        _add_blocks(diag, a, F[:, :6, :6])
        _add_blocks(diag, b, F[:, 6:, 6:])
        Y.diag, Y.off = 0.5 * (diag + _t(diag)), F[:, :6, 6:].copy()
        st.r = st.Ru + g.gather(st.R[:, :6])

    def _hear(self, st: _State, heard: FloatArray) -> None:
        """Receivers take in their senders' moves ``heard`` (2E, d, 1 + M; zero where none):
        into their residuals by the link blocks, and (factors) into their views of the link
        factors' residuals."""
        st.r -= self.edges.gather(st.Y.edge_blocks() @ heard)
        if self.factors:
            st.R -= st.Fd[:, :, 6:] @ heard

    def _refresh(self, st: _State, dmask: np.ndarray) -> None:
        """Messages over the directed edges ``dmask`` carried the senders' current states:
        their pending moves enter the receivers' residuals."""
        if not dmask.any():
            return
        self._hear(st, np.where(dmask[:, None, None], st.pending, 0.0))
        st.pending[dmask] = 0.0

    def _range_terms(self, k: int, x: FloatArray, e: FloatArray, meas: Any,
                     noise: np.random.Generator, old: _Linearisation | None = None
                     ) -> tuple[list[tuple[Any, ...]], list[tuple[Any, ...]], _Linearisation]:
        """The ranges of epoch ``k`` linearised at the estimates ``x`` (n, d) with the
        replicas ``e`` (n, d, M): per row family of the ranging mode (one without clock
        states) the links' ``(act, i, j, A, B, w, inn)`` (rows ``A`` on ``i`` and ``-B`` on
        ``j``, (m, d); weights ``w`` [1/m^2]; innovations ``inn`` (m, 1 + M) [m]) and the
        stations' ``(sat, A, w, inn)``, and the epoch's :class:`_Linearisation`.  The
        replicas' range noise comes from ``noise``: the links family after family, then the
        stations.  With ``old`` (the epoch's earlier linearisation), each family's terms are
        followed by the old rows' terms at the same ``x`` and ``e`` and the same noise,
        weighted ``-w_old``: together the change of the epoch's information and residual
        (:meth:`_relinearise_carried`)."""
        s, d = self.model, self.d
        act, gs_sat, gs_pos = s.epoch(k)
        sl = slice(int(s.gs_offsets[k]), int(s.gs_offsets[k + 1]))
        if self.ranging is None:
            fams: tuple[tuple[float, float, float, float], ...] = ((1.0, 0.0, 0.0, 0.0),)
            z_isl, z_gs = meas.isl_m[None, k, act], meas.gs_m[None, sl]
        else:
            fams = families_at(self.ranging.ranging, k)
            z_isl, z_gs = meas.isl_m[:, k, act], meas.gs_m[:, sl]
        links: list[tuple[Any, ...]] = []
        stations: list[tuple[Any, ...]] = []
        lin = _Linearisation(fams)
        if act.size:
            i, j = s.links[act, 0], s.links[act, 1]
            h, u = range_geometry(x[i, :3], x[j, :3])
            de = e[i, :3] - e[j, :3]
            so = self._second_order(u, h, de)
            lin.link_u = u
            lin.link_c = h + so[0] - np.einsum("ma,ma->m", u, x[i, :3] - x[j, :3])
            for f, (wf, s0, s1, _sg) in enumerate(fams):
                hc = dc = None
                if d > 6 and (s0 or s1):  # the clock terms s0 c dt_i + s1 c dt_j
                    hc, dc = s0 * x[i, 6] + s1 * x[j, 6], s0 * e[i, 6] + s1 * e[j, 6]
                xi = noise.standard_normal((act.size, self.M))
                w, inn = self._innovations(u, h, de, z_isl[f], s.sigma_m / np.sqrt(wf), xi,
                                           hc, dc, so)
                links.append((act, i, j, _pad(u, d, s0), _pad(u, d, -s1), w, inn))
                lin.link_w.append(w)
                if old is not None and old.link_u is not None:
                    u_o, w_o = old.link_u, old.link_w[f]
                    links.append((act, i, j, _pad(u_o, d, s0), _pad(u_o, d, -s1), -w_o,
                                  _old_innovations(old.link_c, u_o, x[i, :3] - x[j, :3], de,
                                                   z_isl[f], w_o, xi, hc, dc)))
        if gs_sat.size:
            h, u = range_geometry(x[gs_sat, :3], gs_pos)
            so = self._second_order(u, h, e[gs_sat, :3])
            lin.gs_u = u
            lin.gs_c = h + so[0] - np.einsum("ma,ma->m", u, x[gs_sat, :3])
            for f, (wf, _s0, _s1, sg) in enumerate(fams):
                hc = dc = None
                if d > 6 and sg:
                    hc, dc = sg * x[gs_sat, 6], sg * e[gs_sat, 6]
                xi = noise.standard_normal((gs_sat.size, self.M))
                w, inn = self._innovations(u, h, e[gs_sat, :3], z_gs[f],
                                           s.sigma_gs_m / np.sqrt(wf), xi, hc, dc, so)
                stations.append((gs_sat, _pad(u, d, sg), w, inn))
                lin.gs_w.append(w)
                if old is not None and old.gs_u is not None:
                    u_o, w_o = old.gs_u, old.gs_w[f]
                    stations.append((gs_sat, _pad(u_o, d, sg), -w_o,
                                     _old_innovations(old.gs_c, u_o, x[gs_sat, :3],
                                                      e[gs_sat, :3], z_gs[f], w_o, xi, hc,
                                                      dc)))
        return links, stations, lin

    def _update(self, st: _State, k: int, meas: Any) -> None:
        Y = st.Y
        links, stations, lin = self._range_terms(k, st.x, st.e, meas, st.range_noise(k))
        if st.lin is not None:
            st.lin[k] = lin
        if links:
            act = links[0][0]
            off_old = Y.off[act].copy()
            for act, i, j, A, B, w, inn in links:
                _add_link_information(Y.diag, Y.off, st.r, act, i, j, A, B, w, inn)
            # moves not yet taken in were made against the old link blocks: a receiver
            # subtracts them with the new ones when they arrive, so it adds their change now
            E2 = st.pending.shape[0]
            waiting = (st.pending.reshape(E2, -1).any(axis=1)
                       | st.pending_hi.reshape(E2, -1).any(axis=1))
            any_waiting = bool(waiting.any())
            held = st.pending + st.pending_hi if any_waiting or self.factors else None
            if any_waiting:
                d_off = np.zeros_like(Y.off)
                d_off[act] = Y.off[act] - off_old
                st.r += self.edges.gather(np.concatenate([_t(d_off), d_off]) @ held)
            if self.factors:  # no clock states: one family
                _act, _i, _j, A, _B, w, inn = links[0]
                self._add_link_factors(st, act, w[:, None, None] * A[:, :, None] * A[:, None, :],
                                       w[:, None, None] * A[:, :, None] * inn[:, None, :], held)
        for sat, A, w, inn in stations:
            _add_station_information(Y.diag, st.r, sat, A, w, inn)
            if self.factors:
                _add_blocks(st.U, sat, w[:, None, None] * A[:, :, None] * A[:, None, :])
                _add_blocks(st.Ru, sat, w[:, None, None] * A[:, :, None] * inn[:, None, :])
        Y.diag = 0.5 * (Y.diag + _t(Y.diag))

    def _add_link_factors(self, st: _State, act: np.ndarray, G: FloatArray, hv: FloatArray,
                          held: FloatArray) -> None:
        """Ranges of the links ``act`` into their factors (information ``G`` (m, 6, 6) on
        ``[x_i - x_j]``, ``hv = w A^T inn`` (m, 6, 1 + M)) and into both ends' views of the
        factors' residuals, each at the sender's position it knows (the moves ``held``
        (2E, 6, 1 + M) it has not taken in: ``R += G_d[:, src] held``, as for ``r``)."""
        E = self.edges.n_links
        st.F[act, :6, :6] += G
        st.F[act, 6:, 6:] += G
        st.F[act, :6, 6:] -= G
        st.F[act, 6:, :6] -= G
        for e, sign in ((act, -1.0), (act + E, 1.0)):  # the views of j (e < E) and i
            st.R[e, :6] += sign * hv - G @ held[e]
            st.R[e, 6:] += -sign * hv + G @ held[e]
        st.Fd = _receiver_first(st.F)

    def _innovations(self, u: FloatArray, h: FloatArray, de: FloatArray, z: FloatArray,
                     sigma: float, noise: np.random.Generator | FloatArray,
                     hc: FloatArray | None = None, dc: FloatArray | None = None,
                     so: tuple[FloatArray, FloatArray] | None = None
                     ) -> tuple[FloatArray, FloatArray]:
        """Weights (m,) [1/m^2] and innovations (m, 1 + M) [m] of ranges ``z`` predicted as
        ``h`` along ``u``, whose line-of-sight errors have the replicas ``de`` (m, 3, M): the
        estimate's ``z - h - hc - bias`` and the replicas' ``sd xi - u^T de - dc`` (``xi``
        drawn from ``noise``, or ``noise`` itself: the draws (m, M)), ``sd^2 = sigma^2 +
        extra`` with the second-order terms; ``hc`` (m,)
        and ``dc`` (m, M) are the rows' clock terms of the estimate and the replicas (none
        without clocks); ``so`` the second-order terms if already computed."""
        bias, extra = self._second_order(u, h, de) if so is None else so
        sd = np.sqrt(sigma**2 + extra)
        inn = np.empty((h.size, 1 + self.M))
        inn[:, 0] = z - h - bias
        xi = (noise.standard_normal((h.size, self.M)) if isinstance(noise, np.random.Generator)
              else noise)
        inn[:, 1:] = sd[:, None] * xi - np.einsum("ma,mas->ms", u, de)
        if hc is not None and dc is not None:
            inn[:, 0] -= hc
            inn[:, 1:] -= dc
        return 1.0 / sd**2, inn

    def _second_order(self, u: FloatArray, h: FloatArray, de: FloatArray
                      ) -> tuple[FloatArray, FloatArray]:
        """Second-order mean and variance terms of ranges whose line-of-sight error has the
        replica samples ``de`` (m, 3, M)
        (:func:`~dyncrb.estimation.neighbourhood.range_second_order`);
        zeros without ``second_order``."""
        if not self.second_order:
            z = np.zeros(h.shape)
            return z, z
        from dyncrb.estimation.neighbourhood import range_second_order

        P_d = de @ _t(de) / self.M
        return range_second_order(u, h, P_d)

    def _relinearise(self, st: _State, k: int, meas: Any) -> None:
        """Relinearise at epoch ``k`` (:attr:`relinearisation`): ``"rebuild"``
        (:meth:`_relinearise_direct`) or ``"carried"`` (:meth:`_relinearise_carried`)."""
        if self.relinearisation == "rebuild":
            self._relinearise_direct(st, k, meas)
        else:
            self._relinearise_carried(st, k, meas)

    def _relinearise_carried(self, st: _State, k: int, meas: Any) -> None:
        """Relinearise every range before epoch ``k`` along the current estimates propagated
        back, each correction carried to epoch ``k`` as the filter carried the range.

        A range taken at epoch ``m`` entered the information as the pseudo-measurement
        ``z - c = H x`` with the row ``H`` (line of sight ``u``) and the offset ``c = h + b -
        u^T (r_a - r_b)`` (``b`` its second-order term) of the estimates of the time,
        kilometres off in the first minutes.  Along the current estimates propagated back
        (``x_bar_m``: orbits by the reversed flow, clocks along their mean) it is
        ``z - h(x_bar_m) - b_bar = H_bar (x - x_bar_m)``.  The filter's information and
        residual at its current estimate change by the difference of the two, carried to
        epoch ``k`` by the transformations that carried the range (``Y <- T^T Y T``,
        ``r <- T^T r``, ``T = Phi^-1 S`` of every step, kept): ``T^T (H_bar^T W_bar H_bar -
        H^T W H) T`` and ``T^T (H_bar^T W_bar (z - h(x_bar) - b_bar) - H^T W (z - c -
        H x_bar))``, and for the replicas ``T^T (H_bar^T W_bar (sd_bar xi - H_bar e_bar) -
        H^T W (sd xi - H e_bar))`` with their errors ``e_bar_m`` along the same flow (orbits
        by its STMs, exact at ``q = 0``; clocks along their mean, the process-noise kicks left
        out, which the rows' change of about 1e-3 makes millimetres) and the range noise
        ``xi`` regenerated from the epoch's stream; the new weights ``W_bar`` are those of the
        new second-order terms.  With ``Q = 0`` this is the Gauss-Newton rebuild of
        :meth:`_relinearise_direct` (test); it needs no batch problem, so it takes process
        noise and clock states.  Moves pending over the links are taken in later with the new
        link blocks, so their change enters now (as in :meth:`_update`); the estimates, the
        replicas and the solver's polynomial stay.  Each satellite has what it needs: its
        ranges' rows, weights and offsets, its own ``T``, and its copies of its neighbours'
        estimates propagated back.
        """
        from dyncrb.propagation.j2 import propagate_back

        s, g, M = self.model, self.edges, self.M
        assert st.lin is not None
        assert st.T_hist is not None
        n, d = st.x.shape[0], self.d
        t = s.t_s[:k + 1]
        ref, cum = propagate_back(st.x[:, :6], t, rtol=self.rtol)
        tau = t[-1] - t
        a, b = g.links[:, 0], g.links[:, 1]
        dd = np.zeros((n, d, d))
        do = np.zeros((g.n_links, d, d))
        dr = np.zeros((n, d, 1 + M))
        for m in range(k):
            lin = st.lin[m]
            if lin is not None:
                # the estimates and the replicas' errors at epoch m along the flow: orbits by
                # the reversed flow and its STMs, clocks along their mean
                xm, em = np.empty((n, d)), np.empty((n, d, M))
                xm[:, :6], em[:, :6] = ref[m], cum[m] @ st.e[:, :6]
                if d > 6:
                    xm[:, 6:], em[:, 6:] = st.x[:, 6:], st.e[:, 6:]
                    xm[:, 6] -= tau[m] * st.x[:, 7]
                    em[:, 6] -= tau[m] * st.e[:, 7]
                links, stations, st.lin[m] = self._range_terms(m, xm, em, meas,
                                                               st.range_noise(m), old=lin)
                for act, i, j, A, B, w, inn in links:
                    _add_link_information(dd, do, dr, act, i, j, A, B, w, inn)
                for sat, A, w, inn in stations:
                    _add_station_information(dd, dr, sat, A, w, inn)
            T = st.T_hist[m + 1]
            dd = _t(T) @ dd @ T
            do = _t(T[a]) @ do @ T[b]
            dr = _t(T) @ dr
        held = st.pending + st.pending_hi
        st.r += dr + g.gather(np.concatenate([_t(do), do]) @ held)
        st.Y.diag = st.Y.diag + 0.5 * (dd + _t(dd))
        st.Y.off = st.Y.off + do
        st.n_relinearised += 1

    def _relinearise_direct(self, st: _State, k: int, meas: Any) -> None:
        """Rebuild the information and the residuals (estimate and replicas) from every range
        before epoch ``k`` and the prior, linearised along the current estimates propagated
        back (one Gauss-Newton step of the Q = 0 batch problem at the current estimate).

        Each satellite back-propagates its own estimate and its copies of its neighbours'
        (here: the propagation is done once for all,
        :func:`~dyncrb.propagation.j2.propagate_back`), and recomputes its rows from the
        ranges it stored; the replicas' range noise is regenerated from the per-epoch
        streams.
        """
        from dyncrb.propagation.j2 import propagate_back

        s, M, g = self.model, self.M, self.edges
        n = s.n_sats
        t = s.t_s
        xb, Phi = propagate_back(st.x, t[:k + 1], rtol=self.rtol)  # epoch-major, 0 ... k
        rr = xb[..., :3]
        diag = np.zeros((n, 6, 6))
        off = np.zeros((g.n_links, 6, 6))
        r = np.zeros((n, 6, 1 + M))
        # prior on the states at t_0
        x_bar0 = xb[0]
        Pinv = np.linalg.inv(st.P0)
        P0t = _t(Phi[0]) @ Pinv
        diag += P0t @ Phi[0]
        r[:, :, 0] = (P0t @ (st.x0 - x_bar0)[:, :, None])[:, :, 0]
        r[:, :, 1:] = P0t @ (st.e0 - Phi[0] @ st.e)
        for m in range(k):
            act, gs_sat, gs_pos = s.epoch(m)
            noise = st.range_noise(m)
            if act.size:
                i, j = s.links[act, 0], s.links[act, 1]
                h, u = range_geometry(rr[m, i], rr[m, j])
                Pi, Pj = Phi[m, i, :3], Phi[m, j, :3]
                w, inn = self._innovations(u, h, Pi @ st.e[i] - Pj @ st.e[j],
                                           meas.isl_m[m, act], s.sigma_m, noise)
                _add_link_information(diag, off, r, act, i, j,
                                      np.einsum("la,lab->lb", u, Pi),
                                      np.einsum("la,lab->lb", u, Pj), w, inn)
            if gs_sat.size:
                h, u = range_geometry(rr[m, gs_sat], gs_pos)
                Pg = Phi[m, gs_sat, :3]
                w, inn = self._innovations(u, h, Pg @ st.e[gs_sat],
                                           meas.gs_m[s.gs_offsets[m]:s.gs_offsets[m + 1]],
                                           s.sigma_gs_m, noise)
                _add_station_information(diag, r, gs_sat, np.einsum("la,lab->lb", u, Pg),
                                         w, inn)
        st.Y.diag = 0.5 * (diag + _t(diag))
        st.Y.off = off
        st.r = r
        st.pending[:] = 0.0
        st.pending_hi[:] = 0.0
        st.step[:] = 0.0
        st.steps[:] = 0  # every residual is exact: all restart in step
        st.epoch_start_steps = None
        st.known[:] = 0
        st.got[:] = 0
        st.n_relinearised += 1

    def _move(self, st: _State, delta: FloatArray) -> None:
        """Every satellite moves by its ``delta`` (n, d, 1 + M): estimate, replicas and its
        own part of the residual (the neighbours' parts travel as pending moves)."""
        st.x += delta[:, :, 0]
        st.e += delta[:, :, 1:]
        st.r -= st.Y.diag @ delta
        if self.factors:
            st.Ru -= st.U @ delta
            st.R -= st.Fd[:, :, :6] @ delta[self.edges.dst]

    def _apply(self, st: _State, delta: FloatArray) -> None:
        """:meth:`_move`, the moves pending on every out-edge (GBP: no synchroniser)."""
        self._move(st, delta)
        st.pending = st.pending + delta[self.edges.src]

    def _solve(self, st: _State, dmask: np.ndarray) -> None:
        """The epoch's solver rounds (Chebyshev and Jacobi: :meth:`_solve_synchronised`;
        GBP: its rounds, then every satellite moves to its belief mean)."""
        if self.solver in ("chebyshev", "jacobi"):
            self._solve_synchronised(st, dmask)
            return
        Y = st.Y
        if self.loading:
            Y = BlockSparse(Y.edges, (1.0 + self.loading) * Y.diag, Y.off)
        st.bp.reset_information()
        for _ in range(self.rounds):
            st.bp.round(Y, st.r, self._deliver(st, dmask))
        self._apply(st, st.bp.means(Y, st.r))

    def _solve_synchronised(self, st: _State, dmask: np.ndarray) -> None:
        """Chebyshev or Jacobi rounds in which a satellite steps only when it holds every
        active neighbour's moves up to its own step count (an alpha synchroniser).

        Satellite ``i`` takes its step ``s_i + 1`` when its residual contains its active
        neighbours' moves of their steps ``1 ... s_i``; a neighbour that is one step ahead
        has its newest move held back until ``i`` has caught up.  The step counts run on
        across epochs (the range exchange is a message too, and the polynomial restarts at
        a satellite's own step count ``cycle x`` :attr:`steps_per_epoch`), so without losses
        every satellite steps every round (the plain iteration), and with losses the iteration
        is the
        lossless one in its own step time, each epoch's new ranges entering every satellite
        after as many steps as it managed: a lost message delays, it does not put a
        residual that lacks a neighbour's move into the momentum recurrence (which is what
        makes an unsynchronised Chebyshev iteration diverge under losses).  Neighbours are
        never more than one step apart, so a message carrying the sender's last two moves
        and its step count always has what the receiver lacks (:func:`bytes_per_link_epoch`).
        Moves over links inactive in this epoch accumulate and are delivered with the link's
        next range exchange.
        """
        g = self.edges
        Dinv = np.linalg.inv(st.Y.diag)
        start = st.steps.copy() if st.epoch_start_steps is None else st.epoch_start_steps
        st.epoch_start_steps = None
        act = np.flatnonzero(dmask)
        rows = None  # the receivers' link blocks over the active edges (built when needed)
        for _ in range(self.rounds):
            if not self.p_loss and self._in_lock_step(st, act):
                if rows is None:
                    rows = self._active_rows(st, act)
                self._lock_step(st, dmask, act, Dinv, rows)
                continue
            self._sync_step(st, dmask, Dinv)
            sent = self._deliver(st, dmask)
            st.got[sent] = st.steps[g.src[sent]]
            self._take_in(st, dmask)
        st.rounds_stepped.append(st.steps - start)

    def _in_lock_step(self, st: _State, act: np.ndarray) -> bool:
        """Whether every satellite has the same step count and has taken in every active
        neighbour's moves up to it: then a lossless round of :meth:`_solve_synchronised` is
        every satellite stepping and every active edge delivering that step
        (:meth:`_lock_step`)."""
        s = st.steps
        return bool(np.all(s == s[0]) and np.all(st.known[act] == s[0]))

    def _active_rows(self, st: _State, act: np.ndarray) -> tuple[np.ndarray, FloatArray]:
        """Each receiver's senders over the active edges ``act`` and its link blocks beside
        each other: ``nbr`` (n, m) and ``A`` (n, d, m d) with ``A[i] = [Y_i,nbr[i,0] ...]``,
        padded with zero blocks (``m`` the largest active degree), so that the moves heard
        in a round are one product ``A @ delta[nbr]``."""
        g, n, d = self.edges, self.edges.n, self.d
        dst, src = g.dst[act], g.src[act]
        order = np.argsort(dst, kind="stable")
        deg = np.bincount(dst, minlength=n)
        m = max(int(deg.max()), 1) if act.size else 1
        first = np.cumsum(deg) - deg
        slot = np.arange(act.size) - first[dst[order]]
        nbr = np.zeros((n, m), dtype=np.int64)
        blocks = np.zeros((n, m, d, d))
        nbr[dst[order], slot] = src[order]
        blocks[dst[order], slot] = st.Y.edge_blocks()[act[order]]
        return nbr, np.ascontiguousarray(blocks.transpose(0, 2, 1, 3)).reshape(n, d, m * d)

    def _lock_step(self, st: _State, dmask: np.ndarray, act: np.ndarray, Dinv: FloatArray,
                   rows: tuple[np.ndarray, FloatArray]) -> None:
        """A lossless round in lock step (:meth:`_in_lock_step`): the arithmetic of
        :meth:`_sync_step`, delivery and :meth:`_take_in` (the same numbers to rounding),
        without the pending moves of the active edges, which the receivers take in within
        the round by their link blocks ``rows`` (:meth:`_active_rows`)."""
        g = self.edges
        step = self._step_of(st, slice(None), Dinv @ st.r)
        self._move(st, step)
        st.steps += 1
        nbr, A = rows
        st.r -= A @ step[nbr].reshape(nbr.shape[0], -1, step.shape[2])
        if self.factors:
            st.R[act] -= st.Fd[act, :, 6:] @ step[g.src[act]]
        st.known[act] += 1
        st.got[act] = st.steps[g.src[act]]
        off_e = ~dmask
        if off_e.any():
            st.pending[off_e] += step[g.src[off_e]]

    def _step_of(self, st: _State, idx: np.ndarray | slice, z: FloatArray) -> FloatArray:
        """The next step of the satellites ``idx`` from their preconditioned residuals ``z =
        D^-1 r`` (k, d, 1 + M): Jacobi ``omega z``, or Chebyshev (Saad 2003, Alg. 12.1) on
        ``[cheb_low, 2]``, each satellite in its own step count, the polynomial restarting
        every ``cycle`` epochs of steps; the Chebyshev state (last step and coefficient) is
        updated."""
        if self.solver != "chebyshev":
            return self.omega * z
        a, b = self.cheb_low, 2.0
        theta, dl = 0.5 * (b + a), 0.5 * (b - a)
        sigma = theta / dl
        t0 = st.steps[idx] % (self.cycle * self.steps_per_epoch) == 0
        if t0.all():  # (the lock-step rounds: all restart or none)
            rho_new = np.full(t0.size, 1.0 / sigma)
            step = z / theta
        else:
            rho = np.where(t0, 1.0, st.cheb_rho[idx])
            rho_new = np.where(t0, 1.0 / sigma, 1.0 / (2.0 * sigma - rho))
            step = ((rho_new * rho)[:, None, None] * st.step[idx]
                    + (2.0 * rho_new / dl)[:, None, None] * z)
            if t0.any():
                step = np.where(t0[:, None, None], z / theta, step)
        st.step[idx] = step
        st.cheb_rho[idx] = rho_new
        return step

    def _sync_step(self, st: _State, dmask: np.ndarray, Dinv: FloatArray) -> None:
        """One step of the synchronised iteration (:meth:`_solve_synchronised`) by every
        satellite that is ready over the synchronised edges ``dmask``; the moves wait on the
        out-edges (``pending`` / ``pending_hi``; on edges outside ``dmask`` they accumulate)
        until a message delivers them.  ``Dinv``: the inverses of the diagonal blocks."""
        g, n = self.edges, st.x.shape[0]
        act = np.flatnonzero(dmask)
        behind = act[st.known[act] < st.steps[g.dst[act]]]
        ready = np.bincount(g.dst[behind], minlength=n) == 0
        idx = np.flatnonzero(ready)
        if not idx.size:
            return
        step = self._step_of(st, idx, Dinv[idx] @ st.r[idx])
        delta = np.zeros_like(st.r)
        delta[idx] = step
        self._move(st, delta)
        st.steps[idx] += 1
        # the new moves on the senders' out-edges: synchronised edges hold the moves of
        # sender steps known + 1 (pending) and known + 2 (pending_hi)
        moved = ready[g.src]
        on = moved & dmask
        first = on & (st.steps[g.src] == st.known + 1)
        st.pending[first] = delta[g.src[first]]
        second = on & ~first
        st.pending_hi[second] = delta[g.src[second]]
        off_e = moved & ~dmask
        st.pending[off_e] += delta[g.src[off_e]]

    def _exchange_step(self, st: _State, dmask: np.ndarray) -> None:
        """The step that the range exchange of an epoch with active edges ``dmask`` carries:
        every satellite ready over the edges active in both this and the last epoch steps
        on its predicted residual; :meth:`_exchange` delivers the moves (on the other edges
        they wait, as any move on an inactive edge)."""
        st.epoch_start_steps = st.steps.copy()
        Dinv = np.linalg.inv(st.Y.diag)
        act = np.flatnonzero(dmask)
        if np.array_equal(dmask, st.was_active) and self._in_lock_step(st, act):
            # the exchange delivers this step to every receiver (it is never lost), and
            # :meth:`_exchange` then finds nothing left to take in
            self._lock_step(st, dmask, act, Dinv, self._active_rows(st, act))
            return
        self._sync_step(st, dmask & st.was_active, Dinv)

    def _take_in(self, st: _State, dmask: np.ndarray) -> None:
        """Receivers take the neighbours' moves they have received into their residuals,
        up to their own step count (at most two sender steps per edge)."""
        g = self.edges
        for _pass in range(2):
            take = dmask & (st.known < np.minimum(st.got, st.steps[g.dst]))
            if not take.any():
                return
            self._hear(st, np.where(take[:, None, None], st.pending, 0.0))
            st.pending[take] = st.pending_hi[take]
            st.pending_hi[take] = 0.0
            st.known[take] += 1

    def _exchange(self, st: _State, dmask: np.ndarray) -> None:
        """The epoch's range exchange over the active directed edges ``dmask`` (never lost:
        a range exists only if its exchange went through).  A link that was inactive
        delivers every move it kept and starts synchronised at the sender's step count; a
        link that stays active delivers like a solver message; a link that goes inactive
        keeps its moves."""
        if self.solver == "gbp":
            self._refresh(st, dmask)
            return
        g = self.edges
        new = dmask & ~st.was_active
        if new.any():
            self._hear(st, np.where(new[:, None, None], st.pending + st.pending_hi, 0.0))
            st.pending[new] = 0.0
            st.pending_hi[new] = 0.0
            st.known[new] = st.got[new] = st.steps[g.src[new]]
        cont = dmask & st.was_active
        st.got[cont] = st.steps[g.src[cont]]
        self._take_in(st, cont)
        gone = st.was_active & ~dmask
        st.pending[gone] += st.pending_hi[gone]
        st.pending_hi[gone] = 0.0
        st.was_active = dmask.copy()

    def _deliver(self, st: _State, dmask: np.ndarray) -> np.ndarray:
        if not self.p_loss:
            return dmask
        return dmask & (st.rng_loss.random(dmask.size) >= self.p_loss)

    def run(self, x0: FloatArray, P0: FloatArray, meas: Any, *,
            truth: FloatArray | None = None, rng: np.random.Generator | None = None,
            progress: Callable[[int, int], None] | None = None,
            keep_covariance: bool = False) -> FilterRecord:
        """Filter all epochs.

        Parameters
        ----------
        x0 : ndarray, shape (n_sats, d)
            Initial estimates [m, m/s] (with clock states also ``c dt`` [m] and
            ``c ddt/dt`` [m/s]: ``d = 8``) at ``t_s[0]``.
        P0 : ndarray, shape (n_sats, d, d) or (d, d)
            Their covariance (independent satellites).
        meas : Measurements, or ClockMeasurements with clock states
        truth : ndarray, shape (n_t, n_sats, d), optional
            True states, for the error statistics only (of the orbit states: the record
            holds the orbits).
        rng : numpy Generator, optional
            The replicas' and the losses' random stream (default: seeded with 0).
        progress : callable, optional
            ``progress(done, total)`` after each epoch.
        keep_covariance : bool
            Keep the (block-diagonal) replica covariances in :attr:`FilterRecord.cov`.
        """
        s = self.model
        if self.ranging is None:
            x, P = check_run_inputs(s, x0, P0, meas, truth)
        else:
            x, P = check_clock_run_inputs(self.ranging, x0, P0, meas, truth)
        rng = np.random.default_rng(0) if rng is None else rng
        st = _State(self, x, P, rng)
        g = self.edges
        t = s.t_s
        relin = set(self.relinearisation_epochs())
        rec = Recorder(t, s.n_sats, None if truth is None else truth[..., :6],
                       keep_covariance=keep_covariance)
        radius0 = np.linalg.norm(x[:, :3], axis=1)
        for k in range(s.n_times):
            if k:
                self._predict(st, float(t[k] - t[k - 1]), k)
            dmask = g.active(s.link_active[k])
            if k and self.exchange_step:
                self._exchange_step(st, dmask)
            self._exchange(st, dmask)
            if k in relin:
                self._relinearise(st, k, meas)
            self._update(st, k, meas)
            self._solve(st, dmask)
            self._check_diverged(st.x, radius0, k)
            rec.record(k, st.x[:, :6], st.covariances()[:, :6, :6])
            if progress is not None:
                progress(k + 1, s.n_times)
        return rec.result(s.n_sats)


class _State:
    """What the satellites hold, stacked: estimates ``x`` (n, d), replicas ``e`` (n, d, M),
    the information ``Y``, residuals ``r`` (n, d, 1 + M), pending moves per directed edge
    ``pending`` (2E, d, 1 + M), the Chebyshev step and the GBP messages (``d`` = 6, or 8
    with clock states)."""

    def __init__(self, f: DistributedFilter, x: FloatArray, P0: FloatArray,
                 rng: np.random.Generator) -> None:
        n, M, g, d = x.shape[0], f.M, f.edges, f.d
        # independent streams: replicas' initial errors and process noise, losses, and the
        # replicas' range noise of each epoch (regenerable, for relinearisation)
        self.rng = np.random.default_rng(rng.integers(2**63))
        self.rng_loss = np.random.default_rng(rng.integers(2**63))
        self.noise_key = int(rng.integers(2**63))
        xi = self.rng.standard_normal((n, 6, M))
        if d > 6:  # the replicas' initial clock errors, from a stream of their own
            clock_rng = np.random.default_rng(rng.integers(2**63))
            xi = np.concatenate([xi, clock_rng.standard_normal((n, d - 6, M))], axis=1)
        # the carried relinearisation: how each epoch's ranges entered, and how each step
        # carried the residuals (n_times, n, d, d)
        carried = f.relinearisation == "carried" and bool(f.relinearisation_epochs())
        n_t = f.model.n_times
        self.lin: list[_Linearisation | None] | None = [None] * n_t if carried else None
        self.T_hist: FloatArray | None = np.zeros((n_t, n, d, d)) if carried else None
        self.x = x.copy()
        self.e = np.linalg.cholesky(P0) @ xi  # the orbit part from its own draws only
        self.e0, self.x0, self.P0 = self.e.copy(), x.copy(), P0
        self.Y = BlockSparse(g, np.linalg.inv(P0), np.zeros((g.n_links, d, d)))
        # the factors of Y (process_noise="factors" with Q > 0, no clock states): unary
        # (n, 6, 6) and per link (E, 12, 12), own state first
        self.U = np.linalg.inv(P0) if f.factors else np.zeros((0, 6, 6))
        self.F = np.zeros((g.n_links if f.factors else 0, 12, 12))
        # their residuals: the unary ones (n, 6, 1 + M), and per directed edge the receiver's
        # view of its link factor's (2E, 12, 1 + M), the receiver's half first, at the
        # sender's position the receiver knows; F in the receivers' order (2E, 12, 12)
        ne = 2 * g.n_links if f.factors else 0
        self.Ru = np.zeros((n if f.factors else 0, 6, 1 + M))
        self.R = np.zeros((ne, 12, 1 + M))
        self.Fd = np.zeros((ne, 12, 12))
        self.r = np.zeros((n, d, 1 + M))
        self.pending = np.zeros((2 * g.n_links, d, 1 + M))
        self.step = np.zeros((n, d, 1 + M))  # the Chebyshev iteration's last step
        # the synchroniser: per satellite its step count (since the last relinearisation)
        # and its last Chebyshev coefficient; per directed edge the sender steps the
        # receiver has taken in and received, the moves of sender steps known + 2
        # (``pending_hi``; ``pending`` holds known + 1), and whether it was active
        self.steps, self.cheb_rho = np.zeros(n, dtype=int), np.zeros(n)
        self.known = np.zeros(2 * g.n_links, dtype=int)
        self.got = np.zeros(2 * g.n_links, dtype=int)
        self.pending_hi = np.zeros((2 * g.n_links, d, 1 + M))
        self.was_active = np.zeros(2 * g.n_links, dtype=bool)
        self.rounds_stepped: list[np.ndarray] = []  # steps per satellite and epoch
        self.epoch_start_steps: np.ndarray | None = None  # step counts before the exchange
        self.n_relinearised = 0
        self.bp = GaussianBP(g, d, 1 + M) if f.solver == "gbp" else None
        self.M = M

    def range_noise(self, k: int) -> np.random.Generator:
        """The replicas' range-noise stream of epoch ``k`` (links first, then stations)."""
        return np.random.default_rng(np.random.SeedSequence(self.noise_key, spawn_key=(k,)))

    def covariances(self) -> FloatArray:
        """Replica covariances (n, d, d): ``(1/M) sum_s e_s e_s^T``."""
        P = self.e @ _t(self.e) / self.M
        return 0.5 * (P + _t(P))


__all__ = [
    "DEFAULT_RELINEARISE_S",
    "DEFAULT_REPLICAS",
    "DEFAULT_ROUNDS",
    "EXCHANGE_STEP_SOLVERS",
    "PROCESS_NOISE_RULES",
    "RELINEARISATIONS",
    "SOLVERS",
    "DistributedFilter",
    "bytes_per_link_epoch",
    "default_relinearisation",
    "forget_factors",
    "relinearisation_epochs",
    "scheduled_relinearisations",
    "steps_per_epoch",
]

"""Ranges with clock states: the measurement model of one-way, two-way and dual one-way ranging.

State
-----
Each satellite carries ``[r, v, c dt, c ddt/dt]`` (8 entries, satellite-major stacks): position
[m], velocity [m/s], clock offset and clock drift in range units [m, m/s]
(:mod:`dyncrb.clocks`).  Stations' positions and clocks are known.

Modes
-----
Every link and epoch carries the same signal energy, hence the information of one range of
standard deviation ``sigma`` (``gamma = 1 / sigma^2``), taken as one or two *families* of rows:

``"synchronised"``
    The paper's model: clocks assumed synchronised, the range clock free (one family).
``"two_way"``
    A round-trip range: clock free as well (one family); with clock states the clocks are
    unobserved.
``"one_way"``
    One direction per link and epoch, ``links[:, 0]`` transmits and ``links[:, 1]`` receives:
    ``z = ||r_rx - r_tx|| + c dt_rx - c dt_tx + noise`` (one family).  A station range is an
    uplink (the station transmits, its clock known): ``+ c dt_sat``.
``"one_way_alternating"``
    One-way, the direction of every link reversed from epoch to epoch (``links[:, 0]``
    transmits at even epochs, ``links[:, 1]`` at odd ones): a satellite's clock offset is then
    no longer tied to one side of its links.
``"dual_one_way"``
    Both directions within a short interval (as BeiDou-3's Ka-band links), each with half the
    energy, so variance ``2 sigma^2`` (two families: the second ``links[:, 1] -> links[:, 0]``;
    a station pair as an uplink and a downlink).  Their mean is the clock-free range of
    ``sigma``, their half difference the clock difference.

Each family ``f`` is ``(weight factor w_f, clock sign at links[:, 0], clock sign at
links[:, 1], clock sign of the satellite of a station pair)``; its rows have variance
``sigma^2 / w_f`` (``sigma_gs^2 / w_f`` for stations).  The two directions of a dual one-way
link are taken at the same epoch (the "short interval" is neglected against the 10 s step).

Rows of an epoch are ordered family-major, each family in :meth:`RangeModel.range_rows`
order (active links in link order, then the epoch's station pairs).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from dyncrb._typing import FloatArray
from dyncrb._validation import ParameterError
from dyncrb.measurement.model import RangeModel

RANGING_MODES = ("synchronised", "two_way", "one_way", "dual_one_way", "one_way_alternating")
CLOCKED_MODES = ("two_way", "one_way", "dual_one_way", "one_way_alternating")
STATE_DIM = 8  # [r (3), v (3), c dt, c ddt/dt] per satellite
CLOCK = 6  # index of c dt in a satellite's state

# (weight factor, sign at links[:, 0], sign at links[:, 1], sign at a station pair's satellite)
_FAMILIES: dict[str, tuple[tuple[float, float, float, float], ...]] = {
    "synchronised": ((1.0, 0.0, 0.0, 0.0),),
    "two_way": ((1.0, 0.0, 0.0, 0.0),),
    "one_way": ((1.0, -1.0, 1.0, 1.0),),
    "dual_one_way": ((0.5, -1.0, 1.0, 1.0), (0.5, 1.0, -1.0, -1.0)),
    # as one_way at even epochs; the link's direction reversed at odd ones (link_sign)
    "one_way_alternating": ((1.0, -1.0, 1.0, 1.0),),
}


def link_sign(ranging: str, k: Any) -> Any:
    """The factor on the link rows' clock signs at epoch(s) ``k``: ``-1`` at the odd epochs of
    ``"one_way_alternating"`` (``links[:, 1]`` transmits), else ``1``."""
    k = np.asarray(k)
    if ranging == "one_way_alternating":
        return np.where(k % 2 == 1, -1.0, 1.0)
    return np.ones(k.shape)


def families_at(ranging: str, k: int) -> tuple[tuple[float, float, float, float], ...]:
    """The row families of epoch ``k`` (:func:`ranging_families` with :func:`link_sign`
    applied to the link signs; station rows keep theirs: a station always transmits)."""
    s = float(link_sign(ranging, k))
    return tuple((wf, s * s0, s * s1, sg) for wf, s0, s1, sg in ranging_families(ranging))


def clock_states(model: RangeModel, clock: Any, ranging: str | None
                 ) -> tuple[ClockRangeModel | None, int]:
    """An estimator's clock states: the :class:`ClockRangeModel` of ``ranging`` over ``model``
    and the entries per satellite (8), or ``(None, 6)`` without clocks.

    Parameters
    ----------
    model : RangeModel
        The ranges.
    clock : ClockModel or None
        Every satellite's oscillator (:mod:`dyncrb.clocks`).
    ranging : str or None
        The ranging mode; given with ``clock`` and only with it.

    Returns
    -------
    ranging : ClockRangeModel or None
    d : int
        States per satellite.

    Raises
    ------
    ParameterError
        If only one of ``clock`` and ``ranging`` is given, or the mode is unknown.
    """
    if (clock is None) != (ranging is None):
        raise ParameterError("clock and ranging go together: give both for clock states, "
                             "or neither")
    if ranging is None:
        return None, 6
    return ClockRangeModel(model, ranging), STATE_DIM


def check_ranging(ranging: str) -> str:
    """``ranging`` if it is one of :data:`RANGING_MODES`, else a ParameterError naming them."""
    if ranging not in RANGING_MODES:
        raise ParameterError(f"ranging = {ranging!r} is not one of {', '.join(RANGING_MODES)}")
    return ranging


def ranging_families(ranging: str) -> tuple[tuple[float, float, float, float], ...]:
    """The row families of a mode (module docstring)."""
    return _FAMILIES[check_ranging(ranging)]


@dataclass(frozen=True, slots=True)
class ClockMeasurements:
    """The noisy ranges of one trial in a ranging mode [m].

    Attributes
    ----------
    isl_m : ndarray, shape (n_families, n_t, n_links)
        Inter-satellite ranges per family; NaN where the model takes none.
    gs_m : ndarray, shape (n_families, n_vis)
        Station ranges per family, aligned with the model's ``gs_t, gs_sat, gs_idx``.
    """

    isl_m: FloatArray
    gs_m: FloatArray


@dataclass(frozen=True, slots=True)
class ClockRows:
    """Predicted measurements, Jacobian and variances of one epoch (module docstring order).

    Attributes
    ----------
    h_m : ndarray, shape (M,)
        Predicted ranges including the clock terms [m].
    H : scipy.sparse.csr_matrix, shape (M, 8 n_sats)
        Jacobian with respect to the satellite-major 8-states.
    var_m2 : ndarray, shape (M,)
        Noise variances [m^2].
    """

    h_m: FloatArray
    H: sp.csr_matrix
    var_m2: FloatArray


@dataclass(frozen=True)
class ClockRangeModel:
    """The ranges of a :class:`RangeModel` (links, activity, stations, noise) taken in a
    ranging mode, over satellites with clock states (module docstring).

    Parameters
    ----------
    model : RangeModel
    ranging : {"synchronised", "two_way", "one_way", "dual_one_way"}
    """

    model: RangeModel
    ranging: str

    def __post_init__(self) -> None:
        check_ranging(self.ranging)

    @property
    def families(self) -> tuple[tuple[float, float, float, float], ...]:
        """The mode's row families ``(w_f, s_0, s_1, s_station)``."""
        return ranging_families(self.ranging)

    @property
    def n_families(self) -> int:
        """Rows per link and epoch (1, or 2 for dual one-way)."""
        return len(self.families)

    @property
    def clocked(self) -> bool:
        """Whether any row depends on a clock."""
        return any(f[1] or f[3] for f in self.families)

    @property
    def orbits_apart(self) -> bool:
        """Whether the information of a link (or a station pair) keeps orbits and clocks
        apart: the families' clock terms cancel in their weighted sum (two-way: there are
        none; dual one-way: the two directions, whose sum is the clock-free range and whose
        difference the clock difference)."""
        return all(abs(sum(f[0] * f[c] for f in self.families)) < 1e-15 for c in (1, 2, 3))

    def _check_states(self, x: FloatArray) -> FloatArray:
        x = np.asarray(x, dtype=float)
        if x.shape != (self.model.n_sats, STATE_DIM):
            raise ParameterError(f"states have shape {x.shape}; expected (n_sats, 8) = "
                                 f"({self.model.n_sats}, 8)")
        return x

    def rows(self, k: int, x: FloatArray) -> ClockRows:
        """Predicted measurements, Jacobian and variances of epoch ``k`` at the 8-states ``x``
        (n_sats, 8): position gradients as :meth:`RangeModel.range_rows` (``u`` at
        ``sat_a``, ``-u`` at ``sat_b``), the clock entries the family's signs."""
        x = self._check_states(x)
        m = self.model
        rows = m.range_rows(k, x[:, :3])
        n, n_r = m.n_sats, rows.sat_a.size
        st = rows.sat_b >= 0  # satellite-satellite rows
        sb = np.where(st, rows.sat_b, 0)
        var_full = np.where(st, m.sigma_m**2, m.sigma_gs_m**2)
        H_pos = rows.sparse(n, dim=STATE_DIM)
        clock = x[:, CLOCK]
        h, H, var = [], [], []
        ar = np.arange(n_r)
        for wf, s0, s1, s_gs in families_at(self.ranging, k):
            sa = np.where(st, s0, s_gs)  # the sign at sat_a (links[:, 0], or a station's sat)
            sbv = np.where(st, s1, 0.0)
            h.append(rows.h_m + sa * clock[rows.sat_a] + sbv * clock[sb])
            if s0 or s_gs:
                Hc = sp.csr_matrix((np.concatenate([sa, sbv[st]]),
                                    (np.concatenate([ar, ar[st]]),
                                     np.concatenate([STATE_DIM * rows.sat_a + CLOCK,
                                                     STATE_DIM * rows.sat_b[st] + CLOCK]))),
                                   shape=(n_r, STATE_DIM * n))
                H.append(H_pos + Hc)
            else:
                H.append(H_pos)
            var.append(var_full / wf)
        return ClockRows(h_m=np.concatenate(h), H=sp.vstack(H).tocsr(),
                         var_m2=np.concatenate(var))

    def epoch_measurements(self, k: int, meas: ClockMeasurements) -> FloatArray:
        """Measured values [m] of epoch ``k``, in :meth:`rows` order."""
        m = self.model
        a = np.flatnonzero(m.link_active[k])
        sl = slice(int(m.gs_offsets[k]), int(m.gs_offsets[k + 1]))
        return np.concatenate([np.concatenate([meas.isl_m[f, k, a], meas.gs_m[f, sl]])
                               for f in range(self.n_families)])

    def true_measurements(self, r_m: FloatArray, clock_m: FloatArray) -> ClockMeasurements:
        """Noise-free measurements of positions ``r_m`` (n_t, n_sats, 3) [m] and clock offsets
        ``clock_m`` (n_t, n_sats) [m]; NaN for links not taken."""
        m = self.model
        c = np.asarray(clock_m, dtype=float)
        if c.shape != (m.n_times, m.n_sats):
            raise ParameterError(f"clock_m has shape {c.shape}; expected (n_times, n_sats) = "
                                 f"({m.n_times}, {m.n_sats})")
        clean = m.true_ranges(r_m)
        l0, l1 = m.links[:, 0], m.links[:, 1]
        flip = link_sign(self.ranging, np.arange(m.n_times))[:, None]
        isl = np.stack([clean.isl_m + flip * (s0 * c[:, l0] + s1 * c[:, l1])
                        for _wf, s0, s1, _sg in self.families])
        cg = c[m.gs_t, m.gs_sat]
        gs = np.stack([clean.gs_m + sg * cg for _wf, _s0, _s1, sg in self.families])
        return ClockMeasurements(isl_m=isl, gs_m=gs)

    def simulate(self, r_m: FloatArray, clock_m: FloatArray, *, rng_isl: np.random.Generator,
                 rng_gs: np.random.Generator) -> ClockMeasurements:
        """Noisy measurements: :meth:`true_measurements` plus noise of variance ``sigma^2 / w_f``.

        Noise is drawn for every family, candidate link and epoch, taken
        or not, family-major, so the first family's draws are those of
        :meth:`RangeModel.simulate` with the same generators: two-way ranges equal the
        synchronised ones of the same trial.

        Parameters
        ----------
        r_m : ndarray, shape (n_times, n_sats, 3)
            True positions [m] at the model's epochs.
        clock_m : ndarray, shape (n_times, n_sats)
            True clock offsets ``c dt`` [m].
        rng_isl : numpy.random.Generator
            Stream of the inter-satellite noise: ``n_families * n_times * n_links`` standard
            normal draws.
        rng_gs : numpy.random.Generator
            Stream of the station noise: ``n_families * n_vis`` standard normal draws.

        Returns
        -------
        ClockMeasurements
            ``isl_m`` of shape (n_families, n_times, n_links) (NaN where no range is taken) and
            ``gs_m`` of shape (n_families, n_vis) [m]; family ``f`` has noise standard
            deviation ``sigma_m / sqrt(w_f)`` (``sigma_gs_m / sqrt(w_f)`` for stations).

        Raises
        ------
        ParameterError
            When ``r_m`` or ``clock_m`` has the wrong shape.
        """
        m = self.model
        clean = self.true_measurements(r_m, clock_m)
        w = np.array([f[0] for f in self.families])
        n_isl = rng_isl.standard_normal(clean.isl_m.shape)
        n_gs = rng_gs.standard_normal(clean.gs_m.shape)
        return ClockMeasurements(
            isl_m=clean.isl_m + (m.sigma_m / np.sqrt(w))[:, None, None] * n_isl,
            gs_m=clean.gs_m + (m.sigma_gs_m / np.sqrt(w))[:, None] * n_gs)


__all__ = [
    "CLOCK",
    "CLOCKED_MODES",
    "RANGING_MODES",
    "STATE_DIM",
    "ClockMeasurements",
    "ClockRangeModel",
    "ClockRows",
    "check_ranging",
    "clock_states",
    "families_at",
    "link_sign",
    "ranging_families",
]

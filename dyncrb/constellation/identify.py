"""Identification of shells, planes and slots from a catalogue of mean elements.

:func:`identify_shells` takes the mean elements of ``n`` satellites at one common epoch (SGP4
mean semi-major axis, eccentricity, inclination, RAAN and argument of latitude) and recovers the
Walker structure of the constellation: which satellites form a *shell*, which *plane* of that
shell each one is in and which *slot* of its plane it occupies, and the Walker ``T/P/F`` of every
shell.  The steps, each a vectorised numpy pass (loops run over shells and planes only):

1. **Eccentric orbits** (``ecc > max_eccentricity``) are set aside: they are orbit-raising,
   de-orbiting or failed satellites, not members of a circular shell.
2. **Shells.**  A one-dimensional density clustering (DBSCAN on sorted values: a *core* value has
   at least ``min_core`` values, itself included, within ``+-eps``; cores closer than ``eps``
   form one cluster; every other value joins the nearest core within ``eps`` or is noise) is
   applied to the inclination (``inc_eps_deg``), then inside every inclination cluster to the
   altitude (``alt_eps_km``), then again to the inclination inside every altitude cluster, and
   so on until no cluster splits.  Orbit-raising satellites spread thinly between two shells
   are not dense enough to be cores, so they neither bridge nor merge shells: they come out as
   noise (``NO_SHELL``).  A cluster with fewer than ``min_shell_sats`` satellites is no shell
   (``SMALL_SHELL``).
3. **Planes.**  Inside a shell the RAANs are sorted on the circle and cut at every gap wider than
   ``plane_gap_deg``; a group of fewer than ``min_plane_sats`` satellites is no plane
   (``NO_PLANE``).
4. **Shells with the same (a, inc).**  Two filed shells may share altitude and inclination (the
   Gen1 polar shells 560 km / 97.6 deg, 6 x 58 and 4 x 43) and then differ only by their planes.
   A shell is a set of planes *equally spaced in RAAN*; when the planes of one (a, inc) cluster
   are not, their populations are sorted and cut at the largest jump, and the cut is kept when
   the jump is at least ``population_split_ratio`` of the largest population, each side has at
   least ``min_split_planes`` planes and each side on its own is equally spaced (applied again
   to each side).  Shells with the same (a, inc), interleaved planes and equal plane
   populations cannot be told apart and stay one shell with unevenly spaced planes.
5. **Walker fit.**  ``P``: when the plane RAANs fit the grid ``raan0 + 2 pi k / P'`` with
   ``P' = round(360 deg / median gap between adjacent planes)`` (every plane within
   ``plane_spacing_tol`` of a grid node, no node used twice), the grid gives ``P = P'`` and plane
   ``k`` -- missing planes are then gaps of the plane numbering; otherwise ``P`` is the number of
   planes found and planes are numbered by RAAN.  ``S``: the median plane population (rounded
   half up) if it explains the in-plane spacing, else the fundamental of that spacing: with the
   in-plane coherence ``C(S) = sum_planes |sum exp(i S u)| / n`` (1 for satellites on a grid of
   ``2 pi / S``, also for its harmonics ``2S, 3S ..``), ``S`` is the median if
   ``C(median) >= slot_coherence_ratio * max C`` and else the ``S`` of largest ``C`` (over
   ``S = 1 .. 4 x largest plane population``; of equal values the smallest, the fundamental:
   noise lowers the harmonics' coherence).  Real shells are often partly filled or phased on a
   finer grid than their population (the January 2026 53.2 deg / 540 km shell has a median of
   19 satellites per plane on a 5 deg grid), where the median population is not the slot
   count.  ``F``: the integer in
   ``0 .. P-1`` maximising the circular coherence ``|sum_k w_k exp(i (psi_k - 2 pi F k / P))|``
   of the plane phases ``psi_k = arg sum exp(i S u)`` (the S-fold phase of plane ``k``, weighted
   by its resultant ``w_k``) -- the circular least-squares fit of ``S u = S u0 + 2 pi F k / P``,
   which uses every pair of planes, not only adjacent ones.  It resolves offsets that are not a
   whole slot (F = 39 with S = 22 is 0.54 of a slot between adjacent planes).
6. **Slots.**  With ``phi = u - 2 pi F k / T``, ``u0 = arg(sum exp(i S phi)) / S`` in
   ``[0, 2 pi / S)`` and ``slot = round((phi - u0) S / 2 pi) mod S``: the nominal ``2 pi / S`` grid,
   so missing satellites leave visible gaps.  Of two satellites in one slot the one farther from
   the slot centre is unassigned (``SLOT_CONFLICT``); a shell left with fewer than
   ``min_shell_sats`` satellites is dropped (``SMALL_SHELL``).

Relabelling convention
----------------------
Shells are sorted by the altitude, then the inclination, of their (a, inc) cluster, and shells
split from one cluster by decreasing ``sats_per_plane``, then by ``raan0``.  Plane 0 is the plane
at ``raan0`` in ``[0, 2 pi / P)``, the first nominal plane RAAN at or after 0 (on the fallback
numbering: the plane of lowest circular-mean RAAN in ``[0, 2 pi)``); plane numbers increase
with RAAN.  Slot 0 of plane ``k`` is the slot whose nominal argument of latitude is
``u0 + 2 pi F k / T`` with ``u0`` in ``[0, 2 pi / S)``; slot numbers increase with ``u``.  This is
the convention of :class:`~dyncrb.constellation.WalkerShell` (``raan_u``), so a Walker shell with
``raan0`` in ``[0, 2 pi / P)`` and ``u0`` in ``[0, 2 pi / S)`` (away from the interval ends by
more than the noise) is identified with its own plane and slot numbers.

Unassigned satellites
---------------------
A satellite in no shell, plane or slot has ``shell = plane = slot = -1`` and a non-zero
:class:`Unassigned` code in ``reason``.  The library keeps them in the arrays (indices are never
renumbered); :func:`~dyncrb.topology.plus_grid_links_from_assignment` gives them no +grid links.
A caller either links them by line of sight with a general topology or drops them with
``assignment.assigned``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from dyncrb._typing import BoolArray, FloatArray, IntArray
from dyncrb._validation import ParameterError, check_finite_array, check_int, check_range
from dyncrb.constants import R_EARTH_EQUATORIAL_M
from dyncrb.constellation.walker import WalkerShell

_TWO_PI = 2.0 * math.pi


class Unassigned(enum.IntEnum):
    """Reason code of :attr:`ShellAssignment.reason` (0: assigned)."""

    ASSIGNED = 0
    """In a shell, plane and slot."""
    ECCENTRIC = 1
    """Eccentricity above ``max_eccentricity``."""
    NO_SHELL = 2
    """Not within the density tolerances of any (inclination, altitude) cluster."""
    SMALL_SHELL = 3
    """In a cluster of fewer than ``min_shell_sats`` satellites."""
    NO_PLANE = 4
    """In a RAAN group of fewer than ``min_plane_sats`` satellites."""
    SLOT_CONFLICT = 5
    """A second satellite in an occupied slot, farther from the slot centre."""


@dataclass(frozen=True, slots=True)
class ShellFit:
    """The Walker fit of one identified shell.

    Attributes
    ----------
    inclination_deg : float
        Median inclination of the members [deg].
    altitude_km : float
        Median mean semi-major axis minus 6378.137 km [km].
    semi_major_axis_m : float
        Median mean semi-major axis [m].
    n_planes : int
        Walker ``P`` (planes of the RAAN grid, occupied or not).
    sats_per_plane : int
        Walker ``S`` (slots per plane; the median plane population unless the in-plane spacing
        shows partly filled planes, see the module notes).
    phasing_F : int
        Walker ``F`` in ``0 .. P-1``.
    n_assigned : int
        Satellites given a plane and slot.
    raan0_deg : float
        RAAN of plane 0 [deg], in ``[0, 360 / P)`` on a RAAN grid.
    u0_deg : float
        Argument of latitude of slot 0 of plane 0 at the epoch of the elements [deg], in
        ``[0, 360 / S)``.
    plane_raan_deg : tuple of float
        Circular-mean RAAN of every plane ``0 .. P-1`` [deg] (NaN for an empty plane).
    plane_counts : tuple of int
        Assigned satellites of every plane ``0 .. P-1``.
    fill_fraction : float
        ``n_assigned / (P S)``.
    phasing_coherence : float
        Coherence of the phasing fit in ``[0, 1]`` (1: every plane exactly on the Walker
        phase; near 0: the shell is not Walker-phased and ``F`` is meaningless).
    raan_grid : bool
        Whether the planes fitted an equally spaced RAAN grid (else planes are numbered by RAAN
        and ``P`` is the number of planes found).
    """

    inclination_deg: float
    altitude_km: float
    semi_major_axis_m: float
    n_planes: int
    sats_per_plane: int
    phasing_F: int
    n_assigned: int
    raan0_deg: float
    u0_deg: float
    plane_raan_deg: tuple[float, ...]
    plane_counts: tuple[int, ...]
    fill_fraction: float
    phasing_coherence: float
    raan_grid: bool

    @property
    def n_sats_nominal(self) -> int:
        """Walker ``T = P S``."""
        return self.n_planes * self.sats_per_plane

    @property
    def n_planes_occupied(self) -> int:
        """Planes with at least one assigned satellite."""
        return sum(1 for c in self.plane_counts if c > 0)

    @property
    def median_plane_population(self) -> float:
        """Median number of assigned satellites over the occupied planes."""
        occ = [c for c in self.plane_counts if c > 0]
        return float(np.median(occ)) if occ else 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary: ``inclination_deg``, ``altitude_km``, ``n_planes``,
        ``sats_per_plane`` (the median plane population), ``slots_per_plane`` (Walker ``S``),
        ``n_assigned``, ``phasing_F``, ``phasing_coherence``, ``fill_fraction``,
        ``n_planes_occupied``, ``raan_grid``."""
        return {"inclination_deg": self.inclination_deg, "altitude_km": self.altitude_km,
                "n_planes": self.n_planes, "sats_per_plane": self.median_plane_population,
                "slots_per_plane": self.sats_per_plane, "n_assigned": self.n_assigned,
                "phasing_F": self.phasing_F, "phasing_coherence": self.phasing_coherence,
                "fill_fraction": self.fill_fraction,
                "n_planes_occupied": self.n_planes_occupied, "raan_grid": self.raan_grid}

    def walker(self, name: str = "shell") -> WalkerShell:
        """The nominal Walker shell of this fit (altitude above the WGS84 equatorial radius)."""
        return WalkerShell(
            self.n_planes, self.sats_per_plane, self.phasing_F,
            self.semi_major_axis_m - R_EARTH_EQUATORIAL_M,
            math.radians(self.inclination_deg),
            raan0_rad=math.radians(self.raan0_deg), u0_rad=math.radians(self.u0_deg),
            name=name,
        )


@dataclass(frozen=True, slots=True, eq=False)
class ShellAssignment:
    """Shell, plane and slot of every satellite of a catalogue.

    Attributes
    ----------
    shell, plane, slot : ndarray of int, shape (n,)
        Index into :attr:`shells`, plane ``0 .. P-1`` and slot ``0 .. S-1`` of every satellite;
        ``-1`` where unassigned.
    reason : ndarray of int8, shape (n,)
        :class:`Unassigned` code (0 where assigned).
    slot_residual : ndarray, shape (n,)
        Offset of the satellite from its slot centre, in slots (``-0.5 .. 0.5``; NaN where
        unassigned).
    shells : tuple of ShellFit
        The shells, in the documented order.
    """

    shell: IntArray
    plane: IntArray
    slot: IntArray
    reason: np.ndarray
    slot_residual: FloatArray
    shells: tuple[ShellFit, ...]

    @property
    def n_sats(self) -> int:
        """Number of satellites in the catalogue."""
        return int(self.shell.shape[0])

    @property
    def assigned(self) -> BoolArray:
        """Mask of satellites with a shell, plane and slot, shape (n,)."""
        return self.shell >= 0

    @property
    def n_unassigned(self) -> int:
        """Number of satellites without a shell, plane and slot."""
        return int(np.count_nonzero(self.shell < 0))

    def subset(self, indices: IntArray) -> ShellAssignment:
        """The assignment of the satellites ``indices`` (in that order; e.g. a reordering, or
        the assigned satellites only).  The shell fits are kept as they are, so only
        unassigned satellites may be left out without making ``n_assigned`` stale."""
        idx = np.asarray(indices, dtype=np.int64)
        left = np.setdiff1d(np.flatnonzero(self.shell >= 0), idx)
        if left.size:
            raise ParameterError(f"subset leaves out {left.size} assigned satellite(s); only "
                                 "unassigned ones may be dropped")
        return ShellAssignment(shell=self.shell[idx], plane=self.plane[idx],
                               slot=self.slot[idx], reason=self.reason[idx],
                               slot_residual=self.slot_residual[idx], shells=self.shells)

    def reason_counts(self) -> dict[str, int]:
        """Number of unassigned satellites per :class:`Unassigned` reason (non-zero only)."""
        counts = np.bincount(self.reason.astype(np.int64), minlength=len(Unassigned))
        return {r.name: int(counts[r]) for r in Unassigned if r and counts[r]}


# ---------------------------------------------------------------------------------------------
# one-dimensional clustering


def _dbscan_1d(x: FloatArray, eps: float, min_core: int) -> IntArray:
    """Density clustering of 1-D values; labels 0.. in increasing x, -1 for noise."""
    n = x.shape[0]
    labels = np.full(n, -1, dtype=np.int64)
    if n == 0:
        return labels
    order = np.argsort(x, kind="stable")
    xs = x[order]
    count = np.searchsorted(xs, xs + eps, "right") - np.searchsorted(xs, xs - eps, "left")
    ci = np.nonzero(count >= min_core)[0]
    if ci.size == 0:
        return labels
    xc = xs[ci]
    cid = np.cumsum(np.r_[True, np.diff(xc) > eps]) - 1
    pos = np.searchsorted(xc, xs)
    left = np.clip(pos - 1, 0, ci.size - 1)
    right = np.clip(pos, 0, ci.size - 1)
    dl = np.where(pos > 0, xs - xc[left], np.inf)
    dr = np.where(pos < ci.size, xc[right] - xs, np.inf)
    near = np.where(dl <= dr, left, right)
    lab = np.where(np.minimum(dl, dr) <= eps, cid[near], -1)
    labels[order] = lab
    return labels


def _circular_gap_groups(angle: FloatArray, gap: float) -> IntArray:
    """Groups of angles on the circle separated by gaps wider than ``gap`` [rad].

    Labels ``0..`` in increasing circular-mean angle.
    """
    n = angle.shape[0]
    a = np.mod(angle, _TWO_PI)
    order = np.argsort(a, kind="stable")
    s = a[order]
    gaps = np.diff(np.r_[s, s[0] + _TWO_PI])  # gaps[i]: from s[i] to the next one
    cut = np.nonzero(gaps > gap)[0]
    labels = np.empty(n, dtype=np.int64)
    if cut.size == 0:
        labels[:] = 0
        return labels
    start = (cut[-1] + 1) % n  # first element after the last cut
    rolled = np.roll(np.arange(n), -start)
    brk = np.zeros(n, dtype=bool)
    brk[(cut + 1 - start) % n] = True
    brk[0] = True
    grp = np.cumsum(brk) - 1
    labels[order[rolled]] = grp
    # renumber by circular mean
    z = np.bincount(labels, weights=np.cos(a)) + 1j * np.bincount(labels, weights=np.sin(a))
    rank = np.argsort(np.argsort(np.mod(np.angle(z), _TWO_PI), kind="stable"))
    return rank[labels]


def _shell_clusters(
    alt_km: FloatArray, inc_deg: FloatArray, idx: IntArray, inc_eps: float, alt_eps: float,
    min_core: int, depth: int = 0,
) -> list[IntArray]:
    """Alternating inclination / altitude density clustering; member index arrays."""
    out: list[IntArray] = []
    lab_i = _dbscan_1d(inc_deg[idx], inc_eps, min_core)
    for ki in range(int(lab_i.max()) + 1):
        sub = idx[lab_i == ki]
        lab_a = _dbscan_1d(alt_km[sub], alt_eps, min_core)
        for ka in range(int(lab_a.max()) + 1):
            cl = sub[lab_a == ka]
            if depth < 8 and cl.size < idx.size:
                out.extend(_shell_clusters(alt_km, inc_deg, cl, inc_eps, alt_eps, min_core,
                                           depth + 1))
            else:
                out.append(cl)
    return out


# ---------------------------------------------------------------------------------------------
# plane grid and Walker fit


def _circ_mean(angle: FloatArray, labels: IntArray, n: int) -> FloatArray:
    z = (np.bincount(labels, weights=np.cos(angle), minlength=n)
         + 1j * np.bincount(labels, weights=np.sin(angle), minlength=n))
    return np.mod(np.angle(z), _TWO_PI)


def _grid_fit(raan: FloatArray, n_grid: int, tol: float) -> tuple[bool, float, IntArray]:
    """Fit plane RAANs to ``raan0 + 2 pi k / n_grid``; (ok, raan0 in [0, 2pi/n), k)."""
    step = _TWO_PI / n_grid
    raan0 = np.mod(np.angle(np.exp(1j * n_grid * raan).sum()) / n_grid, step)
    x = (raan - raan0) / step
    k = np.mod(np.round(x), n_grid).astype(np.int64)
    resid = np.abs(x - np.round(x))
    ok = bool(np.all(resid <= tol) and np.unique(k).size == k.size)
    return ok, float(raan0), k


def _evenly_spaced(raan: FloatArray, tol: float) -> bool:
    return _grid_fit(raan, raan.size, tol)[0]


def _split_by_population(
    raan: FloatArray, counts: IntArray, planes: IntArray, opts: _Options
) -> list[IntArray]:
    """Split a set of planes into equally spaced subsets of distinct population (see step 4)."""
    if planes.size < 2 * opts.min_split_planes or _evenly_spaced(raan[planes], opts.spacing_tol):
        return [planes]
    c = counts[planes]
    order = np.argsort(c, kind="stable")
    jumps = np.diff(c[order])
    j = int(np.argmax(jumps))
    if jumps[j] < opts.population_split_ratio * c.max():
        return [planes]
    low, high = planes[order[: j + 1]], planes[order[j + 1 :]]
    parts = []
    for side in (high, low):
        if side.size < opts.min_split_planes:
            return [planes]
        sub = _split_by_population(raan, counts, np.sort(side), opts)
        if not all(_evenly_spaced(raan[s], opts.spacing_tol) for s in sub):
            return [planes]
        parts.extend(sub)
    return parts


@dataclass(frozen=True, slots=True)
class _Options:
    max_ecc: float
    inc_eps: float
    alt_eps: float
    min_core: int
    min_shell: int
    plane_gap: float
    min_plane: int
    spacing_tol: float
    population_split_ratio: float
    min_split_planes: int
    slot_coherence_ratio: float


def _coherence_S(u: FloatArray, plane: IntArray, S: IntArray, n_planes: int) -> FloatArray:
    """In-plane phase coherence ``sum_planes |sum exp(i S u)| / n`` of every candidate S."""
    out = np.empty(S.size)
    step = max(1, 2_000_000 // max(u.size, 1))
    onehot = np.zeros((n_planes, u.size))
    onehot[plane, np.arange(u.size)] = 1.0
    for j in range(0, S.size, step):
        z = np.exp(1j * np.outer(S[j:j + step], u)) @ onehot.T  # (n_S, n_planes)
        out[j:j + step] = np.abs(z).sum(axis=1) / u.size
    return out


def _fit_shell(
    members: IntArray, plane_raan: FloatArray, plane_of: IntArray, a_m: FloatArray,
    inc: FloatArray, u: FloatArray, opts: _Options,
) -> tuple[dict, IntArray, IntArray, FloatArray]:
    """Walker fit of one shell: (fit fields, plane, slot, residual) of ``members``.

    ``plane_raan`` are the circular-mean RAANs of the shell's RAAN groups, ``plane_of`` the
    group (0..) of every member.
    """
    n_groups = plane_raan.size
    # --- planes: RAAN grid or RAAN order
    grid = False
    if n_groups >= 2:
        gaps = np.diff(np.r_[np.sort(plane_raan), np.sort(plane_raan)[0] + _TWO_PI])
        n_grid = max(n_groups, round(_TWO_PI / float(np.median(gaps))))
        grid, raan0, k_group = _grid_fit(plane_raan, n_grid, opts.spacing_tol)
    if grid:
        P = n_grid
    else:
        P = n_groups
        k_group = np.argsort(np.argsort(plane_raan, kind="stable"))
        raan0 = float(plane_raan[k_group == 0][0])
    k = k_group[plane_of]
    uu = u[members]
    # --- S: the median population if it explains the in-plane spacing, else the fundamental
    counts = np.bincount(k, minlength=P)
    S_med = max(1, math.floor(float(np.median(counts[counts > 0])) + 0.5))
    S_cap = min(999, max(4 * int(counts.max()), S_med, 8))
    coh = _coherence_S(uu, k, np.arange(1, S_cap + 1), P)
    best = int(np.argmax(coh >= (1.0 - 1e-9) * coh.max())) + 1  # ties: the fundamental
    S = S_med if coh[S_med - 1] >= opts.slot_coherence_ratio * coh.max() else best
    T = P * S
    # --- F: circular least squares of the plane phases
    zk = (np.bincount(k, weights=np.cos(S * uu), minlength=P)
          + 1j * np.bincount(k, weights=np.sin(S * uu), minlength=P))
    C = np.abs(np.fft.fft(zk))  # C[F] = |sum_k z_k exp(-2 pi i F k / P)|
    F = int(np.argmax(C))
    coherence = float(C[F] / max(np.abs(zk).sum(), 1e-300)) if P > 1 else 1.0
    # --- slots on the nominal grid
    phi = uu - _TWO_PI * F * k / T
    u0 = float(np.mod(np.angle(np.exp(1j * S * phi).sum()) / S, _TWO_PI / S))
    x = np.mod(phi - u0, _TWO_PI) * S / _TWO_PI
    slot = np.mod(np.round(x), S).astype(np.int64)
    resid = x - np.round(x)
    fit = {
        "inclination_deg": float(np.degrees(np.median(inc[members]))),
        "semi_major_axis_m": float(np.median(a_m[members])),
        "n_planes": int(P), "sats_per_plane": int(S), "phasing_F": F,
        "raan0_deg": math.degrees(raan0), "u0_deg": math.degrees(u0),
        "phasing_coherence": coherence, "raan_grid": grid,
    }
    return fit, k, slot, resid


def identify_shells(
    a_m: FloatArray,
    ecc: FloatArray,
    inc_rad: FloatArray,
    raan_rad: FloatArray,
    u_rad: FloatArray,
    *,
    max_eccentricity: float = 0.005,
    inc_eps_deg: float = 0.02,
    alt_eps_km: float = 1.0,
    min_core: int = 10,
    min_shell_sats: int = 20,
    plane_gap_deg: float = 1.0,
    min_plane_sats: int = 3,
    plane_spacing_tol: float = 0.25,
    population_split_ratio: float = 0.1,
    min_split_planes: int = 3,
    slot_coherence_ratio: float = 0.9,
) -> ShellAssignment:
    """Identify shells, planes and slots and fit every shell's Walker ``T/P/F``.

    Parameters
    ----------
    a_m : ndarray, shape (n,)
        Mean semi-major axis [m] (SGP4: ``satrec.a * satrec.radiusearthkm * 1000``).
    ecc : ndarray, shape (n,)
        Mean eccentricity.
    inc_rad : ndarray, shape (n,)
        Mean inclination [rad].
    raan_rad : ndarray, shape (n,)
        Mean right ascension of the ascending node [rad], any range.
    u_rad : ndarray, shape (n,)
        Argument of latitude ``omega + nu`` [rad], any range.  All elements at one common epoch
        (propagate them there first: RAANs drift by J2 by about 5 deg/day at 550 km).
    max_eccentricity : float
        Larger eccentricities are unassigned (``ECCENTRIC``); in ``[0, 1)``.
    inc_eps_deg : float
        Density radius of the inclination clustering [deg] (real shells scatter by about
        0.01 deg; distinct Starlink shells differ by 0.05 deg or more).
    alt_eps_km : float
        Density radius of the altitude clustering [km] (real shells scatter by 0.1-3 km).
    min_core : int
        Values within the density radius (itself included) that make a core value.
    min_shell_sats : int
        Smallest shell; smaller clusters are unassigned (``SMALL_SHELL``).
    plane_gap_deg : float
        RAAN gap [deg] that separates two planes of a shell.
    min_plane_sats : int
        Smallest plane; smaller RAAN groups are unassigned (``NO_PLANE``).
    plane_spacing_tol : float
        Largest offset of a plane from its RAAN grid node, in grid spacings, in ``(0, 0.5]``.
    population_split_ratio : float
        Smallest jump of plane population, as a fraction of the largest population, at which
        an unevenly spaced (a, inc) cluster is split into shells (step 4 of the module notes).
    min_split_planes : int
        Fewest planes of a shell made by such a split.
    slot_coherence_ratio : float
        A slot count ``S`` explains the in-plane spacing when its coherence is at least this
        fraction of the best candidate's (step 5 of the module notes), in ``(0, 1]``.

    Returns
    -------
    ShellAssignment

    Raises
    ------
    ParameterError
        For arrays of different shapes, non-finite values, ``a_m <= 0``, eccentricity outside
        ``[0, 1)``, inclination outside ``[0, pi]`` or an option outside its range.

    Notes
    -----
    The method, its tolerances and the relabelling convention are those of the module
    docstring of :mod:`dyncrb.constellation.identify`.  Cost: a few sorts of ``n`` values plus
    an FFT of length ``P`` per shell for the phasing fit (about 0.1 s for 10 000 satellites).
    """
    names = ("a_m", "ecc", "inc_rad", "raan_rad", "u_rad")
    arrs = [check_finite_array(nm, x) for nm, x in zip(names, (a_m, ecc, inc_rad, raan_rad,
                                                                 u_rad), strict=True)]
    a, e, inc, raan, u = arrs
    if a.ndim != 1:
        raise ParameterError(f"a_m has shape {a.shape}; it must be one-dimensional (n,)")
    for nm, x in zip(names[1:], arrs[1:], strict=True):
        if x.shape != a.shape:
            raise ParameterError(f"{nm} has shape {x.shape}; it must match a_m's {a.shape}")
    if a.size and a.min() <= 0:
        raise ParameterError(f"a_m contains {a.min():g} m; semi-major axes must be > 0 m")
    if e.size and (e.min() < 0 or e.max() >= 1):
        bad = e.min() if e.min() < 0 else e.max()
        raise ParameterError(f"ecc contains {bad:g}; eccentricities must lie in [0, 1)")
    if inc.size and (inc.min() < 0 or inc.max() > math.pi):
        bad = inc.min() if inc.min() < 0 else inc.max()
        raise ParameterError(f"inc_rad contains {bad:g}; inclinations must lie in [0, pi] rad")
    opts = _Options(
        max_ecc=check_range("max_eccentricity", max_eccentricity, low=0.0, high=1.0,
                            high_inclusive=False),
        inc_eps=check_range("inc_eps_deg", inc_eps_deg, low=0.0, low_inclusive=False,
                            high=10.0, unit="deg"),
        alt_eps=check_range("alt_eps_km", alt_eps_km, low=0.0, low_inclusive=False,
                            high=1000.0, unit="km"),
        min_core=check_int("min_core", min_core, low=1),
        min_shell=check_int("min_shell_sats", min_shell_sats, low=1),
        plane_gap=math.radians(check_range("plane_gap_deg", plane_gap_deg, low=0.0,
                                           low_inclusive=False, high=180.0, unit="deg")),
        min_plane=check_int("min_plane_sats", min_plane_sats, low=1),
        spacing_tol=check_range("plane_spacing_tol", plane_spacing_tol, low=0.0,
                                low_inclusive=False, high=0.5),
        population_split_ratio=check_range("population_split_ratio", population_split_ratio,
                                           low=0.0, low_inclusive=False, high=1.0),
        min_split_planes=check_int("min_split_planes", min_split_planes, low=1),
        slot_coherence_ratio=check_range("slot_coherence_ratio", slot_coherence_ratio,
                                         low=0.0, low_inclusive=False, high=1.0),
    )
    n = a.size
    reason = np.zeros(n, dtype=np.int8)
    shell = np.full(n, -1, dtype=np.int64)
    plane = np.full(n, -1, dtype=np.int64)
    slot = np.full(n, -1, dtype=np.int64)
    resid = np.full(n, np.nan)
    reason[e > opts.max_ecc] = Unassigned.ECCENTRIC
    alt_km = a / 1e3 - R_EARTH_EQUATORIAL_M / 1e3
    inc_deg = np.degrees(inc)
    circ = np.nonzero(reason == 0)[0]
    reason[circ] = Unassigned.NO_SHELL  # overwritten below for every cluster member
    clusters = _shell_clusters(alt_km, inc_deg, circ, opts.inc_eps, opts.alt_eps, opts.min_core)

    found = []  # (sort key, fit fields, members, k, slot, resid)
    for cl in clusters:
        if cl.size < opts.min_shell:
            reason[cl] = Unassigned.SMALL_SHELL
            continue
        grp = _circular_gap_groups(raan[cl], opts.plane_gap)
        n_grp = int(grp.max()) + 1
        sizes = np.bincount(grp, minlength=n_grp)
        small = sizes[grp] < opts.min_plane
        reason[cl[small]] = Unassigned.NO_PLANE
        keep = np.nonzero(sizes >= opts.min_plane)[0]
        if keep.size == 0:
            continue
        renum = np.full(n_grp, -1, dtype=np.int64)
        renum[keep] = np.arange(keep.size)
        members_all, g_all = cl[~small], renum[grp[~small]]
        if members_all.size < opts.min_shell:
            reason[members_all] = Unassigned.SMALL_SHELL
            continue
        praan = _circ_mean(raan[members_all], g_all, keep.size)
        pcount = np.bincount(g_all, minlength=keep.size)
        key_c = (float(np.median(alt_km[members_all])), float(np.median(inc_deg[members_all])))
        for part in _split_by_population(praan, pcount, np.arange(keep.size), opts):
            sel = np.isin(g_all, part)
            mem = members_all[sel]
            local = np.searchsorted(part, g_all[sel])
            fit, k, s, r = _fit_shell(mem, praan[part], local, a, inc, u, opts)
            found.append(((*key_c, -fit["sats_per_plane"], fit["raan0_deg"]), fit, mem, k, s, r))

    found.sort(key=lambda f: f[0])
    fits: list[ShellFit] = []
    for _, fit, mem, k, s, r in found:
        ish = len(fits)
        P, S = fit["n_planes"], fit["sats_per_plane"]
        # one satellite per slot: the nearest to the slot centre keeps it
        order = np.lexsort((np.abs(r), s, k))
        dup = np.zeros(mem.size, dtype=bool)
        ko, so = k[order], s[order]
        dup[order[1:]] = (ko[1:] == ko[:-1]) & (so[1:] == so[:-1])
        ok = ~dup
        if ok.sum() < opts.min_shell:  # e.g. a clump in one slot: no shell after all
            reason[mem] = Unassigned.SMALL_SHELL
            continue
        reason[mem[dup]] = Unassigned.SLOT_CONFLICT
        reason[mem[ok]] = Unassigned.ASSIGNED
        m_ok = mem[ok]
        shell[m_ok], plane[m_ok], slot[m_ok], resid[m_ok] = ish, k[ok], s[ok], r[ok]
        counts = np.bincount(k[ok], minlength=P)
        praan = _circ_mean(raan[m_ok], k[ok], P)
        praan_deg = tuple(float(np.degrees(x)) if c else math.nan
                          for x, c in zip(praan, counts, strict=True))
        fits.append(ShellFit(
            inclination_deg=fit["inclination_deg"],
            altitude_km=(fit["semi_major_axis_m"] - R_EARTH_EQUATORIAL_M) / 1e3,
            semi_major_axis_m=fit["semi_major_axis_m"],
            n_planes=P, sats_per_plane=S, phasing_F=fit["phasing_F"],
            n_assigned=int(ok.sum()), raan0_deg=fit["raan0_deg"], u0_deg=fit["u0_deg"],
            plane_raan_deg=praan_deg, plane_counts=tuple(int(c) for c in counts),
            fill_fraction=float(ok.sum() / (P * S)),
            phasing_coherence=fit["phasing_coherence"], raan_grid=fit["raan_grid"],
        ))
    for arr in (shell, plane, slot, reason, resid):
        arr.setflags(write=False)
    return ShellAssignment(shell=shell, plane=plane, slot=slot, reason=reason,
                           slot_residual=resid, shells=tuple(fits))


__all__ = ["ShellAssignment", "ShellFit", "Unassigned", "identify_shells"]

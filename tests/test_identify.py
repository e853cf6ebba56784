"""Shell / plane / slot identification: Walker -> TLE -> SGP4 mean elements -> identify_shells.

Every round trip writes Walker shells as TLEs (``sgp4.exporter``), reads them back with
``Satrec.twoline2rv`` and checks that :func:`identify_shells` recovers every satellite's
(shell, plane, slot) exactly -- up to the documented relabelling convention, checked as an exact
integer mapping -- and every shell's T/P/F exactly, with the strays unassigned.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dyncrb._validation import ParameterError
from dyncrb.constellation import (
    Constellation,
    ShellAssignment,
    Unassigned,
    WalkerShell,
    identify_shells,
    walker_tle,
)
from dyncrb.constellation.synthetic import SyntheticTruth
from dyncrb.topology import plus_grid_links, plus_grid_links_from_assignment

pytest.importorskip("sgp4")

d = math.radians

#: Starlink Gen1 as filed (SAT-MOD-20200417-00037), with RAAN / u origins inside the
#: convention ranges and plane RAANs of the two 560 km / 97.6 deg shells 15 deg apart or more
GEN1 = (
    WalkerShell(72, 22, 1, 550e3, d(53.0), raan0_rad=d(1.0), u0_rad=d(5.0), name="550/53.0"),
    WalkerShell(72, 22, 1, 540e3, d(53.2), raan0_rad=d(2.5), u0_rad=d(5.0), name="540/53.2"),
    WalkerShell(36, 20, 1, 570e3, d(70.0), raan0_rad=d(3.0), u0_rad=d(5.0), name="570/70.0"),
    WalkerShell(6, 58, 1, 560e3, d(97.6), raan0_rad=d(10.0), u0_rad=d(2.0), name="560/97.6a"),
    WalkerShell(4, 43, 1, 560e3, d(97.6), raan0_rad=d(25.0), u0_rad=d(3.0), name="560/97.6b"),
)
#: identify_shells' order of GEN1 (altitude, then inclination, then decreasing S)
GEN1_ORDER = (1, 0, 3, 4, 2)


def _read_tle(text: str) -> dict[str, np.ndarray]:
    """SGP4 mean elements at the TLE epoch of three-line sets."""
    from sgp4.api import Satrec

    lines = text.splitlines()
    sats = [Satrec.twoline2rv(lines[i + 1], lines[i + 2]) for i in range(0, len(lines), 3)]
    e = np.array([s.ecco for s in sats])
    M = np.array([s.mo for s in sats])
    E = M.copy()
    for _ in range(30):
        E = E - (E - e * np.sin(E) - M) / (1.0 - e * np.cos(E))
    nu = 2.0 * np.arctan2(np.sqrt(1 + e) * np.sin(E / 2), np.sqrt(1 - e) * np.cos(E / 2))
    return {
        "a_m": np.array([s.a * s.radiusearthkm * 1e3 for s in sats]),
        "ecc": e,
        "inc_rad": np.array([s.inclo for s in sats]),
        "raan_rad": np.array([s.nodeo for s in sats]),
        "u_rad": np.mod(np.array([s.argpo for s in sats]) + nu, 2 * np.pi),
    }


def _identify(el: dict[str, np.ndarray], **kw) -> ShellAssignment:
    return identify_shells(el["a_m"], el["ecc"], el["inc_rad"], el["raan_rad"], el["u_rad"], **kw)


def _round_trip(shells, **kw) -> tuple[ShellAssignment, SyntheticTruth, dict[str, np.ndarray]]:
    text, truth = walker_tle(shells, **kw)
    el = _read_tle(text)
    return _identify(el), truth, el


def _relabelling(asg: ShellAssignment, truth: SyntheticTruth, k: int, sh: WalkerShell,
                 k_found: int) -> tuple[int, int]:
    """Exact mapping check of truth shell ``k`` onto identified shell ``k_found``.

    Asserts that identified plane = (p + m) mod P and identified slot = (s + c + F w) mod S with
    one integer m and c for the whole shell (w = 1 where p + m wraps past P - 1: a Walker
    relabelling), and returns (m, c).
    """
    P, S, F = sh.n_planes, sh.sats_per_plane, sh.phasing
    mem = truth.shell == k
    assert np.all(asg.shell[mem] == k_found)
    p, s = truth.plane[mem], truth.slot[mem]
    m = np.unique(np.mod(asg.plane[mem] - p, P))
    assert m.size == 1, f"plane labels are no rotation: shifts {m}"
    w = (p + m[0] >= P).astype(np.int64)
    c = np.unique(np.mod(asg.slot[mem] - s - F * w, S))
    assert c.size == 1, f"slot labels are no Walker relabelling: shifts {c}"
    return int(m[0]), int(c[0])


def _check_round_trip(asg: ShellAssignment, truth: SyntheticTruth, shells, order) -> None:
    """Every member recovered exactly (convention: no relabelling), T/P/F exact, strays out."""
    assert len(asg.shells) == len(shells)
    for k_found, k in enumerate(order):
        sh, fit = shells[k], asg.shells[k_found]
        assert (fit.n_planes, fit.sats_per_plane, fit.phasing_F) == (
            sh.n_planes, sh.sats_per_plane, sh.phasing)
        assert fit.n_assigned == sh.n_sats
        assert fit.fill_fraction == 1.0
        assert fit.plane_counts == (sh.sats_per_plane,) * sh.n_planes
        assert abs(fit.altitude_km - sh.altitude_m / 1e3) < 1e-3
        assert abs(fit.inclination_deg - math.degrees(sh.inclination_rad)) < 1e-3
        assert _relabelling(asg, truth, k, sh, k_found) == (0, 0)
        mem = truth.shell == k
        np.testing.assert_array_equal(asg.plane[mem], truth.plane[mem])
        np.testing.assert_array_equal(asg.slot[mem], truth.slot[mem])
    stray = truth.shell < 0
    assert np.all(asg.shell[stray] == -1)
    assert np.all(asg.plane[stray] == -1)
    assert np.all(asg.slot[stray] == -1)
    assert np.all(asg.reason[~stray] == Unassigned.ASSIGNED)
    ecc = truth.stray == "eccentric"
    assert np.all(asg.reason[ecc] == Unassigned.ECCENTRIC)
    assert np.all(asg.reason[stray & ~ecc] == Unassigned.NO_SHELL)
    assert asg.n_unassigned == int(stray.sum())


def test_starlink_phase1_round_trip():
    sh = WalkerShell(72, 22, 1, 550e3, d(53.0), raan0_rad=d(1.0), u0_rad=d(5.0))
    asg, truth, _ = _round_trip([sh], raan_noise_deg=0.1, u_noise_deg=0.1, n_strays=36, seed=3)
    assert set(truth.stray[truth.shell < 0]) == {"raising", "eccentric", "inclination"}
    _check_round_trip(asg, truth, [sh], [0])
    fit = asg.shells[0]
    assert fit.raan_grid
    assert fit.phasing_coherence > 0.99
    w = fit.walker()
    assert (w.n_planes, w.sats_per_plane, w.phasing) == (72, 22, 1)
    assert abs(w.altitude_m - 550e3) < 1.0
    assert abs(math.degrees(w.raan0_rad) - 1.0) < 0.05
    assert abs(math.degrees(w.u0_rad) - 5) < 0.05


def test_gen1_five_shells_round_trip():
    # the two 560 km / 97.6 deg shells share (a, inc): their 10 planes are not equally spaced,
    # but split by population (58 vs 43) into two equally spaced sets: two shells, as filed
    asg, truth, _ = _round_trip(GEN1, raan_noise_deg=0.1, u_noise_deg=0.1, n_strays=45, seed=7)
    _check_round_trip(asg, truth, GEN1, GEN1_ORDER)
    got = [(round(f.altitude_km), round(f.inclination_deg, 1), f.n_planes, f.sats_per_plane)
           for f in asg.shells]
    assert got == [(540, 53.2, 72, 22), (550, 53.0, 72, 22), (560, 97.6, 6, 58),
                   (560, 97.6, 4, 43), (570, 70.0, 36, 20)]


@pytest.mark.parametrize(("P", "S", "F"), [(8, 5, 3), (72, 22, 39), (72, 22, 71), (36, 20, 17)])
def test_phasing_above_one_round_trip(P, S, F):
    # F = 39 with S = 22: adjacent planes are 0.54 of a slot apart; the fit must still be exact
    step_p, step_s = 360.0 / P, 360.0 / S
    sh = WalkerShell(P, S, F, 600e3, d(48.0), raan0_rad=d(0.3 * step_p),
                     u0_rad=d(0.4 * step_s))
    asg, truth, _ = _round_trip([sh], raan_noise_deg=0.1, u_noise_deg=0.1, n_strays=24,
                                seed=P + F)
    _check_round_trip(asg, truth, [sh], [0])


def test_relabelling_convention_is_a_walker_relabelling():
    # RAAN0 and u0 outside [0, 360/P) and [0, 360/S): plane 0 is the plane at the first grid
    # RAAN at or after 0 and slot 0 the first slot at or after u0' in [0, 360/S)
    P, S, F = 72, 22, 39
    raan0, u0 = d(17.3), d(40.0)
    sh = WalkerShell(P, S, F, 550e3, d(53.0), raan0_rad=raan0, u0_rad=u0)
    asg, truth, _ = _round_trip([sh], raan_noise_deg=0.1, u_noise_deg=0.1, seed=11)
    step_p, step_s, T = 2 * math.pi / P, 2 * math.pi / S, P * S
    m_expect = round((raan0 - math.fmod(raan0, step_p)) / step_p) % P
    shifted = u0 - 2 * math.pi * F * m_expect / T
    c_expect = round((shifted - math.fmod(shifted, step_s)) / step_s) % S
    assert _relabelling(asg, truth, 0, sh, 0) == (m_expect, c_expect)
    assert (m_expect, c_expect) != (0, 0)
    fit = asg.shells[0]
    assert 0 <= fit.raan0_deg < 360 / P
    assert 0 <= fit.u0_deg < 360 / S
    assert fit.phasing_F == F


def test_raising_stream_between_shells_does_not_merge_them(rng):
    # two shells at one inclination 10 km apart and 120 orbit-raising satellites spread from
    # 380 km to 548 km through and between them: still two shells, the stream unassigned
    shells = [WalkerShell(24, 10, 5, 540e3, d(53.0), raan0_rad=d(3.0), u0_rad=d(4.0)),
              WalkerShell(24, 10, 7, 550e3, d(53.0), raan0_rad=d(9.0), u0_rad=d(9.0))]
    el = Constellation(shells).mean_elements()
    n_r = 120
    alt = np.sort(rng.uniform(380e3, 548e3, n_r))
    alt = alt[np.min(np.abs(alt[:, None] - np.array([540e3, 550e3])), axis=1) > 3e3]
    n_r = alt.size
    a = np.r_[el["a_m"], 6378137.0 + alt]
    asg = identify_shells(a, np.full(a.size, 1e-4), np.r_[el["inc_rad"], np.full(n_r, d(53.0))],
                          np.r_[el["raan_rad"], rng.uniform(0, 2 * np.pi, n_r)],
                          np.r_[el["u_rad"], rng.uniform(0, 2 * np.pi, n_r)])
    assert [(f.n_planes, f.sats_per_plane, f.phasing_F) for f in asg.shells] == [(24, 10, 5),
                                                                                (24, 10, 7)]
    assert np.all(asg.shell[480:] == -1)
    assert np.all(asg.shell[:480] >= 0)


def test_gaps_missing_plane_and_conflicts(rng):
    # 10 % of the satellites and one whole plane missing: P, S and F from the grids, the gaps
    # visible in the plane and slot numbers
    sh = WalkerShell(40, 18, 13, 560e3, d(43.0), raan0_rad=d(2.0), u0_rad=d(6.0))
    el = Constellation([sh]).mean_elements()
    plane, slot = sh.plane_slot()
    keep = (rng.uniform(size=sh.n_sats) > 0.1) & (plane != 17)
    sub = {k: v[keep] for k, v in el.items()}
    sub["raan_rad"] = sub["raan_rad"] + rng.normal(0, d(0.1), keep.sum())
    sub["u_rad"] = sub["u_rad"] + rng.normal(0, d(0.1), keep.sum())
    asg = identify_shells(sub["a_m"], np.zeros(keep.sum()), sub["inc_rad"], sub["raan_rad"],
                          sub["u_rad"])
    fit = asg.shells[0]
    assert (fit.n_planes, fit.sats_per_plane, fit.phasing_F) == (40, 18, 13)
    assert fit.raan_grid
    assert fit.n_planes_occupied == 39
    assert fit.plane_counts[17] == 0
    assert math.isnan(fit.plane_raan_deg[17])
    np.testing.assert_array_equal(asg.plane, plane[keep])
    np.testing.assert_array_equal(asg.slot, slot[keep])
    assert fit.fill_fraction == keep.sum() / sh.n_sats
    # links: an in-plane ring over the satellites present, one forward cross-plane link each
    # (plane 16 -> 18 across the empty plane)
    links = plus_grid_links_from_assignment(asg, sub["u_rad"])
    p = asg.plane
    same = p[links[:, 0]] == p[links[:, 1]]
    n_p = np.bincount(p, minlength=40)
    assert same.sum() == np.where(n_p >= 3, n_p, np.where(n_p == 2, 1, 0)).sum()
    assert (~same).sum() <= keep.sum()
    cross = links[~same]
    assert not np.any((p[cross] == 16).any(1) & (p[cross] == 17).any(1))
    assert np.any((p[cross] == 16).any(1) & (p[cross] == 18).any(1))
    assert np.unique(links, axis=0).shape == links.shape
    assert np.all(links[:, 0] < links[:, 1])
    # two satellites in one slot: the farther from the slot centre is unassigned
    extra_u = sub["u_rad"][0] + d(3.0)
    asg2 = identify_shells(np.r_[sub["a_m"], sub["a_m"][0]], np.zeros(keep.sum() + 1),
                           np.r_[sub["inc_rad"], sub["inc_rad"][0]],
                           np.r_[sub["raan_rad"], sub["raan_rad"][0]], np.r_[sub["u_rad"], extra_u])
    assert asg2.reason[-1] == Unassigned.SLOT_CONFLICT
    assert asg2.shell[0] == 0
    assert asg2.reason_counts() == {"SLOT_CONFLICT": 1}


@pytest.mark.parametrize("F", [1, 39])
def test_plus_grid_from_assignment_equals_plus_grid(F):
    const = Constellation([WalkerShell(72, 22, F, 550e3, d(53.0), raan0_rad=d(1.0),
                                       u0_rad=d(5.0))])
    el = const.mean_elements()
    asg = identify_shells(el["a_m"], np.zeros(const.n_sats), el["inc_rad"], el["raan_rad"],
                          el["u_rad"])
    np.testing.assert_array_equal(plus_grid_links_from_assignment(asg, el["u_rad"]),
                                  plus_grid_links(const))
    # invariant to a common advance of the argument of latitude
    np.testing.assert_array_equal(plus_grid_links_from_assignment(asg, el["u_rad"] + 2.0),
                                  plus_grid_links(const))


@pytest.mark.parametrize("F", [1, 39])
def test_plus_grid_round_trip_with_noise_and_strays(F):
    # after TLE round trip with noise and strays: the links of the members, renumbered into the
    # Constellation's index, are exactly plus_grid_links; strays have none
    sh = WalkerShell(72, 22, F, 550e3, d(53.0), raan0_rad=d(1.0), u0_rad=d(5.0))
    asg, truth, el = _round_trip([sh], raan_noise_deg=0.1, u_noise_deg=0.1, n_strays=30, seed=F)
    links = plus_grid_links_from_assignment(asg, el["u_rad"])
    members = np.nonzero(truth.shell >= 0)[0]
    renum = np.full(truth.shell.size, -1)
    renum[members] = np.arange(members.size)
    assert np.all(renum[links] >= 0)
    np.testing.assert_array_equal(renum[links], plus_grid_links(Constellation([sh])))


def test_plus_grid_from_assignment_gen1():
    shells = [GEN1[k] for k in GEN1_ORDER]
    const = Constellation(shells)
    el = const.mean_elements()
    asg = identify_shells(el["a_m"], np.zeros(const.n_sats), el["inc_rad"], el["raan_rad"],
                          el["u_rad"])
    np.testing.assert_array_equal(plus_grid_links_from_assignment(asg, el["u_rad"]),
                                  plus_grid_links(const))


def test_links_never_cross_shells_nor_touch_unassigned():
    asg, truth, el = _round_trip(GEN1[3:], n_strays=12, seed=5)
    links = plus_grid_links_from_assignment(asg, el["u_rad"])
    assert np.all(asg.shell[links[:, 0]] == asg.shell[links[:, 1]])
    assert np.all(asg.shell[links] >= 0)
    deg = np.bincount(links.ravel(), minlength=asg.n_sats)
    assert np.all(deg[truth.shell >= 0] == 4)
    assert np.all(deg[truth.shell < 0] == 0)
    with pytest.raises(ParameterError, match="u_rad"):
        plus_grid_links_from_assignment(asg, el["u_rad"][:-1])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    P=st.integers(2, 12), S=st.integers(3, 16), data=st.data(),
    inc=st.floats(20.0, 110.0), alt=st.floats(350e3, 1500e3),
    raan_frac=st.floats(0.1, 0.9), u_frac=st.floats(0.1, 0.9),
)
def test_random_walker_shells_are_recovered(P, S, data, inc, alt, raan_frac, u_frac):
    F = data.draw(st.integers(0, P - 1), label="F")
    sh = WalkerShell(P, S, F, alt, d(inc), raan0_rad=raan_frac * 2 * math.pi / P,
                     u0_rad=u_frac * 2 * math.pi / S)
    const = Constellation([sh])
    el = const.mean_elements()
    noise = np.random.default_rng(P * 1000 + S * 10 + F).normal(0, d(0.02), (2, const.n_sats))
    asg = identify_shells(el["a_m"], np.zeros(const.n_sats), el["inc_rad"],
                          el["raan_rad"] + noise[0], el["u_rad"] + noise[1], min_shell_sats=6,
                          min_core=5)
    fit = asg.shells[0]
    assert len(asg.shells) == 1
    assert (fit.n_planes, fit.sats_per_plane, fit.phasing_F) == (P, S, F)
    plane, slot = sh.plane_slot()
    np.testing.assert_array_equal(asg.plane, plane)
    np.testing.assert_array_equal(asg.slot, slot)
    np.testing.assert_array_equal(plus_grid_links_from_assignment(asg, el["u_rad"] + noise[1]),
                                  plus_grid_links(const))


def test_walker_tle_writes_exact_mean_elements():
    sh = GEN1[0]
    text, truth = walker_tle([sh], n_strays=6, seed=2, first_catalog_number=70000)
    lines = text.splitlines()
    assert len(lines) == 3 * (sh.n_sats + 6)
    assert lines[0].startswith("SYN-0-000-000")
    assert lines[1][2:7] == "70000"
    np.testing.assert_array_equal(truth.catalog_number, 70000 + np.arange(sh.n_sats + 6))
    assert sorted(truth.stray[truth.shell < 0]) == ["eccentric"] * 2 + ["inclination"] * 2 + [
        "raising"] * 2
    el = _read_tle(text)
    mem = truth.shell == 0
    raan, u = sh.raan_u()
    order = np.lexsort((truth.slot[mem], truth.plane[mem]))
    assert np.max(np.abs(el["a_m"][mem] - sh.semi_major_axis_m)) < 0.01  # metres
    tol = d(1e-4)  # TLE angles have 4 decimals of a degree
    assert np.max(np.abs(el["inc_rad"][mem] - sh.inclination_rad)) < tol
    dr = np.angle(np.exp(1j * (el["raan_rad"][mem][order] - raan)))
    du = np.angle(np.exp(1j * (el["u_rad"][mem][order] - u)))
    assert np.max(np.abs(dr)) < tol
    assert np.max(np.abs(du)) < 2 * tol
    with pytest.raises(ParameterError, match="u_noise_deg"):
        walker_tle([sh], u_noise_deg=-1.0)


def test_identify_rejects_bad_input():
    z = np.zeros(3)
    a = np.full(3, 7e6)
    with pytest.raises(ParameterError, match="ecc has shape"):
        identify_shells(a, np.zeros(2), z, z, z)
    with pytest.raises(ParameterError, match="a_m"):
        identify_shells(-a, z, z, z, z)
    with pytest.raises(ParameterError, match="ecc"):
        identify_shells(a, z + 1.0, z, z, z)
    with pytest.raises(ParameterError, match="inc_rad"):
        identify_shells(a, z, z + 4.0, z, z)
    with pytest.raises(ParameterError, match="raan_rad"):
        identify_shells(a, z, z, z + np.nan, z)
    with pytest.raises(ParameterError, match="plane_gap_deg"):
        identify_shells(a, z, z, z, z, plane_gap_deg=0.0)
    with pytest.raises(ParameterError, match="min_core"):
        identify_shells(a, z, z, z, z, min_core=0)
    # too few satellites for a shell: unassigned, no shells
    asg = identify_shells(a, z, z + 1.0, z, z)
    assert asg.shells == ()
    assert asg.reason_counts() == {"NO_SHELL": 3}

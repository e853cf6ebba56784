"""Walker geometry, satellite ids, +grid links and the seam, line of sight and visibility."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from dyncrb.constants import GM_EARTH_M3_S2, R_EARTH_EQUATORIAL_M
from dyncrb.constellation import Constellation, WalkerShell
from dyncrb.propagation import initial_states
from dyncrb.propagation.elements import rv_to_elements
from dyncrb.topology import (
    LinkConstraints,
    coverage_half_angle_rad,
    line_of_sight,
    line_of_sight_degree,
    link_mask,
    max_ground_range_m,
    max_isl_range_m,
    plus_grid_links,
)


def test_closed_form_ranges():
    # the paper's numbers: 812 km at 40 deg, 2704 km at 0 deg (R_E = 6371 km), and the 5016 km
    # line-of-sight chord above an 80 km ionosphere (which needs R = 6378 km)
    assert abs(max_ground_range_m(550e3, math.radians(40.0), 6371e3) / 1e3 - 812) < 0.5
    assert abs(max_ground_range_m(550e3, 0.0, 6371e3) / 1e3 - 2704) < 0.5
    assert abs(max_isl_range_m(550e3, 80e3, 6378.137e3) / 1e3 - 5016) < 1.0
    # law of cosines check of the coverage half-angle: the slant range to its edge is d(eps)
    lam = coverage_half_angle_rad(550e3, math.radians(40.0), 6371e3)
    r, re = 6921e3, 6371e3
    d = math.sqrt(r * r + re * re - 2 * r * re * math.cos(lam))
    assert abs(d - max_ground_range_m(550e3, math.radians(40.0), 6371e3)) < 1e-6


def test_walker_phasing_and_ids(starlink):
    el = starlink.mean_elements()
    assert starlink.sat_ids[0] == "s01001"
    assert starlink.sat_ids[21] == "s01022"
    assert starlink.sat_ids[22] == "s02001"
    assert starlink.sat_ids[-1] == "s72022"
    assert starlink.index("s02001") == 22
    # F = 1: plane p's first satellite at u = 360 p / 1584 deg; RAAN 360 p / 72 deg
    first = np.arange(72) * 22
    assert_allclose(np.degrees(el["u_rad"][first]), 360 * np.arange(72) / 1584, atol=1e-12)
    assert_allclose(np.degrees(el["raan_rad"][first]), 5.0 * np.arange(72), atol=1e-12)
    assert_allclose(np.diff(np.degrees(el["u_rad"][:22])), 360 / 22, atol=1e-12)


@pytest.mark.parametrize(("phasing", "shift"), [(0, 0), (1, 1), (39, 17)])
def test_plus_grid_counts_and_seam(phasing, shift):
    const = Constellation([WalkerShell(72, 22, phasing, 550e3, math.radians(53.0))])
    links = plus_grid_links(const)
    assert links.shape == (3168, 2)  # 1584 in-plane + 1584 cross-plane
    deg = np.bincount(links.ravel(), minlength=1584)
    assert np.all(deg == 4)
    assert np.unique(links, axis=0).shape[0] == 3168
    # the seam: s72SSS links to s01(SSS + F mod 22)
    for s in range(22):
        i = const.index(f"s72{s + 1:03d}")
        j = const.index(f"s01{(s + shift) % 22 + 1:03d}")
        assert [min(i, j), max(i, j)] in links.tolist()


@pytest.mark.parametrize("phasing", [1, 17, 39])
def test_every_cross_plane_link_has_the_same_phase_offset(phasing):
    # +grid links slot s of plane p to slot s of plane p + 1, whose argument of latitude is
    # 360 F / T ahead; across the seam the (s + F mod S) rule must keep exactly that offset
    const = Constellation([WalkerShell(72, 22, phasing, 550e3, math.radians(53.0))])
    el = const.mean_elements()
    plane = np.arange(1584) // 22
    links = plus_grid_links(const)
    i, j = links[:, 0], links[:, 1]
    cross = plane[i] != plane[j]
    assert cross.sum() == 1584
    lo = np.where(plane[i] < plane[j], i, j)[cross]  # the link's lower plane
    hi = np.where(plane[i] < plane[j], j, i)[cross]
    seam = (plane[lo] == 0) & (plane[hi] == 71)
    src = np.where(seam, hi, lo)  # direction of increasing plane number, wrapping 72 -> 1
    dst = np.where(seam, lo, hi)
    du = np.degrees(np.angle(np.exp(1j * (el["u_rad"][dst] - el["u_rad"][src]))))
    assert_allclose(du, 360.0 * phasing / 1584, atol=1e-9)
    assert seam.sum() == 22


def test_in_plane_link_length(starlink):
    r0, _ = initial_states(starlink, "osculating")
    d = np.linalg.norm(r0[1] - r0[0])
    a = R_EARTH_EQUATORIAL_M + 550e3
    assert abs(d - 2 * a * math.sin(math.pi / 22)) < 1e-6
    assert abs(d / 1e3 - 1972) < 0.5


def test_line_of_sight_geometry():
    R = 6451e3
    c, s = math.cos(math.radians(20)), math.sin(math.radians(20))
    # chord between +-20 deg at 7000 km passes 7000 cos 20 = 6578 km from the centre: clear
    assert line_of_sight(7e6 * np.array([c, -s, 0]), 7e6 * np.array([c, s, 0]), R)
    # at +-45 deg it passes 4950 km from the centre: blocked
    assert not line_of_sight(np.array([7e6, 0, 0]), np.array([0, 7e6, 0]), R)
    assert not line_of_sight(np.array([7e6, 0, 0]), np.array([-7e6, 0, 0]), R)
    # the chord of maximum length grazes the shell: just inside / outside the limit
    r = 6921e3
    half = math.acos(R / r)
    p = lambda ang: r * np.array([math.cos(ang), math.sin(ang), 0.0])
    assert line_of_sight(p(-half + 1e-6), p(half - 1e-6), R)
    assert not line_of_sight(p(-half - 1e-6), p(half + 1e-6), R)


def test_link_mask_range_and_heads(starlink):
    r0, _ = initial_states(starlink, "osculating")
    links = plus_grid_links(starlink)
    act, length = link_mask(r0[None], links, LinkConstraints())
    assert act.all()
    # a 1500 km range limit removes the 1972 km in-plane links, keeps the cross-plane ones
    act2, _ = link_mask(r0[None], links, LinkConstraints(max_range_m=1500e3))
    assert act2.sum() == (length[0] <= 1500e3).sum() < 3168
    # two heads: at most two links per satellite, the shortest kept first
    act3, _ = link_mask(r0[None], links, LinkConstraints(max_heads=2))
    deg = np.bincount(links[act3[0]].ravel(), minlength=1584)
    assert deg.max() <= 2
    assert act3.sum() > 1000


def test_line_of_sight_graph_degree(starlink):
    # within the 5016 km chord a Starlink satellite sees ~200 others; the paper's "up to about
    # 40" corresponds to a shorter usable range (about 1500-2000 km)
    r0, _ = initial_states(starlink, "osculating")
    deg_los = line_of_sight_degree(r0, LinkConstraints(max_range_m=5016e3))
    assert 150 < deg_los.mean() < 260
    deg_2000 = line_of_sight_degree(r0, LinkConstraints(), max_range_m=2000e3)
    assert deg_2000.max() < deg_los.min()


def test_osculating_elements_of_paper_states(starlink):
    r0, v0 = initial_states(starlink, "osculating")
    el = rv_to_elements(r0, v0, GM_EARTH_M3_S2)
    assert_allclose(el["e"], 0.0, atol=1e-12)
    assert_allclose(np.degrees(el["inc_rad"]), 53.0, atol=1e-10)


@pytest.mark.parametrize("mode", ["elevation", "range"])
def test_ground_visibility_matches_brute_force(mode, rng):
    from dyncrb.constellation import geodetic_to_ecef
    from dyncrb.propagation.elements import rotation_z
    from dyncrb.topology import ground_visibility

    lat = rng.uniform(-1.2, 1.2, 40)
    lon = rng.uniform(-np.pi, np.pi, 40)
    g = geodetic_to_ecef(lat, lon, np.zeros(40))
    up = np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], -1)
    # satellites scattered over a shell between 500 and 600 km, at 7 epochs
    d = rng.normal(size=(7, 3000, 3))
    r = d / np.linalg.norm(d, axis=-1, keepdims=True) * rng.uniform(6.87e6, 6.98e6, (7, 3000, 1))
    era = rng.uniform(0, 2 * np.pi, 7)
    mask = math.radians(40.0)
    dmax = max_ground_range_m(550e3, mask, 6371e3)
    got = ground_visibility(r, era, g, up, elevation_mask_rad=mask, mode=mode,
                            max_range_m=dmax)
    R = rotation_z(era)
    expect = []
    for t in range(7):
        gi = g @ R[t].T
        ui = up @ R[t].T
        for s_ in range(3000):
            for k in range(40):
                dv = r[t, s_] - gi[k]
                dist = np.linalg.norm(dv)
                el_ok = dv @ ui[k] >= math.sin(mask) * dist
                rg_ok = (dv @ ui[k] > 0) and dist <= dmax
                if (el_ok if mode == "elevation" else rg_ok):
                    expect.append((t, s_, k))
    assert len(expect) > 20
    assert sorted(zip(*[x.tolist() for x in got], strict=True)) == sorted(expect)


def _sequential_heads(active, length, links, n_sats, heads):
    """The plain sequential greedy (shortest first, both ends' heads), epoch by epoch."""
    out = active.copy()
    for it in range(active.shape[0]):
        used = np.zeros(n_sats, dtype=int)
        keep = np.zeros(links.shape[0], dtype=bool)
        for k in np.argsort(np.where(active[it], length[it], np.inf), kind="stable"):
            if not active[it, k]:
                break
            i, j = links[k]
            if used[i] < heads and used[j] < heads:
                keep[k] = True
                used[i] += 1
                used[j] += 1
        out[it] = keep
    return out


@pytest.mark.parametrize("heads", [1, 2, 3])
def test_head_limit_is_the_sequential_greedy(heads):
    # random satellites and random candidate links: many over-subscribed satellites
    rng = np.random.default_rng(7)
    n, n_t = 60, 4
    r = rng.normal(size=(n_t, n, 3))
    r *= 7000e3 / np.linalg.norm(r, axis=-1, keepdims=True)
    pairs = np.unique(np.sort(rng.integers(0, n, size=(400, 2)), axis=1), axis=0)
    links = pairs[pairs[:, 0] != pairs[:, 1]]
    cons = LinkConstraints(max_heads=heads, grazing_height_m=0.0, earth_radius_m=1.0)
    active, length = link_mask(r, links, cons)
    no_limit, _ = link_mask(r, links, LinkConstraints(max_heads=64, grazing_height_m=0.0,
                                                      earth_radius_m=1.0))
    ref = _sequential_heads(no_limit, length, links, n, heads)
    np.testing.assert_array_equal(active, ref)
    deg = np.zeros((n_t, n), dtype=int)
    for it in range(n_t):
        np.add.at(deg[it], links[active[it]].ravel(), 1)
    assert deg.max() <= heads
    assert active.sum() < no_limit.sum()

"""Propagation: closed forms, conservation laws, finite differences, independent integrations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

from dyncrb.constants import GM_EARTH_M3_S2, J2_EARTH, R_EARTH_EQUATORIAL_M
from dyncrb.constellation import Constellation, WalkerShell
from dyncrb.propagation import (
    acceleration_j2,
    circular_to_rv,
    gravity_gradient_j2,
    initial_states,
    nonsingular_to_rv,
    propagate_numerical,
    propagate_secular,
    rv_to_elements,
    secular_rates,
)

MU = GM_EARTH_M3_S2
A_550 = R_EARTH_EQUATORIAL_M + 550e3


def _energy(r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Specific energy of two-body + J2 (the J2 potential is conservative)."""
    rn = np.linalg.norm(r, axis=-1)
    sin2 = (r[..., 2] / rn) ** 2
    u_j2 = MU * J2_EARTH * R_EARTH_EQUATORIAL_M**2 / (2 * rn**3) * (3 * sin2 - 1)
    return 0.5 * np.sum(v * v, axis=-1) - MU / rn + u_j2


def test_circular_period_at_550_km():
    # Kepler: T = 2 pi sqrt(a^3 / mu).  550 km above the equatorial radius (a = 6928.137 km,
    # dyncrb's shell) gives 5739.0 s; above the paper's R_E = 6371 km it gives 5730.1 s, the
    # paper's "one orbit" of 5730 s.  (The J2 nodal period is a few seconds shorter.)
    period = 2 * math.pi * math.sqrt(A_550**3 / MU)
    assert abs(period - 5739.0) < 0.5
    assert abs(2 * math.pi * math.sqrt((6371e3 + 550e3) ** 3 / MU) - 5730.0) < 0.5


def test_two_body_circular_orbit_returns_after_one_period():
    # with J2 = 0 the integrator must close a circular orbit after exactly one period
    r0, v0 = circular_to_rv(np.array([A_550]), np.radians([53.0]), np.array([0.3]),
                            np.array([1.1]), MU)
    period = 2 * math.pi * math.sqrt(A_550**3 / MU)
    tr = propagate_numerical(r0, v0, np.array([0.0, period]), j2=0.0, rtol=1e-13)
    assert_allclose(tr.r_m[-1], r0, atol=1e-3)  # mm after 40 000 km of arc


def test_energy_and_angular_momentum_z_conserved(starlink):
    r0, v0 = initial_states(starlink, "osculating")
    t = np.linspace(0.0, 86400.0, 49)
    tr = propagate_numerical(r0[::37], v0[::37], t)
    e = _energy(tr.r_m, tr.v_m_s)
    hz = np.cross(tr.r_m, tr.v_m_s)[..., 2]
    # J2 is axisymmetric and conservative: E and h_z are integrals of motion
    assert np.max(np.abs(e / e[0] - 1.0)) < 1e-10
    assert np.max(np.abs(hz / hz[0] - 1.0)) < 1e-10
    # ...while the total angular momentum is not (the node precesses): a test that could fail
    h = np.linalg.norm(np.cross(tr.r_m, tr.v_m_s), axis=-1)
    hx = np.cross(tr.r_m, tr.v_m_s)[..., 0]
    assert np.max(np.abs(hx - hx[0])) > 1e-4 * h[0, 0]


def test_stacked_integration_matches_independent_single_satellite_runs(starlink):
    # one vectorised DOP853 run of all 1584 satellites vs independent rtol 1e-13 runs of single
    # satellites with a separately written RHS (the issue's < 1 m after one orbit)
    r0, v0 = initial_states(starlink, "osculating")
    t = np.arange(573) * 10.0
    tr = propagate_numerical(r0, v0, t)
    k = 1.5 * J2_EARTH * MU * R_EARTH_EQUATORIAL_M**2

    def rhs(_t, y):
        x, yy, z = y[:3]
        r2 = x * x + yy * yy + z * z
        r = math.sqrt(r2)
        f = -MU / r**3
        g = k / r**5
        w = 5 * z * z / r2
        return [y[3], y[4], y[5], f * x + g * x * (w - 1), f * yy + g * yy * (w - 1),
                f * z + g * z * (w - 3)]

    worst = 0.0
    for i in (0, 11, 500, 1583):
        sol = solve_ivp(rhs, (0, t[-1]), np.r_[r0[i], v0[i]], method="DOP853", rtol=1e-13,
                        atol=1e-9, t_eval=t)
        worst = max(worst, float(np.max(np.linalg.norm(sol.y[:3].T - tr.r_m[:, i], axis=1))))
    assert worst < 1.0, f"stacked vs single-satellite integration differ by {worst:.3g} m"


def test_the_trajectory_does_not_depend_on_the_blas_thread_count(starlink):
    # the digests of the propagated states key the caches and checkpoints (dense joint bound,
    # link trade), so a rerun with other thread settings must give the same bits (before the
    # integration ran with one BLAS thread, 1 and 2 threads differed by 5e-8 m)
    from threadpoolctl import threadpool_limits

    r0, v0 = initial_states(starlink, "osculating")
    t = np.arange(60) * 10.0
    runs = []
    for threads in (1, 2):
        with threadpool_limits(limits=threads, user_api="blas"):
            runs.append(propagate_numerical(r0, v0, t, with_stm=True))
    np.testing.assert_array_equal(runs[0].r_m, runs[1].r_m)
    np.testing.assert_array_equal(runs[0].stm, runs[1].stm)


def test_gravity_gradient_matches_central_differences(rng):
    r = rng.normal(size=(5, 3))
    r = r / np.linalg.norm(r, axis=1, keepdims=True) * rng.uniform(6.7e6, 4.2e7, (5, 1))
    G = gravity_gradient_j2(r)
    h = 1.0  # m; the acceleration varies on the scale of r ~ 7e6 m
    num = np.stack([(acceleration_j2(r + h * e) - acceleration_j2(r - h * e)) / (2 * h)
                    for e in np.eye(3)], axis=-1)
    assert_allclose(G, num, rtol=1e-6, atol=1e-15)
    assert_allclose(G, np.swapaxes(G, -1, -2), rtol=1e-12, atol=1e-20)  # a gradient field


def test_stm_matches_central_differences_over_one_orbit():
    r0, v0 = circular_to_rv(np.array([A_550]), np.radians([53.0]), np.array([0.2]),
                            np.array([0.7]), MU)
    t = np.array([0.0, 2900.0, 5730.0])
    tr = propagate_numerical(r0, v0, t, with_stm=True, rtol=1e-13)
    x0 = np.r_[r0[0], v0[0]]
    steps = np.r_[np.full(3, 1.0), np.full(3, 1e-3)]  # m and m/s
    cols = []
    for k in range(6):
        dx = np.zeros(6)
        dx[k] = steps[k]
        plus = propagate_numerical((x0 + dx)[None, :3], (x0 + dx)[None, 3:], t, rtol=1e-13)
        minus = propagate_numerical((x0 - dx)[None, :3], (x0 - dx)[None, 3:], t, rtol=1e-13)
        cols.append((plus.states() - minus.states())[:, 0] / (2 * steps[k]))
    num = np.stack(cols, axis=-1)
    stm = tr.stm[:, 0]
    assert_allclose(stm[0], np.eye(6), atol=1e-14)
    err = np.abs(stm[-1] - num[-1]).max() / np.abs(num[-1]).max()
    assert err < 1e-6


def test_elements_roundtrip(rng):
    a = rng.uniform(6.8e6, 8e6, 50)
    ex, ey = rng.uniform(-0.05, 0.05, (2, 50))
    inc = rng.uniform(0.05, 3.0, 50)
    raan = rng.uniform(0, 2 * np.pi, 50)
    u = rng.uniform(0, 2 * np.pi, 50)
    r, v = nonsingular_to_rv(a, ex, ey, inc, raan, u, MU)
    el = rv_to_elements(r, v, MU)
    assert_allclose(el["a_m"], a, rtol=1e-11)
    assert_allclose(el["ex"], ex, atol=1e-11)
    assert_allclose(el["ey"], ey, atol=1e-11)
    assert_allclose(el["inc_rad"], inc, atol=1e-11)
    assert_allclose(np.cos(el["raan_rad"] - raan), 1.0, atol=1e-12)
    assert_allclose(np.cos(el["u_rad"] - u), 1.0, atol=1e-12)


def test_secular_raan_rate_closed_form_and_numerical():
    # -1.5 n J2 (R/a)^2 cos i: about -4.49 deg/day at 550 km, 53 deg
    raan_dot, _ = secular_rates(A_550, math.radians(53.0))
    assert abs(math.degrees(raan_dot) * 86400 - (-4.49)) < 0.01
    # the numerical J2 propagator shows the same nodal regression (from mean-element states,
    # sampled at ascending nodes so short-period terms cancel)
    const = Constellation([WalkerShell(1, 1, 0, 550e3, math.radians(53.0))])
    r0, v0 = initial_states(const, "mean")
    t = np.linspace(0.0, 2 * 86400.0, 2001)
    tr = propagate_numerical(r0, v0, t, rtol=1e-12)
    raan = np.unwrap(rv_to_elements(tr.r_m[:, 0], tr.v_m_s[:, 0], MU)["raan_rad"])
    slope = np.polyfit(t, raan, 1)[0]
    assert abs(slope / raan_dot - 1.0) < 5e-3


def test_numerical_vs_analytic_j2(starlink):
    # From mean-element states the numerical two-body + J2 solution stays within the
    # short-period amplitude (~10 km at 550 km) of the analytic secular model over a day, with
    # no secular growth; from the paper's osculating circular states it drifts away.
    sub = Constellation([WalkerShell(6, 4, 1, 550e3, math.radians(53.0))])
    t = np.arange(0.0, 86400.0 + 1, 300.0)
    el = sub.mean_elements()
    ana = propagate_secular(el["a_m"], el["inc_rad"], el["raan_rad"], el["u_rad"], t)
    r0, v0 = initial_states(sub, "mean")
    num = propagate_numerical(r0, v0, t)
    d = np.linalg.norm(num.r_m - ana.r_m, axis=-1)
    assert d.max() < 20e3
    first, last = d[t < 5736].max(), d[t > 86400 - 5736].max()
    assert last < first + 3e3, (first, last)
    r0, v0 = initial_states(sub, "osculating")
    osc = propagate_numerical(r0, v0, t)
    d_osc = np.linalg.norm(osc.r_m - ana.r_m, axis=-1)
    assert d_osc[-1].max() > 5 * d[-1].max()


def test_mean_initialisation_keeps_in_plane_links(starlink):
    # the issue: osculating circular states spread the 1972 km in-plane links to about
    # 1490-2450 km in 24 h; mean-element states keep them within a few km
    t = np.arange(0.0, 86400.0 + 1, 900.0)
    planes = slice(0, 22 * 3)  # three planes suffice: every plane is the same up to rotation
    spans = {}
    for init in ("osculating", "mean"):
        r0, v0 = initial_states(starlink, init)
        tr = propagate_numerical(r0[planes], v0[planes], t)
        r = tr.r_m.reshape(t.size, 3, 22, 3)
        d = np.linalg.norm(np.roll(r, -1, axis=2) - r, axis=-1) / 1e3
        spans[init] = (d.min(), d.max())
    assert spans["osculating"][0] < 1600
    assert spans["osculating"][1] > 2300
    assert spans["mean"][0] > 1972 - 5
    assert spans["mean"][1] < 1972 + 5


def test_initial_states_paper_convention(starlink):
    r0, v0 = initial_states(starlink, "osculating")
    assert_allclose(r0[0], [A_550, 0, 0], atol=1e-6)  # s01001 starts at [a, 0, 0]
    assert_allclose(np.linalg.norm(v0, axis=1), math.sqrt(MU / A_550), rtol=1e-14)


@pytest.mark.parametrize("init", ["osculating", "mean"])
def test_initial_states_lie_near_nominal_shell(starlink, init):
    r0, _ = initial_states(starlink, init)
    alt = np.linalg.norm(r0, axis=1) - R_EARTH_EQUATORIAL_M
    assert np.all(np.abs(alt - 550e3) < 15e3)


def test_analytic_model_from_states_matches_circular_model_and_is_consistent():
    from dyncrb.propagation import propagate_secular_states

    a = np.array([A_550, 7.1e6])
    inc = np.radians([53.0, 97.0])
    raan, u = np.array([0.3, 2.0]), np.array([0.7, 4.0])
    t = np.array([0.0, 1000.0, 5730.0, 86400.0])
    circ = propagate_secular(a, inc, raan, u, t)
    gen = propagate_secular_states(circ.r_m[0], circ.v_m_s[0], t)
    assert_allclose(gen.r_m, circ.r_m, atol=1e-6)  # metres, after a day
    assert_allclose(gen.v_m_s, circ.v_m_s, atol=1e-8)
    # its velocity is the time derivative of its position (central difference, 0.5 s)
    r0, v0 = nonsingular_to_rv(a, np.array([0.01, -0.02]), np.array([0.005, 0.03]), inc,
                               raan, u, MU)
    tt = np.array([999.5, 1000.0, 1000.5])
    g = propagate_secular_states(r0, v0, tt)
    assert_allclose((g.r_m[2] - g.r_m[0]) / 1.0, g.v_m_s[1], atol=2e-3)  # O(h^2 a') error


def test_analytic_stm_matches_central_differences_over_one_orbit():
    from dyncrb.propagation import propagate_secular_states

    a = np.array([A_550, 7.1e6])
    inc = np.radians([53.0, 97.0])
    r0, v0 = nonsingular_to_rv(a, np.array([0.01, -0.02]), np.array([0.005, 0.03]), inc,
                               np.array([0.3, 2.0]), np.array([0.7, 4.0]), MU)
    t = np.array([0.0, 2000.0, 5730.0])
    tr = propagate_secular_states(r0, v0, t, with_stm=True)
    assert_allclose(tr.stm[0], np.broadcast_to(np.eye(6), (2, 6, 6)), atol=1e-12)
    x0 = np.concatenate([r0, v0], axis=1)
    steps = np.r_[np.full(3, 1.0), np.full(3, 1e-3)]
    cols = []
    for k in range(6):
        dx = np.zeros(6)
        dx[k] = steps[k]
        p = propagate_secular_states((x0 + dx)[:, :3], (x0 + dx)[:, 3:], t)
        m = propagate_secular_states((x0 - dx)[:, :3], (x0 - dx)[:, 3:], t)
        cols.append((p.states() - m.states()) / (2 * steps[k]))
    num = np.stack(cols, axis=-1)
    err = np.abs(tr.stm[-1] - num[-1]).max() / np.abs(num[-1]).max()
    assert err < 1e-6

"""Two-state clock models (dyncrb.clocks): discretisation, Allan variance, presets."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from dyncrb._validation import ParameterError
from dyncrb.clocks import PRESETS, ClockModel, clock_preset, overlapping_allan_variance
from dyncrb.constants import SPEED_OF_LIGHT_M_S as C


def test_discretisation_is_the_exact_one_of_the_continuous_model():
    # Van Loan: expm([[-F, G W G^T], [0, F^T]] dt) gives Phi and Q of dx = F x dt + dw
    clk = clock_preset("tcxo")
    dt = 37.0
    F = np.array([[0.0, 1.0], [0.0, 0.0]])
    W = np.diag([clk.s_bias, clk.s_drift])
    A = np.block([[-F, W], [np.zeros((2, 2)), F.T]]) * dt
    E = expm(A)
    Phi = E[2:, 2:].T
    Q = Phi @ E[:2, 2:]
    np.testing.assert_allclose(clk.transition(dt), Phi, rtol=1e-12)
    np.testing.assert_allclose(clk.process_noise(dt, range_units=False), Q, rtol=1e-9)
    np.testing.assert_allclose(clk.process_noise(dt), Q * C**2, rtol=1e-9)


@pytest.mark.parametrize("name", ["tcxo", "ocxo", "rubidium"])
def test_allan_deviation_of_simulated_clocks_matches_the_model(name):
    # many independent clocks; the overlapping Allan variance at several tau, averaged over
    # the clocks, against the model within 4 standard errors
    clk = clock_preset(name)
    tau0 = 1.0
    t = np.arange(0.0, 2001.0, tau0)
    x = clk.simulate(t, 300, rng=np.random.default_rng(7), range_units=False)[:, :, 0]
    for m in (1, 10, 100):
        per_clock = overlapping_allan_variance(x, tau0, m)
        mean = per_clock.mean()
        se = per_clock.std(ddof=1) / math.sqrt(per_clock.size)
        model = float(clk.allan_variance(m * tau0))
        assert abs(mean - model) < 4.0 * se, (name, m, mean, model, se)
        assert se < 0.2 * model  # the check has teeth


def test_allan_variance_of_white_and_random_walk_fm_limits():
    wfm = ClockModel("wfm", h0=1e-20, h_m2=0.0)
    rw = ClockModel("rw", h0=1e-30, h_m2=1e-24)
    tau = np.array([1.0, 10.0, 100.0])
    np.testing.assert_allclose(wfm.allan_variance(tau), 0.5e-20 / tau)
    np.testing.assert_allclose(rw.allan_variance(tau) - 0.5e-30 / tau,
                               2 * math.pi**2 / 3 * 1e-24 * tau)


def test_presets_are_ordered_by_stability_and_sourced():
    tau = 1000.0
    adev = {k: float(v.allan_deviation(tau)) for k, v in PRESETS.items()}
    assert adev["tcxo"] > adev["ocxo"] > adev["rubidium"] > adev["cesium"]
    assert all("Brown & Hwang" in v.source for v in PRESETS.values())


def test_bad_inputs_name_the_parameter():
    with pytest.raises(ParameterError, match="clock = 'quartz'"):
        clock_preset("quartz")
    with pytest.raises(ParameterError, match="h0"):
        ClockModel("x", h0=-1.0, h_m2=0.0)
    with pytest.raises(ParameterError, match="too few"):
        overlapping_allan_variance(np.zeros(5), 1.0, 3)

"""The regressors of eqs. (42)/(45) (rfob_cli.identification.regressors)."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from rfob_cli.identification.regressors import (CHANNELS, channels, corrected_sigma, quantisation_step,
                                                savgol_derivative_weights, sigma_half_width)

TS = 1e-3


def test_differences_are_exact_on_a_cubic():
    # x = c3 t^3 + c1 t: central differences and Savitzky-Golay are exact
    # for the velocity of a cubic; the second difference for its
    # acceleration up to the Ts^2 term it does not have (x'''' = 0).
    t = np.arange(200) * TS
    x = 2.0 * t ** 3 + 0.01 * t
    cur = np.sin(t)
    ch = channels(x, cur, TS, 0.5, 5, 10.0)  # v_s = 10 m/s: tanh far from saturation
    assert ch.shape == (200, len(CHANNELS))
    acc, vel, sig = ch[1:-1, 1], ch[1:-1, 2], ch[:, 3]
    assert_allclose(acc, 12.0 * t[1:-1], rtol=1e-6, atol=1e-9)
    assert_allclose(vel, 6.0 * t[1:-1] ** 2 + 2.0 * TS ** 2 + 0.01, rtol=1e-9)  # x''' Ts^2 / 6 term
    v_sg = sig[5:-5]
    assert_allclose(np.arctanh(v_sg) * 10.0, 6.0 * t[5:-5] ** 2 + 0.01, rtol=1e-9)
    assert_allclose(ch[:, 0], 0.5 * np.r_[cur[0], 0.5 * (cur[1:] + cur[:-1])])
    assert_allclose(ch[:, 4], x)
    assert_allclose(ch[:, 5], 1.0)


@pytest.mark.parametrize("hold, expected", [("zoh", [2.0, 3.0, 5.0]), ("sampled", [2.0, 4.0, 6.0])])
def test_current_hold(hold, expected):
    ch = channels(np.zeros(3), np.array([1.0, 2.0, 3.0]), TS, 2.0, 1, 1e-3, hold)
    assert_allclose(ch[:, 0], expected)


def test_savgol_weights_differentiate_cubics():
    # x'_0 Ts = sum_j w_j (x_j - x_-j): 1 for x = t, 0 for x = t^3 (m >= 2)
    for m in (2, 3, 7):
        w = savgol_derivative_weights(m)
        j = np.arange(1, m + 1)
        assert_allclose(np.sum(w * 2 * j), 1.0, rtol=1e-12)
        assert_allclose(np.sum(w * 2 * j ** 3), 0.0, atol=1e-10)
    assert_allclose(savgol_derivative_weights(1), [0.5])  # m = 1: the central difference


def test_savgol_weights_of_degree_five_differentiate_quintics():
    # degree 5: exact for x = t^5 as well (m >= 3), the cubic is not
    j = np.arange(1, 8)
    w5 = savgol_derivative_weights(7, 5)
    assert_allclose(np.sum(w5 * 2 * j), 1.0, rtol=1e-12)
    assert_allclose([np.sum(w5 * 2 * j ** 3), np.sum(w5 * 2 * j ** 5)], 0.0, atol=1e-9)
    assert abs(np.sum(savgol_derivative_weights(7) * 2 * j ** 5)) > 1.0


@pytest.mark.parametrize("r", [0.05, 0.1, 0.15])
def test_corrected_sigma_removes_the_noise_attenuation(r):
    # E[h(z + e)], e ~ N(0, r^2), by Gauss-Hermite quadrature (exact to rounding here):
    # the corrected tanh is tanh(z) to O(r^6), the plain one is off by ~r^2/2 tanh''(z)
    nodes, weights = np.polynomial.hermite_e.hermegauss(80)
    weights = weights / weights.sum()
    z = np.linspace(-4.0, 4.0, 161)
    w = z[:, None] + r * nodes[None, :]
    plain = np.tanh(w) @ weights
    corr = corrected_sigma(np.tanh(w), r) @ weights
    assert np.max(np.abs(plain - np.tanh(z))) > 0.3 * r * r          # 0.77 r^2 at z = 0.66
    assert_allclose(corr, np.tanh(z), rtol=0, atol=2.0 * r ** 6)
    out = np.tanh(w)
    assert corrected_sigma(out, r, out=out) is out
    assert_allclose(out @ weights, corr, rtol=0, atol=1e-15)
    assert_allclose(corrected_sigma(np.tanh(z), 0.0), np.tanh(z), rtol=0, atol=0)


def test_quantisation_step_finds_a_lattice_and_only_a_lattice():
    t = np.arange(20000) * 1e-4
    x = 3e-3 * np.sin(2 * np.pi * 1.3 * t) + 0.12345
    rng = np.random.default_rng(0)
    for q in (1e-6, 2.5e-7):
        assert_allclose(quantisation_step(q * np.round(x / q)), q, rtol=1e-9)
        # noise before the quantiser (an ADC): still a lattice
        assert_allclose(quantisation_step(q * np.round((x + 1e-6 * rng.standard_normal(x.size)) / q)), q,
                        rtol=1e-9)
    assert quantisation_step(x) == 0.0                                   # smooth
    assert quantisation_step(1e-6 * np.round(x / 1e-6) + 1e-8 * rng.standard_normal(x.size)) == 0.0
    assert quantisation_step(np.full(100, 0.01)) == 0.0                 # no motion


def test_sigma_half_width():
    assert sigma_half_width(None, TS) == 1
    assert sigma_half_width(2e-3, 1e-4) == 10
    assert sigma_half_width(2e-3, 1e-4, n=11) == 5

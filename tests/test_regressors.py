"""The regressors of eqs. (42)/(45) (rfob_cli.identification.regressors)."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from rfob_cli.identification.regressors import CHANNELS, channels, savgol_derivative_weights, sigma_half_width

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


def test_sigma_half_width():
    assert sigma_half_width(None, TS) == 1
    assert sigma_half_width(2e-3, 1e-4) == 10
    assert sigma_half_width(2e-3, 1e-4, n=11) == 5

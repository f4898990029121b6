"""Step metrics (rfob_cli.numerics.stepinfo) against closed-form responses."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from rfob_cli.numerics.stepinfo import StepInfo, step_info


def first_order(tau=0.1, t_end=2.0, n=200_001):
    t = np.linspace(0.0, t_end, n)
    return t, 1.0 - np.exp(-t / tau)


def second_order(zeta=0.3, wn=10.0, t_end=5.0, n=500_001):
    t = np.linspace(0.0, t_end, n)
    wd = wn * math.sqrt(1 - zeta ** 2)
    phi = math.acos(zeta)
    y = 1 - np.exp(-zeta * wn * t) / math.sqrt(1 - zeta ** 2) * np.sin(
        wd * t + phi)
    return t, y


def test_first_order_rise_and_settling():
    tau = 0.1
    t, y = first_order(tau)
    info = step_info(t, y, final_value=1.0, reference=1.0)
    # 10-90 %: tau ln 9; 2 % band: tau ln 50
    assert_allclose(info.rise_time_s, tau * math.log(9.0), rtol=1e-6)
    assert_allclose(info.settling_time_s, tau * math.log(50.0), rtol=1e-4)
    assert info.overshoot_percent == 0.0
    assert info.undershoot_percent == 0.0
    assert_allclose(info.steady_state_error, 0.0, atol=1e-15)
    assert info.settled


def test_second_order_overshoot_and_peak_time():
    zeta, wn = 0.3, 10.0
    t, y = second_order(zeta, wn)
    info = step_info(t, y, final_value=1.0)
    mp = 100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2))
    tp = math.pi / (wn * math.sqrt(1 - zeta ** 2))
    assert_allclose(info.overshoot_percent, mp, rtol=1e-6)
    assert_allclose(info.peak_time_s, tp, atol=2e-5)
    assert_allclose(info.peak, 1 + mp / 100, rtol=1e-9)
    assert info.settling_min < 1.0 < info.settling_max


def test_negative_step_is_mirror_image():
    t, y = second_order()
    a = step_info(t, y, final_value=1.0)
    b = step_info(t, -y, final_value=-1.0)
    for name in ("rise_time_s", "settling_time_s", "overshoot_percent",
                 "peak", "peak_time_s"):
        assert_allclose(getattr(b, name), getattr(a, name), rtol=1e-12)


def test_default_final_value_is_last_sample_and_error_uses_reference():
    t, y = first_order(0.1, t_end=0.3, n=3001)
    info = step_info(t, y, reference=1.0)
    assert info.steady_state_value == y[-1]
    assert_allclose(info.steady_state_error, 1.0 - y[-1], rtol=1e-12)


def test_unsettled_record_has_nan_settling_time():
    t = np.linspace(0, 1, 1001)
    y = 1.0 + 0.5 * np.sin(50 * t)     # keeps oscillating
    info = step_info(t, y, initial_value=0.0, final_value=1.0)
    assert math.isnan(info.settling_time_s)
    assert not info.settled


def test_short_settled_tail_is_not_settled():
    t = np.linspace(0, 1, 1001)
    y = np.where(t < 0.95, 0.5, 1.0)    # in band only for the last 5 %
    info = step_info(t, y, initial_value=0.0, final_value=1.0,
                     settled_tail_fraction=0.1)
    assert not info.settled
    assert_allclose(info.settling_time_s, 0.95, atol=1e-9)


def test_flat_signal_gives_nan_metrics():
    t = np.linspace(0, 1, 11)
    info = step_info(t, np.zeros(11))
    assert math.isnan(info.rise_time_s) and math.isnan(info.overshoot_percent)
    assert not info.settled


def test_control_keys_are_python_controls_names():
    t, y = first_order()
    d = step_info(t, y).control_keys()
    assert set(d) == {"RiseTime", "SettlingTime", "SettlingMin",
                      "SettlingMax", "Overshoot", "Undershoot", "Peak",
                      "PeakTime", "SteadyStateValue", "SteadyStateError"}


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match="same length"):
        step_info([0, 1, 2], [0, 1])


@settings(max_examples=40, deadline=None)
@given(scale=st.floats(1e-3, 1e3), zeta=st.floats(0.05, 0.95))
def test_metrics_are_scale_invariant(scale, zeta):
    t, y = second_order(zeta, 10.0, t_end=8.0, n=20001)
    a = step_info(t, y, final_value=1.0)
    b = step_info(t, scale * y, final_value=scale)
    assert isinstance(b, StepInfo)
    assert_allclose(b.overshoot_percent, a.overshoot_percent, rtol=1e-9,
                    atol=1e-9)
    assert_allclose(b.rise_time_s, a.rise_time_s, rtol=1e-9)
    assert_allclose(b.peak, scale * a.peak, rtol=1e-12)
    if math.isnan(a.settling_time_s):
        assert math.isnan(b.settling_time_s)
    else:
        assert_allclose(b.settling_time_s, a.settling_time_s, rtol=1e-9)

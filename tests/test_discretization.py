"""rfob_cli.loop.discretization against scipy.signal.cont2discrete (an independent implementation)."""

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from rfob_cli import design
from rfob_cli.loop.discretization import (METHODS, UPDATE_LAW, controller_coefficients, lowpass_section,
                                          velocity_section)

# our method -> scipy's name (for the Q-filter, a step-invariant ZOH; for the velocity filter the zoh row is
# the triangle-hold / ramp-invariant equivalent, scipy's "foh")
SCIPY_Q = {"zoh": "zoh", "tustin": "bilinear", "backward-euler": "backward_diff", "forward-euler": "euler"}
SCIPY_V = {**SCIPY_Q, "zoh": "foh"}


def _tf(num, den):
    # monic-normalised coefficients of a first-order discrete transfer function (b0 z + b1)/(z + a1)
    num = np.atleast_1d(np.squeeze(num)).astype(float)
    den = np.atleast_1d(np.squeeze(den)).astype(float)
    num = np.concatenate([np.zeros(2 - num.size), num]) if num.size < 2 else num[-2:]
    return num / den[0], den / den[0]


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("gt", [1e-3, 0.05, 0.5, 1.5])
def test_lowpass_equals_scipy(method, gt):
    import scipy.signal

    g, ts = 1000.0, gt / 1000.0
    sec = lowpass_section(g, ts, method)
    num, den, _ = scipy.signal.cont2discrete(([g], [1.0, g]), ts, method=SCIPY_Q[method])
    num, den = _tf(num, den)
    # W/U = (b0 z + b1)/(z - a)
    assert_allclose([sec.b0, sec.b1], num, rtol=1e-12, atol=1e-15)
    assert_allclose(-den[1], sec.pole, rtol=1e-12)
    assert_allclose(sec.dc_gain, 1.0, rtol=1e-12)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("gt", [1e-3, 0.1, 0.5, 1.5])
def test_velocity_filter_equals_scipy(method, gt):
    import scipy.signal

    g, ts = 2000.0, gt / 2000.0
    vel = velocity_section(g, ts, method)
    num, den, _ = scipy.signal.cont2discrete(([g, 0.0], [1.0, g]), ts, method=SCIPY_V[method])
    num, den = _tf(num, den)
    # V/Y = (b/Ts)(z - 1)/(z - a)
    assert_allclose(num, [vel.gain / ts, -vel.gain / ts], rtol=1e-10)
    assert_allclose(-den[1], vel.pole, rtol=1e-12)
    assert_allclose(vel.dc_gain, 1.0, rtol=1e-12)


@settings(max_examples=200, deadline=None)
@given(g=st.floats(1e-6, 1e7), ts=st.floats(1e-7, 1e-1), method=st.sampled_from(METHODS))
def test_every_q_filter_passes_dc_and_has_its_stability_region(g, ts, method):
    sec = lowpass_section(g, ts, method)
    vel = velocity_section(g, ts, method)
    if g * ts > 1e-15:  # below, the pole rounds to 1: a frozen filter, refused by the exporter
        assert abs(sec.dc_gain - 1.0) <= 1e-12
        assert abs(vel.dc_gain - 1.0) <= 1e-12
    # exact, Tustin and backward Euler are stable for every g Ts > 0; forward Euler only for g Ts < 2
    if method != "forward-euler":
        assert sec.stable or sec.pole == 1.0  # (pole 1.0: g Ts below the resolution of a double)
    else:
        assert sec.stable == (abs(1.0 - g * ts) < 1.0)


def test_tustin_warping_is_the_textbook_formula():
    g, ts = 1000.0, 1e-3
    sec = lowpass_section(g, ts, "tustin")
    assert_allclose(sec.cutoff_error, (2 / ts) * math.atan(g * ts / 2) / g - 1, rtol=1e-12)
    assert abs(lowpass_section(g, ts, "zoh").cutoff_rad_s - g) == 0


def test_unknown_method_and_bad_numbers_are_errors():
    with pytest.raises(ValueError, match="unknown discretisation 'matched'"):
        lowpass_section(100.0, 1e-4, "matched")
    with pytest.raises(ValueError, match="finite and > 0"):
        velocity_section(-1.0, 1e-4)


def test_coefficients_are_the_kernels():
    # kernel_parameters reads controller_coefficients: the same numbers, name by name
    from rfob_cli.simulation import kernel
    from rfob_cli.simulation.run import SimulationSettings, kernel_parameters

    loop = replace(design().loop, dob_discretization="tustin", rfob_discretization="backward-euler",
                   velocity_discretization="forward-euler", delay_samples=3)
    co = controller_coefficients(loop)
    p = kernel_parameters(loop.plant(), loop.environment(), loop, SimulationSettings())
    got = {name: p[kernel.param_index(name)] for name in kernel.PARAM_NAMES}
    assert got["e_D"] == co.dob.pole and got["b0_D"] == co.dob.b0 and got["b1_D"] == co.dob.b1
    assert got["e_R"] == co.rfob.pole and got["b0_R"] == co.rfob.b0 and got["b1_R"] == co.rfob.b1
    assert got["e_v"] == co.velocity.pole and got["b_v"] == co.velocity.gain
    assert got["den_force"] == co.force_denominator_n_per_a and got["delay"] == 3


@pytest.mark.parametrize("method", ["tustin", "backward-euler"])
@pytest.mark.parametrize("approach", [False, True])
def test_kernel_current_solves_the_algebraic_loop(method, approach):
    # with feedthrough, the current the kernel computes satisfies I = (M_mn a_des + F_dis_hat)/K_Fn with
    # the estimates it reports, which contain that same I (Figs. 1 and 4), in both modes
    from rfob_cli.simulation import kernel
    from rfob_cli.simulation.run import SimulationSettings, kernel_parameters

    loop = replace(design().loop, dob_discretization=method, rfob_discretization=method,
                   viscous_friction_hat_n_s_per_m=0.05, disturbance_hat_n=0.02)
    co = controller_coefficients(loop)
    p = kernel_parameters(loop.plant(), loop.environment(), loop, SimulationSettings())
    state = np.zeros(len(kernel.STATE_NAMES))
    x0 = -1e-3 if approach else 2e-5
    state[[0, 1, 2, 3, 4, 5]] = [x0, 0.01, x0 - 1e-6, 0.012, 0.3, -0.2]
    state[6] = 0.0 if approach else 1.0
    fr = 1.0
    run = kernel.run_loop_python(p, state, 1, np.array([fr]))
    i, fdis, fhat, vh = (float(run.outputs[k][0]) for k in ("I", "F_dis_hat", "F_load_hat", "v_hat"))
    if approach:
        xt = 1e-3  # x_env + the approach overtravel
        ades = co.position_kp_per_s2 * (xt - x0) - co.position_kv_per_s * vh
    else:
        ades = co.c_f_per_kg * (fr - fhat)
    assert co.dob.b0 > 0 and co.rfob.b0 > 0
    assert_allclose(i, (co.nominal_mass_kg * ades + fdis) / co.nominal_thrust_n_per_a, rtol=1e-12)

"""The Loop and the Table I defaults (rfob_cli.loop.model)."""

import math
import sys
from dataclasses import FrozenInstanceError, replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from helpers import match_poles
from rfob_cli import TABLE_I, Env, Loop, design
from rfob_cli.errors import MissingExtraError
from rfob_cli.loop.polynomials import eq28_polynomial


def _loop(**changes):
    base = Loop.from_gains(mass_kg=0.025, thrust_n_per_a=0.5, g_v_rad_s=1000.0, d_env_n_s_per_m=2.0,
                           k_env_n_per_m=6500.0, g_dob_rad_s=171.45, c_f_per_kg=2.2901, alpha=2.0)
    return replace(base, **changes)


def test_table_i_is_the_paper_s():
    assert (TABLE_I.mass_kg, TABLE_I.thrust_n_per_a, TABLE_I.g_v_rad_s) == (0.025, 0.5, 1000.0)
    assert (TABLE_I.d_env_n_s_per_m, TABLE_I.k_env_n_per_m, TABLE_I.env) == (2.0, 6500.0, "stiff-damping")


def test_derived_values_from_alpha_and_beta():
    loop = _loop(beta=4.0)
    assert loop.alpha_g_rad_s == pytest.approx(342.9)
    assert loop.nominal_mass_kg == pytest.approx(0.05)        # M_mn = alpha M_m
    assert loop.identified_mass_kg == pytest.approx(0.0125)   # M_hat = M_mn / beta
    assert loop.nominal_thrust_n_per_a == loop.identified_thrust_n_per_a == 0.5


def test_from_gains_defaults_and_env():
    loop = _loop()
    assert loop.beta == loop.alpha and loop.g_rfob_rad_s == loop.g_dob_rad_s
    assert loop.env is Env.STIFF_DAMPING and loop.sample_time_s == TABLE_I.sample_time_s
    assert math.isinf(loop.current_limit_a)
    assert Loop.from_gains(mass_kg=1, thrust_n_per_a=1, g_v_rad_s=1, d_env_n_s_per_m=0, k_env_n_per_m=1,
                           g_dob_rad_s=1, c_f_per_kg=1).env is Env.STIFF
    assert Loop.from_gains(mass_kg=1, thrust_n_per_a=1, g_v_rad_s=1, d_env_n_s_per_m=1, k_env_n_per_m=0,
                           g_dob_rad_s=1, c_f_per_kg=1).env is Env.DAMPING


def test_loop_is_frozen():
    with pytest.raises(FrozenInstanceError):
        _loop().c_f_per_kg = 1.0


def test_state_space_poles_are_eq28_and_the_hidden_mode():
    # the block diagram (an independent route) against the eq. (28) cubic x (s + g)
    loop = _loop()
    ss = loop.state_space(ideal_velocity=True)
    expected = np.r_[np.roots(eq28_polynomial(0.025, loop.alpha_g_rad_s, 2.2901, 2.0, 6500.0)), -loop.g_dob_rad_s]
    match_poles(ss.poles(), expected, rtol=1e-9, atol=1e-9)
    assert ss.A.shape == (4, 4) and ss.B.shape == (4, 1) and ss.C.shape == (1, 4) and ss.D.shape == (1, 1)
    assert loop.state_space().states == ("x", "v", "v_m", "q_dob", "q_rfob")  # with the velocity filter


def test_as_dict_has_every_field_and_the_derived_ones():
    d = design().loop.as_dict()
    assert d["env"] == "stiff-damping"
    for key in ("alpha_g_rad_s", "nominal_mass_kg", "nominal_thrust_n_per_a", "identified_mass_kg",
                "identified_thrust_n_per_a", "mass_kg", "c_f_per_kg", "sample_time_s", "current_limit_a"):
        assert key in d


def test_to_control_without_python_control(monkeypatch):
    monkeypatch.setitem(sys.modules, "control", None)  # import control -> ImportError
    with pytest.raises(MissingExtraError, match="python-control"):
        _loop().to_control()


def test_plant_and_environment_of_the_loop():
    loop = _loop()
    assert loop.plant().mass_kg == 0.025 and loop.plant().coulomb_friction_n == 0.0
    env = loop.environment()
    assert (env.stiffness_n_per_m, env.damping_n_s_per_m, env.contact) == (6500.0, 2.0, "unilateral")
    assert_allclose(loop.alpha * loop.mass_kg, loop.nominal_mass_kg)

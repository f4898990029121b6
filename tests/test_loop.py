import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from numpy.testing import assert_allclose

from rfob_cli import Loop
from rfob_cli.loop.blockdiagram import force_loop
from rfob_cli.loop.polynomials import eq8_polynomial, eq28_polynomial, routh_hurwitz, sorted_roots
from helpers import match_poles


def test_routh_known_cases():
    assert routh_hurwitz([1, 3, 3, 1]).stable  # (s+1)^3
    r = routh_hurwitz([1, 1, 1, 5])  # two RHP roots
    assert not r.stable and r.sign_changes == 2
    assert not routh_hurwitz([1, 0, 1]).stable  # roots on the imaginary axis
    assert not routh_hurwitz([1, -1]).stable


@settings(max_examples=300, deadline=None)
@given(
    st.lists(st.floats(-10, 10).filter(lambda x: abs(x) > 1e-3), min_size=0, max_size=3),
    st.lists(st.tuples(st.floats(-10, 10).filter(lambda x: abs(x) > 1e-3), st.floats(0.01, 100)),
             min_size=0, max_size=2),
)
def test_routh_agrees_with_roots(real_roots, pairs):
    # Known roots: real ones and complex pairs, some close to the axis
    # (|Re| down to 1e-3 against |Im| up to 100).
    roots = list(real_roots) + [complex(a, b) for a, b in pairs] + [complex(a, -b) for a, b in pairs]
    if not roots:
        return
    coeffs = np.poly(roots).real
    assert routh_hurwitz(coeffs).stable == all(z.real < 0 for z in np.asarray(roots, complex))


@pytest.mark.parametrize("coeffs", [
    [1, 1e-5, 1, 1e-5],          # (s + 1e-5)(s^2 + 1): a pair on the axis
    np.poly([-1, 2j, -2j]).real,  # exact pair on the axis
    [1, 2, 1, 0],                # a root at the origin
])
def test_routh_marginal_is_not_stable(coeffs):
    assert not routh_hurwitz(coeffs).stable


def test_eq28_reference_poles_from_notes():
    # docs/paper-notes.md, reference numbers, stiff and damping: poles -20.14, -201.38 +- 461.42j (5 s.f.)
    poles = sorted_roots(eq28_polynomial(0.025, 342.90, 2.2901, 2.0, 6500.0))
    match_poles(poles, [-20.14, -201.38 + 461.42j, -201.38 - 461.42j], rtol=2e-4, atol=0.0)


loop_params = st.builds(
    dict,
    mass=st.floats(1e-3, 10),
    thrust=st.floats(0.05, 50),
    alpha=st.floats(0.2, 5),
    beta=st.floats(0.2, 5),
    g_dob=st.floats(10, 5000),
    g_rfob=st.floats(10, 5000),
    c_f=st.floats(1e-3, 1e3),
    d_env=st.floats(0.0, 1e3),
    k_env=st.floats(1.0, 1e7),
)


def _loop(p, gv=None):
    return Loop.from_gains(mass_kg=p["mass"], thrust_n_per_a=p["thrust"], g_v_rad_s=1000.0 if gv is None else gv,
                           d_env_n_s_per_m=p["d_env"], k_env_n_per_m=p["k_env"], g_dob_rad_s=p["g_dob"],
                           g_rfob_rad_s=p["g_rfob"], c_f_per_kg=p["c_f"], alpha=p["alpha"], beta=p["beta"],
                           env="stiff-damping")


@settings(max_examples=300, deadline=None)
@given(loop_params)
def test_eq8_roots_equal_block_diagram_eigenvalues(p):
    loop = _loop(p)
    coeffs = eq8_polynomial(loop)
    eig = force_loop(loop, ideal_velocity=True).poles()
    scale = np.max(np.abs(eig))
    match_poles(eig, np.roots(coeffs), rtol=1e-6, atol=1e-7 * scale)


@settings(max_examples=200, deadline=None)
@given(loop_params)
def test_matched_loop_is_eq28_times_hidden_mode(p):
    # alpha = beta and g_DOB = g_RFOB = g: eq. (8) = eq. (28) x (s + g).
    p = {**p, "beta": p["alpha"], "g_rfob": p["g_dob"]}
    loop = _loop(p)
    alpha_g = p["alpha"] * p["g_dob"]
    cubic = eq28_polynomial(p["mass"], alpha_g, p["c_f"], p["d_env"], p["k_env"])
    expected = np.polymul(cubic, [1.0, p["g_dob"]])
    got = eq8_polynomial(loop)
    assert_allclose(got, expected, rtol=1e-9, atol=1e-12 * np.max(np.abs(expected)))


def test_damping_environment_drops_origin_root():
    # K = 0: the s = 0 position mode is left out of both polynomials.
    cubic = eq28_polynomial(0.025, 500.0, 168.25, 2.0, 0.0)
    assert cubic.size == 3
    match_poles(np.roots(cubic), [-290.0 + 290.09j, -290.0 - 290.09j], rtol=1e-4, atol=0)


@pytest.mark.parametrize("gv", [None, 1000.0])
def test_block_diagram_dc_gain_is_one(gv):
    # Zero steady-state error (pole at the origin of eq. (8)-(10)).
    from rfob_cli.loop.blockdiagram import dc_gain

    loop = _loop(dict(mass=0.025, thrust=0.5, alpha=1, beta=1, g_dob=342.9, g_rfob=342.9,
                      c_f=2.2901, d_env=2.0, k_env=6500.0), gv=gv)
    assert_allclose(dc_gain(force_loop(loop, ideal_velocity=gv is None)), 1.0, rtol=1e-12)

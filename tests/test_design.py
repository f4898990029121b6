import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from numpy.testing import assert_allclose

from rfob_cli.loop.blockdiagram import force_loop
from rfob_cli.analysis.check import factor_cubic_poles, factor_pair
from functools import partial

from rfob_cli.synthesis.rules import make_inputs as _make_inputs
from rfob_cli.synthesis.rules import (
    Env, _SdEnv, design, rule_b_k, stiff_eta_interval, stiff_xi_max,
)
from rfob_cli.errors import InvalidInputError
from rfob_cli.loop.validation import ParameterError
from helpers import match_poles, match_poles_bounded

# This file tests the paper's rules (objective paper, Sec. IV and NOTES); design by an objective, the
# default, is tested in test_objective.py and by the property test at the end of this file.
make_inputs = partial(_make_inputs, objective="paper")

# docs/paper-notes.md ("Reference numbers") quotes 5 significant figures.
RTOL_NOTES = 5e-5


# ---------------------------------------------------------------- reference cases


def test_notes_damping_case():
    d = design(make_inputs("damping", mass=0.025, gv=1000, d_env=2, xi=0.707, gamma=1))
    assert_allclose(d.loop.alpha_g_rad_s, 500.0, rtol=1e-12)  # = g_v / 2, bound (5) met with equality
    assert_allclose(d.wn, 410.18, rtol=RTOL_NOTES)
    assert_allclose(d.loop.c_f_per_kg, 168.25, rtol=RTOL_NOTES)
    match_poles(d.poles, [-290.0 + 290.09j, -290.0 - 290.09j], rtol=RTOL_NOTES, atol=0)
    assert d.k is None and d.p is None and d.eta is None
    assert d.feasible


def test_notes_stiff_case():
    assert_allclose(stiff_xi_max(0.025, 1000, 6500, 0.1), 0.4775, rtol=1e-4)
    d = design(make_inputs("stiff", mass=0.025, gv=1000, k_env=6500, xi=0.477, eta=0.1))
    assert_allclose([d.k, d.wn, d.p, d.loop.alpha_g_rad_s, d.loop.c_f_per_kg], [0.9780, 498.68, 23.787, 499.53, 1.8219],
                    rtol=RTOL_NOTES)
    assert d.feasible


def test_notes_stiff_damping_case():
    d = design(make_inputs("stiff-damping", mass=0.025, gv=1000, d_env=2, k_env=6500, xi=0.4, eta=0.1))
    assert_allclose([d.k, d.wn, d.p, d.loop.alpha_g_rad_s, d.loop.c_f_per_kg], [0.98734, 503.45, 20.138, 342.90, 2.2901],
                    rtol=RTOL_NOTES)
    match_poles(d.poles, [-20.14, -201.38 + 461.42j, -201.38 - 461.42j], rtol=2e-4, atol=0)


def test_notes_note4_xi_plus_violates_exact_35():
    # (37) is an approximation: at xi = xi+ with eta = 0.1, (35) fails.
    e = _SdEnv(0.025, 1000.0, 2.0, 6500.0)
    with pytest.raises(ParameterError, match=r"\(35\)"):
        design(make_inputs("stiff-damping", xi=e.xi_plus, eta=0.1))


def test_defaults_are_table_I_and_feasible():
    for env in Env:
        d = design(make_inputs(env))
        assert d.feasible and d.stable, env
        assert d.inputs.mass == 0.025 and d.inputs.thrust == 0.5 and d.inputs.gv == 1000.0
        assert all(c.ok for c in d.constraints)


def test_default_stiff_rule_matches_notes_xi():
    # Largest admissible xi (0.47747...) rounded down to 3 s.f. -> 0.477, as docs/paper-notes.md uses.
    d = design(make_inputs("stiff"))
    assert d.xi == 0.477 and d.eta == 0.1
    assert any(c.parameter == "xi" and "largest" in c.rule for c in d.choices)


def test_default_stiff_damping_is_largest_admissible_xi():
    d = design(make_inputs("stiff-damping"))
    assert d.eta == 0.1
    # the next 3-s.f. step up violates (35) (or has no admissible root)
    with pytest.raises(ParameterError):
        design(make_inputs("stiff-damping", xi=d.xi + 0.002, eta=0.1))


def test_alpha_splits_alpha_g():
    d1 = design(make_inputs("stiff-damping", alpha=1))
    d2 = design(make_inputs("stiff-damping", alpha=2))
    assert_allclose(d2.loop.alpha_g_rad_s, d1.loop.alpha_g_rad_s, rtol=1e-12)
    assert_allclose(d2.loop.g_dob_rad_s, d1.loop.alpha_g_rad_s / 2, rtol=1e-12)
    assert_allclose(d2.loop.nominal_mass_kg, 2 * 0.025, rtol=1e-12)
    assert d2.loop.beta == d2.loop.alpha == 2


# ---------------------------------------------------------------- independent checks


def _full_loop(d, gv=None, keep_position=True):
    return force_loop(d.loop, ideal_velocity=gv is None, drop_unregulated_position=not keep_position)


def _strip(poles, value, count, tol):
    poles = list(poles)
    for _ in range(count):
        j = int(np.argmin([abs(z - value) for z in poles]))
        assert abs(poles[j] - value) <= tol, (poles, value)
        poles.pop(j)
    return np.array(poles)


def assert_design_independently_correct(d):
    """Block-diagram poles and constraint verdicts recomputed from definitions."""
    i = d.inputs
    m, gv = i.mass, i.gv
    dd = i.d_env or 0.0
    ss = _full_loop(d)
    # The full loop = designed poles + cancelled modes (-g; 0 for damping),
    # each within the first-order error bound of its eigenvalue.
    match_poles_bounded(list(d.poles) + list(d.cancelled_poles), ss.A)
    eig = ss.poles()
    scale = max(np.max(np.abs(eig)), 1.0)
    rest = np.array(d.poles)  # now known to be eigenvalues of the block diagram
    # The band's middle term is the sum of the pole magnitudes (Vieta), whatever
    # the factorisation: 2 xi w_n (damping) or 2 xi w_n + p (stiff).
    mid = -float(np.sum(rest).real)
    lower, upper = dd / m, gv / 2 + dd / m
    if d.inputs.env is Env.STIFF:
        lower = 0.0
        upper = gv / 2
    if d.inputs.env is Env.DAMPING:
        xi, wn = factor_pair(rest)
        assert_allclose([xi, wn], [d.xi, d.wn], rtol=1e-6)
    elif np.max(np.abs(rest.imag)) > 1e-4 * scale:
        # with a complex pair the factorisation is unique (an imaginary part
        # at rounding level, ~eps^(1/3), is a triple real root: ambiguous)
        p, xi, wn = factor_cubic_poles(rest)
        assert_allclose([p, xi, wn], [d.p, d.xi, d.wn], rtol=1e-6)
    assert lower < mid <= upper * (1 + 1e-9)
    assert d.loop.alpha_g_rad_s <= gv / 2 * (1 + 1e-9)  # (5)
    assert d.loop.alpha_g_rad_s > 0 and d.loop.c_f_per_kg > 0
    assert np.all(rest.real < 0)
    # reported verdicts agree with the recomputation
    assert all(c.ok for c in d.constraints)
    assert d.stable


@pytest.mark.parametrize("env", list(Env))
def test_default_design_against_block_diagram(env):
    assert_design_independently_correct(design(make_inputs(env)))


@pytest.mark.parametrize("xi, eta", [(0.3, 0.2), (0.4, 0.1), (0.1, 1.0), (0.5, 0.05)])
def test_p_from_29_equals_eta_xi_wn(xi, eta):
    # (29) and (33): the root k of (A3) makes (29) give p = eta xi w_n.
    m, dd, kk = 0.025, 2.0, 6500.0
    d = design(make_inputs("stiff-damping", xi=xi, eta=eta))
    wn = d.wn
    p29 = (kk**2 - wn**2 * m * kk) / (2 * xi * m * wn * kk - wn**2 * m * dd)
    assert_allclose(d.p, p29, rtol=1e-9)
    assert_allclose(d.loop.alpha_g_rad_s, 2 * xi * wn + p29 - dd / m, rtol=1e-9)  # (30)


def test_rule_b_meets_35_upper_bound_with_equality():
    # D/M large enough that xi+ >= 1: the paper's branch xi = 1, (39).
    inp = make_inputs("stiff-damping", mass=0.025, gv=1000, d_env=20, k_env=100)
    d = design(inp)
    e = _SdEnv(0.025, 1000, 20, 100)
    assert e.xi_plus >= 1
    assert d.xi == 1.0
    assert_allclose(d.loop.alpha_g_rad_s, 500.0, rtol=1e-9)
    k, _ = rule_b_k(e, np.array([1.0]))
    assert_allclose(d.k, k[0], rtol=1e-12)
    assert any("Rule B" in c.rule for c in d.choices)
    assert_design_independently_correct(d)


# ---------------------------------------------------------------- paper's case rules


@pytest.mark.parametrize("k_env", [100.0, 1000.0, 6500.0, 2e4, 1e5, 1e6])
@pytest.mark.parametrize("xi", [0.05, 0.2, 0.4, 0.6, 0.8, 1.0])
def test_stiff_eta_interval_against_conditions_i_ii(k_env, xi):
    # docs/paper-notes.md, misprint 5: solving (27) directly; the paper's case rules i/ii as tests.
    m, gv = 0.025, 1000.0
    ratio = m * gv**2 / k_env
    iv = stiff_eta_interval(m, gv, k_env, xi)
    if ratio >= 16:
        expect = True  # i: xi can take any value
    else:
        xi_real = 2 * math.sqrt(k_env) / math.sqrt(16 * k_env - m * gv**2)
        xi_pos = 0.5 * math.sqrt(m * gv**2 / (4 * k_env))
        expect = xi <= xi_real and xi < xi_pos if ratio < 8 else xi <= xi_real
    assert (iv is not None) == expect
    def meets_23(eta):
        # (23) with k of (26), from the definitions
        return (2 + eta) * xi / math.sqrt(1 + 2 * eta * xi**2) * math.sqrt(k_env / m) <= gv / 2 * (1 + 1e-9)

    if iv is not None:
        lo, hi = iv
        # the interval of (27) is exactly where (23) holds: inside yes, outside no
        assert all(meets_23(eta) for eta in np.linspace(max(lo, 1e-9), hi, 7))
        assert not meets_23(hi * 1.01)
        if lo > 0:
            assert not meets_23(lo * 0.99)
    else:
        assert not any(meets_23(eta) for eta in np.geomspace(1e-4, 1e4, 200))


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "kwargs, pattern",
    [
        (dict(mass=0), r"mass: must be a finite number > 0 kg, got 0"),
        (dict(mass=-1), r"mass: .*> 0"),
        (dict(gv=float("nan")), r"gv: must be a finite number"),
        (dict(k_env=float("inf")), r"k_env: must be a finite number"),
        (dict(d_env=-2), r"d_env: .*> 0"),
        (dict(thrust="abc"), r"thrust: expected a number"),
        (dict(alpha=0), r"alpha"),
        (dict(xi=0), r"xi: must be in \(0, 1\]"),
        (dict(xi=1.5), r"xi: must be in \(0, 1\]"),
        (dict(eta=-0.1), r"eta: .*> 0"),
        (dict(gamma=0.5), r"gamma: applies to the damping environment only"),
    ],
)
def test_bad_inputs(kwargs, pattern):
    with pytest.raises(ParameterError, match=pattern):
        design(make_inputs("stiff-damping", **kwargs))


def test_unknown_env():
    with pytest.raises(InvalidInputError, match=r"env: must be one of damping, stiff, stiff-damping"):
        make_inputs("spring")


def test_eta_on_damping_is_rejected():
    with pytest.raises(ParameterError, match="eta: applies to the stiff environments"):
        make_inputs("damping", eta=0.1)


def test_gamma_out_of_admissible_range_states_range():
    with pytest.raises(ParameterError, match=r"gamma: must be in \(0\.137931, 1\] at these inputs"):
        design(make_inputs("damping", gamma=0.1))


def test_stiff_xi_too_large_states_both_ranges():
    with pytest.raises(ParameterError, match=r"xi must be in \(0, 0\.47747\d*\]"):
        design(make_inputs("stiff", xi=0.9, eta=0.1))


def test_stiff_damping_given_xi_infeasible_states_range():
    with pytest.raises(ParameterError, match=r"admissible xi at these inputs: \(0, 0\.5687"):
        design(make_inputs("stiff-damping", xi=0.9))


def test_stiff_given_xi_above_eta_star_falls_back_to_rule_b():
    # xi = 0.485 > xi_max(0.1) = 0.4775, but below sqrt(R)/2 = 0.4903 (condition ii),
    # so some eta meets (23) at this xi.
    d = design(make_inputs("stiff", xi=0.485))
    assert d.feasible and d.eta != 0.1
    assert_allclose(d.loop.alpha_g_rad_s, 500.0, rtol=1e-9)
    assert_design_independently_correct(d)


# ---------------------------------------------------------------- properties

wide = dict(
    mass=st.floats(1e-3, 10),
    gv=st.floats(100, 1e4),
    k_env=st.floats(1, 1e7),
    d_env=st.floats(1e-3, 1e3),
    alpha=st.floats(0.1, 10),
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(env=st.sampled_from(list(Env)), **wide)
def test_every_design_is_feasible_and_correct_or_explained(env, mass, gv, k_env, d_env, alpha):
    d = design(make_inputs(env, mass=mass, gv=gv, k_env=k_env, d_env=d_env, alpha=alpha))
    if d.feasible:
        assert_design_independently_correct(d)
    else:
        assert d.reason and "(35)" in d.reason


@settings(max_examples=100, deadline=None)
@given(xi=st.floats(0.01, 1.0), eta=st.floats(1e-3, 10.0), **wide)
def test_user_parameters_give_a_correct_design_or_a_range(xi, eta, mass, gv, k_env, d_env, alpha):
    for env in (Env.STIFF, Env.STIFF_DAMPING):
        try:
            d = design(make_inputs(env, mass=mass, gv=gv, k_env=k_env, d_env=d_env, alpha=alpha, xi=xi, eta=eta))
        except ParameterError as exc:
            assert "must be in" in str(exc)
            continue
        assert d.feasible
        assert_design_independently_correct(d)


@pytest.mark.parametrize("env", [Env.STIFF, Env.STIFF_DAMPING])
def test_too_stiff_is_infeasible_with_a_gv_hint_that_works(env):
    kw = dict(mass=1e-4, gv=1.0, k_env=1e10, d_env=1e-6)
    d = design(make_inputs(env, **kw))
    assert not d.feasible and d.loop is None and d.constraints == ()
    assert "too stiff" in d.reason
    need = float(d.reason.split("about --gv ")[1].split()[0])
    d2 = design(make_inputs(env, **{**kw, "gv": need * 1.05}))
    assert d2.feasible and d2.xi >= 1e-6
    assert_design_independently_correct(d2)


def test_damping_xi_below_recommendation_warns():
    d = design(make_inputs("damping", xi=0.5))
    assert d.feasible and any("below the paper's 0.707" in w for w in d.warnings)
    assert not any("below the paper's" in w for w in design(make_inputs("damping")).warnings)


def _log_uniform(name):
    from rfob_cli.loop.validation import LIMITS

    low, high, _ = LIMITS[name]
    return st.floats(math.log10(low), math.log10(high)).map(lambda e: 10.0**e)


@settings(max_examples=int(os.environ.get("RFOB_HYPOTHESIS_EXAMPLES", "400")), deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(
    env=st.sampled_from(list(Env)),
    mass=_log_uniform("mass"), thrust=_log_uniform("thrust"), gv=_log_uniform("gv"),
    d_env=_log_uniform("d_env"), k_env=_log_uniform("k_env"), alpha=_log_uniform("alpha"),
)
def test_whole_tested_range_never_warns_or_crashes(env, mass, thrust, gv, d_env, k_env, alpha):
    # Every input inside LIMITS gives a design or an infeasibility answer,
    # without an exception or a floating-point warning on the way.
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        d = design(make_inputs(env, mass=mass, thrust=thrust, gv=gv, d_env=d_env, k_env=k_env, alpha=alpha))
    if d.feasible:
        assert d.stable and all(c.ok for c in d.constraints)
        assert 0 < d.loop.alpha_g_rad_s <= gv / 2 * (1 + 1e-9)
    else:
        # too stiff for the velocity filter, or gains outside the range every command accepts (the paper's
        # rules at the ends of the range: the fast objective keeps to that range)
        assert "too stiff" in d.reason or "the range rfob's numerics are tested on" in d.reason, d.reason


def test_out_of_tested_range_names_the_range():
    with pytest.raises(ParameterError, match=r"d_env: must be in \[1e-06, 1e\+06\] N s/m"):
        make_inputs(d_env=1e300)


def test_damping_design_warns_when_the_velocity_filter_lowers_damping():
    # At alpha g = g_v/2 the filter turns the xi = 0.707 pair into about xi = 0.49.
    d = design(make_inputs("damping"))
    assert any("least-damped pole pair has xi = 0.491" in w for w in d.warnings)
    # and the warning is a real finding: the full loop's pair, independently
    pair = [z for z in d.poles_with_velocity_filter if z.imag > 0]
    assert min(-z.real / abs(z) for z in pair) < 0.8 * d.xi


# issue 9: narrow admissible xi windows (D/M large against g_v/2) were missed by the 481-point grid
NARROW = [  # (mass, g_v, D, K, eta): admissible xi windows 1-2 % wide, found by a 200,001-point scan
    (0.025, 100.0, 100.0, 1e5, 0.1),
    (0.025, 100.0, 100.0, 1e6, 0.1),
    (0.025, 100.0, 100.0, 1e6, 1.0),
    (0.025, 100.0, 100.0, 1e6, 5.0),
    (0.35, 100.0, 1000.0, 1e6, 0.1),
]


@pytest.mark.parametrize("mass, gv, d, k, eta", NARROW)
def test_narrow_admissible_xi_window_is_found(mass, gv, d, k, eta):
    import numpy as np

    from rfob_cli.synthesis.rules import _SdEnv, rule_a_k

    e = _SdEnv(mass, gv, d, k)
    dense = np.geomspace(1e-6, 1.0, 200_001)
    ok = np.isfinite(rule_a_k(e, dense, eta))
    assert ok.any()
    best = dense[ok].max()  # the dense scan's largest admissible xi (an independent, brute-force search)
    r = design(env="stiff-damping", mass=mass, gv=gv, d_env=d, k_env=k, eta=eta, objective="paper")
    assert r.feasible
    # the design's xi is the largest admissible, rounded down to 3 significant figures (the scan's step
    # is 7e-5 relative: the true largest lies in [best, best (1 + 7e-5)])
    from rfob_cli.synthesis.rules import _round_down_3sf

    assert _round_down_3sf(best) <= r.xi <= best * (1 + 1e-4)
    assert np.isfinite(rule_a_k(e, np.array([r.xi]), eta)[0])


def test_rule_a_boundaries_solve_their_equations():
    # each boundary is where alpha g of the root of (A3) reaches g_v/2 or 0, k = 1, or two roots merge
    import numpy as np

    from rfob_cli.numerics.cubic import real_roots
    from rfob_cli.synthesis.rules import _SdEnv, rule_a_boundaries, sd_alpha_g

    e = _SdEnv(0.025, 100.0, 100.0, 1e5)
    eta = 0.1
    b = rule_a_boundaries(e, eta)
    upper, lower = b[1], b[2]
    for xi, target in ((upper, e.gv / 2.0), (lower, 0.0)):
        u = np.asarray(real_roots(0.0, -(1.0 + 2.0 * eta * xi**2), eta * xi * e.delta)).ravel()
        ks = 1.0 / u[np.isfinite(u) & (u > 0)]
        ag = sd_alpha_g(eta, xi, ks, e.w0, e.d_over_m)
        assert np.min(np.abs(ag - target)) <= 1e-9 * max(1.0, e.d_over_m)
    assert b[0] == e.delta / 2.0


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(env=st.sampled_from(list(Env)), **wide)
def test_every_objective_design_is_correct_or_explained(env, mass, gv, k_env, d_env, alpha):
    """The default objective (fast) over the same wide ranges: a feasible design's poles equal the
    full block diagram's (assert_design_independently_correct), and its floor is met or said."""
    d = design(_make_inputs(env, mass=mass, gv=gv, k_env=k_env, d_env=d_env, alpha=alpha))
    if d.feasible:
        assert_design_independently_correct(d)
        zeta = d.least_damping_with_velocity_filter
        assert zeta >= 0.4 - 1e-6 or any("damping floor" in w for w in d.warnings)
    else:
        assert d.reason

import os

import numpy as np
import pytest
from numpy.testing import assert_allclose

from rfob_cli.analysis.check import check_bounds, make_check_inputs
from rfob_cli.synthesis.rules import Env, design, make_inputs
from rfob_cli.loop.validation import ParameterError
from helpers import eq8_of, match_poles


def _by_id(result):
    return {c.id: c for c in result.constraints}


def test_fig11b_violates_5_as_the_paper_says():
    # M = 3.02 kg, g_v = 1000, alpha = beta = 2, g = 500, C_f = 1.25: alpha g = 1000 > 500.
    r = check_bounds(make_check_inputs(mass=3.02, alpha=2, g_dob=500, c_f=1.25))
    c = _by_id(r)
    assert not c["5"].ok and c["5"].value == 1000.0 and c["5"].upper == 500.0
    assert c["alpha<=beta"].ok
    assert not r.feasible


def test_fig11c_violates_alpha_le_beta():
    r = check_bounds(make_check_inputs(mass=3.02, alpha=4, beta=2, g_dob=500, c_f=0.625))
    c = _by_id(r)
    assert not c["alpha<=beta"].ok and c["alpha<=beta"].value == 4 and c["alpha<=beta"].upper == 2
    assert r.xi is None  # the loop is eq. (8), not (28)


@pytest.mark.parametrize("env", list(Env))
def test_check_bounds_on_a_design_passes(env):
    d = design(make_inputs(env))
    r = check_bounds(d.loop)
    assert r.feasible, [(c.id, c.ok) for c in r.constraints]
    # the loop as given has the designed poles plus the hidden -g mode
    match_poles(r.poles, list(d.poles) + [-d.loop.g_dob_rad_s], rtol=1e-6, atol=1e-6)
    if env is not Env.DAMPING:
        assert_allclose([r.xi, r.wn, r.p, r.k, r.eta], [d.xi, d.wn, d.p, d.k, d.eta], rtol=1e-6)


def test_band_value_recomputed_from_definition():
    # (35) middle term = 2 xi w_n + p from the poles = alpha g + D/M (Vieta on eq. (28)).
    r = check_bounds(make_check_inputs(alpha_g=342.90, c_f=2.2901))
    c = _by_id(r)["35"]
    assert_allclose(c.value, 342.90 + 2 / 0.025, rtol=1e-9)
    assert_allclose(c.value, 2 * r.xi * r.wn + r.p, rtol=1e-9)
    assert c.lower == 80.0 and c.upper == 580.0 and c.ok


def test_stability_verdict_matches_eq8_roots():
    # alpha > beta destabilises (Sec. III, Fig. 7b), independently via roots of eq. (8)
    for beta in (4.0, 2.0, 1.0):
        inp = make_check_inputs(mass=3.02, alpha=2, beta=beta, g_dob=100, g_rfob=1000, c_f=1.25, k_env=6500)
        r = check_bounds(inp)
        m_n = 2 * 3.02
        roots = np.roots(eq8_of(mass=3.02, thrust=0.5, nominal_mass=m_n, nominal_thrust=0.5,
                                        identified_mass=m_n / beta, identified_thrust=0.5, g_dob=100,
                                        g_rfob=1000, c_f=1.25, d_env=2.0, k_env=6500.0))
        assert r.stable == bool(np.all(roots.real < 0))
        assert _by_id(r)["stability"].ok == r.stable


def test_alpha_from_alpha_g_and_g_dob():
    r = check_bounds(make_check_inputs(alpha_g=400, g_dob=200, c_f=1))
    assert r.loop.alpha == 2 and r.loop.g_rfob_rad_s == 200 and r.loop.beta == 2


@pytest.mark.parametrize(
    "kwargs, pattern",
    [
        (dict(alpha_g=400), r"c_f: is required"),
        (dict(c_f=1.0), r"alpha_g: is required: give --alpha-g, or --alpha with --g-dob"),
        (dict(c_f=1.0, alpha_g=400, alpha=1, g_dob=300), r"alpha_g: 400 contradicts"),
        (dict(c_f=-1.0, alpha_g=400), r"c_f: must be a finite number > 0"),
        (dict(c_f=1.0, alpha_g=400, beta=float("nan")), r"beta: must be a finite number"),
        (dict(c_f=1.0, alpha_g=400, g_rfob=0), r"g_rfob: must be a finite number > 0"),
    ],
)
def test_bad_inputs(kwargs, pattern):
    with pytest.raises(ParameterError, match=pattern):
        make_check_inputs(**kwargs)


def _log_uniform(name):
    import math

    from hypothesis import strategies as st

    from rfob_cli.loop.validation import LIMITS

    low, high, _ = LIMITS[name]
    return st.floats(math.log10(low), math.log10(high)).map(lambda e: 10.0**e)


from hypothesis import HealthCheck, given, settings, strategies as st  # noqa: E402


@settings(max_examples=int(os.environ.get("RFOB_HYPOTHESIS_EXAMPLES", "300")), deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(
    env=st.sampled_from(list(Env)), mass=_log_uniform("mass"), gv=_log_uniform("gv"),
    d_env=_log_uniform("d_env"), k_env=_log_uniform("k_env"), alpha=_log_uniform("alpha"),
    beta=_log_uniform("beta"), g_dob=_log_uniform("g_dob"), g_rfob=_log_uniform("g_rfob"),
    c_f=_log_uniform("c_f"),
)
def test_whole_tested_range_never_warns_or_crashes(env, mass, gv, d_env, k_env, alpha, beta, g_dob, g_rfob, c_f):
    # The loop as given: sometimes unstable, sometimes marginal; never a crash.
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = check_bounds(make_check_inputs(env, mass=mass, gv=gv, d_env=d_env, k_env=k_env, alpha=alpha,
                                           beta=beta, g_dob=g_dob, g_rfob=g_rfob, c_f=c_f))
    # every check is required by default: the paper's and the implementation's (velocity filter, sampled)
    assert r.feasible == all(c.ok for c in (*r.constraints, *r.implementation_checks))
    assert check_bounds(r.loop, require=("5", "band", "alpha<=beta", "stability")).feasible == all(
        c.ok for c in r.constraints)
    assert _by_id(r)["alpha<=beta"].ok == (alpha <= beta * (1 + 1e-9))  # inclusive bound, BOUND_RTOL
    assert _by_id(r)["5"].ok == (alpha * g_dob <= gv / 2 * (1 + 1e-9))


def test_marginal_pole_pair_does_not_crash():
    # xi = 0 exactly (regression: eta = p / (xi w_n) divided by zero)
    r = check_bounds(make_check_inputs("stiff", mass=1, gv=1, k_env=1, alpha_g=1e-5, c_f=1))
    # s^3 + 1e-5 s^2 + s + 1e-5 = (s + 1e-5)(s^2 + 1): a pair exactly on the axis
    assert abs(r.xi) < 1e-9 and r.eta != r.eta  # NaN, null in JSON
    assert not r.stable and not _by_id(r)["stability"].ok and not r.feasible


def test_band_35_is_not_met_by_rounding_when_d_over_m_is_large():
    # D/M = 1e10 >> g_v/2 = 0.5: alpha g = 5 violates (35) (and (5)), whatever the rounding of D/M.
    r = check_bounds(make_check_inputs(mass=1e-4, d_env=1e6, gv=1, alpha_g=5, c_f=1))
    assert not _by_id(r)["35"].ok and not _by_id(r)["5"].ok
    r = check_bounds(make_check_inputs("damping", mass=1e-4, d_env=1e6, gv=1, alpha_g=5, c_f=1))
    assert not _by_id(r)["16"].ok

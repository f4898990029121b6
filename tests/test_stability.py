from dataclasses import replace
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from numpy.testing import assert_allclose

from rfob_cli.analysis.stability import LoopInputs
from rfob_cli.loop.blockdiagram import force_loop
from rfob_cli.synthesis.rules import design, make_inputs
from rfob_cli.analysis.stability import (
    LOCUS_PARAMETERS, analyze_stability, characteristic_polynomial, critical_gain,
    loop_polynomials, make_loop_inputs, parameter_locus, root_locus,
)
from rfob_cli.loop.validation import ParameterError
from helpers import eq8_of, match_poles


def _ss(inp, c_f):
    """The block-diagram model (independent of the polynomials)."""
    return force_loop(replace(inp, c_f=c_f).to_loop(), ideal_velocity=inp.ideal_velocity)


def _max_re(inp, c_f):
    return float(_ss(inp, c_f).poles().real.max())


def _critical_by_eigenvalues(inp, lo=1e-4, hi=1e6, n=600):
    """First C_f where force_loop's eigenvalues leave the LHP: scan, then bisect."""
    grid = np.geomspace(lo, hi, n)
    m = [_max_re(inp, c) for c in grid]
    if m[0] >= 0.0:
        return 0.0
    bad = [i for i, x in enumerate(m) if x >= 0.0]
    if not bad:
        return None
    a, b = grid[bad[0] - 1], grid[bad[0]]
    for _ in range(80):
        mid = math.sqrt(a * b)
        if _max_re(inp, mid) < 0.0:
            a = mid
        else:
            b = mid
    return math.sqrt(a * b)


CASES = [
    dict(g_dob=499.11),  # the default design's g, with g_v
    dict(g_dob=499.11, ideal_velocity=True),
    dict(g_dob=100, g_rfob=1000, beta=0.5, ideal_velocity=True),  # Fig. 7b
    dict(g_dob=100, g_rfob=1000, beta=1.0, ideal_velocity=True),
    dict(g_dob=100, g_rfob=1000, beta=0.5),
    dict(env="stiff", g_dob=300, ideal_velocity=True),
    dict(env="stiff", g_dob=300, g_rfob=900),
    dict(mass=3.02, alpha=4, beta=2, g_dob=500, ideal_velocity=True),  # Fig. 11c
    dict(alpha=2, g_dob=500, g_rfob=1000, k_env=1e5, d_env=20),
]


# ---------------------------------------------------------------- polynomials vs block diagram


@pytest.mark.parametrize("kw", CASES + [dict(env="damping", g_dob=300), dict(env="damping", g_dob=300, ideal_velocity=True)])
def test_characteristic_polynomial_roots_are_the_block_diagram_eigenvalues(kw):
    inp = make_loop_inputs(**kw)
    for c_f in (0.3, 2.0, 40.0):
        roots = np.roots(characteristic_polynomial(inp, c_f))
        # rtol 1e-7: with g_DOB = g_RFOB the hidden modes at -g are a double
        # root, which both root finders place only to ~sqrt(eps) relative.
        match_poles(roots, _ss(inp, c_f).poles(), rtol=1e-7, atol=1e-8)


log_u = lambda lo, hi: st.floats(lo, hi).map(lambda e: 10.0 ** e)  # noqa: E731


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(alpha=log_u(-0.5, 0.7), beta=log_u(-0.5, 0.7), g_dob=log_u(1.3, 3.3), ratio=log_u(-0.5, 1.3),
       k_env=log_u(1, 6), d_env=log_u(-1, 1.5), c_f=log_u(-1, 2), ideal=st.booleans())
def test_polynomial_matches_block_diagram_property(alpha, beta, g_dob, ratio, k_env, d_env, c_f, ideal):
    inp = make_loop_inputs(alpha=alpha, beta=beta, g_dob=g_dob, g_rfob=g_dob * ratio, k_env=k_env,
                           d_env=d_env, ideal_velocity=ideal)
    roots = np.roots(characteristic_polynomial(inp, c_f))
    eig = _ss(inp, c_f).poles()
    scale = max(np.max(np.abs(eig)), 1.0)
    match_poles(roots, eig, rtol=1e-6, atol=1e-9 * scale)


def test_ideal_velocity_polynomial_is_eq8():
    inp = make_loop_inputs(alpha=1.5, beta=0.7, g_dob=120, g_rfob=800, ideal_velocity=True)
    p = characteristic_polynomial(inp, 3.0)
    q = eq8_of(mass=inp.mass, thrust=inp.thrust, nominal_mass=inp.nominal_mass, nominal_thrust=inp.thrust,
                       identified_mass=inp.identified_mass, identified_thrust=inp.thrust, g_dob=inp.g_dob,
                       g_rfob=inp.g_rfob, c_f=3.0, d_env=inp.d_env, k_env=inp.k_env)
    assert_allclose(p, q, rtol=1e-12)


# ---------------------------------------------------------------- critical gain


@pytest.mark.parametrize("kw", CASES)
def test_critical_gain_against_eigenvalues_of_the_full_loop(kw):
    inp = make_loop_inputs(**kw)
    cg = critical_gain(inp)
    ref = _critical_by_eigenvalues(inp)
    if ref is None:
        assert cg.critical_c_f is None
        return
    assert cg.critical_c_f is not None
    assert_allclose(cg.critical_c_f, ref, rtol=1e-7)
    # a pole pair on the imaginary axis at the critical gain ...
    poles = _ss(inp, cg.critical_c_f).poles()
    j = int(np.argmax(poles.real))
    assert abs(poles[j].real) <= 1e-7 * abs(poles[j])
    assert_allclose(abs(poles[j].imag), cg.crossing_frequency, rtol=1e-7)
    on_axis = poles[np.abs(poles.real) <= 1e-7 * np.abs(poles)]
    assert on_axis.size == 2 and abs(on_axis.sum()) <= 1e-6 * abs(on_axis[0])
    # ... stable just below it, unstable just above
    assert _max_re(inp, cg.critical_c_f * (1 - 1e-6)) < 0.0 < _max_re(inp, cg.critical_c_f * (1 + 1e-6))


def test_critical_gain_closed_form_eq28():
    # alpha = beta, g_DOB = g_RFOB, ideal velocity: Routh on eq. (28),
    # (ag + D/M)(K/M + C ag D) > C ag K  <=>  C < (ag + D/M) K/M / (ag (K - D (ag + D/M))).
    m, d, k = 0.025, 2.0, 6500.0
    for alpha, g in [(1.0, 499.11), (2.0, 200.0), (0.5, 900.0)]:
        inp = make_loop_inputs(alpha=alpha, g_dob=g, ideal_velocity=True)
        ag = alpha * g
        expected = (ag + d / m) * k / m / (ag * (k - d * (ag + d / m)))
        assert_allclose(critical_gain(inp).critical_c_f, expected, rtol=1e-10)
    # K <= D (ag + D/M): stable for every C_f
    inp = make_loop_inputs(alpha=1.0, g_dob=499.11, k_env=1000.0, ideal_velocity=True)
    assert critical_gain(inp).critical_c_f is None
    assert critical_gain(inp).stable_intervals == ((0.0, math.inf),)


def test_stiff_critical_gain_is_one_over_mass():
    # D = 0: s^3 + ag s^2 + K/M s + C ag K/M... Routh: C_f < 1/M.
    inp = make_loop_inputs("stiff", g_dob=300, ideal_velocity=True)
    assert_allclose(critical_gain(inp).critical_c_f, 1.0 / 0.025, rtol=1e-10)


def test_gain_margin_and_design_poles():
    d = design(make_inputs())
    rep = analyze_stability(LoopInputs.of(d.loop))
    assert_allclose(rep.gain_margin, rep.critical_c_f / d.loop.c_f_per_kg, rtol=1e-14)
    assert_allclose(rep.gain_margin_db, 20 * math.log10(rep.gain_margin), rtol=1e-14)
    assert rep.stable and rep.gain_margin > 1.0
    # with g_v the loop's poles are the design's poles_with_velocity_filter
    match_poles(rep.poles, d.poles_with_velocity_filter, rtol=1e-8, atol=1e-8)
    # ideal velocity: the design's eq. (28) poles plus the cancelled modes at -g
    ideal = analyze_stability(LoopInputs.of(d.loop, ideal_velocity=True))
    match_poles(ideal.poles, list(d.poles) + [-d.loop.g_dob_rad_s], rtol=1e-6, atol=1e-6)


def test_gain_margin_infinite_when_always_stable():
    rep = analyze_stability(make_loop_inputs(g_dob=100, g_rfob=1000, beta=2.0, c_f=5.0, ideal_velocity=True))
    assert rep.critical_c_f is None and rep.gain_margin == math.inf


def test_unstable_near_zero_gain_reports_zero():
    # Fig. 11(c) numbers are unstable at C_f = 0.625 but stable for small C_f
    rep = analyze_stability(make_loop_inputs(mass=3.02, alpha=4, beta=2, g_dob=500, c_f=0.625, ideal_velocity=True))
    assert 0.0 < rep.critical_c_f < 0.625 and rep.gain_margin < 1.0 and not rep.stable


# ---------------------------------------------------------------- zeros


def test_rhp_zero_exactly_when_alpha_gt_beta_ideal_velocity():
    m, d, k = 0.025, 2.0, 6500.0
    for alpha, beta in [(1.0, 0.5), (2.0, 1.0), (4.0, 2.0)]:
        rep = analyze_stability(make_loop_inputs(alpha=alpha, beta=beta, g_dob=100, g_rfob=1000, ideal_velocity=True))
        expected = np.roots([(beta - alpha) * m, beta * d, beta * k])
        expected = expected[expected.real > 0]
        assert len(rep.rhp_zeros) == 1
        assert_allclose(rep.rhp_zeros[0], expected[0], rtol=1e-10)
        assert rep.rhp_zero_causes == ("alpha > beta",)
        assert rep.relative_degree == 1
    for alpha, beta in [(1.0, 1.0), (1.0, 2.0)]:
        rep = analyze_stability(make_loop_inputs(alpha=alpha, beta=beta, g_dob=100, g_rfob=1000, ideal_velocity=True))
        assert rep.rhp_zeros == () and rep.rhp_zero_causes == ()
        assert rep.relative_degree == (2 if alpha == beta else 1)  # Sec. III


def test_velocity_filter_adds_rhp_zeros_at_table_I():
    # alpha = beta with g_v: the bracket beta M s^3 + beta D s^2 + beta (D g_v + K) s + beta K g_v
    # has RHP zeros since D (D g_v + K) < M K g_v.
    rep = analyze_stability(make_loop_inputs(g_dob=499.11))
    assert len(rep.rhp_zeros) == 2 and rep.rhp_zeros_ideal_velocity == ()
    assert rep.rhp_zero_causes == ("velocity filter",)
    m, d, k, gv = 0.025, 2.0, 6500.0, 1000.0
    expected = np.roots([m, d, d * gv + k, k * gv])
    match_poles(rep.rhp_zeros, expected[expected.real > 0], rtol=1e-9, atol=0)


def test_zeros_are_the_invariant_zeros_of_the_state_space():
    import scipy.linalg as scipy_linalg  # a runtime dependency; imported here only
    for kw in CASES[:5]:
        inp = make_loop_inputs(**kw)
        rep = analyze_stability(inp)
        ss = _ss(inp, 1.0)
        n = ss.A.shape[0]
        # Rosenbrock pencil [[A, B], [C, D]] - s [[I, 0], [0, 0]]
        big = np.block([[ss.A, ss.B], [ss.C, ss.D]])
        e = np.zeros_like(big)
        e[:n, :n] = np.eye(n)
        z = scipy_linalg.eigvals(big, e)
        z = z[np.isfinite(z)]
        # the transmission zeros of F_ref -> F_hat include L's zeros (pole/zero
        # cancellations aside); every zero of L must be one of them
        for zz in rep.open_loop_zeros:
            assert np.min(np.abs(z - zz)) <= 1e-6 * max(abs(zz), 1.0), (kw, zz, z)


# ---------------------------------------------------------------- loci


def test_root_locus_rows_are_poles_at_each_gain():
    inp = make_loop_inputs(g_dob=100, g_rfob=1000, beta=0.5, ideal_velocity=True)
    loc = root_locus(inp, [0.5, 5.0, 50.0])
    for c, row in zip(loc.values, loc.poles):
        match_poles(row, _ss(inp, c).poles(), rtol=1e-7, atol=1e-8)
    assert_allclose(loc.max_real_part, [_max_re(inp, c) for c in loc.values], rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("parameter", LOCUS_PARAMETERS)
def test_parameter_locus(parameter):
    inp = make_loop_inputs(g_dob=300, g_rfob=600, c_f=3.0)
    values = [0.8, 1.5] if parameter in ("alpha", "beta") else [50.0, 2000.0]
    loc = parameter_locus(inp, parameter, values)
    from dataclasses import replace

    for v, row, crit in zip(loc.values, loc.poles, loc.critical_c_f):
        point = replace(inp, **{parameter: v})
        match_poles(row, _ss(point, 3.0).poles(), rtol=1e-7, atol=1e-8)
        cg = critical_gain(point).critical_c_f
        assert (np.isnan(crit) and cg is None) or crit == cg


# ---------------------------------------------------------------- the paper's claims (Fig. 7)


def _crit(**kw):
    c = critical_gain(make_loop_inputs(**kw)).critical_c_f
    return math.inf if c is None else c


def _non_decreasing(values):
    v = np.asarray(values, float)
    with np.errstate(invalid="ignore"):
        return bool(np.all((v[1:] >= v[:-1] * (1 - 1e-9)) | np.isinf(v[1:])))


@pytest.mark.parametrize("k_env,d_env", [(6500, 2), (100, 0.2), (1e5, 20)])
@pytest.mark.parametrize("ideal", [True, False])
def test_claim_raising_alpha_raises_critical_loop_gain(k_env, d_env, ideal):
    alphas = np.geomspace(0.25, 8, 10)
    for g in (50.0, 200.0, 1000.0):
        for ratio in (1.0, 10.0):
            loop_gain = [a * _crit(alpha=a, g_dob=g, g_rfob=g * ratio, k_env=k_env, d_env=d_env,
                                   ideal_velocity=ideal) for a in alphas]
            assert _non_decreasing(loop_gain), (g, ratio, loop_gain)


@pytest.mark.parametrize("ideal", [True, False])
def test_claim_raising_beta_raises_critical_gain(ideal):
    for gd, gr in [(100.0, 1000.0), (100.0, 100.0), (500.0, 500.0)]:
        for alpha in (0.5, 1.0, 2.0):
            crit = [_crit(alpha=alpha, beta=alpha * r, g_dob=gd, g_rfob=gr, ideal_velocity=ideal)
                    for r in np.geomspace(0.25, 4, 10)]
            assert _non_decreasing(crit), (gd, gr, alpha, crit)
    # Fig. 7b numbers
    c = [_crit(beta=b, g_dob=100, g_rfob=1000, ideal_velocity=True) for b in (0.5, 1.0, 2.0)]
    assert_allclose(c[:2], [13.3206, 43.308], rtol=1e-4)
    assert c[2] == math.inf


@pytest.mark.parametrize("alpha,g_min", [(0.5, 600.0), (1.0, 450.0), (2.0, 320.0), (4.0, 260.0)])
def test_claim_raising_g_rfob_raises_critical_gain_where_it_holds(alpha, g_min):
    # Table I, ideal velocity, g_RFOB in [g_DOB, 20 g_DOB]: holds for g_DOB above the
    # threshold of the module docstring's table.
    for g in (g_min, 1000.0):
        crit = [_crit(alpha=alpha, g_dob=g, g_rfob=g * r, ideal_velocity=True) for r in np.geomspace(1, 20, 12)]
        assert _non_decreasing(crit), (g, crit)


def test_claim_raising_g_rfob_fails_for_small_g_dob():
    # The documented exception: g_DOB = 100, alpha = 1, ideal velocity.
    c = [_crit(g_dob=100, g_rfob=gr, ideal_velocity=True) for gr in (100.0, 447.0, 2000.0)]
    assert_allclose(c, [76.2215, 32.7747, 105.6], rtol=1e-3)
    assert c[1] < c[0] < c[2]


# ---------------------------------------------------------------- bad inputs


@pytest.mark.parametrize(
    "kw,match",
    [
        (dict(), r"g_dob: is required"),
        (dict(g_dob=-1.0), r"g_dob: must be a finite number > 0"),
        (dict(g_dob=100.0, mass=float("nan")), r"mass: must be a finite number"),
        (dict(g_dob=100.0, beta=0.0), r"beta: must be a finite number > 0"),
        (dict(g_dob=100.0, c_f=float("inf")), r"c_f: must be a finite number"),
        (dict(g_dob=100.0, env="soft"), r"env: must be one of"),
        (dict(g_dob=1e12), r"g_dob: must be in \["),
    ],
)
def test_bad_loop_inputs(kw, match):
    with pytest.raises(ParameterError, match=match):
        make_loop_inputs(**kw)


def test_bad_locus_inputs():
    inp = make_loop_inputs(g_dob=300.0, c_f=2.0)
    with pytest.raises(ParameterError, match=r"vary: must be one of"):
        parameter_locus(inp, "mass", [1.0])
    with pytest.raises(ParameterError, match=r"g_rfob: must be finite numbers > 0"):
        parameter_locus(inp, "g_rfob", [100.0, -1.0])
    with pytest.raises(ParameterError, match=r"c_f: is required"):
        parameter_locus(make_loop_inputs(g_dob=300.0), "alpha", [1.0])
    with pytest.raises(ParameterError, match=r"d_env is not a parameter of the stiff"):
        parameter_locus(make_loop_inputs("stiff", g_dob=300.0, c_f=1.0), "d_env", [1.0])
    with pytest.raises(ParameterError, match=r"c_f: must have 1\.\."):
        root_locus(inp, [])


def test_loop_polynomials_degree():
    assert loop_polynomials(make_loop_inputs(g_dob=100.0))[0].size - 1 == 5
    assert loop_polynomials(make_loop_inputs(g_dob=100.0, ideal_velocity=True))[0].size - 1 == 4
    assert loop_polynomials(make_loop_inputs("damping", g_dob=100.0))[0].size - 1 == 4  # s = 0 removed


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(alpha=log_u(-0.5, 0.7), beta=log_u(-0.5, 0.7), g_dob=log_u(1.5, 3.2), ratio=log_u(0, 1.3),
       k_env=log_u(2, 5.5), d_env=log_u(-1, 1.3), ideal=st.booleans())
def test_critical_gain_against_eigenvalues_property(alpha, beta, g_dob, ratio, k_env, d_env, ideal):
    inp = make_loop_inputs(alpha=alpha, beta=beta, g_dob=g_dob, g_rfob=g_dob * ratio, k_env=k_env,
                           d_env=d_env, ideal_velocity=ideal)
    cg = critical_gain(inp)
    ref = _critical_by_eigenvalues(inp, lo=1e-4, hi=1e5, n=300)
    if ref is None:
        assert cg.critical_c_f is None or cg.critical_c_f > 1e5 * 0.99
    else:
        assert cg.critical_c_f is not None
        assert_allclose(cg.critical_c_f, ref, rtol=1e-6)


def test_report_carries_the_loop_it_was_given_and_ideal_velocity_applies_to_inputs():
    # review finding: the report rebuilt the loop with defaults, and the
    # ideal_velocity flag was ignored for LoopInputs
    loop = replace(design(make_inputs()).loop, current_limit_a=5.0, sample_time_s=5e-5)
    assert analyze_stability(loop).loop == loop
    inp = make_loop_inputs(g_dob=500.0, c_f=3.0)
    assert analyze_stability(inp, ideal_velocity=True).critical_c_f == \
        pytest.approx(analyze_stability(replace(inp, ideal_velocity=True)).critical_c_f, rel=1e-12)
    assert analyze_stability(inp, ideal_velocity=True).model == "ideal velocity, eq. (8)"


@pytest.mark.parametrize("args", [
    ("--g-dob", "1e-6", "--c-f", "1"),  # issue 12's example: no critical gain, the locus centred on C_f
    # found by tests/test_range_contract.py: design --objective paper's own output, C_f = 1e-10
    ("--env", "stiff-damping", "--mass", "1", "--thrust", "1", "--gv", "1e5", "--g-dob", "5e4", "--c-f", "1e-10",
     "--k-env", "1", "--d-env", "1"),
    ("--g-dob", "342.9", "--c-f", "1e-12"), ("--g-dob", "342.9", "--c-f", "1e12"),  # the ends of --c-f's range
])
def test_the_locus_range_is_never_refused_as_the_users_c_f(args):
    """The root locus spans C_f / 1e3 .. C_f x 1e3 around the critical (or given) gain, clipped to the
    range --c-f accepts: an internal gain of the locus is not an error blamed on --c-f."""
    from helpers import cli
    from rfob_cli.analysis.stability import gain_range, make_loop_inputs
    from rfob_cli.loop.validation import LIMITS

    r = cli("stability", *args)
    assert r.exit_code in (0, 1), r.output
    assert "--c-f" not in r.stderr
    low, high, _ = LIMITS["c_f"]
    values = gain_range(make_loop_inputs(**{a[2:].replace("-", "_"): float(b) if a != "--env" else b
                                            for a, b in zip(args[::2], args[1::2])}))
    assert values.min() >= low and values.max() <= high

import csv
import functools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings, strategies as st
from numpy.testing import assert_allclose

import rfob_cli.synthesis.rules as dsg
from rfob_cli.synthesis import sweep as sw
from functools import partial

from rfob_cli.synthesis.rules import design, make_inputs as _make_inputs
from rfob_cli.synthesis.sweep import env_range, sweep as _sweep, write_csv

# This file tests the paper's rules vectorised (objective paper) against the scalar design; the sweep
# with an objective (the default) is tested in test_objective.py.
sweep = partial(_sweep, objective="paper")
make_inputs = partial(_make_inputs, objective="paper")
from rfob_cli.loop.validation import LIMITS, ParameterError
from helpers import covering_designs, match_poles

RTOL = 1e-9
FIELDS = ("alpha_g", "g_dob", "c_f", "xi", "wn", "k", "p", "eta", "gamma")


def _assert_point_equals_design(r, i, env, variable, value, fixed):
    kw = {**fixed, variable: float(value)}
    try:
        d = design(make_inputs(env, **kw))
    except ParameterError:
        assert r.status[i] == sw.INADMISSIBLE_PARAMETER, (value, r.status[i])
        return
    if d.loop is None:
        assert r.status[i] == sw.NO_DESIGN, value
        assert np.isnan(r.alpha_g[i])
        return
    for name in FIELDS:
        expected = getattr(d.loop, {'alpha_g': 'alpha_g_rad_s', 'g_dob': 'g_dob_rad_s', 'c_f': 'c_f_per_kg'}[name]) \
            if name in ('alpha_g', 'g_dob', 'c_f') else getattr(d, name)
        got = r.__getattribute__(name)[i]
        if expected is None:
            assert np.isnan(got), (name, value)
        else:
            assert_allclose(got, expected, rtol=RTOL, err_msg=f"{name} at {variable} = {value!r} {fixed}")
    assert bool(r.feasible[i]) == d.feasible, value
    assert bool(r.stable[i]) == d.stable, value
    # Poles: compared through the polynomial they are the roots of (well
    # conditioned), since numpy.roots in design() places the double root at
    # xi = 1 only to ~1e-8.
    got = r.poles[i][np.isfinite(r.poles[i])]
    assert got.size == len(d.poles)
    c_got, c_exp = np.poly(got).real, np.poly(np.array(d.poles)).real
    assert_allclose(c_got, c_exp, rtol=1e-9, atol=1e-12 * np.max(np.abs(c_exp)))
    # and as values, up to numpy.roots' error at multiple roots (xi = 1 and
    # p = w_n give a triple root: eps**(1/3) ~ 6e-6 relative)
    match_poles(got, d.poles, rtol=5e-5, atol=0)
    assert r.rule[i] == sw._rule_of(d)


def _sample(variable, n, rng, lo_exp=-1.0, hi_exp=7.0):
    """Log-uniform values inside LIMITS[variable] (the range inputs are validated to)."""
    low, high, _ = LIMITS[variable]
    lo, hi = max(lo_exp, math.log10(low)), min(hi_exp, math.log10(high))
    return 10.0 ** rng.uniform(lo, hi, n)


# (env, variable, fixed inputs, exponent range of the swept values)
CASES = [
    ("damping", "d_env", {}),
    ("damping", "d_env", {"xi": 0.8, "gamma": 0.5}),
    ("damping", "d_env", {"gamma": 0.01}),  # inadmissible at large D: status 3
    ("stiff", "k_env", {}),
    ("stiff", "k_env", {"eta": 0.5}),
    ("stiff", "k_env", {"xi": 0.9}),
    ("stiff", "k_env", {"xi": 0.3, "eta": 0.2}),
    ("stiff-damping", "k_env", {}),
    ("stiff-damping", "d_env", {}),
    ("stiff-damping", "k_env", {"eta": 0.3}, (1.5, 7.0)),
    ("stiff-damping", "d_env", {"eta": 1.0}, (-6.0, 1.2)),
    ("stiff-damping", "k_env", {"xi": 0.5}),
    ("stiff-damping", "k_env", {"xi": 0.5, "eta": 0.2}, (0.5, 4.0)),
]


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c[0]}-{c[1]}-{c[2]}")
def test_vectorised_equals_scalar_design_on_random_samples(case):
    env, variable, fixed = case[:3]
    rng = np.random.default_rng(sum(map(ord, repr(case))))
    values = _sample(variable, 40, rng, *(case[3] if len(case) > 3 else (-1.0, 7.0)))
    r = sweep(env, values, variable=variable, **fixed)
    for i, v in enumerate(values):
        _assert_point_equals_design(r, i, env, variable, v, fixed)


log_u = lambda lo, hi: st.floats(lo, hi).map(lambda e: 10.0 ** e)  # noqa: E731


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mass=log_u(-3, 1), gv=log_u(2, 4), other=log_u(-1, 3), env=st.sampled_from(["stiff", "stiff-damping", "damping"]),
       seed=st.integers(0, 2**31))
def test_vectorised_equals_scalar_design_property(mass, gv, other, env, seed):
    variable = "d_env" if env == "damping" else "k_env"
    fixed = {"mass": mass, "gv": gv, "d_env": other if variable == "k_env" else 2.0}
    values = _sample(variable, 6, np.random.default_rng(seed), 0.0, 7.0)
    r = sweep(env, values, variable=variable, **fixed)
    for i, v in enumerate(values):
        _assert_point_equals_design(r, i, env, variable, v, fixed)


def test_inadmissible_given_parameter_is_reported_per_point():
    # eta = 1 admits no xi at D_env >= ~30 N s/m: design() raises, the sweep says status 3
    values = np.array([1.0, 50.0, 300.0])
    r = sweep("stiff-damping", values, variable="d_env", eta=1.0)
    assert list(r.status) == [sw.FEASIBLE, sw.INADMISSIBLE_PARAMETER, sw.INADMISSIBLE_PARAMETER]
    for i, v in enumerate(values):
        _assert_point_equals_design(r, i, "stiff-damping", "d_env", v, {"eta": 1.0})


def test_fallback_points_are_the_scalar_design():
    # K = 1000, D = 2 (M = 0.025, g_v = 1000): the Rule B cubic at xi = 1 is
    # (u - 5)(u - 0.4)^2, a double root the fast path does not settle.
    values = np.array([900.0, 1000.0, 1100.0])
    r = sweep("stiff-damping", values)
    assert list(r.fallback) == [1]
    for i, v in enumerate(values):
        _assert_point_equals_design(r, i, "stiff-damping", "k_env", v, {})


def test_fallback_is_rare_on_the_default_ranges():
    for env, variable in [("stiff-damping", "k_env"), ("stiff-damping", "d_env"), ("stiff", "k_env"), ("damping", "d_env")]:
        r = sweep(env, env_range(10.0, 1e6, 20_000), variable=variable)
        assert r.n_fallback <= 5, (env, variable, r.n_fallback)
        assert r.feasible.all()


def test_damping_sweep_puts_alpha_g_on_the_bound_5():
    # Fig. 8: alpha = 1, gamma = 1 -> alpha g = g_v/2 for every D_env
    r = sweep("damping", env_range(1e-2, 1e6, 200), variable="d_env", alpha=1.0)
    assert_allclose(r.alpha_g, 500.0, rtol=1e-12)
    assert_allclose(r.g_dob, 500.0, rtol=1e-12)
    assert r.feasible.all()


def test_stiff_damping_rule_a_closed_form_boundary():
    # On the upper boundary of (35) under (A3): c = vartheta/(2+eta), k = c/xi,
    # xi^2 = c^2 (1 - eta delta c)/(1 - 2 eta c^2).
    eta = 0.1
    for k_env, d_env in [(6500.0, 2.0), (20000.0, 5.0), (3000.0, 0.5)]:
        e = dsg._SdEnv(0.025, 1000.0, d_env, k_env)
        c = e.theta / (2 + eta)
        xi = math.sqrt(c * c * (1 - eta * e.delta * c) / (1 - 2 * eta * c * c))
        k = c / xi
        psi = e.delta / (2 * xi)
        assert abs(2 * eta * xi**2 * psi * k**3 - (1 + 2 * eta * xi**2) * k**2 + 1) <= 1e-12  # (A3)
        assert_allclose((2 + eta) * xi * k * e.w0, e.gv / 2 + e.d_over_m, rtol=1e-13)  # (35) upper
        # and design()'s largest admissible xi is this edge, rounded down to 3 s.f.
        d = design(make_inputs("stiff-damping", k_env=k_env, d_env=d_env))
        assert d.xi == dsg._round_down_3sf(xi)


@settings(max_examples=200, deadline=None)
@given(k_env=log_u(-1, 7), d_env=log_u(-3, 3), eta=log_u(-2, 0.5))
# delta = D/sqrt(K M) = 2 exactly: at xi = 1, k = 1 is a root of (A3) where (36) is 0/0 (found by
# hypothesis; the closed form said xi = 1, which is the set's limit, not a point of it)
@example(k_env=1e7, d_env=1e3, eta=0.01)
def test_largest_admissible_xi_closed_form_equals_the_search(k_env, d_env, eta):
    e_vec = sw._Env(0.025, 1000.0, np.array([d_env]), np.array([k_env]))
    xi, none, unsure = sw._largest_xi_rule_a(e_vec, eta)
    if unsure[0]:
        return
    e = dsg._SdEnv(0.025, 1000.0, d_env, k_env)
    ref = dsg._largest_admissible_xi(lambda x: np.isfinite(dsg.rule_a_k(e, x, eta)))
    if none[0]:
        assert ref is None
    else:
        assert ref is not None and xi[0] == ref


def test_largest_admissible_xi_unsure_is_rare():
    rng = np.random.default_rng(5)
    n = 20_000
    k = 10 ** rng.uniform(-1, 7, n)
    d = 10 ** rng.uniform(-3, 3, n)
    _, _, unsure = sw._largest_xi_rule_a(sw._Env(0.025, 1000.0, d, k), 0.1)
    assert unsure.mean() < 0.01


def test_round_down_3sf_vectorised_equals_scalar():
    rng = np.random.default_rng(3)
    x = np.concatenate([10 ** rng.uniform(-6, 0, 20_000), [0.477, 0.1, 0.999999, 1e-6, 0.0999999999999, 0.4775]])
    got = sw._round_down_3sf(x)
    expected = np.array([dsg._round_down_3sf(float(v)) for v in x])
    assert np.array_equal(got, expected)


def test_velocity_filter_poles_equal_design():
    values = np.array([100.0, 6500.0, 1e5])
    r = sweep("stiff-damping", values, velocity_filter=True)
    for i, v in enumerate(values):
        d = design(make_inputs("stiff-damping", k_env=float(v)))
        got = r.poles_with_velocity_filter[i]
        match_poles(got[np.isfinite(got)], d.poles_with_velocity_filter, rtol=1e-9, atol=1e-9)
        assert bool(r.stable_with_velocity_filter[i]) == d.stable_with_velocity_filter


def test_write_csv(tmp_path):
    r = sweep("stiff", env_range(100.0, 1e5, 5))
    path = tmp_path / "sweep.csv"
    write_csv(r, path)
    rows = list(csv.DictReader(path.open()))
    assert len(rows) == 5 and rows[0]["d_env_n_s_per_m"] == "nan"
    assert_allclose([float(x["alpha_g_rad_s"]) for x in rows], r.alpha_g, rtol=1e-15)
    assert [int(x["feasible"]) for x in rows] == [1] * 5
    assert [p.name for p in tmp_path.iterdir()] == ["sweep.csv"]  # no temporary left


def test_env_range():
    v = env_range(10.0, 1e6, 6)
    assert_allclose(v, [1e1, 1e2, 1e3, 1e4, 1e5, 1e6], rtol=1e-12)
    assert v[0] == 10.0 and v[-1] == 1e6
    assert env_range(5.0, 5.0, 1).tolist() == [5.0]


@pytest.mark.parametrize(
    "call,match",
    [
        (lambda: sweep("stiff", [1.0], variable="d_env"), r"variable: the stiff environment has no d_env"),
        (lambda: sweep("damping", [1.0], variable="k_env"), r"variable: the damping environment has no k_env"),
        (lambda: sweep("stiff", [1.0], variable="mass"), r"variable: must be one of k_env, d_env"),
        (lambda: sweep("stiff", [100.0, -1.0]), r"k_env: must be finite numbers > 0"),
        (lambda: sweep("stiff", [100.0, float("nan")]), r"k_env: must be finite numbers > 0"),
        (lambda: sweep("stiff", [1e20]), r"k_env: must be in \["),
        (lambda: sweep("stiff", []), r"k_env: must have 1\.\."),
        (lambda: sweep("stiff", [100.0], mass=0.0), r"mass: must be a finite number > 0"),
        (lambda: sweep("stiff", [100.0], xi=1.5), r"xi: must be in \(0, 1\]"),
        (lambda: sweep("rubber", [100.0]), r"env: must be one of"),
        (lambda: env_range(1e3, 10.0, 5), r"k_env_min: must be <= k_env_max"),
        (lambda: env_range(10.0, 1e3, 0), r"points: must be an integer"),
        (lambda: env_range(-1.0, 1e3, 5), r"k_env_min: must be finite numbers > 0"),
    ],
)
def test_bad_inputs(call, match):
    with pytest.raises(ParameterError, match=match):
        call()


def test_nonfinite_intermediate_sweep_without_designable_anchor_is_a_finding():
    # regression (fuzz: `rfob sweep --eta 1000` crashed in the batched cubic): anchors without a
    # design leave NaN in the interpolated (xi, k); those points are "no design", not an exception
    r = _sweep("stiff-damping", env_range(10.0, 1e6, 10), eta=1000.0)
    assert not r.feasible.all()
    assert (r.status[~r.feasible] >= sw.NO_DESIGN).all()
    assert np.isnan(r.alpha_g[~r.feasible]).all()


# ======================================================================
# the sweep with an objective gives design()'s design (issue 9: "sweep uses the same objective as design")

from rfob_cli.loop.model import TABLE_I  # noqa: E402

MOTOR = dict(mass=0.35, thrust=12.0, gv=2000.0)
# (env, variable, fixed inputs, swept range)
FIDELITY_GRID = [
    ("stiff-damping", "k_env", {}, (10.0, 1e6)),
    ("stiff-damping", "d_env", {}, (1e-3, 1e3)),
    ("stiff", "k_env", {}, (10.0, 1e6)),
    ("damping", "d_env", {}, (1e-3, 1e3)),
    ("stiff-damping", "k_env", dict(MOTOR, d_env=15.0), (10.0, 1e6)),
    ("stiff", "k_env", MOTOR, (10.0, 1e6)),
    ("damping", "d_env", MOTOR, (1e-2, 1e3)),
    # the floor reachable at one anchor (K = 3.29e5 N/m) and not at the next (4.82e5): in between
    # design()'s optimum sits on the floor at xi 0.33, the designs interpolated between the anchors' at
    # xi 0.42-0.48 settled up to 1.22 x slower (K = 4.64e5) until such intervals were refined
    ("stiff", "k_env", dict(mass=7.78, thrust=1.0, gv=508.57), (10.0, 1e6)),
]
FIDELITY_POINTS, FIDELITY_STRIDE = 301, 10
SETTLING_RATIO = 1.10
"""Issue 9: within 10 % of the best; here of design() at the same inputs."""


@pytest.fixture(scope="module")
def fidelity_log():
    worst: list = []
    yield worst
    if worst:
        ratio, where = max(worst)
        print(f"\nsweep vs design(): worst eq. (28) settling-time ratio {ratio:.4f} at {where}")


def _reference_figures(env, m, d, k, gv, ag, cf):
    """Eq. (28) 2 % settling time and least damping with g_v, by this test suite's own references."""
    from test_objective import least_damping as ref_damping, model, settling, vf_poles

    kk = 0.0 if env == "damping" else k
    dd = 0.0 if env == "stiff" else d
    poles, num = model(m, dd, kk, ag, cf)
    return float(settling(poles, num)[0]), float(ref_damping(vf_poles(m, dd, kk, gv, ag, cf))[0])


def _fidelity_id(c):
    return f"{c[0]}-{c[1]}-{c[2] or 'table1'}"


# every sweep of the grid verified at every point; the first two also verified on 60 points only
@pytest.mark.parametrize("case, verify", [
    *(pytest.param(c, None, id=f"{_fidelity_id(c)}-every-point-verified") for c in FIDELITY_GRID),
    # a point between two verified samples was only interpolated: 1.39 x design() at K = 31.6 N/m (301
    # points, 60 verified) until the narrow intervals had every point verified
    *(pytest.param(c, 60, id=f"{_fidelity_id(c)}-verified-on-60-points") for c in FIDELITY_GRID[:2])])
def test_objective_sweep_point_is_the_design_of_design(case, verify, fidelity_log, monkeypatch):
    """Each checked point of a fast-objective sweep against design() computed on its own there.

    Where design() meets the damping floor with g_v, the sweep's design meets it too and its eq. (28)
    2 % settling time is within SETTLING_RATIO of design()'s; where no admissible design meets the
    floor (both give the best-damped design), the sweep's is no less damped by more than 0.005.
    ``verify=60``: a sweep larger than its verification set (as 1e6 points against VERIFY_POINTS).
    """
    from test_objective import FLOOR

    env, variable, fixed, (lo, hi) = case
    if verify is not None:
        monkeypatch.setattr(sw, "VERIFY_POINTS", verify)
    v = env_range(lo, hi, FIDELITY_POINTS, parameter=variable)
    r = _sweep(env, v, variable=variable, **fixed)
    plant = {"mass": TABLE_I.mass_kg, "gv": TABLE_I.g_v_rad_s, "d_env": TABLE_I.d_env_n_s_per_m,
             "k_env": TABLE_I.k_env_n_per_m, **fixed}
    for i in range(0, v.size, FIDELITY_STRIDE):
        inputs = {**fixed, variable: float(v[i])}
        d = design(_make_inputs(env, **inputs))
        where = f"{env} {inputs}"
        if not d.feasible:
            continue
        assert r.feasible[i], where
        env_d = float(v[i]) if variable == "d_env" else plant["d_env"]
        env_k = float(v[i]) if variable == "k_env" else plant["k_env"]
        args = (env, plant["mass"], env_d, env_k, plant["gv"])
        ts_s, z_s = _reference_figures(*args, r.alpha_g[i], r.c_f[i])
        ts_d, z_d = _reference_figures(*args, d.loop.alpha_g_rad_s, d.loop.c_f_per_kg)
        if z_d >= FLOOR - 1e-6:
            assert z_s >= FLOOR - 1e-6, (where, z_s, z_d)
            fidelity_log.append((ts_s / ts_d, where))
            assert ts_s <= SETTLING_RATIO * ts_d, (where, ts_s, ts_d)
        else:
            assert z_s >= z_d - 0.005, (where, z_s, z_d)


def test_objective_sweep_between_anchors_where_the_admissible_set_grows(fidelity_log):
    """Regression (issue 9): between the anchors at D = 0.896 and 1.116 N s/m of a D sweep the set with
    the floor grows; design() finds xi = 0.390 at 0.909 (settling 0.0227 s), the anchors' figures
    cannot show it, and the interpolated design settled in 0.0252 s (1.11 x).  Now the
    designs of the segment between the anchors' reveal it and the interval is refined.  Dense points
    between those anchors of a sweep larger than its verified samples, against design() at each."""
    from test_objective import FLOOR

    v = env_range(1e-3, 1e3, 40_000, parameter="d_env")
    r = _sweep("stiff-damping", v, variable="d_env")
    m, k, gv = TABLE_I.mass_kg, TABLE_I.k_env_n_per_m, TABLE_I.g_v_rad_s
    worst = (0.0, None)
    for i in np.unique(np.round(np.linspace(*np.searchsorted(v, [0.9, 0.97]), 40)).astype(int)):
        d = design(_make_inputs("stiff-damping", d_env=float(v[i])))
        ts_d, z_d = _reference_figures("stiff-damping", m, float(v[i]), k, gv, d.loop.alpha_g_rad_s,
                                       d.loop.c_f_per_kg)
        if not (d.feasible and z_d >= FLOOR - 1e-6):
            continue
        assert r.feasible[i], v[i]
        ts_s, z_s = _reference_figures("stiff-damping", m, float(v[i]), k, gv, r.alpha_g[i], r.c_f[i])
        assert z_s >= FLOOR - 1e-6, (v[i], z_s)
        worst = max(worst, (ts_s / ts_d, float(v[i])))
    fidelity_log.append((worst[0], f"stiff-damping d_env = {worst[1]}"))
    assert worst[0] <= SETTLING_RATIO, worst  # measured 1.046 (1.110 before, at D = 0.909)


@pytest.mark.parametrize("case", [FIDELITY_GRID[1], FIDELITY_GRID[4]], ids=["table1-d_env", "motor-k_env"])
def test_objective_sweep_reports_every_jump_between_neighbours(case):
    """Continuity (issue 9): where the settling time of neighbouring points jumps by more than
    JUMP_RATIO, the sweep reports it, with its cause, and says when the admissible set changes."""
    from test_objective import FLOOR

    env, variable, fixed, (lo, hi) = case
    v = env_range(lo, hi, 120, parameter=variable)
    r = _sweep(env, v, variable=variable, **fixed)
    plant = {"mass": TABLE_I.mass_kg, "gv": TABLE_I.g_v_rad_s, "d_env": TABLE_I.d_env_n_s_per_m,
             "k_env": TABLE_I.k_env_n_per_m, **fixed}
    ts, zeta = np.full(v.size, np.nan), np.full(v.size, np.nan)
    for i in np.flatnonzero(r.feasible):
        env_d = float(v[i]) if variable == "d_env" else plant["d_env"]
        env_k = float(v[i]) if variable == "k_env" else plant["k_env"]
        ts[i], zeta[i] = _reference_figures(env, plant["mass"], env_d, env_k, plant["gv"], r.alpha_g[i], r.c_f[i])
    # the sweep's own figures are the reference's (every point of this sweep is verified)
    assert_allclose(r.settling_time_s[r.feasible], ts[r.feasible], rtol=2e-3)
    reported = {(j[f"{variable}_from"], j[f"{variable}_to"]): j for j in r.jumps}
    for i in range(v.size - 1):
        a, b = float(v[i]), float(v[i + 1])
        if r.feasible[i] != r.feasible[i + 1]:
            assert "admissible set" in reported[(a, b)]["cause"]
            continue
        if not r.feasible[i] or (zeta[i] < FLOOR - 1e-6 and zeta[i + 1] < FLOOR - 1e-6):
            continue  # best-damped designs: their damping is optimised, not the figure
        floor_changes = (zeta[i] >= FLOOR - 1e-6) != (zeta[i + 1] >= FLOOR - 1e-6)
        if floor_changes or not 1 / sw.JUMP_RATIO <= ts[i + 1] / ts[i] <= sw.JUMP_RATIO:
            assert (a, b) in reported, (a, b, ts[i], ts[i + 1], zeta[i], zeta[i + 1])
            if floor_changes:
                assert "admissible set with the floor changes" in reported[(a, b)]["cause"]
    assert r.jumps, "these sweeps jump (the figure is not continuous where the optimum changes branch)"


@pytest.mark.parametrize("case, budget", [
    (FIDELITY_GRID[1], None), (FIDELITY_GRID[0], None), (FIDELITY_GRID[3], None), (FIDELITY_GRID[4], None),
    (FIDELITY_GRID[1], 100), (FIDELITY_GRID[4], 104)], ids=lambda c: str(c) if not isinstance(c, tuple) else
    _fidelity_id(c))
def test_searches_in_batches_are_the_searches_one_by_one(case, budget, monkeypatch):
    """design()'s search at the first anchors runs in one batch, and the refinement's searches of a
    round in batches (SOLVE_IN_BATCHES): every column and every jump equals the sweep that solves
    every search one by one, the intervals in order, to the bit; also where the solutions' budget
    MAX_SOLVES stops a round part way (the first anchors take about 94 solutions; with 100 or 104
    the refinement's first round is cut: the batches ran, and the sweep differs from the one with
    the whole budget)."""
    from rfob_cli.synthesis import objective as ob

    env, variable, fixed, (lo, hi) = case
    v = env_range(lo, hi, 3000, parameter=variable)
    batches = []
    real = ob.optimise_batch

    def spy(*a, **kw):
        starts = a[2]
        batches.append((len(starts), sum(st is not None for st in starts)))  # searches, local ones
        return real(*a, **kw)

    monkeypatch.setattr(ob, "optimise_batch", spy)

    def run(batched, limit=budget):
        monkeypatch.setattr(sw, "SOLVE_IN_BATCHES", batched)
        if limit is not None:
            monkeypatch.setattr(sw, "MAX_SOLVES", limit)
        batches.clear()
        r = _sweep(env, v, variable=variable, **fixed)
        return r.columns(), r.jumps

    (c1, j1) = run(True)
    assert batches[0] == (sw.MAX_ANCHORS, 0), batches  # the anchors' global searches
    assert max(n for n, local in batches[1:] if local) > 1, batches  # the refinement ran, in batches
    (c0, j0) = run(False)
    assert max(n for n, _ in batches) == 1, batches  # the reference: one by one
    assert j1 == j0
    assert c1.keys() == c0.keys()
    for name in c1:
        np.testing.assert_array_equal(c1[name], c0[name], err_msg=name)
    if budget is not None:
        whole = run(True, 10 * sw.MAX_SOLVES)[0]
        assert any(not np.array_equal(whole[n], c1[n], equal_nan=True) for n in c1)


@pytest.mark.parametrize("objective", ["fast", "paper"])
def test_a_given_gamma_outside_the_set_is_not_admissible_in_the_sweep(objective):
    """A D sweep with gamma = 0.6 given: from D = 18.75 N s/m (where 0.6 reaches the bound (16)) no
    design is admissible, and every point there says the given gamma is not (the fast sweep said
    'unresolved' at 5,162 of 20,000 points, its anchors there designs outside the set); below it,
    every point is designed, as design() designs it (the fast sweep had no design from 18.12 N s/m:
    the interval whose one anchor had no design was not refined)."""
    v = env_range(1e-3, 1e3, 2000, parameter="d_env")
    r = _sweep("damping", v, variable="d_env", gamma=0.6, objective=objective)
    g_low = 2 * v / (TABLE_I.mass_kg * TABLE_I.g_v_rad_s + 2 * v)
    assert np.all(r.status[g_low >= 0.6] == sw.INADMISSIBLE_PARAMETER)
    assert np.all(r.feasible[g_low < 0.6])
    assert (g_low < 0.6).sum() > 1000 and (g_low >= 0.6).sum() > 500


@pytest.mark.parametrize("env, variable, fixed, span", [
    ("stiff-damping", "d_env", dict(xi=0.8), (1.0, 100.0)),
    ("stiff", "k_env", dict(xi=0.5), (1e3, 1e5)),
    ("stiff-damping", "k_env", dict(eta=1.0), (10.0, 200.0))], ids=["xi-D", "xi-K", "eta-K"])
def test_where_the_set_becomes_empty_the_sweep_follows_design_to_neighbouring_points(env, variable, fixed, span):
    """Regression: an interval whose one anchor had a design and the other none was not refined, so
    the sweep said 'no design' up to an anchor spacing before design() does (20,000 points: 557 with
    xi = 0.8 given over D = 7.90-11.59 N s/m, 215 with xi = 0.5 over K = 5523-6247 N/m, 170 with eta
    = 1 over K = 40.0-44.2 N/m).  Now the sweep's feasibility equals design()'s at each of the 12
    points either side of every change of the sweep's, and on a stride of the rest."""
    v = env_range(*span, 1500, parameter=variable)
    r = _sweep(env, v, variable=variable, **fixed)
    change = np.flatnonzero(np.diff(r.feasible.astype(int)))
    assert change.size, "the set becomes empty somewhere in this span"
    near = np.unique(np.clip(np.concatenate([change + o for o in range(-11, 13)]), 0, v.size - 1))
    for i in np.union1d(near, np.arange(0, v.size, 100)):
        try:  # design() refuses a given value that is not admissible, with the admissible range
            feasible = design(_make_inputs(env, **fixed, **{variable: float(v[i])})).feasible
        except ParameterError as err:
            assert str(err).startswith(tuple(fixed)), err
            feasible = False
        assert r.feasible[i] == feasible, (v[i], r.status[i], feasible)
        assert r.feasible[i] or r.status[i] == sw.INADMISSIBLE_PARAMETER, (v[i], r.status[i])


# the strips: a jump of the figure, moved by the sweep's margins, and solved point by point (issue 9)
STRIP = (19.5, 20.3, 201)
"""Table I, K swept: design()'s optimum keeps a peak of the tail just inside the 2 % band up to K of
about 19.94 N/m, the optimum of the sweep's margined objective only up to about 19.87 N/m (then 1.9 x
design()'s settling time; measured by a 20,000-point sweep over 10..1e6 N/m; with eq. (28)'s F_hat as
the figure the strip was 20.68-20.82 N/m, 1.72 x).  The sweep solves design()'s objective at the
points beyond the jump it finds first (sweep.strip), so its jump is design()'s."""


def _margined_optimum(inp):
    """The optimum of the sweep's anchors' objective (raised floor, narrowed band) at ``inp``."""
    from dataclasses import replace

    from rfob_cli.synthesis import objective as ob

    obj_m = replace(inp.objective, min_damping=inp.objective.min_damping + sw.SWEEP_FLOOR_MARGIN)
    om = ob.optimise(inp, obj_m, band_margin=sw.SWEEP_BAND_MARGIN, seeds=dsg.paper_seed(inp))
    return ob.candidates(inp, [om.xi], [om.second])


@functools.lru_cache(maxsize=1)
def _strip_figures():
    """Per checked point of a K sweep across :data:`STRIP`: the value, the eq. (28) settling times of
    the sweep's design, of design()'s and of the optimum of the sweep's own (margined) objective, and
    the sweep's design's least damping with g_v."""
    v = env_range(*STRIP)
    r = _sweep("stiff-damping", v, variable="k_env")
    args = lambda k: ("stiff-damping", TABLE_I.mass_kg, TABLE_I.d_env_n_s_per_m, k, TABLE_I.g_v_rad_s)  # noqa: E731
    rows = []
    for i in range(0, v.size, 5):
        d = design(_make_inputs("stiff-damping", k_env=float(v[i])))
        c = _margined_optimum(d.inputs)
        ts_s, z_s = _reference_figures(*args(float(v[i])), r.alpha_g[i], r.c_f[i])
        ts_d, _ = _reference_figures(*args(float(v[i])), d.loop.alpha_g_rad_s, d.loop.c_f_per_kg)
        ts_m, _ = _reference_figures(*args(float(v[i])), float(c.alpha_g[0]), float(c.c_f[0]))
        rows.append((float(v[i]), ts_s, ts_d, ts_m, z_s))
    return r, np.array(rows)


def test_objective_sweep_solves_design_s_objective_in_a_strip():
    """The sweep's anchors solve the fast objective against the band narrowed by SWEEP_BAND_MARGIN and
    with the floor raised by SWEEP_FLOOR_MARGIN, so that the designs interpolated between them stay
    in the true band and above the floor.  Where design()'s optimum sits within those margins of a
    jump of the figure (a peak of the tail crossing the band), the margined objective's figure jumps
    first (measured 19.876-19.936 N/m, up to 1.93 x design()): there the sweep solves design()'s
    objective point by point.  Pinned here: at every checked point outside that strip the sweep's
    design is its margined objective's optimum (within 1 %, above the raised floor); in the strip
    (4 checked points, the margined optimum 1.9 x slower) it is design()'s figure within 1 %, above
    the user's floor; the jump the sweep reports is design()'s (19.94-19.96 N/m)."""
    from test_objective import FLOOR

    r, rows = _strip_figures()
    k, ts_s, ts_d, ts_m, z_s = rows.T
    in_strip = ts_m > sw.JUMP_RATIO * ts_s
    assert_allclose(k[in_strip], [19.87599, 19.89598, 19.91599, 19.93602], rtol=1e-5)
    assert_allclose(ts_s[~in_strip], ts_m[~in_strip], rtol=0.01)
    assert np.all(z_s[~in_strip] >= FLOOR + sw.SWEEP_FLOOR_MARGIN - 1e-6), z_s
    assert_allclose(ts_s[in_strip], ts_d[in_strip], rtol=0.01)
    assert np.all(z_s[in_strip] >= FLOOR - 1e-6), z_s
    assert len(r.jumps) == 1 and 19.936 < r.jumps[0]["k_env_from"] < r.jumps[0]["k_env_to"] < 19.956, r.jumps


def test_objective_sweep_across_a_strip_is_within_10_percent_of_design():
    _, rows = _strip_figures()
    assert np.all(rows[:, 1] <= SETTLING_RATIO * rows[:, 2]), rows


def test_a_strip_between_verified_samples_is_solved_at_every_point():
    # 100,000 points over 10..1e3 N/m: the samples (VERIFY_POINTS) 6 points apart, so the margined
    # jump lies between two of them, among interpolated designs; every point from the fast side on
    # is solved (about 90 in the strip), and the sweep's figure follows design()'s across it
    v = env_range(10.0, 1e3, 100_000)
    r = _sweep("stiff-damping", v, variable="k_env")
    assert v.size > 5 * sw.VERIFY_POINTS
    near = [j for j in r.jumps if 19.0 < j["k_env_from"] < 21.0]
    assert len(near) == 1 and 19.936 < near[0]["k_env_from"] < 19.956, r.jumps
    lo, hi = np.searchsorted(v, [19.80, 20.05])
    args = lambda k: ("stiff-damping", TABLE_I.mass_kg, TABLE_I.d_env_n_s_per_m, k, TABLE_I.g_v_rad_s)  # noqa: E731
    fast = 0
    for i in np.linspace(lo, hi, 26).astype(int):
        d = design(_make_inputs("stiff-damping", k_env=float(v[i])))
        ts_s, _ = _reference_figures(*args(float(v[i])), r.alpha_g[i], r.c_f[i])
        ts_d, _ = _reference_figures(*args(float(v[i])), d.loop.alpha_g_rad_s, d.loop.c_f_per_kg)
        assert ts_s <= SETTLING_RATIO * ts_d, (v[i], ts_s, ts_d)
        fast += ts_d < 0.015  # design()'s fast side of its jump
    assert fast >= 15, fast


@pytest.mark.parametrize("budget", [2, 0])
def test_a_strip_the_budget_cuts_is_reported_at_its_jump(budget, monkeypatch):
    # two points of the strip's four solved, or none (the jump's strip left unsolved): the jump left
    # after them is one the margins may have moved, and says so
    monkeypatch.setattr(sw, "MAX_STRIP_POINTS", budget)
    r = _sweep("stiff-damping", env_range(*STRIP), variable="k_env")
    assert len(r.jumps) == 1 and r.jumps[0]["cause"] == sw.STRIP_CUT_CAUSE, r.jumps
    assert (19.86 if budget else 19.85) < r.jumps[0]["k_env_from"] < (19.88 if budget else 19.86), r.jumps
    # the strip's designs, past the margined jump (19.856-19.860 N/m) at design()'s figure
    solved = np.flatnonzero((r.k_env > 19.858) & (r.settling_time_s < 0.0121))
    assert solved.size == budget, r.settling_time_s[(r.k_env > 19.8) & (r.k_env < 20.0)]


def test_a_strip_left_of_a_jump_is_solved():
    # Table I, D swept over 1e-3..1e3 N s/m (20,000 points): the figure jumps down (fast on the right)
    # near D = 4.47 N s/m; the margined anchors' fast side is at 4.5038, design()'s jump at 4.4728-4.4759:
    # the strip's points are solved leftwards (d = -1), and the sweep there is within 10 % of design()
    # (or faster: at 4.4728 and 4.4759 the continued branch outlasts design()'s search, 0.47 x)
    v = env_range(1e-3, 1e3, 20000, parameter="d_env")
    r = _sweep("stiff-damping", v, variable="d_env")
    near = [j for j in r.jumps if 4.4 < j["d_env_from"] < 4.6]
    assert len(near) == 1 and near[0]["figure_to"] < near[0]["figure_from"] / sw.JUMP_RATIO, r.jumps
    assert 4.46 < near[0]["d_env_to"] < 4.48, near
    args = lambda d: ("stiff-damping", TABLE_I.mass_kg, d, TABLE_I.k_env_n_per_m, TABLE_I.g_v_rad_s)  # noqa: E731
    idx = np.flatnonzero((v >= near[0]["d_env_to"]) & (v <= 4.51))
    assert idx.size >= 10
    for i in idx:
        d = design(_make_inputs("stiff-damping", d_env=float(v[i])))
        ts_s, z_s = _reference_figures(*args(float(v[i])), r.alpha_g[i], r.c_f[i])
        ts_d, _ = _reference_figures(*args(float(v[i])), d.loop.alpha_g_rad_s, d.loop.c_f_per_kg)
        assert ts_s <= SETTLING_RATIO * ts_d and ts_s < 0.0085 and z_s >= 0.4 - 1e-6, (v[i], ts_s, ts_d, z_s)


# ---------------------------------------------------------------- alpha g interpolated where (xi, k) leave the set


@pytest.mark.parametrize("env, d_env", [("stiff", None), ("stiff-damping", 2.0), ("stiff-damping", 200.0)])
def test_alpha_g_root_recovers_k_from_its_alpha_g(env, d_env):
    # designs of the set (objective.candidates: alpha g from (30)/(21) with eta from (36)); from
    # their alpha g and a guess 3 % off (Newton) or 40 % off (every root, nearest), k again
    from rfob_cli.synthesis import objective as ob

    kw = {} if d_env is None else {"d_env": d_env}
    base = _make_inputs(env, **kw)
    xs, ss = covering_designs(base, seed=11)
    n = xs.size
    kk, dd = np.full(n, base.k_env), np.full(n, base.d_env if d_env is not None else np.nan)
    c = ob.candidates(base, xs, ss, k_env=kk, d_env=None if d_env is None else dd)
    ok = np.flatnonzero(c.ok)
    assert ok.size > 100
    for off in (1.03, 1.4):
        got = sw._alpha_g_root_nearest(base, c.xi[ok], c.k[ok] * off, c.alpha_g[ok], kk[ok], dd[ok])
        back = ob.candidates(base, c.xi[ok], got, k_env=kk[ok], d_env=None if d_env is None else dd[ok])
        # the root found gives the same alpha g (any root of the cubic does); the nearest one is k itself
        # unless another root lies nearer the guess
        assert_allclose(back.alpha_g, c.alpha_g[ok], rtol=1e-9)
        same = np.abs(np.log(got / c.k[ok])) < 1e-9
        # measured: 1.000 (stiff, D = 2) and 0.990 (D = 200, 103 designs) at 3 % off; 1.000 and 0.961 at
        # 40 % off (another root can lie nearer the guess)
        assert same.mean() > (0.97 if off < 1.1 else 0.8), same.mean()


def test_sweep_across_the_sliver_keeps_interpolated_designs_admissible():
    # D/M >> g_v/2 (Table I: D > 12.5 N s/m): the band 0 < alpha g <= g_v/2 is a sliver in k, where
    # (xi, k) interpolated between anchors leave the set; with alpha g interpolated every point's
    # design is admissible and the sweep needs few anchors beyond its first 64
    v = env_range(20.0, 2e4, 2000, parameter="d_env")
    r = _sweep("stiff-damping", v, variable="d_env")
    assert r.feasible.all()
    assert r.anchor.sum() < 150, r.anchor.sum()  # measured 85; 501 without the alpha g interpolation


# ---------------------------------------------------------------- streamed sweeps (issue 12, item 3)

import io
import os
import shutil
import signal
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

from rich.console import Console

from rfob_cli.cli.render import render_sweep

STREAM_CASES = {
    "stiff": ("stiff", "k_env", {}, (10.0, 1e6)),
    "damping": ("damping", "d_env", {}, (1e-3, 1e3)),
    "stiff-damping-k": ("stiff-damping", "k_env", {}, (10.0, 1e6)),
    "stiff-damping-d": ("stiff-damping", "d_env", {}, (1e-3, 1e3)),
}


def _text(summary):
    buf = io.StringIO()
    render_sweep(Console(file=buf, width=140, emoji=False), summary)
    return buf.getvalue()


def _assert_same_file(a, b):
    """Files ``a`` and ``b`` byte for byte; on a difference the first differing line, not a diff of
    megabytes (which pytest would spend minutes on)."""
    x, y = a.read_bytes(), b.read_bytes()
    if x == y:
        return
    lx, ly = x.splitlines(), y.splitlines()
    i = next((k for k, (p, q) in enumerate(zip(lx, ly)) if p != q), min(len(lx), len(ly)))
    raise AssertionError(f"{a.name} ({len(lx)} lines) differs from {b.name} ({len(ly)} lines) at line {i + 1}: "
                         f"{lx[i] if i < len(lx) else b'<end>'!r} against {ly[i] if i < len(ly) else b'<end>'!r}")


def _assert_streamed_equals_in_memory(tmp_path, env, values, span=8192, **kw):
    """The streamed CSV is the in-memory one byte for byte; the summaries (and their text) are equal."""
    r = _sweep(env, values, **kw)
    write_csv(r, tmp_path / "memory.csv")
    s = sw.stream_sweep(env, values, csv=tmp_path / "streamed.csv", span=span, **kw)
    _assert_same_file(tmp_path / "streamed.csv", tmp_path / "memory.csv")
    expected = sw.sweep_summary(r)
    assert s == expected
    assert s.n_feasible == int(np.sum(r.feasible)) and s.points == values.size
    # the rows shown, to the bit (rtol = atol = 0: the same arithmetic)
    for name in ("alpha_g", "c_f", "xi", "wn", "p", "eta"):
        assert_allclose(s.shown[name], getattr(r, name)[s.rows], rtol=0, atol=0, equal_nan=True)
    if r.anchor is not None:
        st = r.settling_time_s[r.anchor]
        assert s.n_anchors == st.size
        assert_allclose(s.figure_range, (np.nanmin(st), np.nanmax(st)), rtol=0, atol=0)
    assert _text(s) == _text(expected)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["memory.csv", "streamed.csv"]  # no temporary left
    return r, s


@pytest.mark.parametrize("objective", ["paper", "fast"])
@pytest.mark.parametrize("case", list(STREAM_CASES), ids=list(STREAM_CASES))
def test_streamed_sweep_equals_the_in_memory_sweep(tmp_path, monkeypatch, case, objective):
    # more points than verified samples (as a 1e7 sweep against VERIFY_POINTS), over two spans and a half
    monkeypatch.setattr(sw, "VERIFY_POINTS", 2000)
    env, variable, fixed, (lo, hi) = STREAM_CASES[case]
    v = env_range(lo, hi, 20000, parameter=variable)
    r, s = _assert_streamed_equals_in_memory(tmp_path, env, v, variable=variable, objective=objective, **fixed)
    assert (r.anchor is None) == (objective == "paper")


def test_streamed_sweep_with_replaced_designs_and_unresolved_points(tmp_path, monkeypatch):
    # few anchors, no refinement: points whose interpolated design is not admissible (replaced by an
    # anchor's, or unresolved), non-sample points among them; one design of the segment between the
    # anchors' (the left one's), so that some replacements fail too
    for name, value in (("MAX_ANCHORS", 4), ("MAX_SOLVES", 1), ("VERIFY_POINTS", 60), ("SEGMENT_STEPS", 1)):
        monkeypatch.setattr(sw, name, value)
    v = env_range(10.0, 1e6, 12000)
    r, _ = _assert_streamed_equals_in_memory(tmp_path, "stiff-damping", v, eta=1.0)
    # no design with eta given: the given eta is what is not admissible there
    assert np.any(r.status == sw.UNRESOLVED) and np.any(r.status == sw.INADMISSIBLE_PARAMETER) and np.any(r.feasible)
    # a replacement keeps the given eta (it was the anchor's (xi, k) with eta from (36): 0.63 .. 11.5)
    assert_allclose(r.eta[r.feasible], 1.0, rtol=1e-8)


def test_streamed_sweep_of_unsorted_and_repeated_values(tmp_path, monkeypatch):
    monkeypatch.setattr(sw, "VERIFY_POINTS", 500)
    rng = np.random.default_rng(7)
    v = env_range(10.0, 1e6, 6000)
    shuffled = np.concatenate([v, v[rng.integers(0, v.size, 3000)]])
    rng.shuffle(shuffled)
    for sub, values in (("unsorted", shuffled), ("repeated", np.repeat(v[:4000], 3))):  # the second sorted
        (tmp_path / sub).mkdir()
        _assert_streamed_equals_in_memory(tmp_path / sub, "stiff-damping", values)


def test_stream_span_boundary_at_an_anchor(tmp_path):
    # (MAX_ANCHORS - 1) 1024 + 1 points: anchors at round(j (n - 1) / (MAX_ANCHORS - 1)) = 1024 j, j = 8
    # and 16 at indices 8192 and 16384, where the 8192-point spans begin
    v = env_range(10.0, 1e6, (sw.MAX_ANCHORS - 1) * 1024 + 1)
    r, _ = _assert_streamed_equals_in_memory(tmp_path, "stiff-damping", v)
    assert r.anchor[8192] and r.anchor[16384] and not r.anchor[8191]


def test_stream_span_boundary_at_a_feasibility_change_paper(tmp_path):
    fixed = {"xi": 0.9, "objective": "paper"}  # feasible up to a stiffness, then not (point by point)
    coarse = env_range(10.0, 1e6, 4000)
    rc = _sweep("stiff-damping", coarse, **fixed)
    flips = np.flatnonzero(rc.feasible[1:] != rc.feasible[:-1])
    assert flips.size, "the case must change feasibility"
    i = int(flips[0])
    # the last value before the change ends the first span, the first after it begins the second
    v = np.concatenate([np.geomspace(10.0, coarse[i], 8192), np.geomspace(coarse[i + 1], 1e6, 8000)])
    r, _ = _assert_streamed_equals_in_memory(tmp_path, "stiff-damping", v, **fixed)
    assert r.feasible[8191] and not r.feasible[8192]


def test_stream_span_boundary_at_a_feasibility_change_fast(tmp_path, monkeypatch):
    # eta = 1: no admissible design below K ~ 43 N/m.  Four anchors, at 0, 8192, 16384 and 24576: the
    # first (10 N/m) has no design, the second (45 N/m) has one; between them no design either
    for name, value in (("MAX_ANCHORS", 4), ("MAX_SOLVES", 8), ("VERIFY_POINTS", 60)):
        monkeypatch.setattr(sw, name, value)
    v = np.concatenate([np.geomspace(10.0, 40.0, 8192), np.geomspace(45.0, 1e6, 16385)])
    r, _ = _assert_streamed_equals_in_memory(tmp_path, "stiff-damping", v, objective="fast", eta=1.0)
    assert not r.feasible[8191] and r.feasible[8192] and r.anchor[8192]


@pytest.mark.parametrize("objective", ["paper", "fast"])
def test_streamed_sweep_with_the_velocity_filter(tmp_path, objective):
    v = env_range(10.0, 1e6, 9000)
    _assert_streamed_equals_in_memory(tmp_path, "stiff-damping", v, objective=objective, velocity_filter=True)


def test_streamed_sweep_through_a_runner_that_returns_spans_out_of_order(tmp_path):
    calls = []

    def reversed_runner(fn, context, spans):  # a cluster's: results in any order
        spans = list(spans)
        calls.append(len(spans))
        return [fn(context, *sp) for sp in reversed(spans)]

    v = env_range(10.0, 1e6, 40000)
    r = _sweep("stiff-damping", v, objective="paper", runner=reversed_runner)
    write_csv(r, tmp_path / "memory.csv")
    calls.clear()
    s = sw.stream_sweep("stiff-damping", v, csv=tmp_path / "streamed.csv", span=8192, objective="paper",
                        runner=reversed_runner)
    _assert_same_file(tmp_path / "streamed.csv", tmp_path / "memory.csv")
    assert s == sw.sweep_summary(r)
    assert calls == [sw.STREAM_WINDOW, 1]  # 5 spans, STREAM_WINDOW at a time in flight


def _peak(fn):
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize("objective", ["paper", "fast"])
def test_streamed_sweep_memory_does_not_grow_with_points(monkeypatch, objective):
    # a cheap plan (few anchors and samples): the points' stage is what is measured
    for name, value in (("MAX_ANCHORS", 8), ("MAX_SOLVES", 20), ("VERIFY_POINTS", 500)):
        monkeypatch.setattr(sw, name, value)
    span = sw.STREAM_SPAN  # whole spans: the memory of a span is reached in both
    small, large = env_range(10.0, 1e6, 2 * span), env_range(10.0, 1e6, 20 * span)
    p_small = _peak(lambda: sw.stream_sweep("stiff-damping", small, objective=objective))
    p_large = _peak(lambda: sw.stream_sweep("stiff-damping", large, objective=objective))
    # ten times the points; held arrays of the sweep's size would take >= 8 bytes a point each
    assert p_large <= 1.2 * p_small + 2e6, (p_small, p_large)


def test_the_memory_measure_sees_an_in_memory_sweep_grow():
    # the measure of the test above can fail: the in-memory sweep's peak grows with the points
    p_small = _peak(lambda: sweep("stiff-damping", env_range(10.0, 1e6, 100_000)))
    p_large = _peak(lambda: sweep("stiff-damping", env_range(10.0, 1e6, 1_000_000)))
    assert p_large > 5 * p_small, (p_small, p_large)


def test_sweep_fits_and_stream_inputs():
    assert sw.sweep_fits(1_000_000) and not sw.sweep_fits(10_000_000)
    assert sw.sweep_fits(2_000_000, objective="paper") and not sw.sweep_fits(2_000_000, objective="paper",
                                                                              velocity_filter=True)
    with pytest.raises(ParameterError, match="span"):
        sw.stream_sweep("stiff", env_range(10.0, 1e3, 5), span=1000)
    with pytest.raises(ParameterError, match="k_env"):
        sw.stream_sweep("stiff", [1.0, -1.0])
    # no memory budget on a streamed sweep: only the values' own limit
    with pytest.raises(ParameterError, match=r"must have 1\.\.10000000 values"):
        sw.stream_sweep("stiff", np.full(10_000_001, 100.0))


SCRIPT = shutil.which("rfob", path=os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")]))


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_during_a_streamed_csv_removes_the_temporary(tmp_path, sig, code):
    from helpers import wait_for

    assert SCRIPT, "the rfob console script is not installed: run `pip install .` first"
    assert not sw.sweep_fits(3_000_000, objective="paper")  # streamed: over the memory budget
    (tmp_path / "out.csv").write_text("old\n")
    proc = subprocess.Popen([SCRIPT, "sweep", "--points", "3000000", "--objective", "paper", "--csv", "out.csv"],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        def writing():  # rows streamed into the temporary file
            for p in tmp_path.iterdir():
                if p.name.endswith(".tmp"):
                    try:
                        if p.stat().st_size > 0:
                            return True
                    except FileNotFoundError:  # the output path's probe: created and removed at once
                        pass
            return False
        assert wait_for(lambda: writing() or proc.poll() is not None), "the write did not start"
        assert proc.poll() is None, f"the run ended before the signal: {proc.communicate()}"
        sent = time.monotonic()
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        elapsed = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == code, err
    assert len(err.splitlines()) == 1 and err.startswith("rfob: ")
    assert elapsed < 5.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]  # no temporary file
    assert (tmp_path / "out.csv").read_text() == "old\n"  # the target as it was


def test_a_sweep_whose_replaced_designs_exceed_the_budget_is_refused_before_writing(tmp_path, monkeypatch):
    # with --eta fixed about 40 % of the interpolated designs (39 %, 43 % with eq. (28)'s F_hat as the
    # objective's figure) are not admissible and are kept one by
    # one (about 880 B each): a streamed 1e7-point sweep grew to ~3.4 GB.  The plan counts them and
    # refuses, naming the memory and the size that works, before a row is written
    v = env_range(10.0, 1e6, 20000)
    r = _sweep("stiff-damping", v, eta=1.0)  # within the budget: runs
    assert r.feasible.any()
    monkeypatch.setattr(sw, "REPLACED_BUDGET_BYTES", 2_000_000)  # ~2200 replaced points
    with pytest.raises(ParameterError, match=r"^values: 2e\+04 points of a sweep: the interpolated designs of "
                                             r"[34]\d % of them are not admissible at these inputs and are kept one "
                                             r"by one, about \d\.\d+ MB in memory, over the budget of 2 MB "
                                             r"\(at most about [\d.e+]+ points here\)"):
        sw.stream_sweep("stiff-damping", v, csv=tmp_path / "s.csv", eta=1.0)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ParameterError, match="are kept one by one"):
        _sweep("stiff-damping", v, eta=1.0)
    # the defaults replace none: unaffected
    s = sw.stream_sweep("stiff-damping", v, csv=tmp_path / "d.csv")
    assert s == sw.sweep_summary(_sweep("stiff-damping", v))


def test_replaced_designs_over_the_budget_cli(tmp_path, monkeypatch):
    from helpers import cli, one_error

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sw, "REPLACED_BUDGET_BYTES", 2_000_000)
    r = cli("sweep", "--points", "20000", "--eta", "1", "--csv", "s.csv")
    line = one_error(r, r"^rfob: error: --points: 2e\+04 points of a sweep: the interpolated designs of [34]\d % of them")
    assert "--csv alone streams" not in line  # that hint is the whole sweep's budget's, not this one's
    assert list(tmp_path.iterdir()) == []


def test_values_a_few_ulps_apart_sweep_without_warnings():
    # `rfob sweep --k-env 1000:1000.00000000001 --points 2000`: anchors with one logarithm made the
    # interpolation weight 0/0 (a RuntimeWarning on stderr and no design there); now the left anchor's
    import warnings

    v = env_range(1000.0, 1000.00000000001, 2000)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = _sweep("stiff-damping", v)
    assert r.feasible.all()
    d = design(_make_inputs("stiff-damping", k_env=1000.0))
    # one design at every point (the values are one number to 1e-14), design()'s but for the anchors'
    # margins (0.35 % in alpha g here: the force's optimum keeps a peak of the tail at the band)
    assert np.ptp(r.alpha_g) <= 1e-9 * r.alpha_g[0]
    assert_allclose(r.alpha_g, d.loop.alpha_g_rad_s, rtol=1e-2)

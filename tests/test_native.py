"""The compiled design-evaluation kernel (rfob_cli.numerics.native) against its numpy twins.

The references are independent of the C code: LAPACK's eigenvalues
(``numpy.linalg.eigvals``) of matrices with known spectra and of the loops
built by :func:`rfob_cli.loop.blockdiagram.designed_loop_poles`, and the numpy
settling-time scan :func:`rfob_cli.synthesis.objective.settling_times` (itself
checked against python-control in tests/test_objective.py).
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from helpers import covering_designs

from rfob_cli.loop.blockdiagram import designed_loop_poles
from rfob_cli.numerics import native
from rfob_cli.synthesis import objective as ob
from rfob_cli.synthesis.rules import make_inputs

needs_c = pytest.mark.skipif(not native.available(), reason="the design kernel _designkernel*.so is not compiled")


def _matched(a, b):
    """Greedy nearest matching of two multisets of eigenvalues: the largest distance."""
    rest = list(np.asarray(b, complex))
    worst = 0.0
    for z in np.asarray(a, complex):
        d = [abs(z - r) for r in rest]
        i = int(np.argmin(d))
        worst = max(worst, d[i])
        rest.pop(i)
    return worst


def test_kernel_is_built_by_the_install():
    # the pyproject builds it (optional = true only for machines without a compiler); CI has one,
    # so there the tests below must not be skipped
    if not os.environ.get("CI") and not native.available():
        pytest.skip("no compiled design kernel on this machine (the numpy twins run instead)")
    assert native.available()


@needs_c
@pytest.mark.parametrize("n", range(1, 9))
def test_eigenvalues_of_random_and_badly_scaled_matrices(n):
    rng = np.random.default_rng(n)
    for _ in range(200):
        a = rng.standard_normal((n, n)) * np.exp(rng.uniform(-6, 6, (n, 1))) * np.exp(rng.uniform(-6, 6, (1, n)))
        ref = np.linalg.eigvals(a)
        got = native.eigenvalues(a)
        assert got is not None
        assert _matched(got, ref) <= 1e-10 * np.max(np.abs(ref)) + 1e-300


@needs_c
def test_eigenvalues_of_a_companion_matrix_with_known_roots():
    roots = np.array([-1.0, -10.0, -100.0 + 300.0j, -100.0 - 300.0j, -1e4])
    c = np.real(np.poly(roots))
    a = np.zeros((5, 5))
    a[0, :] = -c[1:] / c[0]
    a[1:, :-1] = np.eye(4)
    assert_allclose(np.sort_complex(native.eigenvalues(a)), np.sort_complex(roots), rtol=1e-9)


@needs_c
def test_eigenvalues_of_a_jordan_block_within_the_perturbation_bound():
    # a defective double eigenvalue -3: a perturbation eps moves it by sqrt(eps)
    a = np.array([[-3.0, 1.0, 0.5], [0.0, -3.0, 2.0], [0.0, 0.0, -7.0]])
    got = np.sort_complex(native.eigenvalues(a))
    assert_allclose(got[0], -7.0, rtol=1e-12)
    assert_allclose(got[1:], [-3.0, -3.0], atol=1e-7)


@needs_c
def test_eigenvalues_refuse_orders_outside_the_kernel_and_non_finite_entries():
    assert native.eigenvalues(np.eye(9)) is None
    assert native.eigenvalues(np.ones((2, 3))) is None
    # balancing does not terminate on inf: refused before it (this call used to hang)
    assert native.eigenvalues([[1.0, 1.0], [np.inf, 4.0]]) is None
    assert native.eigenvalues([[1.0, np.nan], [0.0, 4.0]]) is None


@needs_c
def test_mismatched_lengths_are_refused_not_read_past_their_end():
    with pytest.raises(ValueError, match="g has 3 values, c_f 3, d_env 2"):
        native.least_damping_gv(0.35, 12, 2000, 0.5, [500.0] * 3, [1.0] * 3, [1.0, 2.0], [3e4] * 3, True)
    with pytest.raises(ValueError, match="g has 2 values, c_f 1"):
        native.least_damping_gv(0.35, 12, 2000, 0.5, [500.0] * 2, [1.0], 1.0, 3e4, True)
    with pytest.raises(ValueError, match="4 rows of poles, 1 values of z"):
        native.settling_times(np.full((4, 3), -1.0 + 0j), np.zeros(1), 0.02)


def _designs(env, seed=0, **kw):
    """Admissible candidates spread over the set (:func:`helpers.covering_designs`)."""
    inp = make_inputs(env, **kw)
    c = ob.candidates(inp, *covering_designs(inp, seed))
    return inp, c.take(np.flatnonzero(c.ok))


ENVS = [("stiff-damping", {}), ("stiff", {"k_env": 3e4}), ("damping", {}),
        ("stiff-damping", {"mass": 0.35, "thrust": 12.0, "gv": 2000.0, "k_env": 800.0, "d_env": 15.0}),
        # heavy plants, soft environments: poles from 0.01 to 2000 rad/s (a fast mode stepped backwards over
        # a slow mode's long scan overflowed, and the chosen design settled in 200 s instead of 1 s)
        ("stiff", {"mass": 3.0, "thrust": 1.0, "gv": 2000.0, "k_env": 100.0}),
        ("stiff-damping", {"mass": 3.0, "thrust": 1.0, "gv": 1000.0, "k_env": 1500.0, "d_env": 20.0}),
        ("damping", {"mass": 3.0, "thrust": 1.0, "gv": 2000.0, "d_env": 0.5})]


@needs_c
@pytest.mark.parametrize("env, kw", ENVS)
def test_least_damping_equals_lapack_on_designed_loops(env, kw):
    inp, c = _designs(env, **kw)
    assert c.xi.size > 20
    g = c.alpha_g / inp.alpha
    d, k = inp.d_env or 0.0, inp.k_env or 0.0
    ref = ob.least_damping(designed_loop_poles(inp.mass, inp.thrust, inp.gv, inp.alpha, g, c.c_f, d, k))
    got = native.least_damping_gv(inp.mass, inp.thrust, inp.gv, inp.alpha, g, c.c_f, d, k, keep_x=k != 0.0)
    _within_conditioning(inp, g, c.c_f, d, k, got, ref)


def _within_conditioning(inp, g, c_f, d, k, got, ref):
    """Equal to 1e-11, or, where the two differ more, within the first-order error bound of the
    least-damped pair (its eigenvalue condition number: a pair at 0.1 rad/s beside poles at
    2000 rad/s is known to about 1e-9 by any backward-stable method)."""
    from helpers import eigenvalues_with_error_bounds

    from rfob_cli.loop.blockdiagram import _Blocks, _rows

    far = np.flatnonzero(~(np.abs(got - ref) <= 1e-11))
    assert far.size <= 0.5 * got.size
    pick = (lambda x: np.asarray(x)[i] if np.ndim(x) else x)  # noqa: E731
    for i in far:
        p = _Blocks(inp.mass, inp.thrust, inp.alpha * inp.mass, inp.thrust, inp.mass, inp.thrust, g[i], g[i],
                    c_f[i], float(pick(d)), float(pick(k)), inp.gv)
        rows, _, _, names = _rows(p, keep_x=float(pick(k)) != 0.0)
        w, bound = eigenvalues_with_error_bounds(rows[:, : len(names)])
        cplx = np.abs(w.imag) > 1e-9 * np.abs(w)
        j = np.flatnonzero(cplx)[np.argmin(-w.real[cplx] / np.abs(w[cplx]))]
        assert abs(got[i] - ref[i]) <= 2.0 * bound[j] / abs(w[j]), (i, got[i], ref[i], w[j], bound[j])


@needs_c
def test_least_damping_with_per_point_environments():
    inp, c = _designs("stiff-damping")
    rng = np.random.default_rng(3)
    kk = np.exp(rng.uniform(np.log(10.0), np.log(1e6), c.xi.size))
    dd = np.exp(rng.uniform(np.log(0.1), np.log(100.0), c.xi.size))
    g = c.alpha_g / inp.alpha
    ref = ob.least_damping(designed_loop_poles(inp.mass, inp.thrust, inp.gv, inp.alpha, g, c.c_f, dd, kk))
    got = native.least_damping_gv(inp.mass, inp.thrust, inp.gv, inp.alpha, g, c.c_f, dd, kk, keep_x=True)
    _within_conditioning(inp, g, c.c_f, dd, kk, got, ref)


@needs_c
def test_least_damping_flags_unstable_loops_below_minus_one():
    # C_f far above any design: the loop with g_v is unstable; both routes say so the same way
    inp = make_inputs("stiff")
    g, cf = np.array([500.0]), np.array([1e4])
    ref = ob.least_damping(designed_loop_poles(inp.mass, inp.thrust, inp.gv, inp.alpha, g, cf, 0.0, inp.k_env))
    got = native.least_damping_gv(inp.mass, inp.thrust, inp.gv, inp.alpha, g, cf, 0.0, inp.k_env, keep_x=True)
    assert ref[0] <= -1.0
    assert_allclose(got, ref, atol=1e-12)


@needs_c
@pytest.mark.parametrize("env, kw", ENVS)
@pytest.mark.parametrize("band", [0.02, 0.02 * (1 - 1e-3), 0.02 * (1 - 0.02)])
def test_settling_times_equal_the_numpy_scan(env, kw, band):
    inp, c = _designs(env, **kw)
    poles, z = ob.model_poles(inp, c)
    ref = ob.settling_times(poles, z, band)
    got = native.settling_times(poles, z, band)
    assert np.array_equal(np.isfinite(got), np.isfinite(ref))
    fin = np.isfinite(ref)
    assert fin.sum() > 10
    assert_allclose(got[fin], ref[fin], rtol=1e-11)


@needs_c
@pytest.mark.parametrize("env, kw", ENVS)
@pytest.mark.parametrize("band", [0.02, 0.02 * (1 - 1e-3), 0.02 * (1 - 0.02)])
def test_settling_times_of_the_force_equal_the_numpy_scan(env, kw, band):
    # the objective's model: the second zero w = 1/g (force_model)
    inp, c = _designs(env, **kw)
    poles, z, w = ob.force_model(inp, c)
    ref = ob.settling_times(poles, z, band, w)
    got = native.settling_times(poles, z, band, w)
    assert np.array_equal(np.isfinite(got), np.isfinite(ref))
    fin = np.isfinite(ref)
    assert fin.sum() > 10
    assert_allclose(got[fin], ref[fin], rtol=1e-11)
    assert not np.allclose(got[fin], ob.settling_times(poles, z, band)[fin], rtol=1e-3)  # w matters


@settings(max_examples=300, deadline=None)
@given(sigma=st.floats(0.1, 1e4), ratio=st.floats(0.01, 20.0), zeta=st.floats(0.05, 0.999),
       real=st.floats(0.05, 50.0), z=st.floats(0.0, 1.0))
@needs_c
def test_settling_times_of_any_three_pole_model(sigma, ratio, zeta, real, z):
    # a pair of natural frequency sigma, damping zeta, and a real pole real*sigma; numerator 1 + (z/sigma) s
    wd = sigma * np.sqrt(1 - zeta**2)
    poles = np.array([[-real * sigma + 0j, -zeta * sigma + 1j * wd, -zeta * sigma - 1j * wd]])
    zz = np.array([z / (ratio * sigma)])
    ref = ob.settling_times(poles, zz)
    got = native.settling_times(poles, zz, ob.SETTLING_BAND)
    if np.isfinite(ref[0]):
        assert_allclose(got, ref, rtol=1e-10)
    else:
        assert not np.isfinite(got[0])


@pytest.mark.parametrize("route", ["numpy", "kernel"])
@pytest.mark.parametrize("tau", [1e-3, 0.01, 7.0])
def test_settling_time_of_a_first_order_lag_is_ln_50_tau(route, tau):
    # y = 1 - exp(-t/tau): |y - 1| <= 2 % from tau ln 50 on.  The band crossing is interpolated
    # linearly between the fine samples (dt/32 apart) around it: exact to ~1e-8.  (Until this
    # stop the last sample outside was returned instead, up to dt/32 = 1.2e-4 t early.)
    if route == "kernel" and not native.available():
        pytest.skip("the design kernel is not compiled")
    f = ob.settling_times if route == "numpy" else (lambda p, z: native.settling_times(p, z, ob.SETTLING_BAND))
    poles = np.array([[-1.0 / tau + 0j]])
    assert_allclose(f(poles, np.zeros(1))[0], tau * np.log(50.0), rtol=1e-7)


@needs_c
def test_objective_falls_back_to_numpy_without_the_kernel(monkeypatch):
    inp, c = _designs("stiff-damping")
    g = c.alpha_g / inp.alpha
    with_kernel = ob.loop_least_damping(inp.mass, inp.thrust, inp.gv, inp.alpha, g, c.c_f, inp.d_env, inp.k_env)
    poles, z = ob.model_poles(inp, c)
    st_kernel = ob.fast_settling_times(poles, z)
    monkeypatch.setattr(native, "_load", lambda: None)
    assert native.least_damping_gv(1, 1, 1, 1, [1], [1], 0, 1, True) is None
    without = ob.loop_least_damping(inp.mass, inp.thrust, inp.gv, inp.alpha, g, c.c_f, inp.d_env, inp.k_env)
    assert_allclose(with_kernel, without, atol=1e-11)
    assert_allclose(ob.fast_settling_times(poles, z), st_kernel, rtol=1e-11)


@needs_c
def test_settling_times_where_a_fast_mode_underflows_equal_the_numpy_scan():
    # D/M >> g_v (Table I, D = 1e5 N s/m): the optimum's neighbourhood, a pole near -D/M = -4e6 rad/s
    # beside a near-cancelled slow pair (xi = 1, split by 1e-8), scanned over tens of seconds: its
    # exp(p t) is far below the least subnormal there, where the kernel skips exp (exp_or_zero)
    inp = make_inputs("stiff-damping", d_env=1e5)
    best = ob.optimise(inp, inp.objective)
    rng = np.random.default_rng(4)
    xi = np.minimum(best.xi * np.exp(rng.uniform(-0.02, 0.02, 3000)), 1.0)
    c = ob.candidates(inp, xi, best.second * np.exp(rng.uniform(-0.02, 0.02, 3000)))
    c = c.take(np.flatnonzero(c.ok))
    poles, z, w = ob.force_model(inp, c)
    assert np.all(poles.real.min(axis=1) < -1e6) and np.all(-poles.real.max(axis=1) < 1.0)
    ref = ob.settling_times(poles, z, 0.02, w)
    got = native.settling_times(poles, z, 0.02, w)
    fin = np.isfinite(ref)
    assert np.array_equal(np.isfinite(got), fin) and fin.sum() > 500
    assert np.all(ref[fin] > 1.0)  # a scan of seconds, not microseconds
    assert_allclose(got[fin], ref[fin], rtol=1e-10)  # the pair's residues cancel (module docstring)


@needs_c
def test_rows_the_kernel_could_not_solve_are_computed_by_numpy(monkeypatch):
    inp, c = _designs("stiff-damping")
    g = c.alpha_g / inp.alpha
    ref = ob.loop_least_damping(inp.mass, inp.thrust, inp.gv, inp.alpha, g, c.c_f, inp.d_env, inp.k_env)
    real = native.least_damping_gv

    def failing(*args, **kw):  # every third row "did not converge"
        out = real(*args, **kw)
        out[::3] = np.nan
        return out

    monkeypatch.setattr(native, "least_damping_gv", failing)
    got = ob.loop_least_damping(inp.mass, inp.thrust, inp.gv, inp.alpha, g, c.c_f, inp.d_env, inp.k_env)
    assert not np.isnan(got).any()
    assert_allclose(got, ref, atol=1e-11)

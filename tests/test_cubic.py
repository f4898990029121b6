import numpy as np
from hypothesis import given, settings, strategies as st
from numpy.testing import assert_allclose

from rfob_cli.numerics.cubic import closed_form_roots, companion_roots, discriminant, real_roots


def test_known_roots():
    # (u - 1)(u - 2)(u + 3) = u^3 - 7u + 6
    assert_allclose(real_roots(0.0, -7.0, 6.0), [-3.0, 1.0, 2.0], rtol=1e-13)


def test_single_real_root_marks_others_nan():
    # u^3 + u + 1 has one real root near -0.6823
    r = real_roots(0.0, 1.0, 1.0)
    assert_allclose(r[0], -0.6823278038280193, rtol=1e-13)
    assert np.isnan(r[1:]).all()


def test_discriminant_matches_corrected_A1():
    # Discriminant of (u - a)(u - b)(u - c) is ((a-b)(a-c)(b-c))^2 for a3 = 1.
    a, b, c = 0.5, -1.25, 3.0
    c2, c1, c0 = -(a + b + c), a * b + a * c + b * c, -a * b * c
    assert_allclose(discriminant(c2, c1, c0), ((a - b) * (a - c) * (b - c)) ** 2, rtol=1e-12)


@settings(max_examples=300, deadline=None)
@given(
    st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.floats(-1e3, 1e3),
)
def test_real_roots_agree_with_numpy_roots(c2, c1, c0):
    ours = real_roots(c2, c1, c0)
    ref = np.roots([1.0, c2, c1, c0])
    scale = 1.0 + np.max(np.abs(ref))
    for u in ours[np.isfinite(ours)]:
        # every root we report is a root (residual small relative to scale)
        assert np.min(np.abs(ref - u)) <= 1e-6 * scale
    n_real_ref = int(np.sum(np.abs(ref.imag) <= 1e-9 * scale))
    if abs(discriminant(c2, c1, c0)) > 1e-6 * scale**6:  # away from a double root
        assert np.isfinite(ours).sum() == n_real_ref


def test_nonfinite_coefficients_give_nan_roots_not_an_error():
    # regression (fuzz: rfob sweep --eta 1000 raised LinAlgError): a batched caller passes the
    # coefficients of points without a design as NaN; those rows are NaN, the others unchanged
    c2 = np.array([-6.0, np.nan, 0.0, np.inf])
    c1 = np.array([11.0, 1.0, -1.0, 1.0])
    c0 = np.array([-6.0, 1.0, 0.0, -np.inf])
    roots = real_roots(c2, c1, c0)
    assert_allclose(roots[0], [1.0, 2.0, 3.0], rtol=1e-12)
    assert_allclose(roots[2], [-1.0, 0.0, 1.0], atol=1e-12)
    assert np.isnan(roots[1]).all() and np.isnan(roots[3]).all()


def test_closed_form_equals_the_companion_matrix_where_it_is_trusted():
    # real_roots takes the closed form except where closed_form_roots is unsure; there it takes the
    # companion matrix's eigenvalues (numpy.roots's method).  Where it is trusted the two agree to a
    # few ulps, on the cubics of (A3) and (39) over the design's range and on random ones
    rng = np.random.default_rng(7)
    xi = np.geomspace(1e-3, 1.0, 400)
    eta, delta, theta = 0.1, rng.uniform(0.0, 5.0, 400), rng.uniform(0.0, 5.0, 400)
    sets = [(np.zeros(400), -(1.0 + 2.0 * eta * xi**2), eta * xi * delta),  # (A3), u = 1/k
            (-2.0 * xi * theta, -(1.0 - 4.0 * xi**2 - delta * theta), -2.0 * xi * delta),  # (39)
            tuple(rng.uniform(-50.0, 50.0, (3, 2000)))]
    trusted = 0
    for c2, c1, c0 in sets:
        closed, unsure = closed_form_roots(c2, c1, c0)
        ref = companion_roots(c2, c1, c0)
        ok = ~unsure
        trusted += ok.sum()
        a, b = np.sort(closed[ok], axis=1), np.sort(ref[ok], axis=1)
        assert (np.isnan(a) == np.isnan(b)).all()
        scale = np.nanmax(np.abs(b), axis=1, keepdims=True)
        assert np.nanmax(np.abs(a - b) / scale) <= 1e-13
        assert_allclose(real_roots(c2, c1, c0)[ok], a, rtol=1e-13, atol=1e-300)
    assert trusted > 2500  # the closed form is the common case


def test_near_double_roots_and_overflow_take_the_companion_matrix():
    # (u - 1)^2 (u + 2): a double root; coefficients near the float limit overflow the discriminant
    c2, c1, c0 = np.array([0.0, 1e120]), np.array([-3.0, 1.0]), np.array([2.0, 1.0])
    _, unsure = closed_form_roots(c2, c1, c0)
    assert unsure.all()
    assert_allclose(real_roots(c2, c1, c0), np.sort(companion_roots(c2, c1, c0), axis=1), rtol=1e-15)
    assert_allclose(real_roots(0.0, -3.0, 2.0), [-2.0, 1.0, 1.0], rtol=1e-7)

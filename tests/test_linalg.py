"""rfob_cli.numerics.linalg against scipy (independent implementations)."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from rfob_cli.numerics.linalg import expm, zoh


@pytest.mark.parametrize("seed", range(5))
def test_matrix_exponential_equals_scipy(seed):
    # the numpy-only expm against scipy's Pade expm, on matrices scaled as Ts * A of the models
    import scipy.linalg

    a = np.random.default_rng(seed).standard_normal((4, 4)) * 10.0 ** (seed - 2)
    assert_allclose(expm(a), scipy.linalg.expm(a), rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("k, d", [(6500.0, 2.0), (3e4, 0.0), (0.0, 15.0), (1e6, 50.0)])
def test_zoh_equals_scipy_cont2discrete(k, d):
    # a motor of 25 g on a spring-damper, current held over Ts = 0.1 ms
    import scipy.signal

    m, kf, ts = 0.025, 0.5, 1e-4
    a = np.array([[0.0, 1.0], [-k / m, -d / m]])
    b = np.array([[0.0], [kf / m]])
    phi, gam = zoh(a, b, ts)
    ref = scipy.signal.cont2discrete((a, b, np.eye(2), np.zeros((2, 1))), ts, method="zoh")
    assert_allclose(phi, ref[0], rtol=1e-11, atol=1e-15)
    assert_allclose(gam, ref[1], rtol=1e-11, atol=1e-18)


@pytest.mark.parametrize("m", [1, 3, 6, 9])
@pytest.mark.parametrize("n", [1, 2, 255, 256, 257, 1000, 4001])
def test_discrete_response_equals_the_recursion(m, n):
    """Block evaluation (powers by doubling, Toeplitz windows) against stepping x[k+1] = Phi x + Gamma u
    sample by sample, across block boundaries (L = 256)."""
    from rfob_cli.numerics.linalg import discrete_response

    rng = np.random.default_rng(1000 * m + n)
    phi = rng.standard_normal((m, m))
    phi *= 0.98 / max(abs(np.linalg.eigvals(phi)))
    gam, c, u = rng.standard_normal(m), rng.standard_normal(m), rng.standard_normal(n)
    x, y = np.zeros(m), np.empty(n)
    for k in range(n):
        y[k] = c @ x
        x = phi @ x + gam * u[k]
    assert_allclose(discrete_response(phi, gam, c, u), y, rtol=0, atol=1e-11 * max(1.0, np.max(np.abs(y))))


def test_discrete_response_of_a_jordan_block():
    """A triple pole (no diagonalisation involved): the step of (z - 0.9)^-3 from its closed form."""
    from rfob_cli.numerics.linalg import discrete_response

    phi = np.array([[0.9, 1.0, 0.0], [0.0, 0.9, 1.0], [0.0, 0.0, 0.9]])
    n = 600
    y = discrete_response(phi, np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]), np.ones(n))
    # impulse response h[k] = C(k-1, 2) 0.9^(k-3); the step is its running sum
    k = np.arange(n)
    h = np.where(k >= 3, (k - 1) * (k - 2) / 2.0 * 0.9 ** np.maximum(k - 3, 0), 0.0)
    assert_allclose(y, np.cumsum(h), rtol=1e-12, atol=1e-12)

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

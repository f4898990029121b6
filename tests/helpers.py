"""Shared test helpers (imported by the test modules; tests/ is on sys.path)."""

import numpy as np


def match_poles(actual, expected, rtol=1e-7, atol=1e-6):
    """Assert two pole sets are equal as multisets (greedy nearest matching)."""
    actual = list(np.asarray(actual, complex))
    expected = list(np.asarray(expected, complex))
    assert len(actual) == len(expected), (actual, expected)
    for z in expected:
        dist = [abs(a - z) for a in actual]
        i = int(np.argmin(dist))
        assert dist[i] <= atol + rtol * abs(z), f"pole {z} not found in {actual}"
        actual.pop(i)


def eigenvalues_with_error_bounds(A, safety=1e3):
    """Eigenvalues of A and a first-order error bound for each.

    The bound is ``safety * eps * ||A||_F * kappa_i`` with ``kappa_i =
    1 / |y_i^H x_i|`` the eigenvalue condition number (unit left and right
    eigenvectors): near-defective modes get a wide bound, well-conditioned
    ones a tight one.
    """
    import scipy.linalg

    w, vl, vr = scipy.linalg.eig(A, left=True, right=True)
    vl = vl / np.linalg.norm(vl, axis=0)
    vr = vr / np.linalg.norm(vr, axis=0)
    with np.errstate(divide="ignore"):
        kappa = 1.0 / np.abs(np.sum(vl.conj() * vr, axis=0))
    bound = safety * np.finfo(float).eps * np.linalg.norm(A) * kappa
    return w, bound


def match_poles_bounded(expected, A, rtol=1e-9):
    """Every expected pole matches a distinct eigenvalue of A within its bound."""
    w, bound = eigenvalues_with_error_bounds(A)
    remaining = list(range(len(w)))
    assert len(expected) == len(w), (expected, w)
    for z in np.asarray(expected, complex):
        # nearest eigenvalue among those whose bound covers z
        inside = [j for j in remaining if abs(w[j] - z) <= bound[j] + rtol * abs(z)]
        assert inside, f"pole {z} not within bound of eigenvalues {w} (bounds {bound})"
        remaining.remove(min(inside, key=lambda j: abs(w[j] - z)))

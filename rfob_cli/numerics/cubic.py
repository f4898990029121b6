"""Vectorised real roots of monic cubics.

The design of Sec. IV-C solves the cubics (A3) and (39) for ``k``, many at a
time when it searches ``xi``.  docs/paper-notes.md (misprint 3) advises a polynomial
root finder over Cardano's formulas in floating point; this module uses the
same method as :func:`numpy.roots` (eigenvalues of the companion matrix),
batched, decides which roots are real from the discriminant of (A1) (as
corrected in docs/paper-notes.md, misprint 3) rather than from the size of an imaginary part, and
polishes each real root with two Newton steps.
"""

from __future__ import annotations

import numpy as np


def discriminant(c2: np.ndarray, c1: np.ndarray, c0: np.ndarray) -> np.ndarray:
    """Discriminant (A1) of ``u^3 + c2 u^2 + c1 u + c0`` (``a3 = 1``).

    ``18 a3 a2 a1 a0 - 4 a2^3 a0 + a2^2 a1^2 - 4 a3 a1^3 - 27 a3^2 a0^2``;
    three real roots when it is >= 0.
    """
    return 18 * c2 * c1 * c0 - 4 * c2**3 * c0 + c2**2 * c1**2 - 4 * c1**3 - 27 * c0**2


def real_roots(c2: np.ndarray, c1: np.ndarray, c0: np.ndarray) -> np.ndarray:
    """Real roots of ``u^3 + c2 u^2 + c1 u + c0``, batched.

    Parameters
    ----------
    c2, c1, c0 : array_like
        Coefficients, broadcast to a common shape ``S``.

    Returns
    -------
    numpy.ndarray
        Shape ``S + (3,)``: the real roots in ascending order, NaN where a
        root is not real, and all NaN where a coefficient is not finite (a
        point without a design in a batched caller).
    """
    c2, c1, c0 = np.broadcast_arrays(
        np.asarray(c2, float), np.asarray(c1, float), np.asarray(c0, float)
    )
    shape = c2.shape
    c2, c1, c0 = c2.ravel(), c1.ravel(), c0.ravel()
    n = c2.size
    finite = np.isfinite(c2) & np.isfinite(c1) & np.isfinite(c0)
    comp = np.zeros((n, 3, 3))
    comp[:, 0, 0] = np.where(finite, -c2, 0.0)
    comp[:, 0, 1] = np.where(finite, -c1, 0.0)
    comp[:, 0, 2] = np.where(finite, -c0, 0.0)
    comp[:, 1, 0] = 1.0
    comp[:, 2, 1] = 1.0
    eig = np.linalg.eigvals(comp)
    three_real = discriminant(c2, c1, c0) >= 0.0
    # With one real root, it is the eigenvalue of smallest |imag|.
    order = np.argsort(np.abs(eig.imag), axis=1)
    roots = np.full((n, 3), np.nan)
    roots[three_real] = eig[three_real].real
    single = ~three_real
    first = np.take_along_axis(eig, order[:, :1], axis=1)[:, 0]
    roots[single, 0] = first[single].real
    def value(u: np.ndarray) -> np.ndarray:
        return ((u + c2[:, None]) * u + c1[:, None]) * u + c0[:, None]

    for _ in range(2):
        p = value(roots)
        dp = (3 * roots + 2 * c2[:, None]) * roots + c1[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            trial = roots - np.where(dp != 0.0, p / dp, 0.0)
            # Keep a Newton step only where it does not make things worse
            # (near a double root the derivative vanishes).
            better = np.abs(value(trial)) <= np.abs(p)
        roots = np.where(better, trial, roots)
    roots[~finite] = np.nan
    roots.sort(axis=1)  # NaN sorts last
    return roots.reshape(shape + (3,))

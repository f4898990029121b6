"""Vectorised real roots of monic cubics.

The design of Sec. IV-C solves the cubics (A3) and (39) for ``k``, many at a
time when it searches ``xi``.  docs/paper-notes.md (misprint 3) advises a polynomial
root finder over Cardano's formulas in floating point, whose trouble is near a
double root (and the sign of the discriminant there).  This module decides which
roots are real from the discriminant of (A1) (as corrected in docs/paper-notes.md,
misprint 3) rather than from the size of an imaginary part; it takes the closed
form (trigonometric for three real roots, Cardano for one) with a guarded Newton
step where that is safe, and the method of :func:`numpy.roots` (eigenvalues of
the companion matrix, batched) with two Newton steps for every row
:func:`closed_form_roots` flags: the discriminant's sign within rounding of its
terms, two roots within 1e-6 (a near-double root), or an overflow.  The two
agree to a few ulps elsewhere (tests/test_cubic.py); the eigenvalues cost ~15 k
instructions a cubic, the closed form a few hundred (``rfob design`` solves
~1,300 cubics at start-up).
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
    roots = np.full((c2.size, 3), np.nan)
    fin = np.flatnonzero(np.isfinite(c2) & np.isfinite(c1) & np.isfinite(c0))
    closed, unsure = closed_form_roots(c2[fin], c1[fin], c0[fin])
    roots[fin] = closed
    redo = fin[unsure]
    if redo.size:
        roots[redo] = companion_roots(c2[redo], c1[redo], c0[redo])
    roots.sort(axis=1)  # NaN sorts last
    return roots.reshape(shape + (3,))


def companion_roots(c2: np.ndarray, c1: np.ndarray, c0: np.ndarray) -> np.ndarray:
    """Real roots of finite cubics (1-D arrays) from the companion matrix's eigenvalues
    (:func:`numpy.roots`'s method, batched) polished by two guarded Newton steps;
    shape ``(n, 3)``, NaN-padded, unsorted."""
    n = c2.size
    comp = np.zeros((n, 3, 3))
    comp[:, 0, 0] = -c2
    comp[:, 0, 1] = -c1
    comp[:, 0, 2] = -c0
    comp[:, 1, 0] = 1.0
    comp[:, 2, 1] = 1.0
    eig = np.linalg.eigvals(comp)
    with np.errstate(over="ignore", invalid="ignore"):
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
    return roots


def closed_form_roots(c2, c1, c0) -> tuple[np.ndarray, np.ndarray]:
    """Real roots of ``u^3 + c2 u^2 + c1 u + c0`` (1-D arrays) as :func:`real_roots`, in closed form.

    Same realness rule (discriminant (A1) >= 0: three real roots, else one),
    closed-form roots (trigonometric / Cardano) polished with a guarded
    Newton step.  Returns ``(roots (n, 3), unsure)``: roots NaN-padded and
    *not* sorted; ``unsure`` flags rows where the discriminant's sign is
    within rounding (1e-12 of its terms), two real roots agree to 1e-6 (a
    near-double root), or a term overflows -- there the closed form is not
    to be trusted (:func:`real_roots` takes the companion matrix there, the
    sweep the scalar design).
    """
    # (A1) with a3 = 1; products instead of powers (faster).  Where it is
    # too small for its sign to be certain, ``near_double`` flags the row.
    with np.errstate(all="ignore"):  # an overflow makes the row unsure, never a warning
        return _closed_form(c2, c1, c0)


def _closed_form(c2, c1, c0):
    c2c1 = c2 * c1
    disc = 18.0 * c2c1 * c0 - 4.0 * (c2 * c2 * c2) * c0 + c2c1 * c2c1 - 4.0 * (c1 * c1 * c1) - 27.0 * (c0 * c0)
    three = disc >= 0.0
    sh = c2 / 3.0
    pp = c1 - c2 * sh  # depressed: t^3 + pp t + qq, u = t - c2/3
    qq = (2.0 * sh * sh - c1) * sh + c0
    n = c2.shape[0]
    roots = np.full((n, 3), np.nan)
    i3 = np.flatnonzero(three)
    i1 = np.flatnonzero(~three)
    with np.errstate(invalid="ignore", divide="ignore"):
        if i3.size:
            p3, q3, s3 = pp[i3], qq[i3], sh[i3]
            mm = 2.0 * np.sqrt(np.maximum(-p3, 0.0) / 3.0)
            arg = np.clip(np.where(mm > 0, 3.0 * q3 / (p3 * mm), 0.0), -1.0, 1.0)
            th = np.arccos(arg) / 3.0
            roots[i3, 0] = mm * np.cos(th) - s3
            roots[i3, 1] = mm * np.cos(th - 2.0 * np.pi / 3.0) - s3
            roots[i3, 2] = mm * np.cos(th + 2.0 * np.pi / 3.0) - s3
        if i1.size:
            p1, q1 = pp[i1], qq[i1]
            r = np.sqrt(np.maximum(q1 * q1 / 4.0 + p1 * p1 * p1 / 27.0, 0.0))
            a = -np.sign(q1) * np.cbrt(np.abs(q1) / 2.0 + r)
            a = np.where(a == 0.0, np.cbrt(-q1), a)
            roots[i1, 0] = np.where(a != 0.0, a - p1 / (3.0 * a), 0.0) - sh[i1]
    roots = newton_step(roots, c2[:, None], c1[:, None], c0[:, None])
    terms = (np.abs(18.0 * c2c1 * c0) + np.abs(4.0 * (c2 * c2 * c2) * c0) + c2c1 * c2c1
             + np.abs(4.0 * (c1 * c1 * c1)) + 27.0 * (c0 * c0))
    unsure = ~(np.abs(disc) > 1e-12 * terms) | close_roots(roots)  # NaN (overflow) is unsure too
    return roots, unsure | ~np.isfinite(terms) | (np.isnan(roots).sum(axis=1) != np.where(three, 0, 2))


def close_roots(roots: np.ndarray) -> np.ndarray:
    """Rows with two real roots within 1e-6 relative (a near-double root)."""
    close = np.zeros(roots.shape[0], bool)
    with np.errstate(invalid="ignore"):
        for i in range(roots.shape[1]):
            for j in range(i + 1, roots.shape[1]):
                a, b = roots[:, i], roots[:, j]
                close |= np.abs(a - b) <= 1e-6 * np.maximum(np.abs(a), np.abs(b))
    return close


def newton_step(u, b2, b1, b0):
    """One guarded Newton step (kept only where ``|f|`` does not grow).

    The closed-form roots are accurate to a few ulps away from double roots
    (which are flagged), so one step reaches the accuracy of the two steps
    :func:`real_roots` takes after the companion matrix's eigenvalues.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        fu = ((u + b2) * u + b1) * u + b0
        dp = (3.0 * u + 2.0 * b2) * u + b1
        trial = u - fu / dp
        ft = ((trial + b2) * trial + b1) * trial + b0
        return np.where(np.abs(ft) <= np.abs(fu), trial, u)

"""Small dense linear algebra, numpy only: the matrix exponential and the ZOH discretisation."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["expm", "zoh"]


def expm(a: np.ndarray) -> np.ndarray:
    """Matrix exponential of a small matrix: scaling and squaring of a
    20-term Taylor series (relative accuracy ~1e-15 for the well-scaled
    matrices of this package; scipy is not a runtime dependency).

    Examples
    --------
    >>> import numpy as np
    >>> float(np.round(expm(np.array([[0.0, 1.0], [-1.0, 0.0]]) * np.pi)[0, 0], 12))
    -1.0
    """
    a = np.asarray(a, dtype=np.float64)
    nrm = float(np.max(np.sum(np.abs(a), axis=1))) if a.size else 0.0
    s = max(0, int(math.ceil(math.log2(nrm / 0.25))) if nrm > 0.25 else 0)
    x = a / (2.0 ** s)
    term = np.eye(a.shape[0])
    out = term.copy()
    for i in range(1, 21):
        term = term @ x / i
        out = out + term
    for _ in range(s):
        out = out @ out
    return out


def zoh(a: np.ndarray, b: np.ndarray, sample_time_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation of ``x' = A x + B u`` for ``u`` held over each sample.

    Returns ``(Phi, Gamma)`` with ``x[k+1] = Phi x[k] + Gamma u[k]``, from the
    exponential of the augmented matrix ``[[A, B], [0, 0]] Ts``.
    """
    a = np.atleast_2d(np.asarray(a, dtype=np.float64))
    b = np.asarray(b, dtype=np.float64).reshape(a.shape[0], -1)
    n, m = b.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = a * sample_time_s
    aug[:n, n:] = b * sample_time_s
    e = expm(aug)
    return e[:n, :n], e[:n, n:]

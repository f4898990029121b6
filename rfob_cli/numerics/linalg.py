"""Small dense linear algebra, numpy only: the matrix exponential and the ZOH discretisation."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["expm", "zoh", "discrete_response"]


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


def discrete_response(phi: np.ndarray, gam: np.ndarray, c: np.ndarray, u, block: int = 256) -> np.ndarray:
    """Output ``y[k] = c x[k]`` of ``x[k+1] = Phi x[k] + Gamma u[k]`` from rest, for a SISO system.

    Evaluated in blocks of ``block`` samples: within a block
    ``y = H x0 + T u`` with ``H`` the rows ``c Phi^j`` and ``T`` the lower
    triangular Toeplitz matrix of the impulse response ``c Phi^(j-1) Gamma``;
    across blocks ``x0 <- Phi^L x0 + G u``.  Exact whatever the poles
    (repeated ones included: no diagonalisation), ``O(n block)`` operations,
    numpy only.

    Examples
    --------
    >>> import numpy as np
    >>> y = discrete_response(np.array([[0.5]]), np.array([1.0]), np.array([1.0]), np.ones(4))
    >>> y.tolist()  # x = 0, 1, 1.5, 1.75
    [0.0, 1.0, 1.5, 1.75]
    """
    phi = np.atleast_2d(np.asarray(phi, dtype=np.float64))
    gam = np.asarray(gam, dtype=np.float64).reshape(-1)
    c = np.asarray(c, dtype=np.float64).reshape(-1)
    u = np.asarray(u, dtype=np.float64).reshape(-1)
    n, m = u.size, phi.shape[0]
    L = max(1, min(block, n))
    # the powers Phi^j, j = 0..L-1, by doubling (log2 L batched products, not L small ones in Python)
    pw = np.empty((L, m, m))
    pw[0] = np.eye(m)
    k, pk = 1, phi
    while k < L:
        r = min(k, L - k)
        pw[k:k + r] = pw[:r] @ pk  # Phi^(j + k) = Phi^j Phi^k
        pk = pk @ pk
        k += r
    # H[j] = c Phi^j (j = 0..L-1), PL = Phi^L, G[:, j] = Phi^(L-1-j) Gamma
    H = c @ pw
    PL = pw[L - 1] @ phi
    G = (pw @ gam)[::-1].T
    h = np.concatenate([[0.0], H[:L - 1] @ gam])  # impulse response: h[0] = 0, h[j] = c Phi^(j-1) Gamma
    # T[i, j] = h[i - j] (i >= j, else 0): the windows of the reversed, zero-padded h, last first
    r = np.concatenate([np.zeros(L - 1), h])[::-1]
    T = np.ascontiguousarray(np.lib.stride_tricks.sliding_window_view(r, L)[::-1])
    y = np.empty(n)
    x = np.zeros(m)
    for start in range(0, n, L):
        uu = u[start:start + L]
        k = uu.size
        y[start:start + k] = H[:k] @ x + T[:k, :k] @ uu
        if k == L:
            x = PL @ x + G @ uu
    return y

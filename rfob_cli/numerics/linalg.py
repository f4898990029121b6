"""Small dense linear algebra, numpy only: the matrix exponential and the ZOH discretisation."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["expm", "zoh", "discrete_response", "ResponseStream"]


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
    numpy only.  :class:`ResponseStream` gives the same numbers a piece at a time.

    Examples
    --------
    >>> import numpy as np
    >>> y = discrete_response(np.array([[0.5]]), np.array([1.0]), np.array([1.0]), np.ones(4))
    >>> y.tolist()  # x = 0, 1, 1.5, 1.75
    [0.0, 1.0, 1.5, 1.75]
    """
    u = np.asarray(u, dtype=np.float64).reshape(-1)
    stream = ResponseStream(phi, gam, c, u.size, block)
    head = stream.response(u)
    return np.concatenate([head, stream.finish()]) if stream.held else head


class ResponseStream:
    """:func:`discrete_response` of an input of ``n`` samples given a piece at a time.

    The blocks are those of the whole input (``L = min(block, n)`` samples
    from sample 0), so the pieces' outputs, joined, equal
    ``discrete_response(phi, gam, c, u)`` bit for bit.

    Parameters
    ----------
    phi, gam, c : array_like
        The system, as for :func:`discrete_response`.
    n : int
        Length of the whole input.
    block : int
        Block length (default 256, that of :func:`discrete_response`).

    Examples
    --------
    >>> import numpy as np
    >>> s = ResponseStream(np.array([[0.5]]), np.array([1.0]), np.array([1.0]), 4, block=2)
    >>> s.response(np.ones(3)).tolist(), s.response(np.ones(1)).tolist(), s.finish().tolist()
    ([0.0, 1.0], [1.5, 1.75], [])
    """

    def __init__(self, phi, gam, c, n: int, block: int = 256) -> None:
        phi = np.atleast_2d(np.asarray(phi, dtype=np.float64))
        gam = np.asarray(gam, dtype=np.float64).reshape(-1)
        c = np.asarray(c, dtype=np.float64).reshape(-1)
        m = phi.shape[0]
        L = max(1, min(block, int(n)))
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
        self._H = c @ pw
        self._PL = pw[L - 1] @ phi
        self._G = (pw @ gam)[::-1].T
        h = np.concatenate([[0.0], self._H[:L - 1] @ gam])  # impulse response: h[0] = 0, h[j] = c Phi^(j-1) Gamma
        # T[i, j] = h[i - j] (i >= j, else 0): the windows of the reversed, zero-padded h, last first
        r = np.concatenate([np.zeros(L - 1), h])[::-1]
        self._T = np.ascontiguousarray(np.lib.stride_tricks.sliding_window_view(r, L)[::-1])
        self._L = L
        self._x = np.zeros(m)
        self._pending = np.empty(0)

    def response(self, u) -> np.ndarray:
        """The outputs of the next ``len(u)`` samples of the input.

        Samples after the last complete block are held back until it is
        complete: their outputs come with a later piece, or from
        :meth:`finish` when the input ends (:attr:`held` says how many
        wait).  The outputs returned, joined, are those of the samples given
        so far in order.
        """
        u = np.concatenate([self._pending, np.asarray(u, dtype=np.float64).reshape(-1)]) if self._pending.size \
            else np.asarray(u, dtype=np.float64).reshape(-1)
        L, H, T = self._L, self._H, self._T
        n = u.size - u.size % L
        y = np.empty(n)
        x = self._x
        for start in range(0, n, L):
            uu = u[start:start + L]
            k = uu.size
            y[start:start + k] = H[:k] @ x + T[:k, :k] @ uu
            if k == L:
                x = self._PL @ x + self._G @ uu
        self._x = x
        self._pending = u[n:].copy()
        return y

    def finish(self) -> np.ndarray:
        """The outputs of the samples held back (the input has ended)."""
        u, self._pending = self._pending, np.empty(0)
        if not u.size:
            return u
        y = self._H[:u.size] @ self._x + self._T[:u.size, :u.size] @ u
        return y

    @property
    def held(self) -> int:
        """Samples given whose outputs have not been returned yet."""
        return int(self._pending.size)

"""Discrete first-order filters, vectorised (used by the identification and the adaptive engine).

``recursive_filter`` is ``y_k = a y_{k-1} + x_k``; ``lowpass`` the
identification filter ``(lambda/(s + lambda))^n`` as cascaded sections of it.
Both run in numpy blocks (no Python loop over samples); the simulation
kernel has a C twin of ``lowpass`` (``rfob_lowpass``).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["recursive_filter", "recursive_filter_last", "lowpass", "lowpass_last", "block_plan"]


def recursive_filter(x: np.ndarray, a: float, y_init=0.0) -> np.ndarray:
    """``y_k = a y_{k-1} + x_k`` along axis 0, ``y_{-1} = y_init``.

    Evaluated with numpy in blocks of ``L`` samples: inside a block
    ``y = a^k cumsum(a^-k x)`` (``a^-L`` kept below ``e^500``), then the
    block-end values are carried forward.  The rounding error is that of the
    direct recursion times ``O(L eps)``.

    Parameters
    ----------
    x : ndarray, shape (n, ...)
    a : float
        In [0, 1].
    y_init : float or ndarray, shape x.shape[1:]

    Returns
    -------
    ndarray, shape x.shape
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 1:
        return recursive_filter_last(x[None, :], a, np.atleast_1d(y_init))[0]
    m = x.shape[1:]
    xt = np.ascontiguousarray(x.reshape(x.shape[0], -1).T)
    y0 = np.broadcast_to(np.asarray(y_init, dtype=np.float64), m).reshape(-1)
    return recursive_filter_last(xt, a, y0).T.reshape(x.shape)


def block_plan(n: int, a: float) -> tuple[int, np.ndarray, np.ndarray, float]:
    """Block length ``L`` and weights of :func:`recursive_filter` for ``n``
    samples and ``0 < a < 1``: ``(L, a^-k, a^k, a^L)``, ``k < L``.

    The C twins of the block evaluation (``rfob_lowpass_block``,
    ``rfob_rls_strided`` in the simulation kernel) take these very numbers, so
    that they repeat its arithmetic exactly.
    """
    la = -math.log(a)
    L = int(max(1, min(n, 4096, 500.0 / la)))
    k = np.arange(L, dtype=np.float64)
    return L, np.exp(la * k), np.exp(-la * k), math.exp(-la * L)


def recursive_filter_last(x: np.ndarray, a: float, y0: np.ndarray) -> np.ndarray:
    """:func:`recursive_filter` for ``x`` of shape (m, n), time last."""
    m, n = x.shape
    y0 = np.broadcast_to(np.asarray(y0, dtype=np.float64), (m,))
    if n == 0 or a == 0.0:
        return x.copy()
    if a == 1.0:
        return np.cumsum(x, axis=1) + y0[:, None]
    L, up, down, aL = block_plan(n, a)
    nb = -(-n // L)
    pad = nb * L - n
    if pad:
        x = np.concatenate([x, np.zeros((m, pad))], axis=1)
    local = x.reshape(m, nb, L) * up
    np.cumsum(local, axis=2, out=local)        # a^-k-weighted partial sums
    ends = local[:, :, -1] * down[-1]          # block-local y at each block end
    carry = np.empty((m, nb))
    c = np.array(y0, dtype=np.float64)
    for j in range(nb):
        carry[:, j] = c
        c = aL * c + ends[:, j]
    local += (a * carry)[:, :, None]           # y = a^k (sum + a y_in)
    local *= down
    return local.reshape(m, nb * L)[:, :n]


def lowpass(x: np.ndarray, cutoff_rad_s: float, sample_time_s: float, order: int,
            *, at_rest: bool = False) -> np.ndarray:
    """The identification filter ``(lambda/(s + lambda))^n`` along axis 0.

    Each section is ``y_k = e y_{k-1} + (1 - e) x_k``, ``e = exp(-lambda
    Ts)``, started at rest (``at_rest=True``: the identification, where a
    steady-state start would carry the first sample's noise through the
    whole filter transient) or at steady state on the first value of ``x``
    (a constant then passes unchanged).
    """
    x = np.asarray(x, dtype=np.float64)
    one = x.ndim == 1
    xt = np.ascontiguousarray((x[:, None] if one else x.reshape(x.shape[0], -1)).T)
    yt = lowpass_last(xt, cutoff_rad_s, sample_time_s, order, at_rest)
    return yt[0] if one else yt.T.reshape(x.shape)


def lowpass_last(xt: np.ndarray, cutoff_rad_s: float, sample_time_s: float, order: int,
                  at_rest: bool = False):
    e = math.exp(-cutoff_rad_s * sample_time_s)
    y = xt
    for _ in range(order):
        y0 = 0.0 if at_rest or not y.shape[1] else y[:, 0]
        y = recursive_filter_last((1.0 - e) * y, e, y0)
    return y

"""The regressors of eqs. (42) and (45), from a sampled position and current.

One implementation for ``rfob identify`` (a whole log) and the adaptive
engine (each episode of the running loop): the motor force ``u = K_Fn I``,
the central differences ``x''`` and ``x'`` of the position, the Coulomb
regressor ``sigma = tanh(x'/v_s)`` of a Savitzky-Golay velocity, ``x`` and
the constant.
"""

from __future__ import annotations

import numpy as np

__all__ = ["savgol_derivative_weights", "sigma_half_width", "channels", "CHANNELS"]

CHANNELS = ("u", "acceleration", "velocity", "sigma", "position", "one")
"""Columns of :func:`channels`."""


def savgol_derivative_weights(m: int) -> np.ndarray:
    """Weights ``w_1..w_m`` of the Savitzky-Golay first derivative.

    Least-squares cubic (quadratic for ``m = 1``) through ``2m + 1`` samples,
    differentiated at the centre: ``x'_k Ts = sum_j w_j (x_{k+j} - x_{k-j})``.
    Exact for cubics; the response is flat to ``O((omega m Ts)^4)`` (a plain
    difference over the same span falls as ``(omega m Ts)^2/6``).
    """
    j = np.arange(-m, m + 1, dtype=np.float64)
    order = min(3, 2 * m)
    vander = np.vander(j, order + 1, increasing=True)
    row = np.linalg.pinv(vander)[1]
    return row[m + 1:]


def sigma_half_width(window_s: float | None, sample_time_s: float, n: int | None = None) -> int:
    """Half-width ``m`` (samples) of the velocity inside ``sigma``.

    ``window_s`` None: ``m = 1`` (a central difference); otherwise the
    nearest ``m`` with ``2 m Ts = window_s``, at most ``(n - 1)/2`` when the
    log length ``n`` is given.
    """
    m = 1 if window_s is None else max(1, int(round(window_s / (2.0 * sample_time_s))))
    return m if n is None else min(m, max(1, (n - 1) // 2))


def channels(position_m: np.ndarray, current_a: np.ndarray, sample_time_s: float, thrust_n_per_a: float,
             half_width: int, coulomb_smoothing_m_per_s: float, current_hold: str = "zoh") -> np.ndarray:
    """``[u, x'', x', sigma, x, 1]`` per sample (columns :data:`CHANNELS`).

    ``u = K_Fn I`` with the current held over each sample (``"zoh"``: the
    mean of the two held values a central difference spans) or taken as
    sampled (``"sampled"``).  ``x''`` and ``x'`` are invalid in the first and
    last row; ``sigma`` uses a Savitzky-Golay derivative of half-width
    ``half_width``, shrinking centred differences within it of the ends.
    """
    x = position_m
    n = x.size
    ts = sample_time_s
    u = np.empty(n)
    if current_hold == "zoh":
        u[0] = current_a[0]
        u[1:] = 0.5 * (current_a[1:] + current_a[:-1])
    else:
        u[:] = current_a
    u *= thrust_n_per_a
    acc = np.zeros(n)
    vel = np.zeros(n)
    acc[1:-1] = (x[2:] - 2.0 * x[1:-1] + x[:-2]) / (ts * ts)
    vel[1:-1] = (x[2:] - x[:-2]) / (2.0 * ts)
    m = half_width
    vw = vel.copy()
    if n > 2 * m:
        w = savgol_derivative_weights(m)
        acc_v = np.zeros(n - 2 * m)
        for j in range(1, m + 1):
            acc_v += w[j - 1] * (x[m + j:n - m + j] - x[m - j:n - m - j])
        vw[m:n - m] = acc_v / ts
    for j in range(1, m):  # shrinking centred differences near the ends
        if j < n - j:
            vw[j] = (x[2 * j] - x[0]) / (2.0 * j * ts)
            vw[n - 1 - j] = (x[n - 1] - x[n - 1 - 2 * j]) / (2.0 * j * ts)
    sig = np.tanh(vw / coulomb_smoothing_m_per_s)
    return np.column_stack([u, acc, vel, sig, x, np.ones(n)])

"""The regressors of eqs. (42) and (45), from a sampled position and current.

One implementation for ``rfob identify`` (a whole log) and the adaptive
engine (each episode of the running loop): the motor force ``u = K_Fn I``,
the central differences ``x''`` and ``x'`` of the position, the Coulomb
regressor ``sigma = tanh(x'/v_s)`` of a Savitzky-Golay velocity, ``x`` and
the constant.
"""

from __future__ import annotations

import functools
import math

import numpy as np

__all__ = ["savgol_derivative_weights", "savgol_smooth", "sigma_half_width", "savgol_velocity", "channels",
           "sigma_channel",
           "CHANNELS",
           "position_noise_std", "velocity_noise_std", "noise_half_width", "corrected_sigma",
           "quantisation_step", "noisy_lattice",
           "SIGMA_NOISE_RATIO", "MAX_SIGMA_WINDOW_S", "LATTICE_SIGNIFICANCE"]

#: Largest velocity noise inside ``sigma``, as a fraction of ``v_s``
#: (:func:`noise_half_width`), with ``sigma`` corrected for it
#: (:func:`corrected_sigma`: the bias left is ``O(r^6)``).
SIGMA_NOISE_RATIO = 0.15
#: Longest Savitzky-Golay window ``2 m Ts`` :func:`noise_half_width` widens to [s].
MAX_SIGMA_WINDOW_S = 0.05
#: :func:`noisy_lattice`: the lattice's coherence must exceed this many times
#: the median coherence over all candidate quanta (the background of a position
#: on no lattice, about ``1.2/sqrt(n_eff)``: 6 times it is a false alarm below
#: ``1e-10`` per candidate).
LATTICE_SIGNIFICANCE = 6.0

CHANNELS = ("u", "acceleration", "velocity", "sigma", "position", "one")
"""Columns of :func:`channels`."""


def savgol_derivative_weights(m: int, order: int = 3) -> np.ndarray:
    """Weights ``w_1..w_m`` of the Savitzky-Golay first derivative.

    Least-squares polynomial of degree ``order`` (odd; at most ``2m``: a
    quadratic for ``m = 1``) through ``2m + 1`` samples, differentiated at
    the centre: ``x'_k Ts = sum_j w_j (x_{k+j} - x_{k-j})``.  The cubic
    (default) is exact for cubics and its response is flat to ``O((omega m
    Ts)^4)`` (a plain difference over the same span falls as ``(omega m
    Ts)^2/6``); degree 5 is flat to ``O((omega m Ts)^6)``, with more noise
    than the cubic over the same span.
    """
    return _savgol_row(m, order, 1)[m + 1:].copy()


@functools.lru_cache(maxsize=64)
def _savgol_row(m: int, order: int, derivative: int) -> np.ndarray:
    """Weights on ``x_{k-m}..x_{k+m}`` of the ``derivative``-th coefficient of
    the least-squares polynomial of degree ``min(order, 2m)`` (times ``Ts^d/d!``);
    read-only (cached)."""
    j = np.arange(-m, m + 1, dtype=np.float64)
    order = min(int(order), 2 * m)
    row = np.linalg.pinv(np.vander(j, order + 1, increasing=True))[derivative]
    row.flags.writeable = False
    return row


def savgol_smooth(position_m: np.ndarray, half_width: int, order: int = 5) -> np.ndarray:
    """Savitzky-Golay smoothing of degree ``order`` over ``+-half_width``
    samples (the centre value of the local polynomial); within
    ``half_width`` of the ends the samples are kept as they are.

    A position between the steps of a lattice, for re-quantising the motion
    (:func:`rfob_cli.identification.identify.identify`, "Convergence and
    uncertainty").
    """
    x = np.asarray(position_m, dtype=np.float64)
    m = int(half_width)
    out = x.copy()
    if x.size > 2 * m and m > 0:
        out[m:x.size - m] = np.convolve(x, _savgol_row(m, order, 0)[::-1], mode="valid")
    return out


def sigma_half_width(window_s: float | None, sample_time_s: float, n: int | None = None) -> int:
    """Half-width ``m`` (samples) of the velocity inside ``sigma``.

    ``window_s`` None: ``m = 1`` (a central difference); otherwise the
    nearest ``m`` with ``2 m Ts = window_s``, at most ``(n - 1)/2`` when the
    log length ``n`` is given.
    """
    m = 1 if window_s is None else max(1, int(round(window_s / (2.0 * sample_time_s))))
    return m if n is None else min(m, max(1, (n - 1) // 2))


def channels(position_m: np.ndarray, current_a: np.ndarray, sample_time_s: float, thrust_n_per_a: float,
             half_width: int, coulomb_smoothing_m_per_s: float, current_hold: str = "zoh",
             sigma_order: int = 3, sigma_noise_ratio: float = 0.0) -> np.ndarray:
    """``[u, x'', x', sigma, x, 1]`` per sample (columns :data:`CHANNELS`).

    ``u = K_Fn I`` with the current held over each sample (``"zoh"``: the
    mean of the two held values a central difference spans) or taken as
    sampled (``"sampled"``).  ``x''`` and ``x'`` are invalid in the first and
    last row; ``sigma`` uses a Savitzky-Golay derivative of half-width
    ``half_width`` and degree ``sigma_order``, shrinking centred differences
    within it of the ends, corrected for a velocity noise of
    ``sigma_noise_ratio`` times ``v_s`` (:func:`corrected_sigma`; 0: the
    plain ``tanh``).
    """
    x = position_m
    n = x.size
    ts = sample_time_s
    out = np.empty((n, len(CHANNELS)))  # filled column by column (no stacked temporaries)
    u, acc, vel, sig = out[:, 0], out[:, 1], out[:, 2], out[:, 3]
    if current_hold == "zoh":
        u[0] = current_a[0]
        u[1:] = 0.5 * (current_a[1:] + current_a[:-1])
    else:
        u[:] = current_a
    u *= thrust_n_per_a
    acc[[0, -1]] = 0.0
    vel[[0, -1]] = 0.0
    acc[1:-1] = (x[2:] - 2.0 * x[1:-1] + x[:-2]) / (ts * ts)
    vel[1:-1] = (x[2:] - x[:-2]) / (2.0 * ts)
    sigma_channel(x, ts, half_width, coulomb_smoothing_m_per_s, sigma_order, sigma_noise_ratio, out=sig)
    out[:, 4] = x
    out[:, 5] = 1.0
    return out


def sigma_channel(position_m: np.ndarray, sample_time_s: float, half_width: int,
                  coulomb_smoothing_m_per_s: float, sigma_order: int = 3, sigma_noise_ratio: float = 0.0,
                  out: np.ndarray | None = None) -> np.ndarray:
    """The ``sigma`` column of :func:`channels`: ``tanh(x'_w/v_s)`` of the
    Savitzky-Golay velocity (:func:`savgol_velocity`), corrected for a
    velocity noise of ``sigma_noise_ratio`` times ``v_s``
    (:func:`corrected_sigma`; 0: the plain ``tanh``).  ``out``: an array of
    the position's length to write it to (returned)."""
    vw = savgol_velocity(position_m, sample_time_s, half_width, sigma_order)
    vw /= coulomb_smoothing_m_per_s
    out = np.tanh(vw, out=vw if out is None else out)
    if sigma_noise_ratio > 0.0:
        corrected_sigma(out, sigma_noise_ratio, out=out)
    return out


def savgol_velocity(position_m: np.ndarray, sample_time_s: float, half_width: int,
                    order: int = 3) -> np.ndarray:
    """Savitzky-Golay velocity ``x'_w`` of half-width ``m`` and degree ``order``
    (the velocity inside ``sigma``).

    ``x'_w,k Ts = sum_j w_j (x_{k+j} - x_{k-j})``
    (:func:`savgol_derivative_weights`) where the stencil fits, shrinking
    centred differences within ``m`` of the ends, 0 at the first and last
    sample.
    """
    x = np.asarray(position_m, dtype=np.float64)
    n = x.size
    ts = sample_time_s
    m = half_width
    vw = np.zeros(n)
    vw[1:-1] = (x[2:] - x[:-2]) / (2.0 * ts)
    if n > 2 * m:
        w = savgol_derivative_weights(m, order)
        acc_v = np.zeros(n - 2 * m)
        term = np.empty(n - 2 * m)
        for j in range(1, m + 1):  # acc_v += w_j (x_{k+j} - x_{k-j}), in place
            np.subtract(x[m + j:n - m + j], x[m - j:n - m - j], out=term)
            term *= w[j - 1]
            acc_v += term
        np.divide(acc_v, ts, out=vw[m:n - m])
    for j in range(1, m):  # shrinking centred differences near the ends
        if j < n - j:
            vw[j] = (x[2 * j] - x[0]) / (2.0 * j * ts)
            vw[n - 1 - j] = (x[n - 1] - x[n - 1 - 2 * j]) / (2.0 * j * ts)
    return vw


def position_noise_std(position_m: np.ndarray) -> float:
    """Standard deviation of the position noise [m], from fourth differences.

    ``Delta^4 x_k = x_{k+2} - 4 x_{k+1} + 6 x_k - 4 x_{k-1} + x_{k-2}``
    removes any motion that is smooth on the scale of a few samples (a
    cubic exactly) and multiplies white noise of standard deviation ``s`` by
    ``sqrt(70)``; its RMS over all but the largest 0.5 % of the values
    (those of impacts) is taken.  The RMS, not the median: quantisation to
    ``q`` on a slow axis gives mostly zero differences and a few of ``q``,
    whose median is 0 but whose RMS is about that of ``q/sqrt(12)`` noise.
    """
    x = np.asarray(position_m, dtype=np.float64)
    if x.size < 5:
        return 0.0
    d4 = np.abs(x[4:] - 4.0 * x[3:-1] + 6.0 * x[2:-2] - 4.0 * x[1:-3] + x[:-4])
    keep = d4[d4 <= np.percentile(d4, 99.5)]
    return math.sqrt(float(np.mean(keep * keep)) / 70.0) if keep.size else 0.0


def velocity_noise_std(position_noise_m: float, sample_time_s: float, half_width: int,
                       order: int = 3) -> float:
    """Standard deviation of :func:`savgol_velocity` of degree ``order`` for
    white position noise [m/s]: ``s_x sqrt(2 sum w_j^2) / Ts``."""
    w = savgol_derivative_weights(half_width, order)
    return float(position_noise_m * math.sqrt(2.0 * float(np.sum(w * w))) / sample_time_s)


def noise_half_width(half_width: int, position_noise_m: float, sample_time_s: float,
                     coulomb_smoothing_m_per_s: float, n: int | None = None, order: int = 3,
                     ratio: float = SIGMA_NOISE_RATIO) -> int:
    """Half-width of the velocity inside ``sigma`` for a noisy position.

    The smallest ``m >= half_width`` whose velocity noise
    (:func:`velocity_noise_std`) is at most :data:`SIGMA_NOISE_RATIO` times
    ``v_s``; at most :data:`MAX_SIGMA_WINDOW_S` wide (and ``(n - 1)/2``).
    ``sigma = tanh(x'/v_s)`` is steep near a reversal: velocity noise of
    ``s_v`` attenuates its mean there (by ``~tanh'' s_v^2/2``), and the
    friction left over correlates with the velocity -- fake damping in
    contact, where the velocity stays near ``v_s``.  A wider window trades
    this for the (much smaller, ``O((omega m Ts)^4)``) distortion of the
    cubic fit.  Noise-free logs keep ``half_width``.
    """
    m = max(1, int(half_width))
    top = max(m, int(round(MAX_SIGMA_WINDOW_S / (2.0 * sample_time_s))))
    if n is not None:
        top = min(top, max(1, (n - 1) // 2))
    target = ratio * coulomb_smoothing_m_per_s
    while m < top and velocity_noise_std(position_noise_m, sample_time_s, m, order) > target:
        m += max(1, m // 8)
    return min(m, top)


def corrected_sigma(sigma: np.ndarray, noise_ratio: float, out: np.ndarray | None = None) -> np.ndarray:
    """``sigma = tanh(z)`` corrected for Gaussian noise of standard deviation
    ``r = noise_ratio`` in ``z = x'_w/v_s`` (errors in variables).

    With ``w = z + e``, ``e ~ N(0, r^2)``: ``E[g(w)] = g(z) + r^2/2 g^(2)(z) +
    r^4/8 g^(4)(z) + ...`` (the Gaussian smoothing ``exp(r^2 D^2/2)``), so
    ``h = g - r^2/2 g^(2) + r^4/8 g^(4)`` has ``E[h(w)] = g(z) + O(r^6)``.  For
    ``g = tanh`` (``t = tanh``, ``s = 1 - t^2``): ``g^(2) = -2 t s`` and
    ``g^(4) = 8 t s (3 s - 1)``, i.e. ``h = t + r^2 t s + r^4 t s (3 s - 1)``.
    Without it the mean slope of ``sigma`` at ``z = 0`` is ``1 - r^2 + ...``
    times the true one, an error that the contact regression takes for
    damping (:mod:`rfob_cli.identification.identify`, "Coulomb friction
    under noise").
    """
    t = np.asarray(sigma, dtype=np.float64)
    r2 = float(noise_ratio) ** 2
    s = 1.0 - t * t
    corr = t * s * (r2 + r2 * r2 * (3.0 * s - 1.0))
    if out is None:
        return t + corr
    np.add(t, corr, out=out)
    return out


def quantisation_step(position_m: np.ndarray, rtol: float = 0.05) -> float:
    """The quantum ``q`` [m] of a position logged on a lattice (an encoder's
    counts times its resolution); 0 when it is not on one.

    ``q`` is the median of the nonzero steps between consecutive samples
    within a factor 1.5 of the smallest one; the log is on the lattice when
    every nonzero step is an integer multiple of ``q`` within ``rtol``
    (rounding of a decimal log) and at least 1 % of the steps are nonzero.
    Additive noise on the quantised position, or none, gives 0: its steps
    are multiples of no quantum.
    """
    x = np.asarray(position_m, dtype=np.float64)
    if x.size < 3:
        return 0.0
    d = np.abs(np.diff(x))
    tiny = 1e-9 * float(np.max(np.abs(x)))
    moving = d[d > tiny]
    if moving.size < max(10, d.size // 100):
        return 0.0
    q0 = float(np.min(moving))
    q = float(np.median(moving[moving < 1.5 * q0]))
    k = moving / q
    if float(np.max(np.abs(k - np.round(k)))) > rtol:
        return 0.0
    return q


def noisy_lattice(position_m: np.ndarray, min_quantum_m: float, max_noise_m: float | None = None,
                  span: int = 20, max_bins: int = 1 << 20) -> tuple[float, float]:
    """Quantum ``q`` and noise ``s`` [m] of a position logged as a lattice
    plus noise, ``y = Q(x) + e`` (``Q`` rounds to multiples of ``q`` plus an
    offset, ``e`` white); ``(0, 0)`` when the log shows no such lattice.

    :func:`quantisation_step` finds an exact lattice; noise added after the
    quantiser (the simulation's sensor model) hides it from the steps, not
    from the values: their characteristic function at the lattice frequency,
    ``C(f) = |sum_k w_k exp(2 pi i f y_k)| / sum_k w_k``, is ``exp(-2 pi^2
    s^2 f^2)`` at ``f = 1/q`` for Gaussian ``e`` whatever the motion, so
    ``s = q sqrt(2 ln(1/C))/(2 pi)``; a position on no lattice has only a
    background of order ``1/sqrt(n)``.  The weights ``w_k = |y_{k+L} -
    y_{k-L}|`` (``L = span``; independent of ``e_k``) count the path
    travelled, so a continuous motion contributes ``~1/(2 pi f)`` per
    reversal only and a standstill (noise about one point, which looks like
    one lattice point) next to nothing.  ``C`` is evaluated for every
    ``q`` from ``min_quantum_m`` to the range over 200 at once, as the FFT of
    the weighted histogram of the positions (bins of ``q_min/4``, at most
    ``max_bins``), its largest peak refined (parabola) and re-evaluated
    exactly on at most ``2^18`` samples.  Accepted when ``C(1/q)`` exceeds
    :data:`LATTICE_SIGNIFICANCE` times the median over the candidates and
    ``C(1/(2q))`` does not (a lattice has no coherence at half its
    frequency; the low-frequency lobe of the position's own distribution,
    which decays smoothly, has more), no stretch of the log holds more than
    half of it (a stretch at constant speed is sampled evenly: a lattice of
    ``v Ts`` there only), and ``s`` is at most ``max_noise_m`` (the noise
    the fourth differences see, which include the noise about the lattice
    in full).  Detects ``s`` up to about ``0.4 q`` on 43000 samples (``C =
    0.04``, the background 0.006), ``0.5 q`` on 2e6; beyond, ``(0, 0)``.
    """
    x = np.asarray(position_m, dtype=np.float64)
    n = x.size
    L = max(1, int(span))
    if n < 4 * L + 64 or not min_quantum_m > 0.0:
        return 0.0, 0.0
    lo = float(np.min(x))
    width = float(np.max(x)) - lo
    q_max = width / 200.0
    h = max(0.25 * min_quantum_m, width / (max_bins - 1))
    if not (math.isfinite(width) and 4.0 * h < q_max):
        return 0.0, 0.0
    xs = x[L:n - L]
    w = np.abs(x[2 * L:] - x[:n - 2 * L])
    total = float(np.sum(w))
    if not total > 0.0:
        return 0.0, 0.0
    idx = xs - lo
    idx /= h
    hist = np.bincount(idx.astype(np.intp), weights=w)
    del idx
    nfft = 1 << int(math.ceil(math.log2(2 * hist.size)))
    c = np.abs(np.fft.rfft(hist, nfft))
    del hist
    c /= total
    df = 1.0 / (nfft * h)                          # frequency step [1/m]
    k0, k1 = int(math.ceil(1.0 / (q_max * df))), int(1.0 / (4.0 * h * df))
    if k1 - k0 < 16:
        return 0.0, 0.0
    band = c[k0:k1 + 1]
    j = int(np.argmax(band))
    background = float(np.median(band))
    kk = k0 + j
    if 0 < kk < c.size - 1:  # parabola through the peak and its neighbours
        a, b, d = c[kk - 1], c[kk], c[kk + 1]
        den = a - 2.0 * b + d
        kk = kk + (0.5 * (a - d) / den if den < 0.0 else 0.0)
    f = kk * df
    step = max(1, xs.size >> 18)
    xs, w = xs[::step], w[::step]
    ws = float(np.sum(w))

    def phasors(freq: float) -> np.ndarray:
        return w * np.exp(2j * math.pi * freq * xs)

    ph = phasors(f)
    c1 = float(abs(np.sum(ph))) / ws
    c_half = float(abs(np.sum(phasors(0.5 * f)))) / ws
    # the share of the coherence from the largest of 16 stretches of the log:
    # a lattice is everywhere the position moves, a stretch at constant speed
    # (samples evenly spaced by v Ts) in one place only
    chunk = max(float(abs(np.sum(part))) for part in np.array_split(ph, 16)) / ws
    threshold = LATTICE_SIGNIFICANCE * background
    if not (c1 > threshold and c_half < threshold and chunk <= 0.5 * c1):
        return 0.0, 0.0
    q = 1.0 / f
    s = q * math.sqrt(2.0 * math.log(1.0 / min(c1, 1.0))) / (2.0 * math.pi)
    if max_noise_m is not None and s > max_noise_m:
        return 0.0, 0.0
    return q, s

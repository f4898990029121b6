"""Frequency responses of a force loop: the loop gain at the plant input and ``F_ref -> F``.

For the Bode and Nyquist plots of ``rfob stability --plot`` (the plots draw
this result and compute nothing).  The loop gain ``L`` is that of the
margins (:func:`rfob_cli.analysis.sampled.continuous_margins` and
:attr:`rfob_cli.analysis.sampled.SampledLoop.margins`): the loop broken at
the plant input, negative-feedback convention, so that ``1 + L`` is the
return difference; continuous with the velocity filter, and sampled
(``z = exp(j w Ts)``, up to the Nyquist frequency).  ``F_ref -> F`` is the
true force ``F = D x' + K x`` of the continuous loop with ``g_v``.
"""

from __future__ import annotations

import math


import numpy as np

from rfob_cli.loop.blockdiagram import force_loop, open_loop_at_plant_input
from rfob_cli.loop.model import Loop
from rfob_cli.numerics.margins import Margins
from rfob_cli.records import frozen

__all__ = ["FrequencyResponse", "frequency_response"]


@frozen
class FrequencyResponse:
    """Frequency responses of one loop (arrays over ``w_rad_s``).

    Attributes
    ----------
    w_rad_s : ndarray
        Frequencies [rad/s], log-spaced.
    loop_gain : ndarray of complex
        ``L(j w)`` of the continuous loop with ``g_v``, broken at the plant input.
    closed_loop : ndarray of complex
        ``F/F_ref (j w)`` of the continuous loop with ``g_v``.
    w_sampled_rad_s : ndarray
        Frequencies of the sampled loop gain (up to the Nyquist frequency ``pi/Ts``).
    loop_gain_sampled : ndarray of complex
        ``L(exp(j w Ts))`` of the sampled loop.
    margins, margins_sampled : Margins
        The margins of the two loop gains (as ``rfob stability`` reports them).
    sample_time_s : float
    """

    w_rad_s: np.ndarray
    loop_gain: np.ndarray
    closed_loop: np.ndarray
    w_sampled_rad_s: np.ndarray
    loop_gain_sampled: np.ndarray
    margins: Margins
    margins_sampled: Margins
    sample_time_s: float


def _response(a, b, c, d, s: np.ndarray) -> np.ndarray:
    n = a.shape[0]
    m = s[:, None, None] * np.eye(n)[None] - a[None]
    with np.errstate(all="ignore"):
        x = np.linalg.solve(m, np.broadcast_to(np.asarray(b, complex).reshape(1, n, 1), (s.size, n, 1)))
    return x[:, :, 0] @ np.asarray(c).reshape(n) + float(np.asarray(d).ravel()[0])


def frequency_response(loop: Loop, *, points: int = 2000) -> FrequencyResponse:
    """``L`` and ``F_ref -> F`` of the continuous loop with ``g_v``, and ``L`` of the sampled loop.

    The grid spans three decades either side of the loop's poles (at most to
    1e7 rad/s); the sampled response stops at the Nyquist frequency.

    Examples
    --------
    >>> from rfob_cli import design, frequency_response
    >>> fr = frequency_response(design(objective="paper").loop)
    >>> bool(abs(fr.closed_loop[0]) > 0.999), bool(fr.w_sampled_rad_s[-1] < 3.1416e4)
    (True, True)
    """
    from rfob_cli.analysis.sampled import continuous_margins, sampled_loop

    ol = open_loop_at_plant_input(loop)
    cl = force_loop(loop)
    poles = np.concatenate([np.linalg.eigvals(ol.A), np.linalg.eigvals(cl.A)])
    mags = np.abs(poles[np.abs(poles) > 0])
    lo = 1e-3 * float(mags.min()) if mags.size else 1e-2
    hi = min(1e3 * float(mags.max()) if mags.size else 1e4, 1e7)
    w = np.geomspace(lo, hi, points)
    c_force = np.zeros(len(cl.states))
    for name, gain in (("x", loop.k_env_n_per_m), ("v", loop.d_env_n_s_per_m)):
        if name in cl.states:
            c_force[cl.states.index(name)] = gain
    sl = sampled_loop(loop)
    ts = sl.sample_time_s
    ws = w[w < math.pi / ts * (1.0 - 1e-9)]
    ao, bo, co, do = sl.open_loop
    return FrequencyResponse(
        w_rad_s=w,
        loop_gain=_response(ol.A, ol.B, ol.C, ol.D, 1j * w),
        closed_loop=_response(cl.A, cl.B, c_force, 0.0, 1j * w),
        w_sampled_rad_s=ws,
        loop_gain_sampled=_response(ao, bo, co, do, np.exp(1j * ws * ts)),
        margins=continuous_margins(loop),
        margins_sampled=sl.margins,
        sample_time_s=ts,
    )

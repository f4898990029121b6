"""Robustness of the DOB: sensitivity and co-sensitivity, eqs. (1)-(5), Fig. 2.

With the velocity filter ``g_v`` (eq. (2)), ``L_DOB = alpha g_v g_DOB /
(s (s + g_v))`` and, with ``g_v = kappa g_DOB`` (eq. (3)),

    T_Sen   = s (s + g_v) / (s^2 + g_v s + alpha g_v g_DOB)
    T_CoSen = alpha g_v g_DOB / (s^2 + g_v s + alpha g_v g_DOB)

a second-order pair with ``w_n = sqrt(alpha g_v g_DOB) = sqrt(alpha kappa)
g_DOB`` and ``xi = 0.5 sqrt(kappa / alpha) = 0.5 sqrt(g_v / (alpha
g_DOB))`` (eq. (4)).  Closed forms used here (``y = (w / w_n)^2``):

* co-sensitivity: a peak above 0 dB exists iff ``xi < 1/sqrt(2)``, i.e. iff
  (5) ``alpha g_DOB <= g_v/2`` fails; it is ``1 / (2 xi sqrt(1 - xi^2))`` at
  ``w = w_n sqrt(1 - 2 xi^2)``; otherwise the maximum is 0 dB at ``w = 0``.
  Bandwidth (-3 dB): ``w_n sqrt(1 - 2 xi^2 + sqrt(4 xi^4 - 4 xi^2 + 2))``.
* sensitivity: ``|T_Sen|^2 = y (y + 4 xi^2) / ((1 - y)^2 + 4 xi^2 y)``; its
  derivative vanishes at ``y* = (1 + sqrt(1 + 8 xi^2)) / 2`` and ``|T_Sen|^2 - 1
  = (2y - 1) / ((1 - y)^2 + 4 xi^2 y) > 0`` there: with a finite ``g_v`` the
  sensitivity always peaks above 0 dB (Bode's integral, relative degree 2),
  and the peak grows as ``alpha g_DOB`` grows (Fig. 2).

At ``xi = 0.707`` (the paper's rounding of ``1/sqrt(2)``) the co-sensitivity
peak is ``< 1e-6`` dB: "no peak" to the precision the paper uses.

With ideal velocity (eq. (1)) ``L_DOB = alpha g_DOB / s``: ``T_Sen = s/(s +
alpha g_DOB)`` and ``T_CoSen = alpha g_DOB / (s + alpha g_DOB)`` have no peak
(sup 0 dB, at ``w -> inf`` and ``w = 0``) and the bandwidth is ``alpha g_DOB``;
``xi`` is then undefined (None).
"""

from __future__ import annotations

import math


import numpy as np

from rfob_cli.loop.constraints import dob_bandwidth

from rfob_cli.loop.validation import ParameterError, limited
from rfob_cli.records import frozen

MAX_FREQUENCY_POINTS = 1_000_000


@frozen
class SensitivityResult:
    """DOB sensitivity and co-sensitivity of eq. (2)/(3) (eq. (1) if ideal).

    Attributes
    ----------
    alpha, g_dob : float
        Inertia ratio and DOB cut-off [rad/s].
    gv : float or None
        Velocity-filter cut-off [rad/s]; None for ideal velocity (eq. (1)).
    alpha_g : float
        ``alpha g_DOB`` [rad/s].
    kappa : float or None
        ``g_v / g_DOB`` (eq. (3)).
    wn : float
        ``sqrt(alpha kappa) g_DOB`` [rad/s] (eq. (4)); ``alpha g_DOB`` if ideal.
    xi : float or None
        ``0.5 sqrt(kappa / alpha)`` (eq. (4)).
    bound_5_holds : bool
        ``alpha g_DOB <= g_v/2`` (eq. (5)), i.e. ``xi >= 1/sqrt(2)``; True
        for ideal velocity.
    sensitivity_peak_db, sensitivity_peak_frequency : float
        Max of ``|T_Sen(jw)|`` [dB] and where [rad/s] (``inf`` if ideal).
    cosensitivity_peak_db, cosensitivity_peak_frequency : float
        Max of ``|T_CoSen(jw)|`` [dB] and where [rad/s] (0 dB at 0 rad/s
        when there is no resonant peak).
    cosensitivity_bandwidth : float
        -3 dB frequency of ``T_CoSen`` [rad/s].
    frequencies : numpy.ndarray
        Frequency grid [rad/s].
    sensitivity_db, cosensitivity_db : numpy.ndarray
        ``20 log10 |T(jw)|`` on the grid [dB].
    """

    alpha: float
    g_dob: float
    gv: float | None
    alpha_g: float
    kappa: float | None
    wn: float
    xi: float | None
    bound_5_holds: bool
    sensitivity_peak_db: float
    sensitivity_peak_frequency: float
    cosensitivity_peak_db: float
    cosensitivity_peak_frequency: float
    cosensitivity_bandwidth: float
    frequencies: np.ndarray
    sensitivity_db: np.ndarray
    cosensitivity_db: np.ndarray


def _db(x: float | np.ndarray):
    return 20.0 * np.log10(x)


def frequency_grid(alpha_g: float, gv: float | None, n: int = 600) -> np.ndarray:
    """Log-spaced grid covering two decades either side of the corners [rad/s]."""
    lo = min(alpha_g, gv or alpha_g) / 100.0
    hi = max(alpha_g, gv or alpha_g) * 100.0
    return np.geomspace(lo, hi, n)


def dob_sensitivity(
    alpha: float,
    g_dob: float,
    gv: float | None = 1000.0,
    frequencies=None,
    *,
    n_points: int = 600,
) -> SensitivityResult:
    """Sensitivity and co-sensitivity of the DOB (eq. (2)-(4); (1) with ``gv=None``).

    Parameters
    ----------
    alpha : float
        ``alpha = M_mn K_F / (M_m K_Fn)``, > 0.
    g_dob : float
        DOB cut-off [rad/s], > 0.
    gv : float or None
        Velocity-filter cut-off [rad/s] (default 1000, Table I); None for
        ideal velocity.
    frequencies : array_like, optional
        Grid [rad/s], each > 0; default :func:`frequency_grid`.
    n_points : int
        Size of the default grid.

    Raises
    ------
    ParameterError
        A value is zero, negative, NaN or infinite, or the grid is bad.
    """
    alpha = limited("alpha", alpha)
    g_dob = limited("g_dob", g_dob)
    if gv is not None:
        gv = limited("gv", gv)
    ag = alpha * g_dob
    if frequencies is None:
        if not isinstance(n_points, int) or not 2 <= n_points <= MAX_FREQUENCY_POINTS:
            raise ParameterError("n_points", f"must be an integer in [2, {MAX_FREQUENCY_POINTS}], got {n_points!r}")
        w = frequency_grid(ag, gv, n_points)
    else:
        w = np.atleast_1d(np.asarray(frequencies, dtype=float))
        if w.ndim != 1 or w.size == 0 or w.size > MAX_FREQUENCY_POINTS:
            raise ParameterError("frequencies", f"must be a 1-D grid of 1..{MAX_FREQUENCY_POINTS} values")
        if not np.all(np.isfinite(w) & (w > 0.0)):
            raise ParameterError("frequencies", "must be finite numbers > 0 rad/s")
    s = 1j * w
    if gv is None:
        sen = s / (s + ag)
        co = ag / (s + ag)
        return SensitivityResult(
            alpha, g_dob, None, ag, None, ag, None, True,
            0.0, math.inf, 0.0, 0.0, ag, w, _db(np.abs(sen)), _db(np.abs(co)),
        )
    kappa = gv / g_dob
    wn2 = alpha * gv * g_dob
    wn = math.sqrt(wn2)
    xi = 0.5 * math.sqrt(kappa / alpha)  # (4)
    den = s * s + gv * s + wn2
    sen = s * (s + gv) / den
    co = wn2 / den
    # co-sensitivity peak: only when 1 - 2 xi^2 > 0 <=> 2 alpha g_DOB > g_v
    if 2.0 * ag > gv:
        co_peak = 1.0 / (2.0 * xi * math.sqrt(1.0 - xi * xi))
        co_w = wn * math.sqrt(1.0 - 2.0 * xi * xi)
    else:
        co_peak, co_w = 1.0, 0.0
    x2 = xi * xi
    # (w_bw/w_n)^2 = a + sqrt(a^2 + 1), a = 1 - 2 xi^2; written without
    # cancellation for large xi (a << 0).
    a = 1.0 - 2.0 * x2
    root = math.hypot(a, 1.0)
    bw = wn * math.sqrt(a + root if a >= 0.0 else 1.0 / (root - a))
    y = (1.0 + math.sqrt(1.0 + 8.0 * x2)) / 2.0
    s_peak = math.sqrt(y * (y + 4.0 * x2) / ((1.0 - y) ** 2 + 4.0 * x2 * y))
    return SensitivityResult(
        alpha=alpha,
        g_dob=g_dob,
        gv=gv,
        alpha_g=ag,
        kappa=kappa,
        wn=wn,
        xi=xi,
        bound_5_holds=dob_bandwidth(ag, gv).ok,  # the verdict of constraint (5) itself
        sensitivity_peak_db=float(_db(s_peak)),
        sensitivity_peak_frequency=wn * math.sqrt(y),
        cosensitivity_peak_db=float(_db(co_peak)),
        cosensitivity_peak_frequency=co_w,
        cosensitivity_bandwidth=bw,
        frequencies=w,
        sensitivity_db=_db(np.abs(sen)),
        cosensitivity_db=_db(np.abs(co)),
    )


def sensitivity_family(
    alpha_g_values,
    *,
    alpha: float = 1.0,
    gv: float | None = 1000.0,
    frequencies=None,
    n_points: int = 600,
) -> tuple[SensitivityResult, ...]:
    """:func:`dob_sensitivity` for several ``alpha g_DOB`` on one grid (Fig. 2).

    ``g_DOB = alpha_g / alpha`` for each value.  The default grid covers all.

    Examples
    --------
    >>> from rfob_cli import sensitivity
    >>> r, = sensitivity([500.0], gv=1000.0)
    >>> r.bound_5_holds, round(r.xi, 5)
    (True, 0.70711)
    """
    vals = np.atleast_1d(np.asarray(alpha_g_values, dtype=float))
    if vals.ndim != 1 or vals.size == 0:
        raise ParameterError("alpha_g", "must be a non-empty list of values [rad/s]")
    for v in vals:
        limited("alpha_g", v)
    alpha = limited("alpha", alpha)
    if frequencies is None:
        lo = frequency_grid(float(vals.min()), gv, 2)[0]
        hi = frequency_grid(float(vals.max()), gv, 2)[-1]
        frequencies = np.geomspace(lo, hi, n_points)
    return tuple(dob_sensitivity(alpha, float(v) / alpha, gv, frequencies) for v in vals)

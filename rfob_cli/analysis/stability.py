"""Stability of the force loop as given: critical force gain, root loci, zeros.

Sec. III of the paper, eqs. (7)-(10), Fig. 7.  The loop of Fig. 4 with any
``alpha``, ``beta``, ``g_DOB``, ``g_RFOB``, ``C_f`` and environment; the
velocity filter ``g_v`` is in the loop by default (``ideal_velocity=True``
gives the paper's eqs. (8)-(10)).

Characteristic polynomial
-------------------------
Eliminating the blocks of Fig. 1, 3, 4 (plant, velocity measurement ``G(s)``,
DOB, RFOB, controller) gives the open loop ``L(s) = C_f N(s) / D(s)`` with::

    D(s) = s (s + g_R) [ (M s^2 + D s + K)(s + g_v) + alpha M g_D g_v s ]
    N(s) = g_R M_hat (s + g_D) [ (beta (s + g_v) - alpha g_v) M s^2
                                 + beta (D s + K)(s + g_v) ]

and the closed-loop characteristic polynomial ``P(s) = D(s) + C_f N(s)``
(:func:`loop_polynomials`).  With ideal velocity (``G = 1``) the factors
``(s + g_v)`` drop and ``N`` becomes ``g_R (M_mn / K_Fn) (s + g_D) phi(s)``
of eq. (8) (``M_hat beta = M_mn K_F_hat / K_Fn``); with ``alpha = beta`` it is
eq. (9), and with ``g_D = g_R`` eq. (10).  With ``K_env = 0`` the common root
``s = 0`` (the unregulated position) is removed from both.  The block diagram
of :mod:`rfob_cli.loop.blockdiagram` is the independent check (tests).

Critical gain
-------------
``P(j w) = 0`` for real ``C_f`` requires ``Im(D(jw) conj N(jw)) = 0``, a real
polynomial in ``w``; each positive real root gives a crossing gain ``C_f =
-D(jw)/N(jw)``.  Stability is constant between consecutive crossings (the
degree of ``P`` does not depend on ``C_f``), so one Routh-Hurwitz test per
interval gives the stable set.  ``critical_c_f`` is where stability is first
lost as ``C_f`` rises from ``0+``.

Right-half-plane zeros
----------------------
The zeros of ``L`` are ``-g_D`` and the roots of the bracket of ``N``.  With
ideal velocity the bracket is ``(beta - alpha) M s^2 + beta (D s + K)``: one
real RHP zero exactly when ``alpha > beta`` (Sec. III).  With the velocity
filter the bracket is the cubic ``beta M s^3 + ((beta - alpha) g_v M + beta D)
s^2 + beta (D g_v + K) s + beta K g_v``, which has a complex pair of RHP zeros
whenever ``D (D g_v + K) < M K g_v`` at ``alpha = beta`` -- e.g. at Table I
with ``K_env = 6500 N/m, D_env = 2 N s/m``: the filter, not the
identification, is then their cause (:attr:`StabilityReport.rhp_zero_causes`).

Paper claims (Fig. 7), explored numerically (tests/test_stability.py)
--------------------------------------------------------------------
Grid: ``M = 0.025 kg``; ``K_env`` in {100, 6500, 1e5} N/m, ``D_env`` in
{0.2, 2, 20} N s/m; ideal velocity and with ``g_v = 1000 rad/s``.

* "Raising alpha improves stability" (Fig. 7a, ``alpha = beta``): the
  critical *loop gain* ``C_f alpha`` rises with ``alpha`` at every point
  explored (``alpha`` 0.25..8, ``g_DOB`` 50..1000 rad/s, ``g_RFOB`` =
  ``g_DOB`` and ``10 g_DOB``, both velocity models).  The critical ``C_f``
  itself is not monotone in ``alpha`` (e.g. Table I, ``g = 500``: 58.8,
  56.5, 64.7, 115.6 1/kg at ``alpha`` = 0.5, 1, 2, 4).
* "Raising beta (alpha <= beta) improves stability" (Fig. 7b): at fixed
  ``alpha`` the critical ``C_f`` rises with ``beta`` at every point explored
  (``beta/alpha`` 0.25..4; ``(g_DOB, g_RFOB)`` = (100, 1000), (100, 100),
  (500, 500), (50, 1000); ``alpha`` 0.5, 1, 2; both velocity models).  At
  Fig. 7b (``g_DOB = 100, g_RFOB = 1000``, ``alpha = 1``) it is 13.3 1/kg at
  ``beta = 0.5`` (RHP zero), 43.3 at ``beta = 1`` and unbounded at ``beta =
  2``.
* "Raising g_RFOB improves stability" (Fig. 7a, ``g_RFOB >= g_DOB``) does
  NOT hold in general.  Starting from ``g_RFOB = g_DOB``, raising ``g_RFOB``
  first *lowers* the critical ``C_f`` unless ``g_DOB`` is large enough; e.g.
  Table I, ideal velocity, ``alpha = 1``, ``g_DOB = 100``: 76.2 1/kg at
  ``g_RFOB = 100``, 32.8 at 447, 105.6 at 2000.  With ideal velocity and
  ``D_env = 2``, the critical ``C_f`` is non-decreasing in ``g_RFOB`` over
  ``[g_DOB, 20 g_DOB]`` only for ``g_DOB`` above about

  ==========  ==========  ==========  ==========  ==========
  K_env N/m   alpha 0.5   alpha 1     alpha 2     alpha 4
  ==========  ==========  ==========  ==========  ==========
  1000        141         126         89          71
  6500        563         447         316         251
  40000       1588        1261        892         632
  ==========  ==========  ==========  ==========  ==========

  (rad/s; roughly ``sqrt(alpha) g_DOB >= 0.5..1 sqrt(K/M)``), and for
  ``g_DOB`` below that it falls before it rises (to unbounded for large
  ``g_RFOB/g_DOB`` once ``g_DOB`` exceeds about 200 rad/s at Table I).  With
  the velocity filter in the loop the threshold is higher (Table I: about
  800..1000 rad/s) and at ``K_env = 40000 N/m`` no ``g_DOB`` in 50..2000 rad/s
  gives a monotone rise.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from rfob_cli.loop.model import TABLE_I, Env, Loop
from rfob_cli.loop.validation import plant_and_environment
from rfob_cli.loop.polynomials import routh_hurwitz, sorted_roots
from rfob_cli.loop.validation import ParameterError, limited
from rfob_cli.records import frozen

LOCUS_PARAMETERS = ("alpha", "beta", "g_rfob", "g_dob", "k_env", "d_env")
"""Parameters :func:`parameter_locus` can vary (``C_f`` is :func:`root_locus`)."""

MAX_LOCUS_POINTS = 100_000
"""Largest number of parameter values a locus accepts."""

_REAL_TOL = 1e-7
"""Relative size of the imaginary part below which a root of the crossing
polynomial counts as real."""


# --------------------------------------------------------------------------
# inputs


@frozen
class LoopInputs:
    """The analysed loop under the short names of the analysis (SI units).

    A :class:`~rfob_cli.loop.model.Loop` (:meth:`of`) or a loop without a
    design point (``c_f`` None: critical gain and loci only, from
    :func:`make_loop_inputs`).  Plant convention (docs/paper-notes.md): ``K_Fn = K_F_hat = K_F``, so the nominal mass
    is ``M_mn = alpha M_m`` and the identified mass ``M_hat = M_mn / beta``.

    Attributes
    ----------
    env : Env
        Environment model; ``d_env`` is 0 for stiff, ``k_env`` 0 for damping.
    mass, thrust, gv : float
        ``M_m`` [kg], ``K_F`` [N/A], velocity-filter cut-off ``g_v`` [rad/s].
    d_env, k_env : float
        Environment damping [N s/m] and stiffness [N/m].
    alpha, beta : float
        ``alpha = M_mn K_F/(M_m K_Fn)`` (eq. (1)), ``beta = M_mn K_F_hat /
        (M_hat K_Fn)`` (Sec. III).
    g_dob, g_rfob : float
        Observer cut-offs [rad/s].
    c_f : float or None
        Force gain [1/kg] of the loop as given (None: no design point).
    ideal_velocity : bool
        True: ``v_m = x'`` (eqs. (8)-(10)); False (default): the filter
        ``g_v s/(s + g_v)`` is in the loop.
    """

    env: Env
    mass: float
    thrust: float
    gv: float
    d_env: float
    k_env: float
    alpha: float
    beta: float
    g_dob: float
    g_rfob: float
    c_f: float | None = None
    ideal_velocity: bool = False

    @classmethod
    def of(cls, loop: Loop, *, ideal_velocity: bool = False) -> "LoopInputs":
        """The analysis view of a :class:`Loop`."""
        return cls(loop.env, loop.mass_kg, loop.thrust_n_per_a, loop.g_v_rad_s, loop.d_env_n_s_per_m,
                   loop.k_env_n_per_m, loop.alpha, loop.beta, loop.g_dob_rad_s, loop.g_rfob_rad_s,
                   loop.c_f_per_kg, bool(ideal_velocity))

    def to_loop(self) -> Loop | None:
        """The :class:`Loop` analysed (None without ``c_f``)."""
        if self.c_f is None:
            return None
        return Loop(env=self.env, mass_kg=self.mass, thrust_n_per_a=self.thrust, g_v_rad_s=self.gv,
                    d_env_n_s_per_m=self.d_env, k_env_n_per_m=self.k_env, alpha=self.alpha,
                    beta=self.beta, g_dob_rad_s=self.g_dob, g_rfob_rad_s=self.g_rfob,
                    c_f_per_kg=self.c_f)

    @property
    def nominal_mass(self) -> float:
        """``M_mn = alpha M_m`` [kg]."""
        return self.alpha * self.mass

    @property
    def identified_mass(self) -> float:
        """``M_hat = M_mn / beta`` [kg]."""
        return self.nominal_mass / self.beta


def make_loop_inputs(
    env: Env | str = TABLE_I.env,
    *,
    mass: float = TABLE_I.mass_kg,
    thrust: float = TABLE_I.thrust_n_per_a,
    gv: float = TABLE_I.g_v_rad_s,
    d_env: float = TABLE_I.d_env_n_s_per_m,
    k_env: float = TABLE_I.k_env_n_per_m,
    alpha: float = TABLE_I.alpha,
    beta: float | None = None,
    g_dob: float | None = None,
    g_rfob: float | None = None,
    c_f: float | None = None,
    ideal_velocity: bool = False,
) -> LoopInputs:
    """Validate the loop's inputs in one place (defaults: Table I, Fig. 7).

    ``g_dob`` is required; ``g_rfob`` defaults to ``g_dob`` and ``beta`` to
    ``alpha`` (perfect identification).  ``d_env`` is ignored (0) for the
    stiff environment, ``k_env`` for the damping one.

    Raises
    ------
    ParameterError
        A value is missing, zero, negative, NaN or infinite.

    Examples
    --------
    >>> from rfob_cli import make_loop_inputs
    >>> inp = make_loop_inputs(g_dob=500.0)
    >>> inp.g_rfob, inp.beta, inp.c_f
    (500.0, 1.0, None)
    """
    env, mass, thrust, gv, d, k = plant_and_environment(env, mass, thrust, gv, d_env, k_env)
    d = 0.0 if d is None else d
    k = 0.0 if k is None else k
    alpha = limited("alpha", alpha)
    beta = alpha if beta is None else limited("beta", beta)
    if g_dob is None:
        raise ParameterError("g_dob", "is required: the DOB cut-off g_DOB [rad/s], a finite number > 0")
    g_dob = limited("g_dob", g_dob)
    g_rfob = g_dob if g_rfob is None else limited("g_rfob", g_rfob)
    if c_f is not None:
        c_f = limited("c_f", c_f)
    return LoopInputs(env, mass, thrust, gv, d, k, alpha, beta, g_dob, g_rfob, c_f, bool(ideal_velocity))


# --------------------------------------------------------------------------
# polynomials


def loop_polynomials(inp: LoopInputs) -> tuple[np.ndarray, np.ndarray]:
    """Open-loop denominator ``D(s)`` and numerator ``N(s)``, ``L = C_f N / D``.

    Returns
    -------
    den, num : numpy.ndarray
        Coefficients, highest power first (``num`` padded to the length of
        ``den``), not normalised; ``P(s) = den + C_f num``.  The common
        root ``s = 0`` is removed when ``k_env == 0``.
    """
    m, d, k = inp.mass, inp.d_env, inp.k_env
    gd, gr = inp.g_dob, inp.g_rfob
    a, b = inp.alpha, inp.beta
    mh = inp.identified_mass
    env_imp = np.array([m, d, k])  # M s^2 + D s + K
    if inp.ideal_velocity:
        bracket_d = np.polyadd(env_imp, [0.0, a * m * gd, 0.0])
        bracket_n = np.array([(b - a) * m, b * d, b * k])
    else:
        gv = inp.gv
        bracket_d = np.polyadd(np.polymul(env_imp, [1.0, gv]), [0.0, 0.0, a * m * gd * gv, 0.0])
        # (beta (s + g_v) - alpha g_v) M s^2 + beta (D s + K)(s + g_v)
        bracket_n = np.polyadd([b * m, (b - a) * gv * m, 0.0, 0.0], np.polymul([b * d, b * k], [1.0, gv]))
    den = np.polymul([1.0, gr, 0.0], bracket_d)
    num = gr * mh * np.polymul([1.0, gd], bracket_n)
    if k == 0.0:
        den = den[:-1]  # both end in ... s^1 * const: drop the root s = 0
        num = num[:-1]
    num = np.concatenate([np.zeros(den.size - num.size), num])
    return den, num


def characteristic_polynomial(inp: LoopInputs, c_f: float) -> np.ndarray:
    """``P(s) = D(s) + C_f N(s)``, monic, highest power first."""
    den, num = loop_polynomials(inp)
    p = den + c_f * num
    return p / p[0]


def open_loop_zeros_bracket(inp: LoopInputs) -> np.ndarray:
    """Zeros of ``L`` other than ``-g_DOB`` (and ``0`` when ``k_env == 0``)."""
    m, d, k, a, b = inp.mass, inp.d_env, inp.k_env, inp.alpha, inp.beta
    if inp.ideal_velocity:
        br = np.array([(b - a) * m, b * d, b * k])
    else:
        gv = inp.gv
        br = np.array([b * m, (b - a) * gv * m + b * d, b * (d * gv + k), b * k * gv])
    if k == 0.0:
        br = br[:-1]
    return sorted_roots(br)


def _scale(inp: LoopInputs) -> float:
    """Frequency scale for well-conditioned polynomial work [rad/s]."""
    w = [inp.g_dob, inp.g_rfob, math.sqrt(inp.k_env / inp.mass) if inp.k_env else inp.d_env / inp.mass]
    if not inp.ideal_velocity:
        w.append(inp.gv)
    return float(np.exp(np.mean(np.log(w))))


def _scaled(coeffs: np.ndarray, w0: float) -> np.ndarray:
    n = coeffs.size - 1
    return coeffs * w0 ** np.arange(n, -1, -1)


# --------------------------------------------------------------------------
# critical gain


@frozen
class Crossing:
    """An imaginary-axis crossing of the closed-loop poles.

    Attributes
    ----------
    c_f : float
        Force gain [1/kg] at which ``P(j w) = 0``.
    frequency : float
        Crossing frequency ``w >= 0`` [rad/s] (poles at ``+- j w``).
    """

    c_f: float
    frequency: float


@frozen
class CriticalGain:
    """Where the loop is stable as ``C_f`` varies over ``(0, inf)``.

    Attributes
    ----------
    critical_c_f : float or None
        ``sup{c : stable for every C_f in (0, c)}`` [1/kg]: the gain at
        which stability is first lost; None when stable for every ``C_f >
        0``; 0.0 when unstable for arbitrarily small ``C_f``.
    crossing_frequency : float or None
        Frequency [rad/s] of the pole pair on the imaginary axis at
        ``critical_c_f`` (0 for a real pole through the origin).
    crossings : tuple of Crossing
        Every positive crossing gain, ascending.
    stable_intervals : tuple of (float, float)
        Maximal open intervals of ``C_f`` [1/kg] with a stable loop (upper
        end ``inf`` when unbounded).
    """

    critical_c_f: float | None
    crossing_frequency: float | None
    crossings: tuple[Crossing, ...]
    stable_intervals: tuple[tuple[float, float], ...]


def _stable(den: np.ndarray, num: np.ndarray, c_f: float) -> bool:
    return routh_hurwitz(den + c_f * num).stable


def critical_gain(inp: LoopInputs) -> CriticalGain:
    """Critical force gain of the loop as given, from ``P(s) = D + C_f N``.

    Returns
    -------
    CriticalGain
        Crossings from the real roots of ``Im(D(jw) conj N(jw)) = 0``; the
        stable set from one Routh-Hurwitz test per interval between them.
    """
    den, num = loop_polynomials(inp)
    w0 = _scale(inp)
    dn, nn = _scaled(den, w0), _scaled(num, w0)
    dn, nn = dn / dn[0], nn / dn[0]
    crossings = [Crossing(c.c_f, c.frequency * w0) for c in _crossings(dn, nn)]
    # stability on each interval between crossings (and beyond the last)
    edges = [0.0] + [c.c_f for c in crossings] + [math.inf]
    intervals: list[tuple[float, float]] = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        probe = _probe(lo, hi)
        if _stable(dn, nn, probe):
            if intervals and intervals[-1][1] == lo:
                intervals[-1] = (intervals[-1][0], hi)
            else:
                intervals.append((lo, hi))
    if intervals and intervals[0][0] == 0.0:
        top = intervals[0][1]
        critical = None if math.isinf(top) else top
    else:
        critical = 0.0
    freq = None
    if critical is not None:
        freq = next((c.frequency for c in crossings if c.c_f == critical), 0.0)
    return CriticalGain(critical, freq, tuple(crossings), tuple(intervals))


def _probe(lo: float, hi: float) -> float:
    if math.isinf(hi):
        return 2.0 * lo if lo > 0.0 else 1.0
    if lo == 0.0:
        return 0.5 * hi
    return math.sqrt(lo * hi)


def _crossings(dn: np.ndarray, nn: np.ndarray) -> list[Crossing]:
    """Positive gains with ``P(j sigma) = 0`` (scaled frequency sigma)."""
    dr, di = _re_im(dn)
    nr, ni = _re_im(nn)
    w_poly = np.polysub(np.polymul(di, nr), np.polymul(dr, ni))
    w_poly = np.trim_zeros(w_poly, "f")
    cands: list[tuple[float, float]] = []
    if w_poly.size > 1 and np.any(w_poly != 0.0):
        # strip the roots at sigma = 0 (W is odd)
        while w_poly.size > 1 and w_poly[-1] == 0.0:
            w_poly = w_poly[:-1]
        for r in np.roots(w_poly):
            if r.real > 0.0 and abs(r.imag) <= _REAL_TOL * abs(r):
                cands.append((float(r.real), 0.0))
    cands.append((0.0, 0.0))
    out: dict[float, Crossing] = {}
    for sigma, _ in cands:
        s = 1j * sigma
        nv = np.polyval(nn, s)
        if nv == 0:
            continue
        c = -np.polyval(dn, s) / nv
        if not (np.isfinite(c.real) and c.real > 0.0) or abs(c.imag) > 1e-6 * abs(c):
            continue
        c_f = _refine(dn, nn, float(c.real), sigma)
        out.setdefault(round(c_f, 12), Crossing(c_f, sigma))
    return sorted(out.values(), key=lambda x: x.c_f)


def _refine(dn: np.ndarray, nn: np.ndarray, c_f: float, sigma: float) -> float:
    """Newton on ``P(j sigma; C_f) = 0`` in (sigma, C_f): two real unknowns."""
    if sigma == 0.0:
        return c_f
    dd, dnn = np.polyder(dn), np.polyder(nn)
    for _ in range(4):
        s = 1j * sigma
        f = np.polyval(dn, s) + c_f * np.polyval(nn, s)
        fs = 1j * (np.polyval(dd, s) + c_f * np.polyval(dnn, s))  # d/dsigma
        fc = np.polyval(nn, s)  # d/dC_f
        jac = np.array([[fs.real, fc.real], [fs.imag, fc.imag]])
        try:
            step = np.linalg.solve(jac, [-f.real, -f.imag])
        except np.linalg.LinAlgError:
            break
        sigma, c_f = sigma + step[0], c_f + step[1]
    return float(c_f)


def _re_im(c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Real polynomials ``R(w), I(w)`` with ``c(j w) = R(w) + j I(w)``."""
    n = c.size - 1
    powers = np.arange(n, -1, -1)
    unit = (1j) ** powers
    re = np.real(c * unit)
    im = np.imag(c * unit)
    re[np.abs(re) < 1e-300] = 0.0
    im[np.abs(im) < 1e-300] = 0.0
    return re, im


# --------------------------------------------------------------------------
# loci and the report


@frozen
class RootLocus:
    """Closed-loop poles as one parameter varies, the others fixed.

    Attributes
    ----------
    parameter : str
        ``"c_f"`` or one of :data:`LOCUS_PARAMETERS`.
    unit : str
        Unit of ``values``.
    values : numpy.ndarray
        Parameter values, shape ``(n,)``.
    poles : numpy.ndarray
        Closed-loop poles [rad/s], shape ``(n, degree)`` complex, each row
        sorted by real then imaginary part.
    critical_c_f : numpy.ndarray
        Critical force gain [1/kg] at each value (NaN where stable for
        every ``C_f``; equal for every row of a ``c_f`` locus).
    max_real_part : numpy.ndarray
        Largest real part of the poles [1/s] at each value.
    """

    parameter: str
    unit: str
    values: np.ndarray
    poles: np.ndarray
    critical_c_f: np.ndarray
    max_real_part: np.ndarray


_UNITS = {"c_f": "1/kg", "alpha": "", "beta": "", "g_rfob": "rad/s", "g_dob": "rad/s",
          "k_env": "N/m", "d_env": "N s/m"}


def _validated_values(parameter: str, values) -> np.ndarray:
    from rfob_cli.synthesis.sweep import check_values

    return check_values(parameter, values, max_size=MAX_LOCUS_POINTS)


def gain_range(inp: LoopInputs, n: int = 400, span: float = 1e3) -> np.ndarray:
    """A log-spaced ``C_f`` range around the critical (or given) gain [1/kg], within the range of
    ``--c-f`` (an internal value of the locus is never refused as if the user had given it)."""
    from rfob_cli.loop.validation import LIMITS

    low, high, _ = LIMITS["c_f"]
    crit = critical_gain(inp).critical_c_f
    centre = crit if crit else (inp.c_f or 1.0)
    lo, hi = max(centre / span, low), min(centre * span, high)
    if not lo < hi:
        lo, hi = (low, low * span) if centre <= low else (high / span, high)
    return np.geomspace(lo, hi, int(n))


def root_locus(inp: LoopInputs, c_f_values) -> RootLocus:
    """Closed-loop poles for each ``C_f`` (Fig. 7), other parameters fixed.

    Raises
    ------
    ParameterError
        ``c_f_values`` empty, non-finite or not > 0.
    """
    vals = _validated_values("c_f", c_f_values)
    den, num = loop_polynomials(inp)
    poles = np.array([sorted_roots(den + c * num) for c in vals])
    crit = critical_gain(inp).critical_c_f
    crit_arr = np.full(vals.shape, np.nan if crit is None else crit)
    return RootLocus("c_f", _UNITS["c_f"], vals, poles, crit_arr, poles.real.max(axis=1))


def parameter_locus(inp: LoopInputs, parameter: str, values, *, c_f: float | None = None) -> RootLocus:
    """Closed-loop poles as ``parameter`` varies at fixed ``C_f``.

    Parameters
    ----------
    inp : LoopInputs
        The loop; ``parameter`` replaces its value, every other input stays
        as given (varying ``alpha`` keeps ``beta``, and vice versa).
    parameter : str
        One of :data:`LOCUS_PARAMETERS`.
    values : array_like
        Values, each finite and > 0.
    c_f : float, optional
        Force gain [1/kg]; default ``inp.c_f``.

    Raises
    ------
    ParameterError
        Unknown parameter, bad values, no ``C_f``, or ``d_env``/``k_env``
        varied in an environment without that term.

    Examples
    --------
    >>> import numpy as np
    >>> from rfob_cli import design, parameter_locus, LoopInputs
    >>> inp = LoopInputs.of(design().loop)
    >>> loc = parameter_locus(inp, 'beta', np.array([0.5, 1.0, 2.0]))
    >>> loc.parameter, (loc.max_real_part < 0).tolist()
    ('beta', [True, True, True])
    """
    if parameter not in LOCUS_PARAMETERS:
        raise ParameterError("vary", f"must be one of {', '.join(LOCUS_PARAMETERS)}, got {parameter!r}")
    vals = _validated_values(parameter, values)
    gain = c_f if c_f is not None else inp.c_f
    if gain is None:
        raise ParameterError("c_f", "is required for a parameter locus: the fixed force gain C_f [1/kg]")
    gain = limited("c_f", gain)
    if parameter == "d_env" and inp.env is Env.STIFF:
        raise ParameterError("vary", "d_env is not a parameter of the stiff environment")
    if parameter == "k_env" and inp.env is Env.DAMPING:
        raise ParameterError("vary", "k_env is not a parameter of the damping environment")
    rows, crit = [], []
    for v in vals:
        point = replace(inp, **{parameter: float(v)})
        den, num = loop_polynomials(point)
        rows.append(sorted_roots(den + gain * num))
        cg = critical_gain(point).critical_c_f
        crit.append(np.nan if cg is None else cg)
    poles = np.array(rows)
    return RootLocus(parameter, _UNITS[parameter], vals, poles, np.array(crit), poles.real.max(axis=1))


@frozen
class StabilityReport:
    """Result of :func:`analyze_stability`.

    Attributes
    ----------
    inputs : LoopInputs
        The loop analysed, under the analysis' names.
    loop : Loop or None
        The loop analysed (None when no ``C_f`` was given).
    ideal_velocity : bool
        The paper's eqs. (8)-(10) (no velocity filter) were analysed.
    model : str
        ``"ideal velocity, eq. (8)"`` or ``"velocity filter g_v"``.
    degree : int
        Degree of the characteristic polynomial (number of closed-loop poles).
    relative_degree : int
        ``deg D - deg N`` of the open loop (Sec. III: 1 for ``alpha !=
        beta``, 2 for ``alpha = beta`` with ideal velocity).
    open_loop_poles, open_loop_zeros : tuple of complex
        Roots of ``D`` and ``N`` [rad/s].
    rhp_zeros : tuple of complex
        Open-loop zeros with positive real part [rad/s].
    rhp_zeros_ideal_velocity : tuple of complex
        Those of the ideal-velocity model (eq. (8)), whatever ``model`` is.
    rhp_zero_causes : tuple of str
        ``"alpha > beta"`` when the ideal-velocity model has an RHP zero
        (it does exactly when ``alpha > beta``, Sec. III); ``"velocity
        filter"`` when the filtered model has RHP zeros beyond those.
    critical : CriticalGain
        Critical gain, crossings and stable intervals.
    critical_c_f : float or None
        ``critical.critical_c_f`` [1/kg].
    c_f : float or None
        The given force gain [1/kg].
    gain_margin : float or None
        ``critical_c_f / c_f`` (inf when stable for every ``C_f``; None
        without ``c_f``).
    gain_margin_db : float or None
        ``20 log10(gain_margin)`` [dB].
    poles : tuple of complex
        Closed-loop poles at ``c_f`` [rad/s] (empty without ``c_f``).
    stable : bool or None
        Routh-Hurwitz verdict at ``c_f``.
    locus : RootLocus
        Poles over a ``C_f`` range (Fig. 7).
    """

    inputs: LoopInputs
    loop: Loop | None
    ideal_velocity: bool
    model: str
    degree: int
    relative_degree: int
    open_loop_poles: tuple[complex, ...]
    open_loop_zeros: tuple[complex, ...]
    rhp_zeros: tuple[complex, ...]
    rhp_zeros_ideal_velocity: tuple[complex, ...]
    rhp_zero_causes: tuple[str, ...]
    critical: CriticalGain
    critical_c_f: float | None
    c_f: float | None
    gain_margin: float | None
    gain_margin_db: float | None
    poles: tuple[complex, ...]
    stable: bool | None
    locus: RootLocus

    # Properties, not fields: the JSON document of a report is unchanged.
    @property
    def cancelled_modes(self) -> tuple[complex, ...]:
        """Open-loop poles that are also open-loop zeros [rad/s].

        They are closed-loop poles at every ``C_f`` (e.g. ``-g_RFOB`` when
        ``g_RFOB = g_DOB`` and ``alpha = beta``): the gain does not move them.
        """
        zeros = self.open_loop_zeros
        return tuple(p for p in self.open_loop_poles
                     if any(abs(p - z) <= 1e-6 * max(abs(p), 1.0) for z in zeros))

    @property
    def filter_modes(self) -> tuple[complex, ...]:
        """Real poles (open loop, and closed loop at ``c_f``) faster than ``g_v/2`` [rad/s].

        Beyond the band of eq. (5) the velocity and observer filters' own
        modes sit; they do not shape the force response.  A root-locus
        plot frames on the other poles.
        """
        half = 0.5 * self.inputs.gv
        return tuple(p for p in (*self.open_loop_poles, *self.poles)
                     if abs(p.imag) <= 1e-9 * max(abs(p), 1.0) and p.real <= -half)


def _rhp(z: np.ndarray) -> tuple[complex, ...]:
    return tuple(complex(x) for x in z if x.real > 1e-9 * max(abs(x), 1.0))


def analyze_stability(inp: "LoopInputs | Loop", c_f_values=None, *,
                      ideal_velocity: bool = False) -> StabilityReport:
    """Critical gain, gain margin, zeros and the ``C_f`` root locus.

    Parameters
    ----------
    inp : Loop or LoopInputs
        The loop (a :class:`LoopInputs` may leave ``c_f`` out).
    ideal_velocity : bool, optional
        With a :class:`Loop`: analyse the paper's ideal-velocity loop.
    c_f_values : array_like, optional
        ``C_f`` values of the locus; default :func:`gain_range`.

    Examples
    --------
    >>> from rfob_cli import design, stability
    >>> rep = stability(design(objective="paper").loop)
    >>> rep.stable, round(rep.critical_c_f, 3), round(rep.gain_margin, 2)
    (True, 52.61, 25.07)
    """
    given = inp if isinstance(inp, Loop) else None  # the report carries the Loop it was given
    if given is not None:
        inp = LoopInputs.of(given, ideal_velocity=ideal_velocity)
    elif ideal_velocity and not inp.ideal_velocity:
        inp = replace(inp, ideal_velocity=True)
    den, num = loop_polynomials(inp)
    nz = np.trim_zeros(num, "f")
    zeros = sorted_roots(nz)
    ideal = replace(inp, ideal_velocity=True)
    rhp_ideal = _rhp(open_loop_zeros_bracket(ideal))
    rhp = _rhp(zeros)
    causes = []
    if rhp_ideal:
        causes.append("alpha > beta")
    if not inp.ideal_velocity and len(rhp) > len(rhp_ideal):
        causes.append("velocity filter")
    crit = critical_gain(inp)
    gm = gm_db = None
    poles: tuple[complex, ...] = ()
    stable = None
    if inp.c_f is not None:
        gm = math.inf if crit.critical_c_f is None else crit.critical_c_f / inp.c_f
        gm_db = math.inf if math.isinf(gm) else (20.0 * math.log10(gm) if gm > 0 else -math.inf)
        pc = den + inp.c_f * num
        poles = tuple(complex(z) for z in sorted_roots(pc))
        stable = routh_hurwitz(pc / pc[0]).stable
    if c_f_values is None:
        c_f_values = gain_range(inp)
    locus = root_locus(inp, c_f_values)
    return StabilityReport(
        inputs=inp,
        loop=given if given is not None else inp.to_loop(),
        ideal_velocity=inp.ideal_velocity,
        model="ideal velocity, eq. (8)" if inp.ideal_velocity else "velocity filter g_v",
        degree=den.size - 1,
        relative_degree=(den.size - 1) - (nz.size - 1),
        open_loop_poles=tuple(complex(z) for z in sorted_roots(den)),
        open_loop_zeros=tuple(complex(z) for z in zeros),
        rhp_zeros=rhp,
        rhp_zeros_ideal_velocity=rhp_ideal,
        rhp_zero_causes=tuple(causes),
        critical=crit,
        critical_c_f=crit.critical_c_f,
        c_f=inp.c_f,
        gain_margin=gm,
        gain_margin_db=gm_db,
        poles=poles,
        stable=stable,
        locus=locus,
    )

"""Predicted step performance of ``F_ref -> F`` for four models of one loop.

* **eq. (28)**: the paper's closed loop (ideal velocity, ``alpha = beta``,
  ``g_DOB = g_RFOB``), numerator ``C_f alpha g (D s + K)`` (NOTES, misprint
  1); eq. (12) for the damping environment.  Its output is ``F_hat``, the
  RFOB's estimate of the force.  For a loop with ``beta != alpha`` or
  ``g_RFOB != g_DOB``, where eq. (28) does not hold, this model is **ideal
  velocity** instead: the block diagram of Fig. 4 with ``v_m = x'``;
* **F, ideal velocity**: the same block diagram with ``v_m = x'``, output
  the true force ``F = D x' + K x``.  Where eq. (28) holds this is ``(1 +
  s/g) F_hat`` (:func:`rfob_cli.synthesis.objective.force_model`), the model
  the objective judges;
* **with g_v**: the full block diagram of Fig. 4 with the velocity filter
  (:func:`rfob_cli.loop.blockdiagram.force_loop`), output the true force
  ``F = D x' + K x``;
* **sampled**: the discrete loop as the drive runs it (ZOH plant,
  discretised filters, computation delay: :func:`rfob_cli.analysis.sampled.sampled_loop`).

Each step response is computed exactly at its sample instants (ZOH of a
state-space model, :func:`rfob_cli.numerics.linalg.discrete_response`: no
partial fractions, so repeated poles are no special case), over a horizon
of 15 time constants of the slowest pole; metrics follow
:func:`rfob_cli.numerics.stepinfo.step_info` (2 % settling, 10-90 % rise,
overshoot against the steady-state value, which is the DC gain).  The
bandwidth is the first frequency at which ``|H(j w)|`` drops 3 dB below its
DC value (python-control's ``bandwidth``); for the sampled loop it is read
on ``z = exp(j w Ts)`` up to the Nyquist frequency.
"""

from __future__ import annotations

import math

from typing import Any

import numpy as np

from rfob_cli.loop.blockdiagram import force_loop
from rfob_cli.loop.model import Loop
from rfob_cli.loop.polynomials import eq28_polynomial
from rfob_cli.numerics.linalg import discrete_response, zoh
from rfob_cli.numerics.margins import Margins, frequency_evaluator
from rfob_cli.numerics.stepinfo import step_info
from rfob_cli.records import frozen

__all__ = ["StepMetrics", "Performance", "predict_performance", "robustness_warnings", "implementation_findings"]

MIN_GAIN_MARGIN = 2.0
"""Below it (6 dB) the margins are worth a warning, as the modulus margin below ``MIN_MODULUS_MARGIN``."""
MIN_MODULUS_MARGIN = 0.5
MAX_EXTRA_OVERSHOOT = 20.0
"""Percentage points by which the sampled loop may overshoot more than the designed force (F, ideal
velocity) before a warning."""
MAX_SETTLING_RATIO = 1.5
"""How much slower than the designed force (F, ideal velocity) the sampled loop may settle (2 %) before
a warning."""

_SAMPLES = 4000  # over 15 time constants of the slowest pole: 0.4 % of a time constant a sample
_FINE_BELOW = 100  # a response settled within this many samples is read again on a finer grid
_MAX_REREADS = 8  # readings of 40 settling times, each until the figure spans 50 samples of its grid


@frozen
class StepMetrics:
    """Step metrics of ``F_ref -> F`` for one model.

    Attributes
    ----------
    model : str
        ``"eq. (28)"`` (or ``"ideal velocity"`` where eq. (28) does not hold; both ``F_hat``),
        ``"F, ideal velocity"``, ``"with g_v"`` or ``"sampled"``.
    stable : bool
        All poles in the open left half plane (inside the unit circle).
    rise_time_s, settling_time_s : float
        10-90 % rise and 2 % settling time [s]; NaN when unstable.
    overshoot_percent : float
        Overshoot of the steady-state value [%].
    bandwidth_rad_s : float
        -3 dB bandwidth [rad/s]; NaN when the gain never drops 3 dB (below
        Nyquist for the sampled loop) or the loop is unstable.
    dc_gain : float
        Steady-state ``F / F_ref``.
    """

    model: str
    stable: bool
    rise_time_s: float
    settling_time_s: float
    overshoot_percent: float
    bandwidth_rad_s: float
    dc_gain: float


@frozen
class Performance:
    """Predicted performance of a loop: :class:`StepMetrics` of four models, and the margins of the
    loop with ``g_v`` (continuous) and of the sampled loop, broken at the plant input
    (:func:`rfob_cli.analysis.sampled.continuous_margins`, :attr:`SampledLoop.margins`).

    ``ideal`` is eq. (28), the estimate ``F_hat``; ``force`` the true force with ideal velocity
    (the objective's model); ``with_velocity_filter`` and ``sampled`` the true force of the loop
    as the drive runs it."""

    ideal: StepMetrics
    force: StepMetrics
    with_velocity_filter: StepMetrics
    sampled: StepMetrics
    sample_time_s: float
    delay_samples: int
    margins_with_velocity_filter: Margins | None = None
    margins_sampled: Margins | None = None

    @property
    def models(self) -> tuple[StepMetrics, ...]:
        return (self.ideal, self.force, self.with_velocity_filter, self.sampled)


def _unstable(model: str) -> StepMetrics:
    nan = math.nan
    return StepMetrics(model, False, nan, nan, nan, nan, nan)


def _metrics(model: str, t: np.ndarray, y: np.ndarray, dc: float, bandwidth: float) -> StepMetrics:
    info = step_info(t, y, initial_value=0.0, final_value=dc)
    return StepMetrics(model, True, info.rise_time_s, info.settling_time_s, info.overshoot_percent,
                       bandwidth, dc)


def _horizon(poles: np.ndarray) -> float:
    return 15.0 / float(np.min(-poles.real))


def _step(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: float, t_end: float) -> tuple[np.ndarray, np.ndarray]:
    """The step response of ``(a, b, c, d)`` at ``_SAMPLES + 1`` instants over ``[0, t_end]`` (ZOH: exact)."""
    h = t_end / _SAMPLES
    with np.errstate(all="ignore"):
        phi, gam = zoh(a, b, h)
        y = discrete_response(phi, gam[:, 0], c, np.ones(_SAMPLES + 1)) + d
    return np.arange(_SAMPLES + 1) * h, y


def _continuous(model: str, a: np.ndarray, b: np.ndarray, c: np.ndarray, d: float) -> StepMetrics:
    poles = np.linalg.eigvals(a)
    if not np.all(poles.real < 0.0):
        return _unstable(model)
    with np.errstate(all="ignore"):
        try:
            dc = float(d - c @ np.linalg.solve(a, b[:, 0]))
        except np.linalg.LinAlgError:  # a pole at the origin to working precision: no steady state
            return _unstable(model)
    t, y = _step(a, b, c, d, _horizon(poles))
    h = t[1]
    if not (math.isfinite(dc) and np.all(np.isfinite(y))):
        # poles spread over more decades than the step's horizon resolves (e.g. -1e-6 beside -1e5 rad/s):
        # no number rather than a wrong one
        nan = math.nan
        return StepMetrics(model, True, nan, nan, nan, nan, dc if math.isfinite(dc) else nan)
    m = _metrics(model, t, y, dc, _bandwidth(frequency_evaluator(a, b, c[None, :], [[d]]), dc, poles, None))
    need = _FINE_BELOW
    for _ in range(_MAX_REREADS):
        if not (math.isfinite(m.settling_time_s) and m.settling_time_s < need * h):
            break
        # settled within its first samples: a slow pole cancelled by a zero (the force of the designs
        # where D/M >> g_v, F = (1 + s/g) F_hat) leaves the grid of the slowest pole too coarse (Table
        # I, D = 766 N s/m: 0.442 ms, one step, for 0.127 ms); read again over 40 settling times, until
        # the settling time spans half as many samples of the finer grid (D = 3e4 N s/m: poles from
        # -0.22 to -1.2e6 rad/s, 0.346 ms after one reading, one step of it, for 3.26 us)
        t2, y2 = _step(a, b, c, d, 40.0 * (m.settling_time_s + h))
        if not np.all(np.isfinite(y2)):
            break
        fine = step_info(t2, y2, initial_value=0.0, final_value=dc)
        if not (math.isfinite(fine.settling_time_s) and fine.settling_time_s < 0.5 * t2[-1]):
            break
        # the overshoot of the whole horizon (a slow creep can peak after the fine window)
        m = StepMetrics(model, True, fine.rise_time_s, fine.settling_time_s,
                        max(fine.overshoot_percent, m.overshoot_percent), m.bandwidth_rad_s, dc)
        h = t2[1]
        # a reading over 40 settling times has about 100 samples in one; under 50 the figure has
        # moved by more than half its window since the last reading: read again
        need = _FINE_BELOW / 2
    return m


def _bandwidth(response, dc: float, poles: np.ndarray, ts: float | None) -> float:
    """First w with |H(jw)| 3 dB below |dc|: log grid, then bisection (of the sampled
    response on the unit circle up to Nyquist when ``ts`` is given)."""
    mags = np.abs(poles[np.abs(poles) > 0])
    lo = 1e-3 * float(mags.min()) if mags.size else 1e-3
    hi = 1e3 * float(mags.max()) if mags.size else 1e3
    if ts is not None:
        hi = min(hi, math.pi / ts)
    w = np.geomspace(lo, hi, 240)
    level = abs(dc) * 10.0 ** (-3.0 / 20.0)  # -3 dB, as python-control
    mag = np.abs(response(w))
    below = mag < level
    if not below.any():
        return math.nan
    j = int(np.argmax(below))
    if j == 0:
        return float(w[0])
    a, b = float(w[j - 1]), float(w[j])
    for _ in range(4):  # four batched refinements of 32 log-spaced points: ~1e-7 relative (grid ratio 1.06)
        ws = np.geomspace(a, b, 33)
        inside = np.abs(response(ws)) < level
        k = int(np.argmax(inside)) if inside.any() else 32
        a, b = float(ws[max(k - 1, 0)]), float(ws[k])
    return b


def _eq28(loop: Loop) -> StepMetrics:
    den = eq28_polynomial(loop.mass_kg, loop.alpha_g_rad_s, loop.c_f_per_kg, loop.d_env_n_s_per_m,
                          loop.k_env_n_per_m)
    ag, cf = loop.alpha_g_rad_s, loop.c_f_per_kg
    if loop.k_env_n_per_m > 0.0:
        num = np.array([cf * ag * loop.d_env_n_s_per_m, cf * ag * loop.k_env_n_per_m])
    else:  # eq. (12): the s of D s cancels the origin root
        num = np.array([cf * ag * loop.d_env_n_s_per_m])
    n = den.size - 1
    # controllable canonical form of num/den (den monic)
    a = np.zeros((n, n))
    a[0, :] = -den[1:]
    a[1:, :-1] = np.eye(n - 1)
    b = np.zeros((n, 1))
    b[0, 0] = 1.0
    c = np.zeros(n)
    c[n - num.size:] = num
    return _continuous("eq. (28)", a, b, c, 0.0)


def _with_gv(loop: Loop, ideal_velocity: bool = False) -> StepMetrics:
    ss = force_loop(loop, ideal_velocity=ideal_velocity)
    c = np.zeros(len(ss.states))
    for name, gain in (("x", loop.k_env_n_per_m), ("v", loop.d_env_n_s_per_m)):
        if name in ss.states:
            c[ss.states.index(name)] = gain
    return _continuous("F, ideal velocity" if ideal_velocity else "with g_v", ss.A, ss.B, c, 0.0)


def _ideal(loop: Loop) -> StepMetrics:
    # eq. (28) holds for beta = alpha and g_RFOB = g_DOB only (Sec. III); a loop given otherwise (rfob
    # check-bounds --beta, --g-rfob) is described by its block diagram with the ideal velocity instead
    if loop.beta == loop.alpha and loop.g_rfob_rad_s == loop.g_dob_rad_s:
        return _eq28(loop)
    ss = force_loop(loop, ideal_velocity=True)
    return _continuous("ideal velocity", ss.A, ss.B, ss.C[0], float(ss.D[0, 0]))


def _sampled(sl) -> StepMetrics:
    if not sl.stable:
        return _unstable("sampled")
    ts = sl.sample_time_s
    poles = np.asarray(sl.poles_s)
    n = int(min(2_000_000, max(2000, math.ceil(_horizon(poles[np.isfinite(poles)]) / ts))))
    y = sl.step(n + 1)
    t = np.arange(n + 1) * ts
    response = frequency_evaluator(sl.a, sl.b, sl.c, sl.d, ts)  # H(e^{jw Ts})
    dc = sl.dc_gain
    return _metrics("sampled", t, y, dc, _bandwidth(response, dc, poles[np.isfinite(poles)], ts))


def predict_performance(loop: Loop, *, sampled: Any = None,
                        margins_with_velocity_filter: Margins | None = None) -> Performance:
    """Step metrics of ``F_ref -> F`` for eq. (28) (``F_hat``), the true force with ideal velocity, the
    loop with ``g_v`` and the sampled loop.

    Parameters
    ----------
    loop : Loop
        The loop, with its sample time, discretisation and delay.
    sampled, margins_with_velocity_filter : optional
        ``sampled_loop(loop)`` and ``continuous_margins(loop)`` when the caller has them already
        (``rfob check-bounds``); computed here otherwise.

    Returns
    -------
    Performance

    Examples
    --------
    >>> from rfob_cli import design, predict_performance
    >>> p = predict_performance(design(objective='paper').loop)
    >>> round(p.ideal.settling_time_s, 3), p.sampled.stable
    (0.144, True)
    """
    from rfob_cli.analysis.sampled import continuous_margins, sampled_loop

    sl = sampled_loop(loop) if sampled is None else sampled
    gv = _with_gv(loop)
    if gv.stable and margins_with_velocity_filter is None:
        margins_with_velocity_filter = continuous_margins(loop)
    return Performance(_ideal(loop), _with_gv(loop, ideal_velocity=True), gv, _sampled(sl), loop.sample_time_s,
                       loop.delay_samples,
                       margins_with_velocity_filter=margins_with_velocity_filter if gv.stable else None,
                       margins_sampled=sl.margins if sl.stable else None)


def implementation_findings(perf: Performance) -> tuple[str, ...]:
    """Why the loop as the drive runs it cannot be used: its loop with ``g_v`` or its sampled loop is unstable.

    A design can meet every constraint of the paper (eq. (28) stable, (5), (16), (23), (35)) and
    still be unstable once the velocity filter, the sampling and the delay are in the loop
    (issue 9: the verdict follows the implemented loop).  Empty when both are stable.

    Examples
    --------
    >>> from rfob_cli import design, predict_performance, implementation_findings
    >>> implementation_findings(predict_performance(design().loop))
    ()
    """
    out = []
    if not perf.with_velocity_filter.stable:
        out.append("the loop with the velocity filter g_v is unstable")
    if not perf.sampled.stable:
        out.append(f"the sampled loop (Ts = {perf.sample_time_s:g} s, delay {perf.delay_samples}) is unstable")
    return tuple(out)


def robustness_warnings(perf: Performance, *, objective: str | None = None) -> tuple[str, ...]:
    """Warnings on the predicted loops: unstable, margins below 6 dB gain / 0.5 modulus margin, or a
    sampled loop whose force does not follow the designed force.

    The objective judges the designed force ``F = (1 + s/g) F_hat`` with ideal velocity
    (:attr:`Performance.force`); the sampled loop's force can overshoot more or settle slower (the
    velocity filter, the sampling and the delay are not in that model; the damping floor bounds the
    poles of the loop with ``g_v``, not its zeros).  A warning when it overshoots more than
    :data:`MAX_EXTRA_OVERSHOOT` percentage points beyond the designed force, settles more than
    :data:`MAX_SETTLING_RATIO` times slower (less one sample, its figure's resolution), or does not
    settle within its record.  ``objective``: the
    name of the design's objective (a hint on what may help is given for the others than ``paper``).

    Examples
    --------
    >>> from rfob_cli import design, predict_performance, robustness_warnings
    >>> robustness_warnings(predict_performance(design().loop))
    ()
    >>> foam = design(env='stiff-damping', mass=0.35, thrust=12, gv=2000, k_env=800, d_env=15)
    >>> [w.split(':')[0] for w in robustness_warnings(predict_performance(foam.loop))]
    ['the loop with g_v is fragile at the plant input', 'the sampled loop is fragile at the plant input', \
'the sampled loop does not follow the designed force (F, ideal velocity)']
    """
    out = []
    for name, metrics, m in (("the loop with g_v", perf.with_velocity_filter, perf.margins_with_velocity_filter),
                             ("the sampled loop", perf.sampled, perf.margins_sampled)):
        if not metrics.stable:
            out.append(f"{name} is unstable: this design cannot be run as it is (see rfob check-bounds)")
            continue
        if m is None:
            continue
        g = m.gain_increase_margin
        if g < MIN_GAIN_MARGIN or m.modulus_margin < MIN_MODULUS_MARGIN:
            out.append(f"{name} is fragile at the plant input: gain margin {g:.3g} ({20 * math.log10(g):.2g} dB), "
                       f"modulus margin {m.modulus_margin:.2g} (a plant gain K_F/M_m {100 * (g - 1):.0f} % higher "
                       f"destabilises it); a higher --min-damping or another environment model may help")
    model, run = perf.force, perf.sampled
    if model.stable and run.stable:
        extra = run.overshoot_percent - model.overshoot_percent
        settles = math.isfinite(run.settling_time_s)
        # the sampled figure is a whole number of samples: one sample is no sign of slowness (Table I,
        # D = 766 N s/m: 0.2 ms sampled against 0.128 ms)
        late = max(run.settling_time_s - perf.sample_time_s, 0.0)
        slower = late / model.settling_time_s if settles and model.settling_time_s > 0 else 1.0
        if extra > MAX_EXTRA_OVERSHOOT or slower > MAX_SETTLING_RATIO or not settles:
            settling = (f"settles (2 %) in {run.settling_time_s:.3g} s" if settles else
                        "does not settle (2 %) within its record") + f" ({model.settling_time_s:.3g} s predicted)"
            hint = "" if objective in (None, "paper") else \
                "; a --min-damping above this design's least damping with g_v gives another design"
            out.append(f"the sampled loop does not follow the designed force (F, ideal velocity): its force "
                       f"overshoots {run.overshoot_percent:.3g} % ({model.overshoot_percent:.3g} % predicted) and "
                       f"{settling}; the velocity filter, the sampling and the delay are not in that model{hint}")
    return tuple(out)

"""Step-response metrics computed from sampled arrays (pure numpy).

Names and definitions follow python-control's ``step_info`` and MATLAB's
``stepinfo``; :meth:`StepInfo.control_keys` returns the python-control keys
(``RiseTime``, ``SettlingTime``, ``SettlingMin``, ``SettlingMax``,
``Overshoot``, ``Undershoot``, ``Peak``, ``PeakTime``, ``SteadyStateValue``)
plus ``SteadyStateError``.

Definitions (``y0`` initial value, ``yf`` steady-state value,
``A = |yf - y0|``):

* RiseTime: time from the first crossing of ``y0 + 0.1 (yf - y0)`` to the
  first crossing of ``y0 + 0.9 (yf - y0)`` (``rise_limits``).
* SettlingTime: time (from ``t[0]``) after which ``|y - yf| <= 0.02 A``
  holds until the end of the record (``settling_threshold``).
* Overshoot: ``100 (max(s y) - s yf) / A`` in percent, where ``s`` is the
  sign of ``yf - y0`` (0 when the response never exceeds ``yf``).
  Undershoot: ``100 max(-s (y - y0)) / A`` in percent.
* Peak: ``max |y - y0|`` (python-control reports ``max |y|``; identical for
  ``y0 = 0``), PeakTime its first time.
* SteadyStateValue: ``yf``; by default ``y[-1]`` (python-control uses the DC
  gain when it is available; here only arrays are known).
* SteadyStateError: ``reference - yf`` when a reference value is given.

A record that is still outside the settling band on its last sample gets
``SettlingTime = nan`` and ``settled = False``; a record whose final value
equals its initial value (``A = 0``) has all relative metrics ``nan``.
"""

from __future__ import annotations

import math


import numpy as np

from rfob_cli.records import frozen

__all__ = ["StepInfo", "step_info"]


@frozen
class StepInfo:
    """Step-response metrics, SI units (s, same unit as the signal, %).

    Attributes
    ----------
    rise_time_s, settling_time_s, peak_time_s : float
        Times measured from ``t[0]``; ``nan`` when undefined.
    settling_min, settling_max : float
        Minimum and maximum of ``y`` after the rise (from the 90 % crossing).
    overshoot_percent, undershoot_percent : float
        Relative to the step size ``|yf - y0|``.
    peak : float
        ``max |y - y0|``.
    steady_state_value : float
        ``yf``.
    steady_state_error : float
        ``reference - yf`` (``nan`` without a reference).
    settled : bool
        Whether the record ends inside the settling band and stays there for
        at least ``settled_tail_fraction`` of its length.
    """

    rise_time_s: float
    settling_time_s: float
    settling_min: float
    settling_max: float
    overshoot_percent: float
    undershoot_percent: float
    peak: float
    peak_time_s: float
    steady_state_value: float
    steady_state_error: float
    settled: bool

    def control_keys(self) -> dict:
        """The same numbers under python-control's / MATLAB's ``stepinfo`` keys.

        (The JSON documents use the field names, with units, as every other
        result.)
        """
        return {
            "RiseTime": self.rise_time_s,
            "SettlingTime": self.settling_time_s,
            "SettlingMin": self.settling_min,
            "SettlingMax": self.settling_max,
            "Overshoot": self.overshoot_percent,
            "Undershoot": self.undershoot_percent,
            "Peak": self.peak,
            "PeakTime": self.peak_time_s,
            "SteadyStateValue": self.steady_state_value,
            "SteadyStateError": self.steady_state_error,
        }


def _first_crossing(t, s, level):
    """First time s >= level, linearly interpolated; nan if never."""
    above = s >= level
    i = int(np.argmax(above))
    if not above[i]:
        return math.nan
    if i == 0:
        return float(t[0])
    s0, s1 = float(s[i - 1]), float(s[i])
    frac = (level - s0) / (s1 - s0) if s1 != s0 else 1.0
    return float(t[i - 1] + frac * (t[i] - t[i - 1]))


def step_info(t, y, *, initial_value=None, final_value=None, reference=None,
              settling_threshold=0.02, rise_limits=(0.1, 0.9),
              settled_tail_fraction=0.1) -> StepInfo:
    """Step metrics of a sampled response.

    Parameters
    ----------
    t, y : array_like, 1-D, same length >= 2
        Sample times (increasing) and response.
    initial_value : float, optional
        ``y0``; default ``y[0]``.
    final_value : float, optional
        ``yf``; default ``y[-1]``.
    reference : float, optional
        Commanded final value, for the steady-state error.
    settling_threshold : float
        Settling band as a fraction of the step size (0.02 = 2 %).
    rise_limits : (float, float)
        Rise-time fractions (0.1, 0.9 = 10-90 %).
    settled_tail_fraction : float
        ``settled`` requires the band to hold over at least this fraction of
        the record at its end.

    Returns
    -------
    StepInfo
    """
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    y = np.asarray(y, dtype=np.float64).reshape(-1)
    if t.shape != y.shape or t.size < 2:
        raise ValueError("t and y must be 1-D arrays of the same length >= 2")
    y0 = float(y[0]) if initial_value is None else float(initial_value)
    yf = float(y[-1]) if final_value is None else float(final_value)
    sse = math.nan if reference is None else float(reference) - yf
    amp = abs(yf - y0)
    nan = math.nan
    dev0 = np.abs(y - y0)
    ipk = int(np.argmax(dev0))
    peak, peak_t = float(dev0[ipk]), float(t[ipk] - t[0])
    if not (amp > 0.0) or not np.all(np.isfinite(y)):
        return StepInfo(nan, nan, nan, nan, nan, nan, peak, peak_t, yf, sse,
                        False)
    sgn = 1.0 if yf >= y0 else -1.0
    s = sgn * (y - y0) / amp  # normalised: 0 -> 1
    t_lo = _first_crossing(t, s, rise_limits[0])
    t_hi = _first_crossing(t, s, rise_limits[1])
    rise = t_hi - t_lo
    over = max(0.0, float(np.max(s)) - 1.0) * 100.0
    under = max(0.0, float(np.max(-s))) * 100.0
    outside = np.abs(s - 1.0) > settling_threshold
    n = t.size
    j = int(np.argmax(outside[::-1]))   # samples since the last excursion
    if not outside[n - 1 - j]:
        settling, last_out = 0.0, -1
    elif j == 0:
        settling, last_out = nan, n - 1
    else:
        last_out = n - 1 - j
        settling = float(t[last_out + 1] - t[0])
    tail = n - 1 - last_out
    settled = last_out < n - 1 and tail >= max(1, int(settled_tail_fraction
                                                       * n))
    if math.isnan(t_hi):
        smin = smax = nan
    else:
        i90 = int(np.searchsorted(t, t_hi, side="left"))
        i90 = min(max(i90, 0), n - 1)
        seg = y[i90:]
        smin, smax = float(np.min(seg)), float(np.max(seg))
    return StepInfo(rise, settling, smin, smax, over, under, peak, peak_t,
                    yf, sse, bool(settled))

"""The controller as the drive runs it: discretised filters and the update law.

This module is the one source of every coefficient of the sampled
controller: :func:`rfob_cli.simulation.run.kernel_parameters` (the
simulation kernel) and :mod:`rfob_cli.export` (the C, Python, JSON and
Markdown exports) both read :func:`controller_coefficients`, so what is
simulated is what is exported.

Filters (paper Figs. 1, 3, 4)
-----------------------------
* The Q-filters of the DOB and the RFOB, ``g/(s + g)``, each become one
  first-order section with input ``u`` and output ``w``::

      w[k] = q[k] + b0 u[k]              (q: the section's state)
      q[k+1] = a w[k] + b1 u[k]

* The pseudo-derivative velocity ``g_v s/(s + g_v)`` of the measured
  position ``y``::

      v_hat[k] = a_v v_hat[k-1] + b_v (y[k] - y[k-1]) / Ts

Per method, with ``e = exp(-g Ts)`` (``a``, ``b0``, ``b1`` of the Q-filter;
``a_v``, ``b_v`` of the velocity filter):

==================  ======================  ===================  ===================  ==================================
method              a                       b0                   b1                   velocity ``a_v``, ``b_v``
==================  ======================  ===================  ===================  ==================================
``zoh``             e                       0                    1 - e                e, 1 - e (ramp-invariant)
``tustin``          (2 - gTs)/(2 + gTs)     gTs/(2 + gTs)        gTs/(2 + gTs)        (2 - gTs)/(2 + gTs), 2gTs/(2 + gTs)
``backward-euler``  1/(1 + gTs)             gTs/(1 + gTs)        0                    1/(1 + gTs), gTs/(1 + gTs)
``forward-euler``   1 - gTs                 0                    gTs                  1 - gTs, gTs
==================  ======================  ===================  ===================  ==================================

``zoh`` is the exact discretisation of the Q-filters for a held input (the
current is held by the drive) and, for the velocity filter, the
triangle-hold (ramp-invariant) equivalent, exact for a position that is
linear between samples: the simulation kernel's discretisation since its
first version.  Every Q-section has DC gain ``(b0 + b1)/(1 - a) = 1`` and
every velocity section ``b_v/(1 - a_v) = 1`` (a ramp is differentiated
exactly in steady state), whatever the method; the numerators are computed
as ``1 - a`` (less ``b0``) so that this holds to rounding in double
precision down to ``g Ts`` of about 1e-9 (below, ``a`` rounds towards 1;
the exporter refuses ``g Ts < 1e-9``).

No algebraic loop
-----------------
With ``b0 != 0`` (Tustin, backward Euler) the observers' outputs depend on
the current they are computing.  The loop is linear in ``I`` and is solved
in closed form: ``F_dis_hat = F_dis0 + b0_D K_Fn I`` and
``F_load_hat = F_load0 + b0_R K_F_hat I``, so in force control::

    I = (M_mn C_f (F_ref - F_load0) + F_dis0) / (K_Fn (1 - b0_D) + M_mn C_f b0_R K_F_hat)

and in the approach ``I = (M_mn a_des + F_dis0)/(K_Fn (1 - b0_D))``; the
saturated ``I`` then feeds both filters (:data:`UPDATE_LAW`).  With
``b0 = 0`` this is exactly the law of the paper's block diagrams.

Computation delay
-----------------
``delay_samples = d``: the current computed at sample ``k`` reaches the
motor at sample ``k + d`` (``d = 1``: a drive that applies the command at the
next interrupt).  The observers use the current of the same sample (the
commanded one), as the paper's diagrams and most drives do; feeding them
the current applied (``I[k - d]``) would be the other choice, not made here.
"""

from __future__ import annotations

import math
from dataclasses import asdict

from rfob_cli.records import frozen

__all__ = [
    "METHODS",
    "MAX_DELAY_SAMPLES",
    "LowpassSection",
    "VelocitySection",
    "ControllerCoefficients",
    "UPDATE_LAW",
    "lowpass_section",
    "velocity_section",
    "controller_coefficients",
]

METHODS = ("zoh", "tustin", "backward-euler", "forward-euler")
"""Discretisation methods of the filters (see the module docstring)."""

MAX_DELAY_SAMPLES = 8
"""Longest computation delay the kernel's delay line holds [samples]."""


def _check(method: str, g: float, ts: float) -> None:
    if method not in METHODS:
        raise ValueError(f"unknown discretisation {method!r}: one of {', '.join(METHODS)}")
    if not (g > 0 and ts > 0 and math.isfinite(g) and math.isfinite(ts)):
        raise ValueError(f"cut-off and sample time must be finite and > 0, got g = {g!r}, Ts = {ts!r}")


@frozen
class LowpassSection:
    """One Q-filter ``g/(s + g)`` as ``w = q + b0 u``, ``q <- a w + b1 u``.

    Attributes
    ----------
    method : str
        One of :data:`METHODS`.
    cutoff_rad_s, sample_time_s : float
        ``g`` and ``Ts``.
    pole, b0, b1 : float
        ``a``, ``b0``, ``b1``: ``W(z)/U(z) = (b0 z + b1)/(z - a)``.
    """

    method: str
    cutoff_rad_s: float
    sample_time_s: float
    pole: float
    b0: float
    b1: float

    @property
    def dc_gain(self) -> float:
        """``(b0 + b1)/(1 - a)``: 1 for every method (a Q-filter passes DC); nan if ``a`` rounds to 1."""
        return (self.b0 + self.b1) / (1.0 - self.pole) if self.pole != 1.0 else math.nan

    @property
    def stable(self) -> bool:
        """``|a| < 1``."""
        return abs(self.pole) < 1.0

    @property
    def pole_rad_s(self) -> float:
        """The s-plane pole of ``a``, ``ln(a)/Ts`` (real part for ``a < 0``); ``-g`` for zoh."""
        return math.log(abs(self.pole)) / self.sample_time_s if self.pole != 0 else -math.inf

    @property
    def cutoff_error(self) -> float:
        """Relative error of the discrete -3 dB frequency against ``g`` (nan: no -3 dB point below Nyquist).

        For Tustin this is the frequency warping ``(2/Ts) atan(g Ts/2)/g - 1``.
        """
        return _minus3db(self) / self.cutoff_rad_s - 1.0

    def as_dict(self) -> dict:
        """Coefficients and their checks, for the JSON export."""
        data = asdict(self)
        data.update(dc_gain=self.dc_gain, stable=self.stable, pole_rad_s=self.pole_rad_s,
                    cutoff_error=self.cutoff_error)
        return data


def _minus3db(sec: LowpassSection) -> float:
    # |W(e^jw)|^2 = 1/2 solved for cos(w Ts): |b0 z + b1|^2 = 0.5 |z - a|^2 with z = e^{jw Ts}
    # (b0^2 + b1^2 + 2 b0 b1 c) = 0.5 (1 + a^2 - 2 a c)  ->  c = (0.5(1+a^2) - b0^2 - b1^2)/(2 b0 b1 + a)
    a, b0, b1 = sec.pole, sec.b0, sec.b1
    den = 2.0 * b0 * b1 + a
    if den == 0:
        return math.nan
    c = (0.5 * (1.0 + a * a) - b0 * b0 - b1 * b1) / den
    if not -1.0 <= c <= 1.0:
        return math.nan
    return math.acos(c) / sec.sample_time_s


def lowpass_section(cutoff_rad_s: float, sample_time_s: float, method: str = "zoh") -> LowpassSection:
    """The Q-filter ``g/(s + g)`` of the DOB (Fig. 1) or RFOB (Fig. 3) discretised by ``method``.

    Examples
    --------
    >>> s = lowpass_section(1000.0, 1e-4, "tustin")
    >>> round(s.pole, 6), round(s.b0, 6), round(s.dc_gain, 12)
    (0.904762, 0.047619, 1.0)
    """
    _check(method, cutoff_rad_s, sample_time_s)
    gt = cutoff_rad_s * sample_time_s
    # the numerators are written as 1 - a (less b0), so that b0 + b1 = 1 - a holds to rounding and the DC
    # gain is 1 even when g Ts is tiny (gt/(2 + gt) against 1 - (2 - gt)/(2 + gt) would differ by eps/gt)
    if method == "zoh":
        a = math.exp(-gt)
        b0, b1 = 0.0, 1.0 - a
    elif method == "tustin":
        a, b0 = (2.0 - gt) / (2.0 + gt), gt / (2.0 + gt)
        b1 = (1.0 - a) - b0
    elif method == "backward-euler":
        a = 1.0 / (1.0 + gt)
        b0, b1 = 1.0 - a, 0.0
    else:
        a = 1.0 - gt
        b0, b1 = 0.0, 1.0 - a
    return LowpassSection(method, float(cutoff_rad_s), float(sample_time_s), a, b0, b1)


@frozen
class VelocitySection:
    """The pseudo-derivative ``g_v s/(s + g_v)``: ``v = a v + b (y - y_prev)/Ts``.

    ``ideal`` (``g_v = inf`` or ideal velocity measurement): ``v`` is the true
    sampled velocity and ``pole = b = 0`` are unused.
    """

    method: str
    cutoff_rad_s: float
    sample_time_s: float
    pole: float
    gain: float
    ideal: bool = False

    @property
    def dc_gain(self) -> float:
        """``b/(1 - a)``: 1 (a ramp of slope v reads v in steady state)."""
        if self.ideal:
            return 1.0
        return self.gain / (1.0 - self.pole) if self.pole != 1.0 else math.nan

    @property
    def stable(self) -> bool:
        """``|a| < 1``."""
        return self.ideal or abs(self.pole) < 1.0

    def as_dict(self) -> dict:
        """Coefficients and their checks, for the JSON export."""
        data = asdict(self)
        data.update(dc_gain=self.dc_gain, stable=self.stable)
        return data


def velocity_section(cutoff_rad_s: float, sample_time_s: float, method: str = "zoh",
                     ideal: bool = False) -> VelocitySection:
    """The velocity filter ``g_v s/(s + g_v)`` discretised by ``method`` (module docstring).

    Examples
    --------
    >>> v = velocity_section(1000.0, 1e-4, "backward-euler")
    >>> round(v.pole, 6), round(v.gain, 6), round(v.dc_gain, 12)
    (0.909091, 0.090909, 1.0)
    """
    if ideal or cutoff_rad_s == math.inf:
        if method not in METHODS:
            raise ValueError(f"unknown discretisation {method!r}: one of {', '.join(METHODS)}")
        return VelocitySection(method, math.inf, float(sample_time_s), 0.0, 0.0, True)
    _check(method, cutoff_rad_s, sample_time_s)
    gt = cutoff_rad_s * sample_time_s
    if method == "zoh":
        a = math.exp(-gt)
    elif method == "tustin":
        a = (2.0 - gt) / (2.0 + gt)
    elif method == "backward-euler":
        a = 1.0 / (1.0 + gt)
    else:
        a = 1.0 - gt
    b = 1.0 - a  # every row of the table: a ramp is differentiated exactly in steady state
    return VelocitySection(method, float(cutoff_rad_s), float(sample_time_s), a, b, False)


# The update law, in the order every implementation runs it (kernel, exports).
UPDATE_LAW = (
    ("measure", "y = x_measured"),
    ("velocity", "v_hat = a_v v_hat + b_v (y - y_prev) / Ts;  y_prev = y"),
    ("observer inputs", "u_D0 = g_DOB M_mn v_hat;  u_R0 = g_RFOB M_hat v_hat"),
    ("DOB without I", "F_dis0 = (q_D + b0_D u_D0) - u_D0"),
    ("RFOB without I", "F_load0 = (q_R + b0_R u_R0) - u_R0 - F_frc_hat(v_hat) - F_d_hat"),
    ("current (force)", "I = (M_mn C_f (F_ref - F_load0) + F_dis0) / den_force"),
    ("current (approach)", "I = (M_mn (K_P (x_t - y) - K_V v_hat) + F_dis0) / den_approach"),
    ("saturation", "I = min(max(I, -I_max), I_max)"),
    ("estimates", "F_dis_hat = F_dis0 + b0_D K_Fn I;  F_load_hat = F_load0 + b0_R K_F_hat I"),
    ("DOB state", "u_D = K_Fn I + u_D0;  q_D = a_D (q_D + b0_D u_D) + b1_D u_D"),
    ("RFOB state", "u_R = K_F_hat I + u_R0;  q_R = a_R (q_R + b0_R u_R) + b1_R u_R"),
    ("output", "I_ref = I (applied by the drive delay_samples samples later)"),
)
"""``(step, equation)`` pairs of one controller sample (module docstring)."""


@frozen
class ControllerCoefficients:
    """Every number the sampled controller uses, from one :class:`~rfob_cli.loop.model.Loop`.

    Attributes
    ----------
    sample_time_s : float
    velocity : VelocitySection
    dob, rfob : LowpassSection
    nominal_mass_kg, nominal_thrust_n_per_a : float
        ``M_mn``, ``K_Fn`` (DOB, Fig. 1).
    identified_mass_kg, identified_thrust_n_per_a : float
        ``M_hat``, ``K_F_hat`` (RFOB, Fig. 3).
    dob_velocity_gain_kg_per_s, rfob_velocity_gain_kg_per_s : float
        ``g_DOB M_mn`` and ``g_RFOB M_hat`` [N s/m].
    c_f_per_kg : float
    viscous_friction_hat_n_s_per_m, coulomb_friction_hat_n, coulomb_smoothing_hat_m_per_s : float
    disturbance_hat_n : float
    current_limit_a : float
    position_kp_per_s2, position_kv_per_s : float
    force_denominator_n_per_a, approach_denominator_n_per_a : float
        ``den_force`` and ``den_approach`` of the closed-form current (module docstring).
    delay_samples : int
    """

    sample_time_s: float
    velocity: VelocitySection
    dob: LowpassSection
    rfob: LowpassSection
    nominal_mass_kg: float
    nominal_thrust_n_per_a: float
    identified_mass_kg: float
    identified_thrust_n_per_a: float
    dob_velocity_gain_kg_per_s: float
    rfob_velocity_gain_kg_per_s: float
    c_f_per_kg: float
    viscous_friction_hat_n_s_per_m: float
    coulomb_friction_hat_n: float
    coulomb_smoothing_hat_m_per_s: float
    disturbance_hat_n: float
    current_limit_a: float
    position_kp_per_s2: float
    position_kv_per_s: float
    force_denominator_n_per_a: float
    approach_denominator_n_per_a: float
    delay_samples: int

    @property
    def feedthrough(self) -> bool:
        """Whether an observer output depends on the current of the same sample (solved in closed form)."""
        return self.dob.b0 != 0.0 or self.rfob.b0 != 0.0

    def as_dict(self) -> dict:
        """Plain nested dict (the ``coefficients`` block of the JSON export)."""
        data = {}
        for key, value in self.__dict__.items():
            data[key] = value.as_dict() if hasattr(value, "as_dict") else value
        return data


def controller_coefficients(loop, *, ideal_velocity: bool = False) -> ControllerCoefficients:
    """The coefficients of the sampled controller of ``loop`` (the one source of them).

    Parameters
    ----------
    loop : rfob_cli.loop.model.Loop
        Its ``sample_time_s``, ``*_discretization`` and ``delay_samples``
        fields choose the implementation.
    ideal_velocity : bool
        Use the true velocity instead of the pseudo-derivative.

    Examples
    --------
    >>> from rfob_cli import design
    >>> c = controller_coefficients(design(objective="paper").loop)
    >>> c.dob.method, round(c.dob.pole, 6), c.force_denominator_n_per_a
    ('zoh', 0.951314, 0.5)
    """
    ts = float(loop.sample_time_s)
    vel = velocity_section(loop.g_v_rad_s, ts, loop.velocity_discretization, ideal=ideal_velocity)
    dob = lowpass_section(loop.g_dob_rad_s, ts, loop.dob_discretization)
    rfob = lowpass_section(loop.g_rfob_rad_s, ts, loop.rfob_discretization)
    mmn, kfn = loop.nominal_mass_kg, loop.nominal_thrust_n_per_a
    mh, kfh = loop.identified_mass_kg, loop.identified_thrust_n_per_a
    cf = loop.c_f_per_kg
    return ControllerCoefficients(
        sample_time_s=ts, velocity=vel, dob=dob, rfob=rfob,
        nominal_mass_kg=mmn, nominal_thrust_n_per_a=kfn,
        identified_mass_kg=mh, identified_thrust_n_per_a=kfh,
        dob_velocity_gain_kg_per_s=loop.g_dob_rad_s * mmn,
        rfob_velocity_gain_kg_per_s=loop.g_rfob_rad_s * mh,
        c_f_per_kg=cf,
        viscous_friction_hat_n_s_per_m=loop.viscous_friction_hat_n_s_per_m,
        coulomb_friction_hat_n=loop.coulomb_friction_hat_n,
        coulomb_smoothing_hat_m_per_s=loop.coulomb_smoothing_hat_m_per_s,
        disturbance_hat_n=loop.disturbance_hat_n,
        current_limit_a=loop.current_limit_a,
        position_kp_per_s2=loop.position_kp_per_s2, position_kv_per_s=loop.position_kv_per_s,
        # the same expressions, in the same order, as the kernel evaluates them
        force_denominator_n_per_a=kfn * (1.0 - dob.b0) + mmn * cf * rfob.b0 * kfh,
        approach_denominator_n_per_a=kfn * (1.0 - dob.b0),
        delay_samples=int(loop.delay_samples),
    )

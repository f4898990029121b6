"""The controller to flash: its coefficients, the checks of its discretisation, its sampled loop.

:func:`export_controller` takes a :class:`~rfob_cli.loop.model.Loop` (its
sample time, the discretisation of each filter and the computation delay)
and returns a :class:`ControllerExport`: every coefficient of
:func:`rfob_cli.loop.discretization.controller_coefficients` (the ones the
simulation kernel runs), the update law, and the findings of the checks:

* each filter's discrete pole (``|a| < 1``) and DC gain (1 to 1e-12);
* forward Euler's limit ``g Ts < 2`` (stable filter) and its oscillating pole
  for ``g Ts > 1``; Tustin's frequency warping of the cut-off (more than 1 %
  is a warning, with the numbers);
* no algebraic loop: an observer with feedthrough (Tustin, backward Euler)
  is solved in closed form, whose denominators must be finite and > 0;
* the sampled closed loop the controller forms with the ZOH plant and the
  delay (:func:`rfob_cli.analysis.sampled.sampled_loop`): stable, its
  damping, gain and phase margins;
* with ``precision="float32"``, the same closed loop with every coefficient
  rounded to float32.

An error finding makes the export not ok (``rfob export`` exits 1 and
writes nothing); a Ts at which a filter's cut-off is at or above the Nyquist
frequency is invalid input.
"""

from __future__ import annotations

import math
import struct
from dataclasses import fields, replace

from rfob_cli.analysis.sampled import MAX_SAMPLE_TIME_S, MIN_SAMPLE_TIME_S, SampledLoop, sampled_loop
from rfob_cli.errors import ParameterError
from rfob_cli.loop.discretization import UPDATE_LAW, ControllerCoefficients, controller_coefficients
from rfob_cli.loop.model import Loop
from rfob_cli.loop.validation import implementation, number
from rfob_cli.records import frozen

__all__ = ["Finding", "ControllerExport", "export_controller", "PRECISIONS", "round_float32",
           "MIN_GAIN_MARGIN", "MIN_PHASE_MARGIN_DEG", "MAX_WARP", "MIN_SAMPLE_TIME_S", "MIN_G_TS"]

PRECISIONS = ("float64", "float32")
MIN_GAIN_MARGIN = 2.0
"""Gain margin below which the export warns (6 dB)."""
MIN_PHASE_MARGIN_DEG = 30.0
"""Phase margin below which the export warns [deg]."""
MAX_WARP = 0.01
"""Relative shift of a Tustin cut-off above which the export warns."""
MIN_G_TS = 1e-9
"""Smallest ``g Ts`` of any filter: below, its pole is 1 to within 1e-9 and its coefficients lose their meaning."""


def round_float32(x: float) -> float:
    """``x`` rounded to the nearest float32 (inf stays inf)."""
    if not math.isfinite(x):
        return x
    return struct.unpack("f", struct.pack("f", x))[0]


@frozen
class Finding:
    """One result of a check: ``severity`` is ``"error"`` (refuses the export), ``"warning"`` or ``"note"``."""

    severity: str
    check: str
    message: str


@frozen
class ControllerExport:
    """A controller ready to export, with its verdict.

    Attributes
    ----------
    loop : Loop
    precision : str
        ``"float64"`` or ``"float32"`` (the arithmetic of the C export).
    coefficients : ControllerCoefficients
        As the kernel runs them (double precision).
    sampled : SampledLoop
        The closed loop of the exported controller with the ZOH plant.
    sampled_float32 : SampledLoop or None
        The same with float32-rounded coefficients (``precision="float32"``).
    findings : tuple of Finding
    update_law : tuple of (str, str)
    """

    loop: Loop
    precision: str
    coefficients: ControllerCoefficients
    sampled: SampledLoop
    sampled_float32: SampledLoop | None
    findings: tuple
    update_law: tuple = UPDATE_LAW

    @property
    def ok(self) -> bool:
        """No error finding."""
        return not any(f.severity == "error" for f in self.findings)

    @property
    def reasons(self) -> list[str]:
        """The error findings' messages."""
        return [f.message for f in self.findings if f.severity == "error"]

    def as_dict(self) -> dict:
        """The ``result`` block of ``rfob export --format json`` (the loop is the envelope's)."""
        return {
            "precision": self.precision,
            "sample_time_s": self.loop.sample_time_s,
            "delay_samples": self.loop.delay_samples,
            "coefficients": self.coefficients.as_dict(),
            "update_law": [{"step": s, "equation": e} for s, e in self.update_law],
            "findings": [{"severity": f.severity, "check": f.check, "message": f.message}
                         for f in self.findings],
            "sampled_loop": self.sampled.as_dict(),
            "sampled_loop_float32": None if self.sampled_float32 is None else self.sampled_float32.as_dict(),
        }


def _rounded(co: ControllerCoefficients) -> ControllerCoefficients:
    # every float of the controller rounded to float32, as the float32 build stores it
    def r(obj):
        changes = {f.name: round_float32(getattr(obj, f.name)) for f in fields(obj)
                   if isinstance(getattr(obj, f.name), float)}
        return replace(obj, **changes)

    out = r(co)
    return replace(out, velocity=r(co.velocity), dob=r(co.dob), rfob=r(co.rfob))


def _filter_findings(co: ControllerCoefficients) -> list[Finding]:
    out: list[Finding] = []
    ts = co.sample_time_s
    for name, sec in (("dob", co.dob), ("rfob", co.rfob)):
        gt = sec.cutoff_rad_s * ts
        label = f"{name.upper()} Q-filter ({sec.method}, g Ts = {gt:.4g})"
        if sec.pole == 1.0:
            out.append(Finding("error", f"{name}.stable",
                               f"{label}: the discrete pole rounds to 1 (g Ts below the resolution of a double): "
                               "the filter would never move"))
        elif not sec.stable:
            out.append(Finding("error", f"{name}.stable",
                               f"{label}: discrete pole {sec.pole:.6g} is outside the unit circle "
                               f"(forward Euler needs g Ts < 2: Ts < {2 / sec.cutoff_rad_s:.4g} s)"))
        elif sec.pole < 0:
            # forward Euler's pole 1 - g Ts is negative for g Ts > 1, Tustin's (2 - g Ts)/(2 + g Ts) for g Ts > 2
            limit = (1.0 if sec.method == "forward-euler" else 2.0) / sec.cutoff_rad_s
            out.append(Finding("warning", f"{name}.pole",
                               f"{label}: discrete pole {sec.pole:.6g} < 0 alternates sign every sample "
                               f"(Ts < {limit:.4g} s avoids it)"))
        if sec.pole != 1.0 and not abs(sec.dc_gain - 1.0) <= 1e-12:
            out.append(Finding("error", f"{name}.dc_gain", f"{label}: DC gain {sec.dc_gain!r} is not 1"))
        warp = sec.cutoff_error
        if sec.method == "tustin" and math.isfinite(warp) and abs(warp) > MAX_WARP:
            out.append(Finding("warning", f"{name}.warping",
                               f"{label}: Tustin moves the -3 dB cut-off from {sec.cutoff_rad_s:.6g} to "
                               f"{sec.cutoff_rad_s * (1 + warp):.6g} rad/s ({100 * warp:+.2f} %)"))
    vel = co.velocity
    if not vel.ideal:
        gt = vel.cutoff_rad_s * ts
        label = f"velocity filter ({vel.method}, g_v Ts = {gt:.4g})"
        if not vel.stable:
            out.append(Finding("error", "velocity.stable",
                               f"{label}: discrete pole {vel.pole:.6g} is outside the unit circle "
                               f"(forward Euler needs g_v Ts < 2: Ts < {2 / vel.cutoff_rad_s:.4g} s)"))
        elif vel.pole < 0:
            out.append(Finding("warning", "velocity.pole",
                               f"{label}: discrete pole {vel.pole:.6g} < 0 alternates sign every sample"))
        if vel.pole != 1.0 and not abs(vel.dc_gain - 1.0) <= 1e-12:
            out.append(Finding("error", "velocity.dc_gain", f"{label}: ramp gain {vel.dc_gain!r} is not 1"))
    for name, den in (("force", co.force_denominator_n_per_a), ("approach", co.approach_denominator_n_per_a)):
        if not (math.isfinite(den) and den > 0):
            out.append(Finding("error", f"algebraic_loop.{name}",
                               f"the closed-form current of the {name} mode has denominator {den!r}"))
    if co.feedthrough:
        out.append(Finding("note", "algebraic_loop",
                           "observer feedthrough (b0_D = %.6g, b0_R = %.6g) solved in closed form: "
                           "den_force = %.10g N/A, no iteration" % (co.dob.b0, co.rfob.b0,
                                                                   co.force_denominator_n_per_a)))
    return out


def _loop_findings(s: SampledLoop, label: str, key: str) -> list[Finding]:
    out: list[Finding] = []
    if not s.stable:
        out.append(Finding("error", f"{key}.stable",
                           f"{label} is unstable: spectral radius {s.spectral_radius:.6g} >= 1"))
        return out
    m = s.margins
    # the robustness that matters for a drive: how much more gain (or less), and how much more lag
    # (delay, filtering) the loop takes; the lag margin ignores crossovers that only lead could reach
    if m.gain_increase_margin < MIN_GAIN_MARGIN:
        out.append(Finding("warning", f"{key}.gain_margin",
                           f"{label}: gain margin {m.gain_increase_margin:.3g} "
                           f"({20 * math.log10(m.gain_increase_margin):.3g} dB) < {MIN_GAIN_MARGIN:g}"))
    if m.gain_decrease_margin > 1.0 / MIN_GAIN_MARGIN:
        out.append(Finding("warning", f"{key}.gain_reduction_margin",
                           f"{label}: the loop goes unstable if its gain falls by a factor "
                           f"{m.gain_decrease_margin:.3g} (> {1 / MIN_GAIN_MARGIN:g})"))
    if m.lag_margin_deg < MIN_PHASE_MARGIN_DEG:
        out.append(Finding("warning", f"{key}.phase_margin",
                           f"{label}: phase margin {m.lag_margin_deg:.3g} deg < {MIN_PHASE_MARGIN_DEG:g} deg "
                           f"(delay margin {m.delay_margin_s:.3g} s = {m.delay_margin_samples:.3g} samples)"))
    return out


def _validate(loop: Loop, precision: str) -> None:
    if not isinstance(loop, Loop):
        raise ParameterError("loop", f"expected a Loop, got {type(loop).__name__}")
    if precision not in PRECISIONS:
        raise ParameterError("precision", f"{precision!r} is invalid: allowed one of {', '.join(PRECISIONS)}")
    ts = number("sample_time_s", loop.sample_time_s, lo=MIN_SAMPLE_TIME_S, hi=MAX_SAMPLE_TIME_S)
    implementation(loop, prefix="")
    # the controller's own numbers in the ranges where its coefficients are finite in either precision
    big = 1e30 if precision == "float32" else 1e300
    number("coulomb_smoothing_hat_m_per_s", loop.coulomb_smoothing_hat_m_per_s, lo=1e-9, hi=1e3)
    for name in ("viscous_friction_hat_n_s_per_m", "coulomb_friction_hat_n"):
        number(name, getattr(loop, name), lo=0.0, hi=1e9)
    number("disturbance_hat_n", loop.disturbance_hat_n, lo=-1e9, hi=1e9)
    if math.isfinite(loop.current_limit_a):
        number("current_limit_a", loop.current_limit_a, lo=0.0, lo_open=True, hi=big)
    if not math.isfinite(loop.g_v_rad_s):
        raise ParameterError("g_v_rad_s", "inf is invalid: the exported controller differentiates the measured "
                                          "position; allowed a finite g_v")
    for name, g in (("g_v", loop.g_v_rad_s), ("g_DOB", loop.g_dob_rad_s), ("g_RFOB", loop.g_rfob_rad_s)):
        if g * ts < MIN_G_TS:
            raise ParameterError("sample_time_s",
                                 f"{ts!r} is invalid: {name} Ts = {g * ts:.3g} is below {MIN_G_TS:g}, where the "
                                 f"filter's discrete pole is 1 to the last few digits; allowed Ts >= "
                                 f"{MIN_G_TS / g:.3g} s (or a higher {name})")
        if math.isfinite(g) and g * ts >= math.pi:
            raise ParameterError("sample_time_s",
                                 f"{ts!r} is invalid: {name} = {g:g} rad/s is at or above the Nyquist "
                                 f"frequency pi/Ts = {math.pi / ts:.6g} rad/s; allowed Ts < "
                                 f"{math.pi / g:.4g} s")


def _check_finite(co: ControllerCoefficients, precision: str) -> None:
    # every number the C and Python code hold must be finite in the chosen precision (only "no current
    # limit" is inf, and is then left out of the code)
    values = {f.name: getattr(co, f.name) for f in fields(co) if isinstance(getattr(co, f.name), float)}
    values["inverse_coulomb_smoothing_hat"] = 1.0 / co.coulomb_smoothing_hat_m_per_s
    for sec_name in ("velocity", "dob", "rfob"):
        sec = getattr(co, sec_name)
        values.update({f"{sec_name}.{k}": getattr(sec, k) for k in ("pole", "b0", "b1", "gain")
                       if hasattr(sec, k)})
    for name, value in values.items():
        if name == "current_limit_a" and value == math.inf:
            continue
        stored = round_float32(value) if precision == "float32" else value
        if not math.isfinite(stored):
            raise ParameterError("precision" if math.isfinite(value) else "loop",
                                 f"the coefficient {name} = {value!r} is not finite in {precision}; "
                                 "allowed: a loop whose numbers fit the precision")


def export_controller(loop: Loop, *, precision: str = "float64", notes: tuple[str, ...] = ()) -> ControllerExport:
    """Check and package the sampled controller of ``loop`` for export.

    Parameters
    ----------
    loop : Loop
        The design, with ``sample_time_s``, the filters' discretisations
        and ``delay_samples``.
    precision : {"float64", "float32"}
        Arithmetic of the exported C code.
    notes : tuple of str, optional
        What the design that gave ``loop`` says of it and the export should carry (e.g. the damping
        floor :func:`rfob_cli.design_to_run` raised): findings of severity ``"note"``, check
        ``"design"``, after the checks' own.

    Raises
    ------
    rfob_cli.errors.ParameterError
        Invalid precision, discretisation or delay, or a Ts at which a
        filter's cut-off reaches the Nyquist frequency.

    Examples
    --------
    >>> from dataclasses import replace
    >>> from rfob_cli import design
    >>> e = export_controller(replace(design().loop, dob_discretization="tustin"))
    >>> e.ok, e.sampled.stable, e.coefficients.feedthrough
    (True, True, True)
    """
    _validate(loop, precision)
    co = controller_coefficients(loop)
    _check_finite(co, precision)
    findings = _filter_findings(co)
    filters_ok = not any(f.severity == "error" for f in findings)
    s = sampled_loop(loop, coefficients=co)
    findings += _loop_findings(s, f"the sampled closed loop (Ts = {loop.sample_time_s:g} s, "
                                  f"delay {loop.delay_samples})", "sampled_loop")
    s32 = None
    if precision == "float32" and filters_ok:
        s32 = sampled_loop(loop, coefficients=_rounded(co))
        if not s32.stable:
            findings += _loop_findings(s32, "the sampled closed loop with float32 coefficients",
                                       "sampled_loop_float32")
    findings += [Finding("note", "design", str(n)) for n in notes]
    return ControllerExport(loop=loop, precision=precision, coefficients=co, sampled=s,
                            sampled_float32=s32, findings=tuple(findings))

"""What every rendering of an export says about itself: origin, sample time, verdict."""

from __future__ import annotations

from rfob_cli.export.controller import ControllerExport

__all__ = ["provenance", "verdict_lines", "summary_lines"]


def verdict_lines(e: ControllerExport) -> list[str]:
    """The sampled-loop verdict and the findings, one line each."""
    s, m = e.sampled, e.sampled.margins
    out = [
        f"sampled closed loop (ZOH plant, delay {e.loop.delay_samples} samples): "
        f"{'stable' if s.stable else 'UNSTABLE'}, spectral radius {s.spectral_radius:.6f}, "
        f"least damping {s.least_damping:.3f}",
        f"margins at the plant input: gain {m.gain_margin:.4g} ({m.gain_margin_db:.3g} dB) at "
        f"{m.phase_crossover_rad_s:.4g} rad/s, phase {m.phase_margin_deg:.3g} deg at "
        f"{m.gain_crossover_rad_s:.4g} rad/s, delay {m.delay_margin_s:.4g} s "
        f"({m.delay_margin_samples:.3g} samples), modulus {m.modulus_margin:.3g}",
    ]
    if e.sampled_float32 is not None:
        out.append(f"with float32 coefficients: {'stable' if e.sampled_float32.stable else 'UNSTABLE'}, "
                   f"spectral radius {e.sampled_float32.spectral_radius:.6f}")
    out += [f"{f.severity}: {f.message}" for f in e.findings]
    return out


def provenance(e: ControllerExport) -> list[str]:
    """Lines naming the design, the implementation and the verdict of an export."""
    from rfob_cli import __version__

    lp = e.loop
    return [
        f"rfob {__version__}; design: {lp.env.value} environment, M_m = {lp.mass_kg:g} kg, "
        f"K_F = {lp.thrust_n_per_a:g} N/A, g_v = {lp.g_v_rad_s:g} rad/s,",
        f"  D_env = {lp.d_env_n_s_per_m:g} N s/m, K_env = {lp.k_env_n_per_m:g} N/m, alpha = {lp.alpha:g}, "
        f"beta = {lp.beta:g}, g_DOB = {lp.g_dob_rad_s:.10g} rad/s,",
        f"  g_RFOB = {lp.g_rfob_rad_s:.10g} rad/s, C_f = {lp.c_f_per_kg:.10g} 1/kg",
        f"sample time Ts = {lp.sample_time_s:g} s; discretisation: velocity {lp.velocity_discretization}, "
        f"DOB {lp.dob_discretization}, RFOB {lp.rfob_discretization}; arithmetic {e.precision}",
        f"the drive applies I_ref {lp.delay_samples} sample(s) after it is computed (computation delay)",
        *verdict_lines(e),
    ]


def summary_lines(e: ControllerExport) -> list[str]:
    """What ``rfob export --out`` prints: the filters with their checks, then the verdict (plain text).

    Examples
    --------
    >>> from rfob_cli import design, export_controller
    >>> summary_lines(export_controller(design().loop))[0]
    'Controller export (Ts = 0.0001 s, delay 0 sample(s), float64)'
    """
    lp, co = e.loop, e.coefficients
    ts = lp.sample_time_s
    rows = [("filter", "method", "g Ts", "pole", "b0", "b1", "DC gain")]
    for name, sec in (("DOB Q", co.dob), ("RFOB Q", co.rfob)):
        rows.append((name, sec.method, f"{sec.cutoff_rad_s * ts:.4g}", f"{sec.pole:.6g}", f"{sec.b0:.6g}",
                     f"{sec.b1:.6g}", f"{sec.dc_gain:.12g}"))
    v = co.velocity
    rows.append(("velocity", v.method, f"{v.cutoff_rad_s * ts:.4g}", f"{v.pole:.6g}", "-", f"{v.gain:.6g}",
                 f"{v.dc_gain:.12g}"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    table = ["  ".join(c.ljust(w) if i < 2 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))).rstrip()
             for r in rows]
    return [f"Controller export (Ts = {ts:g} s, delay {lp.delay_samples} sample(s), {e.precision})",
            *("  " + line for line in table), *verdict_lines(e)]

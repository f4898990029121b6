"""What every rendering of an export says about itself: origin, sample time, verdict."""

from __future__ import annotations

from rfob_cli.export.controller import ControllerExport

__all__ = ["provenance", "verdict_lines"]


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

"""The controller for a design review: the update law with its numbers filled in."""

from __future__ import annotations

import math

from rfob_cli.export.controller import ControllerExport
from rfob_cli.export.text import provenance

__all__ = ["render_markdown", "filter_rows", "update_law_lines", "FILENAME"]

FILENAME = "rfob_ctrl.md"


def _g(x: float) -> str:
    return "inf" if math.isinf(x) else f"{x:.10g}"


def filter_rows(e: ControllerExport) -> list[tuple[str, ...]]:
    """The filters' coefficients, one row each: name, method, g [rad/s], g Ts, pole a, b0, b1, DC gain."""
    co = e.coefficients
    ts = co.sample_time_s
    rows = [(name, sec.method, _g(sec.cutoff_rad_s), _g(sec.cutoff_rad_s * ts), _g(sec.pole), _g(sec.b0),
             _g(sec.b1), _g(sec.dc_gain))
            for name, sec in (("DOB Q-filter g_DOB/(s+g_DOB)", co.dob), ("RFOB Q-filter g_RFOB/(s+g_RFOB)", co.rfob))]
    v = co.velocity
    rows.append(("velocity g_v s/(s+g_v)", v.method, _g(v.cutoff_rad_s), _g(v.cutoff_rad_s * ts), _g(v.pole), "-",
                 f"{_g(v.gain)} (b_v)", _g(v.dc_gain)))
    return rows


def update_law_lines(e: ControllerExport) -> list[str]:
    """The update law of one sample with the export's numbers filled in, one assignment a line."""
    co = e.coefficients
    ts, v = co.sample_time_s, co.velocity
    return [
        f"v_hat   = {_g(v.pole)} v_hat + {_g(v.gain)} (y - y_prev) / {_g(ts)}",
        f"u_D0    = {_g(co.dob_velocity_gain_kg_per_s)} v_hat          (g_DOB M_mn)",
        f"u_R0    = {_g(co.rfob_velocity_gain_kg_per_s)} v_hat          (g_RFOB M_hat)",
        f"F_dis0  = (q_D + {_g(co.dob.b0)} u_D0) - u_D0",
        f"F_load0 = (q_R + {_g(co.rfob.b0)} u_R0) - u_R0 - ({_g(co.viscous_friction_hat_n_s_per_m)} v_hat"
        f" + {_g(co.coulomb_friction_hat_n)} tanh(v_hat / {_g(co.coulomb_smoothing_hat_m_per_s)}))"
        f" - {_g(co.disturbance_hat_n)}",
        f"I       = ({_g(co.nominal_mass_kg)} * {_g(co.c_f_per_kg)} (F_ref - F_load0) + F_dis0) / "
        f"{_g(co.force_denominator_n_per_a)}      (force control)",
        f"I       = ({_g(co.nominal_mass_kg)} ({_g(co.position_kp_per_s2)} (x_t - y) - "
        f"{_g(co.position_kv_per_s)} v_hat) + F_dis0) / {_g(co.approach_denominator_n_per_a)}   (approach)",
        f"I       = clamp(I, -{_g(co.current_limit_a)}, {_g(co.current_limit_a)}) A",
        f"F_dis_hat  = F_dis0 + {_g(co.dob.b0)} * {_g(co.nominal_thrust_n_per_a)} I",
        f"F_load_hat = F_load0 + {_g(co.rfob.b0)} * {_g(co.identified_thrust_n_per_a)} I",
        f"u_D = {_g(co.nominal_thrust_n_per_a)} I + u_D0;  "
        f"q_D = {_g(co.dob.pole)} (q_D + {_g(co.dob.b0)} u_D) + {_g(co.dob.b1)} u_D",
        f"u_R = {_g(co.identified_thrust_n_per_a)} I + u_R0;  "
        f"q_R = {_g(co.rfob.pole)} (q_R + {_g(co.rfob.b0)} u_R) + {_g(co.rfob.b1)} u_R",
    ]


def render_markdown(e: ControllerExport) -> str:
    """A Markdown page: origin, filters with their checks, the update law with numbers, the verdict.

    Examples
    --------
    >>> from rfob_cli import design, export_controller
    >>> render_markdown(export_controller(design().loop)).splitlines()[0]
    '# DOB/RFOB force controller'
    """
    co, lp = e.coefficients, e.loop
    ts = co.sample_time_s
    rows = ["| " + " | ".join(cells) + " |" for cells in filter_rows(e)]
    s, m = e.sampled, e.sampled.margins
    poles = "\n".join(f"| {p.real:.10g} | {p.imag:.10g} | {abs(p):.10g} | {q.real:.6g} | {q.imag:.6g} |"
                      for p, q in zip(s.poles_z, s.poles_s))
    lines = [
        "# DOB/RFOB force controller",
        "",
        "Sariyildiz & Ohnishi, *An Adaptive Reaction Force Observer Design*, IEEE/ASME T-Mech 2014, "
        "Figs. 1, 3 and 4, as implemented by `rfob export`.",
        "",
        *[f"    {line}" for line in provenance(e)],
        "",
        "## Filters",
        "",
        "Q-filter: `w[k] = q[k] + b0 u[k]`, `q[k+1] = a w[k] + b1 u[k]`; "
        "velocity: `v_hat[k] = a_v v_hat[k-1] + b_v (y[k] - y[k-1])/Ts`.",
        "",
        "| filter | method | g [rad/s] | g Ts | pole a | b0 | b1 | DC gain |",
        "|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        "## Update law (one sample, Ts = %s s)" % _g(ts),
        "",
        "```",
        *update_law_lines(e),
        "```",
        "",
        f"The drive applies `I` {lp.delay_samples} sample(s) after it is computed.",
        "",
        "## Sampled closed loop",
        "",
        f"ZOH plant on the design's environment, delay {lp.delay_samples} samples: "
        f"**{'stable' if s.stable else 'unstable'}**, spectral radius {s.spectral_radius:.6f}, "
        f"least damping {s.least_damping:.3f}, DC gain F_load/F_ref {s.dc_gain:.9g}.",
        "",
        "| margin (loop broken at the plant input) | value | at [rad/s] |",
        "|---|---|---|",
        f"| gain | {m.gain_margin:.4g} ({m.gain_margin_db:.3g} dB) | {m.phase_crossover_rad_s:.4g} |",
        f"| phase | {m.phase_margin_deg:.3g} deg | {m.gain_crossover_rad_s:.4g} |",
        f"| delay | {m.delay_margin_s:.4g} s ({m.delay_margin_samples:.3g} samples) | {m.gain_crossover_rad_s:.4g} |",
        f"| modulus 1/max abs(S) | {m.modulus_margin:.3g} | {m.modulus_frequency_rad_s:.4g} |",
        "",
        "| Re z | Im z | abs z | Re s [rad/s] | Im s [rad/s] |",
        "|---|---|---|---|---|",
        poles,
        "",
        "## Findings",
        "",
        *([f"- **{f.severity}** `{f.check}`: {f.message}" for f in e.findings] or ["- none"]),
        "",
    ]
    return "\n".join(lines)

"""Terminal rendering of results with rich (no computation here).

Takes result objects (:class:`~rfob_cli.synthesis.rules.Design`,
:class:`~rfob_cli.analysis.check.BoundsCheck`) and draws tables a person reads at a
glance: inputs, the design, poles, constraints with pass/fail and slack (the
signed relative distance to the bound; "margin" is kept for gain, phase,
delay and modulus margins).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Callable

from rich.cells import cell_len

from rfob_cli import Constraint
from rfob_cli.cli.console import escape
from rfob_cli.io.files import printable
from rfob_cli.io.text import fmt
from rfob_cli.io.text import objective_text as _objective_text

if TYPE_CHECKING:  # rich's Console or rfob_cli.cli.console.PlainConsole (imported where it styles)
    from rich.console import Console

# (where, field, label, unit): where "loop" reads the result's Loop
_DESIGN_ROWS = (
    ("loop", "alpha_g_rad_s", "alpha*g", "rad/s"),
    ("loop", "alpha", "alpha", ""),
    ("loop", "beta", "beta", ""),
    ("loop", "g_dob_rad_s", "g_DOB", "rad/s"),
    ("loop", "g_rfob_rad_s", "g_RFOB", "rad/s"),
    ("loop", "nominal_mass_kg", "M_mn (nominal mass)", "kg"),
    ("check", "identified_mass_kg", "M_hat (identified mass)", "kg"),
    ("loop", "c_f_per_kg", "C_f", "1/kg"),
    ("result", "xi", "xi", ""),
    ("result", "wn", "w_n", "rad/s"),
    ("result", "k", "k = w_n/sqrt(K/M)", ""),
    ("result", "p", "p", "rad/s"),
    ("result", "eta", "eta = p/(xi w_n)", ""),
    ("result", "gamma", "gamma", ""),
)

# check-bounds' inputs block: the loop's numbers under the option names
_LOOP_INPUTS = (
    ("env", "env"), ("mass", "mass_kg"), ("thrust", "thrust_n_per_a"), ("gv", "g_v_rad_s"),
    ("d_env", "d_env_n_s_per_m"), ("k_env", "k_env_n_per_m"), ("alpha", "alpha"), ("g_dob", "g_dob_rad_s"),
    ("g_rfob", "g_rfob_rad_s"), ("c_f", "c_f_per_kg"), ("beta", "beta"),
)

_INPUT_UNITS = {
    "mass": "kg", "thrust": "N/A", "gv": "rad/s", "d_env": "N s/m", "k_env": "N/m",
    "g_dob": "rad/s", "g_rfob": "rad/s", "c_f": "1/kg",
}


def _key_values(console: Console, title: str, rows: list[tuple[str, str, str]]) -> None:
    # Plain aligned lines: a rich Table per block costs ~10 ms each to lay out.
    width = max(len(r[0]) for r in rows)
    vwidth = max(len(r[1]) for r in rows)
    # Numbers line up on the right; long values (pole lists) read better left.
    align = ">" if vwidth <= 24 else "<"
    lines = [f"[bold]{title}[/bold]"]
    for name, value, unit in rows:
        shown = value if align == "<" else f"{value:>{vwidth}}"
        lines.append(f"  {name:<{width}}  {shown}  [dim]{unit}[/dim]")
    # One print: each console.print call costs about a third of a millisecond.
    console.print("\n".join(lines), highlight=False, soft_wrap=True)


# A cell: plain text (printed as it is) or (text, rich style) for the whole cell.
Cell = Any

# rich's default table box (HEAVY_HEAD), and the ASCII one for a terminal that cannot show it:
# rules as (left, fill, joint, right), the header's and the rows' vertical edge
_BOX = {"top": "┏━┳┓", "head": "┃", "rule": "┡━╇┩", "row": "│", "bottom": "└─┴┘"}
_ASCII_BOX = {"top": "+-++", "head": "|", "rule": "|-+|", "row": "|", "bottom": "+-++"}


def _widths(natural: list[int], stages: list[list[int]], room: int) -> list[int]:
    # the widest column gives way first, down to the least width of each stage in turn: a number is
    # never broken nor cut short (rich's ellipsis did), so a table that cannot fit is wider than the console
    widths = list(natural)
    for least in stages:
        while sum(widths) > room:
            over = [i for i, w in enumerate(widths) if w > least[i]]
            if not over:
                break
            widths[max(over, key=lambda i: widths[i])] -= 1
    return widths


def _wrap(text: str, width: int, break_words: bool) -> list[str]:
    # greedy word wrap by terminal cells (a wide character counts 2, as rich counts it)
    out: list[str] = []
    line = ""
    for word in text.split():
        while break_words and cell_len(word) > width:  # a header's word, as the last resort
            cut = 1  # the longest start that fits, at least one character
            while cell_len(word[:cut + 1]) <= width:
                cut += 1
            if line:
                out.append(line)
                line = ""
            out.append(word[:cut])
            word = word[cut:]
        joined = f"{line} {word}" if line else word
        if line and cell_len(joined) > width:
            out.append(line)
            line = word
        else:
            line = joined
    return out + [line] if line or not out else out


def _lines(text: str, width: int, header: bool = False) -> list[str]:
    out = []
    for part in text.split("\n"):
        # only a header's word is broken (a narrow column of long numbers under it)
        out += _wrap(part, width, header) if cell_len(part) > width else [part]
    return out


def _markup(text: str, style: str) -> str:
    # the cell's text printed as it is: escape() doubles a final backslash (as one that would escape a
    # tag after it), right before the closing tag of a style but not before the padding
    return f"[{style}]{escape(text)}[/]" if style and text else escape(text + " ")[:-1]


def render_table(console: Console, title: str, columns: list[tuple[str, str]], rows: list[list[Cell]]) -> None:
    """Print a table drawn as rich's default one (heavy-head box, bold header, italic title) and laid
    out here in one pass: the cells are text, so rich's general layout (about 10 ms a table, most of
    ``rfob design``'s rendering) has nothing to add.  ``columns``: (header, justify), justify "left",
    "right" or "center".  When the console is too narrow, the headers of number columns wrap at
    spaces, then text columns, then numbers with their units, the widest column first
    (:func:`_widths`); a word is never broken, only a header's as a last resort.  Cells are text
    (``[bold]`` is printed as it is); tabs are expanded, and a wide character counts two cells, as
    rich counts it."""
    cells = [[(c.expandtabs(), "") if isinstance(c, str) else (c[0].expandtabs(), c[1]) for c in row] for row in rows]
    heads = [h for h, _ in columns]

    def longest(texts: list[list[str]], split: Callable[[str], list[str]]) -> list[int]:
        return [max([1] + [cell_len(w) for t in column for w in split(t)]) for column in texts]

    data = [[r[i][0] for r in cells] for i in range(len(heads))]
    word, header_word = longest(data, str.split), longest([[h] for h in heads], str.split)
    cell = longest(data, lambda t: t.split("\n"))
    natural = [max(c, h) for c, h in zip(cell, longest([[h] for h in heads], lambda t: t.split("\n")))]
    # first the headers of number columns wrap at spaces, then text (left) columns, then numbers with
    # their units ("0.0132 s"), then header words break
    numeric = [justify != "left" for _, justify in columns]
    stages = [[max(c, h) if q else n for c, h, n, q in zip(cell, header_word, natural, numeric)],
              [max(c if q else w, h) for c, w, h, q in zip(cell, word, header_word, numeric)],
              [max(w, h) for w, h in zip(word, header_word)], word]
    widths = _widths(natural, stages, console.width - 3 * len(columns) - 1)
    box = _BOX if (console.encoding or "").lower().startswith("utf") else _ASCII_BOX

    def rule(chars: str) -> str:
        return chars[0] + chars[2].join(chars[1] * (w + 2) for w in widths) + chars[3]

    def block(row: list[tuple[str, str]], edge: str, header: bool) -> list[str]:
        wrapped = [_lines(text, w, header) for (text, _), w in zip(row, widths)]
        height = max(len(w) for w in wrapped)
        if header:  # headers at the bottom of their row, over their column (as rich)
            wrapped = [[""] * (height - len(w)) + w for w in wrapped]
        out = []
        for k in range(height):
            parts = []
            for (_, style), lines, w, (_, justify) in zip(row, wrapped, widths, columns):
                text = lines[k] if k < len(lines) else ""
                pad = w - cell_len(text)
                left = pad if justify == "right" else (pad // 2 if justify == "center" else 0)
                shown = _markup(text, "bold" if header else style)
                parts.append(" " * (left + 1) + shown + " " * (pad - left + 1))
            out.append(edge + edge.join(parts) + edge)
        return out

    out = [f"[italic]{escape(title)}[/italic]", rule(box["top"])]
    out += block([(h, "") for h in heads], box["head"], True)
    out.append(rule(box["rule"]))
    for row in cells:
        out += block(row, box["row"], False)
    out.append(rule(box["bottom"]))
    console.print("\n".join(out), highlight=False, soft_wrap=True)


def _input_rows(values: dict[str, Any]) -> list[tuple[str, str, str]]:
    # option name -> value; None (a term the model does not have) is left out
    return [(name, _objective_text(value) if name == "objective" else fmt(value.value if hasattr(value, "value")
             else value), _INPUT_UNITS.get(name, "")) for name, value in values.items() if value is not None]


def render_performance(console: Console, perf: Any, loop: Any) -> None:
    """The predicted step of the four models (eq. (28)'s F_hat, then the force F), and the control law
    with its numbers."""
    heads = {"eq. (28)": "eq. (28), F_hat", "ideal velocity": "F_hat, ideal velocity (beta != alpha)",
             "F, ideal velocity": "F, ideal velocity", "with g_v": f"with g_v = {fmt(loop.g_v_rad_s)} rad/s",
             "sampled": f"sampled, Ts = {fmt(loop.sample_time_s)} s, delay {loop.delay_samples}"}
    rows = (("rise time 10-90 %", "rise_time_s", "s"), ("settling time 2 %", "settling_time_s", "s"),
            ("overshoot", "overshoot_percent", "%"), ("bandwidth -3 dB", "bandwidth_rad_s", "rad/s"))
    render_table(console, "Predicted F_ref -> F step",
           [("metric", "left")] + [(heads[m.model], "right") for m in perf.models],
           [[label] + [("unstable" if not m.stable else ("-" if not math.isfinite(getattr(m, field))
                        else f"{fmt(getattr(m, field))} {unit}")) for m in perf.models]
            for label, field, unit in rows])
    for title, m, stable in (("Margins at the plant input: loop with g_v", perf.margins_with_velocity_filter,
                              perf.with_velocity_filter.stable),
                             (f"Margins at the plant input: sampled loop (Ts = {fmt(loop.sample_time_s)} s, "
                              f"delay {loop.delay_samples})", perf.margins_sampled, perf.sampled.stable)):
        _key_values(console, title, _margin_rows(m, stable and m is not None))
    mn, kfn = loop.nominal_mass_kg, loop.nominal_thrust_n_per_a
    console.print(
        f"control law: a_des = C_f (F_ref - F_load_hat) = {fmt(loop.c_f_per_kg)} (F_ref - F_load_hat) \\[m/s^2]; "
        f"I = (M_mn a_des + F_dis_hat) / K_Fn = ({fmt(mn)} a_des + F_dis_hat) / {fmt(kfn)} \\[A]",
        highlight=False, soft_wrap=True)


def _loop_inputs(loop: Any) -> dict[str, Any]:
    # check-bounds' inputs: the loop under the option names, without the
    # environment term its model does not have
    absent = {"stiff": "d_env", "damping": "k_env"}.get(loop.env.value)
    return {name: getattr(loop, field) for name, field in _LOOP_INPUTS if name != absent}


def _design_rows(result: Any) -> list[tuple[str, str, str]]:
    rows = []
    is_check = not hasattr(result, "inputs")
    for where, field, label, unit in _DESIGN_ROWS:
        if where == "check" and not is_check:
            continue
        source = result if where == "result" else result.loop
        value = getattr(source, field, None)
        if value is None and field == "gamma":
            continue
        rows.append((label, fmt(value), unit))
    return rows


def _pole_rows(result: Any) -> list[tuple[str, str, str]]:
    rows = [("ideal velocity", ", ".join(fmt(z) for z in result.poles), "")]
    extra = getattr(result, "cancelled_poles", ())
    if extra:
        rows.append(("cancelled modes", ", ".join(fmt(z) for z in extra), ""))
    if result.poles_with_velocity_filter:
        verdict = "stable" if result.stable_with_velocity_filter else "UNSTABLE"
        rows.append((f"with g_v filter ({verdict})",
                     ", ".join(fmt(z) for z in result.poles_with_velocity_filter), ""))
    return [(n, v, u) for n, v, u in rows]


def render_constraints(console: Console, items: tuple[Constraint, ...]) -> None:
    """Constraint findings: verdict, value, bounds and slack (signed relative distance to the bound)."""
    rows = []
    for c in items:
        left = "-inf" if c.lower is None else fmt(c.lower)
        right = "inf" if c.upper is None else fmt(c.upper)
        bounds = (
            f"{'[' if c.lower_inclusive else '('}{left}, {right}{']' if c.upper_inclusive else ')'}"
        )
        margin = c.margin
        rows.append([
            c.description,
            fmt(c.value),
            bounds + (f" {c.unit}" if c.unit else ""),
            "-" if margin is None else f"{margin:+.2%}",
            ("pass", "green") if c.ok else ("FAIL", "bold red"),
        ])
    render_table(console, "Constraints", [("check", "left"), ("value", "right"), ("bounds", "right"), ("slack", "right"),
                                    ("ok", "center")], rows)


def render_result(console: Console, result: Any, *, title: str) -> None:
    """Print a design or a bounds check."""
    inputs = vars(result.inputs) if hasattr(result, "inputs") else _loop_inputs(result.loop)
    _key_values(console, "Inputs", _input_rows(inputs))
    if result.loop is not None:
        console.print()
        _key_values(console, title, _design_rows(result))
        console.print()
        lines = ["[bold]Closed-loop poles[/bold] [dim]rad/s[/dim]"]
        lines += [f"  {name}: {value}" for name, value, _ in _pole_rows(result)]
        console.print("\n".join(lines), highlight=False, soft_wrap=True)
    if result.constraints:
        console.print()
        render_constraints(console, tuple(result.constraints) + tuple(getattr(result, "implementation_checks", ())))
    sampled = getattr(result, "sampled", None)
    if sampled is not None:
        console.print()
        lp = sampled.loop
        _key_values(console, f"Sampled loop (Ts = {lp.sample_time_s:g} s, delay {lp.delay_samples}, velocity "
                             f"{lp.velocity_discretization}, DOB {lp.dob_discretization}, RFOB {lp.rfob_discretization})",
                    [("spectral radius, least damping", f"{sampled.spectral_radius:.6f}, {sampled.least_damping:.3f}", ""),
                     *_margin_rows(sampled.margins, sampled.stable)])
        if result.margins_continuous is not None:
            _key_values(console, "Continuous loop with g_v, margins at the plant input",
                        _margin_rows(result.margins_continuous, result.stable_with_velocity_filter))
        console.print(f"the exit code follows: {', '.join(result.required)}", highlight=False, soft_wrap=True)
    lines = [f"[dim]choice[/dim] {c.parameter} = {fmt(c.value)}: {c.rule}" for c in getattr(result, "choices", ())]
    lines += [f"[yellow]warning[/yellow] {w}" for w in result.warnings]
    if result.feasible:
        lines.append("[bold green]feasible: every constraint is met[/bold green]")
    else:
        lines.append(f"[bold red]not feasible[/bold red]: {result.reason}")
    console.print("\n".join(lines), highlight=False, soft_wrap=True)


def _metric_table(console: Console, report: Any) -> None:
    infos = (report.estimate_info, report.true_info, report.model_info)
    rows = (
        ("RiseTime (s)", "rise_time_s"),
        ("SettlingTime (s)", "settling_time_s"),
        ("Overshoot (%)", "overshoot_percent"),
        ("Peak (N)", "peak"),
        ("PeakTime (s)", "peak_time_s"),
        ("SteadyStateValue (N)", "steady_state_value"),
        ("SteadyStateError (N)", "steady_state_error"),
    )
    render_table(console, "Force step response",
           [("metric", "left"), ("F_load_hat (RFOB)", "right"), ("F_load (true)", "right"), (report.model.column, "right")],
           [[label, *(fmt(getattr(i, field)) if i is not None else "-" for i in infos)] for label, field in rows])


def render_simulation(console: Console, source: str, result: Any, report: Any, spec: Any = None) -> None:
    """Print a simulation run and its validation (``source``: where the design came from)."""

    c = result.loop
    alpha = result.summary()["alpha"]
    # source may be a file name: no markup ("[/x]" would raise), no control characters
    _key_values(console, f"Design ({escape(printable(source))})", [
        ("alpha, beta", f"{alpha:.4g}, {c.beta:.4g}", ""),
        ("g_DOB, g_RFOB", f"{c.g_dob_rad_s:.5g}, {c.g_rfob_rad_s:.5g}", "rad/s"),
        ("C_f", fmt(c.c_f_per_kg), "1/kg"),
        ("g_v", fmt(math.inf if result.ideal_velocity else c.g_v_rad_s), "rad/s"),
    ])
    console.print()
    st = result.settings
    _key_values(console, "True plant and run", [
        ("M_m, K_F", f"{result.plant.mass_kg:.5g}, {result.plant.thrust_coefficient_n_per_a:.5g}", "kg, N/A"),
        ("K_env, D_env", f"{result.environment.stiffness_n_per_m:.5g}, {result.environment.damping_n_s_per_m:.5g}", "N/m, N s/m"),
        ("duration, Ts, sub-steps", f"{st.duration_s:g}, {st.sample_time_s:g}, {st.substeps}", "s, s, -"),
        ("reference", f"{result.reference.kind} {fmt(result.reference.amplitude_n)}", "N"),
        ("kernel", result.backend, ""),
    ])
    console.print()
    if result.divergence is not None:
        console.print(f"[bold red]diverged[/bold red]: {result.divergence.message}", highlight=False, soft_wrap=True)
    else:
        _metric_table(console, report)
        _key_values(console, f"Deviation from the {report.model.label}", [
            ("RMS, max (F_load_hat)", f"{report.rms_deviation_estimate_n:.4g}, {report.max_deviation_estimate_n:.4g}", "N"),
            ("RMS, max (F_load)", f"{report.rms_deviation_true_n:.4g}, {report.max_deviation_true_n:.4g}", "N"),
        ])
        if result.contact_time_s == result.contact_time_s and result.settings.initial_gap_m > 0:
            console.print(f"contact at {result.contact_time_s:.4g} s, peak contact force {result.impact_force_n:.4g} N "
                          f"at {result.impact_time_s:.4g} s", highlight=False, soft_wrap=True)
    if report.validated:
        console.print(f"[bold green]follows the model[/bold green]: the simulated loop follows the {report.model.label}")
    else:
        console.print("[bold red]does not follow the model[/bold red]: " + "; ".join(report.reasons), highlight=False,
                      soft_wrap=True)
    if spec is not None:
        limits = []
        if spec.spec.max_overshoot_percent is not None:
            limits.append(f"overshoot {spec.overshoot_percent:.4g} % (<= {spec.spec.max_overshoot_percent:g} %)")
        if spec.spec.max_settling_time_s is not None:
            limits.append(f"settling {spec.settling_time_s:.4g} s (<= {spec.spec.max_settling_time_s:g} s)")
        if spec.met:
            console.print("[bold green]meets the spec[/bold green]: " + ", ".join(limits), highlight=False,
                          soft_wrap=True)
        else:
            console.print("[bold red]does not meet the spec[/bold red]: " + "; ".join(spec.reasons),
                          highlight=False, soft_wrap=True)


def render_batch(console: Console, loop: Any, batch: Any) -> None:
    """Print a Monte Carlo summary."""
    w = batch.worst_case
    _key_values(console, f"Monte Carlo ({batch.n_runs} runs, seed {batch.spec.seed})", [
        ("follow the model", f"{batch.n_validated} ({batch.fraction_validated:.1%})", ""),
        ("diverged", str(batch.n_diverged), ""),
        ("worst overshoot", fmt(batch.worst_overshoot_percent), "%"),
        ("worst case: run", str(w.index), ""),
        ("worst case: M_m, K_F", f"{w.plant.mass_kg:.5g}, {w.plant.thrust_coefficient_n_per_a:.5g}", "kg, N/A"),
        ("worst case: K_env, D_env", f"{w.environment.stiffness_n_per_m:.5g}, {w.environment.damping_n_s_per_m:.5g}", "N/m, N s/m"),
        ("samples, wall time", f"{batch.samples_simulated:.3g}, {batch.wall_time_s:.3g}", "-, s"),
    ])
    if w.reasons:
        console.print("worst case: " + "; ".join(w.reasons), highlight=False, soft_wrap=True)
    if batch.n_validated == batch.n_runs:
        console.print("[bold green]every run follows the model[/bold green]")
    else:
        console.print(f"[bold red]{batch.n_runs - batch.n_validated} run(s) do not follow the model[/bold red]")


def render_identification(console: Console, result: Any, design: Any = None) -> None:
    """Print identified parameters, their convergence and the implied design."""
    rows = []
    for phase in (result.free, result.contact):
        if phase is None:
            continue
        for p in phase.parameters:
            when = f"{p.convergence_time_s:.4g} s" if p.converged else ("no", "red")
            bounds = f"{p.lower_bound:.3g}..{p.upper_bound:.3g}"
            rows.append([phase.phase, p.symbol, f"{p.value:.6g}", f"{p.std_error:.2g}", p.unit, when,
                         (bounds + " at bound", "yellow") if p.at_bound else bounds])
    render_table(console, "Identified parameters (RLS with projection, eqs. (42)-(47))",
           [("phase", "left"), ("param.", "left"), ("value", "right"), ("std. err.", "right"), ("unit", "left"),
            ("converged", "right"), ("bounds", "right")], rows)
    # markup off: header cells such as "t [ms]" are not rich tags
    console.print(f"estimates: {result.units_note}", highlight=False, soft_wrap=True, markup=False)
    for line in result.log_columns:
        console.print(f"column {line}", highlight=False, soft_wrap=True, markup=False)
    console.print(f"phases: {result.phase_rule}", highlight=False, soft_wrap=True, markup=False)
    for line in result.phase_runs:
        console.print(f"  {line}", highlight=False, soft_wrap=True, markup=False)
    rows = [("samples free, contact", f"{result.free_samples}, {result.contact_samples}", ""),
            ("phases from", result.phase_source, "")]
    if result.rfob_error_rms_n is not None:
        rows.append(("RFOB vs force sensor, RMS / max", f"{result.rfob_error_rms_n:.4g} / {result.rfob_error_max_n:.4g}", "N"))
    _key_values(console, "Log", rows)
    for warning in result.warnings:
        console.print(f"[yellow]warning[/yellow] {escape(warning)}", highlight=False, soft_wrap=True)
    inp = result.design_inputs
    if inp is not None:
        console.print(
            f"implied design inputs: --env {inp.env.value} --mass {inp.mass:.6g} --thrust {inp.thrust:.6g} "
            f"--gv {inp.gv:.6g}" + (f" --d-env {inp.d_env:.6g}" if inp.d_env is not None else "")
            + (f" --k-env {inp.k_env:.6g}" if inp.k_env is not None else ""),
            highlight=False,
        )
    if design is not None:
        console.print()
        render_result(console, design, title=f"Design on the estimates ({design.inputs.env.value} environment)")
    elif result.converged:
        console.print("[bold green]every estimate converged[/bold green]")
    else:
        console.print("[bold red]not every estimate converged[/bold red]")


def _zeros_text(zeros: Any) -> str:
    return ", ".join(fmt(complex(z)) for z in zeros) if zeros else "none"


def render_stability(console: Console, report: Any, locus: Any = None, *, sampled: Any = None,
                     margins: Any = None, ideal: bool = False) -> None:
    """Print the stability analysis of a loop, and its sampled loop when given."""
    i = report.inputs
    _key_values(console, f"Loop ({report.model})", [
        ("env", i.env.value, ""),
        ("alpha, beta", f"{i.alpha:.4g}, {i.beta:.4g}", ""),
        ("g_DOB, g_RFOB", f"{i.g_dob:.5g}, {i.g_rfob:.5g}", "rad/s"),
        ("M_m, g_v", f"{i.mass:.5g}, {i.gv:.5g}", "kg, rad/s"),
        ("K_env, D_env", f"{i.k_env:.5g}, {i.d_env:.5g}", "N/m, N s/m"),
    ])
    console.print()
    crit = "stable for every C_f > 0" if report.critical_c_f is None else f"{report.critical_c_f:.6g}"
    rows = [("critical C_f", crit, "" if report.critical_c_f is None else "1/kg"),
            ("open-loop relative degree", str(report.relative_degree), ""),
            ("RHP zeros", _zeros_text(report.rhp_zeros), "rad/s"),
            ("RHP zeros from", ", ".join(report.rhp_zero_causes) or "-", "")]
    if report.critical.crossing_frequency is not None:
        rows.insert(1, ("imaginary-axis crossing", f"{report.critical.crossing_frequency:.5g}", "rad/s"))
    if report.c_f is not None:
        gm = "inf" if report.gain_margin == float("inf") else f"{report.gain_margin:.4g} ({report.gain_margin_db:.3g} dB)"
        rows += [("C_f", f"{report.c_f:.6g}", "1/kg"), ("gain margin", gm, ""),
                 ("poles at C_f", ", ".join(fmt(complex(z)) for z in report.poles), "rad/s")]
    _key_values(console, "Stability", rows)
    if locus is not None:
        mr = locus.max_real_part
        import numpy as np

        stable = np.asarray(mr) < 0
        console.print(
            f"locus over {locus.parameter} {fmt(float(locus.values[0]))}..{fmt(float(locus.values[-1]))} {locus.unit}: "
            f"stable at {int(stable.sum())} of {stable.size} points", highlight=False, soft_wrap=True)
    if margins is not None:
        _key_values(console, f"Margins at the plant input, continuous ({report.model})",
                    _margin_rows(margins, bool(report.stable)))
    if sampled is not None:
        lp = sampled.loop
        rows = [("Ts, delay", f"{lp.sample_time_s:g}, {lp.delay_samples}", "s, samples"),
                ("discretisation", f"velocity {lp.velocity_discretization}, DOB {lp.dob_discretization}, "
                                   f"RFOB {lp.rfob_discretization}", ""),
                ("spectral radius", f"{sampled.spectral_radius:.6f}", ""),
                ("least damping", f"{sampled.least_damping:.3f}", ""),
                *_margin_rows(sampled.margins, sampled.stable)]
        _key_values(console, "Sampled loop (ZOH plant, as the drive runs it)", rows)
    continuous = "stable" if report.stable else "unstable"
    if report.stable is None:
        console.print("no C_f given: only the critical gain is reported")
    elif sampled is None or ideal:
        word = "stable" if report.stable else "unstable"
        colour = "green" if report.stable else "red"
        extra = "" if sampled is None else f" (continuous loop, --ideal; the sampled loop is " \
            f"{'stable' if sampled.stable else 'unstable'})"
        console.print(f"[bold {colour}]{word} at this C_f[/bold {colour}]{extra}")
    else:
        colour = "green" if sampled.stable else "red"
        console.print(f"[bold {colour}]{'stable' if sampled.stable else 'unstable'} at this C_f[/bold {colour}]"
                      f" (the sampled loop; the continuous loop is {continuous})")


def _margin_rows(m: Any, stable: bool = True) -> list:
    """Gain (up), phase (lag) and delay margins and the modulus margin, as key-value rows
    (margins of an unstable loop say nothing: then a single row says so)."""
    import math

    if not stable:
        return [("margins", "none: the closed loop is unstable", "")]
    g = m.gain_increase_margin
    # a phase crossover where |L| < 1e-6 (e.g. near DC) is no robustness limit a drive can reach
    gm = "inf" if math.isinf(g) else ("> 1e6" if g > 1e6 else f"{g:.4g} ({20 * math.log10(g):.3g} dB)")
    dm = "inf" if math.isinf(m.delay_margin_s) else f"{m.delay_margin_s:.4g}"
    rows = [("gain margin", gm, ""), ("phase margin (lag)", f"{m.lag_margin_deg:.4g}", "deg"),
            ("delay margin", dm, "s")]
    if m.sample_time_s is not None and math.isfinite(m.delay_margin_samples):
        rows.append(("delay margin", f"{m.delay_margin_samples:.4g}", "samples"))
    rows.append(("modulus margin 1/max|S|", f"{m.modulus_margin:.4g}", ""))
    return rows


def render_sensitivity(console: Console, results: Any) -> None:
    """Print DOB sensitivity peaks, one row per alpha*g_DOB."""
    heads = ("alpha*g_DOB (rad/s)", "xi (4)", "S peak (dB) @ rad/s", "T peak (dB) @ rad/s", "T bandwidth (rad/s)", "(5)")
    render_table(console, "DOB sensitivity and co-sensitivity (eqs. (2)-(5))", [(h, "right") for h in heads], [[
        fmt(r.alpha_g), fmt(r.xi),
        f"{r.sensitivity_peak_db:.3g} @ {fmt(r.sensitivity_peak_frequency)}",
        f"{r.cosensitivity_peak_db:.3g} @ {fmt(r.cosensitivity_peak_frequency)}",
        fmt(r.cosensitivity_bandwidth),
        ("holds", "green") if r.bound_5_holds else ("violated", "red"),
    ] for r in results])


def render_sweep(console: Console, summary: Any) -> None:
    """Print a sweep (its :class:`~rfob_cli.synthesis.sweep.SweepSummary`): a few rows spread over the
    range and the counts."""
    n = summary.points
    shown = summary.shown
    render_table(console, f"Sweep of {summary.variable} ({summary.env.value} environment, {n} points)",
           [(h, "right") for h in (summary.variable, "feasible", "alpha*g", "C_f", "xi", "w_n", "p", "eta")],
           [[fmt(float(shown["values"][j])), "yes" if shown["feasible"][j] else ("no", "red"),
             *(_cell(shown[f], j) for f in ("alpha_g", "c_f", "xi", "wn", "p", "eta"))] for j in range(summary.rows.size)])
    nf = summary.n_feasible
    console.print(f"{nf} of {n} points feasible" + ("" if nf == n else " [red](see --json/--csv for which)[/red]"),
                  highlight=False, soft_wrap=True)
    obj = summary.inputs.objective
    lines = [f"objective: {_objective_text(obj)}"]
    if summary.n_anchors is not None:
        # the unit in brackets escaped: the line is printed with markup (the jumps' colour), where "[s]" was
        # read as a strike-through tag and dropped
        figure = r"bandwidth \[rad/s]" if obj.name == "bandwidth" else r"2 % settling time of F = (1 + s/g) F_hat \[s]"
        if summary.n_anchors:
            lo, hi = summary.figure_range
            lines.append(f"solved at {summary.n_anchors} anchor point{'s' if summary.n_anchors > 1 else ''} "
                         f"({figure}: {fmt(lo)} to "
                         f"{fmt(hi)}); between them interpolated, every constraint checked")
        for j in summary.jumps:
            keys = [k for k in j if k.endswith("_from") and k != "figure_from"]
            v = keys[0][: -len("_from")]
            span = f"{v} {fmt(j[v + '_from'])} -> {fmt(j[v + '_to'])}"
            fig = "" if j["figure_from"] is None else f": {fmt(j['figure_from'])} -> {fmt(j['figure_to'])}"
            lines.append(f"[yellow]jump[/yellow] {span}{fig} ({j['cause']})")
    console.print("\n".join(lines), highlight=False, soft_wrap=True)


def render_sweep_drive(console: Console, drive: Any, problem: str | None) -> None:
    """The sweep's designs judged on the sampled loop the drive runs (a
    :class:`~rfob_cli.analysis.drive.SweepDriveCheck`); ``problem``: where it cannot run them."""
    if problem is not None:
        console.print(f"[red]not usable as implemented:[/red] {problem}", highlight=False, soft_wrap=True)
        return
    n, m = len(drive.checked_index), len(drive.judged_index)
    head = f"sampled loop ({sweep_drive_settings(drive)})"
    if n == 0:
        console.print(f"{head}: not judged, no point judged has a design", highlight=False, soft_wrap=True)
        return
    points = f"point{'s' if n > 1 else ''}"
    if drive.every_point_judged:
        where = f"at {'all ' if n > 1 else 'the '}{n} {points}" + ("" if n == m else f" with a design ({m - n} without)")
    else:
        where = (f"at the {n} {points}" + ("" if n == m else f" with a design of the {m}") + " judged"
                 f" (of {drive.points}, evenly spaced; the points between not judged)")
    console.print(f"{head}: stable {where}", highlight=False, soft_wrap=True)


def sweep_drive_settings(drive: Any) -> str:
    """``Ts = ... s, delay ..., <discretisation>`` of a :class:`~rfob_cli.analysis.drive.SweepDriveCheck`."""
    methods = {drive.velocity_discretization, drive.dob_discretization, drive.rfob_discretization}
    how = methods.pop() if len(methods) == 1 else (f"velocity {drive.velocity_discretization}, DOB "
                                                   f"{drive.dob_discretization}, RFOB {drive.rfob_discretization}")
    return f"Ts = {drive.sample_time_s:g} s, delay {drive.delay_samples}, {how}"


def _cell(column: Any, j: int) -> str:
    if column is None:
        return "-"
    value = float(column[j])
    return "-" if value != value else fmt(value)


def render_adaptive(console: Console, adaptive: Any, fixed: Any, comparison: Any, metrics: Any, *,
                    scenario: dict[str, Any] | None = None, limit_cycle: Any = None) -> None:
    """Print the adaptive run: scenario (custom: what changed), updates, final design, adaptive against
    fixed, and the friction limit cycle that keeps it out of the band (if one does)."""
    sc = adaptive.scenario
    title = f"Scenario: {sc.name}"
    if scenario is not None and scenario.get("changed"):
        title += f" ({scenario['based_on']} with {', '.join('--' + k for k in scenario['changed'])})"
    _key_values(console, title, [
        ("true M_m, K_F", f"{sc.plant.mass_kg:.5g}, {sc.plant.thrust_coefficient_n_per_a:.5g}", "kg, N/A"),
        ("true K_env, D_env", f"{sc.environment.stiffness_n_per_m:.5g}, {sc.environment.damping_n_s_per_m:.5g}", "N/m, N s/m"),
        ("initial alpha, g, C_f", f"{sc.alpha:.4g}, {sc.g_rad_s:.5g}, {sc.force_gain_per_kg:.5g}", "-, rad/s, 1/kg"),
        ("duration, Ts, I_max", f"{sc.duration_s:g}, {sc.sample_time_s:g}, {sc.current_limit_a:g}", "s, s, A"),
    ])
    render_table(console, "Updates (no update during the contact transition)",
           [("time (s)", "left"), ("kind", "left"), ("what was identified and applied", "left")],
           [[f"{u.time_s:.4g}", u.kind, u.note or ""] for u in adaptive.updates])
    # From the final controller, not summary(): that computes the estimate
    # traces (about 0.2 s) which the table does not show.
    fc = adaptive.final_controller
    _key_values(console, "Final loop", [
        ("alpha*g, g", f"{sc.alpha * fc.g_dob_rad_s:.5g}, {fc.g_dob_rad_s:.5g}", "rad/s"),
        ("C_f", f"{fc.c_f_per_kg:.5g}", "1/kg"),
        ("M_mn, M_hat", f"{fc.nominal_mass_kg:.5g}, {fc.identified_mass_kg:.5g}", "kg"),
    ])
    rows = (("Overshoot (%) (incl. impact)", "overshoot_percent"), ("Peak (N)", "peak_force_n"),
            ("Oscillation p-p, last 2 s (N)", "oscillation_amplitude_n"),
            ("Envelope decay (1/s)", "oscillation_decay_per_s"), ("SettlingTime 2 % (s)", "settling_time_s"),
            ("SteadyStateError (N)", "steady_state_error_n"))
    def cell(m: Any, field: str) -> str:
        if field == "settling_time_s" and not m.settled:
            return "not settled"
        return fmt(getattr(m, field))

    render_table(console, "Force response from the last contact (true force)",
           [("metric", "left"), ("adaptive", "right")] + [("fixed", "right")] * (comparison is not None),
           [[label, cell(metrics, field)] + ([] if comparison is None else [cell(comparison.fixed, field)])
            for label, field in rows])
    if adaptive.diverged:
        console.print(f"[bold red]adaptive run diverged[/bold red]: {adaptive.divergence_message}", highlight=False, soft_wrap=True)
    elif metrics.settled:
        console.print("[bold green]the adaptive run settles[/bold green]")
    else:
        console.print("[bold red]the adaptive run does not settle[/bold red]")
        if limit_cycle is not None:
            console.print(f"finding: {limit_cycle.message()}", highlight=False, soft_wrap=True)


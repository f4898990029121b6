"""The design report as one self-contained HTML page: formats, never computes.

:func:`render_html` takes a :class:`~rfob_cli.report.contents.DesignReport` and returns one HTML
string: inline CSS, no script, no external URL, the figures drawn by :mod:`rfob_cli.plots` (root
locus, Bode and Nyquist, the simulated step) embedded as base64 PNG.  Every section is a
``<section id="...">`` of :data:`SECTIONS`, every figure an ``<img>`` inside a ``<figure
id="fig-...">``, every number of a table a cell carrying its exact value in ``data-value`` (what it
shows is rounded to 5 significant figures).  All text that comes from the user (the command line,
file names, messages that quote them) is escaped with :func:`html.escape`.

matplotlib is the optional extra ``plot``: without it the figures raise
:class:`~rfob_cli.errors.MissingExtraError` (a report without a loop has no figure and needs none).
"""

from __future__ import annotations

import base64
import math
from html import escape
from typing import Any, Callable, Iterable

from rfob_cli.io.text import fmt, objective_text
from rfob_cli.report.contents import DesignReport

__all__ = ["SECTIONS", "FIGURES", "render_html"]

SECTIONS = (
    ("inputs", "Inputs"),
    ("design", "Design and its choices"),
    ("constraints", "Constraints"),
    ("poles", "Closed-loop poles"),
    ("margins", "Stability margins at the plant input"),
    ("predicted", "Predicted F_ref -> F step"),
    ("simulation", "Simulated step response"),
    ("root-locus", "Root locus over C_f"),
    ("bode", "Bode and Nyquist of the loop gain"),
    ("controller", "Exported controller"),
    ("reproduce", "Reproduce"),
)
"""(id, heading) of every section, in page order."""

FIGURES = ("fig-simulation", "fig-root-locus", "fig-bode")
"""The ids of the figures a report with a loop embeds."""

_CSS = """
body{font:15px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;color:#1d232a;margin:0;background:#f4f6f8}
main{max-width:1100px;margin:0 auto;padding:1.5em 1.5em 3em}
header{background:#fff;border-bottom:1px solid #d9dee3;padding:1em 1.5em}
header h1{margin:0;font-size:1.5em}header p{margin:.2em 0;color:#55606b}
nav{font-size:.9em;margin-top:.5em}nav a{margin-right:.9em;color:#0b5cad;text-decoration:none}
section{background:#fff;border:1px solid #d9dee3;border-radius:6px;padding:.6em 1.2em 1em;margin:1.2em 0}
h2{font-size:1.2em;margin:.5em 0 .6em;border-bottom:1px solid #e6e9ec;padding-bottom:.3em}
h3{font-size:1em;margin:1em 0 .4em}
table{border-collapse:collapse;margin:.3em 0 .8em;font-size:.92em}
th,td{border:1px solid #dde2e6;padding:.25em .6em;text-align:left;vertical-align:top}
th{background:#eef1f4;font-weight:600}td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
.pass{color:#1a7f37;font-weight:600}.fail{color:#c62828;font-weight:700}
.verdict{padding:.7em 1em;border-radius:6px;margin:1em 0;font-weight:600}
.verdict.ok{background:#e8f5ec;border:1px solid #9fd3ae;color:#14612b}
.verdict.bad{background:#fdecec;border:1px solid #f0a8a8;color:#8e1c1c}
.verdict ul{margin:.3em 0 0;font-weight:400}
.warn{color:#8a5a00}.muted{color:#66717c}
figure{margin:.5em 0}figure img{max-width:100%;height:auto;border:1px solid #e6e9ec}
figcaption{font-size:.88em;color:#55606b}
pre{background:#f6f8fa;border:1px solid #e1e4e8;padding:.7em;overflow-x:auto;font-size:.85em;line-height:1.35}
"""


# ------------------------------------------------------------------ formatting


def _text(value: Any) -> str:
    """A value as page text (:func:`~rfob_cli.io.text.fmt`: 5 significant figures), escaped."""
    return escape(fmt(value.value if hasattr(value, "value") else value))  # an enum (Env) by its value


def _cell(value: Any, unit: str = "") -> str:
    """A table cell; a number right-aligned with its exact value in ``data-value``."""
    if isinstance(value, float) and math.isnan(value):
        return '<td class="num" data-value="nan">-</td>'  # e.g. no phase crossover: no frequency to name
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        shown = _text(float(value) if isinstance(value, float) else value)
        return f'<td class="num" data-value="{float(value)!r}">{shown}{" " + escape(unit) if unit else ""}</td>'
    return f"<td>{_text(value)}{' ' + escape(unit) if unit and value is not None else ''}</td>"


def _table(head: Iterable[str], rows: Iterable[Iterable[str]]) -> str:
    """``rows`` of ready cells (``<td>...``) under the escaped ``head``."""
    heads = "".join(f"<th>{escape(h)}</th>" for h in head)
    body = "".join(f"<tr>{''.join(r)}</tr>" for r in rows)
    return f"<table><thead><tr>{heads}</tr></thead><tbody>{body}</tbody></table>"


def _key_values(rows: Iterable[tuple[str, Any, str]]) -> str:
    """A two-column table: name, value (with its unit)."""
    return _table(("quantity", "value"), ([f"<th>{escape(n)}</th>", _cell(v, u)] for n, v, u in rows))


def _verdict(ok: bool) -> str:
    return '<span class="pass">pass</span>' if ok else '<span class="fail">FAIL</span>'


def _png(png: bytes, fig_id: str, alt: str, caption: str) -> str:
    data = base64.b64encode(png).decode("ascii")
    return (f'<figure id="{fig_id}"><img alt="{escape(alt)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{escape(caption)}</figcaption></figure>")


def _nothing(why: str) -> str:
    return f'<p class="muted">{escape(why)}</p>'


# ------------------------------------------------------------------ sections

_INPUT_ROWS = (
    ("environment model", "env", ""), ("motor mass M_m", "mass_kg", "kg"),
    ("thrust coefficient K_F = K_Fn", "thrust_n_per_a", "N/A"), ("velocity-filter cut-off g_v", "g_v_rad_s", "rad/s"),
    ("environment damping D_env", "d_env_n_s_per_m", "N s/m"), ("environment stiffness K_env", "k_env_n_per_m", "N/m"),
)
_IMPLEMENTATION_ROWS = (
    ("sample time Ts", "sample_time_s", "s"), ("computation delay", "delay_samples", "samples"),
    ("velocity discretisation", "velocity_discretization", ""), ("DOB discretisation", "dob_discretization", ""),
    ("RFOB discretisation", "rfob_discretization", ""),
)


def _inputs(r: DesignReport) -> str:
    out = [f"<p>source: {escape(r.source)}</p>"]
    if r.design is not None:
        i = r.design.inputs
        rows = [("environment model", i.env, ""), ("motor mass M_m", i.mass, "kg"),
                ("thrust coefficient K_F = K_Fn", i.thrust, "N/A"), ("velocity-filter cut-off g_v", i.gv, "rad/s"),
                ("environment damping D_env", i.d_env, "N s/m"), ("environment stiffness K_env", i.k_env, "N/m"),
                ("nominal-inertia ratio alpha", i.alpha, "")]
        out.append(_key_values((n, v, u) for n, v, u in rows if v is not None))
    else:
        out.append(_key_values((n, getattr(r.loop, f), u) for n, f, u in _INPUT_ROWS))
    if r.loop is not None:
        out.append("<h3>Implementation</h3>")
        out.append(_key_values((n, getattr(r.loop, f), u) for n, f, u in _IMPLEMENTATION_ROWS))
    return "".join(out)


_LOOP_ROWS = (
    ("alpha*g_DOB", "alpha_g_rad_s", "rad/s"), ("alpha", "alpha", ""), ("beta", "beta", ""),
    ("g_DOB", "g_dob_rad_s", "rad/s"), ("g_RFOB", "g_rfob_rad_s", "rad/s"),
    ("M_mn (nominal mass)", "nominal_mass_kg", "kg"), ("C_f (force gain)", "c_f_per_kg", "1/kg"),
)
_SHAPE_ROWS = (("xi", "xi", ""), ("w_n", "wn", "rad/s"), ("k = w_n/sqrt(K/M)", "k", ""), ("p", "p", "rad/s"),
               ("eta = p/(xi w_n)", "eta", ""), ("gamma", "gamma", ""))


def _design(r: DesignReport) -> str:
    d, out = r.design, []
    if d is not None:
        i = d.inputs
        out.append(f"<p>objective: {escape(objective_text(i.objective))}</p>")
        fixed = [(n, getattr(i, n)) for n in ("xi", "eta", "gamma") if getattr(i, n) is not None]
        out.append("<p>fixed by the user: " + (", ".join(f"{n} = {_text(v)}" for n, v in fixed) or "none") + "</p>")
        out.append('<p>feasible: <span class="pass">yes</span></p>' if d.feasible else
                   f'<p>feasible: <span class="fail">no</span>: {escape(str(d.reason))}</p>')
    else:
        out.append(f"<p>the loop as read from the {escape(r.source)}: nothing was chosen here</p>")
    if r.loop is not None:
        out.append("<h3>Loop</h3>")
        shape = d if d is not None else r.check
        rows = [(n, getattr(r.loop, f), u) for n, f, u in _LOOP_ROWS]
        rows += [(n, getattr(shape, f, None), u) for n, f, u in _SHAPE_ROWS if getattr(shape, f, None) is not None]
        out.append(_key_values(rows))
        out.append(f"<p>control law: a_des = C_f (F_ref - F_load_hat); I = (M_mn a_des + F_dis_hat) / K_Fn, "
                   f"C_f = {_text(r.loop.c_f_per_kg)} 1/kg, M_mn = {_text(r.loop.nominal_mass_kg)} kg, "
                   f"K_Fn = {_text(r.loop.nominal_thrust_n_per_a)} N/A</p>")
    choices = getattr(d, "choices", ())
    if choices:
        out.append("<h3>Choices</h3>")
        out.append(_table(("parameter", "value", "rule"),
                          ([_cell(c.parameter), _cell(c.value), _cell(c.rule)] for c in choices)))
    if r.warnings:
        out.append("<h3>Warnings</h3><ul>" + "".join(f'<li class="warn">{escape(w)}</li>' for w in r.warnings)
                   + "</ul>")
    return "".join(out)


def _bounds(c: Any) -> str:
    left = "-inf" if c.lower is None else _text(c.lower)
    right = "inf" if c.upper is None else _text(c.upper)
    unit = f" {escape(c.unit)}" if c.unit else ""
    return f"<td>{'[' if c.lower_inclusive else '('}{left}, {right}{']' if c.upper_inclusive else ')'}{unit}</td>"


def _constraints(r: DesignReport) -> str:
    items = tuple(r.design.constraints) if r.design is not None else ()
    if r.check is not None:
        items = (items or tuple(r.check.constraints)) + tuple(r.check.implementation_checks)
    if not items:
        return _nothing("no constraint was evaluated")
    rows = ([_cell(c.description), _cell(c.value), _bounds(c),
             "<td>-</td>" if c.margin is None else f'<td class="num" data-value="{c.margin!r}">{c.margin:+.2%}</td>',
             f"<td>{_verdict(c.ok)}</td>"] for c in items)
    return ('<p class="muted">slack: signed relative distance to the bound (negative: violated)</p>'
            + _table(("check", "value", "bounds", "slack", "ok"), rows))


def _pole_table(poles: Iterable[complex]) -> str:
    return _table(("Re s [rad/s]", "Im s [rad/s]"), ([_cell(p.real), _cell(p.imag)] for p in poles))


def _poles(r: DesignReport) -> str:
    if r.loop is None:
        return _nothing("no loop: no poles")
    src = r.design if r.design is not None else r.check
    out = ["<h3>Continuous, ideal velocity (eq. (28))</h3>", _pole_table(src.poles)]
    cancelled = getattr(src, "cancelled_poles", ())
    if cancelled:
        out += ["<p>cancelled modes (not seen from F_ref):</p>", _pole_table(cancelled)]
    word = "stable" if src.stable_with_velocity_filter else "UNSTABLE"
    least = getattr(src, "least_damping_with_velocity_filter", None)
    out += [f"<h3>Continuous, with the velocity filter g_v ({word}"
            f"{'' if least is None else f', least damping {least:.3f}'})</h3>",
            _pole_table(src.poles_with_velocity_filter)]
    s = r.check.sampled
    out.append(f"<h3>Sampled (Ts = {_text(s.sample_time_s)} s, delay {s.loop.delay_samples}): "
               f"{'stable' if s.stable else 'UNSTABLE'}, spectral radius {s.spectral_radius:.6f}, "
               f"least damping {s.least_damping:.3f}</h3>")
    rows = []
    for z, q in zip(s.poles_z, s.poles_s):
        rows.append([_cell(z.real), _cell(z.imag), _cell(abs(z)), _cell(q.real), _cell(q.imag)])
    out.append(_table(("Re z", "Im z", "|z|", "Re s = Re ln(z)/Ts [rad/s]", "Im s [rad/s]"), rows))
    return "".join(out)


_MARGIN_ROWS = (
    ("gain margin (increase)", "gain_increase_margin", ""), ("gain margin", "gain_margin_db", "dB"),
    ("at (phase crossover)", "phase_crossover_rad_s", "rad/s"), ("phase margin (lag)", "lag_margin_deg", "deg"),
    ("at (gain crossover)", "gain_crossover_rad_s", "rad/s"), ("delay margin", "delay_margin_s", "s"),
    ("delay margin", "delay_margin_samples", "samples"), ("modulus margin 1/max|S|", "modulus_margin", ""),
    ("at", "modulus_frequency_rad_s", "rad/s"),
)


def _margins(r: DesignReport) -> str:
    if r.performance is None:
        return _nothing("no loop: no margins")
    p = r.performance
    columns = ((f"continuous with g_v = {_text(r.loop.g_v_rad_s)} rad/s", p.margins_with_velocity_filter),
               (f"sampled, Ts = {_text(p.sample_time_s)} s, delay {p.delay_samples}", p.margins_sampled))
    rows = []
    for name, field, unit in _MARGIN_ROWS:
        cells = [f"<th>{escape(name)}</th>"]
        for _, m in columns:
            cells.append('<td class="fail">none: unstable</td>' if m is None else _cell(getattr(m, field), unit))
        rows.append(cells)
    out = [_table(("margin (loop broken at the plant input)", *(h for h, _ in columns)), rows)]
    if r.stability is not None:
        st = r.stability
        crit = "stable for every C_f > 0" if st.critical_c_f is None else f"{_text(st.critical_c_f)} 1/kg"
        out.append(f"<p>continuous loop ({escape(st.model)}): critical C_f {crit}, gain margin on C_f "
                   f"{_text(st.gain_margin)}</p>")
    return "".join(out)


_STEP_ROWS = (("rise time 10-90 %", "rise_time_s", "s"), ("settling time 2 %", "settling_time_s", "s"),
              ("overshoot", "overshoot_percent", "%"), ("bandwidth -3 dB", "bandwidth_rad_s", "rad/s"),
              ("DC gain", "dc_gain", ""))


def _predicted(r: DesignReport) -> str:
    if r.performance is None:
        return _nothing("no loop: nothing to predict")
    p = r.performance
    heads = {"eq. (28)": "eq. (28), F_hat", "ideal velocity": "F_hat, ideal velocity (beta != alpha)",
             "F, ideal velocity": "F, ideal velocity",
             "with g_v": f"with g_v = {_text(r.loop.g_v_rad_s)} rad/s",
             "sampled": f"sampled, Ts = {_text(p.sample_time_s)} s, delay {p.delay_samples}"}
    rows = []
    for name, field, unit in _STEP_ROWS:
        rows.append([f"<th>{escape(name)}</th>", *(_cell(getattr(m, field), unit) if m.stable
                                                  else '<td class="fail">unstable</td>' for m in p.models)])
    return _table(("metric", *(heads.get(m.model, m.model) for m in p.models)), rows)


_SIM_ROWS = (("rise time", "rise_time_s", "s"), ("settling time 2 %", "settling_time_s", "s"),
             ("overshoot", "overshoot_percent", "%"), ("peak", "peak", "N"), ("peak time", "peak_time_s", "s"),
             ("steady-state value", "steady_state_value", "N"), ("steady-state error", "steady_state_error", "N"))


def _simulation(r: DesignReport, figure: Callable[[str], str]) -> str:
    if r.validation is None:
        return _nothing("no loop: nothing to simulate")
    v, s = r.validation, r.simulation
    word = "follows the model" if v.validated else "does NOT follow the model"
    out = [f"<p>{s.settings.duration_s:g} s of a {_text(s.reference.amplitude_n)} N step of F_ref from contact "
           f"(the loop's plant and environment, ideal sensor): the simulated loop <b>{word}</b> "
           f"({escape(v.model.label)})"
           f"{'' if v.validated else ': ' + escape('; '.join(v.reasons))}.</p>",
           figure("fig-simulation")]
    infos = (v.estimate_info, v.true_info, v.model_info)
    rows = ([f"<th>{escape(n)}</th>", *(_cell(None if i is None else getattr(i, f), u) for i in infos)]
            for n, f, u in _SIM_ROWS)
    out.append(_table(("metric", "F_load_hat (RFOB)", "F_load (true)", v.model.column), rows))
    out.append(_key_values((("largest deviation of the true force from the model", v.max_deviation_true_n, "N"),
                            ("rms deviation of the true force from the model", v.rms_deviation_true_n, "N"),
                            ("impact force (peak true force in contact)", s.impact_force_n, "N"))))
    return "".join(out)


def _root_locus(r: DesignReport, figure: Callable[[str], str]) -> str:
    if r.stability is None:
        return _nothing("no loop: no root locus")
    st = r.stability
    zeros = ", ".join(_text(complex(z)) for z in st.rhp_zeros) or "none"
    return (figure("fig-root-locus")
            + _key_values((("model", st.model, ""), ("relative degree of the open loop", st.relative_degree, ""),
                           ("critical C_f", st.critical_c_f, "1/kg"), ("C_f of the design", st.c_f, "1/kg")))
            + f"<p>right-half-plane zeros: {zeros}</p>")


def _bode(r: DesignReport, figure: Callable[[str], str]) -> str:
    if r.frequency is None:
        return _nothing("no loop: no frequency response")
    return figure("fig-bode")


def _controller(r: DesignReport) -> str:
    if r.export is None:
        return _nothing("no loop: no controller" if r.loop is None else f"no export: {r.export_error}")
    from rfob_cli.export.markdown import filter_rows, update_law_lines

    e = r.export
    word = "exported" if e.ok else "REFUSED"
    out = [f"<p>{word} ({escape(e.precision)}, Ts = {_text(e.loop.sample_time_s)} s, the drive applies I "
           f"{e.loop.delay_samples} sample(s) after it is computed)</p>",
           "<h3>Filters</h3>",
           "<p>Q-filter: w[k] = q[k] + b0 u[k], q[k+1] = a w[k] + b1 u[k]; velocity: "
           "v_hat[k] = a_v v_hat[k-1] + b_v (y[k] - y[k-1])/Ts</p>",
           _table(("filter", "method", "g [rad/s]", "g Ts", "pole a", "b0", "b1", "DC gain"),
                  ([f"<td>{escape(c)}</td>" for c in row] for row in filter_rows(e))),
           "<h3>Update law (one sample)</h3>",
           "<pre>" + escape("\n".join(update_law_lines(e))) + "</pre>",
           "<h3>Coefficients</h3>"]
    scalars = [(k, v) for k, v in e.coefficients.as_dict().items() if isinstance(v, (int, float))]
    out.append(_table(("coefficient", "value"), ([_cell(k), _cell(v)] for k, v in scalars)))
    out.append("<h3>Findings</h3><ul>" + ("".join(
        f'<li class="{"fail" if f.severity == "error" else "warn" if f.severity == "warning" else ""}">'
        f"{escape(f.severity)} {escape(f.check)}: {escape(f.message)}</li>" for f in e.findings)
        or "<li>none</li>") + "</ul>")
    return "".join(out)


def _reproduce(r: DesignReport) -> str:
    out = [f"<p>rfob {escape(r.version)}</p>",
           "<p>command:</p><pre>" + escape(r.command or "(not given)") + "</pre>"]
    if r.loop is not None:
        from rfob_cli.io.document import dumps, to_jsonable

        out.append("<p>the loop as implemented (the <code>loop</code> block of <code>rfob design --json</code>):</p>"
                   "<pre>" + escape(dumps(to_jsonable(r.loop))) + "</pre>")
    return "".join(out)


# ------------------------------------------------------------------ the page


def _figures(r: DesignReport) -> dict[str, str]:
    """The embedded figures (matplotlib; none without a loop)."""
    if r.loop is None:
        return {}
    from rfob_cli.plots.analysis import draw_frequency_response, draw_root_locus
    from rfob_cli.plots.common import png_bytes, pyplot
    from rfob_cli.plots.simulation import draw_simulation

    plt = pyplot()
    return {
        "fig-simulation": _png(png_bytes(plt, draw_simulation(r.simulation, r.validation)), "fig-simulation",
                               "simulated force step", "force tracking against the sampled-loop model, and the motor current"),
        "fig-root-locus": _png(png_bytes(plt, draw_root_locus(r.stability)), "fig-root-locus", "root locus",
                               "root locus over C_f; squares: the poles at the design's C_f"),
        "fig-bode": _png(png_bytes(plt, draw_frequency_response(r.frequency)), "fig-bode", "Bode and Nyquist",
                         "loop gain at the plant input (continuous with g_v and sampled), F_ref -> F, Nyquist"),
    }


def render_html(report: DesignReport) -> str:
    """The report as one self-contained HTML page (no script, no external URL).

    Parameters
    ----------
    report : DesignReport

    Returns
    -------
    str
        The page; every section of :data:`SECTIONS` present (a sentence says why one is empty).

    Raises
    ------
    MissingExtraError
        matplotlib is not installed and the report has figures to draw.

    Examples
    --------
    >>> from rfob_cli import design, gather_report
    >>> page = render_html(gather_report(design()))
    >>> page.startswith("<!DOCTYPE html>"), page.count('<section id="'), page.count("<img ")
    (True, 11, 3)
    """
    figures = _figures(report)
    figure = figures.__getitem__
    bodies = {
        "inputs": _inputs(report), "design": _design(report), "constraints": _constraints(report),
        "poles": _poles(report), "margins": _margins(report), "predicted": _predicted(report),
        "simulation": _simulation(report, figure), "root-locus": _root_locus(report, figure),
        "bode": _bode(report, figure), "controller": _controller(report), "reproduce": _reproduce(report),
    }
    reasons = report.reasons
    if reasons:
        verdict = ('<div class="verdict bad" id="verdict">not fit to implement as it stands:<ul>'
                   + "".join(f"<li>{escape(x)}</li>" for x in reasons) + "</ul></div>")
    else:
        verdict = ('<div class="verdict ok" id="verdict">feasible, every check passes, the simulated step '
                   "follows the model and the controller exports</div>")
    env = report.loop.env if report.loop is not None else report.design.inputs.env
    title = f"rfob design report: {_text(env)} environment"
    nav = "".join(f'<a href="#{sid}">{escape(head)}</a>' for sid, head in SECTIONS)
    sections = "\n".join(f'<section id="{sid}"><h2>{escape(head)}</h2>{bodies[sid]}</section>'
                         for sid, head in SECTIONS)
    return (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
        "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
        f"<title>{title}</title><style>{_CSS}</style></head><body>"
        f"<header><h1>{title}</h1><p>rfob {escape(report.version)}: DOB/RFOB force control after "
        f"Sariyildiz &amp; Ohnishi, IEEE/ASME T-Mech 2014</p><nav>{nav}</nav></header>"
        f"<main>{verdict}\n{sections}</main></body></html>\n"
    )


"""Terminal rendering of results with rich (no computation here).

Takes result objects (:class:`~rfob_cli.design.Design`,
:class:`~rfob_cli.check.BoundsCheck`) and draws tables a person reads at a
glance: inputs, the design, poles, constraints with pass/fail and margin.
"""

from __future__ import annotations

import math
from typing import Any

from rich.console import Console
from rich.table import Table

from rfob_cli.constraints import Constraint

_DESIGN_ROWS = (
    ("alpha_g", "alpha*g", "rad/s"),
    ("alpha", "alpha", ""),
    ("beta", "beta", ""),
    ("g_dob", "g_DOB", "rad/s"),
    ("g_rfob", "g_RFOB", "rad/s"),
    ("nominal_mass", "M_mn (nominal mass)", "kg"),
    ("identified_mass", "M_hat (identified mass)", "kg"),
    ("c_f", "C_f", "1/kg"),
    ("xi", "xi", ""),
    ("wn", "w_n", "rad/s"),
    ("k", "k = w_n/sqrt(K/M)", ""),
    ("p", "p", "rad/s"),
    ("eta", "eta = p/(xi w_n)", ""),
    ("gamma", "gamma", ""),
)

_INPUT_UNITS = {
    "mass": "kg", "thrust": "N/A", "gv": "rad/s", "d_env": "N s/m", "k_env": "N/m",
    "g_dob": "rad/s", "g_rfob": "rad/s", "c_f": "1/kg",
}


def fmt(value: Any) -> str:
    """Format a number for a table (5 significant figures)."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, complex):
        if value.imag == 0:
            return f"{value.real:.5g}"
        sign = "+" if value.imag >= 0 else "-"
        return f"{value.real:.5g} {sign} {abs(value.imag):.5g}j"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        return f"{value:.5g}"
    return str(value)


def _inputs_table(inputs: Any) -> Table:
    table = Table(title="Inputs", title_justify="left", show_header=False, box=None, pad_edge=False)
    table.add_column("name", style="bold")
    table.add_column("value", justify="right")
    table.add_column("unit", style="dim")
    for name, value in inputs.__dict__.items():
        if value is None:
            continue
        shown = value.value if hasattr(value, "value") else value
        table.add_row(name, fmt(shown), _INPUT_UNITS.get(name, ""))
    return table


def _design_table(result: Any, title: str) -> Table:
    table = Table(title=title, title_justify="left", show_header=False, box=None, pad_edge=False)
    table.add_column("name", style="bold")
    table.add_column("value", justify="right")
    table.add_column("unit", style="dim")
    for field, label, unit in _DESIGN_ROWS:
        if not hasattr(result, field):
            continue
        value = getattr(result, field)
        if value is None and field in ("gamma", "identified_mass"):
            continue
        table.add_row(label, fmt(value), unit)
    return table


def _poles_table(result: Any) -> Table:
    table = Table(title="Closed-loop poles [rad/s]", title_justify="left", box=None, pad_edge=False)
    table.add_column("model")
    table.add_column("poles")
    table.add_row("ideal velocity", ", ".join(fmt(z) for z in result.poles))
    extra = getattr(result, "cancelled_poles", ())
    if extra:
        table.add_row("cancelled modes", ", ".join(fmt(z) for z in extra))
    if result.poles_with_velocity_filter:
        table.add_row(
            f"with g_v filter ({'stable' if result.stable_with_velocity_filter else 'UNSTABLE'})",
            ", ".join(fmt(z) for z in result.poles_with_velocity_filter),
        )
    return table


def constraints_table(items: tuple[Constraint, ...]) -> Table:
    """Constraint findings: verdict, value, bounds and margin."""
    table = Table(title="Constraints", title_justify="left")
    table.add_column("check", overflow="fold")
    table.add_column("value", justify="right")
    table.add_column("bounds", justify="right")
    table.add_column("margin", justify="right")
    table.add_column("ok", justify="center")
    for c in items:
        left = "-inf" if c.lower is None else fmt(c.lower)
        right = "inf" if c.upper is None else fmt(c.upper)
        bounds = (
            f"{'[' if c.lower_inclusive else '('}{left}, {right}{']' if c.upper_inclusive else ')'}"
        )
        margin = c.margin
        table.add_row(
            c.description,
            fmt(c.value),
            bounds + (f" {c.unit}" if c.unit else ""),
            "-" if margin is None else f"{margin:+.2%}",
            "[green]pass[/green]" if c.ok else "[bold red]FAIL[/bold red]",
        )
    return table


def render_result(console: Console, result: Any, *, title: str) -> None:
    """Print a design or a bounds check."""
    console.print(_inputs_table(result.inputs))
    console.print()
    if result.alpha_g is not None:
        console.print(_design_table(result, title))
        console.print()
        console.print(_poles_table(result))
        console.print()
    if result.constraints:
        console.print(constraints_table(result.constraints))
    for choice in getattr(result, "choices", ()):
        console.print(f"[dim]choice[/dim] {choice.parameter} = {fmt(choice.value)}: {choice.rule}")
    for warning in result.warnings:
        console.print(f"[yellow]warning[/yellow] {warning}")
    if result.feasible:
        console.print("[bold green]feasible: every constraint is met[/bold green]")
    else:
        console.print(f"[bold red]not feasible[/bold red]: {result.reason}")

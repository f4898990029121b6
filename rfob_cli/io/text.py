"""Numbers and settings as a person reads them: the one formatting the terminal tables and the HTML report share.

Plain strings, no markup (the caller escapes them for HTML).
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["fmt", "objective_text"]


def fmt(value: Any) -> str:
    """Format a number for a table (5 significant figures).

    Examples
    --------
    >>> fmt(16.58788234747039), fmt(complex(-149.5651, 416.7512)), fmt(None), fmt(True)
    ('16.588', '-149.57 + 416.75j', '-', 'yes')
    """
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


def objective_text(obj: Any) -> str:
    """How a design's free parameters were chosen, in one line (an :class:`~rfob_cli.synthesis.objective.Objective`)."""
    if obj.name == "paper":
        return "paper (the rules of Sec. IV)"
    target = "" if obj.target is None else f", target {fmt(obj.target)} {obj.unit}"
    return f"{obj.name}{target}, least damping with g_v >= {fmt(obj.min_damping)}"

"""Shared by the example scripts: output directory and table printing.

The PNG goes to the directory given as the first command-line argument, or
``$RFOB_EXAMPLES_OUTPUT``, or ``examples/output/`` (created if missing).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, str(ROOT))


def output_path(filename: str) -> Path:
    """Where an example writes ``filename``."""
    if len(sys.argv) > 1:
        directory = Path(sys.argv[1])
    elif os.environ.get("RFOB_EXAMPLES_OUTPUT"):
        directory = Path(os.environ["RFOB_EXAMPLES_OUTPUT"])
    else:
        directory = Path(__file__).resolve().parent / "output"
    directory.mkdir(parents=True, exist_ok=True)
    return directory / filename


def table(header: list[str], rows: list[list[object]]) -> str:
    """A plain fixed-width text table."""
    cells = [[_fmt(c) for c in row] for row in rows]
    widths = [max(len(h), *(len(r[i]) for r in cells)) for i, h in enumerate(header)]
    lines = ["  ".join(h.rjust(w) for h, w in zip(header, widths))]
    lines += ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in cells]
    return "\n".join(lines)


def _fmt(x: object) -> str:
    if isinstance(x, float):
        return f"{x:.5g}"
    if isinstance(x, complex):
        return f"{x.real:.5g}{x.imag:+.5g}j"
    return str(x)

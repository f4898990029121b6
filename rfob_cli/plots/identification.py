"""Plot of an identification (``rfob identify --plot``): draws, never computes.

Estimate convergence against time, one panel per parameter, as the paper's
Fig. 5, with each parameter's final value, tolerance band and convergence
time marked.  Takes an :class:`~rfob_cli.identification.identify.IdentificationResult`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from rfob_cli.identification.identify import TRACE_NAMES
from rfob_cli.plots.common import pyplot, save


def plot_identification(result: Any, path: Path | str) -> Path:
    """Running estimates of every identified parameter against time."""
    plt = pyplot()
    estimates = [
        (phase, p) for phase in (result.free, result.contact) if phase is not None for p in phase.parameters
    ]
    t = result.traces.get("t_s")
    rows = max(1, len(estimates))
    fig, axes = plt.subplots(rows, 1, sharex=True, figsize=(8, 1.6 * rows + 1), constrained_layout=True,
                             squeeze=False)
    for ax, (phase, p) in zip(axes[:, 0], estimates):
        trace = result.traces[TRACE_NAMES[p.name]]
        x = t if t is not None else range(len(trace))
        ax.plot(x, trace, lw=1.0, label=f"{p.symbol} ({phase.phase})")
        ax.axhline(p.value, color="k", lw=0.6, ls=":")
        if math.isfinite(p.tolerance):
            ax.axhspan(p.value - p.tolerance, p.value + p.tolerance, color="C2", alpha=0.15, lw=0)
        if p.converged and math.isfinite(p.convergence_time_s):
            ax.axvline(p.convergence_time_s, color="C2", lw=0.8, ls="--")
        ax.set_ylabel(f"{p.symbol} [{p.unit}]" if p.unit else p.symbol)
        ax.legend(loc="best", fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle("RLS estimates (eqs. (42)-(47)); band: convergence tolerance")
    return save(plt, fig, path, dpi=110)

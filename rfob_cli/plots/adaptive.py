"""Plot of ``rfob adapt`` (draws, never computes): force of the adaptive
and the fixed run against time, and the gains the adaptive run applied."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rfob_cli.plots.common import pyplot, save


def plot_adaptive(adaptive: Any, fixed: Any, path: Path | str) -> Path:
    """True force of both runs (Fig. 12 against Fig. 11(b)) and the applied C_f."""
    plt = pyplot()
    fig, (ax_f, ax_c) = plt.subplots(2, 1, sharex=True, figsize=(9, 6), constrained_layout=True)
    t = adaptive.time_s
    if fixed is not None:
        ax_f.plot(fixed.time_s, fixed.force_load_n, lw=0.8, color="C3", alpha=0.8, label="fixed design (Fig. 11(b))")
    ax_f.plot(t, adaptive.force_load_n, lw=1.0, color="C0", label="adaptive (Fig. 12)")
    ax_f.plot(t, adaptive.force_ref_n, "k:", lw=1.0, label="F_ref")
    for u in adaptive.updates:
        ax_f.axvline(u.time_s, color="C2", lw=0.8, ls="--")
        ax_c.axvline(u.time_s, color="C2", lw=0.8, ls="--")
        ax_f.annotate(u.kind, (u.time_s, ax_f.get_ylim()[1]), fontsize=7, va="top", rotation=90, color="C2")
    ax_f.set_ylabel("true force F_load [N]")
    ax_f.legend(loc="best", fontsize=8)
    ax_f.grid(True, alpha=0.3)
    ax_f.set_title(f"Adaptive RFOB, {adaptive.scenario.name} scenario (dashed: updates)")
    ax_c.plot(t, adaptive.force_gain_per_kg, lw=1.0, color="C0", label="C_f (adaptive)")
    ax_c.set_ylabel("C_f [1/kg]")
    ax_c.set_yscale("log")
    ax_c.set_xlabel("time [s]")
    ax_c.grid(True, alpha=0.3)
    ax2 = ax_c.twinx()
    ax2.plot(t, adaptive.alpha_g_rad_s, lw=1.0, color="C1", label="alpha*g (adaptive)")
    ax2.set_ylabel("alpha*g [rad/s]")
    lines = ax_c.get_lines()[-1:] + ax2.get_lines()
    ax_c.legend(lines, [line.get_label() for line in lines], loc="best", fontsize=8)
    return save(plt, fig, path, dpi=110)

"""Plot of ``rfob adapt`` (draws, never computes): force of the adaptive
and the fixed run against time, and the gains the adaptive run applied.

:func:`draw_adaptive` returns the figure; each update is a vertical line
with ``gid`` ``update`` on every panel, labelled with its kind on the force
panel.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rfob_cli.plots.common import pyplot, save

__all__ = ["draw_adaptive", "plot_adaptive"]


def draw_adaptive(adaptive: Any, fixed: Any) -> Any:
    """The figure of :func:`plot_adaptive` (a matplotlib Figure, not closed)."""
    plt = pyplot()
    fig, (ax_f, ax_c) = plt.subplots(2, 1, sharex=True, figsize=(9, 6.5), layout="constrained",
                                     gridspec_kw={"height_ratios": [3, 2]})
    t = adaptive.time_s
    if fixed is not None:
        ax_f.plot(fixed.time_s, fixed.force_load_n, lw=0.8, color="C3", alpha=0.8, label="fixed design (Fig. 11(b))")
    ax_f.plot(t, adaptive.force_load_n, lw=1.0, color="C0", label="adaptive (Fig. 12)")
    ax_f.plot(t, adaptive.force_ref_n, "k:", lw=1.0, label="F_ref")
    ax_c.plot(t, adaptive.force_gain_per_kg, lw=1.0, color="C0", label="C_f (adaptive)")
    ax2 = ax_c.twinx()
    ax2.plot(t, adaptive.alpha_g_rad_s, lw=1.2, color="C1", ls="--", label="alpha*g (adaptive)")
    # every update on the time axis: a line on both panels, its kind written inside the force panel's top
    label_at = ax_f.get_xaxis_transform()  # x in data, y in axes fraction
    for k, u in enumerate(adaptive.updates):
        for ax in (ax_f, ax_c):
            ax.axvline(u.time_s, color="C2", lw=0.8, ls="--", gid="update", zorder=1,
                       label="update" if (ax is ax_f and k == 0) else None)
        ax_f.text(u.time_s, 0.98, f" {u.kind} ", transform=label_at, fontsize=7, va="top", ha="right",
                  rotation=90, color="C2", gid="update_label", clip_on=True)
    ax_f.set_ylabel("true force F_load [N]")
    ax_f.legend(loc="center left", fontsize=8)  # the top carries the updates' labels
    ax_f.grid(True, alpha=0.3)
    ax_f.set_title(f"Adaptive RFOB, {adaptive.scenario.name} scenario (dashed: updates)", fontsize=10)
    ax_c.set_ylabel("C_f [1/kg]")
    ax_c.set_yscale("log")
    ax_c.set_xlabel("time [s]")
    ax_c.grid(True, alpha=0.3)
    ax2.set_ylabel("alpha*g [rad/s]")
    lines = ax_c.get_lines()[:1] + ax2.get_lines()
    ax_c.legend(lines, [line.get_label() for line in lines], loc="lower left", fontsize=8)
    return fig


def plot_adaptive(adaptive: Any, fixed: Any, path: Path | str) -> Path:
    """True force of both runs (Fig. 12 against Fig. 11(b)) and the applied C_f."""
    fig = draw_adaptive(adaptive, fixed)
    return save(pyplot(), fig, path, dpi=110)

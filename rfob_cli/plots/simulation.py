"""Plots of a simulation (``rfob simulate --plot``): draws, never computes.

Takes a :class:`~rfob_cli.simulation.run.SimulationResult` and its
:class:`~rfob_cli.simulation.run.ValidationReport`.  matplotlib is the optional
extra ``plot`` and is imported only here, with the Agg backend; the figure
is written atomically.

:func:`draw_simulation` returns the figure (the artists carry ``gid``\\ s:
``contact``, ``approach``, ``force_true``, ``force_estimate``, ``model``,
``position``, ``wall``), :func:`plot_simulation` writes it.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from rfob_cli.plots.common import pyplot, save

__all__ = ["draw_simulation", "plot_simulation"]


def _mark_phases(ax: Any, result: Any, gap_run: bool, label: bool) -> None:
    """The approach (shaded, gap runs) and the contact instant (vertical line)."""
    tc = result.contact_time_s
    if gap_run:
        end = tc if math.isfinite(tc) else float(result.time_s[-1])
        ax.axvspan(float(result.time_s[0]), end, color="0.85", alpha=0.6, lw=0, zorder=0, gid="approach",
                   label="approach (position control)" if label else None)
    if math.isfinite(tc):
        ax.axvline(tc, color="C2", lw=1.0, ls="-.", zorder=1, gid="contact",
                   label=f"contact at {tc:.4g} s" if label else None)


def draw_simulation(result: Any, report: Any) -> Any:
    """The figure of :func:`plot_simulation` (a matplotlib Figure, not closed).

    Panels: force (reference, noisy RFOB estimate below the true force, the
    judged model from contact on), position against the wall (runs that
    start with a gap), current.
    """
    plt = pyplot()
    gap_run = result.settings.initial_gap_m > 0.0
    rows = 3 if gap_run else 2
    heights = [3, 1.6, 1.6] if gap_run else [3, 1.8]
    fig, axes = plt.subplots(rows, 1, sharex=True, figsize=(8, 7.5 if gap_run else 6), constrained_layout=True,
                             gridspec_kw={"height_ratios": heights})
    ax_f, ax_i = axes[0], axes[-1]
    t = result.time_s
    ax_f.plot(t, result.force_ref_n, "k:", lw=1, label="F_ref", zorder=4)
    # the estimate first and lighter: with sensor noise it is the noisy trace, the true force is drawn over it
    ax_f.plot(t, result.force_load_hat_n, lw=1.0, color="C1", alpha=0.75, zorder=2, gid="force_estimate",
              label="F_load_hat (RFOB estimate)")
    ax_f.plot(t, result.force_load_n, lw=1.4, color="C0", zorder=3, gid="force_true", label="F_load (true)")
    if report.model_force_n is not None and report.time_s is not None and result.contact_index >= 0:
        # the model is played from contact: drawn on the run's own time axis, from the contact sample on
        kc, m = result.contact_index, report.model_force_n.size
        ax_f.plot(t[kc:kc + m], report.model_force_n[:t.size - kc], "--", lw=1.3, color="C3", zorder=5,
                  gid="model", label=f"{report.model.label} (from contact)")
    for k, ax in enumerate(axes):
        _mark_phases(ax, result, gap_run, label=k == 0)
    verdict = "follows the model" if report.validated else "does NOT follow the model"
    ax_f.set_title(
        f"alpha = {result.summary()['alpha']:.3g}, beta = {result.loop.beta:.3g}, "
        f"g_DOB = {result.loop.g_dob_rad_s:.4g} rad/s, C_f = {result.loop.c_f_per_kg:.4g} 1/kg: {verdict}",
        fontsize=10,
    )
    ax_f.set_ylabel("force [N]")
    ax_f.grid(True, alpha=0.3)
    ax_f.legend(loc="best", fontsize=8)
    if gap_run:
        ax_x = axes[1]
        ax_x.plot(t, result.position_m * 1e3, lw=1.0, color="C4", gid="position", label="x (true)")
        ax_x.axhline(result.environment.position_m * 1e3, color="k", lw=0.8, ls="--", gid="wall", label="wall x_env")
        ax_x.set_ylabel("position x [mm]")
        ax_x.grid(True, alpha=0.3)
        ax_x.legend(loc="best", fontsize=8)
    ax_i.plot(t, result.current_a, lw=1.0, color="C3")
    ax_i.set_ylabel("current I [A]")
    ax_i.set_xlabel("time [s]")
    ax_i.grid(True, alpha=0.3)
    return fig


def plot_simulation(result: Any, report: Any, path: Path | str) -> Path:
    """Force tracking against the designed model, position (gap runs) and the motor current.

    Parameters
    ----------
    result : SimulationResult
    report : ValidationReport
    path : Path or str
        PNG file to write.
    """
    fig = draw_simulation(result, report)
    return save(pyplot(), fig, path, dpi=120)

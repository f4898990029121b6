"""Plots of a simulation (``rfob simulate --plot``): draws, never computes.

Takes a :class:`~rfob_cli.simulation.run.SimulationResult` and its
:class:`~rfob_cli.simulation.run.ValidationReport`.  matplotlib is the optional
extra ``plot`` and is imported only here, with the Agg backend; the figure
is written atomically.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rfob_cli.plots.common import pyplot, save


def plot_simulation(result: Any, report: Any, path: Path | str) -> Path:
    """Force tracking against the designed model, and the motor current.

    Parameters
    ----------
    result : SimulationResult
    report : ValidationReport
    path : Path or str
        PNG file to write.
    """
    plt = pyplot()
    fig, (ax_f, ax_i) = plt.subplots(2, 1, sharex=True, figsize=(8, 6), constrained_layout=True)
    t = result.time_s
    ax_f.plot(t, result.force_ref_n, "k:", lw=1, label="F_ref")
    ax_f.plot(t, result.force_load_n, lw=1.2, label="F_load (true)")
    ax_f.plot(t, result.force_load_hat_n, lw=1.2, label="F_load_hat (RFOB)")
    if report.model_force_n is not None and report.time_s is not None and result.contact_index >= 0:
        # the model is played from contact: drawn on the run's own time axis
        kc, m = result.contact_index, report.model_force_n.size
        ax_f.plot(result.time_s[kc:kc + m], report.model_force_n[:result.time_s.size - kc], "--", lw=1.2,
                  label="eq. (28) model")
    verdict = "validated" if report.validated else "NOT validated"
    ax_f.set_title(
        f"alpha = {result.summary()['alpha']:.3g}, beta = {result.loop.beta:.3g}, "
        f"g_DOB = {result.loop.g_dob_rad_s:.4g} rad/s, C_f = {result.loop.c_f_per_kg:.4g} 1/kg: {verdict}"
    )
    ax_f.set_ylabel("force [N]")
    ax_f.grid(True, alpha=0.3)
    ax_f.legend(loc="best", fontsize=8)
    ax_i.plot(t, result.current_a, lw=1.0, color="C3")
    ax_i.set_ylabel("current I [A]")
    ax_i.set_xlabel("time [s]")
    ax_i.grid(True, alpha=0.3)
    return save(plt, fig, path, dpi=120)

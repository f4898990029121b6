"""Figures of the analysis (Fig. 2, Fig. 7, Fig. 8): draws, never computes.

Every function takes result objects of :mod:`rfob_cli.analysis.sensitivity`,
:mod:`rfob_cli.analysis.stability` or :mod:`rfob_cli.synthesis.sweep` and writes one PNG
atomically (:func:`rfob_cli.io.files.atomic_write`: temporary file in the same
directory, then :func:`os.replace`).  Imports are one way: this module
imports the analysis modules, never the reverse.

matplotlib is the optional extra ``plot``; it is imported only inside the
plotting functions, on the Agg backend.  Without it they raise
:class:`MissingExtraError`.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from rfob_cli.errors import MissingExtraError
from rfob_cli.plots.common import pyplot
from rfob_cli.plots.common import save as _save

if TYPE_CHECKING:  # pragma: no cover
    from rfob_cli.analysis.sensitivity import SensitivityResult
    from rfob_cli.analysis.stability import RootLocus, StabilityReport
    from rfob_cli.synthesis.sweep import SweepResult

__all__ = [
    "MissingExtraError",
    "plot_sensitivity",
    "plot_root_locus",
    "plot_parameter_locus",
    "plot_sweep",
]

def _g(x: float | None, unit: str = "") -> str:
    if x is None:
        return "-"
    return f"{x:.4g}{' ' + unit if unit else ''}"


# --------------------------------------------------------------------------
# Fig. 2


def plot_sensitivity(results: "SensitivityResult | Sequence[SensitivityResult]", path: Path | str) -> Path:
    """Bode magnitude of the DOB's sensitivity and co-sensitivity (Fig. 2).

    One line per result (e.g. several ``alpha g_DOB``), peaks marked.
    """
    res = [results] if not isinstance(results, (list, tuple)) else list(results)
    plt = pyplot()
    fig, (ax_s, ax_c) = plt.subplots(2, 1, sharex=True, figsize=(8, 6.5), constrained_layout=True)
    for i, r in enumerate(res):
        color = f"C{i % 10}"
        xi = "ideal velocity" if r.xi is None else f"xi = {r.xi:.3g}"
        label = f"alpha g_DOB = {r.alpha_g:.4g} rad/s ({xi})"
        ax_s.semilogx(r.frequencies, r.sensitivity_db, color=color, lw=1.4, label=label)
        ax_c.semilogx(r.frequencies, r.cosensitivity_db, color=color, lw=1.4, label=label)
        if np.isfinite(r.sensitivity_peak_frequency):
            ax_s.plot(r.sensitivity_peak_frequency, r.sensitivity_peak_db, "v", color=color, ms=6)
        if r.cosensitivity_peak_frequency > 0.0:
            ax_c.plot(r.cosensitivity_peak_frequency, r.cosensitivity_peak_db, "v", color=color, ms=6)
    gv = res[0].gv
    title = f"DOB robustness, eq. (2)-(3), g_v = {gv:g} rad/s" if gv else "DOB robustness, eq. (1), ideal velocity"
    ax_s.set_title(title + "  (markers: peaks)")
    ax_s.set_ylabel("|T_Sen| [dB]")
    ax_c.set_ylabel("|T_CoSen| [dB]")
    ax_c.set_xlabel("frequency w [rad/s]")
    for ax in (ax_s, ax_c):
        ax.axhline(0.0, color="k", lw=0.6, ls=":")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    ax_c.set_ylim(bottom=max(-80.0, ax_c.get_ylim()[0]))
    return _save(plt, fig, path)


# --------------------------------------------------------------------------
# Fig. 7


def _report_label(r: "StabilityReport") -> str:
    i = r.inputs
    text = f"alpha = {i.alpha:g}, beta = {i.beta:g}, g_DOB = {i.g_dob:g}, g_RFOB = {i.g_rfob:g} rad/s"
    crit = "stable for all C_f" if r.critical_c_f is None else f"critical C_f = {r.critical_c_f:.4g} 1/kg"
    return f"{text}; {crit}"


def plot_root_locus(
    reports: "StabilityReport | Sequence[StabilityReport]",
    path: Path | str,
    *,
    title: str | None = None,
    xlim: tuple[float, float] | None = None,
    ylim: tuple[float, float] | None = None,
) -> Path:
    """Root locus over ``C_f`` (Fig. 7): one colour per report.

    Marks open-loop poles (x), open-loop zeros (o), the imaginary-axis
    crossing at the critical gain (*) and the poles at the report's own
    ``c_f`` (filled squares), with the imaginary axis drawn.
    """
    reps = [reports] if not isinstance(reports, (list, tuple)) else list(reports)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 6.5), constrained_layout=True)
    for i, r in enumerate(reps):
        color = f"C{i % 10}"
        p = r.locus.poles
        ax.plot(p.real.ravel(), p.imag.ravel(), ".", color=color, ms=1.6, label=_report_label(r))
        olp = np.array(r.open_loop_poles)
        olz = np.array(r.open_loop_zeros)
        ax.plot(olp.real, olp.imag, "x", color=color, ms=8, mew=1.6)
        if olz.size:
            ax.plot(olz.real, olz.imag, "o", color=color, ms=7, mfc="none", mew=1.4)
        if r.critical_c_f and r.critical.crossing_frequency is not None:
            w = r.critical.crossing_frequency
            ax.plot([0.0, 0.0], [w, -w], "*", color=color, ms=12, mec="k")
        if r.poles:
            dp = np.array(r.poles)
            ax.plot(dp.real, dp.imag, "s", color=color, ms=6, mec="k")
    ax.axvline(0.0, color="k", lw=0.8)
    ax.axhline(0.0, color="k", lw=0.4, ls=":")
    model = reps[0].model
    ax.set_title(title or f"Root locus over C_f ({model}); x poles, o zeros, * crossing, squares: design")
    ax.set_xlabel("Re(s) [rad/s]")
    ax.set_ylabel("Im(s) [rad/s]")
    if xlim:
        ax.set_xlim(*xlim)
    if ylim:
        ax.set_ylim(*ylim)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=7, markerscale=6)
    return _save(plt, fig, path)


def plot_parameter_locus(
    locus: "RootLocus",
    path: Path | str,
    *,
    report: "StabilityReport | None" = None,
    xlim: tuple[float, float] | None = None,
    ylim: tuple[float, float] | None = None,
) -> Path:
    """Closed-loop poles as one parameter varies (coloured by its value).

    With ``report`` (the loop at its own parameter values) its poles are
    marked as filled squares.
    """
    plt = pyplot()
    fig, (ax, ax_c) = plt.subplots(1, 2, figsize=(11, 5), constrained_layout=True,
                                   gridspec_kw={"width_ratios": [3, 2]})
    vals = np.repeat(locus.values, locus.poles.shape[1])
    unit = f" [{locus.unit}]" if locus.unit else ""
    sc = ax.scatter(locus.poles.real.ravel(), locus.poles.imag.ravel(), c=np.log10(vals), s=3, cmap="viridis")
    cb = fig.colorbar(sc, ax=ax)
    cb.set_label(f"log10 {locus.parameter}{unit}")
    if report is not None and report.poles:
        dp = np.array(report.poles)
        ax.plot(dp.real, dp.imag, "s", color="C3", ms=6, mec="k", label="loop as given")
        ax.legend(loc="best", fontsize=8)
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xlabel("Re(s) [rad/s]")
    ax.set_ylabel("Im(s) [rad/s]")
    ax.set_title(f"Closed-loop poles vs {locus.parameter}")
    if xlim:
        ax.set_xlim(*xlim)
    if ylim:
        ax.set_ylim(*ylim)
    ax.grid(True, alpha=0.3)
    ax_c.loglog(locus.values, locus.critical_c_f, "-", color="C0")
    ax_c.set_xlabel(f"{locus.parameter}{unit}")
    ax_c.set_ylabel("critical C_f [1/kg]")
    ax_c.set_title("critical force gain (gaps: stable for all C_f)")
    ax_c.grid(True, which="both", alpha=0.3)
    return _save(plt, fig, path)


# --------------------------------------------------------------------------
# Fig. 8


def plot_sweep(
    results: "SweepResult | Sequence[SweepResult]",
    path: Path | str,
    *,
    references: "Sequence[Any]" = (),
) -> Path:
    """Design parameters and poles over the environment range (Fig. 8).

    Panels: ``alpha g`` [rad/s], ``C_f`` [1/kg], ``xi`` and ``eta``, and the
    closed-loop poles' real parts [rad/s]; one colour per result
    (environment model).  Infeasible points are left out.

    ``references`` are single :class:`~rfob_cli.synthesis.rules.Design` results that
    do not depend on the swept variable (e.g. the damping design on a
    ``K_env`` axis), drawn as horizontal dashed lines.
    """
    res = [results] if not isinstance(results, (list, tuple)) else list(results)
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, sharex=True, figsize=(10, 7.5), constrained_layout=True)
    (a_ag, a_cf), (a_xi, a_po) = axes
    xlabels = set()
    for i, r in enumerate(res):
        color = f"C{i % 10}"
        x = r.values
        unit = "N/m" if r.variable == "k_env" else "N s/m"
        xlabels.add(f"{'K_env' if r.variable == 'k_env' else 'D_env'} [{unit}]")
        ok = r.feasible
        lab = f"{r.env.value}"
        a_ag.semilogx(x[ok], r.alpha_g[ok], color=color, lw=1.5, label=lab)
        a_cf.loglog(x[ok], r.c_f[ok], color=color, lw=1.5, label=lab)
        a_xi.semilogx(x[ok], r.xi[ok], color=color, lw=1.5, label=f"xi, {lab}")
        if np.any(np.isfinite(r.eta[ok])):
            a_xi.semilogx(x[ok], r.eta[ok], color=color, lw=1.2, ls="--", label=f"eta, {lab}")
        pr = -r.poles[ok].real
        xs = x[ok]
        for j in range(pr.shape[1]):
            col = pr[:, j]
            show = np.isfinite(col) & (col > 0.0)
            a_po.loglog(xs[show], col[show], ".", color=color, ms=2.5, label=lab if j == 0 else None)
            bad = np.isfinite(col) & (col <= 0.0)
            if bad.any():
                a_po.plot(xs[bad], np.full(bad.sum(), 1e-1), "x", color="r", ms=4,
                          label="Re(pole) >= 0 (unstable)")
    for j, d in enumerate(references, start=len(res)):
        color = f"C{j % 10}"
        lab = f"{d.inputs.env.value} (independent of the swept variable)"
        a_ag.axhline(d.loop.alpha_g_rad_s, color=color, lw=1.5, ls="--", label=lab)
        a_cf.axhline(d.loop.c_f_per_kg, color=color, lw=1.5, ls="--", label=lab)
        a_xi.axhline(d.xi, color=color, lw=1.5, ls="--", label=f"xi, {lab}")
        for z in {round(-complex(z).real, 9) for z in d.poles}:
            if z > 0.0:
                a_po.axhline(z, color=color, lw=1.2, ls="--")
    half = res[0].inputs.gv / 2.0
    a_ag.axhline(half, color="k", lw=0.8, ls=":", label=f"(5): g_v/2 = {half:g} rad/s")
    a_ag.set_ylabel("alpha*g [rad/s]")
    a_cf.set_ylabel("C_f [1/kg]")
    a_xi.set_ylabel("xi, eta = p/(xi w_n)")
    a_xi.set_yscale("log")
    a_po.set_ylabel("-Re(pole) of eq. (28) [rad/s]")
    for ax in axes.ravel():
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="best", fontsize=7)
    for ax in axes[1]:
        ax.set_xlabel(" / ".join(sorted(xlabels)))
    i0 = res[0].inputs
    fig.suptitle(f"Design over the environment (M = {i0.mass:g} kg, g_v = {i0.gv:g} rad/s, alpha = {i0.alpha:g})")
    return _save(plt, fig, path)

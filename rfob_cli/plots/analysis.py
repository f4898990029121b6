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
    from rfob_cli.analysis.frequency import FrequencyResponse
    from rfob_cli.analysis.stability import RootLocus, StabilityReport
    from rfob_cli.synthesis.sweep import SweepResult

__all__ = [
    "MissingExtraError",
    "plot_sensitivity",
    "plot_root_locus",
    "draw_root_locus",
    "locus_frame",
    "draw_parameter_locus",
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


DAMPING_GRID = (0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)


def _near(p: complex, modes: Sequence[complex]) -> bool:
    return any(abs(p - m) <= 1e-6 * max(abs(p), 1.0) for m in modes)


def locus_frame(reports: "Sequence[StabilityReport]") -> tuple[tuple[float, float], tuple[float, float], list]:
    """Axis limits of a root-locus plot, and the marked points left out of them.

    The marked points are the open-loop poles and zeros, the poles at each
    report's ``c_f`` and the imaginary-axis crossing.  Those that matter are
    all but the cancelled and filter modes the report names
    (:attr:`StabilityReport.cancelled_modes`, :attr:`StabilityReport.filter_modes`);
    with ``R`` the largest magnitude of those, the frame holds every marked
    point within ``10 R`` (so every point that matters) and the origin,
    padded by ``R/8`` and never beyond ``10 R``.  The locus' branches towards
    infinity (large ``C_f``) leave the frame.  This chooses limits; it
    computes nothing of the loop.
    """
    marked, matter = [], []
    for r in reports:
        pts = [*r.open_loop_poles, *r.open_loop_zeros, *r.poles]
        if r.critical_c_f and r.critical.crossing_frequency is not None:
            w = r.critical.crossing_frequency
            pts += [complex(0.0, w), complex(0.0, -w)]
        pts = [complex(p) for p in pts if np.isfinite(complex(p))]
        skip = (*r.cancelled_modes, *r.filter_modes)
        marked += pts
        matter += [p for p in pts if not _near(p, skip)]
    if not matter:
        matter = marked or [complex(-1.0, 1.0)]
    big = max(max(abs(p) for p in matter), 1e-12)
    inside = [p for p in marked if abs(p) <= 10.0 * big] + matter + [0j]
    pad = big / 8.0
    re = np.array([p.real for p in inside])
    im = np.abs(np.array([p.imag for p in inside]))
    cap = 10.0 * big
    xlim = (max(float(re.min()) - pad, -cap), min(float(re.max()) + pad, cap))
    yr = min(float(im.max()) + pad, cap)
    outside = [p for p in marked if not (xlim[0] <= p.real <= xlim[1] and abs(p.imag) <= yr)]
    return xlim, (-yr, yr), outside


def _damping_grid(ax: Any, xlim: tuple[float, float], ylim: tuple[float, float]) -> None:
    """Rays of constant damping ratio from the origin into the left half-plane.

    Each is labelled with its ``zeta`` on an arc in the lower half-plane (the
    legend sits in the upper left), so the labels spread out by angle.
    """
    x0, y1 = min(xlim[0], -1e-12), max(abs(ylim[0]), abs(ylim[1]), 1e-12)
    reach = float(np.hypot(x0, y1))
    for zeta in DAMPING_GRID:
        c, sn = -zeta, float(np.sqrt(1.0 - zeta * zeta))
        # where the ray leaves the frame: left edge or top/bottom edge, whichever comes first
        k = min(x0 / c, y1 / sn, reach)
        for sign in (1.0, -1.0):
            ax.plot([0.0, k * c], [0.0, sign * k * sn], color="0.55", lw=0.6, ls="--", zorder=0,
                    gid=f"damping_{zeta:g}")
        # one radius for every label, inside the frame whatever the ray's angle
        r = 0.8 * min(-x0, y1)
        ax.annotate(f"{zeta:g}", (r * c, -r * sn), fontsize=7, color="0.3", ha="center", va="center",
                    gid=f"damping_label_{zeta:g}",
                    bbox=dict(boxstyle="round,pad=0.1", fc="white", ec="none", alpha=0.8))


def draw_root_locus(
    reports: "StabilityReport | Sequence[StabilityReport]",
    *,
    title: str | None = None,
    xlim: tuple[float, float] | None = None,
    ylim: tuple[float, float] | None = None,
) -> Any:
    """The figure of :func:`plot_root_locus` (a matplotlib Figure, not closed)."""
    reps = [reports] if not isinstance(reports, (list, tuple)) else list(reports)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 6.5), constrained_layout=True)
    for i, r in enumerate(reps):
        color = f"C{i % 10}"
        p = r.locus.poles
        ax.plot(p.real.ravel(), p.imag.ravel(), ".", color=color, ms=1.6, label=_report_label(r), zorder=2)
        olp = np.array(r.open_loop_poles)
        olz = np.array(r.open_loop_zeros)
        ax.plot(olp.real, olp.imag, "x", color=color, ms=8, mew=1.6, zorder=3)
        if olz.size:
            ax.plot(olz.real, olz.imag, "o", color=color, ms=7, mfc="none", mew=1.4, zorder=3)
        if r.critical_c_f and r.critical.crossing_frequency is not None:
            w = r.critical.crossing_frequency
            ax.plot([0.0, 0.0], [w, -w], "*", color=color, ms=12, mec="k", zorder=4)
        if r.poles:
            dp = np.array(r.poles)
            ax.plot(dp.real, dp.imag, "s", color=color, ms=6, mec="k", zorder=4)
    fx, fy, outside = locus_frame(reps)
    xl, yl = xlim or fx, ylim or fy
    ax.set_xlim(*xl)
    ax.set_ylim(*yl)
    _damping_grid(ax, xl, yl)
    ax.axvline(0.0, color="k", lw=0.8)
    ax.axhline(0.0, color="k", lw=0.4, ls=":")
    if outside and not (xlim or ylim):
        far = ", ".join(f"{p.real:.3g}{p.imag:+.3g}j" if p.imag else f"{p.real:.3g}" for p in outside[:4])
        more = f" (+{len(outside) - 4} more)" if len(outside) > 4 else ""
        ax.text(0.99, 0.01, f"off frame (filter or cancelled modes): {far}{more} rad/s", transform=ax.transAxes,
                fontsize=7, color="0.3", ha="right", va="bottom", gid="off_frame",
                bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="0.8", alpha=0.9))
    model = reps[0].model
    ax.set_title(title or f"Root locus over C_f ({model})\nx poles, o zeros, * crossing, squares: design; "
                 "dashed: constant damping ratio zeta", fontsize=10)
    ax.set_xlabel("Re(s) [rad/s]")
    ax.set_ylabel("Im(s) [rad/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", fontsize=7, markerscale=6)
    return fig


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
    ``c_f`` (filled squares), with the imaginary axis and a grid of constant
    damping ratio drawn.  Framed by :func:`locus_frame` unless ``xlim`` /
    ``ylim`` are given.
    """
    fig = draw_root_locus(reports, title=title, xlim=xlim, ylim=ylim)
    return _save(pyplot(), fig, path)


def draw_frequency_response(fr: "FrequencyResponse", *, title: str | None = None) -> Any:
    """Bode (loop gain at the plant input, continuous with g_v and sampled, and ``F_ref -> F``) and
    Nyquist of the loop gain, margins marked; returns the figure (draws ``fr``, computes nothing)."""
    plt = pyplot()
    fig = plt.figure(figsize=(11, 8), constrained_layout=True)
    grid = fig.add_gridspec(2, 2)
    ax_mag, ax_ph, ax_ny = fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[1, 0]), fig.add_subplot(grid[:, 1])
    db = lambda h: 20.0 * np.log10(np.maximum(np.abs(h), 1e-300))  # noqa: E731
    ax_mag.semilogx(fr.w_rad_s, db(fr.loop_gain), label="L, continuous with g_v")
    ax_mag.semilogx(fr.w_sampled_rad_s, db(fr.loop_gain_sampled), "--",
                    label=f"L, sampled (Ts = {fr.sample_time_s:g} s)")
    ax_mag.semilogx(fr.w_rad_s, db(fr.closed_loop), label="F_ref -> F (with g_v)")
    ax_mag.axhline(0.0, color="k", lw=0.6)
    ax_mag.axhline(-3.0, color="0.5", lw=0.6, ls=":")
    ph = lambda h: np.degrees(np.unwrap(np.angle(h)))  # noqa: E731
    ax_ph.semilogx(fr.w_rad_s, ph(fr.loop_gain), label="L, continuous with g_v")
    ax_ph.semilogx(fr.w_sampled_rad_s, ph(fr.loop_gain_sampled), "--", label="L, sampled")
    for m, style, name in ((fr.margins, "-", "continuous"), (fr.margins_sampled, "--", "sampled")):
        for w, what in ((m.gain_crossover_rad_s, "gain crossover"), (m.phase_crossover_rad_s, "phase crossover")):
            if w is not None and np.isfinite(w) and w > 0:
                for ax in (ax_mag, ax_ph):
                    ax.axvline(w, color="C3" if what == "gain crossover" else "C2", lw=0.8, ls=style, alpha=0.7)
        ax_mag.plot([], [], color="C3", ls=style, label=f"gain crossover, {name}: PM {_g(m.lag_margin_deg, 'deg')}")
        ax_mag.plot([], [], color="C2", ls=style, label=f"phase crossover, {name}: GM {_g(m.gain_increase_margin)}")
    ax_mag.set_ylabel("magnitude [dB]")
    ax_mag.set_title(title or "Loop gain at the plant input and F_ref -> F", fontsize=10)
    ax_mag.legend(fontsize=7, loc="lower left")
    ax_ph.set_xlabel("frequency [rad/s]")
    ax_ph.set_ylabel("phase of L [deg]")
    for ax in (ax_mag, ax_ph):
        ax.grid(True, which="both", alpha=0.3)
    # Nyquist of L, framed on the unit circle (the part of the curve that matters for the margins)
    for h, style, name in ((fr.loop_gain, "-", "continuous with g_v"), (fr.loop_gain_sampled, "--", "sampled")):
        ax_ny.plot(h.real, h.imag, style, label=f"L, {name}")
        ax_ny.plot(h.real, -h.imag, style, color=ax_ny.lines[-1].get_color(), alpha=0.35)
    t = np.linspace(0.0, 2.0 * np.pi, 361)
    ax_ny.plot(np.cos(t), np.sin(t), color="0.6", lw=0.6, label="unit circle")
    ax_ny.plot([-1.0], [0.0], "r+", ms=12, mew=2, label="-1")
    mm = fr.margins_sampled.modulus_margin
    if mm is not None and np.isfinite(mm):
        ax_ny.plot(-1.0 + mm * np.cos(t), mm * np.sin(t), color="C3", lw=0.6, ls=":",
                   label=f"modulus margin (sampled) {mm:.3g}")
    ax_ny.set_xlim(-3.0, 3.0)
    ax_ny.set_ylim(-3.0, 3.0)
    ax_ny.set_aspect("equal")
    ax_ny.set_xlabel("Re L")
    ax_ny.set_ylabel("Im L")
    ax_ny.set_title("Nyquist of L (framed on |L| <= 3)", fontsize=10)
    ax_ny.grid(True, alpha=0.3)
    ax_ny.legend(fontsize=7, loc="upper left")
    return fig


def plot_frequency_response(fr: "FrequencyResponse", path: Path | str) -> Path:
    """Write :func:`draw_frequency_response` to ``path`` (PNG)."""
    return _save(pyplot(), draw_frequency_response(fr), path)


def _critical_panel(ax: Any, locus: "RootLocus", unit: str) -> None:
    """Critical ``C_f`` against the varied parameter, or a sentence when there is no curve to draw.

    A curve constant to rounding (relative spread below 1e-9) or stable for
    every ``C_f`` throughout gets a sentence, not a log axis of noise
    without ticks.
    """
    crit = np.asarray(locus.critical_c_f, dtype=float)
    finite = crit[np.isfinite(crit)]
    ax.set_title("critical force gain (gaps: stable for all C_f)", fontsize=10)
    ax.set_xlabel(f"{locus.parameter}{unit}")
    if finite.size == 0:
        msg = f"stable for every C_f\nat every {locus.parameter} of the range"
    elif finite.size == crit.size and finite.max() - finite.min() <= 1e-9 * abs(finite.max()):
        msg = (f"critical C_f = {finite.max():.5g} 1/kg\nfor every {locus.parameter} of the range\n"
               f"(it does not depend on {locus.parameter})")
    else:
        msg = None
    if msg is not None:
        ax.text(0.5, 0.5, msg, transform=ax.transAxes, ha="center", va="center", fontsize=10, gid="critical_note")
        ax.set_xscale("log")
        ax.set_xlim(float(locus.values.min()), float(locus.values.max()))
        ax.set_yticks([])
        return
    ax.loglog(locus.values, crit, "-", color="C0", gid="critical_curve")
    ax.set_ylabel("critical C_f [1/kg]")
    ax.grid(True, which="both", alpha=0.3)


def draw_parameter_locus(
    locus: "RootLocus",
    *,
    report: "StabilityReport | None" = None,
    xlim: tuple[float, float] | None = None,
    ylim: tuple[float, float] | None = None,
) -> Any:
    """The figure of :func:`plot_parameter_locus` (a matplotlib Figure, not closed)."""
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
    ax.set_title(f"Closed-loop poles vs {locus.parameter}", fontsize=10)
    if xlim:
        ax.set_xlim(*xlim)
    if ylim:
        ax.set_ylim(*ylim)
    ax.grid(True, alpha=0.3)
    _critical_panel(ax_c, locus, unit)
    return fig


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
    marked as filled squares.  Beside: the critical ``C_f`` over the range,
    or a sentence when it is constant or absent.
    """
    fig = draw_parameter_locus(locus, report=report, xlim=xlim, ylim=ylim)
    return _save(pyplot(), fig, path)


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

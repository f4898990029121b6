import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rfob_cli.plots import analysis as plotting
from rfob_cli.synthesis.rules import design, make_inputs
from rfob_cli.analysis.sensitivity import sensitivity_family
from rfob_cli.analysis.stability import LoopInputs, analyze_stability, make_loop_inputs, parameter_locus
from rfob_cli.synthesis.sweep import env_range, sweep

PNG = b"\x89PNG\r\n\x1a\n"
ROOT = Path(__file__).resolve().parent.parent


def test_missing_matplotlib_raises_missing_extra(monkeypatch, tmp_path):
    # works whether or not matplotlib is installed: make its import fail
    from rfob_cli.plots import common

    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(plotting.MissingExtraError) as err:
        plotting.plot_sensitivity(sensitivity_family([500.0]), tmp_path / "x.png")
    msg = str(err.value)
    assert msg == common.missing_message()
    assert "install the plot extra: " + common.install_hint() in msg
    assert f"{sys.executable} -m pip install matplotlib" in msg  # the fallback that works from anywhere
    assert 'pip install "rfob[plot]"' not in msg
    assert not list(tmp_path.iterdir())


def test_missing_matplotlib_on_the_command_line(tmp_path):
    # the CLI in a subprocess with matplotlib made unimportable: one line naming a command that works here
    code = ("import sys; sys.modules['matplotlib'] = None; sys.argv = ['rfob'] + sys.argv[1:]; "
            "from rfob_cli.cli.app import main; main()")
    png = tmp_path / "x.png"
    out = subprocess.run([sys.executable, "-c", code, "sensitivity", "--plot", str(png)],
                         capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert out.returncode != 0 and not png.exists()
    assert "install the plot extra: " in out.stderr and "-m pip install" in out.stderr, out.stderr
    assert 'pip install "rfob[plot]"' not in out.stderr


@pytest.mark.parametrize("direct_url, tree, expect", [
    ({"url": "file:///home/me/rfob", "dir_info": {}}, None, "'/home/me/rfob[plot]'"),
    ({"url": "file:///home/me/my%20rfob", "dir_info": {"editable": True}}, None, "'/home/me/my rfob[plot]'"),
    ({"url": "https://github.com/x/rfob", "vcs_info": {"vcs": "git", "commit_id": "abc"}}, None,
     "'rfob[plot] @ git+https://github.com/x/rfob'"),
    (None, Path("/src/rfob"), "'/src/rfob[plot]'"),         # run from a source tree, not installed
    (None, None, "'rfob[plot]'"),                            # from an index
])
def test_install_hint_works_from_where_rfob_was_installed(direct_url, tree, expect):
    from rfob_cli.plots.common import install_hint

    hint = install_hint(lambda name: direct_url, lambda: tree, python="/venv/bin/python")
    assert hint == f"/venv/bin/python -m pip install {expect}"


def test_install_hint_of_this_install_names_this_checkout():
    # the suite runs on a checkout (installed from it, or imported from it)
    from rfob_cli.plots.common import install_hint

    assert f"{ROOT}[plot]" in install_hint()


def test_commands_that_do_not_plot_never_import_matplotlib(tmp_path):
    for args in (["design"], ["stability"], ["simulate", "--duration", "0.05"]):
        out = subprocess.run([sys.executable, "-X", "importtime", "-m", "rfob_cli", *args],
                             capture_output=True, text=True, timeout=120, cwd=tmp_path)
        assert out.returncode in (0, 1), out.stderr[-2000:]
        imported = {line.rsplit("|", 1)[-1].strip() for line in out.stderr.splitlines() if line.startswith("import time:")}
        assert "rfob_cli.cli.app" in imported  # the measurement sees the CLI's imports ...
        assert not {m for m in imported if m.split(".")[0] == "matplotlib"}, args  # ... and no matplotlib


def test_analysis_modules_import_neither_matplotlib_nor_scipy():
    code = (
        "import sys; import rfob_cli.analysis.stability, rfob_cli.analysis.sensitivity, rfob_cli.synthesis.sweep, rfob_cli.plots.analysis; "
        "bad = [m for m in ('matplotlib', 'scipy') if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


mpl = pytest.importorskip("matplotlib")


def _is_png(path):
    return path.is_file() and path.read_bytes()[:8] == PNG


def test_plot_sensitivity(tmp_path):
    out = plotting.plot_sensitivity(sensitivity_family([100.0, 500.0, 1000.0]), tmp_path / "fig2.png")
    assert _is_png(out)
    assert [p.name for p in tmp_path.iterdir()] == ["fig2.png"]  # atomic: no temporary left


def test_plot_root_locus(tmp_path):
    reps = [analyze_stability(make_loop_inputs(beta=b, g_dob=100, g_rfob=1000, c_f=5.0, ideal_velocity=True),
                              np.geomspace(0.1, 1e3, 50)) for b in (0.5, 1.0, 2.0)]
    assert _is_png(plotting.plot_root_locus(reps, tmp_path / "fig7b.png", xlim=(-2000, 800)))
    assert _is_png(plotting.plot_root_locus(reps[0], tmp_path / "one.png"))


def test_plot_parameter_locus(tmp_path):
    inp = make_loop_inputs(g_dob=300, c_f=2.0)
    loc = parameter_locus(inp, "k_env", np.geomspace(100, 1e5, 20))
    rep = analyze_stability(inp, [1.0, 2.0])
    assert _is_png(plotting.plot_parameter_locus(loc, tmp_path / "k.png", report=rep))


def test_plot_sweep(tmp_path):
    k = env_range(10.0, 1e6, 60)
    out = plotting.plot_sweep([sweep("stiff", k), sweep("stiff-damping", k)], tmp_path / "fig8.png",
                              references=[design(make_inputs("damping"))])
    assert _is_png(out)


def test_existing_file_is_replaced_and_failure_leaves_it(tmp_path, monkeypatch):
    target = tmp_path / "fig.png"
    target.write_bytes(b"old")
    plotting.plot_sensitivity(sensitivity_family([500.0]), target)
    assert _is_png(target)
    before = target.read_bytes()
    import matplotlib.figure

    def boom(self, *a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", boom)
    with pytest.raises(RuntimeError):
        plotting.plot_sensitivity(sensitivity_family([500.0]), target)
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["fig.png"]


@pytest.mark.parametrize("script", ["fig2_sensitivity", "fig7a_root_locus", "fig7b_root_locus", "fig8_sweep"])
def test_examples_run_headless(script, tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "examples" / f"{script}.py"), str(tmp_path)],
                         capture_output=True, text=True, timeout=120,
                         env={k: v for k, v in os.environ.items() if k != "DISPLAY"})
    assert out.returncode == 0, out.stderr
    pngs = list(tmp_path.glob("*.png"))
    assert len(pngs) == 1 and _is_png(pngs[0])
    assert "wrote" in out.stdout


# --------------------------------------------------------------------------
# issue 13: what the plots show (artists read back from the figure), each PNG kept in tmp_path

from rfob_cli.plots import common  # noqa: E402  (no matplotlib at import)


def _write(fig, path):
    common.save(common.pyplot(), fig, path)
    assert _is_png(path)
    return path


def _gid(ax, gid):
    return [a for a in (*ax.lines, *ax.patches, *ax.texts, *ax.collections) if a.get_gid() == gid]


@pytest.fixture(scope="module")
def gap_run():
    import rfob_cli as rfob

    d = rfob.design(make_inputs(mass=0.35))
    r = rfob.simulate(d.loop, settings=rfob.SimulationSettings(duration_s=0.3, initial_gap_m=2e-3),
                      sensor=rfob.Sensor(noise_std_m=1e-6, seed=1))
    return r, rfob.validate(r, rfob.ClosedLoopModel.from_loop(d.loop))


def test_simulation_marks_contact_approach_position_and_draws_true_force_on_top(gap_run, tmp_path):
    from rfob_cli.plots.simulation import draw_simulation

    r, rep = gap_run
    assert r.contact_index > 0
    fig = draw_simulation(r, rep)
    ax_f, ax_x, ax_i = fig.axes
    for ax in fig.axes:  # the contact instant on every panel
        (line,) = _gid(ax, "contact")
        assert line.get_xdata()[0] == pytest.approx(r.contact_time_s)
        (span,) = _gid(ax, "approach")  # the approach phase, from the start to contact
        x0, x1 = span.get_x(), span.get_x() + span.get_width()
        assert (x0, x1) == pytest.approx((r.time_s[0], r.contact_time_s))
    (pos,) = _gid(ax_x, "position")
    np.testing.assert_allclose(pos.get_ydata(), r.position_m * 1e3)
    (wall,) = _gid(ax_x, "wall")
    assert wall.get_ydata()[0] == pytest.approx(r.environment.position_m * 1e3)
    (true,), (est,) = _gid(ax_f, "force_true"), _gid(ax_f, "force_estimate")
    assert true.get_zorder() > est.get_zorder()  # the true force over the noisy estimate
    (model,) = _gid(ax_f, "model")
    assert model.get_xdata()[0] == pytest.approx(r.contact_time_s)  # the model begins at contact
    assert ("follows the model" if rep.validated else "does NOT follow the model") in ax_f.get_title()
    _write(fig, tmp_path / "simulate_gap_noise.png")


def test_simulation_without_gap_has_no_position_panel(tmp_path):
    import rfob_cli as rfob
    from rfob_cli.plots.simulation import draw_simulation

    d = rfob.design()
    r = rfob.simulate(d.loop, settings=rfob.SimulationSettings(duration_s=0.1))
    fig = draw_simulation(r, rfob.validate(r, rfob.ClosedLoopModel.from_loop(d.loop)))
    assert len(fig.axes) == 2
    assert not _gid(fig.axes[0], "approach")
    (line,) = _gid(fig.axes[0], "contact")
    assert line.get_xdata()[0] == pytest.approx(r.contact_time_s) == 0.0
    _write(fig, tmp_path / "simulate_contact.png")


def _locus_cases():
    import rfob_cli as rfob

    loops = {
        "default": rfob.design().loop,
        "0.35kg": rfob.design(make_inputs(mass=0.35)).loop,
        "0.35kg-gv2e4": rfob.design(make_inputs(mass=0.35, gv=2e4)).loop,
        "stiff": rfob.design(make_inputs("stiff")).loop,
        "damping": rfob.design(make_inputs("damping")).loop,
    }
    return {f"{k}{'-ideal' if iv else ''}": rfob.stability(loop, ideal_velocity=iv)
            for k, loop in loops.items() for iv in (False, True)}


@pytest.mark.parametrize("name", list(_locus_cases()))
def test_root_locus_framed_on_the_poles_that_matter(name, tmp_path):
    rep = _locus_cases()[name]
    fig = plotting.draw_root_locus(rep)
    (ax,) = fig.axes
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    skip = (*rep.cancelled_modes, *rep.filter_modes)
    pts = [complex(p) for p in (*rep.open_loop_poles, *rep.open_loop_zeros, *rep.poles)]
    matter = [p for p in pts if not any(abs(p - s) <= 1e-6 * max(abs(p), 1) for s in skip)]
    assert matter
    big = max(abs(p) for p in matter)
    for p in matter:  # every finite pole (and zero) that matters is inside ...
        assert x0 <= p.real <= x1 and y0 <= p.imag <= y1, (p, ax.get_xlim(), ax.get_ylim())
    assert max(abs(x0), abs(x1), abs(y0), abs(y1)) <= 10 * big  # ... and the frame is within 10x of the largest
    assert x0 < 0 < x1  # the imaginary axis is in view
    for z in plotting.DAMPING_GRID:  # the damping grid, labelled
        (label,) = _gid(ax, f"damping_label_{z:g}")
        assert label.get_text() == f"{z:g}"
        x, y = label.xy
        assert x0 <= x <= 0 and y0 <= y <= 0 and x / np.hypot(x, y) == pytest.approx(-z)  # on its ray, in view
    assert "damping ratio" in ax.get_title()
    assert all(_gid(ax, f"damping_{z:g}") for z in plotting.DAMPING_GRID)
    _write(fig, tmp_path / f"locus_{name}.png")


def test_root_locus_default_is_no_longer_framed_on_the_asymptote():
    import rfob_cli as rfob

    rep = rfob.stability(rfob.design().loop)
    assert rep.locus.poles.real.min() < -1e5  # the branch to infinity is in the data ...
    ax = plotting.draw_root_locus(rep).axes[0]
    assert ax.get_xlim()[0] > -2e3  # ... not in the frame


def test_root_locus_names_the_off_frame_filter_mode():
    import rfob_cli as rfob

    rep = rfob.stability(rfob.design(make_inputs(mass=0.35, gv=2e4)).loop)
    assert any(p.real < -1e4 for p in rep.filter_modes)
    (note,) = _gid(plotting.draw_root_locus(rep).axes[0], "off_frame")
    assert "e+04" in note.get_text()


def test_report_names_cancelled_and_filter_modes():
    import rfob_cli as rfob

    # alpha = beta, g_RFOB = g_DOB: -g_RFOB cancels; the paper's design: every real pole within g_v/2
    rep = rfob.stability(rfob.design(objective="paper").loop)
    g = rep.inputs.g_rfob
    assert [round(-p.real, 6) for p in rep.cancelled_modes] == [round(g, 6)]
    assert rep.filter_modes == ()
    fast = rfob.stability(rfob.design(make_inputs(mass=0.35, gv=2e4)).loop)
    assert fast.filter_modes and all(p.real <= -fast.inputs.gv / 2 and p.imag == 0 for p in fast.filter_modes)
    from rfob_cli.io.document import to_jsonable

    assert not {"cancelled_modes", "filter_modes"} & set(to_jsonable(rep, ("loop", "inputs")))


@pytest.mark.parametrize("env, parameter, expect", [
    ("stiff", "k_env", "does not depend on k_env"),     # critical C_f = 4/(alpha...) whatever K_env
    ("damping", "g_dob", "stable for every C_f"),       # no critical gain anywhere
    ("stiff-damping", "beta", None),                    # a real curve
])
def test_critical_gain_panel_never_plots_rounding_noise(env, parameter, expect, tmp_path):
    import rfob_cli as rfob

    inp = LoopInputs.of(rfob.design(make_inputs(env)).loop)
    v = getattr(inp, parameter)
    loc = parameter_locus(inp, parameter, np.geomspace(v / 10, v * 10, 25))
    fig = plotting.draw_parameter_locus(loc)
    ax_c = fig.axes[1]
    notes = _gid(ax_c, "critical_note")
    if expect is None:
        assert not notes and _gid(ax_c, "critical_curve")
        assert len(ax_c.get_yticks()) >= 2
    else:
        assert not _gid(ax_c, "critical_curve")
        (note,) = notes
        assert expect in note.get_text()
    _write(fig, tmp_path / f"locus_{env}_{parameter}.png")


@pytest.fixture(scope="module")
def adapt_runs():
    from rfob_cli.adaptive.engine import run_adaptive, run_fixed, scenario_horizontal

    sc = scenario_horizontal(duration_s=8.0)
    return run_adaptive(sc), run_fixed(sc)


def test_adapt_axes_do_not_overlap_and_updates_are_marked(adapt_runs, tmp_path):
    from rfob_cli.plots.adaptive import draw_adaptive

    adaptive, fixed = adapt_runs
    assert adaptive.updates
    fig = draw_adaptive(adaptive, fixed)
    fig.canvas.draw()  # the layout engine places the axes on draw
    renderer = fig.canvas.get_renderer()
    ax_f, ax_c, ax_twin = fig.axes
    # the twin shares the gain panel's box by design; the panels themselves, with their labels, must not overlap
    boxes = [ax.get_tightbbox(renderer) for ax in (ax_f, ax_c)]
    assert boxes[0].y0 >= boxes[1].y1 - 1.0, (boxes[0], boxes[1])
    assert ax_twin.get_position().bounds == pytest.approx(ax_c.get_position().bounds)
    for ax in fig.axes:
        for other in fig.axes:
            if ax is not other and {ax, other} != {ax_c, ax_twin}:
                a, b = ax.get_position(), other.get_position()
                assert not a.overlaps(b), (a, b)
    times = [u.time_s for u in adaptive.updates]
    for ax in (ax_f, ax_c):
        assert [line.get_xdata()[0] for line in _gid(ax, "update")] == pytest.approx(times)
    assert [t.get_text().strip() for t in _gid(ax_f, "update_label")] == [u.kind for u in adaptive.updates]
    _write(fig, tmp_path / "adapt.png")


def test_plot_functions_still_write_pngs(gap_run, adapt_runs, tmp_path):
    from rfob_cli.plots.adaptive import plot_adaptive
    from rfob_cli.plots.simulation import plot_simulation

    assert _is_png(plot_simulation(*gap_run, tmp_path / "sim.png"))
    assert _is_png(plot_adaptive(*adapt_runs, tmp_path / "adapt.png"))

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rfob_cli.plots import analysis as plotting
from rfob_cli.synthesis.rules import design, make_inputs
from rfob_cli.analysis.sensitivity import sensitivity_family
from rfob_cli.analysis.stability import analyze_stability, make_loop_inputs, parameter_locus
from rfob_cli.synthesis.sweep import env_range, sweep

PNG = b"\x89PNG\r\n\x1a\n"
ROOT = Path(__file__).resolve().parent.parent


def test_missing_matplotlib_raises_missing_extra(monkeypatch, tmp_path):
    # works whether or not matplotlib is installed: make its import fail
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(plotting.MissingExtraError, match=r'install the plot extra: pip install "rfob\[plot\]"'):
        plotting.plot_sensitivity(sensitivity_family([500.0]), tmp_path / "x.png")
    assert not list(tmp_path.iterdir())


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

"""The exported pure-Python controller equals the simulated loop sample by sample."""

import ast

import numpy as np
import pytest
from export_harness import load_python, run_python
from test_export_c_source import CASES, METHODS, _relative

from rfob_cli import export_controller, render_python


@pytest.mark.parametrize("delay", [0, 1])
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_python_export_equals_simulation(case, method, delay, tmp_path):
    c = case.with_method(method, delay)
    sim = c.simulate()
    module = load_python(render_python(export_controller(c.loop)), tmp_path)
    out = run_python(c, module)
    assert _relative(out[:, 0], sim.current_a) <= 1e-12
    assert _relative(out[:, 1], sim.force_load_hat_n) <= 1e-12
    assert _relative(out[:, 2], sim.force_dis_hat_n) <= 1e-12


def test_python_export_imports_nothing_but_math(tmp_path):
    source = render_python(export_controller(CASES[1].loop))
    tree = ast.parse(source)
    imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
    imported |= {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    assert imported == {"math"}
    module = load_python(source, tmp_path)
    ctrl = module.RfobController(0.0)
    assert ctrl.DELAY_SAMPLES == 0 and ctrl.TS == CASES[1].loop.sample_time_s
    i = ctrl.step(0.0, 1.0)
    assert np.isfinite(i) and ctrl.i_ref == i


def test_example_runs_headless(tmp_path):
    # examples/export_controller.py: exports, then runs the exported class in closed loop (asserts 1e-12)
    import os
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "examples" / "export_controller.py"
    out = subprocess.run([sys.executable, str(script), str(tmp_path)], capture_output=True, text=True,
                         timeout=120, env={k: v for k, v in os.environ.items() if k != "DISPLAY"})
    assert out.returncode == 0, out.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rfob_ctrl.md", "rfob_ctrl.py"]
    assert "max |dI| = 0 A" in out.stdout  # bit-identical to the simulation

"""The Examples sections of the public API run as doctests (numpydoc style).

Every public function of ``rfob_cli`` (the names of ``rfob_cli.__all__``)
has an Examples section, and every example in the installed package runs
and prints what its docstring says.
"""

import doctest
import importlib
import inspect
import pkgutil

import pytest

import rfob_cli


def _modules():
    names = ["rfob_cli"]
    for info in pkgutil.walk_packages(rfob_cli.__path__, "rfob_cli."):
        if info.name.startswith(("rfob_cli.cli", "rfob_cli.plots")) or \
                info.name.endswith(("__main__", "_simkernel", "_designkernel")):
            continue  # the CLI (typer) and the plots (matplotlib) have no doctests; the kernels are C
        names.append(info.name)
    return names


@pytest.mark.parametrize("name", _modules())
def test_examples_run(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples of {name} failed"


def test_every_public_function_has_examples():
    missing = []
    for name in rfob_cli.__all__:
        obj = getattr(rfob_cli, name)
        if inspect.isfunction(obj) and "Examples\n" not in (obj.__doc__ or "") and ">>>" not in (obj.__doc__ or ""):
            missing.append(name)
    assert not missing, f"public functions without an Examples section: {missing}"


def test_the_package_docstring_example_runs():
    assert doctest.testmod(rfob_cli).attempted >= 4


def test_readme_python_api_example_runs(tmp_path, monkeypatch):
    # the README's Python API block, as a new user would paste it
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    section = text.split("## Python API", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    d, rep = scope["d"], scope["rep"]
    assert d.feasible and rep.validated
    assert abs(d.loop.alpha_g_rad_s - 561.2486) < 1e-3 and abs(d.loop.c_f_per_kg - 0.11338) < 1e-5
    p = scope["p"]  # the numbers the README states for the default objective
    assert (round(p.force.settling_time_s, 4), round(p.sampled.settling_time_s, 4)) == (0.0168, 0.0189)
    assert (tmp_path / "run.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    s, e = scope["s"], scope["e"]
    assert s.stable and round(s.margins.phase_margin_deg, 1) == 68.5  # the number the README states
    assert e.ok and sorted(scope["c_files"]) == ["rfob_ctrl.c", "rfob_ctrl.h"]

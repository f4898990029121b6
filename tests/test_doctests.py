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
        if info.name.startswith(("rfob_cli.cli", "rfob_cli.plots")) or info.name.endswith(("__main__", "_simkernel")):
            continue  # the CLI (typer) and the plots (matplotlib) have no doctests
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

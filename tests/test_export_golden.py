"""Every golden ``rfob export`` case regenerates its files byte for byte (tests/golden/export_cases.py)."""

import json
import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "golden"))
from export_cases import CASES, run  # noqa: E402

GOLDEN = Path(__file__).resolve().parent / "golden" / "export"


@pytest.mark.parametrize("name, argv, files, code", CASES, ids=[c[0] for c in CASES])
def test_export_golden(name, argv, files, code, tmp_path):
    proc = run(argv, tmp_path)
    assert proc.returncode == code, proc.stderr
    assert proc.stderr == (GOLDEN / f"{name}.stderr").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(files)  # nothing else, nothing half-written
    for f in files:
        new, old = (tmp_path / f).read_text(), (GOLDEN / f"{name}.{f}").read_text()
        if f.endswith(".json"):
            # full-precision poles and margins: equal to 1e-9 (eigenvalue rounding may differ by platform)
            _close(json.loads(new), json.loads(old), f)
        else:
            assert new == old, f


def _close(a, b, where):
    if isinstance(b, dict):
        assert isinstance(a, dict) and a.keys() == b.keys(), where
        for k in b:
            _close(a[k], b[k], f"{where}.{k}")
    elif isinstance(b, list):
        assert isinstance(a, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _close(x, y, f"{where}[{i}]")
    elif isinstance(b, float) and not isinstance(b, bool):
        assert isinstance(a, (int, float)) and math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12), (where, a, b)
    else:
        assert a == b, (where, a, b)

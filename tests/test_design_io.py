import json

import pytest
from numpy.testing import assert_allclose

from rfob_cli.synthesis.rules import design, make_inputs
from rfob_cli.loop.document import from_design, read_design_file
from rfob_cli.errors import ConfigError
from rfob_cli.io.document import dumps, result_document


def _write(tmp_path, doc, name="d.json"):
    f = tmp_path / name
    f.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return f


@pytest.mark.parametrize("env", ["damping", "stiff", "stiff-damping"])
def test_round_trip(tmp_path, env):
    d = design(make_inputs(env))
    f = _write(tmp_path, dumps(result_document("design", d)))
    got = read_design_file(f)
    want = from_design(d)
    for field in ("mass", "thrust", "gv", "d_env", "k_env", "alpha", "beta", "g_dob", "g_rfob", "c_f"):
        assert_allclose(getattr(got, field), getattr(want, field), rtol=0, atol=0)
    assert got.env == d.env and got.source == str(f)


def _doc():
    return json.loads(dumps(result_document("design", design(make_inputs()))))


@pytest.mark.parametrize("mutate, pattern", [
    (lambda d: "not json{", r"not a JSON file"),
    (lambda d: {**d, "kind": "other"}, r"not written by `rfob design --json`"),
    (lambda d: {**d, "feasible": False}, r"not feasible"),
    (lambda d: {**d, "env": "spring"}, r"field env = 'spring'"),
    (lambda d: {**d, "c_f": None}, r"field c_f must be a finite number > 0, got None"),
    (lambda d: {**d, "g_dob": -1}, r"field g_dob must be a finite number > 0, got -1"),
    (lambda d: {**d, "inputs": {**d["inputs"], "mass": "heavy"}}, r"field inputs.mass must be"),
    (lambda d: {k: v for k, v in d.items() if k != "inputs"}, r"field inputs is missing"),
])
def test_bad_files(tmp_path, mutate, pattern):
    f = _write(tmp_path, mutate(_doc()))
    with pytest.raises(ConfigError, match=pattern):
        read_design_file(f)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        read_design_file(tmp_path / "none.json")

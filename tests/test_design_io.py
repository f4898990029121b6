"""Reading a loop back from a design document (rfob_cli.loop.document)."""

import json
from pathlib import Path

import pytest

from rfob_cli.errors import ConfigError
from rfob_cli.io.document import document, dumps
from rfob_cli.loop.document import loop_from_dict, read_design_file
from rfob_cli.synthesis.rules import design, make_inputs

GOLDEN_V1 = Path(__file__).parent / "golden" / "v1"


def _write(tmp_path, doc, name="d.json"):
    f = tmp_path / name
    f.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return f


def _doc(d=None):
    d = design(make_inputs()) if d is None else d
    return json.loads(dumps(document("design", ok=d.ok, loop=d.loop, result=d)))


@pytest.mark.parametrize("env", ["damping", "stiff", "stiff-damping"])
def test_round_trip(tmp_path, env):
    d = design(make_inputs(env))
    got = read_design_file(_write(tmp_path, _doc(d)))
    assert got == d.loop  # every field, exactly


@pytest.mark.parametrize("env", ["damping", "stiff", "stiff-damping"])
def test_reads_schema_version_1(env):
    # the documents rfob 0.1.0 wrote before schema version 2 (golden fixtures)
    name = {"damping": "design_damping", "stiff": "design_stiff", "stiff-damping": "design_default"}[env]
    want = design(make_inputs(env)).loop
    path = Path(__file__).parent / "tmp_v1.json"
    try:
        path.write_text(json.dumps(json.loads((GOLDEN_V1 / f"{name}.json").read_text())["stdout"]))
        got = read_design_file(path)
    finally:
        path.unlink(missing_ok=True)
    for field in ("env", "mass_kg", "thrust_n_per_a", "g_v_rad_s", "d_env_n_s_per_m", "k_env_n_per_m",
                  "alpha", "beta", "g_dob_rad_s", "g_rfob_rad_s", "c_f_per_kg"):
        assert getattr(got, field) == getattr(want, field), field


def _loop_patch(**changes):
    def mutate(d):
        return {**d, "loop": {**d["loop"], **changes}}
    return mutate


@pytest.mark.parametrize("mutate, pattern", [
    (lambda d: "not json{", r"not a JSON file"),
    (lambda d: {**d, "kind": "other"}, r"not written by `rfob design --json`"),
    (lambda d: {**d, "schema_version": 99}, r"schema_version 99 is not one this rfob reads"),
    (lambda d: {k: v for k, v in d.items() if k != "schema_version"}, r"schema_version None"),
    (lambda d: {**d, "ok": False}, r"not feasible"),
    (_loop_patch(env="spring"), r"field env = 'spring'"),
    (_loop_patch(c_f_per_kg=None), r"field c_f_per_kg expected a number, got None"),
    (_loop_patch(g_dob_rad_s=-1), r"field g_dob_rad_s must be a finite number > 0 rad/s, got -1"),
    (_loop_patch(mass_kg="heavy"), r"field mass_kg expected a number, got 'heavy'"),
    (_loop_patch(mass_kg=10 ** 400), r"field mass_kg is too large to be a float \(401 digits\)"),
    (_loop_patch(disturbance_hat_n=10 ** 400), r"field disturbance_hat_n is too large to be a float"),
    (_loop_patch(disturbance_hat_n="x"), r"field disturbance_hat_n 'x' is invalid: allowed a real number"),
    (_loop_patch(k_env_n_per_m=6500.0, env="damping"), r"field k_env_n_per_m must be 0 for the damping environment"),
    (lambda d: {**d, "ok": False, "reasons": 5}, r"the design is not feasible \(5\)"),
    (lambda d: {**d, "schema_version": True}, r"schema_version True is not one this rfob reads"),
    (_loop_patch(mass_kg=1e9), r"field mass_kg must be in \[0.0001, 10000\] kg"),
    (lambda d: {k: v for k, v in d.items() if k != "loop"}, r"the loop block is missing"),
])
def test_bad_files(tmp_path, mutate, pattern):
    f = _write(tmp_path, mutate(_doc()))
    with pytest.raises(ConfigError, match=pattern):
        read_design_file(f)


def test_deeply_nested_file_is_a_config_error(tmp_path):
    f = _write(tmp_path, "[" * 100_000 + "]" * 100_000)
    with pytest.raises(ConfigError, match="not a JSON file"):
        read_design_file(f)


def test_loop_from_dict_names_the_place():
    with pytest.raises(ConfigError, match=r"^here: field alpha expected a number, got 'x'"):
        loop_from_dict({**design().loop.as_dict(), "alpha": "x"}, "here")


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        read_design_file(tmp_path / "none.json")

"""Reading a loop back from a design document (rfob_cli.loop.document)."""

import json
from pathlib import Path

import pytest

from rfob_cli.errors import ConfigError
from rfob_cli.io.document import document, dumps
from rfob_cli.loop.document import MAX_DOCUMENT_BYTES, loop_from_dict, read_design_file
from functools import partial

from rfob_cli.synthesis.rules import design, make_inputs as _make_inputs

make_inputs = partial(_make_inputs, objective="paper")  # the version-1 files hold the paper's designs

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
    (lambda d: {k: v for k, v in d.items() if k != "schema_version"},
     r"no schema_version; this rfob reads design documents of schema_version 1 or 2"),
    (lambda d: {**d, "schema_version": None}, r"schema_version None is not one this rfob reads \(1 or 2\)"),
    (lambda d: {k: v for k, v in d.items() if k != "kind"}, r"not written by `rfob design --json`"),
    (lambda d: dumps(d).replace('"mass_kg": 0.025', '"mass_kg": NaN'), r"field mass_kg must be a finite number, got nan"),
    (lambda d: dumps(d).replace('"mass_kg": 0.025', '"mass_kg": ' + "9" * 5000),
     r"not a JSON file \(a number with too many digits\)"),
    (lambda d: dumps(d).replace('"mass_kg": 0.025', '"mass_kg": 1' + "0" * 399 + ".5"),
     r"field mass_kg must be a finite number, got inf"),
    (_loop_patch(sample_time_s=5.0), r"field sample_time_s 5.0 is invalid: allowed <= 1"),
    (_loop_patch(sample_time_s=1e-9), r"field sample_time_s 1e-09 is invalid: allowed >= 1e-07"),
    (_loop_patch(coulomb_friction_hat_n=1e300), r"field coulomb_friction_hat_n 1e\+300 is invalid: allowed <= 1e\+09"),
    (_loop_patch(disturbance_hat_n=-1e300), r"field disturbance_hat_n -1e\+300 is invalid: allowed >= -1e\+09"),
    (_loop_patch(coulomb_smoothing_hat_m_per_s=1e-300), r"field coulomb_smoothing_hat_m_per_s 1e-300 is invalid"),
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


@pytest.mark.parametrize("text", ["[" * 100_000 + "]" * 100_000, '{"a":' * 50_000 + "1" + "}" * 50_000])
def test_deeply_nested_file_is_a_config_error(tmp_path, text):
    f = _write(tmp_path, text)
    with pytest.raises(ConfigError, match=r"not a JSON file \(arrays or objects nested too deeply\)"):
        read_design_file(f)


def test_file_larger_than_the_limit_is_refused_unread(tmp_path):
    f = _write(tmp_path, dumps(_doc()) + " " * MAX_DOCUMENT_BYTES)
    with pytest.raises(ConfigError, match=r"larger than 1 MiB"):
        read_design_file(f)
    with pytest.raises(ConfigError, match=r"--design /dev/zero: larger than 1 MiB"):
        read_design_file("/dev/zero")
    assert read_design_file(_write(tmp_path, dumps(_doc()) + " " * 1000, "ok.json")) == design(make_inputs()).loop


def test_loop_from_dict_names_the_place():
    with pytest.raises(ConfigError, match=r"^here: field alpha expected a number, got 'x'"):
        loop_from_dict({**design().loop.as_dict(), "alpha": "x"}, "here")


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        read_design_file(tmp_path / "none.json")

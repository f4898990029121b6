"""The published JSON Schemas (``rfob_cli/schemas/``) against real ``--json`` output.

Every kind of :data:`rfob_cli.io.document.KINDS` has ``<kind>.schema.json``
(draft 2020-12), which refers to the shared ``loop.schema.json``.  Real
commands run through the installed ``rfob`` entry point must validate, and
documents broken on purpose (an extra top-level key, ``schema_version`` 1,
a loop missing a field, ...) must not, so that the schemas cannot pass
vacuously.
"""

from __future__ import annotations

import copy
import importlib.resources
import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from jsonschema import Draft202012Validator
from referencing import Registry, Resource

from rfob_cli.io.document import KINDS, SCHEMA_VERSION

BASE_URI = "https://rfob.invalid/schemas/"


def _schema_dir():
    return importlib.resources.files("rfob_cli") / "schemas"


def _load_schemas() -> dict[str, dict]:
    return {p.name: json.loads(p.read_text(encoding="utf-8"))
            for p in _schema_dir().iterdir() if p.name.endswith(".schema.json")}


SCHEMAS = _load_schemas()
REGISTRY = Registry().with_resources(
    (schema["$id"], Resource.from_contents(schema)) for schema in SCHEMAS.values()
)


def validator(kind: str) -> Draft202012Validator:
    return Draft202012Validator(SCHEMAS[f"{kind}.schema.json"], registry=REGISTRY)


def errors(kind: str, doc: dict) -> list[str]:
    return [f"{list(e.absolute_path)}: {e.message[:300]}" for e in validator(kind).iter_errors(doc)]


# ---------------------------------------------------------------- the schema files


def test_every_kind_has_a_schema_file():
    names = {p.name for p in _schema_dir().iterdir()}
    missing = [k for k in KINDS if f"{k}.schema.json" not in names]
    assert not missing, f"no schema file for {missing}"
    assert "loop.schema.json" in names
    assert SCHEMA_VERSION == 2


def test_no_schema_file_without_a_kind():
    expected = {f"{k}.schema.json" for k in KINDS} | {"loop.schema.json"}
    assert set(SCHEMAS) == expected


@pytest.mark.parametrize("name", sorted(SCHEMAS))
def test_schema_is_valid_draft_2020_12(name):
    schema = SCHEMAS[name]
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert schema["$id"] == BASE_URI + name
    Draft202012Validator.check_schema(schema)


@pytest.mark.parametrize("kind", KINDS)
def test_envelope_is_strict(kind):
    schema = SCHEMAS[f"{kind}.schema.json"]
    assert schema["additionalProperties"] is False
    assert schema["properties"]["kind"] == {"const": kind, "description": "Document kind."}
    assert schema["properties"]["schema_version"]["const"] == 2
    assert set(schema["required"]) == {"kind", "schema_version", "rfob_version", "ok", "reasons",
                                       "loop", "result"}
    # every result key is described
    result = schema["properties"]["result"]
    if "$ref" in result:
        result = schema["$defs"][result["$ref"].rsplit("/", 1)[1]]
    assert result["type"] == "object"
    assert result["required"]
    for key in result["required"]:
        assert result["properties"][key].get("description"), f"{kind}: result.{key} has no description"


def test_loop_schema_lists_every_field():
    from rfob_cli.loop.model import TABLE_I, Env, Loop

    loop = Loop(env=Env.STIFF_DAMPING, mass_kg=TABLE_I.mass_kg, thrust_n_per_a=TABLE_I.thrust_n_per_a,
                g_v_rad_s=1000.0, d_env_n_s_per_m=2.0, k_env_n_per_m=6500.0, alpha=1.0, beta=1.0,
                g_dob_rad_s=342.9, g_rfob_rad_s=342.9, c_f_per_kg=2.2901)
    schema = SCHEMAS["loop.schema.json"]
    assert set(schema["required"]) == set(loop.as_dict()) == set(schema["properties"])
    assert schema["additionalProperties"] is False
    assert schema["properties"]["env"]["enum"] == [e.value for e in Env]
    nullable = sorted(k for k, p in schema["properties"].items() if "null" in p.get("type", []))
    assert nullable == ["current_limit_a"]


# ---------------------------------------------------------------- real documents


def _identify_log(tmp: Path) -> Path:
    sys.path.insert(0, str(Path(__file__).resolve().parent / "golden"))
    try:
        from cases import write_log
    finally:
        sys.path.pop(0)
    path = tmp / "log.csv"
    write_log(path)
    return path


# name -> (argv after `rfob`, expected kind, expected exit code, loop expected null?)
COMMANDS = {
    "design": (["design", "--json"], "design", 0, False),
    "design_damping": (["design", "--env", "damping", "--json"], "design", 0, False),
    # feasible by the paper's constraints, but its sampled loop at Ts = 0.1 ms is unstable: a finding
    "design_k1e9": (["design", "--env", "stiff", "--k-env", "1e9", "--json"], "design", 1, False),
    "design_k1e9_ideal": (["design", "--env", "stiff", "--k-env", "1e9", "--ideal", "--json"], "design", 0, False),
    # too stiff for this velocity filter: no design, loop null
    "design_infeasible": (["design", "--env", "stiff", "--k-env", "1e10", "--gv", "1", "--mass", "1e-4",
                           "--json"], "design", 1, True),
    "check": (["check-bounds", "--alpha-g", "342.9", "--c-f", "2.2901", "--json"], "check-bounds", 0, False),
    "check_fig11b": (["check-bounds", "--mass", "3.02", "--alpha", "2", "--g-dob", "500", "--c-f", "1.25",
                      "--json"], "check-bounds", 1, False),
    "stability": (["stability", "--json"], "stability", 0, False),
    "stability_no_cf": (["stability", "--g-dob", "500", "--json"], "stability", 0, True),
    "sensitivity": (["sensitivity", "--json"], "sensitivity", 0, True),
    "sweep": (["sweep", "--points", "9", "--json"], "sweep", 0, True),
    # beyond io.document.STREAM_MIN_SIZE: its arrays are streamed in chunks (write_document)
    "sweep_streamed": (["sweep", "--objective", "paper", "--points", "5000", "--velocity-filter", "--json"],
                       "sweep", 0, True),
    "simulate": (["simulate", "--duration", "0.3", "--json"], "simulate", 0, False),
    "simulate_batch": (["simulate", "--runs", "4", "--duration", "0.2", "--json"], "simulate-batch", 0, False),
    "identify": (["identify", "{log}", "--thrust", "0.5", "--nominal-mass", "0.025", "--current-hold",
                  "sampled", "--redesign", "--json"], "identify", 0, False),
    "adapt": (["adapt", "--json"], "adapt", 0, False),
    "export": (["export", "--discretization", "tustin", "--delay", "1", "--precision", "float32"], "export", 0, False),
    "export_refused": (["export", "--ts", "2.5e-3", "--discretization", "forward-euler"], "export", 1, False),
    # the page goes to /dev/null (written through, not replaced): only the summary is checked here
    "report": (["report", "--output", "/dev/null", "--json"], "report", 0, False),
    "report_infeasible": (["report", "--env", "stiff", "--k-env", "1e10", "--gv", "1", "--mass", "1e-4",
                           "--output", "/dev/null", "--json"], "report", 1, True),
}


@pytest.fixture(scope="module")
def documents(tmp_path_factory) -> dict[str, tuple[int, dict]]:
    """Run every command of COMMANDS once (concurrently), parse stdout."""
    log = str(_identify_log(tmp_path_factory.mktemp("schemas")))

    def run(name):
        argv = [a.replace("{log}", log) for a in COMMANDS[name][0]]
        proc = subprocess.run(["rfob", *argv], capture_output=True, text=True, timeout=120)
        assert "Traceback" not in proc.stderr, f"rfob {' '.join(argv)}:\n{proc.stderr}"
        try:
            doc = json.loads(proc.stdout)
        except json.JSONDecodeError as exc:
            raise AssertionError(f"rfob {' '.join(argv)} (exit {proc.returncode}) printed no JSON: "
                                 f"{proc.stdout[:200]!r} {proc.stderr[-300:]!r}") from exc
        return name, (proc.returncode, doc)

    with ThreadPoolExecutor(max_workers=4) as pool:
        return dict(pool.map(run, COMMANDS))


def test_every_kind_is_exercised():
    assert {kind for _, kind, _, _ in COMMANDS.values()} == set(KINDS)


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_real_output_validates(documents, name):
    _, kind, code, loop_null = COMMANDS[name]
    returncode, doc = documents[name]
    assert returncode == code
    assert doc["kind"] == kind
    assert doc["ok"] is (code == 0)
    assert (doc["loop"] is None) is loop_null
    assert errors(kind, doc) == []


# ---------------------------------------------------------------- broken documents


def _sample(documents, kind: str) -> dict:
    """A real document of ``kind`` (one with a loop object where the kind has one)."""
    for name, (_, k, _, loop_null) in COMMANDS.items():
        if k == kind and not loop_null:
            return copy.deepcopy(documents[name][1])
    for name, (_, k, _, _) in COMMANDS.items():
        if k == kind:
            return copy.deepcopy(documents[name][1])
    raise KeyError(kind)


def _a_loop(documents) -> dict:
    return copy.deepcopy(documents["simulate"][1]["loop"])


def _extra_top_level_key(doc, documents):
    doc["extra"] = 1


def _schema_version_1(doc, documents):
    doc["schema_version"] = 1


def _schema_version_string(doc, documents):
    doc["schema_version"] = "2"


def _wrong_kind(doc, documents):
    doc["kind"] = "design" if doc["kind"] != "design" else "sweep"


def _missing_result(doc, documents):
    del doc["result"]


def _ok_not_boolean(doc, documents):
    doc["ok"] = 1 if doc["ok"] else 0


def _reasons_not_strings(doc, documents):
    doc["ok"] = False
    doc["reasons"] = [{"why": "x"}]


def _ok_with_reasons(doc, documents):
    doc["ok"] = True
    doc["reasons"] = ["not ok after all"]


def _not_ok_without_reasons(doc, documents):
    doc["ok"] = False
    doc["reasons"] = []


def _loop_missing_field(doc, documents):
    loop = doc["loop"] or _a_loop(documents)
    del loop["c_f_per_kg"]
    doc["loop"] = loop


def _loop_extra_field(doc, documents):
    loop = doc["loop"] or _a_loop(documents)
    loop["gain"] = 1.0
    doc["loop"] = loop


def _loop_env_not_in_enum(doc, documents):
    loop = doc["loop"] or _a_loop(documents)
    loop["env"] = "rigid"
    doc["loop"] = loop


def _loop_mass_null(doc, documents):
    loop = doc["loop"] or _a_loop(documents)
    loop["mass_kg"] = None
    doc["loop"] = loop


def _result_missing_key(doc, documents):
    del doc["result"][next(iter(doc["result"]))]


def _result_extra_key(doc, documents):
    doc["result"]["extra"] = None


def _result_not_object(doc, documents):
    doc["result"] = []


MUTATIONS = [_extra_top_level_key, _schema_version_1, _schema_version_string, _wrong_kind, _missing_result,
             _ok_not_boolean, _reasons_not_strings, _ok_with_reasons, _not_ok_without_reasons,
             _loop_missing_field, _loop_extra_field, _loop_env_not_in_enum, _loop_mass_null,
             _result_missing_key, _result_extra_key, _result_not_object]


@pytest.mark.parametrize("mutate", MUTATIONS, ids=lambda f: f.__name__.lstrip("_"))
@pytest.mark.parametrize("kind", KINDS)
def test_broken_document_fails(documents, kind, mutate):
    doc = _sample(documents, kind)
    assert errors(kind, doc) == [], "the unbroken document must validate"
    mutate(doc, documents)
    assert errors(kind, doc), f"{kind}: {mutate.__name__} was accepted"


@pytest.mark.parametrize("kind", ["sensitivity", "sweep"])
def test_loop_object_where_kind_has_none_fails(documents, kind):
    doc = _sample(documents, kind)
    doc["loop"] = _a_loop(documents)
    assert errors(kind, doc)


@pytest.mark.parametrize("kind", ["check-bounds", "simulate", "simulate-batch"])
def test_null_loop_where_kind_needs_one_fails(documents, kind):
    doc = _sample(documents, kind)
    doc["loop"] = None
    assert errors(kind, doc)


def test_nested_design_is_checked(documents):
    # identify's `design` and adapt's `final_design` refer to design.schema.json
    doc = _sample(documents, "identify")
    assert doc["result"]["design"] is not None
    del doc["result"]["design"]["feasible"]
    assert errors("identify", doc)
    doc = _sample(documents, "adapt")
    assert doc["result"]["final_design"] is not None
    doc["result"]["final_design"]["poles"] = [[1.0]]
    assert errors("adapt", doc)


def test_nullable_result_values_accept_null(documents):
    # values the outputs show as null in some cases stay accepted as null
    doc = _sample(documents, "stability")
    for key in ("c_f", "gain_margin", "gain_margin_db", "stable", "critical_c_f", "parameter_locus"):
        doc["result"][key] = None
    assert errors("stability", doc) == []
    doc = _sample(documents, "simulate-batch")
    doc["result"]["worst_overshoot_percent"] = None
    assert errors("simulate-batch", doc) == []
    doc = _sample(documents, "simulate")
    doc["loop"]["current_limit_a"] = 1.5
    assert errors("simulate", doc) == []

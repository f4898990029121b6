import json
import math

import numpy as np
import pytest

from rfob_cli.io.document import KINDS, SCHEMA_VERSION, document, dumps, to_jsonable
from rfob_cli.synthesis.rules import design, make_inputs


def test_design_document_is_faithful():
    d = design(make_inputs("stiff"))
    doc = json.loads(dumps(document("design", ok=d.ok, loop=d.loop, result=d)))
    assert doc["kind"] == "design" and doc["schema_version"] == SCHEMA_VERSION == 2
    assert doc["ok"] is True and doc["reasons"] == []
    assert doc["loop"]["env"] == "stiff" and doc["loop"]["d_env_n_s_per_m"] == 0.0
    assert doc["loop"]["alpha_g_rad_s"] == d.loop.alpha_g_rad_s and doc["loop"]["c_f_per_kg"] == d.loop.c_f_per_kg
    assert "loop" not in doc["result"]  # the loop is written once, in the envelope
    assert doc["result"]["poles"] == [[z.real, z.imag] for z in d.poles]
    assert doc["result"]["inputs"]["d_env"] is None
    assert [c["id"] for c in doc["result"]["constraints"]] == ["5", "23", "alpha<=beta", "stability"]
    assert doc["result"]["constraints"][0]["margin"] == d.constraints[0].margin


def test_loop_block_has_every_field_and_the_derived_values():
    loop = design().loop
    block = document("design", ok=True, loop=loop)["loop"]
    assert block["nominal_mass_kg"] == loop.nominal_mass_kg
    assert block["identified_mass_kg"] == loop.identified_mass_kg
    assert block["current_limit_a"] is None  # inf: no limit


def test_unknown_kind_is_refused():
    with pytest.raises(ValueError, match="unknown document kind"):
        document("plot", ok=True)
    assert "design" in KINDS


def test_non_finite_becomes_null():
    assert to_jsonable(math.nan) is None and to_jsonable(complex(math.inf, 1)) == [None, 1.0]


def _strict(text):
    def refuse(name):
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


@pytest.mark.parametrize("array", [
    np.linspace(-1.0, 1.0, 5000),
    np.where(np.arange(9000) % 7 == 0, np.nan, np.where(np.arange(9000) % 11 == 0, -np.inf, 1.5)),
    np.arange(70_000, dtype=np.int8),  # more than one chunk
    np.arange(5000) % 3 == 0,
    (np.arange(15_000) + 1j * np.arange(15_000)).reshape(5000, 3) * np.where(np.arange(5000) % 5, 1, np.nan)[:, None],
    np.zeros((5000, 0)),
    np.zeros((0, 3), complex),
], ids=["float", "non-finite", "int8-chunks", "bool", "complex-2d", "empty-rows", "empty"])
def test_write_document_streams_arrays_as_dumps_would(array):
    import io

    from rfob_cli.io.document import write_document

    result = {"values": array, "small": np.array([1.0, np.nan]), "name": "x"}
    out = io.StringIO()
    write_document(document("sweep", ok=True, result=result, defer_arrays=True), out)
    assert out.getvalue().endswith("}\n")
    assert _strict(out.getvalue()) == _strict(dumps(document("sweep", ok=True, result=result)))


def test_write_document_without_large_arrays_is_dumps():
    import io

    from rfob_cli.io.document import write_document

    doc = document("design", ok=True, result=design(make_inputs("stiff-damping")))
    out = io.StringIO()
    write_document(doc, out)
    assert out.getvalue() == dumps(doc) + "\n"

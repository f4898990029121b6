import json
import math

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

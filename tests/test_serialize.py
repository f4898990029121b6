import json
import math

from rfob_cli.synthesis.rules import design, make_inputs
from rfob_cli.io.document import dumps, result_document, to_jsonable


def test_design_document_is_faithful():
    d = design(make_inputs("stiff"))
    doc = json.loads(dumps(result_document("design", d)))
    assert doc["kind"] == "design" and doc["env"] == "stiff"
    assert doc["alpha_g"] == d.alpha_g and doc["c_f"] == d.c_f
    assert doc["poles"] == [[z.real, z.imag] for z in d.poles]
    assert doc["inputs"]["d_env"] is None
    assert [c["id"] for c in doc["constraints"]] == ["5", "23", "alpha<=beta", "stability"]
    assert doc["constraints"][0]["margin"] == d.constraints[0].margin


def test_non_finite_becomes_null():
    assert to_jsonable(math.nan) is None and to_jsonable(complex(math.inf, 1)) == [None, 1.0]

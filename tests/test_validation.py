import math

import pytest

from rfob_cli.errors import InvalidInputError, RfobError
from rfob_cli.loop.validation import ParameterError, in_range, interval_text, positive


def test_positive_accepts_numbers_and_numeric_strings():
    assert positive("mass", 2) == 2.0
    assert positive("mass", "0.5") == 0.5


@pytest.mark.parametrize("bad, pattern", [
    (0, r"must be a finite number > 0 kg, got 0"),
    (-1e-9, r"> 0 kg, got -1e-09"),
    (math.nan, r"must be a finite number, got nan"),
    (math.inf, r"must be a finite number, got inf"),
    ("x", r"expected a number, got 'x'"),
    (True, r"expected a number, got True"),
    (None, r"expected a number, got None"),
])
def test_positive_rejects(bad, pattern):
    with pytest.raises(ParameterError, match=pattern) as info:
        positive("mass", bad, "kg")
    assert info.value.parameter == "mass"


def test_hierarchy():
    assert issubclass(ParameterError, InvalidInputError)
    assert issubclass(InvalidInputError, ValueError) and issubclass(InvalidInputError, RfobError)


def test_in_range_message_states_interval():
    with pytest.raises(ParameterError, match=r"xi: must be in \(0, 1\], got 1.5"):
        in_range("xi", 1.5, 0.0, 1.0)
    assert interval_text(0, math.inf, True, False) == "[0, inf)"


@pytest.mark.parametrize("value, kwargs, match", [
    (True, {}, r"x: True is invalid: allowed a number"),
    ("abc", {}, r"x: 'abc' is invalid: allowed a real number"),
    (float("nan"), {"allow_inf": True}, r"allowed a number \(not NaN\)"),
    (float("inf"), {}, r"allowed a finite number"),
    (0.0, {"lo": 0.0, "lo_open": True}, r"allowed > 0"),
    (2.0, {"hi": 1.0}, r"allowed <= 1"),
    (1.0, {"hi": 1.0, "hi_open": True}, r"allowed < 1"),
])
def test_number_names_the_field_and_the_allowed_range(value, kwargs, match):
    from rfob_cli.loop.validation import number

    with pytest.raises(ParameterError, match=match):
        number("x", value, **kwargs)


def test_number_accepts_its_range():
    from rfob_cli.loop.validation import number

    assert number("x", 1, lo=0.0, lo_open=True, hi=1.0) == 1.0
    assert number("x", float("inf"), allow_inf=True) == float("inf")


def test_simulation_fields_reject_booleans():
    # the simulator's own validator took True for 1.0 before it shared number()
    from rfob_cli import Reference, design, simulate

    with pytest.raises(ParameterError, match=r"reference\.amplitude_n: True is invalid: allowed a number"):
        simulate(design().loop, reference=Reference(amplitude_n=True))

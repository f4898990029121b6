import math

from rfob_cli.loop import constraints as cons


def test_inclusive_bound_met_with_equality_passes():
    assert cons.dob_bandwidth(500.0, 1000.0).ok
    assert cons.dob_bandwidth(500.0 * (1 + 1e-12), 1000.0).ok  # rounding absorbed
    assert not cons.dob_bandwidth(500.0 * (1 + 1e-6), 1000.0).ok


def test_strict_lower_bound():
    assert not cons.damping_band(80.0, 0.025, 2.0, 1000.0).ok  # D/M < 2 xi w_n strictly
    assert cons.damping_band(80.0001, 0.025, 2.0, 1000.0).ok


def test_nan_never_admissible():
    assert not cons.stiff_band(math.nan, 1000.0).ok


def test_margin_relative_to_nearest_nonzero_bound():
    c = cons.stiff_damping_band(530.0, 0.025, 2.0, 1000.0)  # (80, 580]
    assert math.isclose(c.margin, (580 - 530) / 580)
    assert cons.stability(-3.0, True, "eq. (28)").margin is None
    assert cons.stiff_band(250.0, 1000.0).margin == 0.5


def test_stability_verdict_is_routh_not_value():
    c = cons.stability(-1.0, False, "x")
    assert not c.ok

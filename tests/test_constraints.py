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


def test_within_slack_is_the_band_width_plus_rounding_of_the_bounds():
    # (16)/(35) with D/M = 1e10 >> g_v/2 = 500: the slack of the upper bound
    # is 1e-9 x 500 (the band) + 8 ulp of 1e10 (1.8e-5), not 1e-9 of 1e10 (10)
    import numpy as np

    from rfob_cli.loop.constraints import evaluate, within

    lo, hi = 1e10, 1e10 + 500.0
    values = np.array([hi + 1e-5, hi + 1.0, lo, lo + 1e-3, np.nan])
    assert within(values, lo, hi).tolist() == [True, False, False, True, False]
    # evaluate() gives the same verdicts (the sweep and design share the rule)
    assert [evaluate("35", "", float(v), lower=lo, upper=hi).ok for v in values] == [True, False, False, True, False]

"""A design the drive can run (rfob_cli.analysis.drive): the damping floor raised where needed.

The references here are independent of the module: the sampled loop's stability is read from the
eigenvalues of its ``A`` matrix, and the raised design is compared with ``design()`` run at that floor.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

import rfob_cli as rfob

# g_v Ts = 0.60: the fast design at the default floor (0.4 with g_v) is unstable sampled at Ts = 0.1 ms
CASE = dict(env="stiff-damping", mass=0.1199, thrust=1.0, gv=6015.8, k_env=796.44, d_env=4.0972)
DRIVE = {"sample_time_s": 1e-4}


def spectral_radius(loop, damping: bool = False) -> float:
    z = np.linalg.eigvals(rfob.sampled_loop(loop, margins=False).a)
    if damping:  # with damping alone the position is a mode of its own at z = 1 (to rounding), outside
        j = int(np.argmin(np.abs(z - 1.0)))  # the force loop: not the loop's stability
        z = np.delete(z, j) if abs(z[j] - 1.0) < 1e-9 else z
    return float(np.max(np.abs(z)))


def test_a_floor_not_given_is_raised_to_the_first_the_drive_can_run():
    at_default = rfob.design(**CASE)
    assert at_default.inputs.objective.min_damping == 0.4
    assert spectral_radius(replace(at_default.loop, **DRIVE)) > 1.0        # the drive cannot run it
    d = rfob.design_to_run(DRIVE, **CASE)
    assert d.inputs.objective.min_damping == 0.5                          # the first step that helps
    assert spectral_radius(d.loop) < 1.0
    assert d.least_damping_with_velocity_filter >= 0.5 * (1.0 - 1e-6)
    own = rfob.design(**CASE, min_damping=0.5)                           # design()'s own at that floor
    assert_allclose([d.loop.alpha_g_rad_s, d.loop.c_f_per_kg], [own.loop.alpha_g_rad_s, own.loop.c_f_per_kg],
                    rtol=1e-12)
    assert d.loop.sample_time_s == 1e-4
    assert d.warnings[0].startswith(rfob.RAISED_FLOOR_WARNING + " from 0.4 to 0.5 (--min-damping not given)")
    assert d.warnings[1:] == own.warnings
    # the raise as a record of the design's choices (the JSON's), after design()'s own
    assert d.choices[:-1] == own.choices
    assert (d.choices[-1].parameter, d.choices[-1].value) == ("min_damping", 0.5)
    assert d.choices[-1].rule.startswith("raised from the default 0.4")


def test_no_floor_is_raised_when_asked_not_to():
    d = rfob.design_to_run(DRIVE, raise_floor=False, **CASE)
    assert d.loop == replace(rfob.design(**CASE).loop, **DRIVE) and spectral_radius(d.loop) > 1.0


def test_a_floor_the_user_gives_is_kept():
    d = rfob.design_to_run(DRIVE, **CASE, min_damping=0.4)
    assert d.inputs.objective.min_damping == 0.4 and spectral_radius(d.loop) > 1.0
    assert not any(w.startswith(rfob.RAISED_FLOOR_WARNING) for w in d.warnings)
    assert "min_damping" not in [c.parameter for c in d.choices]


def test_the_paper_s_rules_have_no_floor_to_raise():
    d = rfob.design_to_run({"sample_time_s": 1e-3}, **CASE, objective="paper")
    paper = rfob.design(**CASE, objective="paper")
    assert spectral_radius(d.loop) > 1.0                                  # unstable sampled at 1 ms
    assert d.loop == replace(paper.loop, sample_time_s=1e-3) and d.warnings == paper.warnings


def test_a_design_the_drive_can_run_is_design_s_own():
    # (the stiff environments: with damping alone the sampled loop keeps the position's pole at z = 1)
    for kw in ({}, dict(env="stiff", mass=0.35, thrust=12, gv=2000, k_env=3e4),
               dict(mass=0.35, thrust=12, gv=2000, k_env=800, d_env=15)):
        d, own = rfob.design_to_run(DRIVE, **kw), rfob.design(**kw)
        assert spectral_radius(d.loop) < 1.0
        assert d.loop == replace(own.loop, **DRIVE) and d.warnings == own.warnings


def test_where_no_floor_helps_the_design_is_returned_with_the_floors_tried(monkeypatch):
    from rfob_cli.analysis import drive

    tried = []

    def never(loop):
        tried.append(loop.c_f_per_kg)
        return False

    monkeypatch.setattr(drive, "runnable", never)   # the drive runs none of them
    d, own = rfob.design_to_run(DRIVE, **CASE), rfob.design(**CASE)
    assert len(tried) == 1 + len(rfob.RAISED_FLOORS)                  # the design, then each floor
    assert d.loop == replace(own.loop, **DRIVE) and d.warnings[:-1] == own.warnings
    assert d.warnings[-1] == "no damping floor of 0.5-0.9 (--min-damping) gives a design the drive can run either"


def test_no_floor_is_tried_where_it_cannot_help():
    # g_v Ts = 6 (the velocity filter above the Nyquist frequency): a shorter Ts is the remedy
    d = rfob.design_to_run({"sample_time_s": 1e-3}, **CASE)
    assert d.inputs.objective.min_damping == 0.4 and spectral_radius(d.loop) > 1.0
    assert d.warnings == rfob.design(**CASE).warnings


# ---------------------------------------------------------------- a sweep judged on the drive

SWEEP_FIXED = {k: v for k, v in CASE.items() if k not in ("env", "k_env")}


def test_a_sweep_is_judged_where_design_judges_each_point():
    # 12 points, all anchors (solved as design() solves): each point's verdict is that of design()'s
    # loop there, run sampled, by the eigenvalues of its A (some runnable, some not: the test can fail)
    values = rfob.env_range(10.0, 1e4, 12)
    r = rfob.sweep("stiff-damping", values, **SWEEP_FIXED)
    check = rfob.sweep_on_drive(rfob.sweep_summary(r), DRIVE)
    assert check.checked_index == check.judged_index == tuple(range(12)) and check.every_point_judged
    want = [i for i, k in enumerate(values)
            if spectral_radius(replace(rfob.design(**{**CASE, "k_env": float(k)}).loop, **DRIVE)) >= 1.0]
    assert 0 < len(want) < 12
    assert check.unstable_index == tuple(want) and not check.runnable
    assert_allclose(check.unstable_values, values[want], rtol=1e-15)
    assert (check.sample_time_s, check.delay_samples, check.velocity_discretization) == (1e-4, 0, "zoh")


def test_a_sweep_s_drive_settings_reach_every_judged_loop():
    # a delay of 2 samples at 0.2 ms: Table I's designs over K, runnable or not, judged as the loops
    # design() builds with those settings
    values = rfob.env_range(10.0, 1e6, 9)
    drive = {"sample_time_s": 2e-4, "delay_samples": 2, "velocity_discretization": "tustin"}
    check = rfob.sweep_on_drive(rfob.sweep_summary(rfob.sweep("stiff-damping", values, objective="paper")), drive)
    want = tuple(i for i, k in enumerate(values) if spectral_radius(
        replace(rfob.design(k_env=float(k), objective="paper").loop, **drive)) >= 1.0)
    assert check.unstable_index == want and len(check.checked_index) == 9
    assert (check.sample_time_s, check.delay_samples, check.velocity_discretization) == (2e-4, 2, "tustin")


def test_a_large_sweep_is_judged_at_evenly_spaced_points_its_streamed_summary_keeps_too():
    from rfob_cli.synthesis.sweep import JUDGED_POINTS

    values = rfob.env_range(10.0, 1e6, 5000)
    whole = rfob.sweep_summary(rfob.sweep("stiff", values, objective="paper"))
    streamed = rfob.stream_sweep("stiff", values, objective="paper")
    assert whole == streamed
    check = rfob.sweep_on_drive(streamed, DRIVE)
    rows = np.round(np.linspace(0, 4999, JUDGED_POINTS)).astype(int)
    assert check.checked_index == check.judged_index == tuple(rows.tolist()) and not check.every_point_judged
    assert check.points == 5000


def test_infeasible_points_of_a_sweep_are_not_judged():
    # xi = 0.9 given: beyond a stiffness no design meets (35)
    values = rfob.env_range(10.0, 1e6, 40)
    r = rfob.sweep("stiff-damping", values, xi=0.9, objective="paper")
    assert 0 < np.count_nonzero(r.feasible) < 40
    check = rfob.sweep_on_drive(rfob.sweep_summary(r), DRIVE)
    assert check.checked_index == tuple(np.flatnonzero(r.feasible).tolist())
    assert check.judged_index == tuple(range(40)) and check.every_point_judged


@pytest.mark.parametrize("env, variable, lohi, alpha, fixed", [
    ("damping", "d_env", (1e-3, 1e3), 2.0, dict(objective="paper")),
    ("stiff", "k_env", (10.0, 1e6), 2.0, dict(objective="paper")),
    # the fast objective: 9 anchors, each solved as design() solves
    ("stiff-damping", "k_env", (10.0, 1e4), 0.5, SWEEP_FIXED),
])
def test_a_sweep_is_judged_as_design_judges_each_point_in_every_environment(env, variable, lohi, alpha, fixed):
    # alpha != 1 (g_DOB = alpha g / alpha) and the NaN of the term a model has not; each point's design
    # is design()'s there; at 0.5 ms (0.1 ms for the fast motor) some are unstable sampled, some not
    drive = {"sample_time_s": 5e-4 if env != "stiff-damping" else 1e-4}
    values = rfob.env_range(*lohi, 9)
    r = rfob.sweep(env, values, variable=variable, alpha=alpha, **fixed)
    check = rfob.sweep_on_drive(rfob.sweep_summary(r), drive)
    want = tuple(i for i, x in enumerate(values) if spectral_radius(replace(rfob.design(
        env=env, alpha=alpha, **fixed, **{variable: float(x)}).loop, **drive), damping=env == "damping") >= 1.0)
    assert check.checked_index == tuple(range(9)) and 0 < len(want) < 9, want
    assert check.unstable_index == want
    # and each loop's largest pole modulus (alpha, g_DOB and the environment all move it)
    radii = [spectral_radius(replace(rfob.design(env=env, alpha=alpha, **fixed, **{variable: float(x)}).loop, **drive),
                             damping=env == "damping") for x in values]
    # (the fast sweep's anchors keep the better of design()'s search and the continuation: a design
    # within 3e-5 of design()'s there, measured)
    assert_allclose(check.spectral_radius, radii, rtol=1e-9 if fixed.get("objective") == "paper" else 1e-3)


def test_the_drive_settings_are_checked_before_any_loop_is_judged():
    import pytest as _pytest

    from rfob_cli.errors import ParameterError

    assert rfob.drive_settings({"delay_samples": 2.0, "dob_discretization": "tustin"}) == \
        {"delay_samples": 2, "dob_discretization": "tustin"}
    for bad, match in [({"sample_time_s": 1e-9}, "sample_time_s: 1e-09 is invalid: allowed >= 1e-07"),
                       ({"delay_samples": 9}, "delay_samples: 9 is invalid: allowed an integer from 0 to 8"),
                       ({"delay_samples": -1}, "delay_samples: -1 is invalid"),
                       ({"rfob_discretization": "euler"}, "rfob_discretization: 'euler' is invalid"),
                       ({"c_f_per_kg": 1.0}, "c_f_per_kg: 1.0 is invalid: allowed sample_time_s")]:
        with _pytest.raises(ParameterError, match=match):
            rfob.drive_settings(bad)

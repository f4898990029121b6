"""A design the drive can run (rfob_cli.analysis.drive): the damping floor raised where needed.

The references here are independent of the module: the sampled loop's stability is read from the
eigenvalues of its ``A`` matrix, and the raised design is compared with ``design()`` run at that floor.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.testing import assert_allclose

import rfob_cli as rfob

# g_v Ts = 0.60: the fast design at the default floor (0.4 with g_v) is unstable sampled at Ts = 0.1 ms
CASE = dict(env="stiff-damping", mass=0.1199, thrust=1.0, gv=6015.8, k_env=796.44, d_env=4.0972)
DRIVE = {"sample_time_s": 1e-4}


def spectral_radius(loop) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(rfob.sampled_loop(loop, margins=False).a))))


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


def test_no_floor_is_raised_when_asked_not_to():
    d = rfob.design_to_run(DRIVE, raise_floor=False, **CASE)
    assert d.loop == replace(rfob.design(**CASE).loop, **DRIVE) and spectral_radius(d.loop) > 1.0


def test_a_floor_the_user_gives_is_kept():
    d = rfob.design_to_run(DRIVE, **CASE, min_damping=0.4)
    assert d.inputs.objective.min_damping == 0.4 and spectral_radius(d.loop) > 1.0
    assert not any(w.startswith(rfob.RAISED_FLOOR_WARNING) for w in d.warnings)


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

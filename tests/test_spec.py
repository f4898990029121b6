"""rfob_cli.simulation.spec: a specification judged on the true force, apart from "follows the model"."""

import math

import pytest

from rfob_cli import ClosedLoopModel, ParameterError, SimulationSettings, Spec, check_spec, design, simulate, validate
from rfob_cli.numerics.stepinfo import step_info


@pytest.fixture(scope="module")
def run():
    d = design()
    r = simulate(d.loop, settings=SimulationSettings(duration_s=0.4))
    return r, validate(r, ClosedLoopModel.from_loop(d.loop))


def test_spec_uses_the_true_force_metrics(run):
    r, rep = run
    # independent: the step metrics of the recorded true force from contact
    info = step_info(r.time_s, r.force_load_n, initial_value=0.0, final_value=1.0, reference=1.0)
    s = check_spec(rep, Spec(max_overshoot_percent=50.0, max_settling_time_s=1.0))
    assert s.met and s.reasons == ()
    assert math.isclose(s.overshoot_percent, info.overshoot_percent, rel_tol=1e-9, abs_tol=1e-9)
    assert math.isclose(s.settling_time_s, info.settling_time_s, rel_tol=1e-9)


def test_each_limit_can_fail_alone(run):
    _, rep = run
    t = rep.true_info.settling_time_s
    s = check_spec(rep, Spec(max_settling_time_s=0.5 * t))
    assert not s.met and len(s.reasons) == 1 and "settles in" in s.reasons[0]
    s = check_spec(rep, Spec(max_overshoot_percent=0.0))
    assert s.met == (rep.true_info.overshoot_percent <= 0.0)
    assert check_spec(rep, Spec()).met  # nothing asked, nothing failed


@pytest.mark.parametrize("spec, match", [
    (Spec(max_overshoot_percent=-1.0), "max_overshoot: -1.0 is invalid: allowed >= 0"),
    (Spec(max_settling_time_s=0.0), "max_settling: 0.0 is invalid: allowed > 0"),
    (Spec(max_settling_time_s=math.nan), "max_settling: nan is invalid"),
])
def test_bad_limits(run, spec, match):
    with pytest.raises(ParameterError, match=match):
        check_spec(run[1], spec)

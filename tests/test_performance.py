"""Predicted step performance (rfob_cli.analysis.performance) against independent references.

References: python-control's ``step_info`` and ``bandwidth`` on transfer functions written from
the paper's eq. (28) (numerator ``C_f alpha g (D s + K)``, NOTES misprint 1) and on the block
diagram's state space; the sampled loop's step against the simulation kernel.
"""

import math

import control as ct
import numpy as np
import pytest
from numpy.testing import assert_allclose

import rfob_cli as rfob
from rfob_cli.analysis.performance import _SAMPLES, predict_performance
from rfob_cli.loop.blockdiagram import force_loop
from rfob_cli.loop.model import Loop

LOOPS = {
    "table1_paper": rfob.design(objective="paper").loop,
    "table1_fast": rfob.design().loop,
    "foam_fast": rfob.design(env="stiff-damping", mass=0.35, thrust=12, gv=2000, k_env=800, d_env=15).loop,
    "stiff_paper": rfob.design(env="stiff", mass=0.35, thrust=12, gv=2000, k_env=3e4, objective="paper").loop,
}
# the colleague's design of issue 9: alpha g = 900, C_f = 0.8, beta = 0.9 alpha, K = 3e4 (0.35 kg, 12 N/A)
COLLEAGUE = Loop.from_gains(mass_kg=0.35, thrust_n_per_a=12.0, g_v_rad_s=2000.0, d_env_n_s_per_m=0.0,
                            k_env_n_per_m=3e4, g_dob_rad_s=900.0, c_f_per_kg=0.8, beta=0.9)


def _eq28_tf(loop):
    m, ag, cf = loop.mass_kg, loop.alpha_g_rad_s, loop.c_f_per_kg
    d, k = loop.d_env_n_s_per_m, loop.k_env_n_per_m
    den = [m, m * ag + d, cf * m * ag * d + k, cf * m * ag * k]
    num = [cf * m * ag * d, cf * m * ag * k]
    if k == 0.0:  # eq. (12): the origin root cancels the zero of D s
        den, num = den[:-1], num[:1]
    return ct.tf(num, den)


def _true_force_ss(loop, ideal_velocity):
    ss = force_loop(loop, ideal_velocity=ideal_velocity)
    c = np.zeros((1, len(ss.states)))
    for name, gain in (("x", loop.k_env_n_per_m), ("v", loop.d_env_n_s_per_m)):
        if name in ss.states:
            c[0, ss.states.index(name)] = gain
    return ct.ss(ss.A, ss.B, c, 0.0)


def _check_metrics(metrics, sys, rtol_time):
    # python-control's step on a fine grid of its own (its automatic grid is too coarse for 1 %)
    poles = ct.poles(sys)
    t = np.linspace(0.0, 15.0 / float(np.min(-poles.real)), 300_001)
    resp = ct.step_response(sys, T=t)
    info = ct.step_info(np.squeeze(resp.outputs), T=resp.time, SettlingTimeThreshold=0.02,
                        RiseTimeLimits=(0.1, 0.9))
    assert_allclose(metrics.rise_time_s, info["RiseTime"], rtol=rtol_time)
    # the settling time is the first sample inside the band after the last one outside, on the module's
    # grid of _SAMPLES steps over 15 time constants of the slowest pole: between the true crossing and one
    # step after it (python-control's own grid is 75x finer, its error one of its steps)
    step = 15.0 / float(np.min(-poles.real)) / _SAMPLES
    late = metrics.settling_time_s - info["SettlingTime"]
    assert -t[1] <= late <= step + t[1], (late, step)
    assert_allclose(metrics.overshoot_percent, info["Overshoot"], rtol=1e-3, atol=1e-3)
    assert_allclose(metrics.bandwidth_rad_s, ct.bandwidth(sys), rtol=1e-6)
    assert_allclose(metrics.dc_gain, ct.dcgain(sys), rtol=1e-9)


@pytest.mark.parametrize("name", sorted(LOOPS))
def test_eq28_and_loop_with_gv_match_python_control(name):
    """The continuous models against python-control (the two step grids differ: rise agrees to 0.1 %,
    settling to one step of the module's grid; bandwidth to 1e-6): eq. (28) (F_hat), the force with
    ideal velocity as (1 + s/g) times eq. (28) and as the block diagram's D x' + K x, and the force of
    the loop with g_v."""
    loop = LOOPS[name]
    perf = predict_performance(loop)
    assert perf.ideal.model == "eq. (28)" and perf.force.model == "F, ideal velocity"
    _check_metrics(perf.ideal, _eq28_tf(loop), rtol_time=1e-3)
    g = loop.g_rfob_rad_s
    _check_metrics(perf.force, ct.tf([1.0 / g, 1.0], [1.0]) * _eq28_tf(loop), rtol_time=1e-3)
    _check_metrics(perf.force, _true_force_ss(loop, ideal_velocity=True), rtol_time=1e-3)
    _check_metrics(perf.with_velocity_filter, _true_force_ss(loop, ideal_velocity=False), rtol_time=1e-3)


def test_beta_not_alpha_is_judged_on_the_ideal_velocity_loop_not_eq28():
    """eq. (28) assumes beta = alpha and g_RFOB = g_DOB (Sec. III).  For the colleague's design
    (beta = 0.9 alpha) the first model is the block diagram with ideal velocity (its F_hat), the
    second its true force, against python-control on that state space; eq. (28) would predict
    another response."""
    perf = predict_performance(COLLEAGUE)
    assert perf.ideal.model == "ideal velocity"
    ss = force_loop(COLLEAGUE, ideal_velocity=True)  # output F_hat, as eq. (28)
    _check_metrics(perf.ideal, ct.ss(ss.A, ss.B, ss.C, ss.D), rtol_time=1e-3)
    _check_metrics(perf.force, _true_force_ss(COLLEAGUE, ideal_velocity=True), rtol_time=1e-3)
    # ... whose poles are not eq. (28)'s: beta != alpha moves them
    poles = np.linalg.eigvals(force_loop(COLLEAGUE, ideal_velocity=True).A)
    eq28 = np.roots(_eq28_tf(COLLEAGUE).den[0][0])
    assert max(np.min(np.abs(poles - p)) / abs(p) for p in eq28) > 1e-3


def test_ideal_velocity_loop_contains_the_eq28_poles_when_beta_is_alpha():
    """The independent link between the two ideal models: with beta = alpha and g_RFOB = g_DOB the
    block diagram with ideal velocity has eq. (28)'s three poles among its own (the rest are the
    observers' hidden modes at s = -g)."""
    for loop in LOOPS.values():
        poles = np.linalg.eigvals(force_loop(loop, ideal_velocity=True).A)
        for p in np.roots(_eq28_tf(loop).den[0][0]):
            assert np.min(np.abs(poles - p)) <= 1e-6 * max(abs(p), 1.0), (p, poles)


def test_sampled_step_is_the_kernel_run():
    """The sampled model's step metrics are those of the simulation of the same loop (bilateral contact
    from rest, no friction): the step F_load of rfob simulate."""
    loop = LOOPS["foam_fast"]
    perf = predict_performance(loop)
    env = rfob.Environment(loop.k_env_n_per_m, loop.d_env_n_s_per_m, contact="bilateral")
    run = rfob.simulate(loop, loop.plant(), env, settings=rfob.SimulationSettings(duration_s=0.4))
    from rfob_cli.numerics.stepinfo import step_info

    info = step_info(run.time_s, run.force_load_n, initial_value=0.0, final_value=1.0)
    # the prediction integrates the plant exactly (ZOH), the kernel by 10 semi-implicit Euler sub-steps
    assert_allclose(perf.sampled.overshoot_percent, info.overshoot_percent, rtol=2e-3)
    assert_allclose(perf.sampled.settling_time_s, info.settling_time_s, rtol=0, atol=1.5 * loop.sample_time_s)
    assert math.isclose(perf.sampled.dc_gain, 1.0, rel_tol=1e-9)


# ---------------------------------------------------------------- the sampled loop against the designed force

# the design the objective chose when it judged eq. (28) itself (F_hat), Table I with D = 61.1 N s/m:
# eq. (28) 2.1 ms and 16 % overshoot, its force 253 % (170 % sampled)
EQ28_FASTEST_D61 = Loop.from_gains(mass_kg=0.025, thrust_n_per_a=0.5, g_v_rad_s=1000.0, d_env_n_s_per_m=61.1,
                                   k_env_n_per_m=6500.0, g_dob_rad_s=499.9867743518662,
                                   c_f_per_kg=255.2267353136641)

MISMATCH_CASES = {  # design() inputs (or a loop), and whether the sampled loop strays from the designed force
    "table1": ({}, False),
    "table1-damping": (dict(env="damping"), True),
    "foam": (dict(env="stiff-damping", mass=0.35, thrust=12, gv=2000, k_env=800, d_env=15), True),
    "table1-d61": (dict(d_env=61.1), False),
    "table1-d61-paper": (dict(d_env=61.1, objective="paper"), False),
    "table1-d61-eq28-fastest": (EQ28_FASTEST_D61, False),   # follows its force, itself 253 % overshoot
    "stiff-035": (dict(env="stiff", mass=0.35, thrust=12, gv=2000, k_env=3e4), False),
    "table1-d766": (dict(d_env=766.34), False),   # 0.2 ms sampled, 0.128 ms: within one sample
}


def _step_figures(sys, t):
    y = np.squeeze(ct.step_response(sys, T=t).outputs)
    info = ct.step_info(y, T=t, SettlingTimeThreshold=0.02)
    return info["Overshoot"], info["SettlingTime"]


@pytest.mark.parametrize("name", sorted(MISMATCH_CASES))
def test_sampled_loop_that_does_not_follow_the_designed_force_is_warned(name):
    """The verdict re-evaluated from its definition on python-control's steps: the designed force
    (1 + s/g) times eq. (28) as a transfer function, the sampled loop as a discrete state space (its
    matrices); a warning iff the sampled loop overshoots more than MAX_EXTRA_OVERSHOOT points beyond
    it or settles more than MAX_SETTLING_RATIO times slower (less one sample); the hint only for an objective other
    than paper."""
    from rfob_cli.analysis import performance as pf

    kw, expected = MISMATCH_CASES[name]
    loop = kw if isinstance(kw, Loop) else rfob.design(**kw).loop
    objective = None if isinstance(kw, Loop) else rfob.design(**kw).inputs.objective.name
    perf = predict_performance(loop)
    sys_f = ct.tf([1.0 / loop.g_rfob_rad_s, 1.0], [1.0]) * _eq28_tf(loop)
    t_end = 15.0 / float(np.min(-ct.poles(sys_f).real))
    os_i, ts_i = _step_figures(sys_f, np.linspace(0.0, t_end, 200_001))
    sl = rfob.sampled_loop(loop, margins=False)
    dt = sl.sample_time_s
    n = int(round(max(t_end, 10 * perf.sampled.settling_time_s) / dt))
    os_s, ts_s = _step_figures(ct.ss(sl.a, sl.b, sl.c, sl.d, dt), np.arange(n + 1) * dt)
    extra, slower = os_s - os_i, max(ts_s - dt, 0.0) / ts_i  # less one sample, the figure's resolution
    # away from the thresholds, so that the grids' errors cannot flip the verdict
    assert abs(extra - pf.MAX_EXTRA_OVERSHOOT) > 2.0 and abs(slower - pf.MAX_SETTLING_RATIO) > 0.1, (extra, slower)
    fires = extra > pf.MAX_EXTRA_OVERSHOOT or slower > pf.MAX_SETTLING_RATIO
    assert fires == expected, (extra, slower)
    found = [w for w in rfob.robustness_warnings(perf, objective=objective)
             if w.startswith("the sampled loop does not follow")]
    assert len(found) == int(fires), found
    if fires:
        assert f"its force overshoots {perf.sampled.overshoot_percent:.3g} %" in found[0]
        assert "the designed force (F, ideal velocity)" in found[0]
        assert ("--min-damping" in found[0]) == (objective not in (None, "paper"))
        plain = [w for w in rfob.robustness_warnings(perf) if w.startswith("the sampled loop does not follow")]
        assert plain and "--min-damping" not in plain[0]


@pytest.mark.parametrize("d_env, t_end, truth", [(766.34, 2e-3, (1.2e-4, 1.4e-4)), (2e3, 5e-4, (3e-5, 7e-5)),
                                                  (3e4, 2e-5, (2e-6, 5e-6))])
def test_a_settling_time_far_below_the_slow_poles_is_resolved(d_env, t_end, truth):
    """Regression: on Table I with large D the fast design cancels the slow poles with the zeros -K/D
    and -g, and the force settles by the fast pole (D = 3e4 N s/m: poles -0.2167 and -1.2e6 rad/s).
    One finer reading of the step (over 40 coarse settling times) left the figure a step of its grid:
    0.346 ms for 3.26 us (rise time 0.277 ms) at 3e4, 69.2 us for 49 us at 2e3, 0.1326 ms for 0.1277
    ms at 766.34.  Now read again until the settling time spans 50 samples or more (a step of the
    grid is 1-2 % of it); against python-control's step of (1 + s/g) eq. (28) on a grid of 20,000
    steps over ``t_end``, rtol 2e-2 (measured 0.3 %, 0.01 %, 0.8 %)."""
    loop = rfob.design(d_env=d_env).loop
    perf = predict_performance(loop)
    sys_f = ct.tf([1.0 / loop.g_rfob_rad_s, 1.0], [1.0]) * _eq28_tf(loop)
    t = np.linspace(0.0, t_end, 20001)
    y = np.squeeze(ct.step_response(sys_f, T=t).outputs)
    info = ct.step_info(y, T=t, SettlingTimeThreshold=0.02)
    assert truth[0] < info["SettlingTime"] < truth[1]
    for m in (perf.force, perf.with_velocity_filter):
        assert_allclose(m.settling_time_s, info["SettlingTime"], rtol=2e-2)
        assert_allclose(m.rise_time_s, info["RiseTime"], rtol=2e-2)


def test_eq28_is_the_estimate_and_the_true_force_has_the_zero_at_minus_g():
    """Why the objective judges the force: with ideal velocity the true force is (1 + s/g) times eq.
    (28)'s F_hat.  The design fastest by eq. (28) on Table I with D = 61.1 N s/m: 16 % overshoot for
    F_hat, 253 % for F (python-control against the block diagram's force), 170 % sampled; the
    design judged on the force: at most 3 % in each model and faster sampled."""
    loop = EQ28_FASTEST_D61
    true = _eq28_tf(loop) * ct.tf([1.0 / loop.g_dob_rad_s, 1.0], [1.0])
    info = ct.step_info(true, SettlingTimeThreshold=0.02)
    perf = predict_performance(loop)
    assert_allclose(perf.force.overshoot_percent, info["Overshoot"], rtol=0.01)
    assert perf.force.overshoot_percent > 200.0 and perf.sampled.overshoot_percent > 150.0
    assert perf.ideal.overshoot_percent < 20.0
    mine = predict_performance(rfob.design(d_env=61.1).loop)
    assert max(mine.force.overshoot_percent, mine.with_velocity_filter.overshoot_percent,
               mine.sampled.overshoot_percent) < 3.0
    assert mine.sampled.settling_time_s < 0.5 * perf.sampled.settling_time_s


def test_a_sampled_loop_that_does_not_settle_in_its_record_is_warned():
    from dataclasses import replace

    perf = predict_performance(rfob.design().loop)
    assert not [w for w in rfob.robustness_warnings(perf) if "does not follow" in w]
    stuck = replace(perf, sampled=replace(perf.sampled, settling_time_s=math.nan))
    found = [w for w in rfob.robustness_warnings(stuck) if "does not follow" in w]
    assert len(found) == 1 and "does not settle (2 %) within its record" in found[0]

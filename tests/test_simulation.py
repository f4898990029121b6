"""Sampled-data simulation against the paper's models (eqs. (1)-(10), (28))."""

import math
import subprocess
import sys
import warnings
from dataclasses import replace

import numpy as np
import pytest
from helpers import controller_loop
from numpy.testing import assert_allclose

from rfob_cli.simulation import kernel as simkernel
from rfob_cli.errors import DataError, InvalidInputError
from rfob_cli.simulation.montecarlo import MonteCarloSpec, monte_carlo
from rfob_cli.simulation.run import (true_alpha, ClosedLoopModel, Environment,
                                 Plant, Reference, Sensor, SimulationSettings,
                                 kernel_parameters, load_profile_csv,
                                 model_response, simulate, validate, SampledLoopModel)

# Reference design (docs/paper-notes.md, "Reference numbers", stiff and damping):
# M = 0.025 kg, K_F = 0.5, K = 6500 N/m, D = 2 N s/m, alpha = 1,
# alpha g = 342.90 rad/s, C_f = 2.2901 1/kg, poles -20.14, -201.38 +- 461.42j
M, KF, K, D = 0.025, 0.5, 6500.0, 2.0
AG, CF = 342.90, 2.2901
PLANT = Plant(M, KF)
ENV_BI = Environment(K, D, contact="bilateral")
TS_LOOP = 1e-4  # the loops' sample time (Loop default): tests that read st.sample_time_s
IDEAL = controller_loop(PLANT, alpha=1.0, g_rad_s=AG,
                               force_gain_per_kg=CF,
                               velocity_cutoff_rad_s=math.inf)
GV1000 = replace(IDEAL, g_v_rad_s=1000.0)

# alpha > beta case (paper Fig. 11c): M = 3.02 kg, alpha = 4 (M_mn = 12.08),
# g = 500, C_f = 0.625, g_v = 1000, hard environment K = 3e5, D = 1000.
HEAVY = Plant(3.02, 0.5)
HARD = Environment(3e5, 1000.0, contact="bilateral")


def heavy_ctrl(beta):
    return controller_loop(HEAVY, alpha=4.0, beta=beta, g_rad_s=500.0,
                                  force_gain_per_kg=0.625,
                                  velocity_cutoff_rad_s=1000.0)


def analytic_step_28(t, m=M, ag=AG, cf=CF, d=D, k=K):
    """Continuous step response of eq. (28) by partial fractions (with the
    M factor of docs/paper-notes.md, misprint 1): y = 1 + sum N(p)/(p D'(p)) e^(p t)."""
    num = np.array([cf * m * ag * d, cf * m * ag * k])
    den = np.array([m, m * ag + d, cf * m * ag * d + k, cf * m * ag * k])
    poles = np.roots(den)
    dden = np.polyder(den)
    y = np.full(t.shape, np.polyval(num, 0) / np.polyval(den, 0),
                dtype=complex)
    for p in poles:
        y += np.polyval(num, p) / (p * np.polyval(dden, p)) * np.exp(p * t)
    return y.real, poles


def linearised_step(plant, env, ctrl, st):
    """Discrete-time state matrix of one controller sample, by central
    finite differences of one kernel step (independent of any model)."""
    p = kernel_parameters(plant, env, ctrl, st)
    s0 = np.zeros(len(simkernel.STATE_NAMES))
    s0[6] = 1.0                    # force-control mode
    n = 6
    phi = np.zeros((n, n))
    for j in range(n):
        h = 1e-6
        sp, sm = s0.copy(), s0.copy()
        sp[j] += h
        sm[j] -= h
        a = simkernel.run_loop(p, sp, 1, np.zeros(1), record=())
        b = simkernel.run_loop(p, sm, 1, np.zeros(1), record=())
        phi[:, j] = (a.state[:n] - b.state[:n]) / (2 * h)
    return phi


def continuous_loop_eigs(plant, env, ctrl):
    """Eigenvalues of the continuous-time loop of Fig. 4 with the velocity
    filter g_v/(s+g_v) on v: states x, v, v_hat, q_DOB, q_RFOB."""
    m, kf = plant.mass_kg, plant.thrust_coefficient_n_per_a
    mmn, kfn = ctrl.nominal_mass_kg, ctrl.nominal_thrust_n_per_a
    mh, kfh = ctrl.identified_mass_kg, ctrl.identified_thrust_n_per_a
    gd, gr, gv = ctrl.g_dob_rad_s, ctrl.g_rfob_rad_s, \
        ctrl.g_v_rad_s
    cf = ctrl.c_f_per_kg
    k, d = env.stiffness_n_per_m, env.damping_n_s_per_m
    # I = (M_mn C_f (0 - (q_R - g_R M_hat v_hat)) + q_D - g_D M_mn v_hat)/K_Fn
    a_i = np.array([0, 0, (mmn * cf * gr * mh - gd * mmn) / kfn, 1 / kfn,
                    -mmn * cf / kfn])
    a = np.zeros((5, 5))
    a[0, 1] = 1
    a[1] = kf * a_i / m
    a[1, 0] -= k / m
    a[1, 1] -= d / m
    a[2, 1], a[2, 2] = gv, -gv
    a[3] = gd * kfn * a_i
    a[3, 2] += gd * gd * mmn
    a[3, 3] -= gd
    a[4] = gr * kfh * a_i
    a[4, 2] += gr * gr * mh
    a[4, 4] -= gr
    return np.linalg.eigvals(a)


# --------------------------------------------------------------------------
# the closed-loop model itself
# --------------------------------------------------------------------------

def test_model_poles_are_the_checked_numbers():
    model = ClosedLoopModel.from_loop(IDEAL, PLANT, ENV_BI)
    poles = np.sort_complex(model.poles())
    assert_allclose(poles, [-201.38 - 461.42j, -201.38 + 461.42j, -20.14],
                    atol=0.01)
    assert_allclose(np.polyval(model.numerator(), 0)
                    / np.polyval(model.denominator(), 0), 1.0, rtol=1e-15)


def test_model_response_equals_partial_fractions():
    ts = 1e-4
    n = 5000
    model = ClosedLoopModel(M, AG, CF, D, K)
    y = model_response(model, np.ones(n), ts)
    ya, _ = analytic_step_28(np.arange(n) * ts)
    # a held step is a true step: ZOH discretisation is exact
    assert_allclose(y, ya, rtol=0, atol=1e-12)


def test_model_response_is_linear_and_causal():
    ts = 1e-4
    model = ClosedLoopModel(M, AG, CF, D, K)
    u = Reference("square", period_s=0.02).sample(np.arange(4000) * ts)
    y = model_response(model, u, ts)
    y2 = model_response(model, 2.5 * u, ts)
    assert_allclose(y2, 2.5 * y, rtol=1e-12, atol=1e-14)
    assert y[0] == 0.0
    # superposition of shifted steps
    steps = np.flatnonzero(np.diff(np.concatenate([[0.0], u])))
    ya = np.zeros_like(y)
    for k0 in steps:
        sign = 1.0 if u[k0] > 0 else -1.0
        t = np.clip(np.arange(u.size) - k0, 0, None) * ts
        ya += sign * np.where(np.arange(u.size) >= k0,
                              analytic_step_28(t)[0], 0.0)
    assert_allclose(y, ya, rtol=0, atol=1e-10)


def test_model_import_does_not_pull_scipy():
    code = ("import sys, rfob_cli.simulation.run, rfob_cli.simulation.montecarlo, "
            "rfob_cli.numerics.stepinfo; print('scipy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True,
                         text=True, check=True)
    assert out.stdout.strip() == "False"


# --------------------------------------------------------------------------
# simulated loop vs eq. (28)
# --------------------------------------------------------------------------

def test_ideal_velocity_matches_eq28_step_response():
    """alpha = beta = 1, g_DOB = g_RFOB, ideal velocity, no friction,
    bilateral contact from t = 0: F_load_hat is the step response of (28)
    up to the sampling effect, which is O(Ts): measured max deviation
    0.061 Ts/s (6.1e-4 N at Ts = 10 us); tolerance 1e-3 N."""
    st = SimulationSettings(duration_s=0.3, substeps=10)
    r = simulate(replace(IDEAL, sample_time_s=1e-5), PLANT, ENV_BI, settings=st)
    assert not r.diverged
    ya, _ = analytic_step_28(r.time_s)
    assert_allclose(r.force_load_hat_n, ya, rtol=0, atol=1e-3)
    rep = validate(r)
    assert rep.validated, rep.reasons
    assert rep.max_deviation_estimate_n < 1e-3


def test_ideal_velocity_deviation_is_first_order_in_ts():
    errs = []
    for ts in (1e-4, 1e-5):
        st = SimulationSettings(duration_s=0.3)
        r = simulate(replace(IDEAL, sample_time_s=ts), PLANT, ENV_BI, settings=st)
        errs.append(np.max(np.abs(r.force_load_hat_n
                                  - analytic_step_28(r.time_s)[0])))
    assert 8.0 < errs[0] / errs[1] < 12.0


def test_hidden_modes_and_eq28_poles_in_discrete_loop():
    """With ideal velocity, the sampled loop's eigenvalues are exp(p Ts) for
    the three poles of (28) plus the hidden modes at s = -g (docs/paper-notes.md), up to
    the O(Ts) sampling effect."""
    st = SimulationSettings(sample_time_s=1e-5)
    phi = linearised_step(PLANT, ENV_BI, IDEAL, st)
    lam = np.linalg.eigvals(phi)
    lam = lam[np.abs(lam) > 1e-9]        # y_prev, v_hat unused: lam = 0
    s = np.log(lam.astype(complex)) / st.sample_time_s
    _, poles = analytic_step_28(np.zeros(1))
    for p in list(poles) + [-AG]:
        assert np.min(np.abs(s - p)) / abs(p) < 0.02, (p, s)


def test_finite_gv_discrete_poles_predict_simulated_decay():
    st = SimulationSettings(sample_time_s=TS_LOOP, duration_s=1.0)
    phi = linearised_step(PLANT, ENV_BI, GV1000, st)
    lam = np.linalg.eigvals(phi)
    rho = np.max(np.abs(lam))
    sigma = math.log(rho) / st.sample_time_s      # slowest decay rate
    # the loop with g_v = 1000 keeps a slow real pole near -20.14 of (28)
    assert -22.0 < sigma < -18.0
    r = simulate(GV1000, PLANT, ENV_BI, settings=st)
    e = np.abs(r.force_load_hat_n - 1.0)
    sel = (r.time_s > 0.3) & (r.time_s < 0.8)
    slope = np.polyfit(r.time_s[sel], np.log(e[sel]), 1)[0]
    assert_allclose(slope, sigma, rtol=1e-3)
    # and the true force converges at the same rate
    et = np.abs(r.force_load_n - 1.0)
    slope_t = np.polyfit(r.time_s[sel], np.log(et[sel]), 1)[0]
    assert_allclose(slope_t, sigma, rtol=1e-3)


def test_integrator_error_bound():
    """N = 10 semi-implicit Euler vs an N = 1000 reference (approach,
    unilateral contact, Coulomb friction): <= 1e-3 N in the true force,
    <= 3e-4 N in F_load_hat for a 1 N step, and first order in h."""
    plant = Plant(M, KF, viscous_friction_n_s_per_m=0.1,
                  coulomb_friction_n=0.05)
    ctrl = controller_loop(plant, alpha=1.0, g_rad_s=AG,
                                  force_gain_per_kg=CF)
    env = Environment(K, D)
    runs = {n: simulate(ctrl, plant, env, settings=SimulationSettings(
        duration_s=0.3, substeps=n, initial_gap_m=1e-3))
        for n in (1, 10, 1000)}
    ref = runs[1000]
    err = {}
    for n in (1, 10):
        r = runs[n]
        assert r.contact_index == ref.contact_index
        err[n] = (np.max(np.abs(r.force_load_n - ref.force_load_n)),
                  np.max(np.abs(r.force_load_hat_n - ref.force_load_hat_n)))
    assert err[10][0] <= 1e-3 and err[10][1] <= 3e-4
    assert 5.0 < err[1][0] / err[10][0] < 20.0


# --------------------------------------------------------------------------
# steady state, stability, divergence
# --------------------------------------------------------------------------

def test_zero_steady_state_error_with_approach_and_friction():
    plant = Plant(M, KF, viscous_friction_n_s_per_m=0.1,
                  coulomb_friction_n=0.05)
    ctrl = controller_loop(plant, alpha=1.0, g_rad_s=AG,
                                  force_gain_per_kg=CF,
                                  velocity_cutoff_rad_s=1000.0)
    st = SimulationSettings(duration_s=1.5, initial_gap_m=1e-3)
    r = simulate(ctrl, plant, Environment(K, D), settings=st)
    assert not r.diverged
    assert r.contact_index > 0
    assert_allclose(r.force_load_hat_n[-1], 1.0, atol=1e-6)
    assert_allclose(r.force_load_n[-1], 1.0, atol=1e-6)
    rep = validate(r)
    assert rep.validated, rep.reasons
    assert abs(rep.steady_state_error_n) < 1e-6
    assert rep.estimate_info.settled


def test_alpha_equal_beta_stable_alpha_greater_beta_unstable():
    """Paper Sec. III / Fig. 11c: with alpha = 4, beta = alpha keeps the
    loop stable, beta = 2 < alpha destabilises it (right half plane zero of
    eq. (8)).  Confirmed by three routes: continuous-time eigenvalues of the
    loop, eigenvalues of the linearised sampled loop, and simulation."""
    st = SimulationSettings(sample_time_s=TS_LOOP, duration_s=1.0)
    ev_ok = continuous_loop_eigs(HEAVY, HARD, heavy_ctrl(4.0))
    ev_bad = continuous_loop_eigs(HEAVY, HARD, heavy_ctrl(2.0))
    assert np.max(ev_ok.real) < -100 and np.max(ev_bad.real) > 100
    rho_ok = np.max(np.abs(np.linalg.eigvals(
        linearised_step(HEAVY, HARD, heavy_ctrl(4.0), st))))
    rho_bad = np.max(np.abs(np.linalg.eigvals(
        linearised_step(HEAVY, HARD, heavy_ctrl(2.0), st))))
    assert rho_ok < 0.99 and rho_bad > 1.01
    assert_allclose(true_alpha(heavy_ctrl(2.0), HEAVY), 4.0, rtol=1e-12)
    assert_allclose(heavy_ctrl(2.0).beta, 2.0, rtol=1e-12)

    with warnings.catch_warnings():
        warnings.simplefilter("error")     # no overflow or other warnings
        ok = simulate(heavy_ctrl(4.0), HEAVY, HARD, settings=st)
        bad = simulate(heavy_ctrl(2.0), HEAVY, HARD, settings=st)
        rep_bad = validate(bad)
    assert not ok.diverged
    assert_allclose(ok.force_load_hat_n[-1], 1.0, atol=1e-3)
    assert bad.diverged
    div = bad.divergence
    assert 0 < div.time_s < 1.0
    assert div.signal in simkernel.REASONS.values()
    assert abs(div.value) > div.bound or div.nonfinite
    # growth rate estimated from the trace ~ the discrete-time prediction
    sigma = math.log(rho_bad) / st.sample_time_s
    assert_allclose(div.growth_rate_per_s, sigma, rtol=0.15)
    assert "diverged at t =" in div.message
    assert not rep_bad.validated
    assert any(r.startswith("unstable") for r in rep_bad.reasons)
    assert bad.time_s.size < st.n_samples
    assert np.all(np.isfinite(bad.force_load_hat_n))


def test_divergence_reports_nonfinite_without_warnings():
    """A loop that overflows within one sample is stopped on the first
    non-finite value, with no numpy warning."""
    plant = Plant(M, KF)
    ctrl = replace(IDEAL, c_f_per_kg=1e6)    # absurd gain
    st = SimulationSettings(duration_s=0.5, force_bound_n=math.inf,
                            position_bound_m=math.inf,
                            velocity_bound_m_s=math.inf,
                            current_bound_a=math.inf)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = simulate(ctrl, plant, ENV_BI, settings=st)
        rep = validate(r)
    assert r.diverged and r.divergence.nonfinite
    assert not rep.validated


# --------------------------------------------------------------------------
# approach, contact, impact, sensors, references
# --------------------------------------------------------------------------

def test_approach_contact_and_impact_force():
    ctrl = GV1000
    env = Environment(K, D)
    st = SimulationSettings(sample_time_s=TS_LOOP, duration_s=0.5, initial_gap_m=1e-3)
    r = simulate(ctrl, PLANT, env, settings=st)
    kc = r.contact_index
    assert kc > 0
    assert r.position_m[kc] >= 0.0 > r.position_m[kc - 1]
    assert np.all(r.force_ref_n[:kc] == 0) and np.all(r.force_ref_n[kc:] == 1)
    assert np.all(r.force_load_n >= 0)                 # unilateral wall
    assert np.all(r.force_load_n[:kc] == 0)
    # the peak over the whole contact phase (sub-step resolution: at least the sampled maximum), and when
    peak_k = kc + int(np.argmax(r.force_load_n[kc:]))
    assert r.impact_force_n >= np.max(r.force_load_n[kc:])
    assert r.impact_force_n <= np.max(r.force_load_n[kc:]) * 1.05
    assert abs(r.impact_time_s - peak_k * TS_LOOP) <= 2 * TS_LOOP
    # a window limits it, as before
    w = SimulationSettings(sample_time_s=TS_LOOP, duration_s=0.5, initial_gap_m=1e-3, impact_window_s=0.002)
    rw = simulate(ctrl, PLANT, env, settings=w)
    assert rw.impact_force_n <= r.impact_force_n and rw.impact_time_s < r.contact_time_s + 0.002 + TS_LOOP


def test_impact_peak_of_a_heavy_plant_comes_after_ten_milliseconds():
    # issue 9: with the Fig. 11(b) plant (M = 3.02 kg) the contact peak comes well after the old fixed
    # 10 ms window, which under-reported it; it is now the peak of the whole transient, with its time
    from rfob_cli import design

    loop = design(mass=3.02, thrust=0.5, gv=1000.0, k_env=2e4, d_env=5.0).loop
    st = SimulationSettings(duration_s=0.3, initial_gap_m=1e-3)
    r = simulate(loop, settings=st)
    kc = r.contact_index
    old = np.max(r.force_load_n[kc:kc + int(round(0.01 / loop.sample_time_s))])
    assert r.impact_time_s - r.contact_time_s > 0.01
    assert r.impact_force_n > old * 1.05  # more than 5 % above what the 10 ms window saw


def test_starts_in_contact_without_gap():
    r = simulate(GV1000, PLANT, ENV_BI,
                 settings=SimulationSettings(duration_s=0.05))
    assert r.contact_index == 0 and r.contact_time_s == 0.0


def test_current_saturation():
    ctrl = replace(GV1000, current_limit_a=0.5)
    r = simulate(ctrl, PLANT, Environment(K, D), settings=SimulationSettings(
        duration_s=0.3, initial_gap_m=1e-3))
    assert np.max(np.abs(r.current_a)) <= 0.5
    assert np.any(np.abs(r.current_a) == 0.5)


def test_noise_is_seeded_and_quantisation_applies():
    sensor = Sensor(encoder_resolution_m=1e-7, noise_std_m=1e-8, seed=7)
    st = SimulationSettings(duration_s=0.1)
    a = simulate(GV1000, PLANT, ENV_BI, settings=st, sensor=sensor)
    b = simulate(GV1000, PLANT, ENV_BI, settings=st, sensor=sensor)
    c = simulate(GV1000, PLANT, ENV_BI, settings=st,
                 sensor=replace(sensor, seed=8))
    assert_allclose(a.force_load_hat_n, b.force_load_hat_n, rtol=0, atol=0)
    assert np.max(np.abs(a.force_load_hat_n - c.force_load_hat_n)) > 0
    clean = simulate(GV1000, PLANT, ENV_BI, settings=st)
    assert np.max(np.abs(a.velocity_hat_m_s - clean.velocity_hat_m_s)) > 0


def test_noise_comes_before_the_quantiser():
    # y = Q(x + n), as an encoder or an ADC measures (kernel version 5): the position increments the
    # velocity filter sees, recovered from its recursion v_k = a v_{k-1} + b (y_k - y_{k-1})/Ts, are
    # whole encoder steps even with noise; measured as Q(x) + n (version 4) they are not.  The Python
    # kernel measures as the C one (test_simkernel.py::test_c_equals_python_reference)
    from rfob_cli.loop.discretization import controller_coefficients

    q = 1e-6
    sensor = Sensor(encoder_resolution_m=q, noise_std_m=0.3 * q, seed=5)
    r = simulate(GV1000, PLANT, ENV_BI, settings=SimulationSettings(duration_s=0.05), sensor=sensor)
    vel = controller_coefficients(replace(GV1000, sample_time_s=TS_LOOP)).velocity
    vh = r.velocity_hat_m_s
    steps = (vh[1:] - vel.pole * vh[:-1]) * TS_LOOP / vel.gain / q
    assert np.count_nonzero(np.round(steps)) > 10  # the position moves by many steps
    assert_allclose(steps, np.round(steps), rtol=0, atol=1e-6)


@pytest.mark.parametrize("ref", [
    Reference("ramp", amplitude_n=2.0, ramp_time_s=0.05),
    Reference("square", amplitude_n=1.0, period_s=0.2),
    Reference("step", amplitude_n=-0.5, delay_s=0.01),
    Reference("profile", profile_time_s=(0.0, 0.1, 0.2),
              profile_force_n=(0.0, 1.0, 1.0)),
])
def test_references_follow_model(ref):
    st = SimulationSettings(duration_s=0.6, sample_time_s=1e-4)
    r = simulate(IDEAL, PLANT, ENV_BI, reference=ref, settings=st)
    rep = validate(r)
    assert rep.validated, rep.reasons
    assert rep.rms_deviation_estimate_n < 0.01 * ref.scale()
    assert_allclose(r.force_ref_n, ref.sample(r.time_s), rtol=0, atol=0)


def test_validation_flags_deviation_beyond_tolerance():
    # the implemented force gain is twice the designed one: stable, but the
    # response is no longer the designed eq. (28)
    ctrl = replace(IDEAL, c_f_per_kg=2 * CF)
    r = simulate(ctrl, PLANT, ENV_BI,
                 settings=SimulationSettings(duration_s=0.5))
    rep = validate(r, ClosedLoopModel(M, AG, CF, D, K))
    assert not r.diverged
    assert not rep.validated
    assert any("deviates from model (28)" in s for s in rep.reasons)


# --------------------------------------------------------------------------
# Monte Carlo
# --------------------------------------------------------------------------

def test_monte_carlo_seeded_and_worker_independent():
    spec = MonteCarloSpec(n_runs=12, seed=5, mass_tolerance=0.2,
                          stiffness_range_n_per_m=(3000.0, 20000.0))
    st = SimulationSettings(sample_time_s=TS_LOOP, duration_s=0.3)
    a = monte_carlo(GV1000, spec, PLANT, Environment(K, D), settings=st,
                    workers=1)
    b = monte_carlo(GV1000, spec, PLANT, Environment(K, D), settings=st,
                    workers=2)
    assert_allclose(a.mass_kg, b.mass_kg, rtol=0, atol=0)
    assert_allclose(a.overshoot_percent, b.overshoot_percent, rtol=0, atol=0)
    assert np.all(a.validated == b.validated)
    assert np.all((a.stiffness_n_per_m >= 3000) & (a.stiffness_n_per_m
                                                   <= 20000))
    assert np.all(np.abs(a.mass_kg / M - 1) <= 0.2)
    assert a.n_runs == 12 and a.samples_simulated == 12 * st.n_samples
    w = a.worst_case
    assert w.overshoot_percent == np.nanmax(a.overshoot_percent)
    assert w.plant.mass_kg == a.mass_kg[w.index]


def test_monte_carlo_reports_unstable_cases():
    # identified mass too large (beta < alpha) only in part of the range
    spec = MonteCarloSpec(n_runs=8, seed=1, mass_tolerance=0.0,
                          stiffness_range_n_per_m=(1e4, 3e5))
    st = SimulationSettings(duration_s=0.5)
    res = monte_carlo(heavy_ctrl(2.0), spec, HEAVY, HARD, settings=st,
                      model=ClosedLoopModel.from_loop(heavy_ctrl(4.0), HEAVY, HARD))
    assert res.n_diverged >= 1
    assert res.worst_overshoot_percent == math.inf
    assert res.worst_case.diverged
    assert res.fraction_validated < 1


# --------------------------------------------------------------------------
# input validation
# --------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, match", [
    (dict(settings=SimulationSettings(duration_s=0.0)),
     r"settings\.duration_s: 0\.0 .*> 0"),
    (dict(settings=SimulationSettings(duration_s=1e-4, sample_time_s=1e-4)),
     r"settings\.sample_time_s: .*< settings\.duration_s"),
    (dict(loop=replace(GV1000, sample_time_s=2e-3)),
     r"loop\.g_dob_rad_s: 342\.9 .*g Ts <= 0\.5"),
    (dict(settings=SimulationSettings(sample_time_s=2e-3)),
     r"settings\.sample_time_s: 0\.002 differs from the loop's sample time loop\.sample_time_s = 0\.0001"),
    (dict(settings=SimulationSettings(substeps=0)),
     r"settings\.substeps: 0 .*integer in \[1, 100000\]"),
    (dict(plant=Plant(-1.0, 0.5)), r"plant\.mass_kg: -1\.0 .*> 0"),
    (dict(plant=Plant(float("nan"), 0.5)), r"plant\.mass_kg: nan"),
    (dict(environment=Environment(K, D, contact="glued")),
     r"environment\.contact: 'glued'"),
    (dict(environment=Environment(1e9, D)),
     r"environment\.stiffness_n_per_m: 1000000000\.0 .*sqrt\(K/M\) \* Ts/N <= 0\.2"),
    (dict(loop=replace(GV1000, g_v_rad_s=1e5)),
     r"loop\.g_v_rad_s: 100000\.0 .*= 5000 rad/s"),
    (dict(loop=replace(GV1000, c_f_per_kg=0.0)),
     r"loop\.c_f_per_kg: 0\.0 .*> 0"),
    (dict(reference=Reference(amplitude_n=0.0)),
     r"reference\.amplitude_n: 0\.0 .*nonzero"),
    (dict(reference=Reference("sine")), r"reference\.kind: 'sine'"),
    (dict(reference=Reference("profile", profile_time_s=(0.0, 0.0),
                              profile_force_n=(1.0, 1.0))),
     r"reference\.profile_time_s: .*strictly increasing"),
    (dict(sensor=Sensor(noise_std_m=-1.0)), r"sensor\.noise_std_m: -1\.0"),
])
def test_bad_inputs_raise(kwargs, match):
    args = dict(plant=PLANT, environment=Environment(K, D),
                loop=GV1000)
    args.update(kwargs)
    with pytest.raises(InvalidInputError, match=match):
        simulate(**args)


def test_bad_monte_carlo_spec_raises():
    with pytest.raises(InvalidInputError, match=r"monte_carlo\.n_runs: 0"):
        monte_carlo(GV1000, MonteCarloSpec(n_runs=0), PLANT, Environment(K, D))
    with pytest.raises(InvalidInputError,
                       match=r"monte_carlo\.stiffness_range_n_per_m"):
        monte_carlo(GV1000, MonteCarloSpec(stiffness_range_n_per_m=(0.0, 1e4)), PLANT, Environment(K, D))
    with pytest.raises(InvalidInputError, match=r"monte_carlo run \d+: "):
        monte_carlo(GV1000, MonteCarloSpec(n_runs=4,
                                   stiffness_range_n_per_m=(1e4, 1e10)), PLANT, Environment(K, D))


# --------------------------------------------------------------------------
# profile CSV
# --------------------------------------------------------------------------

def test_load_profile_csv_good(tmp_path):
    f = tmp_path / "p.csv"
    f.write_text("time_s,force_n\n# comment\n0,0\n0.1,1.5\n\n0.2,1.5\n")
    ref = load_profile_csv(f)
    assert ref.kind == "profile"
    assert ref.profile_time_s == (0.0, 0.1, 0.2)
    assert ref.profile_force_n == (0.0, 1.5, 1.5)
    r = simulate(IDEAL, PLANT, ENV_BI, reference=ref,
                 settings=SimulationSettings(duration_s=0.05))
    assert_allclose(r.force_ref_n[250], 1.5 * 0.025 / 0.1, rtol=1e-12)


@pytest.mark.parametrize("text, match", [
    ("t,f\n0,0\n0.1,abc\n", r"line 3, column 2 \(force_n\): 'abc'"),
    ("0,0\n0.1\n", r"line 2: expected 2 columns"),
    ("0,0\n0.1,1\n0.1,2\n", r"line 3, column 1 \(time_s\).*does not increase"),
    ("0,0\n0.1,nan\n", r"line 2, column 2 \(force_n\).*not finite"),
    ("time,force\n", r"no data rows"),
    ("0,0\n1,0\n", r"all forces are zero"),
    ("-1,0\n1,1\n", r"line 1, column 1 \(time_s\).*negative"),
])
def test_load_profile_csv_bad(tmp_path, text, match):
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(DataError, match=match):
        load_profile_csv(f)


def test_load_profile_csv_missing_file(tmp_path):
    with pytest.raises(DataError, match="cannot read profile"):
        load_profile_csv(tmp_path / "nope.csv")


def test_summaries_are_plain_scalars():
    import json
    r = simulate(GV1000, PLANT, Environment(K, D), settings=SimulationSettings(
        duration_s=0.3, initial_gap_m=1e-3))
    s = r.summary()
    assert s["alpha"] == pytest.approx(1.0) and s["beta"] == pytest.approx(1.0)
    assert s["contact_time_s"] > 0 and not s["diverged"]
    v = validate(r).summary()
    json.dumps({k: val for k, val in v.items() if k != "model_poles"})
    assert set(v["estimate"]) >= {"rise_time_s", "overshoot_percent", "settling_time_s"}
    bad = simulate(heavy_ctrl(2.0), HEAVY, HARD,
                   settings=SimulationSettings(duration_s=1.0)).summary()
    assert bad["diverged"] and bad["divergence"]["signal"]
    mc = monte_carlo(GV1000, MonteCarloSpec(n_runs=3), PLANT, Environment(K, D), settings=SimulationSettings(
                         duration_s=0.2)).summary()
    json.dumps(mc)
    assert mc["n_runs"] == 3


def test_damping_environment_model_drops_cancelled_origin_pole():
    # Sec. IV-A design (K = 0): eq. (12) is second order; the s = 0 root of the
    # cubic cancels with the zero of D s and must not fail the stability check.
    from rfob_cli.synthesis.rules import design, make_inputs

    d = design(make_inputs("damping"))
    plant = Plant(0.025, 0.5)
    env = Environment(stiffness_n_per_m=0.0, damping_n_s_per_m=2.0, contact="bilateral")
    ctrl = controller_loop(plant, alpha=1.0, g_rad_s=d.loop.g_dob_rad_s, force_gain_per_kg=d.loop.c_f_per_kg,
                                  velocity_cutoff_rad_s=math.inf)
    model = ClosedLoopModel(0.025, d.loop.alpha_g_rad_s, d.loop.c_f_per_kg, 2.0, 0.0)
    assert_allclose(np.sort_complex(model.poles()), np.sort_complex(np.array(d.poles)), rtol=1e-12)
    res = simulate(replace(ctrl, sample_time_s=1e-5), plant, env, Reference(), SimulationSettings(duration_s=0.1))
    rep = validate(res, model)
    assert rep.validated, rep.reasons


# --------------------------------------------------------------------------
# position reference, external force, F_d_hat (kernel version 3)
# --------------------------------------------------------------------------

def test_position_reference_excitation_then_approach():
    st = SimulationSettings(sample_time_s=TS_LOOP, duration_s=0.4, initial_gap_m=2e-3)
    n = st.n_samples
    t = np.arange(n) * st.sample_time_s
    xr = -2e-3 + 5e-4 * np.sin(2 * np.pi * 10 * t) * (t < 0.2) \
        + np.clip(t - 0.2, 0.0, None) * 0.02
    r = simulate(GV1000, PLANT, Environment(K, D), settings=st,
                 position_reference=xr)
    kc = r.contact_index
    assert kc * st.sample_time_s > 0.2            # not before the approach
    assert np.ptp(r.position_m[:2000]) > 2e-4     # the excitation moved it
    # default (no reference) is unchanged: approach to x_env + 1 mm
    d = simulate(GV1000, PLANT, Environment(K, D), settings=st)
    e = simulate(GV1000, PLANT, Environment(K, D), settings=st,
                 position_reference=np.full(n, 1e-3))
    assert np.array_equal(d.force_load_hat_n, e.force_load_hat_n)


def test_gravity_external_force_compensated_by_disturbance_estimate():
    """Vertical axis (+x down): F_ext = M g pushes into the environment; an
    RFOB with F_d_hat = -M g regulates the true force, without it the
    force is off by M g."""
    g = 9.80665
    plant = Plant(0.81, 0.5, external_force_n=0.81 * g)
    env = Environment(2000.0, 20.0)
    base = controller_loop(plant, alpha=1.0, g_rad_s=500.0,
                                  force_gain_per_kg=5.0)
    st = SimulationSettings(duration_s=1.0)
    ok = simulate(replace(base, disturbance_hat_n=-0.81 * g), plant, env,
                  settings=st)
    off = simulate(base, plant, env, settings=st)
    assert_allclose(ok.force_load_n[-1], 1.0, atol=1e-3)
    assert_allclose(off.force_load_n[-1], 1.0 + 0.81 * g, atol=1e-3)


@pytest.mark.parametrize("kwargs, match", [
    (dict(plant=Plant(M, KF, external_force_n=math.inf)),
     r"plant\.external_force_n: inf"),
    (dict(loop=replace(GV1000, disturbance_hat_n=math.nan)),
     r"loop\.disturbance_hat_n: nan"),
    (dict(position_reference=np.zeros(3)),
     r"position_reference: .*one value per sample"),
    (dict(position_reference=np.full(10000, math.nan)),
     r"position_reference: .*finite"),
])
def test_bad_v3_inputs_raise(kwargs, match):
    args = dict(plant=PLANT, environment=Environment(K, D),
                loop=GV1000)
    args.update(kwargs)
    with pytest.raises(InvalidInputError, match=match):
        simulate(**args)


def test_the_loop_is_the_one_source_of_the_sample_time():
    # the run takes Ts from the loop; settings may repeat it, not contradict it
    r = simulate(replace(GV1000, sample_time_s=5e-5), PLANT, Environment(K, D),
                 settings=SimulationSettings(duration_s=0.05))
    assert r.settings.sample_time_s == r.loop.sample_time_s == 5e-5
    assert r.time_s.size == 1000
    with pytest.raises(InvalidInputError, match=r"settings\.sample_time_s: 0\.0001 differs"):
        simulate(replace(GV1000, sample_time_s=5e-5), PLANT, Environment(K, D),
                 settings=SimulationSettings(duration_s=0.05, sample_time_s=1e-4))


@pytest.mark.parametrize("eta", [1.0, 0.999999, 0.3])
def test_model_response_is_exact_for_repeated_poles(eta):
    # xi = 1, eta = 1 puts a triple pole at -169 rad/s (0.35 kg, 12 N/A, g_v = 2000, K = 3e4); partial
    # fractions reported a model overshoot of 8.6e7 % there. Reference: scipy's ZOH discretisation and
    # dlsim of the same transfer function (independent of rfob's expm and block evaluation)
    import scipy.signal

    from rfob_cli import ClosedLoopModel, design
    from rfob_cli.numerics.stepinfo import step_info

    d = design(env="stiff", mass=0.35, thrust=12.0, gv=2000.0, k_env=3e4, eta=eta, objective="paper")
    model = ClosedLoopModel.from_loop(d.loop)
    ts, n = 1e-4, 2000
    y = model.response(np.ones(n), ts)
    num, den = model.numerator(), model.denominator()
    sysd = scipy.signal.cont2discrete((num, den), ts, method="zoh")
    _, yref = scipy.signal.dlsim((np.squeeze(sysd[0]), sysd[1], ts), np.ones(n))
    assert_allclose(y, yref[:, 0], rtol=0, atol=1e-9)
    info = step_info(np.arange(n) * ts, y, final_value=1.0)
    if eta == 1.0:
        assert info.overshoot_percent < 1e-6 and abs(info.settling_time_s - 0.045) < 0.005


def test_model_trace_starts_at_contact():
    # issue 9: in a gap run the eq. (28) model column started at t = 0 instead of at contact
    from rfob_cli import ClosedLoopModel, validate

    st = SimulationSettings(sample_time_s=TS_LOOP, duration_s=0.2, initial_gap_m=1e-3)
    r = simulate(GV1000, PLANT, Environment(K, D), settings=st)
    rep = validate(r, ClosedLoopModel.from_loop(GV1000))
    col = r.columns(rep.model_force_n)["force_model_n"]
    kc = r.contact_index
    assert kc > 100
    assert np.all(np.isnan(col[:kc]))
    assert_allclose(col[kc:], rep.model_force_n[: col.size - kc], rtol=0, atol=0)
    assert col[kc] == 0.0 and col[-1] > 0.5  # the model's step, from rest at contact


# --------------------------------------------------------------------------
# the sampled-loop model as the reference of the validation (issue 9)
# --------------------------------------------------------------------------

def _foam_fast():
    from rfob_cli import design

    return design(env="stiff-damping", mass=0.35, thrust=12.0, gv=2000.0, k_env=800.0, d_env=15.0).loop


def test_sampled_model_is_followed_where_eq28_is_not():
    """The foam case's default (fast) design: its loop with g_v overshoots eq. (28) by ~0.33 N of a 1 N
    step (issue 9: eq. (28) is the design model, not the loop the drive runs).  Judged against eq. (28)
    the run 'does not follow the model'; against the implemented loop's sampled model it follows it to
    rounding (a linear run on the design plant is what that model describes)."""
    loop = _foam_fast()
    st = SimulationSettings(duration_s=0.5)
    r = simulate(loop, settings=st)
    eq28 = validate(r, ClosedLoopModel.from_loop(loop))
    assert not eq28.validated
    assert any("deviates from model (28)" in s for s in eq28.reasons)
    assert eq28.max_deviation_estimate_n > 0.2
    sampled = validate(r, SampledLoopModel.from_loop(loop, substeps=st.substeps))
    assert sampled.validated, sampled.reasons
    assert sampled.max_deviation_estimate_n < 1e-9
    assert sampled.max_deviation_true_n < 1e-9  # the true force is predicted too
    # the model's step metrics are the run's
    assert_allclose(sampled.model_info.overshoot_percent, sampled.estimate_info.overshoot_percent, rtol=1e-9)


def test_sampled_model_flags_a_plant_that_is_not_the_design():
    """A true mass 3x the design's (the DOB's nominal mass is wrong): the run leaves the model."""
    loop = _foam_fast()
    st = SimulationSettings(duration_s=0.5)
    r = simulate(loop, Plant(3 * 0.35, 12.0), loop.environment(), settings=st)
    rep = validate(r, SampledLoopModel.from_loop(loop, substeps=st.substeps))
    assert not rep.validated
    assert any("deviates from the sampled-loop model" in s for s in rep.reasons)


def test_sampled_model_leaves_out_the_friction_models():
    """The RFOB's friction model cancels the true friction: the reference is the frictionless design
    (the linearised tanh of a Coulomb model, slope k_clmb/v_s at v = 0, would not describe a loop whose
    contact velocities are many v_s)."""
    ctrl = replace(GV1000, viscous_friction_hat_n_s_per_m=0.4)
    plant = Plant(M, KF, viscous_friction_n_s_per_m=0.4)
    st = SimulationSettings(duration_s=0.5)
    r = simulate(ctrl, plant, ENV_BI, settings=st)
    model = SampledLoopModel.from_loop(ctrl, substeps=st.substeps)
    assert model.sampled.loop.viscous_friction_hat_n_s_per_m == 0.0
    rep = validate(r, model)
    assert rep.validated, rep.reasons
    assert rep.rms_deviation_estimate_n < 1e-3


def test_sampled_model_poles_are_the_finite_s_equivalents():
    from rfob_cli.analysis.sampled import sampled_loop

    loop = replace(_foam_fast(), delay_samples=2)
    model = SampledLoopModel.from_loop(loop)
    s = sampled_loop(loop, substeps=10)
    poles = model.poles()
    assert np.all(np.isfinite(poles)) and np.all(poles.real < 0)
    # the delay line and the measurement states sit at z = 0 and are left out
    assert poles.size == sum(1 for z in s.poles_z if z != 0) < len(s.poles_z)
    assert_allclose(np.sort_complex(np.exp(poles * loop.sample_time_s)),
                    np.sort_complex(np.array([z for z in s.poles_z if z != 0])), rtol=1e-12)


def test_sampled_model_refuses_another_sample_time():
    model = SampledLoopModel.from_loop(_foam_fast())
    with pytest.raises(ValueError, match=r"runs at Ts = 0.0001 s, not 0.0002 s"):
        model.response(np.ones(3), 2e-4)


def test_monte_carlo_against_the_sampled_model_equals_single_runs():
    """The batch path (one reference response, the true response cached) gives each run the deviations
    a single validate() gives it."""
    loop = _foam_fast()
    st = SimulationSettings(duration_s=0.3)
    model = SampledLoopModel.from_loop(loop, substeps=st.substeps)
    spec = MonteCarloSpec(n_runs=4, seed=5, mass_tolerance=0.3)
    batch = monte_carlo(loop, spec, settings=st, model=model)
    assert batch.n_runs == 4 and len(set(batch.mass_kg)) == 4
    for i in range(batch.n_runs):
        plant = replace(loop.plant(), mass_kg=float(batch.mass_kg[i]))
        rep = validate(simulate(loop, plant, loop.environment(), settings=st), model)
        assert bool(batch.validated[i]) == rep.validated
        assert_allclose(batch.rms_deviation_n[i], rep.rms_deviation_estimate_n, rtol=1e-12)


def _check_runs_one_by_one(c):
    # the reference: every drawn system validated as its own run (the check before the bulk screen)
    from rfob_cli.simulation.run import _validate

    plants, envs = c.systems(0, c.spec.n_runs)
    for j, (p, e) in enumerate(zip(plants, envs)):
        try:
            _validate(p, e, c.loop, c.reference, c.sensor, c.settings, c.ideal_velocity)
        except InvalidInputError as exc:
            return f"monte_carlo run {j}: {exc}"
    return None


@pytest.mark.parametrize("spec", [
    MonteCarloSpec(n_runs=3000, seed=3, mass_tolerance=0.5),
    MonteCarloSpec(n_runs=3000, seed=4, mass_tolerance=0.95, stiffness_range_n_per_m=(1e3, 3e7)),
    MonteCarloSpec(n_runs=3000, seed=5, mass_tolerance=0.9, damping_range_n_s_per_m=(0.0, 3e3)),
    MonteCarloSpec(n_runs=3000, seed=6, mass_tolerance=0.99, coulomb_range_n=(0.0, 40.0)),
    MonteCarloSpec(n_runs=3000, seed=7, stiffness_range_n_per_m=(1e2, 3.7e5), thrust_tolerance=0.5),
], ids=["pass", "stiffness", "damping", "coulomb", "stiffness-late"])
def test_bulk_screen_of_the_draws_refuses_exactly_what_each_run_s_validation_refuses(spec, monkeypatch):
    # check_runs screens the draws in bulk and validates only suspects: the same first refused run and
    # message as validating every run, and no refusal where each run passes
    from rfob_cli.simulation import montecarlo
    from rfob_cli.simulation.montecarlo import Campaign, check_runs
    from rfob_cli.simulation.run import ValidationTolerance, _defaults

    monkeypatch.setattr(montecarlo, "_CHECK_CHUNK", 1000)  # chunk boundaries inside the 3000 runs
    plant = replace(PLANT, coulomb_friction_n=1e-3, viscous_friction_n_s_per_m=1.0)
    plant, env, ref, settings, sensor = _defaults(GV1000, plant, Environment(K, D), None,
                                                  SimulationSettings(duration_s=0.1, substeps=2), None)
    c = Campaign(GV1000, spec, plant, env, ref, settings, sensor, False,
                 ClosedLoopModel.from_loop(GV1000, plant, env), ValidationTolerance())
    want = _check_runs_one_by_one(c)
    if want is None:
        check_runs(c)
    else:
        with pytest.raises(InvalidInputError) as got:
            check_runs(c)
        assert str(got.value) == want
    assert (want is None) == (spec.seed == 3)  # each case exercises what its id says
    if spec.seed == 7:
        assert int(want.split()[2].rstrip(":")) > 1000  # refused in a later chunk


# --------------------------------------------------------------------------
# streamed runs (rfob_cli.simulation.stream): the in-memory numbers and CSV in bounded memory
# --------------------------------------------------------------------------

from rfob_cli.io.csvfiles import write_csv_atomic  # noqa: E402
from rfob_cli.io.document import dumps, simulation_document, to_jsonable  # noqa: E402
from rfob_cli.simulation.stream import PairwiseSum, simulate_streamed  # noqa: E402

needs_kernel = pytest.mark.skipif(not simkernel.kernel_available(), reason="a streamed run needs the C kernel")


def _in_memory_and_streamed(tmp_path, chunk, loop, plant=None, env=None, ref=None, settings=None, sensor=None,
                            model=None):
    """(result, report, CSV bytes) of simulate + validate, and (streamed run, CSV bytes)."""
    result = simulate(loop, plant, env, ref, settings, sensor)
    report = validate(result, model)
    write_csv_atomic(tmp_path / "memory.csv", result.columns(report.model_force_n))
    run = simulate_streamed(loop, plant, env, ref, settings, sensor, model=model, csv_path=tmp_path / "streamed.csv",
                            chunk_samples=chunk)
    return result, report, (tmp_path / "memory.csv").read_bytes(), run, (tmp_path / "streamed.csv").read_bytes()


def _assert_same(result, report, run):
    """Every printed number of the streamed run equals the in-memory run's, bit for bit."""
    a, b = result.summary(), run.result.summary()
    a.pop("wall_time_s"), b.pop("wall_time_s")
    assert a == b or dumps(to_jsonable(a)) == dumps(to_jsonable(b))  # nan != nan: the JSON text then
    ma, mb = report.summary(), run.report.summary()
    assert dumps(to_jsonable(ma)) == dumps(to_jsonable(mb))
    for key in ("rms_deviation_estimate_n", "max_deviation_estimate_n", "rms_deviation_true_n",
                "max_deviation_true_n", "steady_state_error_n"):
        assert_allclose(mb[key], ma[key], rtol=0, atol=0, equal_nan=True, err_msg=key)
    for which in ("estimate_info", "true_info", "model_info"):
        ia, ib = getattr(report, which), getattr(run.report, which)
        assert (ia is None) == (ib is None)
        if ia is not None:
            assert_allclose([float(v) for v in ib.__dict__.values()], [float(v) for v in ia.__dict__.values()],
                            rtol=0, atol=0, equal_nan=True, err_msg=which)
    assert (report.validated, report.reasons) == (run.report.validated, run.report.reasons)
    da, db = simulation_document(result, report), simulation_document(run.result, run.report)
    da["result"]["run"].pop("wall_time_s"), db["result"]["run"].pop("wall_time_s")
    assert dumps(da) == dumps(db)


GAP = SimulationSettings(duration_s=0.3, initial_gap_m=1e-3)


def _gap_loop():
    from rfob_cli import design

    return design().loop  # the default design (g_v = 1000 rad/s): contact at 57 ms, impact 6 ms later


def _gap_events():
    """Contact sample, impact sample and settling sample of the true force of the gap run."""
    r = simulate(_gap_loop(), settings=GAP)
    rep = validate(r)
    kc = r.contact_index
    settle = kc + int(round(rep.true_info.settling_time_s / TS_LOOP))
    return kc, int(round(r.impact_time_s / TS_LOOP)), settle


@needs_kernel
@pytest.mark.parametrize("case", ["contact", "contact+1", "impact", "settling", "settling-1", "one", "whole"])
def test_streamed_gap_run_equals_in_memory(tmp_path, case):
    """An approach and impact, a chunk boundary on the contact sample, the impact sample and the
    settling instant of the true force (and chunks of 1 sample, and one chunk): the same CSV bytes
    and the same numbers, eq. (28) and the sampled-loop model."""
    kc, kimp, ksettle = _gap_events()
    assert 0 < kc < kimp < ksettle < 3000
    chunk = {"contact": kc, "contact+1": kc + 1, "impact": kimp, "settling": ksettle, "settling-1": ksettle - 1,
             "one": 1, "whole": 10 ** 6}[case]
    loop = _gap_loop()
    for model in (None, SampledLoopModel.from_loop(loop, substeps=GAP.substeps)):
        if case == "one" and model is not None:
            continue  # 3000 kernel calls once is enough
        result, report, mem, run, streamed = _in_memory_and_streamed(tmp_path, chunk, loop, settings=GAP,
                                                                     model=model)
        assert result.contact_index == kc and run.result.contact_index == kc
        assert streamed == mem
        _assert_same(result, report, run)
        assert run.report.time_s.size == 0 and run.report.model_force_n.size == 0  # no trace kept


@needs_kernel
@pytest.mark.parametrize("chunk", [97, 1024])
def test_streamed_noisy_run_equals_in_memory(tmp_path, chunk):
    """Seeded sensor noise (drawn a chunk at a time), encoder quantisation, friction and a ramp: the same
    numbers and file as in memory; another seed gives another file."""
    plant = Plant(M, KF, coulomb_friction_n=0.05)
    sensor = Sensor(encoder_resolution_m=1e-7, noise_std_m=2e-7, seed=11)
    st = SimulationSettings(duration_s=0.3, initial_gap_m=5e-4)
    ref = Reference(kind="ramp", ramp_time_s=0.02)
    result, report, mem, run, streamed = _in_memory_and_streamed(tmp_path, chunk, GV1000, plant, Environment(K, D),
                                                                 ref, st, sensor)
    assert streamed == mem
    _assert_same(result, report, run)
    other = simulate_streamed(GV1000, plant, Environment(K, D), ref, st, replace(sensor, seed=12),
                              csv_path=tmp_path / "other.csv", chunk_samples=chunk)
    assert (tmp_path / "other.csv").read_bytes() != mem
    assert other.report.rms_deviation_estimate_n != run.report.rms_deviation_estimate_n


@needs_kernel
@pytest.mark.parametrize("chunk", [1, 50, 861, 862, 4096])
def test_streamed_diverging_run_equals_in_memory(tmp_path, chunk):
    """A run that diverges (alpha > beta, Fig. 11c): the same divergence (time, signal, value, growth
    rate found by running one chunk again), the model column nan throughout, the same file; a
    chunk boundary just before and on the last sample."""
    st = SimulationSettings(duration_s=1.0)
    result, report, mem, run, streamed = _in_memory_and_streamed(tmp_path, chunk, heavy_ctrl(2.0), HEAVY, HARD,
                                                                 settings=st)
    assert result.diverged and run.result.diverged and result.time_s.size == 862
    assert run.result.divergence == result.divergence
    assert streamed == mem
    _assert_same(result, report, run)
    assert not run.report.validated


@needs_kernel
def test_streamed_nonfinite_divergence_equals_in_memory(tmp_path):
    """A loop that overflows (position non-finite): growth rate from the finite samples only."""
    st = SimulationSettings(duration_s=0.5, force_bound_n=math.inf, position_bound_m=math.inf,
                            velocity_bound_m_s=math.inf, current_bound_a=math.inf)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result, report, mem, run, streamed = _in_memory_and_streamed(
            tmp_path, 64, replace(IDEAL, c_f_per_kg=1e6), PLANT, ENV_BI, settings=st)
    assert run.result.divergence.nonfinite and math.isfinite(run.result.divergence.growth_rate_per_s)
    assert streamed == mem
    _assert_same(result, report, run)


@needs_kernel
@pytest.mark.parametrize("ref", [Reference(kind="square", period_s=0.05), Reference(amplitude_n=-2.0, delay_s=0.01),
                                 Reference(kind="profile", profile_time_s=(0.0, 0.1, 0.2),
                                           profile_force_n=(0.0, 1.0, 0.0))])
def test_streamed_references_equal_in_memory(tmp_path, ref):
    """A square wave (no step metrics), a negative delayed step, a profile back to 0 (no step size)."""
    st = SimulationSettings(duration_s=0.25)
    result, report, mem, run, streamed = _in_memory_and_streamed(tmp_path, 333, IDEAL, PLANT, ENV_BI, ref, st)
    assert streamed == mem
    _assert_same(result, report, run)


@needs_kernel
def test_streamed_run_without_contact(tmp_path):
    """A gap never closed: no contact, no model column, not validated, as in memory."""
    st = SimulationSettings(duration_s=0.01, initial_gap_m=0.5)
    result, report, mem, run, streamed = _in_memory_and_streamed(tmp_path, 30, IDEAL, PLANT, Environment(K, D),
                                                                 settings=st)
    assert result.contact_index == -1 and run.result.contact_index == -1
    assert streamed == mem
    _assert_same(result, report, run)


@needs_kernel
@pytest.mark.parametrize("after", [0, 1])
def test_contact_on_the_last_sample_is_a_finding_not_a_crash(tmp_path, after):
    # a run that reaches contact with fewer than two samples left was a ValueError traceback from
    # step_info (`rfob simulate --duration 0.0572 --gap 1e-3`): now not validated, with the reason, in
    # memory and streamed alike
    from rfob_cli.simulation.run import MIN_CONTACT_SAMPLES

    st = SimulationSettings(duration_s=0.2, initial_gap_m=1e-3)
    kc = simulate(IDEAL, PLANT, Environment(K, D), settings=st).contact_index
    assert kc > 10
    st = replace(st, duration_s=(kc + 1 + after) * TS_LOOP)
    result, report, mem, run, streamed = _in_memory_and_streamed(tmp_path, 7, IDEAL, PLANT, Environment(K, D),
                                                                 settings=st)
    assert result.contact_index == kc and result.time_s.size - kc == 1 + after
    too_short = [r for r in report.reasons if r.startswith("contact at the last")]
    if 1 + after < MIN_CONTACT_SAMPLES:  # not compared: the reason, no step metrics
        assert not report.validated and report.estimate_info is None
        assert too_short == ["contact at the last 1 sample(s): too little force control to compare with the "
                             "model (at least 2); simulate longer"]
    else:  # compared (and far from settled)
        assert not too_short and report.estimate_info is not None
    assert streamed == mem
    _assert_same(result, report, run)


@needs_kernel
@pytest.mark.parametrize("substeps", [10, 3000])
def test_streamed_kernel_calls_are_short_enough_for_a_signal(monkeypatch, substeps):
    # a kernel call holds a signal back until it returns: a streamed run calls it with at most
    # CHUNK_SUBSTEPS plant sub-steps, as simulate() does (2**18 samples at --substeps 3000 held
    # Ctrl-C for 4.8 s)
    calls = []
    real = simkernel.run_stream

    def spy(params, state, n, ref, noise, chunk, *args, **kw):
        calls.append(chunk)
        return real(params, state, n, ref, noise, chunk, *args, **kw)

    monkeypatch.setattr(simkernel, "run_stream", spy)
    st = SimulationSettings(duration_s=0.02, substeps=substeps)
    run = simulate_streamed(IDEAL, PLANT, Environment(K, D), settings=st)
    assert calls and all(c * substeps <= simkernel.CHUNK_SUBSTEPS for c in calls), calls
    ref = validate(simulate(IDEAL, PLANT, Environment(K, D), settings=st))
    assert dumps(to_jsonable(run.report.summary())) == dumps(to_jsonable(ref.summary()))


def test_contact_on_the_last_sample_cli():
    import json

    from helpers import cli as run_cli

    first = run_cli("simulate", "--duration", "0.2", "--gap", "1e-3", "--json")
    kc = round(json.loads(first.stdout)["result"]["run"]["contact_time_s"] / TS_LOOP)
    r = run_cli("simulate", "--duration", repr((kc + 1) * TS_LOOP), "--gap", "1e-3")
    assert r.exit_code == 1 and (r.exception is None or isinstance(r.exception, SystemExit)), r.output
    assert "contact at the last 1 sample(s)" in r.output


def test_pairwise_sum_is_numpys():
    """PairwiseSum over pieces equals np.add.reduce of the whole array bit for bit (numpy's pairwise
    tree), for lengths around the tree's splits and pieces of every size; a plain running sum does not."""
    rng = np.random.default_rng(7)
    differs = 0
    for n in (1, 7, 8, 9, 127, 128, 129, 136, 1000, 8192, 8193, 65537, 300001):
        x = rng.standard_normal(n) * np.exp(5 * rng.standard_normal(n))
        for piece in (1, 5, 128, 1000, n):
            if piece == 1 and n > 10000:
                continue
            s = PairwiseSum(n)
            for a in range(0, n, piece):
                s.add(x[a:a + piece])
            assert s.result() == np.add.reduce(x), (n, piece)
            assert float(s.result() / n) == float(np.mean(x))
        differs += float(np.cumsum(x)[-1]) != float(np.add.reduce(x))
    assert differs  # the order matters: the test can tell


@needs_kernel
def test_streamed_memory_does_not_grow_with_duration():
    """The peak traced memory of a streamed run of 2e6 samples is that of a run of 2e5 (the same
    chunks), far below its in-memory traces (2e6 x 144 B = 288 MB)."""
    import tracemalloc

    def peak(duration):
        tracemalloc.start()
        try:
            run = simulate_streamed(IDEAL, PLANT, ENV_BI, settings=SimulationSettings(duration_s=duration),
                                    chunk_samples=50_000)
            return tracemalloc.get_traced_memory()[1], run
        finally:
            tracemalloc.stop()

    short, _ = peak(20.0)
    long_, run = peak(200.0)
    assert run.result.samples == 2_000_000 and run.report.validated
    assert long_ < 1.3 * short + 2e6, (short, long_)
    assert long_ < 60e6, long_


@needs_kernel
def test_streamed_csv_memory_does_not_grow_with_duration(tmp_path):
    """Writing the CSV, too: 4e5 samples peak like 1e5 (the same chunks), within 1 MB: one column of the
    longer run kept whole would be 3.2 MB."""
    import tracemalloc

    def peak(duration):
        tracemalloc.start()
        try:
            simulate_streamed(IDEAL, PLANT, ENV_BI, settings=SimulationSettings(duration_s=duration),
                              csv_path=tmp_path / "out.csv", chunk_samples=5_000)
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    short, long_ = peak(10.0), peak(40.0)
    with open(tmp_path / "out.csv", "rb") as handle:
        assert sum(1 for _ in handle) == 400_001
    assert long_ < short + 1e6, (short, long_)


@needs_kernel
def test_streamed_run_beyond_the_memory_budget():
    """simulate refuses a run over the memory budget and names it; the streamed run accepts it (the
    work limit still applies), and a bad value is named as simulate names it."""
    st = SimulationSettings(duration_s=400.0)  # 4e6 samples, 576 MB of traces
    with pytest.raises(InvalidInputError, match="over the budget of 450 MB"):
        simulate(IDEAL, PLANT, ENV_BI, settings=st)
    with pytest.raises(InvalidInputError, match="settings.substeps"):
        simulate_streamed(IDEAL, PLANT, ENV_BI, settings=replace(st, substeps=0))
    with pytest.raises(InvalidInputError, match="chunk_samples"):
        simulate_streamed(IDEAL, PLANT, ENV_BI, settings=SimulationSettings(duration_s=0.1), chunk_samples=0)
    with pytest.raises(InvalidInputError, match="over the limit"):
        simulate_streamed(IDEAL, PLANT, ENV_BI, settings=SimulationSettings(duration_s=9000.0, substeps=200))


@needs_kernel
def test_streamed_diverging_run_warns_no_more_than_in_memory(tmp_path):
    # the streamed pass computes the model ahead of the run (up to its next block): for a run that then
    # diverges its overflows warned on stderr, where the in-memory run never computes the model
    import warnings

    from rfob_cli import SampledLoopModel

    loop = replace(GV1000, beta=0.01)
    model = SampledLoopModel.from_loop(loop)
    st = SimulationSettings(duration_s=0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result, report, mem, run, streamed = _in_memory_and_streamed(tmp_path, 64, loop, PLANT, Environment(K, D),
                                                                     settings=st, model=model)
    assert result.diverged or not report.validated
    _assert_same(result, report, run)

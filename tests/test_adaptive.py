"""Adaptive RFOB (Fig. 6): segment engine, re-design, comparison."""

import math
from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from rfob_cli.simulation import kernel as simkernel
from rfob_cli.adaptive.engine import (ESTIMATE_NAMES, Excitation, compare,
                               response_metrics, run_adaptive,
                               run_comparison, run_fixed,
                               scenario_horizontal, scenario_vertical)
from rfob_cli.analysis.check import check_bounds, make_check_inputs
from functools import partial

from rfob_cli.synthesis.rules import design, make_inputs as _make_inputs
from rfob_cli.identification.identify import IdentificationOptions
from rfob_cli.identification.regressors import savgol_derivative_weights
from rfob_cli.simulation.run import Environment, Plant, kernel_parameters, true_alpha
from rfob_cli.loop.validation import ParameterError


# These tests reproduce the paper's scenarios (Fig. 10-12): the re-design follows the paper's rules.
# The default re-design (objective fast) is compared with it in test_fast_redesign_settles_faster.
make_inputs = partial(_make_inputs, objective="paper")


@pytest.fixture(scope="module")
def horizontal():
    return run_comparison(replace(scenario_horizontal(), design_objective="paper"), traces=True)


def test_fast_redesign_settles_faster(horizontal):
    """issue 9: the adaptive re-design by the fast objective (the default) settles the horizontal
    scenario faster than the paper's rules, and still without steady-state error."""
    fast, _, cf = run_comparison(scenario_horizontal())
    paper = horizontal[2].adaptive
    m = cf.adaptive
    assert fast.update("environment").design.inputs.objective.name == "fast"
    assert m.settled and not fast.diverged
    # measured: 1.344 s against 1.825 s (from contact; the impact transient before the re-design is common)
    assert m.settling_time_s < 0.9 * paper.settling_time_s, (m.settling_time_s, paper.settling_time_s)
    assert abs(m.steady_state_error_n) < 1e-3 * fast.scenario.reference.amplitude_n


# --------------------------------------------------------------------------
# default scenario: Fig. 11(b) against Fig. 12
# --------------------------------------------------------------------------

def test_default_scenario_is_the_papers(horizontal):
    a, f, _ = horizontal
    sc = a.scenario
    assert sc.plant.mass_kg == 3.02 and sc.plant.thrust_coefficient_n_per_a == 0.5
    assert sc.velocity_cutoff_rad_s == 1000.0 and sc.sample_time_s == 1e-4
    assert (sc.alpha, sc.g_rad_s, sc.force_gain_per_kg) == (2.0, 500.0, 1.25)
    assert (sc.position_kp_per_s2, sc.position_kv_per_s) == (1200.0, 90.0)
    assert a.time_s.size == 150_000 == f.time_s.size
    assert not a.diverged and not f.diverged
    # Fig. 11(b) (fixed, after the plant update) violates (5) and is
    # unstable in eq. (28) with this environment
    env = sc.environment
    chk = check_bounds(make_check_inputs(
        "stiff-damping", mass=3.02, d_env=env.damping_n_s_per_m,
        k_env=env.stiffness_n_per_m, alpha=2.0, g_dob=500.0, c_f=1.25))
    assert not chk.stable_with_velocity_filter
    assert not chk.constraints[0].ok


def test_updates_in_order_and_outside_the_transition(horizontal):
    a, f, _ = horizontal
    kinds = [u.kind for u in a.updates]
    assert kinds == ["plant", "environment"]
    assert [u.kind for u in f.updates] == ["plant"]
    kc = a.contact_samples[0]
    plant, env = a.updates
    ts = a.scenario.sample_time_s
    assert plant.sample < kc                       # in free motion
    assert env.sample >= kc + round(a.scenario.no_update_window_s / ts)
    # latency: a row's estimate is used d samples later
    for u in a.updates:
        assert u.sample - round(u.row_time_s / ts) == a.delay_samples
    # the controller applied: alpha g and C_f traces switch at the updates
    assert a.force_gain_per_kg[env.sample - 1] == 1.25
    assert a.force_gain_per_kg[env.sample] == env.design.loop.c_f_per_kg
    assert_allclose(a.force_gain_per_kg[-1], a.final_controller.c_f_per_kg)


def _true_design(sc):
    env = sc.environment
    return design(make_inputs(sc.design_env, mass=sc.plant.mass_kg,
                              thrust=sc.plant.thrust_coefficient_n_per_a,
                              gv=sc.velocity_cutoff_rad_s, alpha=sc.alpha,
                              d_env=env.damping_n_s_per_m,
                              k_env=env.stiffness_n_per_m))


def test_final_design_equals_design_on_true_parameters(horizontal):
    """alpha g and C_f of the final design equal ``design`` on the true
    M, D, K within the propagated identification error: the first-order
    sensitivity of the design to each parameter times that parameter's
    actual error, doubled (plus 1e-9 relative)."""
    a, _, _ = horizontal
    sc = a.scenario
    true = _true_design(sc)
    ev = a.update("environment")
    est = {"mass": a.final_controller.identified_mass_kg,
           "d_env": ev.estimates["damping_n_s_per_m"],
           "k_env": ev.estimates["stiffness_n_per_m"]}
    truth = {"mass": sc.plant.mass_kg,
             "d_env": sc.environment.damping_n_s_per_m,
             "k_env": sc.environment.stiffness_n_per_m}
    # identification errors (the test of the identification itself)
    assert abs(est["mass"] / truth["mass"] - 1) < 0.005
    assert abs(est["k_env"] / truth["k_env"] - 1) < 0.01
    assert abs(est["d_env"] / truth["d_env"] - 1) < 0.25

    def des(p):
        return design(make_inputs(sc.design_env, thrust=0.5, gv=1000.0,
                                  alpha=sc.alpha, **p))

    tol = {"alpha_g": 0.0, "c_f": 0.0}
    for name in truth:
        h = 1e-4 * truth[name]
        up = des({**truth, name: truth[name] + h})
        dn = des({**truth, name: truth[name] - h})
        err = abs(est[name] - truth[name])
        tol["alpha_g"] += abs(up.loop.alpha_g_rad_s - dn.loop.alpha_g_rad_s) / (2 * h) * err
        tol["c_f"] += abs(up.loop.c_f_per_kg - dn.loop.c_f_per_kg) / (2 * h) * err
    final_ag = sc.alpha * a.final_controller.g_dob_rad_s
    final_cf = a.final_controller.c_f_per_kg
    assert abs(final_ag - true.loop.alpha_g_rad_s) <= 2 * tol["alpha_g"] + 1e-9 * true.loop.alpha_g_rad_s
    assert abs(final_cf - true.loop.c_f_per_kg) <= 2 * tol["c_f"] + 1e-9 * true.loop.c_f_per_kg
    assert a.final_design.feasible and a.final_design is ev.design


def test_final_response_meets_every_constraint_of_the_final_design(horizontal):
    """The true loop with the final controller: stable (with the g_v
    filter), inside the band (35) and, within the mass identification
    error, (5) and alpha <= beta; the simulated force settles to the
    reference with no steady-state error and no oscillation."""
    a, _, c = horizontal
    sc = a.scenario
    fc = a.final_controller
    env = sc.environment
    alpha_true = true_alpha(fc, sc.plant)          # 2 M_hat / M
    chk = check_bounds(make_check_inputs(
        "stiff-damping", mass=sc.plant.mass_kg, d_env=env.damping_n_s_per_m,
        k_env=env.stiffness_n_per_m, alpha=alpha_true,
        g_dob=fc.g_dob_rad_s, c_f=fc.c_f_per_kg,
        beta=fc.beta, gv=sc.velocity_cutoff_rad_s))
    rel_m = abs(fc.identified_mass_kg / sc.plant.mass_kg - 1)
    by_id = {con.id: con for con in chk.constraints}
    assert by_id["stability"].ok and chk.stable_with_velocity_filter
    assert by_id["35"].ok
    assert chk.loop.alpha_g_rad_s <= sc.velocity_cutoff_rad_s / 2 * (1 + rel_m) + 1e-9
    assert alpha_true <= fc.beta * (1 + rel_m) + 1e-12
    m = c.adaptive
    assert m.settled
    assert abs(m.steady_state_error_n) < 1e-3 * sc.reference.amplitude_n
    assert m.oscillation_amplitude_n < 1e-3 * sc.reference.amplitude_n
    # the design's model (28): its slowest pole fixes the settling after
    # the re-design: inside the 2 % band from 6 time constants on
    ev = a.update("environment")
    p_dom = min(abs(p.real) for p in ev.design.poles)
    k6 = ev.sample + int(6.0 / p_dom / sc.sample_time_s)
    dev = np.abs(a.force_load_n[k6:] - sc.reference.amplitude_n)
    assert np.max(dev) <= 0.02 * sc.reference.amplitude_n


def test_adaptive_oscillates_less_than_fixed(horizontal):
    _, _, c = horizontal
    assert c.fixed.oscillation_amplitude_n > 0.1          # sustained
    assert abs(c.fixed.oscillation_decay_per_s) < 0.5     # not decaying
    assert not c.fixed.settled
    assert c.adaptive.oscillation_amplitude_n < 1e-3 * c.fixed.oscillation_amplitude_n
    assert c.adaptive.oscillation_decay_per_s > 1.0
    assert c.adaptive.settled and math.isfinite(c.adaptive.settling_time_s)
    assert c.oscillation_reduction > 0.99
    d = c.as_dict()
    assert set(d) == {"adaptive", "fixed", "oscillation_reduction"}


def test_fixed_and_adaptive_share_the_prefix(horizontal):
    a, f, _ = horizontal
    k = a.update("environment").sample
    assert np.array_equal(a.force_load_n[:k], f.force_load_n[:k])
    assert np.array_equal(a.current_a[:k], f.current_a[:k])
    # and run_fixed alone gives the same fixed run
    f2 = run_fixed()
    assert_allclose(f2.force_load_n, f.force_load_n, rtol=0, atol=1e-9)


def test_estimate_traces(horizontal):
    a, _, _ = horizontal
    est = a.estimates
    assert set(est) == set(ESTIMATE_NAMES)
    for v in est.values():
        assert v.shape == a.time_s.shape
    kc = a.contact_samples[0]
    assert np.all(np.isnan(est["stiffness_n_per_m"][:kc]))
    assert_allclose(est["mass_kg"][-1], 3.02, rtol=5e-3)
    assert_allclose(est["stiffness_n_per_m"][-1], 2e4, rtol=1e-2)
    # the estimate used by the update is the trace value at that sample
    ev = a.update("environment")
    assert_allclose(est["stiffness_n_per_m"][ev.sample],
                    ev.estimates["stiffness_n_per_m"], rtol=1e-6)


def test_summary_is_plain(horizontal):
    import json
    a, _, _ = horizontal
    s = a.summary()
    json.dumps(s)
    assert s["final_loop"]["alpha_g_rad_s"] == pytest.approx(
        2 * a.final_controller.g_dob_rad_s)


# --------------------------------------------------------------------------
# vertical axis, Fig. 10
# --------------------------------------------------------------------------

def test_vertical_identifies_mass_with_gravity():
    r = run_adaptive(scenario_vertical())
    sc = r.scenario
    assert not r.diverged
    assert [u.kind for u in r.updates] == ["release", "plant"]
    assert len(r.contact_samples) == 2
    pl = r.update("plant").estimates
    g = 9.80665
    assert_allclose(pl["mass_kg"], 0.81, rtol=0.01)
    assert_allclose(pl["disturbance_n"], -0.81 * g, rtol=0.01)   # F_d = -M g
    assert_allclose(pl["viscous_friction_n_s_per_m"], 1.0, rtol=0.1)
    assert_allclose(pl["coulomb_friction_n"], 0.3, rtol=0.1)
    # force control before (nominal plant) and after (identified plant)
    ts = sc.sample_time_s
    first = r.force_load_n[int(4.0 / ts):int(5.0 / ts)]
    last = r.force_load_n[int(14.0 / ts):]
    err0 = abs(np.mean(first) - 2.0)
    err1 = abs(np.mean(last) - 2.0)
    assert_allclose(err0, (0.81 - 0.7) * g, rtol=0.02)   # (M - M_0) g
    assert err1 < 0.05 * err0
    ep = [e.mode for e in r.episodes]
    assert ep == ["force", "position", "force"]


# --------------------------------------------------------------------------
# the segment engine equals a brute-force online loop
# --------------------------------------------------------------------------

# The comparison with the brute-force loop runs the RLS without projection
# and with a negligible prior (Gamma(0) = 1e9 in the helper's normalised
# coordinates, 1e18 I in the loop's raw ones).  With projection events in
# the wild first updates of a weak prior, the path depends on the *shape*
# of Gamma(0) (which the helper derives from the statistics of the rows
# it is given) and the two differ by ~5e-4 relative for the forgetting
# memory; the projection itself is the helper's, tested against its own
# sequential recursion in test_identification.py.
_EXACT = dict(projection="none", initial_covariance=1e9)


def _short_free():
    """0.3 s: excitation, plant update, approach and contact."""
    return scenario_horizontal(
        duration_s=0.3, initial_position_m=-1e-3,
        excitation=Excitation(start_s=0.0, duration_s=0.12,
                              amplitudes_m=(3e-4, 1e-4),
                              frequencies_hz=(13.0, 31.0),
                              phases_rad=(0.0, 1.0), fade_s=0.02),
        waypoints_time_s=(0.0, 0.12, 0.16),
        waypoints_position_m=(-1e-3, -1e-3, 2e-4),
        min_identification_s=0.04, no_update_window_s=0.03,
        contact_hold_s=0.01,
        identification=IdentificationOptions(
            nominal_mass_kg=2.5, convergence_rtol=0.02,
            convergence_hold_s=0.02, **_EXACT))


def _short_contact():
    """0.3 s in (bilateral) contact from the start: environment re-design."""
    return scenario_horizontal(
        duration_s=0.3, initial_position_m=0.0, initial_mass_kg=3.0,
        environment=Environment(2e4, 5.0, contact="bilateral"),
        excitation=None, waypoints_time_s=(0.0,), waypoints_position_m=(0.0,),
        no_update_window_s=0.05, contact_hold_s=0.01,
        identification=IdentificationOptions(
            nominal_mass_kg=3.0, convergence_rtol=0.02,
            convergence_hold_s=0.03, **_EXACT))


def _online(sc):
    """The adaptive scheme run sample by sample: the kernel advanced one
    sample per call, each identification row filtered and put through a
    sequential RLS (information form of eq. (43), conditional projection)
    as soon as its last measurement is in, the convergence test evaluated
    on every row, an update applied from the next sample.  Written from the
    module docstring of rfob_cli.adaptive.engine, not from its code."""
    ts, n = sc.sample_time_s, sc.n_samples
    opt = sc.identification
    m = max(1, int(round(opt.coulomb_velocity_window_s / (2 * ts))))
    d = m + 1
    gst = max(int(round(opt.transition_guard_s / ts)), m)
    H = max(1, int(round(opt.convergence_hold_s / ts)))
    wsg = savgol_derivative_weights(m)
    xenv = sc.environment.position_m
    q = sc.sensor.encoder_resolution_m
    kf = sc.plant.thrust_coefficient_n_per_a
    m0, gv = sc.initial_mass_kg, sc.velocity_cutoff_rad_s
    fmax = kf * sc.current_limit_a
    kmax = 100 * m0 * gv ** 2
    off = fmax + kmax * (abs(xenv) + 0.1)
    bounds = {0: (np.array([0.1 * m0, 0, 0, -fmax]),
                  np.array([10 * m0, 10 * m0 * gv, fmax, fmax])),
              1: (np.array([0, 0, -off]), np.array([10 * m0 * gv, kmax, off]))}
    e_f = math.exp(-opt.filter_cutoff_rad_s * ts)
    xq = 10 * q if q > 0 else 1e-9
    xref = sc.position_reference()
    fref = sc.reference.sample(np.arange(n) * ts)
    chold = int(round(sc.contact_hold_s / ts))
    settings = sc.settings()
    x0 = xenv + sc.initial_position_m
    state = np.array([x0, 0.0, x0, 0.0, 0.0, 0.0,
                      1.0 if sc.initial_position_m == 0 else 0.0] + [0.0] * simkernel.MAX_DELAY)
    ctrl = sc.initial_controller()
    plant_hat = (m0, 0.0, 0.0, sc.initial_disturbance_hat_n)
    ys, cur, modes, xs = [], [], [], []
    kc = 0 if state[6] else -1
    updates = []
    ep = None
    in_contact_run = 0

    def new_episode(md, s):
        p = 4 if md == 0 else 3
        lo, hi = bounds[md]
        th0 = (np.array([m0, 0, 0, sc.initial_disturbance_hat_n]) if md == 0
               else np.zeros(3))
        th0 = np.minimum(np.maximum(th0, lo), hi)
        return dict(md=md, s=s, plant=plant_hat, prev_flag=False,
                    run_start=None, flags={},
                    last_row=None, filt=None, R=1e-18 * np.eye(p),
                    b=1e-18 * th0.copy(), th=th0, rows=[], done=False,
                    sy=0.0, sr=np.zeros(p), mu=(opt.forgetting_free if md == 0
                                                else opt.forgetting_contact))

    for k in range(n):
        mode0 = state[6] != 0
        params = kernel_parameters(sc.plant, sc.environment, ctrl, settings,
                                   sc.reference.scale(), sc.sensor)
        ref = fref[k - kc:k - kc + 1] if mode0 else fref[:1]
        run = simkernel.run_loop(params, state, 1, ref,
                                 record=("x", "I"), position_ref=xref[k:k + 1])
        md = 1 if (mode0 or run.k_contact == 0) else 0
        if not mode0 and md:
            kc = k
        x = float(run.outputs["x"][0])
        y = math.floor(x / q + 0.5) * q if q > 0 else x
        ys.append(y)
        xs.append(x)
        cur.append(float(run.outputs["I"][0]))
        modes.append(md)
        state = run.state
        if ep is None or md != ep["md"]:
            ep = new_episode(md, k)
        flag = (y < xenv) if md == 0 else (y >= xenv)
        if flag and not ep["prev_flag"]:
            ep["run_start"] = k
        ep["prev_flag"] = flag
        ep["flags"][k] = (flag, ep["run_start"] if flag else None)
        # contact hold at the next sample's measurement
        y_next = state[0]
        y_next = math.floor(y_next / q + 0.5) * q if q > 0 else y_next
        in_contact_run = in_contact_run + 1 if y_next >= xenv else 0
        # the row whose stencil is now complete
        r = k - m
        if r < ep["s"] + m:
            continue
        fl = ep["flags"]
        ok = all(fl.get(j, (False, None))[0] for j in range(r - m, r + m + 1))
        ok = ok and r - fl[r][1] >= gst
        if not ok:
            continue
        Y = ys
        u = kf * 0.5 * (cur[r - 1] + cur[r])
        acc = (Y[r + 1] - 2 * Y[r] + Y[r - 1]) / ts ** 2
        vel = (Y[r + 1] - Y[r - 1]) / (2 * ts)
        vw = sum(wsg[j - 1] * (Y[r + j] - Y[r - j]) for j in range(1, m + 1)) / ts
        sig = math.tanh(vw / opt.coulomb_smoothing_m_per_s)
        raw = np.array([u, acc, vel, sig, Y[r], 1.0])
        if ep["last_row"] != r - 1:
            ep["filt"] = np.zeros((opt.filter_order, 6))
        ep["last_row"] = r
        z = raw
        for i in range(opt.filter_order):
            ep["filt"][i] = e_f * ep["filt"][i] + (1 - e_f) * z
            z = ep["filt"][i]
        if md == 0:
            rho = z[[1, 2, 3, 5]]
            out = z[0]
            xcol = None
        else:
            rho = z[[2, 4, 5]]
            out = z[0] - z[[1, 2, 3, 5]] @ np.asarray(ep["plant"])
            xcol = 1
        mu = ep["mu"]
        lo, hi = bounds[md]
        R = mu * ep["R"] + np.outer(rho, rho)
        b = mu * ep["b"] + rho * out
        prev = ep["th"]
        cand = np.linalg.solve(R, b)
        new = cand.copy()
        frozen = np.zeros(cand.size, bool)
        for _ in range(cand.size if opt.projection == "conditional" else 0):
            bad = ~frozen & ((new < lo) | (new > hi))
            if not bad.any():
                break
            frozen |= bad
            new = cand.copy()
            new[frozen] = prev[frozen]
            fr = ~frozen
            if fr.any():
                rhs = R[np.ix_(fr, frozen)] @ (prev[frozen] - cand[frozen])
                new[fr] = cand[fr] - np.linalg.solve(R[np.ix_(fr, fr)], rhs)
        if frozen.any():
            b = R @ new
        ep["R"], ep["b"], ep["th"] = R, b, new
        ep["sy"] += out * out
        ep["sr"] = ep["sr"] + rho * rho
        ep["rows"].append((r, new.copy(), rho.copy()))
        j = len(ep["rows"]) - 1
        if ep["done"] or j < H or r + d >= n:
            continue
        if md == 0 and (not sc.identify_plant or
                        r < ep["s"] + round(sc.min_identification_s / ts)):
            continue
        if md == 1 and (not sc.redesign_environment or
                        r < ep["s"] + round(sc.no_update_window_s / ts)):
            continue
        win = ep["rows"][j - H:j + 1]
        ths = np.array([w[1] for w in win])
        cnt = j + 1
        scale = math.sqrt(ep["sy"] / cnt) / np.sqrt(ep["sr"] / cnt)
        tol = opt.convergence_rtol * np.maximum(np.abs(new), scale)
        if not np.all(np.abs(ths - new) <= tol):
            continue
        rw = np.array([w[2] for w in win])
        const = 3 if md == 0 else 2
        cols = [c for c in range(rw.shape[1]) if c != const]
        cov = np.cov(rw[:, cols].T, bias=True)
        sd = np.sqrt(np.diag(cov))
        if not np.all(sd > 0):
            continue
        ev = np.linalg.eigvalsh(cov / np.outer(sd, sd))
        if not (ev[0] > 0 and ev[-1] / ev[0] <= sc.excitation_condition_max):
            continue
        if xcol is not None and not np.ptp(rw[:, xcol]) > xq:
            continue
        if md == 1 and sc.contact_hold_s > 0 and in_contact_run < chold:
            continue
        # apply from sample k + 1 = r + d
        ep["done"] = True
        if md == 0:
            plant_hat = tuple(float(v) for v in new)
            ctrl = sc.controller(*plant_hat, g_rad_s=ctrl.g_dob_rad_s,
                                 force_gain_per_kg=ctrl.c_f_per_kg)
            updates.append(("plant", r + d, new.copy()))
        else:
            des = design(_make_inputs(sc.design_env, mass=plant_hat[0],
                                      thrust=kf, gv=gv, alpha=sc.alpha,
                                      d_env=float(new[0]), k_env=float(new[1]),
                                      objective=sc.design_objective))
            ctrl = sc.controller(*plant_hat, g_rad_s=des.loop.alpha_g_rad_s / sc.alpha,
                                 force_gain_per_kg=des.loop.c_f_per_kg)
            updates.append(("environment", r + d, new.copy()))
    return np.array(xs), np.array(cur), updates


@pytest.mark.parametrize("make", [_short_free, _short_contact])
def test_segment_engine_equals_online_loop(make):
    sc = make()
    res = run_adaptive(sc)
    x, cur, ups = _online(sc)
    got = [(u.kind, u.sample) for u in res.updates]
    assert got == [(kind, k) for kind, k, _ in ups]
    assert got, "the short scenario must contain an update"
    k1 = got[0][1]
    # up to the first update: the same samples, bit for bit
    assert np.array_equal(res.position_m[:k1], x[:k1])
    assert np.array_equal(res.current_a[:k1], cur[:k1])
    # the estimates that triggered the updates: equal up to the two priors
    # (see _EXACT) and rounding
    for u, (_, _, est) in zip(res.updates, ups):
        assert_allclose(list(u.estimates.values()), est, rtol=1e-6,
                        atol=1e-8 * np.max(np.abs(est)))
    # and so are the trajectories after them
    print(np.max(np.abs(res.position_m - x)) / np.ptp(x),
          np.max(np.abs(res.current_a - cur)) / np.max(np.abs(cur)))
    assert_allclose(res.position_m, x, rtol=0, atol=1e-6 * np.ptp(x))
    assert_allclose(res.current_a, cur, rtol=0,
                    atol=1e-5 * np.max(np.abs(cur)))


def test_short_scenarios_exercise_both_paths():
    a = run_adaptive(_short_free())
    assert [u.kind for u in a.updates] == ["plant"]
    assert len(a.contact_samples) == 1
    b = run_adaptive(_short_contact())
    assert [u.kind for u in b.updates] == ["environment"]


def test_python_kernel_backend_same_decisions():
    sc = _short_contact()
    a = run_adaptive(sc, backend="c") if simkernel.kernel_available() else None
    b = run_adaptive(sc, backend="python")
    assert b.backend == "python"
    if a is not None:
        assert [(u.kind, u.sample) for u in a.updates] == \
            [(u.kind, u.sample) for u in b.updates]
        assert_allclose(a.force_load_n, b.force_load_n, rtol=1e-9, atol=1e-9)


def test_progress_reports_monotone_to_total():
    seen = []
    run_adaptive(_short_contact(), progress=lambda d, t: seen.append((d, t)))
    assert seen and seen[-1][0] == seen[-1][1] == 3000
    assert all(b[0] >= a[0] for a, b in zip(seen, seen[1:]))


def test_metrics_of_a_run_without_contact():
    r = run_adaptive(replace(_short_free(), duration_s=0.05))
    m = response_metrics(r)
    assert math.isnan(m.oscillation_amplitude_n) and not m.settled
    c = compare(r, r)
    assert math.isnan(c.oscillation_reduction)


# --------------------------------------------------------------------------
# bad inputs
# --------------------------------------------------------------------------

@pytest.mark.parametrize("changes, match", [
    (dict(initial_mass_kg=0.0), r"initial_mass_kg: 0\.0 .*> 0"),
    (dict(alpha=-1.0), r"alpha: -1\.0 .*> 0"),
    (dict(current_limit_a=float("nan")), r"current_limit_a: nan"),
    (dict(initial_position_m=0.01), r"initial_position_m: 0\.01 .*<= 0"),
    (dict(design_env="rubber"), r"design_env: 'rubber'"),
    (dict(waypoints_time_s=(0.0, 0.0), waypoints_position_m=(0.0, 1.0)),
     r"waypoints_time_s: .*strictly increasing"),
    (dict(waypoints_time_s=(0.0,), waypoints_position_m=(0.0, 1.0)),
     r"waypoints_time_s: .*as many times as positions"),
    (dict(release_times_s=(20.0,)), r"release_times_s: 20\.0 .*<= 15"),
    (dict(excitation=Excitation(fade_s=3.0)), r"excitation\.fade_s: 3\.0"),
    (dict(excitation=Excitation(frequencies_hz=(0.5, 1e4, 3.0))),
     r"excitation\.frequencies_hz: 10000\.0 .*<= 500"),
    (dict(plant=Plant(-3.0, 0.5)), r"plant\.mass_kg: -3\.0 .*> 0"),
    (dict(sample_time_s=2e-3), r"g_rad_s|g_dob_rad_s: 500"),
    (dict(duration_s=0.005), r"duration_s: 0\.005 .*>= 100 Ts"),
    (dict(no_update_window_s=-1.0), r"no_update_window_s: -1\.0 .*>= 0"),
    (dict(contact_hold_s=float("inf")), r"contact_hold_s: inf"),
])
def test_bad_inputs_raise(changes, match):
    with pytest.raises(ParameterError, match=match):
        run_adaptive(scenario_horizontal(**changes))


def test_bad_backend_and_scenario_type():
    with pytest.raises(ParameterError, match="backend"):
        run_adaptive(_short_contact(), backend="fortran")
    with pytest.raises(ParameterError, match="scenario"):
        run_adaptive("horizontal")


@pytest.mark.parametrize("make", [_short_free, _short_contact])
def test_online_loop_with_projection_same_decisions(make):
    """With the default conditional projection the brute-force loop takes
    the same decisions at the same samples; the estimates differ by the
    effect of the prior's shape on the early projection events (module
    docstring), ~5e-4 relative."""
    base = make()
    opt = replace(base.identification, projection="conditional",
                  initial_covariance=1e6)
    sc = replace(base, identification=opt)
    res = run_adaptive(sc)
    _, _, ups = _online(sc)
    assert [(u.kind, u.sample) for u in res.updates] == \
        [(kind, k) for kind, k, _ in ups]
    for u, (_, _, est) in zip(res.updates, ups):
        got = np.array(list(u.estimates.values()))
        big = np.abs(est) > 1e-2 * np.max(np.abs(est))
        assert_allclose(got[big], est[big], rtol=3e-3)


def test_noise_and_quantisation_run():
    from rfob_cli.simulation.run import Sensor
    sc = replace(_short_contact(), sensor=Sensor(encoder_resolution_m=1e-7,
                                                 noise_std_m=2e-8, seed=4))
    a = run_adaptive(sc)
    b = run_adaptive(sc)
    assert np.array_equal(a.force_load_n, b.force_load_n)      # seeded
    assert [u.kind for u in a.updates] == ["environment"]


def test_fallback_without_compiled_kernel():
    """RFOB_NO_SIMKERNEL=1: the Python loop and numpy filter give the same
    decisions."""
    import os
    import subprocess
    import sys
    code = ("import sys; sys.path.insert(0, 'tests'); "
            "from test_adaptive import _short_contact; "
            "from rfob_cli.adaptive.engine import run_adaptive; "
            "r = run_adaptive(_short_contact()); "
            "print(r.backend, [(u.kind, u.sample) for u in r.updates])")
    env = dict(os.environ, RFOB_NO_SIMKERNEL="1")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True,
                         text=True, env=env, check=True,
                         cwd=os.path.dirname(os.path.dirname(__file__)))
    ref = run_adaptive(_short_contact())
    assert out.stdout.strip() == (
        "python " + str([(u.kind, u.sample) for u in ref.updates]))


def test_columns_for_csv(horizontal):
    a, _, _ = horizontal
    cols = a.columns()
    n = a.time_s.size
    assert all(v.shape == (n,) for v in cols.values())
    assert {"t_s", "force_load_n", "mode", "alpha_g_rad_s",
            "stiffness_n_per_m"} <= set(cols)
    assert "mass_kg" not in a.columns(estimates=False)

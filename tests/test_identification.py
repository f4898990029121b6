"""Identification of plant and environment, Sec. V, eqs. (40)-(47)."""

import math
import re
from dataclasses import replace

import numpy as np
import pytest
from helpers import controller_loop
from numpy.testing import assert_allclose

from rfob_cli.errors import DataError, UndeterminedError
from rfob_cli.identification.identify import (
    CONTACT_PARAMETERS,
    FORGETTING_MIN,
    FREE_PARAMETERS,
    IdentificationOptions,
    _spd_inverse,
    convergence_times,
    detect_contact,
    identify,
    recursive_least_squares,
    rfob_estimate,
)
from rfob_cli.identification.logs import log_from_arrays, read_log
from rfob_cli.numerics.filters import lowpass, recursive_filter
from rfob_cli.io.csvfiles import write_csv_atomic
from rfob_cli.loop.model import Loop
from rfob_cli.loop.validation import ParameterError

# --------------------------------------------------------------------------
# data generators

from helpers import D_ENV, FD, K_ENV, KCLMB, KF, KVSC, TS, VS, X_ENV, M, multisine, synthetic_log  # noqa: E402,F401


def truth_vector(fd_contact=-K_ENV * X_ENV):
    return np.array([M, KVSC, KCLMB, FD, D_ENV, K_ENV, fd_contact])


def values(res):
    return np.array([p.value for ph in (res.free, res.contact) for p in ph.parameters])


def std_errors(res):
    return np.array([p.std_error for ph in (res.free, res.contact) for p in ph.parameters])


def assert_inside_bounds(res):
    for ph, spec in ((res.free, FREE_PARAMETERS), (res.contact, CONTACT_PARAMETERS)):
        names = {"mass": "mass_kg", "viscous_friction": "viscous_friction_n_s_per_m",
                 "coulomb_friction": "coulomb_friction_n", "disturbance": "disturbance_n",
                 "damping": "damping_n_s_per_m", "stiffness": "stiffness_n_per_m",
                 "offset": "offset_n"}
        for p, (name, _, _) in zip(ph.parameters, spec):
            tr = res.traces[names[name]]
            tr = tr[np.isfinite(tr)]
            assert tr.size > 0
            assert np.all(tr >= p.lower_bound) and np.all(tr <= p.upper_bound), name


REF_OPT = IdentificationOptions(current_hold="sampled")


@pytest.fixture(scope="module")
def synthetic():
    t, x, cur, contact, f_load = synthetic_log()
    return log_from_arrays(t, x, cur, contact=contact, force_n=f_load)


def simulated_log(substeps=100):
    """Free motion then contact from :mod:`rfob_cli.simulation.run` (Table I plant
    with k_vsc = 0.3 N s/m, k_clmb = 0.02 N).

    Free motion: force control with no environment (K = D = 0, bilateral),
    ``F_ref = M a_ref`` of a multisine position (4 mm at 1.3 Hz, 1 mm at 4.1 Hz,
    0.3 mm at 9.7 Hz) -- the simulation has no position reference, so the DOB
    loop is driven through the force loop.  Contact: the checked design
    (alpha g = 342.9, C_f = 2.29) against K = 6500 N/m, D = 2 N s/m with a
    multisine force reference.  Sampled-data: ZOH current.
    """
    from rfob_cli.simulation.run import (Environment, Plant, Reference,
                                     SimulationSettings, simulate)

    plant = Plant(M, KF, viscous_friction_n_s_per_m=0.3, coulomb_friction_n=0.02)
    t1, t2 = 2.0, 1.0
    tau = np.arange(int(round(t1 / TS)) + 1) * TS
    comps = [(4e-3, 1.3), (1e-3, 4.1), (3e-4, 9.7)]
    a_ref = sum(-A * (2 * np.pi * f) ** 2 * np.cos(2 * np.pi * f * tau) for A, f in comps)
    free_ctrl = controller_loop(plant, alpha=1.0, g_rad_s=300.0, force_gain_per_kg=1.0 / M,
                                       velocity_cutoff_rad_s=1000.0)
    r1 = simulate(free_ctrl, plant, Environment(0.0, 0.0, contact="bilateral"),
                  Reference(kind="profile", profile_time_s=tuple(tau),
                            profile_force_n=tuple(M * a_ref)),
                  SimulationSettings(duration_s=t1, sample_time_s=TS, substeps=substeps))
    tau2 = np.arange(int(round(t2 / TS)) + 1) * TS
    f_ref = (0.5 + 0.3 * np.sin(2 * np.pi * 3 * tau2) + 0.2 * np.sin(2 * np.pi * 17 * tau2 + 1)
             + 0.1 * np.sin(2 * np.pi * 41 * tau2 + 2))
    ctrl = controller_loop(plant, alpha=1.0, g_rad_s=342.9, force_gain_per_kg=2.29,
                                  velocity_cutoff_rad_s=1000.0)
    r2 = simulate(ctrl, plant, Environment(K_ENV, D_ENV, contact="bilateral"),
                  Reference(kind="profile", profile_time_s=tuple(tau2),
                            profile_force_n=tuple(f_ref)),
                  SimulationSettings(duration_s=t2, sample_time_s=TS, substeps=substeps))
    assert not r1.diverged and not r2.diverged
    n1 = r1.time_s.size
    return dict(
        t=np.concatenate([r1.time_s, r2.time_s + n1 * TS]),
        x=np.concatenate([r1.position_m, r2.position_m]),
        current=np.concatenate([r1.current_a, r2.current_a]),
        phase=np.concatenate([np.zeros(n1), np.ones(r2.time_s.size)]),
        force=np.concatenate([r1.force_load_n, r2.force_load_n]),
    )


# --------------------------------------------------------------------------
# reference implementation of eqs. (43)-(44), sample by sample


def rls_sequential(rho, y, mu, gamma0, theta0, lo, hi, mode):
    """Eq. (43) stepped literally, with the projection variants."""
    n, p = rho.shape
    gam = gamma0.copy()
    th = theta0.copy()
    out = np.empty((n, p))
    for t in range(n):
        r = rho[t]
        gr = gam @ r
        k = gr / (mu + r @ gr)
        cand = th + k * (y[t] - r @ th)
        gam = (gam - np.outer(k, gr)) / mu
        if mode == "freeze":
            new = np.where((cand < lo) | (cand > hi), th, cand)
        elif mode == "clip":
            new = np.clip(cand, lo, hi)
        elif mode == "literal":
            new = np.where((th <= lo) | (th >= hi), th, cand)
        elif mode == "conditional":
            info = np.linalg.inv(gam)
            frozen = np.zeros(p, bool)
            new = cand.copy()
            for _ in range(p):
                o = ~frozen & ((new < lo) | (new > hi))
                if not o.any():
                    break
                frozen |= o
                new = cand.copy()
                new[frozen] = th[frozen]
                f = ~frozen
                if f.any():
                    new[f] = cand[f] - np.linalg.solve(
                        info[np.ix_(f, f)], info[np.ix_(f, frozen)] @ (th[frozen] - cand[frozen]))
        else:
            new = cand
        th = new
        out[t] = th
    return out, gam


def random_problem(n=2000, noise=0.01, seed=1):
    rng = np.random.default_rng(seed)
    rho = np.column_stack([10 * rng.normal(size=n), 0.05 * rng.normal(size=n),
                           np.tanh(rng.normal(size=n)), np.ones(n)])
    theta = np.array([0.025, 0.5, 0.05, 0.1])
    return rho, rho @ theta + noise * rng.normal(size=n), theta


# --------------------------------------------------------------------------
# building blocks


@pytest.mark.parametrize("a", [0.0, 0.5, math.exp(-0.5), math.exp(-0.02), 0.9999, 1.0])
def test_recursive_filter_equals_direct_recursion(a):
    rng = np.random.default_rng(0)
    x = rng.normal(size=(9000, 3)) + 5.0
    y0 = np.array([1.0, -2.0, 3.0])
    ref = np.empty_like(x)
    c = y0.copy()
    for k in range(x.shape[0]):
        c = a * c + x[k]
        ref[k] = c
    if a == 0.0:
        ref = x
    assert_allclose(recursive_filter(x, a, y0), ref, rtol=1e-11, atol=1e-11 * np.abs(ref).max())
    assert_allclose(recursive_filter(x[:, 1], a, -2.0), ref[:, 1], rtol=1e-11,
                    atol=1e-11 * np.abs(ref).max())


def test_lowpass_passes_constants_and_starts_at_rest():
    x = np.full(500, 3.0)
    assert_allclose(lowpass(x, 200.0, TS, 3), x, rtol=1e-14)
    y = lowpass(x, 200.0, TS, 1, at_rest=True)
    k = np.arange(500)
    assert_allclose(y, 3.0 * (1 - np.exp(-200.0 * TS * (k + 1))), rtol=1e-12)


def test_spd_inverse_matches_numpy():
    rng = np.random.default_rng(3)
    for p in (3, 4):
        a = rng.normal(size=(200, p, p))
        r = a @ a.transpose(0, 2, 1) + 0.1 * np.eye(p)
        d = {(i, j): r[:, i, j].copy() for i in range(p) for j in range(i + 1)}
        inv = _spd_inverse(d)
        ref = np.linalg.inv(r)
        for (i, j), v in inv.items():
            assert_allclose(v, ref[:, i, j], rtol=1e-9, atol=1e-9 * np.abs(ref).max())


@pytest.mark.parametrize("mode", ["none", "conditional", "freeze", "clip", "literal"])
def test_fast_rls_equals_sequential_eq43(mode):
    # bounds active: k_clmb's truth 0.05 lies below its lower bound 0.06
    rho, y, _ = random_problem()
    lo = np.array([0.0025, 0.0, 0.06, -1.0])
    hi = np.array([0.25, 2.5, 1.0, 1.0])
    th0 = np.array([0.025, 0.01, 0.07, 0.0])
    run = recursive_least_squares(rho, y, forgetting=0.999, lower=lo, upper=hi, initial=th0,
                                  projection=mode, constant_column=3)
    ref, gam = rls_sequential(rho, y, 0.999, run.initial_covariance, th0, lo, hi, mode)
    scale = np.abs(ref).max(axis=0)
    assert_allclose(run.estimates, ref, rtol=0, atol=1e-7 * scale.max())
    assert np.all(np.abs(run.estimates - ref) <= 1e-7 * scale)
    # (the covariance form of eq. (43) itself loses symmetry at ~1e-8)
    assert_allclose(run.covariance, gam, rtol=1e-6, atol=1e-7 * np.abs(gam).max())
    if mode != "none":
        assert run.events[:, 2].sum() > 100


def test_rls_without_projection_is_forgetting_weighted_least_squares():
    rho, y, _ = random_problem(n=1500)
    mu = 0.998
    run = recursive_least_squares(rho, y, forgetting=mu, lower=-np.inf * np.ones(4),
                                  upper=np.inf * np.ones(4), initial=np.zeros(4),
                                  projection="none", constant_column=3)
    r0 = np.linalg.inv(run.initial_covariance)
    for t in (3, 50, 700, 1499):
        w = mu ** (t - np.arange(t + 1))
        R = mu ** (t + 1) * r0 + (rho[: t + 1] * w[:, None]).T @ rho[: t + 1]
        b = (rho[: t + 1] * (w * y[: t + 1])[:, None]).sum(axis=0)
        assert_allclose(run.estimates[t], np.linalg.solve(R, b), rtol=1e-7,
                        atol=1e-9 * np.abs(run.estimates[t]).max())


def test_literal_reading_of_eq44_freezes_for_ever():
    # eq. (44) read on the *current* estimate: an update may overshoot the
    # bound, after which the component never moves again
    rho, y, _ = random_problem()
    lo = np.array([0.0025, 0.0, 0.06, -1.0])
    hi = np.array([0.25, 2.5, 1.0, 1.0])
    run = recursive_least_squares(rho, y, forgetting=0.999, lower=lo, upper=hi,
                                  initial=np.array([0.025, 0.01, 0.07, 0.0]),
                                  projection="literal", constant_column=3)
    kc = run.estimates[:, 2]
    first = int(np.argmax(kc <= lo[2]))
    assert kc[first] < lo[2]                      # left the box
    assert np.all(kc[first:] == kc[first])        # and is stuck there
    # an estimate that starts on its bound is never updated
    run0 = recursive_least_squares(rho, y, forgetting=0.999, lower=np.array([0.0025, 0.0, 0.0, -1]),
                                   upper=hi, initial=np.array([0.025, 0.0, 0.07, 0.0]),
                                   projection="literal", constant_column=3)
    assert np.all(run0.estimates[:, 1] == 0.0)
    # the sound readings keep every estimate inside the box and follow the data
    for mode in ("conditional", "freeze", "clip"):
        r = recursive_least_squares(rho, y, forgetting=0.999, lower=lo, upper=hi,
                                    initial=np.array([0.025, 0.01, 0.07, 0.0]),
                                    projection=mode, constant_column=3)
        assert np.all(r.estimates >= lo) and np.all(r.estimates <= hi)
        assert_allclose(r.estimates[-1, [0, 1]], [0.025, 0.5], rtol=0.05)


def test_clip_moves_onto_the_bound_freezes_keep_the_last_admissible_value():
    rho, y, _ = random_problem()
    lo = np.array([0.0025, 0.0, 0.06, -1.0])
    hi = np.array([0.25, 2.5, 1.0, 1.0])
    kw = dict(forgetting=0.999, lower=lo, upper=hi, initial=np.array([0.025, 0.01, 0.07, 0.0]),
              constant_column=3)
    clip = recursive_least_squares(rho, y, projection="clip", **kw)
    paper = recursive_least_squares(rho, y, projection="conditional", **kw)
    ev = clip.events[:, 2]
    assert np.all(clip.estimates[ev, 2] == lo[2])
    evp = paper.events[:, 2]
    assert np.all(paper.estimates[evp, 2] > lo[2])
    prev = np.concatenate([[0.07], paper.estimates[:-1, 2]])
    assert np.all(paper.estimates[evp, 2] == prev[evp])


def test_convergence_times():
    t = np.arange(1000) * 1e-3
    est = np.column_stack([1.0 + np.exp(-t / 0.1), np.full(1000, 2.0)])
    tc = convergence_times(t, est, np.array([0.01, 0.01]))
    # |e^(-t/0.1) - e^(-0.999/0.1)| <= 0.01  from  t = 0.1 ln(1/(0.01 + e^-9.99))
    expected = 0.1 * math.log(1.0 / (0.01 + math.exp(-9.99)))
    assert abs(tc[0] - expected) <= 1e-3
    assert tc[1] == 0.0


def test_rfob_estimate_of_a_free_motion_with_the_true_plant_is_small(synthetic):
    # the RFOB of Fig. 3 with the true plant reads only its own dynamic error
    log = synthetic
    fhat = rfob_estimate(log.time_s, log.position_m, log.current_a, thrust_n_per_a=KF,
                         mass_kg=M, viscous_friction_n_s_per_m=KVSC, coulomb_friction_n=KCLMB,
                         disturbance_n=FD, g_rfob_rad_s=500.0, gv_rad_s=1000.0)
    free = ~log.contact
    free[:200] = False
    assert np.sqrt(np.mean(fhat[free] ** 2)) < 0.02    # N, vs 0.1-0.2 N of motor force
    contact = log.contact.copy()
    contact[np.argmax(contact):np.argmax(contact) + 200] = False
    err = fhat[contact] - log.force_n[contact]
    # static part exact; the dynamic error is the lag of g_RFOB = 500 rad/s
    # at the 83 Hz (521 rad/s) component of the contact force
    assert abs(err.mean()) < 1e-3 * np.abs(log.force_n[contact]).mean()
    assert np.sqrt(np.mean(err ** 2)) < 0.1 * np.sqrt(np.mean(log.force_n[contact] ** 2))


# --------------------------------------------------------------------------
# accuracy


def test_noise_free_closed_form_log_within_one_percent(synthetic):
    res = identify(synthetic, REF_OPT)
    assert_allclose(values(res), truth_vector(), rtol=0.01)
    # M, k_vsc, k_clmb, D_env, K_env: the 1 % of the issue, and much better
    assert_allclose(values(res)[[0, 1, 2, 4, 5]], truth_vector()[[0, 1, 2, 4, 5]], rtol=0.01)
    assert_allclose(values(res), truth_vector(), rtol=1e-4)
    assert_inside_bounds(res)
    assert res.converged
    for ph in (res.free, res.contact):
        for p in ph.parameters:
            assert p.convergence_time_s - ph.start_time_s < 0.3, p


@pytest.mark.parametrize("projection", ["conditional", "freeze", "clip", "none"])
def test_noise_free_every_projection_within_one_percent(synthetic, projection):
    res = identify(synthetic, replace(REF_OPT, projection=projection))
    assert_allclose(values(res)[[0, 1, 2, 4, 5]], truth_vector()[[0, 1, 2, 4, 5]], rtol=0.01)
    if projection != "none":
        assert_inside_bounds(res)


def test_projection_keeps_estimates_inside_narrow_bounds(synthetic):
    # bounds that exclude the truth: every estimate stays in its box, the
    # excluded ones end on (or next to) the bound
    opt = replace(REF_OPT, coulomb_bounds_n=(0.06, 1.0), stiffness_bounds_n_per_m=(0.0, 6000.0))
    for proj in ("conditional", "freeze", "clip"):
        res = identify(synthetic, replace(opt, projection=proj))
        assert_inside_bounds(res)
        if proj == "clip":   # clip ends on the bound, the freezes where they were stopped
            assert res.free["k_clmb"].value == 0.06 and res.free["k_clmb"].at_bound


@pytest.fixture(scope="module")
def simulated():
    return simulated_log()


def test_simulated_log_through_csv_within_one_percent(simulated, tmp_path):
    # the tool's own formats fit together: simulation -> CSV -> read_log -> identify
    path = tmp_path / "sim_log.csv"
    write_csv_atomic(path, {"t": simulated["t"], "x": simulated["x"],
                            "current": simulated["current"], "phase": simulated["phase"],
                            "force": simulated["force"]}, fmt="%.17g")
    log = read_log(path)
    res = identify(log)          # defaults: ZOH current, conditional projection
    v = values(res)
    assert_allclose(v[[0, 1, 2, 4, 5]], [M, 0.3, 0.02, D_ENV, K_ENV], rtol=0.01)
    assert abs(v[3]) < 1e-4 and abs(v[6]) < 1e-3          # no disturbance, x_env = 0
    assert_inside_bounds(res)
    assert res.converged
    assert res.rfob_error_rms_n < 0.1 * np.sqrt(np.mean(log.force_n[log.contact] ** 2))
    assert res.design_inputs is not None and res.design_inputs.env.value == "stiff-damping"
    from rfob_cli.synthesis.rules import design
    assert design(res.design_inputs).feasible


def test_zoh_pairing_matters_on_a_sampled_data_log(simulated):
    log = log_from_arrays(simulated["t"], simulated["x"], simulated["current"],
                          contact=simulated["phase"] > 0)
    zoh = values(identify(log))
    sampled = values(identify(log, IdentificationOptions(current_hold="sampled")))
    err_zoh = abs(zoh[1] - 0.3) / 0.3
    err_sampled = abs(sampled[1] - 0.3) / 0.3
    assert err_zoh < 0.002 < err_sampled        # half-sample lag of I_k -> viscous error


def test_freeze_variant_leaves_a_bias_conditional_does_not(simulated):
    log = log_from_arrays(simulated["t"], simulated["x"], simulated["current"],
                          contact=simulated["phase"] > 0)
    # (the size of the bias depends on how wild the first updates are: with
    # the default initial_covariance this log happens to be unaffected)
    cond = identify(log, IdentificationOptions(projection="conditional", initial_covariance=100.0))
    freeze = identify(log, IdentificationOptions(projection="freeze", initial_covariance=100.0))
    clip = identify(log, IdentificationOptions(projection="clip", initial_covariance=100.0))
    assert abs(cond.contact["D_env"].value / D_ENV - 1) < 0.005
    assert abs(freeze.contact["D_env"].value / D_ENV - 1) > 0.1
    assert abs(clip.contact["D_env"].value / D_ENV - 1) > 0.1


# documented bound (rfob_cli.identification.identify, "Accuracy"): on the reference
# log with position noise N and quantisation Q, every estimate within
# REL of the truth and within 4 of its reported standard errors
NOISE_CASES = [
    # (noise m rms, quantisation m, relative bound, seeds)
    (1e-7, 1e-7, 0.005, range(10)),
    (1e-6, 1e-6, 0.05, range(4)),
]


@pytest.mark.parametrize("noise, quant, rel, seeds", NOISE_CASES)
def test_noise_and_quantisation_error_bound_over_seeds(noise, quant, rel, seeds):
    t, x, cur, contact, _ = synthetic_log()
    truth = truth_vector()
    worst = np.zeros(7)
    worst_se = np.zeros(7)
    for seed in seeds:
        rng = np.random.default_rng(seed)
        xm = quant * np.round((x + noise * rng.standard_normal(x.size)) / quant)
        res = identify(log_from_arrays(t, xm, cur, contact=contact), REF_OPT)
        err = np.abs(values(res) - truth)
        worst = np.maximum(worst, err / np.abs(truth))
        worst_se = np.maximum(worst_se, err / std_errors(res))
        assert_inside_bounds(res)
    assert np.all(worst <= rel), worst
    assert np.all(worst_se <= 4.0), worst_se


# --------------------------------------------------------------------------
# phases, units, design, traces


def test_contact_detected_from_force_column(synthetic):
    log = log_from_arrays(synthetic.time_s, synthetic.position_m, synthetic.current_a,
                          force_n=synthetic.force_n)
    res = identify(log, REF_OPT)
    assert res.phase_source == "force"
    assert np.array_equal(res.traces["contact"] > 0, synthetic.contact)
    assert_allclose(values(res)[[0, 1, 2, 4, 5]], truth_vector()[[0, 1, 2, 4, 5]], rtol=0.01)


def test_contact_detected_from_rfob_estimate(synthetic):
    log = log_from_arrays(synthetic.time_s, synthetic.position_m, synthetic.current_a)
    res = identify(log, REF_OPT)
    assert res.phase_source == "rfob"
    detected = res.traces["contact"] > 0
    mismatch = np.flatnonzero(detected != synthetic.contact)
    assert mismatch.size <= 50        # a few ms around the switch
    assert_allclose(values(res)[[0, 1, 2, 4, 5]], truth_vector()[[0, 1, 2, 4, 5]], rtol=0.01)


def test_detected_phases_state_their_rule_and_runs(synthetic):
    res = identify(log_from_arrays(synthetic.time_s, synthetic.position_m, synthetic.current_a), REF_OPT)
    assert re.match(r"contact where \|F_load_hat\| \(the RFOB estimate with the plant identified on the first "
                    r"pass's free samples\) > 0\.3\d+ N .*; contact level \(5th percentile\) 1\.1\d N = "
                    r"[1-9]\d\.\d x the free level", res.phase_rule), res.phase_rule
    assert res.phase_runs == ("free: lines 1-20012 (t = 0 to 2.0011 s)",
                              "contact: lines 20013-40000 (t = 2.0012 to 3.9999 s)")
    res = identify(synthetic, replace(REF_OPT, contact_after_s=2.0))
    assert res.phase_source == "time" and res.contact_samples == 20000
    assert res.phase_rule == "contact from t >= 2 s (--contact-after)"


@pytest.mark.parametrize("part, match", [
    # issue 11: a log without contact had every sample labelled contact
    ("free", r"is ambiguous: 4 free and 19996 contact samples, each phase needs at least 100; give the phases: "
             r"--phase-column CELL .*, --contact-after T"),
    ("contact", r"RFOB estimate with the nominal plant\) .* is ambiguous: 0 free and 20000 contact samples"),
    ("noisy free", r"is ambiguous: the contact level \(5th percentile .* N\) is 0\.\d+ x the free level "
                   r"\(99th percentile .* N\), at least 3 needed; give the phases"),
])
def test_ambiguous_phase_detection_is_a_data_error(synthetic, part, match):
    free = ~synthetic.contact
    keep = synthetic.contact if part == "contact" else free
    x = synthetic.position_m[keep]
    if part == "noisy free":
        rng = np.random.default_rng(0)
        x = np.round((x + 1e-6 * rng.normal(size=x.size)) / 1e-6) * 1e-6
    log = log_from_arrays(np.arange(x.size) * TS, x, synthetic.current_a[keep])
    with pytest.raises(DataError, match=match):
        identify(log, REF_OPT)
    # the way out the message names: all free motion
    if part != "contact":
        res = identify(log, replace(REF_OPT, contact_after_s=1e9))
        assert res.contact is None and res.free_samples == x.size


def test_detect_contact_merges_short_runs():
    sig = np.zeros(1000)
    sig[500:] = 1.0
    sig[100:103] = 1.0                  # a 3-sample blip
    c, thr = detect_contact(sig, None, 10)
    assert thr == pytest.approx(0.1)
    assert not c[:500].any() and c[500:].all()


def test_estimates_are_in_units_of_the_nominal_thrust():
    # K_F = 0.6 but the controller assumes K_Fn = 0.5: every estimate is
    # (K_Fn / K_F) times the physical value (eq. (40))
    t, x, cur, contact, _ = synthetic_log(kf=0.6)
    res = identify(log_from_arrays(t, x, cur, contact=contact), REF_OPT)
    assert_allclose(values(res)[[0, 1, 2, 4, 5]], (0.5 / 0.6) * truth_vector()[[0, 1, 2, 4, 5]],
                    rtol=0.01)
    assert res.design_inputs.mass == pytest.approx(res.free["M_m"].value)
    assert res.design_inputs.thrust == 0.5


def test_design_inputs_follow_the_significant_terms():
    t, x, cur, contact, _ = synthetic_log(d=0.0)
    res = identify(log_from_arrays(t, x, cur, contact=contact), REF_OPT)
    assert res.design_inputs.env.value == "stiff"
    assert res.design_inputs.d_env is None
    assert res.design_inputs.k_env == pytest.approx(K_ENV, rel=1e-3)
    t, x, cur, contact, _ = synthetic_log(k=0.0, d=20.0)
    res = identify(log_from_arrays(t, x, cur, contact=contact), REF_OPT)
    assert res.design_inputs.env.value == "damping"
    assert res.design_inputs.d_env == pytest.approx(20.0, rel=0.01)


def test_traces_for_export(synthetic, tmp_path):
    res = identify(synthetic, REF_OPT)
    n = synthetic.n_samples
    for name, col in res.traces.items():
        assert col.shape == (n,), name
    assert np.isnan(res.traces["damping_n_s_per_m"][: np.argmax(synthetic.contact)]).all()
    assert res.traces["mass_kg"][-1] == res.free["M_m"].value   # held through contact
    path = tmp_path / "traces.csv"
    write_csv_atomic(path, res.traces)
    back = np.genfromtxt(path, delimiter=",", names=True)
    assert_allclose(back["stiffness_n_per_m"][-1], res.contact["K_env"].value, rtol=1e-9)


def test_contact_first_and_missing_phases(synthetic):
    t, x, cur, contact, _ = synthetic_log(contact_first=True)
    res = identify(log_from_arrays(t, x, cur, contact=contact), REF_OPT)
    assert_allclose(values(res)[[0, 1, 2, 4, 5]], truth_vector()[[0, 1, 2, 4, 5]], rtol=0.01)
    free_only = log_from_arrays(t[contact == 0], x[contact == 0], cur[contact == 0],
                                contact=np.zeros((contact == 0).sum(), bool))
    res = identify(free_only, REF_OPT)
    assert res.contact is None and res.design_inputs is None
    assert any("no contact samples" in w for w in res.warnings)


def test_alternating_phases_as_in_sec_vi_b():
    # contact 0-1 s, free motion 1-3 s, contact 3-4 s (Fig. 10: force,
    # position, force control); each RLS continues across its segments
    t = np.arange(40000) * TS
    x1, v1, a1 = multisine(t, [(5e-3, 1.0, 0.3), (1e-3, 3.7, 1.1), (3e-4, 7.3, 2.0)])
    x2, v2, a2 = multisine(t, [(1e-4, 11.0, 0.1), (5e-5, 37.0, 0.7), (2e-5, 83.0, 1.3)])
    c = (t < 1.0) | (t >= 3.0)
    x = np.where(c, X_ENV + 3e-4 + x2, x1)
    v = np.where(c, v2, v1)
    a = np.where(c, a2, a1)
    f_load = np.where(c, D_ENV * v + K_ENV * (x - X_ENV), 0.0)
    cur = (M * a + KVSC * v + KCLMB * np.tanh(v / VS) + FD + f_load) / KF
    for kw in (dict(contact=c), dict(force_n=f_load)):
        res = identify(log_from_arrays(t, x, cur, **kw), REF_OPT)
        assert_allclose(values(res), truth_vector(), rtol=1e-3)
        assert res.converged
        assert res.contact.start_time_s < 0.01 and res.contact.end_time_s > 3.99


def test_short_phase_is_not_converged():
    t, x, cur, contact, _ = synthetic_log(t_free=2.0, t_contact=0.05)
    res = identify(log_from_arrays(t, x, cur, contact=contact), REF_OPT)
    assert not res.contact["K_env"].converged
    assert math.isnan(res.contact["K_env"].convergence_time_s)
    # issue 11: "phase too short" instead of "did not converge"
    assert any(re.match(r"contact: phase too short: 0\.0\d+ s of usable samples \(lines \d+-\d+\), an estimate "
                        r"must stay in its band for 0\.1 s", w) for w in res.warnings), res.warnings
    assert not any(w.startswith("contact:") and "did not converge" in w for w in res.warnings)


# --------------------------------------------------------------------------
# errors


def test_phase_without_excitation_is_a_data_error():
    t = np.arange(3000) * TS
    x = np.full(3000, 0.01)
    cur = np.full(3000, 0.2)
    log = log_from_arrays(t, x, cur, contact=np.zeros(3000, bool))
    with pytest.raises(DataError, match=r"phase free \(lines 2-2999\)"):
        identify(log)
    with pytest.raises(DataError, match=r"column x is constant: no excitation"):
        identify(log)


def test_collinear_regressors_are_a_data_error():
    # constant velocity: x'' = 0 and sigma constant -> nothing to separate
    t = np.arange(3000) * TS
    x = 0.01 * t
    log = log_from_arrays(t, x, np.full(3000, 0.2), contact=np.zeros(3000, bool))
    with pytest.raises(DataError, match=r"phase free .*no excitation: the regressors of .*k_vsc, k_clmb.* are collinear"):
        identify(log)


def test_too_few_samples_in_a_phase_is_a_data_error(synthetic):
    contact = synthetic.contact.copy()
    contact[:] = False
    contact[5000:5060] = True
    log = log_from_arrays(synthetic.time_s, synthetic.position_m, synthetic.current_a,
                          contact=contact)
    with pytest.raises(DataError, match=r"phase contact \(lines? \d+-\d+\): too few samples"):
        identify(log, replace(REF_OPT, transition_guard_s=0.0))


@pytest.mark.parametrize("kw, match", [
    (dict(forgetting_free=1.5), r"forgetting_free: must be in \(0, 1\]"),
    (dict(forgetting_contact=0.0), r"forgetting_contact"),
    (dict(projection="box"), r"projection: must be one of conditional, freeze, clip, none, literal"),
    (dict(mass_bounds_kg=(1.0, 0.5)), r"mass_bounds: must satisfy lower < upper"),
    (dict(thrust_n_per_a=-1.0), r"thrust: must be a finite number > 0 N/A"),
    (dict(filter_order=0), r"filter_order"),
    (dict(current_hold="foh"), r"current_hold"),
    (dict(initial_free=(1.0, 2.0)), r"initial_free: expected 4 finite numbers"),
    (dict(coulomb_velocity_order=4), r"coulomb_velocity_order: must be 3, 5 or 7, got 4"),
    (dict(coulomb_noise_correction=1), r"coulomb_noise_correction: must be true or false, got 1"),
    (dict(coulomb_window_from_noise="yes"), r"coulomb_window_from_noise: must be true or false"),
])
def test_bad_options_are_parameter_errors(kw, match):
    with pytest.raises(ParameterError, match=match):
        IdentificationOptions(**kw)


@pytest.mark.parametrize("mu", [0.1, 0.5, 0.9, 0.979])
def test_forgetting_below_the_admissible_range_is_refused(mu):
    # issue 11: 0.1 gave NaN for every estimate, "converged", exit 0
    for field in ("forgetting_free", "forgetting_contact"):
        with pytest.raises(ParameterError, match=rf"{field}: must be in \[0\.98, 1\] \(a forgetting memory "
                           rf"1/\(1 - mu\) of at least 50 samples; {mu:g} gives"):
            IdentificationOptions(**{field: mu})


def test_smallest_admissible_forgetting_gives_finite_unconverged_estimates(synthetic):
    assert FORGETTING_MIN == 0.98
    res = identify(synthetic, replace(REF_OPT, forgetting_free=FORGETTING_MIN, forgetting_contact=FORGETTING_MIN))
    assert np.isfinite(values(res)).all() and np.isfinite(std_errors(res)).all()
    assert not res.converged  # a 100-sample memory of filtered regressors: noise, said so
    assert any("singular at" in w for w in res.warnings) and any("did not converge" in w for w in res.warnings)


def test_non_finite_rls_is_an_undetermined_error_never_converged(synthetic):
    # the second line of defence: bypass the option check with mu = 0.1,
    # which made the Cholesky pivots vanish and every estimate NaN
    opt = replace(REF_OPT)
    object.__setattr__(opt, "forgetting_free", 0.1)
    with pytest.raises(UndeterminedError, match=r"phase free \(lines 2-\d+\), forgetting factor 0\.1: "):
        identify(synthetic, opt)
    # the contact regression (3 parameters, noise-free) stays finite at 0.1:
    # reported, with its singular stretches, as not converged
    opt = replace(REF_OPT)
    object.__setattr__(opt, "forgetting_contact", 0.1)
    res = identify(synthetic, opt)
    assert np.isfinite(values(res)).all() and np.isfinite(std_errors(res)).all() and not res.converged
    assert any(w.startswith("contact: the information matrix was singular at") for w in res.warnings)


def test_singular_last_forgetting_window_is_an_undetermined_error():
    from helpers import stationary_end_log

    log = stationary_end_log()
    with pytest.raises(UndeterminedError, match=r"forgetting factor 0\.99: the last 199 effective samples \(the "
                       r"forgetting window\) do not determine the parameters: .*relative pivot .* < 1e-12\)"):
        identify(log, replace(REF_OPT, forgetting_free=0.99))
    # a longer memory spans the motion before the standstill: determined
    # (within 5 %: the log stops dead, an acceleration no current explains)
    res = identify(log, replace(REF_OPT, forgetting_free=0.9999))
    assert_allclose(res.free.values, [M, KVSC, KCLMB, FD], rtol=0.05)


@pytest.mark.parametrize("column, scale, match", [
    ("x", 1e150, r"row \d+, column x: .* is outside the allowed range \[-1000, 1000\] m: a wrong unit\?"),
    ("current", 1e300, r"column current: .* outside the allowed range \[-1e\+09, 1e\+09\] A"),
])
def test_values_near_the_float_limits_are_refused(synthetic, column, scale, match):
    # 1e150 m gave infinite standard errors with exit 0, 1e300 a LinAlgError
    x = synthetic.position_m * (scale if column == "x" else 1.0)
    cur = synthetic.current_a * (scale if column == "current" else 1.0)
    with pytest.raises(DataError, match=match):
        log_from_arrays(synthetic.time_s, x, cur, contact=synthetic.contact)


def test_initial_estimate_outside_bounds_is_a_parameter_error(synthetic):
    with pytest.raises(ParameterError, match=r"initial_free"):
        identify(synthetic, replace(REF_OPT, initial_free=(1.0, 0.0, 0.0, 0.0)))


def test_import_does_not_pull_scipy_or_the_design():
    import subprocess
    import sys

    code = ("import sys, rfob_cli.identification.identify, rfob_cli.identification.logs; "
            "print(any(m == 'scipy' or m.startswith('scipy.') for m in sys.modules), "
            "'rfob_cli.synthesis.rules' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


# --------------------------------------------------------------------------
# closed-loop logs with Coulomb friction and position noise (issue 11, item 1)


# The lab's controller in closed_loop_log: the design rfob chose for the true plant and environment
# when the figures of this file were measured (commit 9dfa64a, its objective then judging eq. (28)'s
# F_hat), fixed here so that a change of the design objective does not change these logs (issue 9's
# objective now judges the force and moves these gains by 2-9 %).  (M, K_F, D, K) -> (g_DOB, C_f).
LOG_CONTROLLERS = {
    (0.5, 5.0, 20.0, 2e4): (213.9502120936648, 0.6489359355889273),
    (2.0, 10.0, 50.0, 5e4): (173.92274599085872, 0.15454996933519283),
    (0.025, 0.5, 2.0, 6500.0): (486.91694392881266, 16.588128510705673),
}


def closed_loop_log(*, m=0.5, kf=5.0, kvsc=2.0, kclmb=0.8, d=20.0, k=2e4, noise=0.0, quant=0.0,
                    seed=2, force_scale=1.0, lattice=False, offset=0.0,
                    substeps=None):
    """DOB position control in free motion (multisine, 2 s), an approach,
    then force control in contact (2 s), from :func:`rfob_cli.simulation.run.simulate`
    with the controller of :data:`LOG_CONTROLLERS` (the design for the true plant and environment
    where it has none); the log holds the
    position measured with the noise after the quantiser (``Q(x) + noise``;
    ``lattice``: the noisy position quantised, ``Q(x + noise)``, as an
    encoder or an ADC logs it and as the kernel measures since its version 5),
    the current and the controller's mode.  ``force_scale`` scales the
    contact multisine (1.5 N at 3 Hz, 1 N at 17 Hz, 0.5 N at 41 Hz around
    4 N; at 3 the mean is 12 N).  ``offset``: the wall and the motion moved by
    it (the encoder's zero relative to the wall: a sub-quantum offset changes
    the staircase without noise; the contact offset is then ``-K offset``).
    Sub-steps (``substeps`` None): 10, more where the Coulomb friction is stiff
    (``k_clmb/(v_s M) Ts/N <= 0.2``).
    """
    from rfob_cli import design, make_inputs
    from rfob_cli.simulation.run import Environment, Plant, Reference, Sensor, SimulationSettings, simulate

    ts = 1e-4
    plant = Plant(m, kf, viscous_friction_n_s_per_m=kvsc, coulomb_friction_n=kclmb)
    gains = LOG_CONTROLLERS.get((m, kf, d, k))
    loop = design(make_inputs("stiff-damping", mass=m, thrust=kf, d_env=d, k_env=k, alpha=1.0)).loop \
        if gains is None else Loop.from_gains(mass_kg=m, thrust_n_per_a=kf, g_v_rad_s=1000.0, d_env_n_s_per_m=d,
                                              k_env_n_per_m=k, g_dob_rad_s=gains[0], c_f_per_kg=gains[1])
    n1, n_app, n2 = 20000, 3000, 20000
    n = n1 + n_app + n2
    t = np.arange(n) * ts
    fade = np.clip(np.minimum(t, 2.0 - t) / 0.2, 0.0, 1.0)
    xe = (2e-3 * np.sin(2 * np.pi * 1.3 * t) + 1e-3 * np.sin(2 * np.pi * 4.1 * t + 1)
          + 3e-4 * np.sin(2 * np.pi * 9.7 * t + 2))
    xe = np.where(t < 2.0, xe * (0.5 - 0.5 * np.cos(np.pi * fade)), 0.0)
    gap = 0.01
    xref = offset - 0.6 * gap + xe + np.clip((t - 2.0) / 0.3, 0.0, 1.0) * (0.6 * gap + 1e-3)
    fref = 4.0 * max(1.0, force_scale) + force_scale * (
        1.5 * np.sin(2 * np.pi * 3 * t) + np.sin(2 * np.pi * 17 * t + 1) + 0.5 * np.sin(2 * np.pi * 41 * t + 2))
    substeps = substeps or max(10, math.ceil(kclmb / (1e-3 * m) * ts / 0.2))
    r = simulate(loop, plant, Environment(k, d, position_m=offset),
                 Reference(kind="profile", profile_time_s=tuple(t), profile_force_n=tuple(fref)),
                 SimulationSettings(duration_s=n * ts, sample_time_s=ts, initial_gap_m=gap, substeps=substeps),
                 Sensor(encoder_resolution_m=quant, noise_std_m=noise, seed=seed), position_reference=xref)
    assert not r.diverged
    drawn = noise * np.random.default_rng(seed).standard_normal(n) if noise > 0 else 0.0  # as the kernel
    if lattice:
        y = r.position_m + drawn
        y = np.floor(y / quant + 0.5) * quant if quant > 0 else y
    else:
        y = np.floor(r.position_m / quant + 0.5) * quant if quant > 0 else r.position_m.copy()
        y = y + drawn
    log = log_from_arrays(r.time_s, y, r.current_a, contact=np.arange(n) >= r.contact_index)
    return log, np.array([m, kvsc, kclmb, d, k])


def closed_loop_values(res):
    return np.array([res.free["M_m"].value, res.free["k_vsc"].value, res.free["k_clmb"].value,
                     res.contact["D_env"].value, res.contact["K_env"].value])


def closed_loop_errors(v, truth):
    """Relative errors of ``[M, k_vsc, k_clmb, D_env, K_env]``; k_clmb = 0: in N."""
    return (v - truth) / np.where(truth > 0, truth, 1.0)


def test_position_noise_is_estimated_from_fourth_differences():
    from rfob_cli.identification.regressors import position_noise_std

    t = np.arange(40000) * 1e-4
    x = 5e-3 * np.sin(2 * np.pi * 1.3 * t)
    rng = np.random.default_rng(0)
    assert position_noise_std(x) < 1e-9                                 # smooth motion: no noise
    assert_allclose(position_noise_std(x + 1e-6 * rng.standard_normal(t.size)), 1e-6, rtol=0.03)
    q = 1e-6                                                            # quantisation: ~ q/sqrt(12)
    assert_allclose(position_noise_std(q * np.round(x / q)), q / math.sqrt(12), rtol=0.15)


def test_issue_11_reproducer_within_five_percent_at_the_default_options():
    # the reproducer of issue 11: 0.5 kg, 0.8 N Coulomb (v_s = 1 mm/s), D = 20 N s/m,
    # K = 2e4 N/m, 1 um of noise seen by the controller.  Was: D_env ~12x too high,
    # standard error 30-45x too small, "converged".  Measured now (rfob_cli.identification.identify,
    # "Coulomb friction under noise"): M +0.02 %, k_vsc -1.44 %, k_clmb +0.07 %, D_env -1.42 %,
    # K_env -0.07 %, every one within 1.7 standard errors (a 10.2 ms window, r = 0.142)
    log, truth = closed_loop_log(noise=1e-6)
    opt = IdentificationOptions(thrust_n_per_a=5.0, nominal_mass_kg=0.5)
    res = identify(log, opt)
    assert_allclose(res.position_noise_m, 1e-6, rtol=0.05)
    assert res.coulomb_velocity_window_used_s > 0.005 and 0.1 < res.coulomb_velocity_noise_ratio < 0.16
    assert_allclose(res.filter_warmup_s, 0.06, rtol=1e-9)
    v = closed_loop_values(res)
    err = closed_loop_errors(v, truth)
    assert np.all(np.abs(err[[0, 3, 4]]) <= 0.05) and np.all(np.abs(err[[1, 2]]) <= 0.10), err
    se = np.array([res.free["M_m"].std_error, res.free["k_vsc"].std_error, res.free["k_clmb"].std_error,
                   res.contact["D_env"].std_error, res.contact["K_env"].std_error])
    assert np.all(np.abs(v - truth) <= 3.0 * se), (v - truth) / se
    assert res.converged
    # the 2 ms cubic window without the noise correction (the defaults before): D_env
    # more than twice the truth, many standard errors off
    old = replace(opt, coulomb_window_from_noise=False, coulomb_velocity_order=3, coulomb_noise_correction=False)
    d = identify(log, old).contact["D_env"]
    assert d.value > 2.0 * truth[3] and (d.value - truth[3]) / d.std_error > 4


def test_filter_warm_up_removes_the_start_transient_of_the_noise(monkeypatch):
    # each segment's filter starts at rest, which turns the noise of its first samples
    # into a transient of ~1 N (1 um on the 0.5 kg plant) that decays as (lambda t)^2 e^(-lambda t);
    # with seed 3 it pulled M to -18 % (the forgetting memory is 1 s)
    import rfob_cli.identification.identify as ident

    log, truth = closed_loop_log(noise=1e-6, seed=3)
    opt = IdentificationOptions(thrust_n_per_a=5.0, nominal_mass_kg=0.5)
    assert_allclose(identify(log, opt).free["M_m"].value, truth[0], rtol=0.01)
    monkeypatch.setattr(ident, "FILTER_WARMUP", 0.0)
    assert abs(identify(log, opt).free["M_m"].value / truth[0] - 1.0) > 0.05


# Closed-loop grid at the default options (issue 11, item 1): every case within 5 %
# for M, D_env and K_env and within 10 % for k_vsc and k_clmb (k_clmb = 0: 0.01 N).
# Quantisation is a lattice here (Q(x + noise), as an encoder or an ADC logs it).
# Measured worst over these noise and lattice conditions, all four plants at Coulomb
# 0, 0.05, 0.8 and 1 N (Table I: 0 and 0.05), 2 seeds, 168 logs:
# M -0.25 %, K_env -0.12 %, D_env +2.95 %, k_vsc -1.44 %, k_clmb +0.45 %
# (README, "Coulomb friction and position noise").  Not in the grid, off target:
# Table I with a Coulomb friction of 0.8-1 N (k_clmb/v_s 400-500 times D_env) at 1 um
# of noise or quantisation, D_env +64 to +83 %.  Noise added to an already quantised
# position (lattice=False): test_closed_loop_logs_with_noise_added_after_the_quantiser.
PLANTS = {
    "issue11": dict(),                                                     # 0.5 kg, D 20, K 2e4
    "fast": dict(force_scale=3.0),
    "heavy": dict(m=2.0, kf=10.0, kvsc=4.0, d=50.0, k=5e4, force_scale=3.0),
    "table1": dict(m=0.025, kf=0.5, kvsc=0.3, d=2.0, k=6500.0),
}
NOISE_QUANT = [(0.0, 0.0), (1e-7, 0.0), (1e-6, 0.0), (0.0, 1e-6), (1e-7, 1e-6), (1e-6, 1e-6)]
CLOSED_LOOP_CASES = (
    [(p, kc, nq) for p in ("issue11", "fast", "heavy") for kc in (0.05, 1.0) for nq in NOISE_QUANT]
    + [(p, kc, (1e-6, 1e-6)) for p in ("issue11", "heavy") for kc in (0.0, 0.8)]
    + [("table1", kc, nq) for kc in (0.0, 0.05) for nq in NOISE_QUANT]
)


@pytest.mark.parametrize("plant, kclmb, noise_quant", CLOSED_LOOP_CASES)
def test_closed_loop_logs_with_coulomb_friction(plant, kclmb, noise_quant):
    noise, quant = noise_quant
    case = dict(PLANTS[plant], kclmb=kclmb)
    log, truth = closed_loop_log(noise=noise, quant=quant, lattice=True, **case)
    opt = IdentificationOptions(thrust_n_per_a=case.get("kf", 5.0), nominal_mass_kg=truth[0])
    err = closed_loop_errors(closed_loop_values(identify(log, opt)), truth)
    tol = np.array([0.05, 0.10, 0.10 if kclmb > 0 else 0.01, 0.05, 0.05])
    assert np.all(np.abs(err) <= tol), err


# Noise added after the quantiser (Q(x) + noise, lattice=False; the kernel's sensor
# model until its version 5): below 0.41 of a quantum the lattice is found from the positions
# (rfob_cli.identification.regressors.noisy_lattice), the window is sized for the
# staircase and sigma corrected for the white part only.  Before (window and
# correction for the fourth-difference estimate, which mixes the staircase into the
# noise): k_vsc -12 % (fast), -77 % (Table I, M +4.5 %), D_env +8 % (issue 11) at
# 0.1-0.3 um on a 1 um lattice, reported converged.  Measured now, seed 2: M within
# 0.2 %, k_vsc 1.6 %, k_clmb 0.1 %, K_env 0.2 %, D_env 2.6 %, except D_env of Table I
# with 1 N (+80 %, the off-target corner of the lattice grid), which is flagged.
NOISE_AFTER_QUANTISER_CASES = [(p, kc, s) for p in PLANTS for kc in (0.05, 1.0) for s in (1e-7, 3e-7, 1e-6)]
CLOSED_LOOP_SYMBOLS = ("M_m", "k_vsc", "k_clmb", "D_env", "K_env")


def assert_within_or_flagged(res, err, tol):
    """Each of ``[M, k_vsc, k_clmb, D_env, K_env]`` within its tolerance, or not
    converged with a warning that names it (never outside and converged)."""
    for i, sym in enumerate(CLOSED_LOOP_SYMBOLS):
        if abs(err[i]) <= tol[i]:
            continue
        p = (res.free if i < 3 else res.contact)[sym]
        said = [w for w in res.warnings if w.split(": ", 1)[-1].startswith(sym + " ")]
        assert not p.converged and said and not res.converged, (sym, err[i], p, res.warnings)


@pytest.mark.parametrize("plant, kclmb, noise", NOISE_AFTER_QUANTISER_CASES)
def test_closed_loop_logs_with_noise_added_after_the_quantiser(plant, kclmb, noise):
    case = dict(PLANTS[plant], kclmb=kclmb)
    log, truth = closed_loop_log(noise=noise, quant=1e-6, lattice=False, **case)
    res = identify(log, IdentificationOptions(thrust_n_per_a=case.get("kf", 5.0), nominal_mass_kg=truth[0]))
    if noise < 0.4e-6:   # the lattice and the noise about it, from the positions
        assert_allclose(res.position_quantum_m, 1e-6, rtol=1e-4)
        assert_allclose(res.position_noise_m, noise, rtol=0.05)
    else:                # noise of a quantum hides the lattice: a noisy log
        assert res.position_quantum_m == 0.0
        assert_allclose(res.position_noise_m, noise, rtol=0.05)
    err = closed_loop_errors(closed_loop_values(res), truth)
    assert_within_or_flagged(res, err, np.array([0.05, 0.10, 0.10, 0.05, 0.05]))
    if not (plant == "table1" and kclmb == 1.0):
        assert res.converged and np.all(np.abs(err) <= [0.05, 0.10, 0.10, 0.05, 0.05]), err


def test_noise_after_the_quantiser_taken_for_white_noise_was_a_silent_wrong_answer(monkeypatch):
    # without the lattice found under the noise, the window and the correction follow the
    # fourth-difference estimate (0.28 um for 0.1 um of noise on a 1 um lattice): k_vsc
    # -12 % (measured), "converged"
    import rfob_cli.identification.identify as ident

    case = dict(PLANTS["fast"], kclmb=1.0)
    log, truth = closed_loop_log(noise=1e-7, quant=1e-6, lattice=False, **case)
    opt = IdentificationOptions(thrust_n_per_a=5.0, nominal_mass_kg=truth[0])
    assert abs(closed_loop_errors(closed_loop_values(identify(log, opt)), truth)[1]) < 0.01
    monkeypatch.setattr(ident, "noisy_lattice", lambda *a, **k: (0.0, 0.0))
    res = identify(log, opt)
    assert closed_loop_errors(closed_loop_values(res), truth)[1] < -0.1 and res.free["k_vsc"].converged


@pytest.mark.xfail(strict=True, reason="not resolved: noise of half a quantum after the quantiser hides "
                   "the lattice (coherence 0.007 against a background of 0.006) but not its staircase")
def test_noise_of_half_a_quantum_after_the_quantiser_is_not_resolved():
    # issue-11 plant, 1 N, 0.5 um after a 1 um quantiser, seed 3: D_env +7.6 % (measured),
    # reported converged; with the window sized for the quantum +3.8 %
    case = dict(PLANTS["issue11"], kclmb=1.0)
    log, truth = closed_loop_log(noise=5e-7, quant=1e-6, lattice=False, seed=3, **case)
    res = identify(log, IdentificationOptions(thrust_n_per_a=5.0, nominal_mass_kg=0.5))
    assert res.position_quantum_m == 0.0
    err = closed_loop_errors(closed_loop_values(res), truth)
    assert_within_or_flagged(res, err, np.array([0.05, 0.10, 0.10, 0.05, 0.05]))


@pytest.mark.parametrize("q, s", [(1e-6, 1e-7), (1e-6, 3e-7), (1e-7, 2e-8)])
def test_a_lattice_under_noise_is_found_from_the_positions(q, s):
    from rfob_cli.identification.regressors import noisy_lattice, position_noise_std

    t, x, _, _, _ = synthetic_log()
    rng = np.random.default_rng(5)
    y = q * np.floor((x + 0.3 * q) / q + 0.5) + s * rng.standard_normal(x.size)  # an offset lattice
    s4 = position_noise_std(y)
    assert s4 > 1.2 * s                   # the staircase is in the fourth differences
    found_q, found_s = noisy_lattice(y, 1.5 * s4, 1.2 * s4)
    assert_allclose(found_q, q, rtol=1e-4)
    assert_allclose(found_s, s, rtol=0.05)


@pytest.mark.parametrize("kind", ["continuous 0.1 um", "continuous 1 um", "0.6 q on a lattice"])
def test_no_lattice_is_found_where_the_positions_show_none(kind):
    # continuous positions with white noise, and a lattice under noise of 0.6 of a quantum
    # (coherence exp(-2 pi^2 0.36) = 0.0008, below the background of 43000 samples: the
    # documented limit, about 0.4 q for a log of this length)
    from rfob_cli.identification.regressors import noisy_lattice, position_noise_std

    t, x, _, _, _ = synthetic_log()
    e = np.random.default_rng(6).standard_normal(x.size)
    y = {"continuous 0.1 um": x + 1e-7 * e, "continuous 1 um": x + 1e-6 * e,
         "0.6 q on a lattice": 1e-6 * np.round(x / 1e-6) + 6e-7 * e}[kind]
    s4 = position_noise_std(y)
    assert noisy_lattice(y, 1.5 * s4, 1.2 * s4) == (0.0, 0.0)


def coverage(estimates, std_errors, truth):
    """Share of the logs whose 95 % interval ``value +- 1.96 se`` holds the truth, per parameter."""
    return np.mean(np.abs(estimates - truth) <= 1.96 * std_errors, axis=0)


def all_values(res):
    return np.array([p.value for ph in (res.free, res.contact) for p in ph.parameters])


# Coverage of the reported standard errors (issue 11, item 2): the 95 % intervals of
# every parameter hold the truth in 85-99 % of seeded noisy logs.  Measured with
# these seeds (M, k_vsc, k_clmb, F_d, D_env, K_env, offset): the reference log
# 0.94 0.96 0.90 0.89 0.95 0.93 0.93, the closed-loop reproducer 0.92 0.96 0.94
# 0.90 0.92 0.92 0.94; over 200 seeds each 0.89-0.97.
def test_standard_errors_cover_the_truth_on_the_reference_log():
    # the closed-form reference log, 0.1 um of noise on a 0.1 um lattice, 100 seeds
    t, x, cur, contact, _ = synthetic_log()
    est, se = [], []
    for seed in range(100):
        xm = 1e-7 * np.round((x + 1e-7 * np.random.default_rng(seed).standard_normal(x.size)) / 1e-7)
        res = identify(log_from_arrays(t, xm, cur, contact=contact), REF_OPT)
        est.append(all_values(res))
        se.append(std_errors(res))
    cov = coverage(np.array(est), np.array(se), truth_vector())
    assert np.all((cov >= 0.85) & (cov <= 0.99)), cov


def test_standard_errors_cover_the_truth_on_the_closed_loop_reproducer():
    # the issue-11 plant and environment, 1 um of noise, 50 seeds; the contact offset
    # is -K x_env = 0 (the environment at x = 0), F_d = 0
    est, se = [], []
    for seed in range(100, 150):
        log, truth = closed_loop_log(noise=1e-6, seed=seed)
        res = identify(log, IdentificationOptions(thrust_n_per_a=5.0, nominal_mass_kg=0.5))
        est.append(all_values(res))
        se.append(std_errors(res))
    full = np.array([truth[0], truth[1], truth[2], 0.0, truth[3], truth[4], 0.0])
    cov = coverage(np.array(est), np.array(se), full)
    assert np.all((cov >= 0.85) & (cov <= 0.99)), cov


# Coverage on staircase logs (issue 11, item 2): the position Q(x + n), a 1 um quantiser
# with noise 0, 0.1 and 0.3 um before it -- less than half a quantum, so the error is the
# deterministic staircase, not white noise.  50 logs per case: the seed draws the noise
# and a sub-quantum offset of the wall and the motion (the encoder's zero), which with
# noise 0 is what changes the staircase; 100 sub-steps (the simulator's integration error,
# e.g. D_env -1.35 % on Table I with 10, is a bias no standard error describes).  Measured
# before the re-quantisation term (M, k_vsc, k_clmb, F_d, D_env, K_env, offset):
# issue 11  0: 1.00 0.66 0.66 1.00 0.96 1.00 1.00   0.1 um: 0.92 0.68 0.62 0.98 0.90 1.00 1.00
#         0.3 um: 0.94 0.80 0.76 0.96 0.82 0.92 0.96
# Table I   0: 0.84 1.00 1.00 1.00 1.00 0.00 0.00   0.1 um: 0.88 1.00 1.00 1.00 1.00 0.00 0.00
#         0.3 um: 0.92 0.96 0.92 0.96 1.00 0.00 0.00
# (Table I: K_env -0.013 %, 4-5 standard errors, a bias of the 10 ms window of sigma the
# staircase needs; the same with the simulator's true position).  Now (the staircase
# re-quantised, rfob_cli.identification.identify, "Convergence and uncertainty"):
# issue 11  0: 1.00 0.90 0.88 1.00 1.00 1.00 1.00   0.1 um: 0.94 1.00 1.00 1.00 1.00 1.00 1.00
#         0.3 um: 0.94 0.98 0.98 0.98 1.00 0.96 0.98
# Table I   0: 0.94 1.00 1.00 1.00 1.00 1.00 1.00   0.1 um: 0.90 1.00 1.00 1.00 1.00 1.00 1.00
#         0.3 um: 0.92 1.00 1.00 0.96 1.00 1.00 1.00
# and the RMS over the 50 logs of z = (estimate - truth)/(standard error), 1 for a standard
# error that means what it says, 0.5 for one twice the actual RMS error:
# issue 11  0: 0.63 1.14 1.19 0.61 0.76 0.37 0.25   0.1 um: 0.96 0.86 0.87 0.81 0.62 0.53 0.40
#         0.3 um: 1.11 0.84 0.82 0.93 0.56 0.93 0.87
# Table I   0: 1.20 0.25 0.27 0.23 0.10 1.24 1.23   0.1 um: 1.17 0.41 0.40 0.72 0.10 1.18 1.16
#         0.3 um: 1.05 0.78 0.81 0.93 0.18 1.11 1.10
# The intervals are not too narrow (coverage >= 0.85, asserted), but the upper end of the
# issue's 85-99 % is not met: STAIRCASE_OVER_WIDE lists the standard errors more than twice
# the actual RMS error (z < 0.5), up to 10x (Table I D_env; the causes measured are in the
# module docstring).  The first test pins that list -- a parameter that becomes over-wide,
# or one that stops being so, fails it -- and the second asserts the requirement, an
# expected failure (strict) in every case where the list is not empty.
STAIRCASE_PLANTS = {"issue11": dict(), "table1": dict(m=0.025, kf=0.5, kvsc=0.3, kclmb=0.05, d=2.0, k=6500.0)}
STAIRCASE_NOISES = (0.0, 1e-7, 3e-7)
STAIRCASE_SYMBOLS = ("M", "k_vsc", "k_clmb", "F_d", "D_env", "K_env", "offset")
STAIRCASE_OVER_WIDE = {("issue11", 0.0): {"K_env", "offset"}, ("issue11", 1e-7): {"offset"},
                       ("issue11", 3e-7): set(), ("table1", 0.0): {"k_vsc", "k_clmb", "F_d", "D_env"},
                       ("table1", 1e-7): {"k_vsc", "k_clmb", "D_env"}, ("table1", 3e-7): {"D_env"}}
_STAIRCASE_RUNS: dict = {}


def staircase_runs(plant, noise):
    """Estimates, standard errors, truths (50 logs x 7) and the converged flags (7) of a
    staircase case, computed once for the tests that read them (about 13 s a case)."""
    key = (plant, noise)
    if key not in _STAIRCASE_RUNS:
        case = STAIRCASE_PLANTS[plant]
        est, se, truth, conv = [], [], [], []
        for seed in range(1000, 1050):
            offset = ((seed - 1000) * 0.6180339887) % 1.0 * 1e-6   # spread over the quantum
            log, tr = closed_loop_log(noise=noise, quant=1e-6, lattice=True, seed=seed, offset=offset,
                                      substeps=100, **case)
            res = identify(log, IdentificationOptions(thrust_n_per_a=case.get("kf", 5.0), nominal_mass_kg=tr[0]))
            assert_allclose(res.position_quantum_m, 1e-6, rtol=1e-6)
            est.append(all_values(res))
            se.append(std_errors(res))
            truth.append([tr[0], tr[1], tr[2], 0.0, tr[3], tr[4], -tr[4] * offset])
            conv.append([p.converged for ph in (res.free, res.contact) for p in ph.parameters])
        _STAIRCASE_RUNS[key] = (np.array(est), np.array(se), np.array(truth), np.array(conv).all(axis=0))
    return _STAIRCASE_RUNS[key]


def rms_z(estimates, std_errors, truth):
    """RMS of ``(estimate - truth)/se`` over the logs, per parameter (1: calibrated)."""
    return np.sqrt(np.mean(((estimates - truth) / std_errors) ** 2, axis=0))


@pytest.mark.parametrize("plant", STAIRCASE_PLANTS)
@pytest.mark.parametrize("noise", STAIRCASE_NOISES)
def test_standard_errors_cover_the_truth_on_staircase_logs(plant, noise):
    est, se, truth, conv = staircase_runs(plant, noise)
    cov = coverage(est, se, truth)
    assert conv.all(), conv                       # well determined: every estimate converged
    assert np.all(cov[conv] >= 0.85), cov
    z = rms_z(est, se, truth)
    wide = {s for s, v in zip(STAIRCASE_SYMBOLS, z) if v < 0.5}
    assert wide == STAIRCASE_OVER_WIDE[(plant, noise)], (wide, z)   # the others at most twice too wide


@pytest.mark.parametrize("plant, noise", [
    pytest.param(p, n, marks=[pytest.mark.xfail(
        strict=True, raises=AssertionError,
        reason=f"not resolved: standard errors of {', '.join(sorted(STAIRCASE_OVER_WIDE[(p, n)]))} more than "
               "twice the actual RMS error")] if STAIRCASE_OVER_WIDE[(p, n)] else [])
    for p in STAIRCASE_PLANTS for n in STAIRCASE_NOISES])
def test_standard_errors_on_staircase_logs_are_not_too_wide(plant, noise):
    # the upper end of issue 11's 85-99 %: coverage 1.00 of one parameter in 50 logs is no
    # proof (0.95^50 = 7.7 % for a calibrated interval); the 350 intervals of a case pooled
    # at most 0.99, and every standard error at most twice the actual RMS error (z >= 0.5;
    # 1 +- 0.1 for a calibrated one over 50 Gaussian errors)
    est, se, truth, _ = staircase_runs(plant, noise)
    z = rms_z(est, se, truth)
    assert np.all(z >= 0.5), z
    assert coverage(est, se, truth).mean() <= 0.99, coverage(est, se, truth)


@pytest.mark.parametrize("drift, noise, determined", [(0.017, 0.0, True), (0.017, 1e-7, False),
                                                      (0.0155, 1e-7, True)])
def test_coulomb_friction_the_data_cannot_determine_is_reported_as_such(drift, noise, determined):
    # free motion drifting forward: the velocity never reverses (its least 3.8 mm/s at a drift
    # of 17 mm/s, 2.3 mm/s at 15.5 mm/s), so tanh(v/v_s) hardly moves and k_clmb is told from
    # F_d only by its last percent; with 0.1 um of noise the standard errors of both are
    # 36-62 N (measured), far beyond their size, and they are reported as not determined
    t = np.arange(20000) * TS
    x, v, a = multisine(t, [(1e-3, 1.0, 0.3), (3e-4, 3.7, 1.1)])
    x, v = x + drift * t, v + drift
    cur = (M * a + KVSC * v + KCLMB * np.tanh(v / VS) + FD) / KF
    xm = x + noise * np.random.default_rng(0).standard_normal(x.size)
    res = identify(log_from_arrays(t, xm, cur, contact=np.zeros(t.size, bool)), REF_OPT)
    for sym in ("k_clmb", "F_d"):
        p = res.free[sym]
        said = any(w.startswith(f"free: {sym} is not determined by the data") for w in res.warnings)
        assert said is (not determined) and p.converged is determined, (sym, p, res.warnings)
        assert (p.std_error <= abs(p.value)) is determined
    assert res.converged is determined


def test_a_contact_estimate_limited_by_the_velocity_window_is_not_converged():
    # Table I with 1 N of Coulomb friction (k_clmb/v_s 500 times D_env) at 1 um: the
    # 10 ms window the noise requires smooths the true velocity near reversals and
    # D_env comes out +80 % (measured), many standard errors off; a window 1.5x wider
    # moves it by more than 10 % of its value: reported as not converged, with why
    log, truth = closed_loop_log(m=0.025, kf=0.5, kvsc=0.3, kclmb=1.0, d=2.0, k=6500.0, noise=1e-6)
    res = identify(log, IdentificationOptions(thrust_n_per_a=0.5, nominal_mass_kg=0.025))
    d = res.contact["D_env"]
    assert d.value > 1.5 * truth[3] and not d.converged and not res.converged
    assert any(re.match(r"contact: D_env depends on the velocity window inside tanh\(x'/v_s\): [\d.]+ N s/m "
                        r"with 10.2 ms, [\d.]+ N s/m with 15.\d ms \([\d.]+ %, [\d.]+ standard errors\)", w)
               for w in res.warnings), res.warnings
    assert res.contact["K_env"].converged                     # K_env: within 0.2 %, not limited
    # the same plant with its own 0.05 N: D_env within 1.5 %, converged
    log, truth = closed_loop_log(m=0.025, kf=0.5, kvsc=0.3, kclmb=0.05, d=2.0, k=6500.0, noise=1e-6)
    res = identify(log, IdentificationOptions(thrust_n_per_a=0.5, nominal_mass_kg=0.025))
    assert_allclose(res.contact["D_env"].value, truth[3], rtol=0.015)
    assert res.converged and not any("depends on the velocity window" in w for w in res.warnings)


@pytest.mark.parametrize("total_s", [6.0, 12.0], ids=["3-s-hold", "9-s-hold"])
def test_a_staircase_log_that_ends_on_a_hold_keeps_its_residual_standard_errors(total_s):
    # free motion that stops smoothly at 3 s and holds on one encoder count: the last 2/(1 - mu) rows
    # (2 s) hold no motion, while the estimator remembers the motion before them.  The staircase's
    # covariance, computed on those rows alone, came out 1e72 times the estimate ("not determined")
    # with a 3 s hold and raised LinAlgError (a traceback) with 9 s; now it is not propagated, said
    t = np.arange(int(round(total_s / TS))) * TS
    stop = 3.0
    u = np.clip((t - (stop - 0.5)) / 0.5, 0.0, 1.0)
    tau = np.where(t < stop - 0.5, t, stop - 0.5 + 0.5 * (u - u ** 3 + u ** 4 / 2))
    d1 = np.where(t < stop - 0.5, 1.0, 1 - 3 * u ** 2 + 2 * u ** 3)
    d2 = np.where(t < stop - 0.5, 0.0, (-6 * u + 6 * u ** 2) / 0.5)
    comps = [(5e-3, 1.0, 0.3), (1e-3, 3.7, 1.1), (3e-4, 7.3, 2.0)]
    x = sum(a * np.sin(2 * np.pi * f * tau + p) for a, f, p in comps)
    xs = sum(a * 2 * np.pi * f * np.cos(2 * np.pi * f * tau + p) for a, f, p in comps)
    xss = sum(-a * (2 * np.pi * f) ** 2 * np.sin(2 * np.pi * f * tau + p) for a, f, p in comps)
    v, acc = xs * d1, xss * d1 ** 2 + xs * d2
    cur = (M * acc + KVSC * v + KCLMB * np.tanh(v / VS) + FD) / KF
    xm = 1e-6 * np.round(x / 1e-6)
    res = identify(log_from_arrays(t, xm, cur, contact=np.zeros(t.size, bool)), REF_OPT)
    said = [w for w in res.warnings if w.startswith("free: a staircase log, but the rows the forgetting factor keeps")]
    assert len(said) == 1, res.warnings
    for p in res.free.parameters:
        assert math.isfinite(p.std_error) and p.std_error <= abs(p.value), p
    assert_allclose([res.free["M_m"].value], [M], rtol=0.01)

"""The sampled-loop model (rfob_cli.analysis.sampled) against the simulation kernel it models.

Independent references: the kernel itself, linearised by central finite
differences of one sample (it is linear in force mode with bilateral contact,
no Coulomb friction and no saturation), and its simulated step response.
"""

import warnings
from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from rfob_cli import design
from rfob_cli.analysis.sampled import controller_matrices, sampled_loop
from rfob_cli.loop.discretization import METHODS, controller_coefficients
from rfob_cli.simulation import kernel as simkernel
from rfob_cli.simulation.run import Environment, SimulationSettings, kernel_parameters

TABLE_I = design(objective="paper").loop  # the reference loops of these tests: the paper's designs
FOAM = design(env="stiff-damping", mass=0.35, thrust=12.0, gv=2000.0, k_env=800.0, d_env=15.0, objective="paper").loop
STIFF = design(env="stiff", mass=0.35, thrust=12.0, gv=2000.0, k_env=3e4, eta=1.0, objective="paper").loop
SUBSTEPS = 10


def _variant(loop, method, delay, ts=1e-4):
    return replace(loop, velocity_discretization=method, dob_discretization=method,
                   rfob_discretization=method, delay_samples=delay, sample_time_s=ts)


def _kernel_jacobian(loop, delay, h_rel=1e-7):
    # one kernel sample, linearised by central differences over the states the model has
    env = Environment(loop.k_env_n_per_m, loop.d_env_n_s_per_m, contact="bilateral")
    st = SimulationSettings(duration_s=1.0, sample_time_s=loop.sample_time_s, substeps=SUBSTEPS)
    p = kernel_parameters(loop.plant(), env, loop, st)
    idx = [0, 1, 2, 3, 4, 5] + [7 + j for j in range(delay)]
    s0 = np.zeros(len(simkernel.STATE_NAMES))
    s0[6] = 1.0  # force control
    jac = np.zeros((len(idx), len(idx)))
    for col, j in enumerate(idx):
        h = h_rel * max(1.0, abs(s0[j]))
        sp, sm = s0.copy(), s0.copy()
        sp[j] += h
        sm[j] -= h
        a = simkernel.run_loop(p, sp, 1, np.zeros(1), record=()).state[idx]
        b = simkernel.run_loop(p, sm, 1, np.zeros(1), record=()).state[idx]
        jac[:, col] = (a - b) / (2 * h)
    return jac


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("delay", [0, 1, 3])
@pytest.mark.parametrize("name, loop", [("table1", TABLE_I), ("foam", FOAM), ("stiff", STIFF)])
def test_model_matrix_equals_the_linearised_kernel(name, loop, method, delay):
    # the model's state matrix (with the kernel's plant sub-steps) is the kernel's Jacobian
    v = _variant(loop, method, delay)
    s = sampled_loop(v, substeps=SUBSTEPS)
    jac = _kernel_jacobian(v, delay)
    scale = np.max(np.abs(s.a), axis=1, keepdims=True)
    assert_allclose(jac / scale, s.a / scale, rtol=0, atol=1e-6)
    # and so its poles are the kernel's
    assert_allclose(np.sort_complex(np.linalg.eigvals(jac)), np.sort_complex(np.array(s.poles_z)),
                    rtol=0, atol=1e-6)


@pytest.mark.parametrize("method", ["zoh", "tustin"])
def test_model_includes_the_slope_of_the_coulomb_model(method):
    # the RFOB's k_clmb tanh(v/v_s) enters the small-signal loop with slope k_clmb/v_s at rest: the
    # model is still the kernel's Jacobian there (differences small enough for tanh to be linear)
    v = replace(_variant(TABLE_I, method, 1), coulomb_friction_hat_n=0.01, viscous_friction_hat_n_s_per_m=0.05)
    s = sampled_loop(v, substeps=SUBSTEPS)
    jac = _kernel_jacobian(v, 1, h_rel=1e-11)
    scale = np.max(np.abs(s.a), axis=1, keepdims=True)
    assert_allclose(jac / scale, s.a / scale, rtol=0, atol=1e-5)
    # and a large Coulomb model (1 N against v_s = 1 mm/s: 1000 N s/m) destabilises it
    assert s.stable and not sampled_loop(replace(v, coulomb_friction_hat_n=1.0)).stable


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("delay", [0, 2])
def test_model_step_equals_the_simulated_step(method, delay):
    # a 1 N step in bilateral contact: the kernel's F_load trace is the model's step response
    v = _variant(TABLE_I, method, delay)
    env = Environment(v.k_env_n_per_m, v.d_env_n_s_per_m, contact="bilateral")
    st = SimulationSettings(duration_s=0.1, substeps=SUBSTEPS)
    from rfob_cli import simulate

    r = simulate(v, environment=env, settings=st)
    model = sampled_loop(v, substeps=SUBSTEPS).step(r.force_load_n.size)
    assert_allclose(r.force_load_n, model, rtol=0, atol=1e-9)


def test_exact_zoh_plant_and_substeps_agree_to_the_integrator_error():
    # the exact ZOH plant (the physics) and the kernel's 10 sub-steps give close poles
    exact = sampled_loop(TABLE_I)
    sub = sampled_loop(TABLE_I, substeps=SUBSTEPS)
    assert_allclose(np.sort_complex(np.array(exact.poles_z)), np.sort_complex(np.array(sub.poles_z)),
                    rtol=0, atol=2e-3)


def test_delay_margin_shrinks_by_one_sample_per_sample_of_delay():
    # a pure delay leaves |L| and so the crossover unchanged: each sample of delay costs one sample
    base = sampled_loop(_variant(TABLE_I, "zoh", 0)).margins
    for d in (1, 2, 3):
        m = sampled_loop(_variant(TABLE_I, "zoh", d)).margins
        assert_allclose(m.gain_crossover_rad_s, base.gain_crossover_rad_s, rtol=1e-9)
        assert_allclose(m.delay_margin_samples, base.delay_margin_samples - d, rtol=1e-9)


def test_delay_margin_predicts_instability():
    # the delay margin in samples, rounded up, is the delay at which the sampled loop goes unstable
    loop = _variant(TABLE_I, "zoh", 0, ts=5e-4)
    dm = sampled_loop(loop).margins.delay_margin_samples
    assert 0 < dm < 8
    below = int(np.floor(dm))
    assert sampled_loop(replace(loop, delay_samples=below)).stable
    assert not sampled_loop(replace(loop, delay_samples=below + 1)).stable


def test_dc_gain_is_one_for_every_method():
    for method in METHODS:
        assert_allclose(sampled_loop(_variant(FOAM, method, 1)).dc_gain, 1.0, rtol=1e-9)


def test_controller_matrices_follow_the_closed_form_current():
    # the feedthrough of Tustin enters I through den_force: check one column by hand
    co = controller_coefficients(_variant(TABLE_I, "tustin", 0))
    _, _, cc, dc = controller_matrices(co)
    # dI/dq_D = 1/den_force (F_dis0 = q_D + ...), dI/dF_ref = M_mn C_f/den_force
    assert_allclose(cc[0, 2], 1.0 / co.force_denominator_n_per_a, rtol=1e-14)
    assert_allclose(dc[0, 2], co.nominal_mass_kg * co.c_f_per_kg / co.force_denominator_n_per_a, rtol=1e-14)


def _reference_margins(ct, sys, ts):
    # python-control's exact evaluation of L(e^{jw Ts}) on a dense grid, crossings refined by scipy's
    # brentq on that evaluation (python-control's own stability_margins falls back to an interpolated
    # response on these 8-10 state loops with poles clustered near z = 1, off by up to 1e-2)
    from scipy.optimize import brentq

    def L(w):
        return complex(ct.frequency_response(sys, [w]).complex.ravel()[0])

    w = np.geomspace(1e-2, np.pi / ts * (1 - 1e-9), 20_001)
    Lw = ct.frequency_response(sys, w).complex.ravel()
    finite = np.isfinite(Lw) & (np.abs(Lw) < 1e12)

    def crossings(f):
        v = f(Lw)
        i = np.flatnonzero(finite[:-1] & finite[1:] & (np.sign(v[:-1]) != np.sign(v[1:])))
        return [brentq(lambda x: f(np.array([L(x)]))[0], w[j], w[j + 1], xtol=1e-300, rtol=1e-14) for j in i]

    wgc = crossings(lambda z: np.log(np.abs(z)))
    pms = [(x, (np.degrees(np.angle(L(x))) + 360) % 360 - 180) for x in wgc]
    wpc = [x for x in crossings(lambda z: z.imag) if L(x).real < 0 and abs(L(x).imag) < 1e-6 * abs(L(x))]
    gms = [(x, 1 / abs(L(x))) for x in wpc]
    pm = min(pms, key=lambda p: abs(p[1]))
    gm = min(gms, key=lambda p: abs(np.log(p[1])))
    return gm, pm, float(np.min(np.abs(1 + Lw[finite])))


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("delay", [0, 1])
@pytest.mark.parametrize("name, loop, ts", [("table1", TABLE_I, 1e-4), ("table1_ts5e-4", TABLE_I, 5e-4),
                                            ("foam", FOAM, 1e-4), ("stiff", STIFF, 1e-4)])
def test_force_loop_margins_equal_python_control(name, loop, ts, method, delay):
    # the margins of the sampled force loop (broken at the plant input), 32 loops, against python-control's
    # evaluation of the same open loop (see _reference_margins)
    ct = pytest.importorskip("control")
    s = sampled_loop(_variant(loop, method, delay, ts=ts))
    m = s.margins
    (wgm, gm), (wpm, pm), sm = _reference_margins(ct, ct.ss(*s.open_loop, s.sample_time_s), ts)
    assert_allclose([m.gain_margin, m.phase_crossover_rad_s], [gm, wgm], rtol=1e-6)
    assert_allclose([m.phase_margin_deg, m.gain_crossover_rad_s], [pm, wpm], rtol=1e-6)
    assert m.modulus_margin <= sm * (1 + 1e-9) and m.modulus_margin >= sm * (1 - 1e-4)  # grid min bounds it
    if name == "stiff":
        # K with no damping: the open loop has a pole pair on the unit circle at sqrt(K/M) = 292.77 rad/s,
        # through which |L| is infinite; that sign change of Im L is not a crossing (rejected by both)
        with np.errstate(divide="ignore", invalid="ignore"):  # the delay line's poles at z = 0
            open_poles = np.log(np.linalg.eigvals(s.open_loop[0]).astype(complex)) / ts
        assert np.min(np.abs(open_poles - 1j * np.sqrt(loop.k_env_n_per_m / loop.mass_kg))) < 1e-3


LOOPS_CONTINUOUS = [(n, replace(l, beta=b * l.alpha, g_rfob_rad_s=g * l.g_rfob_rad_s))
                    for n, l in (("table1", TABLE_I), ("foam", FOAM), ("stiff", STIFF))
                    for b in (0.8, 1.0, 1.5) for g in (0.5, 1.0)][:18]
LOOPS_CONTINUOUS += [("table1_cf_x3", replace(TABLE_I, c_f_per_kg=3 * TABLE_I.c_f_per_kg)),
                     ("foam_cf_x0.3", replace(FOAM, c_f_per_kg=0.3 * FOAM.c_f_per_kg))]


@pytest.mark.parametrize("name, loop", LOOPS_CONTINUOUS, ids=[n for n, _ in LOOPS_CONTINUOUS])
@pytest.mark.parametrize("ideal", [False, True])
def test_continuous_margins_close_the_block_diagram_and_equal_python_control(name, loop, ideal):
    # the open loop at the plant input, closed (I_in = I), is the block diagram's force loop; its margins
    # (40 continuous loops, with and without the velocity filter) against python-control to 1e-6
    ct = pytest.importorskip("control")
    from rfob_cli.analysis.sampled import continuous_margins
    from rfob_cli.loop.blockdiagram import force_loop, open_loop_at_plant_input

    ol = open_loop_at_plant_input(loop, ideal_velocity=ideal)
    # characteristic polynomials (not eigenvalues: the stiff design with eta = 1 has a triple pole, whose
    # eigenvalues are only determined to ~eps^(1/3))
    closed = np.poly(ol.A - ol.B @ ol.C)  # I_in = I = -y
    assert_allclose(closed, np.poly(force_loop(loop, ideal_velocity=ideal).A), rtol=1e-9)
    m = continuous_margins(loop, ideal_velocity=ideal)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gm, pm, sm, wpc, wgc, wms = ct.stability_margins(ct.ss(ol.A, ol.B, ol.C, ol.D))
    assert_allclose([m.phase_margin_deg, m.gain_crossover_rad_s], [pm, wgc], rtol=1e-6)
    if np.isfinite(sm) and np.isfinite(wms):
        assert m.modulus_margin <= sm * (1 + 1e-6)


@pytest.mark.parametrize("ts", [1e-300, 1e-8, 2.0, float("nan")])
def test_sample_time_outside_the_analysed_range_is_an_error(ts):
    from rfob_cli import ParameterError

    with pytest.raises(ParameterError, match="sample_time_s"):
        sampled_loop(replace(TABLE_I, sample_time_s=ts))


@pytest.mark.parametrize("method", ["zoh", "tustin"])
@pytest.mark.parametrize("delay", [0, 1, 2])
@pytest.mark.parametrize("name, loop", [("table1", TABLE_I), ("foam", FOAM), ("stiff", STIFF)])
def test_estimate_and_force_outputs_are_what_the_kernel_records(name, loop, delay, method):
    """The model's two outputs, ``F_load_hat`` (C_e, D_e) and ``F_load`` (C, D), against the kernel's own
    recorded traces of a linear run (bilateral contact from rest, no friction, no saturation): equal to
    rounding (the kernel is C, the model is matrices built from the update law)."""
    from rfob_cli.simulation.run import Reference, simulate

    lp = _variant(loop, method, delay)
    st = SimulationSettings(duration_s=0.3, sample_time_s=lp.sample_time_s, substeps=SUBSTEPS)
    env = Environment(lp.k_env_n_per_m, lp.d_env_n_s_per_m, contact="bilateral")
    for ref in (Reference(), Reference(kind="square", period_s=0.05, amplitude_n=2.0)):
        run = simulate(lp, lp.plant(), env, reference=ref, settings=st)
        model = sampled_loop(lp, substeps=SUBSTEPS)
        scale = ref.scale()
        assert_allclose(model.response(run.force_ref_n, estimate=True), run.force_load_hat_n, rtol=0,
                        atol=1e-9 * scale)
        assert_allclose(model.response(run.force_ref_n), run.force_load_n, rtol=0, atol=1e-9 * scale)


def test_estimate_matrices_are_the_law_evaluated():
    """``controller_matrices(estimate=True)`` adds the RFOB estimate's row and changes nothing else."""
    co = controller_coefficients(_variant(FOAM, "tustin", 0))
    base = controller_matrices(co)
    ext = controller_matrices(co, estimate=True)
    assert len(base) == 4 and len(ext) == 6
    for a, b in zip(base, ext):
        assert_allclose(a, b, rtol=0, atol=0)
    ce, de = ext[4:]
    assert ce.shape == (1, 4) and de.shape == (1, 3)

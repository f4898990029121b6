"""The C kernel and its pure-Python reference copy run the same loop."""

import ctypes
from dataclasses import replace
import importlib.machinery
import math
import warnings

import numpy as np
import pytest
from helpers import controller_loop
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from rfob_cli.simulation import kernel as simkernel
from rfob_cli.simulation.run import (Environment, Plant, Reference,
                                 Sensor, SimulationSettings, initial_state,
                                 kernel_parameters, simulate)

needs_c = pytest.mark.skipif(not simkernel.kernel_available(),
                             reason="C kernel _simkernel*.so not compiled")

PLANT = Plant(0.025, 0.5, viscous_friction_n_s_per_m=0.1,
              coulomb_friction_n=0.05)
TS_LOOP = 1e-4  # the loops' sample time (Loop default)
CTRL = controller_loop(PLANT, alpha=1.0, g_rad_s=342.90,
                              force_gain_per_kg=2.2901,
                              velocity_cutoff_rad_s=1000.0,
                              viscous_friction_hat_n_s_per_m=0.08,
                              coulomb_friction_hat_n=0.04)


def _compare(a, b, rtol=1e-12):
    assert a.n_done == b.n_done
    assert a.k_contact == b.k_contact
    assert a.reason == b.reason
    assert_allclose(a.impact_force, b.impact_force, rtol=rtol, atol=1e-300)
    for name in simkernel.OUTPUT_NAMES:
        x, y = a.outputs[name], b.outputs[name]
        scale = max(1.0, float(np.max(np.abs(y)))) if y.size else 1.0
        assert_allclose(x, y, rtol=rtol, atol=rtol * scale, err_msg=name)
    assert_allclose(a.state, b.state, rtol=rtol, atol=1e-15)


def _params(plant=PLANT, env=Environment(6500.0, 2.0), ctrl=CTRL,
            settings=SimulationSettings(sample_time_s=TS_LOOP, duration_s=0.2, initial_gap_m=1e-3),
            sensor=Sensor()):
    return (kernel_parameters(plant, env, ctrl, settings, 1.0, sensor),
            initial_state(env, settings), settings.n_samples)


@needs_c
def test_library_layout_matches_python():
    lib = ctypes.CDLL(str(simkernel.kernel_path()))
    assert lib.rfob_kernel_version() >= 1
    assert lib.rfob_param_count() == len(simkernel.PARAM_NAMES)
    assert lib.rfob_state_count() == len(simkernel.STATE_NAMES)
    assert lib.rfob_output_count() == len(simkernel.OUTPUT_NAMES)


@needs_c
def test_loader_finds_extension_suffix_name_in_package_dir():
    path = simkernel.kernel_path()
    assert path.parent.name == "simulation" and path.parent.parent.name == "rfob_cli"
    assert any(path.name == f"_simkernel{s}"
               for s in importlib.machinery.EXTENSION_SUFFIXES) or \
        path.name.startswith("_simkernel")


@needs_c
@pytest.mark.parametrize("case", ["approach_friction", "quantised_noisy",
                                  "saturated", "ideal_velocity",
                                  "bilateral_square"])
def test_c_equals_python_reference(case):
    env = Environment(6500.0, 2.0)
    ctrl = CTRL
    sensor = Sensor()
    st = SimulationSettings(sample_time_s=TS_LOOP, duration_s=0.15, initial_gap_m=1e-3)
    ref = np.ones(st.n_samples)
    noise = None
    if case == "quantised_noisy":
        sensor = Sensor(encoder_resolution_m=1e-7, noise_std_m=2e-8, seed=3)
        noise = np.random.default_rng(3).standard_normal(st.n_samples) * 2e-8
    elif case == "saturated":
        from dataclasses import replace
        ctrl = replace(CTRL, current_limit_a=0.6)
    elif case == "ideal_velocity":
        from dataclasses import replace
        ctrl = replace(CTRL, g_v_rad_s=math.inf)
    elif case == "bilateral_square":
        env = Environment(6500.0, 2.0, contact="bilateral")
        st = SimulationSettings(sample_time_s=TS_LOOP, duration_s=0.15)
        ref = Reference("square", period_s=0.04).sample(
            np.arange(st.n_samples) * st.sample_time_s)
    p, s0, n = _params(env=env, ctrl=ctrl, settings=st, sensor=sensor)
    c = simkernel.run_loop(p, s0, n, ref, noise, backend="c")
    py = simkernel.run_loop_python(p, s0, n, ref, noise)
    assert c.backend == "c" and py.backend == "python"
    _compare(c, py)


@needs_c
def test_c_equals_python_on_divergence():
    plant = Plant(3.02, 0.5)
    env = Environment(3e5, 1000.0, contact="bilateral")
    ctrl = controller_loop(plant, alpha=4.0, beta=2.0, g_rad_s=500.0,
                                  force_gain_per_kg=0.625)
    st = SimulationSettings(sample_time_s=TS_LOOP, duration_s=1.0)
    p, s0, n = _params(plant, env, ctrl, st)
    ref = np.ones(n)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        c = simkernel.run_loop(p, s0, n, ref, backend="c")
        py = simkernel.run_loop_python(p, s0, n, ref)
    assert c.reason != 0 and c.n_done < n
    # an exponentially growing solution amplifies rounding differences, so
    # compare where it is still moderate
    assert c.n_done == py.n_done and c.reason == py.reason
    k = int(0.8 * c.n_done)
    for name in ("F_load_hat", "x", "I"):
        a, b = c.outputs[name][:k], py.outputs[name][:k]
        assert_allclose(a, b, rtol=1e-9, atol=1e-9 * np.max(np.abs(b)))


def test_python_backend_used_when_requested():
    p, s0, n = _params(settings=SimulationSettings(sample_time_s=TS_LOOP, duration_s=0.01,
                                                   initial_gap_m=1e-3))
    run = simkernel.run_loop(p, s0, n, np.ones(n), backend="python")
    assert run.backend == "python"
    assert run.outputs["t"].shape == (n,)


@needs_c
def test_unrecorded_channels_are_skipped_and_results_unchanged():
    p, s0, n = _params()
    full = simkernel.run_loop(p, s0, n, np.ones(n))
    part = simkernel.run_loop(p, s0, n, np.ones(n), record=("F_load_hat",))
    assert set(part.outputs) == {"F_load_hat"}
    assert_allclose(part.outputs["F_load_hat"], full.outputs["F_load_hat"],
                    rtol=0, atol=0)


@needs_c
def test_state_continuation_equals_one_long_run():
    """Two calls chained through the returned state equal one call."""
    env = Environment(6500.0, 2.0, contact="bilateral")
    st = SimulationSettings(sample_time_s=TS_LOOP, duration_s=0.1)
    p, s0, n = _params(env=env, settings=st)
    ref = np.ones(n)
    one = simkernel.run_loop(p, s0, n, ref)
    a = simkernel.run_loop(p, s0, n // 2, ref[: n // 2])
    b = simkernel.run_loop(p, a.state, n - n // 2, ref[n // 2:])
    assert_allclose(np.concatenate([a.outputs["F_load_hat"],
                                    b.outputs["F_load_hat"]]),
                    one.outputs["F_load_hat"], rtol=0, atol=0)


def test_bad_array_shapes_raise():
    p, s0, n = _params()
    with pytest.raises(ValueError, match="ref"):
        simkernel.run_loop_python(p, s0, n, np.ones(n - 1))
    with pytest.raises(ValueError, match="params"):
        simkernel.run_loop_python(p[:-1], s0, n, np.ones(n))


@needs_c
def test_simulate_backends_agree():
    st = SimulationSettings(sample_time_s=TS_LOOP, duration_s=0.1, initial_gap_m=1e-3)
    a = simulate(CTRL, PLANT, Environment(6500.0, 2.0), settings=st,
                 backend="c")
    b = simulate(CTRL, PLANT, Environment(6500.0, 2.0), settings=st,
                 backend="python")
    assert_allclose(a.force_load_hat_n, b.force_load_hat_n, rtol=1e-12,
                    atol=1e-12)
    assert a.contact_index == b.contact_index
    assert_allclose(a.impact_force_n, b.impact_force_n, rtol=1e-12)


@needs_c
@pytest.mark.parametrize("m", [1, 2, 5])
def test_batch_is_bit_identical_to_single_runs(m):
    """rfob_run_batch interleaves runs in pairs; each run's arithmetic is
    that of rfob_run, including a partner that diverges mid-way."""
    st = SimulationSettings(sample_time_s=TS_LOOP, duration_s=0.3)
    env = Environment(3e5, 1000.0, contact="bilateral")
    heavy = Plant(3.02, 0.5, coulomb_friction_n=0.2)
    rows, states = [], []
    for i in range(m):
        beta = 2.0 if i % 3 == 1 else 4.0        # run 1 diverges
        ctrl = controller_loop(heavy, alpha=4.0, beta=beta,
                                      g_rad_s=500.0, force_gain_per_kg=0.625)
        plant = replace(heavy, mass_kg=3.02 * (1 + 0.05 * i))
        rows.append(kernel_parameters(plant, env, ctrl, st))
        states.append(initial_state(env, st))
    n = st.n_samples
    ref = np.ones(n)
    noises = np.random.default_rng(0).standard_normal((m, n)) * 1e-9
    batch = simkernel.run_batch(np.array(rows), np.array(states), n, ref,
                                noises)
    for i in range(m):
        one = simkernel.run_loop(rows[i], states[i], n, ref, noises[i])
        assert batch[i].n_done == one.n_done
        assert batch[i].reason == one.reason
        assert batch[i].impact_force == one.impact_force
        for name in simkernel.OUTPUT_NAMES:
            assert np.array_equal(batch[i].outputs[name], one.outputs[name])
        assert np.array_equal(batch[i].state, one.state)
    if m >= 2:
        assert batch[1].reason != 0 and batch[0].reason == 0


def test_batch_python_fallback_matches():
    st = SimulationSettings(sample_time_s=TS_LOOP, duration_s=0.02, initial_gap_m=1e-4)
    p, s0, n = _params(settings=st)
    runs = simkernel.run_batch(np.array([p, p]), np.array([s0, s0]), n,
                               np.ones(n), backend="python")
    assert [r.backend for r in runs] == ["python", "python"]
    assert np.array_equal(runs[0].outputs["F_load_hat"],
                          runs[1].outputs["F_load_hat"])


@needs_c
@settings(max_examples=30, deadline=None)
@given(mass=st.floats(0.01, 5.0), k_env=st.floats(100.0, 1e5),
       d_env=st.floats(0.0, 50.0), alpha=st.floats(0.3, 3.0),
       beta=st.floats(0.3, 3.0), g=st.floats(50.0, 2000.0),
       cf=st.floats(0.1, 20.0), coulomb=st.floats(0.0, 0.5),
       gap=st.sampled_from([0.0, 1e-4]),
       contact=st.sampled_from(["unilateral", "bilateral"]))
def test_c_equals_python_random_designs(mass, k_env, d_env, alpha, beta, g,
                                        cf, coulomb, gap, contact):
    plant = Plant(mass, 0.5, viscous_friction_n_s_per_m=0.05,
                  coulomb_friction_n=coulomb)
    env = Environment(k_env, d_env, contact=contact)
    ctrl = controller_loop(plant, alpha=alpha, beta=beta, g_rad_s=g,
                                  force_gain_per_kg=cf,
                                  velocity_cutoff_rad_s=2000.0,
                                  coulomb_friction_hat_n=0.5 * coulomb)
    sim_st = SimulationSettings(sample_time_s=TS_LOOP, duration_s=0.02, initial_gap_m=gap,
                                substeps=20)
    p, s0, n = _params(plant, env, ctrl, sim_st)
    ref = np.ones(n)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        c = simkernel.run_loop(p, s0, n, ref, backend="c")
        py = simkernel.run_loop_python(p, s0, n, ref)
    assert c.n_done == py.n_done and c.reason == py.reason
    if c.reason == 0:
        _compare(c, py, rtol=1e-10)


def test_fallback_without_compiled_kernel():
    """RFOB_NO_SIMKERNEL=1 hides the shared object: simulate() still runs,
    on the pure-Python loop."""
    import os
    import subprocess
    import sys
    code = ("from rfob_cli.simulation import kernel as simkernel; "
            "from rfob_cli.simulation.run import *; "
            "p = Plant(0.025, 0.5); "
            "from rfob_cli import Loop; "
            "c = Loop.from_gains(mass_kg=0.025, thrust_n_per_a=0.5, g_v_rad_s=1000.0, "
            "d_env_n_s_per_m=2.0, k_env_n_per_m=6500.0, g_dob_rad_s=342.9, c_f_per_kg=2.2901); "
            "r = simulate(c, p, Environment(6500.0, 2.0), "
            "settings=SimulationSettings(duration_s=0.01)); "
            "print(simkernel.kernel_available(), r.backend)")
    env = dict(os.environ, RFOB_NO_SIMKERNEL="1")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True,
                         text=True, env=env, check=True)
    assert out.stdout.split() == ["False", "python"]


# --------------------------------------------------------------------------
# kernel version 3: position reference, external force, F_d_hat
# --------------------------------------------------------------------------

def _v3_case(gap=5e-3, fext=0.0, fdh=0.0, excite=True, n=3000, imax=5.0):
    plant = Plant(3.02, 0.5, viscous_friction_n_s_per_m=4.0,
                  coulomb_friction_n=1.0, external_force_n=fext)
    ctrl = controller_loop(plant, alpha=2.0, g_rad_s=500.0,
                                  force_gain_per_kg=1.25,
                                  viscous_friction_hat_n_s_per_m=3.5,
                                  coulomb_friction_hat_n=0.8,
                                  current_limit_a=imax,
                                  disturbance_hat_n=fdh)
    env = Environment(2e4, 5.0)
    st = SimulationSettings(sample_time_s=TS_LOOP, duration_s=n * 1e-4, initial_gap_m=gap)
    p, s0, n = _params(plant, env, ctrl, st,
                       Sensor(encoder_resolution_m=1e-7))
    t = np.arange(n) * 1e-4
    # excitation away from the wall, then a 50 mm/s ramp through it
    xr = -gap + np.minimum(np.maximum(t - 0.1, 0.0) * 0.05, gap + 1e-3)
    if excite:
        xr = xr + 1e-3 * np.sin(2 * np.pi * 7.0 * t) * (t < 0.1)
    return p, s0, n, xr


@needs_c
def test_kernel_version_6_layout():
    lib = ctypes.CDLL(str(simkernel.kernel_path()))
    assert lib.rfob_kernel_version() >= simkernel.KERNEL_VERSION == 6
    # version 5's rfob_rls took other arguments: under its old name an older package would call it
    assert hasattr(lib, "rfob_rls_strided") and not hasattr(lib, "rfob_rls")
    assert simkernel.PARAM_NAMES[-10:-8] == ("F_ext", "Fd_hat")
    assert simkernel.PARAM_NAMES[-8:] == ("b0_D", "b1_D", "b0_R", "b1_R", "b_v", "den_force",
                                          "den_approach", "delay")
    assert lib.rfob_state_count() == len(simkernel.STATE_NAMES) == 7 + simkernel.MAX_DELAY


@needs_c
@pytest.mark.parametrize("fext, fdh", [(0.0, 0.0), (2.0, -1.9),
                                       (-1.0, 0.7)])
def test_c_equals_python_position_reference_and_forces(fext, fdh):
    p, s0, n, xr = _v3_case(fext=fext, fdh=fdh, n=4000)
    ref = np.full(n, 2.0)
    noise = np.random.default_rng(1).standard_normal(n) * 3e-8
    c = simkernel.run_loop(p, s0, n, ref, noise, backend="c",
                           position_ref=xr)
    py = simkernel.run_loop_python(p, s0, n, ref, noise, position_ref=xr)
    assert c.k_contact > 0 and c.reason == 0
    _compare(c, py)


def test_position_reference_is_tracked_and_defaults_unchanged():
    p, s0, n, xr = _v3_case(n=1000)
    ref = np.ones(n)
    # a constant reference equal to x_target reproduces the old kernel
    xt = p[simkernel.param_index("x_target")]
    a = simkernel.run_loop(p, s0, n, ref)
    b = simkernel.run_loop(p, s0, n, ref, position_ref=np.full(n, xt))
    for name in simkernel.OUTPUT_NAMES:
        assert np.array_equal(a.outputs[name], b.outputs[name]), name
    # an excitation is followed (PD, Table II gains): position moves
    c = simkernel.run_loop(p, s0, n, ref, position_ref=xr)
    assert c.k_contact == -1
    assert np.ptp(c.outputs["x"][:1000]) > 3e-4


def test_contact_detector_armed_only_when_reference_reaches_wall():
    """Started in contact under position control with a retreating
    reference, the loop stays in position control and leaves the wall."""
    p, _, n, _ = _v3_case(n=2000)
    s0 = np.array([5e-5, 0.0, 5e-5, 0.0, 0.0, 0.0, 0.0] + [0.0] * simkernel.MAX_DELAY)
    xr = np.full(n, -2e-3)
    run = simkernel.run_loop(p, s0, n, np.ones(n), position_ref=xr)
    assert run.k_contact == -1
    assert run.outputs["x"][-1] < -1e-3
    # with a reference past the wall the first sample switches
    run2 = simkernel.run_loop(p, s0, n, np.ones(n),
                              position_ref=np.full(n, 1e-3))
    assert run2.k_contact == 0


def test_external_force_and_disturbance_estimate_enter_as_documented():
    """Held at rest in free space under position control, the DOB cancels
    the external force (``K_F I = -F_ext``), the RFOB sees it as a
    negative load (``F_load_hat = -F_ext`` up to the friction-model
    mismatch) and ``F_d_hat`` is subtracted from it exactly (position
    control does not use ``F_load_hat``, so both runs are the same)."""
    fext = 5.0
    runs = []
    for fdh in (0.0, -fext):
        p, _, n, _ = _v3_case(fext=fext, fdh=fdh, n=4000, imax=50.0)
        s0 = np.array([-5e-3, 0.0, -5e-3, 0.0, 0.0, 0.0, 0.0] + [0.0] * simkernel.MAX_DELAY)
        run = simkernel.run_loop(p, s0, n, np.ones(n),
                                 position_ref=np.full(n, -5e-3))
        assert abs(run.outputs["x"][-1] + 5e-3) < 1e-6
        assert_allclose(0.5 * np.mean(run.outputs["I"][-1000:]), -fext,
                        atol=0.2)
        runs.append(run)
    assert_allclose(np.mean(runs[0].outputs["F_load_hat"][-1000:]), -fext,
                    atol=0.2)
    assert np.array_equal(runs[0].outputs["x"], runs[1].outputs["x"])
    assert_allclose(runs[1].outputs["F_load_hat"]
                    - runs[0].outputs["F_load_hat"], fext, rtol=0,
                    atol=1e-12)


@needs_c
def test_batch_with_position_reference_matches_single_runs():
    p, s0, n, xr = _v3_case(n=1500)
    ref = np.ones(n)
    batch = simkernel.run_batch(np.array([p, p, p]), np.array([s0] * 3), n,
                                ref, position_ref=xr)
    one = simkernel.run_loop(p, s0, n, ref, position_ref=xr)
    for r in batch:
        for name in simkernel.OUTPUT_NAMES:
            assert np.array_equal(r.outputs[name], one.outputs[name])


def test_position_reference_shape_checked():
    p, s0, n, _ = _v3_case(n=100)
    with pytest.raises(ValueError, match="position_ref"):
        simkernel.run_loop_python(p, s0, n, np.ones(n),
                                  position_ref=np.zeros(n - 1))


@needs_c
def test_lowpass_rows_equals_identification_lowpass():
    from rfob_cli.numerics.filters import lowpass
    x = np.random.default_rng(0).standard_normal((5000, 3))
    a = simkernel.lowpass_rows(x, 200.0, 1e-4, 3)
    b = lowpass(x, 200.0, 1e-4, 3, at_rest=True)
    assert_allclose(a, b, rtol=1e-11, atol=1e-13)
    c = simkernel.lowpass_rows(x, 200.0, 1e-4, 3, backend="python")
    assert_allclose(c, b, rtol=0, atol=0)


@needs_c
@pytest.mark.parametrize("n, cutoff, order", [(5000, 200.0, 3), (10, 200.0, 1), (70000, 50.0, 6),
                                              (1, 1e3, 2), (9000, 1.0, 3)])
def test_lowpass_block_rows_is_the_numpy_lowpass_bit_for_bit(n, cutoff, order):
    """The identification filter in C repeats numerics.filters.lowpass's
    block evaluation: the same numbers, not ~1e-13 off as the direct
    recursion of lowpass_rows."""
    from rfob_cli.numerics.filters import lowpass
    x = np.random.default_rng(n).standard_normal((n, 6)) * 10.0 ** np.arange(-3, 3)
    want = lowpass(x, cutoff, 1e-4, order, at_rest=True)
    assert simkernel.lowpass_block_rows(x, cutoff, 1e-4, order).tobytes() == want.tobytes()
    out = np.empty_like(x)
    assert simkernel.lowpass_block_rows(x, cutoff, 1e-4, order, out=out) is out
    assert out.tobytes() == want.tobytes()
    one = simkernel.lowpass_block_rows(x[:, 2], cutoff, 1e-4, order)
    assert one.tobytes() == lowpass(x[:, 2], cutoff, 1e-4, order, at_rest=True).tobytes()


@needs_c
@pytest.mark.parametrize("gaps, eol, last_eol", [(0.0, "\n", True), (0.02, "\n", True), (0.3, "\r\n", False),
                                               (0.0, "\r\n", True)])
def test_parse_csv_rows_in_two_threads_equals_one_call(monkeypatch, gaps, eol, last_eol):
    """A large body is read in two parts cut after a newline, by two threads:
    the rows, phases and line numbers of one call (blank and comment lines
    in either part included)."""
    rng = np.random.default_rng(int(gaps * 100))
    lines = []
    for k in range(3000):
        lines.append(f"{k * 1e-4:.10g},{rng.standard_normal():.10g},{'free' if k < 1700 else 'contact'},"
                     f"{rng.standard_normal():.6g}")
        if rng.random() < gaps:
            lines.append("" if rng.random() < 0.5 else "# note, with a comma")
    body = ("t,x,phase,current" + eol + eol.join(lines) + (eol if last_eol else "")).encode()
    start = body.index(b"\n") + 1
    kw = dict(sep=",", ncol=4, numeric_columns=[0, 1, 3], phase_column=2, first_line=2)
    monkeypatch.setattr(simkernel, "PARALLEL_CSV_BYTES", 1 << 40)
    one = simkernel.parse_csv_rows(body, start, **kw)
    monkeypatch.setattr(simkernel, "PARALLEL_CSV_BYTES", 1000)
    two = simkernel.parse_csv_rows(body, start, **kw)
    assert one[0].shape == (3, 3000) and one[2][0] == 2
    for a, b in zip(one, two):
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes()
    bad = body[:-40] + b"x" + body[-39:]  # a defect in the second part: not plain
    assert simkernel.parse_csv_rows(bad, start, **kw) is None


@needs_c
@pytest.mark.parametrize("a", [0.9999, 0.9, 0.5, 1.0, 1e-3])
@pytest.mark.parametrize("n", [1, 4095, 4097, 20000])
def test_recursive_filter_rows_is_recursive_filter_bit_for_bit(a, n):
    from rfob_cli.numerics.filters import recursive_filter
    x = np.random.default_rng(n).standard_normal(n)
    for y0 in (0.0, 2.5):
        assert simkernel.recursive_filter_rows(x, a, y0).tobytes() == recursive_filter(x, a, y0).tobytes()


@needs_c
@pytest.mark.parametrize("delay", [0, 1, 3, 8])
@pytest.mark.parametrize("method", ["zoh", "tustin", "backward-euler", "forward-euler"])
def test_c_equals_python_for_every_discretisation_and_delay(method, delay):
    # version 4: approach, contact, friction model, saturation and the delay line, both backends
    ctrl = replace(CTRL, velocity_discretization=method, dob_discretization=method,
                   rfob_discretization=method, delay_samples=delay, current_limit_a=0.4)
    p, s0, n = _params(ctrl=ctrl)
    ref = np.ones(n)
    c = simkernel.run_loop(p, s0, n, ref, backend="c")
    py = simkernel.run_loop_python(p, s0, n, ref)
    assert c.reason == 0 and c.k_contact > 0
    assert np.max(np.abs(c.outputs["I"])) == pytest.approx(0.4)  # the limit was reached
    _compare(c, py)


def test_delay_line_applies_the_current_late():
    # with delay d the plant sees the current of d samples earlier: the first d samples of a run from rest
    # in free space move nothing, then the motion is that of the undelayed run shifted by d samples
    # (the controller reads only the position, which is still the same until then)
    for d in (1, 4):
        base = replace(CTRL, delay_samples=0)
        st = SimulationSettings(sample_time_s=TS_LOOP, duration_s=0.02, initial_gap_m=1e-3)
        p0, s0, n = _params(ctrl=base, settings=st)
        pd, _, _ = _params(ctrl=replace(base, delay_samples=d), settings=st)
        a = simkernel.run_loop(p0, s0, n, np.ones(n))
        b = simkernel.run_loop(pd, s0, n, np.ones(n))
        assert np.all(b.outputs["x"][:d + 1] == s0[0])
        assert b.outputs["I"][0] == a.outputs["I"][0]  # the same first command, applied later
        assert b.outputs["x"][d + 1] == a.outputs["x"][1]


# ---------------------------------------------------------------- chunked kernel calls


def _runs_equal(a, b):
    # every field of two KernelRuns, to the bit
    for field in ("n_done", "k_contact", "reason", "impact_force", "impact_k", "bad_value", "nonfinite"):
        assert getattr(a, field) == getattr(b, field), field
    assert a.outputs.keys() == b.outputs.keys()
    for name in a.outputs:
        assert np.array_equal(a.outputs[name], b.outputs[name]), name
    assert np.array_equal(a.state, b.state)


def _chunk_cases():
    # (params, state, n, ref, noise, position_ref): contact mid-chunk, an impact
    # window that ends in a later chunk, noise, a position reference, a delay,
    # a run that diverges after several chunks
    ref = lambda n: np.minimum(np.arange(n) / 200.0, 1.0)  # noqa: E731  (a ramp: the offset matters)
    p, s0, n = _params()
    p[simkernel.param_index("impact_samples")] = 57.0
    yield "approach", p, s0, n, ref(n), None, None
    noise = np.random.default_rng(1).standard_normal(n) * 1e-8
    yield "noise", p, s0, n, ref(n), noise, None
    pv, sv, nv, xr = _v3_case()
    yield "position_ref", pv, sv, nv, ref(nv), None, xr
    pd, sd, nd = _params(ctrl=replace(CTRL, delay_samples=3))
    yield "delay", pd, sd, nd, ref(nd), None, None
    plant = Plant(3.02, 0.5)
    ctrl = controller_loop(plant, alpha=4.0, beta=2.0, g_rad_s=500.0, force_gain_per_kg=0.625)
    pz, sz, nz = _params(plant, Environment(3e5, 1000.0, contact="bilateral"), ctrl,
                         SimulationSettings(sample_time_s=TS_LOOP, duration_s=1.0))
    yield "diverges", pz, sz, nz, ref(nz), None, None


@needs_c
@pytest.mark.parametrize("case", list(_chunk_cases()), ids=lambda c: c[0])
def test_chunked_run_is_bit_identical_to_one_call(monkeypatch, case):
    """The kernel runs in chunks (so that a signal is handled between two);
    chunk boundaries must not show in any output, the contact sample, the
    impact peak or a divergence."""
    _, p, s0, n, ref, noise, xr = case
    monkeypatch.setattr(simkernel, "CHUNK_SUBSTEPS", 10 ** 15)
    one = simkernel.run_loop(p, s0, n, ref, noise, position_ref=xr, backend="c")
    substeps = int(p[simkernel.param_index("substeps")])
    monkeypatch.setattr(simkernel, "CHUNK_SUBSTEPS", 37 * substeps)  # 37-sample chunks
    assert one.n_done > 3 * 37
    chunked = simkernel.run_loop(p, s0, n, ref, noise, position_ref=xr, backend="c")
    _runs_equal(chunked, one)
    if case[0] == "diverges":
        assert one.reason != 0
    else:
        assert one.k_contact > 37  # the contact falls in a later chunk


@needs_c
def test_chunked_batch_is_bit_identical(monkeypatch):
    """Runs of a batch that touch the wall at different samples read the
    reference from different places: chunked, each still gets its own."""
    env = Environment(3e5, 1000.0, contact="bilateral")
    st = SimulationSettings(sample_time_s=TS_LOOP, duration_s=0.3, initial_gap_m=2e-4)
    heavy = Plant(3.02, 0.5, coulomb_friction_n=0.2)
    rows = []
    for i in range(5):
        ctrl = controller_loop(heavy, alpha=4.0, beta=2.0 if i == 1 else 4.0,  # run 1 diverges
                               g_rad_s=500.0, force_gain_per_kg=0.625)
        rows.append(kernel_parameters(replace(heavy, mass_kg=3.02 * (1 + 0.3 * i)), env, ctrl, st))
    P = np.array(rows)
    S = np.array([initial_state(env, replace(st, initial_gap_m=1e-4 * (1 + i))) for i in range(5)])
    n = st.n_samples
    ref = np.minimum(np.arange(n) / 300.0, 1.0)
    monkeypatch.setattr(simkernel, "CHUNK_SUBSTEPS", 10 ** 15)
    whole = simkernel.run_batch(P, S, n, ref)
    monkeypatch.setattr(simkernel, "CHUNK_SUBSTEPS", 41 * st.substeps)
    chunked = simkernel.run_batch(P, S, n, ref)
    assert len({r.k_contact for r in whole}) > 2  # the runs are at different places of the reference
    assert whole[1].reason != 0 and whole[0].reason == 0
    for a, b in zip(chunked, whole):
        _runs_equal(a, b)

"""The exported C controller, compiled, equals the simulated loop sample by sample.

The harness (tests/export_harness.py) closes the compiled ``rfob_ctrl.c``
around the simulation kernel's plant; its current commands must equal
``rfob_cli.simulate``'s to 1e-12 relative in double precision (float32: the
bound below), for every discretisation, with and without friction, approach
and contact, current limit and computation delay.
"""

from dataclasses import replace

import numpy as np
import pytest
from export_harness import Case, compiler, in_ci, run_c
from numpy.testing import assert_allclose

import rfob_cli
from rfob_cli import Environment, Plant, Reference, design, export_controller, render_c
from rfob_cli.export.c_source import c_literal

if compiler() is None:
    if in_ci():
        raise RuntimeError("no C compiler found: CI must compile the exported controller")
    pytest.skip("no C compiler on this machine: the exported C is not compiled here", allow_module_level=True)

TABLE_I = design(objective="paper").loop  # the reference loops of these tests: the paper's designs
MOTOR = design(env="stiff-damping", mass=0.35, thrust=12.0, gv=2000.0, k_env=800.0, d_env=15.0, eta=1.0, objective="paper").loop

CASES = [
    # contact from the first sample, no friction: the paper's loop
    Case("contact", TABLE_I, TABLE_I.plant(), Environment(6500.0, 2.0)),
    # 1 mm approach under position control, friction in plant and model, current limit (active at impact)
    Case("approach_friction", replace(TABLE_I, viscous_friction_hat_n_s_per_m=0.08, coulomb_friction_hat_n=0.04,
                                      current_limit_a=0.5),
         Plant(0.025, 0.5, viscous_friction_n_s_per_m=0.1, coulomb_friction_n=0.05),
         Environment(6500.0, 2.0), gap_m=1e-3, duration_s=0.25),
    # the 0.35 kg / 12 N/A motor on foam, a true mass 10 % off, a square-wave reference
    Case("motor_square", MOTOR, Plant(0.385, 12.0, coulomb_friction_n=0.3), Environment(800.0, 15.0),
         gap_m=5e-4, duration_s=0.3, reference=Reference(kind="square", amplitude_n=2.0, period_s=0.1)),
]
METHODS = ["zoh", "tustin", "backward-euler", "forward-euler", "velocity=tustin,dob=backward-euler,rfob=forward-euler"]
# float32 controller against the double-precision simulation, max |dI| / max |I|: measured worst
# 2.2e-5 (approach with friction, Tustin, delay 1); the bound keeps a factor ~4.5
FLOAT32_RTOL = 1e-4


def _relative(a, b):
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


@pytest.mark.parametrize("delay", [0, 2])
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_compiled_c_equals_simulation(case, method, delay, tmp_path):
    c = case.with_method(method, delay)
    sim = c.simulate()
    assert not sim.diverged
    if case.gap_m:
        assert sim.contact_index > 0  # the approach ran, then force control
    e = export_controller(c.loop)
    assert e.ok, e.reasons
    out = run_c(c, render_c(e), tmp_path)
    assert out.shape[0] == sim.current_a.size
    # double precision: the same arithmetic, to 1e-12 relative (measured: bit-identical)
    assert _relative(out[:, 0], sim.current_a) <= 1e-12
    assert _relative(out[:, 1], sim.force_load_hat_n) <= 1e-12
    assert _relative(out[:, 2], sim.force_dis_hat_n) <= 1e-12


@pytest.mark.parametrize("method", ["zoh", "tustin"])
@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_float32_build_stays_within_the_stated_bound(case, method, tmp_path):
    c = case.with_method(method, 1)
    sim = c.simulate()
    e = export_controller(c.loop, precision="float32")
    assert e.ok and e.sampled_float32 is not None and e.sampled_float32.stable
    sources = render_c(e)
    assert "typedef float rfob_real;" in sources["rfob_ctrl.h"]
    out = run_c(c, sources, tmp_path)
    err = _relative(out[:, 0], sim.current_a)
    assert 0 < err <= FLOAT32_RTOL  # float32 does round (err > 0), within the bound


def test_literals_read_back_exactly():
    for x in (0.1, 1e-4, 342.9, 2.0, 1 / 3, 1e-300, 6.02e23):
        assert float(c_literal(x)) == x
    assert c_literal(2.0) == "2.0"
    assert c_literal(0.1, "float32") == "0.10000000149011612f"


def test_sources_are_dependency_free_c99(tmp_path):
    sources = render_c(export_controller(replace(TABLE_I, current_limit_a=2.0, coulomb_friction_hat_n=0.1)))
    c = sources["rfob_ctrl.c"]
    includes = [line for line in c.splitlines() if line.startswith("#include")]
    assert includes == ["#include <math.h>", '#include "rfob_ctrl.h"']
    assert "if (I > RFOB_I_MAX)" in c and "tanh(vh" in c  # saturation and friction compensation are in
    plain = render_c(export_controller(TABLE_I))["rfob_ctrl.c"]
    assert "if (I > RFOB_I_MAX)" not in plain and "tanh(vh" not in plain  # and out when the design has none
    assert "Fig. 4" in c and "Fig. 1" in c and "eq. (41)" in c  # the comments cite the paper


def test_forward_euler_is_refused_where_zoh_runs():
    e = export_controller(replace(TABLE_I, sample_time_s=2.5e-3, velocity_discretization="forward-euler"))
    assert not e.ok
    assert any("forward Euler needs g_v Ts < 2" in r for r in e.reasons)
    assert rfob_cli.export_controller(replace(TABLE_I, sample_time_s=2.5e-3)).ok  # zoh runs there


@pytest.mark.parametrize("method", ["zoh", "tustin", "forward-euler"])
def test_compiled_c_equals_the_kernel_beyond_the_simulation_limit(method, tmp_path):
    # rfob simulate refuses g Ts > 0.5 (its fidelity limit); the export does not: at g_v Ts = 1 (the
    # 0.35 kg motor at Ts = 0.5 ms) the compiled C still equals the kernel it shares its coefficients with
    from rfob_cli.simulation import kernel
    from rfob_cli.simulation.run import SimulationSettings, initial_state, kernel_parameters

    case = replace(CASES[2], loop=replace(MOTOR, sample_time_s=5e-4)).with_method(method, 1)
    assert case.loop.g_v_rad_s * case.loop.sample_time_s == 1.0
    st = SimulationSettings(duration_s=case.duration_s, sample_time_s=5e-4, substeps=case.substeps,
                            initial_gap_m=case.gap_m)
    p = kernel_parameters(case.plant, case.environment, case.loop, st, case.reference.scale())
    ref = case.reference_samples()
    run = kernel.run_loop(p, initial_state(case.environment, st), ref.size, ref)
    assert run.reason == 0 and run.k_contact > 0
    e = export_controller(case.loop)
    assert e.ok, e.reasons
    out = run_c(case, render_c(e), tmp_path)
    assert _relative(out[:, 0], run.outputs["I"]) <= 1e-12


def test_float32_export_refuses_numbers_beyond_float32():
    with pytest.raises(rfob_cli.ParameterError, match="current_limit_a: 1e\\+39 is invalid: allowed <= 1e\\+30"):
        export_controller(replace(TABLE_I, current_limit_a=1e39), precision="float32")
    assert export_controller(replace(TABLE_I, current_limit_a=1e39)).ok  # a double holds it

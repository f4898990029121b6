"""Export the Table I controller and run the exported Python class in closed loop.

Writes ``rfob_ctrl.py`` (the pure-Python controller) and ``rfob_ctrl.md``
(the design-review page) for Tustin observers with one sample of
computation delay, then drives a 25 g motor on the Fig. 7 environment with
the exported class, sample by sample, and compares its current commands
with ``rfob_cli.simulate`` of the same loop (the plant integrated as the
simulation does: 10 semi-implicit Euler sub-steps per sample).
"""

from __future__ import annotations

import importlib.util
import math
from dataclasses import replace

from _common import output_path

import rfob_cli as rfob


def main() -> None:
    loop = replace(rfob.design().loop, dob_discretization="tustin", rfob_discretization="tustin",
                   delay_samples=1)
    e = rfob.export_controller(loop)
    print("\n".join(f"{f.severity}: {f.message}" for f in e.findings) or "no findings")
    m = e.sampled.margins
    print(f"sampled loop: stable {e.sampled.stable}, gain margin {m.gain_margin:.3g}, "
          f"phase margin {m.phase_margin_deg:.3g} deg, delay margin {m.delay_margin_samples:.3g} samples")
    py = output_path("rfob_ctrl.py")
    py.write_text(rfob.render_python(e))
    output_path("rfob_ctrl.md").write_text(rfob.render_markdown(e))
    print(f"wrote {py} and {py.with_suffix('.md')}")

    spec = importlib.util.spec_from_file_location("rfob_ctrl", py)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    ctrl = module.RfobController(0.0)

    # the closed loop: contact from the first sample, a 1 N step, the current applied one sample late
    plant, env = loop.plant(), loop.environment()
    sim = rfob.simulate(loop, settings=rfob.SimulationSettings(duration_s=0.1))
    ts, n_sub = loop.sample_time_s, 10
    h = ts / n_sub
    x = v = 0.0
    late = 0.0
    worst = 0.0
    for k, i_sim in enumerate(sim.current_a):
        i = ctrl.step(x, 1.0)
        worst = max(worst, abs(i - i_sim))
        applied, late = late, i
        u = plant.thrust_coefficient_n_per_a * applied
        for _ in range(n_sub):
            f_load = 0.0 if x < 0 else max(env.damping_n_s_per_m * v + env.stiffness_n_per_m * x, 0.0)
            v = v + h / plant.mass_kg * (u - f_load)
            x = x + h * v
    scale = max(abs(c) for c in sim.current_a)
    print(f"exported class against rfob simulate over {sim.current_a.size} samples: "
          f"max |dI| = {worst:.3g} A ({worst / scale:.3g} of max |I|)")
    assert math.isfinite(worst) and worst <= 1e-12 * scale


if __name__ == "__main__":
    main()

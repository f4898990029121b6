"""Fig. 8: the design over the environment stiffness (alpha = 1).

Table I (M = 0.025 kg, g_v = 1000 rad/s), D_env = 2 N s/m; K_env 10..1e6
N/m log-spaced.  The stiff and stiff-damping designs are swept
(rfob_cli.synthesis.sweep, vectorised); the damping design does not depend on K_env
and is drawn as a line (alpha*g = g_v/2 = 500 rad/s, as the paper says).
Prints the numbers at a few K_env; writes fig8_sweep.png.

    python examples/fig8_sweep.py [OUTPUT_DIR]
"""

import numpy as np
from _common import output_path, table

from rfob_cli.synthesis.rules import design, make_inputs
from rfob_cli.plots.analysis import plot_sweep
from rfob_cli.synthesis.sweep import env_range, sweep

SHOW = [10.0, 100.0, 1e3, 6500.0, 1e4, 1e5, 1e6]


def main() -> None:
    k = np.unique(np.concatenate([env_range(10.0, 1e6, 400), SHOW]))
    # Fig. 8 is the paper's rules (objective paper); rfob's default objective (fast) is another curve
    stiff = sweep("stiff", k, objective="paper")
    sd = sweep("stiff-damping", k, objective="paper")
    damping = design(make_inputs("damping", objective="paper"))
    print(f"damping (any K_env): alpha*g = {damping.loop.alpha_g_rad_s:.6g} rad/s (g_v/2 = 500), C_f = {damping.loop.c_f_per_kg:.5g} 1/kg, "
          f"xi = {damping.xi:g}, w_n = {damping.wn:.5g} rad/s")
    for name, r in (("stiff", stiff), ("stiff-damping", sd)):
        rows = []
        for kv in SHOW:
            i = int(np.flatnonzero(k == kv)[0])
            rows.append([kv, r.alpha_g[i], r.c_f[i], r.xi[i], r.wn[i], r.p[i], r.eta[i],
                         ", ".join(f"{z.real:.4g}{z.imag:+.4g}j" for z in r.poles[i] if np.isfinite(z)),
                         "yes" if r.feasible[i] else "no"])
        print(f"\n{name} (fallback to the scalar design at {r.n_fallback} of {k.size} points)")
        print(table(["K_env [N/m]", "alpha*g", "C_f", "xi", "w_n", "p", "eta", "poles [rad/s]", "feasible"], rows))
    path = plot_sweep([stiff, sd], output_path("fig8_sweep.png"), references=[damping])
    print(f"\nwrote {path}")


if __name__ == "__main__":
    main()

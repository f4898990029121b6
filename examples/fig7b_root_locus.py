"""Fig. 7(b): root loci over C_f with imperfect identification, eq. (8).

g_DOB = 100 rad/s and g_RFOB = 1000 rad/s (the caption), alpha = 1 and beta
as listed; Table I plant, K_env = 6500 N/m, D_env = 2 N s/m, ideal velocity
(the paper's eq. (8)).  Prints the critical force gain, the open loop's
right-half-plane zeros and their cause (alpha > beta, Sec. III); writes
fig7b_root_locus.png.

    python examples/fig7b_root_locus.py [OUTPUT_DIR]
"""

import numpy as np
from _common import output_path, table

from rfob_cli.plots.analysis import plot_root_locus
from rfob_cli.analysis.stability import analyze_stability, make_loop_inputs

ALPHA = 1.0
BETAS = [0.5, 1.0, 2.0]
C_F = np.geomspace(0.1, 1e4, 500)


def main() -> None:
    rows, reports = [], []
    for beta in BETAS:
        rep = analyze_stability(
            make_loop_inputs(alpha=ALPHA, beta=beta, g_dob=100.0, g_rfob=1000.0, ideal_velocity=True), C_F
        )
        reports.append(rep)
        crit = rep.critical_c_f
        rhp = ", ".join(f"{z.real:.4g}{z.imag:+.4g}j" for z in rep.rhp_zeros) or "none"
        rows.append([ALPHA, beta, "inf" if crit is None else crit, rep.relative_degree, rhp,
                     ", ".join(rep.rhp_zero_causes) or "-"])
    print("Fig. 7(b): g_DOB = 100, g_RFOB = 1000 rad/s, ideal velocity (eq. (8))")
    print(table(["alpha", "beta", "critical C_f [1/kg]", "rel. degree", "RHP zeros [rad/s]", "cause"], rows))
    path = plot_root_locus(reports, output_path("fig7b_root_locus.png"), xlim=(-2500, 1000), ylim=(-1500, 1500),
                           title="Fig. 7(b): root loci over C_f, g_DOB = 100, g_RFOB = 1000 rad/s, eq. (8)")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()

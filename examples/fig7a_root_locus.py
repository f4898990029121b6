"""Fig. 7(a): root loci over C_f with perfect identification (alpha = beta), eq. (9).

Table I (M = 0.025 kg, K_F = 0.5 N/A), K_env = 6500 N/m, D_env = 2 N s/m,
ideal velocity (the paper's eq. (9)); g_DOB = 500 rad/s and g_RFOB, alpha
as listed.  Prints the critical force gain and the critical loop gain
C_f*alpha of each loop (the paper: stability improves with alpha and
g_RFOB), and the same with the velocity filter g_v = 1000 rad/s in the
loop; writes fig7a_root_locus.png.

    python examples/fig7a_root_locus.py [OUTPUT_DIR]
"""

import numpy as np
from _common import output_path, table

from rfob_cli.plots.analysis import plot_root_locus
from rfob_cli.analysis.stability import analyze_stability, make_loop_inputs

CASES = [  # (alpha, g_DOB, g_RFOB)
    (1.0, 500.0, 500.0),
    (1.0, 500.0, 1000.0),
    (2.0, 500.0, 500.0),
    (2.0, 500.0, 1000.0),
]
C_F = np.geomspace(0.1, 1e4, 500)


def main() -> None:
    rows, reports = [], []
    for alpha, gd, gr in CASES:
        rep = analyze_stability(make_loop_inputs(alpha=alpha, g_dob=gd, g_rfob=gr, ideal_velocity=True), C_F)
        gv = analyze_stability(make_loop_inputs(alpha=alpha, g_dob=gd, g_rfob=gr), C_F[:2])
        reports.append(rep)
        crit = rep.critical_c_f
        rows.append([alpha, gd, gr, "inf" if crit is None else crit,
                     "inf" if crit is None else crit * alpha,
                     "-" if rep.critical.crossing_frequency is None else rep.critical.crossing_frequency,
                     "inf" if gv.critical_c_f is None else gv.critical_c_f])
    print("Fig. 7(a): alpha = beta, ideal velocity (eq. (9)), K_env = 6500 N/m, D_env = 2 N s/m")
    print(table(["alpha", "g_DOB", "g_RFOB", "critical C_f [1/kg]", "C_f*alpha", "crossing w [rad/s]",
                 "critical C_f with g_v"], rows))
    path = plot_root_locus(reports, output_path("fig7a_root_locus.png"), xlim=(-1500, 300), ylim=(-1200, 1200),
                           title="Fig. 7(a): root loci over C_f, alpha = beta, eq. (9)")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()

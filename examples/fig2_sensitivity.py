"""Fig. 2: sensitivity and co-sensitivity of the DOB for several alpha*g_DOB.

Table I: g_v = 1000 rad/s, alpha = 1.  Prints eq. (4)'s xi, whether (5)
holds, the peaks (closed forms of rfob_cli.analysis.sensitivity) and the
co-sensitivity bandwidth; writes fig2_sensitivity.png.

    python examples/fig2_sensitivity.py [OUTPUT_DIR]
"""

from _common import output_path, table

from rfob_cli.plots.analysis import plot_sensitivity
from rfob_cli.analysis.sensitivity import sensitivity_family

ALPHA_G = [100.0, 250.0, 500.0, 750.0, 1000.0]  # rad/s; 500 = g_v/2, the bound (5)


def main() -> None:
    results = sensitivity_family(ALPHA_G, alpha=1.0, gv=1000.0)
    rows = [
        [r.alpha_g, r.xi, "yes" if r.bound_5_holds else "NO", r.sensitivity_peak_db,
         r.sensitivity_peak_frequency, r.cosensitivity_peak_db, r.cosensitivity_peak_frequency,
         r.cosensitivity_bandwidth]
        for r in results
    ]
    print("Fig. 2: DOB with g_v = 1000 rad/s (eq. (2)-(5))")
    print(table(["alpha*g_DOB [rad/s]", "xi (4)", "(5) holds", "S peak [dB]", "at [rad/s]",
                 "T peak [dB]", "at [rad/s]", "T -3 dB [rad/s]"], rows))
    path = plot_sensitivity(results, output_path("fig2_sensitivity.png"))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()

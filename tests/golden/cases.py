"""The golden cases: every command on a fixed set of inputs.

Each case is ``(name, argv, files)``: ``argv`` is what follows ``rfob``;
``files`` names the output files the command writes (``{tmp}`` is replaced
by a scratch directory).  ``capture.py`` ran them at commit 311ccd9 (schema
version 1) and stored what they printed in ``v1/``; ``tests/test_golden.py``
runs them on the current code and compares every number.
"""

CASES = [
    # design: Table I, each environment, reference cases of docs/paper-notes.md, a 0.35 kg motor
    ("design_default", ["design", "--json"], []),
    ("design_damping", ["design", "--env", "damping", "--json"], []),
    ("design_stiff", ["design", "--env", "stiff", "--json"], []),
    ("design_sd_xi04", ["design", "--xi", "0.4", "--eta", "0.1", "--json"], []),
    ("design_xi09", ["design", "--xi", "0.9", "--json"], []),
    ("design_foam", ["design", "--mass", "0.35", "--thrust", "12", "--gv", "2000",
                     "--k-env", "800", "--d-env", "15", "--json"], []),
    ("design_stiff_035", ["design", "--env", "stiff", "--mass", "0.35", "--thrust", "12",
                          "--gv", "2000", "--k-env", "3e4", "--json"], []),
    ("design_very_stiff", ["design", "--env", "stiff", "--k-env", "1e9", "--json"], []),
    # no design exists (the loop is null in schema 2); captured later from 0.1.0
    ("design_none", ["design", "--env", "stiff", "--k-env", "1e10", "--mass", "1e-4", "--gv", "1", "--json"], []),
    # check-bounds: a design, the paper's Fig. 11(b) and 11(c)
    ("check_default", ["check-bounds", "--alpha-g", "342.9", "--c-f", "2.2901", "--json"], []),
    ("check_fig11b", ["check-bounds", "--mass", "3.02", "--alpha", "2", "--beta", "2",
                      "--g-dob", "500", "--c-f", "1.25", "--json"], []),
    ("check_fig11c", ["check-bounds", "--mass", "3.02", "--alpha", "4", "--beta", "2",
                      "--g-dob", "500", "--c-f", "0.625", "--json"], []),
    ("check_split", ["check-bounds", "--alpha", "2", "--g-dob", "250", "--g-rfob", "400",
                     "--beta", "2.5", "--c-f", "2", "--json"], []),
    # stability, sensitivity, sweep
    ("stability_default", ["stability", "--json"], []),
    ("stability_ideal", ["stability", "--ideal-velocity", "--g-dob", "500", "--c-f", "3", "--json"], []),
    ("stability_vary_beta", ["stability", "--vary", "beta", "--range", "0.5:2", "--points", "7",
                             "--json"], []),
    ("sensitivity_default", ["sensitivity", "--json"], []),
    ("sensitivity_family", ["sensitivity", "--g-dob", "100,500", "--json"], []),
    ("sweep_stiff", ["sweep", "--env", "stiff", "--points", "25", "--json"], []),
    ("sweep_sd_k", ["sweep", "--points", "25", "--json", "--csv", "{tmp}/sweep.csv"], ["sweep.csv"]),
    ("sweep_sd_d", ["sweep", "--d-env", "0.5:50", "--points", "9", "--json"], []),
    ("sweep_damping", ["sweep", "--env", "damping", "--points", "9", "--json"], []),
    # simulate: Table I, a gap run, beta != alpha, friction and noise, a Monte Carlo, CSV
    ("simulate_default", ["simulate", "--duration", "0.5", "--json", "--csv", "{tmp}/sim.csv"],
     ["sim.csv"]),
    ("simulate_gap", ["simulate", "--gap", "1e-3", "--duration", "0.6", "--coulomb", "0.2",
                      "--json"], []),
    ("simulate_beta", ["simulate", "--k-env", "1000", "--d-env", "20", "--beta", "0.1",
                       "--duration", "0.5", "--json"], []),
    ("simulate_noise", ["simulate", "--duration", "0.4", "--noise-std", "1e-7", "--seed", "3",
                        "--viscous", "0.5", "--coulomb", "0.05", "--json"], []),
    ("simulate_damping", ["simulate", "--env", "damping", "--duration", "0.3", "--json"], []),
    ("simulate_mc", ["simulate", "--runs", "12", "--mass-tol", "0.2", "--k-env-range", "1e3:1e5",
                     "--duration", "0.3", "--seed", "7", "--json"], []),
    # identify the closed-form log of write_log (free motion, then contact)
    ("identify_log", ["identify", "{tmp}/log.csv", "--thrust", "0.5", "--nominal-mass", "0.025",
                      "--current-hold", "sampled", "--redesign", "--json", "--csv", "{tmp}/traces.csv"],
     ["traces.csv"]),
    # adapt: the default (horizontal) scenario, and the vertical one
    ("adapt_horizontal", ["adapt", "--json"], []),
    ("adapt_vertical", ["adapt", "--scenario", "vertical", "--json", "--csv", "{tmp}/adapt.csv"],
     ["adapt.csv"]),
]



def write_log(path):
    """The log ``identify_log`` reads: the suite's closed-form synthetic log."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from helpers import synthetic_log

    t, x, cur, contact, f_load = synthetic_log()
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("t,x,current,phase,force\n")
        for row in zip(t.tolist(), x.tolist(), cur.tolist(), contact.tolist(), f_load.tolist()):
            fh.write(f"{row[0]!r},{row[1]!r},{row[2]!r},{'contact' if row[3] else 'free'},{row[4]!r}\n")

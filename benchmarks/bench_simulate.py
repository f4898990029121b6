"""Speed of the sampled-data simulation loop (`rfob simulate` core) against
baselines measured in the same run.

Run:  python benchmarks/bench_simulate.py [--repeat 7] [--quick]

Cases (medians of ``--repeat`` runs unless noted):

1. One 15 s run, Ts = 0.1 ms (150,000 samples), N = 10 sub-steps, Coulomb
   friction on, 1 mm approach, unilateral contact (reference design,
   M = 0.025 kg, alpha g = 342.9, C_f = 2.2901, g_v = 1000):
   a. ``simulate()`` in-process (C kernel through ctypes, plus array set-up);
   b. ``run_loop()`` alone (the ctypes call);
   c. a standalone C ``main`` (gcc -O2) that includes ``_simkernel.c`` and
      times ``rfob_run`` itself: "a C implementation of the same loop";
   d. the pure-Python reference loop (``run_loop_python``);
   e. python-control ``input_output_response`` of the same discrete system
      (a ``NonlinearIOSystem`` with ``dt = Ts`` whose update is one sample of
      the loop), on 1/10 of the horizon and scaled x10; skipped with a
      message when ``control`` is not installed.
2. Batch: ``monte_carlo`` of 1000 runs x 1 s (10 million samples), mass
   +-20 %, K_env log-uniform in [3000, 20000] N/m, on 2 threads and on 1,
   with friction off and on (k_clmb uniform in [0, 0.05] N).
3. The eq. (28) model response (numpy-only) on 150,000 samples.

Ratios are printed against the standalone C main (1c) and the
single-thread batch.  Timings depend on the machine and on what else runs on
it: compare ratios, not absolute numbers, and tests never assert timings.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
sys.path.insert(0, str(__import__('pathlib').Path(__file__).resolve().parent.parent / 'tests'))
from helpers import controller_loop  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
try:  # the installed package (with its compiled kernels), else this checkout (numpy fallbacks only)
    import rfob_cli  # noqa: F401
except ImportError:
    sys.path.insert(0, str(ROOT))

from rfob_cli.simulation import kernel as simkernel  # noqa: E402
from rfob_cli.simulation.montecarlo import MonteCarloSpec, monte_carlo  # noqa: E402
from rfob_cli.simulation.run import (  # noqa: E402
    ClosedLoopModel, Environment, Plant, Reference,
    SimulationSettings, initial_state, kernel_parameters, model_response,
    simulate)

PLANT_F = Plant(0.025, 0.5, viscous_friction_n_s_per_m=0.1,
                coulomb_friction_n=0.05)
PLANT_0 = Plant(0.025, 0.5)
ENV = Environment(6500.0, 2.0)


def ctrl_for(plant):
    return controller_loop(plant, alpha=1.0, g_rad_s=342.90,
                                  force_gain_per_kg=2.2901,
                                  velocity_cutoff_rad_s=1000.0)


def median_time(fn, repeat):
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), ts


C_MAIN = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "SIMKERNEL"
static double now(void) {
    struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}
static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}
int main(int argc, char **argv) {
    double p[P_COUNT], s0[S_COUNT];
    FILE *f = fopen(argv[1], "rb");
    if (!f || fread(p, sizeof(double), P_COUNT, f) != P_COUNT) return 2;
    if (fread(s0, sizeof(double), S_COUNT, f) != S_COUNT) return 2;
    fclose(f);
    long n = atol(argv[2]);
    int rep = atoi(argv[3]);
    double *ref = malloc(sizeof(double) * n);
    for (long i = 0; i < n; ++i) ref[i] = 1.0;
    double *buf = malloc(sizeof(double) * n * O_COUNT);
    double *outs[O_COUNT];
    for (int i = 0; i < O_COUNT; ++i) outs[i] = buf + (long)i * n;
    double info[I_COUNT], *tt = malloc(sizeof(double) * rep), chk = 0;
    for (int r = 0; r < rep; ++r) {
        double s[S_COUNT];
        for (int i = 0; i < S_COUNT; ++i) s[i] = s0[i];
        double t0 = now();
        rfob_run(p, s, n, ref, NULL, NULL, outs, info);
        tt[r] = now() - t0;
        chk += outs[O_FHAT][n - 1];
    }
    qsort(tt, rep, sizeof(double), cmp);
    printf("%.9g %.17g %.0f\n", tt[rep / 2], chk / rep, info[0]);
    return 0;
}
"""


def bench_c_main(params, s0, n, repeat):
    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        return None, "no C compiler found: standalone C baseline skipped"
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "main.c"
        src.write_text(C_MAIN.replace(
            "SIMKERNEL", str(ROOT / "rfob_cli" / "_simkernel.c")))
        exe = Path(tmp) / "bench"
        r = subprocess.run([gcc, "-O2", str(src), "-o", str(exe), "-lm"],
                           capture_output=True, text=True)
        if r.returncode:
            return None, f"gcc failed: {r.stderr.strip()[:200]}"
        pfile = Path(tmp) / "p.bin"
        np.concatenate([params, s0]).astype(np.float64).tofile(pfile)
        out = subprocess.run([str(exe), str(pfile), str(n), str(repeat)],
                             capture_output=True, text=True, check=True)
        t, last, ndone = out.stdout.split()
        return (float(t), float(last)), None


def python_control_case(params, s0, n, ts):
    """Same discrete system as a python-control NonlinearIOSystem."""
    try:
        import control  # noqa: F401
    except ImportError:
        return None, ("python-control not installed (pip install control): "
                      "baseline 1e skipped")
    import control as ct

    def updfcn(t, x, u, prm):
        run = simkernel.run_loop_python(params, x, 1, np.atleast_1d(u),
                                        record=())
        return run.state

    def outfcn(t, x, u, prm):
        return x[:2]

    sysd = ct.NonlinearIOSystem(updfcn, outfcn, inputs=1, outputs=2,
                                states=len(simkernel.STATE_NAMES), dt=ts)
    tgrid = np.arange(n) * ts
    t0 = time.perf_counter()
    resp = ct.input_output_response(sysd, tgrid, np.ones(n), X0=s0)
    dt = time.perf_counter() - t0
    return (dt, resp), None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--quick", action="store_true",
                    help="fewer repeats, 200-run batch")
    args = ap.parse_args()
    rep = 3 if args.quick else args.repeat
    n_batch = 200 if args.quick else 1000
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}, "
          f"cpus {os.cpu_count()}, C kernel: "
          f"{simkernel.kernel_path() or 'NOT FOUND (Python fallback)'}")

    # ---------------------------------------------------------------- 1
    st = SimulationSettings(duration_s=15.0, initial_gap_m=1e-3, sample_time_s=1e-4)  # the loops' Ts
    ctrl = ctrl_for(PLANT_F)
    n = st.n_samples
    params = kernel_parameters(PLANT_F, ENV, ctrl, st)
    s0 = initial_state(ENV, st)
    ref = Reference().sample(np.arange(n) * st.sample_time_s)
    print(f"\n1. one 15 s run: {n} samples x {st.substeps} sub-steps, "
          "Coulomb friction on, approach + contact")
    rows = []
    t_sim, _ = median_time(lambda: simulate(ctrl, PLANT_F, ENV, settings=st),
                           rep)
    rows.append(("a. simulate() in-process", t_sim))
    t_run, _ = median_time(lambda: simkernel.run_loop(params, s0, n, ref),
                           rep)
    rows.append(("b. run_loop() ctypes call", t_run))
    cres, msg = bench_c_main(params, s0, n, max(rep, 5))
    t_c = None
    if cres is None:
        print("   " + msg)
    else:
        t_c, last = cres
        rows.append(("c. standalone C main (gcc -O2)", t_c))
        fh = simkernel.run_loop(params, s0, n, ref).outputs["F_load_hat"]
        assert math.isclose(fh[-1], last, rel_tol=1e-12), (fh[-1], last)
    prep = max(1, rep // 3)
    t_py, _ = median_time(
        lambda: simkernel.run_loop_python(params, s0, n, ref), prep)
    rows.append((f"d. pure-Python loop (median of {prep})", t_py))
    pc, msg = python_control_case(params, s0, n // 10, st.sample_time_s)
    if pc is None:
        print("   " + msg)
    else:
        dt, resp = pc
        short = simkernel.run_loop(params, s0, n // 10, ref[: n // 10])
        dev = float(np.max(np.abs(resp.outputs[0] - short.outputs["x"])))
        rows.append(("e. python-control input_output_response "
                     f"(1/10 horizon x10; |dx| {dev:.1e} m)", 10 * dt))
    base = t_c if t_c is not None else t_run
    for name, t in rows:
        print(f"   {name:<62s} {t:9.4f} s  {t / base:8.2f}x")

    # ---------------------------------------------------------------- 2
    print(f"\n2. batch: {n_batch} runs x 1 s ({n_batch * 10000:,} samples), "
          "mass +-20 %, K log-uniform [3e3, 2e4]")
    stb = SimulationSettings(duration_s=1.0)
    brep = 1 if args.quick else 3
    for fric in (False, True):
        plant = PLANT_F if fric else PLANT_0
        spec = MonteCarloSpec(n_runs=n_batch, seed=1, mass_tolerance=0.2,
                              stiffness_range_n_per_m=(3000.0, 20000.0),
                              coulomb_range_n=(0.0, 0.05) if fric else None)
        res = {}
        for workers in (2, 1):
            ts_ = []
            for _ in range(brep):
                c0 = time.process_time()
                t0 = time.perf_counter()
                out = monte_carlo(ctrl_for(plant), spec, plant, ENV,
                                  settings=stb, workers=workers)
                ts_.append((time.perf_counter() - t0,
                            time.process_time() - c0))
            wall = statistics.median(t for t, _ in ts_)
            cpu = statistics.median(c for _, c in ts_)
            res[workers] = wall
            print(f"   friction {'on ' if fric else 'off'} workers={workers}:"
                  f" wall {wall:7.3f} s (cpu {cpu:6.2f} s), "
                  f"{out.samples_simulated / wall / 1e6:6.2f} M samples/s, "
                  f"validated {out.fraction_validated:.3f}, worst overshoot "
                  f"{out.worst_overshoot_percent:.3g} %")
        print(f"   friction {'on ' if fric else 'off'} speed-up 2 vs 1 "
              f"thread: {res[1] / res[2]:.2f}x")

    # ---------------------------------------------------------------- 3
    model = ClosedLoopModel(0.025, 342.90, 2.2901, 2.0, 6500.0)
    t_m, _ = median_time(lambda: model_response(model, ref, 1e-4), rep)
    print(f"\n3. eq. (28) model response, {n} samples (numpy only): "
          f"{t_m:.4f} s")


if __name__ == "__main__":
    main()

"""Speed of the ``rfob adapt`` engine on its default 15 s scenario (issue 4).

Run:  python benchmarks/bench_adapt.py [--repeat 5] [--no-process]

The default scenario (:func:`rfob_cli.adaptive.engine.scenario_horizontal`) is
150,000 samples at Ts = 0.1 ms with 10 plant sub-steps, identification on
every sample, an adaptive run and the fixed-design run for the comparison
(:func:`rfob_cli.adaptive.engine.run_comparison`; with and without the
per-sample estimate traces of both runs, which are computed lazily).

Prints the median of ``--repeat`` in-process runs (after one warm-up, and
the first, cold call separately) and the median whole-process wall time of
``python -c "run_comparison()"`` next to ``python -c "import numpy"``.
Target: whole ``rfob adapt`` <= 1 s on a 2-core machine, so the in-process
engine must stay well under ~0.6 s.  Keep repeats small: the machine is
shared.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
try:  # the installed package (with its compiled kernels), else this checkout (numpy fallbacks only)
    import rfob_cli  # noqa: F401
except ImportError:
    sys.path.insert(0, str(ROOT))


def _process(code: str, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT,
                       env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-process", action="store_true")
    args = ap.parse_args()

    t0 = time.perf_counter()
    from rfob_cli import adaptive, simkernel  # noqa: E402
    t_imp = time.perf_counter() - t0
    t0 = time.perf_counter()
    a, f, c = adaptive.run_comparison()
    cold = time.perf_counter() - t0
    times = {"run_comparison": [], "run_comparison + traces": [],
             "run_adaptive": [], "run_fixed": []}
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        adaptive.run_comparison()
        times["run_comparison"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        ra, rf, _ = adaptive.run_comparison()
        ra.estimates, rf.estimates  # noqa: B018 (lazy traces)
        times["run_comparison + traces"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        adaptive.run_adaptive()
        times["run_adaptive"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        adaptive.run_fixed()
        times["run_fixed"].append(time.perf_counter() - t0)
    print(f"kernel: {'C' if simkernel.kernel_available() else 'Python'}; "
          f"{a.time_s.size} samples; kernel calls {a.kernel_calls} + "
          f"{f.kernel_calls}")
    print(f"import rfob_cli.adaptive.engine        {t_imp:7.3f} s")
    print(f"run_comparison, first call      {cold:7.3f} s")
    for k, v in times.items():
        print(f"{k:<32}{statistics.median(v):7.3f} s (median of "
              f"{len(v)})")
    print("comparison:", {k: round(v, 4) if isinstance(v, float) else v
                          for k, v in c.as_dict()["adaptive"].items()})
    print("            ", {k: round(v, 4) if isinstance(v, float) else v
                           for k, v in c.as_dict()["fixed"].items()})
    if not args.no_process:
        r = max(1, min(args.repeat, 3))
        base = _process("import numpy", r)
        whole = _process("from rfob_cli.adaptive.engine import run_comparison; "
                         "run_comparison()", r)
        whole_t = _process("from rfob_cli.adaptive.engine import run_comparison; "
                           "a, f, c = run_comparison(); "
                           "a.estimates; f.estimates", r)
        print(f"process: python -c 'import numpy'         {base:7.3f} s")
        print(f"process: import + run_comparison()         {whole:7.3f} s")
        print(f"process: ... + estimate traces            {whole_t:7.3f} s")


if __name__ == "__main__":
    main()

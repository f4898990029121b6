"""Speed of the vectorised environment sweep (`rfob sweep` core) and of `rfob sweep --json`.

Run:  python benchmarks/bench_sweep.py [--points 1000000] [--repeat 5] [--quick] [--whole-process]

Targets: 1,000,000 environments in at most 1 s in-process with the paper's rules
(issue 5, ``objective="paper"``) and in at most 2 s with the default objective (issue 9,
``fast``: solved at anchors, interpolated between them, verified); ``rfob sweep --points 1e6
--json`` in at most 5 s whole process and 500 MB peak (issue 12, item 3).

In-process cases (``sweep()``, median of ``--repeat`` runs, Table I fixed inputs, values
log-spaced over 10..1e6):

1. stiff-damping, K_env swept (Rule A for xi+ < 1, Rule B at xi = 1 above);
2. stiff-damping, D_env swept (mostly Rule B at xi = 1);
3. stiff, K_env swept;
4. damping, D_env swept;
5. the scalar ``design()`` on 50 points, extrapolated to ``--points`` (what a Python loop over
   design() would take).

Each line prints the median, the points that fell back to the scalar design, the ratio to
its target and, for the fast objective, the ratio to the paper objective's median of the
same case in this run (the baseline).

``--whole-process``: ``rfob sweep --points N --json > file`` (the installed ``rfob``), both
objectives, median wall time and peak resident memory (``/usr/bin/time -v`` when present,
else ``getrusage`` of the children), against ``python -c "import typer, rich, numpy"``
measured in the same run.

Timings depend on the machine and on what else runs on it (``os.getloadavg()`` is printed);
tests never assert timings.
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
try:  # the installed package (with its compiled kernels), else this checkout (numpy fallbacks only)
    import rfob_cli  # noqa: F401
except ImportError:
    sys.path.insert(0, str(ROOT))

from rfob_cli.synthesis.rules import design, make_inputs  # noqa: E402
from rfob_cli.synthesis.sweep import env_range, sweep  # noqa: E402

CASES = (
    ("stiff-damping", "k_env"),
    ("stiff-damping", "d_env"),
    ("stiff", "k_env"),
    ("damping", "d_env"),
)


def in_process(points: int, repeat: int) -> None:
    values = env_range(10.0, 1e6, points)
    sweep("stiff-damping", values[:1000])  # warm up imports and caches
    from rfob_cli.numerics import native

    print(f"{points} environments, log-spaced 10..1e6; median of {repeat} runs; load {os.getloadavg()[0]:.2f}; "
          f"rfob_cli from {Path(native.__file__).parents[1]}, design kernel "
          f"{'loaded' if native.available() else 'NOT loaded (numpy fallback)'}")
    paper: dict = {}
    for objective, target in (("paper", 1.0), ("fast", 2.0)):
        for env, variable in CASES:
            times = []
            for _ in range(repeat):
                t0 = time.perf_counter()
                result = sweep(env, values, variable=variable, objective=objective)
                times.append(time.perf_counter() - t0)
            med = statistics.median(times)
            paper.setdefault((env, variable), med)
            base = f"   vs paper {med / paper[(env, variable)]:6.2f}x" if objective != "paper" else ""
            print(
                f"sweep {objective:<5s} {env:<14s} {variable:<6s} median {med * 1e3:8.1f} ms   "
                f"fallback {result.n_fallback:4d}   feasible {result.feasible.mean():6.1%}   "
                f"vs {target:g} s target {med / target / (points / 1e6):5.2f}x{base}"
            )
        sample = values[:: max(1, points // 50)][:50]
        t0 = time.perf_counter()
        for v in sample:
            design(make_inputs("stiff-damping", k_env=float(v), objective=objective))
        per_point = (time.perf_counter() - t0) / sample.size
        print(
            f"baseline ({objective}): scalar design() loop, stiff-damping, {per_point * 1e3:.2f} ms/point -> "
            f"{per_point * points:.0f} s for {points} points"
        )


def _timed(argv: list[str], stdout) -> tuple[float, float]:
    """Wall time [s] and peak resident memory [MB] of one run of ``argv``."""
    if Path("/usr/bin/time").exists():
        t0 = time.perf_counter()
        proc = subprocess.run(["/usr/bin/time", "-v", *argv], stdout=stdout, stderr=subprocess.PIPE, text=True)
        wall = time.perf_counter() - t0
        peak = re.search(r"Maximum resident set size \(kbytes\): (\d+)", proc.stderr)
        return wall, (int(peak.group(1)) / 1024.0 if peak else float("nan"))
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    t0 = time.perf_counter()
    subprocess.run(argv, stdout=stdout, check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return wall, (after / 1024.0 if after > before else float("nan"))


def whole_process(points: int, repeat: int) -> None:
    beside = Path(sys.executable).with_name("rfob")  # the rfob of this interpreter's environment
    rfob = str(beside) if beside.exists() else shutil.which("rfob") or "rfob"
    print(f"whole process, {rfob} sweep --points {points} --json > file; median of {repeat}; "
          f"load {os.getloadavg()[0]:.2f}")
    base = [_timed([sys.executable, "-c", "import typer, rich, numpy"], subprocess.DEVNULL) for _ in range(repeat)]
    b_wall = statistics.median(w for w, _ in base)
    print(f"baseline python -c 'import typer, rich, numpy': {b_wall:.3f} s, {max(m for _, m in base):.0f} MB")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "sweep.json"
        for objective in ("paper", "fast"):
            runs = []
            for _ in range(repeat):
                with out.open("w") as fh:
                    runs.append(_timed([rfob, "sweep", "--points", str(points), "--objective", objective,
                                        "--json"], fh))
            wall = statistics.median(w for w, _ in runs)
            peak = max(m for _, m in runs)
            print(f"rfob sweep --objective {objective:<5s}: {wall:6.2f} s ({wall / b_wall:5.1f}x baseline; "
                  f"target 5 s: {wall / 5.0:4.2f}x), peak {peak:5.0f} MB (target 500 MB), "
                  f"{out.stat().st_size / 1e6:.0f} MB written")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=1_000_000)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="100,000 points, 3 repeats")
    parser.add_argument("--whole-process", action="store_true",
                        help="time `rfob sweep --json` as a process instead (both objectives)")
    args = parser.parse_args()
    if args.quick:
        args.points, args.repeat = 100_000, 3
    if args.whole_process:
        whole_process(args.points, args.repeat)
    else:
        in_process(args.points, args.repeat)


if __name__ == "__main__":
    main()

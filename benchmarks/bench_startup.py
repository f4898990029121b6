"""Whole-process wall time of `rfob design` / `rfob check-bounds` against
`python -c "import typer, rich, numpy"` measured in the same run, and of
`rfob simulate` with no options.

Run:  python benchmarks/bench_startup.py [--repeat 21] [--instructions]

Prints the median of each and the ratio (targets: design, check-bounds and
export <= 1.5x the baseline; simulate <= 0.4 s).  Both
commands run in the same interpreter (sys.executable), interleaved so that
drift of the machine affects them alike.  ``--instructions`` adds the
instruction count of one run of each under valgrind's callgrind (one BLAS
thread, a fixed hash seed): it does not move with the machine's load, as the
wall time of a shared machine does by 30 %.
"""

from __future__ import annotations

import argparse
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time


ONE_THREAD = "ONE_THREAD"


def wall(cmd: list[str]) -> tuple[float, float]:
    """Wall time and CPU time (user + system) of one run of ``cmd``."""
    import os

    env = None
    if cmd and cmd[0] == ONE_THREAD:  # as rfob runs (rfob_cli/cli/__init__.py): BLAS single-threaded
        cmd = cmd[1:]
        env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=False, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    t1 = time.perf_counter()
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return t1 - t0, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def instructions(cmd: list[str]) -> int | None:
    """Instructions executed by one run of ``cmd`` (callgrind), None without valgrind."""
    import os
    import re

    valgrind = shutil.which("valgrind")
    if valgrind is None:
        return None
    if cmd and cmd[0] == ONE_THREAD:
        cmd = cmd[1:]
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
           "PYTHONHASHSEED": "0"}
    with tempfile.TemporaryDirectory() as tmp:
        # the console script is a Python file: run it by the interpreter, which valgrind follows
        r = subprocess.run([valgrind, "--tool=callgrind", f"--callgrind-out-file={tmp}/out", *cmd],
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env, check=False)
    found = re.search(r"Collected : (\d+)", r.stderr)
    return int(found.group(1)) if found else None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=21)
    parser.add_argument("--instructions", action="store_true",
                        help="also count each command's instructions under callgrind (valgrind)")
    args = parser.parse_args()
    rfob = shutil.which("rfob")
    launcher = [rfob] if rfob else [sys.executable, "-m", "rfob_cli"]
    cases = {
        "baseline: python -c 'import typer, rich, numpy'": [sys.executable, "-c", "import typer, rich, numpy"],
        # the same import with BLAS single-threaded, as rfob runs: numpy's thread pool start-up makes the
        # plain baseline's wall time shorter than its CPU time on a multi-core machine
        "baseline, 1 BLAS thread (as rfob)": [ONE_THREAD, sys.executable, "-c", "import typer, rich, numpy"],
        "rfob design": launcher + ["design"],
        "rfob design --json": launcher + ["design", "--json"],
        "rfob check-bounds": launcher + ["check-bounds", "--alpha-g", "499.1", "--c-f", "2.1"],
        "rfob simulate (target: <= 0.4 s absolute)": launcher + ["simulate"],
        "rfob export --format c (target: <= 1.5x)": launcher + ["export", "--format", "c", "--out", "{tmp}"],
        "rfob export (json to stdout)": launcher + ["export"],
        # the full app (every command, shell completion): not a single command's path
        "rfob --help": launcher + ["--help"],
        "rfob --version": launcher + ["--version"],
    }
    with tempfile.TemporaryDirectory(prefix="rfob-bench-") as tmp:  # export --out writes here
        cases = {name: [a.replace("{tmp}", tmp) for a in cmd] for name, cmd in cases.items()}
        for cmd in cases.values():  # warm the file cache
            wall(cmd)
        times: dict[str, list[float]] = {name: [] for name in cases}
        cpu: dict[str, list[float]] = {name: [] for name in cases}
        for _ in range(args.repeat):
            for name, cmd in cases.items():
                w, c = wall(cmd)
                times[name].append(w)
                cpu[name].append(c)
        counts = ({name: instructions(cmd) for name, cmd in cases.items() if not name.startswith("baseline, 1")}
                  if args.instructions else {})
    base = statistics.median(next(iter(times.values())))
    base_cpu = statistics.median(next(iter(cpu.values())))
    one = statistics.median(times["baseline, 1 BLAS thread (as rfob)"])
    print(f"launcher: {' '.join(launcher)}; {args.repeat} runs each, interleaved; "
          "wall time, and CPU time (user + system, less sensitive to other load)")
    for name in times:
        med, mc = statistics.median(times[name]), statistics.median(cpu[name])
        print(f"{name:<50s} wall {med * 1e3:7.1f} ms {med / base:5.2f}x ({med / one:4.2f}x 1-thread)   "
              f"cpu {mc * 1e3:7.1f} ms {mc / base_cpu:5.2f}x")
    if args.instructions:
        print("instructions (callgrind, one run each, 1 BLAS thread, PYTHONHASHSEED=0):")
        base_n = next(iter(counts.values()))
        if base_n is None:
            print("  valgrind not found")
            return
        for name, n in counts.items():
            print(f"{name:<50s} {n / 1e6:9.1f} M {n / base_n:5.2f}x" if n else f"{name:<50s} failed")


if __name__ == "__main__":
    main()

"""Whole-process wall time of `rfob design` / `rfob check-bounds` against
`python -c "import typer, rich, numpy"` measured in the same run, and of
`rfob simulate` with no options.

Run:  python benchmarks/bench_startup.py [--repeat 21]

Prints the median of each and the ratio (targets: design, check-bounds and
export <= 1.5x the baseline; simulate <= 0.4 s).  Both
commands run in the same interpreter (sys.executable), interleaved so that
drift of the machine affects them alike.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
import time


def wall(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=False, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=21)
    args = parser.parse_args()
    rfob = shutil.which("rfob")
    launcher = [rfob] if rfob else [sys.executable, "-m", "rfob_cli"]
    cases = {
        "baseline: python -c 'import typer, rich, numpy'": [sys.executable, "-c", "import typer, rich, numpy"],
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
    tmp = tempfile.mkdtemp(prefix="rfob-bench-")
    cases = {name: [a.replace("{tmp}", tmp) for a in cmd] for name, cmd in cases.items()}
    for cmd in cases.values():  # warm the file cache
        wall(cmd)
    times: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(args.repeat):
        for name, cmd in cases.items():
            times[name].append(wall(cmd))
    base = statistics.median(next(iter(times.values())))
    print(f"launcher: {' '.join(launcher)}; {args.repeat} runs each, interleaved")
    for name, samples in times.items():
        med = statistics.median(samples)
        print(f"{name:<50s} median {med * 1e3:7.1f} ms   ratio {med / base:5.2f}x")


if __name__ == "__main__":
    main()

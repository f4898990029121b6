"""Speed of the vectorised environment sweep (`rfob sweep` core).

Run:  python benchmarks/bench_sweep.py [--points 1000000] [--repeat 5] [--quick]

Targets: 1,000,000 environments in at most 1 s in-process with the paper's rules
(issue 5, ``objective="paper"``) and in at most 2 s with the default objective (issue 9,
``fast``: solved at 64 anchors, interpolated between them, every point checked).  Cases
(``sweep()`` in-process, median of ``--repeat`` runs, Table I fixed inputs,
values log-spaced over 10..1e6):

1. stiff-damping, K_env swept (Rule A for xi+ < 1, Rule B at xi = 1 above);
2. stiff-damping, D_env swept (mostly Rule B at xi = 1);
3. stiff, K_env swept;
4. damping, D_env swept;
5. baseline: the scalar ``design()`` on 200 points, extrapolated to
   ``--points`` (what a Python loop over design() would take).

Each line prints the median, the points that fell back to the scalar
design, and the ratio to the 1 s target.  Timings depend on the machine and
on what else runs on it; tests never assert timings.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from rfob_cli.synthesis.rules import design, make_inputs  # noqa: E402
from rfob_cli.synthesis.sweep import env_range, sweep  # noqa: E402

CASES = (
    ("stiff-damping", "k_env"),
    ("stiff-damping", "d_env"),
    ("stiff", "k_env"),
    ("damping", "d_env"),
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=1_000_000)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="100,000 points, 3 repeats")
    args = parser.parse_args()
    if args.quick:
        args.points, args.repeat = 100_000, 3
    values = env_range(10.0, 1e6, args.points)
    sweep("stiff-damping", values[:1000])  # warm up imports and caches
    print(f"{args.points} environments, log-spaced 10..1e6; median of {args.repeat} runs")
    for objective, target in (("paper", 1.0), ("fast", 2.0)):
        for env, variable in CASES:
            times = []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                result = sweep(env, values, variable=variable, objective=objective)
                times.append(time.perf_counter() - t0)
            med = statistics.median(times)
            print(
                f"sweep {objective:<5s} {env:<14s} {variable:<6s} median {med * 1e3:8.1f} ms   "
                f"fallback {result.n_fallback:4d}   feasible {result.feasible.mean():6.1%}   "
                f"vs {target:g} s target {med / target / (args.points / 1e6):5.2f}x"
            )
        sample = values[:: max(1, args.points // 50)][:50]
        t0 = time.perf_counter()
        for v in sample:
            design(make_inputs("stiff-damping", k_env=float(v), objective=objective))
        per_point = (time.perf_counter() - t0) / sample.size
        print(
            f"baseline ({objective}): scalar design() loop, stiff-damping, {per_point * 1e3:.2f} ms/point -> "
            f"{per_point * args.points:.0f} s for {args.points} points"
        )


if __name__ == "__main__":
    main()

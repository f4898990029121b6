"""Throughput of a Monte Carlo campaign, local against a Dask LocalCluster, in the same run.

Run:  python benchmarks/bench_distributed.py [--runs 10000] [--repeat 3] [--workers 2]

Cases (medians of ``--repeat`` campaigns; the default ``rfob simulate``
loop: Table I design, Ts = 0.1 ms, 10 sub-steps, 0.5 s a run, mass +-20 %,
K_env log-uniform in [1e3, 1e5] N/m):

1. local: ``monte_carlo`` on ``--workers`` threads of this process (what
   ``rfob simulate --runs N`` does without ``--scheduler``);
2. cluster: the same campaign through ``rfob_cli.simulation.distributed.runner`` on a
   ``LocalCluster`` of ``--workers`` single-thread worker processes (what
   ``--scheduler`` does on one machine: every batch pickled, sent through
   the scheduler over TCP and its outcome sent back).  The cluster's
   start-up is timed separately, not included.

Printed: runs per second of each and the cluster's overhead
``t_cluster / t_local - 1``; the per-run results are checked bit-identical.
Needs ``pip install '.[distributed]'``.  Timings depend on the machine and
on what else runs on it: compare ratios; tests never assert timings.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

# the installed package (pip install '.[distributed]'), whose C kernel is built; a checkout on sys.path would
# fall back to the pure-Python loop here but not on the workers
import rfob_cli as api
from rfob_cli.simulation import distributed, kernel
from rfob_cli.simulation.montecarlo import MonteCarloSpec, monte_carlo


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    from distributed import LocalCluster

    if not kernel.kernel_available():
        sys.exit("the C simulation kernel is not built: pip install '.[distributed]' and run from outside the checkout")

    loop = api.design().loop
    spec = MonteCarloSpec(n_runs=args.runs, seed=1, mass_tolerance=0.2, stiffness_range_n_per_m=(1e3, 1e5))
    settings = api.SimulationSettings(duration_s=0.5)
    samples = args.runs * settings.duration_s / loop.sample_time_s

    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=None)
    client = distributed.connect(cluster.scheduler_address)
    client.run(lambda: __import__("rfob_cli.simulation.montecarlo"))  # the workers' imports, not the campaign's
    start_up = time.perf_counter() - t0

    local_t, remote_t, results = [], [], {}
    for _ in range(args.repeat):
        t = time.perf_counter()
        results["local"] = monte_carlo(loop, spec, settings=settings, workers=args.workers)
        local_t.append(time.perf_counter() - t)
        t = time.perf_counter()
        results["cluster"] = monte_carlo(loop, spec, settings=settings, runner=distributed.runner(client))
        remote_t.append(time.perf_counter() - t)
    client.close()
    cluster.close()

    a, b = results["local"], results["cluster"]
    same = all(np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True)
               for f in ("mass_kg", "stiffness_n_per_m", "overshoot_percent", "rms_deviation_n", "validated"))
    tl, tc = statistics.median(local_t), statistics.median(remote_t)
    print(f"{args.runs} runs x {settings.duration_s:g} s ({samples:.3g} samples), {args.workers} workers, "
          f"median of {args.repeat}")
    print(f"  local   (threads)       {tl:8.2f} s  {args.runs / tl:9.0f} runs/s  {samples / tl / 1e6:6.1f} M samples/s")
    print(f"  cluster (LocalCluster)  {tc:8.2f} s  {args.runs / tc:9.0f} runs/s  overhead {100 * (tc / tl - 1):+.1f} %")
    print(f"  cluster start-up {start_up:.2f} s (not included); per-run results bit-identical: {same}")


if __name__ == "__main__":
    main()

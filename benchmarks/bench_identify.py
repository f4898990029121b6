"""Speed of the identification core on a 150,000-row log (issue 4), and of
the whole `rfob identify` command on a log of any size (issue 11, "Speed").

Run:  python benchmarks/bench_identify.py [--repeat 7] [--rows 150000] [--cli-only] [--staircase]

Writes two logs to a temporary directory (closed-form multisine free motion
then contact, Ts = 0.1 ms, 0.1 um noise and quantisation; ``--staircase``:
the same noise before a 1 um quantiser, a staircase):

* ``typical``: Table I plant with friction; the projection acts only in the
  first few samples;
* ``dense-events``: no friction, so k_vsc and k_clmb sit on their lower
  bound 0 and the projection acts at thousands of samples (worst case of
  the block/sequential recursion).

Prints the median of ``--repeat`` runs of: ``read_log``, ``identify``
(in-process), and the whole process ``python -c "read_log + identify +
make the DesignInputs"`` (and the same plus the export of the traces with
``write_csv_atomic``) next to ``python -c "import numpy"``; then the whole
``rfob identify LOG --thrust 0.5 --nominal-mass 0.025 --current-hold
sampled`` command -- median wall time and median peak RSS (GNU time's
``%M``, else ``wait4``'s ``ru_maxrss``, of that child) -- next to ``python -c "import typer, rich,
numpy"`` measured in the same run, interleaved (issue 11's target for
``--rows 2000000``, about 77 MB of CSV: <= 3 s and <= 400 MB; ``--rows
2600000`` writes about 100 MB of CSV).  Peak RSS is printed in MiB (2^20
bytes; ``%M`` and ``ru_maxrss`` count KiB).
``--cli-only`` measures only the command and its baseline.

The package imported (and run as ``rfob``) is the installed one when there
is one (the compiled C kernel with it), else this checkout's; the first
line says which, and whether the C kernel is loaded.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
try:  # the installed package (with its compiled kernel), else this checkout
    import rfob_cli
except ImportError:
    sys.path.insert(0, str(ROOT))
    import rfob_cli

from rfob_cli.identification.identify import IdentificationOptions, identify  # noqa: E402
from rfob_cli.identification.logs import read_log  # noqa: E402
from rfob_cli.io.csvfiles import write_csv_atomic  # noqa: E402


def make_log(path: Path, rows: int, friction: bool, staircase: bool = False) -> None:
    ts = 1e-4
    n1 = (2 * rows) // 3
    t = np.arange(rows) * ts
    comps_free = [(5e-3, 1.0, 0.3), (1e-3, 3.7, 1.1), (3e-4, 7.3, 2.0)]
    comps_contact = [(1e-4, 11.0, 0.1), (5e-5, 37.0, 0.7), (2e-5, 83.0, 1.3)]

    def ms(comps):
        x = sum(a * np.sin(2 * np.pi * f * t + p) for a, f, p in comps)
        v = sum(a * 2 * np.pi * f * np.cos(2 * np.pi * f * t + p) for a, f, p in comps)
        acc = sum(-a * (2 * np.pi * f) ** 2 * np.sin(2 * np.pi * f * t + p) for a, f, p in comps)
        return x, v, acc

    x1, v1, a1 = ms(comps_free)
    x2, v2, a2 = ms(comps_contact)
    contact = np.arange(rows) >= n1
    x = np.where(contact, 0.002 + 3e-4 + x2, x1)
    v = np.where(contact, v2, v1)
    a = np.where(contact, a2, a1)
    kv, kc = (0.5, 0.05) if friction else (0.0, 0.0)
    f_load = np.where(contact, 2.0 * v + 6500.0 * (x - 0.002), 0.0)
    force = 0.025 * a + kv * v + kc * np.tanh(v / 1e-3) + 0.1 + f_load
    rng = np.random.default_rng(0)
    # a staircase: 0.1 um of noise before a 1 um quantiser (an encoder's counts)
    q = 1e-6 if staircase else 1e-7
    xm = q * np.round((x + 1e-7 * rng.standard_normal(rows)) / q)
    write_csv_atomic(path, {"t": t, "x": xm, "current": force / 0.5,
                            "phase": contact, "force": f_load}, fmt="%.10g")


SCRIPT = """
import sys
from rfob_cli.identification.logs import read_log
from rfob_cli.io.csvfiles import write_csv_atomic
from rfob_cli.identification.identify import identify, IdentificationOptions
r = identify(read_log(sys.argv[1]), IdentificationOptions(current_hold="sampled"))
if len(sys.argv) > 2:
    write_csv_atomic(sys.argv[2], r.traces)
print(r.design_inputs)
"""


def wall(cmd) -> float:
    return wall_rss(cmd)[0]


TIME = "/usr/bin/time"  # GNU time: the child's own peak RSS (%M), as issue 11 measures it


def wall_rss(cmd, check=True) -> tuple[float, float]:
    """Wall time [s] and peak resident set size [MiB] of one run of ``cmd``
    (run from a temporary directory: the checkout is not on its path).

    The peak is GNU time's ``%M`` when /usr/bin/time exists; else ``wait4``'s
    ``ru_maxrss``, which on Linux can include this process's own size at the
    fork (an upper bound)."""
    env = None
    if ROOT in Path(rfob_cli.__file__).resolve().parents:  # not installed: this checkout
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT),
                                                                         os.environ.get("PYTHONPATH")]))}
    with tempfile.TemporaryDirectory() as cwd:
        report = Path(cwd) / "rss"
        gnu = os.access(TIME, os.X_OK)
        full = [TIME, "-f", "%M", "-o", str(report), *cmd] if gnu else list(cmd)
        t0 = time.perf_counter()
        proc = subprocess.Popen(full, stdout=subprocess.DEVNULL, cwd=cwd, env=env)
        _, status, usage = os.wait4(proc.pid, 0)
        elapsed = time.perf_counter() - t0
        kb = float(report.read_text().split()[-1]) if gnu else usage.ru_maxrss  # Linux: kilobytes
    code = os.waitstatus_to_exitcode(status)
    if check and code not in (0, 1):  # 1: a finding (not converged), still a full run
        raise subprocess.CalledProcessError(code, cmd)
    return elapsed, kb / 1024.0


def bench_cli(path: Path, repeat: int) -> tuple[list[float], list[float], list[float], list[float]]:
    """Whole-process `rfob identify` and the typer/rich/numpy baseline, interleaved."""
    rfob = shutil.which("rfob", path=os.path.dirname(sys.executable)) or shutil.which("rfob")
    launcher = [rfob] if rfob else [sys.executable, "-m", "rfob_cli"]
    cmd = [*launcher, "identify", str(path), "--thrust", "0.5", "--nominal-mass", "0.025",
           "--current-hold", "sampled"]
    base = [sys.executable, "-c", "import typer, rich, numpy"]
    t_cli, m_cli, t_base, m_base = [], [], [], []
    for _ in range(repeat):
        t, m = wall_rss(base)
        t_base.append(t)
        m_base.append(m)
        t, m = wall_rss(cmd)
        t_cli.append(t)
        m_cli.append(m)
    return t_cli, m_cli, t_base, m_base


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--rows", type=int, default=150_000)
    parser.add_argument("--cli-only", action="store_true",
                        help="measure only the whole `rfob identify` command and its baseline")
    parser.add_argument("--staircase", action="store_true",
                        help="log the position on a 1 um lattice (0.1 um of noise before the quantiser) "
                             "instead of 0.1 um of noise on a 0.1 um lattice")
    args = parser.parse_args()
    from rfob_cli.simulation.kernel import kernel_available

    print(f"rfob_cli from {Path(rfob_cli.__file__).parent}, C kernel "
          f"{'loaded' if kernel_available() else 'NOT loaded (pure-Python fallback)'}; "
          f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    opt = IdentificationOptions(current_hold="sampled")
    med = statistics.median
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name, friction in (("typical", True), ("dense-events", False)):
            path = tmp / f"{name}.csv"
            make_log(path, args.rows, friction, args.staircase)
            t_cli, m_cli, t_base, m_base = bench_cli(path, args.repeat)
            print(f"{name} ({args.rows} rows, {path.stat().st_size / 1e6:.1f} MB of CSV, "
                  f"median of {args.repeat}):")
            print(f"  rfob identify (whole process)     {med(t_cli) * 1e3:7.1f} ms "
                  f"{med(m_cli):7.1f} MiB peak RSS")
            print(f"  python -c 'import typer, rich, numpy' {med(t_base) * 1e3:7.1f} ms "
                  f"{med(m_base):7.1f} MiB peak RSS")
            print(f"  ratio                             {med(t_cli) / med(t_base):7.2f} x    "
                  f"{med(m_cli) / med(m_base):7.2f} x")
            if args.cli_only:
                continue
            log = read_log(path)
            res = identify(log, opt)
            events = sum(p.projection_events for ph in (res.free, res.contact)
                         for p in ph.parameters)
            t_read, t_id, t_proc, t_exp, t_base = [], [], [], [], []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                read_log(path)
                t_read.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                identify(log, opt)
                t_id.append(time.perf_counter() - t0)
                t_base.append(wall([sys.executable, "-c", "import numpy"]))
                t_proc.append(wall([sys.executable, "-c", SCRIPT, str(path)]))
                t_exp.append(wall([sys.executable, "-c", SCRIPT, str(path), str(tmp / "tr.csv")]))
            print(f"  in-process ({events} projection events, median of {args.repeat}):")
            print(f"  read_log                          {med(t_read) * 1e3:7.1f} ms")
            print(f"  identify                          {med(t_id) * 1e3:7.1f} ms")
            print(f"  whole process read+identify       {med(t_proc) * 1e3:7.1f} ms")
            print(f"  ... plus traces CSV ({len(res.traces)} columns) {med(t_exp) * 1e3:7.1f} ms")
            print(f"  baseline python -c 'import numpy' {med(t_base) * 1e3:7.1f} ms")


if __name__ == "__main__":
    main()

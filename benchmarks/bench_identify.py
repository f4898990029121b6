"""Speed of the identification core on a 150,000-row log (issue 4).

Run:  python benchmarks/bench_identify.py [--repeat 7] [--rows 150000]

Writes two logs to a temporary directory (closed-form multisine free motion
then contact, Ts = 0.1 ms, 0.1 um noise and quantisation):

* ``typical``: Table I plant with friction; the projection acts only in the
  first few samples;
* ``dense-events``: no friction, so k_vsc and k_clmb sit on their lower
  bound 0 and the projection acts at thousands of samples (worst case of
  the block/sequential recursion).

Prints the median of ``--repeat`` runs of: ``read_log``, ``identify``
(in-process), and the whole process ``python -c "read_log + identify +
make the DesignInputs"`` (and the same plus the export of the traces with
``write_csv_atomic``) next to ``python -c "import numpy"`` (the ``rfob identify`` command adds typer/rich start-up and its
output on top; target: the whole command within 1 s).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rfob_cli.identification.identify import IdentificationOptions, identify  # noqa: E402
from rfob_cli.identification.logs import read_log  # noqa: E402
from rfob_cli.io.csvfiles import write_csv_atomic  # noqa: E402


def make_log(path: Path, rows: int, friction: bool) -> None:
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
    xm = 1e-7 * np.round((x + 1e-7 * rng.standard_normal(rows)) / 1e-7)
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
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--rows", type=int, default=150_000)
    args = parser.parse_args()
    opt = IdentificationOptions(current_hold="sampled")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name, friction in (("typical", True), ("dense-events", False)):
            path = tmp / f"{name}.csv"
            make_log(path, args.rows, friction)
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
            med = statistics.median
            print(f"{name} ({args.rows} rows, {events} projection events, "
                  f"median of {args.repeat}):")
            print(f"  read_log                          {med(t_read) * 1e3:7.1f} ms")
            print(f"  identify                          {med(t_id) * 1e3:7.1f} ms")
            print(f"  whole process read+identify       {med(t_proc) * 1e3:7.1f} ms")
            print(f"  ... plus traces CSV ({len(res.traces)} columns) {med(t_exp) * 1e3:7.1f} ms")
            print(f"  baseline python -c 'import numpy' {med(t_base) * 1e3:7.1f} ms")


if __name__ == "__main__":
    main()

"""Golden cases of ``rfob export``: the generated controllers are fixtures, byte for byte.

``python tests/golden/export_cases.py`` (with the installed ``rfob``) rewrites
``tests/golden/export/``; ``tests/test_export_golden.py`` regenerates every
case and compares the text exactly, so that no coefficient of an exported
controller changes silently.  Each case is ``(name, argv, files, exit code)``;
files are written with ``--out`` except the single-file stdout cases.
"""

import subprocess
import sys
import tempfile
from pathlib import Path

MOTOR = ["--mass", "0.35", "--thrust", "12", "--gv", "2000", "--k-env", "800", "--d-env", "15"]
CASES = [
    # the Table I design and the 0.35 kg / 12 N/A motor on foam, each at Ts = 0.1 ms and 0.5 ms
    ("table1_ts1e-4_c", ["export", "--format", "c", "--ts", "1e-4"], ["rfob_ctrl.h", "rfob_ctrl.c"], 0),
    ("table1_ts5e-4_md", ["export", "--format", "markdown", "--ts", "5e-4"], ["rfob_ctrl.md"], 0),
    ("motor_ts1e-4_md", ["export", "--format", "markdown", "--ts", "1e-4", *MOTOR], ["rfob_ctrl.md"], 0),
    ("motor_ts5e-4_c", ["export", "--format", "c", "--ts", "5e-4", *MOTOR], ["rfob_ctrl.h", "rfob_ctrl.c"], 0),
    # Tustin with a computation delay, float32; the Python class; the JSON document
    ("table1_tustin_f32_c", ["export", "--format", "c", "--discretization", "tustin", "--delay", "1",
                             "--precision", "float32"], ["rfob_ctrl.h", "rfob_ctrl.c"], 0),
    ("motor_mixed_py", ["export", "--format", "python", "--ts", "5e-4", "--discretization",
                        "velocity=tustin,dob=backward-euler,rfob=zoh", "--current-limit", "3",
                        "--coulomb-hat", "0.2", *MOTOR], ["rfob_ctrl.py"], 0),
    ("table1_json", ["export", "--format", "json"], ["rfob_ctrl.json"], 0),
    # forward Euler at a coarse Ts is refused (zoh runs there, with warnings): nothing is written
    ("motor_forward_euler_refused", ["export", "--format", "c", "--ts", "1.2e-3", "--discretization",
                                     "forward-euler", *MOTOR], [], 1),
]


def run(argv, outdir: Path) -> subprocess.CompletedProcess:
    """``rfob`` with ``--out outdir`` (every case writes into a directory) and ``--objective paper``:
    the fixtures are of the paper's designs, written before design by an objective (issue 9)."""
    return subprocess.run(["rfob", *argv, "--objective", "paper", "--out", str(outdir)], capture_output=True,
                          text=True)


def main() -> None:
    here = Path(__file__).resolve().parent / "export"
    here.mkdir(exist_ok=True)
    for name, argv, files, code in CASES:
        with tempfile.TemporaryDirectory() as tmp:
            proc = run(argv, Path(tmp))
            assert proc.returncode == code, (name, proc.stderr)
            for f in files:
                (here / f"{name}.{f}").write_text((Path(tmp) / f).read_text())
            (here / f"{name}.stderr").write_text(proc.stderr)
        print(name, proc.returncode)


if __name__ == "__main__":
    sys.exit(main())

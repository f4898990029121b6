"""Golden cases of the default objective (fast, issue 9): design, sweep and simulate.

``cd /tmp && python /work/main/tests/golden/fast_cases.py`` runs each case with the installed ``rfob``
and writes ``tests/golden/v2_fast/NAME.json`` (exit code, stdout parsed as JSON).  The fixtures were
written when design by an objective became the default; ``tests/test_golden.py::test_golden_fast``
compares every number to ``rtol = 1e-6``.
"""

import json
import subprocess
from pathlib import Path

FAST_CASES = [
    ("design_default", ["design", "--json"]),
    ("design_damping", ["design", "--env", "damping", "--json"]),
    ("design_stiff", ["design", "--env", "stiff", "--json"]),
    ("design_foam", ["design", "--mass", "0.35", "--thrust", "12", "--gv", "2000",
                     "--k-env", "800", "--d-env", "15", "--json"]),
    ("design_stiff_035", ["design", "--env", "stiff", "--mass", "0.35", "--thrust", "12",
                          "--gv", "2000", "--k-env", "3e4", "--json"]),
    ("design_eta1", ["design", "--eta", "1", "--json"]),
    ("design_xi05", ["design", "--xi", "0.5", "--json"]),
    ("design_settling", ["design", "--settling-time", "0.05", "--json"]),
    ("design_bandwidth", ["design", "--bandwidth", "100", "--json"]),
    ("design_floor06", ["design", "--min-damping", "0.6", "--ts", "2e-4", "--delay", "1", "--json"]),
    ("sweep_sd_k", ["sweep", "--points", "12", "--json"]),
    ("simulate_default", ["simulate", "--duration", "0.3", "--json"]),
    # the page goes to /dev/null (written through); tests/golden/report_page.py holds the page's cells
    ("report_default", ["report", "--output", "/dev/null", "--json"]),
]

OUT = Path(__file__).resolve().parent / "v2_fast"


def main() -> None:
    OUT.mkdir(exist_ok=True)
    for name, argv in FAST_CASES:
        proc = subprocess.run(["rfob", *argv], capture_output=True, text=True)
        doc = {"argv": argv, "exit_code": proc.returncode,
               "stdout": json.loads(proc.stdout) if proc.stdout.strip() else None, "stderr": proc.stderr}
        (OUT / f"{name}.json").write_text(json.dumps(doc, indent=1) + "\n")
        print(name, proc.returncode, proc.stderr.strip()[:100])


if __name__ == "__main__":
    main()

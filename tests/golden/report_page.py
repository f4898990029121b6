"""Golden page of ``rfob report`` (the default design): every table cell of every section.

``cd /tmp && python /work/main/tests/golden/report_page.py`` runs the command with the installed ``rfob``
and writes ``tests/golden/v2_fast/report_page.json``: per section, its table rows, each cell either its
text or, for a number, its exact value (``data-value``).  The images, the version and the command line
(a temporary path) are left out: they are not results.  ``tests/test_golden.py::test_golden_report_page``
compares the numbers to ``rtol = 1e-6`` and the text exactly.
"""

import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from helpers import parse_report  # noqa: E402

ARGV = ["report"]
OUT = Path(__file__).resolve().parent / "v2_fast" / "report_page.json"


def page_cells(argv: list[str] = ARGV) -> dict:
    """Run ``rfob`` with ``argv`` (and ``--output`` to a temporary file): exit code and the page's cells."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "report.html"
        proc = subprocess.run(["rfob", *argv, "--output", str(out)], capture_output=True, text=True)
        page = parse_report(out.read_text(encoding="utf-8")) if out.exists() else None
    sections = {} if page is None else {
        sid: [[text if value is None else (None if math.isnan(float(value)) else float(value))
               for text, value in row] for row in rows]
        for sid, rows in page.rows.items()}
    return {"argv": argv, "exit_code": proc.returncode, "sections": sections}


def main() -> None:
    OUT.write_text(json.dumps(page_cells(), indent=1) + "\n")
    print(OUT)


if __name__ == "__main__":
    main()

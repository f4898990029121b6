"""Run every golden case with the installed ``rfob`` and store its output.

``python tests/golden/capture.py OUTDIR`` writes, per case, ``NAME.json``
(exit code, stdout parsed as JSON) and each output file as ``NAME.FILE``.
It was run once at commit 311ccd9 into ``tests/golden/v1``; those fixtures
are the reference the restructured code must reproduce.
"""

import json
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cases import CASES, write_log  # noqa: E402


MAX_ROWS = 400


def thin_csv(text: str) -> str:
    """Header, then every k-th data row (at most MAX_ROWS) and the last row."""
    lines = text.splitlines()
    header, rows = lines[0], lines[1:]
    step = max(1, -(-len(rows) // MAX_ROWS))
    kept = rows[::step]
    if rows and kept[-1] is not rows[-1]:
        kept.append(rows[-1])
    return "\n".join([header, f"# rows={len(rows)} step={step}", *kept]) + "\n"


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for name, argv, files in CASES:
        with tempfile.TemporaryDirectory() as tmp:
            write_log(Path(tmp) / "log.csv")
            args = [a.replace("{tmp}", tmp) for a in argv]
            proc = subprocess.run(["rfob", *args], capture_output=True, text=True)
            doc = {"argv": argv, "exit_code": proc.returncode,
                   "stdout": json.loads(proc.stdout) if proc.stdout.strip() else None,
                   "stderr": proc.stderr}
            (out / f"{name}.json").write_text(json.dumps(doc, indent=1) + "\n")
            for f in files:
                if (Path(tmp) / f).exists():
                    text = (Path(tmp) / f).read_text(encoding="utf-8")
                    (out / f"{name}.{f}").write_text(thin_csv(text), encoding="utf-8")
            print(name, proc.returncode, proc.stderr.strip()[:100])


if __name__ == "__main__":
    main(Path(sys.argv[1]))

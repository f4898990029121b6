"""SIGINT and SIGTERM end a run quickly, with one line and exit 130 / 143, leaving no file behind.

Real subprocesses of the installed ``rfob`` script, output piped (the case
where Ctrl-C used to be ignored while the C kernel ran).  The bound on the
time from signal to exit is generous (CI machines are slow and shared): the
kernel runs in chunks of ~0.05 s, so a working build exits in a fraction of
a second, a broken one only when the run ends (seconds to minutes later).
"""

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import wait_for

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")

SCRIPT = shutil.which("rfob", path=os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")]))
LONG_RUN = ["simulate", "--duration", "200", "--csv", "out.csv"]  # ~2e6 samples: seconds of kernel and CSV
EXIT_BOUND_S = 5.0


def _kernel_loaded(pid):
    # the run is under way once the process has mapped the C kernel
    try:
        return "_simkernel" in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False


def _temporaries(directory):
    return sorted(p.name for p in directory.iterdir() if p.name.endswith(".tmp"))


def _interrupt(tmp_path, sig, started, args=LONG_RUN):
    assert SCRIPT, "the rfob console script is not installed: run `pip install .` first"
    proc = subprocess.Popen([SCRIPT, *args], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        assert wait_for(lambda: started(proc) or proc.poll() is not None), "the run did not start"
        assert proc.poll() is None, f"the run ended before the signal: {proc.communicate()}"
        sent = time.monotonic()
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
        return proc.returncode, out, err, time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="needs /proc to see the kernel loaded")
@pytest.mark.parametrize("sig, code, word", [(signal.SIGINT, 130, "interrupted"),
                                             (signal.SIGTERM, 143, "terminated")])
def test_signal_while_the_kernel_runs(tmp_path, sig, code, word):
    def started(proc):
        if not _kernel_loaded(proc.pid):
            return False
        time.sleep(0.2)  # into the kernel's run
        return True

    rc, out, err, elapsed = _interrupt(tmp_path, sig, started)
    assert rc == code, err
    assert err.splitlines() == [f"rfob: {word} ({sig.name})"]
    assert out == ""
    assert elapsed < EXIT_BOUND_S
    assert list(tmp_path.iterdir()) == []  # no CSV, no temporary file


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_while_the_csv_is_written_removes_the_temporary(tmp_path, sig, code):
    (tmp_path / "out.csv").write_text("old\n")
    rc, _, err, elapsed = _interrupt(tmp_path, sig, lambda proc: bool(_temporaries(tmp_path)))
    assert rc == code, err
    assert len(err.splitlines()) == 1 and err.startswith("rfob: ")
    assert elapsed < EXIT_BOUND_S
    assert _temporaries(tmp_path) == []
    assert (tmp_path / "out.csv").read_text() == "old\n"  # the target is left as it was


# 4e6 samples: over the memory budget (3.1e6), so streamed: a first pass (the summary), then the
# CSV written chunk by chunk into its temporary file (seconds)
STREAMED_RUN = ["simulate", "--duration", "400", "--gap", "1e-3", "--csv", "out.csv"]


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_while_a_streamed_csv_is_written_removes_the_temporary(tmp_path, sig, code):
    """A streamed run interrupted while its CSV grows (rows already in the temporary file): one
    line, exit 130 / 143, no temporary file, the old file intact."""
    (tmp_path / "out.csv").write_text("old\n")

    def writing(proc):
        tmps = _temporaries(tmp_path)
        return bool(tmps) and (tmp_path / tmps[0]).stat().st_size > 1_000_000

    rc, out, err, elapsed = _interrupt(tmp_path, sig, writing, STREAMED_RUN)
    assert rc == code, err
    assert len(err.splitlines()) == 1 and err.startswith("rfob: "), err
    assert out == ""
    assert elapsed < EXIT_BOUND_S
    assert _temporaries(tmp_path) == []
    assert (tmp_path / "out.csv").read_text() == "old\n"


@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="needs /proc to see the kernel loaded")
def test_signal_during_a_streamed_first_pass_writes_nothing(tmp_path):
    """Interrupted in its first pass (the kernel running, no file yet): nothing is written."""
    def started(proc):
        if not _kernel_loaded(proc.pid):
            return False
        time.sleep(0.3)
        return True

    rc, out, err, elapsed = _interrupt(tmp_path, signal.SIGTERM, started, STREAMED_RUN)
    assert rc == 143, err
    assert err.splitlines() == ["rfob: terminated (SIGTERM)"]
    assert elapsed < EXIT_BOUND_S
    assert list(tmp_path.iterdir()) == []

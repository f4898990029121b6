import os
import signal
import stat
import threading

import numpy as np
import pytest

from rfob_cli.io.csvfiles import write_csv_atomic
from rfob_cli.io.files import (OutputError, atomic_write, atomic_write_files, atomic_write_text, defer_signal,
                               printable, remove_temporaries)


def test_writes_and_replaces(tmp_path):
    f = tmp_path / "out.csv"
    atomic_write_text(f, "a\n")
    atomic_write_text(f, "b\n")
    assert f.read_text() == "b\n"
    assert os.listdir(tmp_path) == ["out.csv"]


def test_failed_write_leaves_target_and_no_temp(tmp_path):
    f = tmp_path / "out.csv"
    f.write_text("old\n")

    def boom(handle):
        handle.write(b"half")
        raise RuntimeError("disk on fire")

    with pytest.raises(RuntimeError):
        atomic_write(f, boom)
    assert f.read_text() == "old\n"
    assert os.listdir(tmp_path) == ["out.csv"]


def test_missing_directory(tmp_path):
    with pytest.raises(OutputError, match="does not exist"):
        atomic_write_text(tmp_path / "nope" / "x.csv", "a")


def test_file_mode_follows_umask(tmp_path):
    f = tmp_path / "out.csv"
    atomic_write_text(f, "a\n")
    mask = os.umask(0)
    os.umask(mask)
    assert (f.stat().st_mode & 0o777) == (0o666 & ~mask)


# ---------------------------------------------------------------- what the target is


def test_rewritten_file_keeps_its_mode(tmp_path):
    f = tmp_path / "out.csv"
    f.write_text("old\n")
    f.chmod(0o600)
    atomic_write_text(f, "new\n")
    assert f.read_text() == "new\n"
    assert stat.S_IMODE(f.stat().st_mode) == 0o600
    f.chmod(0o640)
    atomic_write_text(f, "again\n")
    assert stat.S_IMODE(f.stat().st_mode) == 0o640


def test_symlink_is_kept_and_its_target_written(tmp_path):
    real = tmp_path / "data" / "real.csv"
    real.parent.mkdir()
    real.write_text("old\n")
    real.chmod(0o600)
    link = tmp_path / "link.csv"
    link.symlink_to(real)
    assert atomic_write_text(link, "new\n") == link
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert real.read_text() == "new\n"
    assert stat.S_IMODE(real.stat().st_mode) == 0o600
    assert sorted(os.listdir(tmp_path)) == ["data", "link.csv"] and os.listdir(real.parent) == ["real.csv"]


def test_dangling_symlink_creates_its_target(tmp_path):
    link = tmp_path / "link.csv"
    link.symlink_to("made.csv")
    atomic_write_text(link, "x\n")
    assert link.is_symlink() and (tmp_path / "made.csv").read_text() == "x\n"


def _read_fifo(path, box):
    with open(path, "rb") as fh:
        box.append(fh.read())


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs")
@pytest.mark.parametrize("through_link", [False, True])
def test_fifo_is_streamed_to_not_replaced(tmp_path, through_link):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    target = fifo
    if through_link:
        target = tmp_path / "link"
        target.symlink_to(fifo)
    box: list[bytes] = []
    reader = threading.Thread(target=_read_fifo, args=(fifo, box))
    reader.start()
    write_csv_atomic(target, {"a": np.arange(20000.0)})
    reader.join(10)
    assert box and box[0].startswith(b"a\n0\n1\n") and box[0].endswith(b"19999\n")
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert sorted(os.listdir(tmp_path)) == sorted({"pipe", target.name})


def test_character_device_is_written_not_replaced(tmp_path):
    null = tmp_path / "null"
    try:
        os.mknod(null, stat.S_IFCHR | 0o666, os.makedev(1, 3))  # a /dev/null of our own
    except (OSError, AttributeError) as exc:
        pytest.skip(f"cannot make a device here: {exc}")
    atomic_write_text(null, "discarded\n")
    assert stat.S_ISCHR(os.lstat(null).st_mode)
    assert os.listdir(tmp_path) == ["null"]


@pytest.mark.parametrize("name, pattern", [
    ("newdir/", r"names a directory \(ends in '/'\)"),
    ("existing/", r"names a directory"),
    ("existing", r"is a directory"),
    ("", r"empty"),
])
def test_directory_names_are_an_error(tmp_path, monkeypatch, name, pattern):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "existing").mkdir()
    with pytest.raises(OutputError, match=pattern):
        atomic_write_text(name, "x")
    assert sorted(os.listdir(tmp_path)) == ["existing"] and os.listdir(tmp_path / "existing") == []


def test_temporary_files_are_listed_for_a_signal_handler(tmp_path):
    f = tmp_path / "out.csv"

    def interrupted(handle):
        handle.write(b"half")
        assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
        remove_temporaries()  # what the CLI's SIGINT/SIGTERM handler does before it exits
        assert os.listdir(tmp_path) == []
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(f, interrupted)
    assert os.listdir(tmp_path) == []


def test_a_signal_waits_until_every_file_is_replaced(tmp_path, monkeypatch):
    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    a.write_text("old a")
    b.write_text("old b")
    seen = []

    def handler(signum, frame):
        if defer_signal(signum):
            return
        seen.append((a.read_text(), b.read_text()))

    replace = os.replace

    def replace_and_signal(src, dst):
        replace(src, dst)
        signal.raise_signal(signal.SIGUSR1)  # arrives between the two renames

    previous = signal.signal(signal.SIGUSR1, handler)
    try:
        monkeypatch.setattr(os, "replace", replace_and_signal)  # a signal after each of the two renames
        atomic_write_files({a: "new a", b: "new b"})
        monkeypatch.setattr(os, "replace", replace)
        atomic_write_files({a: "newer a"})  # nothing is still held back to be raised after this one
    finally:
        signal.signal(signal.SIGUSR1, previous)
    assert seen == [("new a", "new b")]


def test_printable_escapes_control_characters():
    assert printable("a\x1b[31mb\nc\u202ed") == "a\\x1b[31mb\\nc\\u202ed"
    assert printable("plain é.csv") == "plain é.csv"
    assert printable("bad\udcff") == "bad\\udcff"


def test_a_directory_that_cannot_take_a_file_is_found_before_the_work(tmp_path, unwritable_dir):
    # check_target tries to create a file there (os.access cannot tell for root, e.g. /proc or /sys):
    # the work of a streamed run is not done for an output that then cannot be written
    from rfob_cli.io.files import check_target

    before = set(unwritable_dir.iterdir())
    with pytest.raises(OutputError, match=r"out\.csv: cannot write in"):
        check_target(unwritable_dir / "out.csv")
    assert set(unwritable_dir.iterdir()) == before
    ok = check_target(tmp_path / "fine.csv")  # a writable directory: nothing left behind
    assert ok == tmp_path / "fine.csv" and not [p for p in tmp_path.iterdir() if p.name.startswith(".fine")]


@pytest.mark.skipif(not os.path.exists("/dev/stdout"), reason="no /dev/stdout")
def test_dev_stdout_redirected_to_a_file_keeps_what_is_printed_after_it(tmp_path):
    # `rfob simulate --csv /dev/stdout --json > out.txt`: the CSV was written through a second open
    # of out.txt, and the JSON printed after it then overwrote its start from offset 0; written
    # through descriptor 1 itself, the file holds the CSV, then the JSON
    import json
    import subprocess
    import sys

    out = tmp_path / "out.txt"
    code = ("import sys; from rfob_cli.io.csvfiles import write_csv_atomic; print('before', flush=True); "
            "write_csv_atomic('/dev/stdout', {'a': [1.0, 2.0]}); print(__import__('json').dumps({'after': 1}))")
    with open(out, "wb") as handle:
        subprocess.run([sys.executable, "-c", code], stdout=handle, check=True, cwd=tmp_path)
    lines = out.read_text().splitlines()
    assert lines[:4] == ["before", "a", "1", "2"] and json.loads(lines[4]) == {"after": 1}, lines

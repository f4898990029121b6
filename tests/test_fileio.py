import os

import pytest

from rfob_cli.io.files import OutputError, atomic_write, atomic_write_text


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

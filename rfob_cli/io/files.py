"""Atomic file output: a failed write leaves no half-written file.

Every file rfob writes (CSV traces, PNG plots, JSON) goes through
:func:`atomic_write`: the content is written to a temporary file in the
target's directory, flushed and fsynced, then moved over the target with
:func:`os.replace` (atomic on POSIX and Windows).  On any error the
temporary file is removed and the target is left as it was.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import IO, Callable

from rfob_cli.errors import RfobError


class OutputError(RfobError):
    """An output file could not be written (directory missing, no permission...)."""


def atomic_write(path: Path | str, write: Callable[[IO[bytes]], None]) -> Path:
    """Write a file atomically.

    Parameters
    ----------
    path : Path or str
        Target file.
    write : callable
        Called with a binary file object open on the temporary file.

    Returns
    -------
    Path
        The target path.

    Raises
    ------
    OutputError
        The directory does not exist or is not writable, or ``write``
        failed with an OSError; the target is untouched.
    """
    return _commit([_stage(Path(path), write)])[0]


def _stage(target: Path, write: Callable[[IO[bytes]], None]) -> tuple[str, Path]:
    # the content in full in a temporary file beside the target: (temporary path, target)
    directory = target.parent if str(target.parent) else Path(".")
    if not directory.is_dir():
        raise OutputError(f"{target}: directory {directory} does not exist")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=directory)
    except OSError as exc:
        raise OutputError(f"{target}: cannot write in {directory}: {exc.strerror or exc}") from None
    try:
        # mkstemp creates the file 0600; give it the mode a plain open() would.
        os.chmod(tmp, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
    except OSError as exc:
        _remove(tmp)
        raise OutputError(f"{target}: write failed: {exc.strerror or exc}") from None
    except BaseException:
        _remove(tmp)
        raise
    return tmp, target


def _commit(staged: list[tuple[str, Path]]) -> list[Path]:
    # move every staged file over its target; on any error remove the temporaries not yet moved
    try:
        for tmp, target in staged:
            try:
                os.replace(tmp, target)
            except OSError as exc:
                raise OutputError(f"{target}: write failed: {exc.strerror or exc}") from None
    except BaseException:
        for tmp, _ in staged:
            _remove(tmp)
        raise
    return [target for _, target in staged]


def atomic_write_text(path: Path | str, text: str) -> Path:
    """:func:`atomic_write` for UTF-8 text."""
    data = text.encode("utf-8")
    return atomic_write(path, lambda handle: handle.write(data))


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _remove(tmp: str) -> None:
    try:
        os.unlink(tmp)
    except OSError:
        pass


def atomic_write_files(files: dict[Path, str]) -> list[Path]:
    """Write several UTF-8 text files so that either all are replaced or none is.

    Every file is first written in full to a temporary file beside its
    target (:func:`atomic_write`'s staging); only when all are written are
    they moved into place.

    Raises
    ------
    OutputError
        A directory is missing or not writable, or a write failed; no target
        was touched (barring a failure of the final renames themselves).
    """
    staged: list[tuple[str, Path]] = []
    try:
        for path, text in files.items():
            data = text.encode("utf-8")
            staged.append(_stage(Path(path), lambda handle, data=data: handle.write(data)))
    except BaseException:
        for tmp, _ in staged:
            _remove(tmp)
        raise
    return _commit(staged)

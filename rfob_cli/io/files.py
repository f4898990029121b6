"""Safe file output (a failed write leaves no half-written file), and size-limited input.

Every file rfob writes (CSV traces, PNG plots, JSON, exported sources) goes
through :func:`atomic_write`.  What it does depends on what the target is:

* a regular file, or a name that does not exist yet: the content is written
  to a temporary file ``.NAME.XXXXXXXX.tmp`` in the target's directory,
  flushed and fsynced, then moved over the target with :func:`os.replace`
  (atomic on POSIX).  A rewritten file keeps its permission bits (0600
  stays 0600); a new one gets ``0666 & ~umask``, as :func:`open` would.
* a symbolic link: the file the link points to is written (atomically, as
  above) and the link is kept.
* an existing non-regular file (FIFO, character device such as
  ``/dev/null`` or a terminal) or any name under ``/dev`` or ``/proc`` (e.g.
  ``/dev/stdout``, whatever it is redirected to): written directly, as a
  stream, never replaced.
* a directory, or a name ending in ``/``: an :class:`OutputError`.

On any error the temporary file is removed and the target is left as it
was.  Temporary files in flight are listed so that a signal handler can
remove them (:func:`remove_temporaries`) before the process exits.

Config and design files are read through :func:`read_limited`, which stops
at a size limit (``/dev/zero`` is refused at once, not read forever).
"""

from __future__ import annotations

import os
import stat
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Callable, Iterator

from rfob_cli.errors import ConfigError, RfobError

__all__ = ["OutputError", "atomic_write", "atomic_write_text", "atomic_write_files", "check_target",
           "printable", "read_limited", "remove_temporaries", "defer_signal"]


class OutputError(RfobError):
    """An output file could not be written (directory missing, no permission...)."""


def printable(text: object) -> str:
    """``text`` with every non-printable character escaped as :func:`repr` writes it.

    File names (and anything else from the user) reach the terminal through
    this, so that an escape sequence, a newline or a bidi override in a name
    is shown (``\\x1b``), not obeyed; undecodable bytes of a file name
    (surrogate escapes) become ``\\udcff`` instead of an encoding error.

    Examples
    --------
    >>> printable('out\\x1b[2J.csv')
    'out\\\\x1b[2J.csv'
    >>> printable('ok.csv')
    'ok.csv'
    """
    text = str(text)
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


# Temporary files being written now; removed by remove_temporaries() on a
# signal (an exception raised in the middle of a write cannot be relied on).
_TEMPORARIES: set[str] = set()
# > 0 while targets are being replaced: a signal then waits until all are.
_CRITICAL = 0
_DEFERRED: list[int] = []

# Names written through directly (devices, /proc/self/fd/N, /dev/stdout even
# when it is redirected to a regular file): replacing them is never meant.
_STREAM_ROOTS = ("/dev/", "/proc/")


def remove_temporaries() -> None:
    """Remove every temporary file an unfinished write has left (for signal handlers)."""
    for tmp in list(_TEMPORARIES):
        _remove(tmp)


def defer_signal(signum: int) -> bool:
    """For a signal handler: hold ``signum`` back while targets are being replaced.

    Returns True when the signal was held (the handler should return); it is
    raised again (:func:`signal.raise_signal`) once every target of the
    write has been moved into place, so that :func:`atomic_write_files` is
    all or nothing even under Ctrl-C.
    """
    if _CRITICAL:
        _DEFERRED.append(signum)
        return True
    return False


@contextmanager
def _uninterrupted() -> Iterator[None]:
    global _CRITICAL
    _CRITICAL += 1
    try:
        yield
    finally:
        _CRITICAL -= 1
        if not _CRITICAL and _DEFERRED:
            import signal

            # each signal held back, once (two Ctrl-C during the renames are one request)
            pending = list(dict.fromkeys(_DEFERRED))
            _DEFERRED.clear()
            for signum in pending:
                signal.raise_signal(signum)


def check_target(path: Path | str, *, probe: bool = True) -> Path:
    """Check that ``path`` can name an output file, before the work that produces it.

    Parameters
    ----------
    path : Path or str
        The output file.
    probe : bool
        Create and remove a temporary file beside it, to know that one can be created
        (default); False where the caller creates its own next (:func:`atomic_write`).

    Returns
    -------
    Path
        ``path`` as a Path.

    Raises
    ------
    OutputError
        The name is empty, ends in ``/`` or names a directory, or its
        directory does not exist or cannot take a new file.

    Examples
    --------
    >>> check_target('results/')
    Traceback (most recent call last):
    ...
    rfob_cli.io.files.OutputError: results/: names a directory (ends in '/'); give a file name
    """
    text = os.fspath(path)
    if not text:
        raise OutputError("an output file name is empty")
    if text.endswith(os.sep) or (os.altsep and text.endswith(os.altsep)):
        raise OutputError(f"{text}: names a directory (ends in '{os.sep}'); give a file name")
    target = Path(text)
    try:
        st = os.stat(target)  # through any link
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise OutputError(f"{text}: cannot write: {exc.strerror or exc}") from None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise OutputError(f"{text}: is a directory; give a file name")
    if st is None or stat.S_ISREG(st.st_mode):
        real = _resolved(target)
        directory = real.parent if str(real.parent) else Path(".")
        if not directory.is_dir():
            raise OutputError(f"{text}: directory {directory} does not exist")
        # a file can be created there: found before the work, not after it (a streamed run's first pass
        # takes minutes); tried, as os.access cannot tell for root (/proc, /sys) or a read-only mount
        if probe:
            tmp, fd = _create_temporary(target, real, directory)
            os.close(fd)
            _remove(tmp)
    return target


def _resolved(target: Path) -> Path:
    # the file a chain of links ends at (the link itself is kept); a plain name as is
    return Path(os.path.realpath(target)) if os.path.islink(target) else target


def _streamed(target: Path) -> bool:
    # written in place: an existing non-regular file, or a name under /dev or /proc
    if os.path.abspath(target).startswith(_STREAM_ROOTS) and os.path.exists(target):
        return True
    try:
        return not stat.S_ISREG(os.stat(target).st_mode)
    except OSError:
        return False  # does not exist (yet): a new regular file


def atomic_write(path: Path | str, write: Callable[[IO[bytes]], None]) -> Path:
    """Write a file safely (atomically where the target is a regular file).

    Parameters
    ----------
    path : Path or str
        Target file (see the module docstring for links, FIFOs and devices).
    write : callable
        Called with a binary file object open on the temporary file (or on
        the FIFO or device itself).

    Returns
    -------
    Path
        The target path.

    Raises
    ------
    OutputError
        The name is a directory or ends in ``/``, the directory does not
        exist or is not writable, or ``write`` failed with an OSError; the
        target is untouched (a FIFO or device may have had part of the
        stream).
    """
    return _commit([_stage(path, write)])[0]


def _stage(path: Path | str, write: Callable[[IO[bytes]], None]) -> tuple[str | None, Path, Path]:
    # the content in full in a temporary file beside the file to replace:
    # (temporary path, that file, the target as given); no temporary when written directly
    target = check_target(path, probe=False)  # its own temporary, created below, is the probe
    if _streamed(target):
        _write_through(target, write)
        return None, target, target
    real = _resolved(target)
    directory = real.parent if str(real.parent) else Path(".")
    try:
        old = os.stat(real)
    except OSError:
        old = None
    tmp, fd = _create_temporary(target, real, directory)
    try:
        with os.fdopen(fd, "wb") as handle:
            if old is None:
                os.fchmod(fd, 0o666 & ~_umask())  # the mode a plain open() would give
            else:
                _keep_owner_and_mode(fd, old)
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
    except OSError as exc:
        _remove(tmp)
        raise OutputError(f"{target}: write failed: {exc.strerror or exc}") from None
    except BaseException:
        _remove(tmp)
        raise
    return tmp, real, target


def _create_temporary(target: Path, real: Path, directory: Path) -> tuple[str, int]:
    # registered before it exists, so a signal at any moment finds it listed
    stem = real.name[:200]  # room for the suffix within NAME_MAX
    for _ in range(100):
        tmp = os.path.join(directory, f".{stem}.{os.urandom(4).hex()}.tmp")
        _TEMPORARIES.add(tmp)
        try:
            return tmp, os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        except FileExistsError:
            _TEMPORARIES.discard(tmp)
        except OSError as exc:
            _TEMPORARIES.discard(tmp)
            raise OutputError(f"{target}: cannot write in {directory}: {exc.strerror or exc}") from None
    raise OutputError(f"{target}: cannot create a temporary file in {directory}")


def _keep_owner_and_mode(fd: int, old: os.stat_result) -> None:
    # a rewritten file keeps its permission bits (not set-id bits: rfob writes data)
    # and, where the process may set them (root), its owner and group
    if (old.st_uid, old.st_gid) != (os.geteuid(), os.getegid()):
        try:
            os.fchown(fd, old.st_uid, old.st_gid)
        except OSError:
            pass  # not permitted: the file becomes ours, as any editor's save would make it
    os.fchmod(fd, stat.S_IMODE(old.st_mode) & 0o777)


def _write_through(target: Path, write: Callable[[IO[bytes]], None]) -> None:
    # FIFOs and devices take the stream as it comes; O_APPEND so that /dev/stdout
    # redirected to a file adds to it instead of truncating what was printed
    try:
        own = _own_output(target)
        if own is not None:  # this process's stdout or stderr redirected to a regular file
            _flush_std(own)
        with open(os.dup(own) if own is not None else os.open(target, os.O_WRONLY | os.O_APPEND), "wb") as handle:
            write(handle)
            handle.flush()
    except OSError as exc:
        raise OutputError(f"{target}: write failed: {exc.strerror or exc}") from None


def _own_output(target: Path) -> int | None:
    # the descriptor (1 or 2) whose regular file ``target`` is: written through that descriptor itself,
    # sharing its offset, or what is printed after it (the JSON after `--csv /dev/stdout > out.txt`)
    # would be written from the start of the file over the CSV
    try:
        st = os.stat(target)
    except OSError:
        return None
    if not stat.S_ISREG(st.st_mode):
        return None
    for fd in (1, 2):
        try:
            own = os.fstat(fd)
        except OSError:
            continue
        if (own.st_dev, own.st_ino) == (st.st_dev, st.st_ino):
            return fd
    return None


def _flush_std(fd: int) -> None:
    import sys

    stream = sys.stdout if fd == 1 else sys.stderr
    if stream is not None:
        stream.flush()


def _commit(staged: list[tuple[str | None, Path, Path]]) -> list[Path]:
    # move every staged file over the file it replaces; on any error remove the temporaries not yet moved
    try:
        with _uninterrupted():
            for tmp, real, target in staged:
                if tmp is None:
                    continue
                try:
                    os.replace(tmp, real)
                except OSError as exc:
                    raise OutputError(f"{target}: write failed: {exc.strerror or exc}") from None
                _TEMPORARIES.discard(tmp)
    except BaseException:
        _discard(staged)
        raise
    return [target for _, _, target in staged]


def _discard(staged: list[tuple[str | None, Path, Path]]) -> None:
    for tmp, _, _ in staged:
        if tmp is not None:
            _remove(tmp)


def read_limited(path: Path | str, limit: int, where: str) -> bytes:
    """The bytes of ``path``, at most ``limit`` of them, or a ConfigError naming ``where``.

    Reads ``limit + 1`` bytes at most, so an endless source (``/dev/zero``, a
    FIFO that never closes aside) is refused at once; a directory or a
    missing file is an error with the system's reason.
    """
    try:
        with open(path, "rb") as fh:
            raw = fh.read(limit + 1)
    except OSError as exc:
        raise ConfigError(f"{where}: cannot read: {exc.strerror or exc}") from None
    if len(raw) > limit:
        size = f"{limit >> 20} MiB" if limit % (1 << 20) == 0 else f"{limit} bytes"
        raise ConfigError(f"{where}: larger than {size}, the most rfob reads of such a file")
    return raw


def atomic_write_text(path: Path | str, text: str) -> Path:
    """:func:`atomic_write` for UTF-8 text."""
    data = text.encode("utf-8")
    return atomic_write(path, lambda handle: handle.write(data))


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _remove(tmp: str) -> None:
    _TEMPORARIES.discard(tmp)
    try:
        os.unlink(tmp)
    except OSError:
        pass


def atomic_write_files(files: dict[Path, str]) -> list[Path]:
    """Write several UTF-8 text files so that either all are replaced or none is.

    Every file is first written in full to a temporary file beside its
    target (:func:`atomic_write`'s staging); only when all are written are
    they moved into place, with signals held back until the last one is.

    Raises
    ------
    OutputError
        A directory is missing or not writable, or a write failed; no target
        was touched (barring a failure of the final renames themselves).
    """
    staged: list[tuple[str | None, Path, Path]] = []
    try:
        for path, text in files.items():
            data = text.encode("utf-8")
            staged.append(_stage(path, lambda handle, data=data: handle.write(data)))
    except BaseException:
        _discard(staged)
        raise
    return _commit(staged)

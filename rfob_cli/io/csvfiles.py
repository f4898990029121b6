"""The one CSV writer of rfob: every command's ``--csv`` goes through it.

Convention (README, "CSV"): a header of column names, then one row per
sample, every cell ``%.10g`` (:data:`TRACE`; :data:`ROUND_TRIP`, 17
significant digits, for tables that must read back exactly), ``nan`` for a
missing value, booleans 0/1; written atomically (a temporary file beside
the target, then :func:`os.replace`; a FIFO or device is streamed to, see
:mod:`rfob_cli.io.files`).
"""

from __future__ import annotations

import os
from typing import Iterable, Sequence

import numpy as np

from rfob_cli.errors import DataError
from rfob_cli.io.files import atomic_write

__all__ = ["write_csv_atomic", "write_csv_blocks", "TRACE", "ROUND_TRIP"]

TRACE = "%.10g"
"""Cell format of time traces: 10 significant digits."""

ROUND_TRIP = "%.17g"
"""Cell format that reads back to the same float64."""


def write_csv_atomic(path: str | os.PathLike, columns: dict[str, np.ndarray],
                     *, fmt: str = TRACE) -> None:
    """Write equal-length columns as CSV, atomically.

    The text goes to a temporary file in the destination directory, which
    then replaces ``path`` with :func:`os.replace`, so a reader never sees a
    half-written file and a failed write leaves an existing file intact
    (:func:`rfob_cli.io.files.atomic_write`: links, FIFOs and devices).

    Parameters
    ----------
    path : str or path-like
        Destination.
    columns : dict of str to array_like
        Header name -> values (numeric; booleans are written as 0/1, NaN as
        ``nan``).  All columns must have the same length.
    fmt : str
        ``printf`` format of every cell (default 10 significant digits).

    Raises
    ------
    DataError
        Columns of different lengths, no columns, or a name containing a
        comma or newline.
    OutputError
        The file cannot be written (:func:`rfob_cli.io.files.atomic_write`:
        the temporary file is removed, an existing file is left intact).
    """
    names = _checked_names(path, columns)
    arrays = [np.asarray(columns[nm], dtype=np.float64).ravel() for nm in names]
    n = arrays[0].size
    for nm, a in zip(names, arrays):
        if a.size != n:
            raise DataError(f"{path}: column {nm!r} has {a.size} values, "
                            f"column {names[0]!r} has {n}")
    write_csv_blocks(path, names, [arrays], fmt=fmt)


def write_csv_blocks(path: str | os.PathLike, names: list[str], blocks: Iterable[Sequence[np.ndarray]],
                     *, fmt: str = TRACE) -> None:
    """Write a CSV whose rows come in blocks, as they are computed (streaming), atomically.

    The same file as :func:`write_csv_atomic` of the blocks' columns joined:
    only one block (and 8192 formatted rows) is in memory at a time.

    Parameters
    ----------
    path : str or path-like
        Destination (:func:`rfob_cli.io.files.atomic_write`).
    names : list of str
        The header.
    blocks : iterable of sequences of array_like
        Each block: one column per name, of one length; consumed while the
        temporary file is open (an error or a signal in a block removes it).
    fmt : str
        ``printf`` format of every cell.

    Raises
    ------
    DataError
        No names, a name containing a comma, quote or newline, or a block
        whose columns differ in number or length.
    OutputError
        As :func:`write_csv_atomic`.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), 'rows.csv')
    >>> write_csv_blocks(path, ['a', 'b'], ([np.arange(2.0), np.ones(2)] for _ in range(2)))
    >>> open(path).read().splitlines()
    ['a,b', '0,1', '1,1', '0,1', '1,1']
    """
    names = _checked_names(path, names)
    header = (",".join(names) + "\n").encode("utf-8")
    row = ",".join([fmt] * len(names)) + "\n"

    def write(handle) -> None:
        handle.write(header)
        for block in blocks:
            arrays = [np.asarray(col, dtype=np.float64).ravel() for col in block]
            n = arrays[0].size if arrays else 0
            if len(arrays) != len(names) or any(a.size != n for a in arrays):
                raise DataError(f"{path}: a block of {len(arrays)} columns of "
                                f"{sorted({a.size for a in arrays})} values for {len(names)} names")
            chunk = 8192
            for a in range(0, n, chunk):  # one C-level % per chunk
                # stacked a chunk at a time: no copy of the whole table, and no
                # single long C call that would hold a signal (Ctrl-C) back
                stacked = np.column_stack([col[a:a + chunk] for col in arrays])
                handle.write(((row * stacked.shape[0]) % tuple(stacked.ravel().tolist())).encode("utf-8"))
            block = arrays = stacked = None  # not held while the next block is computed

    atomic_write(path, write)


def _checked_names(path, names) -> list:
    names = list(names)
    if not names:
        raise DataError(f"{path}: no columns to write")
    for nm in names:
        if any(ch in nm for ch in ",\n\r\""):
            raise DataError(f"{path}: column name {nm!r} contains a comma, quote or newline")
    return names

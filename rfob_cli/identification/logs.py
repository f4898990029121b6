"""Motion logs for identification (Sec. V): reading, validation, CSV writing.

A log is a CSV file with a header line and one row per controller sample:

==========  ======  ====================================================
column      unit    meaning
==========  ======  ====================================================
``t``       s       sample time, strictly increasing, uniform step
``x``       m       motor position sampled at ``t``
``current`` A       motor current (see ``current_hold`` in
                    :class:`rfob_cli.identification.identify.IdentificationOptions`)
``phase``   --      optional: ``free`` or ``contact`` (also ``0``/``1``,
                    ``noncontact``/``non-contact``)
``force``   N       optional: force-sensor reading, used only to report
                    the RFOB's accuracy (and for contact detection when
                    there is no ``phase`` column)
==========  ======  ====================================================

Header cells are matched case-insensitively after removing a unit in
brackets or parentheses (``t [s]`` is ``t``) and a unit suffix (``time_s``,
``position_m``, ``current_a``, ``force_n``); ``time``, ``position`` and ``i``
are accepted as aliases.  Other columns are ignored.  Blank lines and lines
starting with ``#`` are skipped.  Cells are separated by commas (``;`` or
whitespace when the header contains no comma).

Every defect is a :class:`~rfob_cli.errors.DataError` whose message names
the file, the line (1-based, as an editor shows it) and the column: missing
column, duplicate column, wrong number of cells, non-numeric, empty or
non-finite cell, unknown phase label, non-increasing time, a time step
that differs from the median step by more than :data:`GRID_TOLERANCE` of
it (a dropped sample, non-uniform sampling), too few rows.

Reading is fast: the numeric columns are parsed by :func:`numpy.loadtxt`;
only when that fails is the file scanned line by line to name the defect.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass

import numpy as np

from rfob_cli.errors import DataError

__all__ = [
    "MotionLog",
    "read_log",
    "log_from_arrays",
    "MIN_ROWS",
    "GRID_TOLERANCE",
    "MAX_MAGNITUDE",
]

#: Fewest data rows a log may have (the central differences of the
#: identification need neighbours, the RLS needs many more, see
#: :data:`rfob_cli.identification.identify.MIN_PHASE_SAMPLES`).
MIN_ROWS = 10

#: Largest allowed deviation of a time step from the median step, as a
#: fraction of it.  A dropped sample doubles a step; rounding of printed
#: times (e.g. 7 significant digits at 0.1 ms and 10 s) stays far below.
#: The analysis uses ``Ts = (t_end - t_0)/(n - 1)``.
GRID_TOLERANCE = 0.25

#: Largest magnitude of a value in each column (SI units, after any unit
#: conversion).  Set by overflow, not physics: the squared, differentiated
#: (``x/Ts^2``) and summed regressors of the identification stay far below
#: the float limits (a position of 1e150 m gave infinite standard errors
#: with exit 0, 1e300 m a crash); the position's 1 km is also no
#: linear-motor stroke, so a log beyond it is in another unit (counts?).
MAX_MAGNITUDE = {"t": 1e9, "x": 1e3, "current": 1e9, "force": 1e12}

_REQUIRED = ("t", "x", "current")
_OPTIONAL = ("phase", "force")
_ALIASES = {
    "t": "t", "time": "t", "t_s": "t", "time_s": "t",
    "x": "x", "position": "x", "x_m": "x", "position_m": "x",
    "current": "current", "i": "current", "current_a": "current",
    "i_a": "current",
    "phase": "phase",
    "force": "force", "force_n": "force", "f": "force",
    # `rfob simulate --csv` writes the true force as force_load_n (what a
    # load cell measures); rfob 0.1.0 wrote F_load and I.
    "force_load_n": "force", "f_load": "force",
}
_SI = {"t": "s", "x": "m", "current": "A", "force": "N"}
_FREE_LABELS = ("free", "noncontact", "non-contact", "0")
_CONTACT_LABELS = ("contact", "1")
_UNIT_RE = re.compile(r"\s*[\[(].*[\])]\s*$")


@dataclass(frozen=True, eq=False)
class MotionLog:
    """A validated motion log (SI units, one entry per sample).

    Attributes
    ----------
    time_s : ndarray
        Sample times [s], strictly increasing on a uniform grid.
    position_m : ndarray
        Motor position [m].
    current_a : ndarray
        Motor current [A].
    contact : ndarray of bool or None
        ``True`` where the ``phase`` column says ``contact``; ``None`` when
        the log has no ``phase`` column (contact is then detected, see
        :func:`rfob_cli.identification.identify.identify`).
    force_n : ndarray or None
        Force-sensor reading [N], when the log has a ``force`` column.
    sample_time_s : float
        ``Ts = (t_end - t_0) / (n - 1)`` [s].
    line_numbers : ndarray of int
        File line (1-based) of each row, for messages; for logs built with
        :func:`log_from_arrays`, ``row index + 1``.
    source : str
        File name, or ``"<arrays>"``.
    """

    time_s: np.ndarray
    position_m: np.ndarray
    current_a: np.ndarray
    contact: np.ndarray | None
    force_n: np.ndarray | None
    sample_time_s: float
    line_numbers: np.ndarray
    source: str

    @property
    def n_samples(self) -> int:
        """Number of rows."""
        return int(self.time_s.size)

    def where(self, row: int) -> str:
        """``"<source>: line N"`` of a row, for messages."""
        return f"{self.source}: line {int(self.line_numbers[row])}"


# --------------------------------------------------------------------------
# reading


def _canonical(cell: str) -> str:
    name = _UNIT_RE.sub("", cell.strip().strip("\"'")).strip().lower()
    return _ALIASES.get(name, name)


def _split(line: str, sep: str | None) -> list[str]:
    return [c.strip() for c in line.split(sep)] if sep else line.split()


def read_log(path: str | os.PathLike) -> MotionLog:
    """Read and validate a motion log CSV file.

    Parameters
    ----------
    path : str or path-like
        The CSV file (format in the module docstring).

    Returns
    -------
    MotionLog

    Raises
    ------
    DataError
        Unreadable file or any defect listed in the module docstring; the
        message names the file, line and column.

    Examples
    --------
    >>> import os, tempfile
    >>> from rfob_cli import read_log
    >>> path = os.path.join(tempfile.mkdtemp(), 'log.csv')
    >>> rows = ''.join(f'{k * 1e-4},{1e-6 * k},0.1\\n' for k in range(20))
    >>> _ = open(path, 'w').write('t_s,position_m,current_a\\n' + rows)
    >>> log = read_log(path)
    >>> log.n_samples, log.sample_time_s
    (20, 0.0001)
    """
    src = str(path)
    try:
        with open(path, encoding="utf-8-sig", newline="") as fh:
            text = fh.read()
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"{src}: cannot read log: {exc}") from None
    lines = text.splitlines()
    header_idx = None
    for i, raw in enumerate(lines):
        s = raw.strip()
        if s and not s.startswith("#"):
            header_idx = i
            break
    if header_idx is None:
        raise DataError(f"{src}: empty log: expected a header line with columns "
                        "t, x, current")
    header = lines[header_idx]
    sep: str | None = "," if "," in header else (";" if ";" in header else None)
    names = [_canonical(c) for c in _split(header, sep)]
    hline = header_idx + 1
    cols: dict[str, int] = {}
    for j, nm in enumerate(names):
        if nm in _REQUIRED or nm in _OPTIONAL:
            if nm in cols:
                raise DataError(f"{src}: line {hline}: column {nm!r} appears twice "
                                f"(columns {cols[nm] + 1} and {j + 1})")
            cols[nm] = j
    missing = [c for c in _REQUIRED if c not in cols]
    if missing:
        raise DataError(f"{src}: line {hline}: missing column(s) {', '.join(missing)} "
                        f"(header has {', '.join(repr(n) for n in names)}; "
                        "required: t [s], x [m], current [A]; optional: phase, force [N])")
    body = lines[header_idx + 1:]
    ncol = len(names)
    numeric = [nm for nm in ("t", "x", "current", "force") if nm in cols]
    usecols = [cols[nm] for nm in numeric]
    # loadtxt skips blank and '#' lines itself; when it skipped any, the
    # line numbers are recovered by a scan (slow path, rare)
    nonempty = len(body)
    try:
        data = np.loadtxt(body, delimiter=sep, usecols=usecols, dtype=np.float64,
                          ndmin=2, comments="#")
        if data.shape[0] != nonempty:
            keep = [k for k, s in enumerate(body)
                    if s.strip() and not s.lstrip().startswith("#")]
            rows = [body[k] for k in keep]
            line_no = np.asarray(keep, dtype=np.int64) + header_idx + 2
        else:
            rows = body
            line_no = np.arange(len(body), dtype=np.int64) + header_idx + 2
        if len(rows) < MIN_ROWS:
            raise DataError(f"{src}: too few samples: {len(rows)} data rows, at least "
                            f"{MIN_ROWS} needed")
        if sep is not None:
            nsep = sum(r.count(sep) for r in rows) if rows is not body else \
                text.count(sep) - header.count(sep) - \
                sum(s.count(sep) for s in lines[:header_idx])
            if nsep != len(rows) * (ncol - 1):
                raise ValueError("ragged rows")
        phase_cells = None
        if "phase" in cols:
            phase_cells = np.loadtxt(rows, delimiter=sep, usecols=[cols["phase"]],
                                     dtype=str, ndmin=1, comments=None)
    except ValueError:
        keep = [k for k, s in enumerate(body)
                if s.strip() and not s.lstrip().startswith("#")]
        rows = [body[k] for k in keep]
        line_no = np.asarray(keep, dtype=np.int64) + header_idx + 2
        if len(rows) < MIN_ROWS:
            raise DataError(f"{src}: too few samples: {len(rows)} data rows, at least "
                            f"{MIN_ROWS} needed") from None
        _locate_defect(src, rows, line_no, sep, names, cols, numeric)
        raise DataError(f"{src}: malformed log (could not parse)") from None
    if data.shape[0] != len(rows):  # pragma: no cover - loadtxt skips nothing here
        raise DataError(f"{src}: malformed log (row count mismatch)")
    arrays = {nm: data[:, k] for k, nm in enumerate(numeric)}
    contact = None
    if phase_cells is not None:
        is_free = (phase_cells == "free") | (phase_cells == "0")
        is_contact = (phase_cells == "contact") | (phase_cells == "1")
        bad = ~(is_free | is_contact)
        if bad.any():  # other spellings: normalise only those cells
            idx = np.flatnonzero(bad)
            labels = np.char.lower(np.char.strip(phase_cells[idx]))
            is_free[idx] = np.isin(labels, _FREE_LABELS)
            is_contact[idx] = np.isin(labels, _CONTACT_LABELS)
            bad = ~(is_free | is_contact)
        if bad.any():
            r = int(np.argmax(bad))
            raise DataError(f"{src}: line {int(line_no[r])}, column {cols['phase'] + 1} "
                            f"(phase): {str(phase_cells[r])!r} is not a phase label "
                            "(free or contact)")
        contact = is_contact
    return _validated(src, arrays["t"], arrays["x"], arrays["current"], contact,
                      arrays.get("force"), line_no, {nm: cols[nm] + 1 for nm in cols})


def _locate_defect(src, rows, line_no, sep, names, cols, numeric) -> None:
    """Slow scan naming the first malformed line; raises DataError."""
    ncol = len(names)
    numeric_idx = {cols[nm]: nm for nm in numeric}
    for r, raw in enumerate(rows):
        cells = _split(raw, sep)
        ln = int(line_no[r])
        if len(cells) != ncol:
            raise DataError(f"{src}: line {ln}: expected {ncol} cells "
                            f"({', '.join(names)}), found {len(cells)}")
        for j, nm in numeric_idx.items():
            cell = cells[j]
            if cell == "":
                raise DataError(f"{src}: line {ln}, column {j + 1} ({nm}): empty cell")
            try:
                float(cell)
            except ValueError:
                raise DataError(f"{src}: line {ln}, column {j + 1} ({nm}): "
                                f"{cell!r} is not a number") from None


def log_from_arrays(time_s, position_m, current_a, *, contact=None, force_n=None,
                    source: str = "<arrays>") -> MotionLog:
    """Build a :class:`MotionLog` from arrays, validated as :func:`read_log`.

    ``contact`` is a boolean array (``True``: contact) or ``None``.  Messages
    name ``row N`` (1-based) instead of a file line.

    Examples
    --------
    >>> import numpy as np
    >>> from rfob_cli import log_from_arrays
    >>> t = np.arange(100) * 1e-4
    >>> log = log_from_arrays(t, np.zeros(100), np.zeros(100))
    >>> log.n_samples, log.sample_time_s
    (100, 0.0001)
    """
    t = np.asarray(time_s, dtype=np.float64).ravel()
    n = t.size
    arrays = {"t": t}
    for nm, a in (("x", position_m), ("current", current_a), ("force", force_n)):
        if a is None:
            continue
        a = np.asarray(a, dtype=np.float64).ravel()
        if a.size != n:
            raise DataError(f"{source}: column {nm}: {a.size} values, expected {n} "
                            "(as many as t)")
        arrays[nm] = a
    c = None
    if contact is not None:
        c = np.asarray(contact).ravel()
        if c.size != n:
            raise DataError(f"{source}: column phase: {c.size} values, expected {n}")
        c = c.astype(bool)
    if n < MIN_ROWS:
        raise DataError(f"{source}: too few samples: {n} rows, at least {MIN_ROWS} needed")
    return _validated(source, t, arrays["x"], arrays["current"], c, arrays.get("force"),
                      np.arange(1, n + 1, dtype=np.int64), None, row_word="row")


def _validated(src, t, x, cur, contact, force, line_no, colno, row_word="line") -> MotionLog:
    def loc(r, nm):
        where = f"{row_word} {int(line_no[r])}"
        if colno is not None:
            return f"{src}: {where}, column {colno[nm]} ({nm})"
        return f"{src}: {where}, column {nm}"

    for nm, a in (("t", t), ("x", x), ("current", cur), ("force", force)):
        if a is None:
            continue
        fin = np.isfinite(a)
        if not fin.all():
            r = int(np.argmin(fin))
            raise DataError(f"{loc(r, nm)}: {float(a[r])!r} is not finite")
        big = np.abs(a) > MAX_MAGNITUDE[nm]
        if big.any():
            r = int(np.argmax(big))
            raise DataError(f"{loc(r, nm)}: {float(a[r])!r} is outside the allowed range "
                            f"[-{MAX_MAGNITUDE[nm]:g}, {MAX_MAGNITUDE[nm]:g}] {_SI[nm]}: a wrong unit? "
                            "(see --columns and the unit options of rfob identify)")
    dt = np.diff(t)
    if not (dt > 0).all():
        r = int(np.argmax(~(dt > 0))) + 1
        raise DataError(f"{loc(r, 't')}: time {float(t[r])!r} does not increase "
                        f"(previous {float(t[r - 1])!r})")
    n = t.size
    step = float(np.median(dt))
    dev = np.abs(dt - step)
    if not (dev <= GRID_TOLERANCE * step).all():
        r = int(np.argmax(dev > GRID_TOLERANCE * step)) + 1
        raise DataError(f"{loc(r, 't')}: time {float(t[r])!r} is off the uniform grid: "
                        f"step {float(dt[r - 1]):.6g} s, the median step is {step:.6g} s "
                        f"(allowed +-{GRID_TOLERANCE:g} of it): dropped or duplicated "
                        "sample, or non-uniform sampling")
    ts = (t[-1] - t[0]) / (n - 1)
    if not math.isfinite(ts) or ts <= 0:  # pragma: no cover - implied by the checks above
        raise DataError(f"{src}: cannot determine the sample time")
    return MotionLog(time_s=t, position_m=x, current_a=cur, contact=contact,
                     force_n=force, sample_time_s=float(ts), line_numbers=line_no,
                     source=src)


# --------------------------------------------------------------------------
# writing

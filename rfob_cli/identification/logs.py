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

Columns and units
-----------------
Which header cell is which column: ``columns`` (``rfob identify
--columns t=time_s,x=pos_m,current=i_A[,force=F_N][,phase=mode]``) names
the cell of a role exactly (case-insensitively when that is unique);
every role it does not name is found by its name: the cell without its
unit annotation, lower-cased, is one of ``t``/``time``, ``x``/``position``/
``pos``, ``current``/``i``/``cur``, ``force``/``f``/``force_load``/
``f_load``, ``phase``.  Other columns are ignored (their units are not read).

The unit of a used column, the exact rule:

1. a trailing annotation in brackets or parentheses, ``t [ms]``,
   ``x (mm)``: always a unit; one not in :data:`UNITS` for the column is an
   error (``x [ms]``: a time unit on a position; ``x [furlong]``: unknown),
   never a guess;
2. otherwise a suffix after the *last* underscore, ``time_ms``,
   ``pos_um``, ``i_mA``, ``F_N``, counts as a unit only if it is one of
   the column's units in :data:`UNITS` (spelled exactly, case-sensitive:
   ``mA`` is milliampere, ``MA`` is not a unit) *and* the part before it
   names the column (or the whole cell was named by ``columns``).  So
   ``x_s`` (a set-point?) is no position in seconds but a column ``x_s``,
   ignored; ``x_cmd`` has no unit;
3. otherwise the column has no annotation: its unit is the one given in
   ``units`` (``--time-unit``, ``--position-unit``, ``--current-unit``,
   ``--force-unit``), else SI (s, m, A, N), and the conversion list says
   so.  A ``units`` entry that contradicts an annotation is an error.

Position in ``counts`` (``[counts]``, ``_counts``, ``--position-unit
counts``) needs ``counts_per_m`` (``--counts-per-m``); given without
counts it is an error.  Every used column's unit, its source and the
factor applied are in :attr:`MotionLog.columns`, printed by ``rfob
identify``.  Blank lines and lines starting with ``#`` are skipped.  Cells
are separated by commas (``;`` or whitespace when the header contains no
comma).

Every defect is a :class:`~rfob_cli.errors.DataError` whose message names
the file, the line (1-based, as an editor shows it) and the column: missing
column, duplicate column, wrong number of cells, non-numeric, empty or
non-finite cell, unknown phase label, non-increasing time, a time step
that differs from the median step by more than :data:`GRID_TOLERANCE` of
it (a dropped sample, non-uniform sampling), too few rows.

Reading is fast: a plain body (ASCII, ``\\n`` or ``\\r\\n`` line ends,
decimal numbers, the phase labels above) is read in one pass by the C
kernel (:func:`rfob_cli.simulation.kernel.parse_csv_rows`: 2e6 rows, 77 MB,
in about 0.3 s, holding the file's bytes and the columns only); anything
else -- and every log when the kernel is not compiled -- by
:func:`numpy.loadtxt`, the same numbers bit for bit (``tests/test_logs.py``);
only when that fails is the file scanned line by line to name the defect.
"""

from __future__ import annotations

import math
import os
import re


import numpy as np

from rfob_cli.errors import DataError
from rfob_cli.records import frozen

__all__ = [
    "MotionLog",
    "read_log",
    "log_from_arrays",
    "MIN_ROWS",
    "GRID_TOLERANCE",
    "MAX_MAGNITUDE",
    "UNITS",
    "ROLES",
    "ColumnInfo",
    "parse_columns",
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

#: Accepted unit spellings of each column and their factor to SI (None:
#: counts, the factor is ``1/counts_per_m``).  Exact spellings only
#: (module docstring, "Columns and units").
UNITS = {
    "t": {"s": 1.0, "sec": 1.0, "ms": 1e-3, "msec": 1e-3, "us": 1e-6, "\u00b5s": 1e-6,
          "\u03bcs": 1e-6, "usec": 1e-6, "ns": 1e-9},
    "x": {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6, "\u00b5m": 1e-6, "\u03bcm": 1e-6,
          "nm": 1e-9, "counts": None, "count": None, "cnt": None},
    "current": {"A": 1.0, "a": 1.0, "mA": 1e-3, "ma": 1e-3, "uA": 1e-6, "\u00b5A": 1e-6},
    "force": {"N": 1.0, "n": 1.0, "mN": 1e-3, "kN": 1e3},
}
#: Roles a column can have (``columns`` keys).
ROLES = ("t", "x", "current", "force", "phase")
_DIMENSION = {"t": "time", "x": "position", "current": "current", "force": "force"}
_UNIT_OPTION = {"t": "--time-unit", "x": "--position-unit", "current": "--current-unit",
                "force": "--force-unit"}


@frozen
class ColumnInfo:
    """Where a column of a :class:`MotionLog` came from and how it was converted.

    Attributes
    ----------
    role : str
        ``t``, ``x``, ``current``, ``force`` or ``phase``.
    column : str
        The header cell.
    unit : str or None
        The unit read (None for ``phase``).
    factor : float
        Multiplier to SI applied (1 for SI and ``phase``).
    source : str
        ``"header"`` (annotation), ``"option"`` (``units``), ``"SI"``
        (no annotation, none given: taken as SI) or ``"-"`` (phase).
    """

    role: str
    column: str
    unit: str | None
    factor: float
    source: str

    def describe(self) -> str:
        """One line for the output, e.g. ``x = 'pos (mm)': mm -> m, x 0.001``."""
        head = f"{self.role} = {self.column!r}"
        if self.role == "phase":
            return f"{head}: phase labels"
        si = _SI[self.role]
        if self.source == "SI":
            return (f"{head}: no unit in the header, taken as {si} "
                    f"({_UNIT_OPTION[self.role]} to give another)")
        how = "from the header" if self.source == "header" else f"from {_UNIT_OPTION[self.role]}"
        if self.factor == 1.0:
            return f"{head}: {self.unit} ({how}), no conversion"
        return f"{head}: {self.unit} ({how}) -> {si}, x {self.factor:.6g}"


def parse_columns(text: str | None) -> dict[str, str]:
    """``"t=time_s,x=pos_m,current=i_A"`` as ``{"t": "time_s", ...}``.

    Raises
    ------
    ParameterError
        (``columns``) a pair without ``=``, an unknown or repeated role,
        an empty column name.

    Examples
    --------
    >>> from rfob_cli import parse_columns
    >>> parse_columns("t=time_s, x=pos (mm),current=i_A")
    {'t': 'time_s', 'x': 'pos (mm)', 'current': 'i_A'}
    """
    from rfob_cli.errors import ParameterError

    if text is None:
        return {}
    out: dict[str, str] = {}
    for pair in text.split(","):
        role, eq, name = pair.partition("=")
        role, name = role.strip(), name.strip()
        if not eq or not name:
            raise ParameterError("columns", f"expected ROLE=COLUMN pairs separated by commas (roles "
                                 f"{', '.join(ROLES)}), got {pair.strip()!r} in {text!r}")
        if role not in ROLES:
            raise ParameterError("columns", f"unknown role {role!r} in {text!r}: allowed {', '.join(ROLES)}")
        if role in out:
            raise ParameterError("columns", f"role {role!r} is given twice in {text!r}")
        out[role] = name
    return out


_ANNOT_RE = re.compile(r"^(.*?)\s*[\[(]\s*([^\[\]()]*?)\s*[\])]\s*$")


def _name_of(cell: str) -> str | None:
    """The role a bare name (no annotation) has, or None."""
    return _ALIASES.get(cell.lower())


def _annotation(cell: str) -> tuple[str, str | None, bool]:
    """``(name, unit, strong)`` of a header cell: ``strong`` for brackets."""
    m = _ANNOT_RE.match(cell)
    if m and m.group(1):
        return m.group(1), m.group(2), True
    return cell, None, False


def _suffix(cell: str, role: str | None) -> tuple[str, str | None]:
    """``(name, unit)`` split at the last underscore when the suffix is a unit
    of ``role`` (the role the name has, or is given), else ``(cell, None)``."""
    head, sep, tail = cell.rpartition("_")
    if not sep or not head:
        return cell, None
    r = role if role is not None else _name_of(head)
    if r in UNITS and tail in UNITS[r] and (role is not None or _name_of(head) == r):
        return head, tail
    return cell, None


def _resolve_columns(src, hline, cells, columns):
    """Role -> (index, header unit or None) of the used columns."""
    found: dict[str, tuple[int, str | None]] = {}
    taken: set[int] = set()
    for role, want in columns.items():
        hits = [j for j, c in enumerate(cells) if c == want]
        if not hits:
            hits = [j for j, c in enumerate(cells) if c.lower() == want.lower()]
        if len(hits) != 1:
            why = "is not in the header" if not hits else "matches several header cells"
            raise DataError(f"{src}: line {hline}: column {want!r} given for {role} (--columns) {why} "
                            f"(header has {', '.join(repr(c) for c in cells)})")
        j = hits[0]
        name, unit, strong = _annotation(cells[j])
        if not strong and role != "phase":
            name, unit = _suffix(cells[j], role)
        found[role] = (j, unit, strong)
        taken.add(j)
    for j, cell in enumerate(cells):
        if j in taken:
            continue
        name, unit, strong = _annotation(cell)
        role = _name_of(name)
        if role is None and not strong:
            name, unit = _suffix(cell, None)
            role = _name_of(name)
        if role is None or role in columns:
            continue
        if role in found:
            raise DataError(f"{src}: line {hline}: column {role!r} appears twice "
                            f"(columns {found[role][0] + 1} and {j + 1}: {cells[found[role][0]]!r}, "
                            f"{cell!r}); name the one to use with --columns {role}=...")
        found[role] = (j, unit, strong)
    return found


def _unit_factors(src, hline, cells, found, units, counts_per_m):
    """ColumnInfo per used role; DataError for an unknown or conflicting unit."""
    infos = {}
    counts_used = False
    for role, (j, unit, strong) in found.items():
        if role == "phase":
            infos[role] = ColumnInfo(role, cells[j], None, 1.0, "-")
            continue
        where = f"{src}: line {hline}, column {j + 1} ({role}, {cells[j]!r})"
        given = (units or {}).get(role)
        table = UNITS[role]
        if unit is not None and unit not in table:
            other = [r for r in UNITS if unit in UNITS[r]]
            kind = (f"a {_DIMENSION[other[0]]} unit, not a {_DIMENSION[role]} one" if other
                    else "an unknown unit")
            raise DataError(f"{where}: {unit!r} is {kind}; allowed: {', '.join(table)}")
        if given is not None and given not in table:
            raise DataError(f"{_UNIT_OPTION[role]}: {given!r} is not a {_DIMENSION[role]} unit; "
                            f"allowed: {', '.join(table)}")
        if unit is not None and given is not None and table[unit] != table[given]:
            raise DataError(f"{where}: the header says {unit!r}, {_UNIT_OPTION[role]} says {given!r}")
        use, source = (unit, "header") if unit is not None else \
            ((given, "option") if given is not None else (_SI[role], "SI"))
        factor = table[use]
        if factor is None:  # counts
            if counts_per_m is None:
                raise DataError(f"{where}: position in {use!r} needs --counts-per-m (encoder counts per metre)")
            factor = 1.0 / counts_per_m
            counts_used = True
        infos[role] = ColumnInfo(role, cells[j], use, float(factor), source)
    if counts_per_m is not None and not counts_used:
        raise DataError(f"--counts-per-m: given, but the position column is not in counts "
                        f"({infos['x'].describe() if 'x' in infos else 'no position column'})")
    return infos


_REQUIRED = ("t", "x", "current")
_ALIASES = {
    "t": "t", "time": "t",
    "x": "x", "position": "x", "pos": "x",
    "current": "current", "i": "current", "cur": "current",
    "phase": "phase",
    "force": "force", "f": "force",
    # `rfob simulate --csv` writes the true force as force_load_n (what a
    # load cell measures); rfob 0.1.0 wrote F_load and I.
    "force_load": "force", "f_load": "force",
}
_SI = {"t": "s", "x": "m", "current": "A", "force": "N"}
_FREE_LABELS = ("free", "noncontact", "non-contact", "0")
_CONTACT_LABELS = ("contact", "1")


@frozen(eq=False)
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
    columns : tuple of ColumnInfo
        Header cell, unit and conversion of each used column (empty for
        :func:`log_from_arrays`).
    """

    time_s: np.ndarray
    position_m: np.ndarray
    current_a: np.ndarray
    contact: np.ndarray | None
    force_n: np.ndarray | None
    sample_time_s: float
    line_numbers: np.ndarray
    source: str
    columns: tuple = ()

    @property
    def n_samples(self) -> int:
        """Number of rows."""
        return int(self.time_s.size)

    def where(self, row: int) -> str:
        """``"<source>: line N"`` of a row, for messages."""
        return f"{self.source}: line {int(self.line_numbers[row])}"


# --------------------------------------------------------------------------
# reading


def _split(line: str, sep: str | None) -> list[str]:
    return [c.strip() for c in line.split(sep)] if sep else line.split()


def read_log(path: str | os.PathLike, *, columns: dict[str, str] | None = None,
             units: dict[str, str] | None = None, counts_per_m: float | None = None) -> MotionLog:
    """Read and validate a motion log CSV file.

    Parameters
    ----------
    path : str or path-like
        The CSV file (format in the module docstring).
    columns : dict, optional
        Role (``t``, ``x``, ``current``, ``force``, ``phase``) -> header cell
        (:func:`parse_columns`); roles not given are found by name.
    units : dict, optional
        Role -> unit (a key of :data:`UNITS`) of a column whose header has
        no unit annotation.
    counts_per_m : float, optional
        Encoder counts per metre, for a position in counts.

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
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as exc:
        raise DataError(f"{src}: cannot read log: {exc}") from None
    head = _plain_header(raw)
    lines = text = None
    if head is None:  # the text path: decoded and split here, as str.splitlines does
        text, lines = _decoded(src, raw)
        del raw
        header_idx = None
        for i, line in enumerate(lines):
            s = line.strip()
            if s and not s.startswith("#"):
                header_idx = i
                break
        if header_idx is None:
            raise DataError(f"{src}: empty log: expected a header line with columns "
                            "t, x, current")
        header = lines[header_idx]
    else:
        header_idx, header, body_start = head
    sep: str | None = "," if "," in header else (";" if ";" in header else None)
    cells = [c.strip().strip("\"'").strip() for c in _split(header, sep)]
    hline = header_idx + 1
    if counts_per_m is not None and not (math.isfinite(counts_per_m) and counts_per_m > 0):
        raise DataError(f"--counts-per-m: must be a finite number > 0, got {counts_per_m!r}")
    found = _resolve_columns(src, hline, cells, dict(columns or {}))
    cols: dict[str, int] = {role: j for role, (j, _, _) in found.items()}
    missing = [c for c in _REQUIRED if c not in cols]
    if missing:
        raise DataError(f"{src}: line {hline}: missing column(s) {', '.join(missing)} "
                        f"(header has {', '.join(repr(c) for c in cells)}; "
                        "required: t [s], x [m], current [A]; optional: phase, force [N]; "
                        "name them with --columns t=...,x=...,current=...)")
    infos = _unit_factors(src, hline, cells, found, units, counts_per_m)
    names = list(cells)
    for role, j in cols.items():
        names[j] = role
    ncol = len(names)
    numeric = [nm for nm in ("t", "x", "current", "force") if nm in cols]
    usecols = [cols[nm] for nm in numeric]
    fast = None
    if lines is None:
        from rfob_cli.simulation.kernel import parse_csv_rows  # C reader, None: not plain

        fast = parse_csv_rows(raw, body_start, sep=sep, ncol=ncol, numeric_columns=usecols,
                              phase_column=cols.get("phase"), first_line=header_idx + 2)
        if fast is None:  # not plain: the numpy reader below reads it and names any defect
            text, lines = _decoded(src, raw)
        del raw
    if fast is not None:
        data, codes, line_no = fast
        if line_no.size < MIN_ROWS:
            raise DataError(f"{src}: too few samples: {line_no.size} data rows, at least "
                            f"{MIN_ROWS} needed")
        arrays = {nm: data[k] * infos[nm].factor if infos[nm].factor != 1.0 else data[k]
                  for k, nm in enumerate(numeric)}
        return _validated(src, arrays["t"], arrays["x"], arrays["current"],
                          None if codes is None else codes == 1, arrays.get("force"), line_no,
                          {nm: cols[nm] + 1 for nm in cols},
                          columns=tuple(infos[r] for r in ROLES if r in infos))
    body = lines[header_idx + 1:]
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
    arrays = {nm: data[:, k] * infos[nm].factor if infos[nm].factor != 1.0 else data[:, k]
              for k, nm in enumerate(numeric)}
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
    order = [r for r in ROLES if r in infos]
    return _validated(src, arrays["t"], arrays["x"], arrays["current"], contact,
                      arrays.get("force"), line_no, {nm: cols[nm] + 1 for nm in cols},
                      columns=tuple(infos[r] for r in order))


def _decoded(src: str, raw: bytes) -> tuple[str, list[str]]:
    """The text of a log's bytes (UTF-8, an initial BOM dropped) and its lines."""
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DataError(f"{src}: cannot read log: {exc}") from None
    return text, text.splitlines()


_EOL = re.compile(rb"\r\n|\r|\n")
# line breaks of str.splitlines besides \n and \r
_OTHER_BREAKS = re.compile("[\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029]")


def _plain_header(raw: bytes):
    """``(index, text, offset of the body)`` of the header line -- the first
    line neither blank nor a ``#`` comment -- when the lines up to it are
    UTF-8 ending in \\n, \\r\\n or \\r (so numbered as ``str.splitlines``
    numbers them); None otherwise (the text path reads the file)."""
    pos = 3 if raw.startswith(b"\xef\xbb\xbf") else 0
    idx = 0
    while pos < len(raw):
        m = _EOL.search(raw, pos)
        end, nxt = (m.start(), m.end()) if m else (len(raw), len(raw))
        try:
            line = raw[pos:end].decode("utf-8")
        except UnicodeDecodeError:
            return None
        if _OTHER_BREAKS.search(line):
            return None
        s = line.strip()
        if s and not s.startswith("#"):
            return idx, line, nxt
        idx += 1
        pos = nxt
    return None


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


def _validated(src, t, x, cur, contact, force, line_no, colno, row_word="line",
               columns: tuple = ()) -> MotionLog:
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
                     source=src, columns=columns)


# --------------------------------------------------------------------------
# writing

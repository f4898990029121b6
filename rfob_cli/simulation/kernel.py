"""Low-level sampled-data loop of the DOB/RFOB force controller.

Two implementations of one and the same loop (paper Figs. 1, 3, 4):

* the C kernel ``rfob_cli/_simkernel.c``, compiled to
  ``rfob_cli/_simkernel<EXT_SUFFIX>`` and loaded with :mod:`ctypes` (no Python
  C-API; ctypes releases the GIL during the call, so batches can run on
  several threads);
* :func:`run_loop_python`, a line-by-line pure-Python copy, used as fallback
  when the shared object is absent and as an independent check.

:func:`run_batch` runs many loops in one C call (two at a time in
lock-step, bit-identical to single runs).

Kernel version 3 (:data:`KERNEL_VERSION`) added a constant external force
on the plant (``F_ext``, e.g. gravity), a constant-disturbance estimate
subtracted in the RFOB (``Fd_hat``) and an optional per-sample position
reference for the position-control (approach) mode, used by
:mod:`rfob_cli.adaptive.engine` for excitation and approach; and
:func:`lowpass_rows`, the identification filter as a C recursion.

Measured (2-core Xeon, gcc -O2): one 15 s run at Ts = 0.1 ms with 10
sub-steps and Coulomb friction takes ~0.03 s through ctypes, 1.1-1.3x a
standalone C ``main`` timing the same function; the Python copy takes
~0.7-0.8 s (25-33x).  See ``benchmarks/bench_simulate.py``.

Both take a flat parameter vector (see :data:`PARAM_NAMES`) and a state
vector (:data:`STATE_NAMES`) so that one step of the loop can be linearised
numerically.  The physical meaning, discretisations and limits are documented
in :mod:`rfob_cli.simulation.run`; this module only moves numbers.

Only ``ctypes``, ``math``, ``numpy`` and the list of shipped library paths
(:func:`rfob_cli.numerics.native.shipped_library_paths`) are imported (start-up
time matters).
"""

from __future__ import annotations

import ctypes
import math
import os
from pathlib import Path

import numpy as np

from rfob_cli.numerics.native import shipped_library_paths

__all__ = [
    "PARAM_NAMES",
    "STATE_NAMES",
    "OUTPUT_NAMES",
    "REASONS",
    "KernelRun",
    "kernel_available",
    "kernel_path",
    "run_loop",
    "run_loop_python",
    "run_batch",
    "run_stream",
    "lowpass_rows",
    "rls_rows",
    "lowpass_block_rows",
    "recursive_filter_rows",
    "parse_csv_rows",
    "RLS_MODES",
    "json_number_rows",
    "unmap_large_blocks_when_freed",
]

#: Layout of the parameter vector (order is the C enum of _simkernel.c).
PARAM_NAMES = (
    "M", "KF", "kv_frc", "kc_frc", "inv_vs",
    "K_env", "D_env", "x_env", "unilateral",
    "M_mn", "K_Fn", "M_hat", "K_F_hat",
    "g_D", "g_R", "e_D", "e_R",
    "ideal_v", "e_v", "Ts",
    "C_f", "kv_hat", "kc_hat", "inv_vs_hat",
    "I_max", "K_P", "K_V", "x_target", "quant",
    "substeps", "impact_samples",
    "x_bound", "v_bound", "I_bound", "F_bound",
    "F_ext", "Fd_hat",
    "b0_D", "b1_D", "b0_R", "b1_R", "b_v", "den_force", "den_approach", "delay",
)
#: Kernel ABI version this module requires (``RFOB_KERNEL_VERSION``).
#: Version 3 added ``F_ext`` (constant external force on the plant along
#: +x), ``Fd_hat`` (constant-disturbance estimate subtracted in the RFOB)
#: and the optional per-sample position reference ``position_ref``.
#: Version 4 generalised the filters to any first-order discretisation
#: (``e_D``, ``e_R``, ``e_v`` are the poles; ``b0_*``, ``b1_*``, ``b_v`` the
#: numerators of :mod:`rfob_cli.loop.discretization`), solved the observers'
#: feedthrough in closed form (``den_force``, ``den_approach``) and added a
#: computation delay of ``delay`` samples (a delay line in the state).
#: Version 5 measures ``Q(x + noise)``: the sensor's noise before its quantiser
#: (an encoder's or an ADC's), where version 4 added it after (``Q(x) + noise``).
#: Version 6: ``rfob_rls_strided`` reads the regressors through their strides (no copy
#: of a column-major matrix); it replaces version 5's ``rfob_rls`` under a new name, so
#: that an older package beside a newer shared object finds no ``rfob_rls`` and falls back
#: to numpy instead of calling it with the old arguments (the loader refuses only older
#: kernels).
KERNEL_VERSION = 6
#: Longest computation delay of the delay line (``RFOB_MAX_DELAY``).
MAX_DELAY = 8
_P = {name: i for i, name in enumerate(PARAM_NAMES)}

#: Layout of the state vector: plant position and velocity, previous measured
#: position, filtered velocity, DOB and RFOB filter states, mode (0 approach
#: under position control, 1 force control).
STATE_NAMES = ("x", "v", "y_prev", "v_hat", "q_dob", "q_rfob", "mode",
               *(f"i_cmd_{j}" for j in range(1, MAX_DELAY + 1)))
_P_MODE = STATE_NAMES.index("mode")

#: Recorded channels, one value per controller sample.
OUTPUT_NAMES = ("t", "x", "v", "F_ref", "F_load", "F_load_hat", "F_dis_hat",
                "I", "v_hat")

#: Divergence reason codes of the kernel (0: none).
REASONS = {
    0: None,
    1: "position",
    2: "velocity",
    3: "current",
    4: "F_load_hat",
    5: "F_dis_hat",
    6: "F_load",
}

_N_INFO = 7
#: 2**-28: below it tanh(z) rounds to z (see smooth_sign in _simkernel.c).
_TANH_LINEAR = 3.7252902984619141e-09


class KernelRun:
    """Raw result of one kernel call (plain attributes, no validation).

    Attributes
    ----------
    outputs : dict of str to ndarray
        Recorded channels (:data:`OUTPUT_NAMES` subset), truncated to
        ``n_done`` samples.
    state : ndarray
        Final state vector.
    n_done : int
        Samples completed (``< n`` only when the run diverged).
    k_contact : int
        Sample of the switch to force control (-1: never).
    reason : int
        Divergence code (:data:`REASONS`).
    impact_force : float
        Peak true environment force (sub-step resolution) within
        ``impact_samples`` samples after the contact sample.
    impact_k : int
        Sample during which that peak occurred (-1: none).
    bad_value : float
        Value of the signal that crossed its bound.
    nonfinite : bool
        Whether that value was inf/NaN.
    backend : str
        ``"c"`` or ``"python"``.
    """

    __slots__ = ("outputs", "state", "n_done", "k_contact", "reason",
                 "impact_force", "impact_k", "bad_value", "nonfinite",
                 "backend")

    def __init__(self, outputs, state, info, backend):
        self.outputs = outputs
        self.state = state
        self.n_done = int(info[0])
        self.k_contact = int(info[1])
        self.reason = int(info[2])
        self.impact_force = float(info[3])
        self.impact_k = int(info[4])
        self.bad_value = float(info[5])
        self.nonfinite = bool(info[6])
        self.backend = backend


# --------------------------------------------------------------------------
# loading the shared object
# --------------------------------------------------------------------------

_LIB = None
_LIB_PATH: Path | None = None
_LOAD_TRIED = False


def _candidates() -> list[Path]:
    # only the shared object shipped beside this module
    return shipped_library_paths(Path(__file__).resolve().parent, "_simkernel")


def _load():
    global _LIB, _LIB_PATH, _LOAD_TRIED
    if _LOAD_TRIED:
        return _LIB
    _LOAD_TRIED = True
    if os.environ.get("RFOB_NO_SIMKERNEL"):
        return None
    for path in _candidates():
        if not path.is_file():
            continue
        try:
            lib = ctypes.CDLL(str(path))
            fn = lib.rfob_run
            ver = lib.rfob_kernel_version
        except (OSError, AttributeError):
            continue
        ver.restype = ctypes.c_int
        ver.argtypes = []
        if ver() < KERNEL_VERSION or \
                lib.rfob_param_count() != len(PARAM_NAMES):
            continue
        fn.restype = ctypes.c_long
        fn.argtypes = [
            ctypes.c_void_p,  # p
            ctypes.c_void_p,  # state
            ctypes.c_long,    # n
            ctypes.c_void_p,  # ref
            ctypes.c_void_p,  # noise
            ctypes.c_void_p,  # xref (position reference) or NULL
            ctypes.c_void_p,  # outs (double **)
            ctypes.c_void_p,  # info
        ]
        batch = getattr(lib, "rfob_run_batch", None)
        if batch is None:
            continue
        batch.restype = ctypes.c_long
        batch.argtypes = [
            ctypes.c_long,    # m
            ctypes.c_void_p,  # P (m x P_COUNT)
            ctypes.c_void_p,  # S (m x S_COUNT)
            ctypes.c_long,    # n
            ctypes.c_void_p,  # ref (n)
            ctypes.c_void_p,  # noise (m x n) or NULL
            ctypes.c_void_p,  # xref (n) or NULL
            ctypes.c_void_p,  # outs (m x O_COUNT double *)
            ctypes.c_void_p,  # info (m x I_COUNT)
        ]
        lp = getattr(lib, "rfob_lowpass", None)
        if lp is not None:
            lp.restype = None
            lp.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_long,
                           ctypes.c_long, ctypes.c_double, ctypes.c_int]
        rls = getattr(lib, "rfob_rls_strided", None)
        if rls is not None:
            rls.restype = ctypes.c_long
            rls.argtypes = [ctypes.c_long, ctypes.c_int, ctypes.c_void_p, ctypes.c_long, ctypes.c_long,
                            ctypes.c_void_p, ctypes.c_double, ctypes.c_double, *[ctypes.c_void_p] * 6,
                            ctypes.c_int, ctypes.c_long,
                            ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double,
                            *[ctypes.c_void_p] * 6]
        rb = getattr(lib, "rfob_recursive_block", None)
        if rb is not None:
            rb.restype = None
            rb.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_long, ctypes.c_double,
                           ctypes.c_double, ctypes.c_long, ctypes.c_void_p, ctypes.c_void_p,
                           ctypes.c_double]
        lpb = getattr(lib, "rfob_lowpass_block", None)
        if lpb is not None:
            lpb.restype = ctypes.c_int
            lpb.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_long, ctypes.c_long,
                            ctypes.c_double, ctypes.c_int, ctypes.c_long, ctypes.c_void_p,
                            ctypes.c_void_p, ctypes.c_double]
        csv = getattr(lib, "rfob_parse_csv", None)
        if csv is not None:
            csv.restype = ctypes.c_long
            csv.argtypes = [ctypes.c_void_p, ctypes.c_long, ctypes.c_int, ctypes.c_int, ctypes.c_int,
                            ctypes.c_void_p, ctypes.c_int, ctypes.c_long, ctypes.c_long,
                            ctypes.c_long, *[ctypes.c_void_p] * 3]
        _LIB, _LIB_PATH = lib, path
        return lib
    return None


def parse_csv_rows(raw: bytes, start: int, *, sep: str | None, ncol: int, numeric_columns,
                   phase_column: int | None, first_line: int):
    """The rows of a motion log's body (``raw[start:]``, the bytes after its
    header line) in C (``rfob_parse_csv``, the rules in ``_simkernel.c``).

    Returns ``(data (len(numeric_columns), rows), phase (rows,) int8 --
    0 free, 1 contact -- or None, line numbers (rows,) int64)``, or None
    when the kernel is not loaded or the body is anything but plain (a
    defect, a comment after a row, a non-ASCII byte, ...): the caller's
    numpy reader is then the one that reads it and names any defect.
    """
    lib = _load()
    fn = getattr(lib, "rfob_parse_csv", None) if lib is not None else None
    if fn is None or (sep is not None and len(sep) != 1):
        return None
    end = len(raw)
    # two parts cut after a \n, read by two threads (ctypes releases the GIL; the
    # lines are independent, so the result is that of one call); small bodies in one
    mid = raw.find(b"\n", start + (end - start) // 2) + 1 if end - start > PARALLEL_CSV_BYTES else 0
    parts = [(start, mid), (mid, end)] if start < mid < end else [(start, end)]
    # rows of each part at most: part 1 ends with its \n, so it has exactly its \n's lines
    counts = [raw.count(b"\n", a, b) + (i == len(parts) - 1) for i, (a, b) in enumerate(parts)]
    cap = sum(counts)
    cols = np.asarray(numeric_columns, dtype=np.intc)
    data = np.empty((cols.size, cap))
    phase = np.empty(cap if phase_column is not None else 1, dtype=np.int8)
    lines = np.empty(cap, dtype=np.int64)
    if lines.itemsize != ctypes.sizeof(ctypes.c_long):  # pragma: no cover - LLP64 (Windows)
        return None
    base = ctypes.cast(ctypes.c_char_p(raw), ctypes.c_void_p).value  # the bytes' own buffer, no copy
    rows = [0] * len(parts)
    offsets = [0, counts[0]]
    line0 = [int(first_line), int(first_line) + counts[0]]

    def read(i):
        a, b = parts[i]
        off = offsets[i]
        rows[i] = fn(base + a, b - a, ord(sep) if sep else 0, int(ncol), int(cols.size),
                     cols.ctypes.data, -1 if phase_column is None else int(phase_column), line0[i],
                     counts[i], cap, data.ctypes.data + 8 * off,
                     phase.ctypes.data + (off if phase_column is not None else 0),
                     lines.ctypes.data + 8 * off)

    if len(parts) == 2:
        import threading

        other = threading.Thread(target=read, args=(1,))
        other.start()
        read(0)
        other.join()
    else:
        read(0)
    if min(rows) < 0:
        return None
    n = rows[0]
    if len(parts) == 2:
        if rows[0] < counts[0]:  # blank or comment lines in part 1: close the gap
            for arr in (data, lines) + ((phase,) if phase_column is not None else ()):
                arr[..., n:n + rows[1]] = arr[..., counts[0]:counts[0] + rows[1]].copy()
        n += rows[1]
    return (data[:, :n], phase[:n] if phase_column is not None else None, lines[:n])


#: Bodies larger than this [bytes] are read by two threads (:func:`parse_csv_rows`).
PARALLEL_CSV_BYTES = 1 << 22


#: Projection variants of :func:`rls_rows`, in the order of the C ``mode``
#: (``rfob_cli.identification.identify.PROJECTIONS``).
RLS_MODES = ("conditional", "freeze", "clip", "none", "literal")


def rls_rows(rho, y, *, forgetting: float, r_prior: float, b0, G, Gi, lower, upper,
             initial, projection: str):
    """One pass of the RLS recursion of
    :func:`rfob_cli.identification.identify.recursive_least_squares` in C
    (``rfob_rls_strided``: its block evaluation sample by sample, with the same
    operations in the same order: the same numbers bit for bit where the
    Python evaluation runs no BLAS/LAPACK, see ``tests/test_identify.py``).

    ``rho`` (n, p) are the regressors (normalised in C as ``rho G^-1``, the
    ``Gi``; any layout, read through its strides), ``y`` (n,) the outputs; ``b0`` the primed prior ``r_prior G
    delta(0)``.  Returns ``(estimates (n, p),
    events (n, p) bool, relative_pivot (n,), R (p, p), P (p, p), sequential
    steps)``, ``R``/``P`` the final information matrix and its inverse in
    the normalised coordinates; None when the kernel (or this function in
    it) is not loaded -- the caller's numpy evaluation is the fallback.
    """
    lib = _load()
    fn = getattr(lib, "rfob_rls_strided", None) if lib is not None else None
    if fn is None:
        return None
    rho = np.asarray(rho, dtype=np.float64)
    if rho.ndim != 2 or any(st <= 0 or st % rho.itemsize for st in rho.strides):
        rho = np.ascontiguousarray(rho)
    # read through its strides: the identification's regressors are column-major, not copied
    rs, cs = (st // rho.itemsize for st in rho.strides)
    y = np.ascontiguousarray(y, dtype=np.float64)
    n, p = rho.shape
    if y.shape != (n,):
        raise ValueError("rls_rows: y must have as many entries as rho has rows")
    vec = [np.ascontiguousarray(v, dtype=np.float64) for v in (b0, G, Gi, lower, upper, initial)]
    mu = float(forgetting)
    if not 0.0 < mu <= 1.0:
        return None
    from rfob_cli.numerics.filters import block_plan
    # the block evaluation's own numbers (recursive_filter_last), and the decay
    # factors mu^k of the blocks as numpy computes them (mu ** arange(1, k + 1))
    L, up, down, aL = block_plan(n, mu) if mu < 1.0 else (1, np.ones(1), np.ones(1), 1.0)
    powtab = np.concatenate([[1.0], mu ** np.arange(1, (1 << 16) + 1, dtype=np.float64)])
    est = np.empty((n, p))
    events = np.zeros((n, p), dtype=np.uint8)
    pivot = np.empty(n)
    R = np.empty((p, p))
    P = np.empty((p, p))
    steps = fn(n, p, rho.ctypes.data, rs, cs, y.ctypes.data, mu,
               float(r_prior), *(v.ctypes.data for v in vec), RLS_MODES.index(projection),
               L, up.ctypes.data, down.ctypes.data, aL, powtab.ctypes.data, est.ctypes.data, events.ctypes.data, pivot.ctypes.data, R.ctypes.data, P.ctypes.data)
    if steps < 0:
        raise ValueError(f"rls_rows: {p} parameters, the kernel takes 1 to 8")
    return est, events.view(bool), pivot, R, P, int(steps)


def lowpass_rows(x, cutoff_rad_s: float, sample_time_s: float, order: int,
                 backend: str = "auto", out: np.ndarray | None = None) -> np.ndarray:
    """``order`` cascaded sections ``y_k = e y_{k-1} + (1 - e) x_k``
    (``e = exp(-cutoff Ts)``), at rest, along axis 0 of ``x`` (shape (n,)
    or (n, c)): the identification filter of
    :func:`rfob_cli.numerics.filters.lowpass` (``at_rest=True``) as a direct
    recursion, in C (``rfob_lowpass``) when the kernel is loaded.  The
    Python fallback is :func:`rfob_cli.numerics.filters.lowpass` itself
    (block evaluation, equal to ~1e-13 relative).  ``out``: a C-contiguous
    float64 array of ``x``'s shape to write the result to (returned)."""
    x = np.asarray(x, dtype=np.float64)
    e = math.exp(-cutoff_rad_s * sample_time_s)
    lib = _load() if backend != "python" else None
    fn = getattr(lib, "rfob_lowpass", None) if lib is not None else None
    if fn is None:
        from rfob_cli.numerics.filters import lowpass
        y = lowpass(x, cutoff_rad_s, sample_time_s, order, at_rest=True)
        if out is None:
            return y
        out[...] = y
        return out
    if out is not None and out.shape == x.shape and out.dtype == np.float64 \
            and out.flags.c_contiguous and x.flags.c_contiguous:
        fn(x.ctypes.data, out.ctypes.data, out.shape[0], int(np.prod(out.shape[1:])), e, int(order))
        return out
    y = np.array(x, dtype=np.float64, order="C", copy=True)
    n = y.shape[0]
    c = 1 if y.ndim == 1 else int(np.prod(y.shape[1:]))
    fn(y.ctypes.data, y.ctypes.data, n, c, e, int(order))
    if out is not None:
        out[...] = y
        return out
    return y


def lowpass_block_rows(x, cutoff_rad_s: float, sample_time_s: float, order: int,
                       out: np.ndarray | None = None) -> np.ndarray:
    """:func:`rfob_cli.numerics.filters.lowpass` (``at_rest=True``) along
    axis 0 of ``x`` (shape (n,) or (n, c)) in C, bit for bit: its block
    evaluation, one row at a time (``rfob_lowpass_block``; the numpy
    function itself without the kernel).  ``out``: a C-contiguous float64
    array of ``x``'s shape to write to (returned).  Unlike
    :func:`lowpass_rows` (a direct recursion, ~1e-13 off), the numbers
    equal the numpy evaluation's."""
    from rfob_cli.numerics.filters import block_plan, lowpass

    x = np.ascontiguousarray(x, dtype=np.float64)
    e = math.exp(-cutoff_rad_s * sample_time_s)
    n = x.shape[0] if x.ndim else 0
    c = 1 if x.ndim == 1 else int(np.prod(x.shape[1:]))
    lib = _load()
    fn = getattr(lib, "rfob_lowpass_block", None) if lib is not None else None
    if out is None or out.shape != x.shape or out.dtype != np.float64 or not out.flags.c_contiguous:
        y = None
    else:
        y = out
    if fn is None or not 0.0 < e < 1.0 or n == 0 or x.ndim not in (1, 2):
        res = lowpass(x, cutoff_rad_s, sample_time_s, order, at_rest=True)
    else:
        L, up, down, aL = block_plan(n, e)
        res = np.empty(x.shape) if y is None else y
        if fn(x.ctypes.data, res.ctypes.data, n, c, e, int(order), L, up.ctypes.data,
              down.ctypes.data, aL) != 0:
            res = lowpass(x, cutoff_rad_s, sample_time_s, order, at_rest=True)
    if out is not None and res is not out:
        out[...] = res
        return out
    return res


def recursive_filter_rows(x, a: float, y_init: float = 0.0, out: np.ndarray | None = None) -> np.ndarray:
    """:func:`rfob_cli.numerics.filters.recursive_filter` of a 1-D ``x``
    (``y_k = a y_{k-1} + x_k``, ``y_{-1} = y_init``) in C, bit for bit: its
    block evaluation one sample at a time (``rfob_recursive_block``; the
    numpy function itself without the kernel or for ``a`` outside (0, 1]).
    ``out``: a C-contiguous float64 array of ``x``'s shape to write the
    result to (returned; it may be ``x`` itself)."""
    from rfob_cli.numerics.filters import block_plan, recursive_filter

    x = np.ascontiguousarray(x, dtype=np.float64)
    lib = _load()
    fn = getattr(lib, "rfob_recursive_block", None) if lib is not None else None
    if out is not None and (out.shape != x.shape or out.dtype != np.float64 or not out.flags.c_contiguous):
        raise ValueError("recursive_filter_rows: out must be a C-contiguous float64 array of x's shape")
    if fn is None or x.ndim != 1 or x.size == 0 or not 0.0 < a <= 1.0:
        if out is None:
            return recursive_filter(x, a, y_init)
        out[...] = recursive_filter(x, a, y_init)
        return out
    L, up, down, aL = block_plan(x.size, a) if a < 1.0 else (1, np.ones(1), np.ones(1), 1.0)
    y = np.empty(x.size) if out is None else out  # the C loop reads x[i] before it writes y[i]
    fn(x.ctypes.data, y.ctypes.data, x.size, float(a), float(y_init), L, up.ctypes.data,
       down.ctypes.data, aL)
    return y


_C_LONG = np.dtype(f"i{ctypes.sizeof(ctypes.c_long)}")


def json_number_rows(values, pieces) -> str | None:
    """Rows of floats as JSON text, each number as Python's ``repr`` (what :func:`json.dumps` writes),
    by the C kernel (``rfob_format_doubles``); ``None`` when the kernel is not loaded.

    ``values`` has shape ``(rows, per_row)``; row ``i`` is written as ``pieces[0] v_i0 pieces[1] ...
    pieces[per_row]`` and rows are joined by ``", "`` (``pieces`` = ``["", ""]``: a flat list's
    items).  Non-finite values are written as ``null``.  The C code computes the shortest decimal
    that reads back exactly in 128-bit integers; the few values it leaves (subnormals, magnitudes
    beyond about 1e27, exact ties) are formatted by ``repr`` here, so the text is the same as
    ``json.dumps`` of the values' ``tolist()`` (NaN/Infinity as null) in every case: about 10x faster
    than that (issue 12: ``sweep --points 1e6 --json``).

    Examples
    --------
    >>> import numpy as np
    >>> from rfob_cli import json_number_rows
    >>> text = json_number_rows(np.array([[0.1, 1e16], [-0.0, np.nan]]), ["[", ", ", "]"])
    >>> text is None or text == '[0.1, 1e+16], [-0.0, null]'
    True
    """
    lib = _load()
    fn = getattr(lib, "rfob_format_doubles", None) if lib is not None else None
    if fn is None:
        return None
    if fn.argtypes is None:
        fn.restype = ctypes.c_long
        fn.argtypes = [ctypes.c_void_p, ctypes.c_long, ctypes.c_long, ctypes.c_char_p, ctypes.c_void_p,
                       ctypes.c_void_p, ctypes.c_long, ctypes.c_void_p, ctypes.c_void_p]
    x = np.ascontiguousarray(values, dtype=np.float64)
    rows, per_row = x.shape
    parts = [str(p).encode("ascii") for p in pieces]
    if len(parts) != per_row + 1:
        raise ValueError(f"need {per_row + 1} pieces for rows of {per_row}, got {len(parts)}")
    off = np.cumsum([0] + [len(p) for p in parts]).astype(_C_LONG)
    joined = b"".join(parts)
    cap = rows * (2 + 26 * per_row + len(joined)) + 16
    out = ctypes.create_string_buffer(cap)
    fail = np.empty(max(x.size, 1), _C_LONG)
    nfail = ctypes.c_long(0)
    nbytes = fn(x.ctypes.data, rows, per_row, joined, off.ctypes.data, out, cap, fail.ctypes.data,
                ctypes.byref(nfail))
    if nbytes < 0:
        return None
    text = ctypes.string_at(out, nbytes).decode("ascii")
    if nfail.value:
        flat = x.reshape(-1)
        pieces_ = text.split("\x01")
        text = "".join(part + repr(float(flat[i])) for part, i in zip(pieces_, fail[:nfail.value])) + pieces_[-1]
    return text


_MMAP_THRESHOLD_MAX = 32 << 20  # glibc's own ceiling for M_MMAP_THRESHOLD (DEFAULT_MMAP_THRESHOLD_MAX, 64-bit)


def unmap_large_blocks_when_freed(threshold_bytes: int = 8 << 20) -> bool:
    """Let glibc's malloc put every block of ``threshold_bytes`` or more in its own
    mapping, returned to the system when freed (``mallopt(M_MMAP_THRESHOLD)``, which
    also fixes the threshold).  By default it raises the threshold to the size of each
    such block freed, up to 32 MiB, and the arrays below it then come from a heap that
    cannot shrink past a live block: ``rfob identify`` on a 2e6-row log peaked ~25 MiB
    higher.  8 MiB by default: a log column of 1e6 rows and more; below, fresh pages for
    every block cost system time for little memory (1 MiB: 1e6 rows 1.2 -> 1.4 s CPU for
    2 MiB less).  Process-wide, so for a command's own process (the CLI), not a library
    call.  Returns whether it was set (False beyond glibc).

    Raises
    ------
    ValueError
        ``threshold_bytes`` not an integer in ``[1, 32 MiB]`` (a C ``int`` beyond it would
        wrap: ``1 << 32`` set 0, every allocation mapped).

    Examples
    --------
    >>> from rfob_cli import unmap_large_blocks_when_freed
    >>> unmap_large_blocks_when_freed(1 << 40)
    Traceback (most recent call last):
    ...
    ValueError: threshold_bytes must be an integer in [1, 33554432], got 1099511627776
    """
    if isinstance(threshold_bytes, bool) or not isinstance(threshold_bytes, int) \
            or not 1 <= threshold_bytes <= _MMAP_THRESHOLD_MAX:
        raise ValueError(f"threshold_bytes must be an integer in [1, {_MMAP_THRESHOLD_MAX}], got {threshold_bytes!r}")
    try:
        libc = ctypes.CDLL(None)
        if not hasattr(libc, "gnu_get_libc_version"):
            return False
        return bool(libc.mallopt(-3, int(threshold_bytes)))  # -3: M_MMAP_THRESHOLD
    except (OSError, TypeError, AttributeError):  # no C library to ask (Windows)
        return False


def kernel_available() -> bool:
    """Whether the compiled C kernel was found and loaded."""
    return _load() is not None


def kernel_path() -> Path | None:
    """Path of the loaded shared object, or ``None``."""
    _load()
    return _LIB_PATH


# --------------------------------------------------------------------------
# entry points
# --------------------------------------------------------------------------

def _position_ref(xref, n):
    if xref is None:
        return None
    xr = np.ascontiguousarray(xref, dtype=np.float64)
    if xr.shape != (n,):
        raise ValueError("position_ref must have n entries")
    return xr


def _prepare(params, state, n, ref, noise):
    p = np.ascontiguousarray(params, dtype=np.float64)
    if p.shape != (len(PARAM_NAMES),):
        raise ValueError(f"params must have {len(PARAM_NAMES)} entries")
    s = np.array(state, dtype=np.float64).reshape(-1)
    if s.shape != (len(STATE_NAMES),):
        raise ValueError(f"state must have {len(STATE_NAMES)} entries")
    n = int(n)
    r = np.ascontiguousarray(ref, dtype=np.float64)
    if r.shape != (n,):
        raise ValueError("ref must have n entries")
    if noise is not None:
        noise = np.ascontiguousarray(noise, dtype=np.float64)
        if noise.shape != (n,):
            raise ValueError("noise must have n entries")
    return p, s, n, r, noise


def run_loop(params, state, n, ref, noise=None, record=OUTPUT_NAMES,
             backend="auto", position_ref=None) -> KernelRun:
    """Run ``n`` controller samples of the loop.

    Parameters
    ----------
    params : array_like, shape (len(PARAM_NAMES),)
        Flat parameter vector, see :data:`PARAM_NAMES`.
    state : array_like, shape (len(STATE_NAMES),)
        Initial state (copied; the final state is returned).
    n : int
        Number of controller samples.
    ref : array_like, shape (n,)
        Force reference, indexed from the contact sample (``ref[k - k_c]``).
    noise : array_like, shape (n,), optional
        Additive measurement noise on the position (m).
    record : sequence of str
        Channels to record (others are not stored, which saves memory in
        batches).
    backend : {"auto", "c", "python"}
        ``"auto"`` uses the C kernel when present, else Python.
    position_ref : array_like, shape (n,), optional
        Position reference ``x_t[k]`` of the approach (position-control)
        mode, replacing the constant ``x_target`` parameter (kernel
        version 3); indexed like ``noise`` (sample ``k`` of this call).
        With it, the switch to force control happens at the first sample
        with ``x >= x_env`` *and* ``position_ref[k] >= x_env`` (a commanded
        approach): a commanded retreat from contact stays in position
        control.

    Returns
    -------
    KernelRun
    """
    if backend not in ("auto", "c", "python"):
        raise ValueError("backend must be 'auto', 'c' or 'python'")
    lib = _load() if backend != "python" else None
    if backend == "c" and lib is None:
        raise RuntimeError("C simulation kernel not available")
    if lib is None:
        return run_loop_python(params, state, n, ref, noise, record,
                               position_ref=position_ref)
    p, s, n, r, noise = _prepare(params, state, n, ref, noise)
    xr = _position_ref(position_ref, n)
    bufs = {name: np.empty(n, dtype=np.float64) for name in OUTPUT_NAMES if name in record}
    S = s.reshape(1, -1)
    info = _run_chunked(lib, p.reshape(1, -1), S, n, r, None if noise is None else noise.reshape(1, -1),
                        xr, [bufs])
    k = int(info[0, 0])
    outputs = {name: buf[:k] for name, buf in bufs.items()}
    return KernelRun(outputs, S[0], info[0], "c")


#: Plant sub-steps per kernel call (about 0.05 s of C): a long run is
#: driven in chunks of ``CHUNK_SUBSTEPS // substeps`` samples, and Python
#: runs between two of them, so a signal handler (Ctrl-C, SIGTERM) waits at
#: most one chunk.  The state is resumable, so the result is bit-identical to
#: one call (tests/test_simkernel.py).
CHUNK_SUBSTEPS = 2_000_000


def _run_chunked(lib, P, S, n, ref, noises, xr, bufs, *, step=None, k_start=0, kc=None,
                 on_chunk=None) -> np.ndarray:
    # m runs of n samples in kernel calls of at most CHUNK_SUBSTEPS sub-steps each.
    # P (m x P_COUNT), S (m x S_COUNT, updated in place), noises (m x n) or None,
    # bufs: per run, the recorded channel -> array of n.  Returns info (m x _N_INFO)
    # as one call of n samples would give it.  Across a chunk boundary the kernel
    # restarts with its contact sample at 0 and its impact peak at 0: the reference
    # is passed from the sample it has reached, the impact window shortened by the
    # samples already in contact, and the peaks merged (earliest of the largest).
    # Streaming (run_stream): ref and noises need only answer slices in increasing
    # order (ref[a:b], noises[rows, a:b]); with on_chunk the buffers hold one chunk
    # (written from their start) and on_chunk(k0, info) is called after each, info's
    # column 1 the contact sample so far; k_start and kc (contact sample, -1: none)
    # resume a run at sample k_start from its state S there.
    m = P.shape[0]
    iw, its = _P["impact_samples"], _P["Ts"]
    window = P[:, iw].copy()
    if step is None:
        step = max(1, CHUNK_SUBSTEPS // max(1, int(P[:, _P["substeps"]].max())))
    kc = np.where(S[:, _P_MODE] != 0.0, 0, -1) if kc is None else np.array(kc, dtype=np.int64)
    info = np.zeros((m, _N_INFO), dtype=np.float64)
    info[:, 3], info[:, 4] = 0.0, -1.0
    info[:, 0] = k_start
    active = list(range(m))
    n_out = len(OUTPUT_NAMES)
    k0 = int(k_start)
    while k0 < n and active:
        nn = min(step, n - k0)
        at = 0 if on_chunk is not None else k0  # where the chunk goes in the buffers
        groups: dict[int, list[int]] = {}
        for i in active:  # runs that read the same stretch of the reference share a call
            groups.setdefault(k0 - kc[i] if kc[i] >= 0 else -1, []).append(i)
        for offset, idx in groups.items():
            Pg = P[idx]
            Pg[:, iw] = window[idx] - (offset if offset >= 0 else 0)
            Sg = np.ascontiguousarray(S[idx])
            ptrs = (ctypes.c_void_p * (len(idx) * n_out))()
            for row, i in enumerate(idx):
                for c, name in enumerate(OUTPUT_NAMES):
                    if name in bufs[i]:
                        ptrs[row * n_out + c] = bufs[i][name].ctypes.data + 8 * at
            local = np.zeros((len(idx), _N_INFO), dtype=np.float64)
            rg = np.ascontiguousarray(ref[max(offset, 0):max(offset, 0) + nn])
            ng = None if noises is None else np.ascontiguousarray(noises[idx, k0:k0 + nn])
            xg = None if xr is None else np.ascontiguousarray(xr[k0:k0 + nn])
            lib.rfob_run_batch(len(idx), Pg.ctypes.data, Sg.ctypes.data, nn, rg.ctypes.data,
                               None if ng is None else ng.ctypes.data,
                               None if xg is None else xg.ctypes.data,
                               ctypes.addressof(ptrs), local.ctypes.data)
            S[idx] = Sg
            for row, i in enumerate(idx):
                done, kl, reason, peak, kpeak = local[row, :5]
                if kc[i] < 0 and kl >= 0:
                    kc[i] = k0 + int(kl)
                if kpeak >= 0 and peak > info[i, 3]:
                    info[i, 3], info[i, 4] = peak, k0 + kpeak
                info[i, 0] = k0 + done
                if reason:
                    info[i, 2], info[i, 5], info[i, 6] = reason, local[row, 5], local[row, 6]
                if k0 and "t" in bufs[i]:  # the kernel counts time from its own sample 0
                    bufs[i]["t"][at:at + int(done)] = np.arange(k0, k0 + int(done)) * P[i, its]
        active = [i for i in active if not info[i, 2]]
        if on_chunk is not None:
            info[:, 1] = kc
            on_chunk(k0, info)
        k0 += nn
    info[:, 1] = kc
    return info


def run_stream(params, state, n, ref, noise, chunk, on_chunk, *, position_ref=None,
               k_start=0, k_contact=None, state_out=None) -> KernelRun:
    """Run ``n`` controller samples of one loop in chunks, handing each to ``on_chunk``.

    The same kernel calls as :func:`run_loop` (bit-identical traces and
    events) with only one chunk of traces in memory: the C kernel only.

    Parameters
    ----------
    params, state
        As for :func:`run_loop` (``state`` copied).
    n : int
        Samples to run (the index after the last).
    ref : object
        ``ref[a:b]`` the force reference (indexed from contact) over
        ``[a, b)``, asked for in increasing order.
    noise : object or None
        ``noise[0, a:b]`` the position noise of samples ``[a, b)``, asked for
        in increasing order; None: no noise.
    chunk : int
        Samples per kernel call (>= 1).
    on_chunk : callable
        ``on_chunk(k0, outputs, info)`` after each call: ``outputs`` the
        recorded channels of samples ``k0, k0 + 1, ...`` (views of buffers
        reused by the next call), ``info`` the run's events so far (as
        :class:`KernelRun` reads them; ``info[1]`` the contact sample).
    position_ref : array_like, shape (n,), optional
        As for :func:`run_loop`.
    k_start : int
        Resume at this sample (``state`` the state there).
    k_contact : int, optional
        With ``k_start``: the contact sample before it (-1: none yet).
    state_out : dict, optional
        Its ``"state"`` is the kernel's state after each chunk (a view,
        valid during ``on_chunk``).

    Returns
    -------
    KernelRun
        Its ``outputs`` empty; events as :func:`run_loop` reports them.

    Raises
    ------
    RuntimeError
        The C kernel is not loaded.
    """
    lib = _load()
    if lib is None:
        raise RuntimeError("C simulation kernel not available")
    p = np.ascontiguousarray(params, dtype=np.float64).reshape(1, -1)
    S = np.array(state, dtype=np.float64).reshape(1, -1)
    n, chunk = int(n), max(1, int(chunk))
    xr = None if position_ref is None else np.ascontiguousarray(position_ref, dtype=np.float64)
    bufs = {name: np.empty(min(chunk, max(n - int(k_start), 1)), dtype=np.float64) for name in OUTPUT_NAMES}

    def handed(k0, info):
        done = int(info[0, 0]) - k0
        if state_out is not None:
            state_out["state"] = S[0]
        on_chunk(k0, {name: buf[:done] for name, buf in bufs.items()}, info[0])

    info = _run_chunked(lib, p, S, n, ref, noise, xr, [bufs], step=chunk, k_start=k_start,
                        kc=None if k_contact is None else [int(k_contact)], on_chunk=handed)
    return KernelRun({}, S[0], info[0], "c")


def run_batch(params, states, n, ref, noises=None, record=OUTPUT_NAMES,
              backend="auto", position_ref=None) -> list:
    """Run ``m`` independent loops of ``n`` samples sharing one reference.

    Parameters
    ----------
    params : array_like, shape (m, len(PARAM_NAMES))
    states : array_like, shape (m, len(STATE_NAMES))
    n : int
    ref : array_like, shape (n,)
    noises : array_like, shape (m, n), optional
    record, backend, position_ref
        As for :func:`run_loop` (``position_ref`` shared by all runs).

    Returns
    -------
    list of KernelRun
        Bit-identical to ``m`` calls of :func:`run_loop`; the C kernel
        advances the runs two at a time with their plant sub-steps
        interleaved (``rfob_run_batch``), which nearly doubles the throughput
        of one core on this latency-bound loop.  The call releases the GIL.
    """
    if backend not in ("auto", "c", "python"):
        raise ValueError("backend must be 'auto', 'c' or 'python'")
    P = np.ascontiguousarray(params, dtype=np.float64)
    S = np.array(states, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != len(PARAM_NAMES):
        raise ValueError(f"params must have shape (m, {len(PARAM_NAMES)})")
    m = P.shape[0]
    if S.shape != (m, len(STATE_NAMES)):
        raise ValueError(f"states must have shape ({m}, {len(STATE_NAMES)})")
    n = int(n)
    r = np.ascontiguousarray(ref, dtype=np.float64)
    if r.shape != (n,):
        raise ValueError("ref must have n entries")
    if noises is not None:
        noises = np.ascontiguousarray(noises, dtype=np.float64)
        if noises.shape != (m, n):
            raise ValueError(f"noises must have shape ({m}, {n})")
    xr = _position_ref(position_ref, n)
    lib = _load() if backend != "python" else None
    if backend == "c" and lib is None:
        raise RuntimeError("C simulation kernel not available")
    if lib is None:
        return [run_loop(P[i], S[i], n, r,
                         None if noises is None else noises[i], record,
                         backend="python", position_ref=xr)
                for i in range(m)]
    names = [nm for nm in OUTPUT_NAMES if nm in record]
    buf = np.empty((m, len(names), n), dtype=np.float64)
    info = _run_chunked(lib, P, S, n, r, noises, xr,
                        [{name: buf[i, j] for j, name in enumerate(names)} for i in range(m)])
    out = []
    for i in range(m):
        k = int(info[i, 0])
        outputs = {name: buf[i, j, :k] for j, name in enumerate(names)}
        out.append(KernelRun(outputs, S[i].copy(), info[i], "c"))
    return out


def run_loop_python(params, state, n, ref, noise=None,
                    record=OUTPUT_NAMES, position_ref=None) -> KernelRun:
    """Pure-Python copy of ``rfob_run`` in ``_simkernel.c`` (same order of
    floating-point operations, so both agree to rounding).

    Same parameters and result as :func:`run_loop`.
    """
    p, s, n, r, noise = _prepare(params, state, n, ref, noise)
    xr = _position_ref(position_ref, n)
    xrl = None if xr is None else xr.tolist()
    P = [float(v) for v in p]
    M, KF = P[_P["M"]], P[_P["KF"]]
    kvf, kcf, ivs = P[_P["kv_frc"]], P[_P["kc_frc"]], P[_P["inv_vs"]]
    K, D, xenv = P[_P["K_env"]], P[_P["D_env"]], P[_P["x_env"]]
    uni = P[_P["unilateral"]] != 0.0
    Mmn, KFn, Mh, KFh = P[_P["M_mn"]], P[_P["K_Fn"]], P[_P["M_hat"]], \
        P[_P["K_F_hat"]]
    gD, gR, eD, eR = P[_P["g_D"]], P[_P["g_R"]], P[_P["e_D"]], P[_P["e_R"]]
    ideal = P[_P["ideal_v"]] != 0.0
    ev, Ts = P[_P["e_v"]], P[_P["Ts"]]
    invTs = 1.0 / Ts
    Cf, kvh, kch, ivsh = P[_P["C_f"]], P[_P["kv_hat"]], P[_P["kc_hat"]], \
        P[_P["inv_vs_hat"]]
    Imax, KP, KVp = P[_P["I_max"]], P[_P["K_P"]], P[_P["K_V"]]
    xt, q = P[_P["x_target"]], P[_P["quant"]]
    N = int(P[_P["substeps"]])
    W = int(P[_P["impact_samples"]])
    XB, VB, IB, FB = P[_P["x_bound"]], P[_P["v_bound"]], P[_P["I_bound"]], \
        P[_P["F_bound"]]
    Fext, Fdh = P[_P["F_ext"]], P[_P["Fd_hat"]]
    h = Ts / float(N)
    hM = h / M
    gDM, gRM = gD * Mmn, gR * Mh
    cD, cR, cv = P[_P["b1_D"]], P[_P["b1_R"]], P[_P["b_v"]]
    b0D, b0R = P[_P["b0_D"]], P[_P["b0_R"]]
    denF, denA = P[_P["den_force"]], P[_P["den_approach"]]
    delay = min(max(int(P[_P["delay"]]), 0), MAX_DELAY)
    fric = kcf != 0.0
    fric_hat = kch != 0.0
    floor, fabs = math.floor, math.fabs
    _tanh = math.tanh

    def tanh(z):  # smooth_sign() of _simkernel.c
        return z if fabs(z) < _TANH_LINEAR else _tanh(z)

    refl = r.tolist()
    noisel = None if noise is None else noise.tolist()

    rec = {name: [] for name in OUTPUT_NAMES if name in record}
    oT, oX, oV, oR = (rec.get(nm) for nm in ("t", "x", "v", "F_ref"))
    oL, oH, oD, oI, oW = (rec.get(nm) for nm in
                          ("F_load", "F_load_hat", "F_dis_hat", "I", "v_hat"))

    x, v, yp, vh, qD, qR = (float(c) for c in s[:6])
    mode = s[6] != 0.0
    dl = [float(c) for c in s[7:]]
    kc = 0 if mode else -1
    impact, impact_k = 0.0, -1
    reason, nonfinite, bad = 0, False, 0.0

    def env_force(x, v):
        if uni:
            if x < xenv:
                return 0.0
            f = D * v + K * (x - xenv)
            return f if f > 0.0 else 0.0
        return D * v + K * (x - xenv)

    substeps = range(N)
    k = 0
    while k < n:
        y = x
        if noisel is not None:
            y += noisel[k]
        if q > 0.0:
            y = floor(y / q + 0.5) * q
        if ideal:
            vh = v
        else:
            vh = ev * vh + cv * ((y - yp) * invTs)
        yp = y
        uD0 = gDM * vh
        uR0 = gRM * vh
        Fdis = (qD + b0D * uD0) - uD0
        Ffh = kvh * vh
        if fric_hat:
            Ffh += kch * tanh(vh * ivsh)
        Fhat = (qR + b0R * uR0) - uR0 - Ffh - Fdh
        if not mode and x >= xenv and (xrl is None or xrl[k] >= xenv):
            mode = True
            kc = k
        if mode:
            fr = refl[k - kc]
            ades = Cf * (fr - Fhat)
            den = denF
        else:
            fr = 0.0
            xtk = xt if xrl is None else xrl[k]
            ades = KP * (xtk - y) - KVp * vh
            den = denA
        I = (Mmn * ades + Fdis) / den
        if I > Imax:
            I = Imax
        elif I < -Imax:
            I = -Imax
        Fdis = Fdis + b0D * (KFn * I)
        Fhat = Fhat + b0R * (KFh * I)
        uD = KFn * I + uD0
        uR = KFh * I + uR0
        qD = eD * (qD + b0D * uD) + cD * uD
        qR = eR * (qR + b0R * uR) + cR * uR
        Fl = env_force(x, v)
        if oT is not None:
            oT.append(float(k) * Ts)
        if oX is not None:
            oX.append(x)
        if oV is not None:
            oV.append(v)
        if oR is not None:
            oR.append(fr)
        if oL is not None:
            oL.append(Fl)
        if oH is not None:
            oH.append(Fhat)
        if oD is not None:
            oD.append(Fdis)
        if oI is not None:
            oI.append(I)
        if oW is not None:
            oW.append(vh)
        Iapp = I
        if delay:
            Iapp = dl[delay - 1]
            dl[1:delay] = dl[0:delay - 1]
            dl[0] = I
        u = KF * Iapp + Fext
        in_window = kc >= 0 and k - kc < W
        for _ in substeps:
            # env_force() inlined (same operations, fewer Python calls)
            if uni:
                if x < xenv:
                    fl = 0.0
                else:
                    fl = D * v + K * (x - xenv)
                    if not fl > 0.0:
                        fl = 0.0
            else:
                fl = D * v + K * (x - xenv)
            ff = kvf * v
            if fric:
                z = v * ivs
                ff += kcf * (z if fabs(z) < _TANH_LINEAR else _tanh(z))
            if in_window and fl > impact:
                impact = fl
                impact_k = k
            v = v + hM * (u - fl - ff)
            x = x + h * v
        if not fabs(x) <= XB:
            reason, bad = 1, x
        elif not fabs(v) <= VB:
            reason, bad = 2, v
        elif not fabs(I) <= IB:
            reason, bad = 3, I
        elif not fabs(Fhat) <= FB:
            reason, bad = 4, Fhat
        elif not fabs(Fdis) <= FB:
            reason, bad = 5, Fdis
        elif not fabs(Fl) <= FB:
            reason, bad = 6, Fl
        k += 1
        if reason:
            nonfinite = not math.isfinite(bad)
            break
    state_out = np.array([x, v, yp, vh, qD, qR, 1.0 if mode else 0.0, *dl])
    info = [k, kc, reason, impact, impact_k, bad, float(nonfinite)]
    outputs = {name: np.array(vals, dtype=np.float64)
               for name, vals in rec.items()}
    return KernelRun(outputs, state_out, info, "python")


def param_index(name: str) -> int:
    """Index of ``name`` in the parameter vector."""
    return _P[name]

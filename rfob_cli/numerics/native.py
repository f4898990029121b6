"""The compiled design-evaluation kernel (``_designkernel.c``), loaded with :mod:`ctypes`.

The objective's search (:mod:`rfob_cli.synthesis.objective`) evaluates tens
of thousands of candidate designs per sweep: the least damping of each loop
with the velocity filter (one 4 x 4 or 5 x 5 eigenproblem) and the 2 %
settling time of the force of eq. (28)'s loop.  In numpy each batch costs some thirty array
operations of Python overhead and LAPACK's general ``dgeev`` per small
matrix; in C a candidate costs 1-2 us for each figure (the settling time up
to about 5 us on the near-cancelled designs of large D; measured on 1e4-3e4
designs near the optimum, Table I's plant).  Splitting a batch over two
threads (``ctypes`` releases the GIL) made the 1e6-point D sweep 5 % slower
on a 2-core VM (12.4 s against 13.1 s, medians of 3), so the batches run in
the calling thread.

Both functions return None when the shared object is not there (the package
installs without a compiler); the caller then runs its numpy twin.  The
twins are the reference: ``tests/test_native.py`` compares them on random and
on designed loops.
"""

from __future__ import annotations

import ctypes
import importlib.machinery
from pathlib import Path

import numpy as np

__all__ = ["available", "least_damping_gv", "settling_times", "eigenvalues", "shipped_library_paths"]

KERNEL_VERSION = 2
MAX_ORDER = 8  # NMAX of the C file

_LIB = None
_TRIED = False


def shipped_library_paths(directory: Path, stem: str) -> list[Path]:
    """Where a compiled kernel ``stem`` built by the install can be: beside its loader, under this
    interpreter's extension suffixes, then any ``stem*.so`` / ``stem*.pyd`` there.  Only there: a path
    from the environment would load and run any library."""
    found = [directory / f"{stem}{suffix}" for suffix in importlib.machinery.EXTENSION_SUFFIXES]
    found.extend(sorted(directory.glob(f"{stem}*.so")))
    found.extend(sorted(directory.glob(f"{stem}*.pyd")))
    return found


def _load():
    global _LIB, _TRIED
    if _TRIED:
        return _LIB
    _TRIED = True
    for path in shipped_library_paths(Path(__file__).resolve().parent, "_designkernel"):
        if not path.is_file():
            continue
        try:
            lib = ctypes.CDLL(str(path))
            ver = lib.rfob_design_kernel_version
            ld, st, eig = lib.rfob_least_damping_gv, lib.rfob_settling_times, lib.rfob_eigenvalues
        except (OSError, AttributeError):
            continue
        ver.restype, ver.argtypes = ctypes.c_int, []
        if ver() < KERNEL_VERSION:
            continue
        c_d, c_l, c_p = ctypes.c_double, ctypes.c_long, ctypes.c_void_p
        ld.restype = c_l
        ld.argtypes = [c_l, c_d, c_d, c_d, c_d, c_p, c_p, c_p, c_l, c_p, c_l, ctypes.c_int, c_p]
        st.restype = None
        st.argtypes = [c_l, ctypes.c_int, c_p, c_p, c_p, c_p, c_d, c_p]
        eig.restype = ctypes.c_int
        eig.argtypes = [c_p, ctypes.c_int, c_p, c_p]
        _LIB = lib
        return lib
    return None


def available() -> bool:
    """Whether the compiled kernel is loaded."""
    return _load() is not None


def _f64(x) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.float64)


def least_damping_gv(mass: float, thrust: float, gv: float, alpha: float, g, c_f, d_env, k_env,
                     keep_x: bool) -> np.ndarray | None:
    """Least damping with the velocity filter of a batch of designed loops.

    The loops of :func:`rfob_cli.loop.blockdiagram.designed_loop_poles`
    (``g`` and ``c_f`` arrays of one length; ``d_env``/``k_env`` scalars or
    arrays of that length), reduced as
    :func:`rfob_cli.synthesis.objective.least_damping`.  NaN where the QR
    iteration did not converge.  None without the kernel.
    """
    lib = _load()
    if lib is None:
        return None
    g, c_f = _f64(g).ravel(), _f64(c_f).ravel()
    n = g.size
    d, k = _f64(d_env).ravel(), _f64(k_env).ravel()
    if c_f.size != n or d.size not in (1, n) or k.size not in (1, n):  # the C loop reads n of each
        raise ValueError(f"least_damping_gv: g has {n} values, c_f {c_f.size}, d_env {d.size}, k_env {k.size}")
    out = np.empty(n)
    if n:
        lib.rfob_least_damping_gv(n, float(mass), float(thrust), float(gv), float(alpha), g.ctypes.data,
                                  c_f.ctypes.data, d.ctypes.data, 1 if d.size > 1 else 0, k.ctypes.data,
                                  1 if k.size > 1 else 0, int(bool(keep_x)), out.ctypes.data)
    return out


def settling_times(poles: np.ndarray, z: np.ndarray, band: float, w: np.ndarray | None = None) -> np.ndarray | None:
    """:func:`rfob_cli.synthesis.objective.settling_times` in C; None without the kernel."""
    lib = _load()
    if lib is None or poles.ndim != 2 or poles.shape[1] > MAX_ORDER:
        return None
    n, m = poles.shape
    re, im = _f64(poles.real), _f64(poles.imag)
    z = _f64(z).ravel()
    if z.size != n:  # the C loop reads one z a row
        raise ValueError(f"settling_times: {n} rows of poles, {z.size} values of z")
    if w is not None:
        w = _f64(w).ravel()
        if w.size != n:
            raise ValueError(f"settling_times: {n} rows of poles, {w.size} values of w")
    out = np.empty(n)
    if n:
        lib.rfob_settling_times(n, m, re.ctypes.data, im.ctypes.data, z.ctypes.data,
                                None if w is None else w.ctypes.data, float(band), out.ctypes.data)
    return out


def eigenvalues(a) -> np.ndarray | None:
    """Eigenvalues of one real square matrix (order <= 8) by the kernel's QR iteration
    (for the tests); None without the kernel or when it did not converge."""
    lib = _load()
    a = np.array(a, dtype=np.float64, order="C")
    if lib is None or a.ndim != 2 or a.shape[0] != a.shape[1] or not 1 <= a.shape[0] <= MAX_ORDER:
        return None
    n = a.shape[0]
    wr, wi = np.empty(n), np.empty(n)
    if lib.rfob_eigenvalues(a.ctypes.data, n, wr.ctypes.data, wi.ctypes.data) != 0:
        return None
    return wr + 1j * wi

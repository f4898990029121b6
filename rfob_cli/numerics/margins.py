"""Stability margins of a SISO loop gain given as a state space (pure numpy).

The loop gain ``L`` is ``C (xI - A)^-1 B + D`` with ``x = jw`` (continuous)
or ``x = e^{jw Ts}`` (discrete, frequencies in rad/s up to ``pi/Ts``); the
closed loop is ``1/(1 + L)`` (negative feedback).  The definitions follow
python-control's ``stability_margins`` (``gm, pm, sm, wpc, wgc, wms``):

* gain margin ``1/|L|`` at the phase crossovers (``Im L = 0``, ``Re L < 0``,
  ``w = 0`` included when ``L(0)`` is finite); of several, the one closest to
  0 dB (smallest ``|log gm|``) as in python-control; ``inf`` if none;
  crossovers where ``|L| <= 1e-9`` (gain margins beyond 1e9, at ``w = 0``
  and Nyquist too) are not counted: there ``L`` is at the rounding level of
  its terms and the sign of its imaginary part is noise;
* phase margin ``180 + angle L`` (deg, wrapped to (-180, 180]) at the gain
  crossovers ``|L| = 1``; of several, the smallest ``|pm|``; ``inf`` if none;
* modulus margin ``min_w |1 + L| = 1/||S||_inf``;
* delay margin ``min PM/w_c`` over all gain crossovers ``w_c`` with the phase
  margin in rad wrapped into [0, 2 pi): the smallest extra delay
  ``e^{-s tau}`` that puts a closed-loop pole on the stability boundary.

Method: ``L`` on a dense log grid (spanning the poles and zeros, with extra
points around lightly damped ones), sign changes of ``Im L`` and of
``log|L|`` refined to 1e-14 relative (the ITP method, :func:`_refine`:
bisection's worst case, superlinear on smooth functions), and the modulus
margin at the zeros of ``d|1 + L|^2/dw`` (exact derivative, refined
likewise).
Deliberate differences from python-control: a discrete phase crossover at
exactly the Nyquist frequency is reported (python-control drops ``z = -1``);
the modulus margin is the true minimum, also when it lies at an end of the
frequency axis (python-control then reports an interior local minimum or
``inf``); ``L = +1`` at a gain crossover gives pm = +180 (python-control -180).
"""

from __future__ import annotations

import math
from dataclasses import asdict

import numpy as np

from rfob_cli.records import frozen

__all__ = ["Margins", "stability_margins", "frequency_response", "frequency_evaluator"]


@frozen
class Margins:
    """Stability margins of a loop gain; frequencies in rad/s.

    Attributes
    ----------
    gain_margin, gain_margin_db, phase_crossover_rad_s : float
        ``gm`` (``inf`` without a phase crossover), ``20 log10(gm)``, ``wpc``
        (``nan`` if none).
    phase_margin_deg, gain_crossover_rad_s : float
        ``pm`` in (-180, 180] (``inf`` if ``|L|`` never crosses 1), ``wgc``.
    delay_margin_s, delay_margin_samples : float
        ``min PM_rad/w_c`` (``inf`` if no crossover) and the same over ``Ts``
        (``nan`` for a continuous loop).
    modulus_margin, modulus_frequency_rad_s : float
        ``sm = min |1 + L|`` and ``wms`` (``inf`` if approached as w -> inf).
    sample_time_s : float or None
        ``None`` for a continuous loop.
    lag_margin_deg : float
        The smallest extra phase lag that makes ``L = -1`` at a gain
        crossover: ``min`` of the phase margins wrapped into [0, 360) (the
        phase behind the delay margin; ``inf`` if no crossover).  Unlike
        ``phase_margin_deg`` it does not report a crossover where lead, not
        lag, would be needed (e.g. below a resonance of the plant).
    gain_increase_margin, gain_decrease_margin : float
        The smallest factor ``> 1`` and the largest factor ``< 1`` by which
        the loop gain can be scaled before a phase crossover reaches -1
        (``inf`` and 0 if there is none): both ends of the gain range that
        ``gain_margin`` (the one closest to 0 dB) summarises.
    """

    gain_margin: float
    gain_margin_db: float
    phase_crossover_rad_s: float
    phase_margin_deg: float
    gain_crossover_rad_s: float
    delay_margin_s: float
    delay_margin_samples: float
    modulus_margin: float
    modulus_frequency_rad_s: float
    sample_time_s: float | None
    lag_margin_deg: float = math.inf
    gain_increase_margin: float = math.inf
    gain_decrease_margin: float = 0.0

    def as_dict(self) -> dict:
        """The fields as plain Python floats (``inf``/``nan`` kept)."""
        return {k: (None if v is None else float(v)) for k, v in asdict(self).items()}


def _siso(A, B, C, D):
    A = np.asarray(A, dtype=float)
    n = A.shape[0] if A.size else 0
    B, C, D = (np.asarray(M, dtype=float) for M in (B, C, D))
    if A.size != n * n or B.size != n or C.size != n or D.size != 1:
        raise ValueError("stability_margins needs a SISO state space: A (n, n), B (n, 1), C (1, n), D (1, 1)")
    return A.reshape(n, n), B.reshape(n, 1), C.reshape(1, n), float(D.reshape(()))


def _solve(M, R):
    try:
        return np.linalg.solve(M, R)
    except np.linalg.LinAlgError:  # a frequency exactly on a pole: non-finite there only
        out = np.full(R.shape, np.inf + 0j)
        for i in np.flatnonzero(np.abs(np.linalg.det(M)) > 0):
            out[i] = np.linalg.solve(M[i], R[i])
        return out


def _response(A, B, C, D, omega, ts, derivative=False):
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    x = 1j * w if ts is None else np.exp(1j * w * ts)
    n = A.shape[0]
    if n == 0:
        return np.full(w.shape, D + 0j), np.zeros(w.shape, complex)
    L, dL = np.empty(w.size, complex), np.empty(w.size, complex)
    step = max(1, 2**20 // (n * n))  # chunks of (xI - A) of ~16 MB
    with np.errstate(all="ignore"):  # non-finite values near poles are screened by the callers
        for k in range(0, w.size, step):
            M = x[k:k + step, None, None] * np.eye(n) - A
            X = _solve(M, np.broadcast_to(B.astype(complex), (M.shape[0], n, 1)))
            L[k:k + step] = (C @ X)[:, 0, 0] + D
            if derivative:  # dL/dx = -C (xI - A)^-2 B
                dL[k:k + step] = -(C @ _solve(M, X))[:, 0, 0]
    return L, (dL * (1j if ts is None else 1j * ts * x) if derivative else None)  # chain rule to d/dw


def _evaluator(A, B, C, D, ts):
    # L(x) = D + sum r_i/(x - lambda_i) from the eigendecomposition when it is well conditioned: O(n) a
    # frequency instead of an n x n solve (the refinement evaluates L a few hundred times); otherwise
    # (repeated or nearly defective poles) the solve, which needs no diagonalisation
    n = A.shape[0]
    if n:
        lam, V = np.linalg.eig(A)
        with np.errstate(all="ignore"):
            cond = np.linalg.cond(V)
        if np.isfinite(cond) and cond < 1e6:
            r = (C @ V)[0] * np.linalg.solve(V, B.astype(complex))[:, 0]

            def modal(omega, derivative=False):
                w = np.atleast_1d(np.asarray(omega, dtype=float))
                x = 1j * w if ts is None else np.exp(1j * w * ts)
                with np.errstate(all="ignore"):
                    q = 1.0 / (x[:, None] - lam[None, :])
                    L = q @ r + D
                    if not derivative:
                        return L, None
                    dL = -(q * q) @ r
                return L, dL * (1j if ts is None else 1j * ts * x)

            return modal
    return lambda omega, derivative=False: _response(A, B, C, D, omega, ts, derivative)


def frequency_evaluator(A, B, C, D, sample_time_s=None):
    """``omega -> L(jw)`` (or ``L(e^{jw Ts})``) for many calls on one loop.

    From the eigendecomposition of ``A`` when it is well conditioned (``O(n)`` a
    frequency, for refinements that evaluate ``L`` hundreds of times), from an
    ``n x n`` solve a frequency otherwise; the values equal
    :func:`frequency_response` to rounding.

    Parameters
    ----------
    A, B, C, D : array_like
        SISO state space, shapes (n, n), (n, 1), (1, n), (1, 1).
    sample_time_s : float, optional
        ``Ts`` of a discrete loop; ``None`` (default) for a continuous one.

    Returns
    -------
    callable
        ``f(omega) -> ndarray of complex`` (1-D ``omega`` in rad/s).

    Examples
    --------
    >>> f = frequency_evaluator([[-1.0]], [[1.0]], [[1.0]], [[0.0]])  # 1/(s + 1)
    >>> complex(np.round(f(np.array([1.0]))[0], 12))
    (0.5-0.5j)
    """
    ev = _evaluator(*_siso(A, B, C, D), sample_time_s)
    return lambda omega: ev(omega)[0]


def frequency_response(A, B, C, D, omega, sample_time_s=None) -> np.ndarray:
    """Complex loop gain ``L(jw)`` (continuous) or ``L(e^{jw Ts})`` (discrete).

    Parameters
    ----------
    A, B, C, D : array_like
        SISO state space, shapes (n, n), (n, 1), (1, n), (1, 1).
    omega : array_like
        Frequencies in rad/s.
    sample_time_s : float, optional
        ``Ts`` of a discrete loop; ``None`` (default) for a continuous one.

    Returns
    -------
    ndarray of complex, shape ``omega.shape`` (non-finite exactly on a pole).

    Examples
    --------
    >>> complex(frequency_response([[0.0]], [[1.0]], [[1.0]], [[0.0]], [2.0])[0])  # 1/s
    -0.5j
    """
    L, _ = _response(*_siso(A, B, C, D), omega, sample_time_s)
    return L.reshape(np.shape(omega))


def _refine(f, a, b, fa, fb, rtol=1e-14):
    """Roots of ``f`` in the brackets ``[a, b]`` (a sign change each), all at once, to ``rtol``.

    The ITP method (interpolate, truncate, project: Oliveira and Takahashi,
    ACM TOMS 47, 2020): regula falsi steps nudged towards the midpoint and
    kept within a shrinking distance of it, so that a root is never found
    in more steps than bisection would take (``n_half + 1``) and a smooth
    function's root in ~9 batched evaluations from a grid bracket, where
    bisection needs ~45.  Rounding noise in ``f`` near a root cannot stall
    it: each step keeps a bracket.  A bracket that has converged is left as
    it is, so each root is the one its bracket alone would give.
    """
    a, b, fa, fb = (np.array(v, dtype=float) for v in (a, b, fa, fb))
    sign = np.where(fa > 0, -1.0, 1.0)  # oriented so that f(a) <= 0 <= f(b)
    fa, fb = fa * sign, fb * sign
    eps = 0.5 * rtol * b
    width0 = b - a
    k1 = 0.2 / np.where(width0 > 0, width0, 1.0)  # kappa_1 = 0.2/(b - a), kappa_2 = 2, n_0 = 1
    n_max = np.ceil(np.log2(np.maximum(width0 / (2.0 * eps), 1.0))) + 1.0
    for j in range(200):  # n_max <= ~1100 only for a bracket of 1e300 of its tolerance; typically ~45
        width = b - a
        live = width > 2.0 * eps
        if not live.any():
            break
        mid = 0.5 * (a + b)
        with np.errstate(all="ignore"):
            xf = (b * fa - a * fb) / (fa - fb)  # regula falsi
        xf = np.where(np.isfinite(xf), xf, mid)
        toward = np.sign(mid - xf)
        # at least the tolerance: once regula falsi has the root to rounding, a step of eps past it (towards
        # the midpoint) moves the other end there and the bracket is done (k1 width^2 can be below an ulp)
        delta = np.maximum(k1 * width**2, eps)
        xt = np.where(delta <= np.abs(mid - xf), xf + toward * delta, mid)  # truncation
        reach = eps * 2.0 ** (n_max - j) - 0.5 * width
        x = np.where(np.abs(xt - mid) <= reach, xt, mid - toward * reach)  # projection
        fx = f(x) * sign
        up, down, hit = live & (fx > 0), live & (fx < 0), live & (fx == 0)
        b, fb = np.where(up | hit, x, b), np.where(up, fx, fb)
        a, fa = np.where(down | hit, x, a), np.where(down, fx, fa)
    return 0.5 * (a + b)


def _grid(A, B, C, D, ts):
    # characteristic frequencies of the poles and zeros (zeros: SISO identity
    # num = det(xI - A + BC) - det(xI - A) + D det(xI - A); leading
    # coefficients at the rounding level of the difference are dropped)
    n = A.shape[0]
    roots = np.zeros(0, complex)
    if n:
        pa, pb = np.poly(A), np.poly(A - B @ C)
        num = pb - pa + D * pa
        big = np.flatnonzero(np.abs(num) > 1e-9 * (np.abs(pb) + (1 + abs(D)) * np.abs(pa)))
        roots = np.concatenate([np.linalg.eigvals(A), np.roots(num[big[0]:]) if big.size else []])
    if ts is not None:
        roots = np.log(roots[np.abs(roots) > 1e-300].astype(complex)) / ts
    mag = np.abs(roots)
    top = math.pi / ts if ts is not None else 0.0
    keep = np.isfinite(mag) & (mag > 1e-9 * max(mag.max(initial=0.0), top, 1e-3))
    s, mag = roots[keep], mag[keep]
    lo = 1e-3 * mag.min() if mag.size else 1e-3
    hi = 1e3 * mag.max() if mag.size else 1e7
    if ts is not None:
        lo, hi = min(lo, 1e-3 * top), top
    extra = [w + max(abs(z.real), 1e-7 * w) * np.array([-8, -4, -2, -1, -0.5, 0.5, 1, 2, 4, 8])
             for z in s if (w := abs(z.imag)) > 0]
    return lo, hi, np.concatenate(extra) if extra else np.zeros(0)


def _asymptotic_crossing(w, m):
    # where |L| ~ m0 (w/w0)^p (power law past the poles and zeros) reaches 1
    p = math.log(m[1] / m[0]) / math.log(w[1] / w[0])
    return w[0] * math.exp(-math.log(m[0]) / p) if abs(p) > 0.5 else w[0]


def stability_margins(A, B, C, D, sample_time_s=None, *, n_grid=4000) -> Margins:
    """Gain, phase, delay and modulus margins of the loop gain ``L``.

    Parameters
    ----------
    A, B, C, D : array_like
        SISO state space of ``L``, shapes (n, n), (n, 1), (1, n), (1, 1).
    sample_time_s : float, optional
        ``Ts`` of a discrete loop; ``None`` (default) for a continuous one.
    n_grid : int, optional
        Log-spaced grid points before the refinement (default 4000; at least
        250 a decade).

    Returns
    -------
    Margins

    Examples
    --------
    >>> A = [[0, 1, 0], [0, 0, 1], [0, -2, -3]]   # 2/(s^3 + 3 s^2 + 2 s)
    >>> m = stability_margins(A, [[0], [0], [1]], [[2, 0, 0]], [[0]])
    >>> round(m.gain_margin, 9), round(m.phase_crossover_rad_s ** 2, 9)
    (3.0, 2.0)
    >>> round(m.phase_margin_deg, 4), round(m.gain_crossover_rad_s, 4)
    (32.6131, 0.7494)
    """
    A, B, C, D = _siso(A, B, C, D)
    with np.errstate(all="ignore"):  # 0/0 exactly on a pole or zero is screened below, never a warning
        return _margins(A, B, C, D, sample_time_s, n_grid)


def _margins(A, B, C, D, sample_time_s, n_grid) -> Margins:
    n = A.shape[0]
    ts = None if sample_time_s is None else float(sample_time_s)
    if ts is not None and not ts > 0:
        raise ValueError(f"sample_time_s must be positive or None, got {sample_time_s}")
    lo, hi, extra = _grid(A, B, C, D, ts)
    ev = _evaluator(A, B, C, D, ts)
    for _ in range(2):  # widen the grid where |L| crosses 1 on a power-law asymptote outside it
        probe = np.array([lo, lo * 1.01, hi / 1.01, hi])
        mag = np.abs(ev(probe)[0])
        if np.all(np.isfinite(mag) & (mag > 0)):
            lo = min(lo, _asymptotic_crossing(probe[:2], mag[:2]) / 1e2)
            if ts is None:
                hi = max(hi, _asymptotic_crossing(probe[:1:-1], mag[:1:-1]) * 1e2)
    lo = max(lo, hi * 1e-24)
    w = np.geomspace(lo, hi, max(n_grid, int(250 * math.log10(hi / lo))))  # >= 250 a decade
    if ts is not None:  # last interior point just below Nyquist, where Im L = 0 by symmetry
        w = np.append(w, hi * (1 - 1e-7))
    w = np.sort(np.concatenate([w, extra[(extra > lo) & (extra < hi)]]))
    w = w[np.r_[True, w[1:] > w[:-1]]]  # np.unique would import numpy.ma (~20 ms of start-up)
    L, dL = ev(w, derivative=True)
    ok = np.isfinite(L) & (L != 0)

    def brackets(v):
        f_ok = ok & np.isfinite(v)
        return np.flatnonzero(f_ok[:-1] & f_ok[1:] & ((v[:-1] >= 0) != (v[1:] >= 0)))

    # The three families of roots, refined in one batch (one evaluation of L and dL/dw a step):
    # phase crossovers, sign changes of sin(angle L) (those through a pole are rejected); where
    # |L| < 1e-9 a phase crossover would be a gain margin beyond 1e9, which no loop can use, and there
    # the phase of L (a difference of much larger terms, e.g. near DC) is often rounding noise
    # producing hundreds of spurious sign changes: not searched.  Gain crossovers, sign changes of
    # log|L|.  Stationary points of |1 + L|^2 (exact derivative) for the modulus margin.
    inner = w < hi if ts is not None else np.ones(w.size, bool)
    inner &= np.abs(np.where(ok, L, 0)) > 1e-9
    families = (np.where(inner, np.where(ok, L.imag / np.where(ok, abs(L), 1), 0), np.nan),
                np.log(np.where(ok, abs(L), 1.0)),
                np.where(ok, (np.conj(1 + L) * dL).real, np.nan))
    found = [brackets(v) for v in families]
    kind = np.concatenate([np.full(i.size, k) for k, i in enumerate(found)])
    idx = np.concatenate(found)

    def value(x):
        v, dv = ev(x, derivative=True)
        return np.where(kind == 0, v.imag / abs(v), np.where(kind == 1, np.log(abs(v)), (np.conj(1 + v) * dv).real))

    f_grid = np.stack(families)
    root = _refine(value, w[idx], w[idx + 1], f_grid[kind, idx], f_grid[kind, idx + 1])  # (stability_margins ignores floating-point errors)
    wpc, wgc, wst = ([float(x) for x in root[kind == k]] for k in range(3))

    finite_dc = n == 0 or bool(np.linalg.cond((0.0 if ts is None else 1.0) * np.eye(n) - A) < 1e12)
    ends = [0.0] * finite_dc + [hi] * (ts is not None)  # L is real at w = 0 and at Nyquist
    # L at every point the margins are read at, in one evaluation
    points = ends + wpc + wgc + wst
    at = dict(zip(points, (complex(v) for v in ev(np.array(points, dtype=float))[0]))) if points else {}
    # at w = 0 and at Nyquist too, a phase crossover is one where |L| > 1e-9: below, L is a difference of
    # much larger terms at the rounding level (e.g. a loop whose DC gain is zero), and its sign noise
    pc = [(x, v) for x in ends + wpc if np.isfinite(v := at[x]) and abs(v) > 1e-9]
    pc = [(x, 1 / abs(v)) for x, v in pc if v.real < 0 and abs(v.imag) <= 1e-6 * abs(v)]
    wgm, gm = min(pc, key=lambda p: abs(math.log(p[1])) if p[1] > 0 else math.inf, default=(math.nan, math.inf))

    pms = [(x, (math.degrees(np.angle(at[x])) + 360) % 360 - 180) for x in wgc]
    pms = [(x, 180.0 if p == -180.0 else p) for x, p in pms]  # (-180, 180]
    pm_w, pm = min(pms, key=lambda p: abs(p[1]), default=(math.nan, math.inf))
    delay = min(((math.radians(p) % (2 * math.pi)) / x for x, p in pms), default=math.inf)
    lag = min((p % 360.0 for _, p in pms), default=math.inf)
    up = min((g for _, g in pc if g > 1.0), default=math.inf)
    down = max((g for _, g in pc if g < 1.0), default=0.0)

    # modulus margin: the stationary points of |1 + L|^2, the ends of the axis and, should a
    # refinement fail, the best grid point
    cand = [(x, abs(1 + at[x])) for x in wst + ends]
    cand += [(math.inf, abs(1 + D))] * (ts is None)
    if ok.any():
        i = np.flatnonzero(ok)[np.argmin(abs(1 + L[ok]))]
        cand.append((w[i], abs(1 + L[i])))
    wms, sm = min((p for p in cand if np.isfinite(p[1])), key=lambda p: p[1])
    return Margins(
        gain_margin=float(gm), gain_margin_db=float(20 * math.log10(gm)) if gm > 0 else -math.inf,
        phase_crossover_rad_s=float(wgm), phase_margin_deg=float(pm), gain_crossover_rad_s=float(pm_w),
        delay_margin_s=float(delay), delay_margin_samples=float(delay / ts) if ts else math.nan,
        modulus_margin=float(sm), modulus_frequency_rad_s=float(wms), sample_time_s=ts,
        lag_margin_deg=float(lag), gain_increase_margin=float(up), gain_decrease_margin=float(down))

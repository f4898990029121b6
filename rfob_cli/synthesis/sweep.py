"""The design of ``rfob design`` over a range of environments, vectorised (Fig. 8).

:func:`sweep` evaluates :func:`rfob_cli.synthesis.rules.design` at every environment
of a range of ``K_env`` or ``D_env`` (the other inputs fixed) with numpy
arrays instead of a Python loop, and returns the same numbers: ``alpha g``,
``C_f``, ``xi``, ``w_n``, ``k``, ``p``, ``eta``, ``gamma``, the poles of eq.
(28) (eq. (12) for damping), Routh-Hurwitz stability and feasibility.  The
scalar :func:`~rfob_cli.synthesis.rules.design` stays the reference: a point the fast
path cannot settle (listed in :attr:`SweepResult.fallback`) is computed by
it, and tests compare the two on random samples.

Fast paths
----------
* damping (IV-A) and stiff (IV-B): closed forms, (14)-(15), (21)-(27).
* stiff and damping (IV-C), Rule A (``eta`` fixed, ``xi`` the largest
  admissible, rounded down to 3 significant figures).  On the curve of (A3)
  put ``z = xi k``; then (A3) reads ``2 eta z^2 - eta delta k^2 z + k^2 - 1 =
  0``, so ``k^2 = (1 - 2 eta z^2)/(1 - eta delta z)`` and

      xi^2 = h(z) = z^2 (1 - eta delta z) / (1 - 2 eta z^2),

  while (35) is ``delta/(2+eta) < z <= vartheta/(2+eta) = c`` (``mid = (2+eta)
  w_0 z``).  On this curve (34) holds automatically (``k < 1`` iff ``z >
  delta/2`` iff ``psi k < 1``), so the admissible ``xi`` form the image of an
  interval of ``z`` under ``sqrt(h)``: at ``z = c`` the closed form of the
  brief, ``xi^2 = c^2 (1 - eta delta c)/(1 - 2 eta c^2)``.  ``h' = 0`` reduces
  to ``2 eta^2 delta z^3 - 3 eta delta z + 2 = 0``, whose minimum over ``z >
  0`` is ``2 (1 - sqrt(eta delta^2 / 2))`` (at ``z = 1/sqrt(2 eta)``): for
  ``eta delta^2 < 2``, ``h`` increases on both branches and the top of the
  admissible set is ``h(c)``; for ``eta delta^2 > 2`` the branch ``z <
  1/(eta delta)`` has an interior maximum (a double root of (A3)) and the
  branch ``z > 1/sqrt(2 eta)`` an interior minimum, both found in closed form
  (trigonometric solution of that cubic).  The result reproduces
  ``_largest_admissible_xi`` (grid of 481 ``xi``, bisection, 3-s.f. rounding)
  whenever the top component of the admissible set contains a grid point
  and the edge is not within 1e-9 of a 3-s.f. value; otherwise the point
  falls back to the scalar design.  ``k`` is then the root of (A3) nearest 1
  (trigonometric cubic and a Newton step; same roots as :func:`rfob_cli.numerics.cubic.real_roots`).
* stiff and damping, Rule B at ``xi = 1`` (the paper's branch ``xi+ >= 1``):
  one cubic of (39) per point.

Everything else (Rule B with a searched ``xi``, Rule A as the second
attempt) and every point where a root lies within ~1e-11 of an
admissibility threshold, a cubic is within 1e-9 of a double root, or ``xi``
is within 1e-9 of a 3-s.f. step, falls back to the scalar design.  On the
default ranges at Table I (``K_env`` or ``D_env`` in ``[10, 1e6]``, 10^6
log-spaced points) 4 ``K_env`` points fall back (``K_env ~ 40 N/m``, where
``psi k -> 1`` makes (36) 0/0) and no ``D_env`` point; the Monte Carlo
comparison in the tests bounds the rate elsewhere.

Performance: the arrays are processed in chunks of 8192 points so that the
temporaries stay in cache (about 2x faster than whole-array operations at
10^6 points); the cubics are solved in closed form (trigonometric /
Cardano) with one guarded Newton step, about 10x faster than the batched
companion-matrix eigenvalues of :func:`rfob_cli.numerics.cubic.real_roots`.

Poles are returned in closed form, ``-p`` and ``-xi w_n +- j w_n sqrt(1 -
xi^2)``, the exact roots of eq. (28) by construction of (29)-(31); the scalar
design computes them with :func:`numpy.roots`, which agrees to ~1e-12 except
at the double root ``xi = 1`` (e.g. Rule B), where ``numpy.roots`` itself is
only ~1e-8 accurate.
"""

from __future__ import annotations

import collections
import inspect
import itertools
import math
import os
from dataclasses import dataclass, field

from typing import Callable

import numpy as np

from rfob_cli.synthesis import rules as dsg
from rfob_cli.loop.constraints import BOUND_RTOL, within
from rfob_cli.loop.model import TABLE_I
from rfob_cli.loop.polynomials import eq28_coefficients
from rfob_cli.synthesis.rules import DEFAULT_ETA, DEFAULT_GAMMA, DEFAULT_XI_DAMPING, Env, make_inputs
from rfob_cli.loop.validation import LIMITS, MEMORY_BUDGET_BYTES, ParameterError, memory_text, within_memory
from rfob_cli.numerics.cubic import close_roots, closed_form_roots, newton_step
from rfob_cli.records import frozen

SWEEP_VARIABLES = ("k_env", "d_env")
MAX_SWEEP_POINTS = 10_000_000
BYTES_PER_POINT = 440
"""Memory of a sweep per point with an objective (its arrays and temporaries; measured 432 B)."""
BYTES_PER_POINT_PAPER = 180
"""Memory of a sweep per point with ``objective="paper"`` (measured 165 B)."""
BYTES_PER_POINT_VF = 110
"""Extra memory per point with ``velocity_filter`` (six complex poles and a verdict)."""
BYTES_PER_REPLACED = 900
"""Memory per point whose interpolated design is not admissible, streamed or not: its replacement
design, figures and place in the continuity report are kept until the sweep is written (measured
about 880 B with ``--eta 1``, where 43 % of the points are replaced; with the defaults at 1e6 points
0 to 782, points of the narrow intervals of the refinement)."""
REPLACED_BUDGET_BYTES = MEMORY_BUDGET_BYTES
"""The memory the replaced points of a sweep may take (:func:`_within_replacement_budget`)."""

# status codes
FEASIBLE = 0
CONSTRAINT_FAILED = 1
NO_DESIGN = 2
INADMISSIBLE_PARAMETER = 3
UNRESOLVED = 4
STATUS_TEXT = {
    FEASIBLE: "feasible: every constraint is met",
    CONSTRAINT_FAILED: "a constraint of the design is not met",
    NO_DESIGN: "no xi and eta meet (35) at this environment",
    INADMISSIBLE_PARAMETER: "a given xi, eta or gamma is not admissible at this environment",
    UNRESOLVED: ("objective: the design interpolated between anchors is not admissible here, even after "
                 "refining the anchors; sweep a narrower range"),
}

# rule codes
RULE_NONE = 0
RULE_DAMPING = 1
RULE_STIFF = 2
RULE_A = 3
RULE_B = 4
RULE_OBJECTIVE = 5
RULE_TEXT = {
    RULE_NONE: "no design",
    RULE_DAMPING: "Sec. IV-A: w_n from gamma, alpha*g (14), C_f (15)",
    RULE_STIFF: "Sec. IV-B: k (26), p (24), alpha*g (21), C_f (22)",
    RULE_A: "Sec. IV-C Rule A: eta fixed, k the root of (A3) nearest 1",
    RULE_B: "Sec. IV-C Rule B: (35) upper bound met with equality, k from (39), eta from (36)",
    RULE_OBJECTIVE: ("the objective of the inputs (rfob design --objective), solved at the anchor points; "
                     "between anchors xi and k (gamma for damping) interpolated in log of the swept variable "
                     "(beyond a jump of the figure that the anchors' margins moved, solved at every point); "
                     "every constraint evaluated at every point"),
}
MAX_ANCHORS = 32
"""Environments at which a sweep with an objective solves it first (all points when there are fewer)."""
GLOBAL_MIN_SPAN = 1.0 / 8.0
"""A refinement's new anchor in an interval narrower than this share of the first anchors' spacing
is continued from both ends only (when that meets the floor): design()'s global search has run at
every anchor down to that width, so near it the set's every branch is already one of the ends'."""
SWEEP_BAND_MARGIN = 0.02
"""The fast objective's anchors are solved against the 2 % band narrowed by this fraction."""
SWEEP_FLOOR_MARGIN = 0.002
"""The anchors are solved with the damping floor raised by this much (the user's where that fails)."""
CHECK_TOL = 0.05
"""An interpolated design may settle this much (relative) slower than its anchors (log-interpolated)."""
VERIFY_POINTS = 16384
"""Points of a sweep at which the interpolated design is verified (every point of a smaller sweep)."""
MAX_SOLVES = 1500
"""Solutions of the objective one sweep may compute (anchors and checks)."""
SEGMENT_TOL = 0.03
"""An interpolated design may settle this much (relative) slower than a design of the segment between
its anchors' designs at its environment (:data:`SEGMENT_STEPS` of them) before its interval is refined."""
SEGMENT_STEPS = 9
"""Designs of that segment tried (evenly spaced in log, both anchors' own included)."""
SEGMENT_SAMPLES = 16
"""Verified samples of an interval at which the segment is tried (every one of a smaller interval)."""
DENSE_SPACINGS = 2.0
"""An interval of anchors at most this many sample spacings wide has every point verified."""
SETTLING_BAND_SWEEP = 0.02 * (1.0 - SWEEP_BAND_MARGIN)
"""The band the segment's designs are judged against: the anchors' (an anchor could be such a design)."""
STRIP_FIRST = 8
"""Points beyond a jump of the figure solved first with design()'s objective (doubled while the last is faster)."""
MAX_STRIP_POINTS = 4096
"""Points of one sweep its strips may solve (design()'s objective, one search a point)."""
STRIP_SMOOTH = 1.1
STRIP_CALM = 3
"""A jump's strip is solved where the :data:`STRIP_CALM` steps between evaluated points on each side of
it change the figure by at most :data:`STRIP_SMOOTH` (a jump between two smooth branches)."""
STRIP_WINDOW = 512
"""At most this many points of a strip solved together (the memory of their searches' batches)."""
STRIP_STEP = 0.002
"""The first step (log coordinates) of a strip's local searches, each from a neighbour's solution: the
fast branch's valley narrows near its end, and a wider step leaves it for the slow one."""
STRIP_GLOBAL_COST = 16
"""design()'s search at the end of a strip, counted as this many points of :data:`MAX_STRIP_POINTS`."""
STRIP_CUT_CAUSE = ("the sweep's margins may have moved design()'s jump: design()'s objective was not solved "
                   "beyond it, or at as many points as the budget allows (MAX_STRIP_POINTS), all of them faster: "
                   "sweep fewer points here")
"""The cause of a jump where :data:`MAX_STRIP_POINTS` stopped a strip, or left it unsolved."""
STRIP_MAX_RATIO = 10.0
"""A jump of the figure by more than this is no peak of the tail crossing the band (whose settling time
moves to a neighbouring peak's); its strip is not solved (the near-cancelled designs of D/M >> g_v
jump by 1e6)."""
LOCAL_TOL = 1e-4
"""The continuation's zoom ends at this step (log coordinates); design()'s global search at 1e-5."""
SOLVE_IN_BATCHES = True
"""design()'s search at every first anchor in one batch, and each round of the refinement's local
and global searches in batches (the same result as one by one); False: every search one by one, the
reference (tests)."""

_UNITS = {"k_env": "N/m", "d_env": "N s/m"}
_FIELDS = ("alpha_g", "c_f", "xi", "wn", "k", "p", "eta", "gamma")
_CHUNK = 8192
SPAN = 32 * _CHUNK
"""Points one span (a distributed task) of :func:`sweep` designs."""
# sweep columns that are the designed loop's, by their Loop field
_LOOP_FIELD = {"alpha_g": "alpha_g_rad_s", "c_f": "c_f_per_kg", "g_dob": "g_dob_rad_s"}


def env_range(lo: float = 10.0, hi: float = 1e6, n: int = 100, *, parameter: str = "k_env") -> np.ndarray:
    """``n`` log-spaced environment values from ``lo`` to ``hi`` (Fig. 8 axis).

    Raises
    ------
    ParameterError
        ``lo``/``hi`` not finite and > 0, ``lo > hi``, or ``n`` outside
        ``[1, MAX_SWEEP_POINTS]``.

    Examples
    --------
    >>> from rfob_cli import env_range
    >>> env_range(10.0, 1e4, 4)
    array([   10.,   100.,  1000., 10000.])
    """
    unit = _UNITS.get(parameter, "")
    lo = float(check_values(f"{parameter}_min", lo, limits=parameter)[0])
    hi = float(check_values(f"{parameter}_max", hi, limits=parameter)[0])
    if lo > hi:
        raise ParameterError(f"{parameter}_min", f"must be <= {parameter}_max = {hi:g} {unit}, got {lo:g}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= MAX_SWEEP_POINTS:
        raise ParameterError("points", f"must be an integer in [1, {MAX_SWEEP_POINTS}], got {n!r}")
    return np.geomspace(lo, hi, int(n))


def check_values(name: str, values, *, limits: str | None = None, max_size: int = MAX_SWEEP_POINTS) -> np.ndarray:
    """Validate an array of parameter values against ``LIMITS[limits or name]``.

    Returns the values as a 1-D float array.

    Raises
    ------
    ParameterError
        Empty, too long, not numeric, or a value not finite, <= 0 or outside
        the tested range (the message names the first offending value).
    """
    try:
        v = np.atleast_1d(np.asarray(values, dtype=float)).ravel()
    except (TypeError, ValueError):
        raise ParameterError(name, f"expected numbers, got {values!r}") from None
    if v.size == 0 or v.size > max_size:
        raise ParameterError(name, f"must have 1..{max_size} values, got {v.size}")
    low, high, unit = LIMITS[limits or name]
    suffix = f" {unit}" if unit else ""
    bad = ~(np.isfinite(v) & (v > 0.0))
    if bad.any():
        raise ParameterError(name, f"must be finite numbers > 0{suffix}, got {v[bad][0]:g}")
    out = (v < low) | (v > high)
    if out.any():
        raise ParameterError(
            name, f"must be in [{low:g}, {high:g}]{suffix} (the range rfob's numerics are tested on), got {v[out][0]:g}"
        )
    return v


@frozen
class SweepResult:
    """:func:`sweep` result: one entry per environment (arrays of shape ``(n,)``).

    Attributes
    ----------
    env : Env
        Environment model.
    variable : str
        ``"k_env"`` or ``"d_env"``: the swept input.
    inputs : DesignInputs
        The fixed inputs (the swept field holds the first value).
    k_env, d_env : numpy.ndarray
        Environment stiffness [N/m] and damping [N s/m] (NaN where the model
        has no such term).
    status : numpy.ndarray of int8
        :data:`STATUS_TEXT` code (0 feasible).
    feasible : numpy.ndarray of bool
        Every constraint of :func:`~rfob_cli.synthesis.rules.design` met.
    rule : numpy.ndarray of int8
        :data:`RULE_TEXT` code of the procedure used.
    alpha_g, g_dob, c_f, xi, wn, k, p, eta, gamma : numpy.ndarray
        As :class:`~rfob_cli.synthesis.rules.Design` (``alpha g`` [rad/s], ``g =
        g_DOB = g_RFOB`` [rad/s], ``C_f`` [1/kg], ``w_n`` [rad/s], ``p``
        [rad/s]); NaN where not applicable or no design.
    poles : numpy.ndarray of complex
        Shape ``(n, 3)``: poles of eq. (28) [rad/s], each row sorted by real
        then imaginary part; eq. (12) has two (third column NaN).
    stable : numpy.ndarray of bool
        Routh-Hurwitz verdict on eq. (28).
    fallback : numpy.ndarray of int
        Indices computed by the scalar design (the fast path could not
        settle them).
    poles_with_velocity_filter : numpy.ndarray or None
        With ``velocity_filter=True``: poles of the full loop with ``g_v``
        (:func:`rfob_cli.loop.blockdiagram.force_loop`), shape ``(n, 6)``
        (NaN-padded).
    stable_with_velocity_filter : numpy.ndarray or None
        All of those in the open left half plane.
    anchor : numpy.ndarray of bool or None
        With an objective (not ``paper``): the points where it was solved
        (every point of a sweep of at most :data:`MAX_ANCHORS`).
    settling_time_s, least_damping_with_velocity_filter : numpy.ndarray or None
        With an objective: the 2 % settling time of the force ``(1 + s/g) F_hat`` of eq. (28) [s] (the
        objective's figure; a bandwidth objective reports its bandwidth in
        rad/s here) and the least damping with ``g_v`` of the design given,
        at the points where the sweep verified it (every point of a sweep
        of at most :data:`VERIFY_POINTS` distinct values; else the anchors,
        that many points evenly spaced and every point of the narrow
        intervals of the refinement), NaN elsewhere.
    jumps : tuple of dict
        With an objective: where its figure jumps by more than
        :data:`JUMP_RATIO` between neighbouring points of
        ``settling_time_s``, with the cause (:func:`_jumps`).
    drive : SweepDriveCheck or None
        The designs judged on the sampled loop the drive runs
        (:func:`rfob_cli.analysis.drive.sweep_on_drive`, which ``rfob sweep`` applies); None from
        :func:`sweep` itself, which judges the designed loop only.
    """

    env: Env
    variable: str
    inputs: dsg.DesignInputs
    k_env: np.ndarray
    d_env: np.ndarray
    status: np.ndarray
    feasible: np.ndarray
    rule: np.ndarray
    alpha_g: np.ndarray
    g_dob: np.ndarray
    c_f: np.ndarray
    xi: np.ndarray
    wn: np.ndarray
    k: np.ndarray
    p: np.ndarray
    eta: np.ndarray
    gamma: np.ndarray
    poles: np.ndarray
    stable: np.ndarray
    fallback: np.ndarray
    poles_with_velocity_filter: np.ndarray | None = None
    stable_with_velocity_filter: np.ndarray | None = None
    anchor: np.ndarray | None = None
    settling_time_s: np.ndarray | None = None
    least_damping_with_velocity_filter: np.ndarray | None = None
    jumps: tuple = ()
    legend: dict = field(default_factory=lambda: {"status": STATUS_TEXT, "rule": RULE_TEXT})
    drive: object = None

    @property
    def values(self) -> np.ndarray:
        """The swept variable's values."""
        return getattr(self, self.variable)

    @property
    def n_fallback(self) -> int:
        """Number of points computed by the scalar design."""
        return int(self.fallback.size)

    def columns(self) -> dict[str, np.ndarray]:
        """Flat columns for a table (names with units; complex poles split into re/im)."""
        return _columns({name: getattr(self, name) for name in self.__dataclass_fields__}, self.inputs)


def write_csv(result: SweepResult, path: str | os.PathLike) -> None:
    """Write :meth:`SweepResult.columns` as CSV, atomically, by the one CSV
    convention (:func:`rfob_cli.io.csvfiles.write_csv_atomic`), with 17
    significant digits: a design table reads back exactly (traces use 10).

    Examples
    --------
    >>> import os, tempfile
    >>> from rfob_cli import env_range, sweep, write_sweep_csv
    >>> path = os.path.join(tempfile.mkdtemp(), 'sweep.csv')
    >>> write_sweep_csv(sweep('stiff', env_range(1e3, 1e5, 3)), path)
    >>> open(path).readline().split(',')[:4]
    ['k_env_n_per_m', 'd_env_n_s_per_m', 'status', 'feasible']
    """
    from rfob_cli.io.csvfiles import ROUND_TRIP, write_csv_atomic

    write_csv_atomic(path, result.columns(), fmt=ROUND_TRIP)


# --------------------------------------------------------------------------
# vectorised helpers


def _round_down_3sf(x: np.ndarray) -> np.ndarray:
    """Vectorised :func:`rfob_cli.synthesis.rules._round_down_3sf` (same result)."""
    out = np.ones_like(x)
    small = x < 1.0
    xs = x[small]
    with np.errstate(divide="ignore", invalid="ignore"):
        e = np.floor(np.log10(xs)) - 2.0
        q = xs / np.power(10.0, e)
        m = np.floor(q)
        val = m / np.power(10.0, -e)  # exact m / exact 10^-e: correctly rounded m*10^e
        frac = q - m
    unsure = ~((m >= 100.0) & (m <= 999.0) & (frac > 1e-6) & (frac < 1.0 - 1e-6))
    if unsure.any():
        idx = np.flatnonzero(unsure)
        val[idx] = [dsg._round_down_3sf(float(v)) for v in xs[idx]]
    out[small] = val
    return out


def _rule_a_roots(xi: np.ndarray, eta: float, delta: np.ndarray):
    """Positive roots of (A3) in ``u = 1/k``: ``u^3 - a u + b``, ``a = 1 + 2 eta xi^2``, ``b = eta xi delta``.

    With ``b > 0`` the third root is negative, so only two matter.
    Returns ``(u (n, 2), near_double)``.
    """
    c1 = -(1.0 + 2.0 * eta * xi**2)
    c0 = eta * xi * delta
    disc = -4.0 * (c1 * c1 * c1) - 27.0 * (c0 * c0)  # (A1) with a3 = 1, a2 = 0
    u = np.full((xi.size, 2), np.nan)
    i3 = np.flatnonzero(disc >= 0.0)
    if i3.size:
        a, b = -c1[i3], c0[i3]
        mm = 2.0 * np.sqrt(a / 3.0)
        th = np.arccos(np.clip(-3.0 * b / (a * mm), -1.0, 1.0)) / 3.0
        u[i3, 0] = mm * np.cos(th)
        u[i3, 1] = mm * np.cos(th - 2.0 * np.pi / 3.0)
    u = newton_step(u, 0.0, c1[:, None], c0[:, None])
    near_double = (np.abs(disc) <= 1e-12 * (np.abs(4.0 * (c1 * c1 * c1)) + 27.0 * (c0 * c0))) | close_roots(u)
    return u, near_double


@dataclass
class _Env:
    """Per-point environment quantities of :class:`rfob_cli.synthesis.rules._SdEnv`."""

    mass: float
    gv: float
    d: np.ndarray
    k: np.ndarray

    def __post_init__(self):
        self.w0 = np.sqrt(self.k / self.mass)
        self.delta = self.d / np.sqrt(self.k * self.mass)
        self.d_over_m = self.d / self.mass
        self.theta = (self.gv / 2.0 + self.d_over_m) / self.w0
        self.xi_plus = (self.gv / 2.0 + self.d_over_m) / (2.0 * self.w0)

    def take(self, idx: np.ndarray) -> "_Env":
        return _Env(self.mass, self.gv, self.d[idx], self.k[idx])


def _pick(e: _Env, xi: np.ndarray, u: np.ndarray, eta: float | None):
    """Vectorised ``_pick_k``: returns ``(k, eta, ambiguous)``.

    ``u`` holds candidate roots ``1/k`` (NaN where none), shape ``(n, r)``;
    ``eta`` is fixed (Rule A) or None (from (36), Rule B).  ``ambiguous``
    flags rows where a root lies so close to an admissibility threshold
    that rounding may decide differently from the scalar design.
    """
    xi_c = xi[:, None]
    half = e.gv / 2.0
    upper = half + BOUND_RTOL * half
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(u > 0.0, 1.0 / u, np.nan)
        psi = (e.delta / (2.0 * xi))[:, None]
        psik = psi * k
        stable = ((k < 1.0) & (psik < 1.0)) | ((k > 1.0) & (psik > 1.0))
        if eta is None:
            eta_k = dsg.eta_of_k(k, xi_c, psi)
            mid = (2.0 + eta_k) * xi_c * k * e.w0[:, None]
        else:
            eta_k = None
            mid = ((2.0 + eta) * xi)[:, None] * k * e.w0[:, None]
        alpha_g = mid - e.d_over_m[:, None]
        ok = stable & (alpha_g > 0.0) & (alpha_g <= upper)
        if eta is None:
            ok &= (eta_k > 0.0) & np.isfinite(eta_k)
        scale = (e.d_over_m + half)[:, None]
        amb = (
            (np.abs(alpha_g - upper) <= 1e-11 * half)
            | (np.abs(alpha_g) <= 1e-11 * scale)
            | (np.abs(k - 1.0) <= 1e-11)
            | (np.abs(psik - 1.0) <= 1e-11)
        )
        if eta is None:
            # Rule B meets the bound with equality; a value this far from it
            # means eta of (36) is ill-conditioned (k near 1).
            dev = np.abs(alpha_g / half - 1.0)
            amb |= stable & (dev > 1e-10) & (dev < 1e-6)
    dist = np.where(ok, np.abs(k - 1.0), np.inf)
    best = np.argmin(dist, axis=1)[:, None]
    found = np.isfinite(np.take_along_axis(dist, best, axis=1)[:, 0])
    k_best = np.where(found, np.take_along_axis(k, best, axis=1)[:, 0], np.nan)
    if eta is None:
        eta_best = np.where(found, np.take_along_axis(eta_k, best, axis=1)[:, 0], np.nan)
    else:
        eta_best = np.where(found, eta, np.nan)
    return k_best, eta_best, amb.any(axis=1)


def _rule_a(e: _Env, xi: np.ndarray, eta: float):
    """Vectorised :func:`rfob_cli.synthesis.rules.rule_a_k`: ``(k, ambiguous)``."""
    u, near = _rule_a_roots(xi, eta, e.delta)
    k, _, amb = _pick(e, xi, u, eta)
    return k, amb | near


def _rule_b(e: _Env, xi: np.ndarray):
    """Vectorised :func:`rfob_cli.synthesis.rules.rule_b_k`: ``(k, eta, ambiguous)``."""
    c2 = -2.0 * xi * e.theta
    u, near = closed_form_roots(c2, -(1.0 - 4.0 * xi**2 - e.delta * e.theta), -2.0 * xi * e.delta)
    k, eta, amb = _pick(e, xi, u, None)
    return k, eta, amb | near


_GRID = dsg._XI_GRID
_H_MIN = float(_GRID[0]) ** 2


def _largest_xi_rule_a(e: _Env, eta: float):
    """Vectorised ``_largest_admissible_xi(ok_a(eta))`` (see module docstring).

    Returns ``(xi, none, unsure)``: ``xi`` (NaN where none or unsure),
    ``none`` where no admissible xi exists in the grid's range, ``unsure``
    where the scalar design must decide.
    """
    n = e.d.size
    delta = e.delta
    half = e.gv / 2.0
    w0 = e.w0
    zl = delta / (2.0 + eta)
    zc = (half + BOUND_RTOL * half + e.d_over_m) / ((2.0 + eta) * w0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        z_a = 1.0 / (eta * delta)  # h = 0
        z_b = 1.0 / math.sqrt(2.0 * eta)  # h = inf

        def h(z):
            return z * z * (1.0 - eta * delta * z) / (1.0 - 2.0 * eta * z * z)

        g = eta * delta * delta
        large = g > 2.0
        unsure = np.abs(g - 2.0) <= 1e-6
        # critical points (case L): z^3 - 3/(2 eta) z + 1/(eta^2 delta) = 0
        th = np.arccos(np.clip(-z_a / z_b, -1.0, 1.0)) / 3.0
        mcr = 2.0 * z_b
        z1 = mcr * np.cos(th - 2.0 * np.pi / 3.0)
        z2 = mcr * np.cos(th)

        # component 1: branch z < min(z_a, z_b), z in (zl, zc]
        top1 = np.minimum(zc, np.where(large, z_a, z_b))
        has1 = zl < top1
        # upper end value / lower end value in h-space
        h_zl = h(zl)
        h_top1 = np.where(top1 == zc, h(zc), np.where(large, 0.0, np.inf))
        # case S: increasing -> (h(zl), h(top1)]; case L: rise to z1 then fall
        z1_in = large & (z1 > zl) & (z1 < top1)
        hi1 = np.where(large, np.where(z1_in, h(z1), np.maximum(h_zl, h_top1)), h_top1)
        lo1 = np.where(large, np.minimum(h_zl, h_top1), h_zl)
        unsure |= large & has1 & ((np.abs(z1 - zl) <= 1e-7 * z1) | (np.abs(z1 - zc) <= 1e-7 * z1))

        # component 2: branch z > max(z_a, z_b), z in (.., zc]
        bot2 = np.maximum(zl, np.where(large, z_b, z_a))
        has2 = bot2 < zc
        h_bot2 = np.where(bot2 == zl, h_zl, np.where(large, np.inf, 0.0))
        h_zc = h(zc)
        z2_in = large & (z2 > bot2) & (z2 < zc)
        hi2 = np.where(large, np.maximum(h_bot2, h_zc), h_zc)
        lo2 = np.where(large, np.where(z2_in, h(z2), np.minimum(h_bot2, h_zc)), h_bot2)
        unsure |= large & has2 & ((np.abs(z2 - zc) <= 1e-7 * z2) | (np.abs(z2 - zl) <= 1e-7 * z2))
        unsure |= (np.abs(zc - z_a) <= 1e-9 * zc) | (np.abs(zc - z_b) <= 1e-9 * zc)
        unsure |= (np.abs(zl - z_a) <= 1e-9 * zl) | (np.abs(zl - z_b) <= 1e-9 * zl)

    lo1 = np.where(has1, lo1, np.nan)
    hi1 = np.where(has1, hi1, np.nan)
    lo2 = np.where(has2, lo2, np.nan)
    hi2 = np.where(has2, hi2, np.nan)
    # edge cases at xi = 1
    for lo, hi in ((lo1, hi1), (lo2, hi2)):
        unsure |= (np.abs(hi - 1.0) <= 1e-9) | (np.abs(lo - 1.0) <= 1e-9)
    one_in = ((lo1 < 1.0) & (hi1 > 1.0)) | ((lo2 < 1.0) & (hi2 > 1.0))
    # at xi = 1 and delta = 2 (psi = 1), k = 1 is a root of (A3) where (36) is 0/0: the limit is in
    # the set, the point is not (the scalar design decides)
    unsure |= one_in & (np.abs(delta - 2.0) <= 1e-9)
    # components below 1 (those above 1 have no grid point)
    below1 = has1 & (hi1 < 1.0)
    below2 = has2 & (hi2 < 1.0)
    # the top component, merging overlapping ones
    top_hi = np.where(below1 & below2, np.maximum(hi1, hi2), np.where(below1, hi1, np.where(below2, hi2, np.nan)))
    top_lo = np.where(below1 & below2, np.where(hi1 >= hi2, lo1, lo2), np.where(below1, lo1, lo2))
    other_hi = np.where(below1 & below2, np.where(hi1 >= hi2, hi2, hi1), np.nan)
    other_lo = np.where(below1 & below2, np.where(hi1 >= hi2, lo2, lo1), np.nan)
    overlap = other_hi >= top_lo
    top_lo = np.where(overlap, np.minimum(top_lo, other_lo), top_lo)
    unsure |= np.abs(other_hi - top_lo) <= 1e-9 * np.abs(top_lo)

    xi_e = np.sqrt(top_hi)
    xi_lo = np.sqrt(np.maximum(top_lo, 0.0))
    # grid point inside the top component
    gi = np.searchsorted(_GRID, xi_e, side="right") - 1
    gi_ok = gi >= 0
    g_pt = _GRID[np.clip(gi, 0, _GRID.size - 1)]
    has_grid = gi_ok & (g_pt > xi_lo * (1.0 + 1e-9)) & (g_pt < xi_e * (1.0 - 1e-9))
    with np.errstate(invalid="ignore"):
        none = ~one_in & (~(below1 | below2) | (np.nan_to_num(top_hi, nan=-1.0) < _H_MIN * (1.0 - 1e-9)))
    cand = ~one_in & ~none
    unsure |= cand & ~has_grid
    # rounding
    xi_r = np.full(n, np.nan)
    ci = np.flatnonzero(cand & has_grid & ~unsure)
    if ci.size:
        r = _round_down_3sf(xi_e[ci])
        close = (xi_e[ci] - r) <= 1e-9 * xi_e[ci]
        inside = r > xi_lo[ci] * (1.0 + 1e-9)
        bad = close | ~inside
        unsure[ci[bad]] = True
        xi_r[ci] = np.where(bad, np.nan, r)
    xi_r[one_in & ~unsure] = 1.0
    none = none & ~unsure
    xi_r[none | unsure] = np.nan
    return xi_r, none, unsure


# --------------------------------------------------------------------------
# the sweep


def _routh_cubic(a1, a2, a3):
    """Vectorised :func:`rfob_cli.loop.polynomials.routh_hurwitz` for ``s^3 + a1 s^2 + a2 s + a3``.

    Same first column (``1, a1, (a1 a2 - a3)/a1, a3``) and the same
    relative-1e-12 zero test, for finite coefficients.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        left = a1 * a2
        v2 = (left - a3) / a1
        thr2 = 1e-12 * (np.abs(left) + np.abs(a3)) / np.abs(a1)
        v3 = (v2 * a3) / v2
        thr3 = 1e-12 * np.abs(v2 * a3) / np.abs(v2)
        return (a1 > 0.0) & (v2 > thr2) & (v3 > thr3)


def _routh_quadratic(a1, a2):
    """As :func:`_routh_cubic` for ``s^2 + a1 s + a2``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        left = a1 * a2
        v = left / a1
        return (a1 > 0.0) & (v > 1e-12 * np.abs(left) / np.abs(a1))


def _pair(xi, wn):
    re = -xi * wn
    im = wn * np.sqrt(np.maximum(1.0 - xi * xi, 0.0))
    return re - 1j * im, re + 1j * im


def _three_poles(real: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``[real, lo, hi]`` sorted by real then imaginary part (``lo = conj(hi)``)."""
    re = lo.real
    first = real < re
    last = real > re
    out = np.empty((real.size, 3), complex)
    out[:, 0] = np.where(first, real, lo)
    out[:, 1] = np.where(first, lo, np.where(last, hi, real))
    out[:, 2] = np.where(last, real, hi)
    return out


def sweep(
    env: Env | str = TABLE_I.env,
    values=None,
    *,
    variable: str | None = None,
    mass: float = TABLE_I.mass_kg,
    thrust: float = TABLE_I.thrust_n_per_a,
    gv: float = TABLE_I.g_v_rad_s,
    d_env: float = TABLE_I.d_env_n_s_per_m,
    k_env: float = TABLE_I.k_env_n_per_m,
    alpha: float = TABLE_I.alpha,
    xi: float | None = None,
    eta: float | None = None,
    gamma: float | None = None,
    objective: str = "fast",
    min_damping: float | None = None,
    settling_time: float | None = None,
    bandwidth: float | None = None,
    velocity_filter: bool = False,
    progress: Callable[[int], None] | None = None,
    runner: Callable | None = None,
    span: int = SPAN,
) -> SweepResult:
    """The design of :func:`rfob_cli.synthesis.rules.design` at each environment.

    Parameters
    ----------
    env : Env or str
        Environment model.
    values : array_like, optional
        Values of the swept variable (each finite and > 0); default
        ``env_range()`` (100 points, 10..1e6).
    variable : {"k_env", "d_env"}, optional
        The swept input; default ``k_env``, ``d_env`` for the damping
        environment.  The other keeps its fixed value.
    mass, thrust, gv, d_env, k_env, alpha, xi, eta, gamma
        As :func:`rfob_cli.synthesis.rules.make_inputs` (fixed over the sweep).
    objective, min_damping, settling_time, bandwidth
        How the free parameters are chosen (:mod:`rfob_cli.synthesis.objective`;
        default ``fast``); ``paper`` gives the paper's rules, vectorised.
    velocity_filter : bool
        Also compute the full-loop poles with ``g_v`` (one 6x6 eigenproblem
        per point: slow for large sweeps).
    progress : callable, optional
        Called with the number of points just designed, after each chunk
        (for a progress bar).
    runner : callable, optional
        ``runner(fn, context, spans)`` yields ``fn(context, *span)`` for each
        span, in any order (e.g. :func:`rfob_cli.simulation.distributed.runner`): the
        point-wise stages (the paper's rules, the poles with ``g_v``) run
        span by span through it; default: in this process.  With an
        objective the anchors' continuation runs here whatever the runner.
        The result does not depend on it.
    span : int, optional
        Points per span (a multiple of the 8192-point cache chunk).

    Returns
    -------
    SweepResult

    Raises
    ------
    ParameterError
        Invalid fixed input, variable or values.  A given ``xi``/``eta``/
        ``gamma`` that is inadmissible at some environment is reported per
        point (status 3), not raised.

    Examples
    --------
    >>> from rfob_cli import env_range, sweep
    >>> r = sweep('damping', env_range(0.5, 50.0, 3, parameter='d_env'), objective='paper')
    >>> [round(float(a), 6) for a in r.alpha_g]
    [500.0, 500.0, 500.0]
    >>> r.feasible.tolist()
    [True, True, True]
    """
    env, variable, v = _swept(env, values, variable)
    within_memory("values", "points of a sweep", v.size, _bytes_per_point(objective, velocity_filter))
    s = _setup(env, variable, v, velocity_filter, span, dict(
        mass=mass, thrust=thrust, gv=gv, d_env=d_env, k_env=k_env, alpha=alpha, xi=xi, eta=eta, gamma=gamma,
        objective=objective, min_damping=min_damping, settling_time=settling_time, bandwidth=bandwidth))
    n = v.size
    jumps, parts = _parts(s, progress, runner, window=None)
    cols: dict = {}
    fallbacks = []
    for lo, part in parts:  # in any order (a runner's)
        fallbacks.append(part.pop("fallback"))
        m = part["status"].size
        for name, a in part.items():
            if name not in cols:
                cols[name] = np.empty((n,) + a.shape[1:], a.dtype)
            cols[name][lo:lo + m] = a
    fb = np.sort(np.concatenate(fallbacks)).astype(np.int64)
    return SweepResult(env=env, variable=variable, inputs=s.base, fallback=fb, jumps=jumps, **cols)


def _swept(env, values, variable) -> tuple[Env, str, np.ndarray]:
    """The environment, the swept variable and its values, validated."""
    try:
        env = Env(env)
    except ValueError:
        allowed = ", ".join(e.value for e in Env)
        raise ParameterError("env", f"must be one of {allowed}, got {env!r}") from None
    if variable is None:
        variable = "d_env" if env is Env.DAMPING else "k_env"
    if variable not in SWEEP_VARIABLES:
        raise ParameterError("variable", f"must be one of {', '.join(SWEEP_VARIABLES)}, got {variable!r}")
    if variable == "d_env" and env is Env.STIFF:
        raise ParameterError("variable", "the stiff environment has no d_env to sweep; use k_env")
    if variable == "k_env" and env is Env.DAMPING:
        raise ParameterError("variable", "the damping environment has no k_env to sweep; use d_env")
    if values is None:
        values = env_range(parameter=variable)
    return env, variable, check_values(variable, values, max_size=MAX_SWEEP_POINTS)


def _bytes_per_point(objective, velocity_filter: bool) -> int:
    return (BYTES_PER_POINT_PAPER if objective == "paper" else BYTES_PER_POINT) + \
        (BYTES_PER_POINT_VF if velocity_filter else 0)


def sweep_fits(points: int, *, objective: str | None = "fast", velocity_filter: bool = False) -> bool:
    """Whether :func:`sweep` of ``points`` environments fits the memory budget
    (:data:`rfob_cli.loop.validation.MEMORY_BUDGET_BYTES`); a larger one can be
    streamed (:func:`stream_sweep`).

    Examples
    --------
    >>> from rfob_cli import sweep_fits
    >>> sweep_fits(10**6), sweep_fits(10**7), sweep_fits(2 * 10**6, objective="paper")
    (True, False, True)
    """
    return points * _bytes_per_point(objective, velocity_filter) <= MEMORY_BUDGET_BYTES


@dataclass
class _Setup:
    env: Env
    variable: str
    v: np.ndarray
    base: dsg.DesignInputs
    fixed: dict
    velocity_filter: bool
    span: int

    def env_at(self, lo: int, m: int) -> tuple[np.ndarray, np.ndarray]:
        """``K_env`` and ``D_env`` of the points ``lo .. lo + m`` (NaN where fixed and not given)."""
        b = self.base
        kk = self.v[lo:lo + m] if self.variable == "k_env" else \
            np.full(m, b.k_env if b.k_env is not None else np.nan)
        dd = self.v[lo:lo + m] if self.variable == "d_env" else \
            np.full(m, b.d_env if b.d_env is not None else np.nan)
        return kk, dd


def _setup(env: Env, variable: str, v: np.ndarray, velocity_filter: bool, span, fixed: dict) -> _Setup:
    fixed[variable] = float(v[0])
    base = make_inputs(env, **fixed)  # validates every fixed input
    if isinstance(span, bool) or not isinstance(span, int) or span < _CHUNK or span % _CHUNK:
        raise ParameterError("span", f"must be a positive multiple of {_CHUNK}, got {span!r}")
    return _Setup(env, variable, v, base, fixed, bool(velocity_filter), span)


def _parts(s: _Setup, progress, runner, window: int | None):
    """``(jumps, parts)``: the sweep's global stage done (the anchors of an objective), and an
    iterator of ``(lo, columns)`` for the points from ``lo``, every point once: in any order
    (``window`` None), or in order, ``window`` spans of a runner in flight."""
    run = runner if runner is not None else _local
    n, v = s.v.size, s.v
    if s.base.objective.name == "paper":
        # spans of whole cache-sized chunks: the same arithmetic however the spans are run
        spans = ((lo, v[lo:lo + s.span]) for lo in range(0, n, s.span))
        return (), _finished(s, _in_order(run, _paper_span, (s.env, s.base, s.fixed, s.variable), spans, window),
                             progress, run)
    plan = _objective_plan(s.env, s.base, s.variable, v, _Ranks(v))
    step = min(s.span, 8 * _CHUNK)  # a point's design depends on the plan only: any grouping gives the same
    return plan.jumps, _finished(s, ((lo, plan.points(np.arange(lo, min(n, lo + step))))
                                     for lo in range(0, n, step)), progress, run)


def _in_order(run, fn, context, spans, window: int | None):
    """``run(fn, context, spans)``; with a ``window``, that many spans at a time, yielded in order."""
    if window is None:
        yield from run(fn, context, spans)
        return
    spans = iter(spans)
    while batch := list(itertools.islice(spans, window)):
        done = dict(run(fn, context, batch))
        for sp in batch:
            yield sp[0], done.pop(sp[0])


def _finished(s: _Setup, designs, progress, run):
    """The designs' columns completed: no parameter where no design, ``g``, the environment, the
    poles with ``g_v``."""
    for lo, part in designs:
        m = part["status"].size
        for name in _FIELDS:
            part[name][part["status"] >= NO_DESIGN] = np.nan
        part["g_dob"] = part["alpha_g"] / s.base.alpha
        kk, dd = s.env_at(lo, m)
        part["k_env"] = kk if s.env is not Env.DAMPING else np.full(m, np.nan)
        part["d_env"] = dd if s.env is not Env.STIFF else np.full(m, np.nan)
        if s.velocity_filter:
            pv_gv = np.full((m, 6), np.nan + 0j)
            st_gv = np.zeros(m, bool)
            # one eigenproblem a point (~4000 points/s): spans of one chunk
            c = _CHUNK
            spans = ((lo + a, kk[a:a + c], dd[a:a + c], part["alpha_g"][a:a + c], part["c_f"][a:a + c],
                      part["status"][a:a + c]) for a in range(0, m, c))
            for at, pl, st in run(_velocity_filter_span, s.base, spans):
                pv_gv[at - lo:at - lo + pl.shape[0]], st_gv[at - lo:at - lo + pl.shape[0]] = pl, st
            part["poles_with_velocity_filter"], part["stable_with_velocity_filter"] = pv_gv, st_gv
        if progress is not None:
            progress(m)
        yield lo, part
        del part, kk, dd  # not held while the next span is designed


_FIXED_INPUTS = ("mass", "thrust", "gv", "d_env", "k_env", "alpha", "xi", "eta", "gamma", "objective", "min_damping",
                 "settling_time", "bandwidth")
STREAM_SPAN = 8 * _CHUNK
"""Points of one span of :func:`stream_sweep` (its memory: a few hundred bytes a point of a span)."""
STREAM_WINDOW = 4
"""Spans of :func:`stream_sweep` a runner has in flight."""


def stream_sweep(env: Env | str = TABLE_I.env, values=None, *, csv: str | os.PathLike | None = None,
                 span: int = STREAM_SPAN, **options) -> "SweepSummary":
    """:func:`sweep` computed span by span, its rows written to ``csv`` as they are designed.

    Memory does not grow with the number of points but for the values
    themselves (8 bytes a point): what the global stage of an objective
    decides (anchors, verified samples) is planned first over the whole
    range, then the points are designed ``span`` at a time, written, and
    dropped, keeping only :class:`SweepSummary`.  The numbers are those of
    :func:`sweep` on the same values: the CSV is the one
    :func:`write_csv` writes of its result, byte for byte, and the summary
    the one :func:`sweep_summary` makes of it.

    Parameters
    ----------
    env, values
        As :func:`sweep`.
    csv : str or path-like, optional
        Where the rows go (:func:`rfob_cli.io.files.atomic_write`: a temporary
        file beside the target until the last row, a FIFO or device streamed
        to); None: the summary only.
    span : int, optional
        Points designed together (a multiple of the 8192-point cache chunk).
    **options
        The keyword arguments of :func:`sweep` (``variable``, the fixed
        inputs, ``objective`` ..., ``velocity_filter``, ``progress``,
        ``runner``), with its defaults.

    Returns
    -------
    SweepSummary

    Raises
    ------
    ParameterError
        As :func:`sweep` (but for the memory budget, which does not apply).
    OutputError
        ``csv`` cannot be written (no file is left).

    Examples
    --------
    >>> from rfob_cli import env_range, stream_sweep, sweep, sweep_summary
    >>> v = env_range(1e3, 1e5, 3)
    >>> s = stream_sweep('stiff', v, objective='paper')
    >>> s.n_feasible, s == sweep_summary(sweep('stiff', v, objective='paper'))
    (3, True)
    """
    bound = inspect.signature(sweep).bind(env, values, span=span, **options)  # a TypeError as sweep's
    bound.apply_defaults()
    a = bound.arguments
    env, variable, v = _swept(env, values, a["variable"])
    s = _setup(env, variable, v, a["velocity_filter"], span, {k: a[k] for k in _FIXED_INPUTS})
    # a runner's spans in flight, in order; this process's one at a time
    runner = a["runner"]
    jumps, parts = _parts(s, a["progress"], runner, window=STREAM_WINDOW if runner is not None else 1)
    totals = _Totals(v.size, s.variable)

    def tables():
        for lo, part in parts:
            totals.add(lo, part)
            yield _columns(part, s.base)
            del part

    rows = tables()
    if csv is None:
        collections.deque(rows, maxlen=0)
    else:
        from rfob_cli.io.csvfiles import ROUND_TRIP, write_csv_blocks

        first = next(rows)  # the names are those of the first span's columns
        write_csv_blocks(csv, list(first), (list(t.values()) for t in itertools.chain([first], rows)),
                         fmt=ROUND_TRIP)
    return totals.summary(env, variable, s.base, jumps)


_SHOWN = ("feasible", "alpha_g", "c_f", "xi", "wn", "p", "eta")
_JUDGED = ("k_env", "d_env", "g_dob", "c_f")
JUDGED_POINTS = 200
"""Points of a sweep its summary keeps for the drive's sampled loop to judge (evenly spaced in index;
:func:`rfob_cli.analysis.drive.sweep_on_drive`, about 1.3 ms a point)."""


@frozen(eq=False)
class SweepSummary:
    """What the terminal summary of a sweep shows (:func:`sweep_summary` of a
    :class:`SweepResult`, or :func:`stream_sweep`), without the arrays.

    Attributes
    ----------
    env, variable, inputs
        As :class:`SweepResult`.
    points : int
        Number of environments.
    rows : numpy.ndarray of int
        The points shown: up to 11 evenly spaced in index.
    shown : dict of str to numpy.ndarray
        At ``rows``: ``values`` (the swept variable) and the
        :class:`SweepResult` columns ``feasible``, ``alpha_g``, ``c_f``,
        ``xi``, ``wn``, ``p``, ``eta``.
    n_feasible, n_fallback : int
        Points feasible, points computed by the scalar design.
    n_anchors : int or None
        With an objective: the points where it was solved (None: ``paper``).
    figure_range : tuple of float or None
        With an objective: the least and largest of its figure at those
        points (NaN ignored; NaN if every one is).
    jumps : tuple of dict
        As :class:`SweepResult`.
    judged : dict of str to numpy.ndarray
        The points a drive's sampled loop judges (:func:`rfob_cli.analysis.drive.sweep_on_drive`):
        ``rows`` (up to :data:`JUDGED_POINTS` evenly spaced in index) and there the
        :class:`SweepResult` columns ``feasible``, ``k_env``, ``d_env``, ``g_dob``, ``c_f``.
    """

    env: Env
    variable: str
    inputs: dsg.DesignInputs
    points: int
    rows: np.ndarray
    shown: dict
    n_feasible: int
    n_fallback: int
    n_anchors: int | None
    figure_range: tuple | None
    jumps: tuple = ()
    judged: dict = field(default_factory=dict)

    @property
    def all_feasible(self) -> bool:
        """Every point feasible."""
        return self.n_feasible == self.points

    def __eq__(self, other) -> bool:
        if not isinstance(other, SweepSummary):
            return NotImplemented
        same = lambda a, b: np.array_equal(a, b, equal_nan=True)  # noqa: E731
        return (self.env is other.env and self.variable == other.variable and self.inputs == other.inputs
                and self.points == other.points and same(self.rows, other.rows)
                and self.shown.keys() == other.shown.keys()
                and all(same(self.shown[k], other.shown[k]) for k in self.shown)
                and (self.n_feasible, self.n_fallback, self.n_anchors) ==
                (other.n_feasible, other.n_fallback, other.n_anchors)
                and same(np.array(self.figure_range, float), np.array(other.figure_range, float))
                and self.jumps == other.jumps
                and self.judged.keys() == other.judged.keys()
                and all(same(self.judged[k], other.judged[k]) for k in self.judged))

    __hash__ = None


class _Totals:
    """The aggregates of :class:`SweepSummary`, added span by span (in any order)."""

    def __init__(self, n: int, variable: str):
        self.n, self.variable = n, variable
        self.rows = np.array(sorted(set(np.linspace(0, n - 1, min(n, 11)).astype(int).tolist())), np.int64)
        self.shown = {"values": np.full(self.rows.size, np.nan)}
        self.shown.update({name: np.full(self.rows.size, np.nan) for name in _SHOWN})
        self.shown["feasible"] = np.zeros(self.rows.size, bool)
        rows = np.unique(np.round(np.linspace(0.0, n - 1.0, min(n, JUDGED_POINTS))).astype(np.int64))
        self.judged = {"rows": rows, **{name: np.full(rows.size, np.nan) for name in _JUDGED}}
        self.judged["feasible"] = np.zeros(rows.size, bool)
        self.n_feasible = self.n_fallback = 0
        self.n_anchors: int | None = None
        self.lo_fig = self.hi_fig = np.nan

    def add(self, lo: int, part: dict) -> None:
        m = part["status"].size
        at = np.flatnonzero((self.rows >= lo) & (self.rows < lo + m))
        for name, column in self.shown.items():
            column[at] = part[self.variable if name == "values" else name][self.rows[at] - lo]
        rows = self.judged["rows"]
        at = np.flatnonzero((rows >= lo) & (rows < lo + m))
        for name in ("feasible", *_JUDGED):
            self.judged[name][at] = part[name][rows[at] - lo]
        self.n_feasible += int(np.count_nonzero(part["feasible"]))
        self.n_fallback += int(part["fallback"].size) if "fallback" in part else 0
        if part.get("anchor") is not None:
            st = part["settling_time_s"][part["anchor"]]
            self.n_anchors = (self.n_anchors or 0) + st.size
            if st.size:  # fmin/fmax ignore NaN, as nanmin/nanmax
                self.lo_fig = float(np.fmin(self.lo_fig, np.fmin.reduce(st)))
                self.hi_fig = float(np.fmax(self.hi_fig, np.fmax.reduce(st)))

    def summary(self, env, variable, inputs, jumps) -> SweepSummary:
        return SweepSummary(env=env, variable=variable, inputs=inputs, points=self.n, rows=self.rows,
                            shown=self.shown, n_feasible=self.n_feasible, n_fallback=self.n_fallback,
                            n_anchors=self.n_anchors,
                            figure_range=None if self.n_anchors is None else (self.lo_fig, self.hi_fig),
                            jumps=jumps, judged=self.judged)


def sweep_summary(result: SweepResult) -> SweepSummary:
    """The :class:`SweepSummary` of a sweep held in memory (what ``rfob sweep`` prints).

    Examples
    --------
    >>> from rfob_cli import env_range, sweep, sweep_summary
    >>> s = sweep_summary(sweep('stiff', env_range(1e3, 1e5, 3), objective='paper'))
    >>> s.points, s.n_feasible, s.rows.tolist()
    (3, 3, [0, 1, 2])
    """
    totals = _Totals(result.values.size, result.variable)
    part = {name: getattr(result, name) for name in {result.variable, "status", "anchor", "settling_time_s",
                                                        *_SHOWN, *_JUDGED}}
    totals.add(0, dict(part, fallback=result.fallback))
    return totals.summary(result.env, result.variable, result.inputs, result.jumps)


def _columns(c, inputs) -> dict:
    """The flat columns of a table of sweep columns ``c`` (:meth:`SweepResult.columns`)."""
    cols = {
        "k_env_n_per_m": c["k_env"], "d_env_n_s_per_m": c["d_env"], "status": c["status"],
        "feasible": c["feasible"], "rule": c["rule"], "alpha_g_rad_s": c["alpha_g"],
        "g_dob_rad_s": c["g_dob"], "c_f_per_kg": c["c_f"], "xi": c["xi"], "wn_rad_s": c["wn"],
        "k": c["k"], "p_rad_s": c["p"], "eta": c["eta"], "gamma": c["gamma"], "stable": c["stable"],
    }
    poles = c["poles"]
    for j in range(poles.shape[1]):
        cols[f"pole{j + 1}_re_rad_s"] = poles[:, j].real
        cols[f"pole{j + 1}_im_rad_s"] = poles[:, j].imag
    if c.get("stable_with_velocity_filter") is not None:
        cols["stable_with_velocity_filter"] = c["stable_with_velocity_filter"]
    if c.get("anchor") is not None:
        cols["anchor"] = c["anchor"]
        cols["settling_time_s" if inputs.objective.name != "bandwidth" else "bandwidth_rad_s"] = \
            c["settling_time_s"]
        cols["least_damping_with_velocity_filter"] = c["least_damping_with_velocity_filter"]
    return cols


def _local(fn, context, spans):
    """The default runner: every span in this process, in order."""
    for sp in spans:
        yield fn(context, *sp)


def _paper_span(context, lo: int, v: np.ndarray) -> tuple:
    """The paper's rules at the points ``v`` (global indices from ``lo``): fast path and fallback.

    A module-level function of picklable arguments (a distributed task); the
    result of a point depends only on its value.
    """
    env, base, fixed, variable = context
    n = v.size
    kk = v if variable == "k_env" else np.full(n, base.k_env if base.k_env is not None else np.nan)
    dd = v if variable == "d_env" else np.full(n, base.d_env if base.d_env is not None else np.nan)
    out = {name: np.full(n, np.nan) for name in _FIELDS}
    status = np.full(n, FEASIBLE, dtype=np.int8)
    rule = np.full(n, RULE_NONE, dtype=np.int8)
    unsure = np.zeros(n, bool)
    poles = np.full((n, 3), np.nan + 0j)
    stable = np.zeros(n, bool)
    feas = np.zeros(n, bool)
    # Chunks small enough for the arrays to stay in cache (about 2x faster
    # than whole-array operations at n = 1e6).
    for c0 in range(0, n, _CHUNK):
        sl = slice(c0, min(n, c0 + _CHUNK))
        _compute(env, base, kk[sl], dd[sl], {name: out[name][sl] for name in _FIELDS},
                 status[sl], rule[sl], unsure[sl], poles[sl], stable[sl], feas[sl])

    # --- fallback: the scalar design
    fb = np.flatnonzero(unsure)
    for i in fb:
        kw = dict(fixed)
        kw[variable] = float(v[i])
        try:
            d = dsg.design(make_inputs(env, **kw))
        except ParameterError:
            status[i] = INADMISSIBLE_PARAMETER
            rule[i] = RULE_NONE
            continue
        if d.loop is None:
            status[i] = NO_DESIGN
            rule[i] = RULE_NONE
            continue
        for name in out:
            val = getattr(d.loop, _LOOP_FIELD[name]) if name in _LOOP_FIELD else getattr(d, name)
            out[name][i] = np.nan if val is None else val
        rule[i] = _rule_of(d)
        pl = np.full(3, np.nan + 0j)
        pl[: len(d.poles)] = d.poles
        poles[i] = pl
        stable[i] = d.stable
        feas[i] = d.feasible
        status[i] = FEASIBLE if d.feasible else CONSTRAINT_FAILED
    return lo, dict(out, status=status, rule=rule, poles=poles, stable=stable, feasible=feas, fallback=lo + fb)


def _velocity_filter_span(base, lo, kk, dd, alpha_g, c_f, status) -> tuple:
    """:func:`_velocity_filter_poles` on one span (a distributed task): ``(lo, poles, stable)``."""
    poles, stable = _velocity_filter_poles(base, kk, dd, {"alpha_g": alpha_g, "c_f": c_f}, status)
    return lo, poles, stable


def _compute(env: Env, base, kk: np.ndarray, dd: np.ndarray, out: dict, status, rule, unsure, poles, stable, feas) -> None:
    """The fast path on one chunk: design, poles, stability, constraints.

    Writes into the given views (pre-filled with NaN / 0 / False).
    """
    n = kk.size
    m, g = base.mass, base.gv
    half = g / 2.0

    if env is Env.DAMPING:
        xi_v = base.xi if base.xi is not None else DEFAULT_XI_DAMPING
        gam = base.gamma if base.gamma is not None else DEFAULT_GAMMA
        okp = np.ones(n, bool)
        if base.gamma is not None:
            g_low = 2.0 * dd / (m * g + 2.0 * dd)
            okp = (g_low < gam) & (gam <= 1.0)
            status[~okp] = INADMISSIBLE_PARAMETER
        wn, ag, cf = dsg.damping_design(m, g, dd, xi_v, gam)  # array-safe
        sel = okp
        out["wn"][sel], out["alpha_g"][sel], out["c_f"][sel] = wn[sel], ag[sel], cf[sel]
        out["xi"][sel], out["gamma"][sel] = xi_v, gam
        rule[sel] = RULE_DAMPING
    elif env is Env.STIFF:
        _stiff_vec(base, kk, out, status, rule)
    else:
        unsure[:] = _stiff_damping_vec(base, kk, dd, out, status, rule)

    # --- poles, stability, constraints (fast-path points)
    _verdicts(env, base, kk, dd, out, status, poles, stable, feas, np.flatnonzero((status == FEASIBLE) & ~unsure))


def _verdicts(env: Env, base, kk, dd, out, status, poles, stable, feas, idx) -> None:
    """Poles of eq. (28), Routh-Hurwitz and the constraints at the points ``idx`` (design fields filled)."""
    m, g = base.mass, base.gv
    half = g / 2.0
    if idx.size:
        ag, cf, xv, wn = out["alpha_g"][idx], out["c_f"][idx], out["xi"][idx], out["wn"][idx]
        d_i = np.nan_to_num(dd[idx], nan=0.0) if env is not Env.STIFF else np.zeros(idx.size)
        k_i = kk[idx] if env is not Env.DAMPING else np.zeros(idx.size)
        a1, a2, a3 = eq28_coefficients(m, ag, cf, d_i, k_i)  # k_i = 0: eq. (12) is s^2 + a1 s + a2
        lo_p, hi_p = _pair(xv, wn)
        if env is Env.DAMPING:
            st = _routh_quadratic(a1, a2)
            pl = np.stack([lo_p, hi_p, np.full(idx.size, np.nan + 0j)], axis=1)
            band_val = 2.0 * xv * wn
            band_ok = within(band_val, d_i / m, g / 2.0 + d_i / m)  # (16)
        else:
            st = _routh_cubic(a1, a2, a3)
            pv = out["p"][idx]
            pl = _three_poles(-pv, lo_p, hi_p)
            if env is Env.STIFF:
                band_val = 2.0 * xv * wn + pv
                band_ok = within(band_val, 0.0, g / 2.0)  # (23)
            else:
                w0 = np.sqrt(k_i / m)
                band_val = (2.0 + out["eta"][idx]) * xv * out["k"][idx] * w0
                band_ok = within(band_val, d_i / m, g / 2.0 + d_i / m)  # (35)
        f5 = within(ag, upper=half)  # (5)
        fe = f5 & band_ok & st  # alpha <= beta holds: beta = alpha
        poles[idx] = pl
        stable[idx] = st
        feas[idx] = fe
        status[idx] = np.where(fe, FEASIBLE, CONSTRAINT_FAILED)



class _Ranks:
    """Each point's rank among the distinct values of the sweep (``np.unique``), and back.

    For sorted values (every :func:`env_range`) nothing of the size of the
    sweep is stored (distinct values: nothing at all; repeated values: the
    first index of each distinct one); other values keep the arrays of
    :func:`numpy.unique` (8 bytes a point each).
    """

    def __init__(self, v: np.ndarray):
        self.v = v
        n, c = v.size, 8 * _CHUNK
        pieces = [v[lo:lo + c + 1] for lo in range(0, n, c)]  # overlapping by one point
        self.sorted = all(bool(np.all(w[1:] >= w[:-1])) for w in pieces)
        self._starts = self._first = self._pos = None
        if self.sorted:
            repeated = sum(int(np.count_nonzero(w[1:] == w[:-1])) for w in pieces)
            if repeated:
                change = np.ones(n, bool)
                np.not_equal(v[1:], v[:-1], out=change[1:])
                self._starts = np.flatnonzero(change)
            self.nu = n - repeated
        else:
            uniq, self._first = np.unique(v, return_index=True)
            self._pos = np.searchsorted(uniq, v)
            self.nu = uniq.size

    def first(self, r):
        """The index of the first point of rank(s) ``r``."""
        if self._first is not None:
            return self._first[r]
        return r if self._starts is None else self._starts[r]

    def pos(self, idx):
        """The ranks of the points ``idx``."""
        if self._pos is not None:
            return self._pos[idx]
        return idx if self._starts is None else np.searchsorted(self._starts, idx, side="right") - 1

    def uniq(self, r):
        """The distinct value(s) of rank(s) ``r``."""
        return self.v[self.first(r)]

    def between(self, pairs, size: int):
        """The points whose rank lies strictly between ``a`` and ``b`` of one of the disjoint ``pairs``
        (ranks), as index arrays of ``size`` points (the last one shorter), in order."""
        buf, m = [], 0
        for piece in self._pieces(pairs, size):
            while piece.size:
                buf.append(piece[:size - m])
                m += buf[-1].size
                piece = piece[buf[-1].size:]
                if m == size:
                    yield np.concatenate(buf)
                    buf, m = [], 0
        if m:
            yield np.concatenate(buf)

    def _pieces(self, pairs, size):
        if self._pos is None:  # sorted: the points of a pair are a run of indices
            for a, b in pairs:
                lo, hi = (int(self.first(a + 1)), int(self.first(b))) if b > a + 1 else (0, 0)
                for s in range(lo, hi, size):
                    yield np.arange(s, min(hi, s + size))
            return
        pairs = sorted(pairs)
        lo_r, hi_r = np.array([a for a, _ in pairs], np.int64), np.array([b for _, b in pairs], np.int64)
        for lo in range(0, self.v.size if pairs else 0, size):
            r = self._pos[lo:lo + size]
            j = np.maximum(np.searchsorted(lo_r, r, side="right") - 1, 0)
            yield lo + np.flatnonzero((r > lo_r[j]) & (r < hi_r[j]))


@dataclass
class _Plan:
    """What a sweep with an objective decides over the whole range (:func:`_objective_plan`):
    ``points(idx)`` gives the design at any points, the same whichever points are asked together."""

    points: Callable[[np.ndarray], dict]
    jumps: tuple


def _within_replacement_budget(n_points: int, n_replaced: int) -> None:
    """Refuse a sweep whose replaced points (designs not admissible when interpolated, kept one by
    one) would take more than :data:`REPLACED_BUDGET_BYTES`: found while the sweep is planned, before
    anything is written, where an n-point budget cannot see it (with ``--eta`` fixed nearly half the
    points are replaced; a streamed 1e7-point sweep would have needed about 3.4 GB)."""
    need = n_replaced * BYTES_PER_REPLACED
    if need > REPLACED_BUDGET_BYTES:
        share = n_replaced / max(n_points, 1)
        most = REPLACED_BUDGET_BYTES / BYTES_PER_REPLACED / share
        raise ParameterError("values", f"{n_points:.3g} points of a sweep: the interpolated designs of "
                             f"{100 * share:.0f} % of them are not admissible at these inputs and are kept one "
                             f"by one, about {memory_text(need)} in memory, over the budget of "
                             f"{memory_text(REPLACED_BUDGET_BYTES)} (at most about {most:.3g} points here)")


def _objective_plan(env: Env, base, variable: str, v: np.ndarray, ranks: _Ranks) -> _Plan:
    """The sweep with an objective (``base.objective``, not ``paper``): its global stage.

    The objective is solved at up to :data:`MAX_ANCHORS` anchors, points of
    the sweep evenly spaced in rank (log-spaced for :func:`env_range`; every
    point when there are fewer): a continuation, each anchor's search
    started from its neighbour's solution (forward, then backward), and the
    global search of :func:`rfob_cli.synthesis.rules.design` at every anchor,
    the best kept, so that no anchor is worse than
    :func:`~rfob_cli.synthesis.rules.design` there (but for the margins).
    The fast objective is solved against a 2 % band narrowed by
    :data:`SWEEP_BAND_MARGIN`: its optimum sits where a peak of the
    response's tail touches the band, and with the margin the designs
    interpolated between anchors stay inside the true band (it costs little
    where the optimum moves smoothly; near a jump of the figure, where design()'s optimum keeps a
    peak of the tail inside the band by less than the margin, the margined figure jumps earlier: Table
    I, K = 19.876-19.936 N/m, 1.93 x design(); the strips, below); for the same reason the damping
    floor is raised by :data:`SWEEP_FLOOR_MARGIN` (the user's floor where the
    raised one cannot be met).  A sweep of at most :data:`MAX_ANCHORS` distinct
    values is all anchors, solved without the margins (as design() solves).

    Between anchors ``log xi`` and ``log k`` (``log gamma`` for damping) are
    interpolated linearly in the log of the swept variable, and the design
    there is computed exactly from them (closed forms of Sec. IV) and checked
    against every constraint.  Where that design is not admissible (the set
    is a sliver in ``k`` when ``D/M >> g_v``), ``log alpha g`` is interpolated
    instead and ``k`` solved from it (:func:`_alpha_g_root_nearest`).  The
    interpolated designs are then verified at every point (at
    :data:`VERIFY_POINTS` points evenly spaced in rank for a larger sweep,
    and, once those pass, at every point for admissibility): each must
    be admissible, meet the damping floor with ``g_v`` where an anchor of its
    interval does, and settle within :data:`CHECK_TOL` of its anchors' settling
    times (interpolated in log).  Those figures cannot show an optimum that
    moves inside the interval (the set with the floor grows between two
    anchors, and design() there finds designs neither anchor's neighbourhood
    holds): with the fast objective, in an interval whose anchors' figures
    differ by more than :data:`SEGMENT_TOL`, at up to :data:`SEGMENT_SAMPLES`
    of its samples the interpolated design must also settle within
    :data:`SEGMENT_TOL` of the best of :data:`SEGMENT_STEPS` designs of the
    segment between the two anchors' designs (in log ``xi``, ``k``, at that
    environment, judged with the anchors' margins).  An interval with a design
    at one anchor and none at the other fails too (the set becomes empty between
    them: found to neighbouring points), and so does, once, an interval between two of
    the first anchors that differ in whether they meet the floor (in between, design()'s
    optimum can hold the floor where neither anchor's neighbourhood reaches).  An interval that fails
    gets an anchor in its middle (continued from both ends, and the global
    search while the interval is wider than :data:`GLOBAL_MIN_SPAN` of the first spacing or the
    continuations miss the floor; the best kept; where only the segment's designs failed it, one
    search from the best of them at the middle, unless it misses the floor),
    the worst intervals first, down to narrow intervals or :data:`MAX_SOLVES`
    solutions.  An interval of at most
    :data:`DENSE_SPACINGS` sample spacings (narrow: only the refinement makes
    them, where the optimum changes) has every point verified, the segment
    tried at each; a point there that fails takes the best of its interpolated
    design and the segment's designs (the anchors' at its ends), and only
    where that fails too is the interval split further (down to neighbouring
    points).  Where the budget leaves a point failing, it takes that
    replacement too.  Between the verified points of a wide interval of a
    sweep larger than :data:`VERIFY_POINTS` the design is interpolated, not
    verified.

    The strips (with the fast objective, no ``eta`` given): beyond the fast side of each jump of the
    figure by :data:`JUMP_RATIO` to :data:`STRIP_MAX_RATIO` between two smooth branches (the
    :data:`STRIP_CALM` steps between evaluated points on each side within :data:`STRIP_SMOOTH`),
    design()'s own objective (the user's floor, its band, its finer check) is solved point by point
    (:func:`strip`, up to :data:`MAX_STRIP_POINTS`), and where it settles more than
    :data:`JUMP_RATIO` times faster than the sweep's design its design replaces it: the jump reported
    is then design()'s (or later, where the continued branch outlasts what design()'s global search
    finds).  A jump whose strip the budget stopped or left unsolved says so
    (:data:`STRIP_CUT_CAUSE`).  At those points ``settling_time_s`` is the larger of the search's scan
    and the finer one (design()'s figure); elsewhere the scan's, or the finer one's where the scan
    against a band 0.1 % narrower settles more than :data:`CHECK_TOL` later (:func:`_figures`).

    Global (over the whole range, whatever the spans): the anchors and their
    refinement, the verified samples, the points where the budget left a
    design failing (their replacements), the figures at the samples and
    anchors and the jumps between them.  Per point, given those
    (``points``): the interpolated design, its constraints and poles.  The
    check of every point for admissibility runs over the points of each
    interval once (in pieces of 8 cache chunks), keeping only the ranks of
    the points that fail, so that no array of the size of the sweep is held.
    """
    from dataclasses import replace as _replace

    from rfob_cli.synthesis import objective as ob

    obj = base.objective
    floor = obj.min_damping * (1.0 - 1e-9)
    nu = ranks.nu
    piece = 8 * _CHUNK  # points interpolated together: the temporaries stay small (about 1.3x faster)
    # the margins where designs are interpolated; a sweep of anchors only is solved as design() solves
    interpolated = nu > MAX_ANCHORS
    margin = SWEEP_BAND_MARGIN if obj.name == "fast" and interpolated else ob._BAND_MARGIN
    ia = np.unique(np.round(np.linspace(0.0, nu - 1.0, min(nu, MAX_ANCHORS))).astype(np.int64))
    global_span = GLOBAL_MIN_SPAN * (nu - 1.0) / max(min(nu, MAX_ANCHORS) - 1, 1)
    solves = [0]
    k_fixed = base.k_env if base.k_env is not None else np.nan
    d_fixed = base.d_env if base.d_env is not None else np.nan

    def kk_at(idx):
        return v[idx] if variable == "k_env" else np.full(np.size(idx), k_fixed)

    def dd_at(idx):
        return v[idx] if variable == "d_env" else np.full(np.size(idx), d_fixed)

    def at(x):
        return _replace(base, **{variable: float(x)})

    # a floor above the user's: the designs interpolated between anchors on the floor stay above it
    obj_m = _replace(obj, min_damping=min(obj.min_damping + SWEEP_FLOOR_MARGIN, 0.5 * (1.0 + obj.min_damping))) \
        if interpolated else obj

    floor_m = obj_m.min_damping * (1.0 - 1e-9)

    def solve_many(xs, starts):
        """The solutions at the values ``xs`` of the swept variable: from ``starts[i]`` (a local
        search, step 0.02, zoomed to :data:`LOCAL_TOL`), or, where it is None, design()'s own search
        (the paper's design a seed); with the raised floor, and where that is out of reach but the
        user's is not (the best damped meets it), the better with the user's.  In batches
        (:func:`rfob_cli.synthesis.objective.optimise_batch`): the same to the bit as one by one."""
        solves[0] += len(xs)
        out: list = [None] * len(xs)
        seeds = {i: dsg.paper_seed(at(xs[i])) for i, st in enumerate(starts) if st is None}  # once a point
        for local in (True, False):
            ids = [i for i, st in enumerate(starts) if (st is not None) == local]
            if not ids:
                continue

            def batch(objective, ids):
                kw = dict(start_step=0.02, tol=LOCAL_TOL) if local else dict(seeds=[seeds[i] for i in ids])
                return ob.optimise_batch(base, objective, [starts[i] for i in ids],
                                         **{variable: [float(xs[i]) for i in ids]}, band_margin=margin, **kw)

            rs = batch(obj_m, ids)
            if obj_m is not obj:
                again = [q for q, r in enumerate(rs) if r is None or (not r.floor_met and r.least_damping >= floor)]
                for q, r in zip(again, batch(obj, [ids[q] for q in again]) if again else ()):
                    rs[q] = better(rs[q], r)
            for i, r in zip(ids, rs):
                out[i] = r
        return out

    def solve(x, start=None):
        return solve_many([x], [start])[0]

    def better(a, b):
        if a is None:
            return b
        if b is None:
            return a
        # a floor met beats a best-damped fallback
        if a.floor_met != b.floor_met:
            return a if a.floor_met else b
        return a if a.cost <= b.cost else b

    def continued(x, sides):
        r = None
        for side in sides:
            if side is not None:
                r = better(r, solve(x, (side.xi, side.second)))
        return r

    def refine(keys, bad, segment_only, starts):
        """Solve at the middles of the intervals ``bad`` (right anchors' places in ``keys``, worst
        first), into ``res``; returns those solved.

        At each middle: from the best design of the segment between the anchors' designs
        (``starts``) where only those designs flagged the interval; then, unless that met the floor,
        continued from both anchors, and design()'s own search (the best kept), that one only while
        the interval is wide or the floor is missed.  The budget :data:`MAX_SOLVES` stops the round
        after the interval that reaches it.  The searches of a round run in batches
        (:func:`solve_many`); the result is that of solving the intervals one by one in order."""
        mids = {jb: (int(keys[jb - 1]) + int(keys[jb])) // 2 for jb in bad}
        x_of = {jb: ranks.uniq(mids[jb]) for jb in bad}
        if not SOLVE_IN_BATCHES:  # one by one: the reference of the batches (tests)
            done = []
            for jb in bad:
                a, b = int(keys[jb - 1]), int(keys[jb])
                r = solve(x_of[jb], starts[mids[jb]]) if jb in segment_only else None
                if r is None or not r.floor_met:
                    r = better(r, continued(x_of[jb], (res[a], res[b])))
                    if r is None or not r.floor_met or b - a >= global_span:
                        r = better(r, solve(x_of[jb]))
                res[mids[jb]] = r
                done.append(jb)
                if solves[0] >= MAX_SOLVES:
                    break
            return done
        r_of = dict.fromkeys(bad)
        count = dict.fromkeys(bad, 0)
        first = [jb for jb in bad if jb in segment_only]
        for jb, r in zip(first, solve_many([x_of[jb] for jb in first], [starts[mids[jb]] for jb in first])):
            r_of[jb] = r
            count[jb] += 1
        second = [jb for jb in bad if r_of[jb] is None or not r_of[jb].floor_met]
        jobs = [(jb, side) for jb in second for side in (res[int(keys[jb - 1])], res[int(keys[jb])])
                if side is not None]
        found = solve_many([x_of[jb] for jb, _ in jobs], [(side.xi, side.second) for _, side in jobs])
        cont = dict.fromkeys(second)
        for (jb, _), r in zip(jobs, found):
            cont[jb] = better(cont[jb], r)
            count[jb] += 1
        for jb in second:
            r_of[jb] = better(r_of[jb], cont[jb])
        wide = {jb for jb in second if r_of[jb] is None or not r_of[jb].floor_met
                or int(keys[jb]) - int(keys[jb - 1]) >= global_span}
        # the budget: the intervals up to the one that reaches it, as one by one
        total = solves[0] - sum(count.values())
        done = []
        for jb in bad:
            total += count[jb] + (jb in wide)
            done.append(jb)
            if total >= MAX_SOLVES:
                break
        solves[0] = total - sum(jb in wide for jb in done)
        glob = [jb for jb in done if jb in wide]
        for jb, r in zip(glob, solve_many([x_of[jb] for jb in glob], [None] * len(glob))):
            r_of[jb] = better(r_of[jb], r)
        for jb in done:
            res[mids[jb]] = r_of[jb]
        return done

    res: dict = {}
    xa = [ranks.uniq(u) for u in ia]
    # design()'s own search at every anchor, in one batch
    own = solve_many(xa, [None] * len(xa)) if SOLVE_IN_BATCHES else [solve(x) for x in xa]
    prev = None
    for j, u in enumerate(ia):
        r = solve(xa[j], (prev.xi, prev.second)) if prev is not None else None
        res[int(u)] = prev = better(r, own[j])
    for j in range(ia.size - 2, -1, -1):
        nxt = res[int(ia[j + 1])]
        if nxt is not None:
            res[int(ia[j])] = better(res[int(ia[j])], continued(ranks.uniq(ia[j]), (nxt,)))

    last_keys: list = [None, None]  # the keys of the last anchor_arrays, and its arrays

    def anchor_arrays(keys):
        """Whether each anchor of ``keys`` has a design, its ``(xi, k)`` (``(xi, gamma)``; NaN without
        one) and the log of its value; kept for the last ``keys`` (an anchor's design never changes once
        it is interpolated from: the refinement adds anchors, the interpolation reads them)."""
        tag = keys.tobytes()
        if last_keys[0] != tag:
            rl = [res[k] for k in keys.tolist()]
            good = np.array([r is not None for r in rl])
            sol = np.array([[r.xi, r.second] if r is not None else [np.nan, np.nan] for r in rl]).reshape(-1, 2)
            last_keys[:] = [tag, (good, sol, np.log(ranks.uniq(keys)))]
        return last_keys[1]

    def interpolate(keys, sel, at_w=None):
        """The interpolated designs at the points ``sel`` (indices into v), anchors ``keys`` (ranks);
        ``at_w``: the weight of the right anchor instead of the point's place between them (a design
        of the segment between the anchors' designs, at the point's environment)."""
        good, sol, la = anchor_arrays(keys)
        n_a, ls_ = keys.size, np.log(v[sel])
        kk_s, dd_s = kk_at(sel), dd_at(sel)
        m = sel.size
        j = np.clip(np.searchsorted(keys, ranks.pos(sel)), 1, max(n_a - 1, 1))
        if n_a == 1:
            lx, ls, valid = np.full(m, np.log(sol[0, 0])), np.full(m, np.log(sol[0, 1])), np.full(m, good[0])
        else:
            # anchors whose values have one logarithm (values a few ulps apart): the left one's design, not 0/0
            dl = la[j] - la[j - 1]
            w = np.clip(np.where(dl > 0, (ls_ - la[j - 1]) / np.where(dl > 0, dl, 1.0), 0.0), 0.0, 1.0)
            if at_w is not None:
                w = np.full(m, float(at_w))
            with np.errstate(invalid="ignore", divide="ignore"):
                lx = (1 - w) * np.log(sol[j - 1, 0]) + w * np.log(sol[j, 0])
                ls = (1 - w) * np.log(sol[j - 1, 1]) + w * np.log(sol[j, 1])
                exact_lo, exact_hi = w == 0.0, w == 1.0
                valid = (good[j - 1] | exact_hi) & (good[j] | exact_lo)
                lx = np.where(exact_lo, np.log(sol[j - 1, 0]), np.where(exact_hi, np.log(sol[j, 0]), lx))
                ls = np.where(exact_lo, np.log(sol[j - 1, 1]), np.where(exact_hi, np.log(sol[j, 1]), ls))
        xi, second = np.exp(lx), np.exp(ls)
        if base.xi is not None:
            xi = np.full(m, base.xi)
        if env is Env.DAMPING and base.gamma is not None:
            second = np.full(m, base.gamma)
        if base.eta is not None and env is not Env.DAMPING:
            second = _eta_root_nearest(base, xi, second, kk_s, dd_s)
        envs = dict(k_env=None if env is Env.DAMPING else kk_s, d_env=None if env is Env.STIFF else dd_s)
        c = ob.candidates(base, xi, second, **envs)
        if env is not Env.DAMPING and base.eta is None and n_a > 1:
            # where (xi, k) interpolated leave the set (a sliver in k where D/M >> g_v), alpha g is
            # interpolated instead (it lies in (0, g_v/2] at both anchors) and k solved from it
            fix = np.flatnonzero(valid & ~c.ok & ~exact_lo & ~exact_hi)
            if fix.size:
                ag_key = anchor_alpha_g(keys)
                jf, wf = j[fix], w[fix]
                with np.errstate(invalid="ignore", divide="ignore"):
                    ag = np.exp((1 - wf) * np.log(ag_key[jf - 1]) + wf * np.log(ag_key[jf]))
                k_f = _alpha_g_root_nearest(base, xi[fix], second[fix], ag, kk_s[fix], dd_s[fix])
                c_f = ob.candidates(base, xi[fix], k_f, k_env=kk_s[fix],
                                    d_env=None if env is Env.STIFF else dd_s[fix])
                c.put(fix[c_f.ok], c_f.take(c_f.ok))
        return valid, c

    alpha_g_of: dict = {}

    def anchor_alpha_g(keys):
        """``alpha g`` of the anchors' designs at their own environments (NaN without one)."""
        new = [int(k) for k in keys if int(k) not in alpha_g_of]
        if new:
            at_k = ranks.first(np.array(new, np.int64))
            rl = [res[k] for k in new]
            xs = np.array([r.xi if r is not None else np.nan for r in rl])
            ss = np.array([r.second if r is not None else np.nan for r in rl])
            ck = ob.candidates(base, xs, ss, k_env=kk_at(at_k), d_env=None if env is Env.STIFF else dd_at(at_k))
            alpha_g_of.update(zip(new, np.where(ck.ok, ck.alpha_g, np.nan)))
        return np.array([alpha_g_of[int(k)] for k in keys])

    def worse(fig, ref_lo, ref_hi, ref):
        """Interpolated figures ``fig`` too far from their anchors' (``ref`` interpolated between them)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            if obj.name == "fast":
                return ~(fig <= (1.0 + CHECK_TOL) * ref)
            miss = lambda f: np.abs(np.log(f / obj.target))  # noqa: E731
            return ~(miss(fig) <= np.maximum(miss(ref_lo), miss(ref_hi)) + CHECK_TOL)

    def score(fig, zeta):
        """Lower is better: the floor met first, then the objective's figure."""
        with np.errstate(invalid="ignore", divide="ignore"):
            cost = fig if obj.name == "fast" else np.abs(np.log(fig / obj.target))
            return np.where(np.isfinite(cost), np.where(zeta >= floor, cost, 1e6 - zeta), np.inf)

    ranks_s = np.arange(nu) if nu <= VERIFY_POINTS else np.unique(
        np.round(np.linspace(0.0, nu - 1.0, VERIFY_POINTS)).astype(np.int64))
    sample = ranks.first(ranks_s)  # the points verified (indices into v)
    keys = np.array(sorted(res), np.int64)
    # the refinement works on the samples; every point is interpolated (and checked for designs that
    # are not admissible) once the samples pass, and after the last refinement
    valid_s, c_s = interpolate(keys, sample)
    fig_s, zeta_s = _figures(env, base, c_s, kk_at(sample), dd_at(sample))
    every_point_checked = nu <= VERIFY_POINTS  # the samples are every distinct value
    at_key: dict = {}

    def key_figures(keys):
        new = [int(k) for k in keys if int(k) not in at_key]
        if new:
            idx = ranks.first(np.array(new, np.int64))
            _, c_k = interpolate(np.array(new, np.int64), idx)  # a key's design is its anchor's
            f, z = _figures(env, base, c_k, kk_at(idx), dd_at(idx))
            at_key.update({k: (fk, zk) for k, fk, zk in zip(new, f, z)})
        return (np.array([at_key[int(k)][0] for k in keys]), np.array([at_key[int(k)][1] for k in keys]))

    def flags(keys):
        if keys.size < 2:  # one distinct value: its anchor is every point
            return np.ones(ranks_s.size, np.int64), np.zeros(ranks_s.size, bool), np.zeros(ranks_s.size)
        fa, za = key_figures(keys)
        j = np.clip(np.searchsorted(keys, ranks_s), 1, max(keys.size - 1, 1))
        inside = (ranks_s > keys[j - 1]) & (ranks_s < keys[j])
        la = np.log(ranks.uniq(keys))
        with np.errstate(invalid="ignore", divide="ignore"):
            w = (np.log(ranks.uniq(ranks_s)) - la[j - 1]) / (la[j] - la[j - 1])
            ref = np.exp((1.0 - w) * np.log(fa[j - 1]) + w * np.log(fa[j]))
        floor_due = (za[j - 1] >= floor) | (za[j] >= floor)
        judged.update(ref=ref, lo=fa[j - 1], hi=fa[j], due=floor_due)
        inadmissible = inside & valid_s & ~c_s.ok
        # one anchor designed, the other not: the set becomes empty between them, found to neighbouring
        # points (the points there have no interpolated design to check)
        has = np.array([res[int(k)] is not None for k in keys])
        inadmissible |= inside & (has[j - 1] != has[j])
        low = inside & valid_s & c_s.ok & floor_due & ~(zeta_s >= floor)
        # the floor met at one anchor and not at the other: in between design()'s optimum can hold the
        # floor in a part of the set neither anchor's neighbourhood reaches, which the interpolated
        # designs' figures cannot show (7.78 kg, g_v = 508.6 rad/s, K = 3.3e5-4.8e5 N/m: design()'s xi
        # 0.33 on the floor, the interpolated xi 0.42-0.48 up to 1.22 x slower): split once, an interval
        # between two of the first anchors (its middle solved as any refined anchor's, design()'s global
        # search included; its halves as far as the other checks ask)
        first = np.isin(keys, ia)
        edge = inside & ((za[j - 1] >= floor) != (za[j] >= floor)) & first[j - 1] & first[j]
        slow = (inside & valid_s & c_s.ok & np.isfinite(fa[j - 1]) & np.isfinite(fa[j])
                & worse(fig_s, fa[j - 1], fa[j], ref))
        with np.errstate(invalid="ignore", divide="ignore"):
            excess = np.where(inadmissible | low | edge, np.inf, np.where(slow, fig_s / ref, 0.0))
            # the anchors' figures cannot show an optimum that moves inside the interval (the set
            # with the floor grows there): the designs of the segment between the anchors' can
            # (where the anchors' figures differ: where they agree the optimum has not moved away)
            differ = ~(np.abs(np.log(fa[j] / fa[j - 1])) <= math.log1p(SEGMENT_TOL))
            beaten = segment_excess(keys, j, inside & valid_s & c_s.ok & (zeta_s >= floor) & differ)
            missed = beaten > 1.0 + SEGMENT_TOL
            excess = np.where(missed, np.maximum(excess, beaten), excess)
        judged["missed_only"] = missed & ~(inadmissible | low | slow | edge)
        return j, inadmissible | low | slow | missed | edge, excess

    judged: dict = {}  # the last flags' references at the samples

    def segment(keys, idx):
        """The :data:`SEGMENT_STEPS` designs of the segment between the anchors' designs (log ``xi``,
        ``k`` or ``gamma``, the anchors' own at its ends) at the points ``idx``, one batch a step
        (``ok`` False where interpolation has no design)."""
        for t in np.linspace(0.0, 1.0, SEGMENT_STEPS):
            ok_t, c_t = interpolate(keys, idx, at_w=t)
            c_t = c_t.take(np.arange(idx.size))  # a copy: the mask below writes into it
            c_t.ok[:] &= ok_t
            yield c_t

    def replacements(keys, fl):
        """At the samples ``fl`` (places in ``ranks_s``): the better of the interpolated design and
        the designs of the segment between its anchors' (theirs at its ends) at this environment:
        ``(valid, designs, figures, least dampings)``."""
        idx = sample[fl]
        fix_valid, fix_c = interpolate(keys, idx)
        best_f, best_z = fig_s[fl].copy(), zeta_s[fl].copy()
        kk_f, dd_f = kk_at(idx), dd_at(idx)
        for cand in segment(keys, idx):
            f, z = _figures(env, base, cand, kk_f, dd_f)
            take = score(f, z) < score(best_f, best_z)
            fix_c.put(take, cand.take(take))
            best_f[take], best_z[take] = f[take], z[take]
        return fix_valid | fix_c.ok, fix_c, best_f, best_z

    unfixed: dict = {}  # (a, b, samples inside) of a narrow interval -> its replacements fail somewhere

    def replaced_fail(keys, j, flagged, q):
        """Of the narrow intervals ``q`` with flagged samples, those where a flagged sample's
        replacement still fails the checks (then the interval is split after all)."""
        counts = np.bincount(j, minlength=keys.size)
        key = {int(p): (int(keys[p - 1]), int(keys[p]), int(counts[p])) for p in q}
        new = [p for p in key if key[p] not in unfixed]
        if new:
            fl = np.flatnonzero(flagged & np.isin(j, new))
            ok, c, f, z = replacements(keys, fl)
            with np.errstate(invalid="ignore", divide="ignore"):
                due, ref, lo, hi = (judged[n][fl] for n in ("due", "ref", "lo", "hi"))
                slow = np.isfinite(lo) & np.isfinite(hi) & worse(f, lo, hi, ref)
            fails = ~(ok & c.ok) | (due & ~(z >= floor)) | slow
            for p in new:
                unfixed[key[p]] = bool(np.any(fails[j[fl] == p]))
        return np.array([p for p in q if unfixed[key[int(p)]]], np.int64)

    def segment_best(keys, idx):
        """At the points ``idx``: the best figure of the :data:`SEGMENT_STEPS` designs of the segment
        between the anchors' designs that meet the raised floor (judged with the anchors' band; inf
        where none does), and that design's ``xi`` and ``k`` (``gamma``), NaN where none."""
        best, xs, ss = np.full(idx.size, np.inf), np.full(idx.size, np.nan), np.full(idx.size, np.nan)
        for c_t in segment(keys, idx):
            f, z = _figures(env, base, c_t, kk_at(idx), dd_at(idx), band=SETTLING_BAND_SWEEP)
            with np.errstate(invalid="ignore"):
                take = c_t.ok & (z >= floor_m) & (f < best)
            best[take], xs[take] = f[take], c_t.xi[take]
            ss[take] = _second(env, c_t)[take]
        return best, xs, ss

    def segment_starts(keys, mids):
        """The best designs of the segment between the anchors' designs at the points of ranks
        ``mids``, as ``{mid: (xi, k)}`` (``(xi, gamma)``); None where none is admissible and meets
        the floor."""
        best, xs, ss = segment_best(keys, ranks.first(np.array(mids, np.int64)))
        return {mid: (float(x), float(s2)) if np.isfinite(b) else None for mid, b, x, s2 in zip(mids, best, xs, ss)}

    seg_best: dict = {}  # (a, b, samples inside) -> (ranks checked, their best figure on the segment)

    def segment_excess(keys, j, inside):
        """At up to :data:`SEGMENT_SAMPLES` samples of each interval: the interpolated design's figure
        over the best of :data:`SEGMENT_STEPS` designs of the segment between its two anchors' (each
        at the sample's environment, with the anchors' margins); 0 where not checked."""
        out = np.zeros(ranks_s.size)
        if obj.name != "fast" or keys.size < 2:
            return out
        at = np.flatnonzero(inside)
        if at.size == 0:
            return out
        cut = np.flatnonzero(np.diff(j[at])) + 1
        todo, known = [], []
        for grp in np.split(at, cut):
            q = int(j[grp[0]])
            key = (int(keys[q - 1]), int(keys[q]), grp.size)
            if key not in seg_best:
                most = grp.size if is_narrow(keys, np.array([q]))[0] else SEGMENT_SAMPLES
                pick = grp[np.unique(np.round(np.linspace(0.0, grp.size - 1.0, min(grp.size, most)))
                                     .astype(np.int64))]
                todo.append((key, pick))
            known.append(key)
        if todo:
            pick = np.concatenate([p for _, p in todo])
            best = segment_best(keys, sample[pick])[0]
            at_r = ranks_s[pick]
            lo = 0
            for key, p in todo:
                seg_best[key] = (at_r[lo:lo + p.size], best[lo:lo + p.size])
                lo += p.size
        for key in known:
            r_k, b_k = seg_best[key]
            q = np.searchsorted(ranks_s, r_k)
            with np.errstate(invalid="ignore", divide="ignore"):
                out[q] = np.where(np.isfinite(b_k), fig_s[q] / b_k, 0.0)
        return out

    lost_in: dict = {}  # (a, b) anchors' ranks -> ranks of the points between whose design is not admissible

    def check_every_point(keys):
        """Interpolate at the points of the intervals of ``keys`` not checked yet (a point's design
        depends only on its interval's anchors) and keep the ranks of those not admissible."""
        new = [p for p in zip(keys[:-1].tolist(), keys[1:].tolist()) if p not in lost_in]
        found = []
        for sel in ranks.between(new, piece):
            valid, c = interpolate(keys, sel)
            found.append(ranks.pos(sel[valid & ~c.ok]))
        found = np.concatenate(found) if found else np.zeros(0, np.int64)
        j = np.searchsorted(keys, found)
        for a, b in new:
            lost_in[(a, b)] = np.unique(found[keys[j - 1] == a]) if found.size else found
        # refused as soon as the points replaced so far are over the budget (a later refinement may replace fewer)
        _within_replacement_budget(v.size, sum(lost_in[p].size for p in zip(keys[:-1].tolist(), keys[1:].tolist())))

    def lost_intervals(keys):
        """The intervals holding a point (not an anchor) whose interpolated design is not admissible."""
        if keys.size < 2:
            return np.zeros(0, np.int64)
        check_every_point(keys)
        return np.array([j for j in range(1, keys.size) if lost_in[(int(keys[j - 1]), int(keys[j]))].size],
                        np.int64)

    def add_samples(more, c_m):
        """Make the points of ranks ``more`` (not samples), whose designs are ``c_m``, samples: their
        figures computed, the samples kept in order; returns that order (of old then new samples)."""
        nonlocal ranks_s, sample, fig_s, zeta_s
        at_m = ranks.first(more)
        fig_m, zeta_m = _figures(env, base, c_m, kk_at(at_m), dd_at(at_m))
        order = np.argsort(np.concatenate([ranks_s, more]), kind="stable")
        ranks_s = np.concatenate([ranks_s, more])[order]
        sample = ranks.first(ranks_s)
        fig_s, zeta_s = np.concatenate([fig_s, fig_m])[order], np.concatenate([zeta_s, zeta_m])[order]
        return order

    dense_done: set = set()  # intervals whose every point is a sample

    def is_narrow(keys, q):
        """Whether the intervals ``q`` (right anchors' places in ``keys``) are narrow: at most
        :data:`DENSE_SPACINGS` sample spacings wide, in a sweep of more points than samples."""
        width = keys[q] - keys[q - 1]
        return (width >= 2) & (width <= DENSE_SPACINGS * nu / VERIFY_POINTS) if nu > VERIFY_POINTS else \
            np.zeros(np.size(q), bool)

    def narrow_points(keys):
        """The points (ranks, not samples yet) of the intervals of ``keys`` at most
        :data:`DENSE_SPACINGS` sample spacings wide: the refinement made them, where the optimum
        changes, and a change between two samples is seen only at the points between them."""
        if nu <= VERIFY_POINTS or keys.size < 2:
            return np.zeros(0, np.int64)
        narrow = np.flatnonzero(is_narrow(keys, np.arange(1, keys.size)))
        new = [np.arange(keys[q] + 1, keys[q + 1]) for q in narrow.tolist()
               if (int(keys[q]), int(keys[q + 1])) not in dense_done]
        dense_done.update((int(keys[q]), int(keys[q + 1])) for q in narrow.tolist())
        return np.setdiff1d(np.concatenate(new), ranks_s) if new else np.zeros(0, np.int64)

    while True:
        j, flagged, excess = flags(keys)
        bad = np.unique(j[flagged])
        bad = bad[keys[bad] - keys[bad - 1] >= 2]
        # a narrow interval has every point verified: those that fail are replaced (below), a
        # bisection down to neighbouring points would cost a dozen solutions for each
        narrow = is_narrow(keys, bad)
        bad = np.union1d(bad[~narrow], replaced_fail(keys, j, flagged, bad[narrow]))
        lost = np.zeros(0, np.int64)
        if bad.size == 0 and (more := narrow_points(keys)).size:
            # the samples pass: the points of the narrow intervals become samples, and are verified
            valid_m, c_m = interpolate(keys, ranks.first(more))
            order = add_samples(more, c_m)
            valid_s = np.concatenate([valid_s, valid_m])[order]
            c_s = ob.Candidates.joined([c_s, c_m]).take(order)
            continue
        if bad.size == 0 and not every_point_checked:
            # the samples pass: every point, whose interpolated design must be admissible too
            # (interpolated again only in the intervals split since the last time)
            every_point_checked = True
            lost = lost_intervals(keys)
            lost = lost[keys[lost] - keys[lost - 1] >= 2]
            bad = lost
        if bad.size == 0 or solves[0] >= MAX_SOLVES:
            break
        # the worst intervals first: inadmissible points or below the floor, then the slowest
        worst = np.zeros(keys.size)
        np.maximum.at(worst, j[flagged], excess[flagged])
        worst[lost] = np.inf
        bad = bad[np.argsort(-worst[bad], kind="stable")]
        # intervals flagged only by the segment's designs: the best of them is where to search from
        segment_only = set(np.unique(j[flagged]).tolist()) - set(j[flagged & ~judged["missed_only"]].tolist())
        starts = segment_starts(keys, [(int(keys[q - 1]) + int(keys[q])) // 2 for q in bad.tolist()
                                       if q in segment_only]) if segment_only else {}
        done = refine(keys, bad.tolist(), segment_only, starts)
        changed = np.zeros(keys.size + 1, bool)
        changed[done] = True
        rs = np.flatnonzero(changed[np.searchsorted(keys, ranks_s)] & ~np.isin(ranks_s, keys))  # samples to redo
        keys = np.array(sorted(res), np.int64)
        valid_s[rs], c_r = interpolate(keys, sample[rs])
        c_s.put(rs, c_r)
        fig_s[rs], zeta_s[rs] = _figures(env, base, c_r, kk_at(sample[rs]), dd_at(sample[rs]))
        every_point_checked = nu <= VERIFY_POINTS
    # the ranks of every point whose interpolated design is not admissible (anchors too)
    if keys.size > 1:
        check_every_point(keys)
        valid_k, c_k = interpolate(keys, ranks.first(keys))
        lost = np.unique(np.concatenate([keys[valid_k & ~c_k.ok]] + [lost_in[p] for p in
                                                                    zip(keys[:-1].tolist(), keys[1:].tolist())]))
    else:
        lost = np.zeros(0, np.int64)
    # what the solutions' budget left flagged: at those samples (and at every point whose interpolated
    # design is not admissible) the better of the interpolated design and its two anchors' (xi, k)
    # (gamma) at this environment
    j, flagged, _ = flags(keys)
    fl = np.union1d(np.flatnonzero(flagged), np.flatnonzero(np.isin(ranks_s, lost)))
    extra_r = np.setdiff1d(lost, ranks_s)
    if extra_r.size:  # not samples: appended to the samples
        order = add_samples(extra_r, interpolate(keys, ranks.first(extra_r))[1])
        flagged = np.concatenate([flagged, np.ones(extra_r.size, bool)])[order]
        j = np.clip(np.searchsorted(keys, ranks_s), 1, max(keys.size - 1, 1))
        fl = np.flatnonzero(flagged | np.isin(ranks_s, lost))
    fix_r = ranks_s[fl]  # the ranks whose design is replaced (sorted), by fix_c; valid there: fix_valid
    if fl.size:
        fix_valid, fix_c, fig_s[fl], zeta_s[fl] = replacements(keys, fl)
    else:
        fix_valid, fix_c = np.zeros(0, bool), ob.candidates(base, np.zeros(0), np.zeros(0))

    def designs(sel):
        """The designs at the points ``sel``: interpolated, or the replacement of their rank."""
        valid, c = interpolate(keys, sel)
        r = ranks.pos(sel)
        if fix_r.size:
            q = np.minimum(np.searchsorted(fix_r, r), fix_r.size - 1)
            hit = np.flatnonzero(fix_r[q] == r)  # repeated values: the first one's design
            c.put(hit, fix_c.take(q[hit]))
            valid[hit] = fix_valid[q[hit]]
        return r, valid & c.ok, valid & ~c.ok, c

    def evaluated_points():
        """The ranks of the samples and anchors, in order, and their figures and least dampings."""
        extra = np.setdiff1d(keys, ranks_s)  # anchors that are not samples (a sweep of more than VERIFY_POINTS)
        fig_e, zeta_e = key_figures(extra)
        ev = np.concatenate([ranks_s, extra])
        order = np.argsort(ev)
        return ev[order], np.concatenate([fig_s, fig_e])[order], np.concatenate([zeta_s, zeta_e])[order]

    def fine_figures(c, kk, dd, metric):
        """The 2 % settling times of the designs ``c`` by :func:`optimise`'s check (the scan 16 times
        finer), where that is within 0.1 % of the search's ``metric``; inf where it is later."""
        out = np.full(c.xi.size, np.nan)
        idx = np.flatnonzero(c.ok)
        if idx.size:
            poles, z, w = _force_model_at(env, base, c.take(idx), kk[idx], dd[idx])
            true = ob.settling_times(poles, z, ob.SETTLING_BAND, w, resolution=ob._VERIFY_RESOLUTION)
            out[idx] = np.where(true <= metric[idx] * (1.0 + 1e-3), true, np.inf)
        return out

    def sweep_figures(pts):
        """The sweep's designs at the points of ranks ``pts`` (``ok`` False where not admissible), their
        figures and least dampings."""
        sel = ranks.first(pts)
        _, ok_p, _, c_p = designs(sel)
        c_p.ok[:] &= ok_p
        return (c_p, *_figures(env, base, c_p, kk_at(sel), dd_at(sel)))

    def judged_strip(pts, found):
        """The solutions ``found`` (Optimum or None) at the points of ranks ``pts``: their designs,
        figures (design()'s check by its finer scan included), least dampings, and where each settles
        more than :data:`JUMP_RATIO` times faster than the sweep's design there (or that one is not
        admissible or misses the floor)."""
        sel = ranks.first(pts)
        kk_p, dd_p = kk_at(sel), dd_at(sel)
        c_p, f_p, z_p = sweep_figures(pts)
        xs = np.array([r.xi if r is not None else np.nan for r in found])
        ss = np.array([r.second if r is not None else np.nan for r in found])
        c_n = ob.candidates(base, xs, ss, k_env=None if env is Env.DAMPING else kk_p,
                            d_env=None if env is Env.STIFF else dd_p)
        c_n.ok[:] &= np.array([r is not None and r.floor_met for r in found])
        f_n, z_n = _figures(env, base, c_n, kk_p, dd_p)
        # design()'s check, in one batch: the scan 16 times finer, at the 2 % band; a design whose force
        # leaves the band later than the search found (a hump between its samples) is not taken
        f_n = np.fmax(f_n, fine_figures(c_n, kk_p, dd_p, np.array([r.metric if r is not None else np.nan
                                                                   for r in found])))
        with np.errstate(invalid="ignore"):
            faster = c_n.ok & (z_n >= floor) & np.isfinite(f_n) & (
                ~(c_p.ok & (z_p >= floor) & np.isfinite(f_p)) | (f_p > JUMP_RATIO * f_n))
        return c_n, f_n, z_n, faster

    def strip(rf, rs, d, f_fast, left):
        """design()'s objective (the user's floor, its band) solved at the points beyond the fast side
        ``rf`` (rank, figure ``f_fast``) of a jump, in direction ``d``, from the fast side's design: where
        its solution settles more than :data:`JUMP_RATIO` times faster than the sweep's design there (or
        where that one is not admissible), its design replaces the sweep's.  The strip starts at the
        first point up to the slow side ``rs`` (the next evaluated rank) whose design is slower than the
        fast side's by that ratio; :data:`STRIP_FIRST` points, doubled (up to :data:`STRIP_WINDOW`) while
        the last of them is faster, each from the last solution before them.  At the first that is not,
        design()'s own search decides: faster, the strip goes on from its design; else it ends there.
        ``left``: the points the budget allows (design()'s search counts :data:`STRIP_GLOBAL_COST`).
        Returns the ranks replaced, their designs, figures, least dampings, the budget used and whether
        it stopped the strip."""
        if abs(rs - rf) > 1:
            # the points between (interpolated, not verified): the strip starts at the first whose design
            # is not as fast as the fast side's (within JUMP_RATIO), or misses the floor
            pts = rf + d * np.arange(1, abs(rs - rf))
            c_p, f_p, z_p = sweep_figures(pts)
            with np.errstate(invalid="ignore"):
                slow = np.flatnonzero(~(c_p.ok & (z_p >= floor) & (f_p <= JUMP_RATIO * f_fast)))
            rf = int(pts[slow[0]]) - d if slow.size else rs - d
        c_f = designs(ranks.first(np.array([rf])))[3]
        start = (float(c_f.xi[0]), float(_second(env, c_f)[0]))
        got_r, got_c, got_f, got_z = [], [], [], []
        pos, n, budget, cut = rf, STRIP_FIRST, left, False

        def keep(pts, c, f, z, take):
            got_r.append(pts[take])
            got_c.append(c.take(np.flatnonzero(take)))
            got_f.append(f[take])
            got_z.append(z[take])

        while True:
            if left <= 0:
                cut = 0 <= pos + d < nu  # the last window was faster to its end, and the sweep goes on
                break
            want = min(n, left)
            pts = pos + d * np.arange(1, want + 1)
            pts = pts[(pts >= 0) & (pts < nu)]
            if pts.size == 0:
                break
            left -= pts.size
            xv = v[ranks.first(pts)].tolist()
            found = [r for part in ([xv] if SOLVE_IN_BATCHES else [[x] for x in xv])
                     for r in ob.optimise_batch(base, obj, [start] * len(part), **{variable: part},
                                                start_step=STRIP_STEP, tol=LOCAL_TOL, verify=False)]
            c_n, f_n, z_n, faster = judged_strip(pts, found)
            stop = np.flatnonzero(~faster)
            i = int(stop[0]) if stop.size else pts.size
            keep(pts, c_n, f_n, z_n, faster & (np.arange(pts.size) < i))
            if stop.size:
                # near the end of the fast branch its valley narrows and a local search can miss it:
                # design()'s own search there decides (unless the budget is spent)
                if left < STRIP_GLOBAL_COST:
                    cut = True
                    pos = int(pts[i]) - d
                    break
                left -= STRIP_GLOBAL_COST
                x = float(v[ranks.first(pts[i])])
                g = ob.optimise_batch(base, obj, [None], **{variable: [x]}, seeds=[dsg.paper_seed(at(x))])
                c_g, f_g, z_g, faster_g = judged_strip(pts[i:i + 1], g)
                if not faster_g[0]:
                    break
                keep(pts[i:i + 1], c_g, f_g, z_g, faster_g)
                pos, n, start = int(pts[i]), STRIP_FIRST, (g[0].xi, g[0].second)
                continue
            if pts.size < want:  # the sweep ends
                break
            pos, n = int(pts[-1]), min(2 * n, STRIP_WINDOW)
            start = (float(c_n.xi[-1]), float(_second(env, c_n)[-1]))
        if not sum(r.size for r in got_r):
            return np.zeros(0, np.int64), None, np.zeros(0), np.zeros(0), budget - left, cut
        return (np.concatenate(got_r), ob.Candidates.joined(got_c), np.concatenate(got_f),
                np.concatenate(got_z), budget - left, cut)

    cuts: list = []  # (value, direction) of the last point of a strip the budget cut
    if obj.name == "fast" and interpolated and keys.size > 1 and base.eta is None:
        # the strips: where design()'s optimum keeps a peak of the tail inside the band (or its least
        # damping above the floor) by less than the anchors' margins, the sweep's figure jumps first
        # (Table I, K = 19.876-19.936 N/m: 1.9 x design()); beyond the fast side of each jump between
        # two smooth branches, design()'s objective solved point by point, where it is that much faster
        ev, f_ev, z_ev = evaluated_points()
        with np.errstate(invalid="ignore", divide="ignore"):
            good = np.isfinite(f_ev) & (z_ev >= floor) & (f_ev > 0.0)
            step = np.abs(np.diff(np.log(np.where(good, f_ev, 1.0))))
            jump = good[:-1] & good[1:] & (step > math.log(JUMP_RATIO)) & (step <= math.log(STRIP_MAX_RATIO))
            # consecutive evaluated points on one branch: both good, figures within STRIP_SMOOTH
            calm = good[:-1] & good[1:] & (step <= math.log(STRIP_SMOOTH))
        w = STRIP_CALM
        calm_c = np.concatenate([[0], np.cumsum(calm)])

        def calm_run(lo, hi):  # steps lo..hi-1 (indices into calm) all calm, and inside the array
            return lo >= 0 and hi <= calm.size and calm_c[hi] - calm_c[lo] == hi - lo

        jobs = []
        for i in np.flatnonzero(jump).tolist():
            if not (calm_run(i - w, i) and calm_run(i + 1, i + 1 + w)):
                continue  # not between two smooth branches (e.g. near-cancelled designs at D/M >> g_v)
            if f_ev[i + 1] > f_ev[i]:
                jobs.append((int(ev[i]), int(ev[i + 1]), 1, float(f_ev[i])))
            else:
                jobs.append((int(ev[i + 1]), int(ev[i]), -1, float(f_ev[i + 1])))
        left = MAX_STRIP_POINTS
        for rf, rs, d, f_fast in jobs:
            if left <= 0:  # a jump whose strip the budget left unsolved: its fast side
                cuts.append((float(ranks.uniq(rf)), d))
                continue
            s_r, s_c, s_f, s_z, used, cut = strip(rf, rs, d, f_fast, left)
            left -= used
            if cut:  # the last point solved, or the fast side where none was
                cuts.append((float(ranks.uniq(s_r[-1] if s_r.size else rf)), d))
            if s_r.size == 0:
                continue
            # the strip's designs replace the points' (kept by rank, as the replacements), and the
            # points become samples with their figures
            old = ~np.isin(fix_r, s_r)
            order = np.argsort(np.concatenate([fix_r[old], s_r]), kind="stable")
            fix_r = np.concatenate([fix_r[old], s_r])[order]
            fix_valid = np.concatenate([fix_valid[old], np.ones(s_r.size, bool)])[order]
            fix_c = ob.Candidates.joined([fix_c.take(np.flatnonzero(old)), s_c]).take(order)
            more = np.setdiff1d(s_r, ranks_s)
            if more.size:
                add_samples(more, designs(ranks.first(more))[3])
            q = np.searchsorted(ranks_s, s_r)
            fig_s[q], zeta_s[q] = s_f, s_z
            _within_replacement_budget(v.size, fix_r.size)

    # the figures of the designs given at the samples and anchors, in order
    ev_ranks, ev_fig, ev_zeta = evaluated_points()
    _, ok_ev, _, c_ev = designs(ranks.first(ev_ranks))
    second_ev = _second(env, c_ev)
    seq = [None if not (ok and math.isfinite(fig)) else _Figure(x, s2, fig, z >= floor)
           for ok, fig, z, x, s2 in zip(ok_ev.tolist(), ev_fig.tolist(), ev_zeta.tolist(), c_ev.xi.tolist(),
                                        second_ev.tolist())]

    given = base.xi is not None or base.eta is not None or base.gamma is not None

    def points(sel):
        """Every column of the sweep at the points ``sel`` (indices into v)."""
        r, ok, unresolved, c = designs(sel)
        m = sel.size
        out = {name: np.full(m, np.nan) for name in _FIELDS}
        for name in _FIELDS:
            out[name][ok] = getattr(c, name)[ok]
        if env is Env.DAMPING:
            out["k"][:], out["p"][:], out["eta"][:] = np.nan, np.nan, np.nan
        else:
            out["gamma"][:] = np.nan
        # no design: with xi, eta or gamma given, that value is what the set here does not hold
        none = INADMISSIBLE_PARAMETER if given else NO_DESIGN
        status = np.where(ok, FEASIBLE, np.where(unresolved, UNRESOLVED, none)).astype(np.int8)
        rule = np.where(ok, RULE_OBJECTIVE, RULE_NONE).astype(np.int8)
        poles = np.full((m, 3), np.nan + 0j)
        stable, feas = np.zeros(m, bool), np.zeros(m, bool)
        _verdicts(env, base, kk_at(sel), dd_at(sel), out, status, poles, stable, feas, np.flatnonzero(ok))
        # membership by search in the sorted rank lists (np.isin sorts them again)
        at_rank = np.clip(np.searchsorted(ev_ranks, r), 0, ev_ranks.size - 1)
        evaluated = ok & (ev_ranks[at_rank] == r)
        at_key = np.clip(np.searchsorted(keys, r), 0, keys.size - 1)
        return dict(out, status=status, rule=rule, poles=poles, stable=stable, feasible=feas,
                    fallback=np.zeros(0, np.int64), anchor=(keys[at_key] == r) & ok,
                    settling_time_s=np.where(evaluated, ev_fig[at_rank], np.nan),
                    least_damping_with_velocity_filter=np.where(evaluated, ev_zeta[at_rank], np.nan))

    jumps = _jumps(variable, ranks.uniq(ev_ranks), seq)
    if cuts:  # the jump where a strip's budget ran out: not design()'s
        end = {(x, d) for x, d in cuts}
        jumps = tuple(dict(j, cause=STRIP_CUT_CAUSE) if (j[f"{variable}_from"], 1) in end
                      or (j[f"{variable}_to"], -1) in end else j for j in jumps)
    return _Plan(points, jumps)


def _figures(env, base, c, kk, dd, band: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The objective's figure (2 % settling time of the force F = (1 + s/g) F_hat of eq. (28), or its
    bandwidth; :func:`rfob_cli.synthesis.objective.force_model`) and the least damping
    with ``g_v`` of the designs ``c`` at the environments ``kk``, ``dd`` (NaN where not admissible);
    ``band``: the settling band instead of 2 %.

    The 2 % figure is the scan's, and where the scan against a band 0.1 % narrower settles more than
    :data:`CHECK_TOL` later (a peak of the tail whose samples come within 0.1 % of the band: the
    peak itself, between two of them, can be outside it) the later of it and
    :func:`~rfob_cli.synthesis.objective.optimise`'s finer check: a design interpolated between
    anchors can put a peak of its tail right at the band (7.78 kg, ``g_v = 508.57 rad/s``, ``K =
    3.16e5 N/m``: the scan 24.8 ms, the force outside 2 % (by 0.005 % of the band) until 47.8 ms),
    and the verification, the jumps and the strips read these figures.  Less than that later, the
    true figure lies between the two scans' (the narrower band's is the later), within the
    verification's own tolerance; a slow tail alone moves it by about 0.1 % of its time constant,
    and a check at 0.1 % took 11,919 fine scans (7 s) on Table I's 1e6-point D sweep, 300 at 5 %.
    A hump narrower than a step whose samples all stay 0.1 % inside the band is not seen (Table I,
    ``D = 78.546 N s/m``, the search's own design: 1.036 ms, 2.50 ms in truth)."""
    from rfob_cli.synthesis import objective as ob

    n = c.xi.size
    fig, zeta = np.full(n, np.nan), np.full(n, np.nan)
    idx = np.flatnonzero(c.ok)
    if idx.size == 0:
        return fig, zeta
    sub = c.take(idx)
    d = np.nan_to_num(dd[idx], nan=0.0) if env is not Env.STIFF else 0.0
    k = kk[idx] if env is not Env.DAMPING else 0.0
    zeta[idx] = ob.loop_least_damping(base.mass, base.thrust, base.gv, base.alpha, sub.alpha_g / base.alpha,
                                      sub.c_f, d, k)
    poles, z, w = _force_model_at(env, base, sub, kk[idx], dd[idx])
    if base.objective.name == "bandwidth":
        fig[idx] = ob.bandwidths(poles, z, w)
        return fig, zeta
    if band is not None:
        fig[idx] = ob.fast_settling_times(poles, z, band, w=w)
        return fig, zeta
    f = ob.fast_settling_times(poles, z, w=w)
    near = np.flatnonzero(ob.fast_settling_times(poles, z, ob.SETTLING_BAND * (1.0 - ob._BAND_MARGIN), w=w)
                          > f * (1.0 + CHECK_TOL))
    if near.size:
        f[near] = np.fmax(f[near], ob.settling_times(poles[near], z[near], ob.SETTLING_BAND, w[near],
                                                      resolution=ob._VERIFY_RESOLUTION))
    fig[idx] = f
    return fig, zeta


def _force_model_at(env, base, c, kk, dd):
    """:func:`rfob_cli.synthesis.objective.force_model` of the designs ``c`` at the environments ``kk``,
    ``dd`` (arrays like ``c.xi``; the one the environment has not is ignored, a NaN damping is 0)."""
    from rfob_cli.synthesis import objective as ob

    return ob.force_model(base, c, k_env=None if env is Env.DAMPING else kk,
                          d_env=np.nan_to_num(dd, nan=0.0) if env is not Env.STIFF else 0.0)


def _second(env, c):
    """The second free parameter of the designs ``c``: ``gamma`` for damping, else ``k``."""
    return c.gamma if env is Env.DAMPING else c.k


_Figure = collections.namedtuple("_Figure", "xi second metric floor_met")
"""An evaluated point's design and figure, as :func:`_jumps` reads it (an Optimum's fields)."""

JUMP_RATIO = 1.25
"""A step of the objective's figure between neighbouring anchors larger than this ratio is reported."""


def _jumps(variable: str, av, res) -> tuple[dict, ...]:
    """Where the objective's figure jumps between neighbouring anchors, and why.

    The 2 % settling time is not a continuous function of the design: it
    jumps where an excursion of the response's tail crosses the 2 % band,
    even while the design itself moves continuously.  Each jump is
    classified: the floor becomes (un)reachable (the admissible set with the
    floor changes), the design moves continuously (less than 5 % in ``xi``
    and ``k``/``gamma``: the band), or the optimum moves to another part of
    the set (two local optima exchange).
    """
    out = []
    for a, b, ra, rb in zip(av[:-1], av[1:], res[:-1], res[1:]):
        if ra is None or rb is None:
            if (ra is None) != (rb is None):
                out.append({f"{variable}_from": float(a), f"{variable}_to": float(b), "figure_from": None,
                            "figure_to": None, "cause": "the admissible set becomes empty or non-empty"})
            continue
        ratio = rb.metric / ra.metric if ra.metric > 0 else math.inf
        if ra.floor_met != rb.floor_met:
            cause = "the damping floor becomes " + ("unreachable" if ra.floor_met else "reachable") + \
                    " (the admissible set with the floor changes)"
        elif not ra.floor_met:
            continue  # the best-damped designs: their damping is what is optimised, not the figure
        elif not (1.0 / JUMP_RATIO <= ratio <= JUMP_RATIO):
            moved = max(abs(math.log(rb.xi / ra.xi)), abs(math.log(rb.second / ra.second)))
            cause = ("the design moves continuously; the response's tail crosses the 2 % band" if moved < 0.05
                     else "the optimum moves to another part of the admissible set")
        else:
            continue
        out.append({f"{variable}_from": float(a), f"{variable}_to": float(b), "figure_from": ra.metric,
                    "figure_to": rb.metric, "cause": cause})
    return tuple(out)


def _nearest_k(u: np.ndarray, k_guess: np.ndarray) -> np.ndarray:
    """Of the roots ``u = 1/k`` (rows of :func:`rfob_cli.numerics.cubic.real_roots`), the positive
    one whose ``k`` is nearest ``k_guess`` (in log); NaN where none is positive."""
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(u > 0.0, 1.0 / u, np.nan)
        dist = np.where(np.isfinite(k), np.abs(np.log(k / k_guess[:, None])), np.inf)
    return k[np.arange(k.shape[0]), np.argmin(dist, axis=1)]


def _alpha_g_root_nearest(base, xi, k_guess, alpha_g, kk, dd):
    """The root ``k`` at each ``(xi, environment)`` whose design has the given ``alpha g``, nearest ``k_guess``.

    The roots of :func:`rfob_cli.synthesis.objective.alpha_g_cubic` (in ``u =
    1/k``; (30), (21) for D = 0, with ``eta`` from (36)).  Newton's iteration from ``1/k_guess`` (the
    interpolated ``k`` is close to the root: a few steps); where it does not
    settle on a root within 5 % of the guess, every real root and the nearest.
    NaN where no root is positive.
    """
    from rfob_cli.numerics.cubic import real_roots
    from rfob_cli.synthesis.objective import alpha_g_cubic

    c2, c1, c0 = alpha_g_cubic(base.mass, xi, alpha_g, kk, np.nan_to_num(dd, nan=0.0))
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        u = 1.0 / k_guess
        for _ in range(8):  # plain Newton from a close guess; the test below decides, every root is the fallback
            f = ((u + c2) * u + c1) * u + c0
            u = u - f / ((3.0 * u + 2.0 * c2) * u + c1)
        f = ((u + c2) * u + c1) * u + c0
        scale = ((np.abs(u) + np.abs(c2)) * np.abs(u) + np.abs(c1)) * np.abs(u) + np.abs(c0)
        k = 1.0 / u
        ok = (np.abs(f) <= 1e-12 * scale) & (u > 0.0) & (np.abs(np.log(k / k_guess)) < 0.05)
    rest = np.flatnonzero(~ok)
    if rest.size:
        k[rest] = _nearest_k(real_roots(c2[rest], c1[rest], c0[rest]), k_guess[rest])
    return k


def _eta_root_nearest(base, xi, k_guess, kk, dd):
    """Fixed eta: the root k of (A3) at each (xi, environment) nearest the interpolated ``k_guess``."""
    from rfob_cli.numerics.cubic import real_roots

    eta = base.eta
    d = np.nan_to_num(dd, nan=0.0)
    delta = d / np.sqrt(kk * base.mass)
    return _nearest_k(real_roots(0.0, -(1.0 + 2.0 * eta * xi**2), eta * xi * delta), k_guess)


def _rule_of(d) -> int:
    if d.inputs.env is Env.DAMPING:
        return RULE_DAMPING
    if d.inputs.env is Env.STIFF:
        return RULE_STIFF
    k_choice = next((c for c in d.choices if c.parameter == "k"), None)
    if k_choice is not None and k_choice.rule.startswith("Rule B"):
        return RULE_B
    return RULE_A


def _stiff_vec(base, kk, out, status, rule) -> None:
    m, g = base.mass, base.gv
    n = kk.size

    def xi_max(eta):
        den = 4.0 * kk * (2.0 + eta) ** 2 - 2.0 * eta * m * g**2
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(den <= 0.0, np.inf, np.sqrt(m * g**2 / den))

    ok = np.ones(n, bool)
    if base.xi is not None and base.eta is not None:
        eta = np.full(n, base.eta)
        xi = np.full(n, base.xi)
        ok = ~(base.xi > xi_max(base.eta) * (1.0 + BOUND_RTOL))
    elif base.xi is not None:
        xi = np.full(n, base.xi)
        use_default = base.xi <= xi_max(DEFAULT_ETA) * (1.0 + BOUND_RTOL)
        # (27): eta^2 + (4 - 2R) eta + 4 - R/xi^2 <= 0
        r = m * g**2 / (4.0 * kk)
        disc = (r - 2.0) ** 2 - 4.0 + r / base.xi**2
        with np.errstate(invalid="ignore"):
            root = np.sqrt(disc)
        lo, hi = r - 2.0 - root, r - 2.0 + root
        exists = (disc >= 0.0) & (hi > 0.0)
        lo = np.maximum(lo, 0.0)
        eta_b = np.where(lo > 0.0, lo, hi)
        eta = np.where(use_default, DEFAULT_ETA, eta_b)
        ok = use_default | exists
    else:
        e_val = base.eta if base.eta is not None else DEFAULT_ETA
        eta = np.full(n, e_val)
        xm = xi_max(e_val)
        xi = np.where(xm >= 1.0, 1.0, np.nan)
        sm = (xm < 1.0) & (xm >= dsg.XI_SEARCH_MIN)
        xi[sm] = _round_down_3sf(xm[sm])
        too_stiff = xm < dsg.XI_SEARCH_MIN
        status[too_stiff] = NO_DESIGN
        ok = ~too_stiff
    status[~ok & (status == FEASIBLE)] = INADMISSIBLE_PARAMETER
    k, wn, p, ag, cf = dsg.stiff_design(m, base.gv, kk, xi, eta)
    for name, val in (("k", k), ("wn", wn), ("p", p), ("alpha_g", ag), ("c_f", cf), ("xi", xi), ("eta", eta)):
        out[name][ok] = val[ok]
    rule[ok] = RULE_STIFF


def _stiff_damping_vec(base, kk, dd, out, status, rule) -> np.ndarray:
    n = kk.size
    e = _Env(base.mass, base.gv, dd, kk)
    unsure = np.zeros(n, bool)
    xi = np.full(n, np.nan)
    k = np.full(n, np.nan)
    eta = np.full(n, np.nan)
    code = np.full(n, RULE_A, dtype=np.int8)
    bad = np.zeros(n, bool)
    if base.xi is not None and base.eta is not None:
        xi[:] = base.xi
        eta[:] = base.eta
        k, amb = _rule_a(e, xi, base.eta)
        unsure |= amb
        bad = ~np.isfinite(k)
    elif base.eta is not None:
        xr, none, uns = _largest_xi_rule_a(e, base.eta)
        unsure |= uns
        bad = none
        sel = np.flatnonzero(np.isfinite(xr))
        if sel.size:
            ks, amb = _rule_a(e.take(sel), xr[sel], base.eta)
            k[sel] = ks
            xi[sel] = xr[sel]
            eta[sel] = base.eta
            unsure[sel] |= amb | ~np.isfinite(ks)
    elif base.xi is not None:
        xi[:] = base.xi
        ka, amb = _rule_a(e, xi, DEFAULT_ETA)
        unsure |= amb
        k[:] = ka
        eta[:] = DEFAULT_ETA
        nb = np.flatnonzero(~np.isfinite(ka))
        if nb.size:
            kb, eb, ambb = _rule_b(e.take(nb), xi[nb])
            k[nb], eta[nb] = kb, eb
            code[nb] = RULE_B
            unsure[nb] |= ambb
            bad[nb] = ~np.isfinite(kb)
    else:
        a_pts = np.flatnonzero(e.xi_plus < 1.0)
        b_pts = np.flatnonzero(~(e.xi_plus < 1.0))
        if a_pts.size:
            ea = e.take(a_pts)
            xr, none, uns = _largest_xi_rule_a(ea, DEFAULT_ETA)
            uns = uns | none  # Rule A failed: Rule B next -> scalar
            sel = np.flatnonzero(np.isfinite(xr) & ~uns)
            if sel.size:
                ks, amb = _rule_a(ea.take(sel), xr[sel], DEFAULT_ETA)
                idx = a_pts[sel]
                k[idx], xi[idx], eta[idx] = ks, xr[sel], DEFAULT_ETA
                uns[sel] |= amb | ~np.isfinite(ks)
            unsure[a_pts] |= uns
        if b_pts.size:
            eb_env = e.take(b_pts)
            x1 = np.ones(b_pts.size)
            kb, etab, amb = _rule_b(eb_env, x1)
            k[b_pts], eta[b_pts], xi[b_pts] = kb, etab, 1.0
            code[b_pts] = RULE_B
            unsure[b_pts] |= amb | ~np.isfinite(kb)  # xi = 1 fails: searched Rule B -> scalar
    status[bad & ~unsure] = INADMISSIBLE_PARAMETER
    good = np.flatnonzero(~bad & ~unsure)
    kg, xg, eg = k[good], xi[good], eta[good]
    wn, p, ag, cf = dsg.stiff_damping_design(base.mass, dd[good], kk[good], xg, kg, eg)
    for name, val in (("k", kg), ("wn", wn), ("p", p), ("alpha_g", ag), ("c_f", cf), ("xi", xg), ("eta", eg)):
        out[name][good] = val
    rule[good] = code[good]
    return unsure


def _velocity_filter_poles(base, kk, dd, out, status):
    """Poles of the full loop with ``g_v`` at every designed point, batched
    (:func:`rfob_cli.loop.blockdiagram.designed_loop_poles`, the block equations of
    :func:`~rfob_cli.loop.blockdiagram.force_loop`), each row sorted as ``StateSpace.poles``."""
    from rfob_cli.loop.blockdiagram import designed_loop_poles

    n = kk.size
    poles = np.full((n, 6), np.nan + 0j)
    stable = np.zeros(n, bool)
    idx = np.flatnonzero((status <= CONSTRAINT_FAILED) & np.isfinite(out["alpha_g"]))
    if idx.size:
        pl = designed_loop_poles(base.mass, base.thrust, base.gv, base.alpha, out["alpha_g"][idx] / base.alpha,
                                 out["c_f"][idx], np.nan_to_num(dd[idx], nan=0.0), np.nan_to_num(kk[idx], nan=0.0))
        order = np.lexsort((pl.imag, pl.real), axis=-1)
        pl = np.take_along_axis(pl, order, axis=-1)
        poles[idx, : pl.shape[1]] = pl
        stable[idx] = np.all(pl.real < 0.0, axis=1)
    return poles, stable

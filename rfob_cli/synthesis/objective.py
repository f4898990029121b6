"""Design by an objective over the paper's admissible set.

The procedure of Sec. IV leaves free parameters: ``xi`` and ``gamma`` for
the damping environment (IV-A), ``xi`` and ``eta`` for the stiff ones
(IV-B/C; for IV-C also the root ``k`` of (A3)).  Two numbers are designed,
``alpha g`` and ``C_f``, so the admissible set is two-dimensional.  It is
parametrised here by

* damping: ``(xi, gamma)``, ``0.707 <= xi <= 1`` (Sec. IV-A) and
  ``2D/(M g_v + 2D) < gamma <= 1`` (16);
* stiff and stiff-damping: ``(xi, k)``, ``0 < xi <= 1``, ``k > 0``, with
  ``eta`` from (36) (which is (26) for ``D = 0``); admissible when ``eta >
  0`` (with ``p > 0`` this is the stability condition (34)) and ``0 <
  alpha g <= g_v/2`` ((23) / (35) evaluated exactly).

Every point of the set is one of the paper's designs, and every design of
the paper is a point of it.  An objective picks one point:

``fast``
    the smallest 2 % settling time of the force ``F_ref -> F`` of the
    designed loop, ``F = (1 + s/g) F_hat`` with ``F_hat / F_ref`` of eq. (28)
    (eq. (12) for damping; :func:`force_model`), subject to a floor on the
    damping ratio of the least-damped pole pair of the loop *with the
    velocity filter* (the loop the drive runs, not eq. (28)'s ideal-velocity
    loop);
``settling-time`` / ``bandwidth``
    the design whose settling time [s] / -3 dB bandwidth [rad/s] of the same
    force is closest (in ratio) to a target, same floor; among designs within
    0.1 % of the target the best damped;
``paper``
    the rules of :mod:`rfob_cli.synthesis.rules` (not handled here).

The search: a coarse grid over the set, then a zoom (7 x 7 grids in log
coordinates, shrinking by 2.5) from the best few grid points and from more
starts: the best design on the bound (35) ``alpha g = g_v/2`` (192 values of
``xi``, ``k`` from the cubic of :func:`alpha_g_cubic`) and the three best
separated points of a grid twice as fine in each parameter (47 x 79) over the
box of the designs meeting the floor, with the best of its every other point
(a start of its own, so that the search is never worse than with that grid
alone).  The best designs of the fast objective
lie in valleys a cell of the first grid wide or less, where a peak of the
tail just stays in the band, often on the bound; from the first grid alone
the search missed them (Table I, ``K = 5289 N/m``: 1.97 x the brute force;
``D = 16.44 N s/m``, a valley 0.005 wide in ``log k``: 1.17 x with one start
of a grid as fine as the first).  Its result is compared in the tests
with a dense brute-force search evaluated by an independent library.

Why the force and not eq. (28) itself: eq. (28) is ``F_ref -> F_hat``, the
RFOB's estimate, which lags the force by ``g/(s + g)`` even with ideal
velocity and perfect identification.  Judged on ``F_hat`` the search chose,
on Table I with ``D_env`` 20-140 N s/m, designs whose force overshoots
85-330 % sampled (98 %, 170 %, 230 % at 20, 61.1, 140 N s/m); at
``D = 766 N s/m`` it settled in 0.36 s
where a design whose force settles in 0.2 ms sampled is admissible.  Judged
on the force those designs overshoot at most 2 % sampled and settle 4-1800
times sooner (README, "The force, not eq. (28) itself").  The zero ``-g`` is
``-alpha g / alpha``: unlike the paper's rules, which design the product
``alpha g`` only, the objective's choice depends on ``alpha``.

The settling time used in the search is computed from the partial-fraction
expansion of the step response (``y = 1 + sum r_i exp(p_i t)``): an upper
envelope gives the time after which the response is surely settled, a
backward scan (steps of 1/96 of the fastest oscillation period, at most
1/256 of that time) finds the last excursion, and the band crossing after
it is interpolated between 33 finer samples (:func:`optimise` checks its
result by a scan 16 times finer: a late hump narrower than a step can pass
between two samples).  Coinciding poles (``xi = 1``) are
split by ``1e-8`` in ``xi`` for this evaluation only (the error is far below
the 2 % band); the reported metrics of the chosen design are computed by the
exact state-space route elsewhere.
"""

from __future__ import annotations

import math


import numpy as np

from rfob_cli.loop.blockdiagram import designed_loop_poles
from rfob_cli.loop.constraints import BOUND_RTOL
from rfob_cli.loop.model import Env
from rfob_cli.loop.validation import LIMITS, ParameterError, limited
from rfob_cli.numerics import native
from rfob_cli.numerics.cubic import real_roots
from rfob_cli.records import frozen

__all__ = [
    "OBJECTIVES",
    "DEFAULT_OBJECTIVE",
    "DEFAULT_MIN_DAMPING",
    "Objective",
    "Candidates",
    "make_objective",
    "candidates",
    "evaluate",
    "optimise",
    "optimise_batch",
    "settling_times",
    "bandwidths",
    "least_damping",
    "loop_least_damping",
    "fast_settling_times",
    "force_model",
    "alpha_g_cubic",
    "metric_of",
]

OBJECTIVES = ("fast", "paper", "settling-time", "bandwidth")
DEFAULT_OBJECTIVE = "fast"
DEFAULT_MIN_DAMPING = 0.4
"""Damping floor of the loop with the velocity filter.  0.4 keeps the
overshoot of a dominant pair near 25 % at most, and it is the floor of the
reference case this objective was specified against."""

SETTLING_BAND = 0.02
_XI_SPLIT = 1e-8
_XI_MIN_DAMPING_ENV = 0.707  # Sec. IV-A: 0.707 <= xi <= 1
_TARGET_TIE = 1e-3  # "within 0.1 % of the target"
_BAND_MARGIN = 1e-3  # the search's band: 2 % x (1 - 0.1 %)


@frozen
class Objective:
    """What the free parameters are chosen for.

    Attributes
    ----------
    name : str
        One of :data:`OBJECTIVES`.
    min_damping : float
        Floor on the damping ratio of every complex pole pair of the loop
        with the velocity filter (``0 < min_damping < 1``).
    target : float or None
        Settling time [s] for ``settling-time``, bandwidth [rad/s] for
        ``bandwidth``; None otherwise.
    """

    name: str = DEFAULT_OBJECTIVE
    min_damping: float = DEFAULT_MIN_DAMPING
    target: float | None = None

    @property
    def unit(self) -> str:
        return {"settling-time": "s", "bandwidth": "rad/s"}.get(self.name, "")

    def describe(self) -> str:
        """One line for the design's choices."""
        floor = f"least damping of the loop with g_v >= {self.min_damping:g}"
        if self.name == "fast":
            return f"objective fast: smallest 2 % settling time of the force F = (1 + s/g) F_hat of eq. (28) with {floor}"
        if self.name == "settling-time":
            return (f"objective settling-time: 2 % settling time of the force F = (1 + s/g) F_hat of eq. (28) closest "
                    f"to {self.target:g} s with {floor}")
        if self.name == "bandwidth":
            return (f"objective bandwidth: -3 dB bandwidth of the force F = (1 + s/g) F_hat of eq. (28) closest to "
                    f"{self.target:g} rad/s with {floor}")
        if self.name == "max-damping":
            return ("no admissible design reaches the damping floor "
                    f"{self.min_damping:g} with g_v: the best-damped admissible design")
        return "objective paper: the rules of Sec. IV"


def make_objective(name: str = DEFAULT_OBJECTIVE, *, min_damping: float | None = None,
                   settling_time: float | None = None, bandwidth: float | None = None) -> Objective:
    """Validate an objective in one place.

    ``settling_time`` or ``bandwidth`` given without a name selects that
    objective.

    Raises
    ------
    ParameterError
        Unknown name, a floor outside ``(0, 1)``, a target that is not finite
        and > 0, both targets, or a target that does not match the name.

    Examples
    --------
    >>> from rfob_cli import make_objective
    >>> make_objective(settling_time=0.05)
    Objective(name='settling-time', min_damping=0.4, target=0.05)
    >>> make_objective('fast', min_damping=0.6).min_damping
    0.6
    """
    if settling_time is not None and bandwidth is not None:
        raise ParameterError("settling_time", "give --settling-time or --bandwidth, not both")
    if name not in OBJECTIVES:
        raise ParameterError("objective", f"must be one of {', '.join(OBJECTIVES)}, got {name!r}")
    target = None
    if settling_time is not None:
        target = limited("settling_time", settling_time)
        if name not in ("fast", "settling-time"):
            raise ParameterError("settling_time", f"is a target of the settling-time objective, not of {name!r}")
        name = "settling-time"
    elif bandwidth is not None:
        target = limited("bandwidth", bandwidth)
        if name not in ("fast", "bandwidth"):
            raise ParameterError("bandwidth", f"is a target of the bandwidth objective, not of {name!r}")
        name = "bandwidth"
    elif name in ("settling-time", "bandwidth"):
        raise ParameterError("objective", f"{name} needs its target (--{name} VALUE)")
    if min_damping is None:
        floor = DEFAULT_MIN_DAMPING
    else:
        floor = float(min_damping)
        if not (math.isfinite(floor) and 0.0 < floor < 1.0):
            raise ParameterError("min_damping", f"must be in (0, 1), got {min_damping!r}")
    if name == "paper" and min_damping is not None:
        raise ParameterError("min_damping", "applies to the fast, settling-time and bandwidth objectives, not paper")
    return Objective(name, floor, target)


# --------------------------------------------------------------------------
# the admissible set


@frozen
class Candidates:
    """A batch of the paper's designs (arrays of one length ``N``).

    ``ok`` marks the admissible ones; other fields are meaningless where it
    is False.  ``k``/``eta`` are NaN for the damping environment, ``gamma``
    for the stiff ones.
    """

    xi: np.ndarray
    wn: np.ndarray
    p: np.ndarray
    k: np.ndarray
    eta: np.ndarray
    gamma: np.ndarray
    alpha_g: np.ndarray
    c_f: np.ndarray
    ok: np.ndarray

    def take(self, idx) -> "Candidates":
        return Candidates(*(getattr(self, f)[idx] for f in self.__dataclass_fields__))

    @classmethod
    def joined(cls, parts) -> "Candidates":
        """The batches ``parts`` one after the other."""
        return cls(*(np.concatenate([getattr(c, f) for c in parts]) for f in cls.__dataclass_fields__))

    def put(self, idx, other: "Candidates") -> None:
        """Write ``other``'s designs into this batch at ``idx`` (the inverse of :meth:`take`)."""
        for f in self.__dataclass_fields__:
            getattr(self, f)[idx] = getattr(other, f)


def _in_range(alpha_g, c_f, alpha):
    # one range contract (issue 12): a design whose gains the other commands refuse is not admissible
    (c_lo, c_hi, _), (g_lo, g_hi, _) = LIMITS["c_f"], LIMITS["g_dob"]
    g = alpha_g / alpha
    return (c_f >= c_lo) & (c_f <= c_hi) & (alpha_g >= LIMITS["alpha_g"][0]) & (g >= g_lo) & (g <= g_hi)


def _stiff_candidates(inp, xi, k, kk=None, d=None) -> Candidates:
    m = inp.mass
    kk = inp.k_env if kk is None else kk
    d = (inp.d_env or 0.0) if d is None else d
    with np.errstate(all="ignore"):
        w0 = np.sqrt(kk / m)
        delta = d / np.sqrt(kk * m)
        psi = delta / (2.0 * xi)
        eta = (1.0 - k**2) / (2.0 * xi**2 * (1.0 - psi * k) * k**2)  # (36); (26) for D = 0
        wn = k * w0
        p = eta * xi * wn  # (24)/(33)
        alpha_g = (2.0 + eta) * xi * k * w0 - d / m  # (21)/(30)
        c_f = wn**2 * p / (alpha_g * kk)  # (22)/(31)
        half = inp.gv / 2.0
        ok = (np.isfinite(eta) & (eta > 0.0) & (xi > 0.0) & (xi <= 1.0) & (k > 0.0)
              & (alpha_g > 0.0) & (alpha_g <= half * (1.0 + BOUND_RTOL)) & np.isfinite(c_f) & (c_f > 0.0)
              & _in_range(alpha_g, c_f, inp.alpha))
    nan = np.full(np.shape(xi), np.nan)
    return Candidates(xi, wn, p, k, eta, nan, alpha_g, c_f, ok)


def _damping_candidates(inp, xi, gamma, d=None) -> Candidates:
    m, gv = inp.mass, inp.gv
    d = inp.d_env if d is None else d
    with np.errstate(all="ignore"):
        wn = gamma / (2.0 * xi) * (gv / 2.0 + d / m)
        alpha_g = gamma * gv / 2.0 - (1.0 - gamma) * d / m  # (14)
        c_f = wn**2 / (alpha_g * d)  # (15)
        g_low = 2.0 * d / (m * gv + 2.0 * d)
        ok = ((xi >= _XI_MIN_DAMPING_ENV * (1.0 - 1e-12)) & (xi <= 1.0) & (gamma > g_low) & (gamma <= 1.0)
              & (alpha_g > 0.0) & np.isfinite(c_f) & (c_f > 0.0) & _in_range(alpha_g, c_f, inp.alpha))
    nan = np.full(np.shape(xi), np.nan)
    return Candidates(xi, wn, nan, nan, nan, gamma, alpha_g, c_f, ok)


def candidates(inp, xi, second, *, k_env=None, d_env=None) -> Candidates:
    """The designs at ``(xi, k)`` (stiff environments) or ``(xi, gamma)`` (damping).

    ``k_env``/``d_env`` (arrays like ``xi``) replace the inputs' environment
    point by point (the sweep).
    """
    xi = np.asarray(xi, float)
    second = np.asarray(second, float)
    if inp.env is Env.DAMPING:
        return _damping_candidates(inp, xi, second, d_env)
    return _stiff_candidates(inp, xi, second, k_env, d_env)


def alpha_g_cubic(mass, xi, alpha_g, k_env, d_env):
    """Coefficients ``(c2, c1, c0)`` of the cubic in ``u = 1/k`` whose roots are the designs of
    the set with a given ``alpha g`` at ``xi``.

    ``alpha g + D/M = (2 + eta) xi k w0`` ((30), (21) for D = 0) with ``eta`` from (36) is
    ``u^3 - 2 A xi^2 u^2 + (4 xi^2 - 1 + 2 A xi^2 psi) u - 4 xi^2 psi = 0``, ``A = (alpha g +
    D/M)/(xi w0)``, ``psi = delta/(2 xi)``; arrays broadcast.
    """
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        w0 = np.sqrt(k_env / mass)
        psi = d_env / np.sqrt(k_env * mass) / (2.0 * xi)
        a = (alpha_g + d_env / mass) / (xi * w0)
        x2 = xi * xi
        return -2.0 * a * x2, 4.0 * x2 - 1.0 + 2.0 * a * x2 * psi, -4.0 * x2 * psi


_ON_BOUND = 1.0 - 1e-6  # alpha g of the seeds on (35), just inside it
_N_BOUND = 192  # their xi values
_SEED_WN_GV = 10.0  # on the branch psi k > 1, the seeds' w_n up to this many times g_v


def _bound_seeds(inp, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Designs on the bound (23)/(35), ``alpha g = g_v/2`` (just inside), at the log ``xi`` of
    ``xs``: every positive root ``k`` of the branch ``psi k < 1`` of (36) (where ``1 - psi k >
    0``), and those of the branch ``psi k > 1`` with ``w_n = k w0 <=`` :data:`_SEED_WN_GV` ``g_v``; in
    log coordinates, shape ``(N, 2)``, and for each whether it is on the branch ``psi k > 1`` (N,).

    The fast objective's optimum often uses all the bandwidth (35) allows, and there it can be
    narrower than the first grid's spacing: a dip of the settling time 2 % wide in ``xi`` along the
    bound (Table I, ``K = 5332 N/m``: 0.0119 s there, 0.0229 s from the grid alone).  The best of
    these seeds that meets the floor, on each branch, is one more start of the search.  The same on the other branch
    (0.35 kg motor, ``g_v = 2000 rad/s``, ``D = 15 N s/m``, ``K = 94.9071 N/m``: a dip 3.5 % wide in
    ``xi``, 6.31 ms there against 10.6 ms from the grid alone; the fast branch the grid finds at
    ``K <= 94.5 N/m`` goes on there, on the bound, up to ``K = 95.7 N/m``).  Where ``D/M >> g_v``
    the branch ``psi k > 1`` is a sliver: ``2 xi w_n + p = alpha g + D/M`` with ``0 < alpha g <=
    g_v/2`` and ``p`` about ``K/D`` there, a band of relative width about ``g_v M/(2 D)`` in ``k``
    (and ``w_n`` about ``D/(2 M)`` or more), narrower than the grid's spacing: its seeds on the
    bound are then the search's only way in.  They were once kept to ``w_n <= g_v/2``, which on that branch left it to
    the grid, and a random brute force (1000 plants and environments, ``tests/test_objective.py``)
    found the search 6046 to 141234 times slower than the best in 5 of them, whose fast designs have
    ``w_n`` of 1.75-6.35 ``g_v`` (0.078 kg, ``g_v = 1166 rad/s``, ``D = 227 N s/m``, ``K = 23.7
    N/m``: 14.0 s against 2.3 ms, ``w_n = 2.2e3 rad/s``, the sampled loop at ``Ts = 1e-4 s`` with
    a gain margin of 6.85 and a modulus margin of 0.85; its force overshoots 104 %, 83 % sampled:
    ``F = K x + D v`` of a fast motion into a strong damper, which the predicted step reports).  Up to
    ten times ``g_v``, a rule of the seeding, not a constraint (the grid still covers the branch):
    beyond it lie designs whose pair is far faster than the velocity the loop measures and than
    the drive's sampling resolves (Table I, ``D = 5e4 N s/m``: ``w_n = 1e6 rad/s``, the force
    overshooting 73700 %, the sampled loop unstable), and seeding them turned Table I's D sweep
    over 10..1e6 N s/m unrunnable from 1.6e4 N s/m and twice as slow.
    """
    xi = np.exp(xs)
    d = inp.d_env or 0.0
    c2, c1, c0 = alpha_g_cubic(inp.mass, xi, _ON_BOUND * inp.gv / 2.0, inp.k_env, d)
    u = real_roots(c2, c1, c0)
    psi = d / math.sqrt(inp.k_env * inp.mass) / (2.0 * xi)
    w0 = math.sqrt(inp.k_env / inp.mass)
    with np.errstate(divide="ignore", invalid="ignore"):
        # u = 1/k: psi k < 1 is psi < u, and w_n = w0/u <= c g_v is w0 <= u c g_v
        upper = psi[:, None] >= u
        k = np.where((u > 0.0) & (~upper | (w0 <= u * (_SEED_WN_GV * inp.gv))), 1.0 / u, np.nan)
    xk = np.stack([np.repeat(xs[:, None], 3, axis=1), np.log(k)], axis=-1).reshape(-1, 2)
    keep = np.isfinite(xk[:, 1])
    return xk[keep], upper.reshape(-1)[keep]


def _eta_roots(inp, xi: np.ndarray, eta: float) -> tuple[np.ndarray, np.ndarray]:
    """Every root ``k`` of (A3) at fixed ``eta`` (``u = 1/k`` form), flattened with its xi."""
    d = inp.d_env or 0.0
    delta = d / math.sqrt(inp.k_env * inp.mass)
    u = real_roots(0.0, -(1.0 + 2.0 * eta * xi**2), eta * xi * delta)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(u > 0.0, 1.0 / u, np.nan)
    xs = np.repeat(xi[:, None], 3, axis=1)
    good = np.isfinite(k)
    return xs[good], k[good]


# --------------------------------------------------------------------------
# metrics of eq. (28) and of its force, batched


def model_poles(inp, c: Candidates, *, k_env=None, d_env=None) -> tuple[np.ndarray, np.ndarray]:
    """Poles of eq. (28) (eq. (12) for damping), shape ``(N, n)``, and the
    numerator's ``s`` coefficient (numerator ``1 + z s`` at DC gain 1).

    ``xi`` is split from 1 by ``1e-8`` so that the partial fractions stay
    defined (evaluation only).  ``k_env``/``d_env`` (arrays like ``c.xi``)
    replace the inputs' environment point by point (the sweep), as in
    :func:`candidates`.
    """
    xi = np.minimum(c.xi, 1.0 - _XI_SPLIT)
    wd = c.wn * np.sqrt(1.0 - xi**2)
    pair = [-xi * c.wn + 1j * wd, -xi * c.wn - 1j * wd]
    if inp.env is Env.DAMPING:
        return np.stack(pair, axis=1), np.zeros(c.xi.shape)
    poles = np.stack([-c.p + 0j, *pair], axis=1)
    d = (inp.d_env or 0.0) if d_env is None else d_env
    z = d / (inp.k_env if k_env is None else k_env)
    return poles, np.broadcast_to(z, c.xi.shape).copy()


def force_model(inp, c: Candidates, *, k_env=None, d_env=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The designed loop's ``F_ref -> F``: the poles and ``z`` of :func:`model_poles` and ``w =
    1/g_RFOB = alpha/(alpha g)``, numerator ``(1 + z s)(1 + w s)`` at DC gain 1.

    Eq. (28) is ``F_ref -> F_hat``, the RFOB's estimate.  With ideal velocity
    and perfect identification the RFOB gives ``F_hat = g/(s + g) F`` exactly
    (``K_F I = M s v + F`` in Fig. 3), so the force on the environment is ``F
    = (1 + s/g) F_hat``: the same poles and a zero at ``-g``.  Where ``g`` is
    comparable to eq. (28)'s poles that zero is no detail: Table I with ``D =
    61.1 N s/m``, the design fastest by eq. (28) (2.1 ms, 16 % overshoot)
    gives a force that overshoots 253 % (170 % sampled).
    """
    poles, z = model_poles(inp, c, k_env=k_env, d_env=d_env)
    with np.errstate(divide="ignore"):
        w = inp.alpha / np.asarray(c.alpha_g, float)
    return poles, z, np.broadcast_to(w, z.shape).copy()


def _residues(poles: np.ndarray, z: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    n = poles.shape[1]
    diff = poles[:, :, None] - poles[:, None, :]
    diff[:, np.arange(n), np.arange(n)] = 1.0
    gain = np.prod(-poles, axis=1)
    num = 1.0 + z[:, None] * poles
    if w is not None:
        num = num * (1.0 + w[:, None] * poles)
    return gain[:, None] * num / (poles * np.prod(diff, axis=2))


def settling_times(poles: np.ndarray, z: np.ndarray, band: float = SETTLING_BAND,
                   w: np.ndarray | None = None, resolution: int = 1) -> np.ndarray:
    """2 % settling time [s] of ``H(s) = prod(-p) (1 + z s)(1 + w s) / prod(s - p)``, batched.

    Parameters
    ----------
    poles : ndarray, shape (N, n), complex
        Distinct poles in the open left half plane (conjugate pairs complete).
    z : ndarray, shape (N,)
        Numerator coefficient; ``H(0) = 1``.
    band : float
        Half-width of the settling band.
    w : ndarray, shape (N,), optional
        Second numerator coefficient (None: 0, eq. (28) itself; ``1/g`` for the force,
        :func:`force_model`).
    resolution : int, optional
        The scan's steps this many times finer (1: the search's, which the compiled twin runs;
        :func:`optimise` verifies its result with 16).

    Returns
    -------
    ndarray, shape (N,)
        The time after which ``|y - 1| <= band`` holds; ``inf`` where it
        could not be resolved (an oscillation of more than ~3000 periods).
    """
    n_c = poles.shape[0]
    out = np.full(n_c, np.inf)
    if n_c == 0:
        return out
    with np.errstate(all="ignore"):
        r = _residues(poles, z, w)
        sig = poles.real
        mag = np.abs(r)

        def err(idx, t):  # |y - 1| at times t (len(idx), m)
            e = np.einsum("in,inm->im", r[idx], np.exp(poles[idx][:, :, None] * t[:, None, :]))
            return np.abs(e.real)

        # time after which the envelope sum |r_i| exp(sigma_i t) <= band
        hi = np.log(np.maximum(mag.sum(axis=1), band) / band) / np.min(-sig, axis=1)
        lo = np.zeros(n_c)
        for _ in range(12):  # an upper bound is all the scan needs
            mid = 0.5 * (lo + hi)
            above = np.sum(mag * np.exp(sig * mid[:, None]), axis=1) > band
            lo = np.where(above, mid, lo)
            hi = np.where(above, hi, mid)
        t_up = hi
        w_max = np.max(np.abs(poles.imag), axis=1)
        # 96 samples a period: a sampled peak is within 1 - cos(pi/96) = 5e-4 of the true one
        dt = np.minimum(t_up / 256.0, np.where(w_max > 0, np.pi / (48.0 * w_max), np.inf)) / resolution
        ok = np.isfinite(t_up) & (t_up > 0) & np.isfinite(dt) & (dt > 0)
        active = np.flatnonzero(ok)
        t_out = np.full(n_c, np.nan)
        steps = np.arange(1, 33, dtype=float)
        start = t_up.copy()
        for _ in range(100 * resolution):
            if active.size == 0:
                break
            t = np.maximum(start[active, None] - dt[active, None] * steps[None, :], 0.0)
            outside = err(active, t) > band
            hit = outside.any(axis=1)
            first = np.argmax(outside, axis=1)
            found = active[hit]
            t_out[found] = t[hit, first[hit]]
            start[active] = t[:, -1]
            active = active[~hit & (t[:, -1] > 0.0)]
        done = np.flatnonzero(np.isfinite(t_out))
        # the end of the last excursion: 33 points in [t_out, t_out + dt], the band
        # crossing interpolated linearly between the last one outside and the next
        frac = np.linspace(0.0, 1.0, 33)
        t = t_out[done, None] + dt[done, None] * frac[None, :]
        e = err(done, t) - band
        outside = e > 0.0
        last = 33 - np.argmax(outside[:, ::-1], axis=1)  # first sample after the last outside one
        last = np.minimum(last, 32)
        rows = np.arange(done.size)
        e0, e1 = e[rows, last - 1], e[rows, last]
        frac_in = np.where(e0 != e1, e0 / (e0 - e1), 1.0)
        b = t[rows, last - 1] + np.clip(frac_in, 0.0, 1.0) * (t[rows, last] - t[rows, last - 1])
        # none outside (t_out within rounding of the band): t_out, as the C twin
        out[done] = np.where(outside.any(axis=1), b, t[:, 0])
    return out


def bandwidths(poles: np.ndarray, z: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    """-3 dB bandwidth [rad/s] of the same ``H``: the first frequency where
    ``|H(j w)|`` falls 3 dB below its DC value 1 (python-control's ``bandwidth``)."""
    z2 = np.zeros(poles.shape[0]) if w is None else w
    n_c = poles.shape[0]
    out = np.full(n_c, np.nan)
    if n_c == 0:
        return out
    gain = np.prod(-poles, axis=1)

    def mag2(idx, w):
        s = 1j * w
        h = gain[idx, None] * (1.0 + z[idx, None] * s) * (1.0 + z2[idx, None] * s) / np.prod(
            s[:, None, :] - poles[idx][:, :, None], axis=1)
        return np.abs(h) ** 2

    a = np.abs(poles)
    grid = np.geomspace(1e-3, 1e3, 241)
    w = np.min(a, axis=1)[:, None] * grid[None, :] * (np.max(a, axis=1) / np.min(a, axis=1))[:, None] ** (
        np.linspace(0.0, 1.0, grid.size)[None, :])
    level = 10.0 ** (-3.0 / 10.0)  # |H|^2 at -3 dB
    below = mag2(np.arange(n_c), w) < level
    has = below.any(axis=1)
    j = np.argmax(below, axis=1)
    idx = np.flatnonzero(has & (j > 0))
    lo, hi = w[idx, j[idx] - 1], w[idx, j[idx]]
    for _ in range(40):
        mid = np.sqrt(lo * hi)
        b = mag2(idx, mid[:, None])[:, 0] < level
        lo = np.where(b, lo, mid)
        hi = np.where(b, mid, hi)
    out[idx] = hi
    return out


def least_damping(poles: np.ndarray) -> np.ndarray:
    """Damping ratio of the least-damped complex pair per row (1 when all poles
    are real, negative when a pole is in the right half plane)."""
    mag = np.abs(poles)
    with np.errstate(all="ignore"):
        zeta = -poles.real / mag
    cplx = np.abs(poles.imag) > 1e-9 * np.maximum(mag, 1e-300)
    pair = np.where(cplx, zeta, 1.0).min(axis=1)
    unstable = (poles.real >= 0.0).any(axis=1)
    return np.where(unstable, np.minimum(pair, -1.0), pair)


def loop_least_damping(mass, thrust, gv, alpha, g, c_f, d_env, k_env) -> np.ndarray:
    """:func:`least_damping` of the designed loops with the velocity filter
    (:func:`rfob_cli.loop.blockdiagram.designed_loop_poles`, same arguments).

    Computed by the compiled kernel (:mod:`rfob_cli.numerics.native`) when it
    is there, else (and for any row whose QR iteration did not converge) by
    numpy's eigenvalues; the two agree to about 1e-11, or within the eigenvalue
    condition bound where a slow pair sits beside fast poles.
    """
    zeta = native.least_damping_gv(mass, thrust, gv, alpha, g, c_f, d_env, k_env,
                                   keep_x=bool(np.any(np.asarray(k_env) != 0.0)))
    if zeta is None:
        return least_damping(designed_loop_poles(mass, thrust, gv, alpha, g, c_f, d_env, k_env))
    redo = np.flatnonzero(np.isnan(zeta))
    if redo.size:
        pick = (lambda x: np.asarray(x).ravel()[redo] if np.size(x) > 1 else x)  # noqa: E731
        zeta[redo] = least_damping(designed_loop_poles(mass, thrust, gv, alpha, pick(g), pick(c_f),
                                                       pick(d_env), pick(k_env)))
    return zeta


def fast_settling_times(poles: np.ndarray, z: np.ndarray, band: float = SETTLING_BAND,
                        w: np.ndarray | None = None) -> np.ndarray:
    """:func:`settling_times` by the compiled kernel when it is there (the same
    algorithm step by step; equal to about 1e-15, 1e-10 where the poles nearly
    coincide and their residues cancel), else by numpy."""
    out = native.settling_times(poles, z, band, w)
    return settling_times(poles, z, band, w) if out is None else out


def evaluate(inp, c: Candidates, objective: Objective, band_margin: float = _BAND_MARGIN, *,
             k_env=None, d_env=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cost (lower is better, ``inf`` outside the set), the objective's metric
    and the least damping with the velocity filter, for a batch.

    The settling time is searched against the band ``2 % x (1 - band_margin)``
    (the metric returned is that one); :func:`rfob_cli.synthesis.sweep.sweep`
    solves its anchors with a wider margin so that the designs it interpolates
    between them stay inside the true band.  ``k_env``/``d_env`` (arrays like
    ``c.xi``, the environments ``c`` was computed at) replace the inputs'
    environment point by point, as in :func:`candidates`; each point's figures are
    the same to the bit as with its environment in ``inp``."""
    n = c.xi.size
    cost = np.full(n, np.inf)
    metric = np.full(n, np.nan)
    zeta = np.full(n, np.nan)
    idx = np.flatnonzero(c.ok)
    if idx.size == 0:
        return cost, metric, zeta
    sub = c.take(idx)
    kk = (inp.k_env or 0.0) if k_env is None else np.asarray(k_env, float)[idx]
    dd = (inp.d_env or 0.0) if d_env is None else np.asarray(d_env, float)[idx]
    zv = loop_least_damping(inp.mass, inp.thrust, inp.gv, inp.alpha, sub.alpha_g / inp.alpha, sub.c_f, dd, kk)
    zeta[idx] = zv
    keep = zv >= objective.min_damping
    poles, z, w = force_model(inp, sub, k_env=None if k_env is None else kk, d_env=None if d_env is None else dd)
    m = np.full(idx.size, np.nan)
    sel = np.flatnonzero(keep)
    if objective.name == "max-damping":
        pass
    elif objective.name == "bandwidth":
        m[sel] = bandwidths(poles[sel], z[sel], w[sel])
    else:
        # The best settling time sits where a peak of the tail touches the band; searched against a band
        # 0.1 % narrower, the chosen design's peaks stay inside the true 2 % band (the scan's 5e-4
        # error on an oscillation's peak is below that margin; a late hump between two samples is
        # what optimise checks for).
        m[sel] = fast_settling_times(poles[sel], z[sel], band=SETTLING_BAND * (1.0 - band_margin), w=w[sel])
    metric[idx] = m
    if objective.name == "max-damping":
        keep = zv > 0.0
    cc = _cost(objective, m, zv)
    cc = np.where(keep & np.isfinite(cc), cc, np.inf)
    cost[idx] = cc
    return cost, metric, zeta


def _cost(objective: Objective, metric, zeta):
    """Lower is better: the objective's cost of designs with figure ``metric`` and least damping with
    ``g_v`` ``zeta`` (arrays or floats; the floor and admissibility are :func:`evaluate`'s)."""
    with np.errstate(all="ignore"):
        if objective.name == "max-damping":
            return -zeta
        if objective.name == "fast":
            return metric
        miss = np.abs(np.log(metric / objective.target))
        # within 0.1 % of the target: the best damped (the bonus, below half the tolerance,
        # never lets a design outside it beat one inside)
        return np.maximum(miss, _TARGET_TIE) + 0.5 * _TARGET_TIE * (1.0 - np.clip(zeta, 0.0, 1.0))


# --------------------------------------------------------------------------
# the search


@frozen
class Optimum:
    """Result of :func:`optimise`: the chosen design's parameters and figures."""

    xi: float
    second: float  # k (stiff environments) or gamma (damping)
    cost: float
    metric: float  # settling time [s] or bandwidth [rad/s] of the force F = (1 + s/g) F_hat (force_model)
    least_damping: float  # with the velocity filter
    floor_met: bool  # False: no admissible design meets the floor; this is the best damped


def _bounds(inp):
    """Search box in log coordinates: (xi range, second range)."""
    if inp.env is Env.DAMPING:
        g_low = 2.0 * inp.d_env / (inp.mass * inp.gv + 2.0 * inp.d_env)
        return (_XI_MIN_DAMPING_ENV, 1.0), (max(g_low * (1.0 + 1e-9), 1e-12), 1.0)
    w0 = math.sqrt(inp.k_env / inp.mass)
    d_m = (inp.d_env or 0.0) / inp.mass
    rho = (inp.gv / 2.0 + d_m) / w0  # alpha g + D/M <= g_v/2 + D/M, in units of w0
    # alpha g / w0 + delta = (2 + eta) xi k >= 2 xi k and, for small k, ~ 1/(2 xi k)
    return (1e-3, 1.0), (0.25 / max(rho, 1e-12), 2.0 * rho / 1e-3)


_VERIFY_RESOLUTION = 16
_VERIFY_MARGIN_MAX = 1e-2
"""Band margins from this one up cover the scan's error (the sweep's 2 %): no verification."""
_VERIFY_RETRIES = 3


def optimise(inp, objective: Objective, start: tuple[float, float] | None = None,
             start_step: float = 0.05, tol: float = 1e-5, seeds: tuple = (),
             band_margin: float = _BAND_MARGIN) -> Optimum | None:
    """The admissible design best for ``objective``; None when the set is empty.

    The search (:func:`_search_steps`, whose docstring follows) evaluates settling times by a scan of
    ``t_up/256`` steps (:func:`settling_times`).  A late excursion of the force narrower than a
    step can pass between two samples, and a search that pushes a peak of the tail to the band
    finds exactly such designs (Table I, ``D = 78.546 N s/m``: 1.036 ms by the scan, 2.50 ms by
    python-control; the peak 2.0005 %, a hump of the near-cancelled pole pair at ``xi = 1``).
    So the result is checked by a scan 16 times finer against the 2 % band; where its true figure is
    later than the search's, the search is run again with the band margin 4 times wider (at most
    3 times), and where none passes, the design whose true figure is best is returned with that
    figure.  The figure returned is that check's, at the 2 % band.  Margins of
    :data:`_VERIFY_MARGIN_MAX` and more (the sweep's) are not checked: they are 30 times the error
    measured there, and the figure is the search's, at the band they narrow.
    """
    return _drive([_optimise_steps(inp, objective, start, start_step, tol, seeds, band_margin)], [inp], inp)[0]


def optimise_batch(base, objective: Objective, starts, *, k_env=None, d_env=None, seeds=None,
                   start_step: float = 0.05, tol: float = 1e-5,
                   band_margin: float = _BAND_MARGIN, verify: bool = True) -> list[Optimum | None]:
    """:func:`optimise` for many environments at once, the searches' evaluations in shared batches.

    Parameters
    ----------
    base : DesignInputs
        The inputs common to every search.
    objective : Objective
    starts : sequence
        Per search: ``(xi, k)`` (``(xi, gamma)`` for damping), a local search from there, or None,
        the global search.
    k_env, d_env : sequence of float, optional
        Per search, replacing ``base``'s environment (None: keep it).
    seeds : sequence of tuple, optional
        Per search, :func:`optimise`'s ``seeds`` (None: none).
    start_step, tol, band_margin : float
        As :func:`optimise`, for every search.
    verify : bool, optional
        False: no check of the results by the finer scan (the caller checks them, in one batch);
        each result is then the search's, its figure at the narrowed band.

    Returns
    -------
    list of Optimum or None
        ``[optimise(replace(base, k_env=k, d_env=d), objective, start, start_step, tol, seed,
        band_margin) for ...]`` to the bit: every search is the same generator as :func:`optimise`
        runs (:func:`_optimise_steps`), and each design's figures do not depend on the others in
        its batch (:func:`evaluate` with per-point environments).  The sweep solves its anchors and
        its refinement's rounds this way: a batch of a few thousand designs costs about a fifth of
        a few dozen batches of 49 each.
    """
    from dataclasses import replace

    n = len(starts)
    inputs = []
    for i in range(n):
        env = dict(**({} if k_env is None else {"k_env": float(k_env[i])}),
                   **({} if d_env is None else {"d_env": float(d_env[i])}))
        inputs.append(replace(base, **env) if env else base)
    searches = [_optimise_steps(inputs[i], objective, starts[i], start_step, tol,
                                () if seeds is None else seeds[i], band_margin, verify) for i in range(n)]
    return _drive(searches, inputs, base)


def _drive(searches, inputs, base) -> list:
    """Run the generator searches ``searches`` (at ``inputs``, which differ from ``base`` in their
    environment only) to their ends, and return what each returns.

    Each search yields a batch of designs to evaluate, ``(xi, second, objective, band_margin)``,
    and is sent :func:`evaluate`'s ``(cost, metric, zeta)`` of it at its own inputs.  The batches
    asked for at once with the same objective and margin are evaluated together, with per-point
    environments; a batch alone is evaluated at its own inputs (so :func:`optimise` is the search
    of one).
    """
    out: list = [None] * len(searches)
    asked: dict = {}

    def answer(i, value):
        try:
            asked[i] = searches[i].send(value)
        except StopIteration as done:
            asked.pop(i, None)
            out[i] = done.value

    for i in range(len(searches)):
        answer(i, None)
    while asked:
        groups: dict = {}
        for i, (_, _, obj, margin) in asked.items():
            groups.setdefault((obj.name, obj.min_damping, obj.target, margin), []).append(i)
        answers = {}
        for ids in groups.values():
            xs, ss, obj, margin = asked[ids[0]]
            if len(ids) == 1:
                inp = inputs[ids[0]]
                answers[ids[0]] = evaluate(inp, candidates(inp, xs, ss), obj, margin)
                continue
            parts = [(np.asarray(asked[i][0], float).ravel(), np.asarray(asked[i][1], float).ravel()) for i in ids]
            sizes = [p[0].size for p in parts]
            xs, ss = np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])
            # both environments point by point, as each search's own evaluation reads them (an
            # absent one is 0; the model of the environment ignores the term it has not)
            env = {name: np.repeat([float(getattr(inputs[i], name) or 0.0) for i in ids], sizes)
                   for name in ("k_env", "d_env")}
            cuts = np.cumsum(sizes)[:-1]
            figures = [np.split(f, cuts) for f in evaluate(base, candidates(base, xs, ss, **env), obj, margin, **env)]
            for q, i in enumerate(ids):
                answers[i] = (figures[0][q], figures[1][q], figures[2][q])
        for i, value in answers.items():
            answer(i, value)
    return out


def _optimise_steps(inp, objective: Objective, start, start_step, tol, seeds, band_margin, verify=True):
    """:func:`optimise` as a generator (:func:`_drive`): the search, then its check of the result
    (the search again with a wider band margin where the fine scan finds the force later)."""
    from dataclasses import replace

    found = yield from _search_steps(inp, objective, start, start_step, tol, seeds, band_margin)
    if not verify or objective.name not in ("fast", "settling-time") or band_margin >= _VERIFY_MARGIN_MAX:
        return found
    fallback = None
    for attempt in range(_VERIFY_RETRIES + 1):
        if found is None or not found.floor_met:
            return found if fallback is None else fallback
        poles, z, w = force_model(inp, candidates(inp, np.array([found.xi]), np.array([found.second])))
        true = float(settling_times(poles, z, SETTLING_BAND, w, resolution=_VERIFY_RESOLUTION)[0])
        checked = replace(found, metric=true, cost=float(_cost(objective, true, found.least_damping)))
        if true <= found.metric * (1.0 + 1e-3):  # no excursion beyond 2 % the search's scan missed
            return checked  # the figure at 2 %, not at the narrowed band
        if fallback is None or checked.cost < fallback.cost:
            fallback = checked  # its true figure
        if attempt < _VERIFY_RETRIES:
            band_margin *= 4.0
            found = yield from _search_steps(inp, objective, start, start_step, tol, seeds, band_margin)
    return fallback


def _search_steps(inp, objective: Objective, start: tuple[float, float] | None = None,
                  start_step: float = 0.05, tol: float = 1e-5, seeds: tuple = (),
                  band_margin: float = _BAND_MARGIN):
    """The admissible design best for ``objective``; None when the set is empty.

    ``inp.xi``, ``inp.eta`` and ``inp.gamma`` (when given) are held fixed.
    Where no admissible design meets the damping floor, the best-damped one
    is returned (``Optimum.floor_met`` False).  With ``start`` = ``(xi, k)``
    (``(xi, gamma)`` for damping) the search is local: the zoom alone, from
    that point with step ``start_step`` (in log coordinates);
    :func:`rfob_cli.synthesis.sweep.sweep` continues a solution from one
    environment to the next this way.  The zoom stops at a step of ``tol``
    in log coordinates.  ``seeds`` are designs ``(xi, k)`` (``(xi, gamma)``) added to the first
    grid, e.g. the paper's own design: the set can be a sliver no grid meets (``D/M >> g_v``
    makes ``0 < alpha g <= g_v/2`` a band of relative width ``g_v M / (2 D)`` in ``k``), and with
    it as a start the result is never worse than it.  ``band_margin``: as :func:`evaluate`.

    A generator (run by :func:`_drive`): it yields each batch of designs to evaluate, ``(xi,
    second, objective, band_margin)``, is sent :func:`evaluate`'s figures of it at ``inp``, and
    returns the Optimum or None.
    """
    (x_lo, x_hi), (s_lo, s_hi) = _bounds(inp)
    fixed_xi = inp.xi
    fixed_eta = inp.eta if inp.env is not Env.DAMPING else None
    fixed_gamma = inp.gamma if inp.env is Env.DAMPING else None
    state = {"obj": objective, "zeta": -np.inf, "at": None}

    def run(xs, ss):
        cost, metric, zeta = yield xs, ss, state["obj"], band_margin
        if np.isfinite(zeta).any():
            i = int(np.argmax(np.where(np.isnan(zeta), -np.inf, zeta)))  # np.nanargmax, without its checks
            if zeta[i] > state["zeta"]:
                state["zeta"], state["at"] = float(zeta[i]), (float(xs[i]), float(ss[i]))
        return cost, metric, zeta

    if fixed_eta is not None:
        found = yield from _optimise_fixed_eta(inp, fixed_eta, (x_lo, x_hi), run)
        if found is None and state["at"] is not None:
            state["obj"] = Objective("max-damping", objective.min_damping)
            found = yield from _optimise_fixed_eta(inp, fixed_eta, (x_lo, x_hi), run)
            if found is not None:
                m = metric_of(inp, np.array([found.xi]), np.array([found.second]), objective)
                found = Optimum(found.xi, found.second, found.cost, float(m[0]), found.least_damping, False)
        return found

    # two (or one) continuous parameters in log coordinates
    lo = np.log([x_lo, s_lo])
    hi = np.log([x_hi, s_hi])
    free = np.array([fixed_xi is None, fixed_gamma is None])
    fix = np.log([fixed_xi or 1.0, fixed_gamma or 1.0])
    if start is not None:
        centres = np.clip(np.where(free, np.log(start), fix), lo, hi)[None, :]
        cc, _, _ = yield from run(np.exp(centres[:, 0]), np.exp(centres[:, 1]))
        h = np.where(free, start_step, 0.0)
    else:
        def costs_of(pts):
            """The costs of designs ``pts`` (log coordinates), evaluated outside ``run`` (the
            best-damped record stays the grid's)."""
            return (yield np.exp(pts[:, 0]), np.exp(pts[:, 1]), state["obj"], band_margin)[0]

        def best_of(pts, c=None):
            """The best of designs ``pts`` meeting the floor and its cost (``c``: their costs, when
            known), or None."""
            if c is None:
                c = yield from costs_of(pts)
            if not np.isfinite(c).any():
                return None
            b = int(np.argmin(c))
            return pts[b], c[b]

        # the best design on the bound (35) meeting the floor, of each branch of (36), starts besides
        # the grid's (evaluated on their own: where none meets the floor the search is the grid's
        # alone; where they are the only designs meeting the floor, the search starts from them
        # instead of climbing the damping)
        on_bound = []
        if inp.env is not Env.DAMPING and free.all() and state["obj"].name != "max-damping":
            bu, upper = _bound_seeds(inp, np.linspace(lo[0], hi[0], _N_BOUND))
            box = (bu[:, 1] >= lo[1]) & (bu[:, 1] <= hi[1])  # in the search's box
            bu, upper = bu[box], upper[box]
            cb = yield from costs_of(bu)
            for branch in (~upper, upper):
                best = yield from best_of(bu[branch], cb[branch])
                if best is not None:
                    on_bound.append(best)
        uu = _coarse(inp, lo, hi, free, fix, 1)
        if seeds:
            uu = np.concatenate([uu, np.log(np.asarray(seeds, float).reshape(-1, 2))])
        cost, metric, zeta = yield from run(np.exp(uu[:, 0]), np.exp(uu[:, 1]))
        if not np.isfinite(zeta).any():
            # nothing admissible on the grid: a finer one before giving up (the set can be a sliver)
            uu = _coarse(inp, lo, hi, free, fix, 4)
            cost, metric, zeta = yield from run(np.exp(uu[:, 0]), np.exp(uu[:, 1]))
            if not np.isfinite(zeta).any() and not on_bound:
                return None
        n0 = (_N_XI if free[0] else 1, _N_SECOND if free[1] else 1)
        h = np.where(free, (hi - lo) / np.maximum(np.array(n0) - 1, 1), 0.0)
        finite = np.isfinite(cost)
        if not finite.any() and on_bound:
            # none on the grid meets the floor, designs on the bound do: the search starts there, the
            # first branch's seed as the grid's best (its finer grid around it), the other's a start
            # of its own (as where the grid meets the floor)
            first = on_bound.pop(0)
            uu, cost = first[0][None, :], np.array([first[1]])
        elif not finite.any():
            # admissible designs, none on the grid meets the floor: climb the
            # damping from the best-damped points; where that reaches the
            # floor (a sliver the grid missed) the objective resumes there
            damp = Objective("max-damping", objective.min_damping)
            zc = np.where(np.isfinite(zeta) & (zeta > 0), -zeta, np.inf)
            if not np.isfinite(zc).any():
                return None
            top = np.argsort(zc)[:3]
            state["obj"] = damp
            centres, zc_top = yield from _zoom(run, uu[top].copy(), zc[top], h.copy(), lo, hi, free, 1e-3)
            state["obj"] = objective
            cost_top, _, _ = yield from run(np.exp(centres[:, 0]), np.exp(centres[:, 1]))
            if np.isfinite(cost_top).any():
                uu, cost = centres, cost_top
            else:
                state["obj"] = damp
                uu, cost = centres, zc_top
            finite = np.isfinite(cost)
        centres, cc = _starts(uu, cost, h)
        for b in on_bound:
            centres, cc = np.vstack([centres, b[0]]), np.append(cc, b[1])
        if free.all() and state["obj"].name != "max-damping" and np.isfinite(cc).any():
            # the designs meeting the floor can fill a few cells of the first grid, and the best of
            # them lie in valleys a cell wide or less (where a peak of the tail just stays in the
            # band): a grid twice as fine in each parameter over their box, one cell around; its best
            # separated points are more starts (Table I, D = 16.44 N s/m: a valley 0.005 wide in
            # log k, 1.17 x the brute force with one start of a grid half as fine)
            meets = uu[np.isfinite(cost)]
            if meets.shape[0]:
                b_lo, b_hi = np.maximum(meets.min(axis=0) - h, lo), np.minimum(meets.max(axis=0) + h, hi)
                n_f = (_FINE * (_N_XI - 1) + 1, _FINE * (_N_SECOND - 1) + 1)
                grid = np.stack(np.meshgrid(np.linspace(b_lo[0], b_hi[0], n_f[0]),
                                            np.linspace(b_lo[1], b_hi[1], n_f[1]), indexing="ij"), axis=-1)
                pts = grid.reshape(-1, 2)
                c_f = yield from costs_of(pts)
                if np.isfinite(c_f).any():
                    starts, costs = _starts(pts, c_f, (b_hi - b_lo) / (np.array(n_f) - 1), _N_FINE_STARTS)
                    # and the best of its every _FINE-th point, the grid of the first grid's size (the same
                    # points to the bit): the start the search had before the finer grid, so that its
                    # result is never worse (each start is zoomed on its own); a better point of the
                    # finer grid near it would otherwise take its place among the separated starts
                    coarse = yield from best_of(grid[::_FINE, ::_FINE].reshape(-1, 2),
                                                c_f.reshape(n_f)[::_FINE, ::_FINE].reshape(-1))
                    if coarse is not None and not (starts == coarse[0]).all(axis=1).any():
                        starts, costs = np.vstack([starts, coarse[0]]), np.append(costs, coarse[1])
                    centres, cc = np.vstack([centres, starts]), np.append(cc, costs)
    centres, cc = yield from _zoom(run, centres, cc, h, lo, hi, free, tol)
    if not np.isfinite(cc).any() and state["obj"].name != "max-damping" and state["at"] is not None:
        state["obj"] = Objective("max-damping", objective.min_damping)
        centres = np.log(np.array([state["at"]]))
        cc, _, _ = yield from run(np.exp(centres[:, 0]), np.exp(centres[:, 1]))
        centres, cc = yield from _zoom(run, centres, cc, np.where(free, start_step, 0.0), lo, hi, free, tol)
    i = int(np.argmin(cc))
    if not np.isfinite(cc[i]):
        return None
    xs, ss = np.exp(centres[i, :1]), np.exp(centres[i, 1:])
    if fixed_xi is not None:
        xs = np.array([fixed_xi])
    if fixed_gamma is not None:
        ss = np.array([fixed_gamma])
    cost, metric, zeta = yield from run(xs, ss)
    if not np.isfinite(cost[0]):
        return None  # a fixed xi or gamma the box clipped (outside the set at this environment)
    if state["obj"].name == "max-damping":
        metric = metric_of(inp, xs, ss, objective)
    return Optimum(float(xs[0]), float(ss[0]), float(cost[0]), float(metric[0]), float(zeta[0]),
                   state["obj"].name != "max-damping")


def metric_of(inp, xs, ss, objective: Objective) -> np.ndarray:
    """The objective's figure (settling time or bandwidth of the force, :func:`force_model`) at given designs."""
    poles, z, w = force_model(inp, candidates(inp, xs, ss))
    return bandwidths(poles, z, w) if objective.name == "bandwidth" else fast_settling_times(poles, z, w=w)


_N_STARTS = 5
_FINE = 2  # the valleys' grid: this many times finer than the first grid in each parameter
_N_FINE_STARTS = 3  # and its starts


def _starts(uu, cost, h, most: int = _N_STARTS):
    """Up to ``most`` starting points for the zoom: the best grid point, then the best ones
    more than 3 grid steps (in either parameter) from every point already taken, so that separate
    basins of a multimodal objective each get a search."""
    order = np.argsort(cost)
    order = order[np.isfinite(cost[order])]
    reach = 3.0 * np.maximum(h, 1e-12)
    taken: list[int] = []
    for i in order:
        if all(np.any(np.abs(uu[i] - uu[j]) > reach) for j in taken):
            taken.append(int(i))
            if len(taken) == most:
                break
    return uu[taken].copy(), cost[taken].copy()


def _zoom(run, centres, cc, h, lo, hi, free, tol):
    """Zoom: a 7 x 7 grid (13 points when one parameter is fixed) of spacing
    ``h`` around each centre, then ``h / 2.5`` (the grid spans +-3h, so
    successive grids overlap), down to ``tol`` in log coordinates: a few
    large batches rather than many small ones.  A generator, as ``run`` (:func:`_search_steps`)."""
    n_start = centres.shape[0]
    steps = np.arange(-3.0, 4.0) if free.all() else np.arange(-6.0, 7.0)
    offsets = np.stack(np.meshgrid(steps if free[0] else [0.0], steps if free[1] else [0.0],
                                   indexing="ij"), axis=-1).reshape(-1, 2)
    rows = np.arange(n_start)
    while h.max() > tol:
        trial = np.minimum(np.maximum(centres[:, None, :] + offsets[None, :, :] * h, lo), hi)  # np.clip's values
        tc, _, _ = yield from run(np.exp(trial[..., 0].ravel()), np.exp(trial[..., 1].ravel()))
        tc = tc.reshape(n_start, -1)
        j = np.argmin(tc, axis=1)
        better = tc[rows, j] < cc
        centres = np.where(better[:, None], trial[rows, j], centres)
        cc = np.where(better, tc[rows, j], cc)
        h = h / 2.5
    return centres, cc


def _optimise_fixed_eta(inp, eta: float, xi_box, run):
    """``eta`` given: the free parameter is ``xi`` (none when it is given too), over every root k of
    (A3).  A generator, as ``run``."""
    if inp.xi is not None:
        xs, ks = _eta_roots(inp, np.array([inp.xi]), eta)
        return _best(xs, ks, *(yield from run(xs, ks)))
    x_lo, x_hi = xi_box
    grid = np.geomspace(x_lo, x_hi, 400)
    xs, ks = _eta_roots(inp, grid, eta)
    best = _best(xs, ks, *(yield from run(xs, ks)))
    if best is None:
        return None
    step = math.log(grid[1] / grid[0])
    u = math.log(best.xi)
    while step > 1e-8:
        trial = np.exp(u + step * np.array([-3.0, -2.0, -1.0, 1.0, 2.0, 3.0]))
        trial = trial[(trial >= x_lo) & (trial <= x_hi)]
        xs2, ks2 = _eta_roots(inp, trial, eta)
        cand = _best(xs2, ks2, *(yield from run(xs2, ks2)))
        if cand is not None and cand.cost < best.cost:
            best, u = cand, math.log(cand.xi)
        step /= 2.5
    return best


_N_XI, _N_SECOND = 24, 40


def _coarse(inp, lo, hi, free, fix, density: int) -> np.ndarray:
    """The first grid of the search, in log coordinates, shape ``(N, 2)``.

    For the stiff environments the ``k`` points of each ``xi`` cover where
    the set can be: ``1/(2 xi rho) < k < 1`` (``eta > 0`` with ``psi k <
    1``; small ``k`` makes ``alpha g`` grow as ``1/(2 xi k)``) and, with
    damping, ``2 xi/delta < k < rho/(2 xi)`` (``psi k > 1``).
    """
    nx = density * _N_XI if free[0] else 1
    ns = density * _N_SECOND if free[1] else 1
    xs = np.linspace(lo[0], hi[0], nx) if free[0] else np.array([fix[0]])
    if inp.env is Env.DAMPING or not free[1]:
        ss = np.linspace(lo[1], hi[1], ns) if free[1] else np.array([fix[1]])
        return np.stack(np.meshgrid(xs, ss, indexing="ij"), axis=-1).reshape(-1, 2)
    w0 = math.sqrt(inp.k_env / inp.mass)
    rho = (inp.gv / 2.0 + (inp.d_env or 0.0) / inp.mass) / w0
    delta = (inp.d_env or 0.0) / math.sqrt(inp.k_env * inp.mass)
    xi = np.exp(xs)
    parts = []
    k_lo = np.minimum(0.9 / (2.0 * xi * rho), 0.999)
    t = np.linspace(0.0, 1.0, ns)
    low = np.log(k_lo)[:, None] + t[None, :] * (math.log(0.9999) - np.log(k_lo))[:, None]
    parts.append(np.stack([np.repeat(xs[:, None], ns, 1), low], axis=-1).reshape(-1, 2))
    if delta > 0.0:
        a, b = 2.0 * xi / delta, rho / (2.0 * xi)
        has = a < b
        if has.any():
            up = np.log(a[has])[:, None] * 1.0 + t[None, :] * np.log(b[has] / a[has])[:, None]
            up = up[:, 1:]
            parts.append(np.stack([np.repeat(xs[has][:, None], up.shape[1], 1), up], axis=-1).reshape(-1, 2))
    return np.concatenate(parts)


def _best(xs, ss, cost, metric, zeta) -> Optimum | None:
    if xs.size == 0 or not np.isfinite(cost).any():
        return None
    i = int(np.argmin(cost))
    return Optimum(float(xs[i]), float(ss[i]), float(cost[i]), float(metric[i]), float(zeta[i]), cost[i] >= 0.0)

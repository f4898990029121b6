"""Design of the RFOB-based force loop, Sec. IV of the paper.

Only the product ``alpha g`` (``g = g_DOB = g_RFOB``) and ``C_f`` are
designed; ``alpha`` (the user's ``--alpha``, default 1 as in Fig. 8) splits
``alpha g`` into ``g`` and fixes the nominal mass ``M_mn = alpha M_m K_Fn /
K_F`` (with ``K_Fn = K_F``).  The RFOB is designed with perfect
identification, ``beta = alpha`` (docs/paper-notes.md, "Conventions").

Three environments, each with the paper's procedure:

* damping (IV-A, eqs. (11)-(16)): ``w_n = gamma/(2 xi) (g_v/2 + D/M)``,
  ``alpha g`` from (14), ``C_f`` from (15);
* stiff (IV-B, eqs. (17)-(27)): ``k`` from (26), ``w_n = k sqrt(K/M)``,
  ``p`` from (24), ``alpha g`` from (21), ``C_f`` from (22);
* stiff and damping (IV-C, eqs. (28)-(39), (A1)-(A7)): ``k`` a root of
  (A3) (Rule A) or of the equality form of (39) (Rule B), ``w_n =
  k sqrt(K/M)``, ``p``, ``alpha g``, ``C_f`` from (29)-(31).

Where the paper leaves a choice, the rule applied is recorded in
:attr:`Design.choices`.  Every constraint is evaluated exactly (e.g. (35),
not its approximation (37)).
"""

from __future__ import annotations

import math
from dataclasses import field, replace
from typing import Any, NamedTuple

import numpy as np

from rfob_cli.loop import constraints as cons
from rfob_cli.loop.blockdiagram import force_loop
from rfob_cli.loop.constraints import BOUND_RTOL, Constraint
from rfob_cli.numerics.cubic import real_roots
from rfob_cli.loop.polynomials import eq28_polynomial, routh_hurwitz, sorted_roots
from rfob_cli.loop.model import TABLE_I, Env, Loop
from rfob_cli.loop.validation import LIMITS, ParameterError, in_range, interval_text, limited, plant_and_environment
from rfob_cli.synthesis.objective import DEFAULT_OBJECTIVE, Objective, make_objective
from rfob_cli.records import frozen

DEFAULT_XI_DAMPING = 0.707
"""Damping design: xi at the lower end of the paper's 0.707 <= xi <= 1."""

DEFAULT_GAMMA = 1.0
"""Damping design: gamma = 1 puts alpha g on the bound (5), as Fig. 8."""

DEFAULT_ETA = 0.1
"""Stiff designs: eta* = 0.1, the paper's example of a small eta."""

XI_SEARCH_MIN = 1e-6
"""Smallest xi a design may have.  Below it the loop is an undamped
oscillator in all but name, and the design is reported infeasible (exit
code 1) with the g_v that would make ``xi = XI_SEARCH_MIN`` admissible."""

_XI_GRID = np.geomspace(XI_SEARCH_MIN, 1.0, 481)
_ETA_GRID = np.geomspace(1e-4, 1e4, 161)


@frozen
class DesignInputs:
    """Validated inputs of a design (SI units).

    ``d_env`` is None for the stiff environment and ``k_env`` is None for
    the damping environment: those models do not have that term.
    ``xi``, ``eta`` and ``gamma`` are None unless the user fixed them.
    """

    env: Env
    mass: float
    thrust: float
    gv: float
    d_env: float | None
    k_env: float | None
    alpha: float = 1.0
    xi: float | None = None
    eta: float | None = None
    gamma: float | None = None
    objective: Objective = Objective()


@frozen
class Choice:
    """A value the paper leaves free, and the rule that fixed it."""

    parameter: str
    value: float
    rule: str


@frozen
class Design:
    """Result of :func:`design`.

    Attributes
    ----------
    inputs : DesignInputs
        The validated inputs.
    feasible : bool
        True when a design meeting every constraint was found.
    loop : Loop or None
        The designed loop (``alpha g``, ``g_DOB = g_RFOB = alpha g / alpha``,
        ``beta = alpha``: perfect identification, ``C_f``); None when no
        design was found.
    xi, wn : float or None
        Damping ratio and natural frequency [rad/s] of the complex pair.
    k, p, eta : float or None
        ``k = w_n / sqrt(K/M)``, real pole ``p`` [rad/s], ``eta = p / (xi
        w_n)``; None for the damping environment.
    gamma : float or None
        Damping design's ``gamma``; None otherwise.
    poles : tuple of complex
        Closed-loop poles of eq. (28) (eq. (12) for damping) [rad/s].
    cancelled_poles : tuple of complex
        Modes of the full loop that cancel in ``F_ref -> F_load_hat``: one
        at ``-g`` (both observers), and ``0`` (position) for damping.
    stable : bool
        Routh-Hurwitz verdict on the characteristic polynomial.
    poles_with_velocity_filter : tuple of complex
        Poles of the full loop with the velocity filter ``g_v`` in it.
    stable_with_velocity_filter : bool
        Whether all of those lie in the open left half plane.
    least_damping_with_velocity_filter : float or None
        Damping ratio of the least-damped complex pair of those poles (1
        when all are real); the floor of the objective applies to it.
    choices : tuple of Choice
        Rules applied where the paper leaves a choice.
    constraints : tuple of Constraint
        (5), the environment's band, ``alpha <= beta`` and stability.
    reason : str or None
        Why no feasible design exists (when ``feasible`` is False).
    warnings : tuple of str
        Findings a designer should read (light damping, ...).
    """

    inputs: DesignInputs
    feasible: bool
    loop: Loop | None
    xi: float | None
    wn: float | None
    k: float | None
    p: float | None
    eta: float | None
    gamma: float | None
    poles: tuple[complex, ...]
    cancelled_poles: tuple[complex, ...]
    stable: bool
    poles_with_velocity_filter: tuple[complex, ...]
    stable_with_velocity_filter: bool
    least_damping_with_velocity_filter: float | None
    choices: tuple[Choice, ...]
    constraints: tuple[Constraint, ...]
    reason: str | None = None
    warnings: tuple[str, ...] = field(default_factory=tuple)

    @property
    def ok(self) -> bool:
        """A design meeting every constraint was found."""
        return self.feasible


# --------------------------------------------------------------------------
# inputs


def make_inputs(
    env: Env | str = TABLE_I.env,
    *,
    mass: float = TABLE_I.mass_kg,
    thrust: float = TABLE_I.thrust_n_per_a,
    gv: float = TABLE_I.g_v_rad_s,
    d_env: float = TABLE_I.d_env_n_s_per_m,
    k_env: float = TABLE_I.k_env_n_per_m,
    alpha: float = TABLE_I.alpha,
    xi: float | None = None,
    eta: float | None = None,
    gamma: float | None = None,
    objective: str = DEFAULT_OBJECTIVE,
    min_damping: float | None = None,
    settling_time: float | None = None,
    bandwidth: float | None = None,
) -> DesignInputs:
    """Validate design inputs (defaults: Table I, Fig. 7) in one place.

    ``objective`` (``fast``, ``paper``, ``settling-time``, ``bandwidth``),
    ``min_damping``, ``settling_time`` [s] and ``bandwidth`` [rad/s] choose
    the free parameters (:mod:`rfob_cli.synthesis.objective`).

    Raises
    ------
    ParameterError
        A value is zero, negative, NaN or infinite, ``xi`` is outside
        ``(0, 1]``, or a free parameter does not belong to ``env``.

    Examples
    --------
    >>> from rfob_cli import make_inputs
    >>> inp = make_inputs('stiff', mass=0.35, thrust=12, gv=2000, k_env=3e4)
    >>> inp.env.value, inp.d_env, inp.k_env
    ('stiff', None, 30000.0)
    """
    env, mass, thrust, gv, d, k = plant_and_environment(env, mass, thrust, gv, d_env, k_env)
    alpha = limited("alpha", alpha)
    if xi is not None:
        xi = in_range("xi", xi, 0.0, 1.0)
        if xi < XI_SEARCH_MIN:
            raise ParameterError(
                "xi", f"must be in [{XI_SEARCH_MIN:g}, 1] (below it the loop is an undamped oscillator), got {xi:g}"
            )
    if eta is not None:
        if env is Env.DAMPING:
            raise ParameterError("eta", "applies to the stiff environments only (eq. (24), (33))")
        eta = limited("eta", eta)
    if gamma is not None:
        if env is not Env.DAMPING:
            raise ParameterError("gamma", "applies to the damping environment only (Sec. IV-A)")
        gamma = limited("gamma", gamma)
    obj = make_objective(objective, min_damping=min_damping, settling_time=settling_time, bandwidth=bandwidth)
    return DesignInputs(env, mass, thrust, gv, d, k, alpha, xi, eta, gamma, obj)


# --------------------------------------------------------------------------
# the three procedures: each returns (alpha_g, c_f, xi, wn, k, p, eta, gamma, choices)


class _Core(NamedTuple):
    # internal: the numbers one procedure produced (a NamedTuple, cheaper to
    # define at import than a dataclass; never returned to users)
    alpha_g: float
    c_f: float
    xi: float
    wn: float
    k: float | None
    p: float | None
    eta: float | None
    gamma: float | None
    choices: tuple[Choice, ...]


def damping_design(mass: float, gv: float, d_env: float, xi: float, gamma: float) -> tuple[float, float, float]:
    """Damping environment, Sec. IV-A.

    Returns
    -------
    wn, alpha_g, c_f : float
        ``w_n = gamma/(2 xi) (g_v/2 + D/M)``, ``alpha g`` of eq. (14) and
        ``C_f`` of eq. (15).
    """
    wn = gamma / (2.0 * xi) * (gv / 2.0 + d_env / mass)
    alpha_g = damping_alpha_g(mass, gv, d_env, gamma)
    c_f = wn**2 / (alpha_g * d_env)  # (15)
    return wn, alpha_g, c_f


def damping_alpha_g(mass, gv, d_env, gamma):
    """(14), ``alpha g = 2 xi w_n - D/M``, with ``w_n`` substituted.

    ``gamma g_v/2 - (1 - gamma) D/M``: exact at ``gamma = 1`` (``alpha g =
    g_v/2``) even when ``D/M >> g_v``.
    """
    return gamma * gv / 2.0 - (1.0 - gamma) * d_env / mass


def gamma_lower_bound(mass: float, gv: float, d_env: float) -> float:
    """Sec. IV-A: ``gamma > 2 D / (M g_v + 2 D)`` keeps ``alpha g > 0``."""
    return 2.0 * d_env / (mass * gv + 2.0 * d_env)


def _damping(inp: DesignInputs) -> _Core:
    assert inp.d_env is not None
    choices = []
    xi = inp.xi
    if xi is None:
        xi = DEFAULT_XI_DAMPING
        choices.append(Choice("xi", xi, "default 0.707, the lower end of the paper's 0.707 <= xi <= 1"))
    else:
        choices.append(Choice("xi", xi, "given"))
    g_low = gamma_lower_bound(inp.mass, inp.gv, inp.d_env)
    gamma = inp.gamma
    if gamma is None:
        gamma = DEFAULT_GAMMA
        choices.append(Choice("gamma", gamma, "default 1: alpha*g on the bound (5), alpha*g = g_v/2 (Fig. 8)"))
    else:
        if not g_low < gamma <= 1.0:
            raise ParameterError(
                "gamma",
                f"must be in {interval_text(g_low, 1.0, False, True)} at these inputs "
                f"(2D/(M g_v + 2D) < gamma <= 1 keeps (16)), got {gamma:.6g}",
            )
        choices.append(Choice("gamma", gamma, "given"))
    if not damping_alpha_g(inp.mass, inp.gv, inp.d_env, gamma) > 0.0:
        # gamma within rounding of its lower bound: alpha g of (14) is lost.
        raise ParameterError(
            "gamma",
            f"{gamma:.17g} leaves alpha*g <= 0 (rounding at the lower bound {g_low:.17g}); "
            f"choose gamma in {interval_text(g_low, 1.0, False, True)} away from that bound",
        )
    wn, alpha_g, c_f = damping_design(inp.mass, inp.gv, inp.d_env, xi, gamma)
    return _Core(alpha_g, c_f, xi, wn, None, None, None, gamma, tuple(choices))


def stiff_design(mass: float, gv: float, k_env: float, xi: float, eta: float) -> tuple[float, float, float, float, float]:
    """Stiff environment, Sec. IV-B.

    Returns
    -------
    k, wn, p, alpha_g, c_f : float
        ``k`` of eq. (26), ``w_n = k sqrt(K/M)``, ``p`` of eq. (24),
        ``alpha g`` of eq. (21), ``C_f`` of eq. (22).
    """
    # numpy sqrt: the same function serves the scalar design and the sweep's arrays
    k = 1.0 / np.sqrt(1.0 + 2.0 * eta * xi**2)  # (26)
    wn = k * np.sqrt(k_env / mass)
    p = eta * xi * wn  # (24)
    alpha_g = 2.0 * xi * wn + p  # (21)
    c_f = wn**2 * p / (alpha_g * k_env)  # (22)
    return k, wn, p, alpha_g, c_f


def stiff_xi_max(mass: float, gv: float, k_env: float, eta: float) -> float:
    """Largest xi meeting (23) at a given eta (Sec. IV-B, the xi rule).

    ``xi^2 <= M g_v^2 / (4 K (2+eta)^2 - 2 eta M g_v^2)`` when the
    denominator is positive; otherwise any xi (returns ``inf``).
    """
    den = 4.0 * k_env * (2.0 + eta) ** 2 - 2.0 * eta * mass * gv**2
    if den <= 0.0:
        return math.inf
    return math.sqrt(mass * gv**2 / den)


def stiff_eta_interval(mass: float, gv: float, k_env: float, xi: float) -> tuple[float, float] | None:
    """Admissible eta > 0 at a given xi from the quadratic (27).

    ``eta^2 + (4 - 2R) eta + 4 - R/xi^2 <= 0`` with ``R = M g_v^2/(4K)``
    (docs/paper-notes.md, misprint 5).

    Returns
    -------
    (low, high) or None
        ``eta`` must satisfy ``low < eta <= high`` when ``low == 0`` (eta =
        0 gives p = 0) and ``low <= eta <= high`` otherwise; None when no
        eta > 0 exists.
    """
    r = mass * gv**2 / (4.0 * k_env)
    disc = (r - 2.0) ** 2 - 4.0 + r / xi**2
    if disc < 0.0:
        return None
    root = math.sqrt(disc)
    low, high = r - 2.0 - root, r - 2.0 + root
    if high <= 0.0:
        return None
    return max(low, 0.0), high


def _round_down_3sf(x: float) -> float:
    if x >= 1.0:
        return 1.0
    exponent = math.floor(math.log10(x)) - 2
    # Through a decimal string so that 0.477 prints as 0.477, not 0.47700000000000004.
    return float(f"{math.floor(x / 10.0**exponent)}e{exponent}")


def _stiff(inp: DesignInputs) -> _Core | str:
    assert inp.k_env is not None
    m, gv, kk = inp.mass, inp.gv, inp.k_env
    choices: list[Choice] = []
    xi, eta = inp.xi, inp.eta

    def xi_range_text(e: float) -> str:
        return interval_text(0.0, min(1.0, stiff_xi_max(m, gv, kk, e)), False, True)

    def eta_range_text(x: float) -> str:
        iv = stiff_eta_interval(m, gv, kk, x)
        if iv is None:
            return "none (no eta > 0 meets (23) at this xi)"
        return interval_text(iv[0], iv[1], iv[0] > 0.0, True)

    if xi is not None and eta is not None:
        if xi > stiff_xi_max(m, gv, kk, eta) * (1.0 + BOUND_RTOL):
            raise ParameterError(
                "xi",
                f"{xi:.6g} with --eta {eta:.6g} violates (23) alpha*g <= g_v/2: at eta = "
                f"{eta:.6g} xi must be in {xi_range_text(eta)}; at xi = {xi:.6g} eta must be in "
                f"{eta_range_text(xi)}",
            )
        choices += [Choice("xi", xi, "given"), Choice("eta", eta, "given")]
    elif eta is not None:
        xi_max = stiff_xi_max(m, gv, kk, eta)
        if xi_max < XI_SEARCH_MIN:
            return _too_stiff_reason(m, gv, kk, 0.0, eta)
        xi = 1.0 if xi_max >= 1.0 else _round_down_3sf(xi_max)
        choices += [
            Choice("eta", eta, "given"),
            Choice("xi", xi, _XI_RULE_STIFF),
        ]
    elif xi is not None:
        choices.append(Choice("xi", xi, "given"))
        if xi <= stiff_xi_max(m, gv, kk, DEFAULT_ETA) * (1.0 + BOUND_RTOL):
            eta = DEFAULT_ETA
            choices.append(Choice("eta", eta, _ETA_RULE_DEFAULT))
        else:
            iv = stiff_eta_interval(m, gv, kk, xi)
            if iv is None:
                raise ParameterError(
                    "xi",
                    f"no eta > 0 meets (23) at xi = {xi:.6g}; admissible xi at these inputs: "
                    f"{_stiff_xi_any_text(m, gv, kk)}",
                )
            eta = iv[0] if iv[0] > 0.0 else iv[1]
            choices.append(
                Choice(
                    "eta",
                    eta,
                    "Rule B: eta* = 0.1 violates (23) at this xi; eta on the bound of (27) "
                    "nearest k = 1 (alpha*g = g_v/2)",
                )
            )
    else:
        eta = DEFAULT_ETA
        xi_max = stiff_xi_max(m, gv, kk, eta)
        if xi_max < XI_SEARCH_MIN:
            return _too_stiff_reason(m, gv, kk, 0.0, eta)
        xi = 1.0 if xi_max >= 1.0 else _round_down_3sf(xi_max)
        choices += [Choice("eta", eta, _ETA_RULE_DEFAULT), Choice("xi", xi, _XI_RULE_STIFF)]
    k, wn, p, alpha_g, c_f = (float(v) for v in stiff_design(m, gv, kk, xi, eta))
    return _Core(alpha_g, c_f, xi, wn, k, p, eta, None, tuple(choices))


def _stiff_xi_any_text(m: float, gv: float, kk: float) -> str:
    # Paper's conditions i/ii: with R = M g_v^2 / (4K), eta > 0 exists for
    # any xi if R >= 4, for xi <= 1/sqrt(4-R) if 2 <= R < 4, and for
    # xi < sqrt(R)/2 if R < 2.
    r = m * gv**2 / (4.0 * kk)
    if r >= 4.0:
        return "(0, 1]"
    if r >= 2.0:
        return interval_text(0.0, min(1.0, 1.0 / math.sqrt(4.0 - r)), False, True)
    return interval_text(0.0, min(1.0, math.sqrt(r) / 2.0), False, r >= 4.0)


def _too_stiff_reason(m: float, gv: float, kk: float, d: float, eta: float) -> str:
    """Why no xi >= XI_SEARCH_MIN works, and the g_v that would admit one.

    With ``k ~ 1`` the band (23)/(35) needs ``(2 + eta) xi sqrt(K/M) - D/M
    <= g_v/2``; at ``xi = XI_SEARCH_MIN`` that is ``g_v >= 2 ((2 + eta)
    XI_SEARCH_MIN sqrt(K/M) - D/M)``.
    """
    w0 = math.sqrt(kk / m)
    eq = "(35)" if d > 0.0 else "(23)"
    need = 2.0 * ((2.0 + eta) * XI_SEARCH_MIN * w0 - d / m)
    hint = (
        f"about --gv {need:.3g} or more would admit xi = {XI_SEARCH_MIN:g}"
        if need > gv
        else "the band is met only by roots of the cubics that do not satisfy (34)"
    )
    return (
        f"no xi in [{XI_SEARCH_MIN:g}, 1] meets {eq} (0 < alpha*g <= g_v/2 = {gv / 2:.6g} rad/s) "
        f"with sqrt(K/M) = {w0:.6g} rad/s and D/M = {d / m:.6g} rad/s: the environment is too stiff "
        f"for this velocity filter; {hint}"
    )


_ETA_RULE_DEFAULT = "default eta* = 0.1, small to suppress the low-damping poles (Sec. IV-B/C)"
_XI_RULE_STIFF = (
    "largest xi <= 1 meeting (23) at this eta (Sec. IV-B xi rule), rounded down to 3 "
    "significant figures"
)


# --------------------------------------------------------------------------
# stiff and damping: vectorised candidates over xi


@frozen
class _SdEnv:
    mass: float
    gv: float
    d_env: float
    k_env: float

    @property
    def w0(self) -> float:
        return math.sqrt(self.k_env / self.mass)

    @property
    def delta(self) -> float:
        # delta = (D/M) / sqrt(K/M) = D / sqrt(K M), eq. (39)
        return self.d_env / math.sqrt(self.k_env * self.mass)

    @property
    def d_over_m(self) -> float:
        return self.d_env / self.mass

    @property
    def theta(self) -> float:
        # vartheta of eq. (39)
        return (self.gv / 2.0 + self.d_over_m) / self.w0

    @property
    def xi_minus(self) -> float:
        return self.d_over_m / (2.0 * self.w0)  # (37)

    @property
    def xi_plus(self) -> float:
        return (self.gv / 2.0 + self.d_over_m) / (2.0 * self.w0)  # (37)


def eta_of_k(k: np.ndarray, xi: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """eq. (36): ``eta = (1 - k^2) / (2 xi^2 (1 - psi k) k^2)``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return (1.0 - k**2) / (2.0 * xi**2 * (1.0 - psi * k) * k**2)


def _pick_k(
    e: _SdEnv, xi: np.ndarray, u_roots: np.ndarray, eta: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """From roots ``u = 1/k`` keep the admissible ones, pick k nearest 1.

    Admissible: ``k > 0``; stability (34); ``eta > 0`` (from (36) when
    ``eta`` is None); and (35) evaluated exactly.
    Returns ``(k, eta)`` arrays with NaN where no root is admissible.
    """
    xi_c = xi[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(u_roots > 0.0, 1.0 / u_roots, np.nan)
    psi = e.delta / (2.0 * xi_c)  # psi of eq. (33)
    eta_k = eta_of_k(k, xi_c, psi) if eta is None else np.broadcast_to(eta[:, None], k.shape)
    with np.errstate(invalid="ignore"):
        stable = ((k < 1.0) & (psi * k < 1.0)) | ((k > 1.0) & (psi * k > 1.0))  # (34)
        # (35) as 0 < alpha g <= g_v/2 with alpha g of (30): the same
        # tolerance as (5), however large D/M is.
        alpha_g = sd_alpha_g(eta_k, xi_c, k, e.w0, e.d_over_m)
        half = e.gv / 2.0
        ok = (
            stable
            & (eta_k > 0.0)
            & np.isfinite(eta_k)
            & (alpha_g > 0.0)
            & (alpha_g <= half + BOUND_RTOL * half)
        )
    dist = np.where(ok, np.abs(k - 1.0), np.inf)
    best = np.argmin(dist, axis=1)
    rows = np.arange(k.shape[0])
    found = np.isfinite(dist[rows, best])
    k_best = np.where(found, k[rows, best], np.nan)
    eta_best = np.where(found, eta_k[rows, best], np.nan)
    return k_best, eta_best


def rule_a_k(e: _SdEnv, xi: np.ndarray, eta: float) -> np.ndarray:
    """Rule A: ``k`` from (A3) at fixed ``eta = eta*``, nearest 1, admissible.

    (A3) ``2 eta xi^2 psi k^3 - (1 + 2 eta xi^2) k^2 + 1 = 0`` is solved in
    ``u = 1/k``: ``u^3 - (1 + 2 eta xi^2) u + eta xi delta = 0`` (monic,
    well conditioned as ``D -> 0``, where it gives (26)).
    """
    xi = np.atleast_1d(np.asarray(xi, float))
    u = real_roots(0.0, -(1.0 + 2.0 * eta * xi**2), eta * xi * e.delta)
    k, _ = _pick_k(e, xi, u, np.full(xi.shape, eta))
    return k


def rule_b_k(e: _SdEnv, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rule B: ``k`` with the upper bound of (35) met with equality (39).

    The first cubic of (39), ``4 xi^2 psi k^3 + (1 - 4 xi^2 - 2 xi psi
    vartheta) k^2 + 2 xi vartheta k - 1 = 0``, in ``u = 1/k``:
    ``u^3 - 2 xi vartheta u^2 - (1 - 4 xi^2 - delta vartheta) u - 2 xi delta
    = 0``.  ``eta`` follows from (36).  Returns ``(k, eta)``.
    """
    xi = np.atleast_1d(np.asarray(xi, float))
    u = real_roots(-2.0 * xi * e.theta, -(1.0 - 4.0 * xi**2 - e.delta * e.theta), -2.0 * xi * e.delta)
    return _pick_k(e, xi, u, None)


def _positive_real(roots) -> list[float]:
    r = np.atleast_1d(np.asarray(roots, dtype=complex))
    return [float(z.real) for z in r if abs(z.imag) <= 1e-9 * max(1.0, abs(z)) and z.real > 0]


def rule_a_boundaries(e: _SdEnv, eta: float) -> np.ndarray:
    """The xi at which Rule A's admissible set (at fixed ``eta``) can begin or end.

    A root ``k`` of (A3) ``eta xi delta k^3 - (1 + 2 eta xi^2) k^2 + 1 = 0``
    is admissible while ``0 < alpha g <= g_v/2`` (35), (34) and ``k > 0``
    hold; each changes only where

    * ``alpha g = (2 + eta) xi k sqrt(K/M) - D/M`` reaches ``g_v/2`` or 0,
      i.e. ``xi k = c``: substituted in (A3),
      ``xi^2 = c^2 (1 - eta delta c)/(1 - 2 eta c^2)``;
    * the stability boundary of (34), ``k = 1`` or ``psi k = 1``: both at
      ``xi = delta/2``;
    * two real roots merge (the discriminant ``-4 b^3 - 27 a^2`` of the
      cubic vanishes): ``4 (1 + 2 eta t)^3 = 27 eta^2 delta^2 t``, ``t = xi^2``.

    Between consecutive boundaries admissibility is constant, so an
    admissible window, however narrow, contains the midpoint of two of them.
    """
    out = [e.delta / 2.0]
    for c in ((e.gv / 2.0 + e.d_over_m) / ((2.0 + eta) * e.w0), e.d_over_m / ((2.0 + eta) * e.w0)):
        den = 1.0 - 2.0 * eta * c * c
        if den != 0.0:
            t = c * c * (1.0 - eta * e.delta * c) / den
            if t > 0:
                out.append(math.sqrt(t))
    # 4 (1 + 2 eta t)^3 - 27 eta^2 delta^2 t = 0, a cubic in t
    poly = 4.0 * np.array([8.0 * eta**3, 12.0 * eta**2, 6.0 * eta, 1.0]) - np.array([0.0, 0.0, 27.0 * eta**2 * e.delta**2, 0.0])
    out += [math.sqrt(t) for t in _positive_real(np.roots(poly))]
    return np.array(out)


def rule_b_boundaries(e: _SdEnv) -> np.ndarray:
    """The xi at which Rule B's admissible set can begin or end (as :func:`rule_a_boundaries`).

    Rule B meets (35)'s upper bound by construction; ``eta`` of (36) changes
    sign at ``k = 1`` and (34) at ``k = 1`` or ``psi k = 1``: the cubic of
    (39) has the root ``u = 1`` at ``xi = vartheta/2`` and ``xi = delta/2``,
    and ``psi k = 1`` at ``xi = delta/2``; roots merge where its
    discriminant, a polynomial in xi, vanishes.
    """
    # coefficients in xi, highest power first (np.poly* : numpy.polynomial costs start-up time)
    pm, pa = np.polymul, np.polyadd
    a, b = np.array([1.0]), np.array([-2.0 * e.theta, 0.0])
    c = np.array([4.0, 0.0, -(1.0 - e.delta * e.theta)])
    d = np.array([-2.0 * e.delta, 0.0])
    terms = [18.0 * pm(pm(pm(a, b), c), d), -4.0 * pm(pm(pm(b, b), b), d), pm(pm(b, b), pm(c, c)),
             -4.0 * pm(a, pm(pm(c, c), c)), -27.0 * pm(pm(a, a), pm(d, d))]
    disc = np.array([0.0])
    for t in terms:
        disc = pa(disc, t)
    disc = np.trim_zeros(disc, "f")
    out = [e.theta / 2.0, e.delta / 2.0] + (_positive_real(np.roots(disc)) if disc.size > 1 else [])
    return np.array(out)


def _xi_points(boundaries) -> np.ndarray:
    """The xi search grid and the midpoints between consecutive points of grid and boundaries.

    The boundaries themselves are left out: admissibility can fail exactly on
    one (e.g. ``k = 1`` at ``xi = delta/2``, outside (34)), and such an isolated
    point is no gap in the admissible set a user can act on.
    """
    b = np.asarray(boundaries, dtype=float) if boundaries is not None else np.zeros(0)
    b = b[np.isfinite(b) & (b > XI_SEARCH_MIN) & (b < 1.0)]
    pts = np.sort(np.concatenate([_XI_GRID, b]))
    pts = pts[np.r_[True, pts[1:] > pts[:-1]]]
    return np.sort(np.concatenate([_XI_GRID, np.sqrt(pts[1:] * pts[:-1])]))


def _largest_admissible_xi(ok_at, boundaries=None) -> float | None:
    """Largest xi in [XI_SEARCH_MIN, 1] with ``ok_at(xi)``: the grid and the set's boundary
    equations (``boundaries``, with midpoints), then bisection."""
    grid = _xi_points(boundaries)
    mask = ok_at(grid)
    if not mask.any():
        return None
    i = int(np.flatnonzero(mask)[-1])
    if i == grid.size - 1:
        return 1.0
    lo, hi = float(grid[i]), float(grid[i + 1])
    # Batched bisection: 64 sub-intervals a pass (one vectorised solve each),
    # until the bracket is below 1e-12 relative (about 6 passes), or until both
    # ends round down to the same 3 significant figures: the end the full
    # bisection would find lies in [lo, hi), so it rounds to that value too, and
    # where that value is admissible it is the answer (1 or 2 passes).
    tried_rounded = False
    while hi - lo > 1e-12 * hi:
        if not tried_rounded and (rounded := _round_down_3sf(lo)) == _round_down_3sf(hi):
            tried_rounded = True
            if ok_at(np.array([rounded]))[0]:
                return rounded
        points = np.linspace(lo, hi, 65)
        inside = ok_at(points[1:-1])
        last = int(np.flatnonzero(inside)[-1]) + 1 if inside.any() else 0
        lo, hi = float(points[last]), float(points[last + 1])
    rounded = _round_down_3sf(lo)
    return rounded if ok_at(np.array([rounded]))[0] else lo


def _intervals_text(ok_at, grid: np.ndarray) -> str:
    """Admissible set of a parameter, as interval text.

    Scanned on ``grid``; each edge is refined by bisection against the
    neighbouring grid point, so the interval ends are accurate to ~1e-6
    relative (a set narrower than the grid spacing can be missed).
    """
    mask = ok_at(grid)
    if not mask.any():
        return "none"

    def edge(inside: float, outside: float) -> float:
        for _ in range(40):
            mid = 0.5 * (inside + outside)
            if ok_at(np.array([mid]))[0]:
                inside = mid
            else:
                outside = mid
        return inside

    parts = []
    idx = np.flatnonzero(mask)
    runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
    for run in runs[:4]:
        i, j = int(run[0]), int(run[-1])
        hi = grid[j] if j == grid.size - 1 else edge(grid[j], grid[j + 1])
        if i == 0:
            parts.append(f"(0, {hi:.6g}]")
        else:
            parts.append(f"[{edge(grid[i], grid[i - 1]):.6g}, {hi:.6g}]")
    return " U ".join(parts) + (" U ..." if len(runs) > 4 else "")


def _stiff_damping(inp: DesignInputs) -> _Core | str:
    assert inp.d_env is not None and inp.k_env is not None
    e = _SdEnv(inp.mass, inp.gv, inp.d_env, inp.k_env)
    xi, eta = inp.xi, inp.eta

    def ok_a(eta_value: float):
        return lambda x: np.isfinite(rule_a_k(e, x, eta_value))

    def xi_b_a(eta_value: float) -> np.ndarray:  # the xi points of Rule A at this eta (error messages)
        return _xi_points(rule_a_boundaries(e, eta_value))


    def ok_b(x):
        return np.isfinite(rule_b_k(e, x)[0])

    def ok_any(x):
        return ok_a(DEFAULT_ETA)(x) | ok_b(x)

    rule_a_text = "Rule A: eta fixed, k the root of (A3) nearest 1 meeting (34) and (35)"
    rule_b_text = (
        "Rule B: (35) upper bound met with equality (alpha*g = g_v/2), k the root of (39) "
        "nearest 1 meeting (34), eta from (36)"
    )
    xi_rule_a = "largest xi <= 1 meeting (35) exactly under Rule A, rounded down to 3 significant figures"
    xi_rule_b = "largest xi <= 1 meeting (35) under Rule B, rounded down to 3 significant figures"
    choices: list[Choice] = []

    if xi is not None and eta is not None:
        k = rule_a_k(e, np.array([xi]), eta)[0]
        if not np.isfinite(k):
            raise ParameterError(
                "xi",
                f"{xi:.6g} with --eta {eta:.6g} has no root k of (A3) meeting (34) and (35); "
                f"at eta = {eta:.6g} xi must be in {_intervals_text(ok_a(eta), xi_b_a(eta))}; at xi = "
                f"{xi:.6g} eta must be in "
                f"{_intervals_text(lambda g: np.isfinite(np.array([rule_a_k(e, np.array([xi]), v)[0] for v in g])), _ETA_GRID)}",
            )
        choices += [Choice("xi", xi, "given"), Choice("eta", eta, "given"), Choice("k", float(k), rule_a_text)]
    elif eta is not None:
        xi = _largest_admissible_xi(ok_a(eta), rule_a_boundaries(e, eta))
        if xi is None:
            def eta_ok(g):
                return np.array([ok_a(v)(xi_b_a(v)).any() for v in g])

            raise ParameterError(
                "eta",
                f"no xi in (0, 1] meets (35) at eta = {eta:.6g}; eta values for which some xi does: "
                f"{_intervals_text(eta_ok, _ETA_GRID)}",
            )
        k = rule_a_k(e, np.array([xi]), eta)[0]
        choices += [Choice("eta", eta, "given"), Choice("xi", xi, xi_rule_a), Choice("k", float(k), rule_a_text)]
    elif xi is not None:
        choices.append(Choice("xi", xi, "given"))
        k = rule_a_k(e, np.array([xi]), DEFAULT_ETA)[0]
        if np.isfinite(k):
            eta = DEFAULT_ETA
            choices += [Choice("eta", eta, _ETA_RULE_DEFAULT), Choice("k", float(k), rule_a_text)]
        else:
            kb, eb = rule_b_k(e, np.array([xi]))
            if not np.isfinite(kb[0]):
                raise ParameterError(
                    "xi",
                    f"no eta > 0 meets (35) at xi = {xi:.6g}; admissible xi at these inputs: "
                    f"{_intervals_text(ok_any, _xi_points(np.concatenate([rule_a_boundaries(e, DEFAULT_ETA), rule_b_boundaries(e)])))}",
                )
            k, eta = float(kb[0]), float(eb[0])
            choices += [Choice("eta", eta, "eta* = 0.1 violates (35) at this xi; " + rule_b_text),
                        Choice("k", k, rule_b_text)]
    else:
        # The paper's two branches (Sec. IV-C): xi+ < 1 -> Rule A with eta*;
        # xi+ >= 1 -> xi = 1 and Rule B.  Each falls back on the other.
        attempts = [("A", None), ("B", None)] if e.xi_plus < 1.0 else [("B", 1.0), ("B", None), ("A", None)]
        found = None
        for rule, fixed_xi in attempts:
            if rule == "A":
                x = _largest_admissible_xi(ok_a(DEFAULT_ETA), rule_a_boundaries(e, DEFAULT_ETA))
                if x is not None:
                    found = (x, DEFAULT_ETA, rule_a_k(e, np.array([x]), DEFAULT_ETA)[0], xi_rule_a, rule_a_text)
                    break
            else:
                x = fixed_xi if fixed_xi is not None and ok_b(np.array([fixed_xi]))[0] else None
                if fixed_xi is None:
                    x = _largest_admissible_xi(ok_b, rule_b_boundaries(e))
                if x is not None:
                    kb, eb = rule_b_k(e, np.array([x]))
                    why = "xi = 1 (Sec. IV-C, branch xi+ >= 1)" if fixed_xi else xi_rule_b
                    found = (x, float(eb[0]), float(kb[0]), why, rule_b_text)
                    break
        if found is None:
            return _too_stiff_reason(e.mass, e.gv, e.k_env, e.d_env, DEFAULT_ETA)
        xi, eta, k, xi_why, k_why = found
        eta_why = _ETA_RULE_DEFAULT if k_why is rule_a_text else "from (36) under " + k_why
        choices += [Choice("xi", xi, xi_why), Choice("eta", eta, eta_why), Choice("k", float(k), k_why)]

    wn, p, alpha_g, c_f = (float(v) for v in stiff_damping_design(e.mass, e.d_env, e.k_env, xi, k, eta))
    return _Core(alpha_g, c_f, xi, wn, float(k), p, float(eta), None, tuple(choices))


def stiff_damping_design(
    mass: float, d_env: float, k_env: float, xi: float, k: float, eta: float
) -> tuple[float, float, float, float]:
    """Stiff and damping environment, Sec. IV-C, given ``xi``, ``k``, ``eta``.

    Returns
    -------
    wn, p, alpha_g, c_f : float
        ``w_n = k sqrt(K/M)``; ``p = eta xi w_n``, which is (29) for the
        ``k`` that solves (36) at this ``eta`` (eq. (33); computed this way
        because (29) cancels catastrophically as ``k -> 1``); ``alpha g`` of
        (30), ``2 xi w_n + p - D/M``; ``C_f`` of (31).  The tests check that
        (29) gives the same ``p``.
    """
    w0 = np.sqrt(k_env / mass)  # numpy: serves the sweep's arrays too
    wn = k * w0
    p = eta * xi * wn  # (33), = (29)
    alpha_g = sd_alpha_g(eta, xi, k, w0, d_env / mass)  # (30)
    c_f = wn**2 * p / (alpha_g * k_env)  # (31)
    return wn, p, alpha_g, c_f


def sd_alpha_g(eta, xi, k, w0, d_over_m):
    """eq. (30), ``alpha g = 2 xi w_n + p - D/M = (2 + eta) xi k sqrt(K/M) - D/M``.

    One expression for the search and the final design, so that the
    admissibility test and the reported (5) see the same rounding (with
    ``D/M >> g_v`` the difference cancels most digits).
    """
    return (2.0 + eta) * xi * k * w0 - d_over_m


# --------------------------------------------------------------------------
# by an objective


def _paper(inp: DesignInputs) -> _Core | str:
    if inp.env is Env.DAMPING:
        return _damping(inp)
    if inp.env is Env.STIFF:
        return _stiff(inp)
    return _stiff_damping(inp)


def paper_seed(inp: DesignInputs) -> tuple:
    """The paper's design as a start of the objective's search: ``((xi, k),)`` (``((xi, gamma),)``),
    or ``()`` where the paper's rules find none (or a given parameter makes them raise)."""
    if inp.eta is not None and inp.env is not Env.DAMPING:
        return ()  # the fixed-eta search takes every root of (A3) itself
    try:
        core = _paper(inp)
    except ParameterError:
        return ()
    if isinstance(core, str):
        return ()
    return ((core.xi, core.gamma if inp.env is Env.DAMPING else core.k),)


def _by_objective(inp: DesignInputs) -> _Core | str:
    """The admissible design best for ``inp.objective`` (``xi``/``eta``/``gamma`` held when given).

    Where no admissible design reaches the damping floor, the best-damped
    one is taken (and said).  Where the set is empty, the paper's procedure
    gives the reason (or, for a given ``xi``/``eta``/``gamma``, raises with
    the admissible range).
    """
    from rfob_cli.synthesis import objective as ob

    obj = inp.objective
    found = ob.optimise(inp, obj, seeds=paper_seed(inp))
    rule = obj.describe() if found is None or found.floor_met else \
        Objective("max-damping", obj.min_damping).describe()
    if found is None:
        return _paper(inp)  # raises or explains why the set is empty
    c = ob.candidates(inp, np.array([found.xi]), np.array([found.second]))
    given = {"xi": inp.xi, "eta": inp.eta, "gamma": inp.gamma}

    def choice(name: str, value: float, why: str) -> Choice:
        return Choice(name, value, "given" if given.get(name) is not None else why)

    xi = float(c.xi[0])
    if inp.env is Env.DAMPING:
        gamma = float(c.gamma[0])
        choices = (choice("xi", xi, rule), choice("gamma", gamma, rule))
        return _Core(float(c.alpha_g[0]), float(c.c_f[0]), xi, float(c.wn[0]), None, None, None, gamma, choices)
    k, eta = float(c.k[0]), float(c.eta[0])
    choices = (choice("xi", xi, rule), choice("k", k, rule),
               choice("eta", eta, "from (36) at the chosen xi and k" if inp.eta is None else "given"))
    return _Core(float(c.alpha_g[0]), float(c.c_f[0]), xi, float(c.wn[0]), k, float(c.p[0]), eta, None, choices)


def _performance_warnings(inp: DesignInputs, core: _Core, least_damping: float) -> list[str]:
    """The design's eq. (28) settling time against the admissible best (objective fast, nothing fixed)."""
    from rfob_cli.synthesis import objective as ob

    out = []
    obj = inp.objective
    if obj.name != "paper" and least_damping < obj.min_damping * (1.0 - 1e-6):
        out.append(f"no admissible design reaches the damping floor {obj.min_damping:g} with the velocity filter "
                   f"(--min-damping): the best-damped one is chosen, least damping {least_damping:.3g}")
    xs, ss = np.array([core.xi]), np.array([core.k if core.gamma is None else core.gamma])
    if obj.name in ("settling-time", "bandwidth"):
        got = float(ob.metric_of(inp, xs, ss, obj)[0])
        if not abs(got / obj.target - 1.0) <= 0.01:
            what = "settling time" if obj.name == "settling-time" else "bandwidth"
            out.append(f"the target {what} {obj.target:g} {obj.unit} is not reached: the closest admissible design "
                       f"(least damping >= {obj.min_damping:g} with g_v) has {got:.4g} {obj.unit}")
        return out
    if obj.name == "fast" and inp.xi is None and inp.eta is None and inp.gamma is None:
        return out
    free = replace(inp, xi=None, eta=None, gamma=None, objective=Objective("fast", obj.min_damping))
    best = ob.optimise(free, free.objective)
    if best is None:
        return out
    mine = float(ob.metric_of(inp, xs, ss, free.objective)[0])
    if mine > 2.0 * best.metric:
        poles, _ = ob.model_poles(inp, ob.candidates(inp, xs, ss))
        slow = float(np.min(-poles.real))
        out.append(
            f"slow: its force settles in {mine:.3g} s (dominant pole at {-slow:.3g} rad/s); the admissible best "
            f"settles in {best.metric:.3g} s (--objective fast, least damping >= {obj.min_damping:g} with g_v)"
        )
    return out


# --------------------------------------------------------------------------
# assembly


def design(inputs: DesignInputs | None = None, /, **options: Any) -> Design:
    """Design ``alpha g``, ``g``, ``M_mn`` and ``C_f`` for the environment (Sec. IV).

    Parameters
    ----------
    inputs : DesignInputs, optional
        From :func:`make_inputs`; or give its keywords (``env``, ``mass``,
        ``thrust``, ``gv``, ``d_env``, ``k_env``, ``alpha``, ``xi``,
        ``eta``, ``gamma``; defaults: Table I, :data:`TABLE_I`).

    Returns
    -------
    Design
        ``feasible`` False (with ``reason``) when no design meets the
        constraints at these inputs.

    Raises
    ------
    ParameterError
        A user-given ``xi``, ``eta`` or ``gamma`` makes the design
        infeasible; the message states the admissible range.

    Examples
    --------
    The stiff-and-damping reference case of docs/paper-notes.md:

    >>> from rfob_cli import design
    >>> d = design(xi=0.4, eta=0.1)
    >>> round(d.loop.alpha_g_rad_s, 2), round(d.loop.c_f_per_kg, 4), round(d.k, 5)
    (342.9, 2.2901, 0.98734)
    """
    if inputs is None:
        inputs = make_inputs(**options)
    elif options:
        raise TypeError("design: give the inputs or their keywords, not both")
    inp = inputs
    core: _Core | str = _paper(inp) if inp.objective.name == "paper" else _by_objective(inp)
    if isinstance(core, str):
        return _infeasible(inp, core)

    d = inp.d_env or 0.0
    k_env = inp.k_env or 0.0
    coeffs = eq28_polynomial(inp.mass, core.alpha_g, core.c_f, d, k_env)
    poles = sorted_roots(coeffs)
    routh = routh_hurwitz(coeffs)
    g = core.alpha_g / inp.alpha

    findings = [cons.dob_bandwidth(core.alpha_g, inp.gv)]
    if inp.env is Env.DAMPING:
        findings.append(cons.damping_band(2.0 * core.xi * core.wn, inp.mass, d, inp.gv))
    elif inp.env is Env.STIFF:
        assert core.p is not None
        findings.append(cons.stiff_band(2.0 * core.xi * core.wn + core.p, inp.gv))
    else:
        assert core.eta is not None and core.k is not None
        w0 = math.sqrt(k_env / inp.mass)
        findings.append(
            cons.stiff_damping_band((2.0 + core.eta) * core.xi * core.k * w0, inp.mass, d, inp.gv)
        )
    findings.append(cons.identification(inp.alpha, inp.alpha))
    findings.append(cons.stability(float(np.max(poles.real)), routh.stable, "eq. (28)"))

    loop = Loop(env=inp.env, mass_kg=inp.mass, thrust_n_per_a=inp.thrust, g_v_rad_s=inp.gv,
                d_env_n_s_per_m=d, k_env_n_per_m=k_env, alpha=inp.alpha, beta=inp.alpha,
                g_dob_rad_s=g, g_rfob_rad_s=g, c_f_per_kg=core.c_f)
    poles_gv = force_loop(loop).poles()
    stable_gv = bool(np.all(poles_gv.real < 0.0))
    cancelled = (complex(-g),) + ((0j,) if inp.env is Env.DAMPING else ())

    warnings = []
    if inp.env is Env.DAMPING and core.xi < DEFAULT_XI_DAMPING:
        warnings.append(
            f"xi = {core.xi:.3g} is below the paper's 0.707 <= xi <= 1 for the damping design (Sec. IV-A)"
        )
    if core.xi < 0.1:
        warnings.append(f"xi = {core.xi:.3g}: the complex pole pair is very lightly damped")
    # one range contract (issue 12): a design the other commands would refuse is not a design
    outside = []
    for name, value in (("c_f", core.c_f), ("alpha_g", core.alpha_g), ("g_dob", g)):
        low, high, unit = LIMITS[name]
        if not low <= value <= high:
            outside.append(f"{name} = {value:.6g} {unit} is outside [{low:g}, {high:g}], the range rfob's "
                           "numerics are tested on and every command accepts")
    from rfob_cli.synthesis.objective import least_damping

    zeta_gv = float(least_damping(poles_gv[np.newaxis, :])[0])  # 1 with no complex pair
    if stable_gv and zeta_gv < 0.8 * core.xi and inp.objective.name == "paper":
        warnings.append(
            f"with the velocity filter g_v = {inp.gv:g} rad/s in the loop the least-damped pole pair has "
            f"xi = {zeta_gv:.3g} (designed {core.xi:.3g}): expect more overshoot than eq. (28) predicts"
        )
    if not stable_gv:
        warnings.append(
            f"with the velocity filter g_v = {inp.gv:g} rad/s in the loop the design is unstable "
            "(eq. (28) assumes ideal velocity)"
        )
    warnings += _performance_warnings(inp, core, zeta_gv)
    feasible = all(c.ok for c in findings) and not outside
    reason = None
    if not all(c.ok for c in findings):
        reason = "constraints not met: " + ", ".join(c.id for c in findings if not c.ok)
    elif outside:
        reason = "; ".join(outside)
    return Design(
        inputs=inp,
        feasible=feasible,
        loop=loop,
        xi=core.xi,
        wn=core.wn,
        k=core.k,
        p=core.p,
        eta=core.eta,
        gamma=core.gamma,
        poles=tuple(complex(z) for z in poles),
        cancelled_poles=cancelled,
        stable=routh.stable,
        poles_with_velocity_filter=tuple(complex(z) for z in poles_gv),
        stable_with_velocity_filter=stable_gv,
        least_damping_with_velocity_filter=zeta_gv,
        choices=core.choices,
        constraints=tuple(findings),
        reason=reason,
        warnings=tuple(warnings),
    )


def _infeasible(inp: DesignInputs, reason: str) -> Design:
    return Design(
        inputs=inp,
        feasible=False,
        loop=None,
        xi=None,
        wn=None,
        k=None,
        p=None,
        eta=None,
        gamma=None,
        poles=(),
        cancelled_poles=(),
        stable=False,
        poles_with_velocity_filter=(),
        stable_with_velocity_filter=False,
        least_damping_with_velocity_filter=None,
        choices=(),
        constraints=(),
        reason=reason,
    )

"""Check a given design against the paper's constraints (``rfob check-bounds``).

Unlike :func:`rfob_cli.synthesis.rules.design`, nothing is designed here: the user
gives ``alpha g`` (or ``alpha`` and ``g_DOB``), ``g_RFOB``, ``C_f`` and
``beta``, and every constraint is evaluated for that loop:

* (5) on ``alpha g_DOB``;
* the environment's band (16), (23) or (35), evaluated on the designed
  model eq. (28) with this ``alpha g_DOB`` and ``C_f``: its poles are
  factored as ``(s + p)(s^2 + 2 xi w_n s + w_n^2)`` and the band's middle
  term ``2 xi w_n (+ p)`` is formed from them;
* ``alpha <= beta`` (Sec. III);
* stability of the loop *as given* (eq. (7)-(8): ``g_DOB != g_RFOB`` and
  ``alpha != beta`` allowed): Routh-Hurwitz on its characteristic
  polynomial; the poles reported are the eigenvalues of the loop assembled
  block by block (:mod:`rfob_cli.loop.blockdiagram`).

Plant convention (docs/paper-notes.md): ``K_Fn = K_F_hat = K_F``, so ``M_mn = alpha
M_m`` and ``M_hat = M_mn / beta``.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from rfob_cli.analysis.sampled import continuous_margins, sampled_loop
from rfob_cli.loop import constraints as cons
from rfob_cli.loop.blockdiagram import force_loop
from rfob_cli.loop.constraints import Constraint
from rfob_cli.loop.model import TABLE_I, Env, Loop
from rfob_cli.loop.validation import plant_and_environment
from rfob_cli.loop.polynomials import eq8_polynomial, eq28_polynomial, routh_hurwitz, sorted_roots
from rfob_cli.loop.validation import ParameterError, invalid, limited
from rfob_cli.records import frozen


@frozen
class BoundsCheck:
    """Result of :func:`check_bounds`: the paper's checks on a given loop.

    Attributes
    ----------
    loop : Loop
        The loop checked.
    feasible : bool
        True when every check passes (the ``ok`` of the JSON document).
    xi, wn, k, p, eta : float or None
        Those of the loop's poles written as ``(s + p)(s^2 + 2 xi w_n s +
        w_n^2)`` when the loop is eq. (28) (``alpha == beta`` and ``g_DOB
        == g_RFOB``), None otherwise.
    poles : tuple of complex
        Eigenvalues of the loop as given (ideal velocity), assembled block
        by block [rad/s].
    stable : bool
        Routh-Hurwitz on eq. (8) (eq. (28) when it applies), and no pole
        within rounding of the imaginary axis.
    poles_with_velocity_filter, stable_with_velocity_filter
        The same loop with the pseudo-derivative ``g_v`` in it.
    constraints : tuple of Constraint
        (5), the environment's band, ``alpha <= beta`` and stability.
    reason : str or None
        The failed checks, when not ``feasible``.
    warnings : tuple of str
        Findings worth reading.
    implementation_checks : tuple of Constraint
        The loop as the drive runs it: ``stability_gv`` (the continuous loop
        with the velocity filter) and ``stability_sampled`` (the sampled
        loop of :func:`rfob_cli.analysis.sampled.sampled_loop`, value its
        spectral radius, stable below 1).
    required : tuple of str
        The checks whose failure makes the result not ``feasible`` (default
        all: the paper's and the implementation's).
    sampled : SampledLoop
        The sampled loop (poles, damping, margins at the plant input).
    margins_continuous : Margins
        Margins of the continuous loop with ``g_v``, at the plant input.
    """

    loop: Loop
    feasible: bool
    xi: float | None
    wn: float | None
    k: float | None
    p: float | None
    eta: float | None
    poles: tuple[complex, ...]
    stable: bool
    poles_with_velocity_filter: tuple[complex, ...]
    stable_with_velocity_filter: bool
    constraints: tuple[Constraint, ...]
    reason: str | None
    warnings: tuple[str, ...]
    implementation_checks: tuple[Constraint, ...] = ()
    required: tuple[str, ...] = ()
    sampled: Any = None
    margins_continuous: Any = None

    @property
    def ok(self) -> bool:
        """Every check passes."""
        return self.feasible


def make_check_inputs(
    env: Env | str = TABLE_I.env,
    *,
    mass: float = TABLE_I.mass_kg,
    thrust: float = TABLE_I.thrust_n_per_a,
    gv: float = TABLE_I.g_v_rad_s,
    d_env: float = TABLE_I.d_env_n_s_per_m,
    k_env: float = TABLE_I.k_env_n_per_m,
    c_f: float | None = None,
    alpha_g: float | None = None,
    alpha: float | None = None,
    g_dob: float | None = None,
    g_rfob: float | None = None,
    beta: float | None = None,
) -> Loop:
    """Validate and complete a loop given by its gains (``rfob check-bounds``).

    ``alpha g`` comes from ``alpha_g``, or from ``alpha * g_dob``; given
    ``alpha_g`` alone, ``alpha`` defaults to 1.  ``g_rfob`` defaults to
    ``g_dob`` and ``beta`` to ``alpha`` (perfect identification).

    Raises
    ------
    ParameterError
        Missing, contradictory or out-of-range values.

    Examples
    --------
    >>> from rfob_cli.analysis.check import make_check_inputs
    >>> loop = make_check_inputs(alpha_g=342.9, c_f=2.2901)
    >>> loop.g_dob_rad_s, loop.beta, loop.d_env_n_s_per_m
    (342.9, 1.0, 2.0)
    """
    env, mass, thrust, gv, d, k = plant_and_environment(env, mass, thrust, gv, d_env, k_env)
    if c_f is None:
        raise ParameterError("c_f", "is required: the force gain C_f [1/kg] of the design to check")
    c_f = limited("c_f", c_f)
    if alpha is not None:
        alpha = limited("alpha", alpha)
    if g_dob is not None:
        g_dob = limited("g_dob", g_dob)
    if alpha_g is not None:
        alpha_g = limited("alpha_g", alpha_g)
        if g_dob is not None and alpha is not None:
            if not math.isclose(alpha * g_dob, alpha_g, rel_tol=1e-9):
                raise ParameterError(
                    "alpha_g",
                    f"{alpha_g:g} contradicts --alpha {alpha:g} x --g-dob {g_dob:g} = {alpha * g_dob:g}; "
                    "give --alpha-g, or --alpha with --g-dob",
                )
        elif g_dob is not None:
            alpha = alpha_g / g_dob
        else:
            alpha = 1.0 if alpha is None else alpha
            g_dob = alpha_g / alpha
    elif g_dob is None:
        raise ParameterError("alpha_g", "is required: give --alpha-g, or --alpha with --g-dob")
    alpha = 1.0 if alpha is None else alpha
    g_rfob = g_dob if g_rfob is None else limited("g_rfob", g_rfob)
    beta = alpha if beta is None else limited("beta", beta)
    return Loop(env=env, mass_kg=mass, thrust_n_per_a=thrust, g_v_rad_s=gv,
                d_env_n_s_per_m=0.0 if d is None else d, k_env_n_per_m=0.0 if k is None else k,
                alpha=alpha, beta=beta, g_dob_rad_s=g_dob, g_rfob_rad_s=g_rfob, c_f_per_kg=c_f)


def factor_cubic_poles(poles: np.ndarray) -> tuple[float, float, float]:
    """Write three poles as ``(s + p)(s^2 + 2 xi w_n s + w_n^2)``.

    With a complex pair, ``p`` is minus the real pole.  With three real
    poles, ``p`` is the one nearest the origin (the paper's slow real pole)
    and the other two form the pair (``xi >= 1``).

    Returns
    -------
    p, xi, wn : float
    """
    poles = np.asarray(poles)
    real_idx = int(np.argmin(np.abs(poles.imag)))
    if np.all(np.abs(poles.imag) <= 1e-12 * np.max(np.abs(poles))):
        real_idx = int(np.argmin(np.abs(poles.real)))
    p = -float(poles[real_idx].real)
    pair = np.delete(poles, real_idx)
    xi, wn = factor_pair(pair)
    return p, xi, wn


def factor_pair(pair: np.ndarray) -> tuple[float, float]:
    """``xi`` and ``w_n`` of ``(s - r1)(s - r2) = s^2 + 2 xi w_n s + w_n^2``."""
    two_xi_wn = -float(np.sum(pair).real)
    wn2 = float(np.prod(pair).real)
    wn = math.sqrt(wn2) if wn2 > 0 else math.nan
    return (two_xi_wn / (2.0 * wn) if wn > 0 else math.nan), wn


def check(loop: Loop | None = None, /, *, require=None, **gains: Any) -> BoundsCheck:
    """Check a loop against the paper's constraints and as implemented (``rfob check-bounds``).

    Parameters
    ----------
    loop : Loop, optional
        The loop; or give the keywords of :func:`make_check_inputs`.
    require : sequence of str, optional
        The checks that decide ``feasible`` (:func:`check_bounds`); default all.

    Examples
    --------
    The paper's Fig. 11(b) design fails (5) and is unstable:

    >>> from rfob_cli import check
    >>> r = check(mass=3.02, alpha=2, g_dob=500, c_f=1.25)
    >>> r.feasible, r.reason
    (False, 'failed: 5, 35, stability, stability_gv, stability_sampled')
    """
    if loop is None:
        loop = make_check_inputs(**gains)
    elif gains:
        raise TypeError("check: give the loop or its gains, not both")
    return check_bounds(loop, require)


PAPER_CHECKS = ("5", "band", "alpha<=beta", "stability")
"""The paper's checks; ``band`` names the environment's (16), (23) or (35)."""
IMPLEMENTATION_CHECKS = ("stability_gv", "stability_sampled")
"""The loop as implemented: continuous with ``g_v``, and sampled (Ts, discretisation, delay)."""
CHECKS = PAPER_CHECKS + IMPLEMENTATION_CHECKS


def check_bounds(loop: Loop, require=None) -> BoundsCheck:
    """Evaluate (5), (16)/(23)/(35), ``alpha <= beta`` and stability, and the implemented loop.

    Parameters
    ----------
    loop : Loop
        From :func:`make_check_inputs` or a design's ``loop``.
    require : sequence of str, optional
        Which checks (:data:`CHECKS`; ``band`` for the environment's (16),
        (23) or (35)) decide ``feasible``; default all.  Every check is
        evaluated and reported whatever this says.

    Returns
    -------
    BoundsCheck
        ``feasible`` is True when every check passes.
    """
    inp = _Short.of(loop)
    d, k_env = inp.d_env, inp.k_env
    # The designed model eq. (28), for the environment's band.
    model_poles = sorted_roots(eq28_polynomial(inp.mass, inp.alpha_g, inp.c_f, d, k_env))
    if inp.env is Env.DAMPING:
        xi, wn = factor_pair(model_poles)
        p = k = eta = None
        band = cons.damping_band(2.0 * xi * wn, inp.mass, d, inp.gv)
    else:
        p, xi, wn = factor_cubic_poles(model_poles)
        w0 = math.sqrt(k_env / inp.mass)
        k = wn / w0
        # xi = 0 (a pole pair on the imaginary axis): eta is undefined.
        eta = p / (xi * wn) if xi * wn != 0.0 else math.nan
        if inp.env is Env.STIFF:
            band = cons.stiff_band(2.0 * xi * wn + p, inp.gv)
        else:
            band = cons.stiff_damping_band((2.0 + eta) * xi * k * w0, inp.mass, d, inp.gv)

    is_eq28 = inp.alpha == inp.beta and inp.g_dob == inp.g_rfob
    if is_eq28:
        # eq. (8) is eq. (28) x (s + g): Routh on the cubic itself, whose
        # coefficients are exact (the quartic's product loses digits).
        coeffs = eq28_polynomial(inp.mass, inp.alpha_g, inp.c_f, d, k_env)
    else:
        coeffs = eq8_polynomial(loop)
    routh = routh_hurwitz(coeffs)
    poles = force_loop(loop, ideal_velocity=True).poles()
    scale = float(np.max(np.abs(poles)))
    # A pole on the axis to within rounding is not stability, whatever sign
    # the last Routh entry came out with.
    stable = routh.stable and float(np.max(poles.real)) < -1e-9 * scale
    findings = (
        cons.dob_bandwidth(inp.alpha_g, inp.gv),
        band,
        cons.identification(inp.alpha, inp.beta),
        cons.stability(float(np.max(poles.real)), stable, "eq. (8), the loop as given"),
    )
    poles_gv = force_loop(loop).poles()
    stable_gv = bool(np.all(poles_gv.real < 0.0))
    sampled = sampled_loop(loop)
    impl = (
        replace(cons.stability(float(np.max(poles_gv.real)), stable_gv, "with the velocity filter g_v"),
                id="stability_gv"),
        cons.evaluate("stability_sampled",
                      f"stable, the sampled loop (Ts = {loop.sample_time_s:g} s, delay {loop.delay_samples}, "
                      "ZOH plant); value its spectral radius", sampled.spectral_radius, upper=1.0,
                      upper_inclusive=False, unit=""),
    )
    if require is None:
        required = CHECKS
    else:
        required = tuple(require)
        unknown = [r for r in required if r not in CHECKS]
        if unknown or not required:
            invalid("require", ",".join(required), "a comma list of " + ", ".join(CHECKS))
    warnings = []
    if stable and not stable_gv:
        warnings.append(
            f"stable with ideal velocity, but unstable with the velocity filter g_v = {inp.gv:g} rad/s"
        )
    failed = [c.id for c in (*findings, *impl) if not c.ok
              and (c.id if c.id not in ("16", "23", "35") else "band") in required]
    if not sampled.stable and "stability_sampled" not in required:
        warnings.append(f"the sampled loop (Ts = {loop.sample_time_s:g} s, delay {loop.delay_samples}) "
                        f"is unstable: spectral radius {sampled.spectral_radius:.6g}")
    return BoundsCheck(
        loop=loop,
        feasible=not failed,
        xi=xi if is_eq28 else None,
        wn=wn if is_eq28 else None,
        k=k if is_eq28 else None,
        p=p if is_eq28 else None,
        eta=eta if is_eq28 else None,
        poles=tuple(complex(z) for z in poles),
        stable=stable,
        poles_with_velocity_filter=tuple(complex(z) for z in poles_gv),
        stable_with_velocity_filter=stable_gv,
        constraints=findings,
        reason=("failed: " + ", ".join(failed)) if failed else None,
        warnings=tuple(warnings),
        implementation_checks=impl,
        required=required,
        sampled=sampled,
        margins_continuous=continuous_margins(loop),
    )


@frozen
class _Short:
    # the loop under the short names of the paper's formulas
    env: Env
    mass: float
    gv: float
    d_env: float
    k_env: float
    alpha: float
    beta: float
    g_dob: float
    g_rfob: float
    c_f: float
    alpha_g: float

    @classmethod
    def of(cls, loop: Loop) -> "_Short":
        return cls(loop.env, loop.mass_kg, loop.g_v_rad_s, loop.d_env_n_s_per_m, loop.k_env_n_per_m,
                   loop.alpha, loop.beta, loop.g_dob_rad_s, loop.g_rfob_rad_s, loop.c_f_per_kg,
                   loop.alpha_g_rad_s)

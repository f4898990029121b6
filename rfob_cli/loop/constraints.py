"""The paper's bandwidth constraints as findings: value, bounds, verdict.

An unmet constraint is a :class:`Constraint` with ``ok = False``, never an
exception.  Verdicts are evaluated from the definitions:

* (5)  ``alpha g_DOB <= g_v / 2`` (DOB robustness, xi >= 0.707 of eq. (4));
* (16) ``D/M < 2 xi w_n <= g_v/2 + D/M`` (damping environment);
* (23) ``0 < 2 xi w_n + p <= g_v/2`` (stiff environment);
* (35) ``D/M < (2 + eta) xi k sqrt(K/M) <= g_v/2 + D/M`` (stiff and damping);
* ``alpha <= beta`` (Sec. III: no right-half-plane zero of eq. (8));
* stability: Routh-Hurwitz on the closed-loop characteristic polynomial.

An inclusive bound met with equality counts as met; to absorb rounding in
a bound that the design meets with equality (e.g. ``alpha g = g_v/2`` for
the damping design with gamma = 1), inclusive bounds get a slack of
:data:`BOUND_RTOL` times the width of the band (``g_v/2`` for (16), (23)
and (35); the bound for (5)) plus 8 ulp of the bounds' magnitude.
"""

from __future__ import annotations



import numpy as np

from rfob_cli.records import frozen

BOUND_RTOL = 1e-9
"""Relative tolerance on inclusive bounds (a bound met with equality)."""

_EPS = 2.220446049250313e-16


@frozen
class Constraint:
    """One checked constraint.

    Attributes
    ----------
    id : str
        ``"5"``, ``"16"``, ``"23"``, ``"35"``, ``"alpha<=beta"`` or
        ``"stability"``.
    description : str
        The inequality in words, with the paper's equation number.
    ok : bool
        Verdict.
    value : float
        The constrained quantity.
    lower, upper : float or None
        Bounds (None where the constraint has no such side).
    lower_inclusive, upper_inclusive : bool
        Whether equality with the bound is admissible.
    unit : str
        Unit of ``value`` and the bounds.
    """

    id: str
    description: str
    ok: bool
    value: float
    lower: float | None
    upper: float | None
    lower_inclusive: bool
    upper_inclusive: bool
    unit: str

    @property
    def margin(self) -> float | None:
        """Signed relative distance to the nearest non-zero bound (> 0 inside).

        ``(upper - value) / |upper|`` or ``(value - lower) / |lower|``,
        whichever is smaller.  A zero bound has no relative scale and is
        left out; None when no non-zero bound remains (e.g. stability).
        """
        margins = []
        if self.upper:
            margins.append((self.upper - self.value) / abs(self.upper))
        if self.lower:
            margins.append((self.value - self.lower) / abs(self.lower))
        return min(margins) if margins else None

    def as_dict(self) -> dict:
        """Every field and the computed ``margin`` (for JSON)."""
        data = {f: getattr(self, f) for f in self.__dataclass_fields__}
        data["margin"] = self.margin
        return data


def within(value, lower=None, upper=None, *, lower_inclusive: bool = False, upper_inclusive: bool = True):
    """``lower (<|<=) value (<|<=) upper``, element-wise (array-safe); NaN is never inside.

    An inclusive bound has a slack of :data:`BOUND_RTOL` of the band's width
    (of the bound itself when one-sided) plus the rounding of the bounds' own
    magnitude (8 ulp), which matters when ``D/M >> g_v/2`` in (16) and (35).
    The one rule for every verdict: :func:`evaluate` and the vectorised sweep.
    """
    value = np.asarray(value, dtype=np.float64)
    if lower is not None and upper is not None:
        width = np.abs(np.subtract(upper, lower))
        magnitude = np.maximum(np.abs(lower), np.abs(upper))
    else:
        width = magnitude = np.abs(upper if upper is not None else lower)
    slack = BOUND_RTOL * width + 8.0 * _EPS * magnitude
    ok = value == value
    if lower is not None:
        ok = ok & ((value >= lower - slack) if lower_inclusive else (value > lower))
    if upper is not None:
        ok = ok & ((value <= upper + slack) if upper_inclusive else (value < upper))
    return ok


def evaluate(
    id: str,
    description: str,
    value: float,
    *,
    lower: float | None = None,
    upper: float | None = None,
    lower_inclusive: bool = False,
    upper_inclusive: bool = True,
    unit: str = "",
) -> Constraint:
    """Evaluate ``lower (<|<=) value (<|<=) upper`` and return the finding."""
    ok = within(value, lower, upper, lower_inclusive=lower_inclusive, upper_inclusive=upper_inclusive)
    return Constraint(
        id=id,
        description=description,
        ok=bool(ok),
        value=float(value),
        lower=lower,
        upper=upper,
        lower_inclusive=lower_inclusive,
        upper_inclusive=upper_inclusive,
        unit=unit,
    )


def dob_bandwidth(alpha_g: float, gv: float) -> Constraint:
    """Constraint (5): ``alpha g_DOB <= g_v / 2``."""
    return evaluate(
        "5",
        "(5) alpha*g_DOB <= g_v/2",
        alpha_g,
        upper=gv / 2.0,
        unit="rad/s",
    )


def damping_band(two_xi_wn: float, mass: float, d_env: float, gv: float) -> Constraint:
    """Constraint (16): ``D/M < 2 xi w_n <= g_v/2 + D/M``."""
    return evaluate(
        "16",
        "(16) D/M < 2 xi w_n <= g_v/2 + D/M",
        two_xi_wn,
        lower=d_env / mass,
        upper=gv / 2.0 + d_env / mass,
        unit="rad/s",
    )


def stiff_band(sum_of_poles: float, gv: float) -> Constraint:
    """Constraint (23): ``0 < 2 xi w_n + p <= g_v/2``."""
    return evaluate(
        "23",
        "(23) 0 < 2 xi w_n + p <= g_v/2",
        sum_of_poles,
        lower=0.0,
        upper=gv / 2.0,
        unit="rad/s",
    )


def stiff_damping_band(value: float, mass: float, d_env: float, gv: float) -> Constraint:
    """Constraint (35): ``D/M < (2 + eta) xi k sqrt(K/M) <= g_v/2 + D/M``."""
    return evaluate(
        "35",
        "(35) D/M < (2+eta) xi k sqrt(K/M) <= g_v/2 + D/M",
        value,
        lower=d_env / mass,
        upper=gv / 2.0 + d_env / mass,
        unit="rad/s",
    )


def identification(alpha: float, beta: float) -> Constraint:
    """Sec. III: ``alpha <= beta`` keeps eq. (8) free of a right-half-plane zero."""
    return evaluate(
        "alpha<=beta",
        "Sec. III alpha <= beta",
        alpha,
        upper=beta,
        unit="",
    )


def stability(max_real_part: float, routh_stable: bool, model: str) -> Constraint:
    """Closed-loop stability; the verdict is the Routh-Hurwitz test.

    ``value`` is the largest real part of the closed-loop poles [1/s],
    reported for information; ``ok`` is the Routh-Hurwitz verdict.
    """
    finding = evaluate(
        "stability",
        f"stable, {model}: Routh-Hurwitz; value max Re(pole)",
        max_real_part,
        upper=0.0,
        upper_inclusive=False,
        unit="1/s",
    )
    return Constraint(**{**finding.__dict__, "ok": bool(routh_stable)})

"""Input validation in one place (as scipy's ``_valid_inputs``).

Every public computation validates its inputs through these helpers, so that
each bad value gets one message naming the parameter, the value and the
allowed range.  :class:`~rfob_cli.errors.InvalidInputError` carries the
parameter name so the CLI can print the option that was wrong.
"""

from __future__ import annotations

import math
from typing import NoReturn

from rfob_cli.errors import ParameterError
from rfob_cli.loop.model import Env


def _as_float(parameter: str, value: object) -> float:
    if isinstance(value, bool):
        raise ParameterError(parameter, f"expected a number, got {value!r}")
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ParameterError(parameter, f"expected a number, got {value!r}") from None
    except OverflowError:  # an integer beyond the float range (a TOML or JSON literal)
        raise ParameterError(parameter, f"is too large to be a float ({len(str(value))} digits)") from None
    if math.isnan(number) or math.isinf(number):
        raise ParameterError(parameter, f"must be a finite number, got {number!r}")
    return number


def invalid(parameter: str, value: object, allowed: str) -> NoReturn:
    """Raise the ``name: value is invalid: allowed ...`` error of a field."""
    raise ParameterError(parameter, f"{value!r} is invalid: allowed {allowed}")


def number(parameter: str, value: object, *, lo: float | None = None, lo_open: bool = False,
           hi: float | None = None, hi_open: bool = False, allow_inf: bool = False) -> float:
    """``value`` as a float in ``[lo, hi]`` (ends open as asked), else :func:`invalid`.

    Booleans are not numbers; NaN never passes; ``inf`` only with
    ``allow_inf`` (e.g. "no current limit").  For fields of the simulation,
    Monte Carlo and adaptive settings, named by their field.
    """
    if isinstance(value, bool):
        invalid(parameter, value, "a number")
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        invalid(parameter, value, "a real number")
    except OverflowError:  # an integer beyond the float range: do not echo its digits
        raise ParameterError(parameter, f"is too large to be a float ({len(str(value))} digits)") from None
    if math.isnan(v) or (math.isinf(v) and not allow_inf):
        invalid(parameter, value, "a number (not NaN)" if allow_inf else "a finite number")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        invalid(parameter, value, f"{'>' if lo_open else '>='} {lo:g}")
    if hi is not None and (v > hi or (hi_open and v == hi)):
        invalid(parameter, value, f"{'<' if hi_open else '<='} {hi:g}")
    return v


def positive(parameter: str, value: object, unit: str = "") -> float:
    """Return ``value`` as a float if it is finite and > 0, else raise.

    Parameters
    ----------
    parameter : str
        Name used in the message (e.g. ``"mass"``).
    value : object
        The value to check.
    unit : str, optional
        Unit shown in the allowed range, e.g. ``"kg"``.

    Examples
    --------
    >>> from rfob_cli import positive
    >>> positive('true_mass', 2)
    2.0
    >>> positive('true_mass', -1, 'kg')
    Traceback (most recent call last):
        ...
    rfob_cli.errors.ParameterError: true_mass: must be a finite number > 0 kg, got -1
    """
    number = _as_float(parameter, value)
    if number <= 0.0:
        suffix = f" {unit}" if unit else ""
        raise ParameterError(
            parameter, f"must be a finite number > 0{suffix}, got {number:g}"
        )
    return number


# Ranges over which the design and check computations are tested (property
# tests sample them log-uniformly): wide enough for any linear-motor axis,
SAMPLE_TIME_RANGE_S = (1e-7, 1.0)
"""Sample times analysed, simulated from a design file, or exported [s] (10 MHz to 1 Hz;
below, the poles crowd at z = 1)."""

# narrow enough that nothing over- or underflows in float64 and that the
# bands (16)/(35), of width g_v/2 above D/M, stay wider than the rounding of
# D/M (D/M <= 1e10 rad/s against g_v/2 >= 0.5 rad/s).
LIMITS: dict[str, tuple[float, float, str]] = {
    "mass": (1e-4, 1e4, "kg"),
    "thrust": (1e-6, 1e6, "N/A"),
    "gv": (1.0, 1e7, "rad/s"),
    "d_env": (1e-6, 1e6, "N s/m"),
    "k_env": (1e-3, 1e10, "N/m"),
    "alpha": (1e-3, 1e3, ""),
    "beta": (1e-3, 1e3, ""),
    "eta": (1e-6, 1e6, ""),
    "gamma": (1e-12, 1.0, ""),
    "alpha_g": (1e-6, 1e10, "rad/s"),
    "g_dob": (1e-6, 1e10, "rad/s"),
    "g_rfob": (1e-6, 1e10, "rad/s"),
    "c_f": (1e-12, 1e12, "1/kg"),
    "settling_time": (1e-6, 1e3, "s"),  # objective targets (rfob design --settling-time / --bandwidth)
    "bandwidth": (1e-3, 1e8, "rad/s"),
    # v_s of the Coulomb term k_clmb tanh(v/v_s) of eq. (41) (default 1e-3 m/s): a micro-metre per
    # second (the tanh a step at any encoder's velocity) to a metre per second (a viscous-like ramp)
    "coulomb_velocity": (1e-6, 1.0, "m/s"),
}


def limited(parameter: str, value: object) -> float:
    """Return ``value`` if it is finite and inside ``LIMITS[parameter]``.

    Zero and negative values get the "> 0" message; values outside the
    tested range name the range that works.

    Examples
    --------
    >>> from rfob_cli import limited
    >>> limited('mass', 0.35)
    0.35
    >>> limited('mass', 1e5)
    Traceback (most recent call last):
        ...
    rfob_cli.errors.ParameterError: mass: must be in [0.0001, 10000] kg (the range rfob's numerics are tested on), got 100000
    """
    low, high, unit = LIMITS[parameter]
    number = positive(parameter, value, unit)
    if not low <= number <= high:
        suffix = f" {unit}" if unit else ""
        raise ParameterError(
            parameter,
            f"must be in [{low:g}, {high:g}]{suffix} (the range rfob's numerics are tested on), "
            f"got {number:g}",
        )
    return number


def in_range(
    parameter: str,
    value: object,
    lower: float,
    upper: float,
    *,
    lower_inclusive: bool = False,
    upper_inclusive: bool = True,
    unit: str = "",
    why: str = "",
) -> float:
    """Return ``value`` as a float if it lies in the stated interval.

    The message states the interval in interval notation, e.g. ``(0, 1]``.
    """
    number = _as_float(parameter, value)
    low_ok = number >= lower if lower_inclusive else number > lower
    high_ok = number <= upper if upper_inclusive else number < upper
    if not (low_ok and high_ok):
        raise ParameterError(
            parameter,
            f"must be in {interval_text(lower, upper, lower_inclusive, upper_inclusive, unit)}"
            f"{' ' + why if why else ''}, got {number:.6g}",
        )
    return number


def interval_text(
    lower: float,
    upper: float,
    lower_inclusive: bool,
    upper_inclusive: bool,
    unit: str = "",
) -> str:
    """Format an interval such as ``(0, 0.4775]``."""
    left = "[" if lower_inclusive else "("
    right = "]" if upper_inclusive else ")"
    suffix = f" {unit}" if unit else ""
    return f"{left}{_fmt(lower)}, {_fmt(upper)}{right}{suffix}"


def _fmt(x: float) -> str:
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.6g}"


def plant_and_environment(
    env: Env | str, mass: object, thrust: object, gv: object, d_env: object, k_env: object
) -> tuple[Env, float, float, float, float | None, float | None]:
    """Validate the plant and environment inputs shared by every command.

    Returns ``(env, mass, thrust, gv, d_env, k_env)`` with ``d_env`` None
    for the stiff environment and ``k_env`` None for the damping one (the
    model has no such term; the value given is not used).

    Raises
    ------
    ParameterError
        Unknown ``env``, or a value outside :data:`rfob_cli.loop.validation.LIMITS`.
    """
    try:
        env = Env(env)
    except ValueError:
        allowed = ", ".join(e.value for e in Env)
        raise ParameterError("env", f"must be one of {allowed}, got {env!r}") from None
    return (
        env,
        limited("mass", mass),
        limited("thrust", thrust),
        limited("gv", gv),
        limited("d_env", d_env) if env is not Env.STIFF else None,
        limited("k_env", k_env) if env is not Env.DAMPING else None,
    )


def discretization(parameter: str, value: object) -> str:
    """``value`` if it names a discretisation method (:data:`rfob_cli.loop.discretization.METHODS`)."""
    from rfob_cli.loop.discretization import METHODS

    if not isinstance(value, str) or value not in METHODS:
        invalid(parameter, value, "one of " + ", ".join(METHODS))
    return value


def delay_samples(parameter: str, value: object) -> int:
    """``value`` as an integer number of samples of computation delay, 0 to 8."""
    from rfob_cli.loop.discretization import MAX_DELAY_SAMPLES

    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not (isinstance(value, int) or (math.isfinite(value) and float(value).is_integer())) \
            or not 0 <= value <= MAX_DELAY_SAMPLES:
        invalid(parameter, value, f"an integer from 0 to {MAX_DELAY_SAMPLES}")
    return int(value)


def implementation(loop, prefix: str = "loop.") -> None:
    """Validate how ``loop`` is implemented: its three discretisations and its delay."""
    for name in ("velocity_discretization", "dob_discretization", "rfob_discretization"):
        discretization(prefix + name, getattr(loop, name))
    delay_samples(prefix + "delay_samples", loop.delay_samples)



_FILTERS = {"velocity": "velocity_discretization", "dob": "dob_discretization", "rfob": "rfob_discretization"}


def discretization_spec(parameter: str, text: object) -> dict[str, str]:
    """Parse ``METHOD`` (all three filters) or ``velocity=M,dob=M,rfob=M`` (any subset; the rest zoh).

    Returns the :class:`~rfob_cli.loop.model.Loop` fields to set.

    Examples
    --------
    >>> discretization_spec("discretization", "tustin")["dob_discretization"]
    'tustin'
    >>> sorted(discretization_spec("discretization", "dob=backward-euler").values())
    ['backward-euler', 'zoh', 'zoh']
    """
    from rfob_cli.loop.discretization import METHODS

    allowed = f"one of {', '.join(METHODS)}, or FILTER=METHOD[,...] with FILTER in velocity, dob, rfob"
    if not isinstance(text, str) or not text.strip():
        invalid(parameter, text, allowed)
    text = text.strip()
    if "=" not in text:
        if text not in METHODS:
            invalid(parameter, text, allowed)
        return {field: text for field in _FILTERS.values()}
    out = {field: "zoh" for field in _FILTERS.values()}
    seen: set[str] = set()
    for part in text.split(","):
        name, _, method = (p.strip() for p in part.partition("="))
        if name not in _FILTERS or method not in METHODS or name in seen:
            invalid(parameter, text, allowed + " (each filter once)")
        seen.add(name)
        out[_FILTERS[name]] = method
    return out


_ADDRESS_SCHEMES = ("tcp", "tls")


def scheduler_address(parameter: str, text: object) -> str:
    """A Dask scheduler address ``[tcp://|tls://]HOST:PORT`` as ``SCHEME://HOST:PORT``.

    Checked before any connection is tried (a malformed address fails at
    once, not after a time-out).

    Examples
    --------
    >>> scheduler_address("scheduler", "127.0.0.1:8786")
    'tcp://127.0.0.1:8786'
    >>> scheduler_address("scheduler", "tcp://[::1]:8786")
    'tcp://[::1]:8786'
    """
    def bad(why: str) -> NoReturn:
        raise ParameterError(parameter, f"{why}: expected tcp://HOST:PORT (e.g. tcp://127.0.0.1:8786), got {text!r}")

    if not isinstance(text, str) or not text.strip():
        bad("empty address")
    address = text.strip()
    scheme, sep, location = address.partition("://")
    if not sep:
        scheme, location = "tcp", address
    if scheme not in _ADDRESS_SCHEMES:
        bad(f"scheme {scheme!r} is not one of {', '.join(_ADDRESS_SCHEMES)}")
    host, colon, port = location.rpartition(":")
    if not colon or not host:
        bad("missing HOST or PORT")
    if host.startswith("[") and host.endswith("]"):
        inner = host[1:-1]
        ok_host = bool(inner) and all(c in "0123456789abcdefABCDEF:." for c in inner)
    else:
        ok_host = all(c.isalnum() or c in "-._" for c in host) and host.isascii()
    if not ok_host:
        bad("malformed HOST (IPv6 needs brackets, [::1])")
    if not (port.isascii() and port.isdigit() and 1 <= int(port) <= 65535):
        bad("PORT must be an integer in [1, 65535]")
    return f"{scheme}://{host}:{int(port)}"


MEMORY_BUDGET_BYTES = 450_000_000
"""The in-memory result one call may hold (a run's traces, a sweep's arrays).

With the ~60 MB of the interpreter and its libraries a call stays near
500 MB; a call whose estimate is larger is refused before it starts, with
the memory it would need.
"""
MAX_RUN_SUBSTEPS = 10**10
"""Plant sub-steps of one simulated run (samples x sub-steps): a few minutes of one core."""
MAX_CAMPAIGN_SUBSTEPS = 10**12
"""Plant sub-steps of a Monte Carlo campaign (runs x samples x sub-steps): hours of a core, for a cluster."""


def memory_text(n: float) -> str:
    """``n`` bytes as MB or GB, 3 significant digits (the memory named in a refusal)."""
    return f"{n / 1e9:.3g} GB" if n >= 1e9 else f"{n / 1e6:.3g} MB"


def within_memory(parameter: str, what: str, count: float, bytes_each: float) -> None:
    """Refuse a call whose result (``count`` items of ``bytes_each``) exceeds :data:`MEMORY_BUDGET_BYTES`.

    Raises
    ------
    ParameterError
        Naming ``parameter``, the memory needed and the budget.

    Examples
    --------
    >>> within_memory("points", "points of a sweep", 1000, 430)
    >>> within_memory("points", "points of a sweep", 10**7, 430)
    Traceback (most recent call last):
    ...
    rfob_cli.errors.ParameterError: points: 1e+07 points of a sweep need about 4.3 GB in memory, over the budget of 450 MB (at most 1.05e+06)
    """
    if float(count) * bytes_each > MEMORY_BUDGET_BYTES:
        raise ParameterError(parameter, over_budget(what, count, bytes_each))


def over_budget(what: str, count: float, bytes_each: float) -> str:
    """Why ``count`` items of ``bytes_each`` do not fit: the text of :func:`within_memory`'s refusal.

    Examples
    --------
    >>> over_budget("points of a sweep", 10**7, 430)
    '1e+07 points of a sweep need about 4.3 GB in memory, over the budget of 450 MB (at most 1.05e+06)'
    """
    need = float(count) * bytes_each
    return (f"{count:.3g} {what} need about {memory_text(need)} in memory, over the budget of "
            f"{memory_text(MEMORY_BUDGET_BYTES)} (at most {MEMORY_BUDGET_BYTES // bytes_each:.3g})")


def within_work(parameter: str, what: str, substeps: float, limit: float) -> None:
    """Refuse a call of more than ``limit`` plant sub-steps (``what`` says how they are counted).

    Raises
    ------
    ParameterError
        Naming ``parameter``, the work asked for and the limit.

    Examples
    --------
    >>> within_work("settings.substeps", "samples x sub-steps", 2e10, MAX_RUN_SUBSTEPS)
    Traceback (most recent call last):
    ...
    rfob_cli.errors.ParameterError: settings.substeps: 2e+10 plant sub-steps (samples x sub-steps) is over the limit of 1e+10 of one call
    """
    if substeps > limit:
        raise ParameterError(parameter, f"{substeps:.3g} plant sub-steps ({what}) is over the limit of {limit:.3g} "
                                        "of one call")

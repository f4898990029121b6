"""A performance specification judged on a simulated run, apart from "follows the model".

``rfob simulate`` answers two questions: does the sampled loop follow its
designed model (eq. (28), :func:`rfob_cli.simulation.run.validate`), and does
the true force meet a specification the user states (``--max-overshoot``,
``--max-settling``)?  This module answers the second.
"""

from __future__ import annotations

import math


from rfob_cli.loop.validation import number
from rfob_cli.records import frozen

__all__ = ["Spec", "SpecReport", "check_spec", "check_spec_limits"]


@frozen
class Spec:
    """Limits on the true force's step response (None: not judged).

    Attributes
    ----------
    max_overshoot_percent : float or None
        Largest overshoot of the true force over the final reference [%].
    max_settling_time_s : float or None
        Latest 2 % settling time of the true force after contact [s].
    """

    max_overshoot_percent: float | None = None
    max_settling_time_s: float | None = None


@frozen
class SpecReport:
    """Verdict of a :class:`Spec` on one run.

    Attributes
    ----------
    spec : Spec
    met : bool
    reasons : tuple of str
        Why not (empty when met).
    overshoot_percent, settling_time_s : float
        The true force's (nan: no contact or no final reference).
    """

    spec: Spec
    met: bool
    reasons: tuple
    overshoot_percent: float
    settling_time_s: float


def check_spec(report, spec: Spec) -> SpecReport:
    """Judge the true force of a validated run against ``spec``.

    Parameters
    ----------
    report : rfob_cli.simulation.run.ValidationReport
        Its ``true_info`` (step metrics of the true force from contact).
    spec : Spec

    Raises
    ------
    rfob_cli.errors.ParameterError
        A limit that is not a finite number >= 0.

    Examples
    --------
    >>> from rfob_cli import design, simulate, validate, ClosedLoopModel, SimulationSettings
    >>> d = design()
    >>> r = simulate(d.loop, settings=SimulationSettings(duration_s=0.3))
    >>> rep = validate(r, ClosedLoopModel.from_loop(d.loop))
    >>> check_spec(rep, Spec(max_settling_time_s=0.01)).met
    False
    """
    check_spec_limits(spec)
    info = report.true_info
    over = info.overshoot_percent if info is not None else math.nan
    settle = info.settling_time_s if info is not None and info.settled else math.nan
    reasons = []
    if spec.max_overshoot_percent is not None and not over <= spec.max_overshoot_percent:
        reasons.append(f"overshoot of the true force {over:.4g} % > {spec.max_overshoot_percent:g} %")
    if spec.max_settling_time_s is not None and not settle <= spec.max_settling_time_s:
        what = "does not settle" if math.isnan(settle) else f"settles in {settle:.4g} s"
        reasons.append(f"the true force {what} (2 %), limit {spec.max_settling_time_s:g} s")
    return SpecReport(spec, not reasons, tuple(reasons), float(over), float(settle))


def check_spec_limits(spec: Spec) -> None:
    """Check the limits of ``spec`` before a run (what :func:`check_spec` checks first).

    Raises
    ------
    rfob_cli.errors.ParameterError
        A limit that is not a finite number >= 0 (a settling time > 0).

    Examples
    --------
    >>> check_spec_limits(Spec(max_overshoot_percent=-1.0))
    Traceback (most recent call last):
    ...
    rfob_cli.errors.ParameterError: max_overshoot: -1.0 is invalid: allowed >= 0
    """
    if spec.max_overshoot_percent is not None:
        number("max_overshoot", spec.max_overshoot_percent, lo=0.0)
    if spec.max_settling_time_s is not None:
        number("max_settling", spec.max_settling_time_s, lo=0.0, lo_open=True)

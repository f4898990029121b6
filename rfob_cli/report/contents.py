"""What a design report holds: the result objects of one loop, gathered once (the page computes nothing).

:func:`gather_report` runs, on the loop a command designs or reads, what the other commands run on it:
:func:`~rfob_cli.analysis.check.check` (the paper's constraints and the loop as implemented),
:func:`~rfob_cli.analysis.performance.predict_performance` (reusing the check's sampled loop and
margins), :func:`~rfob_cli.analysis.stability.analyze_stability` (critical gain, root locus),
:func:`~rfob_cli.analysis.frequency.frequency_response` of the sampled loop, one
:func:`~rfob_cli.simulation.run.simulate` run judged against the sampled-loop model (as ``rfob simulate``), and
:func:`~rfob_cli.export.controller.export_controller`.  Without a feasible design only the design is
kept: the report says why there is nothing else.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

from rfob_cli.errors import RfobError
from rfob_cli.records import frozen

__all__ = ["DesignReport", "gather_report", "MIN_DURATION_S", "MAX_DURATION_S"]

MIN_DURATION_S = 0.05
"""Shortest default simulated run [s]."""
MAX_DURATION_S = 2.0
"""Longest default simulated run [s]."""


@frozen
class DesignReport:
    """The result objects of one design, as :func:`gather_report` collects them.

    Attributes
    ----------
    command : str
        The command line (or call) that produced the report, for reproducibility.
    version : str
        ``rfob_cli.__version__``.
    source : str
        Where the loop came from: ``"design"`` or ``"design file NAME"``.
    design : Design or None
        The design (inputs, choices, constraints, poles); None for a loop read from a file.
    loop : Loop or None
        The loop as implemented (sample time, discretisation, delay); None without a feasible design.
    check : BoundsCheck or None
        The paper's constraints on the loop and the loop as implemented (with ``g_v``, sampled).
    performance : Performance or None
        Predicted step of eq. (28) (``F_hat``), the force with ideal velocity, the loop with ``g_v`` and the
        sampled loop.
    warnings : tuple of str
        The design's warnings and the robustness warnings of the prediction.
    stability : StabilityReport or None
        Critical ``C_f``, gain margin and the root locus over ``C_f``.
    frequency : FrequencyResponse or None
        Loop gain at the plant input (continuous with ``g_v`` and sampled) and ``F_ref -> F``.
    simulation, validation : SimulationResult, ValidationReport or None
        One step run of the sampled loop and its comparison with the loop's sampled model
        (:class:`~rfob_cli.simulation.run.SampledLoopModel`, as ``rfob simulate`` judges it).
    export : ControllerExport or None
        The discrete-time controller (None when it could not be built: ``export_error`` says why).
    export_error : str or None
    """

    command: str
    version: str
    source: str
    design: Any
    loop: Any
    check: Any = None
    performance: Any = None
    warnings: tuple[str, ...] = ()
    stability: Any = None
    frequency: Any = None
    simulation: Any = None
    validation: Any = None
    export: Any = None
    export_error: str | None = None

    @property
    def reasons(self) -> tuple[str, ...]:
        """Why the design is not fit to implement (empty when it is): the exit code follows them."""
        if self.loop is None:
            return (f"no feasible design: {getattr(self.design, 'reason', None) or 'unknown reason'}",)
        out = []
        if self.design is not None and not self.design.feasible:
            out.append(f"not feasible: {self.design.reason}")
        if not self.check.feasible:
            out.append(f"check failed: {self.check.reason}")
        if not self.validation.validated:
            out.append("the simulated step does not follow the model: " + "; ".join(self.validation.reasons))
        if self.export is None:
            out.append(f"no controller export: {self.export_error}")
        elif not self.export.ok:
            out.extend(f"export refused: {r}" for r in self.export.reasons)
        return tuple(out)

    @property
    def ok(self) -> bool:
        """No reason against the design."""
        return not self.reasons


def gather_report(subject: Any, *, command: str = "", source: str = "design",
                  duration_s: float | None = None) -> DesignReport:
    """Run every analysis of the report on a design or a loop.

    Parameters
    ----------
    subject : Design or Loop
        A design (its loop with the sample time, discretisation and delay wanted), or a loop (e.g. of
        a design file).
    command : str
        The command line to print for reproducibility.
    source : str
        Where the loop came from.
    duration_s : float, optional
        Length of the simulated step run [s]; default five predicted settling times of the sampled loop,
        held in [:data:`MIN_DURATION_S`, :data:`MAX_DURATION_S`] (0.5 s when it does not settle).

    Returns
    -------
    DesignReport

    Examples
    --------
    >>> from rfob_cli import design
    >>> r = gather_report(design())
    >>> r.ok, r.check.feasible, r.validation.validated, r.export.ok
    (True, True, True, True)
    >>> round(r.simulation.settings.duration_s, 4)  # five predicted settling times
    0.077
    """
    from rfob_cli import __version__
    from rfob_cli.analysis.check import check
    from rfob_cli.analysis.frequency import frequency_response
    from rfob_cli.analysis.performance import predict_performance, robustness_warnings
    from rfob_cli.analysis.stability import analyze_stability
    from rfob_cli.export.controller import export_controller
    from rfob_cli.simulation.run import SampledLoopModel, SimulationSettings, simulate, validate

    design = subject if hasattr(subject, "inputs") else None
    loop = subject.loop if design is not None else subject
    if loop is None:
        return DesignReport(command, __version__, source, design, None,
                            warnings=tuple(getattr(design, "warnings", ())))
    checked = check(loop)
    perf = predict_performance(loop, sampled=checked.sampled,
                               margins_with_velocity_filter=checked.margins_continuous)
    warnings = tuple(getattr(design, "warnings", ())) + tuple(robustness_warnings(
        perf, objective=design.inputs.objective.name if design is not None else None))
    if duration_s is None:  # a few settling times of the sampled loop: the step, not a flat line
        settle = perf.sampled.settling_time_s
        duration_s = min(MAX_DURATION_S, max(MIN_DURATION_S, 5.0 * settle)) if math.isfinite(settle) else 0.5
    settings = SimulationSettings(duration_s=duration_s)
    simulation = simulate(loop, settings=settings)
    validation = validate(simulation, SampledLoopModel.from_loop(loop, substeps=settings.substeps))
    exported, export_error = None, None
    try:
        exported = export_controller(loop)
    except RfobError as exc:  # e.g. a sample time the filters cannot be discretised at
        export_error = str(exc)
    return replace(
        DesignReport(command, __version__, source, design, loop),
        check=checked, performance=perf, warnings=warnings, stability=analyze_stability(loop),
        frequency=frequency_response(checked.sampled.loop), simulation=simulation, validation=validation,
        export=exported, export_error=export_error)

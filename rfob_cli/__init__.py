"""rfob: design calculator for DOB/RFOB-based robust force control.

Implements the analysis and design method of E. Sariyildiz and K. Ohnishi,
"An Adaptive Reaction Force Observer Design", IEEE/ASME Trans. Mechatronics,
2014.  This is the public API, the one the ``rfob`` command uses; its names
are imported lazily (PEP 562), so ``import rfob_cli`` costs nothing and each
name loads only the modules it needs.

Examples
--------
>>> import rfob_cli as rfob
>>> d = rfob.design(env="stiff", mass=0.35, thrust=12, gv=2000, k_env=3e4)  # objective fast
>>> d.feasible, round(d.loop.alpha_g_rad_s, 1), round(d.loop.c_f_per_kg, 4)
(True, 363.8, 0.691)
>>> p = rfob.design(env="stiff", mass=0.35, thrust=12, gv=2000, k_env=3e4, objective="paper")
>>> round(p.loop.alpha_g_rad_s, 1), round(p.loop.c_f_per_kg, 4)  # the paper's rules (Sec. IV-B)
(561.2, 0.1134)
>>> r = rfob.simulate(d.loop, settings=rfob.SimulationSettings(duration_s=0.3))
>>> rfob.validate(r, rfob.ClosedLoopModel.from_loop(d.loop)).validated
True
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

# public name -> "module:attribute"
_API: dict[str, str] = {
    # the loop and its parts
    "Loop": "rfob_cli.loop.model:Loop",
    "Env": "rfob_cli.loop.model:Env",
    "Plant": "rfob_cli.loop.model:Plant",
    "Environment": "rfob_cli.loop.model:Environment",
    "TABLE_I": "rfob_cli.loop.model:TABLE_I",
    "TableI": "rfob_cli.loop.model:TableI",
    "Constraint": "rfob_cli.loop.constraints:Constraint",
    "LIMITS": "rfob_cli.loop.validation:LIMITS",
    "read_design_file": "rfob_cli.loop.document:read_design_file",
    "loop_from_dict": "rfob_cli.loop.document:loop_from_dict",
    # design (Sec. IV) and sweeps
    "design": "rfob_cli.synthesis.rules:design",
    "make_inputs": "rfob_cli.synthesis.rules:make_inputs",
    "Design": "rfob_cli.synthesis.rules:Design",
    "DesignInputs": "rfob_cli.synthesis.rules:DesignInputs",
    "sweep": "rfob_cli.synthesis.sweep:sweep",
    "SweepResult": "rfob_cli.synthesis.sweep:SweepResult",
    "stream_sweep": "rfob_cli.synthesis.sweep:stream_sweep",
    "SweepSummary": "rfob_cli.synthesis.sweep:SweepSummary",
    "sweep_summary": "rfob_cli.synthesis.sweep:sweep_summary",
    "sweep_fits": "rfob_cli.synthesis.sweep:sweep_fits",
    "write_sweep_csv": "rfob_cli.synthesis.sweep:write_csv",
    "SWEEP_VARIABLES": "rfob_cli.synthesis.sweep:SWEEP_VARIABLES",
    "env_range": "rfob_cli.synthesis.sweep:env_range",
    "Objective": "rfob_cli.synthesis.objective:Objective",
    "OBJECTIVES": "rfob_cli.synthesis.objective:OBJECTIVES",
    "make_objective": "rfob_cli.synthesis.objective:make_objective",
    "predict_performance": "rfob_cli.analysis.performance:predict_performance",
    "Performance": "rfob_cli.analysis.performance:Performance",
    "StepMetrics": "rfob_cli.analysis.performance:StepMetrics",
    "robustness_warnings": "rfob_cli.analysis.performance:robustness_warnings",
    "implementation_findings": "rfob_cli.analysis.performance:implementation_findings",
    "design_to_run": "rfob_cli.analysis.drive:design_to_run",
    "RAISED_FLOORS": "rfob_cli.analysis.drive:RAISED_FLOORS",
    "RAISED_FLOOR_WARNING": "rfob_cli.analysis.drive:RAISED_FLOOR_WARNING",
    "sweep_on_drive": "rfob_cli.analysis.drive:sweep_on_drive",
    "drive_settings": "rfob_cli.analysis.drive:drive_settings",
    "SweepDriveCheck": "rfob_cli.analysis.drive:SweepDriveCheck",
    "frequency_response": "rfob_cli.analysis.frequency:frequency_response",
    "FrequencyResponse": "rfob_cli.analysis.frequency:FrequencyResponse",
    # analysis
    "check": "rfob_cli.analysis.check:check",
    "make_check_inputs": "rfob_cli.analysis.check:make_check_inputs",
    "BoundsCheck": "rfob_cli.analysis.check:BoundsCheck",
    "stability": "rfob_cli.analysis.stability:analyze_stability",
    "StabilityReport": "rfob_cli.analysis.stability:StabilityReport",
    "make_loop_inputs": "rfob_cli.analysis.stability:make_loop_inputs",
    "LoopInputs": "rfob_cli.analysis.stability:LoopInputs",
    "parameter_locus": "rfob_cli.analysis.stability:parameter_locus",
    "LOCUS_PARAMETERS": "rfob_cli.analysis.stability:LOCUS_PARAMETERS",
    "sensitivity": "rfob_cli.analysis.sensitivity:sensitivity_family",
    "sampled_loop": "rfob_cli.analysis.sampled:sampled_loop",
    "continuous_margins": "rfob_cli.analysis.sampled:continuous_margins",
    "SampledLoop": "rfob_cli.analysis.sampled:SampledLoop",
    "stability_margins": "rfob_cli.numerics.margins:stability_margins",
    "Margins": "rfob_cli.numerics.margins:Margins",
    "controller_coefficients": "rfob_cli.loop.discretization:controller_coefficients",
    "ControllerCoefficients": "rfob_cli.loop.discretization:ControllerCoefficients",
    "DISCRETIZATIONS": "rfob_cli.loop.discretization:METHODS",
    "discretization_spec": "rfob_cli.loop.validation:discretization_spec",
    "SensitivityResult": "rfob_cli.analysis.sensitivity:SensitivityResult",
    # simulation
    "simulate": "rfob_cli.simulation.run:simulate",
    "validate": "rfob_cli.simulation.run:validate",
    "validate_inputs": "rfob_cli.simulation.run:validate_inputs",
    "SimulationResult": "rfob_cli.simulation.run:SimulationResult",
    "SimulationSettings": "rfob_cli.simulation.run:SimulationSettings",
    "Reference": "rfob_cli.simulation.run:Reference",
    "Sensor": "rfob_cli.simulation.run:Sensor",
    "ClosedLoopModel": "rfob_cli.simulation.run:ClosedLoopModel",
    "SampledLoopModel": "rfob_cli.simulation.run:SampledLoopModel",
    "load_profile_csv": "rfob_cli.simulation.run:load_profile_csv",
    "simulate_streamed": "rfob_cli.simulation.stream:simulate_streamed",
    "exceeds_memory": "rfob_cli.simulation.stream:exceeds_memory",
    "trace_memory_bytes": "rfob_cli.simulation.stream:trace_memory_bytes",
    "memory_refusal": "rfob_cli.simulation.stream:memory_refusal",
    "StreamedSimulation": "rfob_cli.simulation.stream:StreamedSimulation",
    "SimulationSummary": "rfob_cli.simulation.stream:SimulationSummary",
    "monte_carlo": "rfob_cli.simulation.montecarlo:monte_carlo",
    "json_number_rows": "rfob_cli.simulation.kernel:json_number_rows",
    "unmap_large_blocks_when_freed": "rfob_cli.simulation.kernel:unmap_large_blocks_when_freed",
    "Spec": "rfob_cli.simulation.spec:Spec",
    "check_spec": "rfob_cli.simulation.spec:check_spec",
    "check_spec_limits": "rfob_cli.simulation.spec:check_spec_limits",
    "export_controller": "rfob_cli.export.controller:export_controller",
    "ControllerExport": "rfob_cli.export.controller:ControllerExport",
    "render_c": "rfob_cli.export.c_source:render_c",
    "render_python": "rfob_cli.export.python_source:render_python",
    "render_markdown": "rfob_cli.export.markdown:render_markdown",
    "export_summary": "rfob_cli.export.text:summary_lines",
    "MonteCarloSpec": "rfob_cli.simulation.montecarlo:MonteCarloSpec",
    # campaigns on a Dask cluster (the extra 'distributed'; dask imported only when called)
    "connect_scheduler": "rfob_cli.simulation.distributed:connect",
    "cluster_runner": "rfob_cli.simulation.distributed:runner",
    # the design report (rfob report)
    "gather_report": "rfob_cli.report.contents:gather_report",
    "DesignReport": "rfob_cli.report.contents:DesignReport",
    "render_report_html": "rfob_cli.report.html:render_html",
    "REPORT_SECTIONS": "rfob_cli.report.html:SECTIONS",
    # identification
    "identify": "rfob_cli.identification.identify:identify",
    "IdentificationOptions": "rfob_cli.identification.identify:IdentificationOptions",
    "IdentificationResult": "rfob_cli.identification.identify:IdentificationResult",
    "read_log": "rfob_cli.identification.logs:read_log",
    "log_from_arrays": "rfob_cli.identification.logs:log_from_arrays",
    "parse_columns": "rfob_cli.identification.logs:parse_columns",
    # adaptive RFOB (Fig. 6)
    "adapt": "rfob_cli.adaptive.engine:run_comparison",
    "run_adaptive": "rfob_cli.adaptive.engine:run_adaptive",
    "response_metrics": "rfob_cli.adaptive.engine:response_metrics",
    "scenario_horizontal": "rfob_cli.adaptive.engine:scenario_horizontal",
    "scenario_vertical": "rfob_cli.adaptive.engine:scenario_vertical",
    "AdaptiveScenario": "rfob_cli.adaptive.engine:AdaptiveScenario",
    "approach_path": "rfob_cli.adaptive.engine:approach_path",
    "friction_limit_cycle": "rfob_cli.adaptive.engine:friction_limit_cycle",
    "FrictionLimitCycle": "rfob_cli.adaptive.engine:FrictionLimitCycle",
    "GRAVITY_M_S2": "rfob_cli.adaptive.engine:GRAVITY_M_S2",
    # errors
    "RfobError": "rfob_cli.errors:RfobError",
    "InvalidInputError": "rfob_cli.errors:InvalidInputError",
    "ConfigError": "rfob_cli.errors:ConfigError",
    "DataError": "rfob_cli.errors:DataError",
    "MissingExtraError": "rfob_cli.errors:MissingExtraError",
    "ClusterError": "rfob_cli.errors:ClusterError",
    "UndeterminedError": "rfob_cli.errors:UndeterminedError",
    "ParameterError": "rfob_cli.errors:ParameterError",
    # validation of single values (the ranges of LIMITS)
    "limited": "rfob_cli.loop.validation:limited",
    "positive": "rfob_cli.loop.validation:positive",
}

__all__ = ["__version__", *_API]


def __getattr__(name: str) -> Any:
    target = _API.get(name)
    if target is None:
        raise AttributeError(f"module 'rfob_cli' has no attribute {name!r}")
    module, attribute = target.split(":")
    value = getattr(importlib.import_module(module), attribute)
    globals()[name] = value  # later look-ups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(__all__)

"""JSON serialisation of result dataclasses.

The JSON of ``rfob design --json`` and ``rfob check-bounds --json`` is the
faithful serialisation of :class:`~rfob_cli.synthesis.rules.Design` and
:class:`~rfob_cli.analysis.check.BoundsCheck`: every field, with complex numbers as
``[re, im]``, enums as their value, non-finite floats as null, and each
constraint with its computed ``margin``.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
from typing import Any

from rfob_cli import __version__
from rfob_cli.loop.constraints import Constraint

SCHEMA_VERSION = 1


def to_jsonable(obj: Any) -> Any:
    """Convert a result object to plain JSON types (recursively)."""
    if isinstance(obj, Constraint):
        data = {f.name: to_jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
        data["margin"] = to_jsonable(obj.margin)
        return data
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, bool) or obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, complex):
        return [to_jsonable(obj.real), to_jsonable(obj.imag)]
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(x) for x in obj]
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if hasattr(obj, "tolist"):  # numpy scalars and arrays
        return to_jsonable(obj.tolist())
    if isinstance(obj, int):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    raise TypeError(f"cannot serialise {type(obj).__name__}")


def result_document(kind: str, result: Any) -> dict[str, Any]:
    """The JSON document of a result: ``kind``, versions, then its fields."""
    return {"kind": kind, "schema_version": SCHEMA_VERSION, "rfob_version": __version__,
            **to_jsonable(result)}


def dumps(document: dict[str, Any]) -> str:
    """Serialise a document as strict JSON (no NaN/Infinity)."""
    return json.dumps(document, indent=2, allow_nan=False)


def simulation_document(loop: Any, result: Any, report: Any) -> dict[str, Any]:
    """JSON of ``rfob simulate``: verdict, metrics, the design and the settings.

    Traces are not included (``--csv`` writes them).
    """
    return {
        "kind": "simulate",
        "schema_version": SCHEMA_VERSION,
        "rfob_version": __version__,
        "validated": bool(report.validated),
        "reasons": list(report.reasons),
        "metrics": to_jsonable(report.summary()),
        "tolerance": to_jsonable(report.tolerance),
        "run": to_jsonable(result.summary()),
        "design": to_jsonable(loop),
        "plant": to_jsonable(result.plant),
        "environment": to_jsonable(result.environment),
        "controller": to_jsonable(result.controller),
        "reference": to_jsonable(_reference(result.reference)),
        "sensor": to_jsonable(result.sensor),
        "settings": to_jsonable(result.settings),
    }


def batch_document(loop: Any, batch: Any) -> dict[str, Any]:
    """JSON of ``rfob simulate --runs N``: the Monte Carlo summary."""
    worst = batch.worst_case
    return {
        "kind": "simulate-batch",
        "schema_version": SCHEMA_VERSION,
        "rfob_version": __version__,
        "validated": bool(batch.n_validated == batch.n_runs),
        "n_runs": batch.n_runs,
        "n_validated": batch.n_validated,
        "n_diverged": batch.n_diverged,
        "fraction_validated": batch.fraction_validated,
        "worst_overshoot_percent": to_jsonable(batch.worst_overshoot_percent),
        "worst_case": to_jsonable(worst),
        "spec": to_jsonable(batch.spec),
        "samples_simulated": batch.samples_simulated,
        "wall_time_s": batch.wall_time_s,
        "design": to_jsonable(loop),
    }


def _reference(ref: Any) -> Any:
    # A long CSV profile is summarised, not copied into the JSON.
    if getattr(ref, "kind", None) == "profile":
        return {"kind": "profile", "points": len(ref.profile_time_s)}
    return ref


def identification_document(result: Any, design: Any = None) -> dict[str, Any]:
    """JSON of ``rfob identify``: every field but the traces (``--csv``)."""
    data = {f.name: to_jsonable(getattr(result, f.name)) for f in dataclasses.fields(result) if f.name != "traces"}
    return {
        "kind": "identify",
        "schema_version": SCHEMA_VERSION,
        "rfob_version": __version__,
        "converged": bool(result.converged),
        **data,
        "design": None if design is None else to_jsonable(design),
    }


def adaptive_document(adaptive: Any, fixed: Any, comparison: Any, metrics: Any) -> dict[str, Any]:
    """JSON of ``rfob adapt``: updates, final design, metrics, comparison."""
    return {
        "kind": "adapt",
        "schema_version": SCHEMA_VERSION,
        "rfob_version": __version__,
        "settled": bool(metrics.settled) and not adaptive.diverged,
        "adaptive": to_jsonable(adaptive.summary()),
        "final_design": None if adaptive.final_design is None else to_jsonable(adaptive.final_design),
        "metrics": to_jsonable(metrics.as_dict()),
        "fixed": None if fixed is None else to_jsonable(fixed.summary()),
        "comparison": None if comparison is None else to_jsonable(comparison.as_dict()),
    }

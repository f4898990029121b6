"""The JSON document every command writes with ``--json`` (schema version 2).

One envelope for every command::

    {"kind": ..., "schema_version": 2, "rfob_version": ...,
     "ok": <the verdict the exit code follows>, "reasons": [...],
     "loop": <the Loop block, or null>, "result": {...}}

``result`` is the faithful serialisation of the command's result object:
every dataclass field, complex numbers as ``[re, im]``, enums as their
value, non-finite floats as null, objects with an ``as_dict()`` (the loop,
constraints) as what it returns.  The published JSON Schema of each kind is
in ``rfob_cli/schemas/``.  This module knows no domain type: it serialises
by shape, so it sits below every domain package.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import os
from typing import Any, Iterable

from rfob_cli.records import frozen

__all__ = ["SCHEMA_VERSION", "KINDS", "to_jsonable", "document", "dumps", "write_document", "LargeArray",
           "simulation_document",
           "batch_document", "identification_document", "adaptive_document"]

SCHEMA_VERSION = 2

KINDS = ("design", "check-bounds", "stability", "sensitivity", "sweep", "simulate",
         "simulate-batch", "identify", "adapt", "export", "report")
"""Every document kind; each has ``rfob_cli/schemas/<kind>.schema.json``."""


def _version() -> str:
    from rfob_cli import __version__

    return __version__


STREAM_MIN_SIZE = 4096
"""Arrays of at least this many elements are streamed by :func:`write_document` (with ``defer_arrays``)."""
_STREAM_CHUNK = 65536


@frozen(eq=False)
class LargeArray:
    """A numpy array left as it is by :func:`to_jsonable` (``defer_arrays``), serialised in chunks.

    Attributes
    ----------
    array : numpy.ndarray
    """

    array: Any


def to_jsonable(obj: Any, exclude: Iterable[str] = (), *, defer_arrays: bool = False) -> Any:
    """Convert a result object to plain JSON types (recursively).

    ``exclude`` names top-level dataclass fields to leave out (the loop,
    which the envelope carries once).  With ``defer_arrays``, arrays of at
    least :data:`STREAM_MIN_SIZE` elements become :class:`LargeArray` (no
    Python list of their elements is built); only :func:`write_document`
    serialises those.
    """
    skip = set(exclude)
    if defer_arrays and hasattr(obj, "tolist") and getattr(obj, "size", 0) >= STREAM_MIN_SIZE:
        return LargeArray(obj)
    if hasattr(obj, "as_dict") and not isinstance(obj, type) and callable(obj.as_dict):
        return to_jsonable(obj.as_dict(), defer_arrays=defer_arrays)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_jsonable(getattr(obj, f.name), defer_arrays=defer_arrays)
                for f in dataclasses.fields(obj) if f.name not in skip}
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, bool) or obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, complex):
        return [to_jsonable(obj.real), to_jsonable(obj.imag)]
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(x, defer_arrays=defer_arrays) for x in obj]
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v, defer_arrays=defer_arrays) for k, v in obj.items() if k not in skip}
    if hasattr(obj, "tolist"):  # numpy scalars and arrays
        return to_jsonable(obj.tolist())
    if isinstance(obj, int):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    raise TypeError(f"cannot serialise {type(obj).__name__}")


def document(kind: str, *, ok: bool, reasons: Iterable[str] = (), loop: Any = None,
             result: Any = None, exclude: Iterable[str] = ("loop",), defer_arrays: bool = False) -> dict[str, Any]:
    """The envelope of schema version 2 around one command's result.

    Parameters
    ----------
    kind : str
        One of :data:`KINDS`.
    ok : bool
        The verdict the exit code follows (0 when True).
    reasons : iterable of str
        Why not ``ok`` (empty when ``ok``).
    loop : Loop or None
        The loop involved; serialised once, here.
    result : object
        The result; its ``loop`` field (and any in ``exclude``) left out.
    defer_arrays : bool
        Leave large arrays of the result as :class:`LargeArray`, for
        :func:`write_document` (bounded memory for big sweeps).

    Examples
    --------
    >>> doc = document("sensitivity", ok=True, result={"results": []})
    >>> sorted(doc)
    ['kind', 'loop', 'ok', 'reasons', 'result', 'rfob_version', 'schema_version']
    """
    if kind not in KINDS:
        raise ValueError(f"unknown document kind {kind!r}")
    return {
        "kind": kind,
        "schema_version": SCHEMA_VERSION,
        "rfob_version": _version(),
        "ok": bool(ok),
        "reasons": [str(r) for r in reasons],
        "loop": None if loop is None else to_jsonable(loop),
        "result": to_jsonable(result, exclude, defer_arrays=defer_arrays),
    }


def dumps(doc: dict[str, Any]) -> str:
    """Serialise a document as strict JSON (no NaN/Infinity)."""
    return json.dumps(doc, indent=2, allow_nan=False)


_TOKEN = "\x00rfob-array-{}\x00"


def write_document(doc: dict[str, Any], stream: Any, *, format_rows: Any = None) -> None:
    """Write ``doc`` to ``stream`` as :func:`dumps` does, then a newline, streaming its :class:`LargeArray` s.

    Everything but the large arrays is laid out as by :func:`dumps`; each
    large array is written on one line, :data:`_STREAM_CHUNK` elements at a
    time (non-finite values as null, complex values as ``[re, im]``), so the
    memory used does not grow with its length.  The output is strict JSON.
    ``format_rows(values, pieces)``, e.g. :func:`rfob_cli.json_number_rows`,
    formats a chunk of a float array (shape ``(rows, per_row)``, each row
    laid out between ``pieces``) as :func:`json.dumps` would, faster; it may
    return None (then json.dumps does).
    """
    arrays: list = []

    def swap(obj: Any) -> Any:
        if isinstance(obj, LargeArray):
            arrays.append(obj.array)
            return _TOKEN.format(len(arrays) - 1)
        if isinstance(obj, dict):
            return {k: swap(v) for k, v in obj.items()}
        if isinstance(obj, list):
            return [swap(v) for v in obj]
        return obj

    text = dumps(swap(doc))
    placeholders = [json.dumps(_TOKEN.format(i)) for i in range(len(arrays))]
    pool = None
    if format_rows is not None and (os.cpu_count() or 1) > 1 and any(
            getattr(a, "size", 0) > _STREAM_CHUNK for a in arrays):
        from concurrent.futures import ThreadPoolExecutor

        import numpy as np

        format_rows(np.zeros((1, 1)), ["", ""])  # its first call (loading a kernel) here, not in two threads at once
        pool = ThreadPoolExecutor(max_workers=2, thread_name_prefix="rfob-json")
    try:
        for i, placeholder in enumerate(placeholders):
            head, text = text.split(placeholder, 1)
            stream.write(head)
            _write_array(arrays[i], stream, format_rows, pool)
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    stream.write(text + "\n")


def _in_order(pool: Any, fn: Any, items: Iterable) -> Iterable:
    """``fn(item)`` for each item, in order; with ``pool``, two ahead of the one being consumed (the
    C formatter releases the GIL: chunks are formatted on two cores while one is written, and at
    most three chunks' text is held)."""
    if pool is None:
        yield from map(fn, items)
        return
    from collections import deque

    ahead: deque = deque()
    for item in items:
        ahead.append(pool.submit(fn, item))
        if len(ahead) > 2:
            yield ahead.popleft().result()
    while ahead:
        yield ahead.popleft().result()


def _write_array(array: Any, stream: Any, format_rows: Any = None, pool: Any = None) -> None:
    import numpy as np

    a = np.asarray(array)
    if a.dtype.kind == "c":
        a = np.stack((a.real, a.imag), axis=-1)
    # a row of a multi-dimensional array: its numbers formatted flat, then put in this template
    template = json.dumps(np.zeros(a.shape[1:], np.int8).tolist()).replace("0", "{}") if a.ndim > 1 else None
    per_row = int(np.prod(a.shape[1:], dtype=np.int64)) if a.ndim > 1 else 1
    fast = format_rows if a.dtype.kind == "f" and per_row > 0 else None
    pieces = template.split("{}") if template is not None else ["", ""]
    stream.write("[")

    def formatted(lo: int) -> Any:
        chunk = a[lo:lo + _STREAM_CHUNK]
        return fast(chunk.reshape(chunk.shape[0], per_row), pieces) if fast is not None and chunk.size else None

    starts = range(0, a.shape[0], _STREAM_CHUNK)
    for lo, part in zip(starts, _in_order(pool if fast is not None else None, formatted, starts)):
        chunk = a[lo:lo + _STREAM_CHUNK]
        if part is not None:
            stream.write(", " + part if lo else part)
            continue
        part = json.dumps(chunk.reshape(-1).tolist(), allow_nan=True)[1:-1]
        if a.dtype.kind == "f":
            part = part.replace("-Infinity", "null").replace("Infinity", "null").replace("NaN", "null")
        if template is not None and per_row == 0:
            part = ", ".join([template] * chunk.shape[0])
        elif template is not None and chunk.size:
            items = iter(part.split(", "))
            part = ", ".join(map(template.format, *[items] * per_row))
        stream.write(", " + part if lo else part)
    stream.write("]")


def simulation_document(result: Any, report: Any, spec: Any = None) -> dict[str, Any]:
    """``rfob simulate``: verdict, metrics, the run, the true system and the settings.

    ``ok`` is "follows the model" and, with a ``spec`` (a SpecReport), "meets
    the spec"; ``result.spec`` says which.  Traces are not included (``--csv``
    writes them).
    """
    ok = report.validated and (spec is None or spec.met)
    reasons = tuple(report.reasons) + (() if spec is None else tuple(spec.reasons))
    return document("simulate", ok=ok, reasons=reasons, loop=result.loop,
                    result={
                        "follows_model": report.validated,
                        "judged_against": report.model.kind,
                        "spec": None if spec is None else {
                            "max_overshoot_percent": spec.spec.max_overshoot_percent,
                            "max_settling_time_s": spec.spec.max_settling_time_s,
                            "met": spec.met, "overshoot_percent": spec.overshoot_percent,
                            "settling_time_s": spec.settling_time_s},
                        "metrics": report.summary(),
                        "tolerance": report.tolerance,
                        "run": result.summary(),
                        "ideal_velocity": result.ideal_velocity,
                        "plant": result.plant,
                        "environment": result.environment,
                        "reference": _reference(result.reference),
                        "sensor": result.sensor,
                        "settings": result.settings,
                    })


def batch_document(loop: Any, batch: Any) -> dict[str, Any]:
    """``rfob simulate --runs N``: the Monte Carlo summary."""
    ok = batch.n_validated == batch.n_runs
    reasons = [] if ok else [f"{batch.n_runs - batch.n_validated} of {batch.n_runs} runs do not follow the model"]
    return document("simulate-batch", ok=ok, reasons=reasons, loop=loop, result={
        "n_runs": batch.n_runs,
        "n_validated": batch.n_validated,
        "judged_against": batch.model.kind,
        "n_diverged": batch.n_diverged,
        "fraction_validated": batch.fraction_validated,
        "worst_overshoot_percent": batch.worst_overshoot_percent,
        "worst_case": batch.worst_case,
        "spec": batch.spec,
        "samples_simulated": batch.samples_simulated,
        "wall_time_s": batch.wall_time_s,
    })


def _reference(ref: Any) -> Any:
    # A long CSV profile is summarised, not copied into the JSON.
    if getattr(ref, "kind", None) == "profile":
        return {"kind": "profile", "points": len(ref.profile_time_s)}
    return ref


def identification_document(result: Any, design: Any = None, *, design_requested: bool = False) -> dict[str, Any]:
    """``rfob identify``: every field but the traces (``--csv``), and the design on the estimates.

    ``ok``: every estimate converged and, when a design was asked for, the
    log gave its inputs and the design is feasible.
    """
    data = {f.name: getattr(result, f.name) for f in dataclasses.fields(result) if f.name != "traces"}
    data["design"] = None if design is None else to_jsonable(design, ("loop",))
    reasons = [] if result.converged else ["not every estimate converged"]
    if design_requested and design is None:
        reasons.append("--redesign: the log gives no design inputs (see the warnings)")
    elif design is not None and not design.feasible:
        reasons.append(f"no feasible design on the estimates: {design.reason}")
    return document("identify", ok=not reasons, reasons=reasons,
                    loop=None if design is None else design.loop, result=data)


def adaptive_document(adaptive: Any, fixed: Any, comparison: Any, metrics: Any, *,
                      scenario: dict[str, Any] | None = None, limit_cycle: Any = None) -> dict[str, Any]:
    """``rfob adapt``: scenario, updates, final design and loop, metrics, comparison, friction limit cycle.

    ``scenario``: its ``name`` (``custom`` once an option changed the preset), ``based_on`` (the preset) and
    ``changed`` (those options); the document adds every ``parameter`` of the scenario run.
    ``limit_cycle``: a :class:`~rfob_cli.adaptive.engine.FrictionLimitCycle` that explains why the run does
    not settle (its message is a reason), or None.
    """
    ok = bool(metrics.settled) and not adaptive.diverged
    reasons = []
    if adaptive.diverged:
        reasons.append("the adaptive run diverged")
    elif not metrics.settled:
        reasons.append("the adaptive run does not settle (2 % band)")
        if limit_cycle is not None:
            reasons.append(limit_cycle.message())
    about = dict(scenario or {"name": adaptive.scenario.name, "based_on": adaptive.scenario.name, "changed": []})
    about["parameters"] = to_jsonable(adaptive.scenario)
    run = adaptive.summary()
    del run["final_loop"]  # it is the document's loop
    return document("adapt", ok=ok, reasons=reasons, loop=adaptive.final_controller, result={
        "scenario": about,
        "limit_cycle": None if limit_cycle is None else limit_cycle.as_dict(),
        "adaptive": run,
        "final_design": None if adaptive.final_design is None
        else to_jsonable(adaptive.final_design, ("loop",)),
        "metrics": metrics.as_dict(),
        "fixed": None if fixed is None else fixed.summary(),
        "comparison": None if comparison is None else comparison.as_dict(),
    })

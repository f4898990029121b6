"""Reading a loop back from a JSON document (``rfob simulate --design FILE``).

Every command's ``--json`` document carries the same ``loop`` block
(:meth:`rfob_cli.loop.model.Loop.as_dict`); :func:`read_design_file` reads
it back from a ``design`` or ``check-bounds`` document of schema version 2,
or from the flat fields of a version-1 document.  Every field goes through
the validators of the command-line options (the plant, environment and
gains are required and checked against their tested ranges; the
controller's sample time, friction model, current limit and approach gains
take the Loop's defaults when absent), so an edited, truncated or foreign
file is a :class:`~rfob_cli.errors.ConfigError` naming the file and the
field, never a traceback.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from rfob_cli.errors import ConfigError
from rfob_cli.io.files import read_limited
from rfob_cli.loop.model import Env, Loop
from rfob_cli.loop.validation import (SAMPLE_TIME_RANGE_S, ParameterError, delay_samples, discretization,
                                      limited, number)

__all__ = ["read_design_file", "loop_from_dict", "MAX_DOCUMENT_BYTES"]

MAX_DOCUMENT_BYTES = 1024 * 1024
"""Largest design document read, 1 MiB (a design is a few kB)."""

SCHEMA_VERSIONS = (1, 2)
"""The schema versions of a design document this rfob reads."""

# loop field -> the LIMITS entry that validates it (same ranges as the flags)
_LIMITED = {
    "mass_kg": "mass", "thrust_n_per_a": "thrust", "g_v_rad_s": "gv", "alpha": "alpha",
    "beta": "beta", "g_dob_rad_s": "g_dob", "g_rfob_rad_s": "g_rfob", "c_f_per_kg": "c_f",
}


def _number(where: str, data: dict[str, Any], key: str, *, label: str | None = None,
            limit: str | None = None, zero_ok: bool = False, signed: bool = False,
            infinite_ok: bool = False, default: Any = None, hi: float | None = None,
            lo: float | None = None) -> float:
    # one field of a file through the validators of the flags (loop.validation),
    # the message naming the file and the field
    name = label or key
    value = data.get(key, default)
    try:
        if infinite_ok and (value is None or value == math.inf):
            return math.inf  # JSON has no inf: null stands for "no limit"
        if zero_ok and not isinstance(value, bool) and value == 0:
            return 0.0
        if limit is not None:
            return limited(limit, value)
        if lo is not None:
            return number(name, value, lo=lo, hi=hi)
        return number(name, value, lo=None if signed else 0.0, lo_open=True, hi=hi)
    except ParameterError as exc:
        raise ConfigError(f"{where}: field {name} {exc.detail}") from None


def _env(where: str, value: Any) -> Env:
    try:
        return Env(value)
    except (ValueError, TypeError):
        raise ConfigError(f"{where}: field env = {value!r} is not damping, stiff or stiff-damping") from None


def loop_from_dict(data: Any, where: str = "loop") -> Loop:
    """Validate a ``loop`` block (as :meth:`Loop.as_dict` writes it) into a :class:`Loop`.

    Derived values in the block (``alpha_g_rad_s``, the masses) are ignored:
    they are recomputed.

    Raises
    ------
    ConfigError
        A field is missing, not a number, or outside its tested range.

    Examples
    --------
    >>> from rfob_cli import design
    >>> from rfob_cli.loop.document import loop_from_dict
    >>> loop = design().loop
    >>> loop_from_dict(loop.as_dict()) == loop
    True
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: the loop block is missing or not an object")
    env = _env(where, data.get("env"))
    values: dict[str, Any] = {"env": env}
    for key, limit in _LIMITED.items():
        values[key] = _number(where, data, key, limit=limit)
    values["d_env_n_s_per_m"] = _number(where, data, "d_env_n_s_per_m", zero_ok=env is Env.STIFF,
                                        limit="d_env")
    values["k_env_n_per_m"] = _number(where, data, "k_env_n_per_m", zero_ok=env is Env.DAMPING,
                                      limit="k_env")
    # the model's missing term is 0, as Loop writes it (not a value to simulate against)
    for term, model in (("d_env_n_s_per_m", Env.STIFF), ("k_env_n_per_m", Env.DAMPING)):
        if env is model and values[term] != 0.0:
            raise ConfigError(f"{where}: field {term} must be 0 for the {model.value} environment "
                              f"(that model has no such term), got {values[term]:g}")
    # the ranges of --ts and of the exporter (where the controller's coefficients are finite):
    # a file holds no value that a command reading it would then blame on a flag
    values["sample_time_s"] = _number(where, data, "sample_time_s", default=1e-4, lo=SAMPLE_TIME_RANGE_S[0],
                                      hi=SAMPLE_TIME_RANGE_S[1])
    for key, default in (("viscous_friction_hat_n_s_per_m", 0.0), ("coulomb_friction_hat_n", 0.0)):
        values[key] = _number(where, data, key, zero_ok=True, default=default, hi=1e9)
    values["coulomb_smoothing_hat_m_per_s"] = _number(where, data, "coulomb_smoothing_hat_m_per_s",
                                                      default=1e-3, lo=1e-9, hi=1e3)
    values["disturbance_hat_n"] = _number(where, data, "disturbance_hat_n", signed=True, default=0.0,
                                          lo=-1e9, hi=1e9)
    values["current_limit_a"] = _number(where, data, "current_limit_a", infinite_ok=True)
    values["position_kp_per_s2"] = _number(where, data, "position_kp_per_s2", default=1200.0)
    values["position_kv_per_s"] = _number(where, data, "position_kv_per_s", default=90.0)
    try:
        for key in ("velocity_discretization", "dob_discretization", "rfob_discretization"):
            values[key] = discretization(key, data.get(key, "zoh"))
        values["delay_samples"] = delay_samples("delay_samples", data.get("delay_samples", 0))
    except ParameterError as exc:
        raise ConfigError(f"{where}: field {exc.parameter} {exc.detail}") from None
    return Loop(**values)


def _loop_v1(where: str, doc: dict[str, Any]) -> Loop:
    # schema version 1: flat alpha, beta, g_dob, g_rfob, c_f and an inputs block
    env = _env(where, doc.get("env"))
    inputs = doc.get("inputs")
    if not isinstance(inputs, dict):
        raise ConfigError(f"{where}: field inputs is missing")
    return Loop(
        env=env,
        mass_kg=_number(where, inputs, "mass", label="inputs.mass", limit="mass"),
        thrust_n_per_a=_number(where, inputs, "thrust", label="inputs.thrust", limit="thrust"),
        g_v_rad_s=_number(where, inputs, "gv", label="inputs.gv", limit="gv"),
        d_env_n_s_per_m=0.0 if env is Env.STIFF and inputs.get("d_env") is None
        else _number(where, inputs, "d_env", label="inputs.d_env", limit="d_env"),
        k_env_n_per_m=0.0 if env is Env.DAMPING and inputs.get("k_env") is None
        else _number(where, inputs, "k_env", label="inputs.k_env", limit="k_env"),
        alpha=_number(where, doc, "alpha", limit="alpha"),
        beta=_number(where, doc, "beta", limit="beta"),
        g_dob_rad_s=_number(where, doc, "g_dob", limit="g_dob"),
        g_rfob_rad_s=_number(where, doc, "g_rfob", limit="g_rfob"),
        c_f_per_kg=_number(where, doc, "c_f", limit="c_f"),
    )


def read_design_file(path: Path | str, option: str = "--design") -> Loop:
    """The loop of a document written by ``rfob design --json`` or ``rfob check-bounds --json``.

    ``option`` is the command-line option that named the file, for messages.

    Raises
    ------
    ConfigError
        Unreadable, too large or not JSON; not a design document; an
        unknown schema version; an infeasible design; a missing or invalid
        field (named, with the file, in the message).

    Examples
    --------
    >>> import json, tempfile, os
    >>> from rfob_cli import design, read_design_file
    >>> from rfob_cli.io.document import document, dumps
    >>> d = design(env='stiff')
    >>> path = os.path.join(tempfile.mkdtemp(), 'design.json')
    >>> _ = open(path, 'w').write(dumps(document('design', ok=d.ok, loop=d.loop, result=d)))
    >>> read_design_file(path) == d.loop
    True
    """
    where = f"{option} {path}"
    raw = read_limited(path, MAX_DOCUMENT_BYTES, where)
    try:
        doc = json.loads(raw.decode("utf-8"))  # NaN, Infinity: refused by the field that holds them
    except UnicodeDecodeError:
        raise ConfigError(f"{where}: not a JSON file (not UTF-8 text)") from None
    except RecursionError:
        raise ConfigError(f"{where}: not a JSON file (arrays or objects nested too deeply)") from None
    except ValueError as exc:  # JSONDecodeError, or int() of more digits than Python converts
        detail = exc.msg if isinstance(exc, json.JSONDecodeError) else "a number with too many digits"
        raise ConfigError(f"{where}: not a JSON file ({detail})") from None
    if not isinstance(doc, dict) or doc.get("kind") not in ("design", "check-bounds"):
        raise ConfigError(f"{where}: not written by `rfob design --json` (no \"kind\": \"design\")")
    if "schema_version" not in doc:
        raise ConfigError(f"{where}: no schema_version; this rfob reads design documents of schema_version "
                          f"{' or '.join(map(str, SCHEMA_VERSIONS))}")
    version = doc.get("schema_version")
    if type(version) is not int:  # true == 1 in Python; a version is an integer
        version = repr(version)[:40]
    if version == 2:
        if doc.get("ok") is not True:
            reasons = doc.get("reasons")
            why = "; ".join(map(str, reasons)) if isinstance(reasons, list) else repr(reasons)
            raise ConfigError(f"{where}: the design is not feasible ({why}); nothing to simulate")
        return loop_from_dict(doc.get("loop"), f"{where}: loop")
    if version == 1:
        if doc.get("feasible") is not True:
            raise ConfigError(f"{where}: the design is not feasible ({doc.get('reason')}); nothing to simulate")
        return _loop_v1(where, doc)
    raise ConfigError(f"{where}: schema_version {version} is not one this rfob reads "
                      f"({' or '.join(map(str, SCHEMA_VERSIONS))})")

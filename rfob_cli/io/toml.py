"""``--config FILE.toml``: the same keys as the command-line options.

Keys are the option names without ``--``, with ``-`` or ``_`` (e.g.
``k-env`` or ``k_env``).  Unknown keys and malformed files are errors
(:class:`~rfob_cli.errors.ConfigError`); the CLI lets explicit flags
override the file and validates every value with the rules of its flag.

Reading cannot run away: at most :data:`MAX_CONFIG_BYTES` are read (a
config is a few lines; ``/dev/zero`` ends at once), a number must fit a
float, and nesting too deep for the parser is an error, not a
RecursionError.
"""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path
from typing import Any

from rfob_cli.errors import ConfigError
from rfob_cli.io.files import read_limited

__all__ = ["load_config", "MAX_CONFIG_BYTES", "TEXT_KEYS"]

MAX_CONFIG_BYTES = 1024 * 1024
"""Largest config file read (1 MiB)."""


def _describe(value: Any) -> str:
    # a short account of a value for a message (a nested or long one is not echoed whole)
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 10 ** 30:
        return f"an integer of {len(str(abs(value)))} digits"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def load_config(path: Path, allowed: set[str], spellings: dict[str, str] | None = None,
                either: frozenset[str] = frozenset()) -> dict[str, Any]:
    """Read a TOML file and return its keys normalised to ``snake_case``.

    Parameters
    ----------
    path : Path
        The TOML file (at most :data:`MAX_CONFIG_BYTES`).
    allowed : set of str
        Accepted keys (``snake_case``).
    spellings : dict, optional
        Filled with ``snake_case`` key -> the key as the file spells it, for
        messages about a value (``k-env`` rather than ``k_env``).
    either : set of str, optional
        Keys whose value may be a number or a string (``sweep``'s ``k-env``:
        one value, or ``"LO:HI"``).

    Raises
    ------
    ConfigError
        Unreadable, too large or malformed file (including a number too long
        to parse or nesting too deep), unknown key, a non-scalar value, or
        an integer too large for a float.
    """
    raw = read_limited(path, MAX_CONFIG_BYTES, f"--config {path}")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"--config: {path} is not UTF-8 text") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"--config: {path} is not valid TOML: {exc}") from None
    except ValueError:  # int(): more digits than Python converts (sys.get_int_max_str_digits)
        raise ConfigError(f"--config: {path} is not valid TOML: an integer has more than "
                          f"{sys.get_int_max_str_digits()} digits") from None
    except RecursionError:
        raise ConfigError(f"--config: {path} is not valid TOML: arrays or tables nested too deeply") from None
    out: dict[str, Any] = {}
    for key, value in data.items():
        name = key.replace("-", "_")
        if name not in allowed:
            known = ", ".join(sorted(k.replace("_", "-") for k in allowed))
            raise ConfigError(f"--config: unknown key {_describe(key)} in {path}; known keys: {known}")
        if name in out:
            raise ConfigError(f"--config: key {key!r} in {path} is given twice (as - and _ spellings)")
        if name in either and isinstance(value, str):
            pass
        elif name in TEXT_KEYS:
            if not isinstance(value, str):
                raise ConfigError(f"--config: key {key!r} in {path} must be a string, got {_describe(value)}")
        elif isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"--config: key {key!r} in {path} must be a number, got {_describe(value)}")
        elif isinstance(value, int) and abs(value) > sys.float_info.max:
            raise ConfigError(f"--config: key {key!r} in {path} is too large to be a number ({_describe(value)})")
        out[name] = value
        if spellings is not None:
            spellings[name] = key
    return out


TEXT_KEYS = {"env", "projection", "current_hold", "columns", "time_unit", "position_unit", "current_unit",
             "force_unit", "objective", "discretization", "scenario", "contact"}
"""Keys whose value is text; every other key is a number."""

"""``--config FILE.toml``: the same keys as the command-line options.

Keys are the option names without ``--``, with ``-`` or ``_`` (e.g.
``k-env`` or ``k_env``).  Unknown keys and malformed files are errors
(:class:`~rfob_cli.errors.ConfigError`); the CLI lets explicit flags
override the file.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from rfob_cli.errors import ConfigError


def load_config(path: Path, allowed: set[str]) -> dict[str, Any]:
    """Read a TOML file and return its keys normalised to ``snake_case``.

    Parameters
    ----------
    path : Path
        The TOML file.
    allowed : set of str
        Accepted keys (``snake_case``).

    Raises
    ------
    ConfigError
        Unreadable or malformed file, unknown key, or a non-scalar value.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"--config: cannot read {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"--config: {path} is not UTF-8 text") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"--config: {path} is not valid TOML: {exc}") from None
    out: dict[str, Any] = {}
    for key, value in raw.items():
        name = key.replace("-", "_")
        if name not in allowed:
            known = ", ".join(sorted(k.replace("_", "-") for k in allowed))
            raise ConfigError(f"--config: unknown key {key!r} in {path}; known keys: {known}")
        if name in out:
            raise ConfigError(f"--config: key {key!r} in {path} is given twice (as - and _ spellings)")
        if name in TEXT_KEYS:
            if not isinstance(value, str):
                raise ConfigError(f"--config: key {key!r} in {path} must be a string, got {value!r}")
        elif isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"--config: key {key!r} in {path} must be a number, got {value!r}")
        out[name] = value
    return out


TEXT_KEYS = {"env", "projection", "current_hold", "columns", "time_unit", "position_unit", "current_unit",
             "force_unit"}
"""Keys whose value is text; every other key is a number."""

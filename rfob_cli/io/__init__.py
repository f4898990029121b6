"""Files in and out: atomic writes, TOML configs, the one CSV writer, the one JSON document.

Knows no domain type (it serialises by shape), so every package may use it.

Submodules are imported on use; the public API is :mod:`rfob_cli`.
"""

__all__ = ["files", "toml", "csvfiles", "document", "text"]

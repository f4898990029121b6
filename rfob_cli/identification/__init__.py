"""Identification from logs: reading logs (:mod:`.logs`) and RLS with projection,
eqs. (42)-(47) (:mod:`.identify`).

Submodules are imported on use; the public API is :mod:`rfob_cli`.
"""

__all__ = ["logs", "identify"]

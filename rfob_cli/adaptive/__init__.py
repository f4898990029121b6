"""The adaptive RFOB of Fig. 6: identification and re-design on the running loop.

Submodules are imported on use; the public API is :mod:`rfob_cli`.
"""

__all__ = ["engine"]

"""Plots (matplotlib only here): they draw result objects and never compute.

Submodules are imported on use; the public API is :mod:`rfob_cli`.
"""

__all__ = ["common", "analysis", "simulation", "identification", "adaptive"]

"""Numerical building blocks: cubic roots, discrete filters, step-response metrics.

Submodules are imported on use; the public API is :mod:`rfob_cli`.
"""

__all__ = ["cubic", "filters", "linalg", "margins", "stepinfo"]

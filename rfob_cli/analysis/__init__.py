"""Analysis of a given loop: the paper's checks (check-bounds), stability and root loci,
the DOB's sensitivity.

Submodules are imported on use; the public API is :mod:`rfob_cli`.
"""

__all__ = ["check", "stability", "sensitivity"]

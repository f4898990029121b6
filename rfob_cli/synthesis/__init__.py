"""Design by the rules of Sec. IV (:mod:`.rules`) and the vectorised sweep over
environments (:mod:`.sweep`), which calls the same rules.

Submodules are imported on use; the public API is :mod:`rfob_cli`.
"""

__all__ = ["rules", "sweep"]

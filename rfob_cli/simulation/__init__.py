"""The sampled closed loop: the C kernel and its Python twin (:mod:`.kernel`, the only
module that uses ctypes), one run and its validation against eq. (28) (:mod:`.run`),
Monte Carlo (:mod:`.montecarlo`), a performance specification (:mod:`.spec`).

Submodules are imported on use; the public API is :mod:`rfob_cli`.
"""

__all__ = ["kernel", "run", "montecarlo", "spec"]

"""The force loop and its parts: :class:`~rfob_cli.loop.model.Loop`, the Table I defaults,
input validation, the polynomials of eqs. (7)-(8), (12), (28), the block diagram and the
paper's constraints.

Submodules are imported on use; the public API is :mod:`rfob_cli`.
"""

__all__ = ["model", "validation", "polynomials", "blockdiagram", "constraints", "document"]

"""What every plot module shares: matplotlib on the Agg backend, and the atomic PNG write.

matplotlib is the optional extra ``plot``; it is imported only when a plot
is drawn.  Without it :func:`pyplot` raises :class:`MissingExtraError`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rfob_cli.errors import MissingExtraError
from rfob_cli.io.files import atomic_write

__all__ = ["pyplot", "save", "MISSING_MESSAGE"]

MISSING_MESSAGE = 'install the plot extra: pip install "rfob[plot]"'


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend, or :class:`MissingExtraError`.

    The one place every plot module (analysis, simulation, identification,
    adapt) gets matplotlib from.
    """
    try:
        import matplotlib
    except ImportError:
        raise MissingExtraError(MISSING_MESSAGE) from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(plt: Any, fig: Any, path: Path | str, dpi: int = 120) -> Path:
    """Write ``fig`` as a PNG atomically (:func:`rfob_cli.io.files.atomic_write`) and close it."""
    target = Path(path)
    try:
        atomic_write(target, lambda handle: fig.savefig(handle, format="png", dpi=dpi))
    finally:
        plt.close(fig)
    return target

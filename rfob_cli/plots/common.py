"""What every plot module shares: matplotlib on the Agg backend, and the atomic PNG write.

matplotlib is the optional extra ``plot``; it is imported only when a plot
is drawn.  Without it :func:`pyplot` raises :class:`MissingExtraError` whose
message is a command that works from where ``rfob`` was installed
(:func:`install_hint`).
"""

from __future__ import annotations

import json
import shlex
import sys
from pathlib import Path
from typing import Any, Callable, Optional
from urllib.parse import unquote, urlparse

from rfob_cli.errors import MissingExtraError
from rfob_cli.io.files import atomic_write

__all__ = ["pyplot", "save", "png_bytes", "install_hint", "missing_message", "DISTRIBUTION"]

DISTRIBUTION = "rfob"


def _direct_url(dist_name: str) -> Optional[dict]:
    """The PEP 610 ``direct_url.json`` of the installed distribution.

    None when installed from an index or unknown.  Every distribution of that
    name on the path is asked (a stale ``rfob.egg-info`` in the working
    directory may come first and carries none).
    """
    try:
        from importlib import metadata

        texts = [d.read_text("direct_url.json") for d in metadata.distributions(name=dist_name)]
    except Exception:  # pragma: no cover - broken metadata
        return None
    for text in texts:
        try:
            data = json.loads(text) if text else None
        except ValueError:
            continue
        if isinstance(data, dict):
            return data
    return None


def _source_tree() -> Optional[Path]:
    """The checkout this package is imported from (run from source, not installed), else None."""
    root = Path(__file__).resolve().parents[2]
    try:
        text = (root / "pyproject.toml").read_text(encoding="utf-8")
    except OSError:
        return None
    return root if f'name = "{DISTRIBUTION}"' in text else None


def install_hint(direct_url: Callable[[str], Optional[dict]] = _direct_url,
                 source_tree: Callable[[], Optional[Path]] = _source_tree,
                 python: Optional[str] = None) -> str:
    """The command that installs the plot extra into this interpreter's environment.

    From a local checkout (``pip install .``, ``pip install -e .`` or a path:
    ``direct_url.json`` names a ``file:`` directory) the extra of that checkout,
    by absolute path, so that it works from any directory; from a VCS URL that
    URL with the extra; run from a source tree (not installed) that tree;
    from an index (no ``direct_url.json``) ``rfob[plot]``.
    Always run by this interpreter (``python -m pip``) so it lands in the
    environment ``rfob`` runs in.
    """
    py = shlex.quote(python or sys.executable or "python")
    info = direct_url(DISTRIBUTION)
    url = (info or {}).get("url", "")
    if url.startswith("file:") and "dir_info" in (info or {}):
        path = unquote(urlparse(url).path)
        target = shlex.quote(f"{path}[plot]")
        return f"{py} -m pip install {target}"
    if url and "vcs_info" in (info or {}):
        vcs = info["vcs_info"].get("vcs", "git")
        return f"{py} -m pip install {shlex.quote(f'{DISTRIBUTION}[plot] @ {vcs}+{url}')}"
    tree = source_tree() if info is None else None
    if tree is not None:
        return f"{py} -m pip install {shlex.quote(f'{tree}[plot]')}"
    return f"{py} -m pip install {shlex.quote(DISTRIBUTION + '[plot]')}"


def missing_message() -> str:
    """The message of :class:`MissingExtraError` when matplotlib is missing."""
    py = shlex.quote(sys.executable or "python")
    return f"plots need matplotlib; install the plot extra: {install_hint()} (or: {py} -m pip install matplotlib)"


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend, or :class:`MissingExtraError`.

    The one place every plot module (analysis, simulation, identification,
    adapt) gets matplotlib from.
    """
    try:
        import matplotlib
    except ImportError:
        raise MissingExtraError(missing_message()) from None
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


def png_bytes(plt: Any, fig: Any, dpi: int = 100) -> bytes:
    """``fig`` as PNG bytes (to embed in a page), closed after."""
    import io

    buffer = io.BytesIO()
    try:
        fig.savefig(buffer, format="png", dpi=dpi)
    finally:
        plt.close(fig)
    return buffer.getvalue()

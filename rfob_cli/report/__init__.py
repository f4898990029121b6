"""The design report (``rfob report``): one self-contained HTML page a design can be reviewed and archived by.

:mod:`rfob_cli.report.contents` gathers the result objects (design, checks, prediction, stability,
frequency response, simulation, export) of one loop; :mod:`rfob_cli.report.html` formats them, with
the figures of :mod:`rfob_cli.plots` embedded as PNG, into one HTML string (inline CSS, no script,
no external URL).  Neither module writes a file: the command does, atomically.

Submodules are imported on use; the public API is :mod:`rfob_cli`.
"""

__all__ = ["contents", "html"]

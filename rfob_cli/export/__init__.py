"""The discrete-time controller an engineer flashes (``rfob export``).

:mod:`.controller` checks and packages it; :mod:`.c_source`,
:mod:`.python_source` and :mod:`.markdown` render it.  Every number comes
from :func:`rfob_cli.loop.discretization.controller_coefficients`, the
source the simulation kernel reads.
"""

__all__ = ["controller", "c_source", "python_source", "markdown"]

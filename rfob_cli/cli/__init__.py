"""The command-line interface: the only package that knows typer, rich, stderr and exit codes."""

import os

# Every matrix a command factors is at most ~20 x 20: BLAS threads only cost start-up and CPU there
# (measured: rfob check-bounds 1.70x the baseline's CPU time with them). A user's setting is kept.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from rfob_cli.cli.app import app, main, run  # noqa: E402

__all__ = ["app", "main", "run"]

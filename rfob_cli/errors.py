"""Exception hierarchy of rfob.

Domain modules raise these; only :mod:`rfob_cli.cli.app` maps them to exit codes
and messages.  Invalid input is an exception; an unmet design constraint is
a finding in a report, never an exception.
"""


class RfobError(Exception):
    """Base class of every error rfob raises on purpose."""


class InvalidInputError(RfobError, ValueError):
    """A parameter is out of its allowed range (zero, negative, NaN, ...).

    The message names the option, the offending value and the allowed range.
    """


class ParameterError(InvalidInputError):
    """An :class:`InvalidInputError` that knows which parameter was wrong."""

    def __init__(self, parameter: str, message: str) -> None:
        super().__init__(f"{parameter}: {message}")
        self.parameter = parameter
        self.detail = message

    def __reduce__(self):
        # picklable (raised on a distributed worker, re-raised by the client)
        return (type(self), (self.parameter, self.detail))


class ConfigError(InvalidInputError):
    """A configuration or design file is unreadable, malformed or mismatched."""


class DataError(InvalidInputError):
    """A data file (log, profile) is malformed: missing column, bad cell, ..."""


class UndeterminedError(RfobError):
    """A computation gave no finite, determined result on valid input.

    A finding, not bad input (the CLI exits 1): e.g. an identification
    whose estimate, covariance or residual is NaN or infinite, or whose
    information matrix is singular to working precision.  The message
    names what failed, where, and what to change.
    """


class MissingExtraError(RfobError):
    """An optional extra (e.g. matplotlib for ``--plot``) is not installed."""


class ClusterError(RfobError):
    """A Dask scheduler cannot be reached, or its cluster cannot run the campaign."""

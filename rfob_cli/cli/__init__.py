"""The command-line interface: the only package that knows typer, rich, stderr and exit codes."""

from rfob_cli.cli.app import app, main

__all__ = ["app", "main"]

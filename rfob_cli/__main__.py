"""``python -m rfob_cli``: the same as the ``rfob`` console script."""

from rfob_cli.cli.app import run

if __name__ == "__main__":
    run()

"""``python -m rfob_cli``: the same as the ``rfob`` console script."""

from rfob_cli.cli.app import main

if __name__ == "__main__":
    main()

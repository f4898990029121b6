"""pytest configuration: hypothesis profiles.

Under CI (the CI environment variable set) hypothesis is derandomized, so a
submission's CI run explores the same examples every time: a property test
cannot pass on one run and fail on the next.  Locally the default profile
explores new examples on every run (and remembers failures).
"""

import os

import pytest
from hypothesis import settings

settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


@pytest.fixture
def unwritable_dir(tmp_path):
    """A directory no file can be created in: read-only for a user; /proc (Linux) for root."""
    from pathlib import Path

    if os.geteuid() != 0:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        yield ro
        ro.chmod(0o700)
    elif Path("/proc/self").is_dir():
        yield Path("/proc")
    else:
        pytest.skip("running as root without /proc: no unwritable directory to try")

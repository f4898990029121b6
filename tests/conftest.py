"""pytest configuration: hypothesis profiles.

Under CI (the CI environment variable set) hypothesis is derandomized, so a
submission's CI run explores the same examples every time: a property test
cannot pass on one run and fail on the next.  Locally the default profile
explores new examples on every run (and remembers failures).
"""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

"""Test configuration: under CI (``CI`` set) hypothesis runs derandomised, so a submission's run is repeatable;
locally it explores new examples on every run (and remembers failures in .hypothesis/)."""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
settings.register_profile("dev", deadline=None, print_blob=True)
settings.load_profile("ci" if os.environ.get("CI") else "dev")

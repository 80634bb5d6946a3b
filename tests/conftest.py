"""Test configuration: under CI (``CI`` set) hypothesis runs derandomised, so a submission's run is repeatable;
locally it explores new examples on every run (and remembers failures in .hypothesis/).

``POSEKIT_FUZZ=1`` (``make fuzz``) selects the ``fuzz`` profile: the same settings, and the fuzz suite
(tests/test_fuzz*.py, through ``strategies.fuzz_settings``) runs 100 times its usual number of examples."""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
settings.register_profile("dev", deadline=None, print_blob=True)
_base = "ci" if os.environ.get("CI") else "dev"
settings.register_profile("fuzz", parent=settings.get_profile(_base))
settings.load_profile("fuzz" if os.environ.get("POSEKIT_FUZZ") == "1" else _base)

"""Test configuration: under CI (``CI`` set) hypothesis runs derandomised, so a submission's run is repeatable;
locally it explores new examples on every run (and remembers failures in .hypothesis/).

``POSEKIT_FUZZ=1`` (``make fuzz``) selects the ``fuzz`` profile: the same settings, and the fuzz suite
(tests/test_fuzz*.py, through ``strategies.fuzz_settings``) runs 100 times its usual number of examples.

Rendered synthetic scenes are shared by the whole test session through one fresh scene cache
(``posekit_scene_cache``, which overrides the fixture of ``posekit.testing.plugin``): posekit's own tests never read
or write the user's cache, so a changed renderer is always tested on fresh renders.
"""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
settings.register_profile("dev", deadline=None, print_blob=True)
_base = "ci" if os.environ.get("CI") else "dev"
settings.register_profile("fuzz", parent=settings.get_profile(_base))
settings.load_profile("fuzz" if os.environ.get("POSEKIT_FUZZ") == "1" else _base)


@pytest.fixture(scope="session")
def posekit_scene_cache(tmp_path_factory):
    """One scene cache for the session, in a temporary folder."""
    from posekit.regress import SceneCache

    return SceneCache(tmp_path_factory.mktemp("scene-cache"))

"""Test configuration: under CI (``CI`` set) hypothesis runs derandomised, so a submission's run is repeatable;
locally it explores new examples on every run (and remembers failures in .hypothesis/).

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
settings.load_profile("ci" if os.environ.get("CI") else "dev")


@pytest.fixture(scope="session")
def posekit_scene_cache(tmp_path_factory):
    """One scene cache for the session, in a temporary folder."""
    from posekit.regress import SceneCache

    return SceneCache(tmp_path_factory.mktemp("scene-cache"))

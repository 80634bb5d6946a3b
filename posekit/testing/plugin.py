"""pytest plugin: synthetic scenes rendered once and shared, for tests of pose estimators.

Fixtures:

* ``posekit_scene`` (session): a factory ``posekit_scene(spec, frames=None, size=None) -> Path`` returning a
  scene folder (``scene.json``, ``images/``, ``groundtruth.tum``) rendered once into the scene cache
  (:class:`posekit.regress.SceneCache`) and reused by every test of the session and by later sessions.
  ``spec`` is a name from posekit's ``synthetic_data/`` (``"charuco_default"``), a spec file path or a
  :class:`posekit.synth.SceneSpec`; ``size`` is ``(width, height)``. Treat the folder as read-only.
* ``posekit_scene_cache`` (session): the :class:`~posekit.regress.SceneCache`; override it (say in a
  ``conftest.py``) to put the cache elsewhere.

The cache folder is ``--posekit-cache DIR`` on the command line, else the ``posekit_cache`` ini option
(relative to the rootdir), else the user cache (``$XDG_CACHE_HOME/posekit/scenes`` or ``~/.cache/posekit/scenes``).

Load it with ``-p posekit.testing.plugin`` or ``pytest_plugins = ["posekit.testing.plugin"]``; posekit's
``pytest11`` entry point is named after this module, so that the two together register it once.
posekit (numpy, OpenCV) is imported by the fixtures only, not when pytest loads the plugin.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("posekit", "posekit synthetic scenes")
    group.addoption("--posekit-cache", dest="posekit_cache", default=None, metavar="DIR",
                    help="folder of posekit's rendered-scene cache (default: the user cache)")
    parser.addini("posekit_cache", "folder of posekit's rendered-scene cache (relative to the rootdir)", default="")


@pytest.fixture(scope="session")
def posekit_scene_cache(pytestconfig: pytest.Config) -> Any:
    """The :class:`posekit.regress.SceneCache` shared by the session."""
    from posekit.regress import SceneCache

    # a plugin loaded late (pytest_plugins in a test module) may have missed the option parsing: then defaults
    root = pytestconfig.getoption("posekit_cache", default=None)
    if not root:
        try:
            ini = pytestconfig.getini("posekit_cache")
        except ValueError:
            ini = ""
        root = str(pytestconfig.rootpath / ini) if ini else None
    return SceneCache(root)


@pytest.fixture(scope="session")
def posekit_scene(posekit_scene_cache: Any) -> Callable[..., Path]:
    """``posekit_scene(spec, frames=None, size=None) -> Path``: a cached scene folder (see the module docstring)."""

    def scene(spec: Any, frames: int | None = None, size: tuple[int, int] | None = None) -> Path:
        return posekit_scene_cache.scene(spec, frames=frames, size=size)

    return scene

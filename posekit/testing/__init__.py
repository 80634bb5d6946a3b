"""Assertions for tests of pose estimators, in the manner of ``numpy.testing``, and a pytest plugin.

* :func:`assert_rotations_close`: quaternions ``[w, x, y, z]`` (sign-insensitive: ``q`` and ``−q`` are equal);
* :func:`assert_poses_close`: :class:`~posekit.pose.Pose` batches (rotation angle and translation distance);
* :func:`assert_trajectories_close`: an estimated :class:`~posekit.trajectory.Trajectory` against a reference
  after association and alignment (posekit's APE, :mod:`posekit.evaluate`).

Each raises :class:`AssertionError` whose message names the worst element (index, or frame timestamp and name),
its error and the limit, and how many elements are off; bad input (a zero quaternion, mismatched shapes) raises
:class:`~posekit.errors.PosekitError`. The pytest plugin (``posekit_scene`` fixture) is
:mod:`posekit.testing.plugin`.

The assertions load lazily (``import posekit.testing.plugin``, which pytest does at start-up, imports no numpy).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ._assert import assert_poses_close, assert_rotations_close, assert_trajectories_close

__all__ = ["assert_rotations_close", "assert_poses_close", "assert_trajectories_close"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from . import _assert

        value = getattr(_assert, name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'posekit.testing' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__

"""posekit: camera orientation with quaternions.

Conventions (see README): quaternions are ``[w, x, y, z]`` (scalar first, Hamilton product, active rotation);
poses are named target-first (``cam_from_world`` maps world points into the camera); a
:class:`~posekit.trajectory.Trajectory` holds ``world_from_cam`` poses.

Sub-modules load lazily, so ``import posekit`` stays light: ``posekit.quat``, ``posekit.Pose``, ...
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

# public name -> "module:attribute" (module alone for sub-modules)
_LAZY = {
    "quat": "posekit.quat",
    "interp": "posekit.interp",
    "average": "posekit.average",
    "trajectory": "posekit.trajectory",
    "smooth": "posekit.smooth",
    "evaluate": "posekit.evaluate",
    "io": "posekit.io",
    "synth": "posekit.synth",
    "estimate": "posekit.estimate",
    "plot": "posekit.plot",
    "regress": "posekit.regress",
    "testing": "posekit.testing",
    "Pose": "posekit.pose:Pose",
    "Trajectory": "posekit.trajectory:Trajectory",
    "Quaternion": "posekit.quaternion:Quaternion",
    "PosekitError": "posekit.errors:PosekitError",
    "ConvergenceError": "posekit.errors:ConvergenceError",
    "slerp": "posekit.interp:slerp",
    "nlerp": "posekit.interp:nlerp",
    "Slerp": "posekit.interp:Slerp",
    "Squad": "posekit.interp:Squad",
    "RotationSpline": "posekit.interp:RotationSpline",
    "average_rotations": "posekit.average:average_rotations",
    "average_poses": "posekit.average:average_poses",
    "rotation_graph": "posekit.graph:rotation_graph",
    "RotationGraphResult": "posekit.graph:RotationGraphResult",
    "graph": "posekit.graph",
    "sync": "posekit.sync",
    "choices": "posekit.choices",
    "read_trajectory": "posekit.io:read_trajectory",
    "write_trajectory": "posekit.io:write_trajectory",
}

__all__ = sorted(_LAZY) + ["__version__"]


def __getattr__(name: str) -> Any:
    target = _LAZY.get(name)
    if target is None:
        raise AttributeError(f"module 'posekit' has no attribute {name!r}")
    module_name, _, attr = target.partition(":")
    module = importlib.import_module(module_name)
    value = getattr(module, attr) if attr else module
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__

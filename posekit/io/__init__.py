"""Trajectory files: a format registry (:mod:`posekit.io.registry`) plus one module per format, each converting
to and from :class:`~posekit.Trajectory` at the boundary.

``read_trajectory(path, format=None, **options)`` / ``write_trajectory(path, trajectory, format=None, **options)``
handle every registered format; the built-in ones are

========  ==============================================================  ==========================
format    file                                                            stored direction
========  ==============================================================  ==========================
tum       ``timestamp tx ty tz qx qy qz qw`` (:mod:`posekit.io.tum`)        world_from_cam
kitti     12 numbers, row-major 3x4 ``[R | c]`` (:mod:`posekit.io.kitti`)  world_from_cam
euroc     ``#timestamp [ns], p_x, p_y, p_z, q_w, q_x, q_y, q_z``            world_from_body
colmap    sparse model folder, text or binary (:mod:`posekit.io.colmap`)  cam_from_world
json      posekit JSON, lossless (:mod:`posekit.io.posekit_json`)         world_from_cam
========  ==============================================================  ==========================

and, for renderers (the OpenGL camera, x right, y up, z back, converted at the edge: :mod:`posekit.io._render`),
``nerfstudio`` (``transforms.json`` of nerfstudio and instant-ngp, with intrinsics) and ``camera-path``
(nerfstudio's ``camera_path.json``), both :mod:`posekit.io.nerfstudio`, and ``gltf`` (``.gltf`` / ``.glb``, a
camera animation, :mod:`posekit.io.gltf`).

The format comes from ``format=``; else the path and the content (:mod:`posekit.io.registry` gives the rules:
``.tum`` → tum; ``.kitti`` → kitti; ``.csv`` → euroc; ``.json`` → json; a folder (or, for writing, a path
without extension), or a ``cameras/images/points3D/rigs/frames`` ``.txt``/``.bin`` file → colmap; ``.txt`` →
by content, tum when the content does not say; else the content: ``{`` → json, commas → euroc, 8 numbers →
tum, 12 → kitti). A trajectory always comes back as ``world_from_cam``.

Every reader takes the duplicate policy ``duplicates="first" | "last" | "mean" | "error"`` (default ``first``,
with a :class:`~posekit.sync.DuplicateTimestampsWarning` naming the file, the count and the first repeated
line) and ``sort=False`` (decreasing timestamps are an error naming the line unless ``sort=True``); see
:func:`posekit.sync.apply_stamp_policy`. Readers raise :class:`~posekit.errors.PosekitError` (a ``ValueError``)
naming the file and line on a malformed line or a quaternion whose norm is off 1 by more than
``QUAT_NORM_TOL`` (within it, it is normalised). Writers are atomic (temporary file, then rename). Only posekit
JSON keeps covariance, names and extras; COLMAP keeps names (and timestamps through them); the others keep
poses and timestamps only.

This package module imports nothing heavy; the format modules load when a format is first used.
"""

from __future__ import annotations

import importlib
from typing import Any

from .registry import (
    FORMATS,
    Format,
    check_format,
    detect_format,
    format_names,
    format_trajectory,
    get_format,
    parse_trajectory,
    read_trajectory,
    register_format,
    sniff_text,
    write_trajectory,
)

__all__ = [
    "read_trajectory",
    "write_trajectory",
    "parse_trajectory",
    "format_trajectory",
    "detect_format",
    "check_format",
    "sniff_text",
    "register_format",
    "get_format",
    "format_names",
    "Format",
    "FORMATS",
    "QUAT_NORM_TOL",
    "read_tum",
    "write_tum",
    "read_kitti",
    "write_kitti",
    "read_euroc",
    "write_euroc",
    "read_colmap",
    "write_colmap",
    "read_json",
    "write_json",
]

# the per-format functions, loaded on first use: name -> module
_LAZY = {
    "QUAT_NORM_TOL": "._common",
    "read_tum": ".tum",
    "write_tum": ".tum",
    "read_kitti": ".kitti",
    "write_kitti": ".kitti",
    "read_euroc": ".euroc",
    "write_euroc": ".euroc",
    "read_colmap": ".colmap",
    "write_colmap": ".colmap",
    "read_json": ".posekit_json",
    "write_json": ".posekit_json",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'posekit.io' has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value

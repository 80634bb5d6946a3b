"""Synthetic scenes with exact ground truth: scene specs, camera motions, the renderer, scene folders.

* :func:`load_spec` reads and validates a spec (``synthetic_data/*.json``), returning a :class:`SceneSpec`;
* :func:`render_scene` renders it into a scene folder (``scene.json``, ``images/``, ``groundtruth.tum``);
* :func:`read_scene` parses a scene folder (from this renderer or any other tool) into a :class:`Scene`;
* :func:`random_view_graph` makes a view graph of relative rotations with known truth (noise, outlier edges)
  for :func:`posekit.graph.rotation_graph`, and :func:`aligned_rotation_errors` scores an estimate of it.

Heavy dependencies (OpenCV) load inside the functions that use them.
"""

from __future__ import annotations

from .graph import ViewGraph, aligned_rotation_errors, random_view_graph
from .scene import Camera, Frame, Scene, read_scene, render_scene, resolve_progress
from .spec import CameraSpec, SceneSpec, load_spec, spec_from_dict

__all__ = [
    "Camera",
    "CameraSpec",
    "Frame",
    "Scene",
    "SceneSpec",
    "ViewGraph",
    "aligned_rotation_errors",
    "load_spec",
    "random_view_graph",
    "read_scene",
    "render_scene",
    "resolve_progress",
    "spec_from_dict",
]

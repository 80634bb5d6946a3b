"""pycolmap cross-checks, converted at this edge: COLMAP's pixel centres are at ``+0.5`` of OpenCV's.

pycolmap puts the centre of the top-left pixel at ``(0.5, 0.5)``, OpenCV at ``(0, 0)``: the principal point
handed to pycolmap is ``c + 0.5`` (and 2D points are passed in OpenCV pixels + 0.5).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import PosekitError
from ..pose import Pose

__all__ = ["colmap_camera", "colmap_absolute_pose", "colmap_relative_rotation"]


def colmap_camera(K: np.ndarray, dist: np.ndarray, width: int, height: int) -> Any:
    """A ``pycolmap.Camera`` for an OpenCV camera: PINHOLE, OPENCV or FULL_OPENCV (when ``k3 ≠ 0``)."""
    import pycolmap

    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2] + 0.5, K[1, 2] + 0.5
    d = np.asarray(dist, dtype=np.float64).reshape(-1)
    if not np.any(d):
        return pycolmap.Camera(model="PINHOLE", width=width, height=height, params=[fx, fy, cx, cy])
    if d.size < 5 or d[4] == 0:
        return pycolmap.Camera(model="OPENCV", width=width, height=height, params=[fx, fy, cx, cy, *d[:4]])
    params = [fx, fy, cx, cy, d[0], d[1], d[2], d[3], d[4], 0.0, 0.0, 0.0]
    return pycolmap.Camera(model="FULL_OPENCV", width=width, height=height, params=params)


def colmap_absolute_pose(
    image_points: np.ndarray, object_points: np.ndarray, camera: Any, max_error_px: float = 4.0, seed: int = 0
) -> tuple[Pose, np.ndarray | None, int] | None:
    """``pycolmap.estimate_and_refine_absolute_pose`` on OpenCV pixel coordinates ``(n, 2)`` and points ``(n, 3)``.

    Returns ``(cam_from_world, covariance as pycolmap gives it (6, 6) or None, number of inliers)`` or ``None``
    when pycolmap finds no pose.
    """
    import pycolmap

    est = pycolmap.AbsolutePoseEstimationOptions()
    est.ransac.max_error = float(max_error_px)
    est.ransac.random_seed = int(seed)
    ref = pycolmap.AbsolutePoseRefinementOptions()
    out = pycolmap.estimate_and_refine_absolute_pose(
        np.ascontiguousarray(image_points, dtype=np.float64) + 0.5,
        np.ascontiguousarray(object_points, dtype=np.float64),
        camera,
        est,
        ref,
        return_covariance=True,
    )
    if out is None:
        return None
    cov = out.get("covariance")
    return Pose.from_pycolmap(out["cam_from_world"]), None if cov is None else np.asarray(cov), int(out["num_inliers"])


def colmap_relative_rotation(
    points1: np.ndarray, points2: np.ndarray, camera: Any, max_error_px: float = 1.0, seed: int = 0
) -> tuple[np.ndarray, int] | None:
    """``pycolmap.estimate_relative_pose`` on OpenCV pixel matches ``(n, 2)``; returns ``(cam2_from_cam1``
    quaternion ``[w, x, y, z]``, inliers) or ``None``. ``RANSACOptions`` are passed explicitly (pycolmap 4.2.1
    fails with "max_error > 0" without them)."""
    import pycolmap

    if len(points1) != len(points2):
        raise PosekitError(f"points2: expected {len(points1)} points to match points1, got {len(points2)}")
    opt = pycolmap.RANSACOptions()
    opt.max_error = float(max_error_px)
    opt.random_seed = int(seed)
    p1 = np.ascontiguousarray(points1, dtype=np.float64) + 0.5
    p2 = np.ascontiguousarray(points2, dtype=np.float64) + 0.5
    out = pycolmap.estimate_relative_pose(camera, p1, camera, p2, opt)
    if out is None:
        return None
    return Pose.from_pycolmap(out["cam2_from_cam1"]).quat, int(out["num_inliers"])

"""The camera at the edge of the renderer formats (nerfstudio, camera-path, glTF): the two camera frames and the
per-frame camera data that a trajectory carries in its ``extras``.

Camera frames (``CAMERA_FRAMES``):

* ``"opencv"``: posekit's own, x right, y down, z forward (the camera looks along +z);
* ``"opengl"``: nerfstudio, instant-ngp, Blender, three.js and glTF, x right, y up, z back (the camera looks
  along −z).

They differ by negating the camera's y and z axes: ``world_from_cam_gl = world_from_cam_cv @ diag(1, -1, -1)``
(the same matrix turns one back into the other). Only a format's reader and writer convert; inside posekit
every camera is OpenCV's.

Per-frame camera data (``Trajectory.extras`` keys, first dimension N):

* ``"intrinsics"`` ``(N, 6)`` float64: ``fx, fy, cx, cy, w, h`` in pixels, as the file gives them (nerfstudio's
  principal point is in its own pixel convention: the top-left pixel's centre at ``(0.5, 0.5)``);
* ``"distortion"`` ``(N, 4)``: ``k1, k2, p1, p2`` (OpenCV's order);
* ``"fov_deg"`` ``(N,)``: the vertical field of view, degrees;
* ``"image_size"`` ``(N, 2)`` int64: width and height in pixels.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .. import quat as Q
from .._checks import as_real
from ..errors import PosekitError
from ..pose import Pose

__all__ = [
    "CAMERA_FRAMES",
    "CV_FROM_GL",
    "INTRINSICS",
    "DISTORTION",
    "FOV",
    "SIZE",
    "matrices_from_pose",
    "pose_from_matrices",
    "camera_fov_size",
    "intrinsics_of",
    "check_frame",
    "DEFAULT_FOV_DEG",
    "DEFAULT_SIZE",
]

CAMERA_FRAMES = ("opencv", "opengl")
# camera-frame change between OpenCV and OpenGL cameras (its own inverse)
CV_FROM_GL = np.diag([1.0, -1.0, -1.0])
INTRINSICS = "intrinsics"
DISTORTION = "distortion"
FOV = "fov_deg"
SIZE = "image_size"
DEFAULT_FOV_DEG = 60.0
DEFAULT_SIZE = (1920, 1080)


def check_frame(frame: Any) -> str:
    """A camera frame name (``"opencv"`` or ``"opengl"``), else a PosekitError naming it."""
    if frame not in CAMERA_FRAMES:
        raise PosekitError(f"camera_frame: expected one of {', '.join(CAMERA_FRAMES)}, got {frame!r}")
    return str(frame)


def matrices_from_pose(world_from_cam: Pose, frame: str = "opencv") -> np.ndarray:
    """``world_from_cam`` 4x4 matrices ``(N, 4, 4)`` (camera to world) of posekit (OpenCV-camera) poses ``(N,)``,
    with the camera axes of ``frame``: for ``"opengl"`` the rotation's y and z columns are negated."""
    frame = check_frame(frame)
    q = np.asarray(world_from_cam.quat, dtype=np.float64).reshape(-1, 4)
    c = np.asarray(world_from_cam.translation, dtype=np.float64).reshape(-1, 3)
    m = np.zeros((len(q), 4, 4))
    m[:, :3, :3] = Q.to_matrix(q)
    if frame == "opengl":
        m[:, :3, :3] = m[:, :3, :3] @ CV_FROM_GL
    m[:, :3, 3] = c
    m[:, 3, 3] = 1.0
    return m


def pose_from_matrices(mats: np.ndarray, frame: str, where: Any = "matrices") -> Pose:
    """posekit ``world_from_cam`` poses (OpenCV camera) of camera-to-world matrices ``(N, 3|4, 4)`` whose camera
    axes are ``frame``'s. A rotation block that is not a rotation (off orthonormal by more than 1e-3, or a
    reflection) is an error naming ``where(i)`` (or ``where``) and the entry."""
    frame = check_frame(frame)
    m = np.asarray(mats, dtype=np.float64)
    r = m[:, :3, :3] @ CV_FROM_GL if frame == "opengl" else m[:, :3, :3]
    for i in range(len(r)):
        err = float(np.abs(r[i].T @ r[i] - np.eye(3)).max())
        if not (err <= 1e-3) or not np.linalg.det(r[i]) > 0:
            name = where(i) if callable(where) else f"{where}[{i}]"
            raise PosekitError(f"{name}: the 3x3 block is not a rotation (R^T R off the identity by {err:.3g}, "
                               f"det {np.linalg.det(r[i]):.3g}); expected a rigid camera-to-world matrix")
    # re-orthonormalise the tiny float32 errors away (polar factor through the SVD)
    u, _, vt = np.linalg.svd(r)
    r = u @ vt
    return Pose(Q.from_matrix(r), m[:, :3, 3])


def positive_number(x: Any, name: str) -> float:
    """A positive finite number (a numeric string too: keyframe files and options may carry one)."""
    if isinstance(x, str):
        try:
            x = float(x)
        except ValueError:
            raise PosekitError(f"{name}: expected a positive finite real number, got {x!r}") from None
    return as_real(x, name, positive=True)


def check_size(size: Any, name: str = "size") -> tuple[int, int]:
    """``(width, height)``: two positive whole numbers of pixels."""
    try:
        w, h = (int(v) for v in size)
        ok = all(float(v) == int(v) and int(v) > 0 for v in size)
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise PosekitError(f"{name}: expected (width, height), two positive whole numbers of pixels, got {size!r}")
    return w, h


def check_fov(fov: Any, name: str = "fov") -> float:
    """A vertical field of view in degrees, in (0, 180)."""
    v = positive_number(fov, name)
    if not v < 180:
        raise PosekitError(f"{name}: expected a vertical field of view in degrees between 0 and 180, got {fov!r}")
    return v


def camera_fov_size(extras: dict[str, np.ndarray], n: int, fov: Any = None,
                    size: Sequence[int] | None = None) -> tuple[np.ndarray, tuple[int, int]]:
    """The vertical field of view per frame (degrees, ``(n,)``) and the image size ``(w, h)`` of a trajectory's
    camera: ``fov`` / ``size`` when given, else its extras (``fov_deg``, ``image_size``, or the ``intrinsics``:
    ``fov = 2 atan(h / (2 fy))``), else 60° and 1920x1080."""
    intr = extras.get(INTRINSICS)
    if size is not None:
        wh = check_size(size)
    elif SIZE in extras:
        wh = check_size(np.asarray(extras[SIZE])[0], "extras['image_size']")
    elif intr is not None:
        wh = check_size(np.round(np.asarray(intr)[0, 4:6]), "extras['intrinsics'] (w, h)")
    else:
        wh = DEFAULT_SIZE
    if fov is not None:
        f = np.full(n, check_fov(fov))
    elif FOV in extras:
        f = np.asarray(extras[FOV], dtype=np.float64).reshape(n)
    elif intr is not None:
        a = np.asarray(intr, dtype=np.float64)
        f = np.degrees(2 * np.arctan2(a[:, 5] / 2, a[:, 1]))
    else:
        f = np.full(n, DEFAULT_FOV_DEG)
    return f, wh


def intrinsics_of(extras: dict[str, np.ndarray], n: int, intrinsics: Any = None) -> np.ndarray | None:
    """Per-frame ``fx, fy, cx, cy, w, h`` ``(n, 6)``: ``intrinsics`` when given (6 numbers, or ``(n, 6)``), else
    the extras' ``intrinsics``, else from ``fov_deg`` and ``image_size`` (square pixels, centred principal
    point ``(w/2, h/2)``), else None."""
    if intrinsics is not None:
        a = np.asarray(intrinsics, dtype=np.float64)
        if a.shape == (6,):
            a = np.broadcast_to(a, (n, 6))
        if a.shape != (n, 6) or not np.isfinite(a).all() or not (a[:, [0, 1, 4, 5]] > 0).all():
            raise PosekitError(f"intrinsics: expected fx, fy, cx, cy, w, h (focal lengths and size positive), "
                               f"got {np.asarray(intrinsics).tolist()!r}")
        return np.array(a)
    if INTRINSICS in extras:
        return np.asarray(extras[INTRINSICS], dtype=np.float64).reshape(n, 6)
    if FOV in extras or SIZE in extras:
        fov, (w, h) = camera_fov_size(extras, n)
        fy = h / 2 / np.tan(np.radians(fov) / 2)
        return np.stack([fy, fy, np.full(n, w / 2), np.full(n, h / 2), np.full(n, float(w)), np.full(n, float(h))],
                        axis=1)
    return None

"""nerfstudio's files: ``transforms.json`` (format ``nerfstudio``, also instant-ngp's) and ``camera_path.json``
(format ``camera-path``, what ``ns-render camera-path`` renders). Both hold camera-to-world matrices with the
OpenGL camera (x right, y up, z back, :mod:`posekit.io._render`); posekit converts at the edge.

``transforms.json`` (written by ``ns-process-data`` and instant-ngp's ``colmap2nerf.py``)::

    {"camera_model": "OPENCV", "fl_x": 1000.0, "fl_y": 1000.0, "cx": 640.0, "cy": 360.0, "w": 1280, "h": 720,
     "k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0,
     "frames": [{"file_path": "images/frame_00001.png",
                 "transform_matrix": [[r00, r01, r02, tx], ..., [0, 0, 0, 1]],     # camera to world, OpenGL
                 "timestamp": 0.0}, ...],                                          # posekit's key, optional
     "applied_transform": [[...], [...], [...]]}                                   # 3x4, optional

* Intrinsics ``fl_x fl_y cx cy w h`` at the top level or per frame (a frame's own keys win); instant-ngp's
  ``camera_angle_x`` / ``camera_angle_y`` (radians) stand for a missing focal length (``fl = w / 2 / tan(angle / 2)``).
  They are kept as given in ``extras["intrinsics"]`` (``fx, fy, cx, cy, w, h``) and ``extras["distortion"]``
  (``k1, k2, p1, p2``, zeros where absent).
* ``applied_transform`` (3x4 or 4x4) is the world change the writer made: ``transform_matrix = A @ world_from_cam_gl``.
  Reading undoes it (the poses come back in the world before it, COLMAP's for ``ns-process-data``) and keeps A in
  ``extras["applied_transform"]`` ``(N, 4, 4)``; writing applies and records A when the trajectory carries one or
  ``applied_transform=`` is given (else the world is posekit's and nothing is recorded).
* Frame order and times: every frame with ``timestamp`` (or ``time``, seconds) gives the times (the duplicate
  policy applies); otherwise the frames are taken in ``file_path`` order, as nerfstudio's data parser takes them,
  with the frame index as time (``has_times`` False) or ``index / fps`` when ``fps=`` is given. ``file_path`` gives
  the names; a writer without names writes ``images/frame_00001.png``, ... (nerfstudio's naming).

``camera_path.json``::

    {"camera_type": "perspective", "render_width": 1280, "render_height": 720, "fps": 30.0, "seconds": 8.0,
     "camera_path": [{"camera_to_world": [16 numbers, row-major 4x4, OpenGL], "fov": 60.0, "aspect": 1.778}, ...]}

* ``fov`` is the vertical field of view in degrees (``ns-render`` takes ``fy = render_height / 2 / tan(fov / 2)``);
  frame k is at ``k / fps`` s; ``extras["fov_deg"]`` and ``extras["image_size"]`` carry the camera.
* ``dataparser_transforms=`` (a ``dataparser_transforms.json`` path or its dict ``{"transform": 3x4, "scale": s}``)
  maps data coordinates into a trained model's frame, ``camera_to_world = T @ A @ world_from_cam_gl`` and then its
  translation times ``s``, as nerfstudio's data parser does (A: the ``transforms.json``'s ``applied_transform``,
  from the trajectory's extras or ``applied_transform=``); a reader given it undoes it.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import orjson

from ..errors import PosekitError
from ..trajectory import Trajectory
from ._common import atomic_write_text, read_text, stamped_trajectory
from ._render import (
    DISTORTION,
    FOV,
    INTRINSICS,
    SIZE,
    camera_fov_size,
    check_fov,
    check_size,
    intrinsics_of,
    matrices_from_pose,
    pose_from_matrices,
)

__all__ = [
    "read_nerfstudio",
    "write_nerfstudio",
    "read_camera_path",
    "write_camera_path",
    "read_dataparser_transforms",
    "APPLIED_TRANSFORM",
    "looks_like_nerfstudio",
    "looks_like_camera_path",
]

APPLIED_TRANSFORM = "applied_transform"
_INTR_KEYS = ("fl_x", "fl_y", "cx", "cy", "w", "h")
_DIST_KEYS = ("k1", "k2", "p1", "p2")


# ---------------------------------------------------------------------------------------------- helpers
def _load(path: str | os.PathLike[str]) -> Any:
    text = read_text(path)
    try:
        return orjson.loads(text)
    except orjson.JSONDecodeError as exc:
        raise PosekitError(f"{path}:{exc.lineno}: invalid JSON at column {exc.colno} ({exc.msg})") from None


def _dumps(d: Any) -> str:
    return orjson.dumps(d, option=orjson.OPT_INDENT_2 | orjson.OPT_SERIALIZE_NUMPY).decode() + "\n"


def _matrix(value: Any, where: str, rows: tuple[int, ...] = (3, 4)) -> np.ndarray:
    """A 4x4 matrix from nested lists of 3 or 4 rows of 4 numbers (or 12 / 16 flat numbers, row-major)."""
    try:
        a = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise PosekitError(f"{where}: expected a 4x4 matrix of numbers, got {str(value)[:60]!r}") from None
    if a.ndim == 1 and a.size in (12, 16):
        a = a.reshape(-1, 4)
    if a.ndim != 2 or a.shape[1] != 4 or a.shape[0] not in rows:
        raise PosekitError(f"{where}: expected a {' or '.join(f'{r}x4' for r in rows)} matrix, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise PosekitError(f"{where}: NaN or infinity")
    m = np.eye(4)
    m[: a.shape[0]] = a
    return m


def _rigid(m: np.ndarray, where: str) -> np.ndarray:
    r = m[:3, :3]
    if float(np.abs(r.T @ r - np.eye(3)).max()) > 1e-3 or not np.linalg.det(r) > 0 or np.any(m[3] != [0, 0, 0, 1]):
        raise PosekitError(f"{where}: expected a rigid transform (a rotation and a translation)")
    return m


def _number(d: dict[str, Any], key: str, where: str) -> float | None:
    v = d.get(key)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise PosekitError(f"{where}: key {key!r}: expected a finite number, got {v!r}")
    return float(v)


def _head_json(p: Path) -> str:
    try:
        with open(p, "rb") as fh:
            return fh.read(65536).decode("utf-8", errors="replace")
    except OSError:
        return ""


def looks_like_nerfstudio(p: Path, for_writing: bool) -> bool:
    """The registry's ``claims``: ``transforms*.json`` paths, and (reading) a JSON file holding frames with a
    ``transform_matrix`` (not a posekit JSON)."""
    if p.suffix.lower() != ".json":
        return False
    if p.name.lower().startswith("transforms"):
        return True
    if for_writing or not p.is_file():
        return False
    head = _head_json(p)
    return '"transform_matrix"' in head and '"posekit-trajectory"' not in head and '"camera_path"' not in head


def looks_like_camera_path(p: Path, for_writing: bool) -> bool:
    """The registry's ``claims``: ``*camera_path*.json`` paths, and (reading) a JSON file with a ``camera_path`` key."""
    if p.suffix.lower() != ".json":
        return False
    if "camera_path" in p.stem.lower():
        return True
    if for_writing or not p.is_file():
        return False
    head = _head_json(p)
    return '"camera_path"' in head and '"posekit-trajectory"' not in head


# ---------------------------------------------------------------------------------------------- transforms.json
def _frame_intrinsics(top: dict[str, Any], frame: dict[str, Any], where: str) -> np.ndarray | None:
    vals = {k: _number(frame, k, where) if k in frame else _number(top, k, where) for k in _INTR_KEYS}
    for axis, size_key, fl_key in (("x", "w", "fl_x"), ("y", "h", "fl_y")):
        if vals[fl_key] is None:
            src = frame if f"camera_angle_{axis}" in frame else top
            angle = _number(src, f"camera_angle_{axis}", where)
            if angle is not None and vals[size_key] is not None:
                vals[fl_key] = vals[size_key] / 2 / math.tan(angle / 2)  # type: ignore[operator]
    if vals["fl_y"] is None:
        vals["fl_y"] = vals["fl_x"]
    if vals["fl_x"] is None:
        vals["fl_x"] = vals["fl_y"]
    if vals["w"] is not None and vals["cx"] is None:
        vals["cx"] = vals["w"] / 2
    if vals["h"] is not None and vals["cy"] is None:
        vals["cy"] = vals["h"] / 2
    if any(v is None for v in vals.values()):
        return None
    return np.array([vals[k] for k in _INTR_KEYS])


def read_nerfstudio(path: str | os.PathLike[str], duplicates: str = "first", sort: bool = False,
                    fps: float | None = None) -> Trajectory:
    """Read a nerfstudio / instant-ngp ``transforms.json`` (module docstring): ``world_from_cam`` poses (OpenCV
    camera) in the world before ``applied_transform``, names from ``file_path``, the camera in the extras."""
    d = _load(path)
    if not isinstance(d, dict) or not isinstance(d.get("frames"), list):
        raise PosekitError(f"{path}: expected a JSON object with a 'frames' list (a nerfstudio transforms.json)")
    frames = d["frames"]
    if not frames:
        raise PosekitError(f"{path}: key 'frames': no frames")
    applied = None
    if d.get(APPLIED_TRANSFORM) is not None:
        applied = _rigid(_matrix(d[APPLIED_TRANSFORM], f"{path}: key 'applied_transform'", (3, 4)),
                         f"{path}: key 'applied_transform'")
    n = len(frames)
    mats = np.empty((n, 4, 4))
    names: list[str] = []
    stamps: list[float | None] = []
    intr: list[np.ndarray | None] = []
    dist = np.zeros((n, 4))
    for i, fr in enumerate(frames):
        where = f"{path}: frames[{i}]"
        if not isinstance(fr, dict):
            raise PosekitError(f"{where}: expected an object with 'file_path' and 'transform_matrix'")
        if "transform_matrix" not in fr:
            raise PosekitError(f"{where}: missing key 'transform_matrix'")
        mats[i] = _matrix(fr["transform_matrix"], f"{where}: key 'transform_matrix'")
        fp = fr.get("file_path", f"frame_{i:05d}")
        if not isinstance(fp, str):
            raise PosekitError(f"{where}: key 'file_path': expected a string, got {fp!r}")
        names.append(fp)
        stamps.append(_number(fr, "timestamp", where) if "timestamp" in fr else _number(fr, "time", where))
        intr.append(_frame_intrinsics(d, fr, where))
        for j, k in enumerate(_DIST_KEYS):
            v = _number(fr, k, where) if k in fr else _number(d, k, where)
            dist[i, j] = 0.0 if v is None else v
    if applied is not None:
        mats = np.linalg.inv(applied) @ mats
    pose = pose_from_matrices(mats, "opengl", lambda i: f"{path}: frames[{i}]: key 'transform_matrix'")
    extras: dict[str, Any] = {DISTORTION: dist}
    if all(a is not None for a in intr):
        extras[INTRINSICS] = np.stack(intr)  # type: ignore[arg-type]
    if applied is not None:
        extras[APPLIED_TRANSFORM] = np.broadcast_to(applied, (n, 4, 4)).copy()
    has_times = all(s is not None for s in stamps)
    if has_times:
        t = np.array(stamps, dtype=np.float64)
        order = np.arange(n)
    else:
        order = np.array(sorted(range(n), key=lambda i: names[i]), dtype=np.int64)  # nerfstudio's order
        if fps is not None:
            rate = float(fps)
            if not (math.isfinite(rate) and rate > 0):
                raise PosekitError(f"fps: expected a positive frame rate, got {fps!r}")
            t = np.arange(n) / rate
        else:
            t = np.arange(n, dtype=np.float64)
    names_o = [names[i] for i in order]
    extras = {k: v[order] for k, v in extras.items()}
    q, c = pose.quat[order], pose.translation[order]
    traj = stamped_trajectory(t, q, c, path, lambda i: f"{path}: frames[{int(order[i])}]", duplicates, sort,
                              names=names_o, extras=extras)
    if not has_times and fps is None:
        traj = traj.replace(has_times=False)
    return traj


def _applied(trajectory: Trajectory, applied_transform: Any) -> np.ndarray | None:
    if applied_transform is not None:
        return _rigid(_matrix(applied_transform, "applied_transform", (3, 4)), "applied_transform")
    a = trajectory.extras.get(APPLIED_TRANSFORM)
    if a is None:
        return None
    a = np.asarray(a, dtype=np.float64)
    if a.shape != (len(trajectory), 4, 4):
        raise PosekitError(f"extras['applied_transform']: expected shape ({len(trajectory)}, 4, 4), got {a.shape}")
    return _rigid(a[0], "extras['applied_transform']")


def write_nerfstudio(path: str | os.PathLike[str], trajectory: Trajectory, intrinsics: Any = None,
                     applied_transform: Any = None) -> None:
    """Write a nerfstudio ``transforms.json`` (module docstring) atomically.

    Args:
        intrinsics: ``(fx, fy, cx, cy, w, h)`` pixels, or ``(N, 6)`` per frame (written per frame); default the
            trajectory's ``extras["intrinsics"]``, else from its ``fov_deg`` / ``image_size``; none is an error.
        applied_transform: a 3x4 / 4x4 world change written as ``applied_transform`` and applied to the poses
            (default: the trajectory's ``extras["applied_transform"]``, else none).
    """
    n = len(trajectory)
    intr = intrinsics_of(trajectory.extras, n, intrinsics)
    if intr is None:
        raise PosekitError(f"{path}: a nerfstudio transforms.json needs the camera intrinsics: pass "
                           "intrinsics= (--intrinsics FX,FY,CX,CY,W,H)")
    dist = np.asarray(trajectory.extras.get(DISTORTION, np.zeros((n, 4))), dtype=np.float64).reshape(n, 4)
    applied = _applied(trajectory, applied_transform)
    mats = matrices_from_pose(trajectory.world_from_cam, "opengl")
    if applied is not None:
        mats = applied @ mats
    shared = bool(np.all(intr == intr[0]) and np.all(dist == dist[0]))
    out: dict[str, Any] = {"camera_model": "OPENCV" if dist.any() else "PINHOLE"}

    def cam(row: np.ndarray, drow: np.ndarray) -> dict[str, Any]:
        c: dict[str, Any] = {k: float(v) for k, v in zip(_INTR_KEYS[:4], row[:4], strict=True)}
        c["w"], c["h"] = int(round(row[4])), int(round(row[5]))
        c.update({k: float(v) for k, v in zip(_DIST_KEYS, drow, strict=True)})
        return c

    if shared:
        out.update(cam(intr[0], dist[0]))
    names = trajectory.names
    digits = max(5, len(str(n)))
    frames = []
    for i in range(n):
        fr: dict[str, Any] = {"file_path": names[i] if names is not None else f"images/frame_{i + 1:0{digits}d}.png",
                              "transform_matrix": mats[i].tolist()}
        if not shared:
            fr.update(cam(intr[i], dist[i]))
        if trajectory.has_times:
            fr["timestamp"] = float(trajectory.timestamps[i])
        frames.append(fr)
    out["frames"] = frames
    if applied is not None:
        out[APPLIED_TRANSFORM] = applied[:3].tolist()
    atomic_write_text(path, _dumps(out))


# ---------------------------------------------------------------------------------------------- camera_path.json
def read_dataparser_transforms(source: Any) -> tuple[np.ndarray, float]:
    """``(T (4, 4), scale)`` of a nerfstudio ``dataparser_transforms.json`` (a path, or its dict
    ``{"transform": 3x4, "scale": s}``)."""
    where = "dataparser_transforms"
    if isinstance(source, (str, os.PathLike)):
        where = str(source)
        source = _load(source)
    if not isinstance(source, dict) or "transform" not in source or "scale" not in source:
        raise PosekitError(f"{where}: expected a dataparser_transforms.json object with 'transform' and 'scale'")
    t = _rigid(_matrix(source["transform"], f"{where}: key 'transform'", (3, 4)), f"{where}: key 'transform'")
    s = _number(source, "scale", where)
    if s is None or not s > 0:
        raise PosekitError(f"{where}: key 'scale': expected a positive number, got {source['scale']!r}")
    return t, s


def _uniform_fps(trajectory: Trajectory, fps: Any, path: object) -> float:
    t = trajectory.timestamps
    if fps is not None:
        rate = float(fps)
        if isinstance(fps, bool) or not (math.isfinite(rate) and rate > 0):
            raise PosekitError(f"fps: expected a positive frame rate, got {fps!r}")
        return rate
    if len(t) < 2:
        return 30.0
    dt = np.diff(t)
    step = float(np.median(dt))
    if float(np.abs(dt - step).max()) > 0.01 * step:
        raise PosekitError(
            f"{path}: a camera path has frames at a fixed rate, but the frame intervals vary from {dt.min():.6g} to "
            f"{dt.max():.6g} s; resample first (smooth --fps, interpolate --fps, or posekit path)"
        )
    rate = (len(t) - 1) / float(t[-1] - t[0])
    nice = round(rate, 3)  # 30.000000000000007 from the times t0 + k / 30 (t0 ~ 1e9 s: 30.00000003) is 30
    return nice if abs(nice - rate) <= 1e-6 * rate else rate


def write_camera_path(path: str | os.PathLike[str], trajectory: Trajectory, fov: Any = None, size: Any = None,
                      fps: Any = None, dataparser_transforms: Any = None, applied_transform: Any = None) -> None:
    """Write a nerfstudio ``camera_path.json`` (module docstring) atomically.

    Args:
        fov: vertical field of view, degrees (default: the trajectory's ``fov_deg`` or intrinsics, else 60).
        size: ``(render_width, render_height)`` (default: the trajectory's, else 1920x1080).
        fps: frame rate (default: from the timestamps, which must then be evenly spaced within 1 %; a rate
            within 1e-6 of a multiple of 0.001 is rounded to it).
        dataparser_transforms: map into a trained model's frame (module docstring).
        applied_transform: the world change of the model's ``transforms.json`` (default: the trajectory's).
    """
    n = len(trajectory)
    fovs, (w, h) = camera_fov_size(trajectory.extras, n, fov, size)
    for v in fovs:
        check_fov(float(v), "fov")
    rate = _uniform_fps(trajectory, fps, path)
    mats = matrices_from_pose(trajectory.world_from_cam, "opengl")
    if dataparser_transforms is not None:
        tf, scale = read_dataparser_transforms(dataparser_transforms)
        applied = _applied(trajectory, applied_transform)
        mats = tf @ (applied @ mats if applied is not None else mats)
        mats[:, :3, 3] *= scale
    cams = [{"camera_to_world": mats[i].reshape(16).tolist(), "fov": float(fovs[i]), "aspect": w / h}
            for i in range(n)]
    out = {"camera_type": "perspective", "render_width": int(w), "render_height": int(h), "fps": rate,
           "seconds": n / rate, "camera_path": cams}
    atomic_write_text(path, _dumps(out))


def read_camera_path(path: str | os.PathLike[str], duplicates: str = "first", sort: bool = False,
                     dataparser_transforms: Any = None) -> Trajectory:
    """Read a nerfstudio ``camera_path.json``: frame k at ``k / fps`` s, ``world_from_cam`` poses (OpenCV camera),
    ``extras["fov_deg"]`` and ``extras["image_size"]``; ``dataparser_transforms=`` undoes the model's frame."""
    d = _load(path)
    if not isinstance(d, dict) or not isinstance(d.get("camera_path"), list):
        raise PosekitError(f"{path}: expected a JSON object with a 'camera_path' list (a nerfstudio camera_path.json)")
    cams = d["camera_path"]
    if not cams:
        raise PosekitError(f"{path}: key 'camera_path': no cameras")
    fps = _number(d, "fps", str(path))
    seconds = _number(d, "seconds", str(path))
    n = len(cams)
    if fps is None:
        fps = n / seconds if seconds else 30.0
    if not fps > 0:
        raise PosekitError(f"{path}: key 'fps': expected a positive frame rate, got {d.get('fps')!r}")
    w = d.get("render_width", 1920)
    h = d.get("render_height", 1080)
    wh = check_size((w, h), f"{path}: keys 'render_width', 'render_height'")
    mats = np.empty((n, 4, 4))
    fov = np.empty(n)
    for i, cam in enumerate(cams):
        where = f"{path}: camera_path[{i}]"
        if not isinstance(cam, dict) or "camera_to_world" not in cam:
            raise PosekitError(f"{where}: expected an object with 'camera_to_world', 'fov' and 'aspect'")
        mats[i] = _matrix(cam["camera_to_world"], f"{where}: key 'camera_to_world'")
        f = _number(cam, "fov", where)
        fov[i] = check_fov(f if f is not None else 50.0, f"{where}: key 'fov'")
    if dataparser_transforms is not None:
        tf, scale = read_dataparser_transforms(dataparser_transforms)
        mats = mats.copy()
        mats[:, :3, 3] /= scale
        mats = np.linalg.inv(tf) @ mats
    pose = pose_from_matrices(mats, "opengl", lambda i: f"{path}: camera_path[{i}]: key 'camera_to_world'")
    t = np.arange(n) / fps
    extras = {FOV: fov, SIZE: np.tile(np.array(wh, dtype=np.int64), (n, 1))}
    return stamped_trajectory(t, pose.quat, pose.translation, path, lambda i: f"{path}: camera_path[{i}]",
                              duplicates, sort, extras=extras)

"""COLMAP sparse models (text or binary), read and written through ``pycolmap.Reconstruction``.

COLMAP stores ``cam_from_world`` per image (``images.txt``: ``IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME``);
posekit inverts it to ``world_from_cam`` here, at the edge. Only images with a pose are read.

* Order: images sorted by name.
* Timestamps: when every image name holds a number (the last run of digits of the file name, with an optional
  decimal part) and these increase strictly in name order, they are the timestamps: a number with a decimal
  point is seconds, an integer of 16 or more digits is nanoseconds (ROS / EuRoC style, ``t = ns · 1e-9``), a
  shorter integer is used as it is (a frame number). Otherwise the timestamps are the index ``0, 1, 2, ...``.
* Names go to ``Trajectory.names``.
* COLMAP has no timestamps. When the names do not carry a trajectory's timestamps (names from estimation, say
  ``images/000012.png`` at t = 0.4 s), :func:`write_colmap` adds ``posekit_timestamps.txt`` to the model folder:
  a ``# TIMESTAMP IMAGE_NAME`` header, then one line per image, the time (shortest repr, lossless) and the name.
  COLMAP and pycolmap ignore the file; :func:`read_colmap` takes the timestamps from it when it is there (every
  posed image must have a line; images are then in time order) and from the names otherwise.
* Checks: for a text model, ``images.txt`` is scanned first so that a malformed line or a quaternion whose norm
  is off 1 by more than the tolerance is an error naming the file and the line; for a binary model the error
  names the image. Within the tolerance quaternions are normalised.

Writing creates a model with the camera(s) given as ``camera=`` (a :class:`ColmapCamera` for every image, or one
per image name: :func:`read_cameras` gives a model's) and one image per pose, no 3D points. COLMAP has no
camera-less images: without ``camera=`` the API writes a placeholder ``SIMPLE_PINHOLE`` camera (640 x 480, focal
length 500 px, principal point at the centre), which the command line never does (it takes the camera from the
input or ``--camera FILE``, else refuses). Image names are
``Trajectory.names`` when present, else the timestamp itself (``"%020.9f.png"``, zero-padded so that name order
is time order, which the reader turns back into the same timestamps), or the index (``"%06d.png"``) when a
timestamp is negative. The model is text (``cameras.txt``, ``images.txt``, ...) unless ``binary=True`` or the
path names a ``.bin`` file. Files are written to a temporary folder and moved into place.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import quat as Q
from ..errors import PosekitError
from ..pose import Pose
from ..trajectory import Trajectory
from ._common import (
    QUAT_NORM_TOL,
    at_lines,
    check_time_resolution,
    check_unit_quats,
    data_lines,
    read_text,
    stamped_trajectory,
)
from .registry import _COLMAP_FILES

__all__ = ["read_colmap", "write_colmap", "model_folder", "timestamps_from_names", "TIMES_FILE", "ColmapCamera",
           "read_cameras", "output_camera", "FRAME_NAME"]

MODEL_FILES = _COLMAP_FILES  # a .txt / .bin file of one of these names is a model file
TIMES_FILE = "posekit_timestamps.txt"
_NAME_TIME_TOL = 5.000001e-10  # seconds: half the last digit of a name's nine decimals
_NUM = re.compile(r"\d+(?:\.\d+)?")


def model_folder(path: str | os.PathLike[str]) -> tuple[Path, bool | None]:
    """The model folder for ``path`` (a folder or one of its ``cameras/images/points3D.txt/.bin`` files) and
    whether it is binary (``None`` for a folder: decided by what is in it)."""
    p = Path(path)
    if p.suffix.lower() in (".txt", ".bin") and p.stem in MODEL_FILES:
        return p.parent, p.suffix.lower() == ".bin"
    return p, None


@dataclass(frozen=True)
class ColmapCamera:
    """A COLMAP camera: ``model`` (COLMAP's name: ``PINHOLE``, ``OPENCV``, ``FULL_OPENCV``, ``SIMPLE_RADIAL``,
    ...), image ``width`` x ``height`` (pixels) and ``params`` in COLMAP's order for that model, in COLMAP's pixel
    convention (the top-left pixel's centre at (0.5, 0.5))."""

    model: str
    width: int
    height: int
    params: tuple[float, ...]

    @classmethod
    def from_opencv(cls, K: Any, dist: Any, width: int, height: int) -> ColmapCamera:
        """From OpenCV intrinsics: ``K`` (3, 3) ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` (pixel centres at
        integers), ``dist`` OpenCV's ``[k1, k2, p1, p2, k3]`` (4 or 5 numbers), the image size in pixels.

        The principal point moves by +0.5 px into COLMAP's convention. The model is ``PINHOLE`` (fx, fy, cx, cy)
        without distortion, ``OPENCV`` (+ k1, k2, p1, p2) when k3 is 0, else ``FULL_OPENCV`` (k4..k6 = 0).
        """
        K = np.asarray(K, dtype=np.float64)
        d = np.zeros(5)
        dv = np.asarray(dist, dtype=np.float64).ravel()
        if K.shape != (3, 3) or dv.size not in (4, 5) or not (np.isfinite(K).all() and np.isfinite(dv).all()):
            raise PosekitError(f"camera: expected K (3, 3) and 4 or 5 distortion coefficients, got K {K.shape} "
                               f"and {dv.size} coefficients")
        d[: dv.size] = dv
        for name, v in (("width", width), ("height", height)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise PosekitError(f"camera: {name}: expected a positive whole number of pixels, got {v!r}")
        fx, fy, cx, cy = float(K[0, 0]), float(K[1, 1]), float(K[0, 2]) + 0.5, float(K[1, 2]) + 0.5
        if not (d != 0).any():
            return cls("PINHOLE", int(width), int(height), (fx, fy, cx, cy))
        if d[4] == 0:
            return cls("OPENCV", int(width), int(height), (fx, fy, cx, cy, *map(float, d[:4])))
        return cls("FULL_OPENCV", int(width), int(height), (fx, fy, cx, cy, *map(float, d), 0.0, 0.0, 0.0))


def read_cameras(path: str | os.PathLike[str]) -> tuple[dict[int, ColmapCamera], dict[str, int]]:
    """The cameras of a COLMAP model (folder, or a file in it): ``({camera_id: ColmapCamera}, {image name:
    camera_id})``."""
    import pycolmap

    folder, _ = model_folder(path)
    try:
        rec = pycolmap.Reconstruction(str(folder))
    except Exception as exc:  # noqa: BLE001 - pycolmap raises ValueError/RuntimeError with its own message
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise PosekitError(f"{folder}: not a readable COLMAP model ({msg[:300]})") from None
    cams = {int(i): ColmapCamera(c.model.name, int(c.width), int(c.height), tuple(float(v) for v in c.params))
            for i, c in rec.cameras.items()}
    return cams, {im.name: int(im.camera_id) for im in rec.images.values()}


def _camera_per_image(camera: ColmapCamera | Mapping[str, ColmapCamera], names: list[str]) -> list[ColmapCamera]:
    if isinstance(camera, ColmapCamera):
        return [camera] * len(names)
    if not isinstance(camera, Mapping):
        raise PosekitError(f"camera: expected a ColmapCamera or a mapping image name -> ColmapCamera, got "
                           f"{type(camera).__name__}")
    missing = [n for n in names if n not in camera]
    if missing:
        raise PosekitError(f"camera: no camera for image {missing[0]!r} ({len(missing)} of {len(names)} images "
                           "have none)")
    out = [camera[n] for n in names]
    bad = next((c for c in out if not isinstance(c, ColmapCamera)), None)
    if bad is not None:
        raise PosekitError(f"camera: expected ColmapCamera values, got {type(bad).__name__}")
    return out


FRAME_NAME = "frame_{:06d}.png"  # the image names of a COLMAP output whose poses have none, with an explicit camera


def output_camera(
    trajectory: Trajectory,
    camera: ColmapCamera | None = None,
    sources: Any = (),
    where: object = "output",
) -> tuple[Trajectory, ColmapCamera | dict[str, ColmapCamera]]:
    """The camera and image names for writing ``trajectory`` as a COLMAP model, taken from what was given, never
    made up (the command line's rule; ``--camera`` is ``camera``, the command's inputs are ``sources``).

    * ``camera`` (an explicit one): every image's; images without names get ``frame_000000.png``, ... .
    * else the sources, in order: a :class:`ColmapCamera` (a scene's camera), or the path of a COLMAP model,
      whose cameras go to the images of the same name (a model with one camera: to every image). The images
      keep their names (``Trajectory.names``); poses without names (resampled, say) are refused.
    * else :class:`PosekitError` naming ``--camera``.

    Returns ``(trajectory with names, camera=)`` for :func:`write_colmap`.
    """
    hint = ("give --camera FILE (an OpenCV FileStorage file with camera_matrix, distortion_coefficients, "
            "image_width and image_height, or a scene.json)")
    if camera is not None:
        if trajectory.names is None:
            trajectory = trajectory.replace(names=[FRAME_NAME.format(i) for i in range(len(trajectory))])
        return trajectory, camera
    sources = list(sources)
    if sources and trajectory.names is None:
        raise PosekitError(f"{where}: the poses have no image names (new frames, resampled say), and COLMAP "
                           f"images need them; {hint}: the images are then named frame_000000.png, ...")
    for src in sources:
        if isinstance(src, ColmapCamera):
            cam: ColmapCamera | dict[str, ColmapCamera] = src
        else:
            cams, by_name = read_cameras(src)
            names = trajectory.names or []
            if names and all(n in by_name for n in names):
                cam = {n: cams[by_name[n]] for n in names}
            elif len(cams) == 1:
                cam = next(iter(cams.values()))
            else:
                raise PosekitError(f"{where}: the images are not those of {src}, which has {len(cams)} cameras; "
                                   f"{hint}")
        return trajectory, cam
    raise PosekitError(f"{where}: a COLMAP model needs the camera, and the input has none; {hint}")


def timestamps_from_names(names: list[str]) -> np.ndarray:
    """Timestamps from image names (module docstring); the index when not every name has an increasing number."""
    index = np.arange(len(names), dtype=np.float64)
    found = [_NUM.findall(os.path.splitext(os.path.basename(n))[0]) for n in names]
    if not names or not all(found):
        return index
    vals = []
    for runs in found:
        s = runs[-1]  # the last number in the file name
        if "." in s:
            vals.append(float(s))
        elif len(s) >= 16:
            ns = int(s)
            vals.append(ns // 1_000_000_000 + (ns % 1_000_000_000) * 1e-9)
        else:
            vals.append(float(int(s)))
    t = np.array(vals, dtype=np.float64)
    if t.size > 1 and not (np.diff(t) > 0).all():
        return index
    return t


def _scan_images_txt(path: Path) -> None:
    """Line-numbered checks of an images.txt before pycolmap reads it (vectorised when the file is regular)."""
    lines = read_text(path).splitlines()
    start = 0
    while start < len(lines) and (not lines[start].strip() or lines[start].lstrip().startswith("#")):
        start += 1
    image_lines = lines[start::2]
    regular = all(ln[:1] not in ("", "#", " ", "\t") for ln in image_lines)
    if regular and image_lines:
        try:
            table = np.loadtxt(image_lines, usecols=range(9), comments=None, ndmin=2, dtype=np.float64)
            ok = min(len(ln.split()) for ln in image_lines) >= 10
        except ValueError:
            ok = False
        if ok and np.isfinite(table).all() and (table[:, [0, 8]] == np.round(table[:, [0, 8]])).all():
            n = np.linalg.norm(table[:, 1:5], axis=1)
            if (np.abs(n - 1.0) <= QUAT_NORM_TOL).all():
                return
    _scan_images_txt_slow(path, lines)


def _scan_images_txt_slow(path: Path, lines: list[str]) -> None:
    i = 0
    what = "IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME"
    while i < len(lines):
        s = lines[i].strip()
        if not s or s.startswith("#"):
            i += 1
            continue
        parts = s.split()
        if len(parts) < 10:
            raise PosekitError(f"{path}:{i + 1}: expected 10 values ({what}), got {len(parts)}")
        try:
            int(parts[0])
            int(parts[8])
        except ValueError:
            raise PosekitError(f"{path}:{i + 1}: IMAGE_ID and CAMERA_ID must be integers ({what})") from None
        try:
            vals = np.array([float(v) for v in parts[1:8]])
        except ValueError:
            bad = next(v for v in parts[1:8] if not _isnum(v))
            raise PosekitError(f"{path}:{i + 1}: {bad!r} is not a number (expected {what})") from None
        if not np.isfinite(vals).all():
            raise PosekitError(f"{path}:{i + 1}: NaN or infinity in ({what})")
        n = float(np.linalg.norm(vals[:4]))
        if not abs(n - 1.0) <= QUAT_NORM_TOL:
            raise PosekitError(
                f"{path}:{i + 1}: quaternion QW QX QY QZ has norm {n:.6g}, expected a unit quaternion "
                f"(tolerance {QUAT_NORM_TOL:g})"
            )
        i += 2  # the POINTS2D line that follows belongs to this image


def _isnum(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def read_colmap(path: str | os.PathLike[str], duplicates: str = "first", sort: bool = False) -> Trajectory:
    """Read a COLMAP model (folder, or a file in it) into ``world_from_cam`` poses; see the module docstring.

    ``duplicates``: the policy for images that share a timestamp in ``posekit_timestamps.txt``
    (:func:`posekit.sync.apply_stamp_policy`; errors and warnings name the file's line). The images of a model
    are a set, not a sequence, so they are always put in time order (``sort`` changes nothing here).
    """
    import pycolmap

    folder, _ = model_folder(path)
    if not folder.is_dir():
        raise PosekitError(f"{path}: no such COLMAP model folder")
    if (folder / "images.txt").is_file() and not (folder / "images.bin").is_file():
        _scan_images_txt(folder / "images.txt")
    try:
        rec = pycolmap.Reconstruction(str(folder))
    except Exception as exc:  # noqa: BLE001 - pycolmap raises ValueError/RuntimeError with its own message
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise PosekitError(f"{folder}: not a readable COLMAP model ({msg[:300]})") from None
    items = sorted(((im.name, im) for im in rec.images.values() if im.has_pose), key=lambda x: x[0])
    if not items:
        raise PosekitError(f"{folder}: the COLMAP model has no posed images")
    names = [n for n, _ in items]
    xyzw = np.empty((len(items), 4))
    trans = np.empty((len(items), 3))
    for k, (_, im) in enumerate(items):
        rigid = im.cam_from_world()
        xyzw[k] = rigid.rotation.quat
        trans[k] = rigid.translation
    q = check_unit_quats(Q.from_xyzw(xyzw), lambda k: f"{folder}: image {names[k]!r}")
    dup = [a for a, b in zip(names, names[1:], strict=False) if a == b]
    if dup:
        raise PosekitError(f"{folder}: duplicate image name {dup[0]!r}")
    cam_from_world = Pose(q, trans)
    if (folder / TIMES_FILE).is_file():
        t, lines = _sidecar_times(folder / TIMES_FILE, names)
        order = np.argsort(t, kind="stable")  # a model's images are a set: time order is theirs
        w = cam_from_world.inverse()[order]
        return stamped_trajectory(t[order], w.quat, w.translation, folder / TIMES_FILE,
                                  at_lines(folder / TIMES_FILE, lines[order]), duplicates,
                                  names=[names[k] for k in order])
    return Trajectory.from_cam_from_world(timestamps_from_names(names), cam_from_world, names=names)


def _sidecar_times(path: Path, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Timestamps of ``names`` from ``posekit_timestamps.txt`` and the line each came from (in ``names`` order)."""
    table: dict[str, tuple[float, int]] = {}
    for lineno, line in data_lines(read_text(path)):
        parts = line.strip().split(maxsplit=1)
        if len(parts) != 2:
            raise PosekitError(f"{path}:{lineno}: expected 'TIMESTAMP IMAGE_NAME', got {line.strip()!r}")
        try:
            value = float(parts[0])
        except ValueError:
            raise PosekitError(
                f"{path}:{lineno}: {parts[0]!r} is not a number (expected TIMESTAMP IMAGE_NAME)"
            ) from None
        if not np.isfinite(value):
            raise PosekitError(f"{path}:{lineno}: timestamp {parts[0]!r} is not finite")
        name = parts[1].strip()
        if name in table:
            raise PosekitError(f"{path}:{lineno}: image {name!r} again (first on line {table[name][1]})")
        table[name] = (value, lineno)
    missing = [n for n in names if n not in table]
    if missing:
        raise PosekitError(
            f"{path}: no timestamp for image {missing[0]!r} ({len(missing)} of {len(names)} posed images have none; "
            f"delete the file to take the timestamps from the image names)"
        )
    t = np.array([table[n][0] for n in names], dtype=np.float64)
    return t, np.array([table[n][1] for n in names])


def _names_for(trajectory: Trajectory) -> list[str]:
    if trajectory.names is not None:
        if len(set(trajectory.names)) != len(trajectory.names):
            raise PosekitError("trajectory.names: COLMAP needs unique image names")
        return list(trajectory.names)
    t = trajectory.timestamps
    if (t >= 0).all():
        names = [f"{v:020.9f}.png" for v in t.tolist()]
        check_time_resolution(t, "COLMAP (image names from the timestamps)", None, written=lambda i: np.array(names)[i])
        return names
    return [f"{i:06d}.png" for i in range(len(t))]


def _sidecar_text(timestamps: np.ndarray, names: list[str]) -> str | None:
    """The ``posekit_timestamps.txt`` text, or None when the reader gets the same order, and the same timestamps
    to the nanosecond the names print (``"%020.9f.png"``), from the names alone."""
    # a name with a line break would split its images.txt line (the reader would take the first part and lose the
    # rest) and its sidecar line: refused whether or not a sidecar is needed
    bad = next((i for i, n in enumerate(names) if n != n.strip() or "\n" in n or "\r" in n), None)
    if bad is not None:
        raise PosekitError(
            f"trajectory.names: a COLMAP image name cannot start or end with whitespace or hold a line break "
            f"(frame {bad}: {names[bad]!r})"
        )
    in_name_order = all(a < b for a, b in zip(names, names[1:], strict=False))
    if in_name_order and np.all(np.abs(timestamps_from_names(names) - timestamps) <= _NAME_TIME_TOL):
        return None
    lines = ["# posekit: image timestamps in seconds (COLMAP has none); TIMESTAMP IMAGE_NAME"]
    lines += [f"{float(v)!r} {n}" for v, n in zip(timestamps.tolist(), names, strict=True)]
    return "\n".join(lines) + "\n"


def write_colmap(
    path: str | os.PathLike[str],
    trajectory: Trajectory,
    binary: bool | None = None,
    camera: ColmapCamera | Mapping[str, ColmapCamera] | None = None,
) -> None:
    """Write a COLMAP model (one image per pose, with ``camera``: one :class:`ColmapCamera` for all, or one per
    image name; ``None``: the placeholder camera); see the module docstring."""
    import pycolmap

    folder, is_bin = model_folder(path)
    binary = bool(is_bin) if binary is None else binary
    parent = folder.parent if str(folder.parent) else Path(".")
    if not parent.is_dir():
        raise PosekitError(f"{folder}: parent folder {parent} does not exist")
    if folder.exists() and not folder.is_dir():
        raise PosekitError(f"{folder}: exists and is not a folder (a COLMAP model is a folder)")
    names = _names_for(trajectory)
    sidecar = _sidecar_text(trajectory.timestamps, names)
    rec = pycolmap.Reconstruction()
    per_image = [1] * len(names)
    if camera is None:
        cam = pycolmap.Camera.create_from_model_id(1, pycolmap.CameraModelId.SIMPLE_PINHOLE, 500.0, 640, 480)
        rec.add_camera_with_trivial_rig(cam)
    else:
        ids: dict[ColmapCamera, int] = {}
        for k, c in enumerate(_camera_per_image(camera, names)):
            if c not in ids:
                ids[c] = len(ids) + 1
                try:
                    cam = pycolmap.Camera(model=c.model, width=c.width, height=c.height, params=list(c.params),
                                          camera_id=ids[c])
                except Exception as exc:  # noqa: BLE001 - pycolmap's own message (an unknown model, say)
                    raise PosekitError(f"camera: {c.model} {c.width}x{c.height} {list(c.params)}: not a COLMAP "
                                       f"camera ({str(exc).splitlines()[0][:200] if str(exc) else exc})") from None
                if not cam.verify_params():
                    raise PosekitError(f"camera: {c.model} takes {len(cam.params_info.split(','))} parameters "
                                       f"({cam.params_info}), got {len(c.params)}")
                rec.add_camera_with_trivial_rig(cam)
            per_image[k] = ids[c]
    cfw = trajectory.cam_from_world
    xyzw = Q.to_xyzw(Q.canonical(cfw.quat))
    trans = cfw.translation
    for k, name in enumerate(names):
        image = pycolmap.Image(name=name, camera_id=per_image[k], image_id=k + 1)
        rigid = pycolmap.Rigid3d(pycolmap.Rotation3d(xyzw[k]), trans[k])
        rec.add_image_with_trivial_frame(image, rigid)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=parent))
    try:
        if binary:
            rec.write_binary(str(tmp))
        else:
            rec.write_text(str(tmp))
        if sidecar is not None:
            (tmp / TIMES_FILE).write_text(sidecar, encoding="utf-8")
        folder.mkdir(exist_ok=True)
        other = ".txt" if binary else ".bin"
        for f in sorted(tmp.iterdir()):
            os.replace(f, folder / f.name)
            stale = folder / (f.stem + other)
            # a model of the other kind would be read instead of (or with) this one
            if f.stem in MODEL_FILES and stale.exists():
                stale.unlink()
        if sidecar is None and (folder / TIMES_FILE).exists():  # a stale one would be read instead of the names
            (folder / TIMES_FILE).unlink()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

"""Scene folders (format fixed in DESIGN.md): writing them from a spec, reading them back.

::

    scene/
      scene.json             camera, target, frames (file + timestamp)
      images/000000.png ...  8-bit greyscale PNG
      groundtruth.tum        world_from_cam, world = the target's frame (synthetic scenes only)

The writer adds a ``"generator"`` object (spec name, seed, posekit version) to scene.json; readers ignore it.

A scene.json without ``target`` is a scene of a user's own images (:func:`scene_from_images` writes one):
``Scene.target`` is then ``{}``; ``method="features"`` needs no target, ``method="charuco"`` refuses it.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..errors import PosekitError
from ..trajectory import Trajectory
from ._fields import FieldReader, load_json_object
from .spec import SceneSpec, load_spec, spec_from_dict
from .targets import validate_target

__all__ = [
    "Camera",
    "Frame",
    "Scene",
    "read_camera_file",
    "read_scene",
    "render_scene",
    "resolve_progress",
    "scene_from_images",
    "write_scene_json",
]


class Frame(NamedTuple):
    """One frame of a scene: image ``file`` (relative to the scene folder, as in scene.json) and ``timestamp`` (s)."""

    file: str
    timestamp: float


@dataclass(frozen=True)
class Camera:
    """A scene's camera: ``K`` (3, 3), ``dist`` (5,) OpenCV ``[k1, k2, p1, p2, k3]``, image ``width``/``height``."""

    K: np.ndarray
    dist: np.ndarray
    width: int
    height: int
    model: str = "pinhole"

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])


@dataclass
class Scene:
    """A parsed scene folder: ``root``, ``camera``, ``target`` (dict; ``{}`` when scene.json has none), ``frames``
    (list of :class:`Frame`) and
    ``groundtruth`` (``world_from_cam`` :class:`~posekit.trajectory.Trajectory` with image names, or ``None``)."""

    root: Path
    camera: Camera
    target: dict[str, Any]
    frames: list[Frame]
    groundtruth: Trajectory | None = None
    extra: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def names(self) -> list[str]:
        """Image files as written in scene.json (``images/000000.png``, ...)."""
        return [f.file for f in self.frames]

    @property
    def timestamps(self) -> np.ndarray:
        """``(N,)`` seconds."""
        return np.array([f.timestamp for f in self.frames], dtype=np.float64)

    def image_path(self, index: int) -> Path:
        """Absolute path of frame ``index``'s image."""
        return self.root / self.frames[index].file

    def __len__(self) -> int:
        return len(self.frames)


def read_scene(scene_dir: str | os.PathLike[str]) -> Scene:
    """Parse and check a scene folder. Errors (PosekitError) name the file and the dotted field: a missing or
    wrong-typed field, an unknown ArUco dictionary, a missing image file, timestamps not increasing, a
    groundtruth.tum that does not match the frames. Unknown fields are ignored."""
    root = Path(scene_dir)
    if not root.exists():
        raise PosekitError(f"{root}: no such scene folder")
    if not root.is_dir():
        raise PosekitError(f"{root}: expected a scene folder (with scene.json), got a file")
    path = root / "scene.json"
    data = load_json_object(path, "scene.json")
    r = FieldReader(data, path)
    c = r.sub("camera")
    model = c.string("model", "pinhole")
    if model != "pinhole":
        raise c.fail("model", "only 'pinhole' cameras are supported", model)
    width = c.integer("width", lo=1)
    height = c.integer("height", lo=1)
    fx, fy = c.number("fx", positive=True), c.number("fy", positive=True)
    cx, cy = c.number("cx"), c.number("cy")
    dist = np.array(c.numbers("dist", 5), dtype=np.float64)
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    target = validate_target(r.sub("target"), known_only=False) if r.has("target") else {}
    raw_frames = r.raw("frames")
    if not isinstance(raw_frames, list):
        raise r.fail("frames", "expected a list of {file, timestamp} objects", raw_frames)
    if not raw_frames:
        raise r.fail("frames", "expected at least one frame", raw_frames)
    frames: list[Frame] = []
    for i, item in enumerate(raw_frames):
        fr = FieldReader(item, path, f"frames[{i}]")
        file = fr.string("file")
        ts = fr.number("timestamp")
        if frames and not ts > frames[-1].timestamp:
            raise fr.fail("timestamp", f"must be greater than frames[{i - 1}].timestamp ({frames[-1].timestamp!r})", ts)
        img = root / file
        if not img.is_file():
            what = "is not a file" if img.exists() else "does not exist"
            raise PosekitError(f"{path}: frames[{i}].file: image {img} {what}")
        frames.append(Frame(file, ts))
    gt = None
    gt_path = root / "groundtruth.tum"
    if gt_path.exists():
        from ..io.tum import read_tum

        gt = read_tum(gt_path)
        t = np.array([f.timestamp for f in frames])
        if len(gt) != len(frames) or not np.allclose(gt.timestamps, t, rtol=0, atol=1e-6):
            raise PosekitError(
                f"{gt_path}: expected {len(frames)} poses at the timestamps of scene.json's frames, "
                f"got {len(gt)} poses" + ("" if len(gt) != len(frames) else " at other timestamps")
            )
        gt = gt.replace(names=[f.file for f in frames])
    extra = {k: v for k, v in data.items() if k not in ("camera", "target", "frames")}
    return Scene(root, Camera(K, dist, width, height, model), target, frames, gt, extra)


def resolve_progress(progress: Any) -> Any:
    """The progress protocol: ``None``/``False`` (none), ``True`` (a tqdm bar on stderr) or a callable
    ``progress(iterable, total) -> iterable`` that wraps the per-frame loop (e.g. ``lambda it, n: tqdm(it, total=n)``).
    """
    if progress is None or progress is False:
        return None
    if progress is True:
        from tqdm import tqdm

        return lambda iterable, total: tqdm(iterable, total=total, unit="frame", leave=False)
    if callable(progress):
        return progress
    raise PosekitError(f"progress: expected None, a bool or a callable (iterable, total) -> iterable, got {progress!r}")


_IMAGE_RE = re.compile(r"^\d{6}\.png$")


def render_scene(
    spec_or_path: SceneSpec | str | os.PathLike[str] | dict[str, Any],
    out_dir: str | os.PathLike[str],
    *,
    progress: Any = None,
    size: tuple[int, int] | None = None,
    frames: int | None = None,
) -> Path:
    """Render a scene spec into a scene folder ``out_dir`` and return its path.

    ``spec_or_path``: a :class:`SceneSpec`, a spec file path, or a spec dict. ``size = (width, height)`` and
    ``frames`` render a reduced version (see :meth:`SceneSpec.reduced`). ``progress``: see
    :func:`resolve_progress`. The same spec always gives the same bytes. ``out_dir`` is created if needed; if it
    exists it must be empty or an earlier scene folder (whose ``images/NNNNNN.png`` files are replaced).
    """
    import cv2

    from .. import __version__
    from ..io._common import atomic_write_bytes, atomic_write_text
    from ..io.tum import write_tum
    from .render import Renderer

    if isinstance(spec_or_path, SceneSpec):
        spec = spec_or_path
    elif isinstance(spec_or_path, dict):
        spec = spec_from_dict(spec_or_path)
    elif isinstance(spec_or_path, (str, os.PathLike)):
        spec = load_spec(spec_or_path)
    else:
        raise PosekitError(f"spec_or_path: expected a SceneSpec, a path or a dict, got {type(spec_or_path).__name__}")
    if size is not None or frames is not None:
        spec = spec.reduced(size=size, frames=frames)
    out = Path(out_dir)
    _check_out_dir(out)
    images = out / "images"
    images.mkdir(parents=True, exist_ok=True)
    for old in images.iterdir():
        if _IMAGE_RE.match(old.name):
            old.unlink()
    wrap = resolve_progress(progress)
    renderer = Renderer(spec)
    gt = renderer.groundtruth
    names = [f"images/{i:06d}.png" for i in range(len(gt))]
    indices: Any = range(len(gt))
    if wrap is not None:
        indices = wrap(indices, len(gt))
    for i in indices:
        ok, buf = cv2.imencode(".png", renderer.render(i), [cv2.IMWRITE_PNG_COMPRESSION, 3])
        if not ok:  # pragma: no cover - encoding a uint8 image does not fail
            raise PosekitError(f"{out / names[i]}: PNG encoding failed")
        atomic_write_bytes(out / names[i], buf.tobytes())
    write_tum(out / "groundtruth.tum", gt)
    target = {k: v for k, v in spec.target.items() if not k.startswith("_")}
    scene = {
        "camera": spec.camera.to_json(),
        "target": target,
        "frames": [{"file": n, "timestamp": round(float(t), 9)} for n, t in zip(names, gt.timestamps, strict=True)],
        "generator": {"tool": "posekit.synth", "version": __version__, "spec": spec.name, "seed": spec.seed},
    }
    atomic_write_text(out / "scene.json", json.dumps(scene, indent=2) + "\n")
    return out


def _check_out_dir(out: Path) -> None:
    if out.exists():
        if not out.is_dir():
            raise PosekitError(f"out_dir: {out} exists and is not a folder")
        if any(out.iterdir()) and not (out / "scene.json").exists():
            raise PosekitError(f"out_dir: {out} is not empty and is not a scene folder (no scene.json)")


def write_scene_json(
    out_dir: str | os.PathLike[str],
    camera: dict[str, Any],
    frames: list[tuple[str, float]],
    target: dict[str, Any] | None = None,
    generator: dict[str, Any] | None = None,
) -> Path:
    """Write ``out_dir/scene.json`` (atomically; the folder is created) and return its path.

    ``camera``: the ``camera`` object's fields (``width``, ``height``, ``fx``, ``fy``, ``cx``, ``cy``, ``dist``;
    model ``pinhole``); ``frames``: ``(file relative to out_dir, timestamp in s)`` with increasing timestamps and
    existing files (checked first: nothing is written otherwise); ``target`` is left out when ``None``.
    """
    from ..io._common import atomic_write_text

    out = Path(out_dir)
    if not frames:
        raise PosekitError("frames: expected at least one frame")
    for i, (f, t) in enumerate(frames):
        if not (out / f).is_file():
            raise PosekitError(f"frames[{i}].file: image {out / f} does not exist")
        if i and not t > frames[i - 1][1]:
            raise PosekitError(f"frames[{i}].timestamp: {t!r} must be greater than frames[{i - 1}]'s "
                               f"({frames[i - 1][1]!r}) ({f} after {frames[i - 1][0]})")
    data: dict[str, Any] = {"camera": {"model": "pinhole", **camera}}
    if target is not None:
        data["target"] = target
    data["frames"] = [{"file": f, "timestamp": round(float(t), 9)} for f, t in frames]
    if generator is not None:
        data["generator"] = generator
    out.mkdir(parents=True, exist_ok=True)
    path = out / "scene.json"
    atomic_write_text(path, json.dumps(data, indent=2) + "\n")
    return path


IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".pgm", ".ppm", ".webp")
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
_NUMBER_RE = re.compile(r"\d+(?:\.\d+)?")


def read_camera_file(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray, int | None, int | None]:
    """Intrinsics from an OpenCV FileStorage file (YAML / XML / JSON, as ``calibrateCamera``'s samples write it):
    ``(K (3, 3), dist (5,) [k1, k2, p1, p2, k3], width or None, height or None)``.

    Keys (the first present is used): ``camera_matrix`` / ``Camera_Matrix`` / ``cameraMatrix`` / ``K``;
    ``distortion_coefficients`` / ``Distortion_Coefficients`` / ``dist_coeffs`` / ``distCoeffs`` / ``D``
    (4 or 5 coefficients, or more whose extra ones are zero; a missing entry means no distortion);
    ``image_width`` / ``imageWidth`` / ``width`` and ``image_height`` / ``imageHeight`` / ``height``.
    """
    import cv2

    p = Path(path)
    if not p.is_file():
        raise PosekitError(f"{p}: no such camera file")
    try:
        fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
        ok = fs.isOpened()
    except (cv2.error, SystemError) as exc:  # a parse error surfaces as either
        raise PosekitError(f"{p}: not an OpenCV FileStorage file ({str(exc).strip().splitlines()[-1]})") from None
    if not ok:
        raise PosekitError(f"{p}: not an OpenCV FileStorage file (YAML, XML or JSON)")
    try:
        def node(*names: str) -> Any:
            for name in names:
                nd = fs.getNode(name)
                if not nd.empty():
                    return name, nd
            return None, None

        kname, kn = node("camera_matrix", "Camera_Matrix", "cameraMatrix", "K")
        if kn is None:
            raise PosekitError(f"{p}: no camera_matrix (also looked for Camera_Matrix, cameraMatrix, K)")
        K = kn.mat()
        if K is None or K.shape != (3, 3) or not np.all(np.isfinite(K)):
            raise PosekitError(f"{p}: {kname}: expected a 3x3 matrix, got {None if K is None else K.shape}")
        K = np.asarray(K, np.float64)
        if not (K[0, 0] > 0 and K[1, 1] > 0) or K[0, 1] != 0 or np.any(K[2] != [0.0, 0.0, 1.0]) or K[1, 0] != 0:
            raise PosekitError(f"{p}: {kname}: expected [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0, "
                               f"got {K.tolist()}")
        dname, dn = node("distortion_coefficients", "Distortion_Coefficients", "dist_coeffs", "distCoeffs", "D")
        dist = np.zeros(5)
        if dn is not None:
            d = dn.mat()
            d = np.asarray(d if d is not None else [], np.float64).ravel()
            if d.size < 4 or not np.all(np.isfinite(d)) or (d.size > 5 and np.any(d[5:] != 0)):
                raise PosekitError(f"{p}: {dname}: expected 4 or 5 coefficients [k1, k2, p1, p2, k3] (posekit's "
                                   f"pinhole model), got {d.tolist()}")
            dist[: min(5, d.size)] = d[:5]

        def integer(*names: str) -> int | None:
            name, nd = node(*names)
            if nd is None:
                return None
            v = nd.real()
            if not (v >= 1 and float(v).is_integer()):
                raise PosekitError(f"{p}: {name}: expected a positive integer, got {v!r}")
            return int(v)

        width = integer("image_width", "imageWidth", "width")
        height = integer("image_height", "imageHeight", "height")
    finally:
        fs.release()
    return K, dist, width, height


def _stamp(name: str) -> float | None:
    numbers = _NUMBER_RE.findall(Path(name).stem)
    return float(numbers[-1]) if numbers else None


def scene_from_images(
    images_dir: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    K: Any,
    dist: Any = None,
    *,
    fps: float | None = None,
    time_unit: str = "s",
    target: dict[str, Any] | None = None,
    size: tuple[int, int] | None = None,
    size_source: str = "size",
) -> Path:
    """Write a scene folder (``out_dir/scene.json`` only) for a folder of a user's own images; return ``out_dir``.

    The images are referenced, never copied or touched: ``frames[].file`` are paths relative to ``out_dir``
    (``../my_images/0001.png``; ``images/0001.png`` when ``out_dir`` holds them). Images: the files of
    ``images_dir`` with an image extension (:data:`IMAGE_EXTENSIONS`), not its sub-folders.

    Timestamps: the last number in each file name (``frame_0012.png`` → 12, ``1403636579763555584.png`` → that
    number), in ``time_unit`` (``s``, ``ms``, ``us``, ``ns``); with ``fps``, that number (a frame number) over
    ``fps`` — or, when the names carry no numbers, the position in name order over ``fps``. Frames are ordered by
    timestamp; two images with the same number, or names without numbers and no ``fps``, raise naming the files.

    ``K``: ``(3, 3)`` intrinsics; ``dist``: OpenCV ``[k1, k2, p1, p2, k3]`` (default none). The image size comes
    from the first image (every frame's size is checked when the scene is estimated). ``target``: an optional
    ``target`` object (e.g. the charuco board seen), validated. ``size = (width, height)``: the size the
    intrinsics were calibrated at (e.g. from the camera file, named by ``size_source`` in the error); the first
    image must have it. ``out_dir`` must be new, empty or a scene folder.
    """
    import cv2

    src = Path(images_dir)
    if not src.is_dir():
        raise PosekitError(f"images_dir: {src} is not a folder")
    out = Path(out_dir)
    _check_out_dir(out)
    if time_unit not in TIME_UNITS:
        raise PosekitError(f"time_unit: expected one of {sorted(TIME_UNITS)}, got {time_unit!r}")
    if fps is not None and not (isinstance(fps, (int, float)) and np.isfinite(fps) and fps > 0):
        raise PosekitError(f"fps: expected a positive number, got {fps!r}")
    files = sorted(f for f in src.iterdir() if f.is_file() and f.suffix.lower() in IMAGE_EXTENSIONS)
    if not files:
        raise PosekitError(f"images_dir: {src} has no image files ({', '.join(IMAGE_EXTENSIONS)})")
    K = np.asarray(K, np.float64)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)) or not (K[0, 0] > 0 and K[1, 1] > 0):
        raise PosekitError(f"K: expected a 3x3 intrinsic matrix with fx, fy > 0, got {K.tolist()}")
    d = np.zeros(5) if dist is None else np.asarray(dist, np.float64).ravel()
    if d.shape != (5,) or not np.all(np.isfinite(d)):
        raise PosekitError(f"dist: expected 5 finite numbers [k1, k2, p1, p2, k3], got {d.tolist()}")
    numbers = [_stamp(f.name) for f in files]
    missing = [f.name for f, v in zip(files, numbers, strict=True) if v is None]
    if missing and fps is None:
        raise PosekitError(f"{src / missing[0]}: the file name has no number to take the timestamp from "
                           f"({len(missing)} such files); give fps")
    if missing:
        stamps = [i / fps for i in range(len(files))]  # type: ignore[operator]
    elif fps is not None:
        stamps = [v / fps for v in numbers]  # type: ignore[operator]
    else:
        stamps = [v * TIME_UNITS[time_unit] for v in numbers]  # type: ignore[operator]
    order = sorted(range(len(files)), key=lambda i: (stamps[i], files[i].name))
    for a, b in zip(order, order[1:]):
        if not stamps[b] > stamps[a]:
            raise PosekitError(f"{src}: {files[a].name} and {files[b].name} have the same timestamp "
                               f"({stamps[a]!r} s)")
    first = files[order[0]]
    img = cv2.imdecode(np.fromfile(first, np.uint8), cv2.IMREAD_UNCHANGED) if first.stat().st_size else None
    if img is None:
        raise PosekitError(f"{first}: cannot be decoded (not an image file or corrupt)")
    height, width = img.shape[:2]
    if size is not None and (int(size[0]), int(size[1])) != (width, height):
        raise PosekitError(f"{size_source}: the intrinsics are for {size[0]}x{size[1]} images, {first} is "
                           f"{width}x{height}")
    if target is not None:
        target = validate_target(FieldReader(target, "<target>", "target"), known_only=False)
    out.mkdir(parents=True, exist_ok=True)
    frames = [(os.path.relpath(files[i], out), stamps[i]) for i in order]
    camera = {"width": int(width), "height": int(height), "fx": float(K[0, 0]), "fy": float(K[1, 1]),
              "cx": float(K[0, 2]), "cy": float(K[1, 2]), "dist": [float(x) for x in d]}
    from .. import __version__

    write_scene_json(out, camera, frames, target,
                     {"tool": "posekit.synth.scene_from_images", "version": __version__, "images": str(src)})
    return out

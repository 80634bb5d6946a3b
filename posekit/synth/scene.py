"""Scene folders (format fixed in DESIGN.md): writing them from a spec, reading them back.

::

    scene/
      scene.json             camera, target, frames (file + timestamp)
      images/000000.png ...  8-bit greyscale PNG
      groundtruth.tum        world_from_cam, world = the target's frame (synthetic scenes only)

The writer adds a ``"generator"`` object (spec name, seed, posekit version) to scene.json; readers ignore it.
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

__all__ = ["Camera", "Frame", "Scene", "read_scene", "render_scene", "resolve_progress"]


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
    """A parsed scene folder: ``root``, ``camera``, ``target`` (dict), ``frames`` (list of :class:`Frame`) and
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
    target = validate_target(r.sub("target"), known_only=False)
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
    if out.exists():
        if not out.is_dir():
            raise PosekitError(f"out_dir: {out} exists and is not a folder")
        if any(out.iterdir()) and not (out / "scene.json").exists():
            raise PosekitError(f"out_dir: {out} is not empty and is not a scene folder (no scene.json)")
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

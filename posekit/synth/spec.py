"""Scene specs: the small JSON files in ``synthetic_data/`` that describe a synthetic scene.

A spec (every field is checked by :func:`load_spec`; errors name the file and the dotted field)::

    {
      "name": "charuco_default", "seed": 7,
      "camera": {"width": 800, "height": 600, "fx": 700.0, "fy": 700.0,
                 "cx": 399.5, "cy": 299.5, "dist": [0, 0, 0, 0, 0]},        # cx, cy, dist optional
      "target": {"type": "charuco", ...} | {"type": "textured-room", ...}, # see posekit.synth.targets
      "motion": {"type": "orbit" | "path" | "tum", "frames": 60, "fps": 30.0,
                 "timestamp_jitter": 0.0, "start_time": 0.0, ..., "shake": {...}},  # see posekit.synth.motion
      "render": {"supersample": 3, "background": 0.45, "px_per_square": 96},
      "degradations": {"noise_sigma": 1.0, "blur_sigma": [0, 0.8], "gain": [0.9, 1.1],
                       "offset": [-0.04, 0.04], "occlusion": {"probability": 0.3, "max_size": 0.3}}
    }

Grey levels (``background``, ``offset``) are fractions of white (0..1); ``noise_sigma`` is in 8-bit grey
levels (0..255); ``blur_sigma`` is a Gaussian sigma in output pixels (a number or a ``[low, high]`` range drawn
per frame); ``gain`` multiplies the image (a number or a range drawn per frame).

Reduced renders (tests, quick looks): :meth:`SceneSpec.reduced` (or ``render_scene(..., size=, frames=)``)
scales the image to ``size = (width, height)`` with the same field of view (``f`` and ``c + 0.5`` scale with it)
and resamples the same motion over the same time span with ``frames`` frames.
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import PosekitError
from ._fields import MISSING, FieldReader, load_json_object
from .targets import validate_target

__all__ = ["CameraSpec", "SceneSpec", "load_spec", "spec_from_dict"]

MOTION_TYPES = ("orbit", "path", "tum")
_SCHEDULE_KEYS = {"start", "end", "mean", "amplitude", "cycles", "phase_deg"}


@dataclass(frozen=True)
class CameraSpec:
    """Pinhole camera with OpenCV distortion ``[k1, k2, p1, p2, k3]``; integer pixel coordinates are pixel centres."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    @property
    def K(self) -> np.ndarray:
        """The 3x3 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def dist_array(self) -> np.ndarray:
        """``(5,)`` float64 distortion coefficients."""
        return np.array(self.dist, dtype=np.float64)

    def to_json(self) -> dict[str, Any]:
        """The ``camera`` object of scene.json (model ``pinhole``)."""
        return {
            "model": "pinhole",
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "dist": list(self.dist),
        }

    def scaled(self, width: int, height: int) -> CameraSpec:
        """Same field of view at another size: ``f · s`` and ``(c + 0.5) · s − 0.5`` per axis."""
        sx, sy = width / self.width, height / self.height
        return CameraSpec(
            width, height, self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5, self.dist
        )


@dataclass(frozen=True)
class SceneSpec:
    """A validated scene spec (see the module docstring). ``source`` is the spec file (``None`` for a dict)."""

    name: str
    seed: int
    camera: CameraSpec
    target: dict[str, Any]
    motion: dict[str, Any]
    render: dict[str, Any]
    degradations: dict[str, Any]
    source: Path | None = None
    raw: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def frames(self) -> int:
        """Number of frames rendered."""
        return int(self.motion["frames"])

    def reduced(self, size: tuple[int, int] | None = None, frames: int | None = None) -> SceneSpec:
        """A smaller render of the same scene: image ``size = (width, height)`` (same field of view) and/or
        ``frames`` frames resampling the same motion over the same time span (``fps`` adjusted to match).

        For a ``tum`` motion ``frames`` keeps the first ``frames`` poses of the file.
        """
        spec = self
        if size is not None:
            try:
                w, h = (int(v) for v in size)
            except (TypeError, ValueError):
                raise PosekitError(f"size: expected (width, height), got {size!r}") from None
            if w < 16 or h < 16:
                raise PosekitError(f"size: expected at least 16x16 pixels, got {w}x{h}")
            spec = replace(spec, camera=spec.camera.scaled(w, h))
        if frames is not None:
            if isinstance(frames, bool) or not isinstance(frames, (int, np.integer)) or frames < 1:
                raise PosekitError(f"frames: expected a positive integer, got {frames!r}")
            motion = dict(spec.motion)
            old = int(motion["frames"])
            if motion["type"] == "tum":
                if frames > old:
                    raise PosekitError(f"frames: the TUM motion has {old} poses, got {frames}")
            elif frames > 1 and old > 1:
                motion["fps"] = float(motion["fps"]) * (frames - 1) / (old - 1)
            motion["frames"] = int(frames)
            spec = replace(spec, motion=motion)
        return spec

    def to_dict(self) -> dict[str, Any]:
        """The spec as plain JSON-able data (validated values, defaults filled in)."""
        cam = self.camera.to_json()
        cam.pop("model")
        return {
            "name": self.name,
            "seed": self.seed,
            "camera": cam,
            "target": copy.deepcopy(self.target),
            "motion": copy.deepcopy(self.motion),
            "render": dict(self.render),
            "degradations": copy.deepcopy(self.degradations),
        }


def load_spec(path: str | os.PathLike[str]) -> SceneSpec:
    """Read and validate a scene spec JSON file (errors name the file and the dotted field)."""
    p = Path(path)
    return spec_from_dict(load_json_object(p, "scene spec"), source=p)


def spec_from_dict(data: dict[str, Any], source: Path | str | None = None) -> SceneSpec:
    """Validate a spec given as a dict (``source`` names it in errors; relative TUM paths resolve against it)."""
    src: object = source if source is not None else "<spec>"
    r = FieldReader(data, src)
    name = r.string("name", Path(str(source)).stem if source is not None else "scene")
    seed = r.integer("seed", lo=0)
    camera = _camera(r.sub("camera"))
    target = validate_target(r.sub("target"))
    motion = _motion(r.sub("motion"), target, Path(str(source)).parent if source is not None else Path("."))
    render = _render(r.sub("render", {}), target)
    degradations = _degradations(r.sub("degradations", {}))
    return SceneSpec(
        name, seed, camera, target, motion, render, degradations,
        Path(str(source)) if source is not None else None, data,
    )


def _camera(r: FieldReader) -> CameraSpec:
    w = r.integer("width", lo=16, hi=20000)
    h = r.integer("height", lo=16, hi=20000)
    fx = r.number("fx", positive=True)
    fy = r.number("fy", positive=True)
    cx = r.number("cx", (w - 1) / 2.0)
    cy = r.number("cy", (h - 1) / 2.0)
    dist = r.numbers("dist", 5, [0.0] * 5)
    if r.has("model"):
        r.string("model", choices=("pinhole",))
    return CameraSpec(w, h, fx, fy, cx, cy, tuple(dist))  # type: ignore[arg-type]


def schedule(r: FieldReader, key: str, default: Any) -> dict[str, float]:
    """Validate a time-varying parameter: a number, ``[start, end]`` (linear) or
    ``{"start", "end", "mean", "amplitude", "cycles", "phase_deg"}``; returned as the full dict.

    Its value at normalised time ``s ∈ [0, 1]`` is
    ``start + (end − start)·s + amplitude·sin(2π·cycles·s + phase)``.
    """
    value = r.raw(key, default)
    if isinstance(value, list):
        a, b = r.numbers(key, 2)
        return {"start": a, "end": b, "amplitude": 0.0, "cycles": 1.0, "phase_deg": 0.0}
    if isinstance(value, dict):
        s = r.sub(key)
        unknown = set(value) - _SCHEDULE_KEYS
        if unknown:
            raise s.fail(sorted(unknown)[0], f"unknown schedule field (expected {sorted(_SCHEDULE_KEYS)})")
        if s.has("mean") and (s.has("start") or s.has("end")):
            raise s.fail("mean", "give either mean or start/end", value["mean"])
        mean = s.number("mean", 0.0)
        start = s.number("start", mean)
        end = s.number("end", start)
        return {
            "start": start,
            "end": end,
            "amplitude": s.number("amplitude", 0.0),
            "cycles": s.number("cycles", 1.0),
            "phase_deg": s.number("phase_deg", 0.0),
        }
    v = r.check_number(key, value)
    return {"start": v, "end": v, "amplitude": 0.0, "cycles": 1.0, "phase_deg": 0.0}


def _motion(r: FieldReader, target: dict[str, Any], base: Path) -> dict[str, Any]:
    kind = r.string("type", choices=MOTION_TYPES)
    out: dict[str, Any] = {"type": kind}
    if kind == "tum":
        fname = r.string("file")
        path = (base / fname) if not os.path.isabs(fname) else Path(fname)
        from ..io.tum import read_tum

        traj = read_tum(path)
        out["file"] = fname
        out["_path"] = str(path)
        out["frames"] = r.integer("frames", len(traj), lo=1, hi=len(traj))
        out["fps"] = float(len(traj) - 1) / traj.duration if len(traj) > 1 and traj.duration > 0 else 30.0
    else:
        out["frames"] = r.integer("frames", lo=1, hi=100000)
        out["fps"] = r.number("fps", positive=True)
        out["start_time"] = r.number("start_time", 0.0, nonneg=True)
        jitter = r.number("timestamp_jitter", 0.0, nonneg=True)
        if jitter >= 0.5 / out["fps"]:
            raise r.fail("timestamp_jitter", f"must be below half a frame interval ({0.5 / out['fps']:g} s)", jitter)
        out["timestamp_jitter"] = jitter
    if kind == "orbit":
        if target["type"] == "charuco":
            centre = [
                target["squares_x"] * target["square_length"] / 2,
                target["squares_y"] * target["square_length"] / 2,
                0.0,
            ]
        else:
            centre = [0.0, 0.0, 0.0]
        out["center"] = r.numbers("center", 3, centre)
        out["distance"] = schedule(r, "distance", MISSING)
        out["tilt_deg"] = schedule(r, "tilt_deg", 0.0)
        out["azimuth_deg"] = schedule(r, "azimuth_deg", 0.0)
        out["roll_deg"] = schedule(r, "roll_deg", 0.0)
        look = r.sub("look_offset", {})
        out["look_offset"] = {k: schedule(look, k, 0.0) for k in ("x", "y", "z")}
    elif kind == "path":
        pos = r.sub("position", {})
        out["position"] = {k: schedule(pos, k, 0.0) for k in ("x", "y", "z")}
        out["yaw_deg"] = schedule(r, "yaw_deg", 0.0)
        out["pitch_deg"] = schedule(r, "pitch_deg", 0.0)
        out["roll_deg"] = schedule(r, "roll_deg", 0.0)
    shake = r.sub("shake", {})
    out["shake"] = {
        "rotation_deg": shake.number("rotation_deg", 0.0, nonneg=True, hi=30.0),
        "translation_m": shake.number("translation_m", 0.0, nonneg=True),
        "frequency_hz": shake.number("frequency_hz", 1.5, positive=True),
    }
    return out


def _render(r: FieldReader, target: dict[str, Any]) -> dict[str, Any]:
    out = {
        "supersample": r.integer("supersample", 3, lo=1, hi=8),
        "background": r.number("background", 0.45, lo=0.0, hi=1.0),
    }
    if target["type"] == "charuco":
        out["px_per_square"] = r.integer("px_per_square", 96, lo=8, hi=1024)
    return out


def _degradations(r: FieldReader) -> dict[str, Any]:
    out: dict[str, Any] = {
        "noise_sigma": r.number("noise_sigma", 0.0, nonneg=True, hi=128.0),
        "blur_sigma": list(r.range_pair("blur_sigma", [0.0, 0.0], nonneg=True, hi=20.0)),
        "gain": list(r.range_pair("gain", [1.0, 1.0], positive=True, hi=10.0)),
        "offset": list(r.range_pair("offset", [0.0, 0.0], lo=-1.0, hi=1.0)),
    }
    occ = r.sub("occlusion", {})
    out["occlusion"] = {
        "probability": occ.number("probability", 0.0, lo=0.0, hi=1.0),
        "max_size": occ.number("max_size", 0.3, positive=True, hi=1.0),
        "count": occ.integer("count", 1, lo=1, hi=20),
    }
    return out

"""posekit JSON: a lossless trajectory file (timestamps, poses, covariance, names, extras).

Layout (keys fixed; floats written with Python's shortest round-trip repr, so a read gives back the same
float64 bits)::

    {
      "format": "posekit-trajectory", "version": 1,
      "frame": "world_from_cam",
      "timestamps": [t0, ...],                      # seconds, strictly increasing
      "quat_wxyz": [[w, x, y, z], ...],             # world_from_cam rotation, unit, [w, x, y, z]
      "position": [[x, y, z], ...],                 # camera centre in the world, metres
      "covariance": null | [[[6 x 6]], ...],        # see posekit.trajectory (rotation first, then centre)
      "names": null | ["images/000000.png", ...],
      "extras": {"name": {"dtype": "float64", "shape": [N, ...], "data": [...]}, ...}
    }

Quaternions are kept with the sign stored (no canonicalisation) so the file is exact. Errors name the file and
the key (and the JSON line and column for a syntax error).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import orjson

from ..errors import PosekitError
from ..pose import Pose
from ..trajectory import Trajectory
from ._common import atomic_write_text, check_unit_quats, read_text, stamped_trajectory

__all__ = ["read_json", "write_json", "to_json_dict", "from_json_dict", "FORMAT_KEY", "VERSION"]

FORMAT_KEY = "posekit-trajectory"
VERSION = 1


def to_json_dict(trajectory: Trajectory) -> dict[str, Any]:
    """The JSON-ready dict of a trajectory (layout in the module docstring), plain Python lists throughout."""
    return _payload(trajectory, lists=True)


def _payload(trajectory: Trajectory, lists: bool) -> dict[str, Any]:
    """The layout of the module docstring, with numpy arrays (for orjson) or plain lists."""
    conv = (lambda a: np.asarray(a).tolist()) if lists else (lambda a: np.ascontiguousarray(a))
    extras = {}
    for k, v in trajectory.extras.items():
        arr = np.asarray(v)
        if arr.dtype.kind not in "biufU":
            raise PosekitError(f"extras[{k!r}]: dtype {arr.dtype} cannot be written to JSON")
        extras[k] = {"dtype": arr.dtype.str if arr.dtype.kind == "U" else arr.dtype.name,
                     "shape": list(arr.shape), "data": arr.tolist() if lists or arr.dtype.kind == "U" else conv(arr)}
    return {
        "format": FORMAT_KEY,
        "version": VERSION,
        "frame": "world_from_cam",
        "timestamps": conv(trajectory.timestamps),
        "quat_wxyz": conv(trajectory.quats.astype(np.float64)),
        "position": conv(trajectory.positions.astype(np.float64)),
        "covariance": None if trajectory.covariance is None else conv(trajectory.covariance),
        "names": trajectory.names,
        "extras": extras,
    }


def _array(d: dict[str, Any], key: str, shape_tail: tuple[int, ...], path: object) -> np.ndarray:
    if key not in d:
        raise PosekitError(f"{path}: missing key {key!r}")
    try:
        arr = np.array(d[key], dtype=np.float64)
    except (ValueError, TypeError):
        raise PosekitError(f"{path}: key {key!r}: expected an array of numbers of shape (N, {shape_tail})") from None
    if arr.ndim != 1 + len(shape_tail) or arr.shape[1:] != shape_tail:
        want = "(N" + "".join(f", {s}" for s in shape_tail) + ")"
        raise PosekitError(f"{path}: key {key!r}: expected shape {want}, got {arr.shape}")
    bad = ~np.isfinite(arr).reshape(len(arr), -1).all(axis=1) if arr.size else np.zeros(len(arr), dtype=bool)
    if bad.any():
        raise PosekitError(f"{path}: key {key!r}[{int(np.flatnonzero(bad)[0])}]: NaN or infinity")
    return arr


def _extra(spec: Any, where: str) -> np.ndarray:
    """One entry of ``"extras"``: ``{"dtype": numeric or unicode, "shape": [N, ...], "data": nested lists}``."""
    if not isinstance(spec, dict) or not {"dtype", "shape", "data"} <= spec.keys():
        got = sorted(spec) if isinstance(spec, dict) else type(spec).__name__
        raise PosekitError(f"{where}: expected an object with keys dtype, shape and data, got {got}")
    shape = spec["shape"]
    if not isinstance(shape, list) or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in shape):
        raise PosekitError(f"{where}: key 'shape': expected a list of non-negative integers, got {shape!r}")
    try:
        dtype = np.dtype(spec["dtype"])
    except (TypeError, ValueError):
        dtype = None
    if dtype is None or dtype.kind not in "biufU" or dtype.itemsize > 1 << 20:
        raise PosekitError(f"{where}: key 'dtype': expected a numeric or unicode numpy dtype (strings up to "
                            f"256 Ki characters), got {spec['dtype']!r}")
    try:
        return np.array(spec["data"], dtype=dtype).reshape(shape)
    except (TypeError, ValueError, OverflowError) as exc:
        raise PosekitError(f"{where}: data does not match dtype {dtype} and shape {shape} ({exc})") from None


def from_json_dict(d: Any, path: object = "<json>", duplicates: str = "first", sort: bool = False) -> Trajectory:
    """Trajectory from the dict of :func:`to_json_dict`; every key and shape is checked. ``duplicates`` /
    ``sort``: the duplicate policy (:func:`posekit.sync.apply_stamp_policy`)."""
    if not isinstance(d, dict) or d.get("format") != FORMAT_KEY:
        got = d.get("format") if isinstance(d, dict) else type(d).__name__
        raise PosekitError(f"{path}: expected a JSON object with \"format\": \"{FORMAT_KEY}\", got {got!r}")
    if d.get("version") != VERSION:
        raise PosekitError(f"{path}: unsupported posekit-trajectory version {d.get('version')!r} (expected {VERSION})")
    if d.get("frame", "world_from_cam") != "world_from_cam":
        raise PosekitError(f"{path}: key 'frame': expected 'world_from_cam', got {d.get('frame')!r}")
    t = _array(d, "timestamps", (), path)
    q = _array(d, "quat_wxyz", (4,), path)
    c = _array(d, "position", (3,), path)
    n = len(t)
    if len(q) != n or len(c) != n:
        raise PosekitError(f"{path}: {n} timestamps but {len(q)} quaternions and {len(c)} positions")
    if n == 0:
        raise PosekitError(f"{path}: no poses found")
    q = check_unit_quats(q, lambda i: f"{path}: key 'quat_wxyz'[{i}]")
    cov = None
    if d.get("covariance") is not None:
        cov = _array(d, "covariance", (6, 6), path)
        if len(cov) != n:
            raise PosekitError(f"{path}: key 'covariance': expected {n} matrices, got {len(cov)}")
    names = d.get("names")
    if names is not None and (not isinstance(names, list) or not all(isinstance(s, str) for s in names)):
        raise PosekitError(f"{path}: key 'names': expected a list of strings or null")
    extras = {}
    raw_extras = d.get("extras")
    if raw_extras is not None and not isinstance(raw_extras, dict):
        raise PosekitError(
            f"{path}: key 'extras': expected an object of name: {{dtype, shape, data}}, got {type(raw_extras).__name__}"
        )
    for k, spec in (raw_extras or {}).items():
        extras[k] = _extra(spec, f"{path}: key 'extras'[{k!r}]")
    try:
        Trajectory(np.arange(n, dtype=np.float64), Pose(q, c), covariance=cov, names=names, extras=extras)
    except PosekitError as exc:  # shapes and values of the per-frame data
        raise PosekitError(f"{path}: {exc}") from None
    return stamped_trajectory(t, q, c, path, lambda i: f"{path}: key 'timestamps'[{i}]", duplicates, sort,
                              covariance=cov, names=names, extras=extras)


def read_json(path: str | os.PathLike[str], duplicates: str = "first", sort: bool = False) -> Trajectory:
    """Read a posekit JSON trajectory file (``duplicates`` / ``sort`` as in :func:`from_json_dict`)."""
    return parse_json(read_text(path), path, duplicates, sort)


def parse_json(text: str, path: object = "<string>", duplicates: str = "first", sort: bool = False) -> Trajectory:
    """Parse posekit JSON text; a syntax error names the line and column."""
    try:
        d = orjson.loads(text)
    except orjson.JSONDecodeError as exc:  # a json.JSONDecodeError: line and column are known
        raise PosekitError(f"{path}:{exc.lineno}: invalid JSON at column {exc.colno} ({exc.msg})") from None
    return from_json_dict(d, path, duplicates, sort)


def format_json(trajectory: Trajectory) -> str:
    """posekit JSON text (compact, one trailing newline); orjson writes floats as shortest round-trip reprs."""
    return orjson.dumps(_payload(trajectory, lists=False), option=orjson.OPT_SERIALIZE_NUMPY).decode() + "\n"


def write_json(path: str | os.PathLike[str], trajectory: Trajectory) -> None:
    """Write a posekit JSON trajectory file atomically."""
    atomic_write_text(path, format_json(trajectory))

"""glTF 2.0 (format ``gltf``: ``.gltf`` with the buffer embedded as a data URI, or binary ``.glb``): one node with a
perspective camera and an animation of it, which Blender's and three.js's glTF importers turn into a moving camera.

Written:

* one node ``"camera"`` (the first pose as its translation and rotation) holding camera 0, a perspective camera
  with ``yfov`` (radians, the first frame's vertical field of view), ``aspectRatio`` (width / height),
  ``znear`` 0.01 and no ``zfar``;
* one animation ``"camera_path"`` with a ``translation`` and a ``rotation`` sampler (``LINEAR``; glTF slerps the
  rotations) sharing one input accessor: the times in seconds from 0 (``t - t_0``), float32;
* the samples are the trajectory's ``world_from_cam`` poses with the OpenGL camera (glTF's: the camera looks along
  its −z with +y up): translation = the camera centre, rotation = ``q_cv ⊗ (180° about x)`` as glTF's
  ``[x, y, z, w]``, sign-unwrapped along time, all float32 (glTF's only float type);
* ``asset.extras.posekit``: ``t0`` (the first timestamp, so a read gives back the times), ``fov_deg`` and
  ``image_size`` (a glTF camera cannot animate its field of view).

The world is the trajectory's, unchanged (glTF calls +y up; Blender's importer turns that into its +z).
Reading takes the first node with a camera, its animation channels (translation and rotation on one time
input) and the static transforms of its parent nodes; without an animation, the node's one pose.
"""

from __future__ import annotations

import base64
import os
import struct
from pathlib import Path
from typing import Any

import numpy as np
import orjson

from .. import quat as Q
from ..errors import PosekitError
from ..pose import Pose
from ..trajectory import Trajectory
from ._common import atomic_write_bytes, stamped_trajectory
from ._render import FOV, SIZE, camera_fov_size

__all__ = ["read_gltf", "write_gltf", "GL_FROM_CV_QUAT"]

# the camera-frame change as a quaternion: 180° about the camera's x axis (diag(1, -1, -1))
GL_FROM_CV_QUAT = np.array([0.0, 1.0, 0.0, 0.0])
_FLOAT = 5126
_GLB_MAGIC = 0x46546C67
_JSON_CHUNK = 0x4E4F534A
_BIN_CHUNK = 0x004E4942
_DATA_URI = "data:application/octet-stream;base64,"


def _is_glb(path: str | os.PathLike[str]) -> bool:
    return Path(path).suffix.lower() == ".glb"


def write_gltf(path: str | os.PathLike[str], trajectory: Trajectory, fov: Any = None, size: Any = None) -> None:
    """Write ``trajectory`` as a glTF camera animation (module docstring); ``.glb`` paths are binary glTF.

    Args:
        fov: vertical field of view, degrees (default: the trajectory's ``fov_deg`` or intrinsics, else 60).
        size: ``(width, height)`` for the aspect ratio (default: the trajectory's, else 1920x1080).
    """
    n = len(trajectory)
    fovs, (w, h) = camera_fov_size(trajectory.extras, n, fov, size)
    t = (trajectory.timestamps - trajectory.timestamps[0]).astype(np.float32)
    q_gl = Q.unwrap(Q.multiply(trajectory.quats.astype(np.float64), GL_FROM_CV_QUAT))
    rot = Q.to_xyzw(q_gl).astype(np.float32)
    pos = trajectory.positions.astype(np.float32)
    blobs = [t.tobytes(), pos.tobytes(), rot.tobytes()]
    views, offset = [], 0
    for b in blobs:
        views.append({"buffer": 0, "byteOffset": offset, "byteLength": len(b)})
        offset += len(b)  # every blob is a multiple of 4 bytes
    data = b"".join(blobs)
    accessors = [
        {"bufferView": 0, "componentType": _FLOAT, "count": n, "type": "SCALAR",
         "min": [float(t.min())], "max": [float(t.max())]},
        {"bufferView": 1, "componentType": _FLOAT, "count": n, "type": "VEC3",
         "min": pos.min(axis=0).tolist(), "max": pos.max(axis=0).tolist()},
        {"bufferView": 2, "componentType": _FLOAT, "count": n, "type": "VEC4"},
    ]
    buffer: dict[str, Any] = {"byteLength": len(data)}
    if not _is_glb(path):
        buffer["uri"] = _DATA_URI + base64.b64encode(data).decode("ascii")
    doc: dict[str, Any] = {
        "asset": {"version": "2.0", "generator": "posekit",
                  "extras": {"posekit": {"t0": float(trajectory.timestamps[0]), "fov_deg": fovs.tolist(),
                                         "image_size": [int(w), int(h)]}}},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"name": "camera", "camera": 0, "translation": pos[0].astype(float).tolist(),
                   "rotation": rot[0].astype(float).tolist()}],
        "cameras": [{"name": "camera", "type": "perspective",
                     "perspective": {"yfov": float(np.radians(fovs[0])), "aspectRatio": w / h, "znear": 0.01}}],
        "buffers": [buffer],
        "bufferViews": views,
        "accessors": accessors,
        "animations": [{"name": "camera_path",
                        "channels": [{"sampler": 0, "target": {"node": 0, "path": "translation"}},
                                     {"sampler": 1, "target": {"node": 0, "path": "rotation"}}],
                        "samplers": [{"input": 0, "output": 1, "interpolation": "LINEAR"},
                                     {"input": 0, "output": 2, "interpolation": "LINEAR"}]}],
    }
    text = orjson.dumps(doc)
    if not _is_glb(path):
        atomic_write_bytes(path, text + b"\n")
        return
    js = text + b" " * (-len(text) % 4)
    bn = data + b"\0" * (-len(data) % 4)
    total = 12 + 8 + len(js) + 8 + len(bn)
    atomic_write_bytes(path, [struct.pack("<III", _GLB_MAGIC, 2, total), struct.pack("<II", len(js), _JSON_CHUNK),
                              js, struct.pack("<II", len(bn), _BIN_CHUNK), bn])


# ---------------------------------------------------------------------------------------------- reading
def _load(path: str | os.PathLike[str]) -> tuple[dict[str, Any], bytes | None]:
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise PosekitError(f"{p}: no such file") from None
    except OSError as exc:
        raise PosekitError(f"{p}: cannot be read ({exc})") from None
    binary: bytes | None = None
    if raw[:4] == b"glTF":
        if len(raw) < 20:
            raise PosekitError(f"{p}: truncated binary glTF")
        _, version, total = struct.unpack_from("<III", raw, 0)
        if version != 2:
            raise PosekitError(f"{p}: binary glTF version {version}, expected 2")
        off, js = 12, None
        while off + 8 <= min(total, len(raw)):
            length, kind = struct.unpack_from("<II", raw, off)
            chunk = raw[off + 8: off + 8 + length]
            if kind == _JSON_CHUNK:
                js = chunk
            elif kind == _BIN_CHUNK and binary is None:
                binary = chunk
            off += 8 + length
        if js is None:
            raise PosekitError(f"{p}: binary glTF without a JSON chunk")
        raw = js
    try:
        doc = orjson.loads(raw)
    except orjson.JSONDecodeError as exc:
        raise PosekitError(f"{p}:{exc.lineno}: invalid JSON at column {exc.colno} ({exc.msg})") from None
    if not isinstance(doc, dict) or str(doc.get("asset", {}).get("version", "")).split(".")[0] != "2":
        raise PosekitError(f"{p}: expected a glTF 2.0 document (asset.version 2.0)")
    return doc, binary


def _buffer(doc: dict[str, Any], i: int, binary: bytes | None, path: Path) -> bytes:
    buf = doc["buffers"][i]
    uri = buf.get("uri")
    if uri is None:
        if binary is None:
            raise PosekitError(f"{path}: buffers[{i}] has no uri and the file has no binary chunk")
        return binary
    if uri.startswith("data:"):
        return base64.b64decode(uri.split(",", 1)[1])
    try:
        return (path.parent / uri).read_bytes()
    except OSError as exc:
        raise PosekitError(f"{path}: buffers[{i}]: cannot read {uri!r} ({exc})") from None


def _accessor(doc: dict[str, Any], i: int, binary: bytes | None, path: Path) -> np.ndarray:
    try:
        acc = doc["accessors"][i]
        view = doc["bufferViews"][acc["bufferView"]]
    except (KeyError, IndexError, TypeError):
        raise PosekitError(f"{path}: accessor {i} or its bufferView is missing") from None
    if acc.get("componentType") != _FLOAT:
        raise PosekitError(f"{path}: accessors[{i}]: expected float32 components (5126), "
                           f"got {acc.get('componentType')}")
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}.get(acc.get("type", ""))
    if width is None:
        raise PosekitError(f"{path}: accessors[{i}]: expected type SCALAR, VEC3 or VEC4, got {acc.get('type')!r}")
    data = _buffer(doc, view["buffer"], binary, path)
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    stride = view.get("byteStride", 4 * width)
    count = acc["count"]
    if start + stride * (count - 1) + 4 * width > len(data):
        raise PosekitError(f"{path}: accessors[{i}] runs past the end of its buffer")
    arr = np.ndarray((count, width), dtype="<f4", buffer=data, offset=start, strides=(stride, 4))
    return np.array(arr, dtype=np.float64)


def _node_matrix(node: dict[str, Any]) -> np.ndarray:
    if "matrix" in node:
        return np.array(node["matrix"], dtype=np.float64).reshape(4, 4).T  # column-major
    m = np.eye(4)
    s = np.array(node.get("scale", [1, 1, 1]), dtype=np.float64)
    m[:3, :3] = Q.to_matrix(Q.from_xyzw(np.array(node.get("rotation", [0, 0, 0, 1]), dtype=np.float64))) * s
    m[:3, 3] = node.get("translation", [0, 0, 0])
    return m


def read_gltf(path: str | os.PathLike[str], duplicates: str = "first", sort: bool = False) -> Trajectory:
    """Read the camera animation of a glTF file (module docstring): ``world_from_cam`` poses (OpenCV camera),
    times ``t0 + input`` (``t0`` from posekit's ``asset.extras``, else 0), the field of view in the extras."""
    p = Path(path)
    doc, binary = _load(p)
    nodes = doc.get("nodes", [])
    cam_nodes = [i for i, nd in enumerate(nodes) if isinstance(nd, dict) and "camera" in nd]
    if not cam_nodes:
        raise PosekitError(f"{p}: no node with a camera")
    k = cam_nodes[0]
    parent = {c: i for i, nd in enumerate(nodes) for c in nd.get("children", [])}
    base = np.eye(4)
    j = parent.get(k)
    while j is not None:
        base = _node_matrix(nodes[j]) @ base
        j = parent.get(j)
    node = nodes[k]
    extras = doc.get("asset", {}).get("extras", {}).get("posekit", {})
    t_in = trans = rot = None
    for anim in doc.get("animations", []):
        for ch in anim.get("channels", []):
            tgt = ch.get("target", {})
            if tgt.get("node") != k or tgt.get("path") not in ("translation", "rotation"):
                continue
            smp = anim["samplers"][ch["sampler"]]
            t = _accessor(doc, smp["input"], binary, p)[:, 0]
            if t_in is not None and (len(t) != len(t_in) or not np.array_equal(t, t_in)):
                raise PosekitError(f"{p}: the camera's translation and rotation samplers have different times")
            t_in = t
            out = _accessor(doc, smp["output"], binary, p)
            if tgt["path"] == "translation":
                trans = out
            else:
                rot = out
    static = _node_matrix(node)
    if t_in is None:
        t_in = np.zeros(1)
    n = len(t_in)
    c = trans if trans is not None else np.broadcast_to(static[:3, 3], (n, 3))
    if rot is not None:
        q_gl = Q.from_xyzw(rot)
    else:
        q_gl = np.broadcast_to(Q.from_xyzw(np.array(node.get("rotation", [0, 0, 0, 1]), dtype=np.float64)), (n, 4))
    norms = np.linalg.norm(q_gl, axis=1)
    if not np.all(np.abs(norms - 1) < 1e-3):
        raise PosekitError(f"{p}: the camera's rotation samples are not unit quaternions")
    q_gl = q_gl / norms[:, None]
    if not np.allclose(base, np.eye(4)):
        bq = Q.from_matrix(base[:3, :3])
        q_gl = Q.multiply(bq, q_gl)
        c = c @ base[:3, :3].T + base[:3, 3]
    q_cv = Q.multiply(q_gl, GL_FROM_CV_QUAT)
    t0 = float(extras.get("t0", 0.0)) if isinstance(extras, dict) else 0.0
    ex: dict[str, Any] = {}
    cams = doc.get("cameras", [])
    persp = cams[node["camera"]].get("perspective", {}) if node["camera"] < len(cams) else {}
    fov = extras.get("fov_deg") if isinstance(extras, dict) else None
    if isinstance(fov, list) and len(fov) == n:
        ex[FOV] = np.array(fov, dtype=np.float64)
    elif "yfov" in persp:
        ex[FOV] = np.full(n, np.degrees(float(persp["yfov"])))
    size = extras.get("image_size") if isinstance(extras, dict) else None
    if isinstance(size, list) and len(size) == 2:
        ex[SIZE] = np.tile(np.array(size, dtype=np.int64), (n, 1))
    pose = Pose(q_cv, np.asarray(c, dtype=np.float64))
    return stamped_trajectory(t0 + t_in, pose.quat, pose.translation, p, lambda i: f"{p}: animation sample {i}",
                              duplicates, sort, extras=ex)

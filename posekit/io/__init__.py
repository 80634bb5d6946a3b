"""Trajectory files: one module per format, each converting to and from :class:`~posekit.Trajectory`.

``read_trajectory(path, format=None)`` / ``write_trajectory(path, trajectory, format=None)`` handle

========  ==============================================================  ==========================
format    file                                                            stored direction
========  ==============================================================  ==========================
tum       ``timestamp tx ty tz qx qy qz qw`` (:mod:`posekit.io.tum`)        world_from_cam
kitti     12 numbers, row-major 3x4 ``[R | c]`` (:mod:`posekit.io.kitti`)  world_from_cam
euroc     ``#timestamp [ns], p_x, p_y, p_z, q_w, q_x, q_y, q_z``            world_from_body
colmap    sparse model folder, text or binary (:mod:`posekit.io.colmap`)  cam_from_world
json      posekit JSON, lossless (:mod:`posekit.io.posekit_json`)         world_from_cam
========  ==============================================================  ==========================

The format comes from ``format=``; else the extension: ``.tum`` → tum; ``.kitti`` → kitti; ``.csv`` → euroc;
``.json`` → json; a folder (or, for writing, a path without extension), or a ``cameras/images/points3D/rigs/frames``
``.txt``/``.bin`` file → colmap; ``.txt`` → tum, or kitti when its first data line holds 12 numbers, or euroc when
it has commas; else the content (first data line: ``{`` → json, commas → euroc, 8 numbers → tum, 12 → kitti).
A trajectory always comes back as ``world_from_cam``.
Every reader raises :class:`~posekit.errors.PosekitError` (a ``ValueError``) naming the file and line on a
malformed line, a quaternion whose norm is off 1 by more than ``QUAT_NORM_TOL`` (within it, it is normalised),
or duplicate / decreasing timestamps. Writers are atomic (temporary file, then rename). Only posekit JSON keeps
covariance, names and extras; COLMAP keeps names (and timestamps through them); the others keep poses and
timestamps only.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import PosekitError
from ..trajectory import Trajectory, as_trajectory
from ._common import QUAT_NORM_TOL, data_lines
from .colmap import MODEL_FILES, read_colmap, write_colmap
from .euroc import parse_euroc, read_euroc, write_euroc
from .kitti import parse_kitti, read_kitti, write_kitti
from .posekit_json import parse_json, read_json, write_json
from .tum import parse_tum, read_tum, write_tum

__all__ = [
    "read_trajectory",
    "write_trajectory",
    "parse_trajectory",
    "format_trajectory",
    "detect_format",
    "FORMATS",
    "QUAT_NORM_TOL",
    "read_tum",
    "write_tum",
    "read_kitti",
    "write_kitti",
    "read_euroc",
    "write_euroc",
    "read_colmap",
    "write_colmap",
    "read_json",
    "write_json",
]

FORMATS = ("tum", "kitti", "euroc", "colmap", "json")
_EXT = {".tum": "tum", ".kitti": "kitti", ".csv": "euroc", ".json": "json"}


def check_format(fmt: str) -> str:
    """Validate a format name (case-insensitive); returns it lowercased."""
    f = str(fmt).lower()
    if f not in FORMATS:
        raise PosekitError(f"format: unknown format {fmt!r}; known: {', '.join(FORMATS)}")
    return f


def sniff_text(text: str, path: object = "<string>") -> str:
    """Format of trajectory text from its first data line (json, euroc, tum or kitti)."""
    s = text.lstrip()
    if s.startswith("{"):
        return "json"
    if s.lower().startswith("#timestamp"):
        return "euroc"
    lines = data_lines(text)
    if not lines:
        raise PosekitError(f"{path}: no data lines; cannot tell the format (pass a format: {', '.join(FORMATS)})")
    first = lines[0][1]
    if "," in first:
        return "euroc"
    n = len(first.split())
    if n == 8:
        return "tum"
    if n == 12:
        return "kitti"
    raise PosekitError(
        f"{path}:{lines[0][0]}: cannot tell the format: {n} values on the first data line "
        f"(8 = tum, 12 = kitti); pass a format: {', '.join(FORMATS)}"
    )


def _head(path: Path, size: int = 65536) -> str:
    try:
        with open(path, "rb") as fh:
            return fh.read(size).decode("utf-8", errors="replace")
    except FileNotFoundError:
        raise PosekitError(f"{path}: no such file") from None
    except OSError as exc:
        raise PosekitError(f"{path}: cannot be read ({exc})") from None


def detect_format(path: str | os.PathLike[str], format: str | None = None, for_writing: bool = False) -> str:  # noqa: A002
    """The format of ``path`` by the rules of the module docstring (``format=`` wins)."""
    if format is not None:
        return check_format(format)
    p = Path(path)
    ext = p.suffix.lower()
    if ext in (".txt", ".bin") and p.stem in MODEL_FILES:
        return "colmap"
    if ext in _EXT:
        return _EXT[ext]
    if p.is_dir() or (for_writing and ext == ""):
        return "colmap"  # a model folder
    if ext == ".txt":
        if for_writing or not p.exists():
            return "tum"
        lines = data_lines(_head(p))
        if lines and "," in lines[0][1]:
            return "euroc"
        return "kitti" if lines and len(lines[0][1].split()) == 12 else "tum"
    if for_writing:
        raise PosekitError(f"{p}: cannot tell the format from the extension {ext!r}; pass one of {', '.join(FORMATS)}")
    if not p.exists():
        raise PosekitError(f"{p}: no such file")
    return sniff_text(_head(p), p)


def read_trajectory(path: str | os.PathLike[str], format: str | None = None) -> Trajectory:  # noqa: A002
    """Read a trajectory file of any supported format; the result holds ``world_from_cam`` poses.

    Args:
        path: a file, or a COLMAP model folder.
        format: one of ``FORMATS``; default: from the extension or the content (module docstring).
    """
    fmt = detect_format(path, format)
    readers = {"tum": read_tum, "kitti": read_kitti, "euroc": read_euroc, "colmap": read_colmap, "json": read_json}
    return readers[fmt](path)


def write_trajectory(path: str | os.PathLike[str], trajectory: Trajectory, format: str | None = None) -> None:  # noqa: A002
    """Write ``trajectory`` atomically in ``format`` (default: from the extension of ``path``).

    A ``.txt`` path without ``format=`` is written as TUM. A KITTI file gets a ``<stem>.times.txt`` sidecar
    when its timestamps are not the frame index (:mod:`posekit.io.kitti`); a COLMAP path is a model folder
    (text; binary when the path names a ``.bin`` model file).
    """
    trajectory = as_trajectory(trajectory)
    fmt = detect_format(path, format, for_writing=True)
    writers = {
        "tum": write_tum,
        "kitti": write_kitti,
        "euroc": write_euroc,
        "colmap": write_colmap,
        "json": write_json,
    }
    writers[fmt](path, trajectory)


def parse_trajectory(text: str, format: str | None = None, path: object = "<stdin>") -> Trajectory:  # noqa: A002
    """Parse trajectory text (stdin, say) in ``format`` (default: sniffed); COLMAP models cannot be text."""
    fmt = check_format(format) if format is not None else sniff_text(text, path)
    parsers = {"tum": parse_tum, "kitti": parse_kitti, "euroc": parse_euroc, "json": parse_json}
    if fmt not in parsers:
        raise PosekitError(f"{path}: format {fmt!r} is a folder and cannot be read from a stream")
    return parsers[fmt](text, path)


def format_trajectory(trajectory: Trajectory, format: str = "tum") -> str:  # noqa: A002
    """Trajectory as text (for stdout) in a text format (tum, kitti — no timestamps —, euroc, json)."""
    from .euroc import format_euroc
    from .kitti import format_kitti
    from .posekit_json import format_json
    from .tum import format_tum

    fmt = check_format(format)
    formatters = {"tum": format_tum, "kitti": format_kitti, "euroc": format_euroc, "json": format_json}
    if fmt not in formatters:
        raise PosekitError(f"format {fmt!r} is a folder and cannot be written to a stream")
    return formatters[fmt](trajectory)

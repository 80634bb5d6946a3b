"""KITTI odometry pose files: 12 numbers per line, the row-major 3x4 matrix ``[R | c]`` of ``world_from_cam``.

KITTI files carry no timestamps. The reader takes them, in this order, from

1. ``times=`` (a path) when given,
2. ``<stem>.times.txt`` beside the file (the sidecar :func:`write_kitti` writes, e.g. ``00.times.txt`` for
   ``00.txt``),
3. ``times.txt`` beside the file (KITTI's own convention: one time in seconds per line in the sequence folder),
4. else the frame index ``0, 1, 2, ...``, marked ``Trajectory.has_times = False``: the poses have no times, and
   the time-based commands (smooth, interpolate, average, eval against a timed reference, info's duration and
   rate) refuse such a trajectory, naming ``--times FILE`` and ``--fps-in RATE``.

``fps=RATE`` (the CLI's ``--fps-in``) gives frame ``i`` the time ``i / RATE`` seconds instead of looking for a
times file (an explicit ``times=`` and ``fps=`` together are an error).

A times file must hold exactly one number per pose, else it is an error naming both files.

The writer writes the poses and, when the timestamps are not the frame index (or a times file already sits
beside the output, which would otherwise be read back with the wrong times), the sidecar ``<stem>.times.txt``;
``times=False`` never writes one, ``times=True`` always does. It never writes or overwrites a plain ``times.txt``.
Timestamps the sidecar cannot keep apart (under 1 ns between neighbours) are refused, naming the frames.
Numbers are written with ``%.12g`` (12 significant digits: rotation entries good to about 1e-12).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from .. import quat as Q
from ..errors import PosekitError
from ..pose import Pose
from ..trajectory import Trajectory
from . import _common
from ._common import (
    at_lines,
    atomic_write_bytes,
    check_rotation_matrices,
    check_time_resolution,
    data_lines,
    format_rows,
    parse_numeric_rows,
    read_text,
    stamped_trajectory,
)

__all__ = ["read_kitti", "write_kitti", "parse_kitti", "format_kitti", "sidecar_times_path"]

_FIELDS = "r11 r12 r13 tx r21 r22 r23 ty r31 r32 r33 tz (row-major 3x4 world_from_cam)"


def sidecar_times_path(path: str | os.PathLike[str]) -> Path:
    """``<folder>/<stem>.times.txt`` for a KITTI pose file ``<folder>/<stem>.<ext>``."""
    p = Path(path)
    return p.with_name(p.stem + ".times.txt")


def parse_kitti(
    text: str,
    path: object = "<string>",
    timestamps: np.ndarray | None = None,
    duplicates: str = "first",
    sort: bool = False,
    times_where: Callable[[int], str] | None = None,
) -> Trajectory:
    """Parse KITTI text (12 numbers a line) into a Trajectory; ``timestamps`` default to the frame index.

    Matrices are accepted when ``max |RᵀR − I| <= 1e-3`` and ``det R > 0`` (float32-rounded files, with
    diagonals of 0.99999994, are fine) and projected onto the nearest rotation; further off is an error naming
    the line. ``duplicates`` / ``sort`` apply to the timestamps (:func:`posekit.sync.apply_stamp_policy`);
    ``times_where(i)`` names where time ``i`` came from (the times file's line).
    """
    table = _common.parse_table(_common.text_bytes(text), 12) if len(text) >= _common.KERNEL_MIN_BYTES else None
    lineno, arr = (table[0], table[1]) if table is not None else _parse_slow(text, path)
    return _from_table(lineno, arr, path, timestamps, duplicates, sort, times_where)


def _parse_slow(text: str, path: object) -> tuple[np.ndarray, np.ndarray]:
    """(line numbers, values (K, 12)) of KITTI text by the Python path (errors name the line)."""
    lines = data_lines(text)
    if not lines:
        raise PosekitError(f"{path}: no poses found (expected lines of 12 numbers: {_FIELDS})")
    arr = parse_numeric_rows(lines, path, 12, _FIELDS)
    return np.array([n for n, _ in lines]), arr


def _from_table(
    lineno: np.ndarray,
    arr: np.ndarray,
    path: object,
    timestamps: np.ndarray | None,
    duplicates: str,
    sort: bool,
    times_where: Callable[[int], str] | None,
) -> Trajectory:
    m = arr.reshape(-1, 3, 4)
    check_rotation_matrices(m[:, :, :3], path, lineno)
    q = Q.from_matrix(m[:, :, :3])
    if timestamps is None:
        return Trajectory(np.arange(len(arr), dtype=np.float64), Pose(q, m[:, :, 3]), has_times=False)
    if len(timestamps) != len(arr):
        raise PosekitError(f"{path}: {len(arr)} poses but {len(timestamps)} timestamps")
    return stamped_trajectory(np.asarray(timestamps, dtype=np.float64), q, m[:, :, 3], path,
                              times_where or at_lines(path, lineno), duplicates, sort)


def _read_times(path: Path) -> tuple[np.ndarray, np.ndarray]:
    table = _common.parse_table(_common.read_bytes(path), 1)
    if table is not None:
        return table[1][:, 0], table[0]
    lines = data_lines(read_text(path))
    arr = parse_numeric_rows(lines, path, 1, "time in seconds")[:, 0]
    return arr, np.array([n for n, _ in lines])


def read_kitti(
    path: str | os.PathLike[str],
    times: str | os.PathLike[str] | None = None,
    duplicates: str = "first",
    sort: bool = False,
    fps: float | None = None,
) -> Trajectory:
    """Read a KITTI pose file; timestamps from ``times``, a sidecar, ``times.txt`` or the index (module doc), or
    ``i / fps`` seconds when ``fps`` (frames per second, > 0) is given.
    ``duplicates`` / ``sort``: the duplicate policy for the times (errors name the times file's line)."""
    p = Path(path)
    if fps is not None:
        if times is not None:
            raise PosekitError(f"{p}: times= and fps=: give the times of a KITTI file one way, not both")
        if isinstance(fps, bool) or not isinstance(fps, (int, float, np.integer, np.floating)) or \
                not (np.isfinite(fps) and fps > 0):
            raise PosekitError(f"fps: expected a positive frame rate (frames per second), got {fps!r}")
        table = _common.parse_table(_common.read_bytes(p), 12)
        if table is not None:
            t_fps = np.arange(len(table[0]), dtype=np.float64) / float(fps)
            return _from_table(table[0], table[1], p, t_fps, duplicates, sort, None)
        text = read_text(p)
        n = len(data_lines(text))
        return _from_table(*_parse_slow(text, p), p, np.arange(n, dtype=np.float64) / float(fps), duplicates, sort,
                           None)
    table = _common.parse_table(_common.read_bytes(p), 12)
    text = read_text(p) if table is None else ""
    candidates = [Path(times)] if times is not None else [sidecar_times_path(p), p.with_name("times.txt")]
    tpath = next((c for c in candidates if c.is_file() and c.resolve() != p.resolve()), None)
    if times is not None and tpath is None:
        raise PosekitError(f"{times}: no such times file")
    t, where = None, None
    if tpath is not None:
        t, tlines = _read_times(tpath)
        n = len(data_lines(text)) if table is None else len(table[0])
        if len(t) != n:
            raise PosekitError(f"{p}: {n} poses but {tpath} holds {len(t)} times; expected one time per pose")
        where = at_lines(tpath, tlines)
    lineno, arr = (table[0], table[1]) if table is not None else _parse_slow(text, p)
    return _from_table(lineno, arr, p, t, duplicates, sort, where)


def format_kitti(trajectory: Trajectory) -> str:
    """KITTI text: one row-major ``[R | c]`` (world_from_cam) per line, ``%.12g``."""
    return b"".join(_kitti_chunks(trajectory)).decode("ascii")


def _kitti_chunks(trajectory: Trajectory) -> Iterator[bytes]:
    m = trajectory.world_from_cam.to_matrix3x4().reshape(len(trajectory), 12)
    return _rows_bytes(m, ["%.12g"] * 12)


def _rows_bytes(data: np.ndarray, fmts: list[str]) -> Iterator[bytes]:
    """The bytes of ``format_rows(data, fmts)``, by the compiled printer for long tables."""
    if len(data) >= _common.KERNEL_MIN_ROWS:
        return _common.format_table_chunks(data, fmts)
    return iter([format_rows(data, fmts).encode("ascii")])


def write_kitti(path: str | os.PathLike[str], trajectory: Trajectory, times: bool | None = None) -> None:
    """Write a KITTI pose file atomically, plus the sidecar ``<stem>.times.txt`` per ``times`` (module doc)."""
    p = Path(path)
    side = sidecar_times_path(p)
    if times is None:
        is_index = np.array_equal(trajectory.timestamps, np.arange(len(trajectory), dtype=np.float64))
        times = not is_index or side.exists() or p.with_name("times.txt").exists()
    chunks = _kitti_chunks(trajectory)
    if times:
        check_time_resolution(trajectory.timestamps, "KITTI times", trajectory.names)
        atomic_write_bytes(side, _rows_bytes(trajectory.timestamps[:, None], ["%.9f"]))
    atomic_write_bytes(p, chunks)

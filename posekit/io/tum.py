"""TUM RGB-D trajectory files: ``timestamp tx ty tz qx qy qz qw`` per line, ``world_from_cam``.

Lines starting with ``#`` and blank lines are ignored. The quaternion is scalar-last in the file and
converted to posekit's ``[w, x, y, z]`` here, at the edge.
"""

from __future__ import annotations

import os
from collections.abc import Iterator

import numpy as np

from .. import quat as Q
from ..errors import PosekitError
from ..trajectory import Trajectory
from . import _common as C

__all__ = ["read_tum", "write_tum", "parse_tum", "format_tum"]

_FIELDS = "timestamp tx ty tz qx qy qz qw"


def parse_tum(text: str, path: object = "<string>", duplicates: str = "first", sort: bool = False) -> Trajectory:
    """Parse TUM text into a Trajectory; errors name ``path`` and the line. ``duplicates`` / ``sort``: the
    duplicate policy (:func:`posekit.sync.apply_stamp_policy`).

    Stamps of nine decimals or fewer at Unix-time scale (beyond what float64 seconds keep to the nanosecond) are
    also kept exactly, as int64 nanoseconds in ``extras["stamp_ns"]``; :func:`format_tum` and the bag writer print
    from them, so a bag -> TUM -> bag round trip keeps every stamp to 1 ns."""
    if len(text) >= C.KERNEL_MIN_BYTES:
        fast = _parse_fast(C.text_bytes(text), path, duplicates, sort)
        if fast is not None:
            return fast
    return _parse_slow(text, path, duplicates, sort)


def _parse_fast(data: np.ndarray, path: object, duplicates: str, sort: bool) -> Trajectory | None:
    """:func:`parse_tum` of :func:`posekit.io._common.read_bytes` bytes by the compiled parser; None when the
    text is short or not plain (then the Python path reads it, and names a bad line)."""
    table = C.parse_table(data, 8, None, "stamp")
    if table is None:
        return None
    lineno, arr, ns = table
    return _trajectory(arr, lineno, ns, path, duplicates, sort)


def _parse_slow(text: str, path: object, duplicates: str, sort: bool) -> Trajectory:
    lineno, lines = C.data_line_arrays(text)
    if not lines:
        raise PosekitError(f"{path}: no poses found (expected lines of '{_FIELDS}')")
    arr = C.parse_numeric_texts(lineno, lines, path, 8, _FIELDS)
    # only stamps at Unix-time scale need their nanoseconds kept (below 2^22 s float64 seconds are exact to well
    # under 1 ns): the per-token parse is skipped for the others
    big = float(np.abs(arr[:, 0]).max()) >= C.EXACT_BELOW
    ns = C.ns_from_decimal_text([t.split(None, 1)[0] for t in lines]) if big else None
    del lines
    return _trajectory(arr, lineno, ns, path, duplicates, sort)


def _trajectory(
    arr: np.ndarray, lineno: np.ndarray, ns: np.ndarray | None, path: object, duplicates: str, sort: bool
) -> Trajectory:
    where = C.at_lines(path, lineno)
    q = C.check_unit_quats(Q.from_xyzw(arr[:, 4:8]), where)
    extras = {} if ns is None else {C.STAMP_NS: ns}
    return C.stamped_trajectory(arr[:, 0], q, arr[:, 1:4], path, where, duplicates, sort, extras=extras)


def read_tum(path: str | os.PathLike[str], duplicates: str = "first", sort: bool = False) -> Trajectory:
    """Read a TUM file (``timestamp tx ty tz qx qy qz qw``, world_from_cam); ``duplicates`` / ``sort`` as in
    :func:`parse_tum`."""
    fast = _parse_fast(C.read_bytes(path), path, duplicates, sort)
    if fast is not None:
        return fast
    return _parse_slow(C.read_text(path), path, duplicates, sort)


def format_tum(trajectory: Trajectory) -> str:
    """TUM text: timestamps to 1 ns, positions to 1 nm, canonical (``qw ≥ 0``) quaternions to 1e-12.

    Timestamps that 1 ns cannot keep apart (less than 1 ns between neighbours) are refused, naming the frames.
    """
    return b"".join(_tum_chunks(trajectory)).decode("ascii")


def _tum_chunks(trajectory: Trajectory) -> Iterator[bytes]:
    """:func:`format_tum`'s bytes in pieces of :data:`posekit.io._common.ROWS_PER_CHUNK` lines (the checks first)."""
    C.check_time_resolution(trajectory.timestamps, "TUM", trajectory.names)
    q = Q.to_xyzw(Q.canonical(trajectory.quats))
    ns = C.exact_stamps_ns(trajectory.timestamps, trajectory.extras)  # exact nanoseconds, when kept
    yield f"# {_FIELDS}\n".encode("ascii")
    fast = len(q) >= C.KERNEL_MIN_ROWS
    if ns is None:
        data = np.column_stack([trajectory.timestamps, trajectory.positions, q])
        if fast:
            yield from C.format_table_chunks(data, ["%.9f"] * 4 + ["%.12f"] * 4)
            return
        yield from (c.encode("ascii") for c in C.format_row_chunks(data, ["%.9f"] * 4 + ["%.12f"] * 4))
        return
    data = np.column_stack([trajectory.positions, q])
    if fast:
        yield from C.format_table_chunks(data, ["%.9f"] * 3 + ["%.12f"] * 4, ns=ns, ns_as="seconds")
        return
    step = C.ROWS_PER_CHUNK
    for a, chunk in zip(range(0, len(data), step), C.format_row_chunks(data, ["%.9f"] * 3 + ["%.12f"] * 4),
                        strict=True):
        stamps = C.ns_texts(ns[a : a + step])
        yield "".join(f"{s} {r}\n" for s, r in zip(stamps, chunk.splitlines(), strict=True)).encode("ascii")


def write_tum(path: str | os.PathLike[str], trajectory: Trajectory) -> None:
    """Write a TUM file atomically (see :func:`format_tum` for the precision)."""
    C.atomic_write_bytes(path, _tum_chunks(trajectory))


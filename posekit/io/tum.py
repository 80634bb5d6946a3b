"""TUM RGB-D trajectory files: ``timestamp tx ty tz qx qy qz qw`` per line, ``world_from_cam``.

Lines starting with ``#`` and blank lines are ignored. The quaternion is scalar-last in the file and
converted to posekit's ``[w, x, y, z]`` here, at the edge.
"""

from __future__ import annotations

import os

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
    lines = C.data_lines(text)
    if not lines:
        raise PosekitError(f"{path}: no poses found (expected lines of '{_FIELDS}')")
    arr = C.parse_numeric_rows(lines, path, 8, _FIELDS)
    lineno = np.array([n for n, _ in lines])
    where = C.at_lines(path, lineno)
    q = C.check_unit_quats(Q.from_xyzw(arr[:, 4:8]), where)
    ns = C.ns_from_decimal_text([t.split(None, 1)[0] for _, t in lines])
    extras = {} if ns is None else {C.STAMP_NS: ns}
    return C.stamped_trajectory(arr[:, 0], q, arr[:, 1:4], path, where, duplicates, sort, extras=extras)


def read_tum(path: str | os.PathLike[str], duplicates: str = "first", sort: bool = False) -> Trajectory:
    """Read a TUM file (``timestamp tx ty tz qx qy qz qw``, world_from_cam); ``duplicates`` / ``sort`` as in
    :func:`parse_tum`."""
    return parse_tum(C.read_text(path), path, duplicates, sort)


def format_tum(trajectory: Trajectory) -> str:
    """TUM text: timestamps to 1 ns, positions to 1 nm, canonical (``qw ≥ 0``) quaternions to 1e-12.

    Timestamps that 1 ns cannot keep apart (less than 1 ns between neighbours) are refused, naming the frames.
    """
    C.check_time_resolution(trajectory.timestamps, "TUM", trajectory.names)
    q = Q.to_xyzw(Q.canonical(trajectory.quats))
    stamps = C.format_stamps(trajectory.timestamps, trajectory.extras)  # exact nanoseconds, when kept
    if stamps is None:
        data = np.column_stack([trajectory.timestamps, trajectory.positions, q])
        return f"# {_FIELDS}\n" + C.format_rows(data, ["%.9f"] * 4 + ["%.12f"] * 4)
    rest = C.format_rows(np.column_stack([trajectory.positions, q]), ["%.9f"] * 3 + ["%.12f"] * 4).splitlines()
    return f"# {_FIELDS}\n" + "".join(f"{s} {r}\n" for s, r in zip(stamps, rest, strict=True))


def write_tum(path: str | os.PathLike[str], trajectory: Trajectory) -> None:
    """Write a TUM file atomically (see :func:`format_tum` for the precision)."""
    C.atomic_write_text(path, format_tum(trajectory))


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
from ._common import (
    at_lines,
    atomic_write_text,
    check_time_resolution,
    check_unit_quats,
    data_lines,
    format_rows,
    parse_numeric_rows,
    read_text,
    stamped_trajectory,
)

__all__ = ["read_tum", "write_tum", "parse_tum", "format_tum"]

_FIELDS = "timestamp tx ty tz qx qy qz qw"


def parse_tum(text: str, path: object = "<string>", duplicates: str = "first", sort: bool = False) -> Trajectory:
    """Parse TUM text into a Trajectory; errors name ``path`` and the line. ``duplicates`` / ``sort``: the
    duplicate policy (:func:`posekit.sync.apply_stamp_policy`)."""
    lines = data_lines(text)
    if not lines:
        raise PosekitError(f"{path}: no poses found (expected lines of '{_FIELDS}')")
    arr = parse_numeric_rows(lines, path, 8, _FIELDS)
    lineno = np.array([n for n, _ in lines])
    where = at_lines(path, lineno)
    q = check_unit_quats(Q.from_xyzw(arr[:, 4:8]), where)
    return stamped_trajectory(arr[:, 0], q, arr[:, 1:4], path, where, duplicates, sort)


def read_tum(path: str | os.PathLike[str], duplicates: str = "first", sort: bool = False) -> Trajectory:
    """Read a TUM file (``timestamp tx ty tz qx qy qz qw``, world_from_cam); ``duplicates`` / ``sort`` as in
    :func:`parse_tum`."""
    return parse_tum(read_text(path), path, duplicates, sort)


def format_tum(trajectory: Trajectory) -> str:
    """TUM text: timestamps to 1 ns, positions to 1 nm, canonical (``qw ≥ 0``) quaternions to 1e-12.

    Timestamps that 1 ns cannot keep apart (less than 1 ns between neighbours) are refused, naming the frames.
    """
    check_time_resolution(trajectory.timestamps, "TUM", trajectory.names)
    q = Q.to_xyzw(Q.canonical(trajectory.quats))
    data = np.column_stack([trajectory.timestamps, trajectory.positions, q])
    return f"# {_FIELDS}\n" + format_rows(data, ["%.9f"] * 4 + ["%.12f"] * 4)


def write_tum(path: str | os.PathLike[str], trajectory: Trajectory) -> None:
    """Write a TUM file atomically (see :func:`format_tum` for the precision)."""
    atomic_write_text(path, format_tum(trajectory))


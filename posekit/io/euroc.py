"""EuRoC / ASL CSV: ``#timestamp [ns], p_x [m], p_y [m], p_z [m], q_w [], q_x [], q_y [], q_z []``.

One pose per line, comma separated, ``world_from_body`` (posekit reads it as ``world_from_cam``), timestamps
in integer nanoseconds (seconds in posekit: ``t = ns · 1e-9``; written back as ``round(t · 1e9)``, so a round
trip keeps the time to 1 ns). Lines starting with ``#`` are comments. Rows with more than 8 columns (the
ground-truth ``state_groundtruth_estimate0/data.csv`` adds velocity and IMU biases) are accepted when every
row has the same count; the extra columns go to ``extras`` under the names of the header (or ``col<k>``).
Of a trajectory's extras, those named in :data:`COUNT_COLUMNS` (``inputs_averaged``, the inputs each frame of
``posekit average`` averaged) are written as further integer columns, named in the header, and read back as int64.
"""

from __future__ import annotations

import itertools
import os
import re
from collections.abc import Iterator

import numpy as np

from ..errors import PosekitError
from ..trajectory import Trajectory
from . import _common
from ._common import (
    STAMP_NS,
    at_lines,
    check_time_resolution,
    check_unit_quats,
    data_lines,
    exact_stamps_ns,
    format_rows,
    parse_numeric_rows,
    read_text,
    stamped_trajectory,
)

__all__ = ["read_euroc", "write_euroc", "parse_euroc", "format_euroc", "COUNT_COLUMNS"]

# per-frame integer extras written as columns after the eight (and read back as int64)
COUNT_COLUMNS = ("inputs_averaged",)

HEADER = "#timestamp [ns], p_x [m], p_y [m], p_z [m], q_w [], q_x [], q_y [], q_z []"
_FIELDS = "timestamp [ns], p_x, p_y, p_z, q_w, q_x, q_y, q_z"
_INT = re.compile(r"^\s*[+-]?\d+\s*$")


def _header_names(text: str) -> list[str] | None:
    for ln in text.splitlines():
        s = ln.strip()
        if not s:
            continue
        if s.startswith("#"):
            names = [re.sub(r"\s*\[.*?\]\s*", "", c).strip() for c in s.lstrip("#").split(",")]
            return names
        return None
    return None


def parse_euroc(text: str, path: object = "<string>", duplicates: str = "first", sort: bool = False) -> Trajectory:
    """Parse EuRoC CSV text into a Trajectory; errors name ``path`` and the line. ``duplicates`` / ``sort``: the
    duplicate policy (:func:`posekit.sync.apply_stamp_policy`), applied to the integer nanoseconds."""
    if len(text) >= _common.KERNEL_MIN_BYTES:
        fast = _parse_fast(_common.text_bytes(text), path, duplicates, sort)
        if fast is not None:
            return fast
    return _parse_slow(text, path, duplicates, sort)


def _parse_fast(data: np.ndarray, path: object, duplicates: str, sort: bool) -> Trajectory | None:
    """:func:`parse_euroc` by the compiled parser (None: short or not plain text; the Python path decides)."""
    table = _common.parse_table(data, -1, ",", "int")
    if table is None or table[1].shape[1] < 8:
        return None
    linenos, arr, ns = table
    assert ns is not None
    head = data[:65536].tobytes().decode("utf-8", errors="replace")
    return _trajectory(ns, arr[:, 1:], linenos, head, path, duplicates, sort)


def _parse_slow(text: str, path: object, duplicates: str, sort: bool) -> Trajectory:
    lines = data_lines(text)
    if not lines:
        raise PosekitError(f"{path}: no poses found (expected lines of '{_FIELDS}')")
    first, rest = [], []
    for lineno, ln in lines:
        head, comma, tail = ln.partition(",")
        if not comma:
            raise PosekitError(f"{path}:{lineno}: expected comma-separated values ({_FIELDS}), got no comma")
        first.append(head)
        rest.append((lineno, tail))
    n_cols = rest[0][1].count(",") + 2
    if n_cols < 8:
        raise PosekitError(f"{path}:{lines[0][0]}: expected at least 8 values ({_FIELDS}), got {n_cols}")
    try:
        ns = np.array(first).astype(np.int64)
    except (ValueError, OverflowError):
        k = next((i for i, h in enumerate(first) if not _INT.match(h)), None)
        if k is None:  # all integers, one beyond int64 (over 292 years in nanoseconds)
            k = next(i for i, h in enumerate(first) if not -(2**63) <= int(h) < 2**63)
            raise PosekitError(
                f"{path}:{lines[k][0]}: timestamp {first[k].strip()!r} ({len(first[k].strip())} characters) does "
                "not fit a 64-bit integer of nanoseconds"
            ) from None
        raise PosekitError(
            f"{path}:{lines[k][0]}: {first[k].strip()!r} is not an integer timestamp in nanoseconds"
        ) from None
    what = _FIELDS if n_cols == 8 else f"{_FIELDS} and {n_cols - 8} more columns like the first line"
    arr = parse_numeric_rows(rest, path, n_cols - 1, what, sep=",")
    linenos = np.array([n for n, _ in lines])
    return _trajectory(ns, arr, linenos, text, path, duplicates, sort)


def _trajectory(
    ns: np.ndarray, arr: np.ndarray, linenos: np.ndarray, head: str, path: object, duplicates: str, sort: bool
) -> Trajectory:
    """The Trajectory of the integer stamps ``ns`` and the other columns ``arr`` (K, n_cols - 1); ``head``: the
    text up to the first data line at least (its header names the extra columns)."""
    n_cols = arr.shape[1] + 1
    where = at_lines(path, linenos)
    t = (ns // 1_000_000_000).astype(np.float64) + (ns % 1_000_000_000).astype(np.float64) * 1e-9
    q = check_unit_quats(arr[:, 3:7], where)
    extras = {}
    if n_cols > 8:
        names = _header_names(head)
        if names is None or len(names) != n_cols:
            names = [f"col{k}" for k in range(n_cols)]
        for k in range(8, n_cols):
            col = arr[:, k - 1].copy()
            name = names[k] or f"col{k}"
            integral = np.all(col == np.round(col)) and np.all(np.abs(col) < 2.0**53)
            extras[name] = col.astype(np.int64) if name in COUNT_COLUMNS and integral else col
    if np.abs(ns).max() >= 2**22 * 10**9:  # Unix-time stamps: float64 seconds lose the nanoseconds; keep them
        extras[STAMP_NS] = ns
    return stamped_trajectory(t, q, arr[:, 0:3], path, where, duplicates, sort, extras=extras)


def read_euroc(path: str | os.PathLike[str], duplicates: str = "first", sort: bool = False) -> Trajectory:
    """Read an EuRoC CSV file (``timestamp [ns], p_xyz, q_wxyz``, world_from_body); ``duplicates`` / ``sort`` as
    in :func:`parse_euroc`."""
    fast = _parse_fast(_common.read_bytes(path), path, duplicates, sort)
    if fast is not None:
        return fast
    return _parse_slow(read_text(path), path, duplicates, sort)


def format_euroc(trajectory: Trajectory) -> str:
    """EuRoC CSV text: integer ns timestamps, positions to 1 nm, canonical (``q_w ≥ 0``) quaternions to 1e-12.

    The nanoseconds are the seconds' nearest integer multiple of 1 ns, from the whole seconds and the fraction
    apart (``t · 1e9`` in float64 would be coarser than 1 ns beyond 2^53 ns, 104 days). Timestamps that 1 ns
    cannot keep apart are refused, naming the frames.
    """
    return b"".join(_euroc_chunks(trajectory)).decode("ascii")


def _euroc_chunks(trajectory: Trajectory) -> Iterator[bytes]:
    """:func:`format_euroc`'s bytes in pieces (the checks done before the first)."""
    from .. import quat as Q

    t = trajectory.timestamps
    if np.abs(t).max(initial=0) >= 9.2e9:
        raise PosekitError("trajectory: timestamps too large for int64 nanoseconds (|t| >= 9.2e9 s)")
    ns = exact_stamps_ns(t, trajectory.extras)  # the file's (or a bag's) own nanoseconds, when kept
    if ns is None:
        whole = np.floor(t)
        ns = whole.astype(np.int64) * 1_000_000_000 + np.round((t - whole) * 1e9).astype(np.int64)
    check_time_resolution(t, "EuRoC", trajectory.names, written=lambda i: ns[i])
    counts = [c for c in COUNT_COLUMNS if c in trajectory.extras and np.asarray(trajectory.extras[c]).ndim == 1]
    data = np.column_stack([trajectory.positions, Q.canonical(trajectory.quats)]
                           + [np.asarray(trajectory.extras[c], dtype=np.float64) for c in counts])
    fmts = ["%.9f"] * 3 + ["%.12f"] * 4 + ["%d"] * len(counts)
    header = HEADER + "".join(f", {c} []" for c in counts)
    if len(t) >= _common.KERNEL_MIN_ROWS:
        return itertools.chain([(header + "\n").encode("ascii")],
                               _common.format_table_chunks(data, fmts, sep=",", ns=ns, ns_as="int"))
    rows = format_rows(data, fmts, sep=",").splitlines()
    ns_str = ns.astype(str)
    return iter([(header + "\n" + "".join(f"{a},{b}\n" for a, b in zip(ns_str.tolist(), rows, strict=True))
                  ).encode("ascii")])


def write_euroc(path: str | os.PathLike[str], trajectory: Trajectory) -> None:
    """Write an EuRoC CSV file atomically (see :func:`format_euroc`)."""
    _common.atomic_write_bytes(path, _euroc_chunks(trajectory))

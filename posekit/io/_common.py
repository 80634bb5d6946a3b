"""Shared pieces of the file readers and writers: atomic writes, line-numbered parse errors, quaternion checks."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from ..errors import PosekitError

# A stored quaternion whose norm is off 1 by more than this is an error; within it, it is normalised.
QUAT_NORM_TOL = 1e-3


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename.

    A failure leaves no partial file and leaves an existing file at ``path`` untouched.
    """
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Binary twin of :func:`atomic_write_text`."""
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise PosekitError(f"{target}: output folder {folder} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return target


def read_text(path: str | os.PathLike[str]) -> str:
    """Read a text file, turning a missing or unreadable file into a PosekitError naming it."""
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise PosekitError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise PosekitError(f"{p}: is a folder, expected a file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise PosekitError(f"{p}: cannot be read as text ({exc})") from None


def check_unit_quats(q_wxyz: np.ndarray, path: object, line_numbers: np.ndarray) -> np.ndarray:
    """Normalise quaternions read from a file; a norm off 1 by more than QUAT_NORM_TOL is an error."""
    n = np.linalg.norm(q_wxyz, axis=-1)
    bad = np.flatnonzero(~(np.abs(n - 1.0) <= QUAT_NORM_TOL))
    if bad.size:
        i = int(bad[0])
        raise PosekitError(
            f"{path}:{int(line_numbers[i])}: quaternion has norm {n[i]:.6g}, expected a unit quaternion "
            f"(tolerance {QUAT_NORM_TOL:g})"
        )
    return q_wxyz / n[:, None]


def check_increasing(timestamps: np.ndarray, path: object, line_numbers: np.ndarray) -> None:
    """Duplicate or decreasing timestamps are an error naming the line."""
    if timestamps.size > 1:
        step = np.diff(timestamps)
        bad = np.flatnonzero(~(step > 0))
        if bad.size:
            i = int(bad[0]) + 1
            kind = "duplicate" if step[i - 1] == 0 else "decreasing"
            raise PosekitError(
                f"{path}:{int(line_numbers[i])}: {kind} timestamp {timestamps[i]!r} "
                f"(previous {timestamps[i - 1]!r} on line {int(line_numbers[i - 1])}); timestamps must increase"
            )


def parse_numeric_rows(
    lines: list[tuple[int, str]], path: object, n_fields: int, what: str, sep: str | None = None
) -> np.ndarray:
    """Parse ``(line_number, text)`` rows of exactly ``n_fields`` numbers each into a float64 array.

    Errors name the file, the line and what was expected.
    """
    rows = []
    for lineno, text in lines:
        parts = text.split(sep) if sep else text.split()
        if len(parts) != n_fields:
            raise PosekitError(f"{path}:{lineno}: expected {n_fields} values ({what}), got {len(parts)}")
        try:
            rows.append([float(p) for p in parts])
        except ValueError:
            bad = next(p for p in parts if not _is_float(p))
            raise PosekitError(f"{path}:{lineno}: {bad.strip()!r} is not a number (expected {what})") from None
    arr = np.array(rows, dtype=np.float64).reshape(-1, n_fields)
    finite = np.isfinite(arr).all(axis=1)
    if not finite.all():
        i = int(np.flatnonzero(~finite)[0])
        raise PosekitError(f"{path}:{lines[i][0]}: NaN or infinity in ({what})")
    return arr


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True

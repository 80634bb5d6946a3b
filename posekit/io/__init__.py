"""Trajectory files: one module per format, each converting to and from :class:`~posekit.Trajectory`.

``read_trajectory(path, format=None)`` / ``write_trajectory(path, trajectory, format=None)`` pick the format
from ``format=``, else the extension, else the content.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import PosekitError
from ..trajectory import Trajectory
from .tum import read_tum, write_tum

__all__ = ["read_trajectory", "write_trajectory", "read_tum", "write_tum", "FORMATS"]

FORMATS = ("tum",)


def _format_of(path: str | os.PathLike[str], fmt: str | None) -> str:
    if fmt is not None:
        if fmt not in FORMATS:
            raise PosekitError(f"format: unknown format {fmt!r}; known: {', '.join(FORMATS)}")
        return fmt
    ext = Path(path).suffix.lower()
    if ext in (".tum", ".txt"):
        return "tum"
    raise PosekitError(f"{path}: cannot tell the format from the extension {ext!r}; pass format= one of {FORMATS}")


def read_trajectory(path: str | os.PathLike[str], format: str | None = None) -> Trajectory:  # noqa: A002
    """Read a trajectory file (``world_from_cam`` in the result, whatever the file stores)."""
    _format_of(path, format)
    return read_tum(path)


def write_trajectory(path: str | os.PathLike[str], trajectory: Trajectory, format: str | None = None) -> None:  # noqa: A002
    """Write a trajectory atomically in the given or inferred format."""
    _format_of(path, format)
    write_tum(path, trajectory)

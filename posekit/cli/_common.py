"""Helpers shared by the ``posekit`` commands: trajectory in/out with ``-`` for stdin/stdout, JSON output,
progress bars, and the ``--quiet`` / ``--json`` / ``--format`` options.

Only light imports at module level (click); numpy, tqdm and the io modules load inside the functions.
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import click

from posekit.errors import PosekitError

if TYPE_CHECKING:
    from posekit.trajectory import Trajectory

__all__ = [
    "read_input",
    "write_output",
    "print_json",
    "progress",
    "progress_hook",
    "check_not_input",
    "same_file",
    "quiet_option",
    "json_option",
    "format_option",
    "FORMAT_CHOICES",
]

T = TypeVar("T")
FORMAT_CHOICES = ("tum", "kitti", "euroc", "colmap", "json")


def read_input(path: str | os.PathLike[str], fmt: str | None = None) -> Trajectory:
    """Read a trajectory from ``path`` (``'-'``: stdin, TUM unless ``fmt``) in ``fmt`` or the detected format."""
    from posekit.io import parse_trajectory, read_trajectory

    if str(path) == "-":
        text = sys.stdin.read()
        return parse_trajectory(text, fmt or "tum", path="<stdin>")
    return read_trajectory(path, format=fmt)


def same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """True when ``a`` and ``b`` name the same existing file or folder (or the same resolved path)."""
    if str(a) == "-" or str(b) == "-":
        return False
    pa, pb = Path(a), Path(b)
    try:
        if pa.exists() and pb.exists():
            return os.path.samefile(pa, pb)
    except OSError:
        pass
    return pa.resolve() == pb.resolve()


def check_not_input(output: str | os.PathLike[str], inputs: Iterable[str | os.PathLike[str]] = ()) -> None:
    """Refuse an output path that is (the same file as) one of the inputs, naming it."""
    for src in inputs:
        if same_file(output, src):
            raise PosekitError(f"{output}: output is the same file as the input {src}; refusing to overwrite it")


def write_output(
    path: str | os.PathLike[str],
    trajectory: Trajectory,
    fmt: str | None = None,
    inputs: Sequence[str | os.PathLike[str]] = (),
) -> None:
    """Write ``trajectory`` atomically to ``path`` (``'-'``: stdout, TUM unless ``fmt``).

    An output equal to (the same file as) any of ``inputs`` is refused with a PosekitError naming it.
    """
    from posekit.io import format_trajectory, write_trajectory

    if str(path) == "-":
        sys.stdout.write(format_trajectory(trajectory, fmt or "tum"))
        sys.stdout.flush()
        return
    check_not_input(path, inputs)
    write_trajectory(path, trajectory, format=fmt)


def _jsonable(obj: Any) -> Any:
    import numpy as np

    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return _jsonable(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):  # NaN and infinities are not JSON
        return None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def print_json(obj: Any) -> None:
    """Print ``obj`` as one JSON object on one line of stdout (numpy values converted; NaN and ±inf as null)."""
    sys.stdout.write(json.dumps(_jsonable(obj), allow_nan=False) + "\n")
    sys.stdout.flush()


def progress(
    iterable: Iterable[T], total: int | None = None, desc: str = "", quiet: bool = False
) -> Iterator[T]:
    """Iterate with a tqdm bar on stderr (none when ``quiet``)."""
    if quiet:
        yield from iterable
        return
    from tqdm import tqdm

    yield from tqdm(iterable, total=total, desc=desc, file=sys.stderr, leave=False, dynamic_ncols=True)


def progress_hook(desc: str = "", quiet: bool = False) -> Any:
    """The ``progress=`` argument for the API's per-frame loops (``posekit.synth.render_scene``,
    ``posekit.estimate.from_scene``): ``False`` when ``quiet``, else a callable ``(iterable, total) -> iterable``
    that wraps the loop in a tqdm bar on stderr."""
    if quiet:
        return False

    def hook(iterable: Iterable[T], total: int | None = None) -> Iterator[T]:
        return progress(iterable, total=total, desc=desc)

    return hook


def quiet_option(f: Callable[..., Any]) -> Callable[..., Any]:
    """``-q/--quiet``: no progress bars."""
    return click.option("-q", "--quiet", is_flag=True, help="No progress bars on stderr.")(f)


def json_option(f: Callable[..., Any]) -> Callable[..., Any]:
    """``--json``: print the figures as one JSON object on stdout."""
    return click.option("--json", "as_json", is_flag=True, help="Print the figures as one JSON object on stdout.")(f)


def format_option(*names: str, help: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:  # noqa: A002
    """A ``--from``/``--to``-style option choosing one of :data:`FORMAT_CHOICES` (default: detect)."""
    return click.option(*names, type=click.Choice(FORMAT_CHOICES, case_sensitive=False), default=None, help=help)

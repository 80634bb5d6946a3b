"""Helpers shared by the ``posekit`` commands: trajectory in/out with ``-`` for stdin/stdout, JSON output,
progress bars, and the ``--quiet`` / ``--json`` / ``--format`` options and the reading options
(``--duplicates``, ``--sort``, ``--topic``, ``--times``).

Only light imports at module level (click and the format registry, which loads no format module); numpy, tqdm
and the io modules load inside the functions.
"""

from __future__ import annotations

import json
import math
import os
import sys
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import click

from posekit.choices import Duplicates, names
from posekit.errors import PosekitError
from posekit.io.registry import FORMATS, get_format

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
    "read_options",
    "note_output",
    "FORMAT_CHOICES",
    "formats_help",
]

T = TypeVar("T")
FORMAT_CHOICES = tuple(FORMATS)
_META = "posekit.read"  # click context meta: the reading options and the stamp repairs of this command


def formats_help() -> str:
    """One line per registered format (name, suffixes, what it holds), for ``--help`` texts."""
    rows = []
    for f in FORMATS.values():
        where = " ".join(f.suffixes) or ("folder" if f.folder else "by content")
        rows.append(f"  {f.name:7} {where:12} {f.description}")
    return "\n".join(rows)


def _meta() -> dict[str, Any]:
    ctx = click.get_current_context(silent=True)
    if ctx is None:
        return {}
    return ctx.meta.setdefault(_META, {})  # type: ignore[no-any-return]


def _store(ctx: click.Context, param: click.Parameter, value: Any) -> Any:
    if value is not None and value is not False:
        ctx.meta.setdefault(_META, {})[param.name] = value
    return value


def read_options(
    *, times_flag: str = "--times", roles: tuple[str, ...] = ()
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """The reading options of a command: ``--duplicates``, ``--sort``, ``--topic`` (``--<role>-topic`` per role,
    e.g. ``est``/``ref`` for ``eval``) and a KITTI times file (``times_flag``). They do not reach the command's
    function: :func:`read_input` takes them from the click context."""

    def deco(f: Callable[..., Any]) -> Callable[..., Any]:
        opts = [
            click.option("--duplicates", type=click.Choice(names(Duplicates)), default=None, expose_value=False,
                         callback=_store, help="Repeated timestamps: keep the first (default; one warning line), "
                                               "the last, their mean, or make them an error."),
            click.option("--sort", is_flag=True, default=False, expose_value=False, callback=_store,
                         help="Sort lines by time (stably) before the duplicate policy; decreasing times are an "
                              "error without it."),
            click.option("--topic", type=str, default=None, expose_value=False, callback=_store,
                         help="Bag topic to read (with or without the leading /; TF chains as /tf:PARENT.CHILD)."),
            click.option(times_flag, "kitti_times", type=str, default=None, expose_value=False, callback=_store,
                         help="Times file for KITTI input (one time in seconds per line, as KITTI's times.txt)."),
        ]
        for role in roles:
            opts.append(click.option(f"--{role}-topic", f"{role}_topic", type=str, default=None, expose_value=False,
                                     callback=_store, help=f"Bag topic of {role.upper()}."))
        for opt in reversed(opts):
            f = opt(f)
        return f

    return deco


def read_input(path: str | os.PathLike[str], fmt: str | None = None, role: str | None = None) -> Trajectory:
    """Read a trajectory from ``path`` (``'-'``: stdin, TUM unless ``fmt``) in ``fmt`` or the detected format,
    with the command's reading options (:func:`read_options`; ``role`` picks ``--<role>-topic``).

    A repaired file (repeated or sorted stamps) prints one warning line on stderr and is counted in ``--json``.
    """
    from posekit.io import detect_format, parse_trajectory, read_trajectory
    from posekit.sync import DuplicateTimestampsWarning

    meta = _meta()
    options: dict[str, Any] = {"duplicates": meta.get("duplicates", "first"), "sort": bool(meta.get("sort", False))}
    topic = meta.get(f"{role}_topic") if role else None
    topic = topic or meta.get("topic")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", DuplicateTimestampsWarning)
        if str(path) == "-":
            if topic is not None:
                raise PosekitError("<stdin>: --topic applies to bags, which cannot be read from stdin")
            traj = parse_trajectory(sys.stdin.read(), fmt or "tum", path="<stdin>", **options)
        else:
            f = get_format(detect_format(path, fmt))
            if topic is not None and "topic" in f.read_options:
                options["topic"] = topic
            elif topic is not None and not meta.get("output_is_bag"):  # else --topic names the output's topic
                raise PosekitError(f"{path}: --topic applies to bags; this is a {f.name} file")
            if meta.get("kitti_times") is not None and "times" in f.read_options:
                options["times"] = meta["kitti_times"]
            traj = read_trajectory(path, format=f.name, **options)
    for w in caught:
        if isinstance(w.message, DuplicateTimestampsWarning):
            click.echo(f"posekit: warning: {w.message}", err=True)
            meta.setdefault("reports", []).append(w.message.report)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return traj


def note_output(path: str | os.PathLike[str], fmt: str | None = None) -> None:
    """Tell :func:`read_input` where the command writes: when that is a bag, ``--topic`` may name the output's
    topic rather than an input's (``posekit convert traj.tum out.mcap --topic /camera/pose``)."""
    from posekit.io import detect_format

    if str(path) != "-" and "topic" in get_format(detect_format(path, fmt, for_writing=True)).write_options:
        _meta()["output_is_bag"] = True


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
    topic: str | None = None,
) -> None:
    """Write ``trajectory`` atomically to ``path`` (``'-'``: stdout, TUM unless ``fmt``).

    ``topic`` names the topic when the output is a bag (default: the command's ``--topic``, else the format's
    default). An output equal to (the same file as) any of ``inputs`` is refused with a PosekitError naming it.
    """
    from posekit.io import detect_format, format_trajectory, write_trajectory

    if str(path) == "-":
        sys.stdout.write(format_trajectory(trajectory, fmt or "tum"))
        sys.stdout.flush()
        return
    check_not_input(path, inputs)
    f = get_format(detect_format(path, fmt, for_writing=True))
    options: dict[str, Any] = {}
    topic = topic or _meta().get("out_topic") or _meta().get("topic")
    if topic is not None and "topic" in f.write_options:
        options["topic"] = topic
    write_trajectory(path, trajectory, format=f.name, **options)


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
    """Print ``obj`` as one JSON object on one line of stdout (numpy values converted; NaN and ±inf as null).

    When an input's stamps were repaired (:func:`read_input`), the object gets ``"duplicates_dropped"`` (lines
    dropped over all inputs) and ``"stamp_repairs"`` (one ``{"source", "policy", "dropped", "first_repeat",
    "sorted"}`` per repaired input).
    """
    reports = _meta().get("reports")
    if reports and isinstance(obj, dict):
        obj = dict(obj)
        obj["duplicates_dropped"] = sum(r.dropped for r in reports)
        obj["stamp_repairs"] = [dict(source=r.source, **r.to_dict()) for r in reports]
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

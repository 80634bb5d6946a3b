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
import re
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
    "camera_option",
    "read_camera",
    "cli_message",
    "times_hint",
    "no_times_error",
    "bag_write_options",
    "check_bag_output",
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


def _store_rate(ctx: click.Context, param: click.Parameter, value: Any) -> Any:
    if value is not None and not (math.isfinite(value) and value > 0):
        raise PosekitError(f"--fps-in: expected a positive frame rate (frames per second), got {value}")
    return _store(ctx, param, value)


def read_options(
    *, times_flag: str = "--times", roles: tuple[str, ...] = ()
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """The reading options of a command: ``--duplicates``, ``--sort``, ``--topic`` (``--<role>-topic`` per role,
    e.g. ``est``/``ref`` for ``eval``), a KITTI times file (``times_flag``) and ``--fps-in`` (the times of a KITTI
    file without them). They do not reach the command's function: :func:`read_input` takes them from the click
    context."""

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
                         metavar="FILE",
                         help="Times file for KITTI input (one time in seconds per line, as KITTI's times.txt)."),
            click.option("--fps-in", "fps_in", type=float, default=None, expose_value=False, callback=_store_rate,
                         metavar="RATE",
                         help=f"Times for KITTI input without a times file: frame i at i / RATE seconds (instead "
                              f"of {times_flag} FILE). A KITTI file without either has no times, and commands "
                              "that work on times refuse it."),
        ]
        for role in roles:
            opts.append(click.option(f"--{role}-topic", f"{role}_topic", type=str, default=None, expose_value=False,
                                     callback=_store, help=f"Bag topic of {role.upper()}."))
        for opt in reversed(opts):
            f = opt(f)
        return f

    return deco


def _times_flag() -> str:
    """The current command's option for a KITTI times file (``--times``, or ``--kitti-times`` where ``--times``
    means something else)."""
    ctx = click.get_current_context(silent=True)
    for p in ctx.command.params if ctx is not None else ():
        if p.name == "kitti_times" and isinstance(p, click.Option):
            return max(p.opts, key=len)
    return "--times"


def times_hint() -> str:
    """The two ways to give a KITTI file its times, in the current command's option names."""
    return (f"give {_times_flag()} FILE (KITTI's times.txt: one time in seconds a line) or --fps-in RATE "
            "(frame i at i / RATE seconds)")


def check_times_options(meta: dict[str, Any]) -> None:
    """Refuse a KITTI times file and ``--fps-in`` together."""
    if meta.get("kitti_times") is not None and meta.get("fps_in") is not None:
        raise PosekitError(f"{_times_flag()} and --fps-in: give the times of KITTI input one way, not both")


def no_times_error(path: str | os.PathLike[str], why: str | None = None) -> PosekitError:
    """The error for a KITTI input without times where the command needs them (``why``: what needs them)."""
    ctx = click.get_current_context(silent=True)
    name = ctx.info_name if ctx is not None else None
    why = why or (f"posekit {name} works on times" if name else "this works on times")
    return PosekitError(f"{path}: KITTI poses without times (their frame numbers are not seconds); {why}: "
                        f"{times_hint()}")


def read_input(
    path: str | os.PathLike[str], fmt: str | None = None, role: str | None = None, needs_times: bool | str = True,
) -> Trajectory:
    """Read a trajectory from ``path`` (``'-'``: stdin, TUM unless ``fmt``) in ``fmt`` or the detected format,
    with the command's reading options (:func:`read_options`; ``role`` picks ``--<role>-topic``).

    A repaired file (repeated or sorted stamps) prints one warning line on stderr and is counted in ``--json``.
    A KITTI file without times (no times file, no ``--fps-in``) is refused unless ``needs_times`` is False (a
    string: what needs the times, for the message); the caller then checks ``Trajectory.has_times``.
    """
    import numpy as np

    from posekit.io import detect_format, parse_trajectory, read_trajectory
    from posekit.sync import DuplicateTimestampsWarning

    meta = _meta()
    check_times_options(meta)
    options: dict[str, Any] = {"duplicates": meta.get("duplicates", "first"), "sort": bool(meta.get("sort", False))}
    topic = meta.get(f"{role}_topic") if role else None
    topic = topic or meta.get("topic")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", DuplicateTimestampsWarning)
        if str(path) == "-":
            if topic is not None:
                raise PosekitError("<stdin>: --topic applies to bags, which cannot be read from stdin")
            traj = parse_trajectory(sys.stdin.read(), fmt or "tum", path="<stdin>", **options)
            if not traj.has_times and meta.get("fps_in") is not None:
                traj = traj.replace(timestamps=np.arange(len(traj), dtype=np.float64) / meta["fps_in"],
                                    has_times=True)
        else:
            f = get_format(detect_format(path, fmt))
            if topic is not None and "topic" in f.read_options:
                options["topic"] = topic
            elif topic is not None and not meta.get("output_is_bag"):  # else --topic names the output's topic
                raise PosekitError(f"{path}: --topic applies to bags; this is a {f.name} file")
            if meta.get("kitti_times") is not None and "times" in f.read_options:
                options["times"] = meta["kitti_times"]
            if meta.get("fps_in") is not None and "fps" in f.read_options:
                options["fps"] = meta["fps_in"]
            traj = read_trajectory(path, format=f.name, **options)
    for w in caught:
        if isinstance(w.message, DuplicateTimestampsWarning):
            click.echo(f"posekit: warning: {w.message}", err=True)
            meta.setdefault("reports", []).append(w.message.report)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if not traj.has_times and needs_times:
        raise no_times_error("<stdin>" if str(path) == "-" else path,
                             needs_times if isinstance(needs_times, str) else None)
    if "ros_msgtype" in traj.extras or "ros_frame_id" in traj.extras:  # read from a bag: where it came from
        from posekit.io.ros import bag_source

        meta.setdefault("bag_sources", []).append(bag_source(traj))
    return traj


def note_output(path: str | os.PathLike[str], fmt: str | None = None) -> None:
    """Tell :func:`read_input` where the command writes: when that is a bag, ``--topic`` may name the output's
    topic rather than an input's (``posekit convert traj.tum out.mcap --topic /camera/pose``)."""
    from posekit.io import detect_format

    if str(path) != "-" and "topic" in get_format(detect_format(path, fmt, for_writing=True)).write_options:
        _meta()["output_is_bag"] = True
    check_bag_output(path, fmt)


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
    """Refuse an output path that is (the same file as) one of the inputs, naming it; a bag written into with
    ``--bag-mode`` (one topic added or replaced, through a new bag renamed into place) is allowed."""
    for src in inputs:
        if same_file(output, src):
            if _meta().get("bag_mode") is not None and _is_bag(output):
                continue
            hint = "; --bag-mode add or replace-topic writes one topic into it" if _is_bag(output) else ""
            raise PosekitError(f"{output}: output is the same file as the input {src}; refusing to overwrite it"
                               f"{hint}")


def write_output(
    path: str | os.PathLike[str],
    trajectory: Trajectory,
    fmt: str | None = None,
    inputs: Sequence[str | os.PathLike[str]] = (),
    topic: str | None = None,
) -> None:
    """Write ``trajectory`` atomically to ``path`` (``'-'``: stdout, TUM unless ``fmt``).

    ``topic`` names the topic when the output is a bag (default: the command's ``--out-topic`` or ``--topic``,
    else the format's default). An output equal to (the same file as) any of ``inputs`` is refused with a
    PosekitError naming it, unless it is a bag written into with ``--bag-mode``. A bag output follows the
    command's :func:`bag_write_options` (:func:`check_bag_output`: an existing bag is refused without
    ``--bag-mode`` / ``--overwrite``) and keeps the message type and frames of the input's bag topic.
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
    check_bag_output(path, fmt, topic)
    if "bag_mode" in f.write_options:
        options.update(_bag_options(trajectory))
    if "camera" in f.write_options:  # a COLMAP model: the camera of the input or --camera, never made up
        trajectory, options["camera"] = colmap_camera(path, trajectory, inputs)
    write_trajectory(path, trajectory, format=f.name, **options)


_BAG_OPTIONS = ("bag_mode", "frame_id", "child_frame_id")  # flags that apply to bag outputs only


def bag_write_options(*, out_topic: bool = False) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """The options of a command that may write a bag: ``--bag-mode add|replace-topic``, ``--overwrite``,
    ``--frame-id``, ``--child-frame-id`` (and ``--out-topic``). Stored in the click context like the reading
    options; :func:`note_output` and :func:`write_output` take them from there."""

    def deco(f: Callable[..., Any]) -> Callable[..., Any]:
        opts = [
            click.option("--bag-mode", type=click.Choice(("add", "replace-topic")), default=None, expose_value=False,
                         callback=_store,
                         help="Writing into an existing bag OUT (it may be the input bag): add the topic beside the "
                              "bag's others (refused when the bag has it), or replace that one topic. Every other "
                              "topic is copied message for message, into a new bag that replaces the old one only "
                              "when complete. Without --bag-mode (or --overwrite) an existing bag is refused."),
            click.option("--overwrite", is_flag=True, default=False, expose_value=False, callback=_store,
                         help="Replace an existing bag OUT whole (its other topics are lost)."),
            click.option("--frame-id", "frame_id", type=str, default=None, expose_value=False, callback=_store,
                         help="header.frame_id of the bag messages written (default: the input topic's, else "
                              "world)."),
            click.option("--child-frame-id", "child_frame_id", type=str, default=None, expose_value=False,
                         callback=_store,
                         help="child_frame_id of the Odometry, TransformStamped or TF messages written (default: "
                              "the input topic's)."),
        ]
        if out_topic:
            opts.insert(0, click.option("--out-topic", type=str, default=None, expose_value=False, callback=_store,
                                        help="Topic of a bag OUT (default: --topic, else /posekit/pose). A bag "
                                             "written back keeps the input topic's message type and frames."))
        for opt in reversed(opts):
            f = opt(f)
        return f

    return deco


def _is_bag(path: str | os.PathLike[str]) -> bool:
    from posekit.io.ros import is_bag

    return str(path) != "-" and is_bag(path)


def check_bag_output(path: str | os.PathLike[str], fmt: str | None = None, topic: str | None = None) -> None:
    """Refuse what would destroy a bag or does not apply: an existing bag OUT without ``--bag-mode`` or
    ``--overwrite`` (or with both), ``--bag-mode add`` of a topic the bag has, the bag options on an output that
    is not a bag. Called before the work (:func:`note_output`) and again before writing."""
    from posekit.io import detect_format
    from posekit.io.ros import bag_topics

    meta = _meta()
    mode, overwrite = meta.get("bag_mode"), bool(meta.get("overwrite"))
    is_bag_out = str(path) != "-" and "bag_mode" in get_format(detect_format(path, fmt, for_writing=True)).write_options
    if not is_bag_out:
        given = [f"--{k.replace('_', '-')}" for k in _BAG_OPTIONS if meta.get(k) is not None]
        if given:
            raise PosekitError(f"{given[0]}: applies to a bag output (.bag, .mcap, a ROS 2 bag folder); {path} is not "
                               "one")
        return
    if mode is not None and overwrite:
        raise PosekitError("--bag-mode and --overwrite: give one (--bag-mode writes one topic into the bag and keeps "
                           "its others; --overwrite replaces the whole bag)")
    p = Path(path)
    if not (p.exists() and not (p.is_dir() and not any(p.iterdir()))):
        return
    if mode is None and not overwrite:
        raise PosekitError(f"{path}: exists; give --bag-mode add to write the topic beside the bag's others, "
                           "--bag-mode replace-topic to replace that topic and keep the others, or --overwrite to "
                           "replace the whole bag")
    if mode is None:
        return
    if not _is_bag(p):
        raise PosekitError(f"{path}: exists and is not a ROS bag; --bag-mode writes a topic into a bag")
    name = "/" + (topic or meta.get("out_topic") or meta.get("topic") or "/posekit/pose").lstrip("/")
    have = next(((t, v) for t, v in bag_topics(p).items() if t.lstrip("/") == name.lstrip("/")), None)
    if mode == "add" and have is not None:
        t, (typ, count) = have
        raise PosekitError(f"{path}: already has the topic {t} ({typ}, {count} msgs); give --bag-mode replace-topic "
                           "to replace it, or another --out-topic")


def _bag_options(trajectory: Trajectory) -> dict[str, Any]:
    """``bag_mode``, ``msgtype``, ``frame_id`` and ``child_frame_id`` for writing ``trajectory`` to a bag: the
    command's options, else what the topic of the first input read from a bag was (its type and frames)."""
    from posekit.io.ros import CHILD_MSGTYPES, output_msgtype

    meta = _meta()
    mode = meta.get("bag_mode") or ("overwrite" if meta.get("overwrite") else "new")
    src = next((s for s in meta.get("bag_sources", []) if s is not None), None)
    msgtype = output_msgtype(trajectory, source=src)
    out: dict[str, Any] = {"bag_mode": mode, "msgtype": msgtype}
    frame = meta.get("frame_id") or (src.frame_id if src is not None else None)
    if frame is not None:
        out["frame_id"] = frame
    child = meta.get("child_frame_id")
    if child is not None and msgtype not in CHILD_MSGTYPES:
        raise PosekitError(f"--child-frame-id: the messages written are {msgtype}, which have no child frame "
                           "(Odometry, TransformStamped and TF messages have one)")
    child = child or (src.child_frame_id if src is not None else None)
    if child is not None and msgtype in CHILD_MSGTYPES:
        out["child_frame_id"] = child
    return out


def read_camera(path: str | os.PathLike[str], option: str = "--camera") -> Any:
    """A :class:`posekit.io.colmap.ColmapCamera` from a camera file: an OpenCV FileStorage file (``camera_matrix``,
    ``distortion_coefficients``, ``image_width``, ``image_height``: :func:`posekit.synth.scene.read_camera_file`,
    as ``posekit scene --camera`` reads it), a scene folder or its ``scene.json``, or a COLMAP model with one
    camera."""
    from posekit.io import detect_format
    from posekit.io.colmap import ColmapCamera, read_cameras
    from posekit.synth.scene import read_camera_file, read_scene

    p = Path(path)
    if p.is_dir() and (p / "scene.json").is_file() or p.name == "scene.json":
        cam = read_scene(p if p.is_dir() else p.parent).camera
        return ColmapCamera.from_opencv(cam.K, cam.dist, cam.width, cam.height)
    if p.is_dir() and detect_format(p) == "colmap":
        cams, _ = read_cameras(p)
        if len(cams) != 1:
            raise PosekitError(f"{option}: {p} holds {len(cams)} cameras; name a file with one")
        return next(iter(cams.values()))
    K, dist, width, height = read_camera_file(p)
    if width is None or height is None:
        raise PosekitError(f"{option}: {p}: no image_width / image_height; a COLMAP camera needs the image size")
    return ColmapCamera.from_opencv(K, dist, width, height)


def camera_sources(inputs: Iterable[str | os.PathLike[str]]) -> list[Any]:
    """The cameras the inputs hold, for a COLMAP output: a scene folder's (its scene.json camera), a COLMAP
    model's path (its cameras, matched by image name)."""
    from posekit.io import detect_format

    out: list[Any] = []
    for src in inputs:
        p = Path(src)
        if str(src) == "-" or not p.exists():
            continue
        if p.is_dir() and (p / "scene.json").is_file():
            out.append(read_camera(p))
        else:
            try:
                is_model = detect_format(p) == "colmap"
            except PosekitError:
                is_model = False
            if is_model:
                out.append(p)
    return out


def colmap_camera(path: str | os.PathLike[str], trajectory: Trajectory,
                  inputs: Sequence[str | os.PathLike[str]] = ()) -> tuple[Trajectory, Any]:
    """The trajectory (with image names) and ``camera=`` for a COLMAP output at ``path``: ``--camera FILE``, else
    the inputs' (:func:`camera_sources`), else a PosekitError naming ``--camera``
    (:func:`posekit.io.colmap.output_camera`)."""
    from posekit.io.colmap import output_camera

    given = _meta().get("camera_file")
    camera = read_camera(given) if given is not None else None
    return output_camera(trajectory, camera, [] if camera is not None else camera_sources(inputs), where=path)


def camera_option(f: Callable[..., Any]) -> Callable[..., Any]:
    """``--camera FILE``: the camera of a COLMAP output (read by :func:`write_output`)."""
    return click.option(
        "--camera", "camera_file", type=str, default=None, expose_value=False, callback=_store, metavar="FILE",
        help="Camera of a COLMAP output (-o folder/ or --to colmap): an OpenCV FileStorage file (camera_matrix, "
             "distortion_coefficients, image_width, image_height, as `posekit scene --camera` reads), a scene "
             "folder or scene.json, or a COLMAP model with one camera. Default: the input's (a COLMAP model's, a "
             "scene's); a COLMAP output without a camera is refused. With --camera, poses without image names "
             "are written as frame_000000.png, ... .")(f)


_PY_AND_CLI = re.compile(r"\b[a-z][a-z0-9_]*= \((--[a-z0-9][a-z0-9-]*)[^)]*\)")  # "topic= (--topic)"
_PY_BOOL = re.compile(r"(?<![\w-])([a-z][a-z0-9_]*)=True\b")  # "pass extrapolate=True"
_PY_SPACED = re.compile(r"(?<![\w-])([a-z][a-z0-9_]*_[a-z0-9_]+) = ")  # "max_dt = 0.01 s"
_PY_BARE = re.compile(r"(?<![\w-])([a-z][a-z0-9_]*)=(?=[\s,;:)]|$)")  # "covariance="
_PY_LEAD = re.compile(r"^([a-z][a-z0-9_]*): ")  # "max_dt: expected ..."


def _flags(command: click.Command | None) -> dict[str, str]:
    """Python argument name -> the command's option (``max_dt`` -> ``--max-dt``), for :func:`cli_message`."""
    out: dict[str, str] = {}
    for p in command.params if command is not None else ():
        if isinstance(p, click.Option) and p.name:
            flag = max(p.opts, key=len)
            out[p.name] = flag
            out.setdefault(flag.lstrip("-").replace("-", "_"), flag)
    for api, param in (("fps", "fps_in"), ("times", "kitti_times"), ("query_times", "times_file")):
        # the KITTI reader's fps= / times= are --fps-in / --times; Trajectory.interpolate's query_times is --times
        if param in out:
            out.setdefault(api, out[param])
    return out


def cli_message(text: str, command: click.Command | None = None) -> str:
    """An API message in the command line's words: the Python arguments it names (``topic=``, ``pass
    extrapolate=True``, ``max_dt = 0.01``, a leading ``strength:``) become the options of ``command`` (default:
    the current one) that set them (``--topic``, ``pass --extrapolate``, ``--max-dt 0.01``, ``--strength:``);
    names the command has no option for stay as they are."""
    if command is None:
        ctx = click.get_current_context(silent=True)
        command = ctx.command if ctx is not None else None
    flags = _flags(command)
    text = _PY_AND_CLI.sub(lambda m: m.group(0).split("(", 1)[1][:-1], text)

    def sub(m: re.Match[str], tail: str = "") -> str:
        flag = flags.get(m.group(1))
        return m.group(0) if flag is None else flag + tail

    text = _PY_BOOL.sub(sub, text)
    text = _PY_SPACED.sub(lambda m: sub(m, " "), text)
    text = _PY_BARE.sub(sub, text)
    return _PY_LEAD.sub(lambda m: sub(m, ": "), text)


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

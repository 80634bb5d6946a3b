"""The format registry: one :class:`Format` record per trajectory file format, and the generic entry points.

A record names the format, the suffixes that mean it, how to recognise its content, its reader and writer
(and, for text formats, the parser and formatter that work on strings), the keyword options each takes, and
what the format keeps (times, covariance). :func:`read_trajectory`, :func:`write_trajectory`,
:func:`detect_format`, the CLI's ``--from`` / ``--to`` choices and its ``--help`` text all come from here.
This module imports nothing heavy: readers and writers are given as ``"module:function"`` strings (or
callables) and imported when first used, so ``posekit <cmd> --help`` stays fast.

Adding a format (checklist):

1. Write one module with ``read_x(path, *, duplicates="first", sort=False, **options) -> Trajectory`` and
   ``write_x(path, trajectory, **options)`` (atomic: :func:`posekit.io._common.atomic_write_text`); build the
   trajectory through :func:`posekit.sync.apply_stamp_policy` so the duplicate policy applies; raise
   :class:`~posekit.errors.PosekitError` naming the file and line. Text formats also give ``parse_x(text, path)``
   and ``format_x(trajectory)`` (stdin / stdout).
2. Register it once: ``register_format(Format(name="x", suffixes=(".x",), reader="pkg.mod:read_x",
   writer="pkg.mod:write_x", read_options=(...), write_options=(...), sniff=..., ...))``. Built-in formats are
   registered at the end of this module; a plug-in registers when it is imported.
3. That is all: the API, detection by suffix and content, ``posekit convert`` and every command's
   ``--from`` / ``--to`` now know it.

Detection (``format=None``), in this order: a path a format *claims* (COLMAP's ``cameras.txt`` ...,
a ROS 2 bag folder); a registered suffix; an existing folder (a folder format's ``sniff``, else COLMAP);
for writing, a path without suffix is a COLMAP model folder and ``.txt`` is TUM; otherwise the content of the
file's first data line, asked of each text format's ``sniff`` in registration order.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import PosekitError

if TYPE_CHECKING:
    from ..trajectory import Trajectory

__all__ = [
    "Format",
    "FORMATS",
    "register_format",
    "get_format",
    "format_names",
    "detect_format",
    "check_format",
    "read_trajectory",
    "write_trajectory",
    "parse_trajectory",
    "format_trajectory",
    "sniff_text",
    "COMMON_READ_OPTIONS",
]

# every reader takes these (the duplicate policy, posekit.sync.apply_stamp_policy)
COMMON_READ_OPTIONS = ("duplicates", "sort")


def _resolve(fn: Callable[..., Any] | str | None) -> Callable[..., Any] | None:
    if fn is None or callable(fn):
        return fn
    module, _, attr = fn.partition(":")
    return getattr(importlib.import_module(module), attr)  # type: ignore[no-any-return]


@dataclass(frozen=True)
class Format:
    """One trajectory file format.

    Attributes:
        name: the format's name (``--from`` / ``--to``, ``format=``), lowercase.
        description: one line for ``--help`` and docs (what a line or file holds, and its direction).
        suffixes: lowercase suffixes that mean this format (``".tum"``); none for formats told by content.
        reader: ``read(path, **options) -> Trajectory`` (or ``"module:function"``).
        writer: ``write(path, trajectory, **options)`` (or ``"module:function"``); None: read-only.
        parser: ``parse(text, path, **options) -> Trajectory`` for text formats read from a stream, else None.
        formatter: ``format(trajectory) -> str`` for text formats written to a stream, else None.
        read_options: keyword options the reader takes besides :data:`COMMON_READ_OPTIONS`.
        write_options: keyword options the writer takes.
        sniff: ``sniff(first_data_line: str, head: str) -> bool`` for text formats; for folder formats
            ``sniff(path: Path) -> bool``. None: never chosen by content.
        claims: ``claims(path: Path, for_writing: bool) -> bool``: paths this format owns whatever their suffix
            (checked before suffixes).
        folder: True when the format is a folder (COLMAP model, ROS 2 bag).
        has_times: whether the format stores timestamps.
        has_covariance: whether it stores per-frame covariance.
        camera_frame: the camera frame the file stores (``"opencv"``: x right, y down, z forward, posekit's own;
            ``"opengl"``: x right, y up, z back, renderers'); its reader and writer convert (posekit.io._render).
    """

    name: str
    description: str
    reader: Callable[..., Any] | str
    writer: Callable[..., Any] | str | None = None
    suffixes: tuple[str, ...] = ()
    parser: Callable[..., Any] | str | None = None
    formatter: Callable[..., Any] | str | None = None
    read_options: tuple[str, ...] = ()
    write_options: tuple[str, ...] = ()
    sniff: Callable[..., bool] | None = None
    claims: Callable[[Path, bool], bool] | None = None
    folder: bool = False
    has_times: bool = True
    has_covariance: bool = False
    camera_frame: str = "opencv"
    _cache: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)

    def _fn(self, key: str) -> Callable[..., Any] | None:
        if key not in self._cache:
            self._cache[key] = _resolve(getattr(self, key))
        return self._cache[key]  # type: ignore[no-any-return]

    def read(self, path: str | os.PathLike[str], **options: Any) -> Trajectory:
        """Read ``path`` with this format's reader (options checked against :attr:`read_options`)."""
        self._check_options(options, COMMON_READ_OPTIONS + self.read_options, "reading")
        reader = self._fn("reader")
        assert reader is not None
        return reader(path, **options)  # type: ignore[no-any-return]

    def write(self, path: str | os.PathLike[str], trajectory: Trajectory, **options: Any) -> None:
        """Write ``trajectory`` to ``path`` with this format's writer (options checked)."""
        writer = self._fn("writer")
        if writer is None:
            raise PosekitError(f"{path}: format {self.name!r} cannot be written (read-only)")
        self._check_options(options, self.write_options, "writing")
        writer(path, trajectory, **options)

    def parse(self, text: str, path: object = "<stdin>", **options: Any) -> Trajectory:
        """Parse ``text`` (a text format only)."""
        parser = self._fn("parser")
        if parser is None:
            raise PosekitError(f"{path}: format {self.name!r} is not a text format and cannot be read from a stream")
        self._check_options(options, COMMON_READ_OPTIONS, "reading from a stream")
        return parser(text, path, **options)  # type: ignore[no-any-return]

    def format(self, trajectory: Trajectory) -> str:
        """``trajectory`` as text (a text format only)."""
        formatter = self._fn("formatter")
        if formatter is None:
            raise PosekitError(f"format {self.name!r} is not a text format and cannot be written to a stream")
        return formatter(trajectory)  # type: ignore[no-any-return]

    def _check_options(self, options: dict[str, Any], allowed: tuple[str, ...], what: str) -> None:
        unknown = sorted(set(options) - set(allowed))
        if unknown:
            takes = ", ".join(allowed) if allowed else "none"
            raise PosekitError(
                f"format {self.name!r} takes no option {', '.join(repr(u) for u in unknown)} when {what} "
                f"(options: {takes})"
            )


FORMATS: dict[str, Format] = {}


def register_format(fmt: Format, *, replace: bool = False) -> Format:
    """Add ``fmt`` to the registry (``replace=True`` to redefine a name). Returns it."""
    if not isinstance(fmt, Format):
        raise PosekitError(f"register_format: expected a posekit.io.Format, got {type(fmt).__name__}")
    name = fmt.name.lower()
    if name != fmt.name or not name[:1].isalpha() or not name.replace("-", "_").isidentifier():
        raise PosekitError(
            f"register_format: a format name is a lowercase identifier (hyphens allowed), got {fmt.name!r}"
        )
    if name in FORMATS and not replace:
        raise PosekitError(f"register_format: format {name!r} is already registered (pass replace=True)")
    for s in fmt.suffixes:
        if not s.startswith(".") or s != s.lower():
            raise PosekitError(f"register_format: suffix {s!r} of {name!r} must be lowercase and start with '.'")
        owner = next((f.name for f in FORMATS.values() if s in f.suffixes and f.name != name), None)
        if owner is not None:
            raise PosekitError(f"register_format: suffix {s!r} already means format {owner!r}")
    FORMATS[name] = fmt
    return fmt


def format_names() -> tuple[str, ...]:
    """The registered format names, in registration order."""
    return tuple(FORMATS)


def check_format(fmt: Any) -> str:
    """Validate a format name (case-insensitive); returns it lowercased."""
    f = str(fmt).lower()
    if f not in FORMATS:
        raise PosekitError(f"format: unknown format {fmt!r}; known: {', '.join(FORMATS)}")
    return f


def get_format(fmt: Any) -> Format:
    """The :class:`Format` record of a name."""
    return FORMATS[check_format(fmt)]


# ---------------------------------------------------------------------------------------------- detection
def _data_lines(text: str, comment: str = "#") -> list[tuple[int, str]]:
    return [(i, ln) for i, ln in enumerate(text.splitlines(), 1) if ln.strip() and not ln.lstrip().startswith(comment)]


def _head(path: Path, size: int = 65536) -> str:
    try:
        with open(path, "rb") as fh:
            return fh.read(size).decode("utf-8", errors="replace")
    except FileNotFoundError:
        raise PosekitError(f"{path}: no such file") from None
    except OSError as exc:
        raise PosekitError(f"{path}: cannot be read ({exc})") from None


def _text_formats() -> list[Format]:
    return [f for f in FORMATS.values() if f.sniff is not None and not f.folder]


def sniff_text(text: str, path: object = "<string>") -> str:
    """The text format of ``text`` from its first data line (each text format's ``sniff``, in order)."""
    stripped = text.lstrip()
    lines = _data_lines(text)
    first = lines[0][1] if lines else ""
    for f in _text_formats():
        if f.sniff is not None and f.sniff(first, stripped):
            return f.name
    if not lines:
        raise PosekitError(f"{path}: no data lines; cannot tell the format (pass a format: {', '.join(FORMATS)})")
    n = len(first.split())
    raise PosekitError(
        f"{path}:{lines[0][0]}: cannot tell the format: {n} values on the first data line "
        f"(8 = tum, 12 = kitti); pass a format: {', '.join(FORMATS)}"
    )


def detect_format(path: str | os.PathLike[str], format: str | None = None, for_writing: bool = False) -> str:  # noqa: A002
    """The format of ``path`` by the rules of the module docstring (``format=`` wins)."""
    if format is not None:
        return check_format(format)
    p = Path(path)
    for f in FORMATS.values():
        if f.claims is not None and f.claims(p, for_writing):
            return f.name
    ext = p.suffix.lower()
    for f in FORMATS.values():
        if ext and ext in f.suffixes:
            return f.name
    if p.is_dir():
        for f in FORMATS.values():
            if f.folder and f.sniff is not None and f.sniff(p):
                return f.name
        return "colmap"  # a model folder
    if for_writing:
        if ext == "":
            return "colmap"
        if ext == ".txt":
            return "tum"
        raise PosekitError(f"{p}: cannot tell the format from the extension {ext!r}; pass one of {', '.join(FORMATS)}")
    if ext == ".txt":  # a plain .txt: told apart by content, TUM when the content does not say
        if not p.exists():
            return "tum"
        try:
            return sniff_text(_head(p), p)
        except PosekitError:
            return "tum"
    if not p.exists():
        raise PosekitError(f"{p}: no such file")
    return sniff_text(_head(p), p)


# ---------------------------------------------------------------------------------------------- entry points
def read_trajectory(path: str | os.PathLike[str], format: str | None = None, **options: Any) -> Trajectory:  # noqa: A002
    """Read a trajectory file of any registered format; the result holds ``world_from_cam`` poses.

    Args:
        path: a file, or a folder (COLMAP model, ROS 2 bag).
        format: a registered name (:data:`FORMATS`); default: detected (module docstring).
        options: the format's reader options: every format takes ``duplicates="first" | "last" | "mean" |
            "error"`` and ``sort=False`` (:func:`posekit.sync.apply_stamp_policy`); KITTI takes ``times=``,
            bags ``topic=``. An option the format does not take is an error naming it.
    """
    return get_format(detect_format(path, format)).read(path, **options)


def write_trajectory(
    path: str | os.PathLike[str], trajectory: Any, format: str | None = None, **options: Any  # noqa: A002
) -> None:
    """Write ``trajectory`` atomically in ``format`` (default: from the path, module docstring).

    A ``.txt`` path without ``format=`` is written as TUM. A KITTI file gets a ``<stem>.times.txt`` sidecar
    when its timestamps are not the frame index (:mod:`posekit.io.kitti`); a COLMAP path is a model folder
    (text; binary when the path names a ``.bin`` model file). ``options`` are the writer's (``binary=`` for
    COLMAP, ``times=`` for KITTI, ``topic=`` for bags).
    """
    from ..trajectory import as_trajectory

    trajectory = as_trajectory(trajectory)
    get_format(detect_format(path, format, for_writing=True)).write(path, trajectory, **options)


def parse_trajectory(text: str, format: str | None = None, path: object = "<stdin>", **options: Any) -> Trajectory:  # noqa: A002
    """Parse trajectory text (stdin, say) in ``format`` (default: sniffed); folder formats cannot be text."""
    fmt = check_format(format) if format is not None else sniff_text(text, path)
    f = FORMATS[fmt]
    if f.parser is None:
        raise PosekitError(f"{path}: format {fmt!r} is a folder and cannot be read from a stream")
    return f.parse(text, path, **options)


def format_trajectory(trajectory: Any, format: str = "tum") -> str:  # noqa: A002
    """Trajectory as text (for stdout) in a text format (tum, kitti — no timestamps —, euroc, json)."""
    from ..trajectory import as_trajectory

    f = get_format(format)
    if f.formatter is None:
        raise PosekitError(f"format {f.name!r} is a folder and cannot be written to a stream")
    return f.format(as_trajectory(trajectory))


# ---------------------------------------------------------------------------------------------- built-ins
_COLMAP_FILES = ("cameras", "images", "points3D", "rigs", "frames")


def _colmap_claims(p: Path, for_writing: bool) -> bool:
    return p.suffix.lower() in (".txt", ".bin") and p.stem in _COLMAP_FILES


def _n_values(line: str) -> int:
    return len(line.split())


register_format(Format(
    name="tum", description="TUM RGB-D: 'timestamp tx ty tz qx qy qz qw' per line, world_from_cam",
    suffixes=(".tum",), reader="posekit.io.tum:read_tum", writer="posekit.io.tum:write_tum",
    parser="posekit.io.tum:parse_tum", formatter="posekit.io.tum:format_tum",
    sniff=lambda first, head: not head.startswith("{") and "," not in first and _n_values(first) == 8,
))
register_format(Format(
    name="kitti", description="KITTI odometry: row-major 3x4 [R | c] per line (12 numbers), world_from_cam",
    suffixes=(".kitti",), reader="posekit.io.kitti:read_kitti", writer="posekit.io.kitti:write_kitti",
    parser="posekit.io.kitti:parse_kitti", formatter="posekit.io.kitti:format_kitti",
    read_options=("times", "fps"), write_options=("times",), has_times=False,
    sniff=lambda first, head: not head.startswith("{") and "," not in first and _n_values(first) == 12,
))
register_format(Format(
    name="euroc", description="EuRoC / ASL CSV: '#timestamp [ns], p_x, p_y, p_z, q_w, q_x, q_y, q_z', world_from_body",
    suffixes=(".csv",), reader="posekit.io.euroc:read_euroc", writer="posekit.io.euroc:write_euroc",
    parser="posekit.io.euroc:parse_euroc", formatter="posekit.io.euroc:format_euroc",
    sniff=lambda first, head: not head.startswith("{") and (head.lower().startswith("#timestamp") or "," in first),
))
register_format(Format(
    name="colmap", description="COLMAP sparse model folder (text or binary), cam_from_world",
    reader="posekit.io.colmap:read_colmap", writer="posekit.io.colmap:write_colmap",
    write_options=("binary", "camera"), claims=_colmap_claims, folder=True,
))
register_format(Format(
    name="json", description="posekit JSON: lossless, with covariance, names and extras, world_from_cam",
    suffixes=(".json",), reader="posekit.io.posekit_json:read_json", writer="posekit.io.posekit_json:write_json",
    parser="posekit.io.posekit_json:parse_json", formatter="posekit.io.posekit_json:format_json",
    sniff=lambda first, head: head.startswith("{"), has_covariance=True,
))



def _ros2_folder(p: Path) -> bool:
    return (p / "metadata.yaml").is_file()


register_format(Format(
    name="rosbag", description="ROS 1 .bag, ROS 2 bag folder or .mcap (posekit.io.ros): pose topics and TF chains",
    suffixes=(".bag", ".mcap"), reader="posekit.io.ros:read_bag", writer="posekit.io.ros:write_bag",
    read_options=("topic",), write_options=("topic", "frame_id", "child_frame_id", "msgtype", "bag_mode"),
    has_covariance=True,
    claims=lambda p, for_writing: p.is_dir() and _ros2_folder(p), folder=True, sniff=_ros2_folder,
))


def _lazy_claims(fn: str, p: Path, for_writing: bool) -> bool:
    """A renderer format's ``claims`` (posekit.io.nerfstudio), imported only for ``.json`` paths."""
    if p.suffix.lower() != ".json":
        return False
    return bool(getattr(importlib.import_module("posekit.io.nerfstudio"), fn)(p, for_writing))


register_format(Format(
    name="nerfstudio", description="nerfstudio / instant-ngp transforms.json: camera to world, OpenGL, intrinsics",
    reader="posekit.io.nerfstudio:read_nerfstudio", writer="posekit.io.nerfstudio:write_nerfstudio",
    read_options=("fps",), write_options=("intrinsics", "applied_transform"),
    claims=lambda p, for_writing: _lazy_claims("looks_like_nerfstudio", p, for_writing), camera_frame="opengl",
))
register_format(Format(
    name="camera-path", description="nerfstudio camera_path.json (ns-render): camera to world, OpenGL, fov, fps",
    reader="posekit.io.nerfstudio:read_camera_path", writer="posekit.io.nerfstudio:write_camera_path",
    read_options=("dataparser_transforms",),
    write_options=("fov", "size", "fps", "dataparser_transforms", "applied_transform"),
    claims=lambda p, for_writing: _lazy_claims("looks_like_camera_path", p, for_writing), camera_frame="opengl",
))
register_format(Format(
    name="gltf", description="glTF 2.0 camera animation (.gltf, .glb) for Blender and three.js, OpenGL camera",
    suffixes=(".gltf", ".glb"), reader="posekit.io.gltf:read_gltf", writer="posekit.io.gltf:write_gltf",
    write_options=("fov", "size"), camera_frame="opengl",
))

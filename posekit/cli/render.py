"""The ``path`` and ``orbit`` commands (camera paths for renderers), and the camera options that ``convert`` and
``smooth`` share (``--intrinsics``, ``--fov``, ``--size``). A thin layer over :mod:`posekit.camera_path` and
:mod:`posekit.path_preview`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import click

from posekit.errors import PosekitError

from ._common import (
    FORMAT_CHOICES,
    check_not_input,
    json_option,
    print_json,
    quiet_option,
    read_input,
    read_options,
)

_FMT = click.Choice(FORMAT_CHOICES, case_sensitive=False)
_SPEEDS = ("keys", "constant")
_EASES = ("none", "in-out")
_ROTATIONS = ("spline", "squad")


# ---------------------------------------------------------------------------------------------- parsing
def parse_numbers(value: str | None, count: int, option: str, what: str) -> tuple[float, ...] | None:
    """``"a,b,c"`` -> ``count`` finite floats, else a PosekitError naming ``option``."""
    if value is None:
        return None
    parts = [p.strip() for p in str(value).split(",")]
    try:
        nums = tuple(float(p) for p in parts)
    except ValueError:
        nums = ()
    if len(nums) != count or not all(math.isfinite(v) for v in nums):
        raise PosekitError(f"{option}: expected {what} ({count} comma-separated numbers), got {value!r}")
    return nums


def parse_size(value: str | None, option: str = "--size") -> tuple[int, int] | None:
    """``"W,H"`` (or ``WxH``) -> two positive whole numbers."""
    if value is None:
        return None
    nums = parse_numbers(str(value).lower().replace("x", ","), 2, option, "W,H in pixels such as 1280,720")
    assert nums is not None
    if not all(v > 0 and v == int(v) for v in nums):
        raise PosekitError(f"{option}: expected W,H, two positive whole numbers of pixels, got {value!r}")
    return int(nums[0]), int(nums[1])


def parse_intrinsics(value: str | None) -> tuple[float, ...] | None:
    """``--intrinsics FX,FY,CX,CY,W,H``: pixels; focal lengths and size positive."""
    nums = parse_numbers(value, 6, "--intrinsics", "FX,FY,CX,CY,W,H in pixels")
    if nums is not None and not (nums[0] > 0 and nums[1] > 0 and nums[4] > 0 and nums[5] > 0):
        raise PosekitError(f"--intrinsics: focal lengths FX, FY and size W, H must be positive, got {value!r}")
    return nums


def with_camera(traj: Any, intrinsics: tuple[float, ...] | None = None, fov: float | None = None,
                size: tuple[int, int] | None = None, camera_from: Any = None) -> Any:
    """``traj`` with camera extras for the renderer formats: ``--intrinsics`` (``extras["intrinsics"]``),
    ``--fov`` / ``--size`` (``fov_deg`` / ``image_size``), else the first frame's camera of ``camera_from`` (the
    input of a command whose output has other frames) repeated."""
    import numpy as np

    from posekit.io._render import DISTORTION, FOV, INTRINSICS, SIZE, check_fov

    n = len(traj)
    extras = dict(traj.extras)
    if camera_from is not None:
        for key in (INTRINSICS, DISTORTION, FOV, SIZE, "applied_transform"):
            if key in camera_from.extras and key not in extras:
                v = np.asarray(camera_from.extras[key])
                extras[key] = np.repeat(v[:1], n, axis=0)
    if intrinsics is not None:
        extras[INTRINSICS] = np.tile(np.array(intrinsics, dtype=np.float64), (n, 1))
    if fov is not None:
        extras[FOV] = np.full(n, check_fov(fov, "--fov"))
    if size is not None:
        extras[SIZE] = np.tile(np.array(size, dtype=np.int64), (n, 1))
    return traj.replace(extras=extras)


def output_format(out: str, to_fmt: str | None, json_default: str = "camera-path") -> str:
    """The format of ``out``: ``--to``, else the registry's detection, with a plain ``.json`` (a posekit JSON by
    the registry) meaning ``json_default`` (a render path)."""
    from posekit.io import check_format, detect_format

    if to_fmt is not None:
        return check_format(to_fmt)
    fmt = detect_format(out, None, for_writing=True)
    return json_default if fmt == "json" else fmt


def _write(out: str, result: Any, fmt: str, inputs: list[str], dataparser: str | None, applied: Any) -> None:
    from posekit.io import write_trajectory

    options: dict[str, Any] = {"fps": result.fps} if fmt == "camera-path" else {}
    if dataparser is not None:
        options["dataparser_transforms"] = dataparser
        if applied is not None:
            options["applied_transform"] = applied
    write_trajectory(out, result.trajectory, format=fmt, **options)


def _check_outputs(out: str, plot_path: str | None, html_path: str | None, inputs: list[str]) -> None:
    """Refuse bad output paths before anything is computed or written."""
    from posekit.path_preview import PLOT_SUFFIXES

    if out == "-":
        raise PosekitError("-o: a camera path is written to a file (- is not taken)")
    check_not_input(out, inputs)
    for p in (plot_path, html_path):
        if p is not None:
            check_not_input(p, inputs)
            if Path(p).resolve() == Path(out).resolve():
                raise PosekitError(f"{p}: the preview is the same file as the output")
    if plot_path is not None and Path(plot_path).suffix.lower() not in PLOT_SUFFIXES:
        raise PosekitError(f"--plot: expected a {', '.join(PLOT_SUFFIXES)} file, got {plot_path!r}")
    if html_path is not None and plot_path is not None and Path(html_path).resolve() == Path(plot_path).resolve():
        raise PosekitError(f"--html: {html_path} is the same file as --plot")


def _check_dataparser(dataparser: str | None, fmt: str) -> None:
    if dataparser is not None and fmt != "camera-path":
        raise PosekitError(f"--dataparser-transforms: applies to a camera-path output, not {fmt}")


def _previews(result: Any, plot_path: str | None, html_path: str | None) -> None:
    from posekit.path_preview import html_camera_path, plot_camera_path

    if plot_path is not None:
        plot_camera_path(result, plot_path)
    if html_path is not None:
        html_camera_path(result, html_path)


def _report(result: Any, out: str, fmt: str, as_json: bool, quiet: bool) -> None:
    if as_json:
        d = result.summary()
        d.update(output=out, format=fmt)
        print_json(d)
    elif not quiet:
        s = result.summary()
        click.echo(f"wrote {out} ({fmt}: {s['frames']} frames at {s['fps']:g} fps, {s['duration_s']:.4g} s, "
                   f"length {s['path_length']:.4g}, peak angular speed {s['peak_angular_speed_deg_s']:.3g} deg/s)",
                   err=True)


_PREVIEW_HELP = {
    "plot": "Also draw the path with camera frustums and the keyframes marked (.png, .pdf or .svg by extension).",
    "html": "Also write a self-contained interactive 3D page of the path, frustums and keyframes (plotly, no "
            "network needed).",
}


# ---------------------------------------------------------------------------------------------- path
@click.command("path")
@click.argument("inp", metavar="IN", type=str)
@click.option("-o", "--output", "out", required=True,
              help="Camera path to write: camera_path.json (nerfstudio; a plain .json too), .gltf / .glb, "
                   "transforms.json, or any trajectory format.")
@click.option("--keys", type=str, default=None,
              help="Keyframes: these frames of IN (comma-separated indices from 0, in path order). Default: every "
                   "pose of IN. IN may also be a keyframe JSON {\"keyframes\": [{time, position, quat_wxyz, fov}]}.")
@click.option("--fps", type=float, default=30.0, show_default=True, help="Frames per second.")
@click.option("--duration", type=float, default=None,
              help="Seconds (round(duration * fps) frames). Default: the keyframes' time span.")
@click.option("--frames", type=int, default=None, help="Number of frames (instead of --duration).")
@click.option("--speed", type=click.Choice(_SPEEDS), default="keys", show_default=True,
              help="keys: the keyframes' own times; constant: equal distances between consecutive camera centres "
                   "(equal rotation steps where the centre stands still).")
@click.option("--ease", type=click.Choice(_EASES), default="none", show_default=True,
              help="in-out: start and stop gently (zero speed and acceleration at the ends).")
@click.option("--loop", is_flag=True, help="A closed path, C2 across the seam; frame k at k / fps, the last one step "
                                           "before the start.")
@click.option("--look-at", "look_at", type=str, default=None, metavar="X,Y,Z",
              help="Keep this point at the image centre (no roll); the keyframes' rotations are not used.")
@click.option("--up", type=str, default="0,0,1", show_default=True, metavar="X,Y,Z", help="Up for --look-at.")
@click.option("--fov", type=float, default=None,
              help="Vertical field of view, degrees. Default: the keyframes' (interpolated), else 60.")
@click.option("--size", type=str, default=None, metavar="W,H", help="Image size in pixels (default 1920,1080).")
@click.option("--rotation", type=click.Choice(_ROTATIONS), default="spline", show_default=True,
              help="spline: RotationSpline and natural cubic centres (C2); squad: Squad and Hermite (C1).")
@click.option("--dataparser-transforms", "dataparser", type=str, default=None, metavar="FILE",
              help="A trained nerfstudio model's dataparser_transforms.json: write the camera path in the model's "
                   "frame (its transform and scale) so that ns-render camera-path renders it as designed.")
@click.option("--plot", "plot_path", type=str, default=None, help=_PREVIEW_HELP["plot"])
@click.option("--html", "html_path", type=str, default=None, help=_PREVIEW_HELP["html"])
@click.option("--from", "from_fmt", type=_FMT, default=None, help="Format of IN (default: detect).")
@click.option("--to", "to_fmt", type=_FMT, default=None, help="Output format (default: from OUT; .json: camera-path).")
@read_options()
@json_option
@quiet_option
def path(inp: str, out: str, keys: str | None, fps: float, duration: float | None, frames: int | None, speed: str,
         ease: str, loop: bool, look_at: str | None, up: str, fov: float | None, size: str | None, rotation: str,
         dataparser: str | None, plot_path: str | None, html_path: str | None, from_fmt: str | None,
         to_fmt: str | None, as_json: bool, quiet: bool) -> None:
    """Design a camera path for rendering from keyframes, at a fixed frame rate.

    The path passes through every keyframe pose: centres on a cubic spline, rotations from posekit's
    RotationSpline or SQUAD; frame k sits at k / fps seconds.

    \b
    Example:
      posekit path track.tum --keys 0,150,300,450,600 -o camera_path.json --fps 30 --duration 8 \\
          --speed constant --loop --fov 60 --size 1280,720 --plot path.png --html path.html
      posekit path keys.json -o path.glb --ease in-out --look-at 0,0,0.5

    \b
    --json prints {"frames", "fps", "duration_s", "path_length", "peak_angular_speed_deg_s",
    "peak_angular_acceleration_deg_s2", "step_min", "step_max", "loop", "size", "fov_deg": [min, max],
    "keyframes", "output", "format"}.
    """
    from posekit.camera_path import design_path, read_keyframes, select_keys

    fmt = output_format(out, to_fmt)
    _check_outputs(out, plot_path, html_path, [inp])
    _check_dataparser(dataparser, fmt)
    look = parse_numbers(look_at, 3, "--look-at", "X,Y,Z")
    upv = parse_numbers(up, 3, "--up", "X,Y,Z")
    wh = parse_size(size)
    if _is_keyframe_json(inp) and from_fmt is None:
        if keys is not None:
            raise PosekitError(f"--keys: {inp} is a keyframe JSON; every keyframe in it is used")
        kf = read_keyframes(inp)
        src = kf
    else:
        src = read_input(inp, from_fmt, needs_times=False)
        kf = src
        if keys is not None:
            idx = parse_numbers(keys, len(keys.split(",")), "--keys", "frame indices such as 0,40,80")
            assert idx is not None
            if not all(v == int(v) for v in idx):
                raise PosekitError(f"--keys: expected whole frame indices such as 0,40,80, got {keys!r}")
            kf = select_keys(src, [int(v) for v in idx])
    result = design_path(kf, fps=fps, duration=duration, frames=frames, speed=speed, ease=ease, loop=loop,
                         look_at=look, up=upv, fov=fov, size=wh, rotation=rotation)
    applied = src.extras.get("applied_transform")
    _write(out, result, fmt, [inp], dataparser, None if applied is None else applied[0])
    _previews(result, plot_path, html_path)
    _report(result, out, fmt, as_json, quiet)


def _is_keyframe_json(p: str) -> bool:
    if not p.lower().endswith(".json") or not Path(p).is_file():
        return False
    try:
        with open(p, "rb") as fh:
            head = fh.read(65536).decode("utf-8", errors="replace")
    except OSError:
        return False
    return '"keyframes"' in head and '"camera_path"' not in head and '"posekit-trajectory"' not in head


# ---------------------------------------------------------------------------------------------- orbit
@click.command("orbit")
@click.option("-o", "--output", "out", required=True,
              help="Camera path to write: camera_path.json (a plain .json too), .gltf / .glb, transforms.json, ...")
@click.option("--center", type=str, required=True, metavar="X,Y,Z", help="The point the cameras circle and look at.")
@click.option("--radius", type=float, required=True, help="Radius of the circle (trajectory units).")
@click.option("--height", type=float, default=0.0, show_default=True, help="Height of the circle above the centre "
                                                                           "(along --up).")
@click.option("--frames", type=int, default=120, show_default=True, help="Number of cameras.")
@click.option("--turns", type=float, default=1.0, show_default=True, help="Turns about the centre (negative: "
                                                                          "clockwise).")
@click.option("--fov", type=float, default=60.0, show_default=True, help="Vertical field of view, degrees.")
@click.option("--up", type=str, default="0,0,1", show_default=True, metavar="X,Y,Z", help="The circle's axis.")
@click.option("--fps", type=float, default=30.0, show_default=True, help="Frames per second.")
@click.option("--size", type=str, default=None, metavar="W,H", help="Image size in pixels (default 1920,1080).")
@click.option("--dataparser-transforms", "dataparser", type=str, default=None, metavar="FILE",
              help="A trained nerfstudio model's dataparser_transforms.json (see posekit path --help).")
@click.option("--plot", "plot_path", type=str, default=None, help=_PREVIEW_HELP["plot"])
@click.option("--html", "html_path", type=str, default=None, help=_PREVIEW_HELP["html"])
@click.option("--to", "to_fmt", type=_FMT, default=None, help="Output format (default: from OUT; .json: camera-path).")
@json_option
@quiet_option
def orbit(out: str, center: str, radius: float, height: float, frames: int, turns: float, fov: float, up: str,
          fps: float, size: str | None, dataparser: str | None, plot_path: str | None, html_path: str | None,
          to_fmt: str | None, as_json: bool, quiet: bool) -> None:
    """Cameras on a circle about a point, each looking at it (no roll): a turntable render path.

    \b
    Example:
      posekit orbit -o orbit.json --center 0,0,0.5 --radius 2 --height 0.8 --frames 240 --fov 50
      posekit orbit -o orbit.glb --center 0,0,0 --radius 3 --height 1 --frames 120 --turns 2 --plot orbit.png

    --json prints the figures of posekit path.
    """
    from posekit.camera_path import orbit as orbit_api

    fmt = output_format(out, to_fmt)
    _check_outputs(out, plot_path, html_path, [])
    _check_dataparser(dataparser, fmt)
    ctr = parse_numbers(center, 3, "--center", "X,Y,Z")
    upv = parse_numbers(up, 3, "--up", "X,Y,Z")
    result = orbit_api(ctr, radius, height, frames, turns=turns, fov=fov, up=upv, fps=fps, size=parse_size(size))
    _write(out, result, fmt, [], dataparser, None)
    _previews(result, plot_path, html_path)
    _report(result, out, fmt, as_json, quiet)

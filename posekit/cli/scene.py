"""``posekit scene``: write the scene.json of a folder of a user's own images (a thin layer over
:func:`posekit.synth.scene.scene_from_images`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from posekit.cli._common import json_option, print_json
from posekit.errors import PosekitError


def _dist(value: str | None) -> list[float] | None:
    if value is None:
        return None
    parts = [p for p in value.replace(",", " ").split() if p]
    try:
        numbers = [float(p) for p in parts]
    except ValueError:
        numbers = []
    if len(numbers) not in (4, 5):
        raise click.BadParameter(f"expected 4 or 5 numbers k1,k2,p1,p2[,k3], got {value!r}", param_hint="--dist")
    return numbers + [0.0] * (5 - len(numbers))


@click.command("scene")
@click.argument("images_dir", type=click.Path(path_type=str))
@click.option("-o", "--output", "out_dir", required=True, type=click.Path(path_type=str),
              help="Scene folder to write (scene.json only; the images are referenced, not copied).")
@click.option("--fx", type=float, default=None, help="Focal length x (pixels).")
@click.option("--fy", type=float, default=None, help="Focal length y (pixels).")
@click.option("--cx", type=float, default=None, help="Principal point x (pixels, OpenCV: pixel centres at integers).")
@click.option("--cy", type=float, default=None, help="Principal point y (pixels).")
@click.option("--dist", type=str, default=None, callback=lambda ctx, p, v: _dist(v),
              help="OpenCV distortion k1,k2,p1,p2[,k3] (default none).")
@click.option("--camera", "camera_file", type=click.Path(path_type=str), default=None,
              help="Intrinsics from an OpenCV FileStorage file (camera_matrix, distortion_coefficients), "
                   "instead of --fx/--fy/--cx/--cy/--dist.")
@click.option("--fps", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Timestamps = the number in each file name (a frame number) / FPS; without numbers, the "
                   "position in name order / FPS.")
@click.option("--time-unit", type=click.Choice(["s", "ms", "us", "ns"]), default="s", show_default=True,
              help="Unit of the numbers in the file names (without --fps).")
@json_option
def scene(images_dir: str, out_dir: str, fx: float | None, fy: float | None, cx: float | None, cy: float | None,
          dist: list[float] | None, camera_file: str | None, fps: float | None, time_unit: str,
          as_json: bool) -> None:
    """Write the scene.json of a folder of your own images, for `posekit estimate`.

    \b
    Example:
      posekit scene my_images -o my_scene --fx 700 --fy 700 --cx 399.5 --cy 299.5 --fps 30
      posekit scene my_images -o my_scene --camera calib.yaml --time-unit ns
      posekit estimate my_scene -o est.tum --method features

    The images are not copied: frames[].file are paths relative to the scene folder. Timestamps come from the
    last number in each file name (seconds, or --time-unit), or from --fps. The scene has no target:
    --method features needs none. With --json, prints {"scene": DIR, "frames": N, "width", "height"}.
    """
    import numpy as np

    from posekit.synth.scene import read_camera_file, read_scene, scene_from_images

    given = {k: v for k, v in (("--fx", fx), ("--fy", fy), ("--cx", cx), ("--cy", cy)) if v is not None}
    if camera_file is not None:
        if given or dist is not None:
            names = ", ".join([*given, *(["--dist"] if dist is not None else [])])
            raise PosekitError(f"--camera: give either --camera or {names}, not both")
        K, d, width, height = read_camera_file(camera_file)
    else:
        missing = [k for k in ("--fx", "--fy", "--cx", "--cy") if k not in given]
        if missing:
            raise PosekitError(f"{', '.join(missing)}: missing (give --fx, --fy, --cx, --cy, or --camera FILE)")
        K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        d = np.array(dist if dist is not None else [0.0] * 5)
        width = height = None
    size = (width, height) if width is not None and height is not None else None
    out = scene_from_images(images_dir, out_dir, K, d, fps=fps, time_unit=time_unit, size=size,
                            size_source=f"{camera_file}: image_width x image_height")
    sc = read_scene(out)
    summary: dict[str, Any] = {"scene": str(out), "frames": len(sc.frames), "width": sc.camera.width,
                               "height": sc.camera.height}
    if as_json:
        print_json(summary)
    else:
        click.echo(f"wrote {Path(out) / 'scene.json'}: {len(sc.frames)} frames, {sc.camera.width}x{sc.camera.height}")

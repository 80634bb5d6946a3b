"""The ``smooth``, ``average`` and ``demo`` commands.

A thin layer over :func:`posekit.smooth.smooth`, :func:`posekit.average.average_poses` and the pipeline
(:func:`posekit.synth.render_scene` → :func:`posekit.estimate.from_scene` → smooth → :func:`posekit.evaluate.evaluate`
→ :func:`posekit.plot.plot_trajectories`). Heavy modules load inside the command bodies.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import click

from posekit.choices import SMOOTH_LOSSES, AverageMethod, RobustLoss, SmoothLoss, SmoothMethod, names
from posekit.errors import PosekitError

from ._batch import BATCH_HELP, batch_options, run_batch, uses_batch_options, wants_batch
from ._common import (
    FORMAT_CHOICES,
    check_not_input,
    json_option,
    note_output,
    print_json,
    quiet_option,
    read_input,
    read_options,
    write_output,
)

_FMT = click.Choice(FORMAT_CHOICES, case_sensitive=False)
_SMOOTH_METHODS = names(SmoothMethod)
_AVERAGE_METHODS = names(AverageMethod)


def _stdout_clash(out: str, as_json: bool) -> None:
    if out == "-" and as_json:
        raise PosekitError("-o -: the trajectory and --json cannot both go to stdout; write the trajectory to a file")


def _positive(value: float | None, name: str, what: str) -> None:
    if value is not None and not (math.isfinite(value) and value > 0):
        raise PosekitError(f"{name}: expected {what}, got {value}")


# ---------------------------------------------------------------------------------------------- smooth
@click.command("smooth")
@click.argument("inputs", metavar="IN...", nargs=-1, required=True, type=str)
@click.option("-o", "--output", "out", required=True,
              help="Trajectory file to write (- = stdout); format from OUT. Several inputs: an output folder.")
@click.option("--method", type=click.Choice(_SMOOTH_METHODS), default="spline", show_default=True,
              help="Robust penalised spline, robust windowed average, or robust keys joined by SQUAD.")
@click.option("--strength", type=float, default=None,
              help="Time constant in seconds (larger is smoother). Default: chosen from the data (GCV).")
@click.option("--fps", type=float, default=None, help="Resample the smoothed path at this frame rate.")
@click.option("--loss", type=click.Choice(names(SmoothLoss)), default=None,
              help="Robust loss against outlier frames (l2: none). Default: the method's own ("
              + ", ".join(f"{m.value}: {losses[0].value}" for m, losses in SMOOTH_LOSSES.items()) + ").")
@click.option("--plot", "plot_path", type=str, default=None,
              help="Also save a PNG overlaying raw and smoothed, with the strength per frame.")
@click.option("--from", "from_fmt", type=_FMT, default=None, help="Input format (default: detect; - is TUM).")
@click.option("--to", "to_fmt", type=_FMT, default=None, help="Output format (default: from OUT's extension).")
@read_options()
@batch_options
@json_option
@quiet_option
def smooth(
    inputs: tuple[str, ...], out: str, method: str, strength: float | None, fps: float | None, loss: str | None,
    plot_path: str | None, from_fmt: str | None, to_fmt: str | None, recursive: bool, jobs: int | None,
    scheduler: str | None, resume: bool, summary_path: str | None, as_json: bool, quiet: bool,
) -> None:
    """Smooth a jittery trajectory into a camera path (robust to outlier frames, self-tuning).

    Reads any format the CLI reads (a .json from `posekit estimate` carries per-frame covariances, which
    weight the fit); writes the format of OUT, keeping the input timestamps unless --fps is given.

    \b
    Example:
      posekit smooth est.json -o smooth.tum --plot smooth.png --json
      posekit smooth est.tum -o smooth.tum --method squad --strength 0.3
      posekit eval smooth.tum groundtruth.tum
      posekit smooth runs/ -o smoothed/ --recursive --jobs 4 --summary smooth.csv
      posekit smooth 'runs/*/est.tum' -o smoothed/ --scheduler tcp://10.0.0.5:8786 --resume

    {batch}

    \b
    --json prints one object: {"method", "frames", "strength_s", "strength_position_s" (null: a constant
    pose fitted best, i.e. a static camera), "outliers": [frame indices], "roughness_before" /
    "roughness_after": {"rotation_rad_s2", "position_s2"} (RMS accelerations), "noise_rotation_deg",
    "noise_position", "covariance_scale" ({"rotation", "position"}: residuals over the input covariance's
    standard deviations, or null without one), "iterations", "converged", "noise_ratio", "warnings",
    "strength_range_s": {"rotation", "position"}: [min, max], "strength_per_frame_s": {"rotation": [...],
    "position": [...]} (one per input frame, seconds; null: constant), "input", "output"}.
    """
    from posekit.smooth import smooth as smooth_api

    _stdout_clash(out, as_json)
    _positive(strength, "--strength", "a positive number of seconds")
    _positive(fps, "--fps", "a positive frame rate")
    batch = wants_batch(inputs, recursive)
    if batch or uses_batch_options(jobs, scheduler, resume, summary_path):
        if plot_path is not None:
            raise PosekitError("--plot: plots one input; leave it out of a batch")
        opts = {"format": from_fmt, "method": method, "strength": strength, "loss": loss, "fps": fps}
        run_batch("smooth", inputs, out, options=opts, to=to_fmt,
                  recursive=recursive, jobs=jobs, scheduler=scheduler, resume=resume, summary_path=summary_path,
                  as_json=as_json, quiet=quiet, single_output=not batch)
        return
    (inp,) = inputs
    check_not_input(out, [inp])
    if plot_path is not None:
        check_not_input(plot_path, [inp])
        if out != "-" and Path(plot_path).resolve() == Path(out).resolve():
            raise PosekitError(f"--plot: {plot_path} is the same file as the output")
    note_output(out, to_fmt)
    traj = read_input(inp, from_fmt)
    result = smooth_api(traj, method=method, strength=strength, loss=loss, fps=fps,
                        covariance=_keeps_covariance(out, to_fmt))
    write_output(out, result.trajectory, to_fmt, inputs=[inp])
    if plot_path is not None:
        from posekit.plot import plot_trajectories

        plot_trajectories({"raw": traj, "smoothed": result.trajectory}, plot_path, title=f"posekit smooth ({method})",
                          strengths=None if result.strength_per_frame is None else
                          (traj.timestamps, result.strength_per_frame))
    if as_json:
        d = result.to_dict()
        d.update(input=inp, output=out)
        print_json(d)
    elif not quiet and out != "-":
        click.echo(_summary(result, out), err=True)


def _keeps_covariance(out: str, to_fmt: str | None) -> bool:
    """Whether the output format stores per-frame covariance (else the posterior need not be computed)."""
    from posekit.io import detect_format
    from posekit.io.registry import get_format

    if out == "-":
        return get_format(to_fmt or "tum").has_covariance
    return get_format(detect_format(out, to_fmt, for_writing=True)).has_covariance


def _seconds(x: float) -> str:
    return "constant" if math.isinf(x) else f"{x:.3g} s"


def _summary(result: Any, out: str) -> str:
    rb, ra = result.roughness_before, result.roughness_after
    return (
        f"wrote {out} ({len(result.trajectory)} frames, {result.method}, strength {_seconds(result.strength)} / "
        f"{_seconds(result.strength_position)}, {len(result.outliers)} outlier frame(s)); "
        f"RMS angular acceleration {rb.rotation:.3g} -> {ra.rotation:.3g} rad/s²"
    )


smooth.help = (smooth.help or "").replace("{batch}", BATCH_HELP)


# ---------------------------------------------------------------------------------------------- average
@click.command("average")
@click.argument("inputs", metavar="IN...", nargs=-1, required=True, type=str)
@click.option("-o", "--output", "out", required=True, help="Trajectory file to write (- = stdout); format from OUT.")
@click.option("--method", type=click.Choice(_AVERAGE_METHODS), default="markley", show_default=True,
              help="Rotation average (positions: mean, or geometric median / robust mean for median / robust).")
@click.option("--loss", type=click.Choice(names(RobustLoss)), default=None,
              help="Robust loss of --method robust (default: cauchy, which a coherent cluster of outliers does not "
                   "pull; huber is pulled by about the noise).")
@click.option("--tolerance", type=float, default=0.01, show_default=True,
              help="Frames of different inputs within this many seconds are the same frame.")
@click.option("--require-all", is_flag=True, help="Keep only the frames that every input has.")
@click.option("--from", "from_fmt", type=_FMT, default=None, help="Format of the inputs (default: detect).")
@click.option("--to", "to_fmt", type=_FMT, default=None, help="Output format (default: from OUT's extension).")
@read_options()
@json_option
@quiet_option
def average(
    inputs: tuple[str, ...], out: str, method: str, loss: str | None, tolerance: float, require_all: bool,
    from_fmt: str | None, to_fmt: str | None, as_json: bool, quiet: bool,
) -> None:
    """Average several estimates of one trajectory frame by frame (matched by timestamp).

    Frames of the inputs whose timestamps lie within --tolerance seconds of each other are averaged with
    posekit.average.average_poses (world_from_cam: orientations and camera centres); the averaged frame gets
    the mean of their timestamps. Frames that only some inputs have are averaged over those (or dropped with
    --require-all).

    \b
    Example:
      posekit average est_charuco.tum est_features.tum est_colmap.txt -o mean.tum --method robust
      posekit average a.tum b.tum -o mean.tum --tolerance 0.005 --require-all --json
      posekit average a.tum b.tum c.tum -o mean.tum --method robust --loss huber

    \b
    --json prints one object: {"method", "loss" (robust only, else null), "inputs": [paths], "frames",
    "frames_in_all", "members": [count per input], "output"}.
    """
    from posekit.sync import average_trajectories

    _stdout_clash(out, as_json)
    _positive(tolerance, "--tolerance", "a positive number of seconds")
    if loss is not None and method != "robust":
        raise PosekitError(f"average: --loss applies to --method robust, not --method {method}")
    if sum(p == "-" for p in inputs) > 1:
        raise PosekitError("average: only one IN can be read from stdin")
    check_not_input(out, list(inputs))
    note_output(out, to_fmt)
    trajs = [read_input(p, from_fmt) for p in inputs]
    for p, tr in zip(inputs, trajs, strict=True):
        if len(tr) == 0:
            raise PosekitError(f"{p}: has no frames")
    avg = average_trajectories(trajs, method=method, loss=loss, tolerance=tolerance, require_all=require_all)
    result = avg.trajectory
    write_output(out, result, to_fmt, inputs=list(inputs))
    if as_json:
        print_json({
            "method": avg.method, "loss": avg.loss, "inputs": list(inputs), "frames": len(result),
            "frames_in_all": avg.frames_in_all, "members": avg.members, "output": out,
        })
    elif not quiet and out != "-":
        click.echo(f"wrote {out} ({len(result)} frames averaged from {len(trajs)} inputs, {method})", err=True)


# ---------------------------------------------------------------------------------------------- demo
@click.command("demo")
@click.option("-o", "--output", "out_dir", type=click.Path(file_okay=False, path_type=str), default="posekit_demo",
              show_default=True, help="Folder for the scene, the trajectories and the plots.")
@json_option
@quiet_option
def demo(out_dir: str, as_json: bool, quiet: bool) -> None:
    """Run the whole pipeline on an embedded synthetic scene and show what smoothing gains.

    Renders a ChArUco scene with exact ground truth, estimates every frame's pose, smooths the poses with
    the default robust spline (strength chosen from the data), evaluates raw and smoothed against the ground
    truth (APE, no alignment: both are in the board's frame), plots them, and prints the errors before and
    after smoothing with where the files went. About half a minute.

    \b
    Example:
      posekit demo -o demo_out
      posekit plot demo_out/estimate.json demo_out/smoothed.json demo_out/scene/groundtruth.tum -o paths.png

    \b
    --json prints one object: {"frames", "estimated", "strength_s", "outliers", "raw": EVAL, "smoothed": EVAL,
    "gain": {"rotation_rmse", "position_rmse"}, "files": {...}, "seconds"} with EVAL as `posekit eval --json`.
    """
    from posekit.demo import run

    from ._common import progress_hook

    res = run(out_dir, progress=lambda stage: progress_hook(stage, quiet or as_json))
    if as_json:
        print_json(res.to_dict())
        return
    sm = res.smoothing
    lines = [
        f"posekit demo: {res.estimated} of {res.frames} frames estimated (ChArUco), smoothed with the robust spline "
        f"(strength {_seconds(sm.strength)} rotation, {_seconds(sm.strength_position)} position, "
        f"{len(sm.outliers)} outlier frame(s))",
        "",
        f"{'error vs ground truth':26}{'raw':>12}{'smoothed':>12}{'gain':>8}",
    ]
    for label, a, b, g in res.rows:
        lines.append(f"{label:26}{a:12.6f}{b:12.6f}" + (f"{g:7.2f}x" if g is not None else f"{'-':>8}"))
    lines += ["", "files:"] + [f"  {k:16}{v}" for k, v in res.files.items()] + ["", f"done in {res.seconds:.1f} s"]
    click.echo("\n".join(lines))

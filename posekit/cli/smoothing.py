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

from posekit.choices import (
    SMOOTH_LOSSES,
    AlignMethod,
    AverageMethod,
    InterpMethod,
    RobustLoss,
    SmoothLoss,
    SmoothMethod,
    names,
)
from posekit.errors import PosekitError

from ._batch import BATCH_HELP, batch_options, run_batch, uses_batch_options, wants_batch
from ._common import (
    FORMAT_CHOICES,
    bag_write_options,
    camera_option,
    check_not_input,
    json_option,
    note_output,
    print_json,
    quiet_option,
    read_input,
    read_options,
    write_output,
)
from .render import parse_intrinsics, parse_size, with_camera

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
@click.option("--covariance", "covariance_use", type=click.Choice(("use", "ignore")), default="use",
              show_default=True,
              help="The input's per-frame covariances: weight the frames by them (zero rows and columns, as 2D "
                   "localisers such as AMCL write for z, roll and pitch, mean those axes were not observed), or "
                   "smooth as if there were none.")
@click.option("--intrinsics", type=str, default=None, metavar="FX,FY,CX,CY,W,H",
              help="Camera of a renderer OUT (transforms.json, camera_path.json, .gltf/.glb), pixels. Default: the "
                   "input's camera (a transforms.json's), else --fov / --size.")
@click.option("--fov", "render_fov", type=float, default=None,
              help="Vertical field of view (degrees) of a camera-path or glTF OUT (default: the input's, else 60).")
@click.option("--size", "render_size", type=str, default=None, metavar="W,H",
              help="Image size of a camera-path or glTF OUT (default: the input's, else 1920,1080).")
@camera_option
@bag_write_options(out_topic=True)
@read_options()
@batch_options
@json_option
@quiet_option
def smooth(
    inputs: tuple[str, ...], out: str, method: str, strength: float | None, fps: float | None, loss: str | None,
    plot_path: str | None, from_fmt: str | None, to_fmt: str | None, covariance_use: str, intrinsics: str | None,
    render_fov: float | None, render_size: str | None, recursive: bool,
    jobs: int | None, scheduler: str | None, resume: bool, summary_path: str | None, as_json: bool, quiet: bool,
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
      posekit smooth run.bag --topic /amcl_pose -o run.bag --out-topic /amcl_smooth --bag-mode add
      posekit smooth shaky.tum -o camera_path.json --to camera-path --fps 30 --fov 60 --size 1280,720

    Covariances (--covariance use): a frame weighs 1 / (mean variance of its observed axes) in rotation and in
    position; a zero row and column (a 2D localiser's z, roll and pitch) is an axis the sensor did not observe:
    it adds no weight, and keeps a zero row and column in the smoothed poses' covariance. A covariance that is
    not symmetric or has a negative eigenvalue (beyond rounding) is an error naming the frame.

    An existing bag OUT is refused unless --bag-mode add (the topic written beside the bag's others) or
    replace-topic (that one topic replaced; every other topic is copied unchanged), or --overwrite (the whole
    bag replaced). A topic read from a bag is written back with its message type and frame ids (e.g.
    PoseWithCovarianceStamped in map; --frame-id, --child-frame-id to change them).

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
    intr, size = parse_intrinsics(intrinsics), parse_size(render_size)
    batch = wants_batch(inputs, recursive)
    if batch or uses_batch_options(jobs, scheduler, resume, summary_path):
        if plot_path is not None:
            raise PosekitError("--plot: plots one input; leave it out of a batch")
        if intr is not None or render_fov is not None or size is not None:
            raise PosekitError("--intrinsics, --fov, --size: apply to one input; leave them out of a batch")
        opts = {"format": from_fmt, "method": method, "strength": strength, "loss": loss, "fps": fps,
                "covariance": None if covariance_use == "use" else covariance_use}
        run_batch("smooth", inputs, out, options=opts, to=to_fmt,
                  recursive=recursive, jobs=jobs, scheduler=scheduler, resume=resume, summary_path=summary_path,
                  as_json=as_json, quiet=quiet, single_output=not batch)
        return
    (inp,) = inputs
    check_not_input(out, [inp])
    if plot_path is not None:
        from ._figure import check_figure

        check_not_input(plot_path, [inp])
        if out != "-" and Path(plot_path).resolve() == Path(out).resolve():
            raise PosekitError(f"--plot: {plot_path} is the same file as the output")
        check_figure(plot_path, "--plot")  # a bad figure extension fails before anything is written
    note_output(out, to_fmt)
    traj = read_input(inp, from_fmt)
    if covariance_use == "ignore":
        traj = traj.replace(covariance=None)
    result = smooth_api(traj, method=method, strength=strength, loss=loss, fps=fps,
                        covariance=_keeps_covariance(out, to_fmt))
    write_output(out, with_camera(result.trajectory, intr, render_fov, size, camera_from=traj), to_fmt,
                 inputs=[inp])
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
@click.option("--times", "times_file", type=str, default=None, metavar="FILE",
              help="Common times: one number (seconds) per line, or a trajectory file whose timestamps to use. "
                   "Default: the timestamps of the first IN (the reference).")
@click.option("--align", type=click.Choice(names(AlignMethod)), default="none", show_default=True,
              help="Align each input onto the reference (the first IN) first: Umeyama on the camera centres at the "
                   "common times, rigid (se3) or with scale (sim3), as posekit eval --align.")
@click.option("--interpolation", type=click.Choice(names(InterpMethod)), default="squad", show_default=True,
              help="How the inputs are resampled at the common times (as posekit interpolate --method).")
@click.option("--max-gap", type=float, default=None, metavar="S",
              help="Do not interpolate an input across a gap of more than S seconds between two of its frames "
                   "(default: 5 times its median frame interval).")
@click.option("--outlier-factor", type=float, default=5.0, show_default=True, metavar="K",
              help="An input whose median residual to the robust consensus is more than K times the median of "
                   "the inputs' residuals is an outlier (needs 3 or more inputs).")
@click.option("--keep-outliers", is_flag=True, help="Keep outlier inputs in the average (they are still reported).")
@click.option("--require-all", is_flag=True, help="Keep only the times at which every used input has a pose.")
@click.option("--from", "from_fmt", type=_FMT, default=None, help="Format of the inputs (default: detect).")
@click.option("--to", "to_fmt", type=_FMT, default=None, help="Output format (default: from OUT's extension).")
@camera_option
@bag_write_options(out_topic=True)
@read_options(times_flag="--kitti-times")
@json_option
@quiet_option
def average(
    inputs: tuple[str, ...], out: str, method: str, loss: str | None, times_file: str | None, align: str,
    interpolation: str, max_gap: float | None, outlier_factor: float, keep_outliers: bool, require_all: bool,
    from_fmt: str | None, to_fmt: str | None, as_json: bool, quiet: bool,
) -> None:
    """Average several estimates of one trajectory at common times (resampled, aligned, outliers left out).

    The common times are the first input's timestamps (the reference) or --times. Every input is interpolated
    there (--interpolation, as Trajectory.interpolate: SQUAD orientations and C1 centres by default), exact at
    its own frame times; an input has no pose outside its time span (no extrapolation) or inside a gap longer
    than --max-gap, and does not count there. Inputs at different rates are therefore never joined by nearest
    stamp. With --align se3|sim3 each input is first aligned onto the reference (Umeyama on the camera centres
    at the common times both have). Each time's poses (world_from_cam: orientations and camera centres) are then
    averaged with posekit.average.average_poses (--method, --loss).

    Outliers: the consensus at each time is the geodesic L1 median of the inputs' orientations and the
    geometric median of their centres; an input's residual is the median, over the times at which two or more
    inputs have a pose, of its angle and distance to it. With 3 or more inputs, one whose rotation or position
    residual is more than --outlier-factor times the median of the inputs' is an outlier: left out with a
    warning (kept with --keep-outliers). An input left in that disagrees by more than 5 degrees or a fifth of
    the reference's size is warned about too (other frames or scales: try --align).

    Every output frame says how many inputs it averaged: extras "inputs_averaged" in posekit JSON (.json), a
    column of EuRoC CSV (.csv); TUM and KITTI have no room for it.

    \b
    Example:
      posekit average groundtruth.tum slam.tum -o mean.json --align se3
      posekit average est_charuco.tum est_features.tum est_colmap.txt -o mean.csv --method robust --json
      posekit average a.tum b.tum c.tum -o mean.tum --times times.txt --require-all --keep-outliers

    \b
    --json prints one object: {"method", "loss" (robust only, else null), "align", "interpolation", "times"
    ("reference" or the --times file), "reference", "inputs": [paths], "frames", "frames_in_all" (frames
    averaged from every used input), "members": [output frames per input], "inputs_averaged": {"min", "max",
    "changes"} (how often the count changes from one frame to the next), "outlier_factor", "left_out": [paths],
    "per_input": [{"input", "frames" (common times it has a pose at), "used", "outlier",
    "residual_rotation_deg": {"median", "rmse"}, "residual_position": {"median", "rmse"}, "alignment":
    {"rotation", "translation", "scale"}}], "warnings", "output"}.
    """
    import warnings

    from posekit.sync import AverageWarning, average_at_times

    from .commands import _read_times

    _stdout_clash(out, as_json)
    if max_gap is not None and not max_gap == math.inf:
        _positive(max_gap, "--max-gap", "a positive number of seconds")
    if not (math.isfinite(outlier_factor) and outlier_factor > 1):
        raise PosekitError(f"--outlier-factor: expected a number above 1, got {outlier_factor}")
    if loss is not None and method != "robust":
        raise PosekitError(f"average: --loss applies to --method robust, not --method {method}")
    if sum(p == "-" for p in inputs) + (times_file == "-") > 1:
        raise PosekitError("average: only one IN (or --times) can be read from stdin")
    check_not_input(out, list(inputs) + ([times_file] if times_file else []))
    note_output(out, to_fmt)
    trajs = [read_input(p, from_fmt) for p in inputs]
    for p, tr in zip(inputs, trajs, strict=True):
        if len(tr) == 0:
            raise PosekitError(f"{p}: has no frames")
    times = None if times_file is None else _read_times(times_file)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", AverageWarning)
        avg = average_at_times(trajs, times, method=method, loss=loss, align=align, interpolation=interpolation,
                               max_gap=max_gap, outlier_factor=outlier_factor, keep_outliers=keep_outliers,
                               require_all=require_all, names=list(inputs))
    for w in caught:
        if isinstance(w.message, AverageWarning):
            click.echo(f"posekit: warning: {w.message}", err=True)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    result = avg.trajectory
    write_output(out, result, to_fmt, inputs=list(inputs))
    if as_json:
        d = avg.to_dict()
        for row in d["per_input"]:
            row["input"] = inputs[row["index"]]
        d.update(times="reference" if times_file is None else times_file, reference=inputs[0], inputs=list(inputs),
                 left_out=[inputs[k] for k in avg.left_out], output=out)
        print_json(d)
    elif not quiet and out != "-":
        used = len(trajs) - len(avg.left_out)
        count = result.extras["inputs_averaged"]
        where = "the reference's times" if times_file is None else f"the times of {times_file}"
        gone = f"; left out: {', '.join(inputs[k] for k in avg.left_out)}" if avg.left_out else ""
        click.echo(f"wrote {out} ({len(result)} frames at {where}, averaged from {used} of {len(trajs)} inputs "
                   f"({int(count.min())}..{int(count.max())} per frame), {method}{gone})", err=True)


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

"""The ``synth``, ``estimate``, ``interpolate``, ``convert``, ``eval`` and ``plot`` commands.

A thin layer: parse, call the API, print. Heavy modules (numpy, the io modules, OpenCV, matplotlib) load
inside the command bodies so that ``posekit --help`` stays fast.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import click

from posekit.choices import DeltaUnit, EstimateMethod, EvalAlign, InterpMethod, PairsFrom, names
from posekit.errors import PosekitError

from ._batch import BATCH_HELP, batch_options, run_batch, uses_batch_options, wants_batch
from ._common import (
    FORMAT_CHOICES,
    _meta,
    _store,
    bag_write_options,
    camera_option,
    check_bag_output,
    check_not_input,
    formats_help,
    json_option,
    note_output,
    print_json,
    progress_hook,
    quiet_option,
    read_input,
    read_options,
    times_hint,
    write_output,
)
from ._figure import check_figure, figure_kwargs, figure_options, format_of
from .render import parse_intrinsics, with_camera

_FMT = click.Choice(FORMAT_CHOICES, case_sensitive=False)


def _stdout_clash(out: str, as_json: bool) -> None:
    if out == "-" and as_json:
        raise PosekitError("-o -: the trajectory and --json cannot both go to stdout; write the trajectory to a file")


# ---------------------------------------------------------------------------------------------- synth
def _parse_size(value: str | None) -> tuple[int, int] | None:
    if value is None:
        return None
    parts = value.lower().split("x")
    if len(parts) != 2 or not all(p.isdigit() and int(p) > 0 for p in parts):
        raise click.BadParameter(f"expected WIDTHxHEIGHT such as 320x240, got {value!r}", param_hint="--size")
    return int(parts[0]), int(parts[1])


@click.command("synth")
@click.argument("spec", type=click.Path(dir_okay=False, path_type=str))
@click.option("-o", "--output", "out_dir", required=True, type=click.Path(path_type=str), help="Scene folder to write.")
@click.option("--frames", type=click.IntRange(min=1), default=None, help="Render only this many frames (a preview).")
@click.option("--size", type=str, default=None, callback=lambda ctx, p, v: _parse_size(v),
              help="Render at WIDTHxHEIGHT instead of the spec's size (intrinsics scaled).")
@json_option
@quiet_option
def synth(spec: str, out_dir: str, frames: int | None, size: tuple[int, int] | None, as_json: bool,
          quiet: bool) -> None:
    """Render a synthetic scene folder (scene.json, images/, groundtruth.tum) from a scene spec.

    \b
    Example:
      posekit synth synthetic_data/charuco_default.json -o out/scene
      posekit synth synthetic_data/charuco_default.json -o out/preview --frames 10 --size 320x240
      posekit estimate out/scene -o out/est.tum

    With --json, prints {"scene": DIR, "frames": N} on stdout.
    """
    if not Path(spec).is_file():
        raise PosekitError(f"{spec}: no such scene spec file")
    check_not_input(out_dir, [spec])
    from posekit.synth import render_scene

    kwargs: dict[str, Any] = {}
    if frames is not None:
        kwargs["frames"] = frames
    if size is not None:
        kwargs["size"] = size
    result = render_scene(spec, out_dir, progress=progress_hook("render", quiet), **kwargs)
    scene = Path(out_dir)
    n_frames = len(list((scene / "images").glob("*"))) if (scene / "images").is_dir() else None
    if as_json:
        d: dict[str, Any] = {"scene": str(scene), "frames": n_frames}
        if hasattr(result, "to_dict"):
            d.update(result.to_dict())
        print_json(d)
    elif not quiet:
        click.echo(f"wrote {scene} ({n_frames} frames)", err=True)


# ---------------------------------------------------------------------------------------------- estimate
@click.command("estimate")
@click.argument("scenes", metavar="SCENE...", nargs=-1, required=True, type=click.Path(file_okay=False, path_type=str))
@click.option("-o", "--output", "out", required=True,
              help="Trajectory file to write (- = stdout). Several scenes: an output folder (SCENE.json each).")
@click.option("--method", type=click.Choice(names(EstimateMethod)), default="charuco", show_default=True,
              help="ChArUco board detection + PnP, or feature matching between frames.")
@click.option("--to", "to_fmt", type=_FMT, default=None, help="Output format (default: from the extension).")
@camera_option
@bag_write_options(out_topic=True)
@batch_options
@json_option
@quiet_option
def estimate(scenes: tuple[str, ...], out: str, method: str, to_fmt: str | None, recursive: bool, jobs: int | None,
             scheduler: str | None, resume: bool, summary_path: str | None, as_json: bool, quiet: bool) -> None:
    """Estimate camera poses (world_from_cam) from a scene folder's images.

    \b
    Example:
      posekit estimate out/scene -o out/est.json --method charuco --json
      posekit eval out/est.json out/scene/groundtruth.tum --align se3
      posekit estimate scenes/ -o estimates/ --jobs 2 --summary estimate.csv

    {batch} Each scene folder (holding scene.json) is one sequence: SCENE... are scenes, or folders of scenes.

    An existing bag OUT is refused unless --bag-mode add or replace-topic (one topic written into it, every
    other copied unchanged) or --overwrite (the whole bag replaced).

    Use a .json output to keep per-frame covariance and diagnostics. With --json, prints the estimate's
    figures as one JSON object on stdout (EstimateResult.to_dict(): method, n_frames, n_estimated, n_failed,
    failed {image: reason}, rms_reprojection_px {median, max}, disagreements, options, frames [per-frame
    diagnostics]).
    """
    batch = wants_batch(scenes, recursive, scenes=True)
    if batch or uses_batch_options(jobs, scheduler, resume, summary_path):
        run_batch("estimate", scenes, out, options={"method": method}, to=to_fmt, recursive=recursive, jobs=jobs,
                  scheduler=scheduler, resume=resume, summary_path=summary_path, as_json=as_json, quiet=quiet,
                  single_output=not batch)
        return
    (scene_dir,) = scenes
    if not Path(scene_dir).is_dir():
        raise PosekitError(f"{scene_dir}: no such scene folder")
    _stdout_clash(out, as_json)
    check_not_input(out, [scene_dir, Path(scene_dir) / "scene.json"])
    check_bag_output(out, to_fmt)  # an existing bag OUT: refused before the work, unless --bag-mode / --overwrite
    from posekit.estimate import from_scene

    result = from_scene(scene_dir, method=method, progress=progress_hook(f"estimate ({method})", quiet))
    if result.trajectory is None:
        raise PosekitError(f"estimate: no frame of {scene_dir} could be estimated ({len(result.frames)} tried)")
    write_output(out, result.trajectory, to_fmt, inputs=[scene_dir])
    if as_json:
        print_json(result.to_dict())


# ---------------------------------------------------------------------------------------------- interpolate
def _read_times(path: str) -> Any:
    """Query times from a file of one time (seconds) per line, or the timestamps of a trajectory file/model."""
    import numpy as np

    from posekit.io import parse_trajectory
    from posekit.io._common import check_increasing, data_lines, parse_numeric_rows, read_text

    if path != "-" and Path(path).is_dir():  # a COLMAP model
        return read_input(path).timestamps
    text = sys.stdin.read() if path == "-" else read_text(path)
    name = "<stdin>" if path == "-" else path
    lines = data_lines(text)
    if not lines:
        raise PosekitError(f"{name}: no times found (expected one time in seconds per line)")
    if text.lstrip().startswith("{") or len(lines[0][1].replace(",", " ").split()) > 1:  # a trajectory
        return (parse_trajectory(text, path=name) if path == "-" else read_input(path)).timestamps
    t = parse_numeric_rows(lines, name, 1, "one time in seconds")[:, 0]
    check_increasing(t, name, np.array([n for n, _ in lines]))
    return t


@click.command("interpolate")
@click.argument("inputs", metavar="IN...", nargs=-1, required=True, type=str)
@click.option("-o", "--output", "out", required=True,
              help="Trajectory file to write (- = stdout). Several inputs: an output folder.")
@click.option("--fps", type=float, default=None, help="Resample at this many frames per second.")
@click.option("--times", "times_file", type=str, default=None,
              help="Query times: one number (seconds) per line, or a trajectory file whose timestamps to use.")
@click.option("--method", type=click.Choice(names(InterpMethod)), default="squad", show_default=True,
              help="Rotation interpolation (positions follow the method's own rule).")
@click.option("--from", "from_fmt", type=_FMT, default=None, help="Input format (default: detect; - is TUM).")
@click.option("--to", "to_fmt", type=_FMT, default=None, help="Output format (default: from the extension).")
@click.option("--extrapolate", is_flag=True, help="Allow --times outside the input's time range.")
@camera_option
@bag_write_options(out_topic=True)
@read_options(times_flag="--kitti-times")
@batch_options
@json_option
@quiet_option
def interpolate(
    inputs: tuple[str, ...], out: str, fps: float | None, times_file: str | None, method: str,
    from_fmt: str | None, to_fmt: str | None, extrapolate: bool, recursive: bool, jobs: int | None,
    scheduler: str | None, resume: bool, summary_path: str | None, as_json: bool, quiet: bool,
) -> None:
    """Resample a trajectory at a frame rate or at given times (SLERP, SQUAD or a rotation spline).

    \b
    Example:
      posekit interpolate est.tum -o est_100hz.tum --fps 100 --method squad
      posekit interpolate est.tum -o at_gt.tum --times groundtruth.tum --method slerp
      posekit interpolate 'runs/*.tum' -o resampled/ --fps 100 --summary interp.json
      posekit interpolate run.bag --topic /odom -o run.bag --out-topic /odom_100hz --bag-mode add --fps 100

    An existing bag OUT is refused unless --bag-mode add (the topic written beside the bag's others) or
    replace-topic (that one topic replaced; every other topic is copied unchanged), or --overwrite (the whole
    bag replaced). A topic read from a bag is written back with its message type and frame ids (--frame-id,
    --child-frame-id to change them).

    {batch} --json (batch only) prints the summary.
    """
    if (fps is None) == (times_file is None):
        raise PosekitError("interpolate: give exactly one of --fps F or --times FILE")
    if fps is not None and not fps > 0:
        raise PosekitError(f"--fps: expected a positive frame rate, got {fps}")
    batch = wants_batch(inputs, recursive)
    if batch or uses_batch_options(jobs, scheduler, resume, summary_path):
        if times_file == "-":
            raise PosekitError("--times -: a batch reads the query times from a file; name it")
        opts = {"format": from_fmt, "fps": fps, "times": times_file, "method": method,
                "extrapolate": extrapolate or None}
        run_batch("interpolate", inputs, out, options=opts, to=to_fmt,
                  recursive=recursive, jobs=jobs, scheduler=scheduler, resume=resume, summary_path=summary_path,
                  as_json=as_json, quiet=quiet, single_output=not batch)
        return
    if as_json:
        raise PosekitError("--json: interpolate prints a summary in batch mode only")
    (inp,) = inputs
    check_not_input(out, [inp] + ([times_file] if times_file else []))
    note_output(out, to_fmt)
    traj = read_input(inp, from_fmt)
    if fps is not None:
        result = traj.resample(fps, method=method)
    else:
        kwargs = {"extrapolate": True} if extrapolate else {}
        result = traj.interpolate(_read_times(times_file), method=method, **kwargs)  # type: ignore[arg-type]
    write_output(out, result, to_fmt, inputs=[inp])
    if not quiet and out != "-":
        click.echo(f"wrote {out} ({len(result)} frames, {method})", err=True)


# ---------------------------------------------------------------------------------------------- convert
@click.command("convert")
@click.argument("paths", metavar="IN [OUT]", nargs=-1, required=True, type=str)
@click.option("-o", "--output", "out_opt", default=None,
              help="Output (then every argument is an input): a file, or with several inputs a folder.")
@click.option("--from", "from_fmt", type=_FMT, default=None, help="Input format (default: detect; - is TUM).")
@click.option("--to", "to_fmt", type=_FMT, default=None, help="Output format (default: from OUT's extension).")
@click.option("--out-topic", type=str, default=None, expose_value=False, callback=_store,
              help="Topic of a bag OUT (default: --topic, else /posekit/pose). A bag written back keeps the input "
                   "topic's message type and frames.")
@click.option("--intrinsics", type=str, default=None, metavar="FX,FY,CX,CY,W,H",
              help="Camera intrinsics (pixels) of a nerfstudio transforms.json OUT (--to nerfstudio); the field of "
                   "view of a camera-path or glTF OUT. Default: the input's (a transforms.json's).")
@camera_option
@bag_write_options()
@read_options()
@batch_options
@json_option
@quiet_option
def convert(paths: tuple[str, ...], out_opt: str | None, from_fmt: str | None, to_fmt: str | None,
            intrinsics: str | None, recursive: bool, jobs: int | None, scheduler: str | None, resume: bool,
            summary_path: str | None, as_json: bool, quiet: bool) -> None:
    """Convert a trajectory between any two formats posekit reads and writes.

    \b
    Formats (by extension or content unless --from / --to; .txt is told apart by content):
    {formats}
    \b
    KITTI files take their times from --times FILE, <stem>.times.txt or times.txt beside them, or --fps-in
    RATE; without times a KITTI file converts to KITTI only. A COLMAP model gets posekit_timestamps.txt when
    the image names do not carry the times, and takes its camera from the input (a COLMAP model's cameras,
    a scene's camera) or --camera FILE; the images keep the input's names (frame_000000.png, ... with
    --camera when the poses have none).
    \b
    Example:
      posekit convert data.csv traj.tum
      posekit convert traj.tum sparse/0 --to colmap
      cat traj.tum | posekit convert - - --to euroc
      posekit convert kitti_poses/ -o tum_poses/ --to tum --jobs 2
      posekit convert odom.json run.bag --out-topic /odom_fixed --bag-mode add
      posekit convert traj.tum transforms.json --to nerfstudio --intrinsics 525,525,319.5,239.5,640,480

    An existing bag OUT is refused unless --bag-mode add (the topic written beside the bag's others) or
    replace-topic (that one topic replaced; every other topic is copied unchanged), or --overwrite (the whole
    bag replaced). A topic read from a bag is written back with its message type and frame ids (--frame-id,
    --child-frame-id to change them).

    {batch} In a batch, give the output folder with -o (IN OUT stays the single form).
    """
    if out_opt is not None:
        inputs, out = paths, out_opt
    elif len(paths) == 2 and not wants_batch(paths[:1], recursive):
        inputs, out = paths[:1], paths[1]
    elif len(paths) == 1 and not wants_batch(paths, recursive):
        raise click.UsageError("Missing argument 'OUT'.")
    else:
        raise PosekitError("convert: several inputs (or a folder, a glob, --recursive) need -o OUTPUT_FOLDER")
    batch = wants_batch(inputs, recursive)
    intr = parse_intrinsics(intrinsics)
    if batch or uses_batch_options(jobs, scheduler, resume, summary_path):
        if intr is not None:
            raise PosekitError("--intrinsics: converts one input; leave it out of a batch")
        opts = {"format": from_fmt}
        run_batch("convert", inputs, out, options=opts, to=to_fmt,
                  recursive=recursive, jobs=jobs, scheduler=scheduler, resume=resume, summary_path=summary_path,
                  as_json=as_json, quiet=quiet, single_output=not batch)
        return
    if as_json:
        raise PosekitError("--json: convert prints a summary in batch mode only")
    (inp,) = inputs
    check_not_input(out, [inp])
    note_output(out, to_fmt)
    traj = read_input(inp, from_fmt, needs_times=_holds_times(out, to_fmt))
    if intr is not None:
        traj = with_camera(traj, intrinsics=intr)
    write_output(out, traj, to_fmt, inputs=[inp])
    if not quiet and out != "-":
        click.echo(f"wrote {out} ({len(traj)} poses)", err=True)


def _holds_times(out: str, to_fmt: str | None) -> str | bool:
    """What needs times when writing ``out``: a format that stores them (KITTI does not: KITTI to KITTI needs
    none)."""
    from posekit.io import detect_format, get_format

    f = get_format(to_fmt or "tum") if out == "-" else get_format(detect_format(out, to_fmt, for_writing=True))
    return f"a {f.name} output holds times" if f.has_times else False


convert.help = (convert.help or "").replace("{formats}", formats_help().replace("\n", "\n    "))


# ---------------------------------------------------------------------------------------------- eval
def _table(d: dict[str, Any]) -> str:
    rows = [f"pairs: {d['pairs']}   align: {d['align']}   scale: {d['scale']:.6g}   rpe pairs: {d['rpe_pairs']}"]
    rows.append(f"{'':16}{'rmse':>12}{'mean':>12}{'median':>12}{'max':>12}")
    for metric in ("ape", "rpe"):
        for key, label_tail in (("rot_deg", "rot [deg]"), ("trans_m", "trans [m]")):
            s = d[metric][key]
            label = f"{metric.upper()} {label_tail}"
            rows.append(f"{label:16}" + "".join(f"{s[k]:12.6f}" for k in ("rmse", "mean", "median", "max")))
    if "kitti" in d:
        k = d["kitti"]
        rows.append(f"KITTI: {k['trans_pct']:.4f} % translation, {k['rot_deg_per_100m']:.4f} deg/100 m rotation "
                    f"({k['segments']} segments of " + ", ".join(k["lengths"]) + " m)")
    if "segments" in d:
        rows.append(f"relative error over sub-trajectories (path {d['segments']['path_m']:.3f} m), medians:")
        rows.append(f"{'length [m]':>12}{'pairs':>8}{'trans [m]':>12}{'trans [%]':>12}{'rot [deg]':>12}"
                    f"{'deg/m':>12}{'yaw [deg]':>12}{'grav [deg]':>12}")
        for key, row in d["segments"]["lengths"].items():
            rows.append(f"{key:>12}{row['pairs']:>8}" + "".join(
                f"{row[c]['median']:12.6f}" for c in ("trans_m", "trans_pct", "rot_deg", "rot_deg_per_m",
                                                        "yaw_deg", "gravity_deg")))
    return "\n".join(rows)


@click.command("eval")
@click.argument("paths", metavar="EST [REF]", nargs=-1, required=True, type=str)
@click.option("--ref", "ref_opt", type=str, default=None,
              help="Batch: the references, a folder (paired with the estimates by relative path, else by stem) "
                   "or one file for all; then every argument is an estimate.")
@click.option("--align", "align", type=click.Choice(names(EvalAlign)), default="none", show_default=True,
              help="Alignment of the estimate onto the reference before the errors: Umeyama se3 / sim3, 4-DoF "
                   "posyaw (yaw about the reference's z + translation, rpg's), scale only, origin (first poses "
                   "coincide), so3 (rotation about the origin).")
@click.option("--align-frames", type=click.IntRange(min=1), default=None,
              help="Fit the alignment on the first N associated poses only (evo's --n_to_align).")
@click.option("--max-dt", type=float, default=0.01, show_default=True, help="Timestamp association tolerance, s.")
@click.option("--offset", type=float, default=0.0, show_default=True, help="Seconds added to the estimate's times.")
@click.option("--delta", type=float, default=1, show_default=True, help="RPE pair spacing.")
@click.option("--delta-unit", type=click.Choice(names(DeltaUnit)), default="frames",
              show_default=True, help="Unit of --delta: frames, metres of path, accumulated rotation, or seconds.")
@click.option("--all-pairs", is_flag=True, help="RPE over every frame as a pair's start, not consecutive pairs.")
@click.option("--delta-tol", type=float, default=0.1, show_default=True,
              help="--all-pairs: keep a pair within this fraction of --delta (metres, angles, seconds).")
@click.option("--pairs-from", type=click.Choice(names(PairsFrom)), default="estimate", show_default=True,
              help="Which trajectory's poses choose the RPE pairs (evo's --pairs_from_reference).")
@click.option("--t-start", type=float, default=None, help="Use reference poses from this time on (s, its clock).")
@click.option("--t-end", type=float, default=None, help="Use reference poses up to this time (s, its clock).")
@click.option("--kitti", "kitti", is_flag=True,
              help="Also the KITTI odometry metric: % and deg/100 m over 100..800 m segments (no alignment).")
@click.option("--segments", "segment_lengths", is_flag=False, flag_value="10,20,30,40,50%", default=None,
              metavar="[LENGTHS]",
              help="Also rpg's relative error over sub-trajectories: lengths in metres (5,10) or % of the path "
                   "(10,20%); alone: 10,20,30,40,50%.")
@click.option("--save-results", "results_path", type=str, default=None,
              help="Save everything a later table needs (per-pair errors, alignment, statistics) to FILE.json "
                   "or FILE.npz, for posekit compare.")
@click.option("--label", type=str, default=None,
              help="The run's label in --save-results (posekit compare groups runs by it; default: the file stem).")
@click.option("--est-format", type=_FMT, default=None, help="Format of EST (default: detect).")
@click.option("--ref-format", type=_FMT, default=None, help="Format of REF (default: detect).")
@click.option("--plot", "plot_path", type=str, default=None,
              help="Also save a figure of the paths (the estimate coloured by its APE) and the errors: .png, .pdf "
                   "or .svg.")
@figure_options
@read_options(roles=("est", "ref"))
@batch_options
@json_option
@quiet_option
def eval_cmd(
    paths: tuple[str, ...], ref_opt: str | None, align: str, align_frames: int | None, max_dt: float, offset: float,
    delta: float, delta_unit: str, all_pairs: bool, delta_tol: float, pairs_from: str, t_start: float | None,
    t_end: float | None, kitti: bool, segment_lengths: str | None, results_path: str | None, label: str | None,
    est_format: str | None, ref_format: str | None, plot_path: str | None, recursive: bool,
    jobs: int | None, scheduler: str | None, resume: bool, summary_path: str | None, as_json: bool, quiet: bool,
) -> None:
    """APE / RPE of an estimated trajectory against a reference, as evo computes them.

    The order is EST first (the estimate), then REF (the reference, e.g. the ground truth): the reverse of
    evo's `evo_ape tum REF EST`. Swapped, the figures look plausible and are wrong (with --align sim3 the
    reference is scaled onto the estimate). REF may be left out when --est-topic and --ref-topic name both
    in the one bag EST.

    APE: E_i = Q_i^-1 P_i after alignment; RPE: E_ij = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j) over consecutive pairs
    delta apart. Rotation errors in degrees, translation in metres. Frames are matched by time (within
    --max-dt); the output says how many estimate poses found a reference pose. Two KITTI files without times
    are matched frame by frame (the same number of poses, as evo's kitti mode); one KITTI file without times
    against a timed trajectory needs --times FILE or --fps-in RATE.

    \b
    Example:
      posekit eval est.tum groundtruth.tum --align se3 --json
      posekit eval est.tum groundtruth.tum --align sim3 --plot errors.png
      posekit eval est.kitti gt.kitti --times times.txt --align se3
      posekit eval run.bag --est-topic /odom --ref-topic /groundtruth
      posekit eval smoothed/ --ref groundtruth/ --recursive --align se3 --summary eval.csv

    {batch} Estimates are paired with the references of --ref DIR by relative path, else by stem; a name
    that matches none (or several) is reported as failed, never guessed.

    \b
    --json prints one object:
      {"pairs": N, "ape": {"rot_deg": S, "trans_m": S}, "rpe": {"rot_deg": S, "trans_m": S},
       "align": ..., "scale": s, "max_dt": ..., "rpe_pairs": K, "delta": ..., "delta_unit": ...,
       "estimate": EST, "reference": REF, "estimate_topic", "reference_topic" (null outside bags),
       "estimate_poses", "reference_poses", "estimate_matched", "estimate_unmatched",
       "matched_by": "time" | "frame index"}
      with S = {"rmse", "mean", "median", "max"}; with --kitti also
      "kitti": {"trans_pct", "rot_deg_per_100m", "segments", "lengths": {"100": ROW, ...},
                "speeds": {"2": ROW, ...}}, ROW = {"trans_pct", "rot_deg_per_100m", "segments"};
      with --segments "segments": {"path_m", "lengths_m", "lengths": {"L": {"pairs", "trans_m", "trans_pct",
      "rot_deg", "rot_deg_per_m", "yaw_deg", "gravity_deg"}}} (each all seven statistics); and the options
      given that are not the defaults (align_frames, all_pairs, delta_tol, pairs_from, t_start, t_end).

    \b
    For a paper:
      posekit eval est.kitti gt.kitti --kitti --json
      posekit eval vio.tum gt.tum --align posyaw --segments --save-results vio.json --label VIO
      posekit compare vio*.json orb*.json --format latex --plot box.pdf
    """
    from posekit.evaluate import evaluate

    meta = _meta()
    if ref_opt is None and len(paths) == 2 and not wants_batch(paths[:1], recursive):
        est, ref = paths
    elif ref_opt is None and len(paths) == 1 and meta.get("est_topic") and meta.get("ref_topic"):
        est = ref = paths[0]  # both topics of the one bag
    elif ref_opt is None and len(paths) == 1 and not wants_batch(paths, recursive):
        raise PosekitError("give REF (the reference) after EST, or --est-topic and --ref-topic to read both "
                           f"from the one bag {paths[0]}")
    elif ref_opt is None:
        raise PosekitError("eval: several estimates (or a folder, a glob, --recursive) need --ref FILE|DIR")
    if ref_opt is not None or uses_batch_options(jobs, scheduler, resume, summary_path):
        if plot_path is not None:
            raise PosekitError("--plot: plots one pair; leave it out of a batch")
        check_figure(None, "--plot")  # the figure's options without a figure: refused, not ignored
        single = {"--kitti": kitti, "--segments": segment_lengths, "--save-results": results_path, "--label": label,
                  "--align-frames": align_frames, "--all-pairs": all_pairs, "--t-start": t_start, "--t-end": t_end,
                  "--pairs-from": pairs_from != "estimate", "--delta-tol": delta_tol != 0.1,
                  f"--align {align}": align in ("posyaw", "scale", "origin", "so3")}
        for flag, used in single.items():
            if used is not None and used is not False:
                raise PosekitError(f"{flag}: evaluates one pair (not in a batch yet); run posekit eval per pair")
        if resume:
            raise PosekitError("--resume: eval writes no outputs to be up to date; leave it out")
        if delta_unit == "frames" and delta != int(delta):
            raise PosekitError(f"--delta: expected a whole number of frames, got {delta}")
        opts = {"format": est_format, "ref_format": ref_format, "align": align, "max_dt": max_dt, "offset": offset,
                "delta": delta, "delta_unit": delta_unit}
        run_batch("eval", paths if ref_opt is not None else paths[:1], None,
                  options=opts, recursive=recursive, jobs=jobs,
                  scheduler=scheduler, summary_path=summary_path, as_json=as_json, quiet=quiet,
                  ref=ref_opt if ref_opt is not None else ref, single_output=ref_opt is None)
        return
    if est == "-" and ref == "-":
        raise PosekitError("eval: EST and REF cannot both be read from stdin")
    if plot_path is not None:
        check_not_input(plot_path, [est, ref])
    check_figure(plot_path, "--plot")
    if label is not None and results_path is None:
        raise PosekitError("--label: names the run in --save-results FILE; give --save-results too")
    if results_path is not None:
        from posekit.results import check_results_path

        check_results_path(results_path)
        check_not_input(results_path, [est, ref])
    t_est = read_input(est, est_format, role="est", needs_times=False)
    t_ref = read_input(ref, ref_format, role="ref", needs_times=False)
    by_index = _frame_index_pairing(est, t_est, ref, t_ref, offset)
    if delta_unit == "frames" and delta != int(delta):
        raise PosekitError(f"--delta: expected a whole number of frames, got {delta}")
    result = evaluate(t_est, t_ref, align=align, max_dt=max_dt,
                      delta=int(delta) if delta_unit == "frames" else delta, delta_unit=delta_unit, offset=offset,
                      align_frames=align_frames, all_pairs=all_pairs, delta_tol=delta_tol, pairs_from=pairs_from,
                      t_start=t_start, t_end=t_end, kitti=kitti, segments=segment_lengths)
    if plot_path is not None:
        from posekit.plot import plot_evaluation

        plot_evaluation(result, t_ref, plot_path, labels=(Path(est).name, Path(ref).name),
                        **figure_kwargs(format_of(ref, ref_format), evaluation=True))
    d = result.to_dict()
    matched = len(set(result.ape.association.est_index.tolist()))
    d.update(estimate=est, reference=ref, estimate_topic=meta.get("est_topic") or meta.get("topic"),
             reference_topic=meta.get("ref_topic") or meta.get("topic"), estimate_poses=len(t_est),
             reference_poses=len(t_ref), estimate_matched=matched, estimate_unmatched=len(t_est) - matched,
             matched_by="frame index" if by_index else "time")
    if results_path is not None:
        from posekit.results import results_dict, save_results

        opts = {"align": align, "align_frames": align_frames, "max_dt": max_dt, "offset": offset, "delta": delta,
                "delta_unit": delta_unit, "all_pairs": all_pairs, "delta_tol": delta_tol, "pairs_from": pairs_from,
                "t_start": t_start, "t_end": t_end, "kitti": kitti, "segments": segment_lengths,
                "est_format": est_format, "ref_format": ref_format}
        keep = ("estimate_topic", "reference_topic", "estimate_poses", "reference_poses", "matched_by")
        save_results(results_dict(result, t_ref, estimate=est, reference=ref, label=label, options=opts,
                                  **{k: d[k] for k in keep}), results_path)
    if as_json:
        print_json(d)
    else:
        click.echo(_table(d))
        within = "frame by frame (no times)" if by_index else f"within --max-dt {max_dt:g} s"
        click.echo(f"{matched} of {len(t_est)} estimate poses matched a reference pose {within}; "
                   f"{len(t_est) - matched} without one (reference {ref}: {len(t_ref)} poses)")


def _frame_index_pairing(est: str, t_est: Any, ref: str, t_ref: Any, offset: float) -> bool:
    """True when both are KITTI poses without times (matched frame by frame, as evo's kitti mode: the same
    number of poses, no --offset); a KITTI file without times against a timed trajectory is refused."""
    from ._common import no_times_error

    if t_est.has_times and t_ref.has_times:
        return False
    if t_est.has_times or t_ref.has_times:
        path = ref if t_est.has_times else est
        raise no_times_error(path, "matching it with the timed " + ("estimate" if t_est.has_times else "reference")
                             + " needs times")
    if len(t_est) != len(t_ref):
        raise PosekitError(f"eval: without times EST and REF are matched frame by frame and need the same number "
                           f"of poses; {est} has {len(t_est)}, {ref} {len(t_ref)}; {times_hint()}")
    if offset != 0:
        raise PosekitError(f"--offset: {est} and {ref} have no times to offset; {times_hint()}")
    return True


for _cmd in (estimate, interpolate, convert, eval_cmd):
    _cmd.help = (_cmd.help or "").replace("{batch}", BATCH_HELP)


# ---------------------------------------------------------------------------------------------- plot
@click.command("plot")
@click.argument("trajs", metavar="TRAJ...", nargs=-1, required=True, type=str)
@click.option("-o", "--output", "out", required=True, help="Figure to write: .png, .pdf or .svg.")
@click.option("--labels", multiple=True, help="Legend labels, comma-separated or repeated (default: file names).")
@click.option("--axes-every", type=int, default=None, help="Draw camera axes every N frames (default: ~20 along).")
@click.option("--from", "from_fmt", type=_FMT, default=None, help="Format of the inputs (default: detect).")
@click.option("--ref", "ref_path", type=str, default=None,
              help="A reference: then the one TRAJ is drawn coloured by its APE against it, with the errors "
                   "(the figure of eval --plot).")
@click.option("--ref-format", type=_FMT, default=None, help="Format of --ref (default: detect).")
@click.option("--align", type=click.Choice(names(EvalAlign)), default="none", show_default=True,
              help="With --ref: alignment of TRAJ onto it before the errors.")
@click.option("--max-dt", type=float, default=0.01, show_default=True,
              help="With --ref: timestamp association tolerance, s.")
@figure_options
@read_options()
def plot(trajs: tuple[str, ...], out: str, labels: tuple[str, ...], axes_every: int | None,
         from_fmt: str | None, ref_path: str | None, ref_format: str | None, align: str, max_dt: float) -> None:
    """Plot trajectories: the path (3D, or --plot-mode xy|xz|yz) with camera axes, the angle to the first
    frame, x/y/z, roll/pitch/yaw about the world's up axis (--up), speed and angular speed; as .png, .pdf or
    .svg by the extension of -o. With --ref REF: the one TRAJ coloured by its APE against REF (dashed), with
    the errors over --error-axis, as eval --plot draws it.

    \b
    Example:
      posekit plot raw.tum smooth.tum groundtruth.tum -o paths.png --labels raw,smoothed,truth
      posekit plot est.kitti --plot-mode xz -o path.pdf
      posekit plot est.tum --ref groundtruth.tum --align se3 --error-axis distance -o errors.pdf
    """
    from posekit.plot import plot_evaluation, plot_trajectories

    names_ = [s for item in labels for s in item.split(",")] if labels else [Path(t).name for t in trajs]
    if len(names_) != len(trajs):
        raise PosekitError(f"--labels: {len(names_)} labels for {len(trajs)} trajectories")
    if len(set(names_)) != len(names_):
        raise PosekitError(f"--labels: labels must be distinct, got {names_}")
    if sum(t == "-" for t in trajs) + (ref_path == "-") > 1:
        raise PosekitError("plot: only one TRAJ can be read from stdin")
    if axes_every is not None and axes_every < 1:
        raise PosekitError(f"--axes-every: expected a whole number ≥ 1, got {axes_every}")
    check_not_input(out, list(trajs) + ([ref_path] if ref_path else []))
    check_figure(out, "-o")
    if ref_path is None:
        for flag, given in (("--ref-format", ref_format), ("--align", align != "none")):
            if given:
                raise PosekitError(f"{flag}: for a figure against a reference; give --ref REF too")
        kw = figure_kwargs(format_of(trajs[0], from_fmt))
        # without times (KITTI) the plots run over the frame index, which plot_trajectories says on its axes
        data = {name: read_input(t, from_fmt, needs_times=False) for name, t in zip(names_, trajs, strict=True)}
        if axes_every is not None:
            kw["axes_every"] = axes_every
        plot_trajectories(data, out, **kw)
        return
    if len(trajs) != 1:
        raise PosekitError(f"--ref: draws one TRAJ against the reference, got {len(trajs)}")
    if axes_every is not None:
        raise PosekitError("--axes-every: the figure against a reference draws no camera axes; leave it out")
    from posekit.evaluate import evaluate

    kw = figure_kwargs(format_of(ref_path, ref_format), evaluation=True)
    t_est = read_input(trajs[0], from_fmt, needs_times=False)
    t_ref = read_input(ref_path, ref_format, needs_times=False)
    _frame_index_pairing(trajs[0], t_est, ref_path, t_ref, 0.0)
    result = evaluate(t_est, t_ref, align=align, max_dt=max_dt)
    plot_evaluation(result, t_ref, out, labels=(names_[0], Path(ref_path).name), **kw)

"""The ``smooth``, ``average`` and ``demo`` commands.

A thin layer over :func:`posekit.smooth.smooth`, :func:`posekit.average.average_poses` and the pipeline
(:func:`posekit.synth.render_scene` → :func:`posekit.estimate.from_scene` → smooth → :func:`posekit.evaluate.evaluate`
→ :func:`posekit.plot.plot_trajectories`). Heavy modules load inside the command bodies.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import click

from posekit.choices import SMOOTH_LOSSES, SmoothLoss, names
from posekit.errors import PosekitError

from ._common import FORMAT_CHOICES, check_not_input, json_option, print_json, quiet_option, read_input, write_output

_FMT = click.Choice(FORMAT_CHOICES, case_sensitive=False)
_SMOOTH_METHODS = ("spline", "window", "squad")
_AVERAGE_METHODS = ("markley", "chordal", "geodesic", "median", "robust")


def _stdout_clash(out: str, as_json: bool) -> None:
    if out == "-" and as_json:
        raise PosekitError("-o -: the trajectory and --json cannot both go to stdout; write the trajectory to a file")


def _positive(value: float | None, name: str, what: str) -> None:
    if value is not None and not (math.isfinite(value) and value > 0):
        raise PosekitError(f"{name}: expected {what}, got {value}")


# ---------------------------------------------------------------------------------------------- smooth
@click.command("smooth")
@click.argument("inp", metavar="IN", type=str)
@click.option("-o", "--output", "out", required=True, help="Trajectory file to write (- = stdout); format from OUT.")
@click.option("--method", type=click.Choice(_SMOOTH_METHODS), default="spline", show_default=True,
              help="Robust penalised spline, robust windowed average, or robust keys joined by SQUAD.")
@click.option("--strength", type=float, default=None,
              help="Time constant in seconds (larger is smoother). Default: chosen from the data (GCV).")
@click.option("--fps", type=float, default=None, help="Resample the smoothed path at this frame rate.")
@click.option("--loss", type=click.Choice(names(SmoothLoss)), default=None,
              help="Robust loss against outlier frames (l2: none). Default: the method's own ("
              + ", ".join(f"{m.value}: {losses[0].value}" for m, losses in SMOOTH_LOSSES.items()) + ").")
@click.option("--plot", "plot_path", type=str, default=None, help="Also save a PNG overlaying raw and smoothed.")
@click.option("--from", "from_fmt", type=_FMT, default=None, help="Input format (default: detect; - is TUM).")
@click.option("--to", "to_fmt", type=_FMT, default=None, help="Output format (default: from OUT's extension).")
@json_option
@quiet_option
def smooth(
    inp: str, out: str, method: str, strength: float | None, fps: float | None, loss: str | None, plot_path: str | None,
    from_fmt: str | None, to_fmt: str | None, as_json: bool, quiet: bool,
) -> None:
    """Smooth a jittery trajectory into a camera path (robust to outlier frames, self-tuning).

    Reads any format the CLI reads (a .json from `posekit estimate` carries per-frame covariances, which
    weight the fit); writes the format of OUT, keeping the input timestamps unless --fps is given.

    \b
    Example:
      posekit smooth est.json -o smooth.tum --plot smooth.png --json
      posekit smooth est.tum -o smooth.tum --method squad --strength 0.3
      posekit eval smooth.tum groundtruth.tum

    \b
    --json prints one object: {"method", "frames", "strength_s", "strength_position_s" (null: a constant
    pose fitted best, i.e. a static camera), "outliers": [frame indices], "roughness_before" /
    "roughness_after": {"rotation_rad_s2", "position_s2"} (RMS accelerations), "noise_rotation_deg",
    "noise_position", "covariance_scale" ({"rotation", "position"}: residuals over the input covariance's
    standard deviations, or null without one), "iterations", "converged", "input", "output"}.
    """
    from posekit.smooth import smooth as smooth_api

    _stdout_clash(out, as_json)
    _positive(strength, "--strength", "a positive number of seconds")
    _positive(fps, "--fps", "a positive frame rate")
    check_not_input(out, [inp])
    if plot_path is not None:
        check_not_input(plot_path, [inp])
        if out != "-" and Path(plot_path).resolve() == Path(out).resolve():
            raise PosekitError(f"--plot: {plot_path} is the same file as the output")
    traj = read_input(inp, from_fmt)
    result = smooth_api(traj, method=method, strength=strength, loss=loss, fps=fps)
    write_output(out, result.trajectory, to_fmt, inputs=[inp])
    if plot_path is not None:
        from posekit.plot import plot_trajectories

        plot_trajectories({"raw": traj, "smoothed": result.trajectory}, plot_path, title=f"posekit smooth ({method})")
    if as_json:
        d = result.to_dict()
        d.update(input=inp, output=out)
        print_json(d)
    elif not quiet and out != "-":
        click.echo(_summary(result, out), err=True)


def _seconds(x: float) -> str:
    return "constant" if math.isinf(x) else f"{x:.3g} s"


def _summary(result: Any, out: str) -> str:
    rb, ra = result.roughness_before, result.roughness_after
    return (
        f"wrote {out} ({len(result.trajectory)} frames, {result.method}, strength {_seconds(result.strength)} / "
        f"{_seconds(result.strength_position)}, {len(result.outliers)} outlier frame(s)); "
        f"RMS angular acceleration {rb.rotation:.3g} -> {ra.rotation:.3g} rad/s²"
    )


# ---------------------------------------------------------------------------------------------- average
def _match(trajs: list[Any], tolerance: float) -> tuple[Any, Any, Any]:
    """Group the frames of several trajectories by time: returns times ``(G,)``, member index ``(G, M)`` into each
    input (−1: absent) and the number of members per group. Frames join a group while they are within
    ``tolerance`` of its first frame and no input appears twice in it."""
    import numpy as np

    t_all = np.concatenate([tr.timestamps for tr in trajs])
    src = np.concatenate([np.full(len(tr), k) for k, tr in enumerate(trajs)])
    idx = np.concatenate([np.arange(len(tr)) for tr in trajs])
    order = np.lexsort((src, t_all))
    t_all, src, idx = t_all[order], src[order], idx[order]
    groups: list[dict[int, int]] = []
    times: list[list[float]] = []
    start = -math.inf
    for tt, s, i in zip(t_all.tolist(), src.tolist(), idx.tolist(), strict=True):
        if groups and tt - start <= tolerance and s not in groups[-1]:
            groups[-1][s] = i
            times[-1].append(tt)
        else:
            groups.append({s: i})
            times.append([tt])
            start = tt
    member = np.full((len(groups), len(trajs)), -1, dtype=np.int64)
    for g, grp in enumerate(groups):
        for s, i in grp.items():
            member[g, s] = i
    return np.array([sum(v) / len(v) for v in times]), member, (member >= 0).sum(axis=1)


@click.command("average")
@click.argument("inputs", metavar="IN...", nargs=-1, required=True, type=str)
@click.option("-o", "--output", "out", required=True, help="Trajectory file to write (- = stdout); format from OUT.")
@click.option("--method", type=click.Choice(_AVERAGE_METHODS), default="markley", show_default=True,
              help="Rotation average (positions: mean, or geometric median / robust mean for median / robust).")
@click.option("--loss", type=click.Choice(("cauchy", "huber")), default=None,
              help="Robust loss of --method robust (default: cauchy, which a coherent cluster of outliers does not "
                   "pull; huber is pulled by about the noise).")
@click.option("--tolerance", type=float, default=0.01, show_default=True,
              help="Frames of different inputs within this many seconds are the same frame.")
@click.option("--require-all", is_flag=True, help="Keep only the frames that every input has.")
@click.option("--from", "from_fmt", type=_FMT, default=None, help="Format of the inputs (default: detect).")
@click.option("--to", "to_fmt", type=_FMT, default=None, help="Output format (default: from OUT's extension).")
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
    import numpy as np

    from posekit import quat as Q
    from posekit.average import DEFAULT_LOSS, average_poses
    from posekit.pose import Pose
    from posekit.trajectory import Trajectory

    _stdout_clash(out, as_json)
    _positive(tolerance, "--tolerance", "a positive number of seconds")
    if loss is not None and method != "robust":
        raise PosekitError(f"average: --loss applies to --method robust, not --method {method}")
    loss = (loss or DEFAULT_LOSS) if method == "robust" else None
    if sum(p == "-" for p in inputs) > 1:
        raise PosekitError("average: only one IN can be read from stdin")
    check_not_input(out, list(inputs))
    trajs = [read_input(p, from_fmt) for p in inputs]
    for p, tr in zip(inputs, trajs, strict=True):
        if len(tr) == 0:
            raise PosekitError(f"{p}: has no frames")
    times, member, count = _match(trajs, tolerance)
    keep = count == len(trajs) if require_all else count > 0
    if not keep.any():
        raise PosekitError(f"average: no frame is in all {len(trajs)} inputs within --tolerance {tolerance} s")
    times, member = times[keep], member[keep]
    if not np.all(np.diff(times) > 0):
        raise PosekitError(f"average: frames collide in time at --tolerance {tolerance} s; use a smaller tolerance")
    G, M = member.shape
    quats = np.tile(Q.identity(), (G, M, 1))
    pos = np.zeros((G, M, 3))
    for k, tr in enumerate(trajs):
        have = member[:, k] >= 0
        quats[have, k] = tr.quats[member[have, k]]
        pos[have, k] = tr.positions[member[have, k]]
    weights = (member >= 0).astype(np.float64)
    kw: dict[str, Any] = {} if loss is None else {"loss": loss}
    mean = average_poses(Pose(quats, pos), weights=weights, method=method, axis=1, **kw)
    result = Trajectory(times, mean)
    write_output(out, result, to_fmt, inputs=list(inputs))
    if as_json:
        print_json({
            "method": method, "loss": loss, "inputs": list(inputs), "frames": len(result),
            "frames_in_all": int((count[keep] == len(trajs)).sum()),
            "members": [int((member[:, k] >= 0).sum()) for k in range(M)], "output": out,
        })
    elif not quiet and out != "-":
        click.echo(f"wrote {out} ({len(result)} frames averaged from {len(trajs)} inputs, {method})", err=True)


# ---------------------------------------------------------------------------------------------- demo
# The demo's scene, embedded so that an installed posekit needs no data files; the same spec is committed as
# synthetic_data/charuco_demo.json (a test keeps the two equal). It is noisier than synthetic_data/charuco_default.json,
# whose per-frame poses are already accurate to about 0.01 degrees (too accurate for smoothing to show a gain).
DEMO_SCENE: dict[str, Any] = {
    "name": "charuco_demo",
    "description": (
        "posekit demo's scene: the default 8x6 ChArUco board at about 0.7 m on a slow orbit, 120 frames at 30 fps "
        "with jittered timestamps, a noisy sensor and slight blur, so that per-frame poses carry jitter (about "
        "0.1 deg) for smoothing to remove."
    ),
    "seed": 3,
    "camera": {"width": 640, "height": 480, "fx": 560.0, "fy": 560.0, "cx": 319.5, "cy": 239.5,
               "dist": [0, 0, 0, 0, 0]},
    "target": {"type": "charuco", "squares_x": 8, "squares_y": 6, "square_length": 0.035, "marker_length": 0.026,
               "dictionary": "DICT_5X5_100"},
    "motion": {"type": "orbit", "frames": 120, "fps": 30.0, "timestamp_jitter": 0.003,
               "distance": {"start": 0.7, "amplitude": 0.05, "cycles": 0.5},
               "tilt_deg": {"start": 25.0, "amplitude": 6.0, "cycles": 0.7},
               "azimuth_deg": [-20.0, 40.0],
               "roll_deg": {"start": 0.0, "amplitude": 6.0, "cycles": 0.6}},
    "render": {"supersample": 2, "background": 0.45, "px_per_square": 64},
    "degradations": {"noise_sigma": 8.0, "blur_sigma": [0.3, 1.0], "gain": [0.9, 1.1], "offset": [-0.03, 0.03]},
}


def _demo_table(raw: dict[str, Any], smoothed: dict[str, Any]) -> list[list[Any]]:
    rows = []
    for label, key, scale, unit in (("rotation", "rot_deg", 1.0, "deg"), ("position", "trans_m", 1000.0, "mm")):
        for stat in ("rmse", "max"):
            a = raw["ape"][key][stat] * scale
            b = smoothed["ape"][key][stat] * scale
            name = f"{label} {stat.upper() if stat == 'rmse' else stat} ({unit})"
            rows.append([name, a, b, a / b if b > 0 else None])
    return rows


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
    from posekit.estimate import from_scene
    from posekit.evaluate import evaluate
    from posekit.io import read_trajectory, write_trajectory
    from posekit.plot import plot_errors, plot_trajectories
    from posekit.smooth import smooth as smooth_api
    from posekit.synth import render_scene

    from ._common import progress_hook

    t0 = time.perf_counter()
    root = Path(out_dir)
    if root.exists() and not root.is_dir():
        raise PosekitError(f"{out_dir}: exists and is not a folder")
    root.mkdir(parents=True, exist_ok=True)
    scene = render_scene(DEMO_SCENE, root / "scene", progress=progress_hook("render", quiet or as_json))
    est = from_scene(scene, method="charuco", progress=progress_hook("estimate", quiet or as_json))
    raw = est.trajectory
    if raw is None or len(raw) < 3:
        raise PosekitError(f"demo: only {est.n_estimated} frames were estimated; nothing to smooth")
    result = smooth_api(raw)
    truth = read_trajectory(scene / "groundtruth.tum")
    files = {
        "scene": str(scene),
        "groundtruth": str(scene / "groundtruth.tum"),
        "estimate": str(root / "estimate.json"),
        "smoothed": str(root / "smoothed.json"),
        "plot": str(root / "trajectories.png"),
        "errors_raw": str(root / "errors_raw.png"),
        "errors_smoothed": str(root / "errors_smoothed.png"),
    }
    write_trajectory(files["estimate"], raw)
    write_trajectory(files["smoothed"], result.trajectory)
    ev_raw = evaluate(raw, truth)
    ev_smooth = evaluate(result.trajectory, truth)
    plot_trajectories({"raw": raw, "smoothed": result.trajectory, "ground truth": truth}, files["plot"],
                      title="posekit demo: raw vs smoothed vs ground truth")
    plot_errors(ev_raw, files["errors_raw"], title="raw estimate vs ground truth")
    plot_errors(ev_smooth, files["errors_smoothed"], title="smoothed vs ground truth")
    d_raw, d_smooth = ev_raw.to_dict(), ev_smooth.to_dict()
    rows = _demo_table(d_raw, d_smooth)
    seconds = time.perf_counter() - t0
    if as_json:
        print_json({
            "frames": len(truth), "estimated": len(raw), "strength_s": result.to_dict()["strength_s"],
            "outliers": [int(i) for i in result.outliers], "raw": d_raw, "smoothed": d_smooth,
            "gain": {"rotation_rmse": rows[0][3], "position_rmse": rows[2][3]}, "files": files,
            "seconds": round(seconds, 2),
        })
        return
    lines = [
        f"posekit demo: {len(raw)} of {len(truth)} frames estimated (ChArUco), smoothed with the robust spline "
        f"(strength {_seconds(result.strength)} rotation, {_seconds(result.strength_position)} position, "
        f"{len(result.outliers)} outlier frame(s))",
        "",
        f"{'error vs ground truth':26}{'raw':>12}{'smoothed':>12}{'gain':>8}",
    ]
    for label, a, b, g in rows:
        lines.append(f"{label:26}{a:12.4f}{b:12.4f}" + (f"{g:7.1f}x" if g is not None else f"{'-':>8}"))
    lines += ["", "files:"] + [f"  {k:16}{v}" for k, v in files.items()] + ["", f"done in {seconds:.1f} s"]
    click.echo("\n".join(lines))

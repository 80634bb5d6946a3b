"""Matplotlib figures of trajectories and of evaluation errors, saved to PNG (Agg, no display needed).

matplotlib is imported inside the functions, so ``import posekit.plot`` is cheap. Figures are built on a
``matplotlib.figure.Figure`` with the Agg canvas (no pyplot state) and written atomically.
"""

from __future__ import annotations

import io as _io
import os
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import quat as Q
from .errors import PosekitError
from .trajectory import Trajectory, TrajectoryView, as_trajectory

__all__ = ["plot_trajectories", "plot_errors", "orientation_series"]


def orientation_series(trajectory: Trajectory) -> dict[str, np.ndarray]:
    """Per-frame orientation figures of ``world_from_cam`` (degrees, degrees per second).

    Returns a dict of
        ``"t"`` ``(N,)`` s; ``"roll"``, ``"pitch"``, ``"yaw"`` ``(N,)`` degrees, the intrinsic ``ZYX`` Euler
        angles (``R = Rz(yaw) Ry(pitch) Rx(roll)``), each wrapped to (−180°, 180°]; ``"angle_to_first"`` ``(N,)``
        degrees, ``angle(q_0* ⊗ q_i)``; ``"t_mid"`` ``(N-1,)`` s and ``"angular_speed"`` ``(N-1,)`` deg/s,
        ``angle(q_i* ⊗ q_{i+1}) / (t_{i+1} − t_i)``.
    """
    q = trajectory.quats
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", Q.GimbalLockWarning)
        ypr = Q.to_euler(q, "ZYX")
    ypr = np.rad2deg(ypr)
    ypr = np.where(ypr <= -180.0, ypr + 360.0, ypr)  # (−180, 180]: files plotted together share one range
    t = trajectory.timestamps
    out = {
        "t": t,
        "yaw": ypr[:, 0],
        "pitch": ypr[:, 1],
        "roll": ypr[:, 2],
        "angle_to_first": np.rad2deg(Q.angle_between(q[:1], q)),
    }
    if len(t) > 1:
        out["t_mid"] = 0.5 * (t[1:] + t[:-1])
        out["angular_speed"] = np.rad2deg(Q.angle_between(q[:-1], q[1:])) / np.diff(t)
    else:
        out["t_mid"] = np.empty(0)
        out["angular_speed"] = np.empty(0)
    return out


def _as_dict(trajectories: Any) -> dict[str, Trajectory]:
    if isinstance(trajectories, (Trajectory, TrajectoryView)):
        trajectories = [trajectories]
    if isinstance(trajectories, Mapping):
        items = [(str(k), v) for k, v in trajectories.items()]
    elif isinstance(trajectories, Sequence):
        items = [(f"trajectory {i}", v) for i, v in enumerate(trajectories)]
    else:
        raise PosekitError(
            f"trajectories: expected a dict of label -> Trajectory or a list of them, got {type(trajectories).__name__}"
        )
    if not items:
        raise PosekitError("trajectories: nothing to plot")
    return {label: as_trajectory(v, f"trajectories[{label!r}]") for label, v in items}


def _save(fig: Any, path: str | os.PathLike[str]) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from .io._common import atomic_write_bytes

    FigureCanvasAgg(fig)
    buf = _io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return atomic_write_bytes(path, buf.getvalue())


def _check_path(path: Any) -> Path:
    p = Path(path)
    if p.is_dir():
        raise PosekitError(f"{p}: is a folder, expected a PNG file path")
    return p


def t0_of(data: Mapping[str, Trajectory]) -> float:
    """The first stamp the time axes count from (0 when some trajectory has no times)."""
    timed = all(t.has_times for t in data.values())
    return min(float(t.timestamps[0]) for t in data.values() if len(t)) if timed else 0.0


def _strength_panel(ax: Any, strengths: tuple[np.ndarray, np.ndarray], t0: float) -> None:
    t, per = np.asarray(strengths[0], dtype=np.float64), np.asarray(strengths[1], dtype=np.float64)
    if per.ndim != 2 or per.shape != (len(t), 2):
        raise PosekitError(f"strengths: expected times (N,) and strengths (N, 2), got {t.shape} and {per.shape}")
    finite = per[np.isfinite(per)]
    top = float(finite.max()) * 2.0 if finite.size else 1.0
    for k, name in enumerate(("rotation", "position")):
        ax.plot(t - t0, np.where(np.isfinite(per[:, k]), per[:, k], top), label=name)
    ax.set_yscale("log")
    ax.set_title("smoothing strength per frame (time constant; top: constant)")
    ax.set_ylabel("s")
    ax.set_xlabel("t [s]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")


def plot_trajectories(
    trajectories: Mapping[str, Trajectory] | Sequence[Trajectory] | Trajectory,
    path: str | os.PathLike[str],
    *,
    axes_every: int | None = None,
    axes_length: float | None = None,
    title: str | None = None,
    strengths: tuple[np.ndarray, np.ndarray] | None = None,
) -> Path:
    """Save a PNG of one or more trajectories overlaid.

    Panels: the 3D path of the camera centres with the camera axes (x red, y green, z blue, i.e. the columns
    of ``R`` of ``world_from_cam``) drawn every ``axes_every`` frames (default: about 20 along the path) with
    length ``axes_length`` (default: 5% of the largest path extent); roll / pitch / yaw over time; the angle to
    the first frame; the angular speed (see :func:`orientation_series`). A legend names the trajectories
    when there are several. With ``strengths`` ``(t (N,), per_frame (N, 2))`` (a smoothing strength per frame:
    rotation, position, seconds, as :attr:`posekit.smooth.SmoothResult.strength_per_frame`), a last panel draws
    them over time (log scale; an infinite strength, a constant fitted best, is drawn at the top).

    Args:
        trajectories: ``{label: Trajectory}``, a list of them (labelled ``trajectory 0``, ...) or one.
        path: PNG file to write (atomically).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    data = _as_dict(trajectories)
    p = _check_path(path)
    if axes_every is not None and (int(axes_every) != axes_every or axes_every < 1):
        raise PosekitError(f"axes_every: expected a whole number ≥ 1, got {axes_every!r}")
    all_pos = np.concatenate([t.positions for t in data.values()])
    extent = float(np.max(np.ptp(all_pos, axis=0))) if len(all_pos) > 1 else 1.0
    length = axes_length if axes_length is not None else 0.05 * (extent if extent > 0 else 1.0)

    rows = 2 if strengths is None else 3
    fig = Figure(figsize=(14, 9 if rows == 2 else 12))
    ax3 = fig.add_subplot(rows, 2, 1, projection="3d")
    ax_euler = fig.add_subplot(rows, 2, 2)
    ax_first = fig.add_subplot(rows, 2, 3)
    ax_speed = fig.add_subplot(rows, 2, 4)
    if strengths is not None:
        _strength_panel(fig.add_subplot(rows, 1, 3), strengths, t0_of(data))
    colors = [f"C{i % 10}" for i in range(len(data))]
    styles = ["-", "--", ":", "-."]
    # the time axis counts seconds from the earliest first stamp (1.3e9-s Unix times would print as an offset);
    # trajectories without times (KITTI without a times file) are drawn against their frame index
    timed = all(t.has_times for t in data.values())
    t0 = t0_of(data)
    xlabel = "t [s]" if timed else "frame"
    for k, (label, traj) in enumerate(data.items()):
        c = colors[k]
        pos = traj.positions
        ax3.plot(pos[:, 0], pos[:, 1], pos[:, 2], color=c, label=label)
        step = int(axes_every) if axes_every is not None else max(1, len(traj) // 20)
        idx = np.arange(0, len(traj), step)
        R = traj.world_from_cam[idx].rotation_matrix
        for axis, axis_color in enumerate(("r", "g", "b")):
            tips = pos[idx] + length * R[:, :, axis]
            ax3.add_collection3d(Line3DCollection(np.stack([pos[idx], tips], axis=1), colors=axis_color,
                                                  linewidths=0.8, alpha=0.7))
        ser = orientation_series(traj if timed else traj.replace(timestamps=np.arange(len(traj), dtype=float)))
        for j, name in enumerate(("roll", "pitch", "yaw")):
            ax_euler.plot(ser["t"] - t0, ser[name], color=c, linestyle=styles[j % 4],
                          label=f"{label} {name}" if len(data) > 1 else name)
        ax_first.plot(ser["t"] - t0, ser["angle_to_first"], color=c, label=label)
        ax_speed.plot(ser["t_mid"] - t0, ser["angular_speed"], color=c, label=label)
    centre = 0.5 * (all_pos.min(axis=0) + all_pos.max(axis=0))
    half = 0.5 * (extent if extent > 0 else 1.0) + length
    ax3.set_xlim(centre[0] - half, centre[0] + half)
    ax3.set_ylim(centre[1] - half, centre[1] + half)
    ax3.set_zlim(centre[2] - half, centre[2] + half)
    ax3.set_box_aspect((1, 1, 1))  # equal scale on the three axes, so the camera axes look orthogonal
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.set_title("camera centres and axes (x r, y g, z b)")
    ax_euler.set_title("roll / pitch / yaw (intrinsic ZYX, wrapped to ±180°)")
    ax_euler.set_ylim(-185, 185)
    ax_euler.set_ylabel("deg")
    ax_first.set_title("angle to first frame")
    ax_first.set_ylabel("deg")
    ax_speed.set_title("angular speed")
    ax_speed.set_ylabel("deg/s" if timed else "deg/frame")
    for ax in (ax_euler, ax_first, ax_speed):
        ax.set_xlabel(xlabel if timed else "frame")
        if timed:
            ax.set_xlabel(f"t [s] from {t0:.9g}" if abs(t0) >= 1e4 else xlabel)
        ax.grid(True, alpha=0.3)
    ax_euler.legend(fontsize="small", ncol=max(1, len(data)))
    if len(data) > 1:
        ax3.legend(fontsize="small")
        ax_first.legend(fontsize="small")
        ax_speed.legend(fontsize="small")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, p)


def plot_errors(eval_result: Any, path: str | os.PathLike[str], *, title: str | None = None) -> Path:
    """Save a PNG of an :class:`~posekit.evaluate.EvalResult`: APE and RPE, rotation (deg) and translation (m),
    over the estimate's time, each with its RMSE as a dashed line. Returns ``path`` as a Path."""
    from matplotlib.figure import Figure

    if not (hasattr(eval_result, "ape") and hasattr(eval_result, "rpe")):
        raise PosekitError(f"eval_result: expected a posekit.evaluate.EvalResult, got {type(eval_result).__name__}")
    p = _check_path(path)
    fig = Figure(figsize=(12, 7))
    panels = [
        (eval_result.ape, "rot_deg", "APE rotation", "deg"),
        (eval_result.ape, "trans_m", "APE translation", "m"),
        (eval_result.rpe, "rot_deg", "RPE rotation", "deg"),
        (eval_result.rpe, "trans_m", "RPE translation", "m"),
    ]
    t0 = float(eval_result.ape.timestamps[0]) if len(eval_result.ape.timestamps) else 0.0  # seconds from here
    for k, (res, key, name, unit) in enumerate(panels):
        ax = fig.add_subplot(2, 2, k + 1)
        e = getattr(res, key)
        ax.plot(res.timestamps - t0, e, color=f"C{k}", linewidth=1)
        rmse = float(np.sqrt(np.mean(e * e)))
        ax.axhline(rmse, color="k", linestyle="--", linewidth=0.8, label=f"rmse {rmse:.4g} {unit}")
        ax.set_title(name)
        ax.set_xlabel(f"t [s] from {t0:.9g}" if abs(t0) >= 1e4 else "t [s]")
        ax.set_ylabel(unit)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    fig.suptitle(title or f"{eval_result.pairs} pairs, align {eval_result.align}")
    fig.tight_layout()
    return _save(fig, p)

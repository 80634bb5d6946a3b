"""Matplotlib figures of trajectories and of evaluation errors, for the screen and for a paper.

matplotlib is imported inside the functions, so ``import posekit.plot`` is cheap. Figures are built on a
``matplotlib.figure.Figure`` (no pyplot state) with a constrained layout, fonts of 9-11 pt and TrueType fonts in
PDFs, and written atomically as PNG, PDF or SVG, chosen by the file's extension (:data:`FIGURE_SUFFIXES`; any
other is an error). PDF and SVG carry no creation date, so the same figure gives the same bytes.

Conventions of the panels:

* **Path** (``mode``): ``"xyz"`` a 3D view with equal axes; ``"xy"``, ``"xz"``, ``"yz"`` the path projected on two
  world axes, equal scale. In :func:`plot_evaluation` the estimate (aligned) is coloured by its APE translation
  error with a colour bar (limits: the errors' min and max, or ``color_min`` / ``color_max`` / the
  ``color_percentile``-th percentile as the top; the bar shows an arrow where errors lie past a limit) and the
  reference is dashed.
* **Roll / pitch / yaw** are taken about the world's up axis ``up`` (one of :data:`UP_AXES`; default per format,
  :func:`default_up`: ``-y`` for KITTI and COLMAP, whose worlds are a camera's frame with y down; ``y`` for
  glTF; ``z`` otherwise), with ``A`` the rotation whose columns are the level frame's axes in world
  coordinates (:func:`up_frame`, ``z_level = up``), then intrinsic ``ZYX`` Euler angles of ``R_level = Aᵀ R A``
  (the body's axes relabelled as the world's), so that a turn about the up axis shows as yaw alone.
* **Speeds** are differences over at least ``min_dt`` seconds (:func:`speed_pairs`; default half the median
  frame spacing), so that two stamps 0.1 ms apart (the TUM RGB-D ground truth has them) cannot spike.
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

__all__ = [
    "plot_trajectories",
    "plot_errors",
    "plot_evaluation",
    "error_abscissa",
    "orientation_series",
    "speed_pairs",
    "up_frame",
    "default_up",
    "color_limits",
    "FIGURE_SUFFIXES",
    "UP_AXES",
    "PLOT_MODES",
    "ERROR_AXES",
]

#: The figure files written, chosen by the path's extension (case-insensitive).
FIGURE_SUFFIXES = (".png", ".pdf", ".svg")
#: The world axes a figure can take as up.
UP_AXES = ("x", "-x", "y", "-y", "z", "-z")
#: Path panels: three 2D projections and a 3D view.
PLOT_MODES = ("xy", "xz", "yz", "xyz")
#: What the error panels of :func:`plot_evaluation` run over.
ERROR_AXES = ("time", "index", "distance")
#: Up axes of formats' worlds: y down for a camera's frame (KITTI: the first camera's; COLMAP: its reconstruction,
#: as SfM leaves it), y up for glTF (its specification); every other format is taken as z up (TUM, EuRoC, ROS
#: REP 103, posekit JSON, nerfstudio).
DEFAULT_UP = {"kitti": "-y", "colmap": "-y", "gltf": "y"}
# columns of up_frame(): the level frame's x, y, z axes in world coordinates, right-handed, z = up
_UP_FRAMES = {
    "z": ((1, 0, 0), (0, 1, 0), (0, 0, 1)), "-z": ((1, 0, 0), (0, -1, 0), (0, 0, -1)),
    "y": ((0, 0, 1), (1, 0, 0), (0, 1, 0)), "-y": ((0, 0, 1), (-1, 0, 0), (0, -1, 0)),
    "x": ((0, 1, 0), (0, 0, 1), (1, 0, 0)), "-x": ((0, 1, 0), (0, 0, -1), (-1, 0, 0)),
}
_STYLE: Any = {
    "font.size": 10, "axes.titlesize": 10.5, "axes.labelsize": 10, "xtick.labelsize": 9, "ytick.labelsize": 9,
    "legend.fontsize": 8.5, "figure.titlesize": 12, "lines.linewidth": 1.2, "pdf.fonttype": 42, "ps.fonttype": 42,
    "svg.hashsalt": "posekit", "svg.fonttype": "none",
}


def default_up(format_name: str | None) -> str:
    """The up axis of a format's world (:data:`DEFAULT_UP`): ``"-y"`` for ``kitti`` and ``colmap`` (a camera's
    frame, y down), ``"y"`` for ``gltf``, else ``"z"``."""
    return DEFAULT_UP.get(str(format_name).lower(), "z") if format_name else "z"


def _check_up(up: Any) -> str:
    u = str(up).lower()
    if u not in UP_AXES:
        raise PosekitError(f"up: expected one of {', '.join(UP_AXES)}, got {up!r}")
    return u


def up_frame(up: str = "z") -> np.ndarray:
    """``(3, 3)`` rotation ``A = world_from_level``: its columns are the level frame's x, y, z axes in world
    coordinates, with z = ``up`` (``"-y"``: x = world z, y = −world x, z = −world y)."""
    return np.array(_UP_FRAMES[_check_up(up)], dtype=np.float64).T


def speed_pairs(timestamps: Any, min_dt: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs ``(i, j)`` for speeds over at least ``min_dt`` seconds: for each frame ``i``, ``j`` is the first
    frame with ``t_j − t_i ≥ min_dt`` (frames without one are left out).

    Args:
        timestamps: ``(N,)`` increasing seconds.
        min_dt: seconds, > 0; default half the median of the positive frame spacings (so ``j = i + 1`` on evenly
            spaced frames, and a frame 0.1 ms after its neighbour is stepped over).

    Returns:
        ``(i, j)``, two ``(K,)`` int arrays, ``j > i``.
    """
    t = np.asarray(timestamps, dtype=np.float64)
    if len(t) < 2:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    rel = t - t[0]
    if min_dt is None:
        steps = np.diff(rel)
        steps = steps[steps > 0]
        span = 0.5 * float(np.median(steps)) if steps.size else 1.0
    else:
        span = float(min_dt)
        if not (np.isfinite(span) and span > 0):
            raise PosekitError(f"min_dt: expected a positive number of seconds, got {min_dt!r}")
    j = np.searchsorted(rel, rel + span - 1e-9 * span, side="left")
    i = np.arange(len(t))
    ok = (j < len(t)) & (j > i)
    return i[ok], j[ok].astype(np.int64)


def color_limits(errors: Any, color_min: float | None = None, color_max: float | None = None,
                 color_percentile: float | None = None) -> tuple[float, float]:
    """``(low, high)`` of an error colour map: ``color_min`` (default: the smallest error) and ``color_max``
    (default: the ``color_percentile``-th percentile, 0-100, when given, else the largest error)."""
    e = np.asarray(errors, dtype=np.float64)
    e = e[np.isfinite(e)]
    if color_max is not None and color_percentile is not None:
        raise PosekitError("color_max and color_percentile: give one of them (both set the top of the colour map)")
    if color_percentile is not None and not 0 <= float(color_percentile) <= 100:
        raise PosekitError(f"color_percentile: expected a percentile in [0, 100], got {color_percentile!r}")
    lo = float(color_min) if color_min is not None else (float(e.min()) if e.size else 0.0)
    if color_max is not None:
        hi = float(color_max)
    elif color_percentile is not None:
        hi = float(np.percentile(e, float(color_percentile))) if e.size else 1.0
    else:
        hi = float(e.max()) if e.size else 1.0
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise PosekitError(f"colour limits: expected finite numbers, got {lo} and {hi}")
    if hi < lo:
        raise PosekitError(f"colour limits: the top {hi:g} is below the bottom {lo:g}")
    if hi == lo:
        hi = lo + (abs(lo) * 1e-6 or 1e-9)
    return lo, hi


def orientation_series(trajectory: Trajectory, up: str = "z", min_dt: float | None = None) -> dict[str, np.ndarray]:
    """Per-frame orientation figures of ``world_from_cam`` (degrees, degrees per second) and speeds.

    Returns a dict of
        ``"t"`` ``(N,)`` s; ``"roll"``, ``"pitch"``, ``"yaw"`` ``(N,)`` degrees, the intrinsic ``ZYX`` Euler
        angles of ``R_level = Aᵀ R A`` (``R_level = Rz(yaw) Ry(pitch) Rx(roll)``, ``A`` = :func:`up_frame` of
        ``up``: world and body axes relabelled alike, as a format's world and camera frames share one
        convention; ``up="z"``: of ``R`` itself; a KITTI camera at the start, ``R = I``, has all three 0 with
        ``up="-y"``, and a turn about the up axis adds to yaw alone), each wrapped to (−180°, 180°];
        ``"angle_to_first"`` ``(N,)``
        degrees, ``angle(q_0* ⊗ q_i)``; for the pairs ``(i, j)`` of :func:`speed_pairs` (``min_dt``; ``j = i + 1``
        on evenly spaced frames): ``"t_mid"`` ``(K,)`` s, ``(t_i + t_j) / 2``, ``"angular_speed"`` ``(K,)``
        deg/s, ``angle(q_i* ⊗ q_j) / (t_j − t_i)``, and ``"speed"`` ``(K,)`` m/s, ``‖c_j − c_i‖ / (t_j − t_i)``.
    """
    q = trajectory.quats
    if _check_up(up) != "z":
        q_a = Q.from_matrix(up_frame(up))
        q_level = Q.multiply(Q.multiply(Q.conjugate(q_a), q), q_a)
    else:
        q_level = q
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", Q.GimbalLockWarning)
        ypr = Q.to_euler(q_level, "ZYX")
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
    i, j = speed_pairs(t, min_dt)
    dt = t[j] - t[i]
    out["t_mid"] = 0.5 * (t[i] + t[j])
    out["angular_speed"] = np.rad2deg(Q.angle_between(q[i], q[j])) / dt if len(i) else np.empty(0)
    pos = trajectory.positions
    out["speed"] = np.linalg.norm(pos[j] - pos[i], axis=1) / dt if len(i) else np.empty(0)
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


def _save(fig: Any, path: str | os.PathLike[str], dpi: float = 100) -> Path:
    """Write ``fig`` to ``path`` atomically in the format of its extension (PNG, PDF or SVG)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from .io._common import atomic_write_bytes

    fmt = _figure_format(Path(path))
    FigureCanvasAgg(fig)
    buf = _io.BytesIO()
    metadata = {"png": {"Software": None}, "pdf": {"CreationDate": None, "Producer": None},
                "svg": {"Date": None}}[fmt]
    import matplotlib

    with matplotlib.rc_context(_STYLE):
        fig.savefig(buf, format=fmt, dpi=dpi, metadata=metadata)
    return atomic_write_bytes(path, buf.getvalue())


def _figure_format(p: Path) -> str:
    suffix = p.suffix.lower()
    if suffix not in FIGURE_SUFFIXES:
        raise PosekitError(f"{p}: unknown figure format {suffix or '(no extension)'!r}; expected a path ending in "
                           f"{', '.join(FIGURE_SUFFIXES[:-1])} or {FIGURE_SUFFIXES[-1]}")
    return suffix[1:]


def _check_path(path: Any) -> Path:
    p = Path(path)
    if p.is_dir():
        raise PosekitError(f"{p}: is a folder, expected a figure file path (.png, .pdf or .svg)")
    _figure_format(p)
    return p


def _check_dpi(dpi: Any) -> float:
    try:
        d = float(dpi)
    except (TypeError, ValueError):
        d = float("nan")
    if not (np.isfinite(d) and 10 <= d <= 2400):
        raise PosekitError(f"dpi: expected dots per inch in [10, 2400], got {dpi!r}")
    return d


def _check_mode(mode: Any) -> str:
    m = str(mode).lower()
    if m not in PLOT_MODES:
        raise PosekitError(f"mode: expected one of {', '.join(PLOT_MODES)}, got {mode!r}")
    return m


def _new_figure(figsize: tuple[float, float]) -> Any:
    import matplotlib
    from matplotlib.figure import Figure

    with matplotlib.rc_context(_STYLE):
        return Figure(figsize=figsize, layout="constrained")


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


_AXIS = {"x": 0, "y": 1, "z": 2}


def _style() -> Any:
    import matplotlib

    return matplotlib.rc_context(_STYLE)


def _path_axes(fig: Any, spec: Any, mode: str) -> Any:
    if mode == "xyz":
        return fig.add_subplot(spec, projection="3d")
    ax = fig.add_subplot(spec)
    ax.set_aspect("equal", adjustable="datalim")
    return ax


def _proj(mode: str, pts: np.ndarray) -> np.ndarray:
    """The coordinates a path panel draws: all three (``xyz``) or the two of a 2D mode."""
    return pts if mode == "xyz" else pts[..., [_AXIS[mode[0]], _AXIS[mode[1]]]]


def _draw_path(ax: Any, mode: str, pos: np.ndarray, **kw: Any) -> None:
    ax.plot(*_proj(mode, pos).T, **kw)


def _finish_path_axes(ax: Any, mode: str, all_pos: np.ndarray, pad: float = 0.0) -> None:
    """Equal scale on the axes, limits around every point drawn, labels."""
    if mode == "xyz":
        extent = float(np.max(np.ptp(all_pos, axis=0))) if len(all_pos) > 1 else 1.0
        centre = 0.5 * (all_pos.min(axis=0) + all_pos.max(axis=0))
        half = 0.5 * (extent if extent > 0 else 1.0) + pad
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(centre[2] - half, centre[2] + half)
        ax.set_box_aspect((1, 1, 1))  # equal scale on the three axes, so the camera axes look orthogonal
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]", labelpad=0)
        ax.tick_params(labelsize=8, pad=0)
        return
    p2 = _proj(mode, all_pos)
    ax.update_datalim(p2)
    ax.autoscale_view()
    ax.set_xlabel(f"{mode[0]} [m]")
    ax.set_ylabel(f"{mode[1]} [m]")
    ax.grid(True, alpha=0.3)


def _time_label(timed: bool, t0: float) -> str:
    if not timed:
        return "frame"
    return f"t [s] from {t0:.3f}" if abs(t0) >= 1e4 else "t [s]"


def _from_zero(*axes: Any) -> None:
    """Panels of magnitudes (errors, speeds, angles) start at 0 and print plain numbers (a constant 30 deg/s
    would otherwise get an axis of ``1e-11 + 3e1``)."""
    for ax in axes:
        top = float(ax.dataLim.y1)
        top = max(top * 1.08, ax.get_ylim()[1]) if np.isfinite(top) and top > 0 else 1.0
        ax.set_ylim(0, top)
        ax.ticklabel_format(axis="y", useOffset=False, style="plain")


def _broken(t: np.ndarray, deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """An angle series wrapped to ±180° with a gap (NaN) where it wraps, so no line crosses the panel."""
    if len(deg) < 2:
        return t, deg
    jump = np.flatnonzero(np.abs(np.diff(deg)) > 180.0) + 1
    return np.insert(np.asarray(t, dtype=np.float64), jump, np.nan), np.insert(deg, jump, np.nan)


def plot_trajectories(
    trajectories: Mapping[str, Trajectory] | Sequence[Trajectory] | Trajectory,
    path: str | os.PathLike[str],
    *,
    axes_every: int | None = None,
    axes_length: float | None = None,
    title: str | None = None,
    strengths: tuple[np.ndarray, np.ndarray] | None = None,
    mode: str = "xyz",
    up: str = "z",
    min_dt: float | None = None,
    dpi: float = 100,
) -> Path:
    """Save a figure of one or more trajectories overlaid (PNG, PDF or SVG by the extension of ``path``).

    Panels: the path of the camera centres (``mode``: ``"xyz"`` 3D, or the ``"xy"`` / ``"xz"`` / ``"yz"``
    projection) with the camera axes (x red, y green, z blue, i.e. the columns of ``R`` of ``world_from_cam``)
    drawn every ``axes_every`` frames (default: about 20 along the path) with length ``axes_length`` (default: 5%
    of the largest path extent); the angle to the first frame; x, y and z over time (m); roll / pitch / yaw about
    ``up``; the speed (m/s) and the angular speed (deg/s) over at least ``min_dt`` s (see
    :func:`orientation_series`). A legend names the trajectories when there are several. With ``strengths``
    ``(t (N,), per_frame (N, 2))`` (a smoothing strength per frame: rotation, position, seconds, as
    :attr:`posekit.smooth.SmoothResult.strength_per_frame`), a last panel draws them over time (log scale; an
    infinite strength, a constant fitted best, is drawn at the top). Trajectories without times (KITTI without a
    times file) are drawn over their frame index.

    Args:
        trajectories: ``{label: Trajectory}``, a list of them (labelled ``trajectory 0``, ...) or one.
        path: ``.png``, ``.pdf`` or ``.svg`` file to write (atomically); ``dpi`` for the PNG (default 100:
            1400 x 900 pixels, 1400 x 1200 with ``strengths``).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    with _style():
        return _plot_trajectories(trajectories, path, axes_every, axes_length, title, strengths, mode, up, min_dt,
                                  dpi)


def _plot_trajectories(trajectories: Any, path: Any, axes_every: int | None, axes_length: float | None,
                       title: str | None, strengths: Any, mode: str, up: str, min_dt: float | None,
                       dpi: float) -> Path:
    from matplotlib.collections import LineCollection
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    data = _as_dict(trajectories)
    p = _check_path(path)
    mode, up, dpi = _check_mode(mode), _check_up(up), _check_dpi(dpi)
    if axes_every is not None and (int(axes_every) != axes_every or axes_every < 1):
        raise PosekitError(f"axes_every: expected a whole number ≥ 1, got {axes_every!r}")
    all_pos = np.concatenate([t.positions for t in data.values()])
    extent = float(np.max(np.ptp(all_pos, axis=0))) if len(all_pos) > 1 else 1.0
    length = axes_length if axes_length is not None else 0.05 * (extent if extent > 0 else 1.0)

    rows = 3 if strengths is None else 4
    fig = _new_figure((14, 9 if strengths is None else 12))
    grid = fig.add_gridspec(rows, 3, height_ratios=[1, 1, 1] + ([0.9] if strengths is not None else []),
                            width_ratios=[1.25, 1, 1])
    ax_path = _path_axes(fig, grid[0:2, 0], mode)
    ax_first = fig.add_subplot(grid[2, 0])
    ax_xyz = [fig.add_subplot(grid[k, 1]) for k in range(3)]
    ax_euler = fig.add_subplot(grid[0, 2])
    ax_speed = fig.add_subplot(grid[1, 2])
    ax_rate = fig.add_subplot(grid[2, 2])
    if strengths is not None:
        _strength_panel(fig.add_subplot(grid[3, :]), strengths, t0_of(data))
    colors = [f"C{i % 10}" for i in range(len(data))]
    styles = ["-", "--", ":", "-."]
    # the time axis counts seconds from the earliest first stamp (1.3e9-s Unix times would print as an offset);
    # trajectories without times (KITTI without a times file) are drawn against their frame index
    timed = all(t.has_times for t in data.values())
    t0 = t0_of(data)
    several = len(data) > 1
    for k, (label, traj) in enumerate(data.items()):
        c = colors[k]
        pos = traj.positions
        _draw_path(ax_path, mode, pos, color=c, label=label)
        step = int(axes_every) if axes_every is not None else max(1, len(traj) // 20)
        idx = np.arange(0, len(traj), step)
        R = traj.world_from_cam[idx].rotation_matrix
        for axis, axis_color in enumerate(("r", "g", "b")):
            tips = pos[idx] + length * R[:, :, axis]
            segs = _proj(mode, np.stack([pos[idx], tips], axis=1))
            if mode == "xyz":
                ax_path.add_collection3d(Line3DCollection(segs, colors=axis_color, linewidths=0.8, alpha=0.7))
            else:
                ax_path.add_collection(LineCollection(list(segs), colors=axis_color, linewidths=0.8, alpha=0.7))
        ser = orientation_series(traj if timed else traj.replace(timestamps=np.arange(len(traj), dtype=float)),
                                 up=up, min_dt=min_dt)
        tt = ser["t"] - t0
        for j in range(3):
            ax_xyz[j].plot(tt, pos[:, j], color=c, label=label)
        for j, name in enumerate(("roll", "pitch", "yaw")):
            ax_euler.plot(*_broken(tt, ser[name]), color=c if several else f"C{j}",
                          linestyle=styles[j % 4] if several else "-", label=f"{label} {name}" if several else name)
        ax_first.plot(tt, ser["angle_to_first"], color=c, label=label)
        ax_speed.plot(ser["t_mid"] - t0, ser["speed"], color=c, label=label)
        ax_rate.plot(ser["t_mid"] - t0, ser["angular_speed"], color=c, label=label)
    around = np.concatenate([all_pos, all_pos + length, all_pos - length])  # room for the camera axes in 2D
    _finish_path_axes(ax_path, mode, around if mode != "xyz" else all_pos, pad=length)
    ax_path.set_title("camera centres and axes (x r, y g, z b)")
    per = "s" if timed else "frame"
    ax_euler.set_title(f"roll / pitch / yaw about {up} up (ZYX)")
    ax_euler.set_ylim(-185, 185)
    ax_euler.set_yticks([-180, -90, 0, 90, 180])
    ax_euler.set_ylabel("deg")
    ax_first.set_title("angle to first frame")
    ax_first.set_ylabel("deg")
    ax_speed.set_title("speed")
    ax_speed.set_ylabel(f"m/{per}")
    ax_rate.set_title("angular speed")
    ax_rate.set_ylabel(f"deg/{per}")
    for j, name in enumerate(("x", "y", "z")):
        ax_xyz[j].set_ylabel(f"{name} [m]")
    ax_xyz[0].set_title("position")
    xlabel = _time_label(timed, t0)
    for ax in (ax_euler, ax_first, ax_speed, ax_rate, *ax_xyz):
        ax.set_xlabel(xlabel)
        ax.grid(True, alpha=0.3)
    _from_zero(ax_first, ax_speed, ax_rate)
    ax_euler.legend(ncol=3 if not several else max(1, len(data)), loc="best", framealpha=0.8)
    if several:
        ax_path.legend(loc="best")
    if title:
        fig.suptitle(title)
    return _save(fig, p, dpi)


def plot_errors(eval_result: Any, path: str | os.PathLike[str], *, title: str | None = None, dpi: float = 100
                ) -> Path:
    """Save a figure (PNG, PDF or SVG by the extension) of an :class:`~posekit.evaluate.EvalResult`: APE and RPE,
    rotation (deg) and translation (m), over the estimate's time, each with its RMSE as a dashed line. Returns
    ``path`` as a Path. :func:`plot_evaluation` draws the paths, the error colour map and more."""
    if not (hasattr(eval_result, "ape") and hasattr(eval_result, "rpe")):
        raise PosekitError(f"eval_result: expected a posekit.evaluate.EvalResult, got {type(eval_result).__name__}")
    p = _check_path(path)
    dpi = _check_dpi(dpi)
    with _style():
        fig = _new_figure((12, 7))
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
            _rmse_line(ax, e, unit)
            ax.set_title(name)
            ax.set_xlabel(_time_label(True, t0))
            ax.set_ylabel(unit)
            ax.grid(True, alpha=0.3)
            _from_zero(ax)
        fig.suptitle(title or f"{eval_result.pairs} pairs, align {eval_result.align}")
        return _save(fig, p, dpi)


def _rmse_line(ax: Any, e: np.ndarray, unit: str) -> None:
    if len(e):
        rmse = float(np.sqrt(np.mean(np.asarray(e, dtype=np.float64) ** 2)))
        ax.axhline(rmse, color="k", linestyle="--", linewidth=0.8, label=f"rmse {rmse:.4g} {unit}")
        ax.legend(loc="upper right")


def _check_error_axis(error_axis: Any) -> str:
    a = str(error_axis).lower()
    if a not in ERROR_AXES:
        raise PosekitError(f"error_axis: expected one of {', '.join(ERROR_AXES)}, got {error_axis!r}")
    return a


def error_abscissa(eval_result: Any, reference: Trajectory, error_axis: str = "time"
                   ) -> tuple[np.ndarray, np.ndarray, str]:
    """What the error panels of :func:`plot_evaluation` run over: ``(x_ape (M,), x_rpe (K,), label)``.

    ``"time"``: the estimate's stamps of the pairs, seconds from the first stamp of either trajectory (the
    frame index when either has no times); ``"index"``: the associated pair ``0 .. M−1`` (an RPE pair ``(i, j)``
    at ``j``); ``"distance"``: metres of reference path (summed steps between its consecutive poses) from the
    first associated reference pose to each pair's reference pose (RPE: at ``j``).
    """
    axis = _check_error_axis(error_axis)
    ape, rpe = eval_result.ape, eval_result.rpe
    est = eval_result.alignment.trajectory
    ri = np.asarray(ape.association.ref_index)
    rpe_j = np.asarray(rpe.pairs)[:, 1] if len(rpe.pairs) else np.zeros(0, dtype=np.int64)
    timed = est.has_times and reference.has_times
    if axis == "time" and timed:
        t0 = min(float(est.timestamps[0]), float(reference.timestamps[0]))
        return ape.timestamps - t0, rpe.timestamps - t0, _time_label(True, t0)
    if axis == "distance":
        d_ref = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(reference.positions, axis=0), axis=1))]
        start = d_ref[ri[0]] if len(ri) else 0.0
        return d_ref[ri] - start, d_ref[ri[rpe_j]] - start, "distance along the reference [m]"
    return (np.arange(len(ri), dtype=np.float64), rpe_j.astype(np.float64),
            "pair index" if axis == "index" else "frame")


def plot_evaluation(
    eval_result: Any,
    reference: Trajectory,
    path: str | os.PathLike[str],
    *,
    mode: str = "xyz",
    up: str = "z",
    error_axis: str = "time",
    color_min: float | None = None,
    color_max: float | None = None,
    color_percentile: float | None = None,
    min_dt: float | None = None,
    title: str | None = None,
    labels: tuple[str, str] = ("estimate", "reference"),
    dpi: float = 100,
) -> Path:
    """Save the figure of an evaluation (PNG, PDF or SVG by the extension of ``path``; ``posekit eval --plot``).

    Panels (module docstring for the conventions):

    * the path (``mode``): the reference dashed, the estimate as aligned (``eval_result.alignment``) coloured by
      its APE translation error, with a colour bar (``color_min``, ``color_max``, ``color_percentile``:
      :func:`color_limits`); estimate frames without a reference pose are drawn thin and grey;
    * APE translation (m) and rotation (deg), RPE translation and rotation, each with its RMSE dashed, over
      ``error_axis``: ``"time"`` (the estimate's stamps, s), ``"index"`` (the associated pair; an RPE pair
      ``(i, j)`` at ``j``) or ``"distance"`` (m of reference path from its first associated pose);
    * x, y, z (m) of both over time, roll / pitch / yaw about ``up`` of both, speed (m/s) and angular speed
      (deg/s) over at least ``min_dt`` s (:func:`speed_pairs`).

    Without times (two KITTI files matched frame by frame) time becomes the frame index.

    Args:
        eval_result: a :class:`posekit.evaluate.EvalResult` of the estimate against ``reference``.
        reference: the reference trajectory it was computed against.
        labels: legend names of the estimate and the reference.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    if not (hasattr(eval_result, "ape") and hasattr(eval_result, "rpe")):
        raise PosekitError(f"eval_result: expected a posekit.evaluate.EvalResult, got {type(eval_result).__name__}")
    ref = as_trajectory(reference, "reference")
    p = _check_path(path)
    mode, up, dpi = _check_mode(mode), _check_up(up), _check_dpi(dpi)
    error_axis = _check_error_axis(error_axis)
    with _style():
        return _plot_evaluation(eval_result, ref, p, mode, up, error_axis, (color_min, color_max, color_percentile),
                                min_dt, title, labels, dpi)


def _plot_evaluation(res: Any, ref: Trajectory, p: Path, mode: str, up: str, error_axis: str,
                     limits: tuple[float | None, float | None, float | None], min_dt: float | None,
                     title: str | None, labels: tuple[str, str], dpi: float) -> Path:
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    ape, rpe = res.ape, res.rpe
    est = res.alignment.trajectory
    assoc = ape.association
    ei = np.asarray(assoc.est_index)
    lo, hi = color_limits(ape.trans_m, *limits)
    timed = est.has_times and ref.has_times
    t0 = min(float(est.timestamps[0]), float(ref.timestamps[0])) if timed else 0.0
    label_est, label_ref = labels

    fig = _new_figure((13, 13))
    grid = fig.add_gridspec(4, 3, width_ratios=[1.25, 1, 1])
    ax_path = _path_axes(fig, grid[0:2, 0], mode)
    ax_err = [fig.add_subplot(grid[r, c]) for r in (0, 1) for c in (1, 2)]
    ax_xyz = [fig.add_subplot(grid[2, c]) for c in range(3)]
    ax_euler, ax_speed, ax_rate = (fig.add_subplot(grid[3, c]) for c in range(3))
    c_est, c_ref = "C0", "0.35"

    # path: the reference dashed, the estimate coloured by its APE
    _draw_path(ax_path, mode, ref.positions, color=c_ref, linestyle="--", linewidth=1.0, label=label_ref)
    _draw_path(ax_path, mode, est.positions, color="0.7", linewidth=0.6)
    pts = _proj(mode, est.positions[ei])
    err = np.asarray(ape.trans_m, dtype=np.float64)
    segs = np.stack([pts[:-1], pts[1:]], axis=1)
    norm = Normalize(vmin=lo, vmax=hi)
    coll: Any = (Line3DCollection(segs, cmap="viridis", norm=norm, linewidths=2.0) if mode == "xyz" else
                 LineCollection(list(segs), cmap="viridis", norm=norm, linewidths=2.0, capstyle="round"))
    coll.set_array(0.5 * (err[:-1] + err[1:]) if len(err) > 1 else err[:0])
    if mode == "xyz":
        ax_path.add_collection3d(coll)
    else:
        ax_path.add_collection(coll)
    coll.set_label(label_est)
    low, high = (len(err) and err.min() < lo), (len(err) and err.max() > hi)
    extend = {(False, False): "neither", (True, False): "min", (False, True): "max", (True, True): "both"}[
        (bool(low), bool(high))]
    bar = fig.colorbar(coll, ax=ax_path, extend=extend, shrink=0.7 if mode == "xyz" else 0.9,
                       pad=0.06 if mode == "xyz" else 0.02)
    bar.set_label("APE translation [m]")
    _finish_path_axes(ax_path, mode, np.concatenate([ref.positions, est.positions]))
    ax_path.set_title(f"path ({mode}), aligned {res.align}")
    ax_path.legend(loc="upper left")

    # errors over time, index or distance
    x_ape, x_rpe, xlabel = error_abscissa(res, ref, error_axis)
    for ax, x, e, name, unit in ((ax_err[0], x_ape, ape.trans_m, "APE translation", "m"),
                                 (ax_err[1], x_ape, ape.rot_deg, "APE rotation", "deg"),
                                 (ax_err[2], x_rpe, rpe.trans_m, f"RPE translation (delta {rpe.delta:g} "
                                  f"{rpe.delta_unit})", "m"),
                                 (ax_err[3], x_rpe, rpe.rot_deg, "RPE rotation", "deg")):
        order = np.argsort(x, kind="stable")  # RPE --all-pairs: pairs in any order of j
        ax.plot(np.asarray(x)[order], np.asarray(e)[order], color=c_est, linewidth=1.0)
        _rmse_line(ax, np.asarray(e), unit)
        ax.set_title(name)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(unit)
        ax.grid(True, alpha=0.3)
        _from_zero(ax)

    # x, y, z; roll, pitch, yaw; speeds: both trajectories over time
    def series(traj: Trajectory) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        tr = traj if timed else traj.replace(timestamps=np.arange(len(traj), dtype=float))
        return tr.timestamps - t0, orientation_series(tr, up=up, min_dt=min_dt)

    tl = _time_label(timed, t0)
    per = "s" if timed else "frame"
    for traj, color, style, label in ((ref, c_ref, "--", label_ref), (est, c_est, "-", label_est)):
        tt, ser = series(traj)
        for k in range(3):
            ax_xyz[k].plot(tt, traj.positions[:, k], color=color, linestyle=style, label=label)
        for k, name in enumerate(("roll", "pitch", "yaw")):
            ax_euler.plot(*_broken(tt, ser[name]), color=f"C{k + 1}", linestyle=style, linewidth=1.0,
                          label=name if traj is est else None)
        ax_speed.plot(ser["t_mid"] - t0, ser["speed"], color=color, linestyle=style, linewidth=1.0, label=label)
        ax_rate.plot(ser["t_mid"] - t0, ser["angular_speed"], color=color, linestyle=style, linewidth=1.0,
                     label=label)
    for k, name in enumerate("xyz"):
        ax_xyz[k].set_title(f"{name} position")
        ax_xyz[k].set_ylabel(f"{name} [m]")
    ax_xyz[0].legend(loc="best")
    ax_euler.set_title(f"roll / pitch / yaw about {up} up ({label_ref} dashed)")
    ax_euler.set_ylim(-185, 185)
    ax_euler.set_yticks([-180, -90, 0, 90, 180])
    ax_euler.set_ylabel("deg")
    ax_euler.legend(ncol=3, loc="best", framealpha=0.8)
    ax_speed.set_title("speed")
    ax_speed.set_ylabel(f"m/{per}")
    ax_speed.legend(loc="best")
    ax_rate.set_title("angular speed")
    ax_rate.set_ylabel(f"deg/{per}")
    for ax in (*ax_xyz, ax_euler, ax_speed, ax_rate):
        ax.set_xlabel(tl)
        ax.grid(True, alpha=0.3)
    _from_zero(ax_speed, ax_rate)
    fig.suptitle(title or f"{label_est} against {label_ref}: {res.pairs} pairs, align {res.align}")
    return _save(fig, p, dpi)

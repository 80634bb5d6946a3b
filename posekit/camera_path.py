"""Camera paths for rendering: a path at a fixed frame rate designed from keyframes (:func:`design_path`), and an
orbit about a point (:func:`orbit`), each a :class:`CameraPath` that every format writes (nerfstudio's
``camera_path.json``, glTF, ...).

Keyframes are a :class:`~posekit.Trajectory` (all poses of a file, chosen frames :func:`select_keys`, or a keyframe
JSON :func:`read_keyframes`), in path order. The path passes through every keyframe pose: the centres follow an
interpolating cubic (the C2 natural spline with ``rotation="spline"``, the C1 Catmull-Rom Hermite with
``"squad"``) and the orientations posekit's :class:`~posekit.interp.RotationSpline` (C2) or
:class:`~posekit.interp.Squad` (C1), on one curve parameter ``u``:

* ``speed="keys"``: ``u`` is the keyframes' own time, stretched to ``duration``;
* ``speed="constant"``: ``u`` grows with the chord between keyframe centres (where two keyframes share their
  centre, with their rotation angle times the path's metres per radian), and the frames sit at equal arc lengths
  of the centre curve, so consecutive camera centres are equally far apart (equal rotation steps where the
  centre stands still);
* ``ease="in-out"``: the progress along the path is ``e(p) = 10p³ − 15p⁴ + 6p⁵`` (zero speed and acceleration at
  both ends);
* ``loop=True``: a closed path, C2 across the seam (the keyframes are repeated three times on each side before
  the curves are fitted, so the end conditions are three periods away), frame k at ``k / fps`` s, the last frame
  one step before the start;
* ``look_at=(x, y, z)``: the orientations look at the target (its image at the image centre) with the camera's
  x axis level (perpendicular to ``up``), no roll; the keyframes' own rotations are then not used.

Frames at times ``k / fps``: an open path has ``N = round(duration · fps) + 1`` (or ``frames``), its first and last
frames are the first and last keyframes (progress ``k / (N − 1)``, the last frame at ``duration``); a loop has
``N = round(duration · fps)`` (or ``frames``) with progress ``k / N`` (the frame after the last is the first).
The field of view (vertical, degrees) is ``fov``, else the keyframes' (``extras["fov_deg"]`` or their intrinsics)
interpolated along the path like the centres, else 60°.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import quat as Q
from ._checks import as_count
from .errors import PosekitError
from .interp import PositionCurve, RotationSpline, Squad
from .io._render import FOV, SIZE, camera_fov_size, check_fov, check_size
from .io._render import positive_number as _positive
from .pose import Pose
from .trajectory import Trajectory, TrajectoryView, as_trajectory

__all__ = ["CameraPath", "design_path", "orbit", "look_at_quats", "select_keys", "read_keyframes", "SPEEDS",
           "EASES", "ROTATIONS"]

SPEEDS = ("keys", "constant")
EASES = ("none", "in-out")
ROTATIONS = ("spline", "squad")
_PAD = 3  # periods of keyframes repeated on each side of a loop
_DENSE = 20000  # samples of the arc-length table


@dataclass
class CameraPath(TrajectoryView):
    """A camera path at a fixed frame rate.

    Attributes:
        trajectory: ``N`` frames at ``k / fps`` s, ``world_from_cam`` (OpenCV camera), with ``extras["fov_deg"]``
            ``(N,)`` and ``extras["image_size"]`` ``(N, 2)``.
        fps: frames per second.
        size: ``(width, height)`` pixels.
        loop: whether the path is closed (the frame after the last is the first).
        keyframes: the keyframe poses (``K`` frames), or None (an orbit).
        key_times: ``(K,)`` seconds at which the path passes each keyframe (None for an orbit).
    """

    trajectory: Trajectory
    fps: float
    size: tuple[int, int]
    loop: bool
    keyframes: Trajectory | None = None
    key_times: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.trajectory)

    @property
    def fov_deg(self) -> np.ndarray:
        """Vertical field of view per frame, degrees ``(N,)``."""
        return self.trajectory.extras[FOV]

    @property
    def duration(self) -> float:
        """Seconds: ``N / fps`` for a loop (one period), ``(N − 1) / fps`` for an open path (first to last frame)."""
        return (len(self) if self.loop else len(self) - 1) / self.fps

    def steps(self) -> np.ndarray:
        """Distances between consecutive camera centres ``(N − 1,)``, or ``(N,)`` for a loop (the seam last)."""
        c = self.positions
        if self.loop:
            c = np.concatenate([c, c[:1]])
        return np.linalg.norm(np.diff(c, axis=0), axis=1)  # type: ignore[no-any-return]

    @property
    def length(self) -> float:
        """Path length: the sum of :meth:`steps` (trajectory units, metres)."""
        return float(self.steps().sum())

    def _omega(self) -> np.ndarray:
        q = Q.unwrap(self.quats)
        q1 = np.concatenate([q[1:], q[:1]]) if self.loop else q[1:]
        q0 = q if self.loop else q[:-1]
        rel = Q.multiply(q1, Q.conjugate(q0))  # world-frame step
        return Q.to_rotvec(rel) * self.fps  # type: ignore[no-any-return]

    @property
    def peak_angular_speed(self) -> float:
        """Largest angular speed between consecutive frames, degrees per second."""
        w = self._omega()
        return float(np.degrees(np.linalg.norm(w, axis=1).max())) if len(w) else 0.0

    @property
    def peak_angular_acceleration(self) -> float:
        """Largest change of the (world-frame) angular velocity between consecutive steps, degrees per second²."""
        w = self._omega()
        if len(w) < 2:
            return 0.0
        dw = np.diff(np.concatenate([w, w[:1]]) if self.loop else w, axis=0) * self.fps
        return float(np.degrees(np.linalg.norm(dw, axis=1).max()))

    def summary(self) -> dict[str, Any]:
        """The figures: frames, fps, duration_s, path_length, peak_angular_speed_deg_s,
        peak_angular_acceleration_deg_s2, step_min / step_max (centre distances), loop, size, fov_deg (min, max),
        keyframes."""
        st = self.steps()
        return {
            "frames": len(self), "fps": self.fps, "duration_s": self.duration, "path_length": self.length,
            "peak_angular_speed_deg_s": self.peak_angular_speed,
            "peak_angular_acceleration_deg_s2": self.peak_angular_acceleration,
            "step_min": float(st.min()) if len(st) else 0.0, "step_max": float(st.max()) if len(st) else 0.0,
            "loop": self.loop, "size": list(self.size),
            "fov_deg": [float(self.fov_deg.min()), float(self.fov_deg.max())],
            "keyframes": 0 if self.keyframes is None else len(self.keyframes),
        }


# ---------------------------------------------------------------------------------------------- inputs
def _vec3(x: Any, name: str) -> np.ndarray:
    try:
        v = np.array(x, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        v = np.zeros(0)
    if v.shape != (3,) or not np.isfinite(v).all():
        raise PosekitError(f"{name}: expected three finite numbers x, y, z, got {x!r}")
    return v


def _unit(x: Any, name: str) -> np.ndarray:
    v = _vec3(x, name)
    n = float(np.linalg.norm(v))
    if n == 0:
        raise PosekitError(f"{name}: expected a non-zero direction, got {x!r}")
    return v / n  # type: ignore[no-any-return]


def select_keys(trajectory: Any, keys: Any) -> Trajectory:
    """The frames ``keys`` (indices, in the order given: the path's order) of ``trajectory`` as keyframes; an index
    out of range or repeated is an error naming it."""
    traj = as_trajectory(trajectory)
    try:
        idx = [int(k) for k in keys]
        ok = all(float(k) == int(k) for k in keys)
    except (TypeError, ValueError):
        ok = False
    if not ok or not idx:
        raise PosekitError(f"keys: expected frame indices such as 0,40,80, got {keys!r}")
    for k in idx:
        if not 0 <= k < len(traj):
            raise PosekitError(f"keys: frame {k} is out of range (the trajectory has frames 0 to {len(traj) - 1})")
    if len(set(idx)) != len(idx):
        raise PosekitError(f"keys: frame {next(k for k in idx if idx.count(k) > 1)} is given twice")
    return traj[np.array(idx)]


def read_keyframes(path: str | os.PathLike[str]) -> Trajectory:
    """A keyframe JSON file: ``{"keyframes": [{"time": s, "position": [x, y, z], "quat_wxyz": [w, x, y, z],
    "fov": degrees}, ...]}`` (``world_from_cam``, OpenCV camera; ``"world_from_cam": 4x4 row-major`` may stand for
    position and quat_wxyz; ``time`` optional (the index), ``fov`` optional for all or none)."""
    import orjson

    from .io._common import read_text

    text = read_text(path)
    try:
        d = orjson.loads(text)
    except orjson.JSONDecodeError as exc:
        raise PosekitError(f"{path}:{exc.lineno}: invalid JSON at column {exc.colno} ({exc.msg})") from None
    keys = d.get("keyframes") if isinstance(d, dict) else None
    if not isinstance(keys, list) or not keys:
        raise PosekitError(f"{path}: expected a JSON object with a non-empty 'keyframes' list")
    t, q, c, fov = [], [], [], []
    for i, k in enumerate(keys):
        where = f"{path}: keyframes[{i}]"
        if not isinstance(k, dict):
            raise PosekitError(f"{where}: expected an object with 'position' and 'quat_wxyz'")
        if "world_from_cam" in k:
            m = np.array(k["world_from_cam"], dtype=np.float64)
            if m.shape not in ((4, 4), (3, 4)):
                raise PosekitError(f"{where}: key 'world_from_cam': expected a 4x4 matrix, got shape {m.shape}")
            q.append(Q.from_matrix(m[:3, :3]))
            c.append(m[:3, 3])
        else:
            for key in ("position", "quat_wxyz"):
                if key not in k:
                    raise PosekitError(f"{where}: missing key {key!r}")
            c.append(_vec3(k["position"], f"{where}: key 'position'"))
            qq = np.array(k["quat_wxyz"], dtype=np.float64)
            if qq.shape != (4,) or not np.isfinite(qq).all() or abs(np.linalg.norm(qq) - 1) > 1e-3:
                raise PosekitError(f"{where}: key 'quat_wxyz': expected a unit quaternion [w, x, y, z], got "
                                   f"{k['quat_wxyz']!r}")
            q.append(qq / np.linalg.norm(qq))
        t.append(float(k.get("time", i)))
        if "fov" in k:
            fov.append(check_fov(k["fov"], f"{where}: key 'fov'"))
    if fov and len(fov) != len(keys):
        raise PosekitError(f"{path}: 'fov' is given for {len(fov)} of {len(keys)} keyframes: give it for all or none")
    extras = {FOV: np.array(fov)} if fov else {}
    try:
        return Trajectory(np.array(t), Pose(np.array(q), np.array(c)), extras=extras)
    except PosekitError as exc:
        raise PosekitError(f"{path}: keyframes: {exc}") from None


def look_at_quats(positions: Any, target: Any, up: Any = (0.0, 0.0, 1.0)) -> np.ndarray:
    """``world_from_cam`` quaternions ``(N, 4)`` of OpenCV cameras at ``positions`` ``(N, 3)`` looking at
    ``target``: z (forward) towards the target, x (right) ``= normalise(z × up)`` (level, no roll), y = z × x
    (down). A camera at the target, or looking along ``up``, is an error naming the frame."""
    c = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    tgt = _vec3(target, "look_at")
    u = _unit(up, "up")
    z = tgt - c
    dist = np.linalg.norm(z, axis=1)
    if np.any(dist == 0):
        raise PosekitError(f"look_at: camera {int(np.flatnonzero(dist == 0)[0])} is at the target")
    z /= dist[:, None]
    x = np.cross(z, u)
    nx = np.linalg.norm(x, axis=1)
    if np.any(nx < 1e-9):
        raise PosekitError(f"look_at: camera {int(np.flatnonzero(nx < 1e-9)[0])} looks along up; the roll is undefined")
    x /= nx[:, None]
    y = np.cross(z, x)
    r = np.stack([x, y, z], axis=2)  # columns: the camera axes in the world
    return Q.from_matrix(r)  # type: ignore[no-any-return]


# ---------------------------------------------------------------------------------------------- curves
class _Curves:
    """Centre, rotation and fov curves on a parameter ``u`` through keys at ``u_keys`` (a loop: period ``period``)."""

    def __init__(self, u: np.ndarray, c: np.ndarray, q: np.ndarray, fov: np.ndarray | None, rotation: str,
                 period: float | None):
        kind = "natural" if rotation == "spline" else "hermite"
        rot_cls = RotationSpline if rotation == "spline" else Squad
        q = Q.unwrap(q)
        if period is not None:
            reps = range(-_PAD, _PAD + 1)
            u = np.concatenate([u + j * period for j in reps])
            c = np.concatenate([c] * len(reps))
            q = Q.unwrap(np.concatenate([q] * len(reps)))
            fov = None if fov is None else np.concatenate([fov] * len(reps))
        self.pos = PositionCurve(u, c, kind)
        self.rot = rot_cls(u, q)
        self.fov = None if fov is None else PositionCurve(u, fov[:, None], kind)


def _ease(p: np.ndarray) -> np.ndarray:
    return p * p * p * (10 - 15 * p + 6 * p * p)  # type: ignore[no-any-return]


def _spread(c: np.ndarray, loop: bool) -> float:
    """(longest − shortest) / mean distance between consecutive points (the seam too for a loop)."""
    cc = np.concatenate([c, c[:1]]) if loop else c
    st = np.linalg.norm(np.diff(cc, axis=0), axis=1)
    return float((st.max() - st.min()) / st.mean()) if st.mean() > 0 else 0.0


def _march(u: np.ndarray, c: np.ndarray, h: float, steps: int) -> tuple[np.ndarray, float]:
    """From ``c[0]``, ``steps`` steps each to the first point of the polyline ``c`` (samples at ``u``) at distance
    ``h`` from the last: the parameters ``(steps,)`` reached before the last step, and the last one (``inf``
    when the polyline ends first)."""
    out = np.empty(steps + 1)
    out[0] = u[0]
    p, up, i = c[0], u[0], 0  # the current point, its parameter, the dense index of the segment it lies on
    m = len(u)
    window = max(8, 4 * m // max(steps, 1))
    for k in range(1, steps + 1):
        j0 = i + 1
        while True:
            j1 = min(m, j0 + window)
            d = np.linalg.norm(c[j0:j1] - p, axis=1)
            hit = np.flatnonzero(d >= h)
            if hit.size or j1 == m:
                break
            j0 = j1
        if not hit.size:
            return out[:-1], np.inf
        j = j0 + int(hit[0])
        a_pt, a_u = (p, up) if j == i + 1 else (c[j - 1], u[j - 1])
        a, b = a_pt - p, c[j] - a_pt
        bb = float(b @ b)
        ab = float(a @ b)
        disc = max(ab * ab - bb * (float(a @ a) - h * h), 0.0)
        t = min(max((-ab + np.sqrt(disc)) / bb, 0.0), 1.0) if bb > 0 else 1.0
        up = a_u + t * (u[j] - a_u)
        p = a_pt + t * b
        i = j - 1
        out[k] = up
    return out[:-1], float(out[-1])


def _equal_chords(u: np.ndarray, c: np.ndarray, steps: int, arc: float) -> np.ndarray | None:
    """Parameters of ``steps + 1`` points of the polyline ``c`` (samples at ``u``), the first at ``u[0]`` and the last
    at ``u[-1]``, with equal distances between consecutive points (bisection on the distance); None when no
    distance between a fifth of and the mean arc step gets there."""
    lo, hi = 0.2 * arc / steps, arc / steps * (1 + 1e-9)
    _, end_lo = _march(u, c, lo, steps)
    if end_lo >= u[-1]:
        return None
    best = None
    for _ in range(48):
        mid = 0.5 * (lo + hi)
        params, end = _march(u, c, mid, steps)
        if end <= u[-1]:
            lo, best = mid, params
        else:
            hi = mid
        if hi - lo <= 1e-12 * hi:
            break
    return best


def _frame_count(fps: float, duration: Any, frames: Any, default_duration: float, loop: bool) -> int:
    if frames is not None and duration is not None:
        raise PosekitError("duration and frames: give one of them")
    if frames is not None:
        return as_count(frames, "frames", minimum=2)
    dur = default_duration if duration is None else float(duration)
    if isinstance(duration, bool) or not (math.isfinite(dur) and dur > 0):
        raise PosekitError(f"duration: expected a positive number of seconds, got {duration!r}")
    n = int(round(dur * fps)) + (0 if loop else 1)
    if n < 2:
        raise PosekitError(f"duration: {dur:g} s at {fps:g} fps is {n} frame(s); a path needs at least 2")
    if n > 10_000_000:
        raise PosekitError(f"duration: {dur:g} s at {fps:g} fps would be {n:,} frames (more than 10,000,000)")
    return n


def _check_choice(value: Any, allowed: tuple[str, ...], name: str) -> str:
    if value not in allowed:
        raise PosekitError(f"{name}: expected one of {', '.join(allowed)}, got {value!r}")
    return str(value)




def design_path(
    keyframes: Any,
    *,
    fps: float = 30.0,
    duration: float | None = None,
    frames: int | None = None,
    speed: str = "keys",
    ease: str = "none",
    loop: bool = False,
    look_at: Any = None,
    up: Any = (0.0, 0.0, 1.0),
    fov: float | None = None,
    size: Any = None,
    rotation: str = "spline",
) -> CameraPath:
    """A camera path through ``keyframes`` (a :class:`~posekit.Trajectory`, in path order; module docstring).

    Args:
        keyframes: at least 2 poses (3 for a loop); their times matter with ``speed="keys"`` only.
        fps: frames per second.
        duration: seconds (module docstring for the frame count); default the keyframes' time span (a loop:
            plus one mean key interval to close it). ``frames``: ``N`` instead.
        speed: ``"keys"`` (the keyframes' own times) or ``"constant"`` (equal steps between camera centres).
        ease: ``"none"`` or ``"in-out"``.
        loop: a closed path, C2 across the seam.
        look_at: ``(x, y, z)`` target the cameras look at (with ``up``, no roll), or None.
        up: the world's up direction for ``look_at``.
        fov: vertical field of view, degrees (default: the keyframes', interpolated; else 60).
        size: ``(width, height)`` pixels (default: the keyframes', else 1920x1080).
        rotation: ``"spline"`` (RotationSpline and the natural cubic, C2) or ``"squad"`` (Squad and Hermite, C1).

    Returns:
        A :class:`CameraPath`: frames at ``k / fps`` s passing through every keyframe pose (``key_times`` says when).
    """
    keys = as_trajectory(keyframes, "keyframes")
    fps = _positive(fps, "fps")
    speed = _check_choice(speed, SPEEDS, "speed")
    ease = _check_choice(ease, EASES, "ease")
    rotation = _check_choice(rotation, ROTATIONS, "rotation")
    loop = bool(loop)
    k = len(keys)
    if k < (3 if loop else 2):
        raise PosekitError(f"keyframes: a {'closed' if loop else ''} path needs at least {3 if loop else 2} "
                           f"keyframes, got {k}".replace("a  path", "a path"))
    c = keys.positions.astype(np.float64)
    q = Q.unwrap(keys.quats.astype(np.float64))
    key_fov, wh = camera_fov_size(keys.extras, k, None, size)
    has_key_fov = fov is None and (FOV in keys.extras or "intrinsics" in keys.extras)
    fov_const = check_fov(fov) if fov is not None else None
    target = None if look_at is None else _vec3(look_at, "look_at")
    upv = _unit(up, "up")
    if target is not None:
        q = Q.unwrap(look_at_quats(c, target, upv))

    # the curve parameter at the keys
    cc = np.concatenate([c, c[:1]]) if loop else c
    qq = Q.unwrap(np.concatenate([q, q[:1]])) if loop else q
    chord = np.linalg.norm(np.diff(cc, axis=0), axis=1)
    ang = Q.angle_between(qq[:-1], qq[1:])
    scale = max(float(np.abs(c - c.mean(axis=0)).max()), 1e-300)
    still = chord <= 1e-9 * scale
    if speed == "constant":
        if still.all():
            metres_per_rad = 1.0
        else:
            moving_ang = float(ang[~still].sum())
            metres_per_rad = float(chord[~still].sum()) / moving_ang if moving_ang > 0 else 1.0
        d = np.where(still, metres_per_rad * ang, chord)
        same = still & (ang < 1e-9)
        if np.any(same):
            i = int(np.flatnonzero(same)[0])
            raise PosekitError(f"keyframes: keyframes {i} and {(i + 1) % k} have the same pose; a constant-speed "
                               "path cannot pass both")
        u_all = np.concatenate([[0.0], np.cumsum(d)])
    else:
        t = keys.timestamps - keys.timestamps[0]
        closing = [float(np.mean(np.diff(t)))] if loop else []
        u_all = np.concatenate([t, np.asarray(t[-1:]) + closing]) if loop else t
        metres_per_rad = 1.0
    u_keys = u_all[:k]
    period = float(u_all[-1]) if loop else None
    span = float(u_all[-1])
    fov_keys = key_fov if has_key_fov else None
    curves = _Curves(u_keys, c, q, fov_keys, rotation, period)

    default_duration = float(keys.timestamps[-1] - keys.timestamps[0]) + (
        float(np.mean(np.diff(keys.timestamps))) if loop else 0.0)
    if speed == "constant" and duration is None and frames is None:
        default_duration = max(default_duration, 2 / fps)
    n = _frame_count(fps, duration, frames, default_duration, loop)
    p = np.arange(n) / (n if loop else n - 1)
    if ease == "in-out":
        p = _ease(p)

    # progress -> curve parameter
    if speed == "constant":
        u_dense = np.linspace(0.0, span, max(_DENSE, 40 * len(u_all)) + 1)
        cd = curves.pos(u_dense)
        ds = np.linalg.norm(np.diff(cd, axis=0), axis=1)
        if still.any():
            seg = np.clip(np.searchsorted(u_all, u_dense[:-1], side="right") - 1, 0, len(still) - 1)
            qd = curves.rot(u_dense)
            dth = Q.angle_between(qd[:-1], qd[1:])
            ds = np.where(still[seg], metres_per_rad * dth, ds)
        s_dense = np.concatenate([[0.0], np.cumsum(ds)])
        total = float(s_dense[-1])
        u_frames = np.interp(p * total, s_dense, u_dense)
        if ease == "none" and not still.any():  # equal chords, not only equal arcs (kept when it does better)
            marched = _equal_chords(u_dense, cd, n if loop else n - 1, total)
            if marched is not None:
                marched = marched if loop else np.append(marched, span)
                if _spread(curves.pos(marched), loop) < _spread(curves.pos(u_frames), loop):
                    u_frames = marched
    else:
        u_frames = p * span
    # when the path passes each keyframe: its place among the frames
    frame_idx = np.arange(n + (1 if loop else 0), dtype=np.float64)
    u_ext = np.append(u_frames, span) if loop else u_frames
    key_times = np.interp(u_keys, u_ext, frame_idx) / fps

    centres = curves.pos(u_frames)
    if target is not None:
        quats = look_at_quats(centres, target, upv)
    else:
        quats = curves.rot(u_frames)
    if fov_const is not None:
        fovs = np.full(n, fov_const)
    elif curves.fov is not None:
        fovs = curves.fov(u_frames)[:, 0]
    else:
        fovs = np.full(n, float(key_fov[0]))
    extras = {FOV: fovs, SIZE: np.tile(np.array(wh, dtype=np.int64), (n, 1))}
    traj = Trajectory(np.arange(n) / fps, Pose(Q.unwrap(quats), centres), extras=extras)
    return CameraPath(traj, fps, wh, loop, keyframes=keys, key_times=key_times)


def orbit(
    center: Any,
    radius: float,
    height: float = 0.0,
    frames: int = 120,
    *,
    turns: float = 1.0,
    fov: float = 60.0,
    up: Any = (0.0, 0.0, 1.0),
    fps: float = 30.0,
    size: Any = None,
    start_angle: float = 0.0,
) -> CameraPath:
    """Cameras on a circle of ``radius`` about ``center`` at ``height`` above it (along ``up``), each looking at
    the centre without roll (:func:`look_at_quats`).

    Camera k is at angle ``start_angle + 2π · turns · k / frames`` (radians, counter-clockwise about ``up`` from the
    world x axis projected on the circle's plane, or y when x is along up), at time ``k / fps``; with whole turns
    the last camera is one step before the first (a loop). ``fov``: vertical, degrees; ``size``: ``(w, h)``.
    """
    ctr = _vec3(center, "center")
    r = _positive(radius, "radius")
    try:
        h = float(height)
    except (TypeError, ValueError):
        raise PosekitError(f"height: expected a number, got {height!r}") from None
    if not math.isfinite(h):
        raise PosekitError(f"height: expected a finite number, got {height!r}")
    n = as_count(frames, "frames", minimum=1)
    turns_f = float(turns)
    if isinstance(turns, bool) or not (math.isfinite(turns_f) and turns_f != 0):
        raise PosekitError(f"turns: expected a non-zero number of turns, got {turns!r}")
    fov_v = check_fov(fov)
    rate = _positive(fps, "fps")
    u = _unit(up, "up")
    wh = check_size(size) if size is not None else (1920, 1080)
    ref = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = ref - u * (ref @ u)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    phi = float(start_angle) + 2 * np.pi * turns_f * np.arange(n) / n
    centres = ctr + h * u + r * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2)
    quats = Q.unwrap(look_at_quats(centres, ctr, u))
    extras = {FOV: np.full(n, fov_v), SIZE: np.tile(np.array(wh, dtype=np.int64), (n, 1))}
    traj = Trajectory(np.arange(n) / rate, Pose(quats, centres), extras=extras)
    return CameraPath(traj, rate, wh, loop=float(turns_f).is_integer())

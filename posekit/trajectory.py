"""`Trajectory`: timestamps plus ``world_from_cam`` poses, with optional per-frame data.

A trajectory holds ``world_from_cam`` (camera centre and orientation in the world), because the smoothness of
a camera path is a property of that direction. Timestamps are seconds, finite and strictly increasing.

Optional per-frame data, all with first dimension ``N``:

* ``covariance`` ``(N, 6, 6)``: covariance of the pose error ``[δθ, δc]`` where ``δθ`` (radians) is a rotation
  vector in the world frame, ``R_true = exp(δθ) R_est`` (left perturbation of ``world_from_cam``), and ``δc``
  (metres) is the camera-centre error in the world frame, ``c_true = c_est + δc``;
* ``names``: one string per frame (image file names, say);
* ``extras``: a dict of named arrays (e.g. ``"rms_reprojection_px"``, ``"n_corners"``).

``has_times`` is False for a trajectory whose file held no times (a KITTI file without a times file): its
timestamps are then the frame index ``0, 1, 2, ...``, and plots label the axis "frame".
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from . import interp as _interp
from . import quat as Q
from ._checks import as_float_array, as_timestamps, check_finite
from .choices import InterpMethod, names
from .errors import PosekitError
from .pose import Pose

__all__ = ["Trajectory", "TrajectoryView", "as_trajectory", "MAX_RESAMPLED"]

# Trajectory.resample refuses to make more frames than this (the same cap as smooth(fps=)): about 0.6 GB of poses
MAX_RESAMPLED = 10_000_000


class Trajectory:
    """Timestamps ``(N,)`` in seconds and ``world_from_cam`` poses of batch shape ``(N,)``.

    Args:
        timestamps: strictly increasing finite times, seconds.
        world_from_cam: a :class:`~posekit.pose.Pose` of shape ``(N,)``.
        covariance: optional ``(N, 6, 6)``, see the module docstring for its frame and units.
        names: optional sequence of ``N`` strings.
        extras: optional mapping of name to array with first dimension ``N``.
        has_times: False when the timestamps are only the frame index (the file had no times).
    """

    __slots__ = ("timestamps", "world_from_cam", "covariance", "names", "extras", "has_times")

    def __init__(
        self,
        timestamps: Any,
        world_from_cam: Pose,
        covariance: Any = None,
        names: Sequence[str] | None = None,
        extras: Mapping[str, Any] | None = None,
        has_times: bool = True,
    ):
        t = as_timestamps(timestamps, "timestamps")
        if not isinstance(world_from_cam, Pose):
            raise PosekitError(f"world_from_cam: expected a posekit.Pose, got {type(world_from_cam).__name__}")
        if world_from_cam.shape != t.shape:
            raise PosekitError(
                f"world_from_cam: expected batch shape {t.shape} to match the timestamps, got {world_from_cam.shape}"
            )
        n = t.shape[0]
        cov = None
        if covariance is not None:
            cov = as_float_array(covariance, "covariance").astype(np.float64, copy=False)
            if cov.shape != (n, 6, 6):
                raise PosekitError(f"covariance: expected shape ({n}, 6, 6), got {cov.shape}")
            check_finite(cov, "covariance", core_ndim=2)
        nm = None
        if names is not None:
            nm = [str(s) for s in names]
            if len(nm) != n:
                raise PosekitError(f"names: expected {n} names, got {len(nm)}")
        ex: dict[str, np.ndarray] = {}
        for key, val in (extras or {}).items():
            arr = np.asarray(val)
            if arr.ndim == 0 or arr.shape[0] != n:
                raise PosekitError(f"extras[{key!r}]: expected first dimension {n}, got shape {arr.shape}")
            ex[str(key)] = arr
        self.timestamps = t
        self.world_from_cam = world_from_cam
        self.covariance = cov
        self.names = nm
        self.extras = ex
        self.has_times = bool(has_times)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_arrays(
        cls, timestamps: Any, quat_wxyz: Any, position: Any, **kwargs: Any
    ) -> Trajectory:
        """From timestamps ``(N,)``, ``world_from_cam`` quaternions ``(N, 4)`` and camera centres ``(N, 3)``."""
        return cls(timestamps, Pose(quat_wxyz, position), **kwargs)

    @classmethod
    def from_cam_from_world(cls, timestamps: Any, cam_from_world: Pose, **kwargs: Any) -> Trajectory:
        """From ``cam_from_world`` poses (COLMAP's and OpenCV's direction); stores their inverse."""
        return cls(timestamps, cam_from_world.inverse(), **kwargs)

    # ------------------------------------------------------------------ views
    def __len__(self) -> int:
        return int(self.timestamps.shape[0])

    @property
    def quats(self) -> np.ndarray:
        """``world_from_cam`` quaternions ``[w, x, y, z]``, ``(N, 4)``."""
        return self.world_from_cam.quat

    @property
    def positions(self) -> np.ndarray:
        """Camera centres in the world, ``(N, 3)``."""
        return self.world_from_cam.translation

    @property
    def cam_from_world(self) -> Pose:
        """The inverse poses, ``(N,)``."""
        return self.world_from_cam.inverse()

    @property
    def duration(self) -> float:
        """Last minus first timestamp, seconds."""
        return float(self.timestamps[-1] - self.timestamps[0])

    def __getitem__(self, index: Any) -> Trajectory:
        """Frames selected by a slice, an integer array or a boolean mask (always a ``Trajectory``)."""
        if isinstance(index, (int, np.integer)):
            index = slice(int(index), int(index) + 1 if int(index) != -1 else None)
        idx = np.arange(len(self))[index]
        return Trajectory(
            self.timestamps[idx],
            self.world_from_cam[idx],
            covariance=None if self.covariance is None else self.covariance[idx],
            names=None if self.names is None else [self.names[i] for i in np.atleast_1d(idx)],
            extras={k: v[idx] for k, v in self.extras.items()},
            has_times=self.has_times,
        )

    def replace(self, **changes: Any) -> Trajectory:
        """A copy with some of ``timestamps``, ``world_from_cam``, ``covariance``, ``names``, ``extras`` replaced."""
        fields: dict[str, Any] = {
            "timestamps": self.timestamps,
            "world_from_cam": self.world_from_cam,
            "covariance": self.covariance,
            "names": self.names,
            "extras": self.extras,
            "has_times": self.has_times,
        }
        unknown = set(changes) - set(fields)
        if unknown:
            raise PosekitError(f"replace: unknown field(s) {sorted(unknown)}")
        fields.update(changes)
        return Trajectory(**fields)

    def unwrapped(self) -> Trajectory:
        """A copy whose quaternions are sign-unwrapped along time (neighbours share a hemisphere)."""
        return self.replace(world_from_cam=Pose(Q.unwrap(self.quats), self.positions))

    # ------------------------------------------------------------------ interpolation
    _INTERP_METHODS = {InterpMethod.SLERP: "linear", InterpMethod.SQUAD: "hermite", InterpMethod.SPLINE: "natural"}

    def interpolate(self, query_times: Any, method: str = "squad", extrapolate: bool = False) -> Trajectory:
        """Poses at ``query_times`` (seconds, strictly increasing), as a new ``Trajectory``.

        Orientation and camera centre are interpolated separately, with curves of matching smoothness:

        * ``"slerp"``: :class:`~posekit.interp.Slerp` and piecewise-linear centres (C0);
        * ``"squad"``: :class:`~posekit.interp.Squad` and a C1 cubic Hermite with non-uniform Catmull-Rom
          tangents ``(c_k+1 − c_k−1) / (t_k+1 − t_k−1)`` (chord slopes at the ends);
        * ``"spline"``: :class:`~posekit.interp.RotationSpline` and the C2 natural cubic spline (C2).

        The ``world_from_cam`` quaternions are sign-unwrapped first. Query times outside the trajectory's time
        range raise unless ``extrapolate=True``. Per-frame ``covariance``, ``names`` and ``extras`` belong to the
        original frames and are not carried over (the result has none). Needs at least two frames.
        """
        if not isinstance(method, str) or method not in self._INTERP_METHODS:
            raise PosekitError(f"method: expected one of {sorted(names(InterpMethod))}, got {method!r}")
        method = InterpMethod(method)
        if len(self) < 2:
            raise PosekitError(f"interpolate: needs a trajectory of at least 2 frames, got {len(self)}")
        t = as_timestamps(query_times, "query_times")
        curve_cls = {InterpMethod.SLERP: _interp.Slerp, InterpMethod.SQUAD: _interp.Squad,
                     InterpMethod.SPLINE: _interp.RotationSpline}[method]
        rotation = curve_cls(self.timestamps, self.quats, extrapolate=extrapolate)
        position = _interp.PositionCurve(
            self.timestamps, self.positions, self._INTERP_METHODS[method], extrapolate=extrapolate
        )
        return Trajectory(t, Pose(rotation(t), position(t)))

    def resample(self, fps: float, method: str = "squad") -> Trajectory:
        """Sample at ``fps`` frames per second: times ``t_0 + k / fps`` for ``k = 0, 1, ...`` while
        ``≤ t_last`` (a last sample within 1e-9 frame of ``t_last`` is placed on it), via :meth:`interpolate`
        with ``method``. Covariance, names and extras are not carried over. More than ``MAX_RESAMPLED``
        (10 million) frames is an error naming the count, raised before anything is allocated."""
        try:
            rate = float(fps)
        except (TypeError, ValueError):
            raise PosekitError(f"fps: expected a positive number of frames per second, got {fps!r}") from None
        if isinstance(fps, bool) or not (np.isfinite(rate) and rate > 0):
            raise PosekitError(f"fps: expected a positive finite number of frames per second, got {fps!r}")
        if len(self) < 2:
            raise PosekitError(f"resample: needs a trajectory of at least 2 frames, got {len(self)}")
        t0, t1 = float(self.timestamps[0]), float(self.timestamps[-1])
        frames = np.floor((t1 - t0) * rate + 1e-9) + 1  # a float: may be 1e300 or inf
        if not frames <= MAX_RESAMPLED:
            raise PosekitError(
                f"fps: {fps!r} over the {t1 - t0:.6g} s of the trajectory would give {frames:.6g} frames "
                f"(more than {MAX_RESAMPLED:,})"
            )
        count = int(frames)
        times = t0 + np.arange(count) / rate
        times[-1] = min(times[-1], t1)
        return self.interpolate(times, method=method)

    def __repr__(self) -> str:  # a Trajectory has at least one frame (the constructor checks)
        return (
            f"Trajectory({len(self)} frames, t = {self.timestamps[0]:.6g} .. {self.timestamps[-1]:.6g} s"
            + (", with covariance" if self.covariance is not None else "")
            + ")"
        )


class TrajectoryView:
    """Mixin for a result that carries a ``trajectory`` (a smoothing result, an alignment): the result stands for
    that trajectory. Its ``timestamps``, ``quats``, ``positions``, ``world_from_cam`` and ``cam_from_world`` are
    the trajectory's, and every posekit function that takes a Trajectory takes the result too
    (``write_trajectory("out.tum", smooth(traj))``)."""

    trajectory: Trajectory

    @property
    def timestamps(self) -> np.ndarray:
        return self.trajectory.timestamps

    @property
    def quats(self) -> np.ndarray:
        return self.trajectory.quats

    @property
    def positions(self) -> np.ndarray:
        return self.trajectory.positions

    @property
    def world_from_cam(self) -> Pose:
        return self.trajectory.world_from_cam

    @property
    def cam_from_world(self) -> Pose:
        return self.trajectory.cam_from_world


def as_trajectory(x: Any, name: str = "trajectory") -> Trajectory:
    """The Trajectory ``x`` is or stands for (a :class:`TrajectoryView`); anything else is an error naming ``name``."""
    if isinstance(x, TrajectoryView):
        x = x.trajectory
    if not isinstance(x, Trajectory):
        raise PosekitError(f"{name}: expected a posekit.Trajectory, got {type(x).__name__}")
    return x

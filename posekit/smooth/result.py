"""What :func:`posekit.smooth.smooth` returns (:class:`SmoothResult`), the roughness measure (:func:`roughness`), and
the typed record each method hands back to :func:`~posekit.smooth.smooth` (:class:`MethodOutput`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from ..trajectory import Trajectory, TrajectoryView, as_trajectory
from . import _kernels as K

__all__ = ["Roughness", "SmoothResult", "SmoothWarning", "roughness", "MethodOutput", "Noise"]


class Roughness(NamedTuple):
    """RMS finite-difference accelerations: ``rotation`` in rad/s², ``position`` in (position units)/s²."""

    rotation: float
    position: float


@dataclass(frozen=True)
class SmoothResult(TrajectoryView):
    """What :func:`smooth` returns. It stands for its smoothed trajectory (a
    :class:`~posekit.trajectory.TrajectoryView`): ``result.quats``, ``result.timestamps``, ... are the
    trajectory's, and ``write_trajectory``, ``evaluate`` and ``plot`` take the result as they take a Trajectory.

    Attributes:
        trajectory: the smoothed :class:`~posekit.trajectory.Trajectory` (input timestamps, or the resampled
            ones when ``fps`` is given), quaternions sign-continuous, ``names`` and ``extras`` kept when the
            timestamps are kept, and (method ``"spline"``) a posterior covariance ``(N, 6, 6)``
            (block-diagonal: rotation, position), scaled by the estimated noise.
        strength: rotation time constant ``τ`` in seconds (as given after the cap, or chosen: then the median of
            the per-frame strengths, see ``strength_per_frame``); ``inf`` when a constant orientation fitted best
            (a camera that does not turn).
        strength_position: position time constant in seconds (chosen separately; ``inf``: a constant position).
        outliers: ``(K,)`` int indices of the input frames judged outliers (ascending).
        weights: ``(N_in,)`` final robust weights per input frame in ``[0, 1]`` (0 for ``weights == 0``).
        roughness_before / roughness_after: :class:`Roughness` of the input / output (see :func:`roughness`).
        method: the method used.
        noise_rotation: robust estimate of the per-axis rotation noise about the smoothed path, radians (at the
            mean information of the frames when weights or a covariance make them differ).
        noise_position: the same for position (position units).
        covariance_scale: when a covariance weighted the fit, ``(rotation, position)``: how many times the
            covariance's standard deviations the residuals about the smoothed path are (near 1 when the
            covariance is right and the motion is smooth at the chosen strength; real shake that the path keeps
            out counts as residual); ``None`` without a covariance.
        iterations: IRLS iterations run (all passes).
        converged: whether the last IRLS pass met its tolerance.
        noise_ratio: ``(rotation, position)``: the noise about the smoothed path (``noise_rotation``,
            ``noise_position``) over the data's own noise level from frame-to-frame differences
            (:func:`posekit.smooth.robust.difference_noise`); near 1 when the smoother kept the motion and removed
            the noise. ``None`` for fewer than 3 frames.
        warnings: messages about the result; a ``noise_ratio`` above 4 (the smoother removed motion as noise)
            is one, also issued as a :class:`SmoothWarning`.
        strength_per_frame: ``(N_in, 2)`` the strength at every input frame, seconds: column 0 rotation, column 1
            position (``inf``: a constant fitted best). The automatic spline strength follows the motion, so it
            varies; ``strength`` / ``strength_position`` are then its medians. Given strengths, and the window and
            SQUAD methods, give constant columns. (Also in the trajectory's ``extras`` as ``strength_rotation_s``
            and ``strength_position_s`` when the input timestamps are kept, so a posekit JSON file carries them.)
    """

    trajectory: Trajectory
    strength: float
    strength_position: float
    outliers: np.ndarray
    weights: np.ndarray
    roughness_before: Roughness
    roughness_after: Roughness
    method: str = "spline"
    noise_rotation: float = float("nan")
    noise_position: float = float("nan")
    covariance_scale: tuple[float, float] | None = None
    iterations: int = 0
    converged: bool = True
    noise_ratio: tuple[float, float] | None = None
    warnings: tuple[str, ...] = ()
    strength_per_frame: np.ndarray | None = None

    def to_dict(self, per_frame: bool = True) -> dict[str, Any]:
        """A JSON-ready summary; an infinite strength (a constant pose fitted best) is ``None``. Per-frame arrays: the
        outlier indices, and with ``per_frame`` the strength of every input frame (``"strength_per_frame_s"``:
        ``{"rotation": [...], "position": [...]}``, seconds, ``None`` for a constant). ``"strength_range_s"``
        gives each channel's ``[min, max]``."""
        spf = self.strength_per_frame
        extra: dict[str, Any] = {}
        if spf is not None and len(spf):
            extra["strength_range_s"] = {
                name: [_finite_or_none(float(spf[:, k].min())), _finite_or_none(float(spf[:, k].max()))]
                for k, name in enumerate(("rotation", "position"))}
            if per_frame:
                extra["strength_per_frame_s"] = {
                    name: [None if not math.isfinite(v) else v for v in spf[:, k].tolist()]
                    for k, name in enumerate(("rotation", "position"))}
        return {
            "method": self.method,
            "frames": len(self.trajectory),
            "strength_s": self.strength if math.isfinite(self.strength) else None,
            "strength_position_s": self.strength_position if math.isfinite(self.strength_position) else None,
            "outliers": [int(i) for i in self.outliers],
            "roughness_before": {"rotation_rad_s2": self.roughness_before.rotation,
                                 "position_s2": self.roughness_before.position},
            "roughness_after": {"rotation_rad_s2": self.roughness_after.rotation,
                                "position_s2": self.roughness_after.position},
            "noise_rotation_deg": math.degrees(self.noise_rotation) if np.isfinite(self.noise_rotation) else None,
            "noise_position": self.noise_position if np.isfinite(self.noise_position) else None,
            "covariance_scale": None if self.covariance_scale is None else
            {"rotation": self.covariance_scale[0], "position": self.covariance_scale[1]},
            "iterations": self.iterations,
            "converged": self.converged,
            "noise_ratio": None if self.noise_ratio is None else
            {"rotation": _finite_or_none(self.noise_ratio[0]), "position": _finite_or_none(self.noise_ratio[1])},
            "warnings": list(self.warnings),
        } | extra


class SmoothWarning(UserWarning):
    """A smoothing result that disagrees with the data (see :attr:`SmoothResult.warnings`)."""


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


class Noise(NamedTuple):
    """The noise about a smoothed path: per-axis ``rotation`` (radians) and ``position`` (position units) at the
    mean frame information, and ``covariance_scale`` (see :class:`SmoothResult`) or ``None``."""

    rotation: float = float("nan")
    position: float = float("nan")
    covariance_scale: tuple[float, float] | None = None


@dataclass(frozen=True)
class MethodOutput:
    """What one smoothing method returns to :func:`~posekit.smooth.smooth`, which adds the roughness.

    ``trajectory``: the smoothed trajectory; ``strength`` / ``strength_position``: the time constants used,
    seconds (the typical one when they vary along the path); ``outliers`` ``(K,)`` input frame indices; ``weights``
    ``(N_in,)`` robust weights in [0, 1]; ``strengths``: the strength of every input frame ``(N_in, 2)`` (rotation,
    position; seconds), or ``None`` where one strength holds for all.
    """

    trajectory: Trajectory
    strength: float
    strength_position: float
    outliers: np.ndarray
    weights: np.ndarray
    noise: Noise = Noise()
    iterations: int = 0
    converged: bool = True
    strengths: np.ndarray | None = None  # (N_in, 2) per input frame (rotation, position), seconds; None: constant


def angular_velocity(q: np.ndarray, t: np.ndarray) -> np.ndarray:
    """World-frame angular velocity ``log(q_{k+1} ⊗ q_k*) / h_k`` ``(N-1, 3)``, rad/s, of unit quaternions
    ``q`` ``(N, 4)`` (float64, contiguous) at times ``t`` ``(N,)``."""
    v = np.empty((len(t) - 1, 3))
    # a small trajectory's read-only array is copied: the one signature the smoother's calls compile too (a first
    # run compiles a kernel once per signature); a long one's is not (the copy would cost more than the compile)
    K.relative_steps(q if len(q) > K.SMALL else np.require(q, requirements="W"), v)
    v /= np.diff(t)[:, None]
    return v


def roughness(trajectory: Trajectory) -> Roughness:
    """RMS angular acceleration (rad/s²) and camera-centre acceleration (units/s²) of ``trajectory``.

    With ``ω_k = log(q_{k+1} ⊗ q_k*) / h_k`` (world frame, sign-safe), the angular acceleration at interior
    frame ``k`` is ``(ω_k − ω_{k−1}) / h̄_k``, ``h̄_k = (h_{k−1} + h_k)/2``; likewise for positions. The RMS is
    over the ``N − 2`` interior frames (0 for fewer than 3 frames).
    """
    trajectory = as_trajectory(trajectory)
    n = len(trajectory)
    if n < 3:
        return Roughness(0.0, 0.0)
    t = trajectory.timestamps
    q = np.ascontiguousarray(trajectory.quats, dtype=np.float64)
    hb = 0.5 * (t[2:] - t[:-2])
    w = angular_velocity(q, t)
    a_rot = np.linalg.norm(np.diff(w, axis=0), axis=1) / hb
    vel = np.diff(trajectory.positions.astype(np.float64), axis=0) / np.diff(t)[:, None]
    a_pos = np.linalg.norm(np.diff(vel, axis=0), axis=1) / hb
    return Roughness(float(np.sqrt(np.mean(a_rot**2))), float(np.sqrt(np.mean(a_pos**2))))

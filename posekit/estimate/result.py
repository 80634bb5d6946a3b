"""Result objects of the estimators: per-frame diagnostics and :class:`EstimateResult`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..trajectory import Trajectory

__all__ = ["FrameDiagnostics", "EstimateResult"]


def _num(x: Any) -> Any:
    if x is None:
        return None
    x = float(x)
    return None if not math.isfinite(x) else round(x, 9)


@dataclass
class FrameDiagnostics:
    """What the estimator did with one frame (kept for every frame, estimated or not).

    Attributes:
        name: image file as in scene.json; ``index``, ``timestamp`` (s) of the frame.
        ok: whether a pose was estimated; ``reason`` says why not (``None`` when ``ok``).
        n_points: correspondences used for the pose (ChArUco corners after outlier rejection; for features the
            inlier matches of all pairs touching this frame).
        n_detected: corners detected (ChArUco) or keypoints (features).
        n_outliers: corners rejected by the reprojection test after refinement.
        rms_px: RMS reprojection error of the used corners, pixels (features: RMS Sampson distance).
        sigma_px: per-coordinate noise estimate ``σ`` used to scale the covariance (``sqrt(Σ r² / (2n − 6))`` where
            ``error_correlation`` is 0).
        ids: ChArUco corner ids used ``(n,)``; ``image_points`` their refined pixel positions ``(n, 2)``.
        colmap_rotation_deg / colmap_position_m: difference between the pycolmap cross-check and this estimate;
            colmap_cov_ratio: our rotation covariance over pycolmap's (trace ratio, 1 = agreement).
        corners: (ChArUco) which corners the pose was computed from: ``"model"`` (the blurred-corner model fit,
            :mod:`posekit.estimate.corners`), ``"plain"`` (the detector's corners: the model fit was poor or fitted
            the board worse, see ``rms_model_px`` / ``rms_plain_px``), ``"subpix"`` (``corner_model=False``:
            cornerSubPix on a smoothed copy) or ``"detector"`` (``subpix=False``).
        blur_px, noise_grey: the image's blur (Gaussian σ, px) and noise (grey levels) estimated by the corner fits;
            n_model: corners the model fitted well.
        rms_model_px, rms_plain_px: reprojection RMS of the pose from the model's corners and from the detector's.
        error_correlation: (ChArUco) ``ρ`` of the corner errors' correlation between board neighbours, measured
            from the residuals (0 where the test finds no correlation); the covariance accounts for it (see
            :func:`posekit.estimate.charuco.correlated_covariance`).
        times: seconds per stage (``read``, ``detect``, ``solve``, ``corners`` (the model fit, part of
            ``refine``), ``refine``, ``check``).
    """

    name: str
    index: int
    timestamp: float
    ok: bool = False
    reason: str | None = None
    n_points: int = 0
    n_detected: int = 0
    n_outliers: int = 0
    rms_px: float = float("nan")
    sigma_px: float = float("nan")
    ids: np.ndarray | None = None
    image_points: np.ndarray | None = None
    colmap_rotation_deg: float | None = None
    colmap_position_m: float | None = None
    colmap_cov_ratio: float | None = None
    corners: str = ""
    blur_px: float = float("nan")
    noise_grey: float = float("nan")
    n_model: int = 0
    rms_model_px: float = float("nan")
    rms_plain_px: float = float("nan")
    error_correlation: float = 0.0
    times: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (corner ids included, pixel positions left out)."""
        out: dict[str, Any] = {
            "name": self.name,
            "index": self.index,
            "timestamp": _num(self.timestamp),
            "ok": self.ok,
            "reason": self.reason,
            "n_points": int(self.n_points),
            "n_detected": int(self.n_detected),
            "n_outliers": int(self.n_outliers),
            "rms_reprojection_px": _num(self.rms_px),
        }
        if self.corners:
            out["corners"] = self.corners
            for key in ("blur_px", "noise_grey", "rms_model_px", "rms_plain_px"):
                if math.isfinite(getattr(self, key)):
                    out[key] = _num(getattr(self, key))
            out["error_correlation"] = _num(self.error_correlation)
            if self.corners in ("model", "plain") and self.n_model:
                out["n_model"] = int(self.n_model)
        if self.ids is not None:
            out["ids"] = [int(i) for i in self.ids]
        if self.colmap_rotation_deg is not None:
            out["colmap_rotation_deg"] = _num(self.colmap_rotation_deg)
        if self.colmap_position_m is not None:
            out["colmap_position_m"] = _num(self.colmap_position_m)
        if self.colmap_cov_ratio is not None:
            out["colmap_cov_ratio"] = _num(self.colmap_cov_ratio)
        return out


@dataclass
class EstimateResult:
    """What :func:`posekit.estimate.from_scene` returns.

    Attributes:
        method: ``"charuco"`` or ``"features"``.
        trajectory: ``world_from_cam`` :class:`~posekit.trajectory.Trajectory` of the estimated frames only, with
            ``names`` (image files), ``covariance`` ``(N, 6, 6)`` (posekit's convention; ``None`` for features) and
            ``extras`` ``rms_reprojection_px`` ``(N,)``, ``n_points`` ``(N,)`` (and ``sigma_px`` for ChArUco).
            ChArUco: world = the board's frame. Features: world = the first estimated camera's frame and the
            positions are zeros (only orientations are estimated).
        frames: :class:`FrameDiagnostics` for every frame of the scene, in order, failed ones included.
        failures: image name → reason, for every frame without a pose.
        disagreements: name (a frame, or ``"a -> b"`` for a feature pair) → ``{"rotation_deg", ...}`` where the
            pycolmap cross-check and OpenCV differ by more than the thresholds.
        chained: (features) orientations from chaining consecutive relative rotations alone, same frame as
            ``trajectory`` (frames after a broken link are left out).
        options: the options used; ``pairs`` (features): per image pair diagnostics.
    """

    method: str
    trajectory: Trajectory | None
    frames: list[FrameDiagnostics]
    failures: dict[str, str]
    disagreements: dict[str, dict[str, float]]
    chained: Trajectory | None = None
    options: dict[str, Any] = field(default_factory=dict)
    pairs: list[dict[str, Any]] = field(default_factory=list)

    @property
    def n_estimated(self) -> int:
        return 0 if self.trajectory is None else len(self.trajectory)

    def to_dict(self, frames: bool = True) -> dict[str, Any]:
        """JSON-able summary: counts, ``failed`` (name → reason), ``rms_reprojection_px`` (median / max over the
        estimated frames), ``disagreements`` (a list of ``{"name", "rotation_deg", ...}``), options, and
        (``frames=True``) the per-frame diagnostics."""
        rms = np.array([f.rms_px for f in self.frames if f.ok], dtype=np.float64)
        out: dict[str, Any] = {
            "method": self.method,
            "n_frames": len(self.frames),
            "n_estimated": self.n_estimated,
            "n_failed": len(self.failures),
            "failed": dict(self.failures),
            "rms_reprojection_px": {
                "median": _num(np.median(rms)) if rms.size else None,
                "max": _num(np.max(rms)) if rms.size else None,
            },
            "disagreements": [
                {"name": k, **{kk: _num(vv) for kk, vv in v.items()}} for k, v in sorted(self.disagreements.items())
            ],
            "options": {k: v for k, v in self.options.items() if isinstance(v, (int, float, str, bool, type(None)))},
        }
        if self.chained is not None:
            out["n_chained"] = len(self.chained)
        if frames:
            out["frames"] = [f.to_dict() for f in self.frames]
        return out

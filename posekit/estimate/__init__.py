"""Camera orientation from images: ChArUco (target-based) and features (target-free), with pycolmap cross-checks.

Entry point: :func:`from_scene` on a scene folder (see :mod:`posekit.synth.scene` for the format)::

    result = from_scene("scene/", method="charuco")          # or method="features"
    result.trajectory        # world_from_cam Trajectory (+ covariance, names, extras)
    result.failures          # {image: reason} for frames without a pose
    result.to_dict()         # JSON-able summary

Progress protocol (both methods, also used by the CLI): ``progress`` is ``None``/``False`` (silent), ``True``
(a tqdm bar on stderr) or a callable ``progress(iterable, total) -> iterable`` wrapping the per-frame loop,
e.g. ``progress=lambda it, n: tqdm(it, total=n)``.
"""

from __future__ import annotations

import os
import time
from typing import Any

import numpy as np

from ..choices import EstimateMethod, names
from ..errors import PosekitError
from ._geometry import best_rotation_alignment, normalised_errors, rotation_errors
from .result import EstimateResult, FrameDiagnostics

__all__ = [
    "EstimateResult",
    "FrameDiagnostics",
    "METHODS",
    "best_rotation_alignment",
    "from_scene",
    "normalised_errors",
    "read_image",
    "rotation_errors",
]

METHODS = names(EstimateMethod)


def read_image(scene: Any, index: int) -> np.ndarray:
    """Frame ``index`` of a :class:`~posekit.synth.Scene` as a greyscale ``uint8`` image ``(height, width)``.

    An undecodable file or a size other than the camera's raises, naming the file and the scene.json field.
    """
    import cv2

    path = scene.image_path(index)
    field = f"{scene.root / 'scene.json'}: frames[{index}].file"
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except OSError as exc:
        raise PosekitError(f"{field}: image {path} cannot be read ({exc})") from None
    img = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE) if data.size else None
    if img is None:
        raise PosekitError(f"{field}: image {path} cannot be decoded (not an image file or corrupt)")
    if img.shape != (scene.camera.height, scene.camera.width):
        raise PosekitError(
            f"{field}: image {path} is {img.shape[1]}x{img.shape[0]}, camera.width x camera.height is "
            f"{scene.camera.width}x{scene.camera.height}"
        )
    return img


def from_scene(
    scene_dir: str | os.PathLike[str] | Any, method: str = "charuco", *, progress: Any = None, **options: Any
) -> EstimateResult:
    """Estimate camera poses for every frame of a scene folder.

    Args:
        scene_dir: a scene folder (or a :class:`posekit.synth.Scene` already read).
        method: ``"charuco"`` (needs a charuco target; options in
            :data:`posekit.estimate.charuco.CHARUCO_DEFAULTS`) or ``"features"`` (any scene; options in
            :data:`posekit.estimate.features.FEATURE_DEFAULTS`).
        progress: see the module docstring.
        options: method options; an unknown name or a wrong type raises.

    Returns:
        :class:`EstimateResult`: the ``world_from_cam`` trajectory of the frames estimated, diagnostics for all
        frames, failures by name, and pycolmap disagreements.
    """
    from ..synth.scene import Scene, read_scene, resolve_progress

    if not isinstance(method, str) or method not in METHODS:
        raise PosekitError(f"method: expected one of {', '.join(repr(m) for m in METHODS)}, got {method!r}")
    scene = scene_dir if isinstance(scene_dir, Scene) else read_scene(scene_dir)
    wrap = resolve_progress(progress)
    if method == "charuco":
        return _charuco(scene, wrap, options)
    from .features import estimate_features

    return estimate_features(scene, wrap, options)


def _charuco(scene: Any, wrap: Any, options: dict[str, Any]) -> EstimateResult:
    from ..pose import Pose
    from ..trajectory import Trajectory
    from .charuco import CharucoEstimator

    cam = scene.camera
    if not scene.target:
        raise PosekitError(
            f"{scene.root / 'scene.json'}: target: missing; method 'charuco' needs a charuco target "
            "(method 'features' needs none)"
        )
    est = CharucoEstimator(scene.target, cam.K, cam.dist, cam.width, cam.height, **options)
    frames: list[FrameDiagnostics] = []
    failures: dict[str, str] = {}
    disagreements: dict[str, dict[str, float]] = {}
    rvecs, tvecs, covs = [], [], []
    indices: Any = range(len(scene.frames))
    if wrap is not None:
        indices = wrap(indices, len(scene.frames))
    for i in indices:
        fr = scene.frames[i]
        t0 = time.perf_counter()
        img = read_image(scene, i)
        t_read = time.perf_counter() - t0
        diag, rvec, tvec, cov = est.estimate(img, fr.file, i, fr.timestamp)
        diag.times["read"] = t_read
        if diag.ok:
            rvecs.append(rvec)
            tvecs.append(tvec)
            covs.append(cov)
            if est.options["cross_check"]:
                assert rvec is not None and tvec is not None  # estimate() returns a pose for every ok frame
                dis = est.cross_check(diag, rvec, tvec, cov)
                if dis is not None:
                    disagreements[fr.file] = dis
        else:
            failures[fr.file] = str(diag.reason)
        frames.append(diag)
    ok = [f for f in frames if f.ok]
    traj = None
    if ok:
        cam_from_world = Pose.from_rvec_tvec(np.array(rvecs), np.array(tvecs))
        traj = Trajectory(
            [f.timestamp for f in ok],
            cam_from_world.inverse(),
            covariance=np.array(covs),
            names=[f.name for f in ok],
            extras={
                "rms_reprojection_px": np.array([f.rms_px for f in ok]),
                "n_points": np.array([f.n_points for f in ok], dtype=np.int64),
                "sigma_px": np.array([f.sigma_px for f in ok]),
            },
        )
    return EstimateResult("charuco", traj, frames, failures, disagreements, options=dict(est.options))

"""posekit's demo pipeline as a library function: render a scene, estimate, smooth, evaluate, plot.

:func:`run` does the work and returns a :class:`DemoResult`; it prints nothing (``posekit demo`` prints it).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import PosekitError

__all__ = ["run", "DemoResult", "DEMO_SCENE"]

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


@dataclass(frozen=True)
class DemoResult:
    """What :func:`run` made.

    Attributes:
        frames: frames rendered; estimated: frames estimated.
        smoothing: the :class:`posekit.smooth.SmoothResult` of the raw estimate.
        raw, smoothed: ``posekit eval``-style dicts (:meth:`posekit.evaluate.Evaluation.to_dict`) of the raw and
            smoothed trajectories against the ground truth.
        rows: ``[label, raw, smoothed, gain]`` per error (rotation RMSE/max in degrees, position in mm).
        files: what was written where.
        seconds: wall time.
    """

    frames: int
    estimated: int
    smoothing: Any
    raw: dict[str, Any]
    smoothed: dict[str, Any]
    rows: list[list[Any]]
    files: dict[str, str]
    seconds: float

    def to_dict(self) -> dict[str, Any]:
        """The ``posekit demo --json`` object."""
        return {
            "frames": self.frames, "estimated": self.estimated,
            "strength_s": self.smoothing.to_dict()["strength_s"],
            "outliers": [int(i) for i in self.smoothing.outliers], "raw": self.raw, "smoothed": self.smoothed,
            "gain": {"rotation_rmse": self.rows[0][3], "position_rmse": self.rows[2][3]}, "files": self.files,
            "seconds": round(self.seconds, 2),
        }


def _error_rows(raw: dict[str, Any], smoothed: dict[str, Any]) -> list[list[Any]]:
    rows = []
    for label, key, scale, unit in (("rotation", "rot_deg", 1.0, "deg"), ("position", "trans_m", 1000.0, "mm")):
        for stat in ("rmse", "max"):
            a = raw["ape"][key][stat] * scale
            b = smoothed["ape"][key][stat] * scale
            name = f"{label} {stat.upper() if stat == 'rmse' else stat} ({unit})"
            rows.append([name, a, b, a / b if b > 0 else None])
    return rows


def run(out_dir: str | Path = "posekit_demo", progress: Callable[[str], Any] | None = None) -> DemoResult:
    """Render :data:`DEMO_SCENE` into ``out_dir/scene``, estimate every frame (ChArUco), smooth with the default
    robust spline, evaluate raw and smoothed against the ground truth (APE, no alignment: both are in the board's
    frame), write the trajectories and plots into ``out_dir``.

    Args:
        out_dir: folder for the scene, the trajectories and the plots (created).
        progress: a callable ``stage -> progress`` giving the ``progress=`` argument of each stage
            (``"render"``: :func:`posekit.synth.render_scene`, ``"estimate"``: :func:`posekit.estimate.from_scene`);
            None: no progress reporting.
    """
    from .estimate import from_scene
    from .evaluate import evaluate
    from .io import read_trajectory, write_trajectory
    from .plot import plot_errors, plot_trajectories
    from .smooth import smooth
    from .synth import render_scene

    def stage(name: str) -> Any:
        return progress(name) if progress is not None else False

    t0 = time.perf_counter()
    root = Path(out_dir)
    if root.exists() and not root.is_dir():
        raise PosekitError(f"{out_dir}: exists and is not a folder")
    root.mkdir(parents=True, exist_ok=True)
    scene = render_scene(DEMO_SCENE, root / "scene", progress=stage("render"))
    est = from_scene(scene, method="charuco", progress=stage("estimate"))
    raw = est.trajectory
    if raw is None or len(raw) < 3:
        raise PosekitError(f"demo: only {est.n_estimated} frames were estimated; nothing to smooth")
    result = smooth(raw)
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
    return DemoResult(len(truth), len(raw), result, d_raw, d_smooth, _error_rows(d_raw, d_smooth), files,
                      time.perf_counter() - t0)

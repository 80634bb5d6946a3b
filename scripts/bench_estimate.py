"""Benchmark of posekit.estimate on the default synthetic scenes, one core (``cv2.setNumThreads(1)``).

ChArUco (800x600, ``synthetic_data/charuco_default.json``): ms per frame by stage (PNG decode, detect, solve,
refine = the blurred-corner model fit + LM on the model's and on the detector's corners + outlier test +
covariance) and frames per second, against the plain OpenCV
pipeline (default CharucoDetector + SQPnP + solvePnPRefineLM) and pycolmap's ``estimate_and_refine_absolute_pose``
on the same corners. Features (640x480, ``synthetic_data/textured_room.json``): detect, match, solve (E / H and
hypotheses), refine (loop-consistency selection + rotation_graph), and pycolmap's ``estimate_relative_pose`` on
the same matches. Every figure is the median of ``--repeats`` runs (default 5).

Run: ``PYTHONPATH=. python scripts/bench_estimate.py [--frames 30] [--repeats 5]``
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "synthetic_data"


def _median_runs(fn, repeats: int) -> dict[str, float]:
    runs = [fn() for _ in range(repeats)]
    return {k: statistics.median(r[k] for r in runs) for k in runs[0]}


def bench_charuco(folder: Path, repeats: int) -> dict[str, float]:
    """Median per-frame milliseconds by stage for ours, plain OpenCV and pycolmap."""
    import cv2

    from posekit.estimate import read_image
    from posekit.estimate.charuco import CharucoEstimator, plain_opencv_pose
    from posekit.estimate.colmap import colmap_absolute_pose, colmap_camera
    from posekit.synth import read_scene

    scene = read_scene(folder)
    cam = scene.camera
    blobs = [np.fromfile(scene.image_path(i), np.uint8) for i in range(len(scene.frames))]
    images = [read_image(scene, i) for i in range(len(scene.frames))]
    est = CharucoEstimator(scene.target, cam.K, cam.dist, cam.width, cam.height, cross_check=False)
    fast = CharucoEstimator(scene.target, cam.K, cam.dist, cam.width, cam.height, cross_check=False, detector="fast")
    plain_det = cv2.aruco.CharucoDetector(est.board)
    col_cam = colmap_camera(cam.K, cam.dist, cam.width, cam.height)
    n = len(images)

    def once() -> dict[str, float]:
        t = {"decode": 0.0, "detect": 0.0, "solve": 0.0, "refine": 0.0, "corners": 0.0, "plain": 0.0, "colmap": 0.0,
             "fast": 0.0}
        corr = []
        for blob in blobs:
            t0 = time.perf_counter()
            cv2.imdecode(blob, cv2.IMREAD_GRAYSCALE)
            t["decode"] += time.perf_counter() - t0
        for img in images:
            diag, rvec, tvec, cov = est.estimate(img)
            t["detect"] += diag.times.get("detect", 0.0)
            t["solve"] += diag.times.get("solve", 0.0)
            t["refine"] += diag.times.get("refine", 0.0) + diag.times.get("covariance", 0.0)
            t["corners"] += diag.times.get("corners", 0.0)
            if diag.ok:
                corr.append((diag.image_points, est.object_points[diag.ids]))
        for img in images:
            diag = fast.estimate(img)[0]
            t["fast"] += sum(v for k, v in diag.times.items() if k != "corners")  # "refine" includes "corners"
        for img in images:
            t0 = time.perf_counter()
            plain_opencv_pose(img, est.board, cam.K, cam.dist, plain_det)
            t["plain"] += time.perf_counter() - t0
        for pts, obj in corr:
            t0 = time.perf_counter()
            colmap_absolute_pose(pts, obj, col_cam)
            t["colmap"] += time.perf_counter() - t0
        out = {k: 1000 * v / n for k, v in t.items()}
        out["colmap"] = 1000 * t["colmap"] / max(len(corr), 1)
        return out

    once()  # warm-up
    return _median_runs(once, repeats)


def bench_features(folder: Path, repeats: int) -> dict[str, float]:
    from posekit.estimate import from_scene

    def once() -> dict[str, float]:
        r = from_scene(folder, method="features", cross_check=True)
        n = len(r.frames)
        keys = ("read", "detect", "match", "solve", "refine", "check")
        return {k: 1000 * sum(f.times.get(k, 0.0) for f in r.frames) / n for k in keys}

    return _median_runs(once, repeats)


def table(ch: dict[str, float], ft: dict[str, float], n_ch: int, n_ft: int) -> str:
    ours = ch["detect"] + ch["solve"] + ch["refine"]
    plain_fps = 1000 / ch["plain"]
    rows = [
        "| method | stage | ms / frame | note |",
        "| --- | --- | ---: | --- |",
        f"| ChArUco 800x600 ({n_ch} frames) | decode PNG | {ch['decode']:.2f} | cv2.imdecode |",
        f"| | detect | {ch['detect']:.2f} | CharucoDetector (OpenCV's parameters) |",
        f"| | solve | {ch['solve']:.3f} | SQPnP |",
        f"| | refine | {ch['refine']:.3f} | corner model + LM (model and plain corners) + outliers + covariance |",
        f"| | of which corner model | {ch['corners']:.3f} | blurred-corner fit per corner (numba) |",
        f"| | **total (images in memory)** | **{ours:.2f}** | **{1000 / ours:.0f} fps** |",
        f"| | total with PNG decode | {ours + ch['decode']:.2f} | {1000 / (ours + ch['decode']):.0f} fps |",
        f"| | total, detector='fast' | {ch['fast']:.2f} | {1000 / ch['fast']:.0f} fps (in memory) |",
        f"| | reference: plain OpenCV | {ch['plain']:.2f} | {plain_fps:.0f} fps; ours / plain time = "
        f"{ours / ch['plain']:.2f} |",
        f"| | reference: pycolmap absolute pose | {ch['colmap']:.3f} | same corners; vs our solve+refine: "
        f"{ch['colmap'] / (ch['solve'] + ch['refine']):.2f}x |",
    ]
    tot = ft["detect"] + ft["match"] + ft["solve"] + ft["refine"]
    rows += [
        f"| features 640x480 ({n_ft} frames, SIFT) | detect | {ft['detect']:.1f} | SIFT, 2000 features |",
        f"| | match | {ft['match']:.1f} | 3 pairs per frame, ratio test |",
        f"| | solve | {ft['solve']:.1f} | E (USAC) + H, hypotheses |",
        f"| | refine | {ft['refine']:.2f} | loop consistency + rotation_graph |",
        f"| | **total** | **{tot:.1f}** | **{1000 / tot:.1f} fps** |",
        f"| | reference: pycolmap relative pose | {ft['check']:.1f} | same matches; vs our solve: "
        f"{ft['check'] / ft['solve']:.2f}x |",
    ]
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> str:
    """Render the scenes, time both methods and print (and return) the markdown table."""
    import cv2

    from posekit.synth import render_scene

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=30, help="ChArUco frames (default 30)")
    ap.add_argument("--room-frames", type=int, default=16, help="textured-room frames (default 16)")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    with tempfile.TemporaryDirectory() as tmp:
        ch_dir = render_scene(DATA / "charuco_default.json", Path(tmp) / "charuco", frames=args.frames)
        ft_dir = render_scene(DATA / "textured_room.json", Path(tmp) / "room", frames=args.room_frames)
        ch = bench_charuco(ch_dir, args.repeats)
        ft = bench_features(ft_dir, max(1, args.repeats // 2))
    text = table(ch, ft, args.frames, args.room_frames)
    print(text)
    return text


if __name__ == "__main__":
    main()

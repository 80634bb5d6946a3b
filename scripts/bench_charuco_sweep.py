"""ChArUco accuracy against plain OpenCV over a blur / noise sweep, on two independent image formations.

For every image formation (``posekit``: :mod:`posekit.synth.render`, 3x supersampled; ``warped``:
:mod:`posekit.synth.warped`, OpenCV's board image warped at 2x, no code shared with the first), lens (pinhole;
barrel distortion ``k1 = −0.25, k2 = 0.08``), blur σ (px) and noise σ (grey levels), a 30-frame 800x600 scene is
rendered in memory and both estimators run on the same images: posekit's :class:`CharucoEstimator` and the plain
OpenCV pipeline (:func:`posekit.estimate.charuco.plain_opencv_pose`: default CharucoDetector + SQPnP +
solvePnPRefineLM). Reported per scene: the median rotation error of each (degrees, over the frames both
estimated), their ratio (posekit / plain; the target is ≤ 0.75), posekit's mean rotation NEES
``δθᵀ Σ_θ⁻¹ δθ`` (3 when the covariance is consistent; the target is 2.1–4.2) and the frames that fell back to the
plain corners.

Run: ``PYTHONPATH=. python scripts/bench_charuco_sweep.py [--frames 30] [--quick] [--seeds 0 1 2]
[--formation warped] [--lens barrel] [--blur 0.8] [--noise 2.5]``
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Iterator
from typing import Any

import numpy as np

TARGET = {"type": "charuco", "squares_x": 8, "squares_y": 6, "square_length": 0.035, "marker_length": 0.026,
          "dictionary": "DICT_5X5_100"}
WIDTH, HEIGHT, F = 800, 600, 700.0
LENSES = {"pinhole": [0.0, 0.0, 0.0, 0.0, 0.0], "barrel": [-0.25, 0.08, 0.0, 0.0, 0.0]}
BLURS = (0.0, 0.4, 0.8, 1.2, 1.6)
NOISES = (1.0, 2.5, 4.0)


def camera_matrix() -> np.ndarray:
    return np.array([[F, 0.0, (WIDTH - 1) / 2], [0.0, F, (HEIGHT - 1) / 2], [0.0, 0.0, 1.0]])


def posekit_frames(lens: str, blur: float, noise: float, n: int, seed: int) -> Iterator[tuple[np.ndarray, Any]]:
    """``(image, R_cw)`` of a scene from posekit's renderer (an orbit like ``charuco_default``)."""
    from posekit.synth.render import Renderer
    from posekit.synth.spec import spec_from_dict

    spec = spec_from_dict({
        "name": "sweep", "seed": seed,
        "camera": {"width": WIDTH, "height": HEIGHT, "fx": F, "fy": F, "dist": LENSES[lens]},
        "target": TARGET,
        "motion": {"type": "orbit", "frames": n, "fps": 30.0 * (n - 1) / 59 if n > 1 else 30.0,
                   "distance": {"start": 0.36, "amplitude": 0.04, "cycles": 1.0},
                   "tilt_deg": {"start": 22.0, "amplitude": 8.0, "cycles": 2.0}, "azimuth_deg": [0.0, 300.0],
                   "roll_deg": {"start": 0.0, "amplitude": 10.0, "cycles": 1.5},
                   "shake": {"rotation_deg": 0.4, "translation_m": 0.002, "frequency_hz": 2.0}},
        "render": {"supersample": 3, "background": 0.45, "px_per_square": 96},
        "degradations": {"noise_sigma": noise, "blur_sigma": [blur, blur], "gain": [0.9, 1.1]},
    })
    r = Renderer(spec)
    for i in range(n):
        R_cw = r.groundtruth.world_from_cam[i].rotation_matrix.T
        yield r.render(i), R_cw


def warped_frames(lens: str, blur: float, noise: float, n: int, seed: int) -> Iterator[tuple[np.ndarray, Any]]:
    """``(image, R_cw)`` of a scene from the independent warped image formation."""
    import cv2

    from posekit.synth.warped import WarpedCharuco, orbit_poses

    w = WarpedCharuco(TARGET, camera_matrix(), np.array(LENSES[lens]), WIDTH, HEIGHT)
    rvecs, tvecs = orbit_poses(TARGET, n, seed)
    rng = np.random.default_rng([seed, 77])
    for i in range(n):
        yield w.render(rvecs[i], tvecs[i], blur, noise, rng), cv2.Rodrigues(rvecs[i])[0]


FORMATIONS = {"posekit": posekit_frames, "warped": warped_frames}


def _angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra @ Rb.T) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def run_scene(formation: str, lens: str, blur: float, noise: float, n: int = 30, seed: int = 0,
              **options: Any) -> dict[str, Any]:
    """Both estimators on one scene: medians, ratio, NEES, fallbacks and per-frame times."""
    import cv2

    from posekit.estimate.charuco import CharucoEstimator, plain_opencv_pose

    K, dist = camera_matrix(), np.array(LENSES[lens])
    est = CharucoEstimator(TARGET, K, dist, WIDTH, HEIGHT, cross_check=False, **options)
    det = cv2.aruco.CharucoDetector(est.board)
    e_ours, e_plain, nees, paths, t_corner = [], [], [], [], []
    for img, R_cw in FORMATIONS[formation](lens, blur, noise, n, seed):
        diag, rvec, _, cov = est.estimate(img)
        plain = plain_opencv_pose(img, est.board, K, dist, det)
        if not diag.ok or plain is None:
            continue
        R = cv2.Rodrigues(rvec)[0]
        e_ours.append(_angle_deg(R, R_cw))
        e_plain.append(_angle_deg(cv2.Rodrigues(plain[0])[0], R_cw))
        # posekit's convention: R_wc_true = exp(δθ) R_wc
        d = cv2.Rodrigues(R_cw.T @ R)[0].ravel()
        nees.append(float(d @ np.linalg.solve(cov[:3, :3], d)))
        paths.append(getattr(diag, "corners", ""))
        t_corner.append(diag.times.get("corners", 0.0))
    mo, mp = float(np.median(e_ours)), float(np.median(e_plain))
    return {"formation": formation, "lens": lens, "blur": blur, "noise": noise, "n": len(e_ours),
            "seed": seed, "ours": mo, "plain": mp, "ratio": mo / mp, "nees": float(np.mean(nees)),
            "nees_frames": nees,
            "fallback": sum(p == "plain" for p in paths), "corners_ms": 1000 * float(np.median(t_corner)),
            "worse_frames": int(np.sum(np.array(e_ours) > np.array(e_plain)))}


def sweep(blurs=BLURS, noises=NOISES, formations=tuple(FORMATIONS), lenses=tuple(LENSES), n: int = 30,
          seeds=(0,), **options: Any) -> list[dict[str, Any]]:
    rows = []
    for formation in formations:
        for lens in lenses:
            for blur in blurs:
                for noise in noises:
                    for seed in seeds:
                        rows.append(run_scene(formation, lens, blur, noise, n, seed, **options))
    return rows


def table(rows: list[dict[str, Any]]) -> str:
    out = ["| image formation | lens | blur σ (px) | noise σ | frames | posekit median (°) | plain OpenCV median (°)"
           " | posekit / plain | rotation NEES (3 = ideal) | fallback frames |",
           "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for r in rows:
        flag = "" if r["ratio"] <= 0.75 else " ✗"
        out.append(f"| {r['formation']} | {r['lens']} | {r['blur']:.1f} | {r['noise']:g} | {r['n']} | "
                   f"{r['ours']:.4f} | {r['plain']:.4f} | {r['ratio']:.2f}{flag} | {r['nees']:.2f} | "
                   f"{r['fallback']} |")
    ratios = np.array([r["ratio"] for r in rows])
    nees = np.array([r["nees"] for r in rows])
    in_range = int(np.sum((nees >= 2.1) & (nees <= 4.2)))
    out += ["", f"{len(rows)} scenes: ratio posekit / plain OpenCV median {np.median(ratios):.2f}, worst "
            f"{ratios.max():.2f} (target ≤ 0.75: met in {int(np.sum(ratios <= 0.75))} of {len(rows)}); "
            f"rotation NEES per scene {nees.min():.2f}–{nees.max():.2f} (target 2.1–4.2: met in {in_range} of "
            f"{len(rows)}); corner refinement {np.median([r['corners_ms'] for r in rows]):.2f} ms / frame (median)."]
    # the mean NEES of 30 frames is itself a noisy figure (its spread over seeds of one configuration is about
    # ±1): pooled over every frame of an image formation it says whether the covariance is calibrated
    pooled = []
    for formation in dict.fromkeys(r["formation"] for r in rows):
        for lens in dict.fromkeys(r["lens"] for r in rows):
            frames = [v for r in rows if r["formation"] == formation and r["lens"] == lens for v in r["nees_frames"]]
            if frames:
                pooled.append(f"{formation} {lens} {np.mean(frames):.2f} ({len(frames)} frames)")
    out.append("Rotation NEES pooled over all frames: " + "; ".join(pooled) + ".")
    seeds = sorted({r["seed"] for r in rows})
    if len(seeds) > 1:
        out.append(f"Per configuration over seeds {', '.join(map(str, seeds))}:")
        for key in dict.fromkeys((r["formation"], r["lens"], r["blur"], r["noise"]) for r in rows):
            sel = [r for r in rows if (r["formation"], r["lens"], r["blur"], r["noise"]) == key]
            out.append(f"- {key[0]} {key[1]} blur {key[2]:.1f} noise {key[3]:g}: NEES per seed "
                       + " ".join(f"{r['nees']:.2f}" for r in sel)
                       + ", ratio per seed " + " ".join(f"{r['ratio']:.2f}" for r in sel))
    return "\n".join(out)


def main(argv: list[str] | None = None) -> str:
    import cv2

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0], help="scene seeds (default 0)")
    ap.add_argument("--quick", action="store_true", help="blur 0, 0.9, 1.6 and noise 1, 4 only")
    ap.add_argument("--formation", choices=tuple(FORMATIONS), nargs="+", default=list(FORMATIONS))
    ap.add_argument("--lens", choices=tuple(LENSES), nargs="+", default=list(LENSES))
    ap.add_argument("--blur", type=float, nargs="+", help="blur σ values (px; default the sweep's)")
    ap.add_argument("--noise", type=float, nargs="+", help="noise σ values (grey levels; default the sweep's)")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    t0 = time.perf_counter()
    blurs = args.blur or ((0.0, 0.9, 1.6) if args.quick else BLURS)
    noises = args.noise or ((1.0, 4.0) if args.quick else NOISES)
    rows = sweep(blurs, noises, tuple(args.formation), tuple(args.lens), n=args.frames, seeds=tuple(args.seeds))
    text = table(rows) + f"\nSweep time {time.perf_counter() - t0:.0f} s."
    print(text)
    return text


if __name__ == "__main__":
    main()

"""Write the synthetic KITTI-format drive of ``tests/data/`` (``drive-gt.kitti.txt``, ``drive-odom_a.kitti.txt``,
``drive-odom_b.kitti.txt``): a ground truth long enough for the KITTI metric's 800 m segments and two odometry
estimates of it with known kinds of drift. Seeded: the same bytes on every run.

KITTI's conventions: one row-major 3x4 ``[R | t]`` a line (the camera's pose in the first camera's frame, i.e.
world_from_cam with the world = camera 0), camera x right, y down, z forward, so the car drives in the x-z plane and
turns about -y; 10 Hz frames. The truth: 600 frames at 1.5 m a frame (15 m/s, 54 km/h), 899 m on a road of gentle
curves with a little pitch over hills. ``odom_a``: 0.4 % too long a step and a heading random walk of 0.01° a
frame (``numpy.random.default_rng(28)``); ``odom_b``: 1.5 % too long and a random walk of 0.04° a frame
(``default_rng(29)``). Values are written with 9 significant digits.

    python scripts/make_drive_data.py [--out tests/data]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

N, STEP = 600, 1.5


def _rot_y(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((a.size, 3, 3))
    R[:, 0, 0], R[:, 0, 2], R[:, 1, 1], R[:, 2, 0], R[:, 2, 2] = c, s, 1.0, -s, c
    return R


def _rot_x(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((a.size, 3, 3))
    R[:, 0, 0], R[:, 1, 1], R[:, 1, 2], R[:, 2, 1], R[:, 2, 2] = 1.0, c, -s, s, c
    return R


def drive(heading: np.ndarray, pitch: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Rotations ``(N, 3, 3)`` and centres ``(N, 3)`` of a car that moves ``step`` m along its own z a frame."""
    R = _rot_y(heading) @ _rot_x(pitch)
    forward = R[:, :, 2]  # the camera's z axis in the world
    centres = np.vstack([np.zeros(3), np.cumsum(step * forward[1:], axis=0)])
    return R, centres


def write(path: Path, R: np.ndarray, t: np.ndarray) -> None:
    rows = np.concatenate([R, t[:, :, None]], axis=2).reshape(-1, 12)
    path.write_text("".join(" ".join(f"{v:.9g}" for v in row) + "\n" for row in rows))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "tests" / "data")
    args = ap.parse_args()
    k = np.arange(N)
    heading = 0.5 * np.sin(k / 90.0) + 0.3 * np.sin(k / 37.0)
    pitch = 0.02 * np.sin(k / 55.0)
    R, t = drive(heading, pitch, STEP)
    write(args.out / "drive-gt.kitti.txt", R, t)
    for name, scale, walk_deg, seed in (("odom_a", 1.004, 0.01, 28), ("odom_b", 1.015, 0.04, 29)):
        rng = np.random.default_rng(seed)
        h = heading + np.cumsum(rng.normal(scale=np.deg2rad(walk_deg), size=N))
        Re, te = drive(h, pitch, STEP * scale)
        write(args.out / f"drive-{name}.kitti.txt", Re, te)
    print(f"wrote drive-gt / drive-odom_a / drive-odom_b .kitti.txt into {args.out} ({N} frames, "
          f"{np.sum(np.linalg.norm(np.diff(t, axis=0), axis=1)):.1f} m)")


if __name__ == "__main__":
    main()

"""Benchmark of posekit.smooth (issue 7): the default method (robust spline, strength chosen by GCV) on 1,000,
10,000 and 100,000 poses, and how its time grows.

The trajectories are noisy versions of a smooth ground truth (sums of sinusoids in rotation vector and position,
30 Hz timestamps jittered by ±20 %, 1° RMS rotation noise, 5 mm position noise, 1 % outliers of 15°, random
quaternion signs). For each size: the median wall time of ``smooth(traj)`` (automatic strength), its CPU time
(less disturbed by other load on the machine), the wall time of ``smooth(traj, strength=...)`` at the chosen
strength (the fit alone: the reference), the time per pose, the growth against the previous size (CPU time ratio
over size ratio: 1.0 is linear; below 1 the fixed cost of choosing the strength is being amortised), and the
accuracy gain (raw RMSE / smoothed RMSE against the truth), so that the timings are of real work. numba runs on
one thread.

Target: 100,000 poses in under 10 s on one core, growing linearly. Prints a markdown table; ``main()`` returns it.
Run: ``python scripts/bench_smooth.py``.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

import posekit.quat as Q
from posekit.pose import Pose
from posekit.smooth import smooth
from posekit.trajectory import Trajectory

SIZES = (1_000, 10_000, 100_000)


def _median_time(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    """Median wall time and median CPU time (this process) of ``fn()``, seconds."""
    wall, cpu = [], []
    for _ in range(repeat):
        start, start_cpu = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return float(np.median(wall)), float(np.median(cpu))


def make_noisy(n: int, seed: int = 0) -> tuple[Trajectory, Trajectory]:
    """(truth, noisy) of ``n`` poses (see the module docstring)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 30.0 + rng.uniform(-0.2, 0.2, n) / 30.0
    t[0] = 0.0
    f, a, ph = rng.uniform(0.005, 0.1, (3, 3)), rng.uniform(0.1, 0.4, (3, 3)), rng.uniform(0, 2 * np.pi, (3, 3))
    rv = np.sum(a * np.sin(2 * np.pi * f * t[:, None, None] + ph), axis=1)
    fp, ap = rng.uniform(0.005, 0.1, (3, 3)), rng.uniform(0.05, 0.3, (3, 3))
    pos = np.sum(ap * np.sin(2 * np.pi * fp * t[:, None, None] + ph), axis=1)
    truth = Trajectory(t, Pose(Q.from_rotvec(rv), pos))
    q = Q.multiply(Q.from_rotvec(rng.normal(0, np.deg2rad(1.0) / np.sqrt(3), (n, 3))), truth.quats)
    idx = rng.choice(n, max(1, n // 100), replace=False)
    ax = rng.normal(size=(len(idx), 3))
    q[idx] = Q.multiply(Q.from_rotvec(ax / np.linalg.norm(ax, axis=1, keepdims=True) * np.deg2rad(15)), q[idx])
    q *= np.where(rng.random(n) < 0.5, -1.0, 1.0)[:, None]
    p = pos + rng.normal(0, 0.005 / np.sqrt(3), (n, 3))
    return truth, Trajectory(t, Pose(q, p))


def four_segments(seed: int = 0, seconds: float = 50.0, rate: float = 30.0
                  ) -> tuple[Trajectory, Trajectory, np.ndarray]:
    """(truth, noisy, segment index ``(N,)``) of a recording whose motion changes (issue 15): ``seconds`` each of
    static, an 8°/s pan about z (moving 0.1 m/s along x), a shake (a chirp from 1.5 to 2.3 Hz, 1.5° / 1.0° about x / y
    and 1 cm along y), static again; 1° RMS rotation noise, 5 mm RMS position noise, 1 % outliers of 15°."""
    rng = np.random.default_rng(seed)
    n = int(round(4 * seconds * rate))
    t = np.arange(n) / rate
    seg = np.minimum((t // seconds).astype(int), 3)
    ang = np.zeros((n, 3))
    pos = np.zeros((n, 3))
    tp = np.clip(t - seconds, 0.0, seconds)
    ang[:, 2] = np.deg2rad(8.0) * tp
    pos[:, 0] = 0.1 * tp
    ts = np.clip(t - 2 * seconds, 0.0, seconds)
    inside = seg == 2
    phase = 2 * np.pi * (1.5 * ts + 0.4 * ts**2 / seconds)
    ang[:, 0] += np.where(inside, np.deg2rad(1.5) * np.sin(phase), 0.0)
    ang[:, 1] += np.where(inside, np.deg2rad(1.0) * np.cos(1.3 * phase), 0.0)
    pos[:, 1] += np.where(inside, 0.01 * np.sin(phase + 1.0), 0.0)
    truth = Trajectory(t, Pose(Q.from_rotvec(ang), pos))
    q = Q.multiply(Q.from_rotvec(rng.normal(0, np.deg2rad(1.0) / np.sqrt(3), (n, 3))), truth.quats)
    idx = rng.choice(n, max(1, n // 100), replace=False)
    ax = rng.normal(size=(len(idx), 3))
    q[idx] = Q.multiply(Q.from_rotvec(ax / np.linalg.norm(ax, axis=1, keepdims=True) * np.deg2rad(15)), q[idx])
    p = pos + rng.normal(0, 0.005 / np.sqrt(3), (n, 3))
    return truth, Trajectory(t, Pose(q, p)), seg


def segment_rmse(result: object, truth: Trajectory, seg: np.ndarray) -> np.ndarray:
    """``(segments, 2)``: RMS rotation error (degrees) and position error (mm) of ``result`` (a trajectory or a
    SmoothResult) against ``truth`` over each segment of ``seg``."""
    r = np.rad2deg(Q.angle_between(result.quats, truth.quats))  # type: ignore[attr-defined]
    d = np.linalg.norm(result.positions - truth.positions, axis=1) * 1000.0  # type: ignore[attr-defined]
    return np.array([[np.sqrt(np.mean(r[seg == k] ** 2)), np.sqrt(np.mean(d[seg == k] ** 2))]
                     for k in range(int(seg.max()) + 1)])


def _rms(a: Trajectory, b: Trajectory) -> tuple[float, float]:
    r = np.rad2deg(Q.angle_between(a.quats, b.quats))
    p = np.linalg.norm(a.positions - b.positions, axis=1)
    return float(np.sqrt(np.mean(r * r))), float(np.sqrt(np.mean(p * p)))


def main(repeat: int = 3) -> str:
    warm_truth, warm = make_noisy(200, seed=99)
    smooth(warm)  # compile the numba kernels (cached on disk after the first run)
    smooth(warm, strength=0.2)
    rows = []
    prev: tuple[int, float] | None = None
    for n in SIZES:
        truth, noisy = make_noisy(n, seed=1)
        reps = repeat if n < 100_000 else max(1, repeat)
        res = smooth(noisy)
        t_auto, c_auto = _median_time(lambda noisy=noisy: smooth(noisy), reps)
        fixed = (res.strength, res.strength_position)
        t_fixed, _ = _median_time(lambda noisy=noisy, fixed=fixed: smooth(noisy, strength=fixed), reps)
        raw_r, raw_p = _rms(noisy, truth)
        sm_r, sm_p = _rms(res.trajectory, truth)
        growth = "-" if prev is None else f"{(c_auto / prev[1]) / (n / prev[0]):.2f}"
        rows.append([
            f"{n:,}", f"{t_auto:.3f} s", f"{c_auto:.3f} s", f"{t_fixed:.3f} s", f"{t_auto / t_fixed:.2f}x",
            f"{c_auto / n * 1e6:.1f} µs", growth, f"{res.strength:.3g} / {res.strength_position:.3g} s",
            f"{raw_r / sm_r:.1f}x / {raw_p / sm_p:.1f}x", "yes" if n != 100_000 or t_auto < 10 else "NO",
        ])
        prev = (n, c_auto)
    head = ["poses", "smooth() auto strength", "CPU time", "fixed strength (reference)", "auto / fixed",
            "CPU per pose", "growth (CPU time ratio / size ratio)", "chosen strength rot / pos", "RMSE gain rot / pos",
            "< 10 s at 100k"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(" --- " for _ in head) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    table = "\n".join(lines)
    print(table)
    return table


if __name__ == "__main__":
    main()

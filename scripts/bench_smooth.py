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

Target: 100,000 poses in under 10 s on one core, growing linearly. Then (issue 15) `posekit smooth IN.tum -o OUT.tum`
on 10,000 to 1,000,000 poses, reading and writing included, in a fresh interpreter on one core: wall time, peak
resident memory above the baseline (targets: 1,000,000 poses under 10 s (issue 30), at most 600 bytes per pose), and the
four-segment recording's errors against the best strength per segment. Prints markdown tables; ``main()`` returns
them. Run: ``python scripts/bench_smooth.py``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

import posekit.quat as Q
from posekit.pose import Pose
from posekit.smooth import smooth
from posekit.trajectory import Trajectory

ROOT = Path(__file__).resolve().parents[1]
SIZES = (1_000, 10_000, 100_000)
LONG_SIZES = (10_000, 100_000, 1_000_000)  # issue 15: `posekit smooth IN.tum -o OUT.tum`, reading and writing included
# 1,000,000 poses under 10 s on one core (issue 30; issue 15 asked 20 s), at most 600 B per pose
LONG_TARGET_S, LONG_TARGET_BYTES = 10.0, 600.0

# one `posekit smooth` in a fresh interpreter on one core: its wall time and its peak resident memory
_CLI = """
import resource, sys, time
t0 = time.perf_counter()
from posekit.cli import main
try:
    main(["smooth", sys.argv[1], "-o", sys.argv[2], "--quiet"])
except SystemExit as e:
    if e.code:
        raise
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
try:  # the peak of this program's own memory (ru_maxrss also counts the parent's at fork, before exec)
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            peak = int(line.split()[1]) * 1024
except OSError:
    pass
print(time.perf_counter() - t0, peak)
"""


def _median_time(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    """Median wall time and median CPU time (this process) of ``fn()``, seconds."""
    wall, cpu = [], []
    for _ in range(repeat):
        start, start_cpu = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return float(np.median(wall)), float(np.median(cpu))


def _motion(n: int, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """:func:`make_noisy`'s draws: times ``(n,)``, then ``(3 terms, 3 axes)`` the rotation's frequencies (Hz),
    amplitudes (rad) and phases (shared by the position), and the position's frequencies and amplitudes (m)."""
    t = np.arange(n) / 30.0 + rng.uniform(-0.2, 0.2, n) / 30.0
    t[0] = 0.0
    f, a, ph = rng.uniform(0.005, 0.1, (3, 3)), rng.uniform(0.1, 0.4, (3, 3)), rng.uniform(0, 2 * np.pi, (3, 3))
    fp, ap = rng.uniform(0.005, 0.1, (3, 3)), rng.uniform(0.05, 0.3, (3, 3))
    return t, f, a, ph, fp, ap


def make_noisy(n: int, seed: int = 0) -> tuple[Trajectory, Trajectory]:
    """(truth, noisy) of ``n`` poses (see the module docstring)."""
    rng = np.random.default_rng(seed)
    t, f, a, ph, fp, ap = _motion(n, rng)
    rv = np.sum(a * np.sin(2 * np.pi * f * t[:, None, None] + ph), axis=1)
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
    static, an 8°/s pan about z (moving 0.1 m/s along x), a shake (a chirp from 1.5 to 2.3 Hz, 1.5° / 1.0° about the
    camera's x / y, composed after the pan's end orientation, and 1 cm along y; it starts and stops abruptly), static
    again; 1° RMS rotation noise, 5 mm RMS position noise, 1 % outliers of 15°. (Until 2026-12-21 the shake's
    rotation vector was added to the pan's, 400° about z by then, which shrank the rotation shake to about a tenth.)"""
    rng = np.random.default_rng(seed)
    n = int(round(4 * seconds * rate))
    t = np.arange(n) / rate
    seg = np.minimum((t // seconds).astype(int), 3)
    pan = np.zeros((n, 3))
    shake = np.zeros((n, 3))
    pos = np.zeros((n, 3))
    tp = np.clip(t - seconds, 0.0, seconds)
    pan[:, 2] = np.deg2rad(8.0) * tp
    pos[:, 0] = 0.1 * tp
    ts = np.clip(t - 2 * seconds, 0.0, seconds)
    inside = seg == 2
    phase = 2 * np.pi * (1.5 * ts + 0.4 * ts**2 / seconds)
    shake[:, 0] = np.where(inside, np.deg2rad(1.5) * np.sin(phase), 0.0)
    shake[:, 1] = np.where(inside, np.deg2rad(1.0) * np.cos(1.3 * phase), 0.0)
    pos[:, 1] += np.where(inside, 0.01 * np.sin(phase + 1.0), 0.0)
    truth = Trajectory(t, Pose(Q.multiply(Q.from_rotvec(pan), Q.from_rotvec(shake)), pos))
    q = Q.multiply(Q.from_rotvec(rng.normal(0, np.deg2rad(1.0) / np.sqrt(3), (n, 3))), truth.quats)
    idx = rng.choice(n, max(1, n // 100), replace=False)
    ax = rng.normal(size=(len(idx), 3))
    q[idx] = Q.multiply(Q.from_rotvec(ax / np.linalg.norm(ax, axis=1, keepdims=True) * np.deg2rad(15)), q[idx])
    p = pos + rng.normal(0, 0.005 / np.sqrt(3), (n, 3))
    return truth, Trajectory(t, Pose(q, p)), seg


def at_speed(n: int, speed: float, seed: int = 0) -> tuple[Trajectory, Trajectory]:
    """(truth, noisy) of ``n`` poses at 30 Hz moving at ``speed`` (0: a camera that stands still; 1: turns of about
    0.3 rad/s and 0.2 m/s; 5: five times that), 1° RMS rotation and 5 mm RMS position noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 30.0
    rv = np.column_stack([speed * 0.4 * np.sin(0.7 * t), speed * 0.3 * np.sin(1.1 * t + 1), speed * 0.2 * t])
    pos = np.column_stack([speed * 0.1 * t, speed * 0.2 * np.sin(0.5 * t), np.zeros(n)])
    truth = Trajectory(t, Pose(Q.from_rotvec(rv), pos))
    q = Q.multiply(Q.from_rotvec(rng.normal(0, np.deg2rad(1.0) / np.sqrt(3), (n, 3))), truth.quats)
    p = pos + rng.normal(0, 0.005 / np.sqrt(3), (n, 3))
    return truth, Trajectory(t, Pose(q, p))


def sweep(lengths: tuple[int, ...] = (10, 1_000, 100_000, 2_000_000),
          speeds: tuple[float, ...] = (0.0, 0.2, 1.0, 5.0)) -> str:
    """Issue 15's sweep of lengths and speeds: the default `smooth` against its input, RMSE against the truth (a
    result worse than its input is marked), and whether it warned."""
    import warnings

    head = ["poses", "speed", "rotation RMSE raw -> smoothed (°)", "position RMSE raw -> smoothed (mm)",
            "strength rot / pos (median, s)", "warnings", "no worse than the input"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(" --- " for _ in head) + "|"]
    for n in lengths:
        for speed in speeds:
            truth, noisy = at_speed(n, speed, seed=n % 1000 + int(10 * speed))
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                res = smooth(noisy, covariance=False)
            raw_r, raw_p = _rms(noisy, truth)
            sm_r, sm_p = _rms(res.trajectory, truth)
            ok = "yes" if sm_r < raw_r and sm_p < raw_p else "NO"
            lines.append(f"| {n:,} | {speed:g} | {raw_r:.3f} -> {sm_r:.3f} | {raw_p * 1e3:.2f} -> {sm_p * 1e3:.2f} | "
                         f"{res.strength:.3g} / {res.strength_position:.3g} | {len(caught)} | {ok} |")
            del truth, noisy, res
    return "\n".join(lines)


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


def _cli_run(src: Path, dst: Path) -> tuple[float, float]:
    """Wall seconds (interpreter start excluded, imports included) and peak resident bytes of one `posekit smooth`."""
    env = dict(os.environ, NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", _CLI, str(src), str(dst)], capture_output=True, text=True, env=env,
                         check=True)
    wall, peak = out.stdout.split()[-2:]
    return float(wall), float(peak)


def long_recordings(sizes: tuple[int, ...] = LONG_SIZES) -> str:
    """Issue 15's memory and time targets: `posekit smooth IN.tum -o OUT.tum` (reading and writing included) on
    noisy recordings of ``sizes`` poses, each in a fresh interpreter on one core. The memory per pose is the peak
    resident memory above that of the same command on a 10-pose file (the interpreter, posekit, numba and its
    compiled kernels: the baseline), over the poses; growth is the time per pose against the previous size, and the
    memory added per pose added since the previous size (a block's working memory, fixed, is reached by 35,000
    poses)."""
    from posekit.io import read_trajectory, write_trajectory

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        _, tiny = make_noisy(10, seed=5)
        write_trajectory(d / "tiny.tum", tiny)
        _cli_run(d / "tiny.tum", d / "tiny_out.tum")  # compile and cache the kernels
        base = min(_cli_run(d / "tiny.tum", d / "tiny_out.tum")[1] for _ in range(2))
        prev: tuple[int, float, float] | None = None
        for n in sizes:
            truth, noisy = make_noisy(n, seed=2)
            write_trajectory(d / "in.tum", noisy)
            wall, peak = _cli_run(d / "in.tum", d / "out.tum")
            out = read_trajectory(d / "out.tum")
            raw_r, _ = _rms(noisy, truth)
            sm_r, sm_p = _rms(out, truth)
            per = (peak - base) / n
            growth = "-" if prev is None else f"{(wall / n) / (prev[1] / prev[0]):.2f}"
            marginal = "-" if prev is None else f"{(peak - prev[2]) / (n - prev[0]):.0f} B"
            prev = (n, wall, peak)
            target = ""
            if n == 1_000_000:
                target = (f"{'yes' if wall < LONG_TARGET_S else 'NO'} (< {LONG_TARGET_S:.0f} s) / "
                          f"{'yes' if per <= LONG_TARGET_BYTES else 'NO'} (<= {LONG_TARGET_BYTES:.0f} B)")
            rows.append([f"{n:,}", f"{wall:.2f} s", f"{wall / n * 1e6:.1f} µs", growth, f"{peak / 2**20:.0f} MiB",
                         f"{per:.0f} B", marginal, f"{raw_r:.2f}° -> {sm_r:.3f}°", f"{sm_p * 1000:.2f} mm", target])
            del truth, noisy, out
    head = ["poses", "posekit smooth (read, smooth, write)", "per pose", "growth (time per pose vs previous)",
            "peak resident", "above baseline per pose", "growth per added pose", "rotation RMSE raw -> smoothed",
            "position RMSE", "target met"]
    lines = [f"`posekit smooth IN.tum -o OUT.tum`, one core, fresh interpreter; baseline (10 poses) "
             f"{base / 2**20:.0f} MiB.", "", "| " + " | ".join(head) + " |",
             "|" + "|".join(" --- " for _ in head) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def segments_table(seeds: tuple[int, ...] = (0, 1, 2, 3)) -> str:
    """The four-segment recording (static / pan / shake / static, 50 s each): each segment's error with the
    automatic strength, against the best single strength for that segment and the best single strength for the whole
    recording (both found with ground truth over 31 strengths from 0.02 s to the largest a strength is given),
    for each seed of ``seeds`` (the first in full, the others' ratios)."""
    import warnings

    from posekit.smooth import spline

    taus = np.exp(np.linspace(np.log(0.02), np.log(spline.TAU_MAX / 30.0), 31))
    names = ["static", "pan 8°/s", "shake 1.5-2.3 Hz", "static"]
    head = ["segment", "rotation auto / best / best for all (°)", "ratio", "position auto / best / best for all (mm)",
            "ratio", "median strength rot / pos (s)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(" --- " for _ in head) + "|"]
    more = ["", "Other seeds, auto / best per segment (rotation, position):", "",
            "| seed | " + " | ".join(names) + " | worse than the best for all |",
            "|" + "|".join(" --- " for _ in range(len(names) + 2)) + "|"]
    for sd in seeds:
        truth, noisy, seg = four_segments(seed=sd)
        res = smooth(noisy)
        auto = segment_rmse(res, truth, seg)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fixed = np.array([segment_rmse(smooth(noisy, strength=float(t), covariance=False), truth, seg)
                              for t in taus])
        best = fixed.min(axis=0)
        whole = np.sqrt(np.mean(fixed**2, axis=1))  # (strengths, 2): RMS over the equal segments
        one = np.stack([fixed[int(np.argmin(whole[:, k])), :, k] for k in range(2)], axis=1)  # (4, 2)
        worse = int(np.sum(auto > one + 1e-12))
        if sd == seeds[0]:
            spf = res.strength_per_frame
            for k, name in enumerate(names):
                rot = f"{auto[k, 0]:.3f} / {best[k, 0]:.3f} / {one[k, 0]:.3f} | {auto[k, 0] / best[k, 0]:.2f}"
                pos = f"{auto[k, 1]:.2f} / {best[k, 1]:.2f} / {one[k, 1]:.2f} | {auto[k, 1] / best[k, 1]:.2f}"
                lines.append(f"| {name} | {rot} | {pos} | "
                             f"{np.median(spf[seg == k, 0]):.3g} / {np.median(spf[seg == k, 1]):.3g} |")
        else:
            cells = [f"{auto[k, 0] / best[k, 0]:.2f} / {auto[k, 1] / best[k, 1]:.2f}" for k in range(4)]
            more.append(f"| {sd} | " + " | ".join(cells) + f" | {worse} of 8 |")
    return "\n".join(lines + (more if len(seeds) > 1 else []))


def _best_linear_mse(signal: np.ndarray, at: int, frames: np.ndarray, noise_var: float) -> float:
    """The mean squared error of the best linear estimator of ``signal[:, at]`` from the noisy values at ``frames``
    (``signal`` ``(samples, n)``: draws of the motion; white noise of variance ``noise_var``), among those that
    reproduce a constant offset (weights summing to one): with ``M`` the second moments of ``signal[:, frames] −
    signal[:, at]``, the weights ``a ∝ (M + σ² I)⁻¹ 1`` and the error ``1 / (1ᵀ (M + σ² I)⁻¹ 1)`` (the Wiener
    estimator for the motion's own statistics)."""
    d = signal[:, frames] - signal[:, [at]]
    A = d.T @ d / len(d) + noise_var * np.eye(len(frames))
    return float(1.0 / np.linalg.solve(A, np.ones(len(frames))).sum())


def _spectrum_mse(C: np.ndarray, at: int, frames: np.ndarray, noise_var: float) -> float:
    """As :func:`_best_linear_mse`, for a motion whose covariance ``C`` ``(n, n)`` is known exactly: the weights
    ``a`` minimise ``aᵀ (C + σ² I) a − 2 aᵀ c + C_at,at`` subject to ``Σ a = 1`` (``c`` the covariances with the
    frame ``at``), solved with a Lagrange multiplier."""
    A = C[np.ix_(frames, frames)] + noise_var * np.eye(len(frames))
    c = C[frames, at]
    K = np.block([[A, np.ones((len(frames), 1))], [np.ones((1, len(frames))), np.zeros((1, 1))]])
    a = np.linalg.solve(K, np.r_[c, 1.0])[:-1]
    return float(a @ A @ a - 2 * a @ c + C[at, at])


def ends_table(seeds: int = 40, n: int = 600, draws: int = 1500, half: int = 100) -> str:
    """Issue 15, part 4: the error of the first and last frames against the interior's, position channel.

    - ``smooth()``'s default on ``seeds`` recordings of ``n`` poses (:func:`make_noisy`): RMS over the seeds at the
      first and last frame and over the first and last 5 and 30 frames, against the RMS over frames 60 .. n-60;
    - the best linear estimator for the motion's own statistics (:func:`_best_linear_mse`, ``draws`` draws of
      :func:`make_noisy`'s truth): at the first frame from the frames 0 .. ``half``, in the middle from ``±half``.
      No linear smoother does better on this motion on average;
    - the same for each recording with its spectrum known (:func:`_spectrum_mse`): the best any linear smoother
      could do on it, even one told the motion's frequencies;
    - ``smooth()``'s default on a real motion (:func:`_mocap_pieces`: freiburg1_xyz's motion capture) and on a
      steady drive (:func:`drive`: 20 m/s), with the same noise."""
    e = _ends_errors([make_noisy(n, seed=100 + s) for s in range(seeds)])

    sig = np.concatenate([make_noisy(2 * half + 1, seed=10_000 + k)[0].positions.T for k in range(draws)])
    noise_var = (0.005 / np.sqrt(3)) ** 2
    end = _best_linear_mse(sig, 0, np.arange(half + 1), noise_var)
    mid = _best_linear_mse(sig, half, np.arange(2 * half + 1), noise_var)
    # the same for each recording's own motion, its frequencies and amplitudes known (the phases random: a sum of
    # sinusoids, covariance Σ a²/2 cos(2π f Δt) per axis): the best a linear smoother could do knowing the spectrum
    lag = (np.arange(2 * half + 1) / 30.0)[:, None] - (np.arange(2 * half + 1) / 30.0)[None, :]
    per_seed = []
    for s in range(seeds):
        _, _, _, _, fp, ap = _motion(n, np.random.default_rng(100 + s))
        e_end = e_mid = 0.0
        for ax in range(3):
            C = sum(ap[k, ax] ** 2 / 2 * np.cos(2 * np.pi * fp[k, ax] * lag) for k in range(3))
            e_end += _spectrum_mse(C, 0, np.arange(half + 1), noise_var)
            e_mid += _spectrum_mse(C, half, np.arange(2 * half + 1), noise_var)
        per_seed.append((e_end, e_mid))
    spec = np.array(per_seed)
    spec_ratio = np.sqrt(spec[:, 0] / spec[:, 1])
    head = ["estimator", "interior RMSE (mm)", "first / last frame", "first / last 5", "first / last 30"]

    def row(label: str, e: np.ndarray) -> str:
        inner = np.sqrt(np.mean(e[:, 60:-60] ** 2))

        def ratio(cols: slice | int) -> float:
            return float(np.sqrt(np.mean(e[:, cols] ** 2)) / inner)

        return (f"| {label} | {inner * 1e3:.3f} | {ratio(0):.2f} / {ratio(-1):.2f} | "
                f"{ratio(slice(0, 5)):.2f} / {ratio(slice(-5, None)):.2f} | "
                f"{ratio(slice(0, 30)):.2f} / {ratio(slice(-30, None)):.2f} |")

    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(" --- " for _ in head) + "|",
             row(f"`smooth()` default, {seeds} seeds of {n} poses", e),
             f"| best linear estimator for this motion ({draws} draws, ±{half} frames) | "
             f"{np.sqrt(3 * mid) * 1e3:.3f} | {np.sqrt(end / mid):.2f} | | |",
             f"| best linear estimator knowing each recording's spectrum ({seeds} seeds; ratio median, range) | "
             f"{np.sqrt(np.mean(spec[:, 1])) * 1e3:.3f} | {np.median(spec_ratio):.2f} ({spec_ratio.min():.2f}–"
             f"{spec_ratio.max():.2f}) | | |",
             row(f"`smooth()` default, real motion: {seeds} pieces of {n} poses of freiburg1_xyz's motion capture, "
                 "the same noise", _ends_errors(_mocap_pieces(seeds, n))),
             row(f"`smooth()` default, a steady drive at 20 m/s turning at 0.3 rad/s, {seeds} seeds of {n} poses",
                 _ends_errors([drive(n, 200 + s) for s in range(seeds)]))]
    return "\n".join(lines)


def _ends_errors(pairs: list[tuple[Trajectory, Trajectory]]) -> np.ndarray:
    """Position errors ``(len(pairs), n)`` of ``smooth()``'s default on each (truth, noisy) pair."""
    import warnings

    errs = []
    for truth, noisy in pairs:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = smooth(noisy, covariance=False)
        errs.append(np.linalg.norm(res.trajectory.positions - truth.positions, axis=1))
    return np.array(errs)


def _mocap_pieces(count: int, n: int) -> list[tuple[Trajectory, Trajectory]]:
    """(truth, noisy) pieces of ``n`` poses of the TUM RGB-D ``freiburg1_xyz`` motion capture (a real hand-held
    motion, 100 Hz; ``tests/data``), cycling through the file, with 1° RMS rotation and 5 mm RMS position noise."""
    from posekit.io import read_trajectory

    gt = read_trajectory(ROOT / "tests" / "data" / "freiburg1_xyz-groundtruth.txt")
    starts = list(range(0, len(gt) - n, n))
    out = []
    for k in range(count):
        rng = np.random.default_rng(300 + k)
        a = starts[k % len(starts)]
        truth = Trajectory(gt.timestamps[a : a + n], Pose(gt.quats[a : a + n], gt.positions[a : a + n]))
        q = Q.multiply(Q.from_rotvec(rng.normal(0, np.deg2rad(1.0) / np.sqrt(3), (n, 3))), truth.quats)
        p = truth.positions + rng.normal(0, 0.005 / np.sqrt(3), (n, 3))
        out.append((truth, Trajectory(truth.timestamps, Pose(q, p))))
    return out


def drive(n: int, seed: int, speed: float = 20.0, rate: float = 0.3, t0: float = 0.0
          ) -> tuple[Trajectory, Trajectory]:
    """(truth, noisy): ``n`` poses at 30 Hz from ``t0`` (s) of a camera moving at ``speed`` m/s along x and turning at
    ``rate`` rad/s about z (both constant), with 1° RMS rotation and 5 mm RMS position noise."""
    rng = np.random.default_rng(seed)
    t = t0 + np.arange(n) / 30.0
    truth = Trajectory(t, Pose(Q.from_rotvec(np.outer(rate * (t - t[0]), [0.0, 0.0, 1.0])),
                               np.outer(speed * (t - t[0]), [1.0, 0.0, 0.0])))
    q = Q.multiply(Q.from_rotvec(rng.normal(0, np.deg2rad(1.0) / np.sqrt(3), (n, 3))), truth.quats)
    p = truth.positions + rng.normal(0, 0.005 / np.sqrt(3), (n, 3))
    return truth, Trajectory(t, Pose(q, p))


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
    table += "\n\n### Long recordings (issue 15)\n\n" + long_recordings()
    table += "\n\n### A recording whose motion changes (issue 15)\n\n" + segments_table()
    table += "\n\n### Lengths and speeds (issue 15)\n\n" + sweep()
    table += "\n\n### The ends (issue 15)\n\n" + ends_table()
    print(table)
    return table


if __name__ == "__main__":
    main()

"""Long and changing recordings (issue 15, the parts built): a strength decision made on chunks of a long
trajectory is checked on the whole of it, and a result whose noise disagrees with the data's own noise level warns.

The 700,000-frame collapse is reproduced here scaled down: the same mechanism (every scored chunk static, the path
moving between them) with chunks of 100 frames instead of 1,500 (``GCV_FRAMES`` patched to 400); the full-size
check is ``scripts/bench_smooth.py``'s ``collapse_check``.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from posekit import quat as Q
from posekit.pose import Pose
from posekit.smooth import SmoothWarning, smooth, spline, strength
from posekit.smooth.robust import difference_noise
from posekit.trajectory import Trajectory


def _static_in_chunks(n: int, chunks: list[tuple[int, int]], seed: int) -> tuple[Trajectory, np.ndarray]:
    """30 Hz, still inside ``chunks`` (frame ranges), turning 20° (and moving 0.35 m) per 300 frames elsewhere;
    1° RMS rotation noise, 5 mm RMS position noise."""
    rng = np.random.default_rng(seed)
    moving = np.ones(n, dtype=bool)
    for a, b in chunks:
        moving[a:b] = False
    ang = np.cumsum(moving * math.radians(20.0) / 300)
    truth = Q.from_rotvec(np.outer(ang, [0.0, 0.0, 1.0]))
    q = Q.multiply(Q.from_rotvec(rng.normal(0, math.radians(1) / math.sqrt(3), (n, 3))), truth)
    p = np.outer(ang, [1.0, 0.0, 0.0]) + rng.normal(0, 0.005 / math.sqrt(3), (n, 3))
    return Trajectory(np.arange(n) / 30.0, Pose(q, p)), truth


def test_a_static_decision_on_chunks_is_checked_on_the_whole_trajectory(monkeypatch) -> None:
    monkeypatch.setattr(spline, "GCV_FRAMES", 400)
    monkeypatch.setattr(strength, "GCV_FRAMES", 400)
    n, size = 2400, 400 // strength.GCV_CHUNKS
    starts = np.linspace(0, n - size, strength.GCV_CHUNKS).astype(int)
    assert [(s.start, s.stop) for s in strength.chunks(n)] == [(a, a + size) for a in starts]
    traj, truth = _static_in_chunks(n, [(a, a + size) for a in starts], seed=1)
    with warnings.catch_warnings():
        warnings.simplefilter("error", SmoothWarning)
        res = smooth(traj)
    # before: both strengths inf (the chunks are still), the output one constant pose, 40° RMSE against 1° raw
    assert math.isfinite(res.strength) and math.isfinite(res.strength_position)
    rmse = float(np.sqrt(np.mean(Q.angle_between(res.quats, truth) ** 2)))
    raw = float(np.sqrt(np.mean(Q.angle_between(traj.quats, truth) ** 2)))
    assert rmse < 0.25 * raw


def test_difference_noise_recovers_the_noise_level() -> None:
    """Known answer: white noise of σ per axis on a slow smooth path."""
    rng = np.random.default_rng(2)
    n, sr, sp = 4000, 0.004, 0.002
    t = np.arange(n) / 30.0
    truth = Q.from_rotvec(np.column_stack([0.2 * np.sin(0.3 * t), 0.1 * t, np.zeros(n)]))
    q = np.ascontiguousarray(Q.unwrap(Q.multiply(Q.from_rotvec(rng.normal(0, sr, (n, 3))), truth)))
    p = np.column_stack([np.sin(0.2 * t), t * 0.1, np.zeros(n)]) + rng.normal(0, sp, (n, 3))
    d_r, d_p = difference_noise(q, p, np.ones(n, dtype=bool))
    assert d_r == pytest.approx(sr, rel=0.05) and d_p == pytest.approx(sp, rel=0.05)


def test_a_result_whose_noise_disagrees_with_the_data_warns_and_reports_it() -> None:
    """A window far too long for a fast turn leaves the motion in the residuals: many times the data's noise."""
    rng = np.random.default_rng(3)
    n = 300
    t = np.arange(n) / 30.0
    truth = Q.from_rotvec(np.column_stack([0.8 * np.sin(2.0 * t), np.zeros(n), np.zeros(n)]))
    q = Q.multiply(Q.from_rotvec(rng.normal(0, 0.005, (n, 3))), truth)
    traj = Trajectory(t, Pose(q, rng.normal(0, 0.002, (n, 3))))
    with pytest.warns(SmoothWarning, match="rotation noise about the smoothed path .* times the data's own noise"):
        res = smooth(traj, method="window", strength=3.0)
    assert res.noise_ratio is not None and res.noise_ratio[0] > 4.0
    d = res.to_dict()
    assert d["noise_ratio"]["rotation"] == pytest.approx(res.noise_ratio[0])
    assert len(d["warnings"]) == len(res.warnings) >= 1
    # the default (spline, GCV) on the same data agrees with the data's noise and says nothing
    with warnings.catch_warnings():
        warnings.simplefilter("error", SmoothWarning)
        ok = smooth(traj)
    assert ok.warnings == () and ok.noise_ratio is not None and 0.5 < ok.noise_ratio[0] < 2.0

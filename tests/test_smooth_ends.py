"""The ends of fast motion: the spline's penalty leaves motion of constant velocity unbiased up to the last frame.

A velocity penalty of full weight pulled the ends of the path towards standing still, by about V τ / 50 at speed V:
0.7 m at either end of a 20 m/s drive smoothed at 1.67 s, against 0.5 mm inside."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from posekit import quat as Q
from posekit.pose import Pose
from posekit.smooth import smooth, spline
from posekit.trajectory import Trajectory

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
from bench_smooth import drive  # noqa: E402


@pytest.mark.parametrize("strength", [None, 0.5, 50 / 30])
def test_the_ends_of_a_fast_steady_drive_are_not_pulled_towards_standing_still(strength: float | None) -> None:
    pos, rot = [], []
    for seed in range(6):
        truth, noisy = drive(900, seed, rate=1.0, t0=1000.0)
        out = smooth(noisy, strength=strength, covariance=False).trajectory
        pos.append(np.linalg.norm(out.positions - truth.positions, axis=1))
        rot.append(Q.angle_between(out.quats, truth.quats))
    for e, noise in ((np.array(pos), 0.005), (np.array(rot), math.radians(1.0))):
        inner = np.sqrt(np.mean(e[:, 100:-100] ** 2))
        ends = np.sqrt(np.mean(e[:, [0, 1, 2, -3, -2, -1]] ** 2))
        # a smoother's ends see data on one side only: a few times the interior's error, and well below the noise
        assert ends < 4.0 * inner, (ends, inner)
        assert ends < 0.5 * noise, (ends, noise)


def test_up_to_the_cap_the_velocity_weight_is_a_trace() -> None:
    """lams' velocity weight up to the jerk cap: 1e-4 of (τ/10)² w̄/Δt, the share that keeps a trajectory with two
    weighted frames solvable (the jerk penalty alone leaves every quadratic in time free)."""
    dt, wbar = 0.04, 2.5
    for tau in (0.3, 1.0, 50 * dt):
        _, lam_v = spline.lams(tau, 6, wbar, dt)
        np.testing.assert_allclose(lam_v, 1e-4 * (tau / 10) ** 2 * wbar / dt, rtol=1e-14)
    t = np.arange(8) / 30.0
    rng = np.random.default_rng(3)
    traj = Trajectory(t, Pose(Q.from_rotvec(rng.normal(0, 0.01, (8, 3))), rng.normal(0, 0.01, (8, 3))))
    w = np.zeros(8)
    w[[0, 1]] = 1.0
    out = smooth(traj, weights=w, strength=0.5)
    assert np.isfinite(out.positions).all() and np.isfinite(out.quats).all()

"""Adversarial input to posekit.smooth (issue 18, the smoothing items): each case is a named regression test.

Every public entry returns finite, correct values or raises PosekitError. The trajectories are built here from
seeded generators (``np.random.default_rng(seed)``); the expected values come from symmetry (identity rotations
stay the identity), invariance (a covariance scaled by c changes the fit by rounding only) or the ground truth.
"""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest

from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.pose import Pose
from posekit.smooth import smooth
from posekit.smooth import spline as S
from posekit.smooth import window as W
from posekit.trajectory import Trajectory


def _turning(n: int, seed: int, noise: float = 0.01) -> tuple[Trajectory, np.ndarray]:
    """``n`` frames at 30 Hz turning at 0.5 rad/s about z, ``noise`` rad of rotation noise (RMS angle), centres on a
    line with 5 mm noise; returns the noisy trajectory and the true quaternions."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 30.0
    truth = Q.from_rotvec(np.outer(0.5 * t, [0.0, 0.0, 1.0]))
    q = Q.multiply(Q.from_rotvec(rng.normal(0, noise / math.sqrt(3), (n, 3))), truth)
    p = np.outer(t, [0.3, 0.0, 0.0]) + rng.normal(0, 0.005, (n, 3))
    return Trajectory(t, Pose(q, p)), truth


# ---------------------------------------------------------------------------------------------- 18.1
def test_still_camera_with_noisy_centres_has_no_math_domain_error() -> None:
    """Six frames, identity rotations, noisy centres: the strength choice moved a channel away from "static"
    (inf) and the convergence test took log(finite / inf)."""
    t = np.arange(6) / 30.0
    centres = np.random.default_rng(95).normal(size=(6, 3))
    res = smooth(Trajectory(t, Pose(np.tile([1.0, 0, 0, 0], (6, 1)), centres)))
    assert res.strength == math.inf  # a camera that does not turn
    np.testing.assert_allclose(Q.angle_between(res.quats, [1.0, 0, 0, 0]), 0.0, atol=1e-12)
    assert np.isfinite(res.positions).all()
    # six white-noise centres: nothing for a curve to follow, so the constant (their mean) wins, judged on all six
    assert res.strength_position == math.inf
    w = res.weights
    np.testing.assert_allclose(res.positions, np.broadcast_to(w @ centres / w.sum(), (6, 3)), atol=1e-12)


# ---------------------------------------------------------------------------------------------- 18.2
def _with_flip(seed: int, angle: float) -> tuple[Trajectory, np.ndarray]:
    traj, truth = _turning(40, seed)
    q = traj.quats.copy()
    q[20] = Q.multiply(Q.from_axis_angle([0.0, 1.0, 0.0], angle), q[20])
    return traj.replace(world_from_cam=Pose(q, traj.positions)), truth


def _rejects(res, truth: np.ndarray) -> bool:
    err = np.rad2deg(Q.angle_between(res.quats, truth))
    return bool(20 in res.outliers and res.weights[20] == 0.0 and err.max() < 2.0)


def test_spline_rejects_a_near_180_degree_outlier_on_95_percent_of_seeds() -> None:
    """Frame 20 of 40 turned by π − 1e-3 about y: before, the spline kept it (flagging 18, 22, 23 instead, 179°
    off at frame 20) for 12 of 40 seeds. Now it must be rejected, the path within 2° of the truth everywhere."""
    ok = [_rejects(smooth(_with_flip(seed, math.pi - 1e-3)[0]), _with_flip(seed, math.pi - 1e-3)[1])
          for seed in range(40)]
    assert sum(ok) >= 38, [s for s, k in enumerate(ok) if not k]


@pytest.mark.parametrize("angle", [2.0, 3.0, math.pi - 1e-6])
def test_spline_rejects_large_outliers_at_other_angles(angle: float) -> None:
    for seed in range(100, 105):
        traj, truth = _with_flip(seed, angle)
        assert _rejects(smooth(traj), truth), seed


def test_gross_frames_are_found_by_their_neighbours_predictions() -> None:
    traj, _ = _with_flip(3, math.pi - 1e-3)
    valid = np.ones(40, dtype=bool)
    mask, start = S._gross(np.ascontiguousarray(Q.unwrap(traj.quats)), traj.timestamps, valid)
    assert np.flatnonzero(mask).tolist() == [20]
    # the start is the neighbours' prediction: within a few noise levels of the truth, not of the flipped frame
    assert Q.angle_between(start[20], Q.from_rotvec([0, 0, 0.5 * 20 / 30])) < 0.05
    clean, _ = _turning(40, 3)
    assert not S._gross(np.ascontiguousarray(Q.unwrap(clean.quats)), clean.timestamps, valid)[0].any()


# ---------------------------------------------------------------------------------------------- 18.3
def _bursts() -> Trajectory:
    rng = np.random.default_rng(7)
    t = np.concatenate([np.arange(30) / 30.0, 500.0 + np.arange(30) / 30.0])
    return Trajectory(t, Pose(Q.from_rotvec(rng.normal(0, 0.01, (60, 3))), rng.normal(0, 0.01, (60, 3))))


@pytest.mark.parametrize("strength", [1e-6, 1e-300, 1e-320])
def test_squad_refuses_a_key_count_beyond_its_bound_before_allocating(strength: float) -> None:
    tracemalloc.start()
    try:
        with pytest.raises(PosekitError, match=r"strength: .* SQUAD keys, more than 1240 \(4 per frame \+ 1000\)"):
            smooth(_bursts(), method="squad", strength=strength)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20e6  # bytes: nothing of the size of the keys was allocated


@pytest.mark.parametrize("method", ["spline", "window"])
@pytest.mark.parametrize("strength", [1e-6, 1e-300, 1e-320, 1e300])
def test_extreme_strengths_give_finite_values(method: str, strength: float) -> None:
    res = smooth(_bursts(), method=method, strength=strength)
    assert np.isfinite(res.quats).all() and np.isfinite(res.positions).all()


def test_window_memory_is_bounded_by_blocks_that_change_nothing(monkeypatch) -> None:
    """A window as wide as the trajectory pads every centre's window to all frames; the centres go in blocks of
    at most WINDOW_ENTRIES (centre, frame) pairs, with the same result as one block."""
    traj, _ = _turning(400, 11)
    whole = smooth(traj, method="window", strength=100.0)
    monkeypatch.setattr(W, "WINDOW_ENTRIES", 4000)  # 10 centres a block
    blocks = smooth(traj, method="window", strength=100.0)
    np.testing.assert_allclose(blocks.quats, whole.quats, atol=1e-12)
    np.testing.assert_allclose(blocks.positions, whole.positions, atol=1e-12)


# ---------------------------------------------------------------------------------------------- 18.4
@pytest.mark.parametrize("method", ["spline", "window", "squad"])
@pytest.mark.parametrize("c", [1e-300, 1e-150, 1e150, 1e300])
def test_covariances_from_1e_minus_300_to_1e300_work(method: str, c: float) -> None:
    """A covariance c·I weights every frame alike, so the path is the one for I (to rounding); the residuals in
    units of the covariance's standard deviation scale as 1/√c; the posterior covariance (from the residuals)
    does not depend on c."""
    traj, _ = _turning(60, 12)
    ref = smooth(traj.replace(covariance=np.broadcast_to(np.eye(6), (60, 6, 6)).copy()), method=method)
    res = smooth(traj.replace(covariance=np.broadcast_to(c * np.eye(6), (60, 6, 6)).copy()), method=method)
    # to 1e-6 (ten times the IRLS tolerance of 1e-7 rad): the information's unit rescales by a factor in [0.5, 2]
    # (not a power of 2), and the turn at a constant rate (no jerk) takes the rotation strength to the jerk cap of
    # 150 frame spacings, where the rotation steps' condition (about 1e15) magnifies that last-bit rounding until
    # IRLS stops at different iterates, each within its tolerance (1.5e-7 measured; 3e-11 at a cap of 50)
    np.testing.assert_allclose(res.quats, ref.quats, atol=1e-6)
    np.testing.assert_allclose(res.positions, ref.positions, atol=1e-6)
    assert res.noise_rotation == pytest.approx(ref.noise_rotation, rel=2e-5)  # the same iterates, to 1.5e-7 rad
    assert res.covariance_scale is not None and ref.covariance_scale is not None
    np.testing.assert_allclose(np.array(res.covariance_scale) * math.sqrt(c), ref.covariance_scale, rtol=2e-5)
    if method == "spline":
        cov, cov_ref = res.trajectory.covariance, ref.trajectory.covariance
        # the posterior at those iterates (factored by QR at the cap): 5e-5 of the largest entry measured (by Cholesky,
        # 1e-2 at this strength)
        np.testing.assert_allclose(cov, cov_ref, rtol=0, atol=2e-4 * np.abs(cov_ref).max())


def test_a_covariance_too_small_to_invert_names_the_frame() -> None:
    traj, _ = _turning(10, 13)
    cov = np.broadcast_to(np.eye(6) * 1e-4, (10, 6, 6)).copy()
    cov[4, :3, :3] = np.eye(3) * 1e-320
    with pytest.raises(PosekitError, match="the rotation block of frame 4 is too small to invert"):
        smooth(traj.replace(covariance=cov))


# ---------------------------------------------------------------------------------------------- 18.9
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"fps": [30, 60]}, r"fps: expected a positive number of frames per second \(a single number\), got \[30, 6"),
        ({"fps": np.array([30.0])}, r"fps: expected .* \(a single number\)"),
        ({"fps": 1e308}, r"fps: 1e\+308 would give \S+ output frames \(more than 10 million\)"),
        ({"tol": [1e-7, 1e-6]}, r"tol: expected a positive number \(a single number\)"),
    ],
)
def test_sequence_arguments_raise_posekit_error(kwargs: dict, match: str) -> None:
    with pytest.raises(PosekitError, match=match):
        smooth(_turning(10, 14)[0], **kwargs)


def test_squad_strength_search_keeps_to_the_key_bound_on_far_apart_bursts():
    # pairs of frames 0.6 ms apart, 1440 s between pairs: the median spacing is 0.6 ms, and a strength search from
    # there would ask for millions of SQUAD keys per candidate (a fuzz case that ran for minutes); the search starts
    # at the smallest strength the key bound allows instead
    from posekit.smooth.squad import MAX_KEYS_PER_FRAME

    t = np.cumsum(np.tile([6e-4, 1440.0], 7))
    rng = np.random.default_rng(3)
    traj = Trajectory(t, Pose(Q.random(len(t), rng), rng.normal(size=(len(t), 3))))
    res = smooth(traj, method="squad")
    floor = (t[-1] - t[0]) / (MAX_KEYS_PER_FRAME * len(t) + 999)
    assert res.strength >= floor and res.strength_position >= floor
    assert np.isfinite(res.quats).all() and len(res.trajectory) == len(t)

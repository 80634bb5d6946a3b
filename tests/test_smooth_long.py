"""Long and changing recordings (issue 15): a strength that follows the motion (chosen per frame by local GCV),
no global decision from local evidence, blocks that keep memory bounded, and a result whose noise disagrees with the
data's own noise level warns.
"""

from __future__ import annotations

import math
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from posekit import quat as Q
from posekit.pose import Pose
from posekit.smooth import SmoothWarning, smooth, spline
from posekit.smooth.robust import difference_noise
from posekit.trajectory import Trajectory

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))
from bench_smooth import at_speed, four_segments, make_noisy, segment_rmse  # noqa: E402


def _rmse_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.rad2deg(Q.angle_between(a, b)) ** 2)))


def test_the_700k_frame_collapse_is_gone() -> None:
    """Issue 15: 700,000 frames of a slowly moving 30 Hz recording (1° and 5 mm of noise, 1 % gross outliers) were
    smoothed into one constant pose (43° RMSE) because chunks of it looked static. Now about 0.13°."""
    truth, noisy = make_noisy(700_000, seed=3)
    with warnings.catch_warnings():
        warnings.simplefilter("error", SmoothWarning)
        res = smooth(noisy)
    assert res.warnings == ()
    assert np.isfinite(res.strength_per_frame).all()
    raw = _rmse_deg(noisy.quats, truth.quats)
    assert 1.5 < raw < 2.0  # the input: 1° per axis plus the outliers
    assert _rmse_deg(res.quats, truth.quats) < 0.14


@pytest.mark.parametrize("n", [10, 40, 300, 3000, 60_000])
@pytest.mark.parametrize("speed", [0.0, 0.2, 1.0, 5.0])
def test_no_length_or_speed_gives_a_result_worse_than_its_input(n: int, speed: float) -> None:
    """A sweep of lengths and speeds (static to fast; 60,000 frames is two blocks): the smoothed path is never
    further from the truth than the data, and nothing warns."""
    truth_traj, traj = at_speed(n, speed, seed=n + int(10 * speed))
    truth, q, pos, p = truth_traj.quats, traj.quats, truth_traj.positions, traj.positions
    with warnings.catch_warnings():
        warnings.simplefilter("error", SmoothWarning)
        res = smooth(traj)
    assert _rmse_deg(res.quats, truth) < _rmse_deg(q, truth)
    err = np.sqrt(np.mean(np.sum((res.positions - pos) ** 2, axis=1)))
    assert err < np.sqrt(np.mean(np.sum((p - pos) ** 2, axis=1)))


def test_four_segments_each_within_1_3x_of_its_best_strength() -> None:
    """Static / 8°/s pan / 1.5-2.3 Hz shake / static, 50 s each: each segment's error (rotation and position) is
    within 1.3x of the best single strength for that segment, found with ground truth over 31 strengths from 0.02 s
    to the largest a strength is given (3000 frame spacings, 100 s), and no worse than the best one strength for the
    whole recording (what a global choice could reach at best)."""
    truth, noisy, seg = four_segments(seed=0)
    res = smooth(noisy)
    auto = segment_rmse(res, truth, seg)
    taus = np.exp(np.linspace(math.log(0.02), math.log(spline.TAU_MAX / 30.0), 31))
    # the still middles: static frames at least 400 frames (13 s) from any motion
    idx = np.arange(len(seg))
    middle = ((seg == 0) & (idx < 1100)) | ((seg == 3) & (idx >= 4900))
    fits = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SmoothWarning)  # the strong strengths remove the shake: they say so
        for tau in taus:
            fit = smooth(noisy, strength=float(tau), covariance=False)
            fits.append((segment_rmse(fit, truth, seg), segment_rmse(fit, truth, np.where(middle, 0, 1))[0]))
    fixed = np.array([f[0] for f in fits])
    best = fixed.min(axis=0)  # (4 segments, rotation / position)
    assert np.all(auto <= 1.3 * best), (auto, best)
    # the best single strength for the whole recording, per channel (ground truth, all segments pooled)
    whole = np.sqrt(np.mean(fixed**2, axis=1))  # (25, 2): RMS over the segments (of equal length)
    for k in range(2):
        one = fixed[int(np.argmin(whole[:, k])), :, k]
        assert np.all(auto[:, k] <= one + 1e-12), (k, auto[:, k], one)
    # the strength follows the motion: long where the camera is still, short in the shake (1.5° against 0.6° of
    # noise per axis, 1 cm against 2.9 mm)
    spf = res.strength_per_frame
    assert np.all(np.median(spf[seg == 0], axis=0) > 100 * np.median(spf[seg == 2], axis=0))
    # where the camera stands still the strength goes past the jerk term's cap of 150 frame spacings (the velocity
    # term's alone grows), and the still middles come out better than any one strength up to that cap gives there;
    # the pan, whose velocity a growing velocity weight would lag, stays within the cap
    dt = 1 / 30.0
    assert np.all(spf[middle] > spline.TAU_CAP * dt)
    assert np.all(spf[seg == 1] <= spline.TAU_CAP * dt * (1 + 1e-9))
    at_most_cap = np.array([f[1] for f, tau in zip(fits, taus, strict=True) if tau <= spline.TAU_CAP * dt])
    auto_middle = segment_rmse(res, truth, np.where(middle, 0, 1))[0]
    assert np.all(auto_middle < 0.85 * at_most_cap.min(axis=0)), (auto_middle, at_most_cap.min(axis=0))


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_every_segment_is_within_1_3x_of_its_best_strength_on_more_seeds(seed: int) -> None:
    """The four segments of other draws: each segment within 1.3x of its best single strength (31 strengths up to
    the largest a strength is given). The still segment after the shake is the hard one: one frame left at the
    shake's strength there adds its full noise (1°) to an error of 0.03°, so the change must be placed to the frame."""
    truth, noisy, seg = four_segments(seed=seed)
    auto = segment_rmse(smooth(noisy, covariance=False), truth, seg)
    taus = np.exp(np.linspace(math.log(0.02), math.log(spline.TAU_MAX / 30.0), 31))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SmoothWarning)
        best = np.min([segment_rmse(smooth(noisy, strength=float(tau), covariance=False), truth, seg)
                       for tau in taus], axis=0)
    assert np.all(auto <= 1.3 * best), (auto / best)


def test_a_long_still_camera_is_smoothed_past_the_jerk_cap() -> None:
    """60,000 frames of a camera that does not move, fitted in blocks (so not judged static as a whole): the strength
    goes past the jerk cap to its maximum, and the error falls below that of the fit at the cap."""
    assert spline.BLOCK < 60_000
    truth, noisy = at_speed(60_000, 0.0, seed=4)
    dt = 1 / 30.0
    res = smooth(noisy, covariance=False)
    cap = smooth(noisy, strength=spline.TAU_CAP * dt, covariance=False)
    assert np.median(res.strength_per_frame, axis=0) == pytest.approx(spline.TAU_MAX * dt)
    err = [_rmse_deg(r.trajectory.quats, truth.quats) for r in (res, cap)]
    assert err[0] < 0.8 * err[1]
    pos = [np.sqrt(np.mean(np.sum((r.trajectory.positions - truth.positions) ** 2, axis=1))) for r in (res, cap)]
    assert pos[0] < 0.8 * pos[1]


def test_past_the_jerk_cap_only_the_velocity_weight_grows() -> None:
    """lams' weights against its formula written out: up to c = 150 spacings λ_j = τ⁶ w̄/Δt, λ_v = 1e-4 (τ/10)² w̄/Δt;
    past it λ_j = c⁶ w̄/Δt and λ_v = (1e-4 c² + τ² − c²)/10² w̄/Δt; per frame, a jerk residual takes the smallest
    capped strength of the four frames it joins, and the velocity weight grows only on
    steps between two frames past c, by (min(τ)² − c²)/10² w̄/Δt over the trace of the trajectory's smallest capped
    strength."""
    dt, wbar = 0.04, 2.5
    c = 150 * dt
    for tau in (0.5, c, 3 * c):
        lam_j, lam_v = spline.lams(tau, 6, wbar, dt)
        np.testing.assert_allclose(lam_j[:5], min(tau, c) ** 6 * wbar / dt, rtol=1e-14)
        assert lam_j[5] == 0.0
        v2 = 1e-4 * min(tau, c) ** 2 + max(tau**2 - c**2, 0.0)
        np.testing.assert_allclose(lam_v, v2 / 10**2 * wbar / dt, rtol=1e-14)
    tau = np.array([0.5, 1.0, 4 * c, 5 * c, 2 * c, 0.8])
    lam_j, lam_v = spline.lams(tau, 6, wbar, dt)
    capped = np.minimum(tau, c)
    # each jerk residual κ_k (frames k-1 .. k+2) at the smallest capped strength of its frames
    joined = [min(capped[max(k - 1, 0): k + 3]) for k in range(5)]
    np.testing.assert_allclose(lam_j[:5], np.array(joined) ** 6 * wbar / dt, rtol=1e-14)
    extra = np.array([0.0, 0.0, (4 * c) ** 2 - c**2, (2 * c) ** 2 - c**2, 0.0])
    np.testing.assert_allclose(lam_v, (1e-4 * 0.5**2 + extra) / 100 * wbar / dt, rtol=1e-14)


def test_the_strength_per_frame_is_reported(tmp_path: Path) -> None:
    truth, noisy, seg = four_segments(seed=1, seconds=10.0)
    res = smooth(noisy)
    spf = res.strength_per_frame
    assert spf.shape == (len(noisy), 2) and np.all(spf > 0)
    assert res.strength == pytest.approx(float(np.median(spf[:, 0])))
    assert res.strength_position == pytest.approx(float(np.median(spf[:, 1])))
    np.testing.assert_array_equal(res.trajectory.extras["strength_rotation_s"], spf[:, 0])
    np.testing.assert_array_equal(res.trajectory.extras["strength_position_s"], spf[:, 1])
    d = res.to_dict()
    assert d["strength_per_frame_s"]["rotation"] == spf[:, 0].tolist()
    assert d["strength_range_s"]["position"] == [float(spf[:, 1].min()), float(spf[:, 1].max())]
    # a given strength is one for every frame
    fixed = smooth(noisy, strength=(0.2, 0.3)).strength_per_frame
    np.testing.assert_array_equal(fixed, np.broadcast_to([0.2, 0.3], fixed.shape))


def test_blocks_join_without_a_seam(monkeypatch) -> None:
    """A trajectory longer than a block is fitted block by block with context on either side and the fits crossfaded
    where blocks meet. At a given strength the path is that of one fit of the whole to a few percent of the smoothing
    error (each block takes its own robust scale); with the strength chosen, each block's GCV also has its own
    evidence, so the strengths differ by a few percent and the paths by up to a third of the smoothed path's own
    error (0.13°, 0.8 mm) at the worst frame. Where two blocks meet the path has no kink: the second difference of its
    error there is no larger than the 99th percentile elsewhere."""
    truth, noisy = make_noisy(5000, seed=4)
    whole_fixed = smooth(noisy, strength=(0.4, 0.3))
    whole_auto = smooth(noisy)
    monkeypatch.setattr(spline, "BLOCK", 1500)
    monkeypatch.setattr(spline, "MARGIN", 1024)
    blocked_fixed = smooth(noisy, strength=(0.4, 0.3))
    blocked_auto = smooth(noisy)
    assert np.rad2deg(Q.angle_between(blocked_fixed.quats, whole_fixed.quats)).max() < 0.01
    assert np.abs(blocked_fixed.positions - whole_fixed.positions).max() < 5e-5
    np.testing.assert_allclose(blocked_auto.strength_per_frame, whole_auto.strength_per_frame, rtol=0.06)
    assert np.rad2deg(Q.angle_between(blocked_auto.quats, whole_auto.quats)).max() < 0.06
    assert np.abs(blocked_auto.positions - whole_auto.positions).max() < 2e-4
    for res in (blocked_fixed, blocked_auto):
        err = Q.to_rotvec(Q.multiply(res.quats, Q.conjugate(truth.quats)))
        d2 = np.linalg.norm(np.diff(err, 2, axis=0), axis=1)
        seams = [b - 2 + k for b in (1500, 3000, 4500) for k in range(3)]
        assert d2[seams].max() <= np.percentile(np.delete(d2, seams), 99)
        e2 = np.linalg.norm(np.diff(res.positions - truth.positions, 2, axis=0), axis=1)
        assert e2[seams].max() <= np.percentile(np.delete(e2, seams), 99)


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


def test_covariance_false_gives_the_same_path_without_the_posterior() -> None:
    truth, noisy = make_noisy(800, seed=6)
    full = smooth(noisy)
    lean = smooth(noisy, covariance=False)
    assert full.trajectory.covariance is not None and full.trajectory.covariance.shape == (800, 6, 6)
    assert lean.trajectory.covariance is None
    np.testing.assert_array_equal(lean.quats, full.quats)
    np.testing.assert_array_equal(lean.positions, full.positions)
    np.testing.assert_array_equal(lean.strength_per_frame, full.strength_per_frame)


def test_the_strength_panel_checks_its_shapes(tmp_path: Path) -> None:
    from posekit.errors import PosekitError
    from posekit.plot import plot_trajectories

    _, noisy = make_noisy(50, seed=7)
    with pytest.raises(PosekitError, match=r"strengths: expected times \(N,\) and strengths \(N, 2\), got \(50,\) and "
                                           r"\(50,\)"):
        plot_trajectories(noisy, tmp_path / "p.png", strengths=(noisy.timestamps, np.ones(50)))
    assert not (tmp_path / "p.png").exists()
    res = smooth(noisy)
    out = plot_trajectories({"raw": noisy, "smoothed": res.trajectory}, tmp_path / "p.png",
                            strengths=(noisy.timestamps, res.strength_per_frame))
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("method", ["window", "squad"])
def test_window_and_squad_score_their_strength_over_the_whole_trajectory(method: str) -> None:
    """Still for the first 8,000 frames, turning at 0.5 rad/s after: the strength must suit the whole recording,
    so the moving part comes out better than its input (scored on the first 6,000 frames only, as before, the
    still start chose a strength that flattens the turns)."""
    rng = np.random.default_rng(8)
    n = 16_000
    t = np.arange(n) / 30.0
    moving = t > 8000 / 30.0
    ang = np.where(moving, 0.5 * np.sin(0.8 * (t - t[8000])), 0.0)
    truth = Q.from_rotvec(np.column_stack([ang, 0.5 * ang, np.zeros(n)]))
    q = Q.multiply(Q.from_rotvec(rng.normal(0, math.radians(1) / math.sqrt(3), (n, 3))), truth)
    p = rng.normal(0, 0.005 / math.sqrt(3), (n, 3))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SmoothWarning)
        res = smooth(Trajectory(t, Pose(q, p)), method=method)
    assert _rmse_deg(res.quats[moving], truth[moving]) < 0.5 * _rmse_deg(q[moving], truth[moving])


def test_local_strength_is_long_where_still_and_short_where_it_shakes() -> None:
    """The per-frame choice on one channel: still for 2,000 frames, then a 2 Hz shake of 1 cm (against 2.9 mm of
    noise per axis)."""
    rng = np.random.default_rng(9)
    n = 4000
    t = np.arange(n) / 30.0
    truth = np.zeros((n, 3))
    truth[2000:, 1] = 0.01 * np.sin(2 * np.pi * 2.0 * t[2000:])
    data = truth + rng.normal(0, 0.005 / math.sqrt(3), (n, 3))
    ch = spline.Channel("pos", data, np.ones(n), 1.0)
    dt = 1 / 30.0
    tau = spline.local_strength(ch, data.copy(), np.ones(n), t, dt, spline.grid(float(t[-1]), dt), 0.0)
    assert tau.shape == (n,) and np.all(tau > 0)
    assert np.median(tau[200:1800]) > 10 * np.median(tau[2200:3800])
    assert np.median(tau[2200:3800]) < 0.1  # seconds: the shake's period is 0.5 s

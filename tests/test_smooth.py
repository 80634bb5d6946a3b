"""Tests of posekit.smooth: the robust, self-tuning spline (and the window / squad methods).

The noisy trajectories come from `_truth` / `_noisy` below (seeded per test): smooth ground-truth motion as sums
of sinusoids in the rotation vector and in the position, 30 Hz timestamps jittered by up to ±20 % of a frame,
isotropic rotation noise of 1° RMS angle (σ = 1/√3° per axis), 5 mm RMS position noise (σ = 5/√3 mm per axis),
1 % outlier frames turned a further 15°, and every quaternion's sign drawn at random.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.pose import Pose
from posekit.smooth import Roughness, SmoothResult, roughness, smooth, smooth_trajectory
from posekit.smooth import _kernels as K
from posekit.smooth import spline as S
from posekit.trajectory import Trajectory

FPS = 30.0


def _motion(rng: np.random.Generator, speed: float = 0.3, static: bool = False):
    """A smooth ground-truth motion: ``times -> Trajectory`` (sums of sinusoids in rotation vector and position)."""
    if static:
        rv0, p0 = rng.normal(0, 0.5, 3), rng.normal(0, 1.0, 3)
        return lambda t: Trajectory(t, Pose(Q.from_rotvec(np.broadcast_to(rv0, (len(t), 3))),
                                            np.broadcast_to(p0, (len(t), 3))))
    f = rng.uniform(0.05, 0.3, (3, 3)) * speed
    a = rng.uniform(0.1, 0.4, (3, 3))
    ph = rng.uniform(0, 2 * np.pi, (3, 3))
    fp = rng.uniform(0.05, 0.3, (3, 3)) * speed
    ap = rng.uniform(0.05, 0.3, (3, 3))
    php = rng.uniform(0, 2 * np.pi, (3, 3))

    def at(t: np.ndarray) -> Trajectory:
        rv = np.sum(a * np.sin(2 * np.pi * f * t[:, None, None] + ph), axis=1)
        pos = np.sum(ap * np.sin(2 * np.pi * fp * t[:, None, None] + php), axis=1)
        return Trajectory(t, Pose(Q.from_rotvec(rv), pos))

    return at


def _times(n: int, rng: np.random.Generator) -> np.ndarray:
    """30 Hz timestamps jittered by up to ±20 % of a frame (strictly increasing)."""
    dt = 1.0 / FPS
    t = np.arange(n) * dt + rng.uniform(-0.2, 0.2, n) * dt
    t[0] = 0.0
    return t


def _truth(n: int, rng: np.random.Generator, speed: float = 0.3, static: bool = False) -> Trajectory:
    t = _times(n, rng)
    return _motion(rng, speed, static)(t)


def _noisy(
    truth: Trajectory,
    rng: np.random.Generator,
    rot_deg: float = 1.0,
    pos_m: float = 0.005,
    outliers: float = 0.01,
    outlier_deg: float = 15.0,
) -> tuple[Trajectory, np.ndarray]:
    n = len(truth)
    e = rng.normal(0, np.deg2rad(rot_deg) / math.sqrt(3), (n, 3))
    q = Q.multiply(Q.from_rotvec(e), truth.quats)
    k = int(round(outliers * n))
    idx = np.sort(rng.choice(n, k, replace=False))
    ax = rng.normal(size=(k, 3))
    ax /= np.linalg.norm(ax, axis=1, keepdims=True)
    q[idx] = Q.multiply(Q.from_rotvec(ax * np.deg2rad(outlier_deg)), q[idx])
    q = q * np.where(rng.random(n) < 0.5, -1.0, 1.0)[:, None]
    p = truth.positions + rng.normal(0, pos_m / math.sqrt(3), (n, 3))
    return Trajectory(truth.timestamps, Pose(q, p)), idx


def _errors(a: Trajectory, b: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame rotation error (degrees) and position error (metres)."""
    return np.rad2deg(Q.angle_between(a.quats, b.quats)), np.linalg.norm(a.positions - b.positions, axis=1)


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x**2)))


def _peak_angular_acceleration(traj: Trajectory) -> float:
    t = traj.timestamps
    q = Q.unwrap(traj.quats)
    w = Q.to_rotvec(Q.multiply(q[1:], Q.conjugate(q[:-1]))) / np.diff(t)[:, None]
    a = np.linalg.norm(np.diff(w, axis=0), axis=1) / (0.5 * (t[2:] - t[:-2]))
    return float(a.max())


# ---------------------------------------------------------------------------------------------- the bar
@pytest.mark.parametrize(("seed", "n"), [(0, 300), (1, 300), (2, 600), (3, 1200)])
def test_default_smooth_meets_the_bar(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    truth = _truth(n, rng)
    noisy, idx = _noisy(truth, rng)
    res = smooth(noisy)
    assert isinstance(res, SmoothResult)
    out = res.trajectory
    np.testing.assert_array_equal(out.timestamps, noisy.timestamps)
    r0, p0 = _errors(noisy, truth)
    r1, p1 = _errors(out, truth)
    assert _rms(r0) / _rms(r1) >= 5.0
    assert _rms(p0) / _rms(p1) >= 2.0
    assert r1.max() < 1.5, f"worst frame {r1.max():.2f} deg at {int(np.argmax(r1))}"
    # the injected outliers are found (and no more than a few others)
    assert set(idx.tolist()) <= set(res.outliers.tolist())
    assert len(res.outliers) <= len(idx) + 2
    assert np.all(res.weights[idx] == 0.0)
    assert res.weights.shape == (n,) and np.all((res.weights >= 0) & (res.weights <= 1))
    # smooth like the truth, not like the noise
    peak_true = _peak_angular_acceleration(truth)
    peak_out = _peak_angular_acceleration(out)
    assert peak_true / 3 < peak_out < 3 * peak_true
    assert res.roughness_after.rotation < res.roughness_before.rotation / 20
    assert res.roughness_after.position < res.roughness_before.position / 10
    assert res.strength > 0 and res.strength_position > 0
    assert res.converged


def _sweep(noisy: Trajectory, truth: Trajectory, taus: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rot, pos = [], []
    for tau in taus:
        r, p = _errors(smooth(noisy, strength=float(tau)).trajectory, truth)
        rot.append(_rms(r))
        pos.append(_rms(p))
    return np.array(rot), np.array(pos)


@pytest.mark.parametrize(("seed", "speed", "rot_deg", "pos_m"), [(10, 0.3, 1.0, 0.005), (11, 1.0, 0.5, 0.002),
                                                                  (12, 0.15, 2.0, 0.01)])
def test_auto_strength_is_near_the_best_fixed_strength(seed: int, speed: float, rot_deg: float, pos_m: float) -> None:
    rng = np.random.default_rng(seed)
    truth = _truth(600, rng, speed=speed)
    noisy, _ = _noisy(truth, rng, rot_deg=rot_deg, pos_m=pos_m)
    taus = np.geomspace(0.03, 3.0, 17)
    rot, pos = _sweep(noisy, truth, taus)
    res = smooth(noisy)
    r, p = _errors(res.trajectory, truth)
    assert _rms(r) <= 1.25 * rot.min()
    assert _rms(p) <= 1.25 * pos.min()
    # the sweep has a real optimum inside it (so the comparison means something)
    assert rot[0] > 1.3 * rot.min() and rot[-1] > 1.3 * rot.min()
    # and a number given as strength is used as given
    fixed = smooth(noisy, strength=float(taus[3]))
    assert fixed.strength == pytest.approx(taus[3])
    assert _rms(_errors(fixed.trajectory, truth)[0]) == pytest.approx(rot[3])


@pytest.mark.parametrize(("speed", "n"), [(0.3, 100), (1.0, 400), (3.0, 1000)])
def test_noise_free_trajectory_is_left_alone(speed: float, n: int) -> None:
    rng = np.random.default_rng(20)
    truth = _truth(n, rng, speed=speed)
    flipped = truth.replace(world_from_cam=Pose(truth.quats * np.where(rng.random(n) < 0.5, -1, 1)[:, None],
                                                truth.positions))
    res = smooth(flipped)
    r, p = _errors(res.trajectory, truth)
    assert r.max() < 0.01
    assert p.max() < 1e-4
    assert len(res.outliers) == 0


def _markley(q: np.ndarray) -> np.ndarray:
    M = np.einsum("ni,nj->ij", q, q)
    return np.linalg.eigh(M)[1][:, -1]


def test_static_camera_converges_to_the_average() -> None:
    rng = np.random.default_rng(21)
    truth = _truth(600, rng, static=True)
    noisy, idx = _noisy(truth, rng, outliers=0.0)
    res = smooth(noisy)
    # the robust weights are close to 1 for these Gaussian frames; the output is their weighted average
    assert res.weights.min() > 0.5
    w = res.weights
    mean_q = _markley(noisy.quats * np.sqrt(w)[:, None])
    mean_p = (w[:, None] * noisy.positions).sum(axis=0) / w.sum()
    spread = np.rad2deg(Q.angle_between(noisy.quats, truth.quats)).mean()
    d = np.rad2deg(Q.angle_between(res.trajectory.quats, mean_q))
    assert d.max() < 0.01 * spread
    assert np.abs(res.trajectory.positions - mean_p).max() < 1e-3 * 0.005
    assert np.abs(res.trajectory.positions - noisy.positions.mean(axis=0)).max() < 0.05 * 0.005
    assert math.isinf(res.strength) and math.isinf(res.strength_position)
    # a fixed, very strong strength is capped at 3000 frame spacings and comes close too; past 150 spacings only the
    # velocity term grows, and it brings the path closer to the mean than the jerk term's cap of 150 spacings does
    dt = np.median(np.diff(noisy.timestamps))
    strong = smooth(noisy, strength=1000.0)
    assert strong.strength == pytest.approx(3000 * dt)
    at_cap = smooth(noisy, strength=150 * dt)
    off_strong = np.rad2deg(Q.angle_between(strong.trajectory.quats, mean_q)).mean()
    assert off_strong < 0.1 * spread
    assert off_strong < 0.5 * np.rad2deg(Q.angle_between(at_cap.trajectory.quats, mean_q)).mean()
    assert (np.abs(strong.trajectory.positions - mean_p).max()
            < 0.5 * np.abs(at_cap.trajectory.positions - mean_p).max())


def test_covariance_weighting_beats_unweighted_fit() -> None:
    rng = np.random.default_rng(22)
    n = 600
    truth = _truth(n, rng)
    # noise level varies per frame by a factor of 20
    sig_r = np.deg2rad(np.where(rng.random(n) < 0.3, 3.0, 0.15))
    sig_p = np.where(rng.random(n) < 0.3, 0.02, 0.001)
    q = Q.multiply(Q.from_rotvec(rng.normal(size=(n, 3)) * sig_r[:, None]), truth.quats)
    p = truth.positions + rng.normal(size=(n, 3)) * sig_p[:, None]
    cov = np.zeros((n, 6, 6))
    cov[:, :3, :3] = np.eye(3) * sig_r[:, None, None] ** 2
    cov[:, 3:, 3:] = np.eye(3) * sig_p[:, None, None] ** 2
    with_cov = Trajectory(truth.timestamps, Pose(q, p), covariance=cov)
    without = Trajectory(truth.timestamps, Pose(q, p))
    rw, pw = _errors(smooth(with_cov).trajectory, truth)
    ru, pu = _errors(smooth(without).trajectory, truth)
    assert _rms(rw) < 0.7 * _rms(ru)
    assert _rms(pw) < 0.7 * _rms(pu)
    # per-frame weights act the same way (information = weights × identity)
    rw2, _ = _errors(smooth(without, weights=1.0 / sig_r**2).trajectory, truth)
    assert _rms(rw2) < 0.7 * _rms(ru)


@pytest.mark.parametrize("method", ["spline", "window"])
def test_noise_estimates_are_in_data_units_and_check_the_covariance(method: str) -> None:
    rng = np.random.default_rng(24)
    n = 600
    truth = _truth(n, rng)
    s_r, s_p = np.deg2rad(0.5), 0.003  # per-axis standard deviations
    q = Q.multiply(Q.from_rotvec(rng.normal(scale=s_r, size=(n, 3))), truth.quats)
    p = truth.positions + rng.normal(scale=s_p, size=(n, 3))
    plain = Trajectory(truth.timestamps, Pose(q, p))

    def cov(scale: float) -> np.ndarray:
        c = np.zeros((n, 6, 6))
        c[:, :3, :3] = np.eye(3) * (s_r / scale) ** 2
        c[:, 3:, 3:] = np.eye(3) * (s_p / scale) ** 2
        return c

    base = smooth(plain, method=method)
    assert base.covariance_scale is None
    assert 0.7 < base.noise_rotation / s_r < 1.3
    assert 0.7 < base.noise_position / s_p < 1.3
    # the same in data units whatever the weights or covariance say
    scaled_w = smooth(plain, method=method, weights=np.full(n, 7.0))
    assert scaled_w.noise_rotation == pytest.approx(base.noise_rotation, rel=1e-6)
    assert scaled_w.noise_position == pytest.approx(base.noise_position, rel=1e-6)
    right, small = (smooth(plain.replace(covariance=cov(k)), method=method) for k in (1.0, 10.0))
    for res in (right, small):
        assert res.noise_rotation == pytest.approx(base.noise_rotation, rel=1e-6)
        assert res.noise_position == pytest.approx(base.noise_position, rel=1e-6)
    # the scale says how far the residuals are from what the covariance predicts
    assert 0.7 < right.covariance_scale[0] < 1.3 and 0.7 < right.covariance_scale[1] < 1.3
    np.testing.assert_allclose(small.covariance_scale, 10.0 * np.array(right.covariance_scale), rtol=1e-6)
    summary = small.to_dict()
    assert summary["covariance_scale"]["rotation"] == pytest.approx(small.covariance_scale[0])
    assert summary["noise_rotation_deg"] == pytest.approx(np.rad2deg(small.noise_rotation))


def test_output_covariance_is_the_posterior() -> None:
    rng = np.random.default_rng(23)
    truth = _truth(500, rng)
    noisy, _ = _noisy(truth, rng, outliers=0.0)
    res = smooth(noisy)
    cov = res.trajectory.covariance
    assert cov.shape == (500, 6, 6)
    np.testing.assert_allclose(cov, np.swapaxes(cov, 1, 2), atol=1e-18)
    assert np.all(np.linalg.eigvalsh(cov[:, :3, :3]) > 0)
    # predicted rotation error variance is the right size: within a factor 2 of the observed one
    r, p = _errors(res.trajectory, truth)
    predicted = np.rad2deg(np.sqrt(np.mean(np.trace(cov[:, :3, :3], axis1=1, axis2=2))))
    assert 0.5 < predicted / _rms(r) < 2.0
    predicted_p = np.sqrt(np.mean(np.trace(cov[:, 3:, 3:], axis1=1, axis2=2)))
    assert 0.5 < predicted_p / _rms(p) < 2.0


# ---------------------------------------------------------------------------------------------- invariants
def test_quaternion_signs_do_not_matter() -> None:
    rng = np.random.default_rng(30)
    truth = _truth(300, rng)
    noisy, _ = _noisy(truth, rng)
    flip = np.where(rng.random(300) < 0.5, -1.0, 1.0)[:, None]
    other = noisy.replace(world_from_cam=Pose(noisy.quats * flip, noisy.positions))
    a, b = smooth(noisy, strength=0.3), smooth(other, strength=0.3)
    assert np.rad2deg(Q.angle_between(a.trajectory.quats, b.trajectory.quats)).max() < 1e-6
    np.testing.assert_allclose(a.trajectory.positions, b.trajectory.positions, atol=1e-9)
    # output signs are continuous
    assert np.all(np.sum(a.trajectory.quats[1:] * a.trajectory.quats[:-1], axis=1) > 0)


def test_world_frame_change_is_equivariant() -> None:
    rng = np.random.default_rng(31)
    truth = _truth(300, rng)
    noisy, _ = _noisy(truth, rng)
    g = Pose(Q.random((), rng), rng.normal(size=3))
    moved = noisy.replace(world_from_cam=g @ noisy.world_from_cam)
    a = smooth(noisy, strength=0.25).trajectory
    b = smooth(moved, strength=0.25).trajectory
    ga = g @ a.world_from_cam
    assert np.rad2deg(Q.angle_between(ga.quat, b.quats)).max() < 1e-5
    np.testing.assert_allclose(ga.translation, b.positions, atol=1e-7)


def test_zero_weight_frames_are_ignored_and_filled_in() -> None:
    rng = np.random.default_rng(32)
    truth = _truth(300, rng)
    noisy, _ = _noisy(truth, rng, outliers=0.0)
    bad = np.arange(100, 110)
    q = noisy.quats.copy()
    q[bad] = Q.random(len(bad), rng)
    p = noisy.positions.copy()
    p[bad] += 5.0
    garbage = noisy.replace(world_from_cam=Pose(q, p))
    w = np.ones(300)
    w[bad] = 0.0
    res = smooth(garbage, weights=w)
    r, pe = _errors(res.trajectory, truth)
    assert r.max() < 1.5 and pe.max() < 0.01
    assert np.all(res.weights[bad] == 0.0)
    assert not set(bad.tolist()) & set(res.outliers.tolist())


def test_resampling_at_fps() -> None:
    rng = np.random.default_rng(33)
    t = _times(300, rng)
    motion = _motion(rng)
    truth = motion(t)
    noisy, _ = _noisy(truth, rng)
    res = smooth(noisy, fps=60.0)
    out = res.trajectory
    expect = t[0] + np.arange(int(math.floor((t[-1] - t[0]) * 60.0 + 1e-9)) + 1) / 60.0
    np.testing.assert_allclose(out.timestamps, expect)
    r, p = _errors(out, motion(out.timestamps))
    assert r.max() < 1.5 and _rms(r) < 0.4
    assert p.max() < 0.01
    assert res.weights.shape == (300,)
    # at the input's own times the resampled fit is the plain fit
    same = smooth(noisy, strength=(res.strength, res.strength_position))
    both = np.isin(out.timestamps, t)
    assert both.sum() == 1  # t[0]
    assert np.rad2deg(Q.angle_between(out.quats[0], same.trajectory.quats[0])) < 0.05


def test_smooth_trajectory_is_the_trajectory_of_smooth() -> None:
    rng = np.random.default_rng(34)
    truth = _truth(200, rng)
    noisy, _ = _noisy(truth, rng)
    a = smooth(noisy, strength=0.2).trajectory
    b = smooth_trajectory(noisy, strength=0.2)
    assert isinstance(b, Trajectory)
    assert a.world_from_cam.allclose(b.world_from_cam, atol=1e-12)


def test_result_stands_for_its_trajectory(tmp_path) -> None:
    from posekit.evaluate import evaluate
    from posekit.io import read_trajectory, write_trajectory

    rng = np.random.default_rng(36)
    truth = _truth(80, rng)
    noisy, _ = _noisy(truth, rng)
    res = smooth(noisy, strength=0.2)
    np.testing.assert_array_equal(res.quats, res.trajectory.quats)
    np.testing.assert_array_equal(res.positions, res.trajectory.positions)
    np.testing.assert_array_equal(res.timestamps, noisy.timestamps)
    assert res.cam_from_world.allclose(res.trajectory.cam_from_world, atol=1e-15)
    write_trajectory(tmp_path / "s.tum", res)
    back = read_trajectory(tmp_path / "s.tum")
    assert back.world_from_cam.allclose(res.world_from_cam, atol=1e-8)
    a, b = evaluate(res, truth), evaluate(res.trajectory, truth)
    np.testing.assert_array_equal(a.ape.rot_deg, b.ape.rot_deg)
    assert smooth(res, strength=0.2).trajectory.world_from_cam.allclose(
        smooth(res.trajectory, strength=0.2).trajectory.world_from_cam, atol=1e-15
    )
    with pytest.raises(PosekitError, match="trajectory: expected a posekit.Trajectory, got ndarray"):
        write_trajectory(tmp_path / "x.tum", res.quats)


def test_names_and_extras_are_kept() -> None:
    rng = np.random.default_rng(35)
    truth = _truth(50, rng)
    noisy, _ = _noisy(truth, rng, outliers=0.0)
    noisy = noisy.replace(names=[f"{i:06d}.png" for i in range(50)], extras={"n_corners": np.arange(50)})
    out = smooth(noisy).trajectory
    assert out.names == noisy.names
    np.testing.assert_array_equal(out.extras["n_corners"], np.arange(50))


def test_short_trajectories() -> None:
    one = Trajectory([0.0], Pose(-Q.identity(1), [[1.0, 2.0, 3.0]]))
    res = smooth(one)
    assert len(res.trajectory) == 1 and res.trajectory.world_from_cam.allclose(one.world_from_cam)
    rng = np.random.default_rng(36)
    two = Trajectory([0.0, 0.1], Pose(Q.random(2, rng), rng.normal(size=(2, 3))))
    assert np.rad2deg(Q.angle_between(smooth(two).trajectory.quats, two.quats)).max() < 1e-9
    three = Trajectory([0.0, 0.1, 0.2], Pose(Q.from_rotvec([[0, 0, 0], [0, 0, 0.1], [0, 0, 0.2]]), np.zeros((3, 3))))
    out = smooth(three).trajectory
    assert np.rad2deg(Q.angle_between(out.quats, three.quats)).max() < 0.1
    t = np.arange(60) / 30.0
    turn = Trajectory(t, Pose(Q.from_rotvec(np.outer(t, [0.0, 0.0, 1.0])), np.outer(t, [1.0, 0.0, 0.0])))
    out = smooth(turn).trajectory  # a constant turn along a straight line is already smooth
    assert np.rad2deg(Q.angle_between(out.quats, turn.quats)).max() < 0.01


def test_result_summary_is_json() -> None:
    rng = np.random.default_rng(37)
    truth = _truth(300, rng)
    noisy, idx = _noisy(truth, rng)
    res = smooth(noisy)
    d = json.loads(json.dumps(res.to_dict()))
    assert d["outliers"] == sorted(idx.tolist())
    assert d["strength_s"] == pytest.approx(res.strength)
    assert d["roughness_after"]["rotation_rad_s2"] < d["roughness_before"]["rotation_rad_s2"]
    assert 0.3 < d["noise_rotation_deg"] / (1 / math.sqrt(3)) < 1.5


# ---------------------------------------------------------------------------------------------- roughness
def test_roughness_known_answers() -> None:
    t = np.sort(np.random.default_rng(40).uniform(0, 10, 200))
    # constant angular velocity about a fixed axis: zero angular acceleration
    q = Q.from_rotvec(np.outer(t, [0.1, -0.2, 0.3]))
    # constant linear acceleration a: position ½ a t²
    acc = np.array([0.5, -1.0, 2.0])
    p = 0.5 * t[:, None] ** 2 * acc
    r = roughness(Trajectory(t, Pose(q, p)))
    assert isinstance(r, Roughness)
    assert r.rotation < 1e-9
    assert r.position == pytest.approx(np.linalg.norm(acc), rel=1e-9)
    # constant angular acceleration about a fixed axis
    alpha = 0.7
    q2 = Q.from_rotvec(np.outer(0.5 * alpha * t**2, [0.0, 0.6, 0.8]))
    assert roughness(Trajectory(t, Pose(q2, p))).rotation == pytest.approx(alpha, rel=1e-6)
    assert roughness(Trajectory([0.0, 1.0], Pose(Q.identity(2), np.zeros((2, 3))))) == Roughness(0.0, 0.0)


# ---------------------------------------------------------------------------------------------- kernels
def _random_band(rng: np.random.Generator, n: int, p: int) -> np.ndarray:
    A = rng.normal(size=(n, n))
    mask = np.abs(np.subtract.outer(np.arange(n), np.arange(n))) <= p // 2
    B = np.where(mask, A, 0.0)
    return B @ B.T + n * np.eye(n) * 0.1


def _to_band(M: np.ndarray, p: int) -> np.ndarray:
    n = M.shape[0]
    band = np.zeros((n, p + 1))
    for k in range(p + 1):
        band[k:, k] = np.diagonal(M, -k)
    return band


def test_banded_cholesky_solve_and_selected_inverse_match_dense() -> None:
    rng = np.random.default_rng(41)
    n, p = 40, K.P
    M = _random_band(rng, n, p)
    band = _to_band(M, p)
    assert K.cholesky_band(band, p) == -1
    b = rng.normal(size=n)
    x = b.copy()
    K.solve_band(band, p, x)
    np.testing.assert_allclose(M @ x, b, atol=1e-10)
    Z = np.zeros_like(band)
    K.selinv_band(band, p, Z)
    np.testing.assert_allclose(Z, _to_band(np.linalg.inv(M), p), atol=1e-12)
    # a matrix that is not positive definite reports its first bad row
    bad = _to_band(M - 1e3 * np.eye(n), p)
    assert K.cholesky_band(bad, p) == 0


def test_normal_equations_are_the_gradient_of_the_cost() -> None:
    """The assembled right-hand side is minus half the gradient of the cost along left perturbations, and the
    assembled matrix is the Gauss-Newton Hessian (checked on the linear position problem, where it is exact)."""
    assemble, band_p = K.assemble, K.P
    rng = np.random.default_rng(42)
    truth = _truth(12, rng, speed=3.0)
    noisy, _ = _noisy(truth, rng, outliers=0.0, rot_deg=5.0)
    data = np.ascontiguousarray(Q.unwrap(noisy.quats))
    w = rng.uniform(0.5, 2.0, 12)
    W = np.ascontiguousarray(w[:, None, None] * np.eye(3))
    ch = S.Channel("rot", data, w, 1.0)
    lam_j, lam_v = np.full(12, 0.01), np.full(11, 0.001)
    est = np.ascontiguousarray(Q.unwrap(truth.quats))
    t = truth.timestamps

    def cost(X: np.ndarray) -> float:
        v, A, B, d = S.terms(ch, X)
        band, rhs = np.zeros((36, band_p + 1)), np.zeros(36)
        return assemble(v, A, B, d, W, t, lam_j, lam_v, band, rhs)

    v, A, B, d = S.terms(ch, est)
    band, rhs = np.zeros((36, band_p + 1)), np.zeros(36)
    assemble(v, A, B, d, W, t, lam_j, lam_v, band, rhs)
    h = 1e-6
    grad = np.empty(36)
    for j in range(36):
        e = np.zeros((12, 3))
        e.flat[j] = h
        up, dn = np.empty_like(est), np.empty_like(est)
        K.apply_step(est, e, 1.0, up)
        K.apply_step(est, e, -1.0, dn)
        grad[j] = (cost(up) - cost(dn)) / (2 * h)
    np.testing.assert_allclose(rhs, -0.5 * grad, rtol=1e-4, atol=1e-6 * np.abs(grad).max())
    # position: cost(x + e) = cost(x) - 2 rhs·e + eᵀ M e exactly
    pos = S.Channel("pos", np.ascontiguousarray(noisy.positions), w, 1.0)
    x0 = np.ascontiguousarray(truth.positions)
    v, A, B, d = S.terms(pos, x0)
    band, rhs = np.zeros((36, band_p + 1)), np.zeros(36)
    c0 = assemble(v, A, B, d, W, t, lam_j, lam_v, band, rhs)
    M = np.zeros((36, 36))
    for k in range(band_p + 1):
        M[np.arange(k, 36), np.arange(36 - k)] = band[k:, k]
    M = M + np.tril(M, -1).T
    e = rng.normal(size=36) * 1e-2
    v2, A2, B2, d2 = S.terms(pos, x0 + e.reshape(12, 3))
    c1 = assemble(v2, A2, B2, d2, W, t, lam_j, lam_v, np.zeros_like(band), np.zeros(36))
    assert c1 == pytest.approx(c0 - 2 * rhs @ e + e @ M @ e, rel=1e-9)


# ---------------------------------------------------------------------------------------------- validation
def _small() -> Trajectory:
    rng = np.random.default_rng(50)
    return _noisy(_truth(30, rng), rng, outliers=0.0)[0]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"method": "kalman"}, "method: expected one of spline, window, squad, got 'kalman'"),
        ({"method": 3}, "method: expected one of"),
        ({"strength": -1.0}, "strength: must be a positive finite number of seconds, got -1.0"),
        ({"strength": 0.0}, "strength: must be a positive"),
        ({"strength": float("nan")}, "strength: must be a positive"),
        ({"strength": "fast"}, "strength: expected seconds"),
        ({"strength": True}, "strength: expected seconds"),
        ({"strength": (0.1, 0.2, 0.3)}, "strength: expected a number of seconds or a pair"),
        ({"strength": (0.1, -2)}, "strength: must be a positive"),
        ({"weights": np.ones(29)}, "weights: expected shape \\(30,\\)"),
        ({"weights": -np.ones(30)}, "weights: must be non-negative; negative weight at index 0"),
        ({"weights": np.zeros(30)}, "weights: all weights are zero"),
        ({"weights": np.full(30, np.nan)}, "weights: contains NaN"),
        ({"loss": "bisquare"}, "loss: expected one of tukey, huber, cauchy, l2, got 'bisquare'"),
        ({"fps": 0}, "fps: expected a positive number of frames per second, got 0"),
        ({"fps": -30.0}, "fps: expected a positive"),
        ({"fps": 1e12}, "fps: .*more than 10 million"),
        ({"max_iter": 0}, "max_iter: expected a positive integer, got 0"),
        ({"tol": -1.0}, "tol: expected a positive number, got -1.0"),
    ],
)
def test_bad_arguments_raise(kwargs: dict, match: str) -> None:
    with pytest.raises(PosekitError, match=match):
        smooth(_small(), **kwargs)


def test_bad_trajectory_and_covariance_raise() -> None:
    with pytest.raises(PosekitError, match="trajectory: expected a posekit.Trajectory, got ndarray"):
        smooth(np.zeros((3, 7)))
    with pytest.raises(PosekitError, match="trajectory: expected a posekit.Trajectory, got list"):
        roughness([1, 2])
    traj = _small()
    cov = np.broadcast_to(np.eye(6) * 1e-4, (30, 6, 6)).copy()
    cov[7, 4, 4] = -1.0
    with pytest.raises(PosekitError, match="covariance: the position block of frame 7 is not positive semi-definite"):
        smooth(traj.replace(covariance=cov))
    cov[7] = np.eye(6) * 1e-4
    cov[3, :3, :3] = np.diag([1e-4, 1e-4, -1e-6])
    with pytest.raises(PosekitError, match="covariance: the rotation block of frame 3 is not positive semi-definite"):
        smooth(traj.replace(covariance=cov))
    cov[3, :3, :3] = 0.0  # a zero block is "not observed" (issue 27), no longer an error
    assert np.isfinite(smooth(traj.replace(covariance=cov)).trajectory.quats).all()


# ---------------------------------------------------------------------------------------------- other methods, losses
@pytest.mark.parametrize(
    ("method", "rot_gain", "pos_gain", "worst"), [("window", 5.0, 2.0, 1.5), ("squad", 4.0, 2.0, 2.0)]
)
def test_window_and_squad_methods(method: str, rot_gain: float, pos_gain: float, worst: float) -> None:
    rng = np.random.default_rng(60)
    truth = _truth(600, rng)
    noisy, idx = _noisy(truth, rng)
    res = smooth(noisy, method=method)
    assert res.method == method
    np.testing.assert_array_equal(res.trajectory.timestamps, noisy.timestamps)
    r0, p0 = _errors(noisy, truth)
    r1, p1 = _errors(res.trajectory, truth)
    assert _rms(r0) / _rms(r1) >= rot_gain
    assert _rms(p0) / _rms(p1) >= pos_gain
    assert r1.max() < worst
    assert set(idx.tolist()) <= set(res.outliers.tolist())
    assert res.strength > 0
    # a given strength is used; more strength, smoother output
    soft = smooth(noisy, method=method, strength=0.1)
    hard = smooth(noisy, method=method, strength=0.6)
    assert soft.strength == 0.1 and hard.strength == 0.6
    assert hard.roughness_after.rotation < soft.roughness_after.rotation
    # resampling
    up = smooth(noisy, method=method, strength=0.3, fps=50.0)
    np.testing.assert_allclose(np.diff(up.trajectory.timestamps), 0.02, atol=1e-9)


@pytest.mark.parametrize("method", ["window", "squad"])
def test_a_loss_the_method_does_not_support_names_both(method: str) -> None:
    with pytest.raises(PosekitError, match=f"loss: loss 'tukey' does not go with method '{method}'"):
        smooth(_small(), method=method, loss="tukey")


def test_loss_none_is_the_method_default() -> None:
    """``loss=None`` is Tukey for the spline (Tukey rejects a 40° outlier completely; Huber keeps it weighted)
    and Cauchy for the window methods (the Cauchy weights of the window averages differ from Huber's)."""
    rng = np.random.default_rng(62)
    noisy, idx = _noisy(_truth(90, rng), rng, outliers=0.03, outlier_deg=40.0)
    spline = smooth(noisy, strength=0.3)
    assert np.all(spline.weights[idx] == 0.0)
    assert np.all(smooth(noisy, strength=0.3, loss="huber").weights[idx] > 0.0)
    for method in ("window", "squad"):
        default = smooth(noisy, method=method, strength=0.3).quats
        np.testing.assert_array_equal(default, smooth(noisy, method=method, strength=0.3, loss="cauchy").quats)
        assert np.abs(default - smooth(noisy, method=method, strength=0.3, loss="huber").quats).max() > 1e-9


def test_window_gcv_fits_each_grid_point_once(monkeypatch) -> None:
    """Choosing the window strength fits each of the 10 grid strengths once (rotation and position from the same
    fit), then the final fit at the chosen pair: at most 12 window passes."""
    from posekit.smooth import window as W

    calls = []
    real = W.window_means

    def counting(*args, **kwargs):
        calls.append(args[2])
        return real(*args, **kwargs)

    monkeypatch.setattr(W, "window_means", counting)
    rng = np.random.default_rng(63)
    smooth(_noisy(_truth(120, rng), rng)[0], method="window")
    assert len(calls) <= W.GCV_GRID + 2
    assert len(set(calls[: W.GCV_GRID])) == W.GCV_GRID  # one fit per grid strength


def test_robust_loss_resists_outliers_that_l2_follows() -> None:
    rng = np.random.default_rng(61)
    truth = _truth(600, rng)
    noisy, idx = _noisy(truth, rng, outliers=0.03, outlier_deg=30.0)
    worst = {}
    for loss in ("tukey", "huber", "cauchy", "l2"):
        r, _ = _errors(smooth(noisy, strength=0.3, loss=loss).trajectory, truth)
        worst[loss] = r.max()
    assert worst["tukey"] < 1.0 and worst["cauchy"] < 1.0
    assert worst["l2"] > 2 * worst["tukey"]
    assert worst["huber"] < worst["l2"]


def test_near_duplicate_timestamps_and_gaps() -> None:
    rng = np.random.default_rng(62)
    t = _times(400, rng)
    t[200:] += 5.0  # a 5 s gap in the recording
    t[100] = t[99] + 1e-7  # a near-duplicate timestamp
    motion = _motion(rng)
    truth = motion(t)
    noisy, _ = _noisy(truth, rng)
    res = smooth(noisy)
    np.testing.assert_array_equal(res.trajectory.timestamps, t)
    r0, _ = _errors(noisy, truth)
    r1, _ = _errors(res.trajectory, truth)
    assert _rms(r0) / _rms(r1) >= 4.0
    assert r1.max() < 1.5


def test_only_weight_ratios_matter() -> None:
    rng = np.random.default_rng(63)
    truth = _truth(300, rng)
    noisy, _ = _noisy(truth, rng)
    w = rng.uniform(0.2, 2.0, 300)
    a = smooth(noisy, strength=0.3, weights=w).trajectory
    b = smooth(noisy, strength=0.3, weights=7.0 * w).trajectory
    assert np.rad2deg(Q.angle_between(a.quats, b.quats)).max() < 1e-7
    cov = np.broadcast_to(np.eye(6) * 1e-5, (300, 6, 6)) * w[:, None, None]
    c1 = smooth(noisy.replace(covariance=cov), strength=0.3).trajectory
    c2 = smooth(noisy.replace(covariance=cov * 100.0), strength=0.3).trajectory
    assert np.rad2deg(Q.angle_between(c1.quats, c2.quats)).max() < 1e-7
    # a covariance proportional to 1 / weights is the same as those weights
    inv = smooth(noisy, strength=0.3, weights=1 / w).trajectory
    assert np.rad2deg(Q.angle_between(c1.quats, inv.quats)).max() < 1e-6


# ---------------------------------------------------------------------------------------------- gaps (issue 17)
def test_fps_on_one_and_two_frames_is_linear_between_them() -> None:
    """One or two frames are kept as they are; ``fps`` resamples them linearly: at ``s = k / 4`` of the way the
    position is ``p0 + s (p1 − p0)`` and the orientation ``q0 ⊗ Rz(90° s)`` (SLERP), whatever the sign of q1."""
    q0 = Q.from_axis_angle([1.0, 0, 0], 30.0, degrees=True)
    q1 = Q.multiply(q0, Q.from_axis_angle([0, 0, 1.0], 90.0, degrees=True))
    p0, p1 = np.array([1.0, -2.0, 0.5]), np.array([3.0, 2.0, -1.5])
    two = Trajectory([2.0, 3.0], Pose(np.stack([q0, -q1]), np.stack([p0, p1])))
    for method in ("spline", "window", "squad"):
        out = smooth(two, method=method, fps=4.0).trajectory
        s = np.arange(5) / 4.0
        np.testing.assert_allclose(out.timestamps, 2.0 + s, atol=1e-12)
        np.testing.assert_allclose(out.positions, p0 + s[:, None] * (p1 - p0), atol=1e-12)
        want = Q.multiply(q0, Q.from_axis_angle([0, 0, 1.0], 90.0 * s, degrees=True))
        assert Q.angle_between(out.quats, want).max() < 1e-12
    one = Trajectory([5.0], Pose(q0, p0[None]))
    out = smooth(one, fps=30.0).trajectory
    np.testing.assert_array_equal(out.timestamps, [5.0])
    np.testing.assert_allclose(out.positions, [p0], atol=0)
    assert Q.angle_between(out.quats, q0).max() < 1e-15


def test_resampled_fit_passes_through_the_plain_fit_at_every_input_time() -> None:
    """The resampling curves interpolate the smoothed frames: at 60 fps over 30 fps input times (every second
    output time is an input time) the resampled fit equals the plain fit at the same strengths, at every frame
    (with a chosen strength the fit is checked at the first frame only: :func:`test_resampling_at_fps`)."""
    rng = np.random.default_rng(171)
    t = np.arange(120) / 30.0
    truth = _motion(rng)(t)
    noisy, _ = _noisy(truth, rng)
    out = smooth(noisy, strength=(0.3, 0.4), fps=60.0).trajectory
    np.testing.assert_allclose(out.timestamps[::2], t, atol=1e-12)
    same = smooth(noisy, strength=(0.3, 0.4)).trajectory
    assert np.rad2deg(Q.angle_between(out.quats[::2], same.quats)).max() < 1e-6
    np.testing.assert_allclose(out.positions[::2], same.positions, atol=1e-8)
    # and half-way between two frames it is not simply one of them
    assert np.rad2deg(Q.angle_between(out.quats[1::2], same.quats[:-1])).min() > 1e-4


def test_an_iteration_cap_too_small_reports_not_converged() -> None:
    """One IRLS iteration cannot meet a 1e-7 tolerance on a noisy path with outliers; enough iterations do."""
    rng = np.random.default_rng(172)
    noisy, _ = _noisy(_truth(120, rng), rng, outliers=0.03, outlier_deg=30.0)
    capped = smooth(noisy, strength=0.3, max_iter=1)
    assert not capped.converged and capped.iterations >= 1
    full = smooth(noisy, strength=0.3)
    assert full.converged and full.iterations > capped.iterations
    for method in ("window", "squad"):
        assert smooth(noisy, method=method, strength=0.3).converged


@pytest.mark.parametrize("method", ["window", "squad"])
def test_window_and_squad_robust_losses_resist_outliers(method: str) -> None:
    """The robust losses of the window methods keep the path near the truth at gross outlier frames (30°);
    ``"l2"`` is pulled towards them (measured worst error there, window / squad: cauchy 0.47° / 0.37°, huber
    0.56° / 0.41°, l2 1.84° / 2.78°)."""
    rng = np.random.default_rng(173)
    truth = _truth(240, rng)
    noisy, idx = _noisy(truth, rng, outliers=0.03, outlier_deg=30.0)
    worst = {}
    for loss in ("cauchy", "huber", "l2"):
        res = smooth(noisy, method=method, strength=0.3, loss=loss)
        worst[loss] = _errors(res.trajectory, truth)[0][idx].max()
    assert worst["cauchy"] < 0.5 * worst["l2"] and worst["huber"] < worst["l2"]

"""Tests of posekit.smooth written against survivors of a mutation run over posekit/smooth/*.py.

Each test pins a property that a surviving mutant broke, with its expected value derived independently of the code
under test: hand-worked answers (the summary dict of a result built by hand, the vertex of a parabola, the weighted
mean angle of rotations about one axis, a line that a local-linear window reproduces), invariances (scaling or
translating the points of a robust mean, reversing the time of a crossfade, a quaternion's sign, the information's
scale in GCV) and second methods (brute-force loops for Mahalanobis norms and triangular-kernel key averages, a
one-axis rotation scored as a scalar position, the GCV of a least-squares line). Internal functions are called
directly where the public API cannot reach the branch.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.pose import Pose
from posekit.smooth import SmoothResult, SmoothWarning, smooth
from posekit.smooth import robust as R
from posekit.smooth import spline as S
from posekit.smooth import squad as SQ
from posekit.smooth import strength as G
from posekit.smooth import window as W
from posekit.smooth.result import Roughness
from posekit.trajectory import Trajectory

FPS = 30.0


def _rz(angles: np.ndarray) -> np.ndarray:
    """Unit quaternions of rotations by ``angles`` (rad) about z."""
    return Q.from_rotvec(np.outer(angles, [0.0, 0.0, 1.0]))


def _noisy_turn(n: int, seed: int, rot_noise: float = 0.01, pos_noise: float = 0.005) -> Trajectory:
    """``n`` frames at 30 Hz turning at 0.5 rad/s about z and moving along x at 0.3 units/s, with Gaussian noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FPS
    q = Q.multiply(Q.from_rotvec(rng.normal(0, rot_noise, (n, 3))), _rz(0.5 * t))
    p = np.outer(t, [0.3, 0.0, 0.0]) + rng.normal(0, pos_noise, (n, 3))
    return Trajectory(t, Pose(q, p))


def _local_data(t: np.ndarray, q: np.ndarray, p: np.ndarray, wr: np.ndarray, wp: np.ndarray,
                loss: str = "cauchy") -> W.LocalData:
    return W.LocalData(np.ascontiguousarray(q, dtype=np.float64), np.ascontiguousarray(p, dtype=np.float64), t,
                       np.asarray(wr, np.float64), np.asarray(wp, np.float64), loss, float(t[-1] - t[0]),
                       float(np.median(np.diff(t))))


# ---------------------------------------------------------------------------------------------- result.to_dict
def test_summary_dict_fields_of_a_result_built_by_hand() -> None:
    """Frames counted, an infinite strength as None, the converged flag and the per-frame strengths under the
    channel names, for a result whose every field is set by hand."""
    t = np.array([0.0, 0.1, 0.2])
    traj = Trajectory(t, Pose(np.tile([1.0, 0.0, 0.0, 0.0], (3, 1)), np.zeros((3, 3))))
    spf = np.array([[math.inf, 0.25], [math.inf, 0.5], [math.inf, 0.25]])
    res = SmoothResult(traj, math.inf, 0.25, np.array([2]), np.ones(3), Roughness(1.0, 2.0), Roughness(0.5, 0.25),
                       converged=False, iterations=7, strength_per_frame=spf)
    d = res.to_dict()
    assert d["frames"] == 3
    assert d["strength_s"] is None
    assert d["strength_position_s"] == 0.25
    assert d["converged"] is False
    assert d["iterations"] == 7
    assert d["outliers"] == [2]
    assert d["strength_per_frame_s"] == {"rotation": [None, None, None], "position": [0.25, 0.5, 0.25]}
    assert d["strength_range_s"] == {"rotation": [None, None], "position": [0.25, 0.5]}
    assert "strength_per_frame_s" not in res.to_dict(per_frame=False)


# ---------------------------------------------------------------------------------------------- robust
def test_information_without_a_covariance_is_the_weights_times_the_identity() -> None:
    t = np.array([0.0, 0.1, 0.2, 0.3])
    traj = Trajectory(t, Pose(np.tile([1.0, 0.0, 0.0, 0.0], (4, 1)), np.zeros((4, 3))))
    w = np.array([0.0, 0.5, 2.0, 1.0])
    Wr, Wp, unit = R.information(traj, w)
    expected = np.array([wi * np.eye(3) for wi in w])
    assert Wr.shape == (4, 3, 3) and Wp.shape == (4, 3, 3)
    np.testing.assert_array_equal(Wr, expected)
    np.testing.assert_array_equal(Wp, expected)
    assert unit == (1.0, 1.0)


def test_mahalanobis_norms_match_a_loop() -> None:
    rng = np.random.default_rng(3)
    d = rng.normal(size=(6, 3))
    A = rng.normal(size=(6, 3, 3))
    W0 = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(3)
    expected = [math.sqrt(float(d[i] @ W0[i] @ d[i])) for i in range(6)]
    np.testing.assert_allclose(R.mahalanobis(d, W0), expected, rtol=1e-12)


@pytest.mark.parametrize("loss", ["cauchy", "huber"])
def test_robust_point_mean_is_equivariant_under_scaling_and_translation(loss: str) -> None:
    """The robust weights depend on the distances over their weighted median, so scaling every point by c and
    shifting them by b moves the mean to c·mean + b with the same weights."""
    rng = np.random.default_rng(4)
    pts = rng.normal(size=(3, 9, 3))
    pts[:, 0] += 6.0  # an outlier in every group
    w = rng.uniform(0.5, 2.0, (3, 9))
    mean, rw = R.robust_point_mean(pts, w, loss)
    b = np.array([1.0, -2.0, 3.0])
    for c in (1e-3, 1e3):
        mean_c, rw_c = R.robust_point_mean(c * pts + b, w, loss)
        np.testing.assert_allclose(mean_c, c * mean + b, rtol=1e-9, atol=1e-9 * max(c, 1.0))
        np.testing.assert_allclose(rw_c, rw, rtol=1e-9)
    assert (rw[:, 0] < rw[:, 1:].min(axis=1)).all()  # the outlier counts least


# ---------------------------------------------------------------------------------------------- spline helpers
def test_argmin_refinement_finds_the_vertex_of_a_parabola_next_to_the_grid_end() -> None:
    """A parabola in log τ with its vertex 0.3 grid steps below the second grid point: the minimum is at index 1
    and the three-point refinement gives the vertex exactly."""
    lg = np.log(np.geomspace(0.1, 10.0, 9))
    step = lg[1] - lg[0]
    vertex = lg[1] - 0.3 * step
    score = ((lg - vertex) ** 2 + 2.0)[:, None]
    j, x = S._argmin_log(score, lg)
    assert j[0] == 1
    assert x[0] == pytest.approx(vertex, abs=1e-12)


def test_crossfade_reversed_in_time_is_the_reversed_crossfade() -> None:
    """Swapping the two fits and reversing the zone gives the same blend reversed (the weights rise as
    3s² − 2s³ at the frame centres s = (i + 1/2) / m, symmetric about the middle), and two equal fits blend to
    themselves."""
    rng = np.random.default_rng(5)
    m = 8

    def fit() -> tuple:
        return (Q.from_rotvec(rng.normal(0, 0.2, (m, 3))), rng.normal(size=(m, 3)), rng.uniform(0.1, 1.0, m),
                rng.uniform(0.1, 1.0, m), None)

    a, b = fit(), fit()

    def blend(before: tuple, after: tuple) -> tuple[np.ndarray, ...]:
        X, x, tr, tp = np.empty((m, 4)), np.empty((m, 3)), np.empty(m), np.empty(m)
        S._crossfade(before, after, X, x, tr, tp, None, slice(0, m))
        return X, x, tr, tp

    def rev(f: tuple) -> tuple:
        return tuple(None if v is None else v[::-1].copy() for v in f)

    fwd = blend(a, b)
    back = blend(rev(b), rev(a))
    assert np.all(Q.angle_between(fwd[0], back[0][::-1]) < 1e-9)
    for k in (1, 2, 3):
        np.testing.assert_allclose(fwd[k], back[k][::-1], rtol=1e-12, atol=1e-12)
    same = blend(a, a)
    np.testing.assert_allclose(same[1], a[1], rtol=1e-12)
    # from 0 to 1: the weights themselves, rising inside (0, 1) and summing to 1 at mirrored frames
    zero = (a[0], np.zeros((m, 3)), a[2], a[3], None)
    one = (a[0], np.ones((m, 3)), a[2], a[3], None)
    wgt = blend(zero, one)[1][:, 0]
    assert np.all(np.diff(wgt) > 0) and wgt[0] > 0 and wgt[-1] < 1
    np.testing.assert_allclose(wgt + wgt[::-1], 1.0, rtol=1e-12)
    s = (np.arange(m) + 0.5) / m
    np.testing.assert_allclose(wgt, s * s * (3.0 - 2.0 * s), rtol=1e-12)


def _singular_message(k: int, t: np.ndarray) -> str:
    return (f"smooth: the normal equations are singular near frame {k} (t = {t[k]:.9g} s): too little data there, "
            f"or timestamps too close together for the strength (closest spacing 0.1 s)")


@pytest.mark.parametrize("frame", [4, 0])
def test_a_frame_without_weight_at_zero_strength_makes_the_rotation_step_singular(frame: int) -> None:
    """At strength 0 the penalty vanishes, so a frame of weight 0 leaves its rows of the normal equations zero (frame
    0: the very first pivot, row 0, fails) and the error names that frame."""
    n = 10
    t = np.arange(n) * 0.1
    q = _rz(0.1 * np.arange(n))
    ch = S.Channel("rot", q, np.ones(n), 1.0)
    w = np.ones(n)
    w[frame] = 0.0
    with pytest.raises(PosekitError) as e:
        S._gn_step(ch, q.copy(), w, t, 0.0, 0.1)
    assert str(e.value) == _singular_message(frame, t)


def test_a_first_frame_without_weight_at_zero_strength_makes_the_position_step_singular() -> None:
    n = 10
    t = np.arange(n) * 0.1
    p = np.outer(t, [1.0, 2.0, 3.0])
    ch = S.Channel("pos", p, np.ones(n), 1.0)
    w = np.ones(n)
    w[0] = 0.0
    lam = (np.zeros(n), np.zeros(n - 1))
    with pytest.raises(PosekitError) as e:
        S._iso_step(ch, p.copy(), w, t, lam)
    assert str(e.value) == _singular_message(0, t)


def test_mean_step_of_rotations_about_one_axis_is_their_weighted_mean_angle() -> None:
    """On rotations about z the tangent-space mean at any z rotation is exact: the constant pose is the rotation by
    the weighted mean angle, whatever the other frames of the current estimate (weights summing to less than 1)."""
    n = 7
    ang = np.array([0.3, -0.2, 0.1, 0.25, -0.1, 0.05, 0.2])
    w = np.array([0.1, 0.2, 0.05, 0.1, 0.15, 0.05, 0.1])
    ch = S.Channel("rot", _rz(ang), w, 1.0)
    est = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    est[: n // 2] = Q.from_rotvec(np.array([1.0, 0.5, 0.0]))  # off the axis, except at the middle frame and after
    eps, _, _ = S._mean_step(ch, est, w)
    out = S._update(ch, est, eps)
    target = _rz(np.array([float(w @ ang) / float(w.sum())]))
    assert np.all(Q.angle_between(out, np.broadcast_to(target, out.shape)) < 1e-12)
    pos = S.Channel("pos", np.outer(ang, [1.0, 2.0, 0.0]), w, 1.0)
    est_p = np.zeros((n, 3))
    out_p = S._update(pos, est_p, S._mean_step(pos, est_p, w)[0])
    np.testing.assert_allclose(out_p, np.broadcast_to((w @ pos.data) / w.sum(), (n, 3)), atol=1e-15)


def test_mean_step_without_weight_raises() -> None:
    ch = S.Channel("pos", np.zeros((4, 3)), np.ones(4), 1.0)
    with pytest.raises(PosekitError) as e:
        S._mean_step(ch, np.zeros((4, 3)), np.zeros(4))
    assert str(e.value) == "smooth: no frame with non-zero weight to average"


def test_one_frame_resampled_at_several_times_is_that_frame_everywhere() -> None:
    q = Q.from_rotvec(np.array([[0.1, 0.2, 0.3]]))
    traj = Trajectory(np.array([1.0]), Pose(q, np.array([[1.0, 2.0, 3.0]])))
    out = S._resample_short(traj, np.array([0.0, 1.0, 2.5]))
    assert out.quats.shape == (3, 4)
    np.testing.assert_allclose(out.quats, np.repeat(q, 3, 0))
    np.testing.assert_allclose(out.positions, np.tile([1.0, 2.0, 3.0], (3, 1)))


def test_scores_of_a_rotation_about_one_axis_are_those_of_the_angle_as_a_position() -> None:
    """Developed, rotations about z are their angles on the z axis: the scores of the rotation channel equal those
    of a position channel holding the angles."""
    rng = np.random.default_rng(6)
    n = 40
    t = np.arange(n) / FPS
    truth = 0.8 * np.sin(2.0 * t)
    ang = truth + rng.normal(0, 0.02, n)
    est = truth + rng.normal(0, 0.005, n)
    w = rng.uniform(0.5, 1.5, n)
    taus = np.geomspace(0.01, 1.0, 5)
    rot = S.Channel("rot", _rz(ang), w, float(w.mean()))
    pos = S.Channel("pos", np.outer(ang, [0.0, 0.0, 1.0]), w, float(w.mean()))
    rss_r, tr_r = S._scores([rot], [_rz(est)], w, t, 1 / FPS, taus)
    rss_p, tr_p = S._scores([pos], [np.outer(est, [0.0, 0.0, 1.0])], w, t, 1 / FPS, taus)
    np.testing.assert_allclose(rss_r, rss_p, rtol=1e-5, atol=1e-14)  # rounding: residuals of 1e-3 squared
    np.testing.assert_allclose(tr_r, tr_p, rtol=1e-9)


def _still_rotation(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n) / FPS
    return t, Q.from_rotvec(rng.normal(0, 0.01, (n, 3)) + [0.1, 0.2, 0.3])


def test_a_drift_a_line_detects_is_not_judged_a_constant() -> None:
    """A still rotation and a slow position drift in 5 mm noise. A least-squares line (numpy, 2 parameters an axis)
    beats the constant's GCV by a factor 1.3 to 1.9, more than the margin 1 + 3 log(m)/m: the position is not
    judged constant (the rotation, still, is)."""
    rng = np.random.default_rng(1)
    n = 90
    t, q = _still_rotation(rng, n)
    p = np.outer(t - t.mean(), [0.004, 0.0, 0.0]) + rng.normal(0, 0.005 / math.sqrt(3), (n, 3))
    m = 3.0 * n
    line = np.column_stack([np.ones(n), t])
    resid = p - line @ np.linalg.lstsq(line, p, rcond=None)[0]
    ratio = G.gcv(float(((p - p.mean(axis=0)) ** 2).sum()), 3.0, m) / G.gcv(float((resid**2).sum()), 6.0, m)
    assert 1.3 < ratio < 1.9 and ratio > 1.0 + 3.0 * math.log(m) / m
    res = smooth(Trajectory(t, Pose(q, p)))
    assert res.strength == math.inf
    assert math.isfinite(res.strength_position)


def test_a_still_camera_with_most_frames_weighted_out_is_judged_constant() -> None:
    """A still camera (rotation and position) with only 20 of its 200 frames counting: both channels are constant,
    the frames of weight 0 adding no observations to the verdict."""
    rng = np.random.default_rng(3)
    n = 200
    t, q = _still_rotation(rng, n)
    p = rng.normal(0, 0.005, (n, 3)) + [1.0, 2.0, 3.0]
    w = np.zeros(n)
    w[rng.choice(n, 20, replace=False)] = 1.0
    res = smooth(Trajectory(t, Pose(q, p)), weights=w)
    assert res.strength == math.inf and res.strength_position == math.inf


# ---------------------------------------------------------------------------------------------- spline irls
def _spline_problem(traj: Trajectory, loss: str = "tukey") -> tuple[S.Problem, S.State]:
    n = len(traj)
    q = np.ascontiguousarray(Q.unwrap(traj.quats.astype(np.float64)))
    p = np.ascontiguousarray(traj.positions, dtype=np.float64)
    base_w = np.ones(n)
    g = S._globals(traj.replace(world_from_cam=Pose(q, p)), q, base_w)
    pb = S._problem(g, q, p, base_w, slice(0, n), loss, 1e-9)
    return pb, S.State(q.copy(), p.copy(), np.ones(n), np.zeros(n))


def test_irls_with_given_weights_keeps_them_fixed() -> None:
    traj = _noisy_turn(40, 7)
    pb, st = _spline_problem(traj)
    rng = np.random.default_rng(7)
    u0, z0 = rng.uniform(0.2, 1.0, 40), rng.uniform(0.0, 3.0, 40)
    out = S.irls(pb, (0.1, 0.1), st, 50, weights=(u0, z0))
    np.testing.assert_array_equal(out.u, u0)
    np.testing.assert_array_equal(out.z, z0)
    assert out.converged


def test_irls_does_not_depend_on_the_sign_of_a_start_quaternion() -> None:
    traj = _noisy_turn(40, 8)
    pb, st = _spline_problem(traj)
    flipped = st.X.copy()
    flipped[[5, 20]] *= -1.0
    a = S.irls(pb, (0.1, 0.1), st, 50)
    b = S.irls(pb, (0.1, 0.1), S.State(flipped, st.x, st.u, st.z), 50)
    np.testing.assert_allclose(b.u, a.u, atol=1e-9)
    assert np.all(Q.angle_between(a.X, b.X) < 1e-9)
    np.testing.assert_allclose(b.x, a.x, atol=1e-9)


def test_one_or_two_frames_keep_weight_one_for_every_frame_that_counts() -> None:
    traj = Trajectory(np.array([0.0, 0.1]), Pose(Q.from_rotvec(np.array([[0.0, 0.0, 0.1], [0.0, 0.0, 0.2]])),
                                                 np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])))
    np.testing.assert_array_equal(smooth(traj).weights, [1.0, 1.0])
    np.testing.assert_array_equal(smooth(traj, weights=[0.0, 0.5]).weights, [0.0, 1.0])
    np.testing.assert_array_equal(smooth(traj, method="window", weights=[0.25, 0.5]).weights, [1.0, 1.0])


# ---------------------------------------------------------------------------------------------- squad
def test_squad_keys_without_robust_weights_are_triangle_weighted_means() -> None:
    """With ``robust=False`` each key is the triangular-kernel mean (half-width the key spacing, times the frames'
    weights) of the positions and times, computed here by a loop, outlier and all."""
    rng = np.random.default_rng(9)
    n = 60
    t = np.arange(n) / FPS
    p = np.outer(np.sin(t), [1.0, 0.5, 0.0]) + rng.normal(0, 0.01, (n, 3))
    p[17] += 5.0
    wr = wp = rng.uniform(0.5, 1.5, n)
    data = _local_data(t, Q.unwrap(_rz(0.3 * t)), p, wr, wp)
    tau = 0.3
    tm, _, pa = SQ._keys(data, tau, False)
    count = math.ceil(data.duration / tau) + 1
    centres = t[0] + np.linspace(0.0, data.duration, count)
    h = centres[1] - centres[0]
    exp_t, exp_p = [], []
    for c in centres:
        k = np.maximum(0.0, 1.0 - np.abs(t - c) / h) * wp
        exp_t.append(float(k @ t) / float(k.sum()))
        exp_p.append((k @ p) / k.sum())
    order = np.argsort(exp_t)
    np.testing.assert_allclose(tm, np.array(exp_t)[order], rtol=1e-12)
    np.testing.assert_allclose(pa, np.array(exp_p)[order], rtol=1e-10, atol=1e-12)


def test_squad_with_one_frame_that_counts_is_that_frame_everywhere() -> None:
    t = np.array([0.0, 0.5, 1.0])
    q = Q.from_rotvec(np.array([[0.0, 0.0, 0.1], [0.2, 0.0, 0.3], [0.0, 0.1, 0.0]]))
    p = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0], [4.0, 0.0, 0.0]])
    res = smooth(Trajectory(t, Pose(q, p)), method="squad", strength=10.0, weights=[0.0, 1.0, 0.0])
    assert np.all(Q.angle_between(res.quats, np.broadcast_to(q[1], (3, 4))) < 1e-9)
    np.testing.assert_allclose(res.positions, np.tile(p[1], (3, 1)), atol=1e-9)


# ---------------------------------------------------------------------------------------------- strength.local_gcv
def _gcv_case(n: int = 12) -> tuple:
    rng = np.random.default_rng(10)
    pa = rng.normal(size=(n, 3))
    dirs = rng.normal(size=(n, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    p = pa + 0.2 * dirs  # every frame 0.2 from its fit
    q = qa = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    return qa, pa, q, p


def test_local_gcv_of_equal_residuals_is_the_formula_and_ignores_frames_without_data() -> None:
    """Every counted frame 0.2 from the fit: the Tukey weights are all (1 − (1.5382 / 9)²)² (each residual is the
    median), so GCV = (Σ u r² / 3N) / (1 − trace / 3N)²; a frame that is not valid drops out whatever its residual."""
    qa, pa, q, p = _gcv_case()
    p[11] += 50.0
    valid = np.ones(12, bool)
    valid[11] = False
    wp = np.ones(12)
    u = (1.0 - (1.5382 / 9.0) ** 2) ** 2
    m = 33.0
    expected = (u * 11 * 0.04 / m) / (1.0 - 5.0 / m) ** 2
    got = G.local_gcv(1, qa, pa, q, p, np.ones(12), wp, valid, lambda frames: 5.0 * frames / 11.0)
    assert got == pytest.approx(expected, rel=1e-12)


def test_local_gcv_scales_with_the_information() -> None:
    """Information c times larger makes every weighted squared residual, and so GCV, c times larger (the robust
    weights see only the residuals over their median)."""
    rng = np.random.default_rng(11)
    n = 30
    pa = rng.normal(size=(n, 3))
    p = pa + rng.normal(0, 0.1, (n, 3))
    q = qa = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    wp = rng.uniform(0.5, 2.0, n)
    valid = np.ones(n, bool)

    def trace(frames: float) -> float:
        return 0.2 * frames

    base = G.local_gcv(1, qa, pa, q, p, wp, wp, valid, trace)
    assert G.local_gcv(1, qa, pa, q, p, wp, 4.0 * wp, valid, trace) == pytest.approx(4.0 * base, rel=1e-12)


# ---------------------------------------------------------------------------------------------- window
@pytest.mark.filterwarnings("ignore::posekit.smooth.SmoothWarning")  # noise-free data: a noise ratio of 1e-12 / 1e-17
def test_window_resampled_across_a_gap_keeps_a_line_exact() -> None:
    """Positions moving at constant velocity and one constant rotation: the local-linear window reproduces the line
    at every resampled time inside the recording, and a time in the gap (no frame within ±3τ) takes the nearest
    frame's pose."""
    t = np.concatenate([np.arange(31) / FPS, 2.5 + np.arange(31) / FPS])
    v = np.array([0.3, -0.2, 0.1])
    q0 = Q.from_rotvec(np.array([0.2, 0.1, -0.3]))
    traj = Trajectory(t, Pose(np.tile(q0, (len(t), 1)), np.outer(t, v) + 1.0))
    res = smooth(traj, method="window", strength=0.05, fps=10.0)
    out_t = res.timestamps
    inside = ((out_t >= 0.1) & (out_t <= 0.9)) | ((out_t >= 2.6) & (out_t <= 3.4))
    np.testing.assert_allclose(res.positions[inside], np.outer(out_t[inside], v) + 1.0, atol=1e-9)
    gap = (out_t > 1.0 + 0.16) & (out_t < 2.5 - 0.16)
    assert gap.any()
    near = t[np.argmin(np.abs(t[None, :] - out_t[gap, None]), axis=1)]
    np.testing.assert_allclose(res.positions[gap], np.outer(near, v) + 1.0, atol=1e-12)
    assert np.all(Q.angle_between(res.quats, np.broadcast_to(q0, res.quats.shape)) < 1e-9)


def test_a_window_without_rotation_information_takes_the_nearest_frame_with_some() -> None:
    """A window whose frames carry no rotation information is empty for rotation: it takes the rotation of the
    frame nearest its centre among those that carry rotation information (weight 0 ignores a frame), while its
    positions, which have information, are still the window's average; a window with information averages."""
    rng = np.random.default_rng(12)
    t = np.arange(10) * 0.1
    q = Q.from_rotvec(rng.normal(0, 0.3, (10, 3)))
    p = rng.normal(size=(10, 3))
    wr = np.where(np.arange(10) < 5, 1.0, 0.0)
    data = _local_data(t, Q.unwrap(q), p, wr, np.ones(10), loss="l2")
    quats, pos, tm = W._window_means(data, np.array([0.2, 0.72]), 0.15, 0.15, "tri", True)
    assert Q.angle_between(quats[1], data.q[4]) < 1e-12  # frame 4 (0.4 s): the nearest with rotation information
    tri = 1.0 - np.abs(t[6:9] - 0.72) / 0.15  # the triangle's weights on frames 6, 7, 8
    np.testing.assert_allclose(pos[1], tri @ p[6:9] / tri.sum(), rtol=1e-12)
    assert tm[1] == pytest.approx(0.4, abs=1e-12)
    np.testing.assert_allclose(tm[0], 0.2, rtol=1e-12)  # a symmetric triangle about a frame


def test_a_frame_of_weight_0_alone_in_a_gap_is_filled_in_not_kept() -> None:
    """Weight 0 ignores a frame: alone in a long gap, the window and SQUAD methods fill it in from the frames with
    data nearest to it (here all at the origin, unrotated), as the spline does, instead of keeping its own pose."""
    t = np.array([0.0, 0.1, 0.2, 5.0, 10.0, 10.1, 10.2])
    q = np.tile([1.0, 0.0, 0.0, 0.0], (7, 1))
    q[3] = Q.from_rotvec([0.0, 0.0, 1.0])
    p = np.zeros((7, 3))
    p[3] = 100.0
    w = np.ones(7)
    w[3] = 0.0
    for method in ("window", "squad", "spline"):
        out = smooth(Trajectory(t, Pose(q, p)), weights=w, method=method, strength=0.05).trajectory
        assert np.abs(out.positions[3]).max() < 1e-9, method
        assert Q.angle(out.quats[3]) < 1e-9, method


def test_window_method_reports_the_given_strengths_and_zero_weight_frames() -> None:
    traj = _noisy_turn(60, 13)
    w = np.ones(60)
    w[[10, 30]] = 0.0
    res = smooth(traj, method="window", strength=(0.1, 0.3), weights=w)
    assert res.strength == 0.1
    assert res.strength_position == 0.3
    assert res.weights[10] == 0.0 and res.weights[30] == 0.0
    assert np.all(res.weights[w > 0] > 0.0)  # clean data: no frame is rejected (Tukey weight 0.85 at z = 2.5)
    assert np.median(res.weights[w > 0]) > 0.5


def test_window_blocks_hold_at_most_window_entries_pairs(monkeypatch) -> None:
    """The centres go in blocks of at most WINDOW_ENTRIES (centre, frame) pairs, and the blocks change nothing."""
    traj = _noisy_turn(100, 14)
    q = Q.unwrap(traj.quats.astype(np.float64))
    data = _local_data(traj.timestamps, q, traj.positions, np.ones(100), np.ones(100))
    centres = traj.timestamps
    whole = W.window_means(data, centres, 0.1, "gauss")
    shapes = []
    real = W.windows

    def spy(t, c, half):
        idx, mask = real(t, c, half)
        shapes.append(idx.shape)
        return idx, mask

    monkeypatch.setattr(W, "WINDOW_ENTRIES", 300)
    monkeypatch.setattr(W, "windows", spy)
    blocks = W.window_means(data, centres, 0.1, "gauss")
    assert len(shapes) > 1
    assert all(g * m <= 300 for g, m in shapes)
    for a, b in zip(whole, blocks, strict=True):
        np.testing.assert_allclose(b, a, atol=1e-12)


def test_windows_of_no_centres_are_empty() -> None:
    idx, mask = W.windows(np.arange(5) * 0.1, np.zeros(0), 0.2)
    assert idx.shape[0] == 0 and mask.shape[0] == 0


def test_squad_positions_are_a_cubic_between_keys_and_the_window_methods_are_not():
    """SQUAD's positions are a natural cubic spline through its keys (posekit.smooth.squad): between two keys the path
    is one cubic in time. 601 frames at 30 Hz and a strength of 0.5 s give keys every 15 frames; with the l2 loss every
    interior key's window is symmetric, so the key times are those frames exactly, and a cubic fits the 16 frames of
    each interior interval to rounding. The window method's output, a kernel average of noisy data, is no cubic there
    (the test would not tell the two methods apart otherwise)."""
    rng = np.random.default_rng(5)
    t = np.arange(601) / 30.0
    pos = np.column_stack([0.5 * np.sin(2 * t), 0.3 * np.cos(1.3 * t), 0.1 * t]) + rng.normal(0, 0.003, (601, 3))
    q = Q.from_rotvec(np.column_stack([0.2 * np.sin(t), 0.1 * t, np.zeros(601)]))
    noisy = Trajectory(t, Pose(q, pos))

    def worst_cubic_residual(p: np.ndarray) -> float:
        worst = 0.0
        for k in range(2, 38):  # interior intervals between keys at frames 15 k and 15 (k + 1)
            ts, ps = t[15 * k: 15 * k + 16], p[15 * k: 15 * k + 16]
            V = np.vander(ts - ts.mean(), 4)
            coef = np.linalg.lstsq(V, ps, rcond=None)[0]
            worst = max(worst, float(np.abs(V @ coef - ps).max()))
        return worst

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SmoothWarning)
        squad = smooth(noisy, method="squad", strength=0.5, loss="l2").trajectory.positions
        window = smooth(noisy, method="window", strength=0.5, loss="l2").trajectory.positions
    assert worst_cubic_residual(squad) < 1e-11
    assert worst_cubic_residual(window) > 1e-5

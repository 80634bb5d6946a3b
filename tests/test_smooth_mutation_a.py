"""Tests of posekit.smooth's spline written against survivors of a mutation run over posekit/smooth/*.py (set A).

Each test pins a property that a surviving mutant broke, with its expected value derived independently of the code
under test: hand-worked answers (the closest spacing a singular system's message names, the iterations IRLS takes
when its weights settle, the first frame held before a two-frame recording, a residual moved back onto the group),
invariances (shifting every timestamp, the noise of frames with data whatever the frames without), and second
methods (a natural cubic spline solved by hand, the crossfade of two blocks' covariances blended by hand from each
block's own fit). Internal functions are called directly where the public API cannot reach the branch.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from test_smooth_mutation import FPS, _noisy_turn, _rz

from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.pose import Pose
from posekit.smooth import smooth
from posekit.smooth import spline as S
from posekit.trajectory import Trajectory


def _slow_wave(n: int, seed: int, rot_noise: float, pos_noise: float, t0: float = 0.0) -> Trajectory:
    """``n`` frames at 30 Hz from ``t0`` of a slow swing (0.3 rad/s) and drift, with Gaussian noise per axis."""
    rng = np.random.default_rng(seed)
    s = np.arange(n) / FPS
    truth = Q.from_rotvec(np.column_stack([0.2 * np.sin(0.3 * s), 0.1 * s, np.zeros(n)]))
    q = Q.multiply(Q.from_rotvec(rng.normal(0, rot_noise, (n, 3))), truth)
    p = np.column_stack([np.sin(0.2 * s), 0.1 * s, np.zeros(n)]) + rng.normal(0, pos_noise, (n, 3))
    return Trajectory(t0 + s, Pose(q, p))


def _spline_problem(traj: Trajectory, loss: str = "tukey", base_w: np.ndarray | None = None
                    ) -> tuple[S.Problem, S.State]:
    n = len(traj)
    q = np.ascontiguousarray(Q.unwrap(traj.quats.astype(np.float64)))
    p = np.ascontiguousarray(traj.positions, dtype=np.float64)
    base_w = np.ones(n) if base_w is None else base_w
    g = S._globals(traj.replace(world_from_cam=Pose(q, p)), q, base_w)
    pb = S._problem(g, q, p, base_w, slice(0, n), loss, 1e-9)
    return pb, S.State(q.copy(), p.copy(), (base_w > 0).astype(np.float64), np.zeros(n))


def _singular_message(k: int, t: np.ndarray, spacing: str) -> str:
    return (f"smooth: the normal equations are singular near frame {k} (t = {t[k]:.9g} s): too little data there, "
            f"or timestamps too close together for the strength (closest spacing {spacing} s)")


# ---------------------------------------------------------------------------------------------- _singular
def test_the_singular_message_names_the_closest_spacing_next_to_the_first_frame() -> None:
    """Frame 0 without weight at strength 0: its rows are zero. The frames within 3 of it are 0 .. 3, whose closest
    spacing is the first one, 0.05 s (the others are 0.1 s)."""
    t = np.concatenate([[0.0], 0.05 + 0.1 * np.arange(9)])
    n = len(t)
    ch = S.Channel("pos", np.outer(t, [1.0, 2.0, 3.0]), np.ones(n), 1.0)
    w = np.ones(n)
    w[0] = 0.0
    with pytest.raises(PosekitError) as e:
        S._iso_step(ch, ch.data.copy(), w, t, (np.zeros(n), np.zeros(n - 1)))
    assert str(e.value) == _singular_message(0, t, "0.05")


def test_the_singular_message_of_one_frame_has_no_spacing() -> None:
    """One frame without weight: singular, and with no second frame there is no spacing to name (nan)."""
    t = np.array([0.5])
    ch = S.Channel("pos", np.zeros((1, 3)), np.ones(1), 1.0)
    with pytest.raises(PosekitError) as e:
        S._iso_step(ch, np.zeros((1, 3)), np.zeros(1), t, (np.zeros(1), np.zeros(0)))
    assert str(e.value) == _singular_message(0, t, "nan")


def test_a_singular_position_posterior_raises_naming_its_frame() -> None:
    """The posterior at strength 0 for positions (the penalty vanishes) with frame 4's final robust weight 0: the
    position system is singular at frame 4, while the rotation's, at 0.1 s, is not."""
    traj = _noisy_turn(12, 21)
    pb, st = _spline_problem(traj)
    u = np.ones(12)
    u[4] = 0.0
    with pytest.raises(PosekitError) as e:
        S._posterior(pb, replace(st, u=u), (0.1, 0.0))
    assert str(e.value) == _singular_message(4, pb.t, "0.0333")


# ---------------------------------------------------------------------------------------------- irls
def test_irls_without_frames_converges_at_once() -> None:
    """A problem of no frames has no step to take: IRLS at given weights converges in its first iteration."""
    pb = S.Problem(S.Channel("rot", np.zeros((0, 4)), np.zeros(0), 1.0), S.Channel("pos", np.zeros((0, 3)),
                   np.zeros(0), 1.0), np.zeros(0), np.zeros(0, bool), 0.1, (1e-6, 1e-8), 1.0, "tukey", 1e-9)
    st = S.State(np.zeros((0, 4)), np.zeros((0, 3)), np.zeros(0), np.zeros(0))
    out = S.irls(pb, (0.1, 0.1), st, 5, weights=(np.zeros(0), np.zeros(0)))
    assert out.converged
    assert out.iterations == 1
    assert out.X.shape == (0, 4) and out.x.shape == (0, 3)


@pytest.mark.parametrize("loss", ["l2", "huber", "cauchy"])
def test_irls_converges_without_tukey(loss: str) -> None:
    """Without the Tukey phase, IRLS stops when the step and the change of the weights are both small. With ``l2``
    the weights are 1 throughout (they never change), so only Gauss-Newton's convergence is left: a few steps."""
    res = smooth(_noisy_turn(90, 22), strength=0.2, loss=loss)
    assert res.converged
    assert res.iterations < 50
    if loss == "l2":
        assert res.iterations <= 10


def test_the_huber_iterations_are_capped_before_the_tukey_weights_are_fixed() -> None:
    """Tukey IRLS stopped as soon as its weights are final: uncapped, the Huber phase takes more than 4 iterations to
    settle on this outlier; capped at ``huber_iters`` = 4, the Tukey weights are fixed after exactly 4 iterations
    (and reject the outlier, 60° off)."""
    traj = _noisy_turn(60, 23)
    q = traj.quats.copy()
    q[30] = Q.multiply(Q.from_rotvec(np.array([0.0, math.pi / 3, 0.0])), q[30])
    pb, st = _spline_problem(Trajectory(traj.timestamps, Pose(q, traj.positions)))
    free = S.irls(pb, (0.1, 0.1), st, 50, huber_iters=50, until_weights=True)
    assert free.iterations > 4
    capped = S.irls(pb, (0.1, 0.1), st, 50, huber_iters=4, until_weights=True)
    assert capped.iterations == 4
    assert capped.u[30] == 0.0


def test_irls_counts_a_weight_change_of_exactly_1e3_as_not_settled() -> None:
    """Exact data of a still camera, fitted from the data itself: every step is 0. Frame 5 carries no data but
    starts at weight 1e-3, so the first update (to 0) changes a weight by exactly 1e-3, which is not below 1e-3:
    IRLS (l2) converges at the second iteration, whose weights do not change."""
    pb, st, base_w = still_with_a_start_weight_of_1e3("l2")
    out = S.irls(pb, (0.1, 0.1), st, 50)
    assert out.converged
    assert out.iterations == 2
    np.testing.assert_array_equal(out.u, base_w)


def still_with_a_start_weight_of_1e3(loss: str) -> tuple[S.Problem, S.State, np.ndarray]:
    """The IRLS problem of 20 frames of exact data of a still camera (every step 0), frame 5 without data but
    starting at weight 1e-3: ``(problem, state, base weights)``."""
    n = 20
    t = np.arange(n) / FPS
    traj = Trajectory(t, Pose(np.tile(Q.from_rotvec(np.array([0.1, 0.2, 0.3])), (n, 1)),
                              np.tile([1.0, 2.0, 3.0], (n, 1))))
    base_w = np.ones(n)
    base_w[5] = 0.0
    pb, st = _spline_problem(traj, loss, base_w)
    start = base_w.copy()
    start[5] = 1e-3
    assert abs(start[5] - 0.0) == 1e-3
    return replace(pb, start=start), st, base_w


# ---------------------------------------------------------------------------------------------- pilot
def test_undevelop_moves_each_start_frame_by_its_residual() -> None:
    """``exp(Y_k − θ_k) ⊗ X0_k``: the rotation from each start frame to its result is the developed residual."""
    rng = np.random.default_rng(24)
    n = 15
    X0 = Q.from_rotvec(rng.normal(0, 0.5, (n, 3)))
    pb, _ = _spline_problem(_noisy_turn(n, 24))
    lin = replace(pb, rot=replace(pb.rot, kind="pos", data=S._develop(X0)))
    delta = rng.normal(0, 0.05, (n, 3))
    X = S._undevelop(lin, X0, lin.rot.data + delta)
    np.testing.assert_allclose(Q.to_rotvec(Q.multiply(X, Q.conjugate(X0))), delta, atol=1e-12)


# ---------------------------------------------------------------------------------------------- resampling
def test_two_frames_resampled_hold_their_ends_outside_their_span() -> None:
    """SLERP between two frames: a time before the first frame takes the first frame, one after the last the last,
    the midpoint the mean angle about z and the mean position."""
    traj = Trajectory(np.array([1.0, 2.0]), Pose(_rz(np.array([0.2, 0.6])), np.array([[0.0, 0.0, 0.0],
                                                                                     [2.0, 4.0, 6.0]])))
    out = S._resample_short(traj, np.array([0.0, 0.5, 1.5, 3.0]))
    want = _rz(np.array([0.2, 0.2, 0.4, 0.6]))
    assert np.all(Q.angle_between(out.quats, want) < 1e-12)
    np.testing.assert_allclose(out.positions, [[0, 0, 0], [0, 0, 0], [1, 2, 3], [2, 4, 6]], atol=1e-12)


def _natural_cubic(t: np.ndarray, y: np.ndarray, tq: np.ndarray) -> np.ndarray:
    """The natural cubic spline through ``(t, y)`` at ``tq``, by its second derivatives ``M`` (zero at the ends)."""
    n = len(t)
    h = np.diff(t)
    A = np.zeros((n, n))
    b = np.zeros((n, y.shape[1]))
    A[0, 0] = A[-1, -1] = 1.0
    for i in range(1, n - 1):
        A[i, i - 1], A[i, i], A[i, i + 1] = h[i - 1], 2.0 * (h[i - 1] + h[i]), h[i]
        b[i] = 6.0 * ((y[i + 1] - y[i]) / h[i] - (y[i] - y[i - 1]) / h[i - 1])
    M = np.linalg.solve(A, b)
    k = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, n - 2)
    a, c = (t[k + 1] - tq) / h[k], (tq - t[k]) / h[k]
    return (a[:, None] * y[k] + c[:, None] * y[k + 1]
            + ((a**3 - a)[:, None] * M[k] + (c**3 - c)[:, None] * M[k + 1]) * (h[k] ** 2)[:, None] / 6.0)


def test_resampled_positions_are_the_natural_cubic_spline_through_the_smoothed_frames() -> None:
    traj = _noisy_turn(40, 25)
    frames = smooth(traj, strength=0.1)
    res = smooth(traj, strength=0.1, fps=47.0)
    assert len(res.timestamps) > 50
    want = _natural_cubic(frames.timestamps, frames.positions, res.timestamps)
    np.testing.assert_allclose(res.positions, want, rtol=0, atol=1e-12)


# ---------------------------------------------------------------------------------------------- smooth_spline
def test_three_frames_are_smoothed() -> None:
    """Three frames are no longer too short to smooth: at 1000 frame spacings the velocity term alone weighs about
    (100 Δt)² / Δt² = 10⁴ times each frame's data, so it pulls the three positions to within 1 % of their mean
    (kept as they are, they would stay where they are)."""
    rng = np.random.default_rng(26)
    t = np.array([0.0, 0.1, 0.2])
    p = rng.normal(0, 0.05, (3, 3)) + [1.0, 2.0, 3.0]
    traj = Trajectory(t, Pose(Q.from_rotvec(rng.normal(0, 0.05, (3, 3))), p))
    res = smooth(traj, strength=100.0, loss="l2")
    mean = p.mean(axis=0)
    assert np.all(np.linalg.norm(res.positions - mean, axis=1) < 0.01 * np.linalg.norm(p - mean, axis=1))
    assert res.iterations > 0


def test_the_chosen_strengths_do_not_depend_on_where_time_starts() -> None:
    """The penalty and the grid of strengths see only the spacings and the duration: shifting every timestamp so
    that the recording is centred on t = 0 chooses the same strengths (longer than 2 frame spacings here), but for the
    rounding of the shifted times, which moves the flat GCV minimum by parts in 10³ at most (1.6e-3 measured with the
    jerk cap at 150 spacings; parts in 10⁵ with it at 50)."""
    a = smooth(_slow_wave(300, 27, 0.02, 0.02))
    b = smooth(_slow_wave(300, 27, 0.02, 0.02, t0=-5.0))
    assert np.all(a.strength_per_frame > 2.0 / FPS)
    np.testing.assert_allclose(b.strength_per_frame, a.strength_per_frame, rtol=5e-3)


def test_the_noise_reported_is_that_of_the_frames_with_data() -> None:
    """Noise of 0.01 (rad and units) per axis on a slow path, and only every fourth frame carries data: the noise
    about the path is 0.01 per axis, not diluted by the frames of weight 0 (which would make it twice that)."""
    n = 1200
    w = np.zeros(n)
    w[::4] = 1.0
    res = smooth(_slow_wave(n, 28, 0.01, 0.01), weights=w)
    assert res.noise_rotation == pytest.approx(0.01, rel=0.15)
    assert res.noise_position == pytest.approx(0.01, rel=0.15)


def test_blocks_crossfade_their_covariances(monkeypatch) -> None:
    """Two blocks of 400 frames (300 of context): over the seam (±256 frames around frame 400) the covariance is the
    blend, by the weights 3s² − 2s³, of the two blocks' own posteriors, computed here block by block. The noise
    trebles half way, so the blocks' robust scales, and their covariances, differ."""
    monkeypatch.setattr(S, "BLOCK", 400)
    monkeypatch.setattr(S, "MARGIN", 300)
    n, taus = 800, (0.2, 0.2)
    quiet, loud = _slow_wave(n, 29, 0.005, 0.005), _slow_wave(n, 30, 0.015, 0.015)
    half = np.arange(n) >= n // 2
    q = np.where(half[:, None], loud.quats, quiet.quats)
    p = np.where(half[:, None], loud.positions, quiet.positions)
    traj = Trajectory(quiet.timestamps, Pose(q, p))
    res = smooth(traj, strength=taus)
    # the two blocks' fits, as smooth_spline sets them up
    q_in = np.ascontiguousarray(Q.unwrap(traj.quats.astype(np.float64)))
    base_w = np.ones(n)
    g = S._globals(traj.replace(world_from_cam=Pose(q_in, traj.positions)), q_in, base_w)
    grid = S.grid(float(g.t[-1] - g.t[0]), g.dtbar)
    fits = [S._fit_block(S._problem(g, q_in, traj.positions, base_w, sl, "tukey", 1e-7), taus, grid, 50, whole=False)
            for sl in (slice(0, 700), slice(100, 800))]
    m = 2 * S.SEAM
    s = (np.arange(m) + 0.5) / m
    wgt = (s * s * (3.0 - 2.0 * s))[:, None, None]
    a, b = fits[0].cov[144:656], fits[1].cov[44:556]
    assert np.abs(b[:, 0, 0] / a[:, 0, 0] - 1.0).max() > 0.2  # the blend is not the same either way
    cov = res.trajectory.covariance
    np.testing.assert_allclose(cov[144:656], (1.0 - wgt) * a + wgt * b, rtol=1e-12, atol=0)
    np.testing.assert_array_equal(cov[:144], fits[0].cov[:144])
    np.testing.assert_array_equal(cov[656:], fits[1].cov[556:])

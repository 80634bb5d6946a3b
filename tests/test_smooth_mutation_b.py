"""Tests of posekit.smooth.spline written against a second batch of survivors of a mutation run over
posekit/smooth/*.py.

Each test pins a property that a surviving mutant broke, with its expected value derived independently of the code
under test: hand-worked answers (the prediction a frame on a constant-rate turn starts from, which frames of a
hand-drawn zigzag lie 90° from every prediction, the spacing and floors of a trajectory built by hand, the vertex of
a GCV curve that is a parabola in log τ, the frame a singular system names), invariances (a rotation about one axis
scored as its angle on a position axis, the dtype of the weights) and second methods (the iterations reported
against a count of the Gauss-Newton steps taken). Internal functions are called directly where the public API cannot
reach the branch.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.pose import Pose
from posekit.smooth import smooth
from posekit.smooth import spline as S
from posekit.trajectory import Trajectory

FPS = 30.0


def _rz(angles: np.ndarray) -> np.ndarray:
    """Unit quaternions of rotations by ``angles`` (rad) about z."""
    return Q.from_rotvec(np.outer(angles, [0.0, 0.0, 1.0]))


# ---------------------------------------------------------------------------------------------- _gross
def test_gross_checks_a_trajectory_of_four_valid_frames() -> None:
    """Four valid frames (and one without weight) turning at 1 rad/s about z, the first replaced by a rotation of
    2.9 rad about x: its only prediction, extrapolated back from the next two, is the rotation at its time (the
    identity), 2.9 rad > 90° away, so it is gross and starts there; every other frame has a prediction from the three
    good frames, exact, and is not."""
    t = np.array([0.0, 0.1, 0.15, 0.2, 0.3])
    q = _rz(t)
    q[0] = Q.from_rotvec(np.array([2.9, 0.0, 0.0]))
    q[2] = Q.from_rotvec(np.array([0.0, 3.0, 0.0]))  # no weight: neither predicts nor is checked
    valid = np.array([True, True, False, True, True])
    mask, start = S._gross(q, t, valid)
    np.testing.assert_array_equal(mask, [True, False, False, False, False])
    assert Q.angle_between(start[0], np.array([1.0, 0.0, 0.0, 0.0])) < 1e-12
    np.testing.assert_array_equal(start[1:], q[1:])


def test_gross_interpolates_between_the_neighbours_at_the_frame_time() -> None:
    """A zigzag about z at 1 Hz, angles 20°, −40°, 0°, 40°, −20°. The middle frame is the SLERP midpoint of its
    neighbours (−40° and 40° at fraction (t₂ − t₁) / (t₃ − t₁) = 1/2), so it is not gross, although both
    extrapolations put it 100° away (2·(−40°) − 20° and 2·40° + 20°). The end frames have only their extrapolation,
    −80° for the first (from 0° and −40°) and 80° for the last, 100° from them: gross, starting there; the frames
    next to them are 50° from the SLERP of their neighbours (10° and −10°)."""
    deg = math.pi / 180.0
    t = np.arange(5.0)
    q = _rz(np.array([20.0, -40.0, 0.0, 40.0, -20.0]) * deg)
    mask, start = S._gross(q, t, np.ones(5, bool))
    np.testing.assert_array_equal(mask, [True, False, False, False, True])
    assert Q.angle_between(start[0], _rz(np.array([-80.0 * deg]))[0]) < 1e-12
    assert Q.angle_between(start[4], _rz(np.array([80.0 * deg]))[0]) < 1e-12
    np.testing.assert_array_equal(start[1:4], q[1:4])


def test_gross_accepts_a_fast_turn_at_constant_rate_on_uneven_timestamps() -> None:
    """A turn at 10 rad/s about a fixed axis with frame spacings from 0.08 s to 0.12 s (0.8 to 1.2 rad a frame, up
    to 2.4 rad over two): every prediction at constant angular velocity (SLERP and both extrapolations, at the
    fractions of the uneven spacings) is exact, so no frame is gross. The last frame has only the extrapolation from
    the two before it."""
    rng = np.random.default_rng(1)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.08, 0.12, 19))])
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    q = Q.from_rotvec(np.outer(10.0 * t, axis))
    mask, start = S._gross(q, t, np.ones(20, bool))
    assert not mask.any()
    np.testing.assert_array_equal(start, q)


# ---------------------------------------------------------------------------------------------- _globals
def _traj(t: np.ndarray, q: np.ndarray, p: np.ndarray) -> Trajectory:
    return Trajectory(t, Pose(np.ascontiguousarray(Q.unwrap(q.astype(np.float64))), p))


def test_typical_spacing_of_two_frames_with_data_is_their_spacing() -> None:
    """Ten frames 0.1 s apart of which only frames 2 and 7 carry data: the typical spacing is the median spacing of
    the frames with data, 0.5 s, and the penalty's time axis counts spacings below a quarter of it as 0.125 s."""
    n = 10
    t = 1.0 + 0.1 * np.arange(n)
    traj = _traj(t, _rz(0.2 * t), np.outer(t, [1.0, 0.0, 0.0]))
    w = np.zeros(n)
    w[[2, 7]] = 1.0
    g = S._globals(traj, traj.quats.astype(np.float64), w)
    assert g.dtbar == pytest.approx(0.5, rel=1e-12)
    np.testing.assert_allclose(g.t, 1.0 + 0.125 * np.arange(n), rtol=1e-12)


@pytest.mark.parametrize("extent", [0.01, 1e-4])
def test_position_floor_of_a_still_camera_scales_with_its_extent(extent: float) -> None:
    """A camera that does not move but for one frame ``extent`` away: the median step is 0, so the position floor
    is FLOOR_POS times the extent (never below 1e-3 of it), times the root of the mean information (1 here), and the
    rotation floor the absolute FLOOR_ROT."""
    n = 12
    t = np.arange(n) / FPS
    p = np.tile([1.0, 2.0, 3.0], (n, 1))
    p[5, 1] += extent
    traj = _traj(t, np.tile(Q.from_rotvec(np.array([0.1, 0.2, 0.3])), (n, 1)), p)
    g = S._globals(traj, traj.quats.astype(np.float64), np.ones(n))
    assert g.floors[1] == pytest.approx(1e-8 * max(extent, 1e-3), rel=1e-9)
    assert g.floors[0] == pytest.approx(1e-6, rel=1e-12)


@pytest.mark.parametrize("dtype", [np.float32, np.int64])
def test_globals_information_is_double_precision_whatever_the_weights_dtype(dtype: type) -> None:
    """Weights given as float32 or integers: both channels' information comes back as float64 (the robust scales'
    square roots and the kernels work in double precision), equal to the weights."""
    n = 8
    t = np.arange(n) / FPS
    traj = _traj(t, _rz(0.3 * t), np.outer(t, [0.5, 0.0, 0.0]))
    w = np.array([1, 2, 1, 0, 3, 1, 2, 1]).astype(dtype)
    g = S._globals(traj, traj.quats.astype(np.float64), w)
    assert g.wr.dtype == np.float64 and g.wp.dtype == np.float64
    np.testing.assert_array_equal(g.wr, w.astype(np.float64))
    np.testing.assert_array_equal(g.wp, w.astype(np.float64))


# ---------------------------------------------------------------------------------------------- _scores
def _singular_message(k: int, t: np.ndarray) -> str:
    return (f"smooth: the normal equations are singular near frame {k} (t = {t[k]:.9g} s): too little data there, "
            f"or timestamps too close together for the strength (closest spacing 0.1 s)")


def test_scores_at_zero_strength_with_a_frame_without_weight_name_that_frame() -> None:
    """At strength 0 the penalty vanishes: the scoring system is the diagonal of the weights, whose pivot is 0 at
    the frame of weight 0 (frame 5), and the error names it (one unknown per frame)."""
    n = 10
    t = np.arange(n) * 0.1
    p = np.outer(t, [1.0, -2.0, 0.5])
    ch = S.Channel("pos", p, np.ones(n), 1.0)
    w = np.ones(n)
    w[5] = 0.0
    with pytest.raises(PosekitError) as e:
        S._scores([ch], [p.copy()], w, t, 0.1, np.array([0.0]))
    assert str(e.value) == _singular_message(5, t)


# ---------------------------------------------------------------------------------------------- _choose
def test_choose_on_frames_that_score_alike_takes_the_vertex_of_the_gcv_parabola() -> None:
    """Every frame with the same residual r_g and trace h_g at grid strength g: each window's GCV is the whole
    stretch's, (r_g / 3) / (1 − h_g / 3)², here built to be 1 + ε (log τ − v)², a parabola in log τ with its vertex v
    0.3 grid steps above the fourth grid point. The whole stretch's choice is the vertex (the three-point refinement
    of a parabola is exact), no window beats it, and the blend of a constant leaves it: every frame gets exp(v).
    (The curve is flat, 0.75 % higher at the strongest grid point than at v.)"""
    taus = np.geomspace(0.1, 10.0, 9)
    lg = np.log(taus)
    v = lg[3] + 0.3 * (lg[1] - lg[0])
    gcv = 1.0 + 0.0075 * ((lg - v) / (lg[-1] - v)) ** 2
    h = 2.7 * np.exp(-0.5 * np.arange(9))  # the trace falls with the strength
    r = 3.0 * gcv * (1.0 - h / 3.0) ** 2
    n = 50
    out = S._choose(np.repeat(r[:, None], n, 1), np.repeat(h[:, None], n, 1), np.ones(n), taus, 0.0, None, 1.0, 10)
    np.testing.assert_allclose(out, math.exp(v), rtol=1e-12)


# ---------------------------------------------------------------------------------------------- local_strength
@pytest.mark.parametrize("still", [False, True])
def test_local_strength_of_rotations_about_one_axis_is_that_of_their_angles_as_positions(still: bool) -> None:
    """Developed from the identity, rotations about z are their angles on the z axis: the per-frame strengths of
    the rotation channel equal those of a position channel holding the angles, on a turn (strengths within the
    grid) and on a still camera (past the grid's end by the velocity term, up to TAU_MAX), both judged
    from the data, not from the pilot path."""
    rng = np.random.default_rng(2)
    n = 150
    t = np.arange(n) / FPS
    ang = (0.3 if still else 0.8 * np.sin(2.0 * t)) + rng.normal(0, 0.02, n)
    w = rng.uniform(0.5, 1.5, n)
    taus = S.grid(float(t[-1] - t[0]), 1 / FPS)
    rot = S.Channel("rot", _rz(ang), w, float(w.mean()))
    pos = S.Channel("pos", np.outer(ang, [0.0, 0.0, 1.0]), w, float(w.mean()))
    tau_r = S.local_strength(rot, _rz(np.zeros(n)), w, t, 1 / FPS, taus, 0.0, 20)
    tau_p = S.local_strength(pos, np.zeros((n, 3)), w, t, 1 / FPS, taus, 0.0, 20)
    np.testing.assert_allclose(tau_r, tau_p, rtol=1e-6)
    if still:
        assert tau_p.max() > 1.5 * taus[-1]
    else:
        assert tau_p.max() <= taus[-1] * (1 + 1e-9)


# ---------------------------------------------------------------------------------------------- _fit_block
def test_iterations_reported_count_every_gauss_newton_step(monkeypatch) -> None:
    """Strengths chosen by GCV on a trajectory without gross frames: the pilot, the IRLS on the developed path and
    the exact fit at its weights all count, so the iterations reported are the Gauss-Newton steps taken (each
    iteration steps rotation and position once), counted here by wrapping the step."""
    rng = np.random.default_rng(3)
    n = 120
    t = np.arange(n) / FPS
    q = Q.multiply(Q.from_rotvec(rng.normal(0, 0.01, (n, 3))), _rz(0.5 * t))
    p = np.outer(t, [0.3, 0.0, 0.0]) + rng.normal(0, 0.005, (n, 3))
    calls = []
    real = S._step

    def counting(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(S, "_step", counting)
    res = smooth(Trajectory(t, Pose(q, p)))
    assert len(calls) % 2 == 0 and len(calls) > 0
    assert res.iterations == len(calls) // 2

"""Tests of posekit.smooth written against a third batch of survivors (E3) of a mutation run over posekit/smooth/*.py.

Each test pins a property that a surviving mutant broke, with its expected value derived independently of the code
under test: hand-worked answers (Huber and Cauchy weights, a least-squares line reproduced at a window's end, SQUAD
keys that are the frames themselves when the triangle's half-width is the frame spacing, the smallest strength that
the key bound admits, the frame count of a resampling), invariances (the information's unit taken over the frames
that count, the weights' scale, the warning's own numbers agreeing with each other) and second methods (a natural
cubic spline solved by hand, the second-difference noise level worked with numpy). Internal functions are called
directly where the public API cannot reach the branch.
"""

from __future__ import annotations

import math
import re
import warnings

import numpy as np
import pytest
from test_smooth_mutation import FPS, _local_data, _rz

from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.pose import Pose
from posekit.smooth import robust as R
from posekit.smooth import smooth, smooth_trajectory
from posekit.smooth import squad as SQ
from posekit.smooth import window as W
from posekit.trajectory import Trajectory


def _still(t: np.ndarray, p: np.ndarray | None = None, cov: np.ndarray | None = None) -> Trajectory:
    n = len(t)
    return Trajectory(t, Pose(np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), np.zeros((n, 3)) if p is None else p), cov)


# ---------------------------------------------------------------------------------------------- robust
def test_avg_weights_huber_and_cauchy() -> None:
    """Huber ``min(1, 1/r)`` and Cauchy ``1/(1 + r²)``, worked by hand at r = 0.5, 2 and 4."""
    r = np.array([0.5, 2.0, 4.0])
    np.testing.assert_allclose(R.avg_weights(r, "huber"), [1.0, 0.5, 0.25], rtol=1e-15)
    np.testing.assert_allclose(R.avg_weights(r, "cauchy"), [0.8, 0.2, 1.0 / 17.0], rtol=1e-15)


def test_information_unit_is_taken_over_the_frames_that_count() -> None:
    """A frame of weight 0 does not count towards the unit: frame 0 (covariance I, information 1) alone gives the
    unit 4⁰ = 1, whatever the information 4⁶ of the weight-0 frame 1 (with it, the mean 2048.5 would give 4⁶)."""
    cov = np.stack([np.eye(6), np.eye(6) / 4096.0])
    wr, wp, units = R.information(_still(np.array([0.0, 0.1]), cov=cov), np.array([1.0, 0.0]))
    assert units == (1.0, 1.0)
    for m in (wr, wp):
        np.testing.assert_array_equal(m[0], np.eye(3))
        np.testing.assert_array_equal(m[1], np.zeros((3, 3)))


def test_information_unit_when_the_mean_information_overflows() -> None:
    """Four frames of variance 2e-308 per axis: information 3 / 6e-308 = 5e307 each, whose mean overflows. The unit
    is still a power of 4 (4⁰ here), and the matrices times the unit are the information."""
    cov = np.tile(2e-308 * np.eye(6), (4, 1, 1))
    with np.errstate(over="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        wr, wp, units = R.information(_still(np.arange(4) / FPS, cov=cov), np.ones(4))
    for m, u in zip((wr, wp), units):
        assert math.log(u, 4) == round(math.log(u, 4))
        np.testing.assert_allclose(m * u, np.tile(np.eye(3) * (3.0 / 6e-308), (4, 1, 1)), rtol=1e-12)


# ---------------------------------------------------------------------------------------------- window
def test_linear_shift_reproduces_a_line_at_epoch_times() -> None:
    """A line ``d = (t − t₀)·(1, 2, 3)`` sampled at t₀ = 1e6 s + 0, 0.1, …, 0.4 is reproduced exactly at the window's
    last time (0.4·(1, 2, 3)), not replaced by its mean 0.2·(1, 2, 3): large absolute times do not disable the slope."""
    t0 = 1.0e6
    tj = t0 + np.arange(5)[None, :] * 0.1
    d = (tj - t0)[:, :, None] * np.array([1.0, 2.0, 3.0])
    out = W._linear_shift(d, tj, np.ones((1, 5)), np.array([t0 + 0.4]))
    np.testing.assert_allclose(out[0], 0.4 * np.array([1.0, 2.0, 3.0]), rtol=1e-6)


def test_linear_shift_depends_on_the_weights_ratios_only() -> None:
    """Weights of 0.01 each (a sum below 1) give the line's value 0.3·(1, −1, 2) at t = 0.3, as unit weights do."""
    tj = np.arange(5)[None, :] * 0.1
    d = tj[:, :, None] * np.array([1.0, -1.0, 2.0])
    for scale in (1.0, 0.01):
        out = W._linear_shift(d, tj, np.full((1, 5), scale), np.array([0.3]))
        np.testing.assert_allclose(out[0], [0.3, -0.3, 0.6], rtol=1e-12, atol=1e-15)


# ---------------------------------------------------------------------------------------------- squad
def _frames(t0: float, n: int = 9, dt: float = 0.25) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = t0 + np.arange(n) * dt
    s = t - t0
    p = np.column_stack([s * s, np.sin(3.0 * s), 0.5 * s])
    return t, _rz(0.3 * s), p


def test_squad_keys_are_the_frames_when_the_strength_is_the_spacing_late_start() -> None:
    """Keys every frame spacing (0.25 s, from t₀ = 100 s): the triangle of half-width 0.25 s gives each key its own
    frame only (the neighbours sit at u = ±1, weight 0), so the keys are the frames, times and positions."""
    t, q, p = _frames(100.0)
    n = len(t)
    tm, qa, pa = SQ._keys(_local_data(t, q, p, np.ones(n), np.ones(n)), 0.25, False)
    np.testing.assert_allclose(tm, t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(pa, p, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.abs(np.sum(qa * q, axis=1)), 1.0, atol=1e-12)


def _natural_spline(t: np.ndarray, y: np.ndarray, at: np.ndarray) -> np.ndarray:
    """The natural cubic spline through ``(t, y)`` at ``at`` (second derivatives ``M`` zero at the ends)."""
    n, h = len(t), np.diff(t)
    A = np.zeros((n, n))
    rhs = np.zeros((n,) + y.shape[1:])
    A[0, 0] = A[-1, -1] = 1.0
    for i in range(1, n - 1):
        A[i, i - 1 : i + 2] = [h[i - 1], 2 * (h[i - 1] + h[i]), h[i]]
        rhs[i] = 6 * ((y[i + 1] - y[i]) / h[i] - (y[i] - y[i - 1]) / h[i - 1])
    M = np.linalg.solve(A, rhs)
    i = np.clip(np.searchsorted(t, at, side="right") - 1, 0, n - 2)
    a, b, hh = (t[i + 1] - at)[:, None], (at - t[i])[:, None], h[i][:, None]
    return (M[i] * a**3 + M[i + 1] * b**3) / (6 * hh) + (y[i] - M[i] * hh**2 / 6) * a / hh + (
        y[i + 1] - M[i + 1] * hh**2 / 6) * b / hh


def test_squad_positions_are_a_natural_cubic_spline_through_the_keys() -> None:
    """With the keys at the frames (see above), the positions between them are the natural cubic spline through
    the frames' positions (its second derivatives solved by hand from the tridiagonal system, zero at the ends)."""
    t, q, p = _frames(0.0)
    n = len(t)
    at = t[:-1] + 0.1
    _, x = SQ._squad_curve(_local_data(t, q, p, np.ones(n), np.ones(n)), at, 0.25, 0.25, False)
    np.testing.assert_allclose(x, _natural_spline(t, p, at), rtol=0, atol=1e-9)


def test_squad_keys_of_two_frames_nanoseconds_apart_stay_apart() -> None:
    """Two frames 1.5 ns apart (span below 1 s, so the merge threshold is 1e-9 s) at strength 1.5 ns: the two keys
    are the two frames (their mean times differ by 1.5e-9 s), not one key repeated."""
    t = np.array([0.0, 1.5e-9])
    p = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]])
    tm, _, pa = SQ._keys(_local_data(t, _rz(np.zeros(2)), p, np.ones(2), np.ones(2)), 1.5e-9, False)
    np.testing.assert_allclose(tm, t, rtol=0, atol=1e-24)
    np.testing.assert_allclose(pa, p, rtol=0, atol=1e-12)


def test_squad_keys_fall_back_to_the_first_and_last_frame_times() -> None:
    """Only frame 0 of two carries weight: both windows' mean time is 0, one key is left, and the fallback keys are
    that pose at the first and last frame times, 0 and 1 s (increasing, as the docstring says)."""
    t = np.array([0.0, 1.0])
    p = np.array([[1.0, 2.0, 3.0], [7.0, 8.0, 9.0]])
    w = np.array([1.0, 0.0])
    tm, _, pa = SQ._keys(_local_data(t, _rz(np.array([0.0, 0.5])), p, w, w), 1.0, False)
    np.testing.assert_array_equal(tm, [0.0, 1.0])
    np.testing.assert_allclose(pa, [[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]], rtol=0, atol=1e-12)


def test_squad_trace_scales_with_the_scored_share() -> None:
    """Three parameters per key, keys every 0.5 s over 10 s (21 keys), a quarter of the frames scored:
    3 · 21 · 0.25 = 15.75."""
    times = np.linspace(0.0, 10.0, 301)
    assert SQ._squad_trace(0.5, 301.0, times, 1.0 / 30.0, 0.25) == pytest.approx(15.75, rel=1e-12)


def test_check_keys_suggests_the_smallest_strength_it_accepts() -> None:
    """Two frames 1243 s apart: the bound is 4·2 + 1000 = 1008 keys, and 1243/τ + 1 ≤ 1008 needs τ ≥ 1243/1007
    = 1.2344 s (1.23 to three figures; 1243/1006 would read 1.24)."""
    t = np.array([0.0, 1243.0])
    with pytest.raises(PosekitError, match=r"use a strength of at least 1\.23 s$"):
        SQ.check_keys(t, 1.0)
    SQ.check_keys(t, 1243.0 / 1007.0 * (1 + 1e-9))
    with pytest.raises(PosekitError):
        SQ.check_keys(t, 1243.0 / 1007.0 * (1 - 1e-6))


# ---------------------------------------------------------------------------------------------- smooth (public)
def test_noise_ratio_of_three_frames() -> None:
    """Three frames are enough for the noise check: the position ratio is the result's noise over the data's own
    level, |p₀ − 2p₁ + p₂| / (√6 · 1.5382) (a single second difference)."""
    rng = np.random.default_rng(11)
    t = np.arange(3) / FPS
    p = rng.normal(0, 0.01, (3, 3))
    res = smooth(Trajectory(t, Pose(Q.from_rotvec(rng.normal(0, 0.01, (3, 3))), p)))
    assert res.noise_ratio is not None
    d_p = np.linalg.norm(p[0] - 2 * p[1] + p[2]) / (math.sqrt(6.0) * 1.5382)
    assert res.noise_ratio[1] == pytest.approx(res.noise_position / d_p, rel=1e-9)


def _oversmoothed_position() -> tuple[str, np.ndarray]:
    """A 3 Hz oscillation along x smoothed at a position strength of 1 s (window method): the position channel
    warns. Returns the warning and the positions."""
    rng = np.random.default_rng(3)
    n = 150
    t = np.arange(n) / FPS
    p = np.column_stack([np.sin(2 * np.pi * 3 * t), np.zeros(n), np.zeros(n)]) + rng.normal(0, 0.001, (n, 3))
    traj = Trajectory(t, Pose(Q.from_rotvec(rng.normal(0, 0.01, (n, 3))), p))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = smooth(traj, "window", (1 / FPS, 1.0))
    notes = [s for s in res.warnings if "position noise" in s]
    assert len(notes) == 1
    return notes[0], p


def test_position_warning_numbers_agree() -> None:
    """The position warning's numbers agree with each other: the path's noise is the ratio times the data's own
    level, and that level is the median second difference over √6 · 1.5382 (worked with numpy)."""
    note, p = _oversmoothed_position()
    m = re.search(r"\(([-+0-9.e]+)\) is ([-+0-9.e]+) times .*\(([-+0-9.e]+)\);", note)
    assert m is not None
    noise, ratio, data = (float(g) for g in m.groups())
    d_p = float(np.median(np.linalg.norm(np.diff(p, n=2, axis=0), axis=1))) / (math.sqrt(6.0) * 1.5382)
    assert data == pytest.approx(d_p, rel=5e-3)
    assert noise == pytest.approx(ratio * data, rel=1e-2)


def test_position_warning_says_motion_was_removed() -> None:
    note, _ = _oversmoothed_position()
    assert note.endswith("the smoother probably removed motion as noise")


def test_smooth_refuses_a_tolerance_of_zero() -> None:
    with pytest.raises(PosekitError, match=r"^tol: expected a positive number, got 0"):
        smooth(_still(np.arange(5) / FPS), tol=0.0)


def test_smooth_resamples_below_one_frame_per_second() -> None:
    """11 frames a second apart (0 to 10 s) resampled at 0.5 frames per second: 6 frames at 0, 2, …, 10 s."""
    res = smooth(_still(np.arange(11.0)), "window", 1.0, fps=0.5)
    np.testing.assert_allclose(res.trajectory.timestamps, [0.0, 2.0, 4.0, 6.0, 8.0, 10.0], rtol=0, atol=1e-12)


def test_smooth_trajectory_passes_its_keyword_arguments_on() -> None:
    """``fps=2`` reaches smooth: 11 frames over 10 s come back as 21 frames half a second apart."""
    out = smooth_trajectory(_still(np.arange(11.0)), "window", 1.0, fps=2.0)
    np.testing.assert_allclose(out.timestamps, np.arange(21) * 0.5, rtol=0, atol=1e-12)

"""Tests of posekit.smooth written against a third set of survivors of a mutation run over posekit/smooth/*.py.

Each test pins a property that a surviving mutant broke, with its expected value derived independently of the code
under test: hand-worked answers (the summary dict of a result built by hand, the second differences of rotations
about one axis and of positions on a parabola, the smallest SQUAD strength from the key bound, the GCV grid of the
window method from its documented ends), second methods (the data's own noise level from rotation vectors of the
frame-to-frame steps computed with posekit.quat) and the dtype and units the API promises. Internal functions are
called directly where the public API cannot reach the branch; the window method's GCV is observed through a local
method that records what it is asked to fit.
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
from posekit.smooth import squad as SQ
from posekit.smooth import window as W
from posekit.smooth.result import Roughness
from posekit.trajectory import Trajectory

FPS = 30.0
C_DIFF = math.sqrt(6.0) * 1.5382  # √6 times the median of a χ with 3 degrees of freedom


def _rz(angles: np.ndarray) -> np.ndarray:
    """Unit quaternions of rotations by ``angles`` (rad) about z."""
    return Q.from_rotvec(np.outer(angles, [0.0, 0.0, 1.0]))


# ---------------------------------------------------------------------------------------------- result.to_dict
def test_summary_dict_holds_the_position_noise_and_both_noise_ratios() -> None:
    """The position noise under ``noise_position`` (``None`` when not finite), and the noise ratio under the channel
    names ``rotation`` / ``position`` (an infinite ratio as ``None``), for a result whose fields are set by hand."""
    t = np.array([0.0, 0.1, 0.2])
    traj = Trajectory(t, Pose(np.tile([1.0, 0.0, 0.0, 0.0], (3, 1)), np.zeros((3, 3))))
    res = SmoothResult(traj, 0.1, 0.2, np.zeros(0, np.int64), np.ones(3), Roughness(1.0, 2.0), Roughness(0.5, 0.25),
                       noise_rotation=math.radians(2.0), noise_position=0.02, noise_ratio=(1.5, math.inf))
    d = res.to_dict()
    assert d["noise_position"] == 0.02
    assert d["noise_rotation_deg"] == pytest.approx(2.0, rel=1e-12)
    assert d["noise_ratio"] == {"rotation": 1.5, "position": None}
    nan_res = SmoothResult(traj, 0.1, 0.2, np.zeros(0, np.int64), np.ones(3), Roughness(1.0, 2.0),
                           Roughness(0.5, 0.25), noise_ratio=(math.nan, 0.75))
    d = nan_res.to_dict()
    assert d["noise_position"] is None
    assert d["noise_ratio"] == {"rotation": None, "position": 0.75}


# ---------------------------------------------------------------------------------------------- robust
@pytest.mark.parametrize(("angles", "d2_rot"), [
    ([0.0, 0.3, 0.4], [0.2]),  # steps 0.3, 0.1: one second difference, 0.2
    ([0.0, 0.3, 0.4, 0.45], [0.2, 0.05]),  # steps 0.3, 0.1, 0.05: the median of 0.2 and 0.05
])
def test_difference_noise_of_few_frames_is_the_median_second_difference(angles: list[float],
                                                                        d2_rot: list[float]) -> None:
    """Rotations about z by the given angles, positions on the parabola x = k² (second differences 2), and one frame
    that is not valid in between (its pose far off): σ = median |Δ²| / (√6 · 1.5382) from the valid frames only, with
    three valid frames the fewest that give a number."""
    ang = np.array(angles)
    m = len(ang)
    k = np.arange(m, dtype=np.float64)
    q = _rz(ang)
    p = np.column_stack([k * k, np.zeros(m), np.zeros(m)])
    # one invalid frame after the first, far from the others
    q = np.insert(q, 1, Q.from_rotvec(np.array([[2.0, 0.0, 0.0]])), axis=0)
    p = np.insert(p, 1, [[50.0, 50.0, 50.0]], axis=0)
    valid = np.ones(m + 1, bool)
    valid[1] = False
    s_r, s_p = R.difference_noise(np.ascontiguousarray(Q.unwrap(q)), p, valid)
    assert s_r == pytest.approx(float(np.median(d2_rot)) / C_DIFF, rel=1e-9)
    assert s_p == pytest.approx(2.0 / C_DIFF, rel=1e-12)
    two = valid.copy()
    two[-1] = False
    if m == 3:  # two valid frames: no second difference
        assert all(math.isnan(v) for v in R.difference_noise(np.ascontiguousarray(Q.unwrap(q)), p, two))


def test_scalar_information_without_a_covariance_is_the_weights_in_unit_one() -> None:
    """Without a covariance the scalar information is the weights themselves, in the unit of
    :func:`information` (1 for both channels)."""
    t = np.array([0.0, 0.1, 0.2, 0.3])
    traj = Trajectory(t, Pose(np.tile([1.0, 0.0, 0.0, 0.0], (4, 1)), np.zeros((4, 3))))
    w = np.array([0.0, 0.5, 2.0, 1.0])
    wr, wp, unit = R.scalar_information(traj, w)
    np.testing.assert_array_equal(wr, w)
    np.testing.assert_array_equal(wp, w)
    assert unit == (1.0, 1.0)
    assert unit == R.information(traj, w)[2]


# ---------------------------------------------------------------------------------------------- squad
def test_min_strength_is_the_smallest_strength_check_keys_accepts() -> None:
    """Ten frames 10 ms apart and one at 1000 s: keys every τ number 1000/τ + 1, at most 4·11 + 1000, so the
    smallest strength is 1000 / 1043 s; check_keys accepts it and refuses anything a little below."""
    t = np.concatenate([np.arange(10) * 0.01, [1000.0]])
    ms = SQ.min_strength(t)
    assert ms == pytest.approx(1000.0 / 1043.0, rel=1e-12)
    SQ.check_keys(t, ms)
    with pytest.raises(PosekitError):
        SQ.check_keys(t, ms * (1.0 - 1e-6))


# ---------------------------------------------------------------------------------------------- window GCV
def _recording_window(calls: list) -> W.LocalMethod:
    """The window method, recording ``(dtbar, times, tau_rot, tau_pos, robust)`` of every curve it is asked for."""

    def curve(data: W.LocalData, at: np.ndarray, tau_r: float, tau_p: float,
              robust: bool) -> tuple[np.ndarray, np.ndarray]:
        calls.append((data.dtbar, at.copy(), tau_r, tau_p, robust))
        return W._window_curve(data, at, tau_r, tau_p, robust)

    return W.LocalMethod(curve, W._window_trace)


def _turn(n: int, seed: int) -> Trajectory:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FPS
    q = Q.multiply(Q.from_rotvec(rng.normal(0, 0.01, (n, 3))), _rz(0.5 * t))
    p = np.outer(t, [0.3, 0.0, 0.0]) + rng.normal(0, 0.005, (n, 3))
    return Trajectory(t, Pose(q, p))


def _gcv_calls(calls: list) -> list:
    return [c for c in calls if not c[4]]  # the grid fits are the ones without robust weights


def test_window_gcv_grid_runs_from_one_spacing_to_sixty() -> None:
    """200 frames at 30 Hz (6.6 s, half of it more than 60 spacings): the window method's GCV fits 10 strengths,
    geometric from one frame spacing to 60 spacings (2 s), the same strength for both channels."""
    calls: list = []
    W.smooth_local(_turn(200, 1), _recording_window(calls), None, np.ones(200), "cauchy", None)
    grid = _gcv_calls(calls)
    taus = np.array([c[2] for c in grid])
    np.testing.assert_allclose(taus, np.geomspace(1.0 / FPS, 60.0 / FPS, 10), rtol=1e-12)
    assert all(c[2] == c[3] for c in grid)


def test_window_gcv_scores_every_frame_of_a_short_trajectory() -> None:
    """Fewer than 6,000 frames: every grid fit is scored at all the frames, the last one included."""
    calls: list = []
    traj = _turn(50, 2)
    W.smooth_local(traj, _recording_window(calls), None, np.ones(50), "cauchy", None)
    grid = _gcv_calls(calls)
    assert len(grid) == 10
    for c in grid:
        np.testing.assert_array_equal(c[1], traj.timestamps)


def test_window_gcv_with_one_frame_of_data_uses_the_mean_spacing() -> None:
    """One frame that counts has no spacing to take the median of: the spacing is the mean one of all frames,
    1 s / 4 here, and the grid runs from it to max(duration / 2, 2 spacings) = 0.5 s."""
    t = np.array([0.0, 0.1, 0.2, 0.3, 1.0])
    rng = np.random.default_rng(3)
    traj = Trajectory(t, Pose(Q.from_rotvec(rng.normal(0, 0.1, (5, 3))), rng.normal(size=(5, 3))))
    w = np.array([0.0, 0.0, 1.0, 0.0, 0.0])
    calls: list = []
    W.smooth_local(traj, _recording_window(calls), None, w, "cauchy", None)
    assert all(c[0] == 0.25 for c in calls)
    taus = np.array([c[2] for c in _gcv_calls(calls)])
    np.testing.assert_allclose(taus, np.geomspace(0.25, 0.5, 10), rtol=1e-12)


# ---------------------------------------------------------------------------------------------- smooth
def test_rotation_noise_warning_quotes_the_rotation_noise_in_degrees() -> None:
    """A ±0.5 rad sinusoidal turn at 4 rad/s averaged over a 1 s window: the rotation noise about the path is far
    above the data's own level (computed here from the rotation vectors of the frame-to-frame steps), and the
    warning quotes the rotation noise and that level in degrees; the position, a line, does not warn."""
    rng = np.random.default_rng(21)
    n = 120
    t = np.arange(n) / FPS
    q = Q.multiply(Q.from_rotvec(rng.normal(0, 0.002, (n, 3))), _rz(0.5 * np.sin(4.0 * t)))
    p = np.outer(t, [0.3, 0.0, 0.0]) + rng.normal(0, 0.005, (n, 3))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = smooth(Trajectory(t, Pose(q, p)), method="window", strength=1.0)
    steps = Q.to_rotvec(Q.multiply(q[1:], Q.conjugate(q[:-1])))
    d_r = float(np.median(np.linalg.norm(np.diff(steps, axis=0), axis=1))) / C_DIFF
    ratio = res.noise_rotation / d_r
    assert ratio > 4.0
    assert res.noise_ratio[0] == pytest.approx(ratio, rel=1e-9)
    assert res.noise_ratio[1] < 4.0
    assert len(res.warnings) == 1
    msg = res.warnings[0]
    assert [str(w.message) for w in caught if issubclass(w.category, SmoothWarning)] == [msg]
    assert msg.startswith(f"smooth: the rotation noise about the smoothed path ({math.degrees(res.noise_rotation):.3g}"
                          f"deg) is {ratio:.3g} times")
    assert f"frame-to-frame differences ({math.degrees(d_r):.3g}deg)" in msg


def test_weights_of_a_short_trajectory_are_float64() -> None:
    """One or two frames are kept as they are; their robust weights are still float64 numbers in [0, 1] (0 for a
    frame of weight 0), as for longer trajectories."""
    traj = Trajectory(np.array([0.0, 0.1]), Pose(_rz(np.array([0.1, 0.2])), np.array([[0.0, 0.0, 0.0],
                                                                                        [1.0, 0.0, 0.0]])))
    for method in ("spline", "window", "squad"):
        res = smooth(traj, method=method, weights=[0.0, 0.5])
        assert res.weights.dtype == np.float64
        np.testing.assert_array_equal(res.weights, [0.0, 1.0])

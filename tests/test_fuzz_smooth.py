"""Fuzz suite, smoothing part (issue 18): ``smooth`` on adversarial trajectories returns a finite trajectory or
raises PosekitError with a message; never another exception, never NaN for finite input.

Kept apart from tests/test_fuzz.py because the smoothing fixes of issue 18 (18.1 math domain error, 18.2
near-180° outliers, 18.3 size limits, 18.8 covariance 1e-300, 18.9 fps=[30, 60]) are made in posekit/smooth
separately: merge this file with them. Same strategies and the same ``fuzz`` profile (tests/strategies.py).
"""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from strategies import fuzz_settings, json_values, trajectories

from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.pose import Pose
from posekit.smooth import smooth
from posekit.trajectory import Trajectory

METHODS = ["spline", "window", "squad"]


def _smooth_or_error(traj, **kw):
    try:
        return smooth(traj, **kw)
    except PosekitError as exc:
        assert str(exc)
        return None


def _check(res, traj):
    if res is None:
        return
    out = res.trajectory
    assert np.isfinite(out.quats).all() and np.isfinite(out.positions).all()
    np.testing.assert_allclose(Q.norm(out.quats), 1.0, atol=1e-12)
    assert out.timestamps[0] == traj.timestamps[0]


@fuzz_settings(6)
@given(trajectories(min_n=2, max_n=20), st.sampled_from(METHODS))
def test_fuzz_smooth(traj, method):
    _check(_smooth_or_error(traj, method=method), traj)


@fuzz_settings(10)
@given(trajectories(min_n=3, max_n=20, covariance=True), st.sampled_from(METHODS))
def test_fuzz_smooth_with_extreme_covariances(traj, method):
    _check(_smooth_or_error(traj, method=method), traj)


@fuzz_settings(10)
@given(trajectories(min_n=3, max_n=20), st.sampled_from(METHODS),
       st.one_of(st.floats(1e-320, 1e300), st.tuples(st.floats(1e-320, 1e3), st.floats(1e-320, 1e3))))  # fmt: skip
def test_fuzz_smooth_strength(traj, method, strength):
    _check(_smooth_or_error(traj, method=method, strength=strength), traj)


# fps of the wrong type (a list, a string, ...) or value; numbers that would make millions of frames are left out
bad_fps = json_values.filter(lambda v: not isinstance(v, (int, float))) | st.sampled_from(
    [0, -1, -0.0, float("nan"), float("inf"), 1e-300, True, "30", [30, 60]]
)


@fuzz_settings(10)
@given(trajectories(min_n=3, max_n=10), bad_fps)
def test_fuzz_smooth_bad_fps(traj, fps):
    _smooth_or_error(traj, fps=fps)


def test_still_camera_with_noisy_centres():
    # issue 18.1: six frames at 30 Hz, identity rotations, noisy centres
    c = np.random.default_rng(95).normal(size=(6, 3))
    traj = Trajectory(np.arange(6) / 30, Pose(Q.identity(6), c))
    _check(_smooth_or_error(traj), traj)

"""Issue 18 (adversarial input): every case the issue lists, as a named regression test.

Each public function on these inputs returns finite, correct values (checked against a known answer, an
invariance or a second method) or raises PosekitError with a message naming what was wrong. The smoothing cases
(18.1, 18.2, the smooth parts of 18.3, 18.8 and 18.9) are covered where smoothing is fixed.
"""

from __future__ import annotations

import math
import tracemalloc
from fractions import Fraction

import numpy as np
import pytest

from posekit import quat as Q
from posekit.average import average_poses, average_rotations
from posekit.errors import PosekitError
from posekit.graph import rotation_graph
from posekit.interp import RotationSpline, Slerp, Squad
from posekit.io import format_trajectory, parse_trajectory, read_trajectory, write_trajectory
from posekit.pose import Pose
from posekit.trajectory import MAX_RESAMPLED, Trajectory

METHODS = ["markley", "chordal", "geodesic", "median", "robust"]


def _traj(t, rng=0):
    t = np.asarray(t, dtype=np.float64)
    return Trajectory.from_arrays(t, Q.random(len(t), rng), np.random.default_rng(rng).normal(size=(len(t), 3)))


# ---------------------------------------------------------------------------------------------- 18.4 angle_between
@pytest.mark.parametrize("scale", [1e-100, 1e100, 1e-145, 1e145])
def test_18_4_angle_between_is_norm_insensitive_at_extreme_scales(scale):
    # [1, 1, 0, 0] / √2 and [1, 0, 1, 0] / √2 have a dot product of 1/2: 2 acos(1/2) = 2π/3 apart
    a = np.array([1.0, 1.0, 0, 0]) * scale
    b = np.array([1.0, 0, 1.0, 0]) * scale
    assert Q.angle_between(a, b) == pytest.approx(2 * np.pi / 3, rel=1e-15)
    assert Q.angle_between(a, b / scale) == pytest.approx(2 * np.pi / 3, rel=1e-15)  # mixed scales


def test_18_4_angle_between_float32_at_1e12():
    a = np.array([1e12, 1e12, 0, 0], np.float32)
    b = np.array([1e12, 0, 1e12, 0], np.float32)
    got = Q.angle_between(a, b)
    assert got.dtype == np.float32
    assert got == pytest.approx(2 * np.pi / 3, rel=1e-6)


def test_18_4_angle_between_out_of_range_still_raises():
    with pytest.raises(PosekitError, match="not a rotation"):
        Q.angle_between([1e-160, 0, 0, 0], [1.0, 0, 0, 0])


# ---------------------------------------------------------------------------------------------- 18.5 huge weights
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("w", [1e308, 5e-324])
def test_18_5_equal_huge_or_denormal_weights_give_the_unweighted_mean(method, w):
    rng = np.random.default_rng(5)
    q = Q.multiply(Q.from_rotvec(rng.normal(scale=0.3, size=(10, 3))), Q.random((), rng))
    got = average_rotations(q, np.full(10, w), method=method)
    ref = average_rotations(q, method=method)  # equal weights: the same estimate whatever their scale
    assert np.isfinite(got).all()
    assert Q.angle_between(got, ref) < 1e-12


@pytest.mark.parametrize("method", METHODS)
def test_18_5_huge_weights_keep_their_ratios(method):
    rng = np.random.default_rng(6)
    q = Q.from_rotvec(rng.normal(scale=0.2, size=(12, 3)))
    w = rng.uniform(0.5, 2.0, 12)
    got = average_rotations(q, w * 1e307, method=method)
    assert Q.angle_between(got, average_rotations(q, w, method=method)) < 1e-12


def test_18_5_average_poses_with_huge_weights():
    rng = np.random.default_rng(7)
    poses = Pose(Q.from_rotvec(rng.normal(scale=0.2, size=(8, 3))), rng.normal(size=(8, 3)))
    got = average_poses(poses, np.full(8, 1e308))
    np.testing.assert_allclose(got.translation, poses.translation.mean(axis=0), rtol=1e-14, atol=1e-15)


# ---------------------------------------------------------------------------------------------- 18.6 ragged edges
@pytest.mark.parametrize("edges", [[[0, 1], [1]], [[0, 1], [1, 2, 3]], [[0, [1]], [1, 2]]])
def test_18_6_ragged_rotation_graph_edges_raise_posekit_error(edges):
    with pytest.raises(PosekitError, match=r"edges: expected an integer array of shape \(E, 2\)"):
        rotation_graph(edges, Q.identity(2))


def test_18_6_ragged_relative_quats_raise_posekit_error():
    with pytest.raises(PosekitError, match="relative_quats"):
        rotation_graph([[0, 1], [1, 2]], [[1.0, 0, 0, 0], [1.0, 0, 0]])


# ---------------------------------------------------------------------------------------------- 18.7 log / power
def test_18_7_log_of_negative_w_with_underflowing_vector_keeps_its_direction():
    # -1 + 1e-200 j is a rotation by (almost exactly) 2π about y: log = (0, π ŷ)
    np.testing.assert_allclose(Q.log([-1.0, 0, 1e-200, 0]), [0, 0, np.pi, 0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(Q.log([-1.0, 0, 0, -1e-300]), [0, 0, 0, -np.pi], rtol=0, atol=1e-15)
    want = [np.log(2), 0.6 * np.pi, 0.8 * np.pi, 0]
    np.testing.assert_allclose(Q.log([-2.0, 3e-170, 4e-170, 0]), want, rtol=1e-15)
    np.testing.assert_allclose(Q.log([-1.0, 0, 0, 0]), [0, np.pi, 0, 0], rtol=0, atol=0)  # no direction: x


def test_18_7_log_of_positive_w_with_underflowing_vector_is_the_vector():
    # log(1 + v) = v + O(v²) for tiny v: the vector survives instead of becoming 0
    np.testing.assert_allclose(Q.log([1.0, 0, 1e-200, 0]), [0, 0, 1e-200, 0], rtol=1e-15, atol=0)
    np.testing.assert_allclose(Q.log([4.0, 0, 0, -2e-290]), [np.log(4), 0, 0, -5e-291], rtol=1e-15, atol=0)


def test_18_7_power_of_negative_w_with_underflowing_vector():
    # half of 2π about y is π about y: the quaternion (cos π/2, sin π/2 ŷ) = ŷ
    np.testing.assert_allclose(Q.power([-1.0, 0, 1e-200, 0], 0.5), [0, 0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(Q.power([-1.0, 0, 0, 1e-200], 2.0), [1, 0, 0, 0], atol=1e-15)


def test_18_7_exp_log_round_trip_through_underflow():
    # exp(log q) = q to rounding; with w < 0 the vector part comes back as sin(π) ~ 1e-16 (not 1e-200), but along
    # the vector's own direction; with w > 0 it comes back to its last bits
    for q in ([-1.0, 0, 1e-200, 0], [-3.0, 1e-250, -1e-250, 2e-250], [1.0, 0, 1e-200, 0], [2.0, 3e-300, 0, -4e-300]):
        q = np.array(q)
        back = Q.exp(Q.log(q))
        np.testing.assert_allclose(back, q, rtol=0, atol=1e-15 * abs(q[0]))
        u, v = back[1:], q[1:]
        assert np.dot(u / np.abs(u).max(), v / np.abs(v).max()) > 0.999999 * np.linalg.norm(u / np.abs(u).max()) * (
            np.linalg.norm(v / np.abs(v).max())
        )
        if q[0] > 0:
            np.testing.assert_allclose(back[1:], q[1:], rtol=1e-14, atol=0)

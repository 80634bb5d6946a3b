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


# ---------------------------------------------------------------------------------------------- 18.3 sizes
def test_18_3_resample_at_1e12_fps_names_the_frame_count_before_allocating():
    traj = _traj([0.0, 1.0, 2.0])
    tracemalloc.start()
    try:
        with pytest.raises(PosekitError, match=r"fps: .* would give 2e\+12 frames \(more than 10,000,000\)"):
            traj.resample(1e12)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 1 << 20  # refused before anything of that size was allocated
    with pytest.raises(PosekitError, match="inf frames"):
        traj.resample(1e308)  # (t1 - t0) * fps overflows: still a message, not an OverflowError


def test_18_3_resample_cap_is_on_the_frame_count():
    traj = _traj([0.0, 1.0])
    with pytest.raises(PosekitError, match=r"would give 1e\+07 frames|would give 10000001 frames"):
        traj.resample(MAX_RESAMPLED)  # 10,000,001 frames over 1 s: one over
    assert len(traj.resample(1000)) == 1001


def test_18_3_rotation_graph_node_index_1e12_is_refused_naming_the_size():
    tracemalloc.start()
    try:
        with pytest.raises(PosekitError, match=r"1000000000001 nodes .* only 1 edges"):
            rotation_graph([[0, 10**12]], [[1.0, 0, 0, 0]])
        with pytest.raises(PosekitError, match=r"1000001 nodes .* only 2 edges"):
            rotation_graph([[0, 1], [1, 2]], Q.random(2, 1), n_nodes=10**6 + 1)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 1 << 20


def test_18_3_rotation_graph_float_index_beyond_int64_is_refused():
    with pytest.raises(PosekitError, match="integer node indices"):
        rotation_graph(np.array([[0.0, 1e300]]), [[1.0, 0, 0, 0]])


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


# ------------------------------------------------------------------------------------------ 18.8 NaN for finite input
def test_18_8_from_rotvec_of_a_huge_vector():
    q = Q.from_rotvec([1e155, 0, 0])  # θ/2 = 5e154: the quaternion (cos θ/2, sin θ/2 x̂)
    np.testing.assert_allclose(q, [math.cos(5e154), math.sin(5e154), 0, 0], rtol=1e-15, atol=1e-16)
    q = Q.from_rotvec([0, -1.5e308, 1.5e308])  # |v| beyond the float range, θ/2 is not
    h = 0.5 * 1.5e308 * math.sqrt(2)
    s = math.sin(h) / math.sqrt(2)
    np.testing.assert_allclose(q, [math.cos(h), 0, -s, s], rtol=1e-14, atol=1e-16)


def test_18_8_from_rotvec_of_a_tiny_vector():
    np.testing.assert_array_equal(Q.from_rotvec([3e-200, 0, -4e-200]), [1.0, 1.5e-200, 0, -2e-200])


@pytest.mark.parametrize("scale", [1e200, 1e-200, 5e-324, 1.7e308])
def test_18_8_from_axis_angle_with_extreme_axis_norms(scale):
    want = [math.cos(0.5), 0, math.sin(0.5), 0]
    np.testing.assert_allclose(Q.from_axis_angle([0, scale, 0], 1.0), want, rtol=1e-15, atol=1e-17)
    np.testing.assert_allclose(Q.from_axis_angle([0, scale, scale], 1.0),
                               [math.cos(0.5), 0, math.sin(0.5) / math.sqrt(2), math.sin(0.5) / math.sqrt(2)],
                               rtol=1e-15, atol=1e-17)  # fmt: skip


def test_18_8_from_axis_angle_zero_axis_still_raises():
    with pytest.raises(PosekitError, match="zero-length axis"):
        Q.from_axis_angle([0.0, 0, 0], 1.0)


def test_18_8_norm_without_overflow_or_underflow():
    assert Q.norm([1e160, 0, 0, 0]) == 1e160
    assert Q.norm([0, 3e-200, 4e-200, 0]) == pytest.approx(5e-200, rel=1e-15)
    assert Q.norm([1e308, 1e308, 0, 0]) == pytest.approx(math.sqrt(2) * 1e308, rel=1e-15)
    assert Q.norm(np.array([1e30, 0, 0, 0], np.float32)) == np.float32(1e30)
    np.testing.assert_allclose(Q.norm([[1e160, 0, 0, 0], [0, 3.0, 4.0, 0]]), [1e160, 5.0], rtol=1e-15)
    with pytest.raises(PosekitError, match="norm beyond the float64 range"):
        Q.norm([1.7e308, 1.7e308, 0, 0])


def test_18_8_exp_overflow_raises_and_underflow_is_zero():
    with pytest.raises(PosekitError, match=r"exp\(q\) overflows float64.* w = 1000.0"):
        Q.exp([1000.0, 0, 0, 0])
    with pytest.raises(PosekitError, match="overflows float32"):
        Q.exp(np.array([100.0, 0, 0, 0], np.float32))
    np.testing.assert_array_equal(Q.exp([-1000.0, 0, 0, 0]), [0, 0, 0, 0])  # e^-1000 underflows to 0: correct
    assert Q.exp([709.0, 0, 0, 0])[0] == pytest.approx(math.exp(709.0), rel=1e-15)
    with pytest.raises(PosekitError, match=r"the angle \|v\| is beyond the float range"):
        Q.exp([0, 0, 1.3e308, 1.3e308])


def test_18_8_exp_of_a_huge_vector():
    np.testing.assert_allclose(Q.exp([0, 1e200, 0, 0]), [math.cos(1e200), math.sin(1e200), 0, 0], rtol=1e-15)
    np.testing.assert_allclose(Q.exp([0, 0, 3e-200, 4e-200]), [1.0, 0, 3e-200, 4e-200], rtol=1e-15)


def test_18_8_power_overflow_raises():
    with pytest.raises(PosekitError, match=r"q\^t overflows"):
        Q.power([2.0, 0, 0, 0], 2000.0)


def _keys():
    rv = np.array([[0, 0, 0], [0.1, 0, 0], [0.2, 0.1, 0], [0.3, 0, 0.05], [0.5, -0.1, 0.1]])
    return np.array([0.0, 1.0, 2.5, 3.0, 4.5]), Q.from_rotvec(rv)


@pytest.mark.parametrize("cls", [RotationSpline, Squad, Slerp])
@pytest.mark.parametrize("spacing", [1e-150, 1e150])
def test_18_8_key_curves_are_invariant_to_the_time_unit(cls, spacing):
    # A curve through the same keys at times scaled by c: q(c t) the same, ω scaled by 1/c, α by 1/c²
    t, q = _keys()
    x = np.linspace(0, 4.5, 23)
    ref = cls(t, q)
    got = cls(t * spacing, q)
    assert Q.angle_between(got(x * spacing), ref(x)).max() < 1e-13
    np.testing.assert_allclose(got(x * spacing, 1) * spacing, ref(x, 1), rtol=1e-11, atol=1e-13)
    if spacing > 1:
        np.testing.assert_allclose(got(x * spacing, 2) * spacing * spacing, ref(x, 2), rtol=1e-10, atol=1e-12)


def test_18_8_key_curve_derivative_beyond_the_float_range_raises():
    t, q = _keys()
    curve = Squad(t * 1e-170, q)
    assert np.isfinite(curve(t * 1e-170, 1)).all()  # 1e170 rad/s: representable
    with pytest.raises(PosekitError, match="angular acceleration .* beyond the float64 range"):
        curve(t * 1e-170, 2)  # 1e340 rad/s²: not


def test_18_8_timestamps_whose_span_overflows_are_refused():
    with pytest.raises(PosekitError, match="span .* beyond the float64 range"):
        Slerp([-1e308, 1e308], Q.identity(2))


# ---------------------------------------------------------------------------------------------- 18.9 error types
def test_18_9_euroc_timestamp_of_23_digits(tmp_path):
    text = "#timestamp [ns], p_x [m], p_y [m], p_z [m], q_w [], q_x [], q_y [], q_z []\n"
    text += "1,0,0,0,1,0,0,0\n12345678901234567890123,0,0,0,1,0,0,0\n"
    with pytest.raises(PosekitError, match=r"<x>:3: timestamp '12345678901234567890123' \(23 characters\).*64-bit"):
        parse_trajectory(text, "euroc", path="<x>")


BAD_EXTRAS = [
    "[1]",
    '"abc"',
    "3",
    '{"a": [1]}',
    '{"a": {"dtype": "O", "shape": [1], "data": [1]}}',
    '{"a": {"dtype": "float64", "shape": [-1], "data": [1]}}',
    '{"a": {"dtype": "float64", "shape": [2], "data": [1]}}',
    '{"a": {"dtype": "U999999999", "shape": [1], "data": ["x"]}}',
    '{"a": {"dtype": [1], "shape": [1], "data": [1]}}',
]


@pytest.mark.parametrize("extras", BAD_EXTRAS)
def test_18_9_json_extras_of_wrong_types(extras):
    text = (
        '{"format": "posekit-trajectory", "version": 1, "timestamps": [0.0], "quat_wxyz": [[1, 0, 0, 0]], '
        f'"position": [[0, 0, 0]], "extras": {extras}}}'
    )
    with pytest.raises(PosekitError, match=r"<j>: key 'extras'"):
        parse_trajectory(text, "json", path="<j>")


@pytest.mark.parametrize("axis", [0.5, "0", None, True])
def test_18_9_unwrap_with_a_non_integer_axis(axis):
    with pytest.raises(PosekitError, match="axis: expected an integer"):
        Q.unwrap(Q.random((3, 2), 1), axis=axis)


# ---------------------------------------------------------------------------------------------- 18.10 writers
CLOSE = np.array([0.0, 1.0, 1.0 + 4e-10, 2.0])  # frames 1 and 2 are 0.4 ns apart


@pytest.mark.parametrize("fmt, name", [("tum", "t.tum"), ("euroc", "t.csv"), ("kitti", "t.kitti"),
                                       ("colmap", "model")])  # fmt: skip
def test_18_10_writers_refuse_timestamps_under_1ns_apart(tmp_path, fmt, name):
    with pytest.raises(PosekitError, match=r"frames 1 and 2 are 0.4 ns apart .* keeps timestamps to 1 ns"):
        write_trajectory(tmp_path / name, _traj(CLOSE), format=fmt)
    assert not (tmp_path / name).exists()


def test_18_10_writer_error_names_the_frames_by_name():
    traj = _traj(CLOSE).replace(names=["a.png", "b.png", "c.png", "d.png"])
    with pytest.raises(PosekitError, match=r"frames 1 \('b.png'\) and 2 \('c.png'\)"):
        format_trajectory(traj, "tum")


@pytest.mark.parametrize("fmt", ["tum", "euroc"])
def test_18_10_the_rule_is_the_distance_not_the_rounding(fmt):
    # 0.6 ns apart but on either side of a half nanosecond, so the file would hold 1.000000000 and 1.000000001:
    # refused all the same (the rule does not depend on where a pair falls between nanoseconds)
    t = np.array([0.0, 1.0000000002, 1.0000000008])
    with pytest.raises(PosekitError, match="frames 1 and 2 are 0.6 ns apart"):
        format_trajectory(_traj(t), fmt)


@pytest.mark.parametrize("fmt", ["tum", "euroc", "json"])
def test_18_10_stamps_2ns_apart_are_written_and_read_back(fmt):
    t = np.array([0.0, 1.0, 1.0 + 2e-9, 2.0])
    back = parse_trajectory(format_trajectory(_traj(t), fmt), fmt)
    assert (np.diff(back.timestamps) > 0).all()
    np.testing.assert_allclose(back.timestamps, t, rtol=0, atol=1e-9)


def test_18_10_json_keeps_sub_nanosecond_stamps_exactly(tmp_path):
    write_trajectory(tmp_path / "t.json", _traj(CLOSE))
    np.testing.assert_array_equal(read_trajectory(tmp_path / "t.json").timestamps, CLOSE)


def test_18_10_euroc_keeps_neighbouring_epoch_floats_apart():
    # adjacent float64 values near 1.7e9 s are 238 ns apart; t * 1e9 in float64 (256 ns steps) gave both the same
    # nanosecond. The writer takes whole seconds and the fraction apart.
    t0 = 1.7e9 + 0.123
    t = np.array([t0, np.nextafter(t0, np.inf), np.nextafter(np.nextafter(t0, np.inf), np.inf)])
    text = format_trajectory(_traj(t), "euroc")
    ns = [int(line.split(",")[0]) for line in text.splitlines()[1:]]
    assert ns == sorted(set(ns))
    assert ns == [round(Fraction(float(v)) * 10**9) for v in t]  # the exact nearest nanosecond


# ---------------------------------------------------------------------------------------------- 18.11 float32
@pytest.mark.parametrize("cls", [Slerp, Squad, RotationSpline])
@pytest.mark.parametrize("derivative", [0, 1, 2])
def test_18_11_key_curves_keep_float32(cls, derivative):
    t, q = _keys()
    got = cls(t, q.astype(np.float32))(np.linspace(0, 4.5, 7), derivative)
    assert got.dtype == np.float32
    ref = cls(t, q)(np.linspace(0, 4.5, 7), derivative)
    np.testing.assert_allclose(got, ref, rtol=2e-6, atol=2e-6)


@pytest.mark.parametrize("t", [0.5, np.float64(0.25), 2])
def test_18_11_power_keeps_float32_for_a_scalar_exponent(t):
    q = Q.random(5, 3).astype(np.float32)
    got = Q.power(q, t)
    assert got.dtype == np.float32
    np.testing.assert_allclose(got, Q.power(q.astype(np.float64), t), rtol=0, atol=3e-6)
    assert Q.power(q, np.full(5, t, dtype=np.float64)).dtype == np.float64  # a float64 array of t decides



def test_angle_between_mixes_plain_and_rescaled_elements_in_one_batch():
    # the kernel takes the unscaled formula where |a|², |b|² are moderate and redoes the others scaled: a batch
    # holding both kinds gives every element its own right angle (2 pi / 3 here, at any scale)
    a = np.array([1.0, 1.0, 0, 0]) / np.sqrt(2)
    b = np.array([1.0, 0, 1.0, 0]) / np.sqrt(2)
    scales = np.array([1.0, 1e-100, 1e100, 1e-140, 1e140, 3.0])
    got = Q.angle_between(a * scales[:, None], b * scales[::-1, None])
    np.testing.assert_allclose(got, np.full(6, 2 * np.pi / 3), rtol=0, atol=1e-15)

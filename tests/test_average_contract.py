"""The contract of posekit.average: errors that name what was wrong, the dtype rule, untouched inputs, and
answers known in closed form (symmetric sets whose mean is the identity, spreads of rotations about one axis, the
geometric median of points on a line, weights that only count by their ratios)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from contract_helpers import error_message as _message
from contract_helpers import z_rotations as _z

from posekit import quat as Q
from posekit.average import average_poses, average_rotations
from posekit.errors import ConvergenceError
from posekit.pose import Pose

METHODS = ["markley", "chordal", "geodesic", "median", "robust"]




def test_argument_errors_are_named_and_exact():
    q = _z([0.0, 10.0, 20.0])
    assert _message(lambda: average_rotations(q, method="mean")).startswith("method: ")
    assert _message(lambda: average_rotations(q, method="robust", loss="l2")).startswith("loss: ")
    assert _message(lambda: average_rotations(q, tol=-1)) == "tol: expected a non-negative number, got -1"
    assert _message(lambda: average_rotations(q, tol=True)) == "tol: expected a non-negative number, got True"
    assert _message(lambda: average_rotations(q, tol="0")) == "tol: expected a non-negative number, got '0'"
    assert _message(lambda: average_rotations(q, tol=float("nan"))) == "tol: expected a non-negative number, got nan"
    assert _message(lambda: average_rotations(q, max_iter=0)) == "max_iter: expected a positive integer, got 0"
    assert _message(lambda: average_rotations(q, max_iter=True)) == "max_iter: expected a positive integer, got True"
    assert _message(lambda: average_rotations(q, max_iter=2.0)) == "max_iter: expected a positive integer, got 2.0"
    assert average_rotations(q, tol=0, max_iter=np.int64(1)).shape == (4,)  # tol 0 and max_iter 1 are allowed
    assert _message(lambda: average_rotations(q[0])) == (
        "quats: expected a batch (..., N, ...) to average over, got shape (4,)")
    assert _message(lambda: average_rotations(q, axis=True)) == "axis: expected an integer, got True"
    assert _message(lambda: average_rotations(q, axis=1)) == "axis: 1 is out of range for quats of batch shape (3,)"
    assert _message(lambda: average_rotations(q, axis=-2)) == "axis: -2 is out of range for quats of batch shape (3,)"
    assert _message(lambda: average_rotations(np.zeros((0, 4)))) == (
        "quats: empty input, nothing to average: axis 0 has length 0 (shape (0, 4))")
    assert _message(lambda: average_rotations(np.zeros((3, 5)))).startswith("quats: expected ")


def test_quaternion_errors_locate_the_member():
    q = np.tile(_z([0.0, 10.0, 20.0]), (2, 1, 1))  # (2, 3, 4): two groups along axis 1
    q[1, 2] = np.nan
    msg = _message(lambda: average_rotations(q, axis=1))
    assert re.match(r"^quats: contains NaN or infinity at index \(1, 2\): \[nan, nan, nan, nan\]$", msg), msg
    q[1, 2] = 0.0
    msg = _message(lambda: average_rotations(q, axis=1))
    assert msg == "quats: zero or unnormalisable quaternion (norm 0) at index (1, 2) is not a rotation", msg
    # the same member seen along the other axis: groups are the columns
    msg = _message(lambda: average_rotations(q, axis=0))
    assert msg.endswith("at index (1, 2) is not a rotation"), msg
    one = _z([0.0, 10.0, 20.0])
    one[1] = 0.0
    assert _message(lambda: average_rotations(one)).endswith("at index 1 is not a rotation")


def test_weight_errors():
    q = _z([0.0, 10.0, 20.0])
    assert _message(lambda: average_rotations(q, weights=[1.0, -1.0, 1.0])).startswith(
        "weights: must be non-negative; negative weight at index 1")
    assert _message(lambda: average_rotations(q, weights=[0.0, 0.0, 0.0])) == (
        "weights: all 3 weights are zero; at least one must be positive")
    assert _message(lambda: average_rotations(q, weights=[1.0, 2.0])).startswith(
        "weights: expected shape (3,) (or broadcastable to it), got (2,)")
    qq = np.stack([q, q])  # (2, 3, 4), groups along axis 1
    w = np.array([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0]])
    assert _message(lambda: average_rotations(qq, weights=w, axis=1)) == (
        "weights: all 3 weights are zero in group (1,); at least one must be positive")
    assert _message(lambda: average_rotations(q, weights=[1.0, np.nan, 1.0])).startswith("weights: ")


def test_scale_errors():
    q = _z([0.0, 10.0, 20.0])
    for bad in (0.0, -1.0, np.inf, np.nan):
        assert _message(lambda b=bad: average_rotations(q, method="robust", scale=b)).startswith(
            "scale: must be positive and finite, got")
    qq = np.stack([q, q])
    assert _message(lambda: average_rotations(qq, axis=1, method="robust", scale=[0.1, 0.2, 0.3])) == (
        "scale: expected a number or an array of group shape (2,), got (3,)")
    out = average_rotations(qq, axis=1, method="robust", scale=[0.1, 0.2])
    assert out.shape == (2, 4)


@pytest.mark.parametrize("method", METHODS)
def test_symmetric_sets_average_to_the_middle_with_the_known_spread(method):
    # ±20° about z around a 30° rotation about x: every method gives the 30° rotation, spread 20° √(2/3)
    # (members at −20°, 0°, +20°: RMS angle sqrt((400 + 0 + 400) / 3) degrees)
    base = Q.from_axis_angle([1.0, 0.0, 0.0], 30.0, degrees=True)
    q = Q.multiply(base, _z([-20.0, 0.0, 20.0]))
    q = q * np.array([1.0, -1.0, 1.0])[:, None] * np.array([2.0, 1.0, 0.5])[:, None]  # signs and norms do not matter
    mean, spread = average_rotations(q, method=method, return_spread=True)
    assert Q.angle_between(mean, base)[()] < 1e-9
    assert mean[0] >= 0  # canonical
    np.testing.assert_allclose(spread, np.radians(20.0) * np.sqrt(2.0 / 3.0), rtol=1e-9)


@pytest.mark.parametrize("method", METHODS)
def test_dtype_weights_ratios_and_untouched_inputs(method):
    rng = np.random.default_rng(7)
    q = Q.normalize(Q.identity(9) + 0.2 * rng.normal(size=(9, 4)))
    w = rng.uniform(0.5, 2.0, 9)
    q_before, w_before = q.copy(), w.copy()
    m = average_rotations(q, weights=w, method=method)
    np.testing.assert_array_equal(q, q_before)
    np.testing.assert_array_equal(w, w_before)
    assert m.dtype == np.float64
    m32 = average_rotations(q.astype(np.float32), weights=w, method=method)
    assert m32.dtype == np.float32
    assert Q.angle_between(m32.astype(np.float64), m)[()] < 1e-5
    # only the ratios of the weights matter, at any scale
    for k in (1e-300, 1e300):
        assert Q.angle_between(average_rotations(q, weights=w * k, method=method), m)[()] < 1e-12
    # a zero weight drops its member
    w0 = w.copy()
    w0[4] = 0.0
    assert Q.angle_between(average_rotations(q, weights=w0, method=method),
                           average_rotations(np.delete(q, 4, 0), weights=np.delete(w, 4), method=method))[()] < 1e-12


def test_shared_weights_and_groups_along_either_axis():
    rng = np.random.default_rng(11)
    q = Q.normalize(Q.identity((3, 5)) + 0.2 * rng.normal(size=(3, 5, 4)))
    w = rng.uniform(0.5, 2.0, 5)
    by_row = average_rotations(q, weights=w, axis=1)  # (5,) weights shared by the 3 groups
    for g in range(3):
        assert Q.angle_between(by_row[g], average_rotations(q[g], weights=w))[()] < 1e-14
    by_col = average_rotations(q, axis=0)
    for g in range(5):
        assert Q.angle_between(by_col[g], average_rotations(q[:, g]))[()] < 1e-14
    np.testing.assert_array_equal(average_rotations(q, axis=-1), average_rotations(q, axis=1))  # the last batch axis


def test_iterative_methods_report_non_convergence():
    rng = np.random.default_rng(5)
    q = Q.normalize(Q.identity(50) + 0.5 * rng.normal(size=(50, 4)))
    for method in ("geodesic", "median", "robust"):
        with pytest.raises(ConvergenceError, match=rf"average_rotations\(method='{method}'"):
            average_rotations(q, method=method, max_iter=1, tol=0.0)


# ---------------------------------------------------------------- poses
def test_average_poses_arguments():
    p = Pose(_z([0.0, 10.0, 20.0]), np.zeros((3, 3)))
    assert _message(lambda: average_poses([p])) == "poses: expected a posekit.Pose, got list"
    assert _message(lambda: average_poses(p, colour=1, size=2)) == "average_poses: unexpected keyword(s) colour, size"
    assert _message(lambda: average_poses(p, method="robust", translation_scale=0.0)).startswith(
        "translation_scale: must be positive and finite")


def test_average_poses_translations_by_method():
    # centres on the x axis at 0, 1, 2, 10: mean 3.25; the geometric median of collinear points is any point
    # between the two middle ones, and the Weiszfeld/Newton iteration from the mean ends on the inner member
    # nearest to it (2); the robust estimate stays among the inliers (within [0, 2])
    t = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0], [10.0, 0, 0]])
    p = Pose(Q.identity(4), t)
    np.testing.assert_allclose(average_poses(p).translation, [3.25, 0, 0], atol=1e-15)
    np.testing.assert_allclose(average_poses(p, weights=[1, 1, 1, 0]).translation, [1.0, 0, 0], atol=1e-15)
    med = average_poses(p, method="median").translation
    assert 1.0 - 1e-9 <= med[0] <= 2.0 + 1e-9 and abs(med[1]) < 1e-12 and abs(med[2]) < 1e-12
    rob = average_poses(p, method="robust").translation
    assert 0.0 <= rob[0] <= 2.0 + 1e-9, rob
    rob_s = average_poses(p, method="robust", translation_scale=0.5, loss="huber").translation
    assert 0.0 <= rob_s[0] <= 2.5, rob_s
    # an odd number of points in general position: the geometric median of a triangle's vertices and its
    # centroid (with the centroid heavily weighted) is the centroid
    tri = np.array([[0.0, 0, 0], [4.0, 0, 0], [0.0, 3.0, 0], [4 / 3, 1.0, 0]])
    m = average_poses(Pose(Q.identity(4), tri), weights=[1, 1, 1, 10], method="median").translation
    np.testing.assert_allclose(m, [4 / 3, 1.0, 0.0], atol=1e-9)
    pose, spread = average_poses(p, return_spread=True)
    assert spread == 0.0 and isinstance(pose, Pose)
    p32 = Pose(Q.identity(4).astype(np.float32), t.astype(np.float32))
    assert average_poses(p32).translation.dtype == np.float32


def test_average_poses_over_a_two_dimensional_batch():
    # groups along axis 1 of a (2, 3) batch, with per-member weights: each group's mean is its own weighted mean
    rng = np.random.default_rng(8)
    q = Q.normalize(Q.identity((2, 3)) + 0.1 * rng.normal(size=(2, 3, 4)))
    t = rng.normal(size=(2, 3, 3))
    w = rng.uniform(0.5, 2.0, (2, 3))
    out = average_poses(Pose(q, t), weights=w, axis=1)
    assert out.shape == (2,)
    for g in range(2):
        np.testing.assert_allclose(out.translation[g], (w[g, :, None] * t[g]).sum(0) / w[g].sum(), atol=1e-15)
        assert Q.angle_between(out.quat[g], average_rotations(q[g], weights=w[g]))[()] < 1e-14
    med = average_poses(Pose(q, t), axis=0, method="median")
    for g in range(3):
        one = average_poses(Pose(q[:, g], t[:, g]), method="median")
        np.testing.assert_allclose(med.translation[g], one.translation, atol=1e-12)


def test_float32_translations_are_averaged_in_float64():
    # 2**24 + 1 + 1 is 2**24 in float32 arithmetic; in float64 the mean (2**24 + 2) / 3 = 5592406 exactly
    t = np.array([[2.0**24, 0, 0], [1.0, 0, 0], [1.0, 0, 0]], np.float32)
    out = average_poses(Pose(Q.identity(3).astype(np.float32), t))
    assert out.translation.dtype == np.float32
    assert out.translation[0] == np.float32(5592406.0)


def test_the_moved_graph_names_still_resolve():
    import posekit.average as A
    import posekit.graph as G

    assert A.rotation_graph is G.rotation_graph and A.RotationGraphResult is G.RotationGraphResult
    with pytest.raises(AttributeError, match=r"^module 'posekit.average' has no attribute 'nothing'$"):
        A.nothing  # noqa: B018


def test_non_convergence_messages_are_exact():
    rng = np.random.default_rng(5)
    q = Q.normalize(Q.identity(50) + 0.5 * rng.normal(size=(50, 4)))
    for method, what in (("geodesic", "average_rotations(method='geodesic')"),
                         ("median", "average_rotations(method='median')"),
                         ("robust", "average_rotations(method='robust'), median start")):
        with pytest.raises(ConvergenceError) as err:
            average_rotations(q, method=method, max_iter=1, tol=0.0)
        assert re.fullmatch(re.escape(what) + r": did not converge in 1 iterations: last step 0\.0\d+ \(tol 0\); "
                            r"1 of 1 group\(s\) unconverged\. Raise max_iter or tol\.", str(err.value)), str(err.value)
    # translations: group 0 has one point repeated (converged at once), group 1 does not converge in one step
    t = np.zeros((2, 4, 3))
    t[1] = rng.normal(size=(4, 3))
    with pytest.raises(ConvergenceError) as err:
        average_poses(Pose(Q.identity((2, 4)), t), axis=1, method="median", max_iter=1, tol=0.0)
    assert re.fullmatch(r"average_poses\(method='median'\): translation did not converge for group \(1,\) in 1 "
                        r"iterations: last step \d\.\d+ \(tol 0\)", str(err.value)), str(err.value)


def test_average_poses_passes_the_rotation_keywords_on():
    rng = np.random.default_rng(12)
    q = Q.normalize(Q.identity(30) + 0.05 * rng.normal(size=(30, 4)))
    q[:8] = Q.normalize(Q.identity(8) + 2.0 * rng.normal(size=(8, 4)))  # outliers
    p = Pose(q, rng.normal(size=(30, 3)))
    for kw in ({"loss": "huber"}, {"scale": 0.3}, {"loss": "huber", "scale": 0.05}):
        want = average_rotations(q, method="robust", **kw)
        assert Q.angle_between(average_poses(p, method="robust", **kw).quat, want)[()] < 1e-12, kw
    assert Q.angle_between(average_rotations(q, method="robust", loss="huber"),
                           average_rotations(q, method="robust"))[()] > 1e-6  # the two losses do differ here
    loose = average_poses(p, method="geodesic", tol=1e-2).quat
    assert Q.angle_between(loose, average_rotations(q, method="geodesic", tol=1e-2))[()] < 1e-15
    with pytest.raises(ConvergenceError):
        average_poses(p, method="geodesic", max_iter=1, tol=0.0)


def test_weights_of_other_types_and_shared_weights_along_the_first_axis():
    q = _z([0.0, 10.0, 40.0])
    assert _message(lambda: average_rotations(q, weights="heavy")) == (
        "weights: expected real numbers, got an array of dtype <U5")
    assert _message(lambda: average_rotations(q, method="robust", scale="big")) == (
        "scale: expected real numbers, got an array of dtype <U3")
    ints = average_rotations(q, weights=[1, 2, 3])  # integer weights are ratios like any others
    assert Q.angle_between(ints, average_rotations(q, weights=[0.5, 1.0, 1.5]))[()] < 1e-15
    rng = np.random.default_rng(13)
    qq = Q.normalize(Q.identity((5, 3)) + 0.2 * rng.normal(size=(5, 3, 4)))
    w = rng.uniform(0.5, 2.0, 5)  # (N,) weights for groups along axis 0 of a (5, 3) batch: shared by the 3 groups
    out = average_rotations(qq, weights=w, axis=0)
    for g in range(3):
        assert Q.angle_between(out[g], average_rotations(qq[:, g], weights=w))[()] < 1e-14


@pytest.mark.parametrize("method", METHODS)
def test_float32_quaternions_are_averaged_in_float64(method):
    rng = np.random.default_rng(14)
    q32 = Q.normalize(Q.identity(7) + 0.3 * rng.normal(size=(7, 4))).astype(np.float32)
    np.testing.assert_array_equal(average_rotations(q32, method=method),
                                  average_rotations(q32.astype(np.float64), method=method).astype(np.float32))


def test_weighted_robust_and_median_translations_follow_the_weights():
    # all the weight on the two points at x = 10: the weighted estimates sit there, the unweighted near 0
    t = np.array([[0.0, 0, 0], [0.0, 0, 0], [0.0, 0, 0], [10.0, 0, 0], [10.0, 0, 0]])
    p = Pose(Q.identity(5), t)
    w = [0.0, 0.0, 0.0, 1.0, 1.0]
    for method in ("median", "robust"):
        np.testing.assert_allclose(average_poses(p, weights=w, method=method).translation, [10.0, 0, 0], atol=1e-9)
        np.testing.assert_allclose(average_poses(p, method=method).translation, [0.0, 0, 0], atol=1e-9)


def test_large_groups_take_their_start_from_a_subsample():
    # more than 20,000 members: the median's start (and the robust scale) come from a strided subsample, the
    # answer from every member; the result is the same rotation as a direct iteration to the same tolerance
    rng = np.random.default_rng(15)
    n = 24_000
    truth = Q.from_axis_angle([0.0, 1.0, 0.0], 0.4)
    noise = Q.from_rotvec(rng.normal(scale=0.02, size=(n, 3)))
    q = Q.multiply(truth, noise)
    q[: n // 5] = Q.random(n // 5, rng)  # 20 % gross outliers
    for method in ("median", "robust"):
        m = average_rotations(q, method=method)
        assert Q.angle_between(m, truth)[()] < 2e-3, method


def _irls_1d(x, w, start, s, loss):
    """Independent 1-D M-estimate: IRLS with Huber or Cauchy weights at scale s."""
    m = start
    for _ in range(2000):
        r = np.abs(x - m)
        if loss == "huber":
            k = np.minimum(1.0, s / np.maximum(r, 1e-300))
        else:
            k = 1.0 / (1.0 + (r / s) ** 2)
        m_new = float(np.sum(w * k * x) / np.sum(w * k))
        if abs(m_new - m) < 1e-15:
            break
        m = m_new
    return m


@pytest.mark.parametrize("loss", ["huber", "cauchy"])
def test_robust_translations_match_an_independent_m_estimate(loss):
    # points on the x axis: the geometric median is the weighted median, and the M-estimate solves a 1-D equation
    x = np.array([0.0, 0.3, 0.5, 0.9, 1.4, 6.0, 7.5])
    w = np.array([3.0, 2.0, 1.5, 1.0, 0.5, 4.0, 2.5])  # weighted scale 0.9, unweighted 0.6: the weights matter
    p = Pose(Q.identity(len(x)), np.stack([x, 0 * x, 0 * x], -1))
    for s in (0.4, 2.0):
        got = average_poses(p, weights=w, method="robust", loss=loss, translation_scale=s).translation
        cum = np.cumsum(w[np.argsort(x)])  # the weighted (lower) median: where half the weight is reached
        med = float(np.sort(x)[np.searchsorted(cum, cum[-1] / 2)])
        want = _irls_1d(x, w, med, s, loss)
        np.testing.assert_allclose(got, [want, 0.0, 0.0], atol=1e-9)
    # the default scale: the weighted lower median of the distances from the weighted median
    d = np.abs(x - med)
    order = np.argsort(d)
    cum = np.cumsum(w[order])
    s0 = float(d[order][np.searchsorted(cum, cum[-1] / 2)])
    got = average_poses(p, weights=w, method="robust", loss=loss).translation
    np.testing.assert_allclose(got, [_irls_1d(x, w, med, s0, loss), 0.0, 0.0], atol=1e-9)


def test_single_group_translation_non_convergence_names_no_group():
    t = np.random.default_rng(3).normal(size=(5, 3))
    with pytest.raises(ConvergenceError) as err:
        average_poses(Pose(Q.identity(5), t), method="median", max_iter=1, tol=0.0)
    assert re.fullmatch(r"average_poses\(method='median'\): translation did not converge in 1 iterations: last step "
                        r"[\d.e+-]+ \(tol 0\)", str(err.value)), str(err.value)

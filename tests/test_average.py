"""Tests of posekit.average: average_rotations and average_poses.

Cross-checks against pycolmap.average_quaternions (COLMAP's Markley eigenvector method); invariances of every
method; known answers by symmetry and by the first-order optimality conditions; every error branch.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from posekit import quat as Q
from posekit.average import METHODS, average_poses, average_rotations
from posekit.errors import ConvergenceError, PosekitError
from posekit.pose import Pose

DEG = np.pi / 180
TOL = 1e-9  # agreement of two runs of an iterative method (each converged to 1e-12 rad)


def cloud(rng, n, sigma=0.3, centre=None, outliers=0):
    """n rotations scattered about ``centre`` (rotation vectors ~ N(0, sigma² I)), random signs and norms;
    the last ``outliers`` of them replaced by uniformly random rotations."""
    c = Q.random((), rng) if centre is None else centre
    q = Q.multiply(c, Q.from_rotvec(rng.normal(scale=sigma, size=(n, 3))))
    if outliers:
        q[n - outliers :] = Q.random(outliers, rng)
    return q * rng.choice([-1.0, 1.0], size=(n, 1)) * rng.uniform(0.5, 2.0, size=(n, 1))


def close(a, b, tol=TOL):
    return float(np.max(Q.angle_between(a, b))) <= tol


def rotvec_residuals(mean, q):
    return Q.to_rotvec(Q.multiply(Q.conjugate(mean), Q.canonical(q)))  # to_rotvec picks the nearer sign


# ---------------------------------------------------------------------------------------------- references
@pytest.mark.parametrize("method", ["markley", "chordal"])
def test_matches_pycolmap_weighted(method):
    import pycolmap

    rng = np.random.default_rng(0)
    for n, sigma in [(1, 0.1), (2, 0.5), (7, 0.8), (50, 0.2), (300, 1.0)]:
        q = cloud(rng, n, sigma)
        w = rng.uniform(0.05, 3.0, n)
        rots = [pycolmap.Rotation3d(np.asarray(x, dtype=np.float64)) for x in Q.to_xyzw(q)]
        ref = Q.from_xyzw(np.asarray(pycolmap.average_quaternions(rots, w.tolist()).quat))
        ours = average_rotations(q, w, method=method)
        assert close(ours, ref, 1e-10), (n, Q.angle_between(ours, ref))
        assert ours[0] >= 0 and abs(np.linalg.norm(ours) - 1) < 1e-14


def test_markley_equals_chordal_on_spread_data():
    rng = np.random.default_rng(1)
    q = cloud(rng, (400), sigma=1.2)
    assert close(average_rotations(q, method="markley"), average_rotations(q, method="chordal"), 1e-11)


# ---------------------------------------------------------------------------------------------- invariances
def _data(seed, n, method):
    rng = np.random.default_rng(seed)
    q = cloud(rng, n, sigma=0.4, outliers=n // 5 if method in ("median", "robust") else 0)
    w = rng.uniform(0.2, 2.0, n)
    return rng, q, w


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 40), method=st.sampled_from(METHODS))
def test_invariances(seed, n, method):
    rng, q, w = _data(seed, n, method)
    base = average_rotations(q, w, method=method)
    # sign of each input
    flips = rng.choice([-1.0, 1.0], size=(n, 1))
    assert close(average_rotations(q * flips, w, method=method), base)
    # left and right equivariance
    R = Q.random((), rng)
    assert close(average_rotations(Q.multiply(R, q), w, method=method), Q.multiply(R, base))
    assert close(average_rotations(Q.multiply(q, R), w, method=method), Q.multiply(base, R))
    # permutation of the members (with their weights)
    p = rng.permutation(n)
    assert close(average_rotations(q[p], w[p], method=method), base)
    # equal weights equal no weights
    assert close(average_rotations(q, np.full(n, 3.7), method=method), average_rotations(q, method=method))
    # the result is canonical and unit
    assert base[0] >= 0 and abs(np.linalg.norm(base) - 1) < 1e-13


@pytest.mark.parametrize("method", METHODS)
def test_single_input_returns_itself(method):
    rng = np.random.default_rng(2)
    q = Q.random((), rng)
    out, spread = average_rotations(-2.5 * q[None], method=method, return_spread=True)
    assert close(out, q, 1e-12)
    assert np.allclose(out, Q.canonical(q), atol=1e-12)
    assert spread < 1e-7


@pytest.mark.parametrize("method", METHODS)
def test_batched_axis_and_shared_weights(method):
    rng = np.random.default_rng(3)
    A, B, N = 3, 2, 9
    q = cloud(rng, A * B * N, sigma=0.3).reshape(A, N, B, 4)  # members along axis 1
    w = rng.uniform(0.5, 1.5, N)
    out, spread = average_rotations(q, w, method=method, axis=1, return_spread=True)
    assert out.shape == (A, B, 4) and spread.shape == (A, B)
    for a in range(A):
        for b in range(B):
            one, s1 = average_rotations(q[a, :, b], w, method=method, return_spread=True)
            assert close(out[a, b], one)
            assert abs(spread[a, b] - s1) < 1e-9
    # axis=-2 of the batch dims is the same axis
    assert close(average_rotations(q, w, method=method, axis=-2), out)
    # full-shape weights equal the shared (N,) weights
    wf = np.broadcast_to(w[None, :, None], (A, N, B))
    assert close(average_rotations(q, wf, method=method, axis=1), out)


def test_zero_weight_drops_member_and_float32():
    rng = np.random.default_rng(4)
    q = cloud(rng, 12, sigma=0.5)
    w = rng.uniform(0.5, 1.5, 12)
    w[[2, 7]] = 0.0
    keep = w > 0
    for m in METHODS:
        assert close(average_rotations(q, w, method=m), average_rotations(q[keep], w[keep], method=m))
    out = average_rotations(q.astype(np.float32))
    assert out.dtype == np.float32
    assert close(out.astype(np.float64), average_rotations(q), 1e-6)


def test_spread_is_rms_geodesic_deviation():
    rng = np.random.default_rng(5)
    q = cloud(rng, 40, sigma=0.4)
    w = rng.uniform(0.1, 1.0, 40)
    for m in METHODS:
        mean, spread = average_rotations(q, w, method=m, return_spread=True)
        ang = Q.angle_between(mean, q)
        assert abs(spread - np.sqrt(np.sum(w * ang**2) / w.sum())) < 1e-12


# ---------------------------------------------------------------------------------------------- known answers
@pytest.mark.parametrize("method", METHODS)
def test_symmetric_inputs_average_to_centre(method):
    rng = np.random.default_rng(6)
    c = Q.random((), rng)
    v = rng.normal(scale=0.5, size=(5, 3))
    q = Q.multiply(c, Q.from_rotvec(np.concatenate([v, -v])))  # pairs c exp(±v)
    w = np.tile(rng.uniform(0.5, 2.0, 5), 2)  # each pair shares its weight
    assert close(average_rotations(q, w, method=method), c, 1e-10)


def test_karcher_tangent_residuals_sum_to_zero():
    rng = np.random.default_rng(7)
    q = cloud(rng, 60, sigma=0.7)
    w = rng.uniform(0.1, 2.0, 60)
    mean = average_rotations(q, w, method="geodesic")
    v = rotvec_residuals(mean, q)
    assert np.linalg.norm(w @ v) / w.sum() < 1e-12
    # and the Markley mean (a different estimator) does not satisfy it
    vm = rotvec_residuals(average_rotations(q, w, method="markley"), q)
    assert np.linalg.norm(w @ vm) / w.sum() > 1e-5


def test_median_unit_residuals_sum_to_zero():
    rng = np.random.default_rng(8)
    q = cloud(rng, 61, sigma=0.5, outliers=10)
    w = rng.uniform(0.1, 2.0, 61)
    mean = average_rotations(q, w, method="median")
    v = rotvec_residuals(mean, q)
    u = v / np.linalg.norm(v, axis=1, keepdims=True)
    assert np.linalg.norm(w @ u) / w.sum() < 1e-10
    # the L1 cost is lower than at the geodesic mean
    geo = average_rotations(q, w, method="geodesic")
    assert np.sum(w * Q.angle_between(mean, q)) < np.sum(w * Q.angle_between(geo, q))


@pytest.mark.parametrize("loss", ["huber", "cauchy"])
def test_robust_is_a_stationary_point_of_its_loss(loss):
    rng = np.random.default_rng(9)
    q = cloud(rng, 80, sigma=0.05, outliers=20)
    s = 0.08
    mean = average_rotations(q, method="robust", loss=loss, scale=s)
    v = rotvec_residuals(mean, q)
    th = np.linalg.norm(v, axis=1)
    psi = np.where(th <= s, 1.0, s / th) if loss == "huber" else 1.0 / (1.0 + (th / s) ** 2)
    assert np.linalg.norm(psi @ v) < 1e-11


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_cauchy_leaves_a_flat_start_between_two_modes(seed):
    """Two members ~90° apart with nearly equal weights: the L1 median start sits midway, where the Cauchy cost
    (scale = half the gap) is flat, so IRLS alone crawled (hypothesis found a case that ran past max_iter); the
    doubled IRLS steps and damped Newton steps reach a minimum, a stationary point of the loss."""
    rng = np.random.default_rng(seed)
    a = Q.random((), rng)
    b = Q.multiply(a, Q.from_axis_angle(rng.normal(size=3), np.deg2rad(rng.uniform(70, 95))))
    q = np.stack([a, b])
    w = np.array([1.0, 1.0 + 1e-4 * rng.uniform(0.5, 1.5)])
    s = 0.5 * float(Q.angle_between(a, b))  # the default scale here: half the gap, an inflection point midway
    mean = average_rotations(q, w, method="robust", scale=s)
    v = rotvec_residuals(mean, q)
    psi = 1.0 / (1.0 + (np.linalg.norm(v, axis=1) / s) ** 2)
    assert np.linalg.norm((w * psi) @ v) < 1e-11
    assert Q.angle_between(mean, average_rotations(q, w, method="median")) > 0.05  # it left the flat start
    average_rotations(q, w, method="robust")  # the default scale converges too
    R = Q.random((), rng)
    assert close(average_rotations(Q.multiply(R, q), w, method="robust", scale=s), Q.multiply(R, mean))


def _outlier_set(rng, sigma_deg, cluster, n_in=140, n_out=60):
    """n_in inliers about c with sigma_deg per axis, n_out (30 %) outliers exactly 90° from c."""
    c = Q.random((), rng)
    inl = Q.multiply(c, Q.from_rotvec(rng.normal(scale=sigma_deg * DEG, size=(n_in, 3))))
    if cluster:  # one coherent wrong answer (e.g. a mis-identified marker), axes within ~2°
        axis = np.tile(rng.normal(size=3), (n_out, 1)) + rng.normal(scale=0.03, size=(n_out, 3))
    else:  # about random axes
        axis = rng.normal(size=(n_out, 3))
    out = Q.multiply(c, Q.from_axis_angle(axis, np.full(n_out, np.pi / 2)))
    q = np.concatenate([inl, out])[rng.permutation(n_in + n_out)]
    return q, average_rotations(inl)


@pytest.mark.parametrize("seed", [10, 11])
def test_thirty_percent_outliers_at_90_degrees(seed):
    rng = np.random.default_rng(seed)
    q, inlier_mean = _outlier_set(rng, 1.0, cluster=False)
    for m, kw in (("median", {}), ("robust", {}), ("robust", {"loss": "huber"})):
        err = Q.angle_between(average_rotations(q, method=m, **kw), inlier_mean)
        assert err < 0.5 * DEG, (m, kw, err / DEG)
    assert Q.angle_between(average_rotations(q, method="markley"), inlier_mean) > 1.0 * DEG
    assert Q.angle_between(average_rotations(q, method="geodesic"), inlier_mean) > 1.0 * DEG


def test_thirty_percent_coherent_outliers():
    """A coherent outlier cluster pulls the monotone estimators (L1, Huber) by about σ; Cauchy redescends."""
    rng = np.random.default_rng(12)
    q, inlier_mean = _outlier_set(rng, 1.0, cluster=True)
    assert Q.angle_between(average_rotations(q, method="robust", loss="cauchy"), inlier_mean) < 0.2 * DEG
    # Cauchy is the default; Huber and the L1 median are pulled by about the noise
    assert Q.angle_between(average_rotations(q, method="robust"), inlier_mean) < 0.2 * DEG
    assert Q.angle_between(average_rotations(q, method="robust", loss="huber"), inlier_mean) > 0.5 * DEG
    assert Q.angle_between(average_rotations(q, method="median"), inlier_mean) > 0.5 * DEG
    assert Q.angle_between(average_rotations(q, method="markley"), inlier_mean) > 10 * DEG
    q, inlier_mean = _outlier_set(rng, 0.25, cluster=True)
    for m in ("median", "robust"):
        assert Q.angle_between(average_rotations(q, method=m), inlier_mean) < 0.5 * DEG


# ---------------------------------------------------------------------------------------------- errors
def test_errors():
    rng = np.random.default_rng(11)
    q = cloud(rng, 5)
    with pytest.raises(PosekitError, match="empty input, nothing to average"):
        average_rotations(np.zeros((0, 4)))
    with pytest.raises(PosekitError, match=r"quats: expected a batch"):
        average_rotations(q[0])
    with pytest.raises(PosekitError, match=r"quats: expected quaternions"):
        average_rotations(q[:, :3])
    with pytest.raises(PosekitError, match=r"weights: expected shape \(5,\)"):
        average_rotations(q, np.ones(4))
    with pytest.raises(PosekitError, match=r"weights: must be non-negative; negative weight at index 2"):
        average_rotations(q, [1, 1, -1, 1, 1])
    with pytest.raises(PosekitError, match=r"weights: all 5 weights are zero"):
        average_rotations(q, np.zeros(5))
    with pytest.raises(PosekitError, match=r"weights: all 5 weights are zero in group \(1,\)"):
        average_rotations(np.stack([q, q], axis=1), np.array([[1, 0]] * 5), axis=0)
    with pytest.raises(PosekitError, match=r"weights: contains NaN"):
        average_rotations(q, [1, np.nan, 1, 1, 1])
    bad = q.copy()
    bad[3, 1] = np.nan
    with pytest.raises(PosekitError, match=r"quats: contains NaN or infinity at index 3"):
        average_rotations(bad)
    bad = np.stack([q, q], axis=1)  # (5, 2, 4), average over axis 0
    bad[4, 1] = 0.0
    with pytest.raises(
        PosekitError, match=r"quats: zero or unnormalisable quaternion \(norm 0\) at index \(4, 1\) is not a rotation"
    ):
        average_rotations(bad, method="median")
    with pytest.raises(PosekitError, match=r"method: unknown method 'mean'; expected one of 'markley'"):
        average_rotations(q, method="mean")
    with pytest.raises(PosekitError, match=r"loss: unknown loss 'l1'; expected one of 'huber', 'cauchy'"):
        average_rotations(q, method="robust", loss="l1")
    with pytest.raises(PosekitError, match=r"scale: must be positive"):
        average_rotations(q, method="robust", scale=-1.0)
    with pytest.raises(PosekitError, match=r"axis: 1 is out of range"):
        average_rotations(q, axis=1)
    with pytest.raises(PosekitError, match=r"axis: expected an integer"):
        average_rotations(q, axis=0.0)
    with pytest.raises(PosekitError, match=r"tol: expected a non-negative number"):
        average_rotations(q, method="geodesic", tol=-1)
    with pytest.raises(PosekitError, match=r"max_iter: expected a positive integer"):
        average_rotations(q, method="geodesic", max_iter=0)


@pytest.mark.parametrize("method", ["geodesic", "median", "robust"])
def test_convergence_error_reports_step(method):
    rng = np.random.default_rng(12)
    q = cloud(rng, 30, sigma=0.8, outliers=5)
    with pytest.raises(ConvergenceError, match=r"did not converge in 1 iterations: last step [0-9.e-]+ \(tol 1e-"):
        average_rotations(q, method=method, max_iter=1)
    with pytest.raises(ConvergenceError, match=r"for group \(1,\)"):
        qq = np.stack([average_rotations(q)[None].repeat(30, 0), q], axis=1)  # group 0 trivially converges
        average_rotations(qq, method=method, max_iter=1)


# ---------------------------------------------------------------------------------------------- poses
def _poses(rng, n, outliers=0):
    q = cloud(rng, n, sigma=0.3)
    t = rng.normal(size=3) + rng.normal(scale=0.1, size=(n, 3))
    if outliers:
        t[:outliers] += rng.normal(scale=20.0, size=(outliers, 3))
    return Pose(q, t)


def test_average_poses_translation_by_method():
    rng = np.random.default_rng(13)
    P = _poses(rng, 41)
    w = rng.uniform(0.2, 2.0, 41)
    mean = average_poses(P, w)  # markley
    assert np.allclose(mean.translation, w @ P.translation / w.sum(), atol=1e-14)
    assert close(mean.quat, average_rotations(P.quat, w))
    for m in ("chordal", "geodesic"):
        assert np.allclose(average_poses(P, w, method=m).translation, mean.translation, atol=1e-14)
    med = average_poses(P, w, method="median")
    r = P.translation - med.translation
    u = r / np.linalg.norm(r, axis=1, keepdims=True)
    assert np.linalg.norm(w @ u) / w.sum() < 1e-10  # geometric median (Weiszfeld optimality)
    assert close(med.quat, average_rotations(P.quat, w, method="median"))


def test_average_poses_robust_to_translation_outliers():
    rng = np.random.default_rng(14)
    P = _poses(rng, 100, outliers=30)
    inlier_centre = P.translation[30:].mean(axis=0)
    for m, tol in (("median", 0.05), ("robust", 0.05)):
        assert np.linalg.norm(average_poses(P, method=m).translation - inlier_centre) < tol
    assert np.linalg.norm(average_poses(P).translation - inlier_centre) > 1.0
    est = average_poses(P, method="robust", loss="cauchy", translation_scale=0.2)
    assert np.linalg.norm(est.translation - inlier_centre) < 0.05


@pytest.mark.parametrize("method", METHODS)
def test_average_poses_left_equivariant(method):
    rng = np.random.default_rng(15)
    P = _poses(rng, 25, outliers=4)
    G = Pose(Q.random((), rng), rng.normal(size=3))
    a = average_poses(
        Pose(np.broadcast_to(G.quat, (25, 4)), np.broadcast_to(G.translation, (25, 3))) @ P, method=method
    )
    b = G @ average_poses(P, method=method)
    assert a.allclose(b, atol=1e-9)


def test_average_poses_batched_and_spread():
    rng = np.random.default_rng(16)
    P = Pose(cloud(rng, 24, 0.2).reshape(4, 6, 4), rng.normal(size=(4, 6, 3)))
    out, spread = average_poses(P, method="median", axis=1, return_spread=True)
    assert out.shape == (4,) and spread.shape == (4,)
    for k in range(4):
        assert out[k].allclose(average_poses(P[k], method="median"), atol=1e-9)


def test_average_poses_errors():
    rng = np.random.default_rng(17)
    P = _poses(rng, 5)
    with pytest.raises(PosekitError, match="poses: expected a posekit.Pose"):
        average_poses(P.quat)
    with pytest.raises(PosekitError, match="unexpected keyword"):
        average_poses(P, method="robust", huber=1.0)
    with pytest.raises(PosekitError, match="translation_scale: must be positive"):
        average_poses(P, method="robust", translation_scale=0.0)
    with pytest.raises(PosekitError, match=r"weights: expected shape"):
        average_poses(P, np.ones(3))
    with pytest.raises(PosekitError, match=r"expected a batch"):
        average_poses(P[0])


def test_weighted_lower_median_helper():
    from posekit.average import _wmedian

    rng = np.random.default_rng(19)
    for trial in range(60):
        n = int(rng.integers(1, 6000))
        x = rng.integers(0, 7, n).astype(float) if trial % 3 == 0 else rng.random(n) ** 4
        w = rng.random(n) * (rng.random(n) > 0.3)
        w[0] += 0.1
        order = np.argsort(x, kind="stable")
        for ww in (w, None):
            cw = np.cumsum((np.ones(n) if ww is None else ww)[order])
            expect = x[order][np.argmax(cw >= 0.5 * cw[-1] * (1 - 1e-12))]
            got = _wmedian(x[None].copy(), None if ww is None else ww[None].copy())
            assert got[0] == expect, (trial, n)


def test_large_groups_start_from_a_subsample_but_use_every_member():
    # > 20,000 members: the robust start/scale and the median's start come from a strided subsample;
    # the result must still be the optimum over all members (its optimality condition holds on the full set)
    rng = np.random.default_rng(4242)
    n = 50_000
    truth = Q.random((), rng)
    q = Q.multiply(truth, Q.from_rotvec(rng.normal(scale=0.01, size=(n, 3))))
    q[: int(0.3 * n)] = Q.multiply(truth, Q.from_axis_angle(rng.normal(size=(int(0.3 * n), 3)), np.pi / 2))
    for method in ("median", "robust"):
        mean = average_rotations(q, method=method)
        assert np.rad2deg(Q.angle_between(mean, truth)) < 0.5
    med = average_rotations(q, method="median")
    # L1 optimality: the sum of unit tangent residuals vanishes at the median
    r = Q.to_rotvec(Q.multiply(Q.conjugate(med), q))
    u = r / np.linalg.norm(r, axis=1, keepdims=True)
    assert np.linalg.norm(u.sum(axis=0)) / n < 1e-6


def test_median_on_a_member_is_found_when_newton_steps_keep_failing():
    # found by hypothesis (test_invariances, seed 844, n 4): Newton steps alternately rejected near a median
    # that sits exactly on a member; the vertex test now runs after each rejection instead of crawling
    _, q, _ = _data(844, 4, "median")
    m = average_rotations(q, method="median", max_iter=30)
    assert Q.angle_between(m, q[0]) < 1e-12


def test_branch_free_log1p_of_the_cauchy_pass_is_within_2_ulp():
    from posekit._average_kernels import log1p_pos

    rng = np.random.default_rng(70)
    t = np.concatenate([
        np.geomspace(1e-300, 1.7e308, 20001), 10.0 ** rng.uniform(-20, 40, 20000),
        [0.0, np.sqrt(2) - 1, np.nextafter(np.sqrt(2) - 1, 1), 1.0, 3.0, 2.0**64 - 1, 2.0**64, 2.0**128],
        [np.finfo(float).max],
    ])
    got = np.array([log1p_pos(float(x)) for x in t])
    want = np.log1p(t)
    rel = np.abs(got - want) / np.maximum(want, np.finfo(float).tiny)
    assert rel.max() <= 2 * np.finfo(float).eps, (rel.max(), t[np.argmax(rel)])
    assert log1p_pos(0.0) == 0.0 and log1p_pos(float("inf")) == float("inf")


@pytest.mark.parametrize(("seed", "method"), [(728, "median"), (1165, "median"), (690, "robust"), (1764, "robust")])
def test_translation_average_converges_near_a_member_and_between_two(seed, method):
    """Cases a sweep found: a geometric median just off a member (Newton jumped across it back and forth) and
    two members with a Cauchy cost flat between them; the result is a stationary point of the cost."""
    rng = np.random.default_rng(seed)
    n = 2 + seed % 6
    q = Q.random(n, rng)
    t = rng.normal(size=(n, 3)) * rng.uniform(0.01, 10)
    w = rng.uniform(0.5, 1.5, n) if seed % 2 else np.ones(n)
    if method == "median":
        c = average_poses(Pose(q, t), w, method=method).translation
        v = t - c
        r = np.linalg.norm(v, axis=1)
        assert r.min() > 0  # not on a member in these cases: the gradient must vanish
        assert np.linalg.norm((w / r) @ v) < 1e-9 * np.sum(w)
    else:  # two members, the default scale half their distance: the cost is flat at the midpoint start
        c = average_poses(Pose(q, t), w, method=method).translation  # ran past max_iter before
        d = float(np.linalg.norm(t[0] - t[1]))
        assert np.linalg.norm(t - c, axis=1).max() <= d * (1 + 1e-9)  # on the segment's side of both members

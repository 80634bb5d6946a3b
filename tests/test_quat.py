"""Invariants of posekit.quat: group axioms, round trips up to sign, known answers, batching, validation."""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from posekit import quat as Q
from posekit.errors import PosekitError

SHAPES = [(), (7,), (3, 5)]
SEQS = ["".join(s) for s in itertools.product("xyz", repeat=3) if s[0] != s[1] and s[1] != s[2]]
ALL_SEQS = SEQS + [s.upper() for s in SEQS]


def rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


ELEMENTARY = {"x": rot_x, "y": rot_y, "z": rot_z}


def same_rotation(a, b, atol=1e-12):
    return np.all(Q.angle_between(a, b) <= atol)


# ------------------------------------------------------------------------------------------------ Hamilton
def test_hamilton_units():
    one, i, j, k = np.eye(4)
    minus_one = -one
    assert np.array_equal(Q.multiply(i, i), minus_one)
    assert np.array_equal(Q.multiply(j, j), minus_one)
    assert np.array_equal(Q.multiply(k, k), minus_one)
    assert np.array_equal(Q.multiply(Q.multiply(i, j), k), minus_one)
    assert np.array_equal(Q.multiply(i, j), k)  # ij = k (Hamilton, not JPL)
    assert np.array_equal(Q.multiply(j, i), -k)


def test_multiply_matches_matrix_product_and_order():
    rng = np.random.default_rng(1)
    a, b = Q.random(1000, rng), Q.random(1000, rng)
    np.testing.assert_allclose(Q.to_matrix(Q.multiply(a, b)), Q.to_matrix(a) @ Q.to_matrix(b), atol=1e-14)
    v = rng.normal(size=(1000, 3))
    # "apply b, then a"
    np.testing.assert_allclose(Q.rotate(Q.multiply(a, b), v), Q.rotate(a, Q.rotate(b, v)), atol=1e-13)


def test_rotate_is_sandwich_product_and_matrix():
    rng = np.random.default_rng(2)
    q = Q.random(500, rng)
    v = rng.normal(size=(500, 3))
    pure = np.concatenate([np.zeros((500, 1)), v], axis=1)
    sandwich = Q.multiply(Q.multiply(q, pure), Q.conjugate(q))
    np.testing.assert_allclose(Q.rotate(q, v), sandwich[:, 1:], atol=1e-14)
    np.testing.assert_allclose(sandwich[:, 0], 0, atol=1e-14)
    np.testing.assert_allclose(Q.rotate(q, v), np.einsum("nij,nj->ni", Q.to_matrix(q), v), atol=1e-14)


def test_rotate_known_answer_active():
    q = Q.from_axis_angle([0, 0, 1], np.pi / 2)
    np.testing.assert_allclose(Q.rotate(q, [1.0, 0, 0]), [0, 1, 0], atol=1e-15)


def test_non_unit_quaternions_are_normalised_for_rotations():
    rng = np.random.default_rng(3)
    q = Q.random(100, rng)
    s = rng.uniform(0.1, 10, size=(100, 1))
    v = rng.normal(size=(100, 3))
    np.testing.assert_allclose(Q.rotate(q * s, v), Q.rotate(q, v), atol=1e-13)
    np.testing.assert_allclose(Q.to_matrix(q * s), Q.to_matrix(q), atol=1e-14)
    np.testing.assert_allclose(Q.angle_between(q * s, q), 0, atol=1e-7)


# ------------------------------------------------------------------------------------------------ batching
@pytest.mark.parametrize("shape", SHAPES)
def test_every_function_batches(shape):
    rng = np.random.default_rng(4)
    q = Q.random(shape, rng)
    r = Q.random(shape, rng)
    v = rng.normal(size=shape + (3,))
    assert Q.multiply(q, r).shape == shape + (4,)
    assert Q.conjugate(q).shape == shape + (4,)
    assert Q.inverse(q).shape == shape + (4,)
    assert Q.norm(q).shape == shape
    assert Q.normalize(q).shape == shape + (4,)
    assert Q.dot(q, r).shape == shape
    assert Q.exp(q).shape == shape + (4,)
    assert Q.log(q).shape == shape + (4,)
    assert Q.power(q, 0.3).shape == shape + (4,)
    assert Q.rotate(q, v).shape == shape + (3,)
    assert Q.angle(q).shape == shape
    assert Q.angle_between(q, r).shape == shape
    assert Q.to_xyzw(q).shape == shape + (4,)
    assert Q.from_xyzw(q).shape == shape + (4,)
    assert Q.canonical(q).shape == shape + (4,)
    assert Q.to_matrix(q).shape == shape + (3, 3)
    assert Q.from_matrix(Q.to_matrix(q)).shape == shape + (4,)
    assert Q.to_rotvec(q).shape == shape + (3,)
    assert Q.from_rotvec(v).shape == shape + (4,)
    axis, ang = Q.to_axis_angle(q)
    assert axis.shape == shape + (3,) and ang.shape == shape
    assert Q.from_axis_angle(axis, ang).shape == shape + (4,)
    assert Q.to_euler(q, "xyz").shape == shape + (3,)
    assert Q.from_euler("ZYX", v).shape == shape + (4,)
    if shape:
        assert Q.unwrap(q).shape == shape + (4,)


def test_broadcasting_like_ufuncs():
    rng = np.random.default_rng(5)
    a = Q.random((4, 1), rng)
    b = Q.random((1, 6), rng)
    ab = Q.multiply(a, b)
    assert ab.shape == (4, 6, 4)
    np.testing.assert_array_equal(ab[2, 3], Q.multiply(a[2, 0], b[0, 3]))
    one = Q.random((), rng)
    v = rng.normal(size=(10, 3))
    np.testing.assert_allclose(Q.rotate(one, v), v @ Q.to_matrix(one).T, atol=1e-14)
    np.testing.assert_allclose(Q.power(a, np.array([0.0, 1.0])), np.stack([Q.identity((4,)), a[:, 0]], 1), atol=1e-15)


def test_float32_in_float32_out_and_ints_become_float64():
    rng = np.random.default_rng(6)
    q = Q.random(10, rng).astype(np.float32)
    v = rng.normal(size=(10, 3)).astype(np.float32)
    for out in [Q.multiply(q, q), Q.rotate(q, v), Q.to_matrix(q), Q.normalize(q), Q.angle(q), Q.to_rotvec(q),
                Q.from_rotvec(v), Q.from_matrix(Q.to_matrix(q)), Q.angle_between(q, q), Q.log(q), Q.exp(q)]:
        assert out.dtype == np.float32
    assert Q.multiply(q, q.astype(np.float64)).dtype == np.float64
    assert Q.multiply([1, 0, 0, 0], [0, 1, 0, 0]).dtype == np.float64
    np.testing.assert_allclose(Q.to_matrix(q), Q.to_matrix(q.astype(np.float64)), atol=1e-6)


# ------------------------------------------------------------------------------------------------ conversions
def adversarial_quats(rng):
    axes = np.concatenate([np.eye(3), rng.normal(size=(20, 3))])
    out = [Q.identity()]
    for ang in [np.pi, 1e-8, 1e-12, np.pi - 1e-9, 0.5]:
        out.append(Q.from_axis_angle(axes, np.full(len(axes), ang)))
    q = np.concatenate([np.atleast_2d(x) for x in out])
    return np.concatenate([q, -q])


def test_to_matrix_orthonormal_and_from_matrix_round_trip():
    rng = np.random.default_rng(7)
    q = np.concatenate([Q.random(10000, rng), adversarial_quats(rng)])
    R = Q.to_matrix(q)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1, atol=1e-12)
    back = Q.from_matrix(R)
    assert np.all(back[:, 0] >= 0)
    # equal up to sign, to 1e-12
    err = np.minimum(np.abs(back - q).max(axis=1), np.abs(back + q).max(axis=1))
    assert err.max() < 1e-12
    np.testing.assert_allclose(Q.to_matrix(back), R, atol=1e-12)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_from_matrix_exactly_180_degrees(axis):
    R = -np.eye(3)
    R[axis, axis] = 1.0
    q = Q.from_matrix(R)
    expected = np.zeros(4)
    expected[1 + axis] = 1.0
    np.testing.assert_allclose(np.abs(q), expected, atol=1e-16)


def test_from_matrix_projects_slightly_non_orthonormal():
    rng = np.random.default_rng(8)
    q = Q.random(200, rng)
    R = Q.to_matrix(q)
    noisy = R + rng.normal(scale=1e-6, size=R.shape)
    out = Q.from_matrix(noisy)
    # the nearest rotation (polar factor via SVD) is what it returns
    U, _, Vt = np.linalg.svd(noisy)
    nearest = U @ Vt
    np.testing.assert_allclose(Q.to_matrix(out), nearest, atol=1e-12)
    assert Q.angle_between(out, q).max() < 1e-5


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.diag([1.0, 1.0, -1.0]), "det = -1"),
        (2 * np.eye(3), "not a rotation matrix"),
        (np.ones((3, 3)), "not a rotation matrix"),
        (np.full((3, 3), np.nan), "NaN"),
    ],
)
def test_from_matrix_rejects_non_rotations(bad, match):
    batch = np.stack([np.eye(3), bad])
    with pytest.raises(PosekitError, match=match):
        Q.from_matrix(batch)
    with pytest.raises(ValueError, match="index 1"):
        Q.from_matrix(batch)


def test_rotvec_round_trip_and_tiny_angles():
    rng = np.random.default_rng(9)
    axis = rng.normal(size=(1000, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    ang = np.concatenate([rng.uniform(0, np.pi, 994), [0.0, 1e-15, 1e-12, 1e-8, 1e-4, np.pi]])
    rv = axis * ang[:, None]
    q = Q.from_rotvec(rv)
    np.testing.assert_allclose(Q.norm(q), 1, atol=1e-15)
    back = Q.to_rotvec(q)
    np.testing.assert_allclose(back[:-1], rv[:-1], rtol=1e-13, atol=1e-15)
    # at exactly pi the sign of the axis is free
    assert min(np.abs(back[-1] - rv[-1]).max(), np.abs(back[-1] + rv[-1]).max()) < 1e-14
    # relative accuracy kept at tiny angles
    tiny = Q.to_rotvec(Q.from_rotvec([1e-12, 2e-12, -3e-12]))
    np.testing.assert_allclose(tiny, [1e-12, 2e-12, -3e-12], rtol=1e-15)


def test_to_rotvec_uses_the_short_way_round():
    rng = np.random.default_rng(10)
    q = Q.random(1000, rng)
    rv = Q.to_rotvec(q)
    assert np.linalg.norm(rv, axis=1).max() <= np.pi + 1e-15
    np.testing.assert_allclose(Q.to_rotvec(-q), rv, atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(rv, axis=1), Q.angle(q), atol=1e-14)


def test_axis_angle_known_answers():
    q = Q.from_axis_angle([0, 0, 2.0], 90.0, degrees=True)
    np.testing.assert_allclose(q, [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-15)
    axis, ang = Q.to_axis_angle(q, degrees=True)
    np.testing.assert_allclose(axis, [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(ang, 90.0, atol=1e-12)
    axis, ang = Q.to_axis_angle(Q.identity())
    np.testing.assert_array_equal(axis, [1, 0, 0])
    assert ang == 0


def test_exp_log_power():
    rng = np.random.default_rng(11)
    q = Q.random(1000, rng)
    np.testing.assert_allclose(Q.exp(Q.log(q)), q, atol=1e-14)
    gen = rng.normal(size=(1000, 4))
    np.testing.assert_allclose(Q.log(Q.exp(gen * 0.3)), gen * 0.3, atol=1e-13)
    half = Q.power(q, 0.5)
    np.testing.assert_allclose(Q.multiply(half, half), q, atol=1e-14)
    np.testing.assert_allclose(Q.power(q, 1.0), q, atol=1e-14)
    np.testing.assert_allclose(Q.power(q, 0.0), Q.identity((1000,)), atol=1e-15)
    # power of a canonical unit quaternion scales its rotation vector
    c = Q.canonical(q)
    np.testing.assert_allclose(Q.to_rotvec(Q.power(c, 0.3)), 0.3 * Q.to_rotvec(c), atol=1e-13)
    # log of a unit quaternion is pure with vector theta/2 * axis
    lg = Q.log(c)
    np.testing.assert_allclose(lg[:, 0], 0, atol=1e-15)
    np.testing.assert_allclose(2 * lg[:, 1:], Q.to_rotvec(c), atol=1e-14)
    # non-unit quaternions: log of a scaled quaternion shifts the real part by ln(s)
    np.testing.assert_allclose(Q.log(3 * q)[:, 0], np.log(3), atol=1e-14)


def test_inverse_and_conjugate():
    rng = np.random.default_rng(12)
    q = rng.normal(size=(100, 4))
    np.testing.assert_allclose(Q.multiply(q, Q.inverse(q)), Q.identity((100,)), atol=1e-14)
    u = Q.normalize(q)
    np.testing.assert_allclose(Q.inverse(u), Q.conjugate(u), atol=1e-15)


def test_angle_between_accurate_for_tiny_angles_and_sign_free():
    rng = np.random.default_rng(13)
    q = Q.random(1000, rng)
    for ang in [1e-12, 1e-8, 1e-4, 1.0, 3.0, np.pi]:
        axis = rng.normal(size=(1000, 3))
        d = Q.from_axis_angle(axis, np.full(1000, ang))
        r = Q.multiply(q, d)
        np.testing.assert_allclose(Q.angle_between(q, r), ang, rtol=1e-9 if ang < np.pi else 0, atol=1e-15 + 1e-9 * ang)
        np.testing.assert_allclose(Q.angle_between(q, -r), Q.angle_between(q, r), atol=1e-15)
        np.testing.assert_allclose(Q.angle_between(r, q), Q.angle_between(q, r), atol=1e-15)
    assert Q.angle_between(q, q).max() < 1e-15  # rounding only (FMA contraction may leave ~1e-17)


def test_angle_in_range():
    rng = np.random.default_rng(14)
    q = Q.random(10000, rng)
    a = Q.angle(q)
    assert a.min() >= 0 and a.max() <= np.pi
    np.testing.assert_allclose(a, 2 * np.arccos(np.clip(np.abs(q[:, 0]), 0, 1)), atol=1e-7)


# ------------------------------------------------------------------------------------------------ conventions
def test_xyzw_round_trip_and_order():
    q = np.array([0.1, 0.2, 0.3, 0.4])
    np.testing.assert_array_equal(Q.to_xyzw(q), [0.2, 0.3, 0.4, 0.1])
    np.testing.assert_array_equal(Q.from_xyzw(Q.to_xyzw(q)), q)


def test_canonical_is_unique_per_rotation():
    rng = np.random.default_rng(15)
    q = np.concatenate([Q.random(100, rng), [[0, 1, 0, 0], [0, -1, 0, 0], [0, 0, -1, 0], [0, 0, 0, -1]]])
    c = Q.canonical(q)
    np.testing.assert_array_equal(c, Q.canonical(-q))
    assert np.all(c[:, 0] >= 0)
    np.testing.assert_array_equal(c[-4:], [[0, 1, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])


def test_unwrap_makes_neighbours_share_a_hemisphere():
    rng = np.random.default_rng(16)
    smooth = Q.from_rotvec(np.cumsum(rng.normal(scale=0.05, size=(500, 3)), axis=0))
    signs = rng.choice([-1.0, 1.0], size=(500, 1))
    u = Q.unwrap(smooth * signs)
    assert np.all(np.sum(u[1:] * u[:-1], axis=1) >= 0)
    np.testing.assert_array_equal(u[0], smooth[0] * signs[0])
    assert same_rotation(u, smooth)
    # along another axis of a batch
    batch = np.stack([smooth * signs, -smooth], axis=0)  # (2, 500, 4)
    ub = Q.unwrap(batch, axis=1)
    assert np.all(np.sum(ub[:, 1:] * ub[:, :-1], axis=-1) >= 0)
    np.testing.assert_array_equal(Q.unwrap(-smooth[:1]), -smooth[:1])  # a one-element sequence is kept
    assert Q.unwrap(np.zeros((0, 4))).shape == (0, 4)
    ut = Q.unwrap(np.swapaxes(batch, 0, 1), axis=0)
    np.testing.assert_array_equal(np.swapaxes(ut, 0, 1), ub)


# ------------------------------------------------------------------------------------------------ Euler
@pytest.mark.parametrize("seq", ALL_SEQS)
def test_euler_matches_elementary_matrix_products(seq):
    rng = np.random.default_rng(17)
    ang = rng.uniform(-np.pi, np.pi, size=(50, 3))
    q = Q.from_euler(seq, ang)
    low = seq.lower()
    for a, qq in zip(ang, q):
        mats = [ELEMENTARY[low[k]](a[k]) for k in range(3)]
        expected = mats[2] @ mats[1] @ mats[0] if seq.islower() else mats[0] @ mats[1] @ mats[2]
        np.testing.assert_allclose(Q.to_matrix(qq), expected, atol=1e-14)


@pytest.mark.parametrize("seq", ALL_SEQS)
def test_euler_round_trip_away_from_gimbal_lock(seq):
    rng = np.random.default_rng(18)
    ang = rng.uniform(-np.pi, np.pi, size=(500, 3))
    if seq[0].lower() == seq[2].lower():
        ang[:, 1] = rng.uniform(0.01, np.pi - 0.01, 500)
    else:
        ang[:, 1] = rng.uniform(-np.pi / 2 + 0.01, np.pi / 2 - 0.01, 500)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        back = Q.to_euler(Q.from_euler(seq, ang), seq)
    np.testing.assert_allclose(back, ang, atol=1e-12)
    np.testing.assert_allclose(Q.to_euler(Q.from_euler(seq, np.rad2deg(ang), degrees=True), seq, degrees=True),
                               np.rad2deg(ang), atol=1e-10)


@pytest.mark.parametrize("seq", ["xyz", "ZYX", "zxz", "YXY"])
def test_euler_gimbal_lock_warns_and_stays_exact(seq):
    proper = seq[0].lower() == seq[2].lower()
    for mid in ([0.0, np.pi] if proper else [np.pi / 2, -np.pi / 2]):
        q = Q.from_euler(seq, [0.4, mid, -0.3])
        with pytest.warns(Q.GimbalLockWarning, match="gimbal lock"):
            ang = Q.to_euler(q, seq)
        assert ang[2] == 0 if seq.islower() else ang[0] == 0
        assert Q.angle_between(Q.from_euler(seq, ang), q) < 1e-12


def test_euler_rejects_bad_sequences():
    for bad, match in [("xxy", "consecutive"), ("xYz", "lowercase"), ("abc", "x, y or z"), ("xy", "three")]:
        with pytest.raises(PosekitError, match=match):
            Q.from_euler(bad, [0, 0, 0])
        with pytest.raises(PosekitError, match=match):
            Q.to_euler(Q.identity(), bad)


# ------------------------------------------------------------------------------------------------ random
def test_random_is_uniform_and_seeded():
    a = Q.random(200000, np.random.default_rng(19))
    np.testing.assert_array_equal(a, Q.random(200000, 19))
    np.testing.assert_allclose(Q.norm(a), 1, atol=1e-15)
    # E[q q^T] = I / 4 for the uniform (Haar) distribution on S^3
    np.testing.assert_allclose(a.T @ a / len(a), np.eye(4) / 4, atol=5e-3)
    # rotation angle distribution: P(theta <= x) = (x - sin x) / pi
    ang = np.sort(Q.angle(a))
    cdf = (ang - np.sin(ang)) / np.pi
    ks = np.max(np.abs(cdf - np.arange(1, len(a) + 1) / len(a)))
    assert ks < 0.005


# ------------------------------------------------------------------------------------------------ validation
def test_wrong_last_dimension():
    for fn in [Q.normalize, Q.to_matrix, Q.to_rotvec, Q.angle, Q.log, Q.canonical, Q.conjugate]:
        with pytest.raises(PosekitError, match=r"shape \(\.\.\., 4\), got shape \(2, 3\)"):
            fn(np.ones((2, 3)))
    with pytest.raises(PosekitError, match=r"v: expected 3-vectors"):
        Q.rotate(Q.identity(), [1, 2])
    with pytest.raises(PosekitError, match=r"R: expected matrices of shape \(\.\.\., 3, 3\)"):
        Q.from_matrix(np.eye(4))


def test_zero_quaternion_is_an_error_where_a_rotation_is_needed():
    q = np.array([[1.0, 0, 0, 0], [0, 0, 0, 0]])
    for fn in [Q.normalize, Q.to_matrix, Q.to_rotvec, Q.angle, Q.log, Q.inverse, lambda x: Q.rotate(x, [1, 0, 0]),
               lambda x: Q.angle_between(x, x), lambda x: Q.power(x, 0.5), lambda x: Q.to_euler(x, "xyz")]:
        with pytest.raises(PosekitError, match=r"norm 0 at index 1 is not a rotation"):
            fn(q)
    # algebra on a zero quaternion is fine
    np.testing.assert_array_equal(Q.multiply(q, q)[1], 0)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_input_is_an_error(bad):
    q = Q.identity((2, 3))
    q[1, 2, 1] = bad
    for fn in [Q.normalize, Q.to_matrix, Q.to_rotvec, Q.angle, Q.exp, Q.log, Q.canonical, Q.norm, Q.conjugate,
               lambda x: Q.multiply(x, x), lambda x: Q.multiply(Q.identity(), x), lambda x: Q.rotate(x, [1, 0, 0]),
               lambda x: Q.angle_between(Q.identity(), x), lambda x: Q.unwrap(x, axis=1)]:
        with pytest.raises(PosekitError, match=r"NaN or infinity at index \(1, 2\)"):
            fn(q)
    v = np.zeros((4, 3))
    v[3, 0] = bad
    with pytest.raises(PosekitError, match=r"rotvec: contains NaN or infinity at index 3"):
        Q.from_rotvec(v)
    with pytest.raises(PosekitError, match=r"v: contains NaN or infinity"):
        Q.rotate(Q.identity(), v)
    with pytest.raises(PosekitError, match="t: contains NaN"):
        Q.power(Q.identity((4,)), v[:, 0])


def test_other_bad_inputs():
    with pytest.raises(PosekitError, match="axis: zero-length axis at index 1"):
        Q.from_axis_angle([[1, 0, 0], [0, 0, 0]], [0.1, 0.2])
    with pytest.raises(PosekitError, match="do not broadcast"):
        Q.multiply(Q.identity(3), Q.identity(4))
    with pytest.raises(PosekitError, match="expected real numbers"):
        Q.normalize(np.array(["a", "b", "c", "d"]))
    with pytest.raises(PosekitError, match="unwrap needs a sequence"):
        Q.unwrap(Q.identity())


def test_overflowing_sum_is_not_a_false_error():
    big = np.array([1e308, 1e308, 0.0, 0.0])
    out = Q.multiply(big * 1e-300, big * 1e-300)
    assert np.isfinite(out).all()
    # finite inputs whose sum overflows are still accepted (the kernel's quick check is rechecked)
    assert np.isfinite(Q.multiply([1e308, 1e308, 0, 0], [1e-308, 0, 0, 0])).all()


# ------------------------------------------------------------------------------------------------ hypothesis
finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
quat_st = st.tuples(finite, finite, finite, finite).filter(lambda t: sum(x * x for x in t) > 1e-6)


@settings(max_examples=200, deadline=None)
@given(quat_st, quat_st, quat_st)
def test_multiply_associative(a, b, c):
    a, b, c = np.array(a), np.array(b), np.array(c)
    np.testing.assert_allclose(Q.multiply(Q.multiply(a, b), c), Q.multiply(a, Q.multiply(b, c)), atol=1e-14)


@settings(max_examples=200, deadline=None)
@given(quat_st)
def test_matrix_round_trip_property(q):
    R = Q.to_matrix(np.array(q))
    np.testing.assert_allclose(Q.to_matrix(Q.from_matrix(R)), R, atol=1e-13)


@settings(max_examples=200, deadline=None)
@given(quat_st, st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)))
def test_rotate_preserves_norm(q, v):
    v = np.array(v)
    np.testing.assert_allclose(np.linalg.norm(Q.rotate(np.array(q), v)), np.linalg.norm(v), rtol=1e-13, atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(st.sampled_from(ALL_SEQS), st.floats(-3.1, 3.1), st.floats(-1.5, 1.5), st.floats(-3.1, 3.1))
def test_euler_round_trip_property(seq, a, b, c):
    if seq[0].lower() == seq[2].lower():
        b = abs(b) + 0.05
    ang = np.array([a, b, c])
    np.testing.assert_allclose(Q.to_euler(Q.from_euler(seq, ang), seq), ang, atol=1e-10)


# ---------------------------------------------------------------------------------------------- gaps (issue 17)
@pytest.mark.parametrize("seq", ["xyz", "ZYX", "zxz", "YXY"])
def test_euler_just_outside_the_gimbal_lock_band_keeps_all_three_angles(seq):
    """1e-6 and 1e-4 rad from the lock (the band is 1e-7 rad) nothing is locked: the given angles come back, each
    outer one to about 1e-16 / distance, with no warning; 5e-8 rad from it the lock applies."""
    proper = seq[0].lower() == seq[2].lower()
    locks = [0.0, np.pi] if proper else [np.pi / 2, -np.pi / 2]
    for lock in locks:
        inward = 1.0 if lock in (0.0, -np.pi / 2) else -1.0
        for dist in (1e-6, 1e-4):
            ang = np.array([0.4, lock + inward * dist, -0.3])
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                back = Q.to_euler(Q.from_euler(seq, ang), seq)
            np.testing.assert_allclose(back, ang, atol=1e-8)
        with pytest.warns(Q.GimbalLockWarning, match="gimbal lock"):
            back = Q.to_euler(Q.from_euler(seq, [0.4, lock + inward * 5e-8, -0.3]), seq)
        assert back[2] == 0 if seq.islower() else back[0] == 0


def test_from_matrix_tolerance_boundary():
    """A rotation scaled by (1 + d) has max |RᵀR − I| = (1 + d)² − 1: d = 2e-4 (4e-4 < 1e-3) is projected back to
    the rotation itself (its polar factor), d = 1e-3 and 1e-2 (2e-3, 2e-2 > 1e-3) raise; a wider tolerance
    accepts them."""
    rng = np.random.default_rng(171)
    q = Q.canonical(Q.random(20, rng))
    R = Q.to_matrix(q)
    back = Q.from_matrix(R * (1 + 2e-4))
    assert Q.angle_between(back, q).max() < 1e-12
    for d, err in ((1e-3, "0.002"), (1e-2, "0.0201")):
        with pytest.raises(PosekitError, match=rf"R: not a rotation matrix at index 0: max \|RᵀR − I\| = {err}"):
            Q.from_matrix(R * (1 + d))
        assert Q.angle_between(Q.from_matrix(R * (1 + d), orthonormal_tol=0.05), q).max() < 1e-12
    with pytest.raises(PosekitError, match="tolerance 0.01"):
        Q.from_matrix(R * 1.01, orthonormal_tol=0.01)


def test_log_of_a_negative_real_quaternion():
    """−s (s > 0) is a rotation by 2π: log is (ln s, π, 0, 0) (the x axis, as documented), and exp undoes it."""
    for s in (1.0, 2.0, 0.25):
        lg = Q.log(np.array([-s, 0.0, 0.0, 0.0]))
        np.testing.assert_allclose(lg, [np.log(s), np.pi, 0.0, 0.0], atol=1e-15)
        np.testing.assert_allclose(Q.exp(lg), [-s, 0.0, 0.0, 0.0], atol=1e-15)
    # the vector part's own direction is kept however small it is (here 1e-200 along y)
    np.testing.assert_allclose(Q.log(np.array([-1.0, 0.0, 1e-200, 0.0])), [0.0, 0.0, np.pi, 0.0], atol=1e-15)


def test_from_matrix_on_threads_equals_the_serial_pass():
    """Large batches run on numba's threads: the same quaternions bit for bit and the same counts of bad and
    inexact matrices as the one-thread pass, and the API picks that path from the batch size on."""
    from posekit import _kernels as K
    from posekit import quat as Q

    rng = np.random.default_rng(303)
    n = Q._THREADS_MIN + 17
    q = rng.normal(size=(n, 4))
    R = Q.to_matrix(q / np.linalg.norm(q, axis=1, keepdims=True))
    R[5] *= 1.0 + 1e-9  # inexact: projected in the second pass
    R[7] = -R[7]  # a reflection: bad
    flat = np.ascontiguousarray(R.reshape(-1))
    a, b = np.empty(4 * n), np.empty(4 * n)
    assert K.from_matrix(flat, a, 1e-3, 1e-13) == K.from_matrix_threads(flat, b, 1e-3, 1e-13) == (1, 1)
    np.testing.assert_array_equal(a, b)
    R[7] = -R[7]
    out = Q.from_matrix(R)
    np.testing.assert_allclose(Q.to_matrix(out[:100]), R[:100] / np.cbrt(np.linalg.det(R[:100]))[:, None, None],
                               atol=1e-12)
    with pytest.raises(PosekitError, match=r"R: not a rotation matrix"):
        Q.from_matrix(np.concatenate([R, -R[:1]]))

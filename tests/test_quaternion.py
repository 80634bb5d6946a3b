"""posekit.Quaternion: the algebra's laws (hypothesis), known answers derived by hand, agreement with posekit.quat
on random batches, numpy behaviour, validation, and every quaternion-taking entry point accepting it."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import posekit
from posekit import Quaternion
from posekit import quat as Q
from posekit.errors import PosekitError

SHAPES = [(), (7,), (3, 5)]
I, J, K = Quaternion(0, 1, 0, 0), Quaternion(0, 0, 1, 0), Quaternion(0, 0, 0, 1)
ONE = Quaternion.real(1)


def arr(q):
    return np.asarray(q)


def general(rng, shape):
    """Non-unit quaternions with norms spread over two decades."""
    return rng.normal(size=tuple(shape) + (4,)) * np.exp(rng.uniform(-2, 2, size=tuple(shape) + (1,)))


# ---------------------------------------------------------------------------------------------- construction
def test_construction_from_parts_array_and_helpers():
    q = Quaternion(1, 2, 3, 4)
    np.testing.assert_array_equal(arr(q), [1.0, 2.0, 3.0, 4.0])
    assert q.shape == () and q.ndim == 0 and q.dtype == np.float64
    assert bool(q == Quaternion([1, 2, 3, 4])) and bool(Quaternion(q) == q)
    b = Quaternion(np.arange(3), 0, [[0.0], [1.0]], 1)  # parts broadcast to the batch shape
    assert b.shape == (2, 3)
    np.testing.assert_array_equal(arr(b)[1, 2], [2.0, 0.0, 1.0, 1.0])
    np.testing.assert_array_equal(arr(Quaternion.real([2.0, -3.0])), [[2, 0, 0, 0], [-3, 0, 0, 0]])
    np.testing.assert_array_equal(arr(Quaternion.pure([1.0, 2, 3])), [0, 1, 2, 3])
    np.testing.assert_array_equal(arr(Quaternion.identity((2,))), [[1, 0, 0, 0], [1, 0, 0, 0]])
    np.testing.assert_array_equal(arr(Quaternion.random(5, rng=3)), Q.random(5, rng=3))
    # the conversions are posekit.quat's
    rng = np.random.default_rng(0)
    rv = rng.normal(size=(4, 3))
    np.testing.assert_array_equal(arr(Quaternion.from_rotvec(rv)), Q.from_rotvec(rv))
    np.testing.assert_array_equal(arr(Quaternion.from_axis_angle(rv, [10, 20, 30, 40], degrees=True)),
                                  Q.from_axis_angle(rv, [10, 20, 30, 40], degrees=True))
    R = Q.to_matrix(Q.random(4, rng))
    np.testing.assert_array_equal(arr(Quaternion.from_matrix(R)), Q.from_matrix(R))
    np.testing.assert_array_equal(arr(Quaternion.from_euler("ZYX", rv)), Q.from_euler("ZYX", rv))
    np.testing.assert_array_equal(arr(Quaternion.from_xyzw([1.0, 2, 3, 4])), [4, 1, 2, 3])


def test_construction_copies_and_keeps_float32():
    a = np.array([1.0, 2.0, 3.0, 4.0])
    q = Quaternion(a)
    a[0] = 99.0
    assert q.w == 1.0  # immutable: later changes to the source do not reach it
    assert Quaternion(np.ones(4, np.float32)).dtype == np.float32
    assert Quaternion(np.ones(4, np.int64)).dtype == np.float64
    assert Quaternion(np.float32(1), np.float32(0), np.float32(0), np.float32(0)).dtype == np.float32
    assert (Quaternion(np.ones(4, np.float32)) * Quaternion(np.ones(4, np.float32))).dtype == np.float32
    assert (Quaternion(np.ones(4, np.float32)) * Quaternion(np.ones(4))).dtype == np.float64
    assert (2.0 * Quaternion(np.ones(4, np.float32))).dtype == np.float32


def test_construction_validation():
    with pytest.raises(PosekitError, match=r"q: contains NaN or infinity at index 1"):
        Quaternion([[1.0, 0, 0, 0], [np.nan, 0, 0, 0]])
    with pytest.raises(PosekitError, match=r"q: expected quaternions \[w, x, y, z\] of shape \(\.\.\., 4\)"):
        Quaternion([1.0, 2.0, 3.0])
    with pytest.raises(PosekitError, match=r"all four parts"):
        Quaternion(1, 2)
    with pytest.raises(PosekitError, match=r"y: contains NaN or infinity"):
        Quaternion(1, 0, np.inf, 0)
    with pytest.raises(PosekitError, match=r"w, x, y, z: shapes .* do not broadcast"):
        Quaternion([1, 2], [1, 2, 3], 0, 0)
    with pytest.raises(PosekitError, match=r"s: contains NaN"):
        Quaternion.real([1.0, np.nan])
    with pytest.raises(PosekitError, match=r"v: expected 3-vectors"):
        Quaternion.pure([1.0, 2.0])
    with pytest.raises(PosekitError, match=r"q_xyzw: contains NaN"):
        Quaternion.from_xyzw([np.nan, 0, 0, 1])
    with pytest.raises(ValueError, match=r"expected real numbers"):
        Quaternion(["a", "b", "c", "d"])


# ---------------------------------------------------------------------------------------------- numpy behaviour
def test_asarray_is_the_array_itself_read_only():
    q = Quaternion.random((3, 5), rng=1)
    a = np.asarray(q)
    assert a.shape == (3, 5, 4) and a.dtype == np.float64
    assert a.ctypes.data == np.asarray(q).ctypes.data == np.asarray(q[0]).ctypes.data  # no copy: the same memory
    assert not a.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        a[0, 0, 0] = 2.0
    assert not np.shares_memory(np.array(q), a)  # np.array copies, as for arrays
    assert np.asarray(q, dtype=np.float32).dtype == np.float32
    with pytest.raises(ValueError, match="needs a copy"):
        np.asarray(q, dtype=np.float32, copy=False)
    assert np.asarray(q, copy=False).ctypes.data == a.ctypes.data
    # a list of Quaternions stacks like a list of arrays
    np.testing.assert_array_equal(np.asarray([q[0, 0], q[1, 2]]), a[[0, 1], [0, 2]])


def test_indexing_slicing_len_iteration():
    base = Q.random((3, 5), rng=2)
    q = Quaternion(base)
    assert len(q) == 3 and q.shape == (3, 5)
    np.testing.assert_array_equal(arr(q[1]), base[1])
    np.testing.assert_array_equal(arr(q[1, 2]), base[1, 2])
    np.testing.assert_array_equal(arr(q[:, 1:4]), base[:, 1:4])
    np.testing.assert_array_equal(arr(q[..., 0]), base[:, 0])  # the last *batch* axis, not w
    np.testing.assert_array_equal(arr(q[::-1, ::2]), base[::-1, ::2])
    mask = base[..., 0] > 0
    np.testing.assert_array_equal(arr(q[mask]), base[mask])
    np.testing.assert_array_equal(arr(q[[2, 0]]), base[[2, 0]])
    assert q[None].shape == (1, 3, 5)
    assert np.shares_memory(arr(q[1]), arr(q))  # views, like numpy
    assert [x.shape for x in q] == [(5,)] * 3
    np.testing.assert_array_equal(arr(q[:, ::2] * q[:, ::2]), Q.multiply(base[:, ::2], base[:, ::2]))
    with pytest.raises(IndexError):
        q[0, 0, 0]
    with pytest.raises(IndexError):
        Quaternion(1, 0, 0, 0)[0]
    with pytest.raises(TypeError, match="unbatched"):
        len(Quaternion(1, 0, 0, 0))


def test_immutable_unhashable_no_truth_value_and_pickles():
    q = Quaternion.random(4, rng=3)
    with pytest.raises(AttributeError, match="immutable"):
        q._q = np.zeros((4, 4))
    with pytest.raises(AttributeError):
        q.extra = 1
    with pytest.raises(TypeError):
        hash(q)
    with pytest.raises(TypeError, match="ambiguous"):
        bool(Quaternion(1, 0, 0, 0))
    back = pickle.loads(pickle.dumps(q))
    assert np.all(back == q) and not np.asarray(back).flags.writeable
    assert copy.copy(q) is q and copy.deepcopy(q) is q
    for part in (q.scalar, q.vector, q.w, q.x, q.y, q.z, np.asarray(q[1:])):
        assert not part.flags.writeable


def test_parts():
    q = Quaternion(1, 2, 3, 4)
    assert (q.scalar, q.w, q.x, q.y, q.z) == (1.0, 1.0, 2.0, 3.0, 4.0)
    np.testing.assert_array_equal(q.vector, [2, 3, 4])
    b = Quaternion.random((2, 3), rng=0)
    assert b.scalar.shape == (2, 3) and b.vector.shape == (2, 3, 3)


def test_repr():
    assert repr(Quaternion(1, 4, 4, -4)) == "1 + 4i + 4j - 4k"
    assert repr(Quaternion(2, 1, 0, 0)) == "2 + i"
    assert repr(Quaternion(0, 0, 0, -1)) == "-k"
    assert repr(Quaternion(-1, 0, 0, 0)) == "-1"
    assert repr(Quaternion(0, 0, 0, 0)) == "0"
    assert repr(Quaternion(0, -2.5, 1, 0)) == "-2.5i + j"
    assert repr(Quaternion(0.5, 0, 0, 1 / 3)) == "0.5 + 0.33333333k"
    # 8 significant digits of the largest component: rounding residue next to 1 reads as 0
    assert repr(Quaternion(1e-17, 1, np.sqrt(2), 1)) == "i + 1.4142136j + k"
    assert repr(Quaternion(1e-17, 0, 0, 0)) == "1e-17"
    assert repr(Quaternion(1e8, 3, 0, 0)) == "1e+08" and repr(Quaternion(1e8, 30, 0, 0)) == "1e+08 + 30i"
    assert str(Quaternion(1, 0, 0, 0)) == "1"
    text = repr(Quaternion.identity(2))
    assert text.startswith("Quaternion([[1") and text.endswith("]])") and text.count("[") == 3


# ---------------------------------------------------------------------------------------------- known answers
def test_hamilton_table():
    for u in (I, J, K):
        assert u * u == -1
    assert I * J * K == -1
    assert I * J == K and J * K == I and K * I == J
    assert J * I == -K and K * J == -I and I * K == -J
    assert ONE * I == I and I * ONE == I


def test_complex_plane_is_the_span_of_1_and_i():
    rng = np.random.default_rng(4)
    for _ in range(20):
        a, b = rng.normal(size=2), rng.normal(size=2)
        za, zb = complex(*a), complex(*b)
        p = Quaternion(a[0], a[1], 0, 0) * Quaternion(b[0], b[1], 0, 0)
        np.testing.assert_allclose(arr(p), [(za * zb).real, (za * zb).imag, 0, 0], rtol=1e-15, atol=1e-15)
    # multiplying 2 + i by i four times: quarter turns, back to the start
    p = Quaternion(2, 1, 0, 0)
    seen = [p]
    for _ in range(4):
        seen.append(I * seen[-1])
    np.testing.assert_array_equal(np.asarray(seen)[:, :2], [[2, 1], [-1, 2], [-2, -1], [1, -2], [2, 1]])
    for u, v in zip(seen, seen[1:]):
        assert u.dot(v) == 0 and abs(u) == abs(v)


def test_product_formula_against_numpy():
    """[s_a, a][s_b, b] = [s_a s_b − a·b, s_a b + s_b a + a × b], written with numpy."""
    rng = np.random.default_rng(5)
    pa, pb = general(rng, (50,)), general(rng, (50,))
    sa, a, sb, b = pa[:, 0], pa[:, 1:], pb[:, 0], pb[:, 1:]
    want = np.column_stack([sa * sb - np.sum(a * b, axis=1), sa[:, None] * b + sb[:, None] * a + np.cross(a, b)])
    got = arr(Quaternion(pa) * Quaternion(pb))
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13 * np.max(np.abs(want)))


def test_norm_normalized_inverse_known_answers():
    q = Quaternion(1, 4, 4, -4)
    assert abs(q) == 7.0
    np.testing.assert_allclose(arr(q.normalized()), np.array([1, 4, 4, -4]) / 7, rtol=1e-15)
    np.testing.assert_allclose(arr(q.inverse()), np.array([1, -4, -4, 4]) / 49, rtol=1e-15)
    np.testing.assert_allclose(arr(q * q.inverse()), [1, 0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(arr(q.inverse() * q), [1, 0, 0, 0], atol=1e-15)
    assert q.conj() == Quaternion(1, -4, -4, 4)
    assert q.dot(Quaternion(2, 1, 0, 1)) == 2 + 4 - 4
    assert not q.is_unit() and q.normalized().is_unit()
    assert Quaternion(np.ones(4, np.float32) / 2).is_unit()
    assert np.all(Quaternion(1 + 1e-9, 0, 0, 0).is_unit(tol=1e-8)) and not Quaternion(1 + 1e-9, 0, 0, 0).is_unit()


def test_seed_rotation_example_by_hand():
    """p = 2i about v = (i + k)/√2: Rodrigues by hand gives i + √2 j + k for 90° and
    (1 + cos 45°) i + sin 45° √2 j + (1 − cos 45°) k for 45° (parallel part (1, 0, 1), perpendicular (1, 0, −1),
    v × p = (0, √2, 0))."""
    p = Quaternion.pure([2.0, 0, 0])
    v = np.array([1.0, 0, 1]) / np.sqrt(2)
    q = Quaternion(np.cos(np.pi / 4), *(np.sin(np.pi / 4) * v))
    qp = q * p
    assert not qp.is_pure()
    np.testing.assert_allclose(arr(qp), [-1, np.sqrt(2), 1, 0], atol=1e-15)
    r = q * p * q.inverse()
    assert r.is_pure() and abs(r.w) < 1e-15  # pure up to rounding
    np.testing.assert_allclose(arr(r), [0, 1, np.sqrt(2), 1], atol=1e-15)
    assert np.isclose(q.angle(degrees=True), 90.0, rtol=1e-15)  # twice the 45° in q
    h = Quaternion.from_axis_angle(v, 45, degrees=True)
    c = np.cos(np.pi / 4)
    np.testing.assert_allclose(arr(h * p * h.inverse()), [0, 1 + c, c * np.sqrt(2), 1 - c], atol=1e-15)
    np.testing.assert_allclose(h.rotate(p.vector), [1 + c, c * np.sqrt(2), 1 - c], atol=1e-15)
    assert np.allclose(arr(h.rotate(p)), arr(h * p * h.inverse()), atol=1e-15)


@pytest.mark.parametrize("shape", SHAPES)
def test_rotate_is_conjugation_and_the_matrix(shape):
    rng = np.random.default_rng(6)
    q = Quaternion(general(rng, shape))
    v = rng.normal(size=tuple(shape) + (3,))
    want = np.einsum("...ij,...j->...i", q.to_matrix(), v)
    np.testing.assert_allclose(q.rotate(v), want, atol=1e-13)
    conj = q * Quaternion.pure(v) * q.inverse()
    np.testing.assert_allclose(arr(conj)[..., 1:], want, atol=1e-13)
    np.testing.assert_allclose(arr(conj)[..., 0], 0.0, atol=1e-13)
    # a general p keeps its real part
    p = Quaternion(general(rng, shape))
    np.testing.assert_allclose(arr(q.rotate(p)), arr(q * p * q.inverse()), atol=1e-12 * np.max(abs(p)))
    # non-unit q rotates as q / |q|, and -q as q
    np.testing.assert_allclose(q.rotate(v), q.normalized().rotate(v), atol=1e-13)
    np.testing.assert_allclose((-q).rotate(v), q.rotate(v), atol=1e-13)


def test_angle_axis_known_answers():
    n = np.array([2.0, -1.0, 2.0]) / 3
    theta = np.linspace(0, 2 * np.pi, 37)[:-1]
    q = Quaternion.from_axis_angle(n, theta)
    want = np.minimum(theta, 2 * np.pi - theta)  # folded into [0, π]
    np.testing.assert_allclose(q.angle(), want, atol=1e-14)
    np.testing.assert_allclose((-q).angle(), want, atol=1e-14)
    np.testing.assert_allclose((3.0 * q).angle(), want, atol=1e-14)
    np.testing.assert_allclose(q.angle(degrees=True), np.rad2deg(want), atol=1e-12)
    axis = q.axis()
    inside = (theta > 0) & (theta < np.pi)
    beyond = theta > np.pi  # q = [cos(θ/2), sin(θ/2) n] with cos < 0 is the rotation by 2π − θ about −n
    np.testing.assert_allclose(axis[inside], np.broadcast_to(n, (inside.sum(), 3)), atol=1e-14)
    np.testing.assert_allclose(axis[beyond], np.broadcast_to(-n, (beyond.sum(), 3)), atol=1e-14)
    np.testing.assert_array_equal(Quaternion.identity().axis(), [1, 0, 0])
    # independent: the trace of the matrix, cos θ = (tr R − 1) / 2, away from 0 and π
    rng = np.random.default_rng(7)
    r = Quaternion(general(rng, (200,)))
    cos = (np.trace(r.to_matrix(), axis1=-2, axis2=-1) - 1) / 2
    ok = np.abs(cos) < 0.99
    np.testing.assert_allclose(r.angle()[ok], np.arccos(cos[ok]), atol=1e-12)
    ax, ang = r.to_axis_angle()
    np.testing.assert_allclose(ax, r.axis(), atol=0)
    np.testing.assert_allclose(ang, r.angle(), atol=1e-15)


def test_angle_to_from_the_dot_product_and_the_relative_rotation():
    rng = np.random.default_rng(8)
    p, q = Quaternion(general(rng, (300,))), Quaternion(general(rng, (300,)))
    beta = np.arccos(np.clip(p.dot(q) / (abs(p) * abs(q)), -1, 1))  # angle between the 4-vectors
    ok = np.abs(np.cos(beta)) < 0.99  # arccos is inaccurate near 0 and π
    np.testing.assert_allclose(p.angle_to(q)[ok], 2 * np.minimum(beta, np.pi - beta)[ok], atol=1e-12)
    np.testing.assert_allclose(p.angle_to(q), (p.inverse() * q).angle(), atol=1e-12)
    np.testing.assert_allclose(p.angle_to(q), q.angle_to(p), atol=1e-15)
    np.testing.assert_allclose(p.angle_to(-2.0 * q), p.angle_to(q), atol=1e-14)
    np.testing.assert_allclose(p.angle_to(np.asarray(q)), p.angle_to(q), atol=0)  # arrays are quaternions here
    a, b = Quaternion.identity(), Quaternion.from_axis_angle([0, 0, 1], 90, degrees=True)
    assert np.isclose(np.degrees(np.arccos(a.dot(b) / (abs(a) * abs(b)))), 45.0, rtol=1e-14)
    assert np.isclose(a.angle_to(b, degrees=True), 90.0, rtol=1e-14)


def test_exp_log_power_known_answers():
    n = np.array([0.0, 0.6, 0.8])
    for theta in (0.0, 0.3, 2.0, 3.1):
        np.testing.assert_allclose(arr(Quaternion.pure(theta / 2 * n).exp()), Q.from_axis_angle(n, theta),
                                   atol=1e-15)
    np.testing.assert_allclose(arr(Quaternion.real(2.0).exp()), [np.e**2, 0, 0, 0], rtol=1e-15)
    np.testing.assert_allclose(arr(Quaternion.real(-1) ** 0.5), arr(I), atol=1e-15)
    q = Quaternion(general(np.random.default_rng(9), (50,)))
    np.testing.assert_allclose(arr(q**2), arr(q * q), rtol=1e-12, atol=1e-12 * np.max(abs(q)) ** 2)
    np.testing.assert_allclose(arr(q**-1), arr(q.inverse()), rtol=1e-12, atol=1e-12)
    half = q**0.5
    np.testing.assert_allclose(arr(half * half), arr(q), rtol=1e-12, atol=1e-12 * np.max(abs(q)))
    np.testing.assert_allclose(np.linalg.norm(q.log().vector, axis=-1), np.arccos(q.w / abs(q)), atol=1e-12)
    t = np.linspace(0, 1, 50)
    np.testing.assert_allclose(arr(q**t), Q.power(np.asarray(q), t), rtol=0, atol=0)


def test_slerp_constant_speed_and_canonical():
    rng = np.random.default_rng(10)
    p, q = Quaternion.random(100, rng), Quaternion.random(100, rng)
    t = rng.random(100)
    s = p.slerp(q, t)
    assert isinstance(s, Quaternion) and s.shape == (100,)
    np.testing.assert_allclose(s.angle_to(p), t * p.angle_to(q), atol=1e-12)
    np.testing.assert_allclose(s.angle_to(q), (1 - t) * p.angle_to(q), atol=1e-12)
    c = q.canonical()
    assert np.all(c.w >= 0) and np.all(c.angle_to(q) < 1e-15)
    assert np.all(c == (-q).canonical())


def test_equality_is_exact_and_elementwise():
    rng = np.random.default_rng(11)
    base = Q.random((3, 4), rng)
    q = Quaternion(base)
    eq = q == Quaternion(base)
    assert eq.shape == (3, 4) and eq.dtype == bool and eq.all()
    bumped = base.copy()
    bumped[1, 2, 3] = np.nextafter(bumped[1, 2, 3], 2)
    want = np.ones((3, 4), bool)
    want[1, 2] = False
    np.testing.assert_array_equal(q == Quaternion(bumped), want)
    np.testing.assert_array_equal(q != Quaternion(bumped), ~want)
    assert (q == q[0]).shape == (3, 4)  # broadcasting
    assert isinstance(Quaternion(1, 0, 0, 0) == 1, np.bool_) and Quaternion(1, 0, 0, 0) == 1.0
    assert not (Quaternion(1, 1e-300, 0, 0) == 1)
    np.testing.assert_array_equal(Quaternion.real([1.0, 2.0]) == Quaternion.real([1.0, 3.0]), [True, False])
    assert (Quaternion.real([1.0, 2.0]) == np.array([1.0, 3.0])) is False  # no (..., 4) quaternions: not equal
    assert (Quaternion(1, 0, 0, 0) == "1") is False  # not comparable: Python falls back to identity
    with pytest.raises(PosekitError, match="do not broadcast"):
        _ = q == Quaternion.random(5, 0)


# ---------------------------------------------------------------------------------------------- operators vs the API
@pytest.mark.parametrize("shape", SHAPES)
def test_operators_agree_with_posekit_quat(shape):
    rng = np.random.default_rng(12)
    a, b = general(rng, shape), general(rng, shape)
    p, q = Quaternion(a), Quaternion(b)
    v = rng.normal(size=tuple(shape) + (3,))
    t = rng.uniform(-2, 2, size=shape)
    exact = {
        "product": (p * q, Q.multiply(a, b)),
        "conj": (p.conj(), Q.conjugate(a)),
        "abs": (abs(p), Q.norm(a)),
        "normalized": (p.normalized(), Q.normalize(a)),
        "inverse": (p.inverse(), Q.inverse(a)),
        "dot": (p.dot(q), Q.dot(a, b)),
        "dot array": (p.dot(b), Q.dot(a, b)),
        "exp": (p.exp(), Q.exp(a)),
        "log": (p.log(), Q.log(a)),
        "power": (p**t, Q.power(a, t)),
        "power scalar": (p**0.7, Q.power(a, 0.7)),
        "rotate": (p.rotate(v), Q.rotate(a, v)),
        "angle": (p.angle(), Q.angle(a)),
        "angle_to": (p.angle_to(q), Q.angle_between(a, b)),
        "axis": (p.axis(), Q.to_axis_angle(a)[0]),
        "to_matrix": (p.to_matrix(), Q.to_matrix(a)),
        "to_rotvec": (p.to_rotvec(), Q.to_rotvec(a)),
        "to_euler": (p.to_euler("xyz"), Q.to_euler(a, "xyz")),
        "to_xyzw": (p.to_xyzw(), Q.to_xyzw(a)),
        "canonical": (p.canonical(), Q.canonical(a)),
        "slerp": (p.slerp(q, 0.3), posekit.slerp(a, b, 0.3)),
        "sum": (p + q, a + b),
        "difference": (p - q, a - b),
        "negative": (-p, -a),
        "positive": (+p, a),
        "scaled": (2.5 * p, 2.5 * a),
        "scaled right": (p * 2.5, a * 2.5),
        "divided": (p / 4.0, a / 4.0),
    }
    for name, (got, want) in exact.items():
        g = np.asarray(got)
        assert g.shape == np.shape(want), name
        np.testing.assert_array_equal(g, want, err_msg=name)
    # a real number as the quaternion [s, 0, 0, 0]; a batch of reals is wrapped, Quaternion.real(array)
    s = float(rng.normal())
    sq = np.array([s, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(arr(p + s), a + sq)
    np.testing.assert_array_equal(arr(s + p), a + sq)
    np.testing.assert_array_equal(arr(p - s), a - sq)
    np.testing.assert_array_equal(arr(s - p), sq - a)
    np.testing.assert_array_equal(arr(p * s), a * s)
    np.testing.assert_array_equal(arr(s * p), a * s)
    np.testing.assert_allclose(arr(3.0 / p), 3.0 * Q.inverse(a), rtol=1e-15)
    sb = rng.normal(size=shape)
    np.testing.assert_allclose(arr(p * Quaternion.real(sb)), a * np.asarray(sb)[..., None], rtol=1e-15, atol=0)


def test_broadcasting_and_real_arrays():
    rng = np.random.default_rng(13)
    a, b = general(rng, (3, 1)), general(rng, (5,))
    p, q = Quaternion(a), Quaternion(b)
    for got, want in (
        (p * q, Q.multiply(a, b)),
        (p + q, a + b),
        (p.dot(q), Q.dot(a, b)),
        (p.angle_to(q), Q.angle_between(a, b)),
        (q.slerp(p, np.linspace(0, 1, 5)), posekit.slerp(b, a, np.linspace(0, 1, 5))),
    ):
        np.testing.assert_array_equal(np.asarray(got), want)
    assert (p * q).shape == (3, 5)
    w = rng.random(5)  # a batch of reals is wrapped: Quaternion.real(w)
    np.testing.assert_array_equal(arr(q * Quaternion.real(w)), b * w[:, None])
    np.testing.assert_array_equal(arr(Quaternion.real(w) * q), b * w[:, None])
    assert isinstance(np.float64(2.0) * q, Quaternion) and isinstance(np.array(2.0) * q, Quaternion)
    np.testing.assert_array_equal(arr(q + Quaternion.real([1, 2, 3, 4, 5])),
                                  b + np.column_stack([np.arange(1, 6), np.zeros((5, 3))]))
    np.testing.assert_array_equal(arr(Quaternion.identity() * q), b)
    # an array is no operand (a (4,) array might mean a quaternion, a (3,) one a vector): wrap it
    with pytest.raises(PosekitError, match=r"^Quaternion \* ndarray of shape \(4,\): multiply by a Quaternion"):
        Quaternion(1, 0, 0, 0) * np.array([1.0, 2, 3, 4])
    with pytest.raises(PosekitError, match=r"^ndarray of shape \(5,\) \* Quaternion: "):
        w * q  # ndarray on the left defers to Quaternion
    pr = Quaternion(np.ones(4, np.float32)) * Quaternion(np.ones((2, 4)))  # mixed dtypes: the general path
    np.testing.assert_array_equal(arr(pr), Q.multiply(np.ones(4, np.float32), np.ones((2, 4))))


def test_operator_validation():
    q = Quaternion.random(4, rng=14)
    with pytest.raises(PosekitError, match=r"^Quaternion / ndarray of shape \(4,\): divide by a real number"):
        q / np.array([1.0, 2.0, 0.0, 3.0])
    with pytest.raises(PosekitError, match=r"q / s: s is zero"):
        q / np.float64(0)
    with pytest.raises(PosekitError, match=r"q / s: s is zero"):
        q / 0
    with pytest.raises(TypeError, match="ambiguous"):
        q / q
    with pytest.raises(PosekitError, match=r"q \* s: s: expected a finite real number"):
        q * np.nan
    with pytest.raises(PosekitError, match=r"q \+ other: expected a finite real number, got inf"):
        q + np.inf
    with pytest.raises(PosekitError, match=r"^Quaternion \* ndarray of shape \(3,\): .* q.rotate\(v\)"):
        q * np.ones(3)
    with pytest.raises(PosekitError, match=r"^Quaternion \+ list of shape \(4,\): "):
        q + [0.0, np.inf, 0.0, 0.0]
    with pytest.raises(PosekitError, match=r"q \+ other: batch shapes \(4,\) and \(3,\) do not broadcast"):
        q + Quaternion.random(3, 0)
    with pytest.raises(PosekitError, match=r"a and b: leading shapes .* do not broadcast"):
        q * Quaternion.random(3, 0)
    for bad in ("x", None, object(), 1j, np.array(["a"])):
        with pytest.raises(TypeError):
            q * bad
        with pytest.raises(TypeError):
            q + bad
    with pytest.raises(TypeError):
        q**q
    zero = Quaternion([[1.0, 0, 0, 0], [0, 0, 0, 0]])
    for op in (Quaternion.inverse, Quaternion.normalized, Quaternion.log, Quaternion.angle, Quaternion.to_matrix,
               lambda z: z.rotate([1.0, 0, 0]), lambda z: z**0.5, lambda z: 1 / z):
        with pytest.raises(PosekitError, match=r"norm 0 at index 1"):
            op(zero)
    # a product beyond float64 is an error, never a silent infinity (issue 18: finite input, finite output)
    with pytest.raises(PosekitError, match=r"the product overflows float64"):
        Quaternion(1e200, 0, 0, 0) * Quaternion(1e200, 0, 0, 0)


# ---------------------------------------------------------------------------------------------- every entry point
def test_every_quaternion_entry_point_accepts_a_quaternion():
    rng = np.random.default_rng(15)
    a = Q.random(12, rng)
    q = Quaternion(a)
    t = np.cumsum(rng.uniform(0.5, 1.5, 12))
    pos = rng.normal(size=(12, 3))
    pq, pa = posekit.Pose(q, pos), posekit.Pose(a, pos)
    np.testing.assert_array_equal(pq.quat, pa.quat)
    np.testing.assert_array_equal(posekit.Trajectory.from_arrays(t, q, pos).quats, posekit.Trajectory(t, pa).quats)
    for method in ("markley", "chordal", "geodesic", "median", "robust"):
        np.testing.assert_array_equal(posekit.average_rotations(q, method=method),
                                      posekit.average_rotations(a, method=method), err_msg=method)
    np.testing.assert_array_equal(posekit.average_rotations(Quaternion(a.reshape(3, 4, 4)), axis=1),
                                  posekit.average_rotations(a.reshape(3, 4, 4), axis=1))
    x = np.linspace(t[0], t[-1], 33)
    for curve in (posekit.Slerp, posekit.Squad, posekit.RotationSpline):
        np.testing.assert_array_equal(curve(t, q)(x), curve(t, a)(x), err_msg=curve.__name__)
        np.testing.assert_array_equal(curve(t, q)(x, derivative=1), curve(t, a)(x, derivative=1))
    np.testing.assert_array_equal(posekit.slerp(q[0], q[1:], 0.4), posekit.slerp(a[0], a[1:], 0.4))
    np.testing.assert_array_equal(posekit.nlerp(q[0], q[1:], 0.4), posekit.nlerp(a[0], a[1:], 0.4))
    edges = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [0, 2]])
    rel = Q.multiply(a[edges[:, 1]], Q.conjugate(a[edges[:, 0]]))
    np.testing.assert_array_equal(posekit.rotation_graph(edges, Quaternion(rel)).cam_from_ref,
                                  posekit.rotation_graph(edges, rel).cam_from_ref)
    for name in ("conjugate", "normalize", "canonical", "to_matrix", "to_rotvec", "angle", "log", "exp", "to_xyzw"):
        np.testing.assert_array_equal(getattr(Q, name)(q), getattr(Q, name)(a), err_msg=name)
    np.testing.assert_array_equal(Q.unwrap(q), Q.unwrap(a))
    np.testing.assert_array_equal(Q.multiply(q, q[::-1]), Q.multiply(a, a[::-1]))
    np.testing.assert_array_equal(Q.rotate(q, pos), Q.rotate(a, pos))
    assert np.all(q == Quaternion(a))  # the inputs were not changed


# ---------------------------------------------------------------------------------------------- laws (hypothesis)
comp = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
quat_st = st.tuples(comp, comp, comp, comp).filter(lambda c: sum(x * x for x in c) > 1e-4).map(Quaternion)


def close(p, q, scale, rtol=1e-13):
    np.testing.assert_allclose(np.asarray(p), np.asarray(q), rtol=0, atol=rtol * max(scale, 1e-300))


@settings(max_examples=100, deadline=None)
@given(quat_st, quat_st, quat_st)
def test_law_associativity(p, q, r):
    close((p * q) * r, p * (q * r), abs(p) * abs(q) * abs(r))


@settings(max_examples=100, deadline=None)
@given(quat_st, quat_st, quat_st)
def test_law_distributivity(p, q, r):
    close(p * (q + r), p * q + p * r, abs(p) * (abs(q) + abs(r)))
    close((q + r) * p, q * p + r * p, abs(p) * (abs(q) + abs(r)))


@settings(max_examples=100, deadline=None)
@given(quat_st, quat_st)
def test_law_norm_is_multiplicative_and_conjugate_reverses(p, q):
    np.testing.assert_allclose(abs(p * q), abs(p) * abs(q), rtol=1e-14)
    close((p * q).conj(), q.conj() * p.conj(), abs(p) * abs(q), rtol=1e-15)
    np.testing.assert_allclose(p.dot(q), ((p * q.conj()).scalar), rtol=1e-13, atol=1e-13 * abs(p) * abs(q))


@settings(max_examples=100, deadline=None)
@given(quat_st)
def test_law_inverse(q):
    close(q * q.inverse(), ONE, 1.0, rtol=1e-15)
    close(q.inverse() * q, ONE, 1.0, rtol=1e-15)
    close(q.inverse().inverse(), q, abs(q), rtol=1e-15)


@settings(max_examples=100, deadline=None)
@given(quat_st)
def test_law_exp_log(q):
    # posekit.quat.log squares the vector part: below 1e-154 the square underflows to a subnormal and, for w < 0,
    # the direction v/|v| loses ~1e-11 (log([-1, 0, 0, 7e-158]) has length π(1 + 1e-11)); known, left out here
    assume(np.all((np.abs(q.vector) > 1e-150) | (q.vector == 0)))
    close(q.log().exp(), q, abs(q), rtol=1e-14)
    assert abs(q.log().vector @ q.log().vector) <= np.pi**2 * (1 + 1e-15)


@settings(max_examples=100, deadline=None)
@given(st.tuples(comp, comp, comp).filter(lambda c: 1e-6 < sum(x * x for x in c) < 9.0))
def test_law_log_exp_on_pure(v):
    p = Quaternion.pure(v)  # |v| < π: exp is invertible there
    close(p.exp().log(), p, abs(p) + 1, rtol=1e-13)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([(), (1,), (6,), (2, 3)]), st.sampled_from([(), (1,), (2, 1)]))
def test_law_agreement_with_functional_api_on_random_batches(seed, shape_a, shape_b):
    rng = np.random.default_rng(seed)
    a, b = general(rng, shape_a), general(rng, shape_b)
    p, q = Quaternion(a), Quaternion(b)
    np.testing.assert_array_equal(arr(p * q), Q.multiply(a, b))
    np.testing.assert_array_equal(arr(q * p), Q.multiply(b, a))
    np.testing.assert_array_equal(arr(p + q), a + b)
    np.testing.assert_array_equal(p.angle_to(q), Q.angle_between(a, b))
    np.testing.assert_array_equal(arr(p.inverse()), Q.inverse(a))
    np.testing.assert_array_equal(arr(p.log().exp()), Q.exp(Q.log(a)))

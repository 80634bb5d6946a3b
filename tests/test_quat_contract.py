"""The contract every function of posekit.quat keeps, checked function by function.

- A bad argument is named in the error, first: ``"q: ..."`` for a NaN or a wrong shape in ``q``, ``"a and b: ..."``
  for batch shapes that do not broadcast. The test matches the message from its start.
- float32 in, float32 out; float64 in, float64 out (the documented dtype rule).
- The caller's arrays are never written to.
- Overflow is an error, never a numpy RuntimeWarning (warnings are errors here).
"""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest
from contract_helpers import error_message as _msg

from posekit import quat as Q
from posekit.errors import PosekitError

UNIT = np.array([0.5, 0.5, 0.5, 0.5])
NAN4 = np.array([np.nan, 0.0, 0.0, 1.0])
FIVE = np.zeros(5)
V3 = np.array([0.1, -0.2, 0.3])
NAN3 = np.array([np.nan, 0.0, 1.0])
R_GOOD = np.eye(3)
R_NAN = np.full((3, 3), np.nan)

# (label, call with the bad value in the argument under test, the argument's name, a NaN value, a wrong-shape value)
ONE_ARG = [
    ("conjugate", Q.conjugate, "q", NAN4, FIVE),
    ("norm", Q.norm, "q", NAN4, FIVE),
    ("normalize", Q.normalize, "q", NAN4, FIVE),
    ("inverse", Q.inverse, "q", NAN4, FIVE),
    ("exp", Q.exp, "q", NAN4, FIVE),
    ("log", Q.log, "q", NAN4, FIVE),
    ("power.q", lambda x: Q.power(x, 0.5), "q", NAN4, FIVE),
    ("power.t", lambda t: Q.power(UNIT, t), "t", np.nan, None),
    ("rotate.q", lambda x: Q.rotate(x, V3), "q", NAN4, FIVE),
    ("rotate.v", lambda v: Q.rotate(UNIT, v), "v", None, FIVE),
    ("angle", Q.angle, "q", NAN4, FIVE),
    ("angle_between.a", lambda x: Q.angle_between(x, UNIT), "a", NAN4, FIVE),
    ("angle_between.b", lambda x: Q.angle_between(UNIT, x), "b", NAN4, FIVE),
    ("dot.a", lambda x: Q.dot(x, UNIT), "a", NAN4, FIVE),
    ("dot.b", lambda x: Q.dot(UNIT, x), "b", NAN4, FIVE),
    ("multiply.a", lambda x: Q.multiply(x, UNIT), "a", NAN4, FIVE),
    ("multiply.b", lambda x: Q.multiply(UNIT, x), "b", NAN4, FIVE),
    ("from_xyzw", Q.from_xyzw, "q_xyzw", None, FIVE),
    ("to_xyzw", Q.to_xyzw, "q", None, FIVE),
    ("canonical", Q.canonical, "q", NAN4, FIVE),
    ("unwrap", lambda x: Q.unwrap(np.stack([UNIT, x])), "q", NAN4, None),
    ("to_matrix", Q.to_matrix, "q", NAN4, FIVE),
    ("from_matrix", Q.from_matrix, "R", R_NAN, np.eye(4)),
    ("to_rotvec", Q.to_rotvec, "q", NAN4, FIVE),
    ("from_rotvec", Q.from_rotvec, "rotvec", NAN3, np.zeros(4)),
    ("from_axis_angle.axis", lambda a: Q.from_axis_angle(a, 0.3), "axis", NAN3, np.ones(4)),
    ("from_axis_angle.angle", lambda t: Q.from_axis_angle(V3, t), "angle", np.nan, None),
    ("to_axis_angle", Q.to_axis_angle, "q", NAN4, FIVE),
    ("from_euler", lambda a: Q.from_euler("xyz", a), "angles", NAN3, np.ones(4)),
    ("to_euler", lambda x: Q.to_euler(x, "xyz"), "q", NAN4, FIVE),
]


@pytest.mark.parametrize("label, call, name, nan, wrong", ONE_ARG, ids=[c[0] for c in ONE_ARG])
def test_a_bad_argument_is_named_first(label, call, name, nan, wrong):
    if nan is not None:
        with pytest.raises(PosekitError) as err:
            call(nan)
        assert str(err.value).startswith(f"{name}: "), str(err.value)
        assert re.search("NaN|infinit|finite", str(err.value)), str(err.value)
    if wrong is not None:
        with pytest.raises(PosekitError) as err:
            call(wrong)
        assert str(err.value).startswith(f"{name}: expected "), str(err.value)
        assert f"got shape {np.shape(wrong)}" in str(err.value), str(err.value)


TWO_ARGS = [
    ("multiply", Q.multiply, "a", "b", 4, 4),
    ("dot", Q.dot, "a", "b", 4, 4),
    ("angle_between", Q.angle_between, "a", "b", 4, 4),
    ("rotate", Q.rotate, "q", "v", 4, 3),
]


@pytest.mark.parametrize("label, fn, na, nb, da, db", TWO_ARGS, ids=[c[0] for c in TWO_ARGS])
def test_batch_shapes_that_do_not_broadcast_name_both_arguments(label, fn, na, nb, da, db):
    a = np.tile(UNIT if da == 4 else V3, (2, 1))
    b = np.tile(UNIT if db == 4 else V3, (3, 1))
    with pytest.raises(PosekitError) as err:
        fn(a, b)
    assert str(err.value).startswith(f"{na} and {nb}: leading shapes (2,) and (3,)"), str(err.value)


def test_power_names_q_and_t_when_their_shapes_do_not_broadcast():
    with pytest.raises(PosekitError) as err:
        Q.power(np.tile(UNIT, (2, 1)), np.array([0.1, 0.2, 0.3]))
    assert str(err.value).startswith("q and t: leading shapes (2,) and (3,)"), str(err.value)


# ---------------------------------------------------------------- dtypes and the caller's arrays
def _quats(dtype, n=3, seed=0):
    return Q.normalize(np.random.default_rng(seed).normal(size=(n, 4))).astype(dtype)


def _vecs(dtype, n=3, seed=1):
    return (np.random.default_rng(seed).normal(size=(n, 3)) * 0.5).astype(dtype)


# (label, function of a dtype returning (callable, its array arguments)); every output array must have the dtype
DTYPED = [
    ("identity", lambda d: (lambda: Q.identity(3, dtype=d), [])),
    ("multiply", lambda d: (Q.multiply, [_quats(d), _quats(d, seed=5)])),
    ("conjugate", lambda d: (Q.conjugate, [_quats(d)])),
    ("norm", lambda d: (Q.norm, [_quats(d) * 3])),
    ("dot", lambda d: (Q.dot, [_quats(d), _quats(d, seed=5)])),
    ("normalize", lambda d: (Q.normalize, [_quats(d) * 3])),
    ("inverse", lambda d: (Q.inverse, [_quats(d) * 3])),
    ("exp", lambda d: (Q.exp, [_quats(d)])),
    ("log", lambda d: (Q.log, [_quats(d)])),
    ("power", lambda d: (lambda q: Q.power(q, 0.3), [_quats(d)])),
    ("rotate", lambda d: (Q.rotate, [_quats(d), _vecs(d)])),
    ("angle", lambda d: (Q.angle, [_quats(d)])),
    ("angle_between", lambda d: (Q.angle_between, [_quats(d), _quats(d, seed=5)])),
    ("from_xyzw", lambda d: (Q.from_xyzw, [_quats(d)])),
    ("to_xyzw", lambda d: (Q.to_xyzw, [_quats(d)])),
    ("canonical", lambda d: (Q.canonical, [-_quats(d)])),
    ("unwrap", lambda d: (Q.unwrap, [_quats(d, n=5) * np.array([1, -1, 1, -1, 1], dtype=d)[:, None]])),
    ("to_matrix", lambda d: (Q.to_matrix, [_quats(d)])),
    ("from_matrix", lambda d: (Q.from_matrix, [Q.to_matrix(_quats(np.float64)).astype(d)])),
    ("to_rotvec", lambda d: (Q.to_rotvec, [_quats(d)])),
    ("from_rotvec", lambda d: (Q.from_rotvec, [_vecs(d)])),
    ("from_axis_angle", lambda d: (Q.from_axis_angle, [_vecs(d), np.array([0.1, 0.2, 0.3], dtype=d)])),
    ("to_axis_angle", lambda d: (Q.to_axis_angle, [_quats(d)])),
    ("from_euler", lambda d: (lambda a: Q.from_euler("zyx", a), [_vecs(d)])),
    ("to_euler", lambda d: (lambda q: Q.to_euler(q, "zyx"), [_quats(d)])),
]


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("label, make", DTYPED, ids=[c[0] for c in DTYPED])
def test_dtype_is_kept_and_inputs_are_not_written(label, make, dtype):
    fn, args = make(dtype)
    before = [a.copy() for a in args]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = fn(*args)
    for o in out if isinstance(out, tuple) else (out,):
        assert o.dtype == dtype, (label, o.dtype)
    for a, b in zip(args, before):
        np.testing.assert_array_equal(a, b)  # the caller's array is untouched, to the bit


def test_conjugate_and_inverse_return_new_arrays_for_float64_input():
    q = _quats(np.float64)
    for fn in (Q.conjugate, Q.inverse, Q.canonical, Q.normalize):
        out = fn(q)
        assert not np.shares_memory(out, q), fn.__name__
    np.testing.assert_array_equal(Q.conjugate(q)[:, 1:], -q[:, 1:])
    np.testing.assert_array_equal(Q.conjugate(q)[:, 0], q[:, 0])


@pytest.mark.parametrize("call", [
    lambda: Q.norm(np.array([1e300, 1e300, 1e300, 1e300])),
    lambda: Q.norm(np.array([1e200, 0.0, 0.0, 0.0])),
    lambda: Q.norm(np.array([1e-200, 0.0, 0.0, 0.0])),
    lambda: Q.dot(np.array([1e200, 0, 0, 0]), np.array([1e200, 0, 0, 0])),
], ids=["norm-overflow", "norm-huge", "norm-tiny", "dot-overflow"])
def test_extreme_magnitudes_give_values_or_errors_never_warnings(call):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            out = call()
        except PosekitError as exc:
            assert re.match(r"^(q|a, b): ", str(exc)), str(exc)
        else:
            assert np.isfinite(out).all()


def test_norm_rescales_exactly_around_the_squaring_limits():
    # |q|² near the float64 limits: the rescaled path must give the exact norm of a power of two
    for e in (-540, -520, -511, 500, 511, 512):
        q = np.array([2.0**e, 0.0, 0.0, 0.0])
        assert Q.norm(q) == 2.0**e, e
        q2 = np.array([2.0**e, 2.0**e, 2.0**e, 2.0**e])
        assert Q.norm(q2) == 2.0 ** (e + 1), e  # sqrt(4) = 2
    with pytest.raises(PosekitError, match=r"^q: norm beyond the float64 range at index 1: \[1e\+308"):
        Q.norm(np.array([[1.0, 0, 0, 0], [1e308, 1e308, 1e308, 1e308]]))
    assert Q.norm(np.zeros(4)) == 0.0


# ---------------------------------------------------------------- specific paths, against hand-made answers
def test_error_locations_in_two_dimensional_batches():
    q = np.ones((2, 3, 4))
    q[1, 2] = 1e308
    with pytest.raises(PosekitError, match=r"^q: norm beyond the float64 range at index \(1, 2\): "):
        Q.norm(q)
    a = np.zeros((3, 4))
    a[:, 0] = 1.0
    a[1] = [1e200, 1e200, 0, 0]
    b = a.copy()
    b[1] = [1e200, -1e200, 0, 0]  # 1e400 − 1e400: inf − inf, an invalid operation, not only an overflow
    with pytest.raises(PosekitError, match=r"^a, b: the dot product overflows at index 1$"):
        Q.dot(a, b)


def test_unwrap_axes_and_ties():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(4, 3, 4)) * np.array([1e3, 1, 1e-3, 1])  # components of very different sizes
    # along axis 0: each q[k] flipped where its dot product with the (unwrapped) q[k−1] is negative
    want = q.copy()
    for k in range(1, 4):
        want[k] *= np.where(np.sum(want[k] * want[k - 1], axis=-1) < 0, -1.0, 1.0)[:, None]
    np.testing.assert_array_equal(Q.unwrap(q, axis=0), want)
    np.testing.assert_array_equal(Q.unwrap(q, axis=-2), want)
    np.testing.assert_array_equal(Q.unwrap(q, axis=-1), Q.unwrap(q, axis=1))
    np.testing.assert_array_equal(np.moveaxis(Q.unwrap(np.moveaxis(q, 1, 0), axis=0), 0, 1), Q.unwrap(q, axis=1))
    # a dot product of exactly 0 (rotations 180° apart) is non-negative: no flip
    np.testing.assert_array_equal(Q.unwrap(np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])), [[1, 0, 0, 0], [0, 1, 0, 0]])
    with pytest.raises(PosekitError, match=r"^axis: 2 is out of range for quaternions of shape \(4, 3, 4\)$"):
        Q.unwrap(q, axis=2)
    with pytest.raises(PosekitError, match=r"^axis: -3 is out of range for quaternions of shape \(4, 3, 4\)$"):
        Q.unwrap(q, axis=-3)
    with pytest.raises(PosekitError, match=r"^axis: expected an integer, got 0.0$"):
        Q.unwrap(q, axis=0.0)
    with pytest.raises(PosekitError, match=r"^q: unwrap needs a sequence of quaternions \(\.\.\., N, 4\), got shape"):
        Q.unwrap(q[0, 0])


def test_axis_angle_types_names_and_default_unit():
    with pytest.raises(PosekitError, match=r"^angle: expected "):
        Q.from_axis_angle([1.0, 0, 0], "wide")
    with pytest.raises(PosekitError, match=r"^angle: contains NaN or infinity at index 1$"):
        Q.from_axis_angle([1.0, 0, 0], np.array([0.1, np.nan]))
    with pytest.raises(PosekitError, match=r"^axis: zero-length axis at index 1$"):
        Q.from_axis_angle(np.array([[1.0, 0, 0], [0, 0, 0]]), 0.1)
    # the result type is the wider of the two arguments'
    assert Q.from_axis_angle(np.ones(3), np.array([0.1], np.float32)).dtype == np.float64
    assert Q.from_axis_angle(np.ones(3, np.float32), np.array([0.1])).dtype == np.float64
    assert Q.from_axis_angle(np.ones(3, np.float32), np.array([0.1], np.float32)).dtype == np.float32
    # radians unless told otherwise: 90° about z
    axis, angle = Q.to_axis_angle(np.array([np.sqrt(0.5), 0, 0, np.sqrt(0.5)]))
    np.testing.assert_allclose(angle, np.pi / 2, rtol=1e-15)
    np.testing.assert_allclose(axis, [0, 0, 1], atol=1e-15)
    _, deg = Q.to_axis_angle(np.array([np.sqrt(0.5), 0, 0, np.sqrt(0.5)]), degrees=True)
    np.testing.assert_allclose(deg, 90.0, rtol=1e-14)


def test_to_euler_range_ends_and_mixed_locks():
    # the first and third angles lie in (−π, π]: a half turn about x comes back as +π, not −π
    assert Q.to_euler(Q.from_euler("xyz", [np.pi, 0.0, 0.0]), "xyz")[0] == np.pi
    assert Q.to_euler(Q.from_euler("xyz", [-np.pi, 0.0, 0.0]), "xyz")[0] == np.pi
    # a batch with one frame in gimbal lock and one not: only the locked frame has its third angle set to 0
    angles = np.array([[0.3, np.pi / 2, 0.2], [0.3, 0.4, 0.2], [0.1, -np.pi / 2, 0.5]])
    q = Q.from_euler("xyz", angles)
    with pytest.warns(Q.GimbalLockWarning) as record:
        out = Q.to_euler(q, "xyz")
    assert not record[0].filename.endswith("quat.py")  # it points at the caller, not at posekit's own line
    assert str(record[0].message) == "to_euler: gimbal lock for seq 'xyz'; one outer angle is set to zero"
    np.testing.assert_allclose(out[1], angles[1], atol=1e-12)
    assert out[0, 2] == 0.0 and out[2, 2] == 0.0
    assert Q.angle_between(Q.from_euler("xyz", out), q).max() < 1e-9
    # proper Euler angles locked at 0 and at π in one batch, with a free one
    zxz = np.array([[0.4, 0.0, 0.3], [0.4, np.pi, 0.3], [0.4, 1.0, 0.3]])
    qz = Q.from_euler("zxz", zxz)
    with pytest.warns(Q.GimbalLockWarning):
        oz = Q.to_euler(qz, "zxz")
    np.testing.assert_allclose(oz[2], zxz[2], atol=1e-12)
    np.testing.assert_allclose(oz[0], [0.7, 0.0, 0.0], atol=1e-12)  # at 0: the sum, in the first angle
    np.testing.assert_allclose(oz[1], [0.1, np.pi, 0.0], atol=1e-12)  # at π: the difference
    assert Q.angle_between(Q.from_euler("zxz", oz), qz).max() < 1e-9


MIXED = [
    ("multiply", lambda a, b: Q.multiply(a, b), _quats, _quats),
    ("angle_between", lambda a, b: Q.angle_between(a, b), _quats, _quats),
    ("rotate", lambda a, b: Q.rotate(a, b), _quats, _vecs),
    ("power", lambda a, b: Q.power(a, b), _quats, lambda d: np.array([0.1, 0.2, 0.3], d)),
]


@pytest.mark.parametrize("label, fn, make_a, make_b", MIXED, ids=[m[0] for m in MIXED])
def test_mixed_float32_and_float64_arguments_give_float64(label, fn, make_a, make_b):
    assert fn(make_a(np.float64), make_b(np.float32)).dtype == np.float64
    assert fn(make_a(np.float32), make_b(np.float64)).dtype == np.float64
    assert fn(make_a(np.float32), make_b(np.float32)).dtype == np.float32


def test_overflow_messages_say_what_overflowed_and_where():
    with pytest.raises(PosekitError) as err:
        Q.exp(np.array([[0.0, 0, 0, 0], [1000.0, 0, 0, 0]]))
    assert str(err.value) == "q: exp(q) overflows float64 at index 1: its norm is e^w with w = 1000.0"
    with pytest.raises(PosekitError) as err:
        Q.exp(np.array([0.0, 1.5e308, 1.5e308, 0.0]))
    assert str(err.value) == "q: exp(q) overflows float64: the angle |v| is beyond the float range"
    with pytest.raises(PosekitError) as err:
        Q.power(np.array([[1.0, 0, 0, 0], [2.0, 0, 0, 0]]), 2000.0)
    assert str(err.value) == ("q, t: q^t overflows float64 at index 1 (t = 2000.0): |q|^t or t times the angle is "
                              "beyond the float range")
    turn = Q.from_axis_angle([0.0, 0.0, 1.0], np.pi / 4)  # (1.7e308, 1.7e308, 0) turned by 45°: y = 2.4e308
    with pytest.raises(PosekitError) as err:
        Q.rotate(np.stack([Q.identity(), turn]), np.array([[1.0, 0, 0], [1.7e308, 1.7e308, 0]]))
    assert str(err.value) == ("v: rotating the vector overflows float64 at index 1 on the way (|v| or |q| · |v| near "
                              "the float range)")


def test_canonical_of_zero_keeps_positive_zeros():
    assert not np.signbit(Q.canonical(np.zeros(4))).any()
    np.testing.assert_array_equal(Q.canonical(np.array([0.0, 0.0, -0.5, 0.5])), [0.0, 0.0, 0.5, -0.5])


@pytest.mark.parametrize("label, fn, make_a, make_b", MIXED, ids=[m[0] for m in MIXED])
def test_mixed_arguments_are_computed_as_float64(label, fn, make_a, make_b):
    # a float32 argument beside a float64 one is widened first: the same bits as passing it as float64
    a32, b64 = make_a(np.float32), make_b(np.float64)
    np.testing.assert_array_equal(fn(a32, b64), fn(a32.astype(np.float64), b64))
    a64, b32 = make_a(np.float64), make_b(np.float32)
    np.testing.assert_array_equal(fn(a64, b32), fn(a64, b32.astype(np.float64)))


def test_non_finite_vectors_and_matrices_are_reported_with_their_values():
    v = np.array([[0.0, 0, 1.0], [np.nan, 0.0, 1.0]])
    assert _msg(lambda: Q.rotate(Q.identity(), v)) == "v: contains NaN or infinity at index 1: [nan, 0.0, 1.0]"
    assert _msg(lambda: Q.from_rotvec(v)) == "rotvec: contains NaN or infinity at index 1: [nan, 0.0, 1.0]"
    assert _msg(lambda: Q.from_matrix(np.stack([np.eye(3), np.full((3, 3), np.nan)]))) == (
        "R: contains NaN or infinity at index 1")
    assert _msg(lambda: Q.power(Q.identity(), "x")) == "t: expected real numbers, got an array of dtype <U1"
    np.testing.assert_array_equal(Q.rotate(Q.identity(2), np.zeros((2, 3))), np.zeros((2, 3)))  # zero is a vector


def test_random_rotations_are_uniform():
    # uniform on the 3-sphere (up to sign): every component has mean 0 and mean square 1/4 (canonical form aside)
    q = Q.random(200_000, rng=3)
    np.testing.assert_allclose(Q.norm(q), 1.0, atol=1e-15)
    signed = q * np.where(np.random.default_rng(4).random(len(q)) < 0.5, -1.0, 1.0)[:, None]
    np.testing.assert_allclose(signed.mean(axis=0), 0.0, atol=0.006)
    np.testing.assert_allclose((q * q).mean(axis=0), 0.25, atol=0.003)
    np.testing.assert_allclose(q[:, 1:].mean(axis=0), 0.0, atol=0.006)  # the vector part is symmetric as drawn
    g = np.random.default_rng(5)
    np.testing.assert_array_equal(Q.random(3, rng=g), Q.random(3, rng=np.random.default_rng(5)))


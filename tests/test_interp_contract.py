"""The contract of posekit.interp, function by function and class by class.

Errors name the bad argument first; float32 keys give float32 values; the caller's arrays are not written; and
the documented closed forms hold: Slerp's constant body rate ``2 log(q_k* q_k+1) / Δ_k``, Squad's Shoemake
control points at uniform spacing, Catmull-Rom tangents and chord slopes of the Hermite positions, zero
acceleration at the ends of the natural curves.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from contract_helpers import error_message as _message
from contract_helpers import z_rotations as _z

from posekit import quat as Q
from posekit.errors import ConvergenceError
from posekit.interp import PositionCurve, RotationSpline, Slerp, Squad, nlerp, slerp

UNIT = np.array([0.5, 0.5, 0.5, 0.5])
ID = np.array([1.0, 0.0, 0.0, 0.0])
NAN4 = np.array([np.nan, 0.0, 0.0, 1.0])
CURVES = [Slerp, Squad, RotationSpline]




# ---------------------------------------------------------------- slerp and nlerp
@pytest.mark.parametrize("fn", [slerp, nlerp])
def test_pairwise_errors_name_the_argument(fn):
    assert _message(lambda: fn(NAN4, UNIT, 0.5)).startswith("q0: ")
    assert _message(lambda: fn(UNIT, NAN4, 0.5)).startswith("q1: ")
    assert _message(lambda: fn(np.zeros(4), UNIT, 0.5)).startswith("q0: ")
    assert _message(lambda: fn(UNIT, np.zeros(4), 0.5)).startswith("q1: ")
    assert _message(lambda: fn(UNIT, ID, np.nan)).startswith("t: contains NaN or infinity")
    assert _message(lambda: fn(np.zeros(5), UNIT, 0.5)).startswith("q0: expected ")
    assert _message(lambda: fn(UNIT, np.zeros(3), 0.5)).startswith("q1: expected ")
    assert _message(lambda: fn(UNIT, ID, "half")).startswith("t: expected ")
    msg = _message(lambda: fn(np.tile(UNIT, (2, 1)), np.tile(ID, (3, 1)), 0.5))
    assert msg == "q0, q1 and t: leading shapes (2,), (3,) and () do not broadcast", msg
    msg = _message(lambda: fn(np.tile(UNIT, (2, 1)), ID, [[0.1, 0.2, 0.3]] * 4))
    assert msg.startswith("q0, q1 and t: leading shapes (2,), () and (4, 3)"), msg
    # the bad element is located in the broadcast batch
    q0 = np.tile(UNIT, (3, 1))
    q0[2] = np.nan
    assert re.match(r"^q0: contains NaN or infinity at index 2\b", _message(lambda: fn(q0, ID, 0.5)))
    t = np.array([0.1, np.inf, 0.3])
    assert re.match(r"^t: contains NaN or infinity at index 1\b", _message(lambda: fn(UNIT, ID, t)))


@pytest.mark.parametrize("fn", [slerp, nlerp])
def test_pairwise_dtype_rule_and_untouched_inputs(fn):
    a32, b32 = UNIT.astype(np.float32), _z([70.0]).astype(np.float32)[0]
    assert fn(a32, b32, 0.5).dtype == np.float32  # a scalar t never changes the type
    assert fn(a32, b32, np.float64(0.5)).dtype == np.float32
    assert fn(a32, b32, np.array([0.2, 0.5])).dtype == np.float64  # a float64 array t does
    assert fn(a32, b32, np.array([0.2, 0.5], np.float32)).dtype == np.float32
    assert fn(UNIT, ID, 0.5).dtype == np.float64
    a, b, t = np.tile(UNIT, (3, 1)) * 2, _z([0.0, 50.0, 100.0]), np.array([0.0, 0.5, 1.0])
    copies = [a.copy(), b.copy(), t.copy()]
    out = fn(a, b, t)
    for x, y in zip((a, b, t), copies):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_allclose(Q.norm(out), 1.0, atol=1e-15)
    assert out.shape == (3, 4)


def test_slerp_closed_form_along_one_axis():
    # about z from 0° to 100°: slerp at t is the rotation by 100 t degrees; nlerp meets it at 0, ½ and 1 only
    t = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_allclose(slerp(_z(0.0), _z(100.0), t), _z(100.0 * t), atol=1e-15)
    n = nlerp(_z(0.0), _z(100.0), t)
    assert Q.angle_between(n[[0, 2, 4]], _z([0.0, 50.0, 100.0])).max() < 1e-15
    assert Q.angle_between(n[1], _z(25.0))[()] > 1e-3
    # the shorter arc: q1 and −q1 give the same rotations
    assert Q.angle_between(slerp(_z(0.0), -_z(100.0), t), _z(100.0 * t)).max() < 1e-15


# ---------------------------------------------------------------- key-frame curves
@pytest.mark.parametrize("cls", CURVES)
def test_curve_construction_errors(cls):
    t3 = [0.0, 1.0, 2.0]
    assert _message(lambda: cls(t3, _z([0.0, 10.0]))) == "quats: expected shape (3, 4) to match the 3 times, got (2, 4)"
    assert _message(lambda: cls(t3, _z([0.0, 10.0, 20.0])[None])).startswith("quats: expected shape (3, 4)")
    bad = _z([0.0, 10.0, 20.0])
    bad[1] = np.nan
    assert _message(lambda: cls(t3, bad)).startswith("quats: ")
    bad[1] = 0.0
    assert _message(lambda: cls(t3, bad)).startswith("quats: ")
    assert _message(lambda: cls([0.0], _z([0.0]))) == "times: expected at least 2 times, got 1"
    assert _message(lambda: cls([0.0, 0.0, 1.0], _z([0.0, 1.0, 2.0]))).startswith("times: must be strictly increasing")
    assert _message(lambda: cls(t3, np.zeros((3, 5)))).startswith("quats: expected ")


@pytest.mark.parametrize("cls", CURVES)
def test_curve_queries_and_derivative_argument(cls):
    c = cls([0.0, 1.0, 2.0], _z([0.0, 30.0, 50.0]))
    for d in (3, -1, True, 1.0, "1", None):
        assert _message(lambda d=d: c([0.5], derivative=d)) == f"derivative: expected one of [0, 1, 2], got {d!r}"
    assert c([0.5], derivative=np.int64(1)).shape == (1, 3)
    msg = _message(lambda: c(np.array([[0.5, 2.5]])))
    assert msg == ("query_times: 2.5 at index (0, 1) is outside the key range [0.0, 2.0]; pass extrapolate=True to "
                   "evaluate beyond the end keys"), msg
    assert _message(lambda: c([-0.5])).startswith("query_times: -0.5 at index 0 is outside the key range")
    assert _message(lambda: c([0.5, np.nan])).startswith("query_times: contains NaN or infinity at index 1")
    assert _message(lambda: c("x")).startswith("query_times: expected ")
    assert c(np.full((2, 3), 0.5)).shape == (2, 3, 4)
    assert c(np.full((2, 3), 0.5), derivative=1).shape == (2, 3, 3)
    assert c(0.5).shape == (4,)
    e = cls([0.0, 1.0, 2.0], _z([0.0, 30.0, 50.0]), extrapolate=1)
    assert e.extrapolate is True and e([2.5]).shape == (1, 4)
    assert repr(c) == f"{cls.__name__}(3 keys, t = 0 .. 2 s)"
    assert repr(e) == f"{cls.__name__}(3 keys, t = 0 .. 2 s, extrapolate)"
    assert len(c) == 3


@pytest.mark.parametrize("cls", CURVES)
def test_curve_dtype_keys_and_untouched_inputs(cls):
    t = np.array([0.0, 1.0, 2.5])
    q = _z([0.0, 30.0, 50.0]) * np.array([1.0, -1.0, 1.0])[:, None] * 3  # unnormalised, a sign flip
    q_before, t_before = q.copy(), t.copy()
    c = cls(t, q)
    np.testing.assert_array_equal(q, q_before)
    np.testing.assert_array_equal(t, t_before)
    np.testing.assert_allclose(c.quats, _z([0.0, 30.0, 50.0]), atol=1e-15)  # normalised and unwrapped
    assert c([0.5]).dtype == np.float64
    c32 = cls(t, q.astype(np.float32))
    assert c32([0.5]).dtype == np.float32 and c32([0.5], derivative=1).dtype == np.float32
    assert Q.angle_between(c(t), c.quats).max() < 1e-12  # through the keys


def test_slerp_rates_are_the_chord_rates():
    # 90° about z over 2 s, then 30° about z over 0.5 s: ω = (0, 0, π/4) then (0, 0, π/3) rad/s, α = 0
    c = Slerp([0.0, 2.0, 2.5], _z([0.0, 90.0, 120.0]))
    w = c([0.3, 1.9, 2.1, 2.4], derivative=1)
    np.testing.assert_allclose(w, [[0, 0, np.pi / 4]] * 2 + [[0, 0, np.pi / 3]] * 2, atol=1e-14)
    np.testing.assert_array_equal(c([0.3, 2.2], derivative=2), np.zeros((2, 3)))
    np.testing.assert_allclose(c([1.0]), _z([45.0]), atol=1e-15)


def test_squad_control_points():
    rng = np.random.default_rng(4)
    q = Q.unwrap(Q.normalize(Q.identity(6) + 0.3 * rng.normal(size=(6, 4))))
    c = Squad(np.arange(6.0), q)  # uniform spacing: a_k = b_k = q_k exp(−(L⁺_k + L⁻_k) / 4) (Shoemake)
    lp = Q.log(Q.multiply(Q.conjugate(c.quats[1:-1]), c.quats[2:]))
    lm = Q.log(Q.multiply(Q.conjugate(c.quats[1:-1]), c.quats[:-2]))
    shoemake = Q.multiply(c.quats[1:-1], Q.exp(-(lp + lm) / 4))
    assert Q.angle_between(c.a[1:-1], shoemake).max() < 1e-12
    assert Q.angle_between(c.b[1:-1], shoemake).max() < 1e-12
    np.testing.assert_array_equal(c.a[0], c.quats[0])
    np.testing.assert_array_equal(c.b[-1], c.quats[-1])
    # keys on one geodesic at constant angular speed: a = b = q and the curve is slerp, for any spacing
    t = np.array([0.0, 0.5, 2.0, 2.2])
    g = Squad(t, _z(40.0 * t))
    assert Q.angle_between(g.a, g.quats).max() < 1e-12 and Q.angle_between(g.b, g.quats).max() < 1e-12
    x = np.linspace(0.0, 2.2, 23)
    assert Q.angle_between(g(x), _z(40.0 * x)).max() < 1e-12
    np.testing.assert_allclose(g(x, derivative=1), np.tile([0, 0, np.radians(40.0)], (23, 1)), atol=1e-12)


def test_rotation_spline_is_natural_at_the_ends_and_reports_its_rates():
    rng = np.random.default_rng(2)
    t = np.cumsum(rng.uniform(0.5, 1.5, 7))
    q = Q.from_rotvec(np.cumsum(rng.normal(scale=0.3, size=(7, 3)), axis=0))
    c = RotationSpline(t, q)
    np.testing.assert_allclose(c(t[[0, -1]], derivative=2), np.zeros((2, 3)), atol=1e-9)
    np.testing.assert_allclose(c(t, derivative=1), c.angular_rates, atol=1e-9)
    with pytest.raises(ConvergenceError, match=r"did not converge in 0 Newton steps"):
        RotationSpline(t, q, max_iter=0)


# ---------------------------------------------------------------- positions
def test_position_curve_errors():
    t = [0.0, 1.0, 2.0]
    assert _message(lambda: PositionCurve(t, np.zeros((3, 3)), kind="cubic")) == (
        "kind: expected one of ['linear', 'hermite', 'natural'], got 'cubic'")
    assert _message(lambda: PositionCurve(t, np.zeros((2, 3)))) == (
        "points: expected shape (3, D) to match the times, got (2, 3)")
    assert _message(lambda: PositionCurve(t, np.zeros(3))) == (
        "points: expected shape (3, D) to match the times, got (3,)")
    p = np.zeros((3, 3))
    p[1, 2] = np.inf
    assert _message(lambda: PositionCurve(t, p)).startswith("points: contains NaN or infinity")
    assert _message(lambda: PositionCurve([1.0], np.zeros((1, 3)))) == "times: expected at least 2 times, got 1"
    c = PositionCurve(t, np.zeros((3, 2)))
    assert _message(lambda: c([0.5], derivative=3)) == "derivative: expected one of [0, 1, 2], got 3"
    assert _message(lambda: c([3.0])).startswith("query_times: 3.0 at index 0 is outside the key range [0.0, 2.0]")
    assert PositionCurve(t, np.zeros((3, 2)), extrapolate=True)([3.0]).shape == (1, 2)


def test_position_curve_closed_forms():
    t = np.array([0.0, 1.0, 3.0, 4.0])
    p = np.array([[0.0], [2.0], [3.0], [7.0]])
    lin = PositionCurve(t, p, "linear")
    np.testing.assert_allclose(lin([0.5, 2.0, 3.5]), [[1.0], [2.5], [5.0]], atol=1e-15)
    np.testing.assert_allclose(lin([0.5, 2.0, 3.5], derivative=1), [[2.0], [0.5], [4.0]], atol=1e-15)
    her = PositionCurve(t, p, "hermite")
    # Catmull-Rom tangents inside ((3 − 0) / 3 = 1 at t = 1, (7 − 2) / 3 at t = 3), chord slopes at the ends
    np.testing.assert_allclose(her(t, derivative=1)[:, 0], [2.0, 1.0, 5.0 / 3.0, 4.0], atol=1e-14)
    np.testing.assert_allclose(her(t), p, atol=1e-15)
    nat = PositionCurve(t, p, "natural")
    np.testing.assert_allclose(nat(t[[0, -1]], derivative=2), np.zeros((2, 1)), atol=1e-13)
    np.testing.assert_allclose(nat(t), p, atol=1e-14)
    # C2: the second derivative agrees from both sides of an interior key
    eps = 1e-7
    left, right = nat([1.0 - eps, 1.0 + eps], derivative=2)[:, 0]
    assert abs(left - right) < 1e-5
    # extrapolation continues the end segments: linear keeps the chord, Hermite its cubic
    ext = PositionCurve(t, p, "linear", extrapolate=True)
    np.testing.assert_allclose(ext([5.0, -1.0]), [[11.0], [-2.0]], atol=1e-14)
    before = p.copy()
    PositionCurve(t, p, "natural")
    np.testing.assert_array_equal(p, before)


def test_pairwise_mixed_dtypes_and_batch_shapes_in_the_message():
    f32, f64 = np.float32, np.float64
    a, b = UNIT, _z(70.0)
    assert slerp(a.astype(f64), b.astype(f32), 0.5).dtype == f64
    assert slerp(a.astype(f32), b.astype(f64), 0.5).dtype == f64
    assert slerp(a.astype(f64), b.astype(f32), np.array([0.5], f32)).dtype == f64
    assert slerp(a.astype(f32), b.astype(f64), np.array([0.5], f32)).dtype == f64
    msg = _message(lambda: slerp(np.ones((2, 3, 4)), np.ones((4, 4)), 0.5))
    assert msg == "q0, q1 and t: leading shapes (2, 3), (4,) and () do not broadcast", msg


@pytest.mark.parametrize("cls", CURVES)
def test_float32_keys_are_computed_in_float64(cls):
    rng = np.random.default_rng(6)
    t = np.array([0.0, 0.7, 1.5, 2.0])
    q32 = Q.normalize(Q.identity(4) + 0.3 * rng.normal(size=(4, 4))).astype(np.float32)
    x = np.linspace(0.0, 2.0, 9)
    np.testing.assert_array_equal(cls(t, q32)(x), cls(t, q32.astype(np.float64))(x).astype(np.float32))


def test_rates_beyond_the_float_range_are_errors_that_say_where():
    slow = Slerp([0.0, 5e-309, 1.0], _z([0.0, 90.0, 100.0]))  # 90° in 5e-309 s: 3e308 rad/s
    assert _message(lambda: slow([0.5, 1e-309], derivative=1)) == (
        "derivative: the angular velocity at query time 1e-309 at index 1 is beyond the float64 range (keys too "
        "close in time for their rotation)")
    sq = Squad([0.0, 1e-160, 1.0], _z([0.0, 90.0, 100.0]))
    assert _message(lambda: sq([0.5, 1e-161], derivative=2)) == (
        "derivative: the angular acceleration at query time 1e-161 at index 1 is beyond the float64 range (keys "
        "too close in time for their rotation)")


def test_rotation_spline_rates_scale_exactly_with_time():
    # the equations are solved in a power-of-two time unit: doubling every time halves the rates to the bit
    rng = np.random.default_rng(9)
    t = np.cumsum(rng.uniform(0.5, 1.5, 6)) * 8.0
    q = Q.from_rotvec(np.cumsum(rng.normal(scale=0.3, size=(6, 3)), axis=0))
    c, c2 = RotationSpline(t, q), RotationSpline(2 * t, q)
    np.testing.assert_array_equal(c2.angular_rates, c.angular_rates / 2)
    np.testing.assert_allclose(c(t, derivative=1), c.angular_rates, atol=1e-12)
    with pytest.raises(ConvergenceError) as err:
        RotationSpline(t, q, max_iter=0)
    assert str(err.value) == ("RotationSpline: the angular-rate equations did not converge in 0 Newton steps (keys "
                              "too far apart for their spacing; add keys or use Squad)")


def test_position_curve_keeps_its_kind_and_computes_in_float64():
    t = np.array([0.0, 1.0, 2.5, 3.0])
    p32 = np.random.default_rng(1).normal(size=(4, 3)).astype(np.float32)
    x = np.linspace(0.0, 3.0, 7)
    for kind in PositionCurve.KINDS:
        c = PositionCurve(t, p32, kind)
        assert c.kind == kind
        np.testing.assert_array_equal(c(x), PositionCurve(t, p32.astype(np.float64), kind)(x))
    assert _message(lambda: PositionCurve(t, "far")).startswith("points: expected ")


@pytest.mark.parametrize("fn", [slerp, nlerp])
def test_pairwise_mixed_arguments_are_computed_as_float64(fn):
    rng = np.random.default_rng(17)
    a = Q.normalize(rng.normal(size=(50, 4)))
    b = Q.normalize(rng.normal(size=(50, 4)))
    t = rng.uniform(-0.5, 1.5, 50)
    f32 = np.float32
    np.testing.assert_array_equal(fn(a, b.astype(f32), t), fn(a, b.astype(f32).astype(float), t))
    np.testing.assert_array_equal(fn(a.astype(f32), b, t), fn(a.astype(f32).astype(float), b, t))
    np.testing.assert_array_equal(fn(a, b, t.astype(f32)), fn(a, b, t.astype(f32).astype(float)))


def test_float32_points_whose_differences_round_in_float32():
    # 1.5 − 2**24 needs 25 bits: float32 arithmetic would round it, the curve computes in float64
    t = np.array([0.0, 1.0, 2.0, 3.0])
    p32 = np.array([[2.0**24], [1.5], [3.0], [0.25]], np.float32)
    x = np.linspace(0.0, 3.0, 13)
    for kind in PositionCurve.KINDS:
        np.testing.assert_array_equal(PositionCurve(t, p32, kind)(x, derivative=1),
                                      PositionCurve(t, p32.astype(np.float64), kind)(x, derivative=1))

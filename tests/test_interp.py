"""Tests of posekit.interp: two-key slerp / nlerp and the key-frame curves Slerp, Squad, RotationSpline."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import posekit.quat as Q
from posekit.errors import ConvergenceError, PosekitError
from posekit.interp import PositionCurve, RotationSpline, Slerp, Squad, nlerp, slerp

CURVES = [Slerp, Squad, RotationSpline]


def same_rotation(a, b, atol):
    """Max geodesic angle between a and b (sign-insensitive) is below atol."""
    return float(np.max(Q.angle_between(a, b))) <= atol


def body_rate_fd(curve, x, eps=1e-6):
    """Central-difference body angular velocity 2 vec(q* dq/dt)."""
    dq = (curve(x + eps) - curve(x - eps)) / (2 * eps)
    return 2 * Q.multiply(Q.conjugate(curve(x)), dq)[..., 1:]


def random_keys(rng, n, jitter=0.0, step=0.6):
    """Keys of a random walk (rotation steps of about `step` rad) at times with relative jitter."""
    times = np.cumsum(1.0 + jitter * rng.uniform(-1, 1, n))
    steps = Q.from_rotvec(rng.normal(scale=step / np.sqrt(3), size=(n, 3)))
    q = np.empty((n, 4))
    q[0] = Q.random((), rng)
    for i in range(1, n):
        q[i] = Q.multiply(q[i - 1], steps[i])
    q *= np.where(rng.random(n) < 0.5, -1.0, 1.0)[:, None]  # random signs: the curves must unwrap
    return times, q


# ---------------------------------------------------------------------------------------------- slerp vs kornia
def test_slerp_matches_kornia_float64():
    import torch
    from kornia.geometry.quaternion import Quaternion

    rng = np.random.default_rng(0)
    n = 5000
    q0, q1 = Q.random(n, rng), Q.random(n, rng)
    for t in (rng.random(n), rng.uniform(-0.5, 1.5, n)):
        ref = Quaternion(torch.from_numpy(q0)).slerp(Quaternion(torch.from_numpy(q1)), torch.from_numpy(t))
        ref = ref.data.numpy()
        ours = slerp(q0, q1, t)
        # kornia computes q0 * exp(t log(q0^-1 q1)) with the shorter arc: the same sign as ours
        np.testing.assert_allclose(ours, ref, atol=1e-10, rtol=0)


# ---------------------------------------------------------------------------------------------- slerp properties
def test_slerp_exact_at_ends_and_shortest_arc():
    rng = np.random.default_rng(1)
    q0, q1 = Q.random(1000, rng), Q.random(1000, rng)
    np.testing.assert_array_equal(slerp(q0, q1, 0.0), q0)
    flip = np.where(np.sum(q0 * q1, axis=-1) < 0, -1.0, 1.0)[:, None]
    np.testing.assert_array_equal(slerp(q0, q1, 1.0), flip * q1)
    # the path is the shorter one: the rotation angle between q0 and the result never exceeds that of q0 -> q1
    mid = slerp(q0, q1, 0.5)
    np.testing.assert_allclose(Q.angle_between(q0, mid), Q.angle_between(q0, q1) / 2, atol=1e-12)


def test_slerp_geodesic_constant_speed():
    rng = np.random.default_rng(2)
    n = 2000
    q0, q1 = Q.random(n, rng), Q.random(n, rng)
    t = rng.random(n)
    q = slerp(q0, q1, t)
    theta = Q.angle_between(q0, q1)
    np.testing.assert_allclose(Q.angle_between(q0, q), t * theta, atol=1e-11)
    np.testing.assert_allclose(Q.angle_between(q, q1), (1 - t) * theta, atol=1e-11)
    # equals the defining formula q0 (q0* q1)^t with the shorter representative
    rel = Q.multiply(Q.conjugate(q0), q1)
    rel = rel * np.where(rel[:, :1] < 0, -1.0, 1.0)
    np.testing.assert_allclose(q, Q.multiply(q0, Q.power(rel, t)), atol=1e-13)


def test_slerp_sign_invariance_and_unit_norm():
    rng = np.random.default_rng(3)
    q0, q1 = Q.random(500, rng), Q.random(500, rng)
    t = rng.uniform(-1, 2, 500)
    ref = slerp(q0, q1, t)
    np.testing.assert_allclose(np.linalg.norm(ref, axis=-1), 1.0, atol=1e-15)
    np.testing.assert_allclose(slerp(q0, -q1, t), ref, atol=1e-15)
    np.testing.assert_allclose(slerp(-q0, q1, t), -ref, atol=1e-15)
    # non-unit inputs are normalised
    np.testing.assert_allclose(slerp(3.0 * q0, 0.2 * q1, t), ref, atol=1e-14)


def test_slerp_extrapolates_on_the_geodesic():
    rng = np.random.default_rng(4)
    q0, q1 = Q.random(300, rng), Q.random(300, rng)
    rel = Q.multiply(Q.conjugate(q0), q1)
    rel = rel * np.where(rel[:, :1] < 0, -1.0, 1.0)
    for t in (-1.0, -0.25, 1.5, 3.0):
        np.testing.assert_allclose(slerp(q0, q1, t), Q.multiply(q0, Q.power(rel, t)), atol=1e-12)


def test_slerp_nearly_equal_and_antipodal():
    rng = np.random.default_rng(5)
    n = 400
    q0 = Q.random(n, rng)
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    t = rng.random(n)
    q1 = Q.multiply(q0, Q.from_rotvec(1e-9 * axis))
    for other in (q1, -q1):  # -q1: the same rotation with the opposite sign (4-vectors nearly antipodal)
        out = slerp(q0, other, t)
        assert np.isfinite(out).all()
        np.testing.assert_allclose(np.linalg.norm(out, axis=-1), 1.0, atol=1e-15)
        np.testing.assert_allclose(out, Q.multiply(q0, Q.from_rotvec(1e-9 * t[:, None] * axis)), atol=1e-16)
    # identical inputs
    np.testing.assert_allclose(slerp(q0, q0, t), q0, atol=2.3e-16, rtol=0)
    # exactly a half turn apart (dot = 0): still unit, halfway angle pi/2
    half = Q.multiply(q0, Q.from_rotvec(np.pi * axis))
    mid = slerp(q0, half, 0.5)
    np.testing.assert_allclose(Q.angle_between(q0, mid), np.pi / 2, atol=1e-12)


@pytest.mark.parametrize(
    "s0, s1, st_",
    [((), (), ()), ((7,), (7,), (7,)), ((3, 5), (5,), ()), ((1, 4), (6, 1), (6, 4)), ((2,), (), (3, 2))],
)
def test_slerp_nlerp_broadcast_shapes(s0, s1, st_):
    rng = np.random.default_rng(6)
    q0, q1, t = Q.random(s0, rng), Q.random(s1, rng), rng.random(st_)
    shape = np.broadcast_shapes(s0, s1, st_)
    for f in (slerp, nlerp):
        out = f(q0, q1, t)
        assert out.shape == shape + (4,)
        b0 = np.broadcast_to(q0, shape + (4,)).reshape(-1, 4)
        b1 = np.broadcast_to(q1, shape + (4,)).reshape(-1, 4)
        bt = np.broadcast_to(t, shape).ravel()
        np.testing.assert_allclose(out.reshape(-1, 4), f(b0, b1, bt), atol=0)


def test_float32_in_float32_out():
    rng = np.random.default_rng(7)
    q0, q1 = Q.random(10, rng).astype(np.float32), Q.random(10, rng).astype(np.float32)
    out = slerp(q0, q1, 0.3)
    assert out.dtype == np.float32
    np.testing.assert_allclose(out, slerp(q0.astype(np.float64), q1.astype(np.float64), 0.3), atol=1e-6)


def test_nlerp_properties():
    rng = np.random.default_rng(8)
    n = 1000
    q0, q1 = Q.random(n, rng), Q.random(n, rng)
    t = rng.random(n)
    out = nlerp(q0, q1, t)
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), 1.0, atol=1e-15)
    np.testing.assert_array_equal(nlerp(q0, q1, 0.0), q0)
    flip = np.where(np.sum(q0 * q1, axis=-1) < 0, -1.0, 1.0)[:, None]
    np.testing.assert_array_equal(nlerp(q0, q1, 1.0), flip * q1)
    # same great arc as slerp: the angles from both ends add up to the whole angle
    theta = Q.angle_between(q0, q1)
    np.testing.assert_allclose(Q.angle_between(q0, out) + Q.angle_between(out, q1), theta, atol=1e-11)
    # halfway, by symmetry, nlerp and slerp agree; elsewhere nlerp is not at constant speed
    np.testing.assert_allclose(nlerp(q0, q1, 0.5), slerp(q0, q1, 0.5), atol=1e-15)
    big = theta > 2.0
    t3 = np.full(n, 0.25)
    assert np.all(np.abs(Q.angle_between(q0, nlerp(q0, q1, t3))[big] - 0.25 * theta[big]) > 1e-3)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    t=st.floats(-2.0, 3.0, allow_nan=False),
    scale0=st.floats(1e-3, 1e3),
    scale1=st.floats(1e-3, 1e3),
)
def test_slerp_properties_hypothesis(seed, t, scale0, scale1):
    rng = np.random.default_rng(seed)
    q0, q1 = Q.random((), rng), Q.random((), rng)
    out = slerp(scale0 * q0, -scale1 * q1, t)
    assert abs(np.linalg.norm(out) - 1.0) < 1e-14
    # reversal symmetry: slerp(q0, q1, t) is slerp(q1, q0, 1 - t) as a rotation
    assert same_rotation(out, slerp(q1, q0, 1.0 - t), 1e-7)
    # the angle from q0 is |t| theta modulo the full turn of the geodesic
    theta = float(Q.angle_between(q0, q1))
    expect = abs(t) * theta % (2 * np.pi)
    expect = min(expect, 2 * np.pi - expect)
    assert abs(float(Q.angle_between(q0, out)) - expect) < 1e-7


def test_slerp_validation():
    q = Q.random(3, 0)
    with pytest.raises(PosekitError, match=r"q0: .*norm 0 at index 1"):
        slerp(np.array([[1.0, 0, 0, 0], [0, 0, 0, 0], [1, 0, 0, 0]]), q, 0.5)
    with pytest.raises(PosekitError, match=r"q1: contains NaN"):
        nlerp(q, np.array([1.0, np.nan, 0, 0]), 0.5)
    with pytest.raises(PosekitError, match=r"t: contains NaN or infinity at index 2"):
        slerp(q, q, np.array([0.1, 0.2, np.inf]))
    with pytest.raises(PosekitError, match=r"do not broadcast"):
        slerp(q, Q.random(4, 0), 0.5)
    with pytest.raises(PosekitError, match=r"q1: expected quaternions"):
        slerp(q, np.zeros((3, 3)), 0.5)
    with pytest.raises(ValueError, match=r"t: expected real numbers"):
        slerp(q, q, "half")


# ---------------------------------------------------------------------------------------------- key-frame curves
@pytest.mark.parametrize("cls", CURVES)
@pytest.mark.parametrize("jitter", [0.0, 0.6])
def test_curves_pass_through_keys(cls, jitter):
    rng = np.random.default_rng(10)
    times, q = random_keys(rng, 40, jitter)
    curve = cls(times, q)
    np.testing.assert_array_equal(curve.times, times)
    assert same_rotation(curve.quats, q, 1e-15)
    assert np.all(np.sum(curve.quats[1:] * curve.quats[:-1], axis=-1) >= 0)  # unwrapped
    out = curve(times)
    np.testing.assert_allclose(out, curve.quats, atol=1e-12, rtol=0)
    np.testing.assert_array_equal(out[:-1], curve.quats[:-1])  # exactly, where a segment starts
    assert same_rotation(out, q, 1e-12)
    x = np.linspace(times[0], times[-1], 777)
    np.testing.assert_allclose(np.linalg.norm(curve(x), axis=-1), 1.0, atol=1e-14)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(2, 12),
    jitter=st.floats(0.0, 0.9),
    step=st.floats(1e-6, 2.5),
    which=st.sampled_from(CURVES),
)
def test_curves_hypothesis(seed, n, jitter, step, which):
    rng = np.random.default_rng(seed)
    times, q = random_keys(rng, n, jitter, step)
    curve = which(times, q)
    assert same_rotation(curve(times), q, 1e-12)
    x = np.linspace(times[0], times[-1], 97)
    out = curve(x)
    assert np.all(np.abs(np.linalg.norm(out, axis=-1) - 1.0) < 1e-14)
    assert np.isfinite(curve(x, derivative=1)).all() and np.isfinite(curve(x, derivative=2)).all()
    if n == 2:  # two keys: every curve is the slerp between them
        np.testing.assert_allclose(out, Slerp(times, q)(x), atol=1e-12)


@pytest.mark.parametrize("cls", CURVES)
def test_curve_query_shapes(cls):
    rng = np.random.default_rng(11)
    times, q = random_keys(rng, 6)
    curve = cls(times, q)
    x = rng.uniform(times[0], times[-1], (2, 3))
    assert curve(x).shape == (2, 3, 4)
    assert curve(x, derivative=1).shape == (2, 3, 3)
    assert curve(x, derivative=2).shape == (2, 3, 3)
    assert curve(float(times[2])).shape == (4,)
    np.testing.assert_array_equal(curve(x)[1, 2], curve(x[1, 2]))


@pytest.mark.parametrize("cls", CURVES + [PositionCurve])
def test_unsorted_and_clustered_queries(cls):
    """The interval search (hint, bucket grid, binary search) gives the same segment for any query order, also
    for strongly clustered key times; checked against numpy's searchsorted."""
    rng = np.random.default_rng(14)
    n = 300
    times = np.cumsum(rng.exponential(1.0, n) ** 4 + 1e-6)
    times[100:110] = times[99] + 1e-9 * np.arange(1, 11)  # a tight cluster
    times[110:] += times[109] - times[110] + 0.5
    u = 20 * times / times[-1]  # a smooth motion sampled at these times
    q = Q.from_rotvec(np.stack([np.sin(0.3 * u), np.cos(0.2 * u), 0.1 * u], axis=1))
    curve = cls(times, q if cls is not PositionCurve else rng.normal(size=(n, 3)))
    x = np.concatenate([times, rng.uniform(times[0], times[-1], 3000), times[95:115] + 1e-10])
    perm = rng.permutation(x.size)
    ref = curve(np.sort(x))[np.argsort(np.argsort(x))]
    np.testing.assert_array_equal(curve(x[perm]), ref[perm])
    np.testing.assert_array_equal(curve(x), ref)
    if cls is Slerp:  # the segment found is numpy's (right-continuous) interval: piecewise rate
        k = np.clip(np.searchsorted(times, x, side="right") - 1, 0, n - 2)
        np.testing.assert_allclose(curve(x, derivative=1), 2 * curve._log[k] / np.diff(times)[k][:, None], rtol=1e-15)


@pytest.mark.parametrize("cls", CURVES)
@pytest.mark.parametrize("jitter", [0.0, 0.6])
def test_curve_derivatives_match_finite_differences(cls, jitter):
    rng = np.random.default_rng(12)
    times, q = random_keys(rng, 25, jitter, step=1.0)
    curve = cls(times, q)
    # stay clear of the keys, where Slerp's velocity and Squad's acceleration jump
    seg = rng.integers(0, len(times) - 1, 400)
    x = times[seg] + rng.uniform(0.05, 0.95, 400) * np.diff(times)[seg]
    w = curve(x, derivative=1)
    scale_w = np.abs(w).max()
    np.testing.assert_allclose(w, body_rate_fd(curve, x), atol=1e-7 * scale_w)
    eps = 1e-6
    a = curve(x, derivative=2)
    a_fd = (curve(x + eps, derivative=1) - curve(x - eps, derivative=1)) / (2 * eps)
    np.testing.assert_allclose(a, a_fd, atol=1e-7 * max(scale_w, np.abs(a).max()))


def test_slerp_curve_velocity_is_the_chord_rate():
    rng = np.random.default_rng(13)
    times, q = random_keys(rng, 10, 0.5)
    curve = Slerp(times, q)
    qq = curve.quats
    rate = Q.to_rotvec(Q.multiply(Q.conjugate(qq[:-1]), qq[1:])) / np.diff(times)[:, None]
    mid = 0.5 * (times[:-1] + times[1:])
    np.testing.assert_allclose(curve(mid, derivative=1), rate, atol=1e-13)
    np.testing.assert_array_equal(curve(mid, derivative=2), 0.0)
    np.testing.assert_allclose(curve(mid), slerp(qq[:-1], qq[1:], 0.5), atol=1e-15)


def _one_sided_jump(curve, times, derivative, eps):
    inner = times[1:-1]
    return np.abs(curve(inner + eps, derivative) - curve(inner - eps, derivative)).max(axis=-1)


@pytest.mark.parametrize("jitter", [0.0, 0.3, 0.8])
def test_squad_angular_velocity_continuous_at_keys(jitter):
    """One-sided limits of ω at interior keys. With ε = 1e-7 s, a C1 curve's ω moves by at most 2ε·max|α|
    between the two evaluation points, plus rounding (~1e-15 relative per evaluation, amplified by 1/Δ); a jump
    would show as a difference of the order of |ω| itself (see test_plain_squad_is_not_c1_on_jittered_times)."""
    rng = np.random.default_rng(20 + int(10 * jitter))
    times, q = random_keys(rng, 60, jitter, step=0.8)
    curve = Squad(times, q)
    eps = 1e-7
    alpha = np.abs(curve(np.linspace(times[0], times[-1], 20001), derivative=2)).max()
    jump = _one_sided_jump(curve, times, 1, eps)
    assert jump.max() <= 2 * eps * alpha * 1.5 + 1e-12
    # the value at the key itself is the common limit
    w_key = curve(times[1:-1], derivative=1)
    np.testing.assert_allclose(w_key, curve(times[1:-1] - eps, derivative=1), atol=2 * eps * alpha * 1.5 + 1e-12)
    # and it is the documented Catmull-Rom rate 2 (L+ - L-) / (Δ_{k-1} + Δ_k)
    qq = curve.quats
    lp = Q.log(Q.multiply(Q.conjugate(qq[1:-1]), qq[2:]))[:, 1:]
    lm = Q.log(Q.multiply(Q.conjugate(qq[1:-1]), qq[:-2]))[:, 1:]
    expect = 2 * (lp - lm) / (times[2:] - times[:-2])[:, None]
    np.testing.assert_allclose(w_key, expect, atol=1e-12)


def _plain_squad(times, q, x):
    """Shoemake's SQUAD with the uniform intermediate quaternions, written out with slerp (reference)."""
    q = Q.unwrap(q)
    n = len(q)
    s = q.copy()
    for i in range(1, n - 1):
        lp = Q.log(Q.multiply(Q.conjugate(q[i]), q[i + 1]))
        lm = Q.log(Q.multiply(Q.conjugate(q[i]), q[i - 1]))
        s[i] = Q.multiply(q[i], Q.exp(-(lp + lm) / 4))
    k = np.clip(np.searchsorted(times, x, side="right") - 1, 0, n - 2)
    h = (x - times[k]) / (times[k + 1] - times[k])

    def slerp_noflip(a, b, u):
        rel = Q.multiply(Q.conjugate(a), b)
        return Q.multiply(a, Q.exp(u[:, None] * Q.log(rel)))

    return slerp_noflip(slerp_noflip(q[k], q[k + 1], h), slerp_noflip(s[k], s[k + 1], h), 2 * h * (1 - h))


def test_squad_uniform_is_shoemakes_squad():
    rng = np.random.default_rng(30)
    times, q = random_keys(rng, 30, 0.0, step=0.7)
    times = 0.5 + 0.04 * np.arange(30)  # exactly uniform (also in the sums of the intervals)
    x = np.linspace(times[0], times[-1], 3001)
    np.testing.assert_allclose(Squad(times, q)(x), _plain_squad(times, q, x), atol=1e-12)


def test_plain_squad_is_not_c1_on_jittered_times():
    """Why the tangents are rescaled: the plain formula jumps in ω at keys with unequal neighbouring intervals."""
    rng = np.random.default_rng(31)
    times, q = random_keys(rng, 30, 0.6, step=0.7)
    eps = 1e-7
    inner = times[1:-1]
    plain = Squad(times, q)  # only used for its quaternion-rate helper below
    rate = lambda x: body_rate_fd(lambda y: _plain_squad(times, q, y), x, 1e-8)  # noqa: E731
    jump_plain = np.abs(rate(inner + 3 * eps) - rate(inner - 3 * eps)).max()
    jump_ours = _one_sided_jump(plain, times, 1, 3 * eps).max()
    assert jump_plain > 1e-2
    assert jump_ours < 1e-4


@pytest.mark.parametrize("jitter", [0.0, 0.7])
def test_spline_angular_acceleration_continuous_and_natural(jitter):
    """ω and α one-sided limits at interior keys agree to 2ε·max|jerk|-ish plus the Newton tolerance (1e-13
    relative); natural end conditions: α = 0 at the end keys."""
    rng = np.random.default_rng(40 + int(10 * jitter))
    times, q = random_keys(rng, 60, jitter, step=1.0)
    curve = RotationSpline(times, q)
    eps = 1e-7
    x = np.linspace(times[0], times[-1], 20001)
    a = curve(x, derivative=2)
    jerk = np.abs(np.diff(a, axis=0) / np.diff(x)[:, None]).max()
    amax = np.abs(a).max()
    assert _one_sided_jump(curve, times, 1, eps).max() <= 2 * eps * amax * 1.5 + 1e-12
    assert _one_sided_jump(curve, times, 2, eps).max() <= 2 * eps * jerk * 1.5 + 1e-9 * amax
    np.testing.assert_allclose(curve(times[[0, -1]] + [0.0, 0.0], derivative=2), 0.0, atol=1e-9 * amax)
    # the key rates the solver reports are the curve's own angular velocity at the keys
    np.testing.assert_allclose(curve(times[:-1], derivative=1), curve.angular_rates[:-1], atol=1e-12 * amax)


def test_spline_on_random_rotations_builds_and_interpolates():
    """Uniformly random keys (up to half a turn between neighbours): Newton still converges."""
    rng = np.random.default_rng(41)
    times = np.cumsum(rng.uniform(0.2, 2.0, 200))
    q = Q.random(200, rng)
    curve = RotationSpline(times, q)
    assert same_rotation(curve(times), q, 1e-12)
    assert np.isfinite(curve(np.linspace(times[0], times[-1], 5000), derivative=2)).all()


def test_spline_convergence_error():
    rng = np.random.default_rng(42)
    times, q = random_keys(rng, 30, 0.5, step=1.0)
    with pytest.raises(ConvergenceError, match=r"RotationSpline: the angular-rate equations did not converge in 1 "):
        RotationSpline(times, q, max_iter=1)
    assert RotationSpline(times, q, max_iter=50).angular_rates.shape == (30, 3)


@pytest.mark.parametrize("cls", [Squad, RotationSpline])
@pytest.mark.parametrize("jitter", [0.0, 0.6])
def test_geodesic_keys_reproduce_slerp(cls, jitter):
    rng = np.random.default_rng(50)
    n = 15
    times = np.cumsum(1.0 + jitter * rng.uniform(-1, 1, n))
    q0 = Q.random((), rng)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    speed = 0.9  # rad/s
    q = Q.multiply(q0, Q.from_rotvec(speed * (times - times[0])[:, None] * axis))
    x = np.linspace(times[0], times[-1], 2001)
    curve = cls(times, q)
    ref = Slerp(times, q)
    np.testing.assert_allclose(curve(x), ref(x), atol=1e-12)
    np.testing.assert_allclose(curve(x, derivative=1), np.broadcast_to(speed * axis, (x.size, 3)), atol=1e-11)
    np.testing.assert_allclose(curve(x, derivative=2), 0.0, atol=1e-10)


@pytest.mark.parametrize("cls", CURVES)
def test_nearly_identical_keys(cls):
    rng = np.random.default_rng(60)
    n = 12
    times = np.cumsum(rng.uniform(0.5, 1.5, n))
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    base = Q.random((), rng)
    q = np.empty((n, 4))
    q[0] = base
    for i in range(1, n):
        q[i] = Q.multiply(q[i - 1], Q.from_rotvec(1e-9 * axis[i]))
    q[1::2] *= -1  # alternate signs: nearly antipodal 4-vectors
    curve = cls(times, q)
    x = np.linspace(times[0], times[-1], 1001)
    out = curve(x)
    assert np.isfinite(out).all()
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), 1.0, atol=1e-15)
    assert same_rotation(curve(times), q, 1e-15)
    # everything stays within the ~1e-8 rad the keys span
    assert float(Q.angle_between(out, base).max()) < 2e-8
    w = curve(x, derivative=1)
    assert np.isfinite(w).all() and np.abs(w).max() < 1e-8
    assert np.isfinite(curve(x, derivative=2)).all()


@pytest.mark.parametrize("cls", CURVES)
def test_key_signs_do_not_matter(cls):
    rng = np.random.default_rng(61)
    times, q = random_keys(rng, 20, 0.4)
    flips = np.where(rng.random(20) < 0.5, -1.0, 1.0)[:, None]
    x = rng.uniform(times[0], times[-1], 500)
    a, b = cls(times, q), cls(times, flips * q)
    np.testing.assert_allclose(Q.canonical(a(x)), Q.canonical(b(x)), atol=1e-13)
    np.testing.assert_allclose(a(x, derivative=1), b(x, derivative=1), atol=1e-12)


@pytest.mark.parametrize("cls", CURVES)
def test_extrapolation(cls):
    rng = np.random.default_rng(62)
    times, q = random_keys(rng, 8, 0.3)
    with pytest.raises(PosekitError, match=r"query_times: .* at index 1 is outside the key range .*extrapolate"):
        cls(times, q)([times[0], times[-1] + 1e-9])
    with pytest.raises(PosekitError, match=r"outside the key range"):
        cls(times, q)(times[0] - 1.0)
    curve = cls(times, q, extrapolate=True)
    x = np.array([times[0] - 0.3, times[-1] + 0.4])
    out = curve(x)
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), 1.0, atol=1e-14)
    # continuous across the end keys
    assert same_rotation(curve(times[[0, -1]] + [-1e-9, 1e-9]), curve(times[[0, -1]]), 1e-8)
    if cls is Slerp:  # the end geodesics continue
        qq = curve.quats
        h = (x[1] - times[-2]) / (times[-1] - times[-2])
        end = Q.multiply(qq[-2], Q.power(Q.multiply(Q.conjugate(qq[-2]), qq[-1]), h))
        np.testing.assert_allclose(out[1], end, atol=1e-13)


@pytest.mark.parametrize("cls", CURVES)
def test_curve_validation(cls):
    rng = np.random.default_rng(63)
    times, q = random_keys(rng, 6)
    bad_t = times.copy()
    bad_t[3] = bad_t[2]
    with pytest.raises(ValueError, match=r"times: must be strictly increasing; duplicate time at index 3"):
        cls(bad_t, q)
    bad_t[3] = bad_t[2] - 0.1
    with pytest.raises(ValueError, match=r"decreasing time at index 3"):
        cls(bad_t, q)
    with pytest.raises(PosekitError, match=r"times: expected at least 2 times"):
        cls(times[:1], q[:1])
    with pytest.raises(PosekitError, match=r"quats: expected shape \(6, 4\)"):
        cls(times, q[:5])
    zero = q.copy()
    zero[4] = 0
    with pytest.raises(PosekitError, match=r"quats: quaternion of norm 0 at index 4"):
        cls(times, zero)
    nan_t = times.copy()
    nan_t[2] = np.nan
    with pytest.raises(PosekitError, match=r"times: contains NaN"):
        cls(nan_t, q)
    curve = cls(times, q)
    with pytest.raises(PosekitError, match=r"derivative: expected one of \[0, 1, 2\], got 3"):
        curve(times[1], derivative=3)
    with pytest.raises(PosekitError, match=r"derivative"):
        curve(times[1], derivative=True)
    with pytest.raises(PosekitError, match=r"query_times: contains NaN or infinity at index 1"):
        cls(times, q, extrapolate=True)([times[1], np.nan])


# ---------------------------------------------------------------------------------------------- positions
def test_position_curves():
    rng = np.random.default_rng(70)
    n = 30
    times = np.cumsum(rng.uniform(0.3, 1.7, n))
    p = rng.normal(size=(n, 3))
    x = np.linspace(times[0] + 1e-3, times[-1] - 1e-3, 5001)
    inner = times[1:-1]
    eps = 1e-7
    for kind in PositionCurve.KINDS:
        c = PositionCurve(times, p, kind)
        np.testing.assert_allclose(c(times), p, atol=1e-12)
        # straight lines at constant speed are reproduced by every kind
        line = PositionCurve(times, 2.0 + np.outer(times, [1.0, -2.0, 0.5]), kind)
        np.testing.assert_allclose(line(x), 2.0 + np.outer(x, [1.0, -2.0, 0.5]), atol=1e-11)
        np.testing.assert_allclose(line(x, 1), np.broadcast_to([1.0, -2.0, 0.5], (x.size, 3)), atol=1e-10)
        np.testing.assert_allclose((c(x + eps) - c(x - eps)) / (2 * eps), c(x, 1), atol=1e-6)
        jump_v = np.abs(c(inner + eps, 1) - c(inner - eps, 1)).max()
        jump_a = np.abs(c(inner + eps, 2) - c(inner - eps, 2)).max()
        bound_v = 3 * eps * np.abs(c(x, 2)).max()  # a C1 curve's velocity moves by at most 2 eps max|acc|
        bound_a = 3 * eps * np.abs(np.diff(c(x, 2), axis=0) / np.diff(x)[:, None]).max()  # same with the jerk
        if kind == "linear":
            assert jump_v > 1e-2
            mid = 0.5 * (times[:-1] + times[1:])
            np.testing.assert_allclose(c(mid), 0.5 * (p[:-1] + p[1:]), atol=1e-14)
        else:
            assert jump_v < bound_v
        if kind == "hermite":
            assert jump_a > 1e-2
            np.testing.assert_allclose(c(inner, 1), (p[2:] - p[:-2]) / (times[2:] - times[:-2])[:, None], atol=1e-12)
        if kind == "natural":
            assert jump_a < bound_a
            np.testing.assert_allclose(c(times[[0, -1]], 2), 0.0, atol=1e-10)
    with pytest.raises(PosekitError, match=r"kind: expected one of"):
        PositionCurve(times, p, "cubic")
    with pytest.raises(PosekitError, match=r"points: expected shape \(30, D\)"):
        PositionCurve(times, p[:3])
    with pytest.raises(PosekitError, match=r"points: contains NaN or infinity at index 2"):
        PositionCurve(times, np.where(np.arange(n)[:, None] == 2, np.nan, p))
    with pytest.raises(PosekitError, match=r"outside the key range"):
        PositionCurve(times, p)(times[-1] + 1)


def test_position_curve_extrapolation_extends_the_end_segments():
    """With ``extrapolate=True`` each end segment's polynomial continues: a cubic fitted (np.polyfit) to points
    inside the first / last segment predicts the curve, its velocity and acceleration half a segment beyond the end
    keys (the interior itself is checked against known answers in test_position_curves); a linear curve continues
    along its end chords."""
    rng = np.random.default_rng(71)
    n = 8
    times = np.cumsum(rng.uniform(0.5, 1.5, n))
    p = rng.normal(size=(n, 3))
    for kind in PositionCurve.KINDS:
        c = PositionCurve(times, p, kind, extrapolate=True)
        for k0, k1, side in ((0, 1, -1.0), (n - 2, n - 1, 1.0)):
            t0, t1 = times[k0], times[k1]
            inside = np.linspace(t0, t1, 9)
            end = t1 if side > 0 else t0
            outside = end + side * np.array([0.1, 0.3, 0.5]) * (t1 - t0)
            for d in range(3):
                fit = np.polyfit(inside - end, c(inside)[:, d], 3)
                for der in range(3):
                    want = np.polyval(np.polyder(fit, der), outside - end)
                    np.testing.assert_allclose(c(outside, der)[:, d], want, atol=1e-9, err_msg=f"{kind} {der}")
        if kind == "linear":
            x = times[-1] + 0.7
            chord = (p[-1] - p[-2]) / (times[-1] - times[-2])
            np.testing.assert_allclose(c(x), p[-1] + 0.7 * chord, atol=1e-12)

"""Fuzz suite (issue 18): every public function on adversarial input returns finite, correct values or raises
PosekitError with a message; never another exception, never NaN for finite input.

Inputs come from tests/strategies.py: quaternions at scales 1e-300 .. 1e300, exact identities, antipodes and
near-π; trajectories with bursts, still cameras, gross and near-180° outliers, covariances 1e-300 .. 1e300;
files with truncation, long numbers and wrong JSON types. Where a value is checked, the reference is computed
another way (Python's math on the normalised input, a group identity, an invariance). ``make test`` runs a
modest number of examples; ``make fuzz`` (``POSEKIT_FUZZ=1``) 100 times as many. Smoothing is fuzzed in
tests/test_fuzz_smooth.py.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import orjson
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from strategies import (
    angles,
    finite,
    fuzz_settings,
    hypot,
    in_range,
    json_values,
    mangled_text,
    quat_pairs,
    scaled_quats,
    scales,
    timestamps,
    trajectories,
    unit_quats,
)

from posekit import quat as Q
from posekit.average import METHODS, average_poses, average_rotations
from posekit.errors import PosekitError
from posekit.evaluate import evaluate
from posekit.graph import GraphWarning, rotation_graph
from posekit.interp import RotationSpline, Slerp, Squad, nlerp, slerp
from posekit.io import format_trajectory, parse_trajectory
from posekit.io.posekit_json import from_json_dict, to_json_dict
from posekit.pose import Pose
from posekit.trajectory import Trajectory

vectors = st.lists(finite, min_size=3, max_size=3).map(np.array)


def outcome(f: Callable[[], Any], ok: bool | None) -> Any:
    """Run ``f``: with ``ok`` True it must return, with False it must raise PosekitError, with None either. Any
    other exception propagates (and fails the test). Returns the result, or None after a PosekitError."""
    try:
        out = f()
    except PosekitError as exc:
        assert ok is not True, f"raised for a valid input: {exc}"
        assert str(exc), "PosekitError without a message"
        return None
    assert ok is not False, f"returned {out!r} for an input it should refuse"
    return out


def all_finite(x: Any) -> bool:
    return bool(np.isfinite(np.asarray(x, dtype=np.float64)).all())


def unit(q: Any) -> np.ndarray:
    """q / |q| by math.hypot (the reference normalisation)."""
    q = np.asarray(q, dtype=np.float64)
    m = np.abs(q).max()
    return (q / m) / hypot(q / m)


def ref_angle(a: Any, b: Any) -> float:
    """Geodesic angle between two rotations, from their normalised quaternions in Python floats."""
    aw, ax, ay, az = unit(a).tolist()
    bw, bx, by, bz = unit(b).tolist()
    w = aw * bw + ax * bx + ay * by + az * bz
    x = aw * bx - ax * bw - ay * bz + az * by
    y = aw * by + ax * bz - ay * bw - az * bx
    z = aw * bz - ax * by + ay * bx - az * bw
    return 2 * math.atan2(math.hypot(x, y, z), abs(w))


# ---------------------------------------------------------------------------------------------- quaternions
@fuzz_settings(60)
@given(scaled_quats())
def test_fuzz_normalize(q):
    out = outcome(lambda: Q.normalize(q), in_range(q))
    if out is not None:
        np.testing.assert_allclose(out, unit(q), rtol=0, atol=4e-16)


@fuzz_settings(60)
@given(quat_pairs())
def test_fuzz_angle_between(pair):
    a, b = pair
    ok = in_range(a) and in_range(b) if in_range(a) is not False and in_range(b) is not False else False
    out = outcome(lambda: Q.angle_between(a, b), ok)
    if out is not None:
        assert 0 <= out <= np.pi
        assert abs(out - ref_angle(a, b)) < 1e-12
        assert Q.angle_between(-3.0 * b, a) == pytest.approx(float(out), abs=1e-12)  # symmetric, sign-free


@fuzz_settings(40)
@given(scaled_quats(), st.lists(st.floats(-1e6, 1e6), min_size=3, max_size=3))
def test_fuzz_rotation_functions(q, v):
    ok = in_range(q)
    R = outcome(lambda: Q.to_matrix(q), ok)
    if R is None:
        for f in (Q.angle, Q.to_rotvec, Q.log, Q.inverse, lambda x: Q.rotate(x, v)):
            outcome(lambda f=f: f(q), False if ok is False else None)
        return
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)
    assert Q.angle(q) == pytest.approx(ref_angle(q, [1.0, 0, 0, 0]), abs=1e-12)
    np.testing.assert_allclose(Q.rotate(q, v), R @ v, rtol=0, atol=1e-9 * (1 + np.abs(v).max()))
    assert Q.angle_between(Q.from_matrix(R), q) < 1e-12
    assert Q.angle_between(Q.from_rotvec(Q.to_rotvec(q)), q) < 1e-12
    np.testing.assert_allclose(Q.multiply(Q.inverse(q), q), [1, 0, 0, 0], atol=1e-14)


@fuzz_settings(60)
@given(scaled_quats())
def test_fuzz_log_exp(q):
    lq = outcome(lambda: Q.log(q), in_range(q))
    if lq is None:
        return
    assert all_finite(lq)
    assert lq[0] == pytest.approx(math.log(hypot(q)), rel=1e-14, abs=1e-14)
    assert hypot(lq[1:]) <= np.pi * (1 + 1e-15)
    back = Q.exp(lq)
    np.testing.assert_allclose(back / hypot(q), unit(q), rtol=0, atol=1e-13)


@fuzz_settings(60)
@given(st.lists(finite, min_size=4, max_size=4).map(np.array))
def test_fuzz_exp_any_finite(q):
    # |exp(q)| = e^w: representable below w = 709.78 (beyond, PosekitError); so must the angle |v| be
    ok = True if q[0] < 709 else (False if q[0] > 710 else None)
    if hypot(q[1:]) > 1.79e308:  # |v| within rounding of the float range: raising is as right as an answer
        ok = None if math.isfinite(hypot(q[1:])) else False
    out = outcome(lambda: Q.exp(q), ok)
    if out is not None:
        assert all_finite(out)
        n = hypot(q[1:])
        if n < 1e6 and -700 < q[0]:  # the reference's sin / cos of a huge angle depends on its last bit
            e = math.exp(q[0])
            ref = [e * math.cos(n), *(e * math.sin(n) * (q[1:] / n) if n > 0 else np.zeros(3))]
            np.testing.assert_allclose(out, ref, rtol=1e-12, atol=1e-300)


@fuzz_settings(60)
@given(unit_quats(), scales, st.floats(-4, 4))
def test_fuzz_power(q, s, t):
    qs = q * s
    out = outcome(lambda: Q.power(qs, t), None if in_range(qs) is not False else False)
    if out is None:
        return
    assert all_finite(out)
    # the axis survives the scaling unless a vector component underflowed to zero (then -1's axis is arbitrary)
    axis_kept = bool(((qs[1:] != 0) == (q[1:] != 0)).all())
    if in_range(qs) and abs(t * math.log(hypot(qs))) < 300 and axis_kept:
        half = Q.power(qs, t / 2)
        np.testing.assert_allclose(Q.multiply(half, half) / hypot(out), out / hypot(out), atol=1e-11)
        un = Q.power(unit(q), t)  # a unit quaternion's power: the angle times t, about the same axis
        assert Q.angle_between(un, out) < 1e-10


@fuzz_settings(60)
@given(vectors)
def test_fuzz_from_rotvec(v):
    q = Q.from_rotvec(v)
    assert all_finite(q)
    assert hypot(q) == pytest.approx(1.0, abs=1e-15)
    n = hypot(v)
    if 0 < n < 1e6:
        ref = [math.cos(n / 2), *(math.sin(n / 2) * v / n)]
        np.testing.assert_allclose(q, ref, rtol=0, atol=1e-12)


@fuzz_settings(60)
@given(vectors, angles)
def test_fuzz_from_axis_angle(axis, a):
    out = outcome(lambda: Q.from_axis_angle(axis, a), hypot(axis) > 0)
    if out is not None:
        m = np.abs(axis).max()
        u = (axis / m) / hypot(axis / m)
        np.testing.assert_allclose(out, [math.cos(a / 2), *(math.sin(a / 2) * u)], rtol=0, atol=1e-15)


@fuzz_settings(60)
@given(st.lists(finite, min_size=4, max_size=4).map(np.array))
def test_fuzz_norm(q):
    ref = hypot(q)
    out = outcome(lambda: Q.norm(q), math.isfinite(ref) if ref < 1.7e308 or math.isinf(ref) else None)
    if out is not None:
        assert out == pytest.approx(ref, rel=1e-15)


@fuzz_settings(60)
@given(st.lists(finite, min_size=4, max_size=4).map(np.array), st.lists(finite, min_size=4, max_size=4).map(np.array))
def test_fuzz_multiply_dot_conjugate_canonical(a, b):
    prod = hypot(a) * hypot(b)
    out = outcome(lambda: Q.multiply(a, b), True if prod < 1e300 else None)
    if out is not None:
        assert all_finite(out)
        if 1e-280 < prod < 1e300:
            assert hypot(out) == pytest.approx(prod, rel=1e-12)  # |a b| = |a| |b|
    d = outcome(lambda: Q.dot(a, b), True if prod < 1e300 else None)
    if d is not None:
        assert all_finite(d)
    for f in (Q.conjugate, Q.canonical):
        assert all_finite(f(a))
    np.testing.assert_array_equal(Q.canonical(a), Q.canonical(-a))


@fuzz_settings(40)
@given(quat_pairs(), st.floats(-2, 2))
def test_fuzz_slerp_nlerp(pair, t):
    a, b = pair
    ok = False if (in_range(a) is False or in_range(b) is False) else (True if in_range(a) and in_range(b) else None)
    s = outcome(lambda: slerp(a, b, t), ok)
    n = outcome(lambda: nlerp(a, b, t), ok)
    if s is None or n is None:
        return
    for out in (s, n):
        assert all_finite(out)
        assert hypot(out) == pytest.approx(1.0, abs=1e-14)
    np.testing.assert_allclose(slerp(a, b, 0.0), unit(a), atol=1e-15)
    assert Q.angle_between(slerp(a, b, 1.0), b) < 1e-12
    # constant speed along the shorter arc
    turn = abs(t) * ref_angle(a, b)
    assert turn > np.pi or Q.angle_between(s, a) == pytest.approx(turn, abs=1e-9)


@fuzz_settings(40)
@given(unit_quats(), st.sampled_from(["xyz", "ZYX", "zxz", "YXY"]))
def test_fuzz_euler_round_trip(q, seq):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", Q.GimbalLockWarning)
        e = Q.to_euler(q, seq)
    assert all_finite(e)
    assert Q.angle_between(Q.from_euler(seq, e), q) < 1e-6  # 1e-7 rad lock band: the angles are then exact to it


@fuzz_settings(40)
@given(st.lists(scaled_quats(), min_size=2, max_size=6), st.integers(-2, 2))
def test_fuzz_unwrap(qs, axis):
    arr = np.array(qs)
    out = outcome(lambda: Q.unwrap(arr, axis=axis), None if axis in (0, -1) else False)
    if out is not None:
        assert all_finite(out)
        np.testing.assert_array_equal(np.abs(out), np.abs(arr))
        np.testing.assert_array_equal(out[0], arr[0])
        for p, c in zip(out[:-1], out[1:], strict=True):  # neighbours in one hemisphere: by exact Python sums
            assert math.fsum(float(x) / float(np.abs(p).max() or 1) * float(y) / float(np.abs(c).max() or 1)
                             for x, y in zip(p, c, strict=True)) >= -1e-15  # fmt: skip


# ---------------------------------------------------------------------------------------------- averages, graphs
@fuzz_settings(25)
@given(st.lists(unit_quats(), min_size=1, max_size=8), st.lists(exponents := st.floats(-300, 300), min_size=8,
       max_size=8), st.sampled_from(METHODS), st.floats(-300, 300))  # fmt: skip
def test_fuzz_average_rotations(qs, qscale_exp, method, wexp):
    n = len(qs)
    q = np.array(qs) * (10.0 ** np.array(qscale_exp[:n]))[:, None]
    ok = all(in_range(x) for x in q) or (False if any(in_range(x) is False for x in q) else None)
    w = np.full(n, 10.0**wexp)
    out = outcome(lambda: average_rotations(q, w, method=method), ok)
    if out is None:
        return
    assert all_finite(out)
    assert hypot(out) == pytest.approx(1.0, abs=1e-14)
    assert out[0] >= 0
    # equal weights at any scale: the same average as no weights, and the members' signs do not matter
    ref = outcome(lambda: average_rotations(q * np.where(np.arange(n) % 2, -1.0, 1.0)[:, None], method=method), None)
    if ref is not None and n >= 1 and method in ("markley", "chordal", "geodesic"):
        assert Q.angle_between(out, ref) < 1e-8 or n == 2


@fuzz_settings(20)
@given(trajectories(max_n=12), st.sampled_from(METHODS))
def test_fuzz_average_poses(traj, method):
    out = outcome(lambda: average_poses(traj.world_from_cam, method=method), None)
    if out is not None:
        assert all_finite(out.quat) and all_finite(out.translation)


@fuzz_settings(20)
@given(st.integers(2, 6), st.data())
def test_fuzz_rotation_graph(n, data):
    m = data.draw(st.integers(1, 12))
    edges = data.draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), min_size=m, max_size=m))
    rel = np.array([data.draw(scaled_quats()) for _ in range(m)])
    weights = data.draw(st.none() | st.lists(st.floats(0, 1e300), min_size=m, max_size=m))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GraphWarning)  # a disconnected draw: its largest component is solved
        out = outcome(lambda: rotation_graph(edges, rel, weights=weights), None)
    if out is not None:
        # solved nodes (and the edges between them) are finite; the others are NaN, never a made-up rotation
        assert all_finite(out.cam_from_ref[out.solved]) and np.isnan(out.cam_from_ref[~out.solved]).all()
        both = out.solved[np.asarray(edges)[:, 0]] & out.solved[np.asarray(edges)[:, 1]]
        assert all_finite(out.residuals_rad[both]) and np.isnan(out.residuals_rad[~both]).all()


@fuzz_settings(20)
@given(st.one_of(st.lists(st.lists(st.integers(-3, 3), max_size=3), max_size=4), json_values))
def test_fuzz_rotation_graph_bad_edges(edges):
    outcome(lambda: rotation_graph(edges, Q.identity(2)), None)


# ---------------------------------------------------------------------------------------------- curves, trajectories
@fuzz_settings(25)
@given(trajectories(max_n=25), st.sampled_from([Slerp, Squad, RotationSpline]), st.data())
def test_fuzz_key_curves(traj, cls, data):
    t = traj.timestamps
    curve = outcome(lambda: cls(t, traj.quats), None)  # RotationSpline may not converge: ConvergenceError
    if curve is None:
        assert cls is RotationSpline
        return
    at_keys = curve(t)
    np.testing.assert_allclose(np.abs(Q.dot(at_keys, traj.quats)) / Q.norm(traj.quats), 1.0, atol=1e-12)
    x = np.array(data.draw(st.lists(st.floats(0, 1), min_size=1, max_size=8)))
    x = t[0] + x * (t[-1] - t[0])
    x = np.clip(x, t[0], t[-1])
    q = curve(x)
    assert all_finite(q)
    np.testing.assert_allclose(Q.norm(q), 1.0, atol=1e-13)
    for d in (1, 2):
        out = outcome(lambda d=d: curve(x, d), None)
        if out is not None:
            assert all_finite(out)


@fuzz_settings(20)
@given(trajectories(max_n=20), st.sampled_from(["slerp", "squad", "spline"]), st.floats(0.1, 120))
def test_fuzz_resample_and_interpolate(traj, method, fps):
    out = outcome(lambda: traj.resample(fps, method=method), None)
    if out is not None:
        assert all_finite(out.quats) and all_finite(out.positions)
        assert out.timestamps[0] == traj.timestamps[0] and out.timestamps[-1] <= traj.timestamps[-1]


@fuzz_settings(20)
@given(timestamps(max_n=5), st.floats(-330, 308) | st.just(math.log10(1.7e308)))
def test_fuzz_resample_size_is_bounded(t, log_fps):
    traj = Trajectory(t, Pose(Q.identity(len(t)), np.zeros((len(t), 3))))
    fps = 10.0**log_fps
    with np.errstate(over="ignore"):
        frames = (t[-1] - t[0]) * fps
    if frames > 2e7:
        with pytest.raises(PosekitError, match="frames"):
            traj.resample(fps)
    elif 0 < fps and frames < 1e4:
        assert len(traj.resample(fps)) == int(np.floor(frames + 1e-9)) + 1


@fuzz_settings(15)
@given(trajectories(max_n=20), st.sampled_from(["none", "se3", "sim3"]), st.data())
def test_fuzz_evaluate(traj, align, data):
    rng = np.random.default_rng(data.draw(st.integers(0, 1000)))
    jitter = Q.from_rotvec(rng.normal(size=(len(traj), 3)) * 0.01)
    moved = traj.positions + rng.normal(size=(len(traj), 3))
    est = traj.replace(world_from_cam=Pose(Q.multiply(jitter, traj.quats), moved))
    res = outcome(lambda: evaluate(est, traj, align=align), None)
    if res is not None:
        d = res.to_dict()
        assert d is not None


# ---------------------------------------------------------------------------------------------- files
TEXT_FORMATS = ["tum", "euroc", "kitti", "json"]


@fuzz_settings(25)
@given(trajectories(max_n=15), st.sampled_from(TEXT_FORMATS))
def test_fuzz_format_round_trip(traj, fmt):
    text = outcome(lambda: format_trajectory(traj, fmt), None)  # refused only for stamps under 1 ns apart
    if text is None:
        assert (np.diff(traj.timestamps) < 2e-9).any()
        return
    back = parse_trajectory(text, fmt)
    assert len(back) == len(traj)
    assert Q.angle_between(back.quats, traj.quats).max() < 1e-9
    if fmt != "kitti":
        tol = max(1e-9, 4 * np.spacing(np.abs(traj.timestamps).max()))
        np.testing.assert_allclose(back.timestamps, traj.timestamps, rtol=0, atol=tol)


@fuzz_settings(40)
@given(trajectories(max_n=6, covariance=False), st.sampled_from(TEXT_FORMATS), st.data())
def test_fuzz_mangled_files(traj, fmt, data):
    text = outcome(lambda: format_trajectory(traj, fmt), None)
    assume(text is not None)
    bad = data.draw(mangled_text(text))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a repeated line may be dropped with a warning (the duplicate policy)
        back = outcome(lambda: parse_trajectory(bad, fmt, path="<fuzz>"), None)
    if back is not None:
        assert all_finite(back.timestamps) and all_finite(back.quats) and all_finite(back.positions)


@fuzz_settings(40)
@given(trajectories(max_n=4), st.sampled_from(["format", "version", "frame", "timestamps", "quat_wxyz", "position",
                                                "covariance", "names", "extras"]), json_values)  # fmt: skip
def test_fuzz_json_wrong_types(traj, key, value):
    d = to_json_dict(traj.replace(extras={"n": np.arange(len(traj))}))
    d[key] = value
    back = outcome(lambda: from_json_dict(d, "<fuzz.json>"), None)
    if back is not None:
        assert all_finite(back.timestamps) and all_finite(back.quats)
    try:
        text = orjson.dumps(d).decode()
    except TypeError:  # a value orjson cannot write (an integer beyond 64 bits): nothing to parse
        return
    outcome(lambda: parse_trajectory(text, "json", path="<fuzz.json>"), None)


@fuzz_settings(40)
@given(st.text(max_size=200), st.sampled_from(TEXT_FORMATS + [None]))
def test_fuzz_arbitrary_text(text, fmt):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        outcome(lambda: parse_trajectory(text, fmt, path="<fuzz>"), None)

"""Rotation interpolation: two-key ``slerp`` / ``nlerp`` and the time-aware key-frame curves.

Quaternions are ``[w, x, y, z]`` (Hamilton product, active rotation, see :mod:`posekit.quat`); times are seconds.

Two keys
    :func:`slerp` (constant angular speed along the shorter great arc) and :func:`nlerp` (normalised linear
    interpolation: the same path, not at constant speed), broadcasting like numpy ufuncs.

Key-frame curves (built once, evaluated at any query times, in the style of SciPy's ``Slerp``)
    :class:`Slerp` (piecewise slerp, C0), :class:`Squad` (C1), :class:`RotationSpline` (C2).
    ``curve(query_times)`` returns unit quaternions ``query_times.shape + (4,)``;
    ``curve(query_times, derivative=1)`` the angular velocity ``ω`` and ``derivative=2`` the angular acceleration
    ``dω/dt``, both ``query_times.shape + (3,)``, rad/s and rad/s², in the **body frame**: ``ω`` is defined by
    ``dq/dt = ½ q ⊗ [0, ω]`` (the world-frame velocity is ``rotate(q, ω)``).

    All three: ``times`` strictly increasing (``ValueError`` naming the first bad index), at least two keys;
    keys are normalised and sign-unwrapped (:func:`posekit.quat.unwrap`) first, so each segment takes the shorter
    arc between its keys, and the curve passes through every key (``curve(times) == quats`` up to the sign
    chosen by the unwrapping, exactly at the key times). A query time equal to a key time belongs to the segment
    that starts there (the last key to the last segment): one-sided derivatives at keys are the right-hand ones.
    Query times outside ``[times[0], times[-1]]`` raise unless ``extrapolate=True``, which evaluates the first
    or last segment's formula beyond its interval. float32 keys give float32 values (computed in float64); a
    derivative beyond the float range (keys 1e-160 s apart, say) raises.

Positions
    :class:`PositionCurve` gives the matching curves for points (linear, C1 cubic Hermite, C2 natural cubic
    spline); :meth:`posekit.trajectory.Trajectory.interpolate` combines both.

Evaluation loops are numba kernels (:mod:`posekit._interp_kernels`); the interval of each query is found with a
bucket grid over the key range (one bin per segment) and a binary search inside the bucket, so queries need not
be sorted (sorted ones are faster: their data stays in cache).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import _batch as B
from . import _interp_kernels as IK
from . import quat as Q
from ._checks import as_count, as_flag, as_float_array, as_quat, as_timestamps, check_finite, float_dtype, where
from .errors import ConvergenceError, PosekitError
from .quaternion import Quaternion, _wrap

__all__ = ["slerp", "nlerp", "Slerp", "Squad", "RotationSpline", "PositionCurve"]


# ---------------------------------------------------------------------------------------------- two keys
def _rows(arr: np.ndarray, batch: tuple[int, ...], core: tuple[int, ...], dtype: np.dtype) -> np.ndarray:
    """Broadcast ``arr`` to ``batch + core`` and return a C-contiguous ``(n, *core)`` array of ``dtype``."""
    return B.flatten(arr, batch, core, dtype).reshape((-1,) + core)


def _as_given(result: np.ndarray, *inputs: Any) -> Any:
    """``result`` as a :class:`~posekit.quaternion.Quaternion` when any of ``inputs`` is one, else the array."""
    return _wrap(result) if any(isinstance(x, Quaternion) for x in inputs) else result


def _pairwise(kernel: Any, q0: Any, q1: Any, t: Any) -> Any:
    a = as_quat(q0, "q0")
    b = as_quat(q1, "q1")
    tt = as_float_array(t, "t")
    try:
        batch = np.broadcast_shapes(a.shape[:-1], b.shape[:-1], tt.shape)
    except ValueError:
        raise PosekitError(
            f"q0, q1 and t: leading shapes {a.shape[:-1]}, {b.shape[:-1]} and {tt.shape} do not broadcast"
        ) from None
    dtype = float_dtype(a, b) if tt.ndim == 0 else float_dtype(a, b, tt)
    fa = _rows(a, batch, (4,), dtype)
    fb = _rows(b, batch, (4,), dtype)
    ft = _rows(tt, batch, (), dtype)
    out = np.empty_like(fa)
    unit_tol = 4.5e-16 if dtype == np.float64 else 2.4e-7
    bad = kernel(fa, fb, ft, out, *B.limits(dtype), unit_tol)
    if bad >= 0:
        tiny, huge = B.limits(dtype)
        for arr, name in ((fa, "q0"), (fb, "q1")):
            qi = arr[bad].astype(np.float64)
            n = B.safe_norm(qi) if np.isfinite(qi).all() else np.nan
            n2 = n * n
            if not tiny < n2 < huge:
                B.raise_bad_quat(np.broadcast_to(a if name == "q0" else b, batch + (4,)), batch, bad, name, True)
        raise PosekitError(f"t: contains NaN or infinity{where(batch, bad)}")
    return _as_given(out.reshape(batch + (4,)), q0, q1)


def slerp(q0: Any, q1: Any, t: Any) -> Any:
    """Spherical linear interpolation ``q0 ⊗ (q0* ⊗ q1)^t`` along the shorter arc (Shoemake, SIGGRAPH 1985).

    Args:
        q0, q1: quaternions ``(..., 4)`` (normalised first; zero or non-finite raises).
        t: interpolation parameter, any shape broadcasting against the leading dimensions; ``t`` outside
            ``[0, 1]`` extrapolates along the same great circle.

    Returns:
        Unit quaternions of the broadcast shape ``(..., 4)``. With ``cos φ = q0 · q1`` (``q1`` replaced by ``−q1``
        when the dot product is negative, so that ``φ ≤ π/2``, i.e. the rotation between them is at most π),
        ``(sin((1 − t) φ) q0 + sin(t φ) q1) / sin φ``; ``φ`` is computed as ``2 atan2(|q0 − q1|, |q0 + q1|)``,
        accurate for nearly equal and nearly antipodal inputs, and the weights tend to ``1 − t, t`` as ``φ → 0``
        without dividing by a vanishing ``sin φ``. Exact at the ends: ``t = 0`` returns ``q0`` and ``t = 1``
        returns ``±q1`` (the sign nearer to ``q0``). The rotation angle grows linearly in ``t``: constant angular
        speed. Invariant to the sign of either input up to the sign of the output. float32 inputs give float32
        (computed in float64) unless ``t`` is a float64 array. A :class:`~posekit.quaternion.Quaternion` when
        ``q0`` or ``q1`` is one (as ``q0.slerp(q1, t)``), an array otherwise.
    """
    return _pairwise(IK.slerp_pairs, q0, q1, t)


def nlerp(q0: Any, q1: Any, t: Any) -> Any:
    """Normalised linear interpolation ``((1 − t) q0 + t q1) / |(1 − t) q0 + t q1|`` along the shorter arc.

    Same arguments, sign rule (``q1`` flipped when ``q0 · q1 < 0``) and exact end values as :func:`slerp`; the
    path is the same great arc but the angular speed is not constant (it is fastest mid-way; the deviation from
    slerp is O(φ³)). Cheaper than slerp; ``t`` outside ``[0, 1]`` stays on the great circle. A
    :class:`~posekit.quaternion.Quaternion` when ``q0`` or ``q1`` is one, an array otherwise.
    """
    return _pairwise(IK.nlerp_pairs, q0, q1, t)


# ---------------------------------------------------------------------------------------------- key-frame curves
def _check_derivative(derivative: Any, allowed: tuple[int, ...]) -> int:
    if isinstance(derivative, bool) or not isinstance(derivative, (int, np.integer)) or int(derivative) not in allowed:
        raise PosekitError(f"derivative: expected one of {list(allowed)}, got {derivative!r}")
    return int(derivative)


def _queries(query_times: Any) -> tuple[np.ndarray, tuple[int, ...]]:
    x = as_float_array(query_times, "query_times").astype(np.float64, copy=False)
    return np.ascontiguousarray(x.ravel()), x.shape


def _raise_query(x: np.ndarray, shape: tuple[int, ...], bad: int, times: np.ndarray) -> None:
    value = float(x[bad])
    if not np.isfinite(value):
        raise PosekitError(f"query_times: contains NaN or infinity{where(shape, bad)}")
    raise PosekitError(
        f"query_times: {value!r}{where(shape, bad)} is outside the key range "
        f"[{float(times[0])!r}, {float(times[-1])!r}]; pass extrapolate=True to evaluate beyond the end keys"
    )


# Up to this many keys the bucket grid is built with numpy (the same grid, from the same edges): a short run then
# does not compile make_grid, and at this size numpy's searchsorted is as quick.
GRID_NUMPY_MAX = 4096


def _grid(times: np.ndarray) -> np.ndarray:
    """Bucket index for the interval search: one bin per segment, uniform over the key range (see
    :func:`posekit._interp_kernels.make_grid`; ``times`` strictly increasing, at least 2)."""
    n = times.shape[0]
    if n <= GRID_NUMPY_MAX:
        # grid[b] = the segment holding edge e_b = t_0 + b w: the number of times[1:] at or below e_b, at most n - 2
        nb_ = n - 1
        t0 = times[0]
        w = (times[-1] - t0) / nb_
        edges = t0 + np.arange(nb_ + 1) * w
        return np.minimum(np.searchsorted(times[1:], edges, side="right"), n - 2).astype(np.int64)
    grid = np.empty(n, dtype=np.int64)
    IK.make_grid(times, grid)
    return grid


class _KeyCurve:
    """Shared validation and evaluation plumbing of the key-frame curves."""

    _max_derivative = 2

    def __init__(self, times: Any, quats: Any, extrapolate: bool = False):
        t = as_timestamps(times, "times", min_len=2)
        q = as_quat(quats, "quats")
        if q.ndim != 2 or q.shape[0] != t.shape[0]:
            n = t.shape[0]
            raise PosekitError(f"quats: expected shape ({n}, 4) to match the {n} times, got {q.shape}")
        self._dtype = float_dtype(q)  # float32 keys give float32 values (computed in float64)
        self._as_quaternion = isinstance(quats, Quaternion)  # Quaternion keys give Quaternion values (derivative=0)
        # writable (a copy of read-only keys, a Trajectory's say): numba compiles a kernel once per array type, and
        # read-only arrays are a type of their own
        q = Q._normalized(np.require(q, np.float64, "W"), "quats")
        self.times: np.ndarray = t
        self.quats: np.ndarray = np.ascontiguousarray(Q.unwrap(q))
        self.extrapolate = as_flag(extrapolate, "extrapolate")
        # per-segment geometry shared by all curves: L_k = log(q_k* q_k+1) (half the rotation vector)
        rel = Q.multiply(Q.conjugate(self.quats[:-1]), self.quats[1:])
        self._log = np.ascontiguousarray(Q.log(rel)[:, 1:])
        self._dt = np.diff(t)
        self._grid = _grid(t)

    def __call__(self, query_times: Any, derivative: int = 0) -> Any:
        """Evaluate at ``query_times`` (any shape, seconds).

        ``derivative=0``: unit quaternions ``(..., 4)`` (a :class:`~posekit.quaternion.Quaternion` when the keys
        were given as one); ``1``: body-frame angular velocity ``ω`` (rad/s),
        ``dq/dt = ½ q ⊗ [0, ω]``; ``2``: body-frame angular acceleration ``dω/dt`` (rad/s²); both ``(..., 3)``.
        """
        d = _check_derivative(derivative, tuple(range(self._max_derivative + 1)))
        x, shape = _queries(query_times)
        out = np.empty((x.shape[0], 4 if d == 0 else 3))
        bad = self._evaluate(x, out, d)
        if bad >= 0:
            _raise_query(x, shape, bad, self.times)
        if d and not np.isfinite(out).all():  # rates of keys 1e-160 s apart, say: beyond the float range
            i = int(np.flatnonzero(~np.isfinite(out).all(axis=1))[0])
            raise PosekitError(
                f"derivative: the {'angular velocity' if d == 1 else 'angular acceleration'} at query time "
                f"{float(x[i])!r}{where(shape, i)} is beyond the float64 range (keys too close in time for their "
                "rotation)"
            )
        res = out.reshape(shape + out.shape[1:])
        res = res if self._dtype == np.float64 else res.astype(self._dtype)
        if d == 0 and self._as_quaternion:
            return _wrap(np.ascontiguousarray(res))
        return res

    def _evaluate(self, x: np.ndarray, out: np.ndarray, derivative: int) -> int:  # pragma: no cover - abstract
        raise NotImplementedError

    def __len__(self) -> int:
        return int(self.times.shape[0])

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}({len(self)} keys, t = {self.times[0]:.6g} .. {self.times[-1]:.6g} s"
            + (", extrapolate" if self.extrapolate else "")
            + ")"
        )


class Slerp(_KeyCurve):
    """Piecewise slerp through key rotations: on ``[t_k, t_k+1]``, ``q(t) = slerp(q_k, q_k+1, h)``,
    ``h = (t − t_k) / (t_k+1 − t_k)``.

    Args:
        times: key times ``(N,)``, strictly increasing, ``N ≥ 2``.
        quats: key quaternions ``(N, 4)``; normalised and sign-unwrapped first.
        extrapolate: allow query times outside ``[times[0], times[-1]]`` (the end segments' geodesics continue).

    Continuous (C0), with angular velocity ``ω = 2 log(q_k* q_k+1) / (t_k+1 − t_k)`` constant in each segment
    (body frame, rad/s) and jumping at the keys; ``derivative=2`` returns zeros (the acceleration is
    concentrated at the keys). Attributes ``times`` and ``quats`` (the unwrapped keys).
    """

    def __init__(self, times: Any, quats: Any, extrapolate: bool = False):
        super().__init__(times, quats, extrapolate)
        self._phi = np.ascontiguousarray(np.linalg.norm(self._log, axis=1))

    def _evaluate(self, x: np.ndarray, out: np.ndarray, derivative: int) -> int:
        return IK.slerp_curve(
            self.times, self._grid, self.quats, self._phi, self._log, x, out, derivative, self.extrapolate
        )


class Squad(_KeyCurve):
    """Spherical quadrangle interpolation (Shoemake 1987), C1 also for non-uniform key spacing.

    On ``[t_k, t_k+1]`` with ``h = (t − t_k) / Δ_k``, ``Δ_k = t_k+1 − t_k``:
    ``q(t) = slerp(slerp(q_k, q_k+1, h), slerp(a_k, b_k+1, h), 2h(1 − h))`` (the slerps here follow the given
    signs, with no flip, so the curve is smooth inside each segment).

    Control points from a tangent per key. Let ``L⁺_k = log(q_k* q_k+1)`` and ``L⁻_k = log(q_k* q_k−1)`` (half
    rotation vectors in the body frame of key k). The key's angular velocity is the non-uniform Catmull-Rom
    (Kochanek-Bartels) difference ``ω_k = 2 (L⁺_k − L⁻_k) / (Δ_k−1 + Δ_k)`` (rad/s), and the control points are
    set so that both adjacent segments start and end with exactly this angular velocity:

    * outgoing ``a_k = q_k ⊗ exp((Δ_k ω_k / 2 − L⁺_k) / 2)``,
    * incoming ``b_k = q_k ⊗ exp(−(Δ_k−1 ω_k / 2 + L⁻_k) / 2)``,

    because the tangent of a squad segment at ``h = 0`` is ``q_k ⊗ (L⁺_k + 2 log(q_k* a_k))`` per unit ``h`` and at
    ``h = 1`` it is ``q_k+1 ⊗ (−L⁻_k+1 − 2 log(q_k+1* b_k+1))``. This is the scaling of the tangents by the
    neighbouring intervals that Dam, Koch & Lillholm ("Quaternions, interpolation and animation", DIKU report
    98/5, 1998, after Kochanek & Bartels, SIGGRAPH 1984) describe for non-uniform spacing: the same tangent,
    taken as ``2Δ_k/(Δ_k−1 + Δ_k)`` and ``2Δ_k−1/(Δ_k−1 + Δ_k)`` times the uniform one on the two sides. With uniform
    spacing ``a_k = b_k = q_k ⊗ exp(−(L⁺_k + L⁻_k)/4)``, Shoemake's intermediate quaternion, unchanged.

    End keys: the missing neighbour is the reflection of the inner one (``L⁻_0 = −L⁺_0`` at ``t_0 − Δ_0``, likewise at
    the end), so ``ω_0 = 2 L⁺_0 / Δ_0``, the chord rate of the first interval, and ``a_0 = q_0`` (Shoemake's choice
    ``s_0 = q_0``); likewise ``b_N−1 = q_N−1``. Consequences: angular velocity is continuous at every interior key
    for any spacing; keys on one geodesic at constant angular speed give ``a_k = b_k = q_k`` and the curve is slerp.
    ``derivative=2`` returns the acceleration inside each segment (it jumps at keys; right-hand value there).
    Attributes ``times``, ``quats`` (unwrapped keys), ``a``, ``b`` (outgoing / incoming control points ``(N, 4)``).
    """

    def __init__(self, times: Any, quats: Any, extrapolate: bool = False):
        super().__init__(times, quats, extrapolate)
        lp, dt = self._log, self._dt
        n = len(self)
        # L+_k (k < n-1) = lp[k];  L-_k (k > 0) = -lp[k-1]; reflected at the ends
        lplus = np.concatenate([lp, lp[-1:]], axis=0)
        lminus = np.concatenate([-lp[:1], -lp], axis=0)
        dprev = np.concatenate([dt[:1], dt])
        dnext = np.concatenate([dt, dt[-1:]])
        half_rate = (lplus - lminus) / (dprev + dnext)[:, None]  # ω_k / 2
        ra = (dnext[:, None] * half_rate - lplus) / 2
        rb = -(dprev[:, None] * half_rate + lminus) / 2
        pure = np.zeros((n, 4))
        pure[:, 1:] = ra
        self.a = Q.multiply(self.quats, Q.exp(pure))
        pure[:, 1:] = rb
        self.b = Q.multiply(self.quats, Q.exp(pure))
        self.a[0] = self.quats[0]
        self.b[-1] = self.quats[-1]
        a_out, b_in = self.a[:-1], self.b[1:]
        m = Q.log(Q.multiply(Q.conjugate(a_out), b_in))[:, 1:]
        phi_l, phi_m = np.linalg.norm(self._log, axis=1), np.linalg.norm(m, axis=1)
        with np.errstate(divide="ignore"):  # 1/sin(0) = inf is not used (the kernel takes the phi = 0 branch)
            inv_l, inv_m = 1 / np.sin(phi_l), 1 / np.sin(phi_m)
        cols = [self.quats[:-1], self.quats[1:], a_out, b_in, phi_l, phi_m, self._log, m, self.times[:-1], self._dt,
                inv_l, inv_m]
        self._seg = np.ascontiguousarray(np.concatenate([c.reshape(n - 1, -1) for c in cols], axis=1))

    def _evaluate(self, x: np.ndarray, out: np.ndarray, derivative: int) -> int:
        return IK.squad_curve(self.times, self._grid, self._seg, x, out, derivative, self.extrapolate)


class RotationSpline(_KeyCurve):
    """Interpolating C2 rotation spline (continuous angular acceleration), natural at the end keys.

    On ``[t_k, t_k+1]``, ``q(t) = q_k ⊗ exp_q(θ_k(t − t_k))`` where ``exp_q(θ)`` is the unit quaternion of the
    rotation vector ``θ`` and ``θ_k`` is a cubic polynomial (the construction of SciPy's ``RotationSpline``,
    with natural instead of chord-rate end conditions): ``θ_k(0) = 0``, ``θ_k(Δ_k) = r_k = 2 log(q_k* q_k+1)``,
    ``θ_k'(0) = ω_k`` and ``θ_k'(Δ_k) = J_r(r_k)⁻¹ ω_k+1``, with ``ω_k`` the body angular velocity at key k and
    ``J_r`` the right Jacobian of SO(3) (``ω = J_r(θ) θ'``). The angular acceleration is
    ``α = J_r(θ) θ'' + (d/dt J_r(θ)) θ'``; requiring it to agree at both sides of every interior key, and to
    vanish at the first and last key, gives one block-tridiagonal equation (3x3 blocks) per key, quadratic in
    the ``ω``. It is solved by Newton's method with a block Thomas sweep per step (O(N) time and memory, no dense
    matrix), to a relative step of ``1e-13`` (a second try halves the steps until the residual decreases);
    :class:`~posekit.errors.ConvergenceError` if neither gets there in ``max_iter`` steps. That happens only far
    from camera-path data: uniformly random key rotations at intervals varying up to 1000-fold fail in about one
    case in seven; in trials of 100 keys, steps up to 1 rad with 10-fold interval changes, or up to π at uniform
    spacing, always converged (in about 6 steps).

    Passes through the keys (exactly at key times), C2 in time; keys on one geodesic at constant angular speed
    give slerp. ``derivative=1`` and ``2`` are analytic (rad/s, rad/s², body frame). Attributes ``times``,
    ``quats`` (unwrapped keys), ``angular_rates`` (``ω_k``, ``(N, 3)``).
    """

    def __init__(self, times: Any, quats: Any, extrapolate: bool = False, max_iter: int = 50):
        max_iter = as_count(max_iter, "max_iter", minimum=0)
        super().__init__(times, quats, extrapolate)
        r = np.ascontiguousarray(2.0 * self._log)
        omega = np.empty((len(self), 3))
        # The equations are solved in a time unit near the median key spacing, a power of two so that the scaling
        # is exact (same bits as in seconds when nothing under- or overflows): in seconds, keys 1e-150 s apart
        # have rates of 1e150 rad/s, whose squares in the equations overflow.
        self._unit = float(2.0 ** np.clip(np.round(np.log2(np.median(self._dt))), -1000, 1000))
        dt = self._dt / self._unit
        steps = IK.spline_rates(dt, r, omega, int(max_iter), 1e-13, False)
        if steps < 0:  # plain Newton wandered off: retry with step halving
            steps = IK.spline_rates(dt, r, omega, int(max_iter), 1e-13, True)
        if steps < 0:
            raise ConvergenceError(
                f"RotationSpline: the angular-rate equations did not converge in {max_iter} Newton steps "
                "(keys too far apart for their spacing; add keys or use Squad)"
            )
        self._coef = np.empty((len(self) - 1, 3, 3))
        IK.spline_coefs(dt, r, omega, self._coef)
        self.angular_rates: np.ndarray = omega / self._unit

    def _evaluate(self, x: np.ndarray, out: np.ndarray, derivative: int) -> int:
        return IK.spline_curve(
            self.times, self._grid, self.quats, self._coef, x, out, derivative, self.extrapolate, 1.0 / self._unit
        )


# ---------------------------------------------------------------------------------------------- positions
class PositionCurve:
    """Interpolating curve through points ``(N, D)`` at strictly increasing ``times`` ``(N,)``.

    ``kind``:

    * ``"linear"``: piecewise linear (C0); pairs with :class:`Slerp`;
    * ``"hermite"``: C1 cubic Hermite with the non-uniform Catmull-Rom tangents
      ``m_k = (p_k+1 − p_k−1) / (t_k+1 − t_k−1)`` and the chord slopes at the two end keys (the reflected
      neighbour, the same end rule as :class:`Squad`); pairs with :class:`Squad`;
    * ``"natural"``: the C2 natural cubic spline (zero second derivative at both ends; Thomas algorithm);
      pairs with :class:`RotationSpline`.

    ``curve(query_times, derivative=0|1|2)`` returns ``query_times.shape + (D,)``: positions, velocities (units/s)
    or accelerations (units/s²); out-of-range queries raise unless ``extrapolate=True`` (end segments extend).
    """

    KINDS = ("linear", "hermite", "natural")

    def __init__(self, times: Any, points: Any, kind: str = "hermite", extrapolate: bool = False):
        if not isinstance(kind, str) or kind not in self.KINDS:
            raise PosekitError(f"kind: expected one of {list(self.KINDS)}, got {kind!r}")
        t = as_timestamps(times, "times", min_len=2)
        p = as_float_array(points, "points").astype(np.float64, copy=False)
        if p.ndim != 2 or p.shape[0] != t.shape[0]:
            raise PosekitError(f"points: expected shape ({t.shape[0]}, D) to match the times, got {p.shape}")
        check_finite(p, "points")
        self.times = t
        self.points = np.require(p, np.float64, ["C", "W"])  # writable (see _KeyCurve): one kernel signature
        self.kind = kind
        self.extrapolate = as_flag(extrapolate, "extrapolate")
        self._grid = _grid(t)
        dt = np.diff(t)
        chord = np.diff(p, axis=0) / dt[:, None]
        if kind == "linear":
            m0 = m1 = chord
        elif kind == "hermite":
            m = np.empty_like(p)
            m[0], m[-1] = chord[0], chord[-1]
            m[1:-1] = (p[2:] - p[:-2]) / (t[2:] - t[:-2])[:, None]
            m0, m1 = m[:-1], m[1:]
        else:
            m2 = np.empty_like(p)
            IK.natural_second_derivs(dt, self.points, m2)
            m0 = chord - dt[:, None] * (2 * m2[:-1] + m2[1:]) / 6
            m1 = chord + dt[:, None] * (m2[:-1] + 2 * m2[1:]) / 6
        self._m0 = np.ascontiguousarray(m0)
        self._m1 = np.ascontiguousarray(m1)

    def __call__(self, query_times: Any, derivative: int = 0) -> np.ndarray:
        """Positions (``derivative=0``), velocities (1) or accelerations (2) at ``query_times``."""
        d = _check_derivative(derivative, (0, 1, 2))
        x, shape = _queries(query_times)
        out = np.empty((x.shape[0], self.points.shape[1]))
        bad = IK.hermite_curve(self.times, self._grid, self.points, self._m0, self._m1, x, out, d, self.extrapolate)
        if bad >= 0:
            _raise_query(x, shape, bad, self.times)
        return out.reshape(shape + out.shape[1:])


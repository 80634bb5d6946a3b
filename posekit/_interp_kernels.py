"""Compiled loops behind :mod:`posekit.interp` (numba, cached on disk).

Conventions as in :mod:`posekit._kernels`: C-contiguous inputs prepared by the Python wrappers, results written
into ``out``, and the return value is the index of the first bad input element (or -1).

Three kinds of code live here:

* scalar helpers: branch-light polynomial ``sin``/``cos`` on ``[-pi/2, pi/2]`` (Taylor to degree 17/18) and
  Cephes' rational ``atan`` (S. L. Moshier, *Methods and programs for mathematical functions*, 1989), which keep
  the two-key slerp free of library calls on its fast path (1 ulp against ``math``);
* second-order jets (value, first and second derivative along one parameter) of the quaternion product,
  exponential and logarithm, which give the curves' angular velocity and acceleration analytically;
* the per-curve build and evaluation loops, and a block-tridiagonal (3x3 blocks) Newton solver for the C2
  rotation spline, plus a scalar Thomas solver for the natural cubic position spline.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from . import _batch  # noqa: F401  (installs posekit's cache locations before any kernel)
from ._kernels import _MOREBITS, atan_poly

_inl = nb.njit(cache=True, nogil=True, fastmath=False, error_model="numpy", inline="always")
# The public kernels (called from Python): the one numba decorator of _batch, without the C-callable wrapper
# (nothing takes their address), which numba would otherwise build, optimise and compile for each of them.
_kjit = nb.njit(  # type: ignore[call-overload]  # numba's stubs lack the wrapper options
    cache=True, nogil=True, fastmath=False, error_model="numpy", no_cfunc_wrapper=True)
# Helpers that only compiled code calls, built without the two wrappers (a Python-callable one and a C-callable
# one) that numba otherwise generates, optimises and compiles for every function: about two thirds of the compile
# time of a small helper. Their machine code, and the code of their callers, is the same. Calling one of these from
# Python crashes the interpreter, so they are private (leading underscore) and only kernels call them.
_hjit = nb.njit(  # type: ignore[call-overload]  # numba's stubs lack the wrapper options
    cache=True, nogil=True, fastmath=False, error_model="numpy", no_cpython_wrapper=True, no_cfunc_wrapper=True)

_QUARTER_PI = math.pi / 4
_HALF_PI = math.pi / 2
_PIO2_HI = 1.5707963267948966
_PIO2_LO = 6.123233995736766e-17



def _series(f, n):
    return np.array([f(k) for k in range(n)], dtype=np.float64)


# Power series in s = x^2 (ascending coefficients). sinc(x) = sin(x)/x and its first two derivatives in s.
_SN1 = _series(lambda k: (-1) ** (k + 1) * (k + 1) / math.factorial(2 * k + 3), 12)
_SN2 = _series(lambda k: (-1) ** (k + 2) * (k + 2) * (k + 1) / math.factorial(2 * k + 5), 12)
# Rotation-vector Jacobian functions of s = phi^2: A = (1 - cos phi)/phi^2, B = (phi - sin phi)/phi^3,
# E = (1 - (phi/2) cot(phi/2))/phi^2, and the derivatives A'(s), B'(s).
_A = _series(lambda k: (-1) ** k / math.factorial(2 * k + 2), 12)
_B = _series(lambda k: (-1) ** k / math.factorial(2 * k + 3), 12)
_A1 = _series(lambda k: (-1) ** (k + 1) * (k + 1) / math.factorial(2 * k + 4), 12)
_B1 = _series(lambda k: (-1) ** (k + 1) * (k + 1) / math.factorial(2 * k + 5), 12)
# fmt: off
_E = np.array([0.08333333333333333, 0.001388888888888889, 3.306878306878307e-05, 8.267195767195768e-07,
               2.08767569878681e-08, 5.284190138687493e-10, 1.3382536530684679e-11, 3.3896802963225827e-13,
               8.586062056277845e-15, 2.174868698558062e-16, 5.5090028283602295e-18])
# log of a unit quaternion (w, v) is g(w) v with g = theta / sin(theta), w = cos(theta); series of dg/dw and
# d2g/dw2 in theta^2 (generated with sympy from (theta cos - sin)/sin^3 and (g + 3 w g_w)/sin^2).
_GW = np.array([-0.3333333333333333, -0.13333333333333333, -0.031746031746031744, -0.005925925925925926,
                -0.000962000962000962, -0.00014285068253322222, -1.995261254520514e-05, -2.6657530547975617e-06,
                -3.4437005170717757e-07, -4.332978728872515e-08, -5.337585930369606e-09, -6.461631082271668e-10,
                -7.709330655075938e-11, -9.085008995990314e-12, -1.0593100002694766e-12])
_GWW = np.array([0.26666666666666666, 0.17142857142857143, 0.06190476190476191, 0.01663780663780664,
                 0.003718880326023183, 0.0007324133097942622, 0.00013153356935453108, 2.2022285402747236e-05,
                 3.4896828587870013e-06, 5.290166198517803e-07, 7.732912818066843e-08, 1.0964845805238458e-08,
                 1.5151532492759912e-09, 2.0478174541302912e-10, 2.7150633951779133e-11])
# fmt: on
_ZERO3 = (0.0, 0.0, 0.0)
_ZERO4 = (0.0, 0.0, 0.0, 0.0)
_SERIES_S = 0.5  # below this s = angle^2 the series are used (closed forms lose ~eps/s there)


# ---------------------------------------------------------------------------------------------- scalar helpers
@_hjit
def _horner(c, x):
    r = 0.0
    for i in range(c.shape[0] - 1, -1, -1):
        r = r * x + c[i]
    return r


@_hjit
def _poly_sin(x):
    """sin(x) for |x| <= pi/4 (Taylor to x^17, error below 1 ulp). A compiled helper, not an inlined one (each
    inlined use is typed again when its caller compiles); LLVM inlines it, so it still vectorises in the block loops."""
    z = x * x
    p = 1.0 / 355687428096000.0
    p = p * z - 1.0 / 1307674368000.0
    p = p * z + 1.0 / 6227020800.0
    p = p * z - 1.0 / 39916800.0
    p = p * z + 1.0 / 362880.0
    p = p * z - 1.0 / 5040.0
    p = p * z + 1.0 / 120.0
    p = p * z - 1.0 / 6.0
    return x + x * z * p


@_hjit
def _poly_cos(x):
    """cos(x) for |x| <= pi/4 (Taylor to x^18); as _poly_sin."""
    z = x * x
    p = -1.0 / 6402373705728000.0
    p = p * z + 1.0 / 20922789888000.0
    p = p * z - 1.0 / 87178291200.0
    p = p * z + 1.0 / 479001600.0
    p = p * z - 1.0 / 3628800.0
    p = p * z + 1.0 / 40320.0
    p = p * z - 1.0 / 720.0
    p = p * z + 1.0 / 24.0
    return 1.0 - 0.5 * z + z * z * p


@_hjit
def _sin(x):
    a = abs(x)
    if a <= _QUARTER_PI:
        return _poly_sin(x)
    if a <= _HALF_PI:
        c = _poly_cos((_PIO2_HI - a) + _PIO2_LO)
        return c if x > 0 else -c
    return math.sin(x)


@_hjit
def _sin_cos(x):
    a = abs(x)
    if a <= _QUARTER_PI:
        return _poly_sin(x), _poly_cos(x)
    if a <= _HALF_PI:
        r = (_PIO2_HI - a) + _PIO2_LO
        s = _poly_cos(r)
        return (s if x > 0 else -s), _poly_sin(r)
    return math.sin(x), math.cos(x)


@_hjit
def _atan01(x):
    """atan(x) for 0 <= x <= 1 (Cephes)."""
    if x > 0.66:
        y = _QUARTER_PI
        x = (x - 1.0) / (x + 1.0)
        mb = 0.5 * _MOREBITS
    else:
        y = 0.0
        mb = 0.0
    return y + (x + x * atan_poly(x * x) + mb)


@_hjit
def _angle4(aw, ax, ay, az, bw, bx, by, bz):
    """Angle between two unit 4-vectors, 2 atan2(|a - b|, |a + b|), accurate at both ends of [0, pi]."""
    m = math.sqrt((aw - bw) ** 2 + (ax - bx) ** 2 + (ay - by) ** 2 + (az - bz) ** 2)
    p = math.sqrt((aw + bw) ** 2 + (ax + bx) ** 2 + (ay + by) ** 2 + (az + bz) ** 2)
    if m <= p:
        return 2.0 * _atan01(m / p)
    return 2.0 * math.atan2(m, p)


@_hjit
def _slerp_coefs(phi, t):
    """(sin((1-t) phi), sin(t phi)) / sin(phi): slerp weights for an arc of angle phi (0 <= phi < pi)."""
    if t == 0.0:
        return 1.0, 0.0
    if t == 1.0:
        return 0.0, 1.0
    sp = _sin(phi)
    if sp == 0.0:
        return 1.0 - t, t
    return _sin((1.0 - t) * phi) / sp, _sin(t * phi) / sp


# ---------------------------------------------------------------------------------------------- two-key slerp
# The pairwise kernels work in blocks: gather a block into structure-of-arrays scratch, run a branch-free loop
# over it (which LLVM vectorises: no calls, selects only), then scatter and fix up the rare elements that need
# the general path (t outside [0, 1]) or are invalid. Interleaved (n, 4) loads and stores in one loop body keep
# LLVM from vectorising, hence the three loops.
_BLOCK = 1024


@_hjit
def _atan01_sel(x):
    """Branch-free Cephes atan on [0, 1] (the reduction is selected, not branched)."""
    big = x > 0.66
    xr = (x - 1.0) / (x + 1.0)
    x = xr if big else x
    y = _QUARTER_PI + 0.5 * _MOREBITS if big else 0.0
    return y + (x + x * atan_poly(x * x))


@_hjit
def _gather(q0, q1, t, lo, m, A, B, T):
    for i in range(m):
        for j in range(4):
            A[j, i] = q0[lo + i, j]
            B[j, i] = q1[lo + i, j]
        T[i] = t[lo + i]


@_hjit
def _normalise_block(A, B, T, m, F, tiny, huge, unit_tol):
    """Normalise A, B in place (columns within unit_tol of unit norm are kept bit for bit), flip B to A's
    hemisphere; F[i] = 1 for invalid input, 2 for t outside [0, 1], else 0; returns the sign in S."""
    for i in range(m):
        aw, ax, ay, az = A[0, i], A[1, i], A[2, i], A[3, i]
        bw, bx, by, bz = B[0, i], B[1, i], B[2, i], B[3, i]
        ti = T[i]
        n0 = aw * aw + ax * ax + ay * ay + az * az
        n1 = bw * bw + bx * bx + by * by + bz * bz
        s0 = 1.0 / math.sqrt(n0)
        s0 = 1.0 if abs(n0 - 1.0) <= unit_tol else s0
        s1 = 1.0 / math.sqrt(n1)
        s1 = 1.0 if abs(n1 - 1.0) <= unit_tol else s1
        s1 = math.copysign(s1, s0 * s1 * (aw * bw + ax * bx + ay * by + az * bz))
        A[0, i], A[1, i], A[2, i], A[3, i] = aw * s0, ax * s0, ay * s0, az * s0
        B[0, i], B[1, i], B[2, i], B[3, i] = bw * s1, bx * s1, by * s1, bz * s1
        ok = (n0 > tiny) & (n0 < huge) & (n1 > tiny) & (n1 < huge) & (abs(ti) < np.inf)
        inside = (ti >= 0.0) & (ti <= 1.0)
        F[i] = 2.0 if not inside else 0.0
        F[i] = 1.0 if not ok else F[i]


@_hjit
def _slerp_block(A, B, T, m, C0, C1):
    for i in range(m):
        aw, ax, ay, az = A[0, i], A[1, i], A[2, i], A[3, i]
        bw, bx, by, bz = B[0, i], B[1, i], B[2, i], B[3, i]
        ti = T[i]
        dw, dx, dy, dz = aw - bw, ax - bx, ay - by, az - bz
        ew, ex, ey, ez = aw + bw, ax + bx, ay + by, az + bz
        # x = tan(psi), psi = half the angle phi between the 4-vectors (psi <= pi/4 after the flip)
        x = math.sqrt((dw * dw + dx * dx + dy * dy + dz * dz) / (ew * ew + ex * ex + ey * ey + ez * ez))
        psi = _atan01_sel(x)
        y1 = ti * psi
        y0 = psi - y1
        # sin(2y) / sin(2 psi) with sin(2 psi) = 2x / (1 + x^2)
        r = (1.0 + x * x) / x
        c1 = r * _poly_sin(y1) * _poly_cos(y1)
        c0 = r * _poly_sin(y0) * _poly_cos(y0)
        c0 = 1.0 - ti if x == 0.0 else c0
        c1 = ti if x == 0.0 else c1
        c0 = 1.0 if ti == 0.0 else c0
        c1 = 0.0 if ti == 0.0 else c1
        c0 = 0.0 if ti == 1.0 else c0
        c1 = 1.0 if ti == 1.0 else c1
        C0[i] = c0
        C1[i] = c1


@_hjit
def _nlerp_block(A, B, T, m, C0, C1):
    for i in range(m):
        ti = T[i]
        s = 1.0 - ti
        w = s * A[0, i] + ti * B[0, i]
        x = s * A[1, i] + ti * B[1, i]
        y = s * A[2, i] + ti * B[2, i]
        z = s * A[3, i] + ti * B[3, i]
        r = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
        c0 = s * r
        c1 = ti * r
        c0 = 1.0 if ti == 0.0 else c0
        c1 = 0.0 if ti == 0.0 else c1
        c0 = 0.0 if ti == 1.0 else c0
        c1 = 1.0 if ti == 1.0 else c1
        C0[i] = c0
        C1[i] = c1


@_hjit
def _pairs(q0, q1, t, out, tiny, huge, unit_tol, is_slerp):
    n = q0.shape[0]
    A = np.empty((4, _BLOCK))
    B = np.empty((4, _BLOCK))
    T = np.empty(_BLOCK)
    F = np.empty(_BLOCK)
    C0 = np.empty(_BLOCK)
    C1 = np.empty(_BLOCK)
    bad = -1
    for lo in range(0, n, _BLOCK):
        m = min(n - lo, _BLOCK)
        _gather(q0, q1, t, lo, m, A, B, T)
        _normalise_block(A, B, T, m, F, tiny, huge, unit_tol)
        if is_slerp:
            _slerp_block(A, B, T, m, C0, C1)
        else:
            _nlerp_block(A, B, T, m, C0, C1)
        for i in range(m):
            f = F[i]
            if f != 0.0:
                if f == 1.0:
                    if bad < 0:
                        bad = lo + i
                    C0[i], C1[i] = 1.0, 0.0
                    A[0, i], A[1, i], A[2, i], A[3, i] = 1.0, 0.0, 0.0, 0.0
                elif is_slerp:  # t outside [0, 1]: general weights
                    C0[i], C1[i] = _slerp_coefs(
                        _angle4(A[0, i], A[1, i], A[2, i], A[3, i], B[0, i], B[1, i], B[2, i], B[3, i]), T[i]
                    )
            c0, c1 = C0[i], C1[i]
            for j in range(4):
                out[lo + i, j] = c0 * A[j, i] + c1 * B[j, i]
    return bad


@_kjit
def slerp_pairs(q0, q1, t, out, tiny, huge, unit_tol):
    return _pairs(q0, q1, t, out, tiny, huge, unit_tol, True)


@_kjit
def nlerp_pairs(q0, q1, t, out, tiny, huge, unit_tol):
    return _pairs(q0, q1, t, out, tiny, huge, unit_tol, False)


@_kjit
def lerp_pass(q0, q1, t, out):
    """Reference memory pass for the benchmark: reads the same data as slerp_pairs, writes q0 + t (q1 - q0)."""
    for i in range(q0.shape[0]):
        ti = t[i]
        for j in range(4):
            out[i, j] = q0[i, j] + ti * (q1[i, j] - q0[i, j])
    return -1


# ---------------------------------------------------------------------------------------------- tuples & jets
@_hjit
def _qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


@_hjit
def _qconj(a):
    return (a[0], -a[1], -a[2], -a[3])


@_hjit
def _qadd(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3])


@_hjit
def _qscale(a, s):
    return (a[0] * s, a[1] * s, a[2] * s, a[3] * s)


@_hjit
def _jmul(a0, a1, a2, b0, b1, b2, second):
    """Product rule to second order: (a b)' = a' b + a b', (a b)'' = a'' b + 2 a' b' + a b''.

    The jet functions skip (return zeros for) the second derivative unless ``second``."""
    c0 = _qmul(a0, b0)
    c1 = _qadd(_qmul(a1, b0), _qmul(a0, b1))
    c2 = _ZERO4
    if second:
        c2 = _qadd(_qadd(_qmul(a2, b0), _qscale(_qmul(a1, b1), 2.0)), _qmul(a0, b2))
    return c0, c1, c2


@_hjit
def _sinc_fns(s):
    """cos(x), sinc(x), d sinc/ds, d2 sinc/ds2 at s = x^2 >= 0."""
    x = math.sqrt(s)
    sx, cx = _sin_cos(x)
    sn = sx / x if x > 0.0 else 1.0
    if s < _SERIES_S:
        sn1 = _horner(_SN1, s)
        sn2 = _horner(_SN2, s)
    else:
        sn1 = (cx - sn) / (2.0 * s)
        sn2 = (-0.5 * sn - 3.0 * sn1) / (2.0 * s)
    return cx, sn, sn1, sn2


@_hjit
def _jexp(v0, v1, v2, second):
    """Jet of exp((0, v)) = (cos|v|, sinc|v| v) for a 3-vector jet v (value, first, second derivative)."""
    s = v0[0] * v0[0] + v0[1] * v0[1] + v0[2] * v0[2]
    s1 = 2.0 * (v0[0] * v1[0] + v0[1] * v1[1] + v0[2] * v1[2])
    s2 = 2.0 * (v1[0] * v1[0] + v1[1] * v1[1] + v1[2] * v1[2] + v0[0] * v2[0] + v0[1] * v2[1] + v0[2] * v2[2])
    c, sn, sn1, sn2 = _sinc_fns(s)
    c1 = -0.5 * sn
    c2 = -0.5 * sn1
    w0, w1, w2 = c, c1 * s1, c2 * s1 * s1 + c1 * s2
    f0, f1, f2 = sn, sn1 * s1, sn2 * s1 * s1 + sn1 * s2
    e0 = (w0, f0 * v0[0], f0 * v0[1], f0 * v0[2])
    e1 = (w1, f1 * v0[0] + f0 * v1[0], f1 * v0[1] + f0 * v1[1], f1 * v0[2] + f0 * v1[2])
    e2 = _ZERO4
    if second:
        e2 = (
            w2,
            f2 * v0[0] + 2.0 * f1 * v1[0] + f0 * v2[0],
            f2 * v0[1] + 2.0 * f1 * v1[1] + f0 * v2[1],
            f2 * v0[2] + 2.0 * f1 * v1[2] + f0 * v2[2],
        )
    return e0, e1, e2


@_hjit
def _jlog(x0, x1, x2, second):
    """Jet of log of a unit quaternion jet: log(w, v) = g(w) v, g = theta / sin(theta), w = cos(theta)."""
    w = x0[0]
    n = math.sqrt(x0[1] * x0[1] + x0[2] * x0[2] + x0[3] * x0[3])
    th = math.atan2(n, w)
    g = th / n if n > 0.0 else 1.0
    tau = th * th
    gw = _horner(_GW, tau) if tau < _SERIES_S else (th * w - n) / (n * n * n)
    w1 = x1[0]
    c = gw * w1
    l0 = (g * x0[1], g * x0[2], g * x0[3])
    l1 = (c * x0[1] + g * x1[1], c * x0[2] + g * x1[2], c * x0[3] + g * x1[3])
    l2 = _ZERO3
    if second:
        gww = _horner(_GWW, tau) if tau < _SERIES_S else (g + 3.0 * w * gw) / (n * n)
        a = gww * w1 * w1 + gw * x2[0]
        b = 2.0 * gw * w1
        l2 = (
            a * x0[1] + b * x1[1] + g * x2[1],
            a * x0[2] + b * x1[2] + g * x2[2],
            a * x0[3] + b * x1[3] + g * x2[3],
        )
    return l0, l1, l2


@_hjit
def _write_rates(out, i, s0, s1, s2, deriv, scale):
    """out[i] = body angular velocity 2 vec(s* s') (deriv 1) or acceleration 2 vec(s* s'') (deriv 2), times scale."""
    if deriv == 1:
        r = _qmul(_qconj(s0), s1)
    else:
        r = _qmul(_qconj(s0), s2)
    out[i, 0] = 2.0 * scale * r[1]
    out[i, 1] = 2.0 * scale * r[2]
    out[i, 2] = 2.0 * scale * r[3]


# ---------------------------------------------------------------------------------------------- intervals
@_kjit
def make_grid(times, grid):
    """grid[b] = segment containing the bin edge t_0 + b (t_last - t_0) / (len(grid) - 1): a bucket index that
    turns the interval search for unsorted queries into one table look-up plus a short binary search."""
    nb_ = grid.shape[0] - 1
    last = times.shape[0] - 2
    t0 = times[0]
    w = (times[-1] - t0) / nb_
    j = 0
    for b in range(nb_ + 1):
        e = t0 + b * w
        while j < last and times[j + 1] <= e:
            j += 1
        grid[b] = j


@_inl
def _bsearch(times, x, lo, hi):
    """Largest j in [lo, hi] with times[j] <= x (assumes times[lo] <= x)."""
    while lo < hi:
        mid = (lo + hi + 1) >> 1
        if times[mid] <= x:
            lo = mid
        else:
            hi = mid - 1
    return lo


@_hjit
def _locate(times, grid, x):
    """Segment index j in [0, n-2] with times[j] <= x < times[j+1] (clamped at both ends): the bucket grid, then
    a binary search over the few segments of the bucket. No state is carried from one query to the next, so
    the searches of successive queries overlap in the CPU (what matters for unsorted queries)."""
    last = times.shape[0] - 2
    if x < times[1]:
        return 0
    if x >= times[last]:
        return last
    nb_ = grid.shape[0] - 1
    # int/min/max spelled out: numba compiles builtins such as these as functions of their own, at every start
    b = np.int64((x - times[0]) * (nb_ / (times[-1] - times[0])))
    b = 0 if 0 > b else b
    b = nb_ - 1 if nb_ - 1 < b else b
    lo = grid[b] - 1
    lo = 0 if 0 > lo else lo
    hi = grid[b + 1] + 1
    hi = last if last < hi else hi
    if not (times[lo] <= x and (hi == last or x < times[hi + 1])):
        lo, hi = 1, last  # one call site: a literal argument would compile a second _bsearch
    return _bsearch(times, x, lo, hi)


@_inl
def _check_query(x, lo, hi, extrapolate):
    if not (abs(x) < np.inf):
        return False
    return extrapolate or (x >= lo and x <= hi)


# ---------------------------------------------------------------------------------------------- Slerp curve
@_kjit
def slerp_curve(times, grid, q, phi, lvec, x, out, deriv, extrapolate):
    bad = -1
    lo, hi = times[0], times[-1]
    for i in range(x.shape[0]):
        xi = x[i]
        if not _check_query(xi, lo, hi, extrapolate):
            if bad < 0:
                bad = i
            for j in range(out.shape[1]):
                out[i, j] = 0.0
            continue
        k = _locate(times, grid, xi)
        dt = times[k + 1] - times[k]
        if deriv == 0:
            h = (xi - times[k]) / dt
            c0, c1 = _slerp_coefs(phi[k], h)
            for j in range(4):
                out[i, j] = c0 * q[k, j] + c1 * q[k + 1, j]
        elif deriv == 1:
            for j in range(3):
                out[i, j] = 2.0 * lvec[k, j] / dt
        else:
            for j in range(3):
                out[i, j] = 0.0
    return bad


# ---------------------------------------------------------------------------------------------- Squad curve
_QBLOCK = 256


@_inl
def _blocked_locate(times, grid, x, lo, m, lo_t, hi_t, extrapolate, K):
    """K[i] = segment of query x[lo + i], or -1 for an invalid one; returns the first invalid index or -1."""
    bad = -1
    for i in range(m):
        xi = x[lo + i]
        if _check_query(xi, lo_t, hi_t, extrapolate):
            K[i] = _locate(times, grid, xi)
        else:
            K[i] = -1
            if bad < 0:
                bad = lo + i
    return bad


@_inl
def _gather_rows(seg, K, m, buf):
    for i in range(m):
        k = K[i]
        if k >= 0:
            for j in range(seg.shape[1]):
                buf[i, j] = seg[k, j]


@_hjit
def _coefs_fast(phi, inv_sin, t):
    """Slerp weights (sin((1-t) phi), sin(t phi)) / sin(phi) for 0 <= phi <= pi/2 and 0 <= t <= 1 (so that
    every half angle is within [0, pi/4] and the polynomials apply directly): sin(2y) = 2 sin(y) cos(y)."""
    psi = 0.5 * phi
    y1 = t * psi
    y0 = psi - y1
    c1 = 2.0 * _poly_sin(y1) * _poly_cos(y1) * inv_sin
    c0 = 2.0 * _poly_sin(y0) * _poly_cos(y0) * inv_sin
    c0 = 1.0 - t if phi == 0.0 else c0
    c1 = t if phi == 0.0 else c1
    c0 = 1.0 if t == 0.0 else (0.0 if t == 1.0 else c0)  # exact at the keys
    c1 = 0.0 if t == 0.0 else (1.0 if t == 1.0 else c1)
    return c0, c1


@_hjit
def _tan_coefs(x, u):
    """Slerp weights for an arc of angle 4 atan(x) (x = tan of a quarter of it, 0 <= x <= 1) at 0 <= u <= 1/2: the
    two-key slerp's branch-free formula (see _slerp_block)."""
    psi = _atan01_sel(x)
    y1 = u * psi
    y0 = psi - y1
    rr = (1.0 + x * x) / x
    c1 = rr * _poly_sin(y1) * _poly_cos(y1)
    c0 = rr * _poly_sin(y0) * _poly_cos(y0)
    c0 = 1.0 - u if x == 0.0 else c0
    c1 = u if x == 0.0 else c1
    c0 = 1.0 if u == 0.0 else c0
    c1 = 0.0 if u == 0.0 else c1
    return c0, c1


@_inl
def _squad_value(buf, row, xi, out, i):
    """out[i] = the squad value at xi from the gathered segment record buf[row]."""
    r = buf[row]
    dt = r[25]
    h = (xi - r[24]) / dt
    u = 2.0 * h * (1.0 - h)
    inside = h >= 0.0 and h <= 1.0
    if inside:
        c0, c1 = _coefs_fast(r[16], r[26], h)
    else:
        c0, c1 = _slerp_coefs(r[16], h)
    aw = c0 * r[0] + c1 * r[4]
    ax = c0 * r[1] + c1 * r[5]
    ay = c0 * r[2] + c1 * r[6]
    az = c0 * r[3] + c1 * r[7]
    if inside and r[17] <= _HALF_PI:
        c0, c1 = _coefs_fast(r[17], r[27], h)
    else:
        c0, c1 = _slerp_coefs(r[17], h)
    bw = c0 * r[8] + c1 * r[12]
    bx = c0 * r[9] + c1 * r[13]
    by = c0 * r[10] + c1 * r[14]
    bz = c0 * r[11] + c1 * r[15]
    dw, dx, dy, dz = aw - bw, ax - bx, ay - by, az - bz
    ew, ex, ey, ez = aw + bw, ax + bx, ay + by, az + bz
    m2 = dw * dw + dx * dx + dy * dy + dz * dz
    p2 = ew * ew + ex * ex + ey * ey + ez * ez
    if inside and m2 <= p2:  # angle between A and B at most pi/2; u in [0, 1/2]
        c0, c1 = _tan_coefs(math.sqrt(m2 / p2), u)
    else:
        c0, c1 = _slerp_coefs(2.0 * math.atan2(math.sqrt(m2), math.sqrt(p2)), u)
    out[i, 0] = c0 * aw + c1 * bw
    out[i, 1] = c0 * ax + c1 * bx
    out[i, 2] = c0 * ay + c1 * by
    out[i, 3] = c0 * az + c1 * bz


@_inl
def _squad_rate(buf, row, xi, out, i, deriv):
    """out[i] = the body angular velocity (deriv 1) or acceleration (deriv 2) at xi from buf[row]."""
    r = buf[row]
    dt = r[25]
    h = (xi - r[24]) / dt
    u = 2.0 * h * (1.0 - h)
    second = deriv == 2
    lv = (r[18], r[19], r[20])
    mv = (r[21], r[22], r[23])
    e0, e1, e2 = _jexp((h * lv[0], h * lv[1], h * lv[2]), lv, _ZERO3, second)
    qk = (r[0], r[1], r[2], r[3])
    A0, A1, A2 = _qmul(qk, e0), _qmul(qk, e1), _ZERO4
    if second:
        A2 = _qmul(qk, e2)
    e0, e1, e2 = _jexp((h * mv[0], h * mv[1], h * mv[2]), mv, _ZERO3, second)
    ak = (r[8], r[9], r[10], r[11])
    B0, B1, B2 = _qmul(ak, e0), _qmul(ak, e1), _ZERO4
    if second:
        B2 = _qmul(ak, e2)
    X0, X1, X2 = _jmul(_qconj(A0), _qconj(A1), _qconj(A2), B0, B1, B2, second)
    W0, W1, W2 = _jlog(X0, X1, X2, second)
    u1 = 2.0 - 4.0 * h
    u2 = -4.0
    V0 = (u * W0[0], u * W0[1], u * W0[2])
    V1 = (u1 * W0[0] + u * W1[0], u1 * W0[1] + u * W1[1], u1 * W0[2] + u * W1[2])
    V2 = (
        u2 * W0[0] + 2.0 * u1 * W1[0] + u * W2[0],
        u2 * W0[1] + 2.0 * u1 * W1[1] + u * W2[1],
        u2 * W0[2] + 2.0 * u1 * W1[2] + u * W2[2],
    )
    e0, e1, e2 = _jexp(V0, V1, V2, second)
    S0, S1, S2 = _jmul(A0, A1, A2, e0, e1, e2, second)
    _write_rates(out, i, S0, S1, S2, deriv, 1.0 / dt)
    if deriv == 2:  # the second 1 / dt apart: 1 / dt² alone overflows at spacings under 1e-154
        for j in range(3):
            out[i, j] = out[i, j] / dt


def squad_curve(times, grid, seg, x, out, deriv, extrapolate):
    """Segment k: S(h) = slerp(slerp(q_k, q_k+1, h), slerp(a_k, b_k, h), 2h(1-h)), without sign flips.

    ``seg[k]`` packs one record per segment: ``q_k (0:4), q_k+1 (4:8), a_k (8:12), b_k (12:16), phi_l (16),
    phi_m (17), L (18:21), M (21:24), t_k (24), dt_k (25), 1/sin(phi_l) (26), 1/sin(phi_m) (27)`` with
    ``L = log(q_k* q_k+1)``, ``M = log(a_k* b_k)`` and their norms; ``b_k`` is the incoming control point of key
    k+1. Queries go in blocks: locate all, gather their records (independent loads that overlap), then evaluate
    from the gathered copy (polynomial sin/cos on the usual path, see _coefs_fast).

    Values (``deriv`` 0) and rates (1, 2) are two kernels, :func:`squad_values` and :func:`squad_rates`, so that
    a run that only samples the curve never compiles the jets of the rates.
    """
    K = np.empty(_QBLOCK, dtype=np.int64)  # scratch of the kernels (allocated here: numba compiles np.empty)
    buf = np.empty((_QBLOCK, seg.shape[1]))
    if deriv == 0:
        return squad_values(times, grid, seg, x, out, extrapolate, K, buf)
    return squad_rates(times, grid, seg, x, out, deriv, extrapolate, K, buf)


@_kjit
def squad_values(times, grid, seg, x, out, extrapolate, K, buf):
    """:func:`squad_curve` for ``deriv = 0``: unit quaternions ``out (n, 4)``; ``K (_QBLOCK,)`` int64 and ``buf
    (_QBLOCK, 28)`` are scratch."""
    bad = -1
    n = x.shape[0]
    lo_t, hi_t = times[0], times[-1]
    for lo in range(0, n, _QBLOCK):
        m = n - lo if n - lo < _QBLOCK else _QBLOCK
        b = _blocked_locate(times, grid, x, lo, m, lo_t, hi_t, extrapolate, K)
        if bad < 0:
            bad = b
        _gather_rows(seg, K, m, buf)
        for i in range(m):
            if K[i] < 0:
                for j in range(out.shape[1]):
                    out[lo + i, j] = 0.0
            else:
                _squad_value(buf, i, x[lo + i], out, lo + i)
    return bad


@_kjit
def squad_rates(times, grid, seg, x, out, deriv, extrapolate, K, buf):
    """:func:`squad_curve` for ``deriv`` 1 or 2: body angular velocity or acceleration ``out (n, 3)``; scratch as
    :func:`squad_values`."""
    bad = -1
    n = x.shape[0]
    lo_t, hi_t = times[0], times[-1]
    for lo in range(0, n, _QBLOCK):
        m = n - lo if n - lo < _QBLOCK else _QBLOCK
        b = _blocked_locate(times, grid, x, lo, m, lo_t, hi_t, extrapolate, K)
        if bad < 0:
            bad = b
        _gather_rows(seg, K, m, buf)
        for i in range(m):
            if K[i] < 0:
                for j in range(out.shape[1]):
                    out[lo + i, j] = 0.0
            else:
                _squad_rate(buf, i, x[lo + i], out, lo + i, deriv)
    return bad


# ---------------------------------------------------------------------------------------------- rotation spline
@_hjit
def _rv_fns(s):
    """A, B, E, A'(s), B'(s) of the rotation-vector Jacobians at s = phi^2."""
    if s < _SERIES_S:
        return _horner(_A, s), _horner(_B, s), _horner(_E, s), _horner(_A1, s), _horner(_B1, s)
    phi = math.sqrt(s)
    sp, cp = math.sin(phi), math.cos(phi)
    sn = sp / phi
    sn1 = (cp - sn) / (2.0 * s)
    fa = (1.0 - cp) / s
    fb = (1.0 - sn) / s
    half = 0.5 * phi
    fe = (1.0 - half * math.cos(half) / math.sin(half)) / s
    return fa, fb, fe, (0.5 * sn - fa) / s, (-sn1 - fb) / s


@_hjit
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@_hjit
def _jr_mats(r, jr, jinv, kfn):
    """Right Jacobian J_r(r) (maps d r/dt to body angular velocity), its inverse, and k1, k2, k3 of the
    angular-acceleration term, for each rotation vector r[k]."""
    for k in range(r.shape[0]):
        x, y, z = r[k, 0], r[k, 1], r[k, 2]
        s = x * x + y * y + z * z
        fa, fb, fe, fa1, fb1 = _rv_fns(s)
        # [r]x and [r]x^2 = r r^T - s I
        hat = ((0.0, -z, y), (z, 0.0, -x), (-y, x, 0.0))
        rr = (x, y, z)
        for i in range(3):
            for j in range(3):
                h2 = rr[i] * rr[j] - (s if i == j else 0.0)
                idm = 1.0 if i == j else 0.0
                jr[k, i, j] = idm - fa * hat[i][j] + fb * h2
                jinv[k, i, j] = idm + 0.5 * hat[i][j] + fe * h2
        kfn[k, 0] = -2.0 * fa1
        kfn[k, 1] = 2.0 * fb1
        kfn[k, 2] = fb


@_hjit
def _nonlin(r0, r1, r2, p0, p1, p2, k1, k2, k3):
    """Angular-acceleration term (d/dt J_r(r)) rdot for rdot = p:
    k1 (r.p)(r x p) + k2 (r.p) r x (r x p) + k3 p x (r x p)."""
    dp = r0 * p0 + r1 * p1 + r2 * p2
    c0, c1, c2 = _cross(r0, r1, r2, p0, p1, p2)
    cc0, cc1, cc2 = _cross(r0, r1, r2, c0, c1, c2)
    d0, d1, d2 = _cross(p0, p1, p2, c0, c1, c2)
    return (
        dp * (k1 * c0 + k2 * cc0) + k3 * d0,
        dp * (k1 * c1 + k2 * cc1) + k3 * d1,
        dp * (k1 * c2 + k2 * cc2) + k3 * d2,
    )


@_hjit
def _inv3(m, out):
    a, b, c = m[0, 0], m[0, 1], m[0, 2]
    d, e, f = m[1, 0], m[1, 1], m[1, 2]
    g, h, i = m[2, 0], m[2, 1], m[2, 2]
    A = e * i - f * h
    B = f * g - d * i
    C = d * h - e * g
    det = a * A + b * B + c * C
    r = 1.0 / det
    out[0, 0], out[0, 1], out[0, 2] = A * r, (c * h - b * i) * r, (b * f - c * e) * r
    out[1, 0], out[1, 1], out[1, 2] = B * r, (a * i - c * g) * r, (c * d - a * f) * r
    out[2, 0], out[2, 1], out[2, 2] = C * r, (b * g - a * h) * r, (a * e - b * d) * r
    return det


@_hjit
def _spline_residual(dt, r, jr, jinv, kfn, diag, rhs0, omega, F):
    """F = M omega + N(omega) - b (see spline_rates); returns |F|^2."""
    n = omega.shape[0]
    m = n - 1
    total = 0.0
    for k in range(n):
        f0 = diag[k] * omega[k, 0] - rhs0[k, 0]
        f1 = diag[k] * omega[k, 1] - rhs0[k, 1]
        f2 = diag[k] * omega[k, 2] - rhs0[k, 2]
        if k >= 1:
            c = k - 1
            s = 2.0 / dt[c]
            f0 += s * (jr[c, 0, 0] * omega[c, 0] + jr[c, 0, 1] * omega[c, 1] + jr[c, 0, 2] * omega[c, 2])
            f1 += s * (jr[c, 1, 0] * omega[c, 0] + jr[c, 1, 1] * omega[c, 1] + jr[c, 1, 2] * omega[c, 2])
            f2 += s * (jr[c, 2, 0] * omega[c, 0] + jr[c, 2, 1] * omega[c, 1] + jr[c, 2, 2] * omega[c, 2])
            p0 = jinv[c, 0, 0] * omega[k, 0] + jinv[c, 0, 1] * omega[k, 1] + jinv[c, 0, 2] * omega[k, 2]
            p1 = jinv[c, 1, 0] * omega[k, 0] + jinv[c, 1, 1] * omega[k, 1] + jinv[c, 1, 2] * omega[k, 2]
            p2 = jinv[c, 2, 0] * omega[k, 0] + jinv[c, 2, 1] * omega[k, 1] + jinv[c, 2, 2] * omega[k, 2]
            n0, n1, n2 = _nonlin(r[c, 0], r[c, 1], r[c, 2], p0, p1, p2, kfn[c, 0], kfn[c, 1], kfn[c, 2])
            f0 += n0
            f1 += n1
            f2 += n2
        if k <= m - 1:
            s = 2.0 / dt[k]
            j = k + 1
            f0 += s * (jinv[k, 0, 0] * omega[j, 0] + jinv[k, 0, 1] * omega[j, 1] + jinv[k, 0, 2] * omega[j, 2])
            f1 += s * (jinv[k, 1, 0] * omega[j, 0] + jinv[k, 1, 1] * omega[j, 1] + jinv[k, 1, 2] * omega[j, 2])
            f2 += s * (jinv[k, 2, 0] * omega[j, 0] + jinv[k, 2, 1] * omega[j, 1] + jinv[k, 2, 2] * omega[j, 2])
        F[k, 0], F[k, 1], F[k, 2] = f0, f1, f2
        total += f0 * f0 + f1 * f1 + f2 * f2
    return total


@_hjit
def _nonlin_jacobian(r0, r1, r2, p0, p1, p2, k1, k2, k3, jinv_c, out):
    """out = (dN/dp)(r, p) @ J_r(r)^-1: the Newton diagonal-block term of row k (p = J_r^-1 omega_k)."""
    g = np.empty((3, 3))
    rp = r0 * p0 + r1 * p1 + r2 * p2
    cp0, cp1, cp2 = _cross(r0, r1, r2, p0, p1, p2)
    ccp0, ccp1, ccp2 = _cross(r0, r1, r2, cp0, cp1, cp2)
    for j in range(3):
        e0 = 1.0 if j == 0 else 0.0
        e1 = 1.0 if j == 1 else 0.0
        e2 = 1.0 if j == 2 else 0.0
        rd = r0 * e0 + r1 * e1 + r2 * e2
        ce0, ce1, ce2 = _cross(r0, r1, r2, e0, e1, e2)
        cce0, cce1, cce2 = _cross(r0, r1, r2, ce0, ce1, ce2)
        a0, a1, a2 = _cross(e0, e1, e2, cp0, cp1, cp2)
        b0, b1, b2 = _cross(p0, p1, p2, ce0, ce1, ce2)
        g[0, j] = k1 * (rd * cp0 + rp * ce0) + k2 * (rd * ccp0 + rp * cce0) + k3 * (a0 + b0)
        g[1, j] = k1 * (rd * cp1 + rp * ce1) + k2 * (rd * ccp1 + rp * cce1) + k3 * (a1 + b1)
        g[2, j] = k1 * (rd * cp2 + rp * ce2) + k2 * (rd * ccp2 + rp * cce2) + k3 * (a2 + b2)
    for i in range(3):
        for j in range(3):
            out[i, j] = g[i, 0] * jinv_c[0, j] + g[i, 1] * jinv_c[1, j] + g[i, 2] * jinv_c[2, j]


@_kjit
def spline_rates(dt, r, omega, max_iter, tol, damped):
    """Body angular velocities ``omega`` (N, 3) at the keys of the C2 rotation spline; returns the number of
    Newton steps taken, or -1 if ``max_iter`` steps did not reach ``tol``.

    Segment k is ``q_k exp(theta_k(tau))``, ``theta_k`` the cubic Hermite polynomial (in rotation-vector space)
    with ``theta(0) = 0``, ``theta'(0) = omega_k``, ``theta(dt_k) = r_k``, ``theta'(dt_k) = J_r(r_k)^-1 omega_k+1``.
    Row k of the system equates the angular acceleration ``J_r theta'' + (d/dt J_r) theta'`` at both sides of
    key k (C2); rows 0 and N-1 set it to zero at the end keys (natural spline):

        (2/dt_k-1) J_r(r_k-1) w_k-1 + 4 (1/dt_k-1 + 1/dt_k) w_k + (2/dt_k) J_r(r_k)^-1 w_k+1
            = 6 r_k-1 / dt_k-1^2 + 6 r_k / dt_k^2 - N(r_k-1, J_r(r_k-1)^-1 w_k)

    (terms with a missing neighbour dropped). The system is block tridiagonal with 3x3 blocks and quadratic in
    omega (N depends on w_k only); Newton's method with one block Thomas sweep per step solves it, plain or
    (``damped``) halving each step until |F| decreases.
    """
    m = r.shape[0]
    n = m + 1
    jr = np.empty((m, 3, 3))
    jinv = np.empty((m, 3, 3))
    kfn = np.empty((m, 3))
    _jr_mats(r, jr, jinv, kfn)
    diag = np.empty(n)
    rhs0 = np.zeros((n, 3))
    for k in range(n):
        d = 0.0
        if k >= 1:
            d += 4.0 / dt[k - 1]
            for j in range(3):
                rhs0[k, j] += 6.0 * r[k - 1, j] / (dt[k - 1] * dt[k - 1])
        if k <= m - 1:
            d += 4.0 / dt[k]
            for j in range(3):
                rhs0[k, j] += 6.0 * r[k, j] / (dt[k] * dt[k])
        diag[k] = d
    for k in range(n):
        for j in range(3):
            omega[k, j] = 0.0
    F = np.empty((n, 3))
    trial = np.empty((n, 3))
    dinv = np.empty((n, 3, 3))
    y = np.empty((n, 3))
    dk = np.empty((3, 3))
    wm = np.empty((3, 3))
    delta = np.empty((n, 3))
    fnorm = _spline_residual(dt, r, jr, jinv, kfn, diag, rhs0, omega, F)
    prev = np.inf
    for it in range(max_iter):
        # Newton direction: block Thomas on the Jacobian (M plus the diagonal blocks dN/dw_k)
        for k in range(n):
            for i in range(3):
                for j in range(3):
                    dk[i, j] = diag[k] if i == j else 0.0
            y0, y1, y2 = -F[k, 0], -F[k, 1], -F[k, 2]
            if k >= 1:
                c = k - 1
                p0 = jinv[c, 0, 0] * omega[k, 0] + jinv[c, 0, 1] * omega[k, 1] + jinv[c, 0, 2] * omega[k, 2]
                p1 = jinv[c, 1, 0] * omega[k, 0] + jinv[c, 1, 1] * omega[k, 1] + jinv[c, 1, 2] * omega[k, 2]
                p2 = jinv[c, 2, 0] * omega[k, 0] + jinv[c, 2, 1] * omega[k, 1] + jinv[c, 2, 2] * omega[k, 2]
                _nonlin_jacobian(r[c, 0], r[c, 1], r[c, 2], p0, p1, p2, kfn[c, 0], kfn[c, 1], kfn[c, 2], jinv[c], wm)
                for i in range(3):
                    for j in range(3):
                        dk[i, j] += wm[i, j]
                # D'_k = D_k - L_k D'^-1_{k-1} U_{k-1},  y_k -= L_k D'^-1_{k-1} y_{k-1}
                s = 2.0 / dt[c]
                for i in range(3):
                    for j in range(3):
                        wm[i, j] = s * (jr[c, i, 0] * dinv[c, 0, j] + jr[c, i, 1] * dinv[c, 1, j]
                                        + jr[c, i, 2] * dinv[c, 2, j])
                for i in range(3):
                    for j in range(3):
                        dk[i, j] -= s * (wm[i, 0] * jinv[c, 0, j] + wm[i, 1] * jinv[c, 1, j] + wm[i, 2] * jinv[c, 2, j])
                y0 -= wm[0, 0] * y[c, 0] + wm[0, 1] * y[c, 1] + wm[0, 2] * y[c, 2]
                y1 -= wm[1, 0] * y[c, 0] + wm[1, 1] * y[c, 1] + wm[1, 2] * y[c, 2]
                y2 -= wm[2, 0] * y[c, 0] + wm[2, 1] * y[c, 1] + wm[2, 2] * y[c, 2]
            y[k, 0], y[k, 1], y[k, 2] = y0, y1, y2
            _inv3(dk, dinv[k])
        for k in range(n - 1, -1, -1):
            z0, z1, z2 = y[k, 0], y[k, 1], y[k, 2]
            if k <= m - 1:
                s = 2.0 / dt[k]
                j = k + 1
                z0 -= s * (jinv[k, 0, 0] * delta[j, 0] + jinv[k, 0, 1] * delta[j, 1] + jinv[k, 0, 2] * delta[j, 2])
                z1 -= s * (jinv[k, 1, 0] * delta[j, 0] + jinv[k, 1, 1] * delta[j, 1] + jinv[k, 1, 2] * delta[j, 2])
                z2 -= s * (jinv[k, 2, 0] * delta[j, 0] + jinv[k, 2, 1] * delta[j, 1] + jinv[k, 2, 2] * delta[j, 2])
            for i in range(3):
                delta[k, i] = dinv[k, i, 0] * z0 + dinv[k, i, 1] * z1 + dinv[k, i, 2] * z2
        # damped step: halve until the residual decreases (or the step is negligible)
        lam = 1.0
        for _ in range(40):
            for k in range(n):
                for j in range(3):
                    trial[k, j] = omega[k, j] + lam * delta[k, j]
            fnew = _spline_residual(dt, r, jr, jinv, kfn, diag, rhs0, trial, F)
            if not damped or fnew <= (1.0 - 1e-4 * lam) * fnorm or fnew == 0.0:
                break
            lam *= 0.5
        else:
            # no decrease along the Newton direction: at the rounding floor (or stuck)
            fnew = _spline_residual(dt, r, jr, jinv, kfn, diag, rhs0, omega, F)
            size = 0.0
            step = 0.0
            for k in range(n):
                for j in range(3):
                    size = max(size, abs(omega[k, j]))
                    step = max(step, abs(delta[k, j]))
            return it + 1 if step <= 1e-10 * size else -1
        step = 0.0
        size = 0.0
        for k in range(n):
            for j in range(3):
                step = max(step, abs(lam * delta[k, j]))
                omega[k, j] = trial[k, j]
                size = max(size, abs(omega[k, j]))
        fnorm = fnew
        if not (step < np.inf):
            return -1
        if step <= tol * size:
            return it + 1
        # stagnation at the rounding level (keys whose spacing spans many orders of magnitude)
        if it >= 3 and step >= 0.5 * prev and step <= 1e-10 * size:
            return it + 1
        prev = step
    return -1


@_kjit
def spline_coefs(dt, r, omega, coef):
    """coef[k] = (c1, c2, c3): theta_k(tau) = c1 tau + c2 tau^2 + c3 tau^3 (Hermite form, see spline_rates)."""
    m = r.shape[0]
    jr = np.empty((m, 3, 3))
    jinv = np.empty((m, 3, 3))
    kfn = np.empty((m, 3))
    _jr_mats(r, jr, jinv, kfn)
    for k in range(m):
        d = dt[k]
        for j in range(3):
            rho = jinv[k, j, 0] * omega[k + 1, 0] + jinv[k, j, 1] * omega[k + 1, 1] + jinv[k, j, 2] * omega[k + 1, 2]
            coef[k, 0, j] = omega[k, j]
            coef[k, 1, j] = (3.0 * r[k, j] - 2.0 * d * omega[k, j] - d * rho) / (d * d)
            coef[k, 2, j] = (-2.0 * r[k, j] + d * omega[k, j] + d * rho) / (d * d * d)


@_kjit
def spline_curve(times, grid, q, coef, x, out, deriv, extrapolate, inv_unit):
    """Evaluate the C2 spline; ``coef`` is in time units of ``1 / inv_unit`` seconds (a power of two near the key
    spacing, so that the polynomials neither under- nor overflow whatever the spacing in seconds)."""
    bad = -1
    lo, hi = times[0], times[-1]
    for i in range(x.shape[0]):
        xi = x[i]
        if not _check_query(xi, lo, hi, extrapolate):
            if bad < 0:
                bad = i
            for j in range(out.shape[1]):
                out[i, j] = 0.0
            continue
        k = _locate(times, grid, xi)
        tau = (xi - times[k]) * inv_unit
        # half the rotation vector: v = theta / 2
        v0 = 0.5 * (((coef[k, 2, 0] * tau + coef[k, 1, 0]) * tau + coef[k, 0, 0]) * tau)
        v1 = 0.5 * (((coef[k, 2, 1] * tau + coef[k, 1, 1]) * tau + coef[k, 0, 1]) * tau)
        v2 = 0.5 * (((coef[k, 2, 2] * tau + coef[k, 1, 2]) * tau + coef[k, 0, 2]) * tau)
        qk = (q[k, 0], q[k, 1], q[k, 2], q[k, 3])
        if deriv == 0:
            n = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
            sn, cn = _sin_cos(n)
            f = sn / n if n > 0.0 else 1.0
            r = _qmul(qk, (cn, f * v0, f * v1, f * v2))
            out[i, 0], out[i, 1], out[i, 2], out[i, 3] = r
            continue
        d1 = (
            0.5 * ((3.0 * coef[k, 2, 0] * tau + 2.0 * coef[k, 1, 0]) * tau + coef[k, 0, 0]),
            0.5 * ((3.0 * coef[k, 2, 1] * tau + 2.0 * coef[k, 1, 1]) * tau + coef[k, 0, 1]),
            0.5 * ((3.0 * coef[k, 2, 2] * tau + 2.0 * coef[k, 1, 2]) * tau + coef[k, 0, 2]),
        )
        d2 = (
            3.0 * coef[k, 2, 0] * tau + coef[k, 1, 0],
            3.0 * coef[k, 2, 1] * tau + coef[k, 1, 1],
            3.0 * coef[k, 2, 2] * tau + coef[k, 1, 2],
        )
        e0, e1, e2 = _jexp((v0, v1, v2), d1, d2, deriv == 2)
        _write_rates(out, i, e0, e1, e2, deriv, inv_unit)
        if deriv == 2:
            for j in range(3):
                out[i, j] = out[i, j] * inv_unit
    return bad


# ---------------------------------------------------------------------------------------------- positions
@_kjit
def natural_second_derivs(dt, p, m2):
    """Second derivatives m2 (N, D) of the natural cubic spline through p (N, D) (m2[0] = m2[-1] = 0), by the
    Thomas algorithm on  dt[k-1] m_{k-1} + 2 (dt[k-1] + dt[k]) m_k + dt[k] m_{k+1} = 6 (slope_k - slope_{k-1})."""
    n, dim = p.shape
    for j in range(dim):
        m2[0, j] = 0.0
        m2[n - 1, j] = 0.0
    if n < 3:
        return
    cp = np.empty(n)
    dp = np.empty((n, dim))
    cp[0] = 0.0
    for j in range(dim):
        dp[0, j] = 0.0
    for k in range(1, n - 1):
        a = dt[k - 1]
        b = 2.0 * (dt[k - 1] + dt[k])
        c = dt[k]
        den = b - a * cp[k - 1]
        cp[k] = c / den
        for j in range(dim):
            rhs = 6.0 * ((p[k + 1, j] - p[k, j]) / dt[k] - (p[k, j] - p[k - 1, j]) / dt[k - 1])
            dp[k, j] = (rhs - a * dp[k - 1, j]) / den
    for k in range(n - 2, 0, -1):
        for j in range(dim):
            m2[k, j] = dp[k, j] - cp[k] * m2[k + 1, j]


def hermite_curve(times, grid, p, m0, m1, x, out, deriv, extrapolate):
    """Cubic Hermite segments: p_k, p_k+1 with end tangents m0[k], m1[k] (units per second). Values (``deriv`` 0)
    and rates (1, 2) are two kernels, :func:`hermite_values` and :func:`hermite_rates` (compiled on first use)."""
    if deriv == 0:
        return hermite_values(times, grid, p, m0, m1, x, out, extrapolate)
    return hermite_rates(times, grid, p, m0, m1, x, out, deriv, extrapolate)


@_kjit
def hermite_values(times, grid, p, m0, m1, x, out, extrapolate):
    """:func:`hermite_curve` for ``deriv = 0``: positions ``out (n, D)``."""
    bad = -1
    lo, hi = times[0], times[-1]
    dim = p.shape[1]
    for i in range(x.shape[0]):
        xi = x[i]
        if not _check_query(xi, lo, hi, extrapolate):
            if bad < 0:
                bad = i
            for j in range(dim):
                out[i, j] = 0.0
            continue
        k = _locate(times, grid, xi)
        d = times[k + 1] - times[k]
        s = (xi - times[k]) / d
        s2 = s * s
        s3 = s2 * s
        h00 = 2.0 * s3 - 3.0 * s2 + 1.0
        h10 = s3 - 2.0 * s2 + s
        h01 = -2.0 * s3 + 3.0 * s2
        h11 = s3 - s2
        for j in range(dim):
            out[i, j] = h00 * p[k, j] + h01 * p[k + 1, j] + d * (h10 * m0[k, j] + h11 * m1[k, j])
    return bad


@_kjit
def hermite_rates(times, grid, p, m0, m1, x, out, deriv, extrapolate):
    """:func:`hermite_curve` for ``deriv`` 1 (velocities) or 2 (accelerations): ``out (n, D)``."""
    bad = -1
    lo, hi = times[0], times[-1]
    dim = p.shape[1]
    for i in range(x.shape[0]):
        xi = x[i]
        if not _check_query(xi, lo, hi, extrapolate):
            if bad < 0:
                bad = i
            for j in range(dim):
                out[i, j] = 0.0
            continue
        k = _locate(times, grid, xi)
        d = times[k + 1] - times[k]
        s = (xi - times[k]) / d
        if deriv == 1:
            s2 = s * s
            g00 = (6.0 * s2 - 6.0 * s) / d
            g10 = 3.0 * s2 - 4.0 * s + 1.0
            g01 = -g00
            g11 = 3.0 * s2 - 2.0 * s
            for j in range(dim):
                out[i, j] = g00 * p[k, j] + g01 * p[k + 1, j] + g10 * m0[k, j] + g11 * m1[k, j]
        else:
            g00 = (12.0 * s - 6.0) / (d * d)
            g10 = (6.0 * s - 4.0) / d
            g11 = (6.0 * s - 2.0) / d
            for j in range(dim):
                out[i, j] = g00 * (p[k, j] - p[k + 1, j]) + g10 * m0[k, j] + g11 * m1[k, j]
    return bad

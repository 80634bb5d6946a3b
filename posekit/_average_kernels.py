"""Compiled loops behind :mod:`posekit.average` (numba, cached on disk).

Arrays come in grouped and C-contiguous from the wrappers: quaternions ``(G, N, 4)``, translations
``(G, N, 3)``, weights ``(G, N)`` (or a ``(1, 1)`` dummy with ``use_w = False``). Quaternions need not be unit:
every formula here is invariant to the norm and sign of each input (the moment kernel divides by ``|q|²``, the
residual kernels use ``atan2`` and directions only), so no normalised copy of the input is ever made.

Loss codes (``code``): 0 = L2 (``ρ = θ²/2``), 1 = L1 (``ρ = θ``), 2 = Huber, 3 = Cauchy, with scale ``k``:

* Huber: ``ρ = θ²/2`` for ``θ ≤ k``, ``kθ − k²/2`` beyond;
* Cauchy: ``ρ = (k²/2) log(1 + θ²/k²)``.

The iterative kernels minimise ``f(m) = Σ wᵢ ρ(d(m, xᵢ))`` by Newton steps with the exact Riemannian Hessian
(on SO(3), constant curvature 1/4: ``Hess = ρ''(θ) uuᵀ + ρ'(θ) · ½cot(θ/2) (I − uuᵀ)``; in R³ the last factor
is ``1/r``), safeguarded: a Newton step that raises ``f`` is undone and replaced by the IRLS (Weiszfeld for
L1) step ``δ = Σ wᵢ ρ'(θᵢ) uᵢ / Σ wᵢ ρ'(θᵢ)/θᵢ``, which is also taken whenever the Hessian is not positive
definite. Steps are applied on the right: ``m ← m ⊗ exp(δ)`` (rotation vector ``δ``, radians).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ._batch import jit as _jit
from ._kernels import _MOREBITS, _T3P8, atan_poly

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

L2, L1, HUBER, CAUCHY = 0, 1, 2, 3
# A Cauchy Newton step of at most this share of the loss scale is taken without checking the cost (the Hessian
# changes on the scale of the loss scale, so the quadratic model is good to ~10 % there); this spares the log of
# the cost in the last passes, where the steps are short.
_TRUST = 0.1


# Reductions over members: written branch-free on flat arrays so that LLVM vectorises them; "reassoc" lets it
# reorder the sums (pairs of SIMD lanes), "contract" allows fused multiply-adds. No NaN/Inf assumptions are made.
_vjit = nb.njit(cache=True, nogil=True, fastmath={"reassoc", "contract"}, error_model="numpy")
_kvjit = nb.njit(  # type: ignore[call-overload]  # numba's stubs lack the wrapper options
    cache=True, nogil=True, fastmath={"reassoc", "contract"}, error_model="numpy", no_cfunc_wrapper=True)  # as _kjit
_hvjit = nb.njit(  # type: ignore[call-overload]  # numba's stubs lack the wrapper options
    cache=True, nogil=True, fastmath={"reassoc", "contract"}, error_model="numpy",
    no_cpython_wrapper=True, no_cfunc_wrapper=True)  # as _hjit (compiled callers only)

@_jit
def atan_pos(x):
    """atan(x) for x in [0, inf], to about 1 ulp (Cephes' atan, branch-free so that it vectorises)."""
    big = x > _T3P8
    mid = x > 0.66
    r1 = -1.0 / x  # all candidates first, then selects: no branches in the loops that call this
    r2 = (x - 1.0) / (x + 1.0)
    xr = r1 if big else (r2 if mid else x)
    y0 = 0.5 * math.pi if big else (0.25 * math.pi if mid else 0.0)
    extra = _MOREBITS if big else (0.5 * _MOREBITS if mid else 0.0)
    return y0 + ((xr + xr * atan_poly(xr * xr)) + extra)


@_jit
def half_angle(s, c, rs, rc):
    """atan2(s, c) for s, c ≥ 0 (not both 0), given rs = 1/s and rc = 1/c (either may be inf): Cephes' atan
    with its three ranges picked by selects, one division."""
    big = s > _T3P8 * c
    mid = s > 0.66 * c
    r2 = (s - c) / (s + c)
    xr = -c * rs if big else (r2 if mid else s * rc)
    y0 = 0.5 * math.pi if big else (0.25 * math.pi if mid else 0.0)
    extra = _MOREBITS if big else (0.5 * _MOREBITS if mid else 0.0)
    return y0 + ((xr + xr * atan_poly(xr * xr)) + extra)


_LN2_HI = 6.93147180369123816490e-01  # fdlibm's split of log(2)
_LN2_LO = 1.90821492927058770002e-10
# fdlibm's e_log.c: log(1 + f) = f − hfsq + s (hfsq + R(s²)), s = f / (2 + f), |s| ≤ 0.1716, R minimax, error
# below 2^-58.45
_LG1, _LG2, _LG3 = 6.666666666666735130e-01, 3.999999999940941908e-01, 2.857142874366239149e-01
_LG4, _LG5, _LG6 = 2.222219843214978396e-01, 1.818357216161805012e-01, 1.531383769920937332e-01
_LG7 = 1.479819860511658591e-01


# the scaling of log1p_pos: y >= 2^k is multiplied by 2^-k for k = 512, 256, ..., 1, then once more by 1/2
# above √2, so that y ends in [√½, √2]
_LOG_E = np.array([512.0, 256.0, 128.0, 64.0, 32.0, 16.0, 8.0, 4.0, 2.0, 1.0, 1.0])
_LOG_AT = np.array([2.0**k for k in _LOG_E[:-1]] + [math.sqrt(2.0)])
_LOG_BY = np.array([2.0**-k for k in _LOG_E])


@_inl
def log1p_pos(t):
    """log(1 + t) for t ≥ 0 (inf for inf), within 2 ulp of math.log1p (tested), branch-free so that it
    vectorises (a libm call in a loop keeps LLVM from vectorising it). y = 1 + t is scaled by exact powers of two
    into [√½, √2] (a fixed table of selects), then fdlibm's kernel gives log(1 + f), f = y − 1; for t < √2 − 1 no
    scaling is needed and f = t keeps the full relative precision of a small t."""
    y = 1.0 + t
    e = 0.0
    for i in range(_LOG_E.shape[0]):  # a fixed trip count: LLVM unrolls it into selects
        big = y >= _LOG_AT[i]
        y = y * _LOG_BY[i] if big else y
        e += _LOG_E[i] if big else 0.0
    # y in [1/√2, √2] now, for every finite t; fdlibm's log kernel on f = y − 1 (for e = 0, f = t exactly)
    f = t if e == 0.0 else y - 1.0
    hfsq = 0.5 * f * f
    s = f / (2.0 + f)
    z = s * s
    R = z * (_LG1 + z * (_LG2 + z * (_LG3 + z * (_LG4 + z * (_LG5 + z * (_LG6 + z * _LG7))))))
    r = e * _LN2_HI - ((hfsq - (s * (hfsq + R) + e * _LN2_LO)) - f)
    return r if t < math.inf else t


@_kvjit
def moments(qf, w, use_w, G, N, out, tiny, huge):
    """``out[g] = Σ wᵢ qᵢqᵢᵀ/|qᵢ|²`` as its 10 upper entries (ww wx wy wz xx xy xz yy yz zz) and Σ wᵢ in [10].

    ``qf`` is the flat ``(G·N·4,)`` view, ``w`` the flat ``(G·N,)`` weights. Returns the flat index ``g·N + i``
    of the first zero / non-finite quaternion, or -1.
    """
    nbad = 0
    for g in range(G):
        a0 = a1 = a2 = a3 = a4 = a5 = a6 = a7 = a8 = a9 = 0.0
        ws = 0.0
        o = g * N
        for j in range(N):
            i = o + j
            qw, qx, qy, qz = qf[4 * i], qf[4 * i + 1], qf[4 * i + 2], qf[4 * i + 3]
            n2 = qw * qw + qx * qx + qy * qy + qz * qz
            ok = (n2 > tiny) & (n2 < huge)
            nbad += 0 if ok else 1
            wi = w[i] if use_w else 1.0
            s = wi / n2 if ok else 0.0
            ws += wi
            sw, sx, sy = s * qw, s * qx, s * qy
            a0 += sw * qw
            a1 += sw * qx
            a2 += sw * qy
            a3 += sw * qz
            a4 += sx * qx
            a5 += sx * qy
            a6 += sx * qz
            a7 += sy * qy
            a8 += sy * qz
            a9 += s * qz * qz
        out[g, 0], out[g, 1], out[g, 2], out[g, 3], out[g, 4] = a0, a1, a2, a3, a4
        out[g, 5], out[g, 6], out[g, 7], out[g, 8], out[g, 9] = a5, a6, a7, a8, a9
        out[g, 10] = ws
    if nbad == 0:
        return -1
    for i in range(G * N):
        qw, qx, qy, qz = qf[4 * i], qf[4 * i + 1], qf[4 * i + 2], qf[4 * i + 3]
        n2 = qw * qw + qx * qx + qy * qy + qz * qz
        if not ((n2 > tiny) & (n2 < huge)):
            return i
    return -1


@_hjit
def _residual(mw, mx, my, mz, qw, qx, qy, qz):
    """conj(m) ⊗ q flipped to c ≥ 0: returns (c, vx, vy, vz, s = |v|) (not normalised)."""
    c = mw * qw + mx * qx + my * qy + mz * qz
    vx = mw * qx - mx * qw - my * qz + mz * qy
    vy = mw * qy + mx * qz - my * qw - mz * qx
    vz = mw * qz - mx * qy + my * qx - mz * qw
    sg = 1.0 if c >= 0.0 else -1.0
    c, vx, vy, vz = sg * c, sg * vx, sg * vy, sg * vz
    return c, vx, vy, vz, math.sqrt(vx * vx + vy * vy + vz * vz)


@_kvjit
def angles(qf, G, N, mean, out):
    """Geodesic angles ``out[g·N + i] = d(mean[g], q[g, i])`` in radians (flat in, flat out)."""
    for g in range(G):
        mw, mx, my, mz = mean[g, 0], mean[g, 1], mean[g, 2], mean[g, 3]
        o = g * N
        for j in range(N):
            i = o + j
            c, vx, vy, vz, s = _residual(mw, mx, my, mz, qf[4 * i], qf[4 * i + 1], qf[4 * i + 2], qf[4 * i + 3])
            out[i] = 2.0 * atan_pos(s / c)


@_kvjit
def spread(qf, w, use_w, G, N, mean, out):
    """``out[g] = sqrt(Σ wᵢ θᵢ² / Σ wᵢ)``: weighted RMS geodesic deviation from ``mean[g]`` (radians)."""
    for g in range(G):
        mw, mx, my, mz = mean[g, 0], mean[g, 1], mean[g, 2], mean[g, 3]
        acc = 0.0
        ws = 0.0
        o = g * N
        for j in range(N):
            i = o + j
            c, vx, vy, vz, s = _residual(mw, mx, my, mz, qf[4 * i], qf[4 * i + 1], qf[4 * i + 2], qf[4 * i + 3])
            th = 2.0 * atan_pos(s / c)
            wi = w[i] if use_w else 1.0
            acc += wi * th * th
            ws += wi
        out[g] = math.sqrt(acc / ws)


@_hjit
def _chol_solve(h00, h01, h02, h11, h12, h22, gx, gy, gz):
    """Solve the SPD 3x3 system H δ = g by Cholesky; ok = False when a pivot is not clearly positive."""
    tr = h00 + h11 + h22
    eps = 1e-12 * tr
    if not (tr > 0.0) or h00 <= eps:
        return False, 0.0, 0.0, 0.0
    l00 = math.sqrt(h00)
    l10 = h01 / l00
    l20 = h02 / l00
    d1 = h11 - l10 * l10
    if d1 <= eps:
        return False, 0.0, 0.0, 0.0
    l11 = math.sqrt(d1)
    l21 = (h12 - l20 * l10) / l11
    d2 = h22 - l20 * l20 - l21 * l21
    if d2 <= eps:
        return False, 0.0, 0.0, 0.0
    l22 = math.sqrt(d2)
    y0 = gx / l00
    y1 = (gy - l10 * y0) / l11
    y2 = (gz - l20 * y0 - l21 * y1) / l22
    x2 = y2 / l22
    x1 = (y1 - l21 * x2) / l11
    x0 = (y0 - l10 * x1 - l20 * x2) / l00
    return True, x0, x1, x2


def _make_rot_pass(code, with_cost=True):
    """The member pass specialised for one loss (``code`` is a compile-time constant, so the loop has no
    dispatch and vectorises); ``with_cost=False`` leaves the cost out (returned as 0): for Cauchy its log is a
    third of the pass, and the iteration needs it only to check a step."""

    @_hvjit
    def rot_pass(qf, w, use_w, o, N, mw, mx, my, mz, k):
        """One pass over members o..o+N at mean m: cost, gradient (3), Hessian (6), IRLS denominator.

        Per member, with θ the residual angle, v = θu its rotation vector, ψ = ρ'(θ)/θ: cost wρ, gradient wψv,
        Hessian w[ρ'' uuᵀ + ψ (θ/2)cot(θ/2) (I − uuᵀ)], denominator wψ. For L1 a member exactly at m is skipped.
        """
        f = 0.0
        gx = gy = gz = 0.0
        hs = 0.0  # coefficient of I
        h00 = h01 = h02 = h11 = h12 = h22 = 0.0  # coefficient matrix of u uᵀ
        den = 0.0
        kk = k * k
        for j in range(N):
            i = o + j
            c, vx, vy, vz, s = _residual(mw, mx, my, mz, qf[4 * i], qf[4 * i + 1], qf[4 * i + 2], qf[4 * i + 3])
            wi = w[i] if use_w else 1.0
            pos = s > 0.0
            inv0 = 1.0 / s
            rc = 1.0 / c
            th = 2.0 * half_angle(s, c, inv0, rc)
            ts0 = th * inv0
            ts1 = 2.0 * rc
            inv = inv0 if pos else 0.0
            ts = ts0 if pos else ts1  # θ / s, smooth through s = 0
            if code == L2:
                psi, d2, rho = 1.0, 1.0, 0.5 * th * th
            elif code == L1:
                wi = wi if pos else 0.0
                p0 = inv / ts0  # 1/θ
                psi, d2, rho = (p0 if pos else 0.0), 0.0, th
            elif code == HUBER:
                inside = th <= k
                p0 = k / th
                r0 = 0.5 * th * th
                r1 = k * th - 0.5 * kk
                psi = 1.0 if inside else p0
                d2 = 1.0 if inside else 0.0
                rho = r0 if inside else r1
            else:
                t2 = th * th / kk
                psi = 1.0 / (1.0 + t2)
                d2 = (1.0 - t2) * psi * psi
                rho = 0.5 * kk * log1p_pos(t2) if with_cost else 0.0
            wp = wi * psi
            f += wi * rho
            gs = wp * ts
            gx += gs * vx
            gy += gs * vy
            gz += gs * vz
            beta = wp * ts * c * 0.5  # ψ (θ/2) cot(θ/2)
            a = (wi * d2 - beta) * inv * inv
            hs += beta
            h00 += a * vx * vx
            h01 += a * vx * vy
            h02 += a * vx * vz
            h11 += a * vy * vy
            h12 += a * vy * vz
            h22 += a * vz * vz
            den += wp
        return f, gx, gy, gz, hs + h00, h01, h02, hs + h11, h12, hs + h22, den

    return rot_pass


_p_l2, _p_l1, _p_hu, _p_ca = (_make_rot_pass(c) for c in (L2, L1, HUBER, CAUCHY))
_p_ca_nocost = _make_rot_pass(CAUCHY, with_cost=False)


@_hjit
def _right_exp(mw, mx, my, mz, dx, dy, dz):
    """m ⊗ exp(δ) for the rotation vector δ, renormalised."""
    t = math.sqrt(dx * dx + dy * dy + dz * dz)
    h = 0.5 * t
    if h < 1e-4:
        sc = 0.5 * (1.0 - h * h / 6.0)
    else:
        sc = 0.5 * math.sin(h) / h
    ew, ex, ey, ez = math.cos(h), sc * dx, sc * dy, sc * dz
    rw = mw * ew - mx * ex - my * ey - mz * ez
    rx = mw * ex + mx * ew + my * ez - mz * ey
    ry = mw * ey - mx * ez + my * ew + mz * ex
    rz = mw * ez + mx * ey - my * ex + mz * ew
    n = 1.0 / math.sqrt(rw * rw + rx * rx + ry * ry + rz * rz)
    return rw * n, rx * n, ry * n, rz * n


@_hjit
def _rot_vertex(qf, w, use_w, o, N, aw, ax, ay, az):
    """The member k nearest to a (largest |cos(θ/2)| relative to |q|, members o..o+N), and whether it is the L1
    median: at x_k the subgradient condition is |Σ_{i away} wᵢ uᵢ| ≤ Σ_{i at x_k} wᵢ. Returns (ok, x_k)."""
    best, k = -1.0, 0
    for j in range(N):
        i = o + j
        qw, qx, qy, qz = qf[4 * i], qf[4 * i + 1], qf[4 * i + 2], qf[4 * i + 3]
        c = abs(aw * qw + ax * qx + ay * qy + az * qz) / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        if c > best:
            best, k = c, j
    i0 = o + k
    qw, qx, qy, qz = qf[4 * i0], qf[4 * i0 + 1], qf[4 * i0 + 2], qf[4 * i0 + 3]
    n = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    mw, mx, my, mz = qw * n, qx * n, qy * n, qz * n
    gx = gy = gz = 0.0
    at = 0.0
    for j in range(N):
        i = o + j
        c, vx, vy, vz, s = _residual(mw, mx, my, mz, qf[4 * i], qf[4 * i + 1], qf[4 * i + 2], qf[4 * i + 3])
        wi = w[i] if use_w else 1.0
        if s <= 1e-14 * c:
            at += wi
        else:
            gx += wi * vx / s
            gy += wi * vy / s
            gz += wi * vz / s
    return math.sqrt(gx * gx + gy * gy + gz * gz) <= at, mw, mx, my, mz


@_kjit
def distances(t, mean, out):
    """Euclidean distances ``out[g, i] = |t[g, i] − mean[g]|``."""
    for g in range(t.shape[0]):
        for i in range(t.shape[1]):
            dx = t[g, i, 0] - mean[g, 0]
            dy = t[g, i, 1] - mean[g, 1]
            dz = t[g, i, 2] - mean[g, 2]
            out[g, i] = math.sqrt(dx * dx + dy * dy + dz * dz)


def _make_vec_pass(code):
    """The R³ member pass specialised for one loss (``code`` a closure constant, as in _make_rot_pass: only its
    branches are typed)."""

    @_hjit
    def vec_pass(tf, w, use_w, o, N, mx, my, mz, k):
        """One pass over the points o..o+N (``tf`` flat ``(·3,)``, ``w`` flat) at m: as the SO(3) pass, in R³, with
        (ρ(r), ρ'(r), ρ''(r)) of the loss at each distance r."""
        f = 0.0
        gx = gy = gz = 0.0
        hs = 0.0
        h00 = h01 = h02 = h11 = h12 = h22 = 0.0
        den = 0.0
        for j in range(N):
            i = o + j
            wi = w[i] if use_w else 1.0
            if wi == 0.0:
                continue
            vx, vy, vz = tf[3 * i] - mx, tf[3 * i + 1] - my, tf[3 * i + 2] - mz
            r = math.sqrt(vx * vx + vy * vy + vz * vz)
            if r == 0.0:
                if code != L1:
                    hs += wi
                    den += wi
                continue
            if code == L2:
                phi, d1, d2 = 0.5 * r * r, r, 1.0
            elif code == L1:
                phi, d1, d2 = r, 1.0, 0.0
            elif code == HUBER:
                if r <= k:
                    phi, d1, d2 = 0.5 * r * r, r, 1.0
                else:
                    phi, d1, d2 = k * r - 0.5 * k * k, k, 0.0
            else:
                t2 = (r / k) * (r / k)
                d = 1.0 + t2
                phi, d1, d2 = 0.5 * k * k * math.log1p(t2), r / d, (1.0 - t2) / (d * d)
            f += wi * phi
            inv = 1.0 / r
            ux, uy, uz = vx * inv, vy * inv, vz * inv
            gs = wi * d1
            gx += gs * ux
            gy += gs * uy
            gz += gs * uz
            beta = wi * d1 * inv
            a = wi * d2 - beta
            hs += beta
            h00 += a * ux * ux
            h01 += a * ux * uy
            h02 += a * ux * uz
            h11 += a * uy * uy
            h12 += a * uy * uz
            h22 += a * uz * uz
            den += beta
        return f, gx, gy, gz, hs + h00, h01, h02, hs + h11, h12, hs + h22, den

    return vec_pass


_v_l2, _v_l1, _v_hu, _v_ca = (_make_vec_pass(c) for c in (L2, L1, HUBER, CAUCHY))


@_hjit
def _vec_vertex(tf, w, use_w, o, N, mx, my, mz):
    """Nearest member k to m (points o..o+N of the flat ``tf``) and whether it is the geometric median:
    |Σ_{i ≠ x_k} wᵢ uᵢ| ≤ Σ_{i = x_k} wᵢ."""
    best, k = np.inf, 0
    for j in range(N):
        i = 3 * (o + j)
        d = (tf[i] - mx) ** 2 + (tf[i + 1] - my) ** 2 + (tf[i + 2] - mz) ** 2
        if d < best:
            best, k = d, j
    b = 3 * (o + k)
    px, py, pz = tf[b], tf[b + 1], tf[b + 2]
    gx = gy = gz = 0.0
    at = 0.0
    for j in range(N):
        wi = w[o + j] if use_w else 1.0
        i = 3 * (o + j)
        vx, vy, vz = tf[i] - px, tf[i + 1] - py, tf[i + 2] - pz
        r = math.sqrt(vx * vx + vy * vy + vz * vz)
        if r == 0.0:
            at += wi
        else:
            gx += wi * vx / r
            gy += wi * vy / r
            gz += wi * vz / r
    return math.sqrt(gx * gx + gy * gy + gz * gz) <= at, px, py, pz


def _make_iterate(code):
    """The safeguarded Newton / IRLS iteration for the loss ``code``, for rotations (``so3``: members are flat unit
    quaternions, steps multiply by ``exp``) or for points of R³ (steps add): one algorithm, which calls the pass,
    the step and the vertex test of its kind (each with the same signature for both). One kernel serves both kinds
    (``so3`` is an argument), so that a run that averages rotations and positions compiles it once. ``code`` is
    a closure constant: numba prunes the branches on it before typing, so a kernel types and compiles the pass of
    its own loss only (and, unlike closed-over functions, it keeps the cache key stable). :func:`rot_iterate`
    and :func:`vec_iterate` make each kernel on its first use."""

    @_kjit
    def iterate(data, w, use_w, so3, G, N, start, scale, tol, rel_tol, wsum, max_iter, out, iters, steps, conv):
        """Minimise Σ wᵢ ρ(d(m, xᵢ)) per group g from ``start[g]`` (a unit quaternion, or a point of R³).

        ``data``: the flat ``(G·N·4,)`` quaternions (``so3``) or the flat ``(G·N·3,)`` points (R³), ``w`` the flat
        ``(G·N,)`` weights (a dummy with ``use_w = False``). A group has
        converged when a step is at most ``max(tol[g], rel_tol · f / wsum[g])`` (radians or data units), ``f`` the
        cost at the point the step starts from (for L1, ``f / Σw`` is the mean residual); for the smooth losses
        (L2, Huber, Cauchy) also when two Newton steps in a row converge quadratically, ``d ≤ d_prev / 100``, and
        the error they leave, ``d³ / d_prev²`` (the next step at the observed rate), is at most that tolerance:
        this saves the pass that would only confirm it.

        Safeguards: a Newton step (or an extrapolated IRLS step) that raised the cost is undone for the IRLS
        step from the previous point, and later Newton steps are halved (doubled back after a good one); where
        the Hessian is not positive definite (flat or concave stretches of a Cauchy cost) the IRLS step is doubled
        while that lowers the cost; for L1 a rejected step, and every 5th step, tests whether the nearest member
        is the median (its subgradient condition). For Cauchy a Newton step shorter than ``_TRUST`` times the loss
        scale is taken unchecked, and the cost (the log in every member's term) is computed only in the passes
        that check a step. Writes the minimiser to ``out[g]``, the number of passes to ``iters[g]``, the last step
        to ``steps[g]`` and whether it converged to ``conv[g]``.
        """
        for g in range(G):
            k = scale[g]
            conv[g] = False
            mw, mx, my, mz = (start[g, 0], start[g, 1], start[g, 2], start[g, 3]) if so3 else (
                0.0, start[g, 0], start[g, 1], start[g, 2])
            pw, px, py, pz = mw, mx, my, mz
            f_prev = np.inf
            fdx = fdy = fdz = 0.0
            checked = False  # the step that led here must not have raised the cost (Newton or extrapolated)
            was_newton = False  # ... and it was a full Newton step
            last_ok = False  # ... and it was a (possibly damped) Newton step
            boost = 1.0
            damp = 1.0
            step = np.inf
            smooth = code != L1
            lazy = code == CAUCHY and rel_tol == 0.0  # the cost (its log) is computed only to check a step
            it = 0
            while it < max_iter:
                it += 1
                need_cost = checked or not lazy
                # the pass of this loss (the other branches are pruned before typing); for Cauchy with or without
                # its cost
                if not so3:  # the R³ pass always has its cost (it is cheap there)
                    if code == L2:
                        res = _v_l2(data, w, use_w, g * N, N, mx, my, mz, k)
                    elif code == L1:
                        res = _v_l1(data, w, use_w, g * N, N, mx, my, mz, k)
                    elif code == HUBER:
                        res = _v_hu(data, w, use_w, g * N, N, mx, my, mz, k)
                    else:
                        res = _v_ca(data, w, use_w, g * N, N, mx, my, mz, k)
                elif code == L2:
                    res = _p_l2(data, w, use_w, g * N, N, mw, mx, my, mz, k)
                elif code == L1:
                    res = _p_l1(data, w, use_w, g * N, N, mw, mx, my, mz, k)
                elif code == HUBER:
                    res = _p_hu(data, w, use_w, g * N, N, mw, mx, my, mz, k)
                elif need_cost:
                    res = _p_ca(data, w, use_w, g * N, N, mw, mx, my, mz, k)
                else:
                    res = _p_ca_nocost(data, w, use_w, g * N, N, mw, mx, my, mz, k)
                f, gx, gy, gz, h00, h01, h02, h11, h12, h22, den = res
                # max() and min() spelled out (as numba evaluates them): numba compiles these builtins as functions
                # of their own, at every start
                tol_g = tol[g]
                if rel_tol != 0.0:
                    rel_g = rel_tol * f / wsum[g]
                    tol_g = rel_g if rel_g > tol_g else tol_g
                if checked and f > f_prev + 1e-10 * abs(f_prev):
                    # the step raised the cost: undo it and take the IRLS step from the previous point
                    if so3:
                        mw, mx, my, mz = _right_exp(pw, px, py, pz, fdx, fdy, fdz)
                    else:
                        mw, mx, my, mz = 0.0, px + fdx, py + fdy, pz + fdz
                    step = math.sqrt(fdx * fdx + fdy * fdy + fdz * fdz)
                    checked = was_newton = last_ok = False
                    boost = 1.0
                    damp *= 0.5
                    if step <= tol_g:
                        conv[g] = True
                        break
                    # a rejected step is the mark of the kink at a member (L1): test the nearest one now
                    vertex_now = code == L1
                else:
                    if checked and last_ok:  # a (damped) Newton step lowered the cost
                        damp = 2.0 * damp if 2.0 * damp < 1.0 else 1.0
                    if den > 0.0:
                        fdx, fdy, fdz = gx / den, gy / den, gz / den
                    else:
                        fdx = fdy = fdz = 0.0
                    ok, dx, dy, dz = _chol_solve(h00, h01, h02, h11, h12, h22, gx, gy, gz)
                    if ok:
                        dx, dy, dz = damp * dx, damp * dy, damp * dz
                    else:
                        # IRLS step; on flat or concave stretches IRLS crawls, so the smooth losses double it while
                        # the doubled steps lower the cost
                        b = boost if smooth else 1.0
                        dx, dy, dz = b * fdx, b * fdy, b * fdz
                    d_prev = step if was_newton else np.inf  # the step that led here was full Newton and lowered f
                    checked = ok or (smooth and boost > 1.0)
                    if lazy and ok and math.sqrt(dx * dx + dy * dy + dz * dz) <= _TRUST * k:
                        checked = False  # a Newton step this short against the loss scale: the quadratic model holds
                    if code == CAUCHY and checked and not need_cost:  # (only lazy Cauchy leaves the cost out)
                        # the cost here is needed after all, to check the step
                        if so3:
                            f = _p_ca(data, w, use_w, g * N, N, mw, mx, my, mz, k)[0]
                        else:
                            f = _v_ca(data, w, use_w, g * N, N, mx, my, mz, k)[0]
                    pw, px, py, pz = mw, mx, my, mz
                    f_prev = f
                    was_newton = ok and damp == 1.0
                    last_ok = ok
                    if smooth:
                        boost = 1.0 if ok else (1024.0 if 1024.0 < 2.0 * boost else 2.0 * boost)
                    if so3:
                        mw, mx, my, mz = _right_exp(mw, mx, my, mz, dx, dy, dz)
                    else:
                        mw, mx, my, mz = 0.0, mx + dx, my + dy, mz + dz
                    step = math.sqrt(dx * dx + dy * dy + dz * dz)
                    if step <= tol_g:
                        conv[g] = True
                        break
                    quadratic = was_newton and smooth and d_prev < np.inf and step <= 0.01 * d_prev
                    if quadratic and step**3 <= tol_g * d_prev**2:
                        conv[g] = True
                        break
                    # Newton and Weiszfeld crawl towards a median that sits on a member (L1): test the nearest one
                    vertex_now = code == L1 and it % 5 == 0
                if code == L1 and vertex_now:  # (only L1 tests vertices: the other kernels leave this out)
                    if so3:  # the member nearest to m, and whether it is the L1 median (its subgradient condition)
                        ok, vw, vx, vy, vz = _rot_vertex(data, w, use_w, g * N, N, mw, mx, my, mz)
                    else:
                        vw = 0.0
                        ok, vx, vy, vz = _vec_vertex(data, w, use_w, g * N, N, mx, my, mz)
                    if ok:
                        mw, mx, my, mz = vw, vx, vy, vz
                        step = 0.0
                        conv[g] = True
                        break
            if so3:
                out[g, 0], out[g, 1], out[g, 2], out[g, 3] = mw, mx, my, mz
            else:
                out[g, 0], out[g, 1], out[g, 2] = mx, my, mz
            iters[g] = it
            steps[g] = step

    return iterate


_ITERATE: dict[int, object] = {}


def _iterate_kernel(code):
    kernel = _ITERATE.get(code)
    if kernel is None:
        kernel = _ITERATE[code] = _make_iterate(code)
    return kernel


def rot_iterate(qf, w, use_w, G, N, start, code, scale, tol, rel_tol, wsum, max_iter, out, iters, steps, conv):
    """The iteration of :func:`_make_iterate` on rotations (``qf`` the flat ``(G·N·4,)`` quaternions, ``w`` the flat
    weights) for the loss ``code`` (the kernel of that loss, compiled on its first use)."""
    _iterate_kernel(int(code))(qf, w, use_w, True, G, N, start, scale, tol, rel_tol, wsum, max_iter, out, iters,
                               steps, conv)


def vec_iterate(t, w, use_w, G, N, start, code, scale, tol, rel_tol, wsum, max_iter, out, iters, steps, conv):
    """The iteration of :func:`_make_iterate` on points of R³ (``t`` the C-contiguous ``(G, N, 3)`` points, ``w``
    the ``(G, N)`` weights) for the loss ``code`` (the same kernel as :func:`rot_iterate`'s)."""
    _iterate_kernel(int(code))(t.reshape(-1), w.reshape(-1), use_w, False, G, N, start, scale, tol, rel_tol, wsum,
                               max_iter, out, iters, steps, conv)


@_kjit
def hist_lower_median(x, w, use_w, G, N, out):
    """Per row g of the flat ``(G·N,)`` finite values ``x``: the smallest value at which the cumulative weight of
    the values at or below it reaches half the row's total (the lower median for equal weights; a relative
    slack of 1e-12 on the half makes equal weights agree with ``use_w = False``). In about two passes: the
    weight is binned into 4096 bins over [min, max], the bin holding the half-weight point is kept, and so on
    (on the kept members only) until at most 256 remain, which are sorted."""
    B = 4096
    cnt = np.zeros(B)
    vals = np.empty(N)
    wts = np.empty(N)
    for g in range(G):
        o = g * N
        total = 0.0
        lo, hi = x[o], x[o]
        for j in range(N):
            v = x[o + j]
            lo = min(lo, v)
            hi = max(hi, v)
            total += w[o + j] if use_w else 1.0
        target = 0.5 * total * (1.0 - 1e-12)  # equal weights must give the same member as no weights
        below = 0.0  # weight of the members already known to lie below the kept ones
        m = N  # kept members; the first level reads x directly
        first = True
        while True:
            if m <= 256 or not (hi > lo):
                if first:
                    for j in range(N):
                        vals[j] = x[o + j]
                        wts[j] = w[o + j] if use_w else 1.0
                if not (hi > lo):
                    out[g] = lo
                    break
                order = np.argsort(vals[:m], kind="mergesort")
                acc = below
                res = vals[order[m - 1]]
                for t in range(m):
                    acc += wts[order[t]]
                    if acc >= target:
                        res = vals[order[t]]
                        break
                out[g] = res
                break
            cnt[:] = 0.0
            sc = B / (hi - lo)
            for j in range(m):
                v = x[o + j] if first else vals[j]
                wj = (w[o + j] if use_w else 1.0) if first else wts[j]
                b = min(int((v - lo) * sc), B - 1)
                cnt[b] += wj
            acc = below
            b = 0
            while b < B - 1 and acc + cnt[b] < target:
                acc += cnt[b]
                b += 1
            below = acc
            k = 0
            nlo, nhi = np.inf, -np.inf
            for j in range(m):
                v = x[o + j] if first else vals[j]
                wj = (w[o + j] if use_w else 1.0) if first else wts[j]
                if min(int((v - lo) * sc), B - 1) == b:
                    vals[k] = v
                    wts[k] = wj
                    k += 1
                    nlo = min(nlo, v)
                    nhi = max(nhi, v)
            m = k
            lo, hi = nlo, nhi
            first = False

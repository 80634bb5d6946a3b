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

_jit = nb.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")

L2, L1, HUBER, CAUCHY = 0, 1, 2, 3


@_jit
def moments(q, w, use_w, out, tiny, huge):
    """``out[g] = Σ wᵢ qᵢqᵢᵀ/|qᵢ|²`` as its 10 upper entries (ww wx wy wz xx xy xz yy yz zz) and Σ wᵢ in [10].

    Returns the flat index ``g * N + i`` of the first zero / non-finite quaternion, or -1.
    """
    bad = -1
    G, N = q.shape[0], q.shape[1]
    for g in range(G):
        a0 = a1 = a2 = a3 = a4 = a5 = a6 = a7 = a8 = a9 = 0.0
        ws = 0.0
        for i in range(N):
            qw, qx, qy, qz = q[g, i, 0], q[g, i, 1], q[g, i, 2], q[g, i, 3]
            n2 = qw * qw + qx * qx + qy * qy + qz * qz
            if not (n2 > tiny and n2 < huge):
                if bad < 0:
                    bad = g * N + i
                continue
            s = 1.0 / n2
            if use_w:
                wi = w[g, i]
                s *= wi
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
        if not use_w:
            ws = float(N)
        out[g, 0], out[g, 1], out[g, 2], out[g, 3], out[g, 4] = a0, a1, a2, a3, a4
        out[g, 5], out[g, 6], out[g, 7], out[g, 8], out[g, 9] = a5, a6, a7, a8, a9
        out[g, 10] = ws
    return bad


@_jit
def _residual(mw, mx, my, mz, qw, qx, qy, qz):
    """conj(m) ⊗ q flipped to c ≥ 0: returns (c, vx, vy, vz, s = |v|) (not normalised)."""
    c = mw * qw + mx * qx + my * qy + mz * qz
    vx = mw * qx - mx * qw - my * qz + mz * qy
    vy = mw * qy + mx * qz - my * qw - mz * qx
    vz = mw * qz - mx * qy + my * qx - mz * qw
    if c < 0.0:
        c, vx, vy, vz = -c, -vx, -vy, -vz
    return c, vx, vy, vz, math.sqrt(vx * vx + vy * vy + vz * vz)


@_jit
def angles(q, mean, out):
    """Geodesic angles ``out[g, i] = d(mean[g], q[g, i])`` in radians."""
    for g in range(q.shape[0]):
        mw, mx, my, mz = mean[g, 0], mean[g, 1], mean[g, 2], mean[g, 3]
        for i in range(q.shape[1]):
            c, vx, vy, vz, s = _residual(mw, mx, my, mz, q[g, i, 0], q[g, i, 1], q[g, i, 2], q[g, i, 3])
            out[g, i] = 2.0 * math.atan2(s, c)


@_jit
def spread(q, w, use_w, mean, out):
    """``out[g] = sqrt(Σ wᵢ θᵢ² / Σ wᵢ)``: weighted RMS geodesic deviation from ``mean[g]`` (radians)."""
    for g in range(q.shape[0]):
        mw, mx, my, mz = mean[g, 0], mean[g, 1], mean[g, 2], mean[g, 3]
        acc = 0.0
        ws = 0.0
        for i in range(q.shape[1]):
            c, vx, vy, vz, s = _residual(mw, mx, my, mz, q[g, i, 0], q[g, i, 1], q[g, i, 2], q[g, i, 3])
            th = 2.0 * math.atan2(s, c)
            wi = w[g, i] if use_w else 1.0
            acc += wi * th * th
            ws += wi
        out[g] = math.sqrt(acc / ws)


@_jit
def _loss(th, code, k):
    """(ρ(θ), ρ'(θ), ρ''(θ)) of the loss ``code`` with scale ``k``."""
    if code == L2:
        return 0.5 * th * th, th, 1.0
    if code == L1:
        return th, 1.0, 0.0
    if code == HUBER:
        if th <= k:
            return 0.5 * th * th, th, 1.0
        return k * th - 0.5 * k * k, k, 0.0
    t2 = (th / k) * (th / k)
    d = 1.0 + t2
    return 0.5 * k * k * math.log1p(t2), th / d, (1.0 - t2) / (d * d)


@_jit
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


@_jit
def _rot_pass(q, w, use_w, g, mw, mx, my, mz, code, k):
    """One pass over group g at mean m: cost, gradient, Hessian (6), IRLS denominator."""
    f = 0.0
    gx = gy = gz = 0.0
    hs = 0.0  # coefficient of I
    h00 = h01 = h02 = h11 = h12 = h22 = 0.0  # coefficient matrix of u uᵀ
    den = 0.0
    for i in range(q.shape[1]):
        c, vx, vy, vz, s = _residual(mw, mx, my, mz, q[g, i, 0], q[g, i, 1], q[g, i, 2], q[g, i, 3])
        wi = w[g, i] if use_w else 1.0
        if wi == 0.0:
            continue
        if s <= 1e-150 * c:  # exactly at m: ρ is smooth there except for L1, whose term is skipped
            if code != L1:
                hs += wi
                den += wi
            continue
        th = 2.0 * math.atan2(s, c)
        phi, d1, d2 = _loss(th, code, k)
        f += wi * phi
        inv = 1.0 / s
        ux, uy, uz = vx * inv, vy * inv, vz * inv
        gs = wi * d1
        gx += gs * ux
        gy += gs * uy
        gz += gs * uz
        beta = wi * d1 * 0.5 * c * inv  # ρ'(θ) · ½cot(θ/2)
        a = wi * d2 - beta
        hs += beta
        h00 += a * ux * ux
        h01 += a * ux * uy
        h02 += a * ux * uz
        h11 += a * uy * uy
        h12 += a * uy * uz
        h22 += a * uz * uz
        den += wi * d1 / th
    return f, gx, gy, gz, hs + h00, h01, h02, hs + h11, h12, hs + h22, den


@_jit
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


@_jit
def rot_iterate(q, w, use_w, start, code, scale, tol, max_iter, out, iters, steps):
    """Minimise Σ wᵢ ρ(d(m, qᵢ)) per group from ``start`` (unit (G, 4)); see the module docstring.

    Writes the minimiser to ``out[g]``, the number of passes to ``iters[g]`` and the last accepted step
    (radians) to ``steps[g]``; a group converged when ``steps[g] <= tol``.
    """
    for g in range(q.shape[0]):
        k = scale[g]
        mw, mx, my, mz = start[g, 0], start[g, 1], start[g, 2], start[g, 3]
        pw, px, py, pz = mw, mx, my, mz
        f_prev = np.inf
        fdx = fdy = fdz = 0.0
        last_newton = False
        step = np.inf
        it = 0
        while it < max_iter:
            it += 1
            f, gx, gy, gz, h00, h01, h02, h11, h12, h22, den = _rot_pass(q, w, use_w, g, mw, mx, my, mz, code, k)
            if last_newton and f > f_prev + 1e-10 * abs(f_prev):
                # the Newton step raised the cost: undo it and take the IRLS step from the previous point
                mw, mx, my, mz = _right_exp(pw, px, py, pz, fdx, fdy, fdz)
                step = math.sqrt(fdx * fdx + fdy * fdy + fdz * fdz)
                last_newton = False
                if step <= tol:
                    break
                continue
            if den > 0.0:
                fdx, fdy, fdz = gx / den, gy / den, gz / den
            else:
                fdx = fdy = fdz = 0.0
            ok, dx, dy, dz = _chol_solve(h00, h01, h02, h11, h12, h22, gx, gy, gz)
            if not ok:
                dx, dy, dz = fdx, fdy, fdz
            pw, px, py, pz = mw, mx, my, mz
            f_prev = f
            last_newton = ok
            mw, mx, my, mz = _right_exp(mw, mx, my, mz, dx, dy, dz)
            step = math.sqrt(dx * dx + dy * dy + dz * dz)
            if step <= tol:
                break
        out[g, 0], out[g, 1], out[g, 2], out[g, 3] = mw, mx, my, mz
        iters[g] = it
        steps[g] = step


@_jit
def distances(t, mean, out):
    """Euclidean distances ``out[g, i] = |t[g, i] − mean[g]|``."""
    for g in range(t.shape[0]):
        for i in range(t.shape[1]):
            dx = t[g, i, 0] - mean[g, 0]
            dy = t[g, i, 1] - mean[g, 1]
            dz = t[g, i, 2] - mean[g, 2]
            out[g, i] = math.sqrt(dx * dx + dy * dy + dz * dz)


@_jit
def _vec_pass(t, w, use_w, g, mx, my, mz, code, k):
    f = 0.0
    gx = gy = gz = 0.0
    hs = 0.0
    h00 = h01 = h02 = h11 = h12 = h22 = 0.0
    den = 0.0
    for i in range(t.shape[1]):
        wi = w[g, i] if use_w else 1.0
        if wi == 0.0:
            continue
        vx, vy, vz = t[g, i, 0] - mx, t[g, i, 1] - my, t[g, i, 2] - mz
        r = math.sqrt(vx * vx + vy * vy + vz * vz)
        if r == 0.0:
            if code != L1:
                hs += wi
                den += wi
            continue
        phi, d1, d2 = _loss(r, code, k)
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


@_jit
def vec_iterate(t, w, use_w, start, code, scale, tol, max_iter, out, iters, steps):
    """Minimise Σ wᵢ ρ(|m − tᵢ|) per group in R³ from ``start`` (G, 3); ``tol[g]`` is absolute per group."""
    for g in range(t.shape[0]):
        k = scale[g]
        mx, my, mz = start[g, 0], start[g, 1], start[g, 2]
        px, py, pz = mx, my, mz
        f_prev = np.inf
        fdx = fdy = fdz = 0.0
        last_newton = False
        step = np.inf
        it = 0
        while it < max_iter:
            it += 1
            f, gx, gy, gz, h00, h01, h02, h11, h12, h22, den = _vec_pass(t, w, use_w, g, mx, my, mz, code, k)
            if last_newton and f > f_prev + 1e-10 * abs(f_prev):
                mx, my, mz = px + fdx, py + fdy, pz + fdz
                step = math.sqrt(fdx * fdx + fdy * fdy + fdz * fdz)
                last_newton = False
                if step <= tol[g]:
                    break
                continue
            if den > 0.0:
                fdx, fdy, fdz = gx / den, gy / den, gz / den
            else:
                fdx = fdy = fdz = 0.0
            ok, dx, dy, dz = _chol_solve(h00, h01, h02, h11, h12, h22, gx, gy, gz)
            if not ok:
                dx, dy, dz = fdx, fdy, fdz
            px, py, pz = mx, my, mz
            f_prev = f
            last_newton = ok
            mx, my, mz = mx + dx, my + dy, mz + dz
            step = math.sqrt(dx * dx + dy * dy + dz * dz)
            if step <= tol[g]:
                break
        out[g, 0], out[g, 1], out[g, 2] = mx, my, mz
        iters[g] = it
        steps[g] = step

"""Compiled loops behind :mod:`posekit.quat` (numba, cached on disk).

Every kernel works on C-contiguous 2-D arrays ``(n, 4)`` / ``(n, 3)`` / ``(n, 3, 3)`` prepared by the wrappers
in :mod:`posekit.quat` (which handle broadcasting and dtype), writes into ``out`` and returns the index of
the first input element that was not a valid input (NaN, infinity, or a zero-norm quaternion where a rotation
is needed), or -1. The wrappers turn that index into an error message. The loops are written so that one pass
over memory does all the work: validation costs no extra pass.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_jit = nb.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")

# Norm² below this (or above _HUGE) cannot be normalised reliably: treated as a zero / invalid quaternion.
_TINY64 = 1e-300
_HUGE64 = 1e300


@_jit
def multiply(a, b, out):
    bad = -1
    for i in range(a.shape[0]):
        aw, ax, ay, az = a[i, 0], a[i, 1], a[i, 2], a[i, 3]
        bw, bx, by, bz = b[i, 0], b[i, 1], b[i, 2], b[i, 3]
        out[i, 0] = aw * bw - ax * bx - ay * by - az * bz
        out[i, 1] = aw * bx + ax * bw + ay * bz - az * by
        out[i, 2] = aw * by - ax * bz + ay * bw + az * bx
        out[i, 3] = aw * bz + ax * by - ay * bx + az * bw
        s = aw + ax + ay + az + bw + bx + by + bz
        if bad < 0 and not (abs(s) < np.inf):
            bad = i
    return bad


@_jit
def rotate(q, v, out, tiny, huge):
    bad = -1
    for i in range(q.shape[0]):
        w, x, y, z = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
        vx, vy, vz = v[i, 0], v[i, 1], v[i, 2]
        n2 = w * w + x * x + y * y + z * z
        if not (n2 > tiny and n2 < huge and abs(vx + vy + vz) < np.inf):
            if bad < 0:
                bad = i
            n2 = 1.0
        s = 2.0 / n2
        # v' = v + w t + u x t, t = 2 u x v / |q|^2  (u = vector part)
        tx = s * (y * vz - z * vy)
        ty = s * (z * vx - x * vz)
        tz = s * (x * vy - y * vx)
        out[i, 0] = vx + w * tx + (y * tz - z * ty)
        out[i, 1] = vy + w * ty + (z * tx - x * tz)
        out[i, 2] = vz + w * tz + (x * ty - y * tx)
    return bad


@_jit
def to_matrix(q, out, tiny, huge):
    bad = -1
    for i in range(q.shape[0]):
        w, x, y, z = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
        n2 = w * w + x * x + y * y + z * z
        if not (n2 > tiny and n2 < huge):
            if bad < 0:
                bad = i
            n2 = 1.0
        s = 2.0 / n2
        xx, yy, zz = s * x * x, s * y * y, s * z * z
        xy, xz, yz = s * x * y, s * x * z, s * y * z
        wx, wy, wz = s * w * x, s * w * y, s * w * z
        out[i, 0, 0] = 1.0 - (yy + zz)
        out[i, 0, 1] = xy - wz
        out[i, 0, 2] = xz + wy
        out[i, 1, 0] = xy + wz
        out[i, 1, 1] = 1.0 - (xx + zz)
        out[i, 1, 2] = yz - wx
        out[i, 2, 0] = xz - wy
        out[i, 2, 1] = yz + wx
        out[i, 2, 2] = 1.0 - (xx + yy)
    return bad


@_jit
def _shepperd(m00, m01, m02, m10, m11, m12, m20, m21, m22):
    tr = m00 + m11 + m22
    if tr >= m00 and tr >= m11 and tr >= m22:
        r = math.sqrt(1.0 + tr)
        s = 0.5 / r
        w, x, y, z = 0.5 * r, (m21 - m12) * s, (m02 - m20) * s, (m10 - m01) * s
    elif m00 >= m11 and m00 >= m22:
        r = math.sqrt(1.0 + m00 - m11 - m22)
        s = 0.5 / r
        w, x, y, z = (m21 - m12) * s, 0.5 * r, (m01 + m10) * s, (m02 + m20) * s
    elif m11 >= m22:
        r = math.sqrt(1.0 - m00 + m11 - m22)
        s = 0.5 / r
        w, x, y, z = (m02 - m20) * s, (m01 + m10) * s, 0.5 * r, (m12 + m21) * s
    else:
        r = math.sqrt(1.0 - m00 - m11 + m22)
        s = 0.5 / r
        w, x, y, z = (m10 - m01) * s, (m02 + m20) * s, (m12 + m21) * s, 0.5 * r
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    n = math.sqrt(w * w + x * x + y * y + z * z)
    return w / n, x / n, y / n, z / n


@_jit
def from_matrix(m, out, tol, exact_tol):
    """Shepperd's method; matrices off orthonormal by more than ``exact_tol`` are first projected onto
    SO(3) by Newton's iteration for the polar factor, those off by more than ``tol`` (or with det <= 0) are
    reported as bad."""
    bad = -1
    for i in range(m.shape[0]):
        m00, m01, m02 = m[i, 0, 0], m[i, 0, 1], m[i, 0, 2]
        m10, m11, m12 = m[i, 1, 0], m[i, 1, 1], m[i, 1, 2]
        m20, m21, m22 = m[i, 2, 0], m[i, 2, 1], m[i, 2, 2]
        # columns' Gram matrix minus identity
        e = max(
            abs(m00 * m00 + m10 * m10 + m20 * m20 - 1.0),
            abs(m01 * m01 + m11 * m11 + m21 * m21 - 1.0),
            abs(m02 * m02 + m12 * m12 + m22 * m22 - 1.0),
            abs(m00 * m01 + m10 * m11 + m20 * m21),
            abs(m00 * m02 + m10 * m12 + m20 * m22),
            abs(m01 * m02 + m11 * m12 + m21 * m22),
        )
        det = m00 * (m11 * m22 - m12 * m21) - m01 * (m10 * m22 - m12 * m20) + m02 * (m10 * m21 - m11 * m20)
        if not (e <= tol and det > 0.0):
            if bad < 0:
                bad = i
            out[i, 0], out[i, 1], out[i, 2], out[i, 3] = 1.0, 0.0, 0.0, 0.0
            continue
        if e > exact_tol:
            # Newton polar iteration X <- (X + X^-T) / 2 converges quadratically to the nearest rotation.
            for _ in range(20):
                d = m00 * (m11 * m22 - m12 * m21) - m01 * (m10 * m22 - m12 * m20) + m02 * (m10 * m21 - m11 * m20)
                h = 0.5 / d
                # inverse-transpose = cofactor matrix / det
                c00 = (m11 * m22 - m12 * m21) * h
                c01 = (m12 * m20 - m10 * m22) * h
                c02 = (m10 * m21 - m11 * m20) * h
                c10 = (m02 * m21 - m01 * m22) * h
                c11 = (m00 * m22 - m02 * m20) * h
                c12 = (m01 * m20 - m00 * m21) * h
                c20 = (m01 * m12 - m02 * m11) * h
                c21 = (m02 * m10 - m00 * m12) * h
                c22 = (m00 * m11 - m01 * m10) * h
                n00, n01, n02 = 0.5 * m00 + c00, 0.5 * m01 + c01, 0.5 * m02 + c02
                n10, n11, n12 = 0.5 * m10 + c10, 0.5 * m11 + c11, 0.5 * m12 + c12
                n20, n21, n22 = 0.5 * m20 + c20, 0.5 * m21 + c21, 0.5 * m22 + c22
                step = max(abs(n00 - m00), abs(n11 - m11), abs(n22 - m22), abs(n01 - m01), abs(n10 - m10))
                m00, m01, m02, m10, m11, m12, m20, m21, m22 = n00, n01, n02, n10, n11, n12, n20, n21, n22
                if step < 1e-15:
                    break
        w, x, y, z = _shepperd(m00, m01, m02, m10, m11, m12, m20, m21, m22)
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = w, x, y, z
    return bad


@_jit
def angle_between(a, b, out, tiny, huge):
    bad = -1
    for i in range(a.shape[0]):
        aw, ax, ay, az = a[i, 0], a[i, 1], a[i, 2], a[i, 3]
        bw, bx, by, bz = b[i, 0], b[i, 1], b[i, 2], b[i, 3]
        na = aw * aw + ax * ax + ay * ay + az * az
        nb_ = bw * bw + bx * bx + by * by + bz * bz
        if not (na > tiny and na < huge and nb_ > tiny and nb_ < huge):
            if bad < 0:
                bad = i
        # conj(a) * b
        w = aw * bw + ax * bx + ay * by + az * bz
        x = aw * bx - ax * bw - ay * bz + az * by
        y = aw * by + ax * bz - ay * bw - az * bx
        z = aw * bz - ax * by + ay * bx - az * bw
        out[i] = 2.0 * math.atan2(math.sqrt(x * x + y * y + z * z), abs(w))
    return bad


@_jit
def angle(q, out, tiny, huge):
    bad = -1
    for i in range(q.shape[0]):
        w, x, y, z = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
        n2 = w * w + x * x + y * y + z * z
        if not (n2 > tiny and n2 < huge):
            if bad < 0:
                bad = i
        out[i] = 2.0 * math.atan2(math.sqrt(x * x + y * y + z * z), abs(w))
    return bad


@_jit
def normalize(q, out, tiny, huge):
    bad = -1
    for i in range(q.shape[0]):
        w, x, y, z = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
        n2 = w * w + x * x + y * y + z * z
        if not (n2 > tiny and n2 < huge):
            if bad < 0:
                bad = i
            n2 = 1.0
        s = 1.0 / math.sqrt(n2)
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = w * s, x * s, y * s, z * s
    return bad


@_jit
def _atan_ratio(n, w):
    """atan2(n, w) / n for n >= 0, with the series of atan(x)/x when n << |w| (w > 0)."""
    if w > 0.0 and n < 1e-3 * w:
        x2 = (n / w) * (n / w)
        return (1.0 - x2 / 3.0 + x2 * x2 / 5.0 - x2 * x2 * x2 / 7.0) / w
    return math.atan2(n, w) / n


@_jit
def _sinc(n):
    """sin(n) / n with its series for small n."""
    if n < 1e-3:
        n2 = n * n
        return 1.0 - n2 / 6.0 + n2 * n2 / 120.0 - n2 * n2 * n2 / 5040.0
    return math.sin(n) / n


@_jit
def to_rotvec(q, out, tiny, huge):
    """Rotation vector θ·axis with θ in [0, π] (the w >= 0 representative)."""
    bad = -1
    for i in range(q.shape[0]):
        w, x, y, z = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
        n2 = w * w + x * x + y * y + z * z
        if not (n2 > tiny and n2 < huge):
            if bad < 0:
                bad = i
            out[i, 0], out[i, 1], out[i, 2] = 0.0, 0.0, 0.0
            continue
        if w < 0.0:
            w, x, y, z = -w, -x, -y, -z
        n = math.sqrt(x * x + y * y + z * z)
        s = 2.0 * _atan_ratio(n, w) if n > 0.0 else 2.0 / w
        out[i, 0], out[i, 1], out[i, 2] = s * x, s * y, s * z
    return bad


@_jit
def from_rotvec(v, out):
    bad = -1
    for i in range(v.shape[0]):
        x, y, z = v[i, 0], v[i, 1], v[i, 2]
        if bad < 0 and not (abs(x + y + z) < np.inf):
            bad = i
        t = math.sqrt(x * x + y * y + z * z)
        h = 0.5 * t
        s = 0.5 * _sinc(h)
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = math.cos(h), s * x, s * y, s * z
    return bad


@_jit
def log(q, out, tiny, huge):
    """General quaternion logarithm (ln|q|, atan2(|v|, w) v/|v|)."""
    bad = -1
    for i in range(q.shape[0]):
        w, x, y, z = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
        n2 = w * w + x * x + y * y + z * z
        if not (n2 > tiny and n2 < huge):
            if bad < 0:
                bad = i
            n2 = 1.0
        n = math.sqrt(x * x + y * y + z * z)
        if n > 0.0:
            s = _atan_ratio(n, w)
            out[i, 1], out[i, 2], out[i, 3] = s * x, s * y, s * z
        elif w >= 0.0:
            out[i, 1], out[i, 2], out[i, 3] = 0.0, 0.0, 0.0
        else:  # negative real: log is ln|w| + pi * (any unit vector); x is chosen
            out[i, 1], out[i, 2], out[i, 3] = math.pi, 0.0, 0.0
        out[i, 0] = 0.5 * math.log(n2)
    return bad


@_jit
def exp(q, out):
    """General quaternion exponential e^w (cos|v|, sin|v| v/|v|)."""
    bad = -1
    for i in range(q.shape[0]):
        w, x, y, z = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
        if bad < 0 and not (abs(w + x + y + z) < np.inf):
            bad = i
        n = math.sqrt(x * x + y * y + z * z)
        e = math.exp(w)
        s = e * _sinc(n)
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = e * math.cos(n), s * x, s * y, s * z
    return bad


@_jit
def power(q, t, out, tiny, huge):
    """q^t = exp(t log q), with t one scalar per quaternion."""
    bad = -1
    for i in range(q.shape[0]):
        w, x, y, z = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
        ti = t[i]
        n2 = w * w + x * x + y * y + z * z
        if not (n2 > tiny and n2 < huge and abs(ti) < np.inf):
            if bad < 0:
                bad = i
            n2 = 1.0
        n = math.sqrt(x * x + y * y + z * z)
        if n > 0.0:
            s = _atan_ratio(n, w)
            lx, ly, lz = s * x, s * y, s * z
        elif w >= 0.0:
            lx, ly, lz = 0.0, 0.0, 0.0
        else:
            lx, ly, lz = math.pi, 0.0, 0.0
        lw = 0.5 * math.log(n2) * ti
        lx, ly, lz = lx * ti, ly * ti, lz * ti
        m = math.sqrt(lx * lx + ly * ly + lz * lz)
        e = math.exp(lw)
        s2 = e * _sinc(m)
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = e * math.cos(m), s2 * lx, s2 * ly, s2 * lz
    return bad

"""Compiled loops behind :mod:`posekit.quat` (numba, cached on disk).

Every kernel works on flat C-contiguous 1-D views (``4n`` quaternion entries, ``3n`` vector entries, ``9n``
matrix entries) prepared by the wrappers in :mod:`posekit.quat`, which handle broadcasting and dtype. Flat
indexing with no data-dependent branches lets LLVM vectorise the loops (SIMD), so one pass over memory does
the arithmetic and the validation together. Each kernel writes into ``out`` and returns the number of input
elements that were not valid (NaN, infinity, or a quaternion whose norm cannot be normalised where a rotation
is needed); the wrappers locate the first one and raise. Selections use conditional expressions, which
compile to SIMD blends.
"""

from __future__ import annotations

import math

from llvmlite import ir
from numba import njit, prange, types
from numba.extending import intrinsic

from ._batch import jit as _jit

_inline = njit(cache=True, nogil=True, fastmath=False, error_model="numpy", inline="always")
# The public kernels (called from Python): the one numba decorator of _batch, without the C-callable wrapper
# (nothing takes their address), which numba would otherwise build, optimise and compile for each of them.
_kjit = njit(  # type: ignore[call-overload]  # numba's stubs lack the wrapper options
    cache=True, nogil=True, fastmath=False, error_model="numpy", no_cfunc_wrapper=True)
# Helpers that only compiled code calls, built without the two wrappers (a Python-callable one and a C-callable
# one) that numba otherwise generates, optimises and compiles for every function: about two thirds of the compile
# time of a small helper. Their machine code, and the code of their callers, is the same. Calling one of these from
# Python crashes the interpreter, so they are private (leading underscore) and only kernels call them.
_hjit = njit(  # type: ignore[call-overload]  # numba's stubs lack the wrapper options
    cache=True, nogil=True, fastmath=False, error_model="numpy", no_cpython_wrapper=True, no_cfunc_wrapper=True)
# a few large element-wise passes run on numba's threads (one in batch workers, which set it so)
_pjit = njit(cache=True, nogil=True, parallel=True, fastmath=False, error_model="numpy")

# Cephes atan (S. L. Moshier): rational approximation on |x| <= 0.66 after range reduction, ~1 ulp. The other
# kernel modules use these constants and atan_poly too.
_P0, _P1, _P2, _P3, _P4 = (
    -8.750608600031904122785e-1,
    -1.615753718733365076637e1,
    -7.500855792314704667340e1,
    -1.228866684490136173410e2,
    -6.485021904942025371773e1,
)
_Q0, _Q1, _Q2, _Q3, _Q4 = (
    2.485846490142306297962e1,
    1.650270098316988542046e2,
    4.328810604912902668951e2,
    4.853903996359136964868e2,
    1.945506571482613964425e2,
)
_MOREBITS = 6.123233995736765886130e-17
_T3P8 = 2.41421356237309504880  # tan(3 pi / 8)


@_jit
def atan_poly(z):
    """Cephes' rational part R(z) = z P(z) / Q(z): ``atan(x) = x + x R(x²)`` for ``|x| <= 0.66``."""
    p = (((_P0 * z + _P1) * z + _P2) * z + _P3) * z + _P4
    q = ((((z + _Q0) * z + _Q1) * z + _Q2) * z + _Q3) * z + _Q4
    return z * p / q


@_hjit
def _atan_parts(s, c):
    """Range reduction of atan2(s, c) for s, c >= 0: (y0, more, x, r) with atan2 = y0 + ((x + x r) + more)."""
    big = s > _T3P8 * c
    mid = s > 0.66 * c
    num = -c if big else (s - c if mid else s)
    den = s if big else (s + c if mid else c)
    y0 = 0.5 * math.pi if big else (0.25 * math.pi if mid else 0.0)
    more = _MOREBITS if big else (0.5 * _MOREBITS if mid else 0.0)
    x = num / den
    return y0, more, x, atan_poly(x * x)


@_jit
def atan_pos(s, c):
    """atan2(s, c) for s, c >= 0, branch-free (vectorisable), accurate to about 1 ulp."""
    y0, more, x, r = _atan_parts(s, c)
    return y0 + ((x + x * r) + more)


@_inline
def atan_div(s, c):
    """atan2(s, c) / s for s, c >= 0 (and 1 / c at s = 0), without cancellation at tiny s."""
    small = not (s > 0.66 * c)
    y0, more, x, r = _atan_parts(s, c)
    # small branch: x = s / c, so (x + x r) / s = (1 + r) / c exactly; other branches: s is not small
    return (1.0 + r) / c if small else (y0 + ((x + x * r) + more)) / s


# ---------------------------------------------------------------------------------------------- Hamilton product
# The product is written with explicit 2-lane vectors (LLVM IR through numba intrinsics): lanes (w, x) and (y, z),
#   (w, x) = ((aw (bw, bx) + ax (−bx, bw)) + ay (−by, bz)) + az (−bz, −by)
#   (y, z) = ((aw (by, bz) + ax (−bz, by)) + ay (bw, −bx)) + az (bx, bw)
# which are the scalar formulas term by term in the same order (x − y is x + (−y) in IEEE arithmetic), so the
# result is bit for bit that of the plain loop. Why not let LLVM vectorise the plain loop: it loads 4 doubles at a
# time, and numpy aligns arrays to 16 bytes only, so every other 32-byte load straddles a cache line; 16-byte
# vectors never do. Large results are written with streaming (non-temporal) stores, which skip reading each
# output cache line before writing it: a quarter of the memory traffic of an out-of-cache product.
_I32 = ir.IntType(32)
_STREAM_MIN = 1 << 17  # quaternions (4 MiB of float64 output): above this the result does not stay in L2 anyway


def _lanes(*idx: int) -> ir.Constant:
    return ir.Constant(ir.VectorType(_I32, len(idx)), [ir.Constant(_I32, i) for i in idx])


def _product_codegen(stream: bool):
    def codegen(context, builder, signature, args):
        aty, bty, oty, _ = signature.args
        a = context.make_array(aty)(context, builder, args[0])
        b = context.make_array(bty)(context, builder, args[1])
        o = context.make_array(oty)(context, builder, args[2])
        k = args[3]
        ft = context.get_value_type(aty.dtype)
        v2 = ir.VectorType(ft, 2)
        undef = ir.Constant(v2, ir.Undefined)

        def at(arr, off):
            return builder.gep(arr.data, [builder.add(k, ir.Constant(k.type, off))], inbounds=True)

        def pair(arr, off):
            return builder.bitcast(at(arr, off), v2.as_pointer())

        def splat(off):
            x = builder.insert_element(undef, builder.load(at(a, off)), ir.Constant(_I32, 0))
            return builder.shuffle_vector(x, undef, _lanes(0, 0))

        def signs(v, s0, s1):
            return builder.fmul(v, ir.Constant(v2, [s0, s1]))

        aw, ax, ay, az = splat(0), splat(1), splat(2), splat(3)
        blo = builder.load(pair(b, 0), align=aty.dtype.bitwidth // 8)
        bhi = builder.load(pair(b, 2), align=aty.dtype.bitwidth // 8)
        swlo = builder.shuffle_vector(blo, undef, _lanes(1, 0))
        swhi = builder.shuffle_vector(bhi, undef, _lanes(1, 0))
        lo = builder.fmul(aw, blo)
        lo = builder.fadd(lo, builder.fmul(ax, signs(swlo, -1.0, 1.0)))
        lo = builder.fadd(lo, builder.fmul(ay, signs(bhi, -1.0, 1.0)))
        lo = builder.fadd(lo, builder.fmul(az, signs(swhi, -1.0, -1.0)))
        hi = builder.fmul(aw, bhi)
        hi = builder.fadd(hi, builder.fmul(ax, signs(swhi, -1.0, 1.0)))
        hi = builder.fadd(hi, builder.fmul(ay, signs(blo, 1.0, -1.0)))
        hi = builder.fadd(hi, builder.fmul(az, swlo))
        if stream:
            md = builder.module.add_metadata([ir.Constant(_I32, 1)])
            builder.store(lo, pair(o, 0), align=16).set_metadata("nontemporal", md)
            builder.store(hi, pair(o, 2), align=16).set_metadata("nontemporal", md)
        else:
            builder.store(lo, pair(o, 0), align=oty.dtype.bitwidth // 8)
            builder.store(hi, pair(o, 2), align=oty.dtype.bitwidth // 8)
        # the sum of the four components: non-finite when any is (a non-finite input, or an overflow)
        tot = builder.fadd(lo, hi)
        return builder.fadd(builder.extract_element(tot, ir.Constant(_I32, 0)),
                            builder.extract_element(tot, ir.Constant(_I32, 1)))

    return codegen


def _product_signature(a, b, out, k):
    arrays = (a, b, out)
    if not all(isinstance(x, types.Array) and x.ndim == 1 and x.layout == "C" for x in arrays):
        return None  # only flat C-contiguous arrays (what the wrappers pass): a typing error otherwise
    if not (isinstance(k, types.Integer) and a.dtype == b.dtype == out.dtype and a.dtype in (types.float32,
                                                                                            types.float64)):
        return None
    return a.dtype(a, b, out, k)


@intrinsic
def _product_at(typingctx, a, b, out, k):
    """``out[k:k+4] = a[k:k+4] ⊗ b[k:k+4]``; returns the sum of the product's components (non-finite when one
    is: a non-finite input or an overflow)."""
    sig = _product_signature(a, b, out, k)
    return None if sig is None else (sig, _product_codegen(stream=False))


@intrinsic
def _product_streamed_at(typingctx, a, b, out, k):
    """As ``_product_at`` with streaming stores (``out + k`` must be 16-byte aligned)."""
    sig = _product_signature(a, b, out, k)
    return None if sig is None else (sig, _product_codegen(stream=True))


@intrinsic
def _can_stream(typingctx, out):
    """Whether ``out`` (float64) starts on a 16-byte boundary, as streaming 16-byte stores need."""

    def codegen(context, builder, signature, args):
        if signature.args[0].dtype != types.float64:
            return ir.Constant(ir.IntType(1), 0)
        arr = context.make_array(signature.args[0])(context, builder, args[0])
        addr = builder.ptrtoint(arr.data, ir.IntType(64))
        return builder.icmp_unsigned("==", builder.and_(addr, ir.Constant(ir.IntType(64), 15)),
                                     ir.Constant(ir.IntType(64), 0))

    return types.boolean(out), codegen


@intrinsic
def _store_fence(typingctx):
    """A full memory fence: streaming stores are weakly ordered, this makes them visible before returning."""

    def codegen(context, builder, signature, args):
        builder.fence("seq_cst")
        return context.get_dummy_value()

    return types.none(), codegen


@_kjit
def multiply(a, b, out):
    """``out = a ⊗ b`` per quaternion; returns the number of elements whose product has a non-finite ``w``.

    ``w = aw bw − ax bx − ay by − az bz`` holds every component of both inputs, each times one of the other's
    components, so a NaN or infinity in an input element makes its ``w`` NaN or infinite (infinity times zero
    is NaN): checking ``w`` checks all eight inputs. A finite product that overflows is counted too (a false
    alarm, which the wrapper's re-check clears).
    """
    n = a.shape[0] // 4
    nbad = 0
    if n >= _STREAM_MIN and _can_stream(out):
        for i in range(n):
            w = _product_streamed_at(a, b, out, 4 * i)
            nbad += 0 if w - w == 0.0 else 1
        _store_fence()
    else:
        for i in range(n):
            w = _product_at(a, b, out, 4 * i)
            nbad += 0 if w - w == 0.0 else 1
    return nbad


@_jit
def rotate(q, v, out, tiny, huge):
    nbad = 0
    for i in range(v.shape[0] // 3):
        k, j = 4 * i, 3 * i
        w, x, y, z = q[k], q[k + 1], q[k + 2], q[k + 3]
        vx, vy, vz = v[j], v[j + 1], v[j + 2]
        n2 = w * w + x * x + y * y + z * z
        sv = vx + vy + vz
        ok = (n2 > tiny) & (n2 < huge) & (sv - sv == 0.0)
        s = 2.0 / n2
        # v' = v + w t + u x t with t = 2 (u x v) / |q|^2, u the vector part
        tx = s * (y * vz - z * vy)
        ty = s * (z * vx - x * vz)
        tz = s * (x * vy - y * vx)
        ox = vx + w * tx + (y * tz - z * ty)
        oy = vy + w * ty + (z * tx - x * tz)
        oz = vz + w * tz + (x * ty - y * tx)
        out[j], out[j + 1], out[j + 2] = ox, oy, oz
        so = ox + oy + oz  # overflow on the way (|v| beyond ~4e307) is counted too
        nbad += 0 if (ok & (so - so == 0.0)) else 1
    return nbad


@_jit
def to_matrix(q, out, tiny, huge):
    nbad = 0
    for i in range(q.shape[0] // 4):
        k, m = 4 * i, 9 * i
        w, x, y, z = q[k], q[k + 1], q[k + 2], q[k + 3]
        n2 = w * w + x * x + y * y + z * z
        ok = (n2 > tiny) & (n2 < huge)
        nbad += 0 if ok else 1
        s = 2.0 / n2
        xx, yy, zz = s * x * x, s * y * y, s * z * z
        xy, xz, yz = s * x * y, s * x * z, s * y * z
        wx, wy, wz = s * w * x, s * w * y, s * w * z
        out[m] = 1.0 - (yy + zz)
        out[m + 1] = xy - wz
        out[m + 2] = xz + wy
        out[m + 3] = xy + wz
        out[m + 4] = 1.0 - (xx + zz)
        out[m + 5] = yz - wx
        out[m + 6] = xz - wy
        out[m + 7] = yz + wx
        out[m + 8] = 1.0 - (xx + yy)
    return nbad


@_jit
def _shepperd(m00, m01, m02, m10, m11, m12, m20, m21, m22):
    """Shepperd (1978), branch-free: the largest of 4w², 4x², 4y², 4z² is taken from the diagonal, the other
    three components from off-diagonal sums; canonical sign (w >= 0), normalised."""
    tr = m00 + m11 + m22
    dw, dx, dy, dz = 1.0 + tr, 1.0 + m00 - m11 - m22, 1.0 - m00 + m11 - m22, 1.0 - m00 - m11 + m22
    a1, a2, a3 = m21 - m12, m02 - m20, m10 - m01
    s1, s2, s3 = m01 + m10, m02 + m20, m12 + m21
    cw = (dw >= dx) & (dw >= dy) & (dw >= dz)
    cx = (not cw) & (dx >= dy) & (dx >= dz)
    cy = (not cw) & (not cx) & (dy >= dz)
    d = dw if cw else (dx if cx else (dy if cy else dz))
    r = math.sqrt(d)
    h = 0.5 * r
    f = 0.5 / r
    w = h if cw else (a1 * f if cx else (a2 * f if cy else a3 * f))
    x = a1 * f if cw else (h if cx else (s1 * f if cy else s2 * f))
    y = a2 * f if cw else (s1 * f if cx else (h if cy else s3 * f))
    z = a3 * f if cw else (s2 * f if cx else (s3 * f if cy else h))
    g = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    g = -g if w < 0.0 else g
    return w * g, x * g, y * g, z * g


@_jit
def _orthonormality(m00, m01, m02, m10, m11, m12, m20, m21, m22):
    """(max |RᵀR − I| entry, det R)."""
    e = max(
        abs(m00 * m00 + m10 * m10 + m20 * m20 - 1.0),
        abs(m01 * m01 + m11 * m11 + m21 * m21 - 1.0),
        abs(m02 * m02 + m12 * m12 + m22 * m22 - 1.0),
        abs(m00 * m01 + m10 * m11 + m20 * m21),
        abs(m00 * m02 + m10 * m12 + m20 * m22),
        abs(m01 * m02 + m11 * m12 + m21 * m22),
    )
    det = m00 * (m11 * m22 - m12 * m21) - m01 * (m10 * m22 - m12 * m20) + m02 * (m10 * m21 - m11 * m20)
    return e, det


@_inline
def _from_matrix_one(i, m, out, tol, exact_tol):
    """Shepperd on matrix ``i`` into ``out``; returns (bad, inexact) as 0/1 (see :func:`from_matrix`)."""
    k, j = 9 * i, 4 * i
    m00, m01, m02 = m[k], m[k + 1], m[k + 2]
    m10, m11, m12 = m[k + 3], m[k + 4], m[k + 5]
    m20, m21, m22 = m[k + 6], m[k + 7], m[k + 8]
    e, det = _orthonormality(m00, m01, m02, m10, m11, m12, m20, m21, m22)
    ok = (e <= tol) & (det > 0.0)
    w, x, y, z = _shepperd(m00, m01, m02, m10, m11, m12, m20, m21, m22)
    out[j], out[j + 1], out[j + 2], out[j + 3] = w, x, y, z
    return (0 if ok else 1), (1 if e > exact_tol else 0)


@_jit
def from_matrix(m, out, tol, exact_tol):
    """Fast pass: Shepperd on every matrix. Returns (n_bad, n_inexact): bad = non-finite, off orthonormal by
    more than ``tol`` or det <= 0; inexact = off by more than ``exact_tol`` (refined by from_matrix_project)."""
    nbad = 0
    ninexact = 0
    for i in range(m.shape[0] // 9):
        b, x = _from_matrix_one(i, m, out, tol, exact_tol)
        nbad += b
        ninexact += x
    return nbad, ninexact


@_pjit
def from_matrix_threads(m, out, tol, exact_tol):
    """:func:`from_matrix` on numba's threads (for large batches: the pass is bound by its two square roots and
    a division per matrix, not by memory)."""
    nbad = 0
    ninexact = 0
    for i in prange(m.shape[0] // 9):
        b, x = _from_matrix_one(i, m, out, tol, exact_tol)
        nbad += b
        ninexact += x
    return nbad, ninexact


@_jit
def from_matrix_project(m, out, exact_tol):
    """Second pass for matrices off orthonormal by more than ``exact_tol``: project onto SO(3) by Newton's
    iteration for the polar factor, X <- (X + X^-T) / 2 (quadratic convergence to the nearest rotation in the
    Frobenius norm for det > 0), then Shepperd."""
    for i in range(m.shape[0] // 9):
        k, j = 9 * i, 4 * i
        m00, m01, m02 = m[k], m[k + 1], m[k + 2]
        m10, m11, m12 = m[k + 3], m[k + 4], m[k + 5]
        m20, m21, m22 = m[k + 6], m[k + 7], m[k + 8]
        e, det = _orthonormality(m00, m01, m02, m10, m11, m12, m20, m21, m22)
        if not (e > exact_tol and det > 0.0):
            continue
        for _ in range(30):
            h = 0.5 / (m00 * (m11 * m22 - m12 * m21) - m01 * (m10 * m22 - m12 * m20) + m02 * (m10 * m21 - m11 * m20))
            n00 = 0.5 * m00 + (m11 * m22 - m12 * m21) * h
            n01 = 0.5 * m01 + (m12 * m20 - m10 * m22) * h
            n02 = 0.5 * m02 + (m10 * m21 - m11 * m20) * h
            n10 = 0.5 * m10 + (m02 * m21 - m01 * m22) * h
            n11 = 0.5 * m11 + (m00 * m22 - m02 * m20) * h
            n12 = 0.5 * m12 + (m01 * m20 - m00 * m21) * h
            n20 = 0.5 * m20 + (m01 * m12 - m02 * m11) * h
            n21 = 0.5 * m21 + (m02 * m10 - m00 * m12) * h
            n22 = 0.5 * m22 + (m00 * m11 - m01 * m10) * h
            step = max(abs(n00 - m00), abs(n01 - m01), abs(n02 - m02), abs(n10 - m10), abs(n11 - m11),
                       abs(n12 - m12), abs(n20 - m20), abs(n21 - m21), abs(n22 - m22))
            m00, m01, m02, m10, m11, m12, m20, m21, m22 = n00, n01, n02, n10, n11, n12, n20, n21, n22
            if step < 1e-15:
                break
        w, x, y, z = _shepperd(m00, m01, m02, m10, m11, m12, m20, m21, m22)
        out[j], out[j + 1], out[j + 2], out[j + 3] = w, x, y, z


@_kjit
def angle_between(a, b, out, tiny, huge):
    """Returns (bad, far): the counts of invalid inputs and of elements left for :func:`angle_between_far`.

    conj(a) * b gives the angle as 2 atan2(|v|, |w|), which does not depend on the scale of a or b. When both
    |a|² and |b|² lie in (sqrt(tiny), sqrt(huge)), the product's squares stay in range and no scaling is needed
    (one vectorised pass, the common case); the others are redone scaled by 1 / (|a| |b|) before squaring, by
    angle_between_far (a kernel of its own, compiled only when a batch has such elements)."""
    nbad = 0
    nfar = 0
    lo, hi = math.sqrt(tiny), math.sqrt(huge)
    for i in range(out.shape[0]):
        k = 4 * i
        aw, ax, ay, az = a[k], a[k + 1], a[k + 2], a[k + 3]
        bw, bx, by, bz = b[k], b[k + 1], b[k + 2], b[k + 3]
        na = aw * aw + ax * ax + ay * ay + az * az
        nb = bw * bw + bx * bx + by * by + bz * bz
        ok = (na > tiny) & (na < huge) & (nb > tiny) & (nb < huge)
        nbad += 0 if ok else 1
        near = (na > lo) & (na < hi) & (nb > lo) & (nb < hi)
        nfar += 0 if near else 1
        w = aw * bw + ax * bx + ay * by + az * bz
        x = aw * bx - ax * bw - ay * bz + az * by
        y = aw * by + ax * bz - ay * bw - az * bx
        z = aw * bz - ax * by + ay * bx - az * bw
        out[i] = 2.0 * atan_pos(math.sqrt(x * x + y * y + z * z), abs(w))
    return nbad, nfar


@_kjit
def angle_between_far(a, b, out, tiny, huge):
    """The elements of :func:`angle_between` outside (sqrt(tiny), sqrt(huge)), redone scaled by 1 / (|a| |b|)."""
    lo, hi = math.sqrt(tiny), math.sqrt(huge)
    for i in range(out.shape[0]):
        k = 4 * i
        aw, ax, ay, az = a[k], a[k + 1], a[k + 2], a[k + 3]
        bw, bx, by, bz = b[k], b[k + 1], b[k + 2], b[k + 3]
        na = aw * aw + ax * ax + ay * ay + az * az
        nb = bw * bw + bx * bx + by * by + bz * bz
        if (na > lo) & (na < hi) & (nb > lo) & (nb < hi):
            continue
        s = 1.0 / (math.sqrt(na) * math.sqrt(nb))
        w = (aw * bw + ax * bx + ay * by + az * bz) * s
        x = (aw * bx - ax * bw - ay * bz + az * by) * s
        y = (aw * by + ax * bz - ay * bw - az * bx) * s
        z = (aw * bz - ax * by + ay * bx - az * bw) * s
        out[i] = 2.0 * atan_pos(math.sqrt(x * x + y * y + z * z), abs(w))


@_jit
def angle(q, out, tiny, huge):
    nbad = 0
    for i in range(out.shape[0]):
        k = 4 * i
        w, x, y, z = q[k], q[k + 1], q[k + 2], q[k + 3]
        n2 = w * w + x * x + y * y + z * z
        ok = (n2 > tiny) & (n2 < huge)
        nbad += 0 if ok else 1
        out[i] = 2.0 * atan_pos(math.sqrt(x * x + y * y + z * z), abs(w))
    return nbad


@_kjit
def normalize(q, out, tiny, huge):
    nbad = 0
    for i in range(q.shape[0] // 4):
        k = 4 * i
        w, x, y, z = q[k], q[k + 1], q[k + 2], q[k + 3]
        n2 = w * w + x * x + y * y + z * z
        ok = (n2 > tiny) & (n2 < huge)
        nbad += 0 if ok else 1
        s = 1.0 / math.sqrt(n2)
        out[k], out[k + 1], out[k + 2], out[k + 3] = w * s, x * s, y * s, z * s
    return nbad


@_jit
def to_rotvec(q, out, tiny, huge):
    """Rotation vector θ·axis with θ in [0, π] (the w >= 0 representative): 2 atan2(|v|, w) / |v| · v."""
    nbad = 0
    for i in range(out.shape[0] // 3):
        k, j = 4 * i, 3 * i
        w, x, y, z = q[k], q[k + 1], q[k + 2], q[k + 3]
        n2 = w * w + x * x + y * y + z * z
        ok = (n2 > tiny) & (n2 < huge)
        nbad += 0 if ok else 1
        sg = -1.0 if w < 0.0 else 1.0
        n = math.sqrt(x * x + y * y + z * z)
        s = 2.0 * sg * atan_div(n, sg * w)
        out[j], out[j + 1], out[j + 2] = s * x, s * y, s * z
    return nbad


@_hjit
def _sinc(n):
    """sin(n) / n with its series for small n."""
    if n < 1e-3:
        n2 = n * n
        return 1.0 - n2 / 6.0 + n2 * n2 / 120.0 - n2 * n2 * n2 / 5040.0
    return math.sin(n) / n


# |v|² of a 3-vector is computed directly when it lies in [_SQ_LO, _SQ_HI] (no under- or overflow on the way);
# outside, the vector is first divided by its largest magnitude (rare: |v| beyond 1e±145).
_SQ_LO, _SQ_HI = 1e-290, 1e290


@_inline
def norm3(x, y, z):
    """``(m, r)`` with ``|(x, y, z)| = m · r`` and ``(x, y, z) / m`` finite (``r`` in [1, √3]): rescaled before
    squaring when the squares would under- or overflow, so any finite vector has a finite, exact-to-an-ulp norm
    ``m · r`` (``m = 0`` for the zero vector). Computed in float64 whatever the inputs' type."""
    x, y, z = 1.0 * x, 1.0 * y, 1.0 * z
    n2 = x * x + y * y + z * z
    if n2 >= _SQ_LO and n2 <= _SQ_HI:
        return math.sqrt(n2), 1.0
    m = abs(x)  # max(|x|, |y|, |z|) spelled out as numba evaluates it (its max() compiles a function)
    m = abs(y) if abs(y) > m else m
    m = abs(z) if abs(z) > m else m
    if not (m > 0.0 and m < math.inf):  # zero (or not finite: the wrapper raises)
        return m, 1.0
    a, b, c = x / m, y / m, z / m
    return m, math.sqrt(a * a + b * b + c * c)


@_jit
def from_rotvec(v, out):
    nbad = 0
    for i in range(v.shape[0] // 3):
        k, j = 4 * i, 3 * i
        x, y, z = v[j], v[j + 1], v[j + 2]
        sv = x + y + z
        nbad += 0 if sv - sv == 0.0 else 1
        m, r = norm3(x, y, z)
        h = (0.5 * m) * r  # half the angle, without overflow for |v| up to the float64 maximum
        if h < 1e-3:
            s = 0.5 * _sinc(h)
            qx, qy, qz = s * x, s * y, s * z
        else:  # sin(h) times the unit axis (v / m) / r
            s = math.sin(h) / r
            qx, qy, qz = s * (x / m), s * (y / m), s * (z / m)
        out[k], out[k + 1], out[k + 2], out[k + 3] = math.cos(h), qx, qy, qz
    return nbad


@_hjit
def _log_vec(w, x, y, z):
    """Vector part of log(q) for q = (w, v): atan2(|v|, w) v / |v|; the x axis times pi for a negative real.

    A vector too small to square (|v| < 1e-145) is rescaled first, so it keeps its own direction: log of
    (−1, 0, 1e-200, 0) is π about y, and log of (1, 0, 1e-200, 0) is (0, 0, 1e-200, 0)."""
    w, x, y, z = 1.0 * w, 1.0 * x, 1.0 * y, 1.0 * z
    n2 = x * x + y * y + z * z
    if n2 >= _SQ_LO:
        n = math.sqrt(n2)
        s = atan_div(n, w) if w >= 0.0 else math.atan2(n, w) / n
        return s * x, s * y, s * z
    m = abs(x)  # max(|x|, |y|, |z|) spelled out as numba evaluates it (its max() compiles a function)
    m = abs(y) if abs(y) > m else m
    m = abs(z) if abs(z) > m else m
    if m > 0.0:
        a, b, c = x / m, y / m, z / m
        r = math.sqrt(a * a + b * b + c * c)
        f = math.atan2(m * r, w) / r  # the angle times the unit direction (a, b, c) / r
        return f * a, f * b, f * c
    if w >= 0.0:
        return 0.0, 0.0, 0.0
    return math.pi, 0.0, 0.0


@_kjit
def log(q, out, tiny, huge):
    """General quaternion logarithm (ln|q|, atan2(|v|, w) v/|v|)."""
    nbad = 0
    for i in range(q.shape[0] // 4):
        k = 4 * i
        w, x, y, z = q[k], q[k + 1], q[k + 2], q[k + 3]
        n2 = w * w + x * x + y * y + z * z
        ok = (n2 > tiny) & (n2 < huge)
        nbad += 0 if ok else 1
        lx, ly, lz = _log_vec(w, x, y, z)
        out[k], out[k + 1], out[k + 2], out[k + 3] = 0.5 * math.log(n2), lx, ly, lz
    return nbad


@_hjit
def _exp_parts(w, x, y, z):
    """e^w (cos|v|, sin|v| v/|v|) of q = (w, v), with |v| rescaled against overflow and the unit direction
    formed before the scaling by e^w (so a tiny e^w times a large sin|v|/|v| · v does not underflow early)."""
    m, r = norm3(x, y, z)
    n = m * r
    e = math.exp(w)
    if n < 1e-3:
        s = e * _sinc(n)
        return e * math.cos(n), s * x, s * y, s * z
    s = e * (math.sin(n) / r)
    return e * math.cos(n), s * (x / m), s * (y / m), s * (z / m)


@_kjit
def exp(q, out):
    """General quaternion exponential e^w (cos|v|, sin|v| v/|v|). Counts inputs that are not finite and
    outputs that overflowed (e^w beyond the float range)."""
    nbad = 0
    for i in range(q.shape[0] // 4):
        k = 4 * i
        w, x, y, z = q[k], q[k + 1], q[k + 2], q[k + 3]
        sv = w + x + y + z
        ok = sv - sv == 0.0
        ow, ox, oy, oz = _exp_parts(w, x, y, z)
        out[k], out[k + 1], out[k + 2], out[k + 3] = ow, ox, oy, oz
        so = out[k] + out[k + 1] + out[k + 2] + out[k + 3]
        ok = ok & (so - so == 0.0)
        nbad += 0 if ok else 1
    return nbad


@_jit
def power(q, t, out, tiny, huge):
    """q^t = exp(t log q), with one exponent t per quaternion. Counts invalid inputs and overflowed outputs."""
    nbad = 0
    for i in range(t.shape[0]):
        k = 4 * i
        w, x, y, z = q[k], q[k + 1], q[k + 2], q[k + 3]
        ti = 1.0 * t[i]
        n2 = w * w + x * x + y * y + z * z
        ok = (n2 > tiny) & (n2 < huge) & (ti - ti == 0.0)
        lx, ly, lz = _log_vec(w, x, y, z)
        ow, ox, oy, oz = _exp_parts(0.5 * math.log(n2) * ti, lx * ti, ly * ti, lz * ti)
        out[k], out[k + 1], out[k + 2], out[k + 3] = ow, ox, oy, oz
        so = out[k] + out[k + 1] + out[k + 2] + out[k + 3]
        ok = ok & (so - so == 0.0)
        nbad += 0 if ok else 1
    return nbad

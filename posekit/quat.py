"""Pure functions on quaternions stored as numpy arrays of shape ``(..., 4)``.

Conventions (fixed for all of posekit):

* order ``[w, x, y, z]`` (scalar first); :func:`from_xyzw` / :func:`to_xyzw` convert at the edges;
* Hamilton product, ``i² = j² = k² = ijk = −1``; ``multiply(a, b)`` applies ``b`` first, then ``a``
  (as the matrices ``A @ B`` do);
* active rotation: ``rotate(q, v) = q ⊗ [0, v] ⊗ q*`` equals ``to_matrix(q) @ v``;
* ``q`` and ``−q`` are the same rotation; :func:`canonical` picks ``w ≥ 0``, :func:`unwrap` makes neighbours
  in a sequence share a hemisphere;
* angles in radians unless ``degrees=True``.

Leading dimensions broadcast like numpy ufuncs. float32 in gives float32 out; any other real input is
computed in float64. Functions that need a rotation accept non-unit quaternions and use ``q / |q|``; a zero,
NaN or infinite quaternion raises :class:`~posekit.errors.PosekitError` (a ``ValueError``) naming the argument
and the index of the first bad element. The hot loops are compiled with numba (:mod:`posekit._kernels`).
"""

from __future__ import annotations

import os
import warnings
from typing import Any

import numpy as np

from . import _kernels as K
from ._batch import HUGE64, TINY64, broadcast_batch, check_output, check_result, flatten, limits, safe_norm, unary
from ._checks import (
    as_flag,
    as_float_array,
    as_matrices,
    as_quat,
    as_real,
    as_rng,
    as_shape,
    as_vectors,
    check_finite,
    float_dtype,
    where,
)
from .errors import PosekitError

__all__ = [
    "identity",
    "multiply",
    "conjugate",
    "inverse",
    "norm",
    "normalize",
    "dot",
    "exp",
    "log",
    "power",
    "rotate",
    "angle",
    "angle_between",
    "from_xyzw",
    "to_xyzw",
    "canonical",
    "unwrap",
    "from_matrix",
    "to_matrix",
    "from_rotvec",
    "to_rotvec",
    "from_axis_angle",
    "to_axis_angle",
    "from_euler",
    "to_euler",
    "random",
    "GimbalLockWarning",
]


class GimbalLockWarning(UserWarning):
    """:func:`to_euler` met a gimbal lock: one outer angle was set to zero (the rotation is still exact)."""


# ---------------------------------------------------------------------------------------------- algebra
def identity(shape: int | tuple[int, ...] = (), dtype: Any = np.float64) -> np.ndarray:
    """Identity quaternions ``[1, 0, 0, 0]`` of shape ``shape + (4,)``; ``shape`` a non-negative integer (Python's
    or numpy's) or a tuple of them."""
    shape = as_shape(shape)
    try:
        dt = np.dtype(dtype)
    except TypeError:
        raise PosekitError(f"dtype: expected a numpy dtype, got {dtype!r}") from None
    out = np.zeros(shape + (4,), dtype=dt)
    out[..., 0] = 1
    return out


# Up to this many float64 quaternions, multiply and _normalized run the kernels' operations in numpy (elementwise IEEE
# arithmetic in the same order: the same bits), unless this process has the kernel already or the disk cache holds
# it: a short run (a small file's first command) then does not compile them. tests/test_issue30_compile_paths.py
# checks both sides bit for bit.
NUMPY_MAX = 2000


def _numpy_side(kernel: Any, n: int, dtype: Any) -> bool:
    if dtype != np.float64 or n > NUMPY_MAX or kernel.signatures:
        return False
    try:  # numba's index file of the kernel (an earlier run compiled it: loading it costs milliseconds)
        return not os.path.exists(kernel._cache._cache_file._index_path)
    except AttributeError:  # another numba's internals: the numpy side, the same bits
        return True


def _multiply_numpy(a: np.ndarray, b: np.ndarray, batch: tuple[int, ...]) -> np.ndarray:
    """:func:`posekit._kernels.multiply`'s product in numpy (float64), term by term in the kernel's order."""
    a = np.broadcast_to(a.astype(np.float64, copy=False), batch + (4,))
    b = np.broadcast_to(b.astype(np.float64, copy=False), batch + (4,))
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    out = np.empty(batch + (4,))
    with np.errstate(all="ignore"):
        out[..., 0] = aw * bw - ax * bx - ay * by - az * bz
        out[..., 1] = aw * bx + ax * bw + ay * bz - az * by
        out[..., 2] = aw * by - ax * bz + ay * bw + az * bx
        out[..., 3] = aw * bz + ax * by - ay * bx + az * bw
    return out


def _normalize_numpy(arr: np.ndarray) -> tuple[np.ndarray, int]:
    """:func:`posekit._kernels.normalize` in numpy (float64): ``(q / |q|, count of invalid quaternions)``."""
    q = arr.astype(np.float64, copy=False)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape)
    with np.errstate(all="ignore"):
        n2 = w * w + x * x + y * y + z * z
        s = 1.0 / np.sqrt(n2)
        out[..., 0], out[..., 1], out[..., 2], out[..., 3] = w * s, x * s, y * s, z * s
    return out, int(np.count_nonzero(~((n2 > TINY64) & (n2 < HUGE64))))


def multiply(a: Any, b: Any) -> np.ndarray:
    """Hamilton product ``a ⊗ b`` of ``(..., 4)`` arrays (broadcasting): the rotation "apply b, then a".

    ``to_matrix(multiply(a, b)) == to_matrix(a) @ to_matrix(b)``. Any quaternions (not only unit ones);
    NaN or infinity raises, and so does a product beyond the float range.
    """
    a = as_quat(a, "a")
    b = as_quat(b, "b")
    batch = broadcast_batch("a", a, 1, "b", b, 1)
    dtype = float_dtype(a, b)
    if _numpy_side(K.multiply, int(np.prod(batch)), dtype):
        out = _multiply_numpy(a, b, batch)
        nbad = int(np.count_nonzero(~np.isfinite(out[..., 0])))  # as the kernel: w holds all eight inputs
    else:
        fa, fb = flatten(a, batch, (4,), dtype), flatten(b, batch, (4,), dtype)
        out = np.empty(batch + (4,), dtype=dtype)
        nbad = K.multiply(fa, fb, out.reshape(-1))
    check_result(nbad, [(a, "a", 1, False), (b, "b", 1, False)], batch)
    if nbad:
        check_output(out, 1, batch, lambda i: f"a, b: the product overflows {dtype}{where(batch, i)}")
    return out


def conjugate(q: Any) -> np.ndarray:
    """``[w, −x, −y, −z]``: the inverse rotation of a unit quaternion."""
    arr = as_quat(q, "q", finite=True)
    out = arr.astype(float_dtype(arr), copy=True)
    out[..., 1:] *= -1
    return out


def _norms(arr: np.ndarray, name: str) -> np.ndarray:
    """Euclidean norms over the last axis of a finite float array, rescaled before squaring where the squares
    would under- or overflow (so ``[1e160, 0, 0, 0]`` has norm 1e160 and ``[1e-200, 0, 0]`` norm 1e-200); a norm
    beyond the float range raises."""
    lo, hi = limits(arr.dtype)
    flat = arr.reshape(-1, arr.shape[-1])
    n2 = np.einsum("ni,ni->n", flat, flat)
    out = np.sqrt(n2)
    redo = np.flatnonzero(~((n2 > lo) & (n2 < hi)))
    if redo.size:
        sub = flat[redo]
        m = np.abs(sub).max(axis=-1)
        u = sub / np.where(m > 0, m, 1).astype(arr.dtype)[:, None]
        with np.errstate(over="ignore"):
            out[redo] = m * np.sqrt(np.einsum("ni,ni->n", u, u))
        bad = np.flatnonzero(~np.isfinite(out))
        if bad.size:
            i = int(bad[0])
            raise PosekitError(
                f"{name}: norm beyond the {arr.dtype} range{where(arr.shape[:-1], i)}: {flat[i].tolist()}"
            )
    return out.reshape(arr.shape[:-1])


def norm(q: Any) -> np.ndarray:
    """Euclidean norm ``|q|``, shape ``(...)``; exact to an ulp for any finite ``q`` (rescaled before squaring
    where ``|q|²`` would under- or overflow). A norm beyond the float range raises."""
    arr = as_quat(q, "q", finite=True)
    arr = arr.astype(float_dtype(arr), copy=False)
    return _norms(arr, "q")


def dot(a: Any, b: Any) -> np.ndarray:
    """Four-dimensional dot product ``a · b``, shape ``(...)`` (``cos(θ/2)`` up to sign for unit inputs); a
    product beyond the float range raises."""
    a = as_quat(a, "a", finite=True)
    b = as_quat(b, "b", finite=True)
    batch = broadcast_batch("a", a, 1, "b", b, 1)
    with np.errstate(over="ignore", invalid="ignore"):
        out = np.sum(a * b, axis=-1)
    if not np.isfinite(out).all():
        check_output(out, 0, batch, lambda i: f"a, b: the dot product overflows{where(batch, i)}")
    return out


def normalize(q: Any) -> np.ndarray:
    """``q / |q|``; a zero or non-finite quaternion raises."""
    return _normalized(q, "q")


def _normalized(q: Any, name: str) -> np.ndarray:
    """:func:`normalize`, with ``name`` in its messages, on the numpy side for short float64 batches (the curves'
    keys; see NUMPY_MAX)."""
    arr = as_quat(q, name)
    if _numpy_side(K.normalize, arr.size // 4, float_dtype(arr)):
        out, nbad = _normalize_numpy(arr)
        check_result(nbad, [(arr, name, 1, True)], arr.shape[:-1])
        return out
    return unary(K.normalize, arr, name, (4,))


def inverse(q: Any) -> np.ndarray:
    """Multiplicative inverse ``q* / |q|²``; a zero quaternion raises."""
    arr = as_quat(q, "q")
    n = unary(K.normalize, arr, "q", (4,))  # validates
    n2 = np.einsum("...i,...i->...", arr, arr)[..., None]
    out = (arr / n2).astype(n.dtype, copy=False)
    out[..., 1:] *= -1
    return out


def exp(q: Any) -> np.ndarray:
    """Quaternion exponential ``e^w (cos|v|, sin|v| · v/|v|)`` of ``q = (w, v)``, shape ``(..., 4)``.

    For a pure quaternion ``(0, θ/2 · axis)`` this is the unit quaternion of the rotation by θ about axis.
    Series branch for ``|v| < 1e-3``. ``|v|`` is rescaled before squaring, so any ``v`` of finite norm works; a
    result beyond the float range (``|exp(q)| = e^w``, so ``w > 709.78`` in float64, ``w > 88.72`` in float32)
    raises, and so does a ``v`` whose norm itself is beyond it.
    """
    arr = as_quat(q, "q")
    dtype = float_dtype(arr)
    batch = arr.shape[:-1]
    flat = flatten(arr, batch, (4,), dtype)
    out = np.empty(batch + (4,), dtype=dtype)
    nbad = K.exp(flat, out.reshape(-1))
    check_result(nbad, [(arr, "q", 1, False)], batch)
    if nbad:
        rows = np.broadcast_to(arr, batch + (4,)).reshape(-1, 4)

        def message(i: int) -> str:
            w, v = float(rows[i, 0]), safe_norm(rows[i, 1:])
            why = f"its norm is e^w with w = {w!r}" if np.isfinite(v) else "the angle |v| is beyond the float range"
            return f"q: exp(q) overflows {dtype}{where(batch, i)}: {why}"

        check_output(out, 1, batch, message)
    return out


def log(q: Any) -> np.ndarray:
    """Quaternion logarithm ``(ln|q|, atan2(|v|, w) · v/|v|)``, shape ``(..., 4)``; zero raises.

    For a unit quaternion of a rotation by θ about ``axis`` (with ``w ≥ 0``) it is ``(0, θ/2 · axis)``. No
    sign is flipped: ``log(−q)`` differs from ``log(q)``. A negative real ``q`` returns the ``x`` axis; a vector
    part too small to square (below 1e-145) is rescaled first and keeps its own direction.
    """
    return unary(K.log, q, "q", (4,))


def power(q: Any, t: Any) -> np.ndarray:
    """``q^t = exp(t · log q)``; ``t`` broadcasts against the leading dimensions of ``q``.

    For unit ``q`` this is the rotation about the same axis by ``t`` times the angle of the chosen sign.
    float32 ``q`` gives float32 unless ``t`` is a float64 array (a scalar ``t`` never changes the type, as in
    :func:`posekit.interp.slerp`). A result beyond the float range (``|q|^t`` or ``t · angle`` too large) raises.
    """
    arr = as_quat(q, "q")
    tt = as_float_array(t, "t")
    batch = broadcast_batch("q", arr, 1, "t", tt, 0)
    dtype = float_dtype(arr) if tt.ndim == 0 else float_dtype(arr, tt)
    fq = flatten(arr, batch, (4,), dtype)
    ft = flatten(tt, batch, (), dtype)
    out = np.empty(batch + (4,), dtype=dtype)
    nbad = K.power(fq, ft, out.reshape(-1), *limits(dtype))
    check_result(nbad, [(arr, "q", 1, True), (tt, "t", 0, False)], batch)
    if nbad:
        tb = np.broadcast_to(tt, batch).ravel()
        check_output(out, 1, batch, lambda i: (
            f"q, t: q^t overflows {dtype}{where(batch, i)} (t = {float(tb[i])!r}): |q|^t or t times the angle "
            "is beyond the float range"
        ))
    return out


def rotate(q: Any, v: Any) -> np.ndarray:
    """Rotate vectors ``v`` ``(..., 3)`` by ``q`` ``(..., 4)``: ``q ⊗ [0, v] ⊗ q*`` (with ``q/|q|``)."""
    arr = as_quat(q, "q")
    vec = as_vectors(v, "v", finite=False)
    batch = broadcast_batch("q", arr, 1, "v", vec, 1)
    dtype = float_dtype(arr, vec)
    fq, fv = flatten(arr, batch, (4,), dtype), flatten(vec, batch, (3,), dtype)
    out = np.empty(batch + (3,), dtype=dtype)
    nbad = K.rotate(fq, fv, out.reshape(-1), *limits(dtype))
    check_result(nbad, [(arr, "q", 1, True), (vec, "v", 1, False)], batch)
    if nbad:
        check_output(out, 1, batch, lambda i: (
            f"v: rotating the vector overflows {dtype}{where(batch, i)} on the way "
            "(|v| or |q| · |v| near the float range)"
        ))
    return out


def angle(q: Any) -> np.ndarray:
    """Rotation angle ``2·atan2(|v|, |w|)`` in ``[0, π]`` radians, shape ``(...)``."""
    return unary(K.angle, q, "q", ())


def angle_between(a: Any, b: Any) -> np.ndarray:
    """Geodesic distance between rotations, ``angle(a* ⊗ b)`` in ``[0, π]`` radians, shape ``(...)``.

    Computed with ``atan2`` (not ``arccos`` of the dot product), so it stays accurate for tiny angles;
    insensitive to the sign and norm of either input.
    """
    a = as_quat(a, "a")
    b = as_quat(b, "b")
    batch = broadcast_batch("a", a, 1, "b", b, 1)
    dtype = float_dtype(a, b)
    fa, fb = flatten(a, batch, (4,), dtype), flatten(b, batch, (4,), dtype)
    out = np.empty(batch, dtype=dtype)
    nbad, nfar = K.angle_between(fa, fb, out.reshape(-1), *limits(dtype))
    if nfar:  # elements whose squares leave the float range: redone scaled (a kernel compiled only when needed)
        K.angle_between_far(fa, fb, out.reshape(-1), *limits(dtype))
    check_result(nbad, [(a, "a", 1, True), (b, "b", 1, True)], batch)
    return out


# ---------------------------------------------------------------------------------------------- conventions
def from_xyzw(q_xyzw: Any) -> np.ndarray:
    """Reorder scalar-last ``[x, y, z, w]`` (scipy, pycolmap ``Rotation3d.quat``, ROS, TUM) to ``[w, x, y, z]``."""
    arr = as_quat(q_xyzw, "q_xyzw")
    return np.ascontiguousarray(arr[..., [3, 0, 1, 2]])


def to_xyzw(q: Any) -> np.ndarray:
    """Reorder ``[w, x, y, z]`` to scalar-last ``[x, y, z, w]``."""
    arr = as_quat(q, "q")
    return np.ascontiguousarray(arr[..., [1, 2, 3, 0]])


def canonical(q: Any) -> np.ndarray:
    """The sign representative with ``w > 0`` (ties broken by the first non-zero of x, y, z being positive).

    Use it for output meant for people or files; it makes ``canonical(q) == canonical(−q)`` exactly.
    """
    arr = as_quat(q, "q", finite=True)
    out = arr.astype(float_dtype(arr), copy=True)
    # first non-zero component decides; all-zero stays as is
    nz = out != 0
    first = np.argmax(nz, axis=-1)
    lead = np.take_along_axis(out, first[..., None], axis=-1)[..., 0]
    out[lead < 0] *= -1
    return out


def unwrap(q: Any, axis: int = 0) -> np.ndarray:
    """Flip signs along ``axis`` so that each quaternion has a non-negative dot product with its predecessor.

    The first element keeps its sign. Interpolation and smoothing of a sequence need this: without it, a
    sign change between neighbours reads as a turn of nearly 360 degrees.
    """
    arr = as_quat(q, "q", finite=True)
    arr = arr.astype(float_dtype(arr), copy=False)
    if isinstance(axis, bool) or not isinstance(axis, (int, np.integer)):
        raise PosekitError(f"axis: expected an integer, got {axis!r}")
    axis = int(axis)
    if arr.ndim < 2:
        raise PosekitError(f"q: unwrap needs a sequence of quaternions (..., N, 4), got shape {arr.shape}")
    ax = axis if axis >= 0 else axis + arr.ndim - 1
    if not 0 <= ax < arr.ndim - 1:
        raise PosekitError(f"axis: {axis} is out of range for quaternions of shape {arr.shape}")
    a = np.moveaxis(arr, ax, 0)
    # the sign of each dot product, from quaternions divided by their largest component (no overflow at 1e200)
    m = np.abs(a).max(axis=-1, keepdims=True)
    u = a / np.where(m > 0, m, 1)
    d = np.sum(u[1:] * u[:-1], axis=-1)
    step = np.where(d < 0, -1.0, 1.0).astype(arr.dtype)
    sign = np.concatenate([np.ones_like(a[:1, ..., 0]), np.cumprod(step, axis=0)], axis=0)
    return np.moveaxis(a * sign[..., None], 0, ax)


# ---------------------------------------------------------------------------------------------- conversions
def to_matrix(q: Any) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of quaternions ``(..., 4)`` (normalised first)."""
    return unary(K.to_matrix, q, "q", (3, 3))


_THREADS_MIN = 100_000  # from_matrix: batches of at least this many matrices run on numba's threads


def from_matrix(R: Any, orthonormal_tol: float = 1e-3) -> np.ndarray:
    """Unit quaternions ``(..., 4)``, canonical (``w ≥ 0``), of rotation matrices ``(..., 3, 3)``.

    Shepperd's method (1978): the largest of ``w, x, y, z`` is computed from the diagonal and the others
    from off-diagonal sums, so it is accurate everywhere, 180 degrees included. A matrix within
    ``orthonormal_tol`` of orthonormal (max. entry of ``RᵀR − I``) is first projected to the nearest
    rotation (polar decomposition); one further off, or with ``det ≤ 0`` (a reflection), raises.
    """
    m = as_matrices(R, "R", (3, 3), finite=False)
    orthonormal_tol = as_real(orthonormal_tol, "orthonormal_tol", non_negative=True)
    dtype = float_dtype(m)
    batch = m.shape[:-2]
    flat = flatten(m, batch, (3, 3), dtype)
    out = np.empty(batch + (4,), dtype=dtype)
    exact = 1e-13 if dtype == np.float64 else 1e-6
    kernel = K.from_matrix_threads if flat.size >= 9 * _THREADS_MIN else K.from_matrix
    nbad, ninexact = kernel(flat, out.reshape(-1), float(orthonormal_tol), exact)
    if nbad:
        mats = flat.reshape(-1, 3, 3).astype(np.float64)
        finite = np.isfinite(mats).all(axis=(1, 2))
        if not finite.all():
            raise PosekitError(f"R: contains NaN or infinity{where(batch, int(np.flatnonzero(~finite)[0]))}")
        err = np.abs(np.einsum("nji,njk->nik", mats, mats) - np.eye(3)).max(axis=(1, 2))
        det = np.linalg.det(mats)
        i = int(np.flatnonzero(~((err <= orthonormal_tol) & (det > 0)))[0])
        raise PosekitError(
            f"R: not a rotation matrix{where(batch, i)}: max |RᵀR − I| = {err[i]:.3g} "
            f"(tolerance {orthonormal_tol:g}), det = {det[i]:.6g}"
        )
    if ninexact:
        K.from_matrix_project(flat, out.reshape(-1), exact)
    return out


def to_rotvec(q: Any) -> np.ndarray:
    """Rotation vectors ``θ · axis`` ``(..., 3)`` with ``θ ∈ [0, π]`` (OpenCV's ``rvec``); series at tiny θ."""
    return unary(K.to_rotvec, q, "q", (3,))


def from_rotvec(rotvec: Any) -> np.ndarray:
    """Unit quaternions ``(cos(θ/2), sin(θ/2) · axis)`` of rotation vectors ``θ · axis`` ``(..., 3)``.

    Not canonicalised: ``θ > π`` gives ``w < 0``, which keeps the map smooth. ``θ`` is computed without under-
    or overflow for any finite vector (rescaled before squaring).
    """
    vec = as_vectors(rotvec, "rotvec", finite=False)
    dtype = float_dtype(vec)
    batch = vec.shape[:-1]
    flat = flatten(vec, batch, (3,), dtype)
    out = np.empty(batch + (4,), dtype=dtype)
    nbad = K.from_rotvec(flat, out.reshape(-1))
    check_result(nbad, [(vec, "rotvec", 1, False)], batch)
    return out


def from_axis_angle(axis: Any, angle: Any, degrees: bool = False) -> np.ndarray:
    """Unit quaternions of rotations by ``angle`` ``(...)`` about ``axis`` ``(..., 3)`` (normalised first: any
    finite non-zero axis, its norm computed without under- or overflow; a zero axis raises)."""
    ax = as_vectors(axis, "axis")
    ang = as_float_array(angle, "angle")
    check_finite(ang, "angle", core_ndim=0)
    # the axis is divided by its largest component before it is normalised: an axis of norm 1e200, 1e-200 or a
    # denormal is as good as a unit one
    m = np.abs(ax).max(axis=-1)
    if (m == 0).any():
        first = int(np.flatnonzero((m == 0).ravel())[0])
        raise PosekitError(f"axis: zero-length axis{where(m.shape, first)}")
    u = ax / m[..., None]
    u = u / np.sqrt(np.einsum("...i,...i->...", u, u))[..., None]
    if as_flag(degrees, "degrees"):
        ang = np.deg2rad(ang)
    dtype = float_dtype(ax, ang)
    return from_rotvec((u * np.asarray(ang)[..., None]).astype(dtype, copy=False))


def to_axis_angle(q: Any, degrees: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """``(axis (..., 3), angle (...))`` with angle in ``[0, π]``; the identity gets the axis ``[1, 0, 0]``."""
    rv = to_rotvec(q)
    ang = np.linalg.norm(rv, axis=-1)
    safe = np.where(ang > 0, ang, 1.0)
    axis = rv / safe[..., None]
    axis[ang == 0] = np.array([1.0, 0.0, 0.0], dtype=rv.dtype)
    if as_flag(degrees, "degrees"):
        ang = np.rad2deg(ang)
    return axis, ang


# ---------------------------------------------------------------------------------------------- Euler angles
_AXES = {"x": 0, "y": 1, "z": 2}


def _parse_seq(seq: Any) -> tuple[list[int], bool]:
    if not isinstance(seq, str) or len(seq) != 3:
        raise PosekitError(f"seq: expected three axis letters such as 'xyz' or 'ZYX', got {seq!r}")
    if seq.islower():
        extrinsic = True
    elif seq.isupper():
        extrinsic = False
    else:
        raise PosekitError(f"seq: use all lowercase (extrinsic) or all uppercase (intrinsic), got {seq!r}")
    low = seq.lower()
    if any(c not in _AXES for c in low):
        raise PosekitError(f"seq: axes must be x, y or z, got {seq!r}")
    if low[0] == low[1] or low[1] == low[2]:
        raise PosekitError(f"seq: consecutive axes must differ, got {seq!r}")
    return [_AXES[c] for c in low], extrinsic


def from_euler(seq: str, angles: Any, degrees: bool = False) -> np.ndarray:
    """Unit quaternions from Euler angles ``(..., 3)`` about the axes of ``seq``.

    Lowercase ``seq`` (``'xyz'``) is extrinsic: rotations about the fixed axes, applied first to last, so
    ``'xyz'`` with ``(a, b, c)`` is ``Rz(c) Ry(b) Rx(a)``. Uppercase (``'XYZ'``) is intrinsic: about the
    rotating axes, ``Rx(a) Ry(b) Rz(c)``. All 12 sequences (6 Tait-Bryan, 6 proper Euler). This is the
    convention of SciPy's ``Rotation.from_euler``.
    """
    axes, extrinsic = _parse_seq(seq)
    ang = as_vectors(angles, "angles")
    ang = ang.astype(float_dtype(ang), copy=False)
    if as_flag(degrees, "degrees"):
        ang = np.deg2rad(ang)
    elem = []
    for k in range(3):
        e = np.zeros(ang.shape[:-1] + (4,), dtype=ang.dtype)
        e[..., 0] = np.cos(ang[..., k] / 2)
        e[..., 1 + axes[k]] = np.sin(ang[..., k] / 2)
        elem.append(e)
    if extrinsic:
        return multiply(elem[2], multiply(elem[1], elem[0]))
    return multiply(elem[0], multiply(elem[1], elem[2]))


def to_euler(q: Any, seq: str, degrees: bool = False) -> np.ndarray:
    """Euler angles ``(..., 3)`` of ``q`` for the sequence ``seq`` (see :func:`from_euler`), inverse of it.

    First and third angles in ``(−π, π]``; the second in ``[−π/2, π/2]`` (Tait-Bryan, e.g. ``'xyz'``) or
    ``[0, π]`` (proper Euler, e.g. ``'zxz'``). At a gimbal lock (second angle within 1e-7 rad of its limit)
    only the sum or difference of the first and third is defined: one of them is set to 0 (the third for
    extrinsic, lowercase ``seq``; the first for intrinsic, uppercase ``seq``), the other carries the whole
    rotation, and a :class:`GimbalLockWarning` is issued. ``from_euler(seq, to_euler(q, seq))``
    is the rotation ``q`` in every case. Method: Bernardes & Viollet, PLoS ONE 2022.
    """
    axes, extrinsic = _parse_seq(seq)
    degrees = as_flag(degrees, "degrees")
    qn = normalize(q)
    if not extrinsic:  # intrinsic ABC == extrinsic cba with reversed angles
        axes = axes[::-1]
    i, j, k = axes
    symmetric = i == k
    if symmetric:
        k = 3 - i - j
    sign = (i - j) * (j - k) * (k - i) // 2
    w = qn[..., 0]
    qi, qj, qk = qn[..., 1 + i], qn[..., 1 + j], qn[..., 1 + k] * sign
    if symmetric:
        a, b, c, d = w, qi, qj, qk
    else:
        a, b, c, d = w - qj, qi + qk, qj + w, qk - qi
    second = 2 * np.arctan2(np.hypot(c, d), np.hypot(a, b))
    half_sum = np.arctan2(b, a)
    half_diff = np.arctan2(d, c)
    eps = 1e-7
    lock0 = np.abs(second) <= eps
    lockpi = np.abs(second - np.pi) <= eps
    first = half_sum - half_diff
    third = half_sum + half_diff
    locked = lock0 | lockpi
    if np.any(locked):
        warnings.warn(
            f"to_euler: gimbal lock for seq {seq!r}; one outer angle is set to zero", GimbalLockWarning, stacklevel=2
        )
        third = np.where(locked, 0.0, third)
        first = np.where(lock0, 2 * half_sum, np.where(lockpi, -2 * half_diff, first))
    if not symmetric:
        third = third * sign
        second = second - np.pi / 2
    out = np.stack([first, second, third], axis=-1)
    if not extrinsic:
        out = out[..., ::-1]
    out = (out + np.pi) % (2 * np.pi) - np.pi  # wrap to [-pi, pi)
    out = np.where(out == -np.pi, np.pi, out)
    if degrees:
        out = np.rad2deg(out)
    return np.ascontiguousarray(out).astype(qn.dtype, copy=False)


# ---------------------------------------------------------------------------------------------- random
def random(shape: int | tuple[int, ...] = (), rng: np.random.Generator | int | None = None) -> np.ndarray:
    """Uniformly distributed random rotations, ``shape + (4,)`` float64 (Shoemake, Graphics Gems III, 1992).

    ``shape`` is a non-negative integer (Python's or numpy's, ``np.int64(3)``) or a tuple of them; ``rng`` a
    ``numpy.random.Generator``, a non-negative integer seed or None. Both signs occur; use :func:`canonical` for
    ``w ≥ 0``.
    """
    shape = as_shape(shape)
    gen = as_rng(rng)
    u1, u2, u3 = gen.random((3,) + shape)
    r1, r2 = np.sqrt(1 - u1), np.sqrt(u1)
    t1, t2 = 2 * np.pi * u2, 2 * np.pi * u3
    return np.stack([r2 * np.cos(t2), r1 * np.sin(t1), r1 * np.cos(t1), r2 * np.sin(t2)], axis=-1)

"""Shared plumbing of the array functions: the numba decorator, batch broadcasting and flattening, and the
search for the first bad element after a kernel counted one. Internal to posekit (no public API).
"""

from __future__ import annotations

from typing import Any

import numba as nb
import numpy as np

from . import _numba_cache
from ._checks import as_quat, float_dtype, where
from .errors import PosekitError

_numba_cache.install()  # where posekit's kernels are cached (the package, else a user folder): before any is defined

# The one numba decorator of the compiled kernels: cached on disk, no GIL, IEEE semantics (no fastmath), numpy's
# error model (a division by zero gives inf/NaN, never an exception).
jit = nb.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")

# Norm² below TINY64 (or above HUGE64) cannot be normalised reliably in float64: a zero / invalid quaternion
TINY64 = 1e-300
HUGE64 = 1e300


def safe_norm(v: np.ndarray) -> float:
    """Euclidean norm of one finite vector without under- or overflow (for messages): inf only beyond the range."""
    v = np.asarray(v, dtype=np.float64)
    m = float(np.abs(v).max(initial=0.0))
    if not 0.0 < m < np.inf:
        return m
    with np.errstate(over="ignore"):
        return float(m * np.sqrt(np.sum((v / m) ** 2)))


def limits(dtype: np.dtype) -> tuple[float, float]:
    """Range of |q|² that can be normalised without under/overflow, for kernels computing in ``dtype``."""
    if dtype == np.float32:
        return 1e-37, 1e37
    return TINY64, HUGE64


def flatten(arr: np.ndarray, batch: tuple[int, ...], core: tuple[int, ...], dtype: np.dtype) -> np.ndarray:
    """Broadcast ``arr`` to ``batch + core`` and return it as a flat C-contiguous 1-D array of ``dtype``."""
    if arr.shape[: arr.ndim - len(core)] != batch:
        arr = np.broadcast_to(arr, batch + core)
    return np.ascontiguousarray(arr, dtype=dtype).reshape(-1)


def broadcast_batch(name_a: str, a: np.ndarray, ka: int, name_b: str, b: np.ndarray, kb: int) -> tuple[int, ...]:
    try:
        return np.broadcast_shapes(a.shape[: a.ndim - ka], b.shape[: b.ndim - kb])
    except ValueError:
        raise PosekitError(
            f"{name_a} and {name_b}: leading shapes {a.shape[: a.ndim - ka]} and {b.shape[: b.ndim - kb]} "
            "do not broadcast"
        ) from None


def first_index(mask: np.ndarray, batch: tuple[int, ...]) -> int | None:
    full = np.broadcast_to(mask, batch).ravel()
    hits = np.flatnonzero(full)
    return int(hits[0]) if hits.size else None


def raise_bad_quat(q: np.ndarray, batch: tuple[int, ...], index: int, name: str, need_rotation: bool) -> None:
    """Raise for element ``index`` (of the broadcast ``batch``) of quaternions ``q`` when it is invalid."""
    qi = np.broadcast_to(q, batch + (4,)).reshape(-1, 4)[index]
    if not np.isfinite(qi).all():
        raise PosekitError(f"{name}: contains NaN or infinity{where(batch, index)}: {qi.tolist()}")
    if need_rotation:
        n = safe_norm(qi)
        raise PosekitError(
            f"{name}: quaternion of norm {n:.3g}{where(batch, index)} is not a rotation "
            "(zero, or out of the range that can be normalised)"
        )


def check_result(nbad: int, checks: list[tuple[np.ndarray, str, int, bool]], batch: tuple[int, ...]) -> None:
    """Raise for the first invalid element once a kernel counted ``nbad > 0`` of them.

    ``checks`` holds ``(array, name, core_ndim, need_rotation)``. A count can be a false alarm (a sum of
    finite inputs that overflowed): then nothing is raised and the kernel's result stands.
    """
    if nbad == 0:
        return
    for arr, name, core_ndim, need_rotation in checks:
        axes = tuple(range(arr.ndim - core_ndim, arr.ndim))
        finite = np.isfinite(arr).all(axis=axes) if core_ndim else np.isfinite(arr)
        i = first_index(~finite, batch)
        if i is not None:
            core = arr.shape[arr.ndim - core_ndim :]
            bad = np.broadcast_to(arr, batch + core).reshape((-1,) + core)[i]
            raise PosekitError(f"{name}: contains NaN or infinity{where(batch, i)}: {np.asarray(bad).tolist()}")
        if need_rotation:
            with np.errstate(over="ignore"):
                n2 = np.einsum("...i,...i->...", arr.astype(np.float64), arr.astype(np.float64))
            lo, hi = limits(arr.dtype if arr.dtype == np.float32 else np.dtype(np.float64))
            i = first_index(~((n2 > lo) & (n2 < hi)), batch)
            if i is not None:
                n = safe_norm(np.broadcast_to(arr, batch + arr.shape[-1:]).reshape(-1, arr.shape[-1])[i])
                raise PosekitError(
                    f"{name}: quaternion of norm {n:.3g}{where(batch, i)} is not a rotation "
                    "(zero, or out of the range that can be normalised)"
                )


def check_output(out: np.ndarray, core_ndim: int, batch: tuple[int, ...], message: Any) -> None:
    """Raise ``PosekitError(message(i))`` for the first element ``i`` of ``out`` (over ``batch``) that is not
    finite: a kernel's result that overflowed the float range although its inputs were finite."""
    axes = tuple(range(out.ndim - core_ndim, out.ndim))
    finite = np.isfinite(out).all(axis=axes) if core_ndim else np.isfinite(out)
    i = first_index(~finite, batch)
    if i is not None:
        raise PosekitError(message(i))


def unary(kernel: Any, q: Any, name: str, core_out: tuple[int, ...], need_rotation: bool = True) -> np.ndarray:
    arr = as_quat(q, name)
    dtype = float_dtype(arr)
    batch = arr.shape[:-1]
    flat = flatten(arr, batch, (4,), dtype)
    out = np.empty(batch + core_out, dtype=dtype)
    if need_rotation:
        nbad = kernel(flat, out.reshape(-1), *limits(dtype))
    else:
        nbad = kernel(flat, out.reshape(-1))
    check_result(nbad, [(arr, name, 1, need_rotation)], batch)
    return out



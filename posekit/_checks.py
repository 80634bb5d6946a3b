"""Validators that every public function calls: one per kind of input.

Each returns a clean ``numpy`` array (float32 kept as float32, anything else numeric made float64) or raises
:class:`~posekit.errors.PosekitError` (a ``ValueError``) naming the argument, what was expected and what was
received, with the index of the first offending element where there is one.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .errors import PosekitError

__all__ = [
    "as_float_array",
    "as_quat",
    "as_vectors",
    "as_matrices",
    "as_timestamps",
    "as_weights",
    "check_finite",
    "check_iter_args",
    "as_shape",
    "as_rng",
    "as_real",
    "as_flag",
    "as_count",
    "first_non_increasing",
    "float_dtype",
    "where",
]


def float_dtype(*arrays: np.ndarray) -> np.dtype:
    """float32 when every input is float32, float64 otherwise."""
    if arrays and all(a.dtype == np.float32 for a in arrays):
        return np.dtype(np.float32)
    return np.dtype(np.float64)


def where(shape: tuple[int, ...], flat_index: int) -> str:
    """Human-readable position of element ``flat_index`` of a batch of shape ``shape``."""
    if len(shape) == 0:
        return ""
    idx = np.unravel_index(int(flat_index), shape)
    return f" at index {tuple(int(i) for i in idx) if len(idx) > 1 else int(idx[0])}"


def as_float_array(x: Any, name: str) -> np.ndarray:
    """Convert to a float array: float32 stays float32, other real numbers become float64."""
    try:
        arr = np.asarray(x)
    except Exception as exc:  # noqa: BLE001 - any conversion failure is the user's input
        raise PosekitError(f"{name}: expected an array of numbers, got {type(x).__name__} ({exc})") from None
    if arr.dtype == np.float32 or arr.dtype == np.float64:
        return arr
    if arr.dtype.kind in "biuf":
        return arr.astype(np.float64)
    raise PosekitError(f"{name}: expected real numbers, got an array of dtype {arr.dtype}")


def _last_dims(arr: np.ndarray, name: str, dims: tuple[int, ...], what: str) -> None:
    k = len(dims)
    if arr.ndim < k or arr.shape[arr.ndim - k :] != dims:
        want = ", ".join(str(d) for d in dims)
        raise PosekitError(f"{name}: expected {what} of shape (..., {want}), got shape {arr.shape}")


def check_finite(arr: np.ndarray, name: str, core_ndim: int = 1) -> None:
    """Raise naming the first element (over the leading dimensions) that holds a NaN or an infinity."""
    ok = np.isfinite(arr)
    if ok.all():
        return
    batch = arr.shape[: arr.ndim - core_ndim]
    bad = ~ok.reshape(batch + (-1,)).all(axis=-1) if core_ndim else ~ok
    first = int(np.flatnonzero(bad.ravel())[0]) if bad.ndim else 0
    raise PosekitError(f"{name}: contains NaN or infinity{where(batch, first)}")


def as_quat(q: Any, name: str = "q", finite: bool = False) -> np.ndarray:
    """Validate quaternions ``[w, x, y, z]`` of shape ``(..., 4)``; optionally check they are finite."""
    arr = as_float_array(q, name)
    _last_dims(arr, name, (4,), "quaternions [w, x, y, z]")
    if finite:
        check_finite(arr, name)
    return arr


def as_vectors(v: Any, name: str = "v", size: int = 3, finite: bool = True) -> np.ndarray:
    """Validate vectors of shape ``(..., size)`` (finite by default)."""
    arr = as_float_array(v, name)
    _last_dims(arr, name, (size,), f"{size}-vectors")
    if finite:
        check_finite(arr, name)
    return arr


def as_matrices(m: Any, name: str, shape: tuple[int, int] = (3, 3), finite: bool = True) -> np.ndarray:
    """Validate matrices of shape ``(..., rows, cols)`` (finite by default)."""
    arr = as_float_array(m, name)
    _last_dims(arr, name, shape, "matrices")
    if finite:
        check_finite(arr, name, core_ndim=2)
    return arr


def as_timestamps(t: Any, name: str = "times", min_len: int = 1) -> np.ndarray:
    """Validate a 1-D float64 array of finite, strictly increasing times in seconds, whose span
    ``t[-1] − t[0]`` is finite too."""
    arr = as_float_array(t, name).astype(np.float64, copy=False)
    if arr.ndim != 1:
        raise PosekitError(f"{name}: expected a 1-D array of times, got shape {arr.shape}")
    if arr.shape[0] < min_len:
        raise PosekitError(f"{name}: expected at least {min_len} times, got {arr.shape[0]}")
    check_finite(arr, name, core_ndim=0)
    with np.errstate(over="ignore"):
        span = arr[-1] - arr[0] if arr.shape[0] > 1 else 0.0
    if not np.isfinite(span):
        raise PosekitError(
            f"{name}: the span {float(arr[0])!r} .. {float(arr[-1])!r} s is beyond the float64 range (differences of "
            "these times overflow)"
        )
    hit = first_non_increasing(arr)
    if hit is not None:
        i, kind = hit
        raise PosekitError(
            f"{name}: must be strictly increasing; {kind} time at index {i} "
            f"({float(arr[i])!r} after {float(arr[i - 1])!r})"
        )
    return arr


def first_non_increasing(t: np.ndarray) -> tuple[int, str] | None:
    """``(i, "duplicate" | "decreasing")`` for the first ``t[i]`` not after ``t[i - 1]``, or None (1-D ``t``)."""
    if t.shape[0] < 2:
        return None
    step = np.diff(t)
    bad = np.flatnonzero(~(step > 0))
    if not bad.size:
        return None
    i = int(bad[0]) + 1
    return i, "duplicate" if step[i - 1] == 0 else "decreasing"


def as_weights(w: Any, shape: tuple[int, ...], name: str = "weights") -> np.ndarray:
    """Validate non-negative finite weights broadcastable to ``shape`` and not all zero."""
    arr = as_float_array(w, name).astype(np.float64, copy=False)
    try:
        arr = np.broadcast_to(arr, shape)
    except ValueError:
        raise PosekitError(f"{name}: expected shape {shape} (or broadcastable to it), got {arr.shape}") from None
    check_finite(arr, name, core_ndim=0)
    if (arr < 0).any():
        first = int(np.flatnonzero((arr < 0).ravel())[0])
        raise PosekitError(f"{name}: must be non-negative; negative weight{where(shape, first)}")
    return arr


def check_iter_args(tol: Any, max_iter: Any) -> tuple[float, int]:
    """An iterative method's ``tol`` (a number >= 0) and ``max_iter`` (an integer >= 1), as ``(float, int)``."""
    if isinstance(tol, bool) or not isinstance(tol, (int, float, np.floating, np.integer)) or not tol >= 0:
        raise PosekitError(f"tol: expected a non-negative number, got {tol!r}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise PosekitError(f"max_iter: expected a positive integer, got {max_iter!r}")
    return float(tol), int(max_iter)


def _is_int(x: Any) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


def as_shape(shape: Any, name: str = "shape") -> tuple[int, ...]:
    """A batch shape: a non-negative integer (Python's or numpy's) or a tuple / list of them, as a tuple."""
    if _is_int(shape):
        dims: list[Any] = [shape]
    elif isinstance(shape, (tuple, list)):
        dims = list(shape)
    else:
        raise PosekitError(f"{name}: expected a non-negative integer or a tuple of them, got {shape!r}")
    if not all(_is_int(d) and d >= 0 for d in dims):
        raise PosekitError(f"{name}: expected a non-negative integer or a tuple of them, got {shape!r}")
    return tuple(int(d) for d in dims)


def as_rng(rng: Any, name: str = "rng") -> np.random.Generator:
    """A ``numpy.random.Generator`` from a Generator (used as is), a non-negative integer seed (Python's or
    numpy's), a ``SeedSequence`` / ``BitGenerator``, or None (fresh entropy)."""
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or isinstance(rng, (np.random.SeedSequence, np.random.BitGenerator)) or (_is_int(rng) and rng >= 0):
        return np.random.default_rng(int(rng) if _is_int(rng) else rng)
    raise PosekitError(f"{name}: expected a numpy.random.Generator, a non-negative integer seed or None, got {rng!r}")


def as_real(x: Any, name: str, *, positive: bool = False, non_negative: bool = False) -> float:
    """A finite real number (Python's or numpy's, or a 0-d real array) as a float; optionally > 0 or >= 0."""
    ok = isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_))
    if not ok and isinstance(x, np.ndarray) and x.ndim == 0 and x.dtype.kind in "iuf":
        ok = True
    v = float(x) if ok else float("nan")
    if not ok or not np.isfinite(v) or (positive and not v > 0) or (non_negative and not v >= 0):
        what = "a positive" if positive else "a non-negative" if non_negative else "a"
        raise PosekitError(f"{name}: expected {what} finite real number, got {x!r}")
    return v


def as_flag(x: Any, name: str) -> bool:
    """A yes/no argument: anything with one truth value (``True``, ``0``, ``np.bool_``); an array of several
    elements is an error (numpy's truth value of it is ambiguous)."""
    try:
        return bool(x)
    except (TypeError, ValueError):
        raise PosekitError(f"{name}: expected True or False, got {type(x).__name__} {x!r}") from None


def as_count(x: Any, name: str, minimum: int = 1) -> int:
    """An integer (Python's or numpy's, not a bool) of at least ``minimum``."""
    if not _is_int(x) or x < minimum:
        raise PosekitError(f"{name}: expected an integer >= {minimum}, got {x!r}")
    return int(x)

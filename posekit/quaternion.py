"""``Quaternion``: an immutable batched array type with the algebra as operators, over :mod:`posekit.quat`.

Write quaternions as you read them::

    i, j, k = Quaternion(0, 1, 0, 0), Quaternion(0, 0, 1, 0), Quaternion(0, 0, 0, 1)
    i * j == k                      # Hamilton: i² = j² = k² = ijk = −1
    q * p * q.inverse()             # p turned by q (twice q's half angle)

A :class:`Quaternion` holds a float array of shape ``batch + (4,)`` in posekit's order ``[w, x, y, z]``
(float32 stays float32, any other real input becomes float64). Every operation calls the functions of
:mod:`posekit.quat` (and their numba kernels): there is one implementation of the maths, and
``Quaternion`` is a thin layer of operators over it.

Operands
    The other operand of ``+``, ``-``, ``*`` and ``/`` is a :class:`Quaternion` or a real number (Python's or
    numpy's, or a 0-d array): the real number ``s`` is the quaternion ``[s, 0, 0, 0]``. An array, list or tuple
    raises :class:`~posekit.errors.OperandError` (a PosekitError and a TypeError) saying what to write, since a
    ``(3,)`` array may be meant as a vector and a ``(4,)`` one as a quaternion: ``Quaternion(array)`` for
    ``(..., 4)`` quaternions, ``Quaternion.real(array)`` for a batch of real numbers, ``q.rotate(v)`` or
    ``q @ v`` for vectors. ``q @ v`` rotates vectors ``(..., 3)`` (as ``to_matrix(q) @ v`` and ``Pose @ points``);
    ``q @ p`` with a Quaternion raises (the product is ``q * p``). ``q ** t`` takes a real ``t`` or an array of
    them (a batch of exponents). ``==`` takes a Quaternion, a real number or a ``(..., 4)`` array-like read as
    quaternions (``q == (1, 0, 0, 0)``) and returns one boolean per quaternion of the batch; any other operand is
    not equal (False). Methods that take a second quaternion (:meth:`Quaternion.dot`,
    :meth:`Quaternion.angle_to`, :meth:`Quaternion.slerp`) accept a :class:`Quaternion` or a ``(..., 4)`` array.

Batches
    Leading dimensions broadcast as in :mod:`posekit.quat`. ``len``, indexing and slicing act on the batch
    dimensions only; ``q.shape`` is the batch shape. ``np.asarray(q)`` is the ``(..., 4)`` array (a read-only view
    of the data: no copy), so every posekit function and class that takes quaternions (``Pose``, ``Trajectory``,
    ``average_rotations``, ``slerp``, ``Squad``, ...) takes a ``Quaternion`` too. ``slerp``, ``nlerp``,
    ``average_rotations`` and the curves (``Slerp``, ``Squad``, ``RotationSpline``, for ``derivative=0``) return a
    ``Quaternion`` when given one, arrays otherwise; :mod:`posekit.quat` is the array layer and always returns
    arrays (the methods here are its functions returning Quaternions).

Validity
    Construction requires finite values (NaN or infinity raises :class:`~posekit.errors.PosekitError`).
    The algebra accepts any quaternion, unit or not (``1 + 4i + 4j − 4k`` is a fine quaternion). Arithmetic follows
    IEEE rules: a product of huge values can overflow to infinity, and the next product, inverse, norm or rotation
    that meets it raises.
    Operations that need a non-zero quaternion (inverse, normalisation, log, powers, rotations) raise for a
    zero one.

Rotations
    The rotation methods (:meth:`~Quaternion.rotate`, :meth:`~Quaternion.angle`, :meth:`~Quaternion.axis`,
    :meth:`~Quaternion.to_matrix`, ...) act with ``q / |q|``, as :mod:`posekit.quat` does: for a non-unit ``q``
    this is exactly what ``q ⊗ p ⊗ q⁻¹`` does (the norm cancels), and ``q`` and ``−q`` give the same rotation.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterator
from typing import Any

import numpy as np

from . import _kernels as K
from . import quat as Q
from ._checks import as_float_array, as_quat, as_real, as_vectors, check_finite, float_dtype
from .errors import OperandError, PosekitError

__all__ = ["Quaternion"]

_REPR_DIGITS = 8


def _wrap(arr: np.ndarray) -> Quaternion:
    """A Quaternion over ``arr`` (a fresh ``(..., 4)`` float32/float64 array nobody else holds): no copy, no checks."""
    out = object.__new__(Quaternion)
    _set_q(out, arr)
    return out


def _read_only(view: np.ndarray) -> np.ndarray:
    """``view`` (a view of a Quaternion's array) marked read-only: what leaves a Quaternion cannot change it."""
    view.setflags(write=False)
    return view


def _kind(value: Any) -> str:
    """``ndarray of shape (3,)``, ``tuple of shape (4,)``: how an operand that was refused is named."""
    return f"{type(value).__name__} of shape {np.shape(value)}"


def _operand_message(op: str, value: Any, reflected: bool = False) -> str:
    """What to write instead of ``Quaternion <op> array`` (``array <op> Quaternion`` when ``reflected``)."""
    kind = _kind(value)
    expr = f"{kind} {op} Quaternion" if reflected else f"Quaternion {op} {kind}"
    if op == "*":
        return (f"{expr}: multiply by a Quaternion (Quaternion(array) for (..., 4) quaternions "
                "[w, x, y, z], Quaternion.real(array) for a batch of real numbers), or use q.rotate(v) (or q @ v) "
                "for vectors")
    if op == "/":
        return (f"{expr}: divide by a real number; for a batch of reals write "
                "q * Quaternion.real(1 / s), for quaternions p * q.inverse() or q.inverse() * p")
    return (f"{expr}: the other operand must be a Quaternion or a real number; wrap arrays as "
            "Quaternion(array) for (..., 4) quaternions [w, x, y, z] or Quaternion.real(array) for a batch of reals")


def _is_real_like(value: Any) -> bool:
    """A real number, or an array / list / tuple whose elements are real numbers."""
    if isinstance(value, numbers.Real):
        return True
    if isinstance(value, (Quaternion, str, bytes)) or not isinstance(value, (np.ndarray, list, tuple)):
        return False
    try:
        return np.asarray(value).dtype.kind in "biuf"
    except (TypeError, ValueError):  # ragged nested lists
        return False


def _real_operand(value: Any, name: str, op: str, arrays: bool = False, reflected: bool = False) -> Any:
    """A real operand: a Python / numpy real scalar or 0-d real array (kept as a scalar, so that float32 batches stay
    float32); with ``arrays`` (the exponent of ``**``) also an array of reals, broadcast against the batch.

    None when ``value`` is no number at all (a string, None, an object: the operator then returns NotImplemented
    and Python raises its TypeError). An array, list or tuple where only a real number is taken raises
    :class:`~posekit.errors.OperandError` saying what to write instead: a ``(3,)`` array might be meant as a
    vector, a ``(4,)`` one as a quaternion, so neither is read as a batch of reals."""
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "biuf":
        value = value[()]
    if isinstance(value, numbers.Real):
        if not math.isfinite(value):
            raise PosekitError(f"{name}: expected a finite real number, got {value!r}")
        return value
    if isinstance(value, (Quaternion, str, bytes)) or not isinstance(value, (np.ndarray, list, tuple)):
        return None
    if not arrays:
        raise OperandError(_operand_message(op, value, reflected))
    arr = np.asarray(value)
    if arr.dtype.kind not in "biuf":
        raise OperandError(f"{name}: expected real numbers, got an array of dtype {arr.dtype}")
    arr = as_float_array(arr, name)
    check_finite(arr, name, core_ndim=0)
    return arr


def _broadcast_error(name: str, a: np.ndarray, b: np.ndarray) -> PosekitError:
    return PosekitError(f"{name}: batch shapes {a.shape[:-1]} and {b.shape[:-1]} do not broadcast")


def _product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a ⊗ b``: the kernel of :func:`posekit.quat.multiply` called directly when no
    broadcasting or dtype conversion is needed (valid operands, so only its NaN/infinity count is checked), and
    :func:`posekit.quat.multiply` itself otherwise (broadcasting, and the error for a non-finite element)."""
    if a.shape == b.shape and a.dtype == b.dtype:
        out = np.empty(a.shape, a.dtype)
        if a.ndim == 1:
            nbad = K.multiply(a, b, out)
        else:  # the quaternion axis is contiguous, so these are views unless a batch axis was sliced
            nbad = K.multiply(a.reshape(-1), b.reshape(-1), out.reshape(-1))
        if nbad == 0:
            return out
    return Q.multiply(a, b)


def _default_tol(dtype: np.dtype) -> float:
    return 1e-6 if dtype == np.float32 else 1e-12


def _format_scalar(q: np.ndarray) -> str:
    """``1 + 4i + 4j - 4k``: each component to 8 significant digits of the largest one, zero terms left out."""
    vals = [float(c) for c in q]
    if all(math.isfinite(c) for c in vals):
        big = max(abs(c) for c in vals)
        if big > 0:
            decimals = _REPR_DIGITS - 1 - math.floor(math.log10(big))
            vals = [round(c, decimals) for c in vals]
    terms: list[str] = []
    for c, unit in zip(vals, ("", "i", "j", "k"), strict=True):
        if c == 0:
            continue
        mag = f"{abs(c):.{_REPR_DIGITS}g}"
        if unit and mag == "1":
            mag = ""
        if not terms:
            terms.append(("-" if c < 0 else "") + mag + unit)
        else:
            terms.append(("- " if c < 0 else "+ ") + mag + unit)
    return " ".join(terms) if terms else "0"


class Quaternion:
    """Immutable batch of quaternions ``[w, x, y, z]`` = ``w + x i + y j + z k``, shape ``batch + (4,)``.

    Construction:
        ``Quaternion(w, x, y, z)`` from four real parts (numbers or arrays broadcasting to the batch shape);
        ``Quaternion(array)`` from an array of shape ``(..., 4)`` (copied, so later changes to ``array`` do not
        reach it) or from another ``Quaternion``; :meth:`real`, :meth:`pure`, :meth:`identity`, :meth:`random` and
        the conversions :meth:`from_axis_angle`, :meth:`from_rotvec`, :meth:`from_matrix`, :meth:`from_euler`,
        :meth:`from_xyzw`. Values must be finite.

    Algebra (the other operand: a Quaternion or a real number, see the module docstring; arrays raise
    :class:`~posekit.errors.OperandError`):
        ``p + q``, ``p - q``, ``-q``; ``s * q``, ``q * s``, ``q / s`` and ``s / q = s q⁻¹`` for a real ``s``;
        ``p * q`` the Hamilton product ``[s_p s_q − p·q, s_p q + s_q p + p × q]`` (the rotation "apply q, then p");
        ``q ** t`` real powers ``exp(t log q)``; :meth:`conj`, ``abs(q)`` (the norm), :meth:`normalized`,
        :meth:`inverse`, :meth:`dot`, :meth:`exp`, :meth:`log`; the parts :attr:`scalar` and :attr:`vector`
        (and :attr:`w`, :attr:`x`, :attr:`y`, :attr:`z`); :meth:`is_unit`, :meth:`is_pure`. Dividing by a
        Quaternion is left to you, ``p * q.inverse()`` or ``q.inverse() * p``, since the two differ.
        ``q @ v`` rotates vectors ``(..., 3)`` (:meth:`rotate`).

    ``p == q`` is exact, one boolean per quaternion: an array of the broadcast batch shape (tolerant comparisons:
    :meth:`angle_to`, or :func:`numpy.allclose`); ``q == (1, 0, 0, 0)`` compares with that quaternion. Quaternions
    are therefore not hashable.

    ``repr`` reads like the algebra, ``1 + 4i + 4j - 4k``: components to 8 significant digits of the largest one
    (so rounding residue such as ``1e-17`` next to ``1`` reads as 0), zero terms left out; a batch prints as
    ``Quaternion([[w, x, y, z], ...])``.
    """

    __slots__ = ("_q",)
    __array_ufunc__ = None  # numpy defers to our operators: ndarray * Quaternion calls Quaternion.__rmul__
    __hash__ = None  # type: ignore[assignment]  # == is elementwise
    _q: np.ndarray

    def __init__(self, w: Any, x: Any = None, y: Any = None, z: Any = None):
        if x is None and y is None and z is None:
            if isinstance(w, Quaternion):
                arr = w._q
            else:
                q = as_quat(w, "q", finite=True)
                arr = np.array(q, dtype=float_dtype(q), order="C", copy=True)
            _set_q(self, arr)
            return
        if x is None or y is None or z is None:
            raise PosekitError(
                "Quaternion: give one (..., 4) array [w, x, y, z] or all four parts w, x, y, z "
                "(Quaternion.real(s) for a real number, Quaternion.pure(v) for a vector)"
            )
        parts = []
        for name, part in zip("wxyz", (w, x, y, z), strict=True):
            arr = as_float_array(part, name)
            check_finite(arr, name, core_ndim=0)
            parts.append(arr)
        try:
            batch = np.broadcast_shapes(*(p.shape for p in parts))
        except ValueError:
            raise PosekitError(
                f"w, x, y, z: shapes {', '.join(str(p.shape) for p in parts)} do not broadcast"
            ) from None
        out = np.empty(batch + (4,), dtype=float_dtype(*parts))
        for c, part in enumerate(parts):
            out[..., c] = part
        _set_q(self, out)

    # ------------------------------------------------------------------ construction
    @classmethod
    def real(cls, s: Any) -> Quaternion:
        """Real quaternions ``[s, 0, 0, 0]`` of real numbers ``s`` (any shape: the batch shape)."""
        arr = as_float_array(s, "s")
        check_finite(arr, "s", core_ndim=0)
        out = np.zeros(arr.shape + (4,), dtype=float_dtype(arr))
        out[..., 0] = arr
        return _wrap(out)

    @classmethod
    def pure(cls, v: Any) -> Quaternion:
        """Pure quaternions ``[0, v]`` of vectors ``v`` ``(..., 3)``: ``v_x i + v_y j + v_z k``."""
        arr = as_vectors(v, "v")
        out = np.zeros(arr.shape[:-1] + (4,), dtype=float_dtype(arr))
        out[..., 1:] = arr
        return _wrap(out)

    @classmethod
    def identity(cls, shape: int | tuple[int, ...] = ()) -> Quaternion:
        """Identity quaternions ``1 = [1, 0, 0, 0]`` of batch shape ``shape``."""
        return _wrap(Q.identity(shape))

    @classmethod
    def random(cls, shape: int | tuple[int, ...] = (), rng: np.random.Generator | int | None = None) -> Quaternion:
        """Uniformly distributed random rotations (unit quaternions, both signs), see :func:`posekit.quat.random`."""
        return _wrap(Q.random(shape, rng))

    @classmethod
    def from_axis_angle(cls, axis: Any, angle: Any, degrees: bool = False) -> Quaternion:
        """``[cos(θ/2), sin(θ/2) · axis/|axis|]``: the rotation by ``angle`` θ ``(...)`` about ``axis`` ``(..., 3)``."""
        return _wrap(Q.from_axis_angle(axis, angle, degrees=degrees))

    @classmethod
    def from_rotvec(cls, rotvec: Any) -> Quaternion:
        """Unit quaternions of rotation vectors ``θ · axis`` ``(..., 3)`` (OpenCV's ``rvec``), radians."""
        return _wrap(Q.from_rotvec(rotvec))

    @classmethod
    def from_matrix(cls, R: Any, orthonormal_tol: float = 1e-3) -> Quaternion:
        """Unit quaternions (``w ≥ 0``) of rotation matrices ``(..., 3, 3)``, see :func:`posekit.quat.from_matrix`."""
        return _wrap(Q.from_matrix(R, orthonormal_tol=orthonormal_tol))

    @classmethod
    def from_euler(cls, seq: str, angles: Any, degrees: bool = False) -> Quaternion:
        """From Euler angles ``(..., 3)``: lowercase ``seq`` extrinsic, uppercase intrinsic
        (:func:`posekit.quat.from_euler`)."""
        return _wrap(Q.from_euler(seq, angles, degrees=degrees))

    @classmethod
    def from_xyzw(cls, q_xyzw: Any) -> Quaternion:
        """From scalar-last ``[x, y, z, w]`` arrays (TUM, ROS, scipy, pycolmap ``Rotation3d.quat``)."""
        q = as_quat(q_xyzw, "q_xyzw", finite=True)
        return _wrap(Q.from_xyzw(q).astype(float_dtype(q), copy=False))

    # ------------------------------------------------------------------ numpy behaviour
    def __array__(self, dtype: Any = None, copy: bool | None = None) -> np.ndarray:
        """The ``(..., 4)`` array ``[w, x, y, z]``: a read-only view of the data (no copy), or a copy when asked
        for one (``np.array(q)``) or for another dtype."""
        if dtype is not None and np.dtype(dtype) != self._q.dtype:
            if copy is False:
                raise PosekitError(f"Quaternion: converting {self._q.dtype} to {np.dtype(dtype)} needs a copy")
            return self._q.astype(dtype)
        return self._q.copy() if copy else _read_only(self._q.view())

    @property
    def shape(self) -> tuple[int, ...]:
        """Batch shape (without the trailing 4)."""
        return self._q.shape[:-1]

    @property
    def ndim(self) -> int:
        """Number of batch dimensions."""
        return self._q.ndim - 1

    @property
    def dtype(self) -> np.dtype:
        """float32 or float64."""
        return self._q.dtype

    def __len__(self) -> int:
        if self._q.ndim == 1:
            raise TypeError("len() of an unbatched Quaternion")
        return self._q.shape[0]

    def __getitem__(self, index: Any) -> Quaternion:
        """Index or slice the batch dimensions (numpy rules); the quaternion axis is always kept whole."""
        idx = index if isinstance(index, tuple) else (index,)
        if not any(i is Ellipsis for i in idx):
            idx = idx + (Ellipsis,)
        try:
            arr = self._q[idx + (slice(None),)]
        except IndexError as exc:
            raise IndexError(f"Quaternion of batch shape {self.shape}: {exc}") from None
        return _wrap(arr)  # a view: the data stay shared, and no one outside holds a writable reference

    def __iter__(self) -> Iterator[Quaternion]:
        for n in range(len(self)):
            yield self[n]

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("Quaternion is immutable")

    def __reduce__(self) -> tuple[Any, ...]:
        return (Quaternion, (np.array(self._q),))

    def __copy__(self) -> Quaternion:
        return self

    def __deepcopy__(self, memo: Any) -> Quaternion:
        return self

    def __bool__(self) -> bool:
        raise TypeError(
            "the truth value of a Quaternion is ambiguous: compare with == and use .all() / .any() of the result"
        )

    # ------------------------------------------------------------------ parts
    @property
    def scalar(self) -> np.ndarray:
        """The real part ``w``, shape ``batch`` (read-only view)."""
        return _read_only(self._q[..., 0])

    @property
    def vector(self) -> np.ndarray:
        """The vector part ``[x, y, z]``, shape ``batch + (3,)`` (read-only view)."""
        return _read_only(self._q[..., 1:])

    @property
    def w(self) -> np.ndarray:
        """Component ``w`` (the real part), shape ``batch``."""
        return _read_only(self._q[..., 0])

    @property
    def x(self) -> np.ndarray:
        """Component ``x`` (of ``i``), shape ``batch``."""
        return _read_only(self._q[..., 1])

    @property
    def y(self) -> np.ndarray:
        """Component ``y`` (of ``j``), shape ``batch``."""
        return _read_only(self._q[..., 2])

    @property
    def z(self) -> np.ndarray:
        """Component ``z`` (of ``k``), shape ``batch``."""
        return _read_only(self._q[..., 3])

    # ------------------------------------------------------------------ arithmetic
    def __pos__(self) -> Quaternion:
        return self

    def __neg__(self) -> Quaternion:
        return _wrap(np.negative(self._q))

    def _add(
        self, other: Any, sign: float, name: str, self_sign: float = 1.0, reflected: bool = False
    ) -> Quaternion | Any:
        """``self_sign · self + sign · other``."""
        if isinstance(other, Quaternion):
            a, b = self._q, other._q
            try:
                if self_sign > 0:
                    out = np.add(a, b) if sign > 0 else np.subtract(a, b)
                else:
                    out = np.subtract(b, a)
            except ValueError:
                raise _broadcast_error(name, a, b) from None
            return _wrap(out)
        r = _real_operand(other, name, "+" if sign > 0 and self_sign > 0 else "-", reflected=reflected)
        if r is None:
            return NotImplemented
        base = self._q if self_sign > 0 else np.negative(self._q)
        out = np.array(base, dtype=np.result_type(base, r), copy=True)
        if sign > 0:
            out[..., 0] += r
        else:
            out[..., 0] -= r
        return _wrap(out)

    def __add__(self, other: Any) -> Quaternion:
        return self._add(other, 1.0, "q + other")

    def __radd__(self, other: Any) -> Quaternion:
        return self._add(other, 1.0, "other + q", reflected=True)

    def __sub__(self, other: Any) -> Quaternion:
        return self._add(other, -1.0, "q - other")

    def __rsub__(self, other: Any) -> Quaternion:
        return self._add(other, 1.0, "other - q", self_sign=-1.0, reflected=True)

    def __mul__(self, other: Any) -> Quaternion:
        """Hamilton product ``self ⊗ other`` with a Quaternion; scaling with a real number. An array operand
        raises :class:`~posekit.errors.OperandError` (wrap it: ``Quaternion(array)``, ``Quaternion.real(array)``;
        vectors: :meth:`rotate`, ``q @ v``)."""
        if isinstance(other, Quaternion):
            return _wrap(_product(self._q, other._q))
        r = _real_operand(other, "q * s: s", "*")
        if r is None:
            return NotImplemented
        return _wrap(self._q * r)

    def __rmul__(self, other: Any) -> Quaternion:
        r = _real_operand(other, "s * q: s", "*", reflected=True)
        if r is None:
            return NotImplemented
        return _wrap(self._q * r)

    def __truediv__(self, other: Any) -> Quaternion:
        """``q / s`` for a real number ``s`` (non-zero)."""
        if isinstance(other, Quaternion):
            raise OperandError(
                "Quaternion / Quaternion is ambiguous (the product does not commute): write "
                "p * q.inverse() or q.inverse() * p"
            )
        r = _real_operand(other, "q / s: s", "/")
        if r is None:
            return NotImplemented
        if r == 0:
            raise PosekitError("q / s: s is zero")
        return _wrap(self._q / r)

    def __rtruediv__(self, other: Any) -> Quaternion:
        """``s / q = s q⁻¹`` for a real number ``s`` (reals commute with every quaternion)."""
        r = _real_operand(other, "s / q: s", "/", reflected=True)
        if r is None:
            return NotImplemented
        return _wrap(self.inverse()._q * r)

    def __pow__(self, t: Any) -> Quaternion:
        """``q ** t = exp(t log q)`` for real ``t`` (number or array broadcasting against the batch); ``q ≠ 0``.

        For a unit quaternion of a rotation by θ, ``q ** t`` rotates about the same axis by ``t θ`` (of the
        sign that ``q`` has). ``q ** 2`` is ``q * q`` up to rounding; a negative real ``q`` has ``log q`` on the
        ``i`` axis, so ``Quaternion.real(-1) ** 0.5`` is ``i``. The exponent is always real (an array of them is a
        batch of exponents, never a quaternion); a Quaternion exponent raises :class:`~posekit.errors.OperandError`.
        """
        if isinstance(t, Quaternion):
            raise OperandError("Quaternion ** Quaternion: the exponent is a real number (or an array of them); "
                               "for exp(log(q) p) write (q.log() * p).exp()")
        r = _real_operand(t, "q ** t: t", "**", arrays=True)
        if r is None:
            return NotImplemented
        return _wrap(Q.power(self._q, r))

    def __matmul__(self, v: Any) -> Any:
        """``q @ v``: vectors ``v`` ``(..., 3)`` rotated by ``q``, :meth:`rotate` (as ``Pose @ points`` and
        ``to_matrix(q) @ v``). A Quaternion operand raises :class:`~posekit.errors.OperandError`: the product of
        quaternions is ``q * p``."""
        if isinstance(v, Quaternion):
            raise OperandError("Quaternion @ Quaternion: @ rotates vectors (q @ v = q.rotate(v)); the product of "
                               "two quaternions is q * p")
        if not isinstance(v, (np.ndarray, list, tuple)):
            return NotImplemented
        arr = np.asarray(v)
        if arr.dtype.kind not in "biuf" or arr.ndim == 0 or arr.shape[-1] != 3:
            raise OperandError(f"Quaternion @ {_kind(v)}: q @ v rotates vectors of shape (..., 3)"
                               + ("" if arr.dtype.kind in "biuf" else f" of real numbers, got dtype {arr.dtype}"))
        return Q.rotate(self._q, arr)

    def __rmatmul__(self, v: Any) -> Any:
        if not isinstance(v, (np.ndarray, list, tuple)):
            return NotImplemented
        raise OperandError(f"{_kind(v)} @ Quaternion: write q @ v (= q.rotate(v)) to rotate vectors v by q")

    # ------------------------------------------------------------------ comparison
    def __eq__(self, other: Any) -> Any:  # type: ignore[override]
        """Exact elementwise equality over the batch: a boolean array of the broadcast batch shape (``np.bool_``
        for one quaternion).

        ``other`` is a Quaternion; a real number ``s`` (the real quaternion ``[s, 0, 0, 0]``); or an array-like
        of shape ``(..., 4)`` of real numbers, read as quaternions ``[w, x, y, z]`` (``q == (1, 0, 0, 0)`` is
        ``q == Quaternion(1, 0, 0, 0)``). Anything else is not comparable: Python then gives False for ``==``
        (and True for ``!=``), never an array over the components.
        """
        if isinstance(other, Quaternion):
            b = other._q
        elif not _is_real_like(other):
            return NotImplemented
        elif np.ndim(other) == 0:  # a real number (NaN is equal to nothing)
            r = other[()] if isinstance(other, np.ndarray) else other
            return (self._q[..., 0] == r) & ~np.any(self._q[..., 1:] != 0, axis=-1)
        else:
            b = np.asarray(other)
            if b.shape[-1] != 4:
                return NotImplemented
        try:
            return np.all(self._q == b, axis=-1)
        except ValueError:
            raise _broadcast_error("q == other", self._q, b) from None

    def __ne__(self, other: Any) -> Any:  # type: ignore[override]
        eq = self.__eq__(other)
        return eq if eq is NotImplemented else ~eq

    # ------------------------------------------------------------------ algebra methods
    def conj(self) -> Quaternion:
        """The conjugate ``q* = [w, −x, −y, −z]``; ``(pq)* = q* p*``."""
        return _wrap(Q.conjugate(self._q))

    def __abs__(self) -> Any:
        """The norm ``|q| = sqrt(w² + x² + y² + z²)``, shape ``batch`` (a numpy scalar for one quaternion)."""
        return Q.norm(self._q)

    def normalized(self) -> Quaternion:
        """``q / |q|``, a unit quaternion; a zero ``q`` raises."""
        return _wrap(Q.normalize(self._q))

    def inverse(self) -> Quaternion:
        """``q⁻¹ = q* / |q|²`` (any non-zero ``q``; the conjugate for a unit one): ``q q⁻¹ = q⁻¹ q = 1``."""
        return _wrap(Q.inverse(self._q))

    def dot(self, other: Any) -> Any:
        """Four-dimensional dot product ``w_p w_q + x_p x_q + y_p y_q + z_p z_q``, shape ``batch``.

        ``dot / (|p| |q|)`` is the cosine of the angle between ``p`` and ``q`` as 4-vectors; for unit quaternions
        that angle is half the rotation angle between them (or π minus it): see :meth:`angle_to`.
        """
        return Q.dot(self._q, other)

    def exp(self) -> Quaternion:
        """``e^q = e^w (cos|v|, sin|v| v/|v|)`` for ``q = (w, v)``; ``exp(pure(θ/2 · axis))`` is the rotation by θ."""
        return _wrap(Q.exp(self._q))

    def log(self) -> Quaternion:
        """``log q = (ln|q|, atan2(|v|, w) v/|v|)``, the inverse of :meth:`exp` (``exp(log q) = q``); zero raises.

        The vector part has length in ``[0, π]``; a negative real ``q`` gets the ``i`` axis.
        """
        return _wrap(Q.log(self._q))

    def is_unit(self, tol: float | None = None) -> Any:
        """``| |q| − 1 | ≤ tol`` elementwise (default 1e-12, or 1e-6 for float32), shape ``batch``."""
        t = _default_tol(self._q.dtype) if tol is None else as_real(tol, "tol", non_negative=True)
        return np.abs(Q.norm(self._q) - 1) <= t

    def is_pure(self, tol: float | None = None) -> Any:
        """``|w| ≤ tol · |q|`` elementwise (default 1e-12, or 1e-6 for float32), shape ``batch``.

        Relative to the norm, so that rounding residue such as the real part of ``q p q⁻¹`` (about 1e-16
        of ``|p|``) does not count; ``tol=0`` asks for an exactly zero real part.
        """
        t = _default_tol(self._q.dtype) if tol is None else as_real(tol, "tol", non_negative=True)
        return np.abs(self._q[..., 0]) <= t * Q.norm(self._q)

    # ------------------------------------------------------------------ rotations (with q / |q|)
    def rotate(self, v: Any) -> Any:
        """Rotate vectors ``v`` ``(..., 3)``: the vector part of ``q ⊗ [0, v] ⊗ q⁻¹`` (= ``to_matrix() @ v``).

        For a :class:`Quaternion` ``p`` this returns the Quaternion ``q ⊗ p ⊗ q⁻¹``: real part unchanged, vector
        part rotated. Uses ``q / |q|`` (the norm cancels in ``q p q⁻¹``); a zero ``q`` raises.
        """
        if isinstance(v, Quaternion):
            p = v._q
            try:
                batch = np.broadcast_shapes(self.shape, v.shape)
            except ValueError:
                raise _broadcast_error("q.rotate(p)", self._q, p) from None
            vec = Q.rotate(self._q, p[..., 1:])
            out = np.empty(batch + (4,), dtype=vec.dtype)
            out[..., 0] = p[..., 0]
            out[..., 1:] = vec
            return _wrap(out)
        return Q.rotate(self._q, v)

    def angle(self, degrees: bool = False) -> Any:
        """Angle θ of the rotation, in ``[0, π]`` (radians unless ``degrees``), shape ``batch``.

        ``2 atan2(|v|, |w|)`` of ``q / |q|``: for ``q = [cos(φ/2), sin(φ/2) n]`` with ``φ ∈ [0, 2π]`` it is
        ``φ`` folded to ``min(φ, 2π − φ)``, so ``q`` and ``−q`` have the same angle.
        """
        a = Q.angle(self._q)
        return np.rad2deg(a) if degrees else a

    def angle_to(self, other: Any, degrees: bool = False) -> Any:
        """Angle of the rotation that takes ``self`` to ``other``, in ``[0, π]``: ``(q⁻¹ p).angle()``.

        The geodesic distance between the two rotations (:func:`posekit.quat.angle_between`), insensitive to the
        sign and norm of either. With ``β`` the angle between them as 4-vectors (``cos β = p·q / (|p| |q|)``)
        it is ``2 min(β, π − β)``.
        """
        a = Q.angle_between(self._q, other)
        return np.rad2deg(a) if degrees else a

    def axis(self) -> np.ndarray:
        """Unit rotation axis ``(..., 3)`` going with :meth:`angle` (so ``q`` and ``−q`` share it); ``[1, 0, 0]``
        for the identity."""
        return Q.to_axis_angle(self._q)[0]

    def to_axis_angle(self, degrees: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """``(axis (..., 3), angle (...))`` with the angle in ``[0, π]``, see :func:`posekit.quat.to_axis_angle`."""
        return Q.to_axis_angle(self._q, degrees=degrees)

    def to_matrix(self) -> np.ndarray:
        """Rotation matrices ``(..., 3, 3)`` of ``q / |q|``."""
        return Q.to_matrix(self._q)

    def to_rotvec(self) -> np.ndarray:
        """Rotation vectors ``θ · axis`` ``(..., 3)``, ``θ ∈ [0, π]`` (OpenCV's ``rvec``)."""
        return Q.to_rotvec(self._q)

    def to_euler(self, seq: str, degrees: bool = False) -> np.ndarray:
        """Euler angles ``(..., 3)`` for ``seq`` (lowercase extrinsic, uppercase intrinsic), see
        :func:`posekit.quat.to_euler`."""
        return Q.to_euler(self._q, seq, degrees=degrees)

    def to_xyzw(self) -> np.ndarray:
        """Scalar-last ``[x, y, z, w]`` array ``(..., 4)`` (TUM, ROS, scipy)."""
        return Q.to_xyzw(self._q)

    def canonical(self) -> Quaternion:
        """The sign representative with ``w > 0`` (ties: first non-zero of x, y, z positive); same rotation."""
        return _wrap(Q.canonical(self._q))

    def slerp(self, other: Any, t: Any) -> Quaternion:
        """Spherical linear interpolation from ``self`` (``t = 0``) to ``other`` (``t = 1``) along the shorter arc.

        Unit quaternions of the broadcast of the batch shapes and ``t`` (:func:`posekit.interp.slerp`): constant
        angular speed, ``self.slerp(p, t).angle_to(self) == t · self.angle_to(p)``.
        """
        from .interp import slerp

        return _wrap(slerp(self._q, np.asarray(other) if isinstance(other, Quaternion) else other, t))

    # ------------------------------------------------------------------ printing
    def __repr__(self) -> str:
        """``1 + 4i + 4j - 4k`` for one quaternion; ``Quaternion([[w, x, y, z], ...])`` for a batch."""
        if self._q.ndim == 1:
            return _format_scalar(self._q)
        body = np.array2string(self._q, separator=", ", prefix="Quaternion(", precision=_REPR_DIGITS)
        return f"Quaternion({body})"


_set_q = Quaternion.__dict__["_q"].__set__  # the slot's own setter (Quaternion.__setattr__ refuses)

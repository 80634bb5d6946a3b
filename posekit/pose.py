"""Rigid transforms as a unit quaternion plus a translation, batched.

A :class:`Pose` named ``b_from_a`` maps points from frame ``a`` into frame ``b``:
``p_b = rotate(quat, p_a) + translation``. Composition reads right to left, like the names:
``a_from_b @ b_from_c == a_from_c``. Name variables by direction (``cam_from_world``, ``world_from_cam``);
for ``world_from_cam`` the translation is the camera centre in the world.

Conversions at the edges: 4x4 / 3x4 matrices, OpenCV ``(rvec, tvec)`` (which ``cv2.solvePnP`` returns as
``cam_from_world``), ``pycolmap.Rigid3d`` / ``pycolmap.Rotation3d`` (which store ``[x, y, z, w]``) and kornia
(``kornia.geometry.liegroup.Se3``, ``[w, x, y, z]``).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from . import quat as Q
from ._checks import as_float_array, as_matrices, as_quat, as_vectors, float_dtype
from .errors import PosekitError

__all__ = ["Pose"]


class Pose:
    """A batch of rigid transforms ``b_from_a``: ``p_b = R p_a + t``.

    Attributes:
        quat: unit quaternions ``[w, x, y, z]`` of the rotation, shape ``batch + (4,)``.
        translation: translations ``t`` in the target frame's units, shape ``batch + (3,)``.

    The quaternion is normalised on construction (a zero or non-finite one raises) and kept with the sign
    given; :meth:`canonical` returns the ``w ≥ 0`` representative.
    """

    __slots__ = ("quat", "translation")
    __array_priority__ = 1000  # so that ndarray @ Pose is not attempted by numpy

    def __init__(self, quat: Any = None, translation: Any = None):
        q = Q.identity() if quat is None else Q.normalize(as_quat(quat, "quat"))
        t = np.zeros(3) if translation is None else as_vectors(translation, "translation")
        try:
            batch = np.broadcast_shapes(q.shape[:-1], t.shape[:-1])
        except ValueError:
            raise PosekitError(
                f"quat and translation: batch shapes {q.shape[:-1]} and {t.shape[:-1]} do not broadcast"
            ) from None
        dtype = float_dtype(q, t)
        self.quat = np.ascontiguousarray(np.broadcast_to(q, batch + (4,)), dtype=dtype)
        self.translation = np.ascontiguousarray(np.broadcast_to(t, batch + (3,)), dtype=dtype)

    # ------------------------------------------------------------------ construction
    @classmethod
    def identity(cls, shape: int | tuple[int, ...] = ()) -> Pose:
        """Identity transforms of batch shape ``shape``."""
        shape = (shape,) if isinstance(shape, int) else tuple(shape)
        return cls(Q.identity(shape), np.zeros(shape + (3,)))

    @classmethod
    def from_matrix(cls, T: Any, orthonormal_tol: float = 1e-3) -> Pose:
        """From homogeneous ``(..., 4, 4)`` or ``(..., 3, 4)`` matrices ``[R | t]``.

        A 4x4 matrix's last row must be ``[0, 0, 0, 1]``; ``R`` is checked as in :func:`posekit.quat.from_matrix`.
        """
        arr = as_float_array(T, "T")
        if arr.ndim >= 2 and arr.shape[-2:] == (4, 4):
            arr = as_matrices(arr, "T", (4, 4))
            last = arr[..., 3, :]
            if not np.allclose(last, [0.0, 0.0, 0.0, 1.0], atol=1e-9):
                raise PosekitError(f"T: last row of a 4x4 pose must be [0, 0, 0, 1], got e.g. {last.reshape(-1, 4)[0]}")
        else:
            arr = as_matrices(arr, "T", (3, 4))
        return cls(Q.from_matrix(arr[..., :3, :3], orthonormal_tol=orthonormal_tol), arr[..., :3, 3])

    @classmethod
    def from_rvec_tvec(cls, rvec: Any, tvec: Any) -> Pose:
        """From OpenCV's rotation vector and translation (``(..., 3)`` or ``(..., 3, 1)``).

        ``cv2.solvePnP`` returns ``cam_from_world`` in this form.
        """
        r = as_float_array(rvec, "rvec")
        t = as_float_array(tvec, "tvec")
        if r.ndim >= 2 and r.shape[-2:] == (3, 1):
            r = r[..., 0]
        if t.ndim >= 2 and t.shape[-2:] == (3, 1):
            t = t[..., 0]
        return cls(Q.from_rotvec(as_vectors(r, "rvec")), as_vectors(t, "tvec"))

    @classmethod
    def from_pycolmap(cls, rigid: Any) -> Pose:
        """From a ``pycolmap.Rigid3d`` or ``pycolmap.Rotation3d`` (or a sequence of them, giving shape ``(N,)``)."""
        items = list(rigid) if isinstance(rigid, (list, tuple)) else [rigid]
        quats, trans = [], []
        for k, r in enumerate(items):
            if hasattr(r, "rotation") and hasattr(r, "translation"):
                quats.append(np.asarray(r.rotation.quat, dtype=np.float64))
                trans.append(np.asarray(r.translation, dtype=np.float64).reshape(3))
            elif hasattr(r, "quat"):
                quats.append(np.asarray(r.quat, dtype=np.float64))
                trans.append(np.zeros(3))
            else:
                raise PosekitError(f"rigid[{k}]: expected pycolmap.Rigid3d or Rotation3d, got {type(r).__name__}")
        q = Q.from_xyzw(np.stack(quats))
        pose = cls(q, np.stack(trans))
        return pose if isinstance(rigid, (list, tuple)) else pose[0]

    @classmethod
    def from_kornia(cls, se3: Any) -> Pose:
        """From a ``kornia.geometry.liegroup.Se3`` (batched or not) or a ``(..., 4, 4)`` torch tensor."""
        if hasattr(se3, "so3") and hasattr(se3, "t"):
            q = se3.so3.q.data.detach().cpu().numpy()
            t = se3.t.detach().cpu().numpy()
            return cls(q, t)
        if hasattr(se3, "detach"):
            return cls.from_matrix(se3.detach().cpu().numpy())
        raise PosekitError(f"se3: expected kornia Se3 or a torch tensor, got {type(se3).__name__}")

    @classmethod
    def stack(cls, poses: Iterable[Pose], axis: int = 0) -> Pose:
        """Stack poses of equal batch shape along a new axis."""
        plist = list(poses)
        if not plist:
            raise PosekitError("poses: cannot stack an empty sequence")
        return cls(np.stack([p.quat for p in plist], axis), np.stack([p.translation for p in plist], axis))

    # ------------------------------------------------------------------ views
    @property
    def shape(self) -> tuple[int, ...]:
        """Batch shape (without the trailing 4 / 3)."""
        return self.quat.shape[:-1]

    def __len__(self) -> int:
        if not self.shape:
            raise TypeError("len() of an unbatched Pose")
        return self.shape[0]

    def __getitem__(self, index: Any) -> Pose:
        out = object.__new__(Pose)
        out.quat = self.quat[index]
        out.translation = self.translation[index]
        if out.quat.ndim < 1 or out.quat.shape[-1] != 4:
            raise IndexError("Pose index must select along the batch dimensions only")
        return out

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]

    @property
    def rotation_matrix(self) -> np.ndarray:
        """Rotation matrices ``R``, ``batch + (3, 3)``."""
        return Q.to_matrix(self.quat)

    def canonical(self) -> Pose:
        """Same transforms with quaternions in the ``w ≥ 0`` hemisphere."""
        return Pose(Q.canonical(self.quat), self.translation)

    # ------------------------------------------------------------------ algebra
    def inverse(self) -> Pose:
        """``a_from_b`` from ``b_from_a``: rotation ``q*``, translation ``−R* t``."""
        qi = Q.conjugate(self.quat)
        return Pose(qi, -Q.rotate(qi, self.translation))

    def __matmul__(self, other: Any) -> Any:
        """``a_from_b @ b_from_c -> a_from_c``; ``pose @ points`` is :meth:`apply`."""
        if isinstance(other, Pose):
            q = Q.multiply(self.quat, other.quat)
            t = Q.rotate(self.quat, other.translation) + self.translation
            return Pose(q, t)
        return self.apply(other)

    def apply(self, points: Any) -> np.ndarray:
        """Map points ``(..., 3)`` from the source frame to the target frame: ``R p + t``."""
        p = as_vectors(points, "points")
        return Q.rotate(self.quat, p) + self.translation

    def compose(self, other: Pose) -> Pose:
        """Same as ``self @ other``."""
        return self @ other

    # ------------------------------------------------------------------ export
    def to_matrix(self) -> np.ndarray:
        """Homogeneous matrices ``batch + (4, 4)``."""
        T = np.zeros(self.shape + (4, 4), dtype=self.quat.dtype)
        T[..., :3, :3] = self.rotation_matrix
        T[..., :3, 3] = self.translation
        T[..., 3, 3] = 1
        return T

    def to_matrix3x4(self) -> np.ndarray:
        """``[R | t]`` matrices ``batch + (3, 4)``."""
        return self.to_matrix()[..., :3, :]

    def to_rvec_tvec(self) -> tuple[np.ndarray, np.ndarray]:
        """OpenCV ``(rvec, tvec)``, each ``batch + (3,)`` (rotation vector with angle in ``[0, π]``)."""
        return Q.to_rotvec(self.quat), self.translation.copy()

    def to_pycolmap(self) -> Any:
        """``pycolmap.Rigid3d`` (a list of them for a batch of shape ``(N,)``)."""
        import pycolmap

        def one(q: np.ndarray, t: np.ndarray) -> Any:
            rot = pycolmap.Rotation3d(np.asarray(Q.to_xyzw(q), dtype=np.float64))
            return pycolmap.Rigid3d(rot, np.asarray(t, dtype=np.float64))

        if self.shape == ():
            return one(self.quat, self.translation)
        if len(self.shape) != 1:
            raise PosekitError(f"to_pycolmap: needs a pose or a 1-D batch, got batch shape {self.shape}")
        return [one(q, t) for q, t in zip(self.quat, self.translation, strict=True)]

    def to_kornia(self) -> Any:
        """``kornia.geometry.liegroup.Se3`` holding float64 tensors (batched when this pose is ``(N,)``)."""
        import torch
        from kornia.geometry.liegroup import Se3, So3
        from kornia.geometry.quaternion import Quaternion

        q = torch.tensor(self.quat, dtype=torch.float64)
        t = torch.tensor(self.translation, dtype=torch.float64)
        return Se3(So3(Quaternion(q)), t)

    # ------------------------------------------------------------------ misc
    def allclose(self, other: Pose, atol: float = 1e-9) -> bool:
        """Same rotations (up to quaternion sign) and translations within ``atol``."""
        return bool(
            np.all(Q.angle_between(self.quat, other.quat) <= atol)
            and np.allclose(self.translation, other.translation, atol=atol, rtol=0)
        )

    def __repr__(self) -> str:
        if self.shape == ():
            q = np.array2string(self.quat, precision=6, separator=", ")
            t = np.array2string(self.translation, precision=6, separator=", ")
            return f"Pose(quat_wxyz={q}, translation={t})"
        return f"Pose(batch shape {self.shape}, dtype {self.quat.dtype})"


def concatenate(poses: Sequence[Pose], axis: int = 0) -> Pose:
    """Concatenate pose batches along an existing axis."""
    return Pose(np.concatenate([p.quat for p in poses], axis), np.concatenate([p.translation for p in poses], axis))

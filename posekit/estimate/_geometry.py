"""Small geometric helpers of the estimators: the SO(3) left Jacobian, covariance conversion, rotation errors."""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import quat as Q
from ..errors import PosekitError
from ..sync import match_frames
from ..trajectory import Trajectory

__all__ = [
    "skew",
    "left_jacobian",
    "world_from_cam_covariance",
    "rotation_errors",
    "best_rotation_alignment",
    "normalised_errors",
]


def skew(v: Any) -> np.ndarray:
    """``[v]×`` for ``v`` of shape ``(..., 3)``: ``skew(v) @ w == cross(v, w)``."""
    v = np.asarray(v, dtype=np.float64)
    z = np.zeros(v.shape[:-1])
    return np.stack(
        [
            np.stack([z, -v[..., 2], v[..., 1]], -1),
            np.stack([v[..., 2], z, -v[..., 0]], -1),
            np.stack([-v[..., 1], v[..., 0], z], -1),
        ],
        -2,
    )


def _skew3(v: np.ndarray) -> np.ndarray:
    """``skew`` of one 3-vector, without the batch machinery (the estimators call it once a frame)."""
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def left_jacobian(rvec: Any) -> np.ndarray:
    """Left Jacobian of SO(3) at rotation vector ``r`` (3,): ``exp(r + δ) ≈ exp(J_l(r) δ) exp(r)``.

    ``J_l = I + (1 − cos θ)/θ² [r]× + (θ − sin θ)/θ³ [r]×²`` (series near ``θ = 0``).
    """
    r = np.asarray(rvec, dtype=np.float64).reshape(3)
    th = float(np.linalg.norm(r))
    S = _skew3(r)
    if th < 1e-6:
        return np.eye(3) + 0.5 * S + S @ S / 6.0
    return np.eye(3) + (1 - np.cos(th)) / th**2 * S + (th - np.sin(th)) / th**3 * (S @ S)


def world_from_cam_covariance(cov_rvec_tvec: Any, rvec: Any, tvec: Any) -> np.ndarray:
    """Convert a ``(6, 6)`` covariance of OpenCV's ``cam_from_world`` ``[rvec, tvec]`` into posekit's convention.

    posekit (see :mod:`posekit.trajectory`): ``[δθ, δc]`` with ``R_wc_true = exp(δθ) R_wc`` (world frame, radians)
    and ``c_true = c + δc`` (camera centre, metres). With ``R = R_cw = exp(rvec)``, ``φ = J_l(rvec) δrvec`` (so
    ``R_true = exp(φ) R``) and ``c = −Rᵀ t``, to first order
    ``δθ = −Rᵀ J_l δrvec`` and ``δc = −Rᵀ δt − Rᵀ [t]× J_l δrvec``, i.e. ``Σ = G Σ_rt Gᵀ`` with
    ``G = [[−Rᵀ J_l, 0], [−Rᵀ [t]× J_l, −Rᵀ]]``.
    """
    import cv2

    r = np.asarray(rvec, dtype=np.float64).reshape(3)
    t = np.asarray(tvec, dtype=np.float64).reshape(3)
    R, _ = cv2.Rodrigues(r)
    Jl = left_jacobian(r)
    G = np.zeros((6, 6))
    G[:3, :3] = -R.T @ Jl
    G[3:, :3] = -R.T @ _skew3(t) @ Jl
    G[3:, 3:] = -R.T
    C = G @ np.asarray(cov_rvec_tvec, dtype=np.float64) @ G.T
    return 0.5 * (C + C.T)


def best_rotation_alignment(q_est: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    """The rotation ``A`` (quaternion) minimising ``Σ ‖A R_est,i − R_ref,i‖²_F`` (chordal L2):
    ``A = proj_SO3(Σ R_ref,i R_est,iᵀ)`` by SVD (Hartley et al. 2013)."""
    M = np.einsum("nij,nkj->ik", Q.to_matrix(q_ref), Q.to_matrix(q_est))
    U, _, Vt = np.linalg.svd(M)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return Q.from_matrix(U @ D @ Vt)


def rotation_errors(
    estimated: Trajectory, reference: Trajectory, *, align: bool = False, degrees: bool = True
) -> np.ndarray:
    """Angle between estimated and reference ``world_from_cam`` rotations per matched frame.

    Frames are matched by name when both trajectories have names, else by timestamp (within 1 µs).
    ``align=True`` first applies the best global rotation ``A`` (see :func:`best_rotation_alignment`) to the
    estimate, ``R_est ← A R_est`` (for estimates whose world frame is arbitrary, e.g. the first camera).
    """
    ia, ib = match_frames(estimated, reference)
    if ia.size == 0:
        raise PosekitError("rotation_errors: no frames in common between the estimate and the reference")
    qe = estimated.quats[ia]
    qr = reference.quats[ib]
    if align:
        qe = Q.multiply(best_rotation_alignment(qe, qr), qe)
    ang = Q.angle_between(qe, qr)
    return np.degrees(ang) if degrees else ang


def normalised_errors(estimated: Trajectory, reference: Trajectory) -> np.ndarray:
    """Per-frame normalised estimation error squared ``eᵀ Σ⁻¹ e / 6`` with ``e = [δθ, δc]`` the error in
    posekit's covariance convention (``R_ref = exp(δθ) R_est``, ``c_ref = c_est + δc``); about 1 on average for a
    consistent covariance."""
    if estimated.covariance is None:
        raise PosekitError("normalised_errors: the estimate has no covariance")
    ia, ib = match_frames(estimated, reference)
    dq = Q.multiply(reference.quats[ib], Q.conjugate(estimated.quats[ia]))
    e = np.concatenate([Q.to_rotvec(dq), reference.positions[ib] - estimated.positions[ia]], axis=-1)
    cov = estimated.covariance[ia]
    return np.einsum("ni,ni->n", e, np.linalg.solve(cov, e[..., None])[..., 0]) / 6.0

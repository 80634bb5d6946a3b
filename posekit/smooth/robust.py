"""Robust weights, residual scales and frame information of :mod:`posekit.smooth` (internal).

The joint residual of a frame is ``z = sqrt((s_rot/σ_rot)² + (s_pos/σ_pos)²)``: ``s`` the Mahalanobis residual
norms (rotation vector, position) under the frame's information, ``σ`` the robust scales (:func:`scale`), and ``z``
divided down where the neighbouring frames' residuals are large too (:func:`contrast`). :func:`robust_weights`
turns ``z`` into IRLS weights. The window and SQUAD methods average with their own weights (:func:`avg_weights`,
:func:`robust_point_mean`).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import PosekitError
from ..trajectory import Trajectory
from . import _kernels as K
from .result import Noise

__all__ = [
    "information", "scalar_information", "check_covariance", "unobserved_axes", "mahalanobis", "scale", "contrast",
    "robust_weights", "joint_z", "noise", "difference_noise", "weighted_median", "robust_point_mean", "avg_weights",
    "OUTLIER_Z",
]

CHI3_MEDIAN = 1.5382  # median of a chi distribution with 3 degrees of freedom
HUBER_K = 3.5
TUKEY_C = 9.0
CAUCHY_C = 4.0
OUTLIER_Z = 9.0  # frames whose joint residual z exceeds this are reported as outliers
LOCAL_HALF = 12  # the local scale is a running median over ±12 valid frames ...
LOCAL_STRIDE = 5  # ... evaluated every 5 frames
CONTRAST_HALF = 3
Z_TYPICAL = 2.5  # about the median of a chi with 6 degrees of freedom (2.31)


def _unit(info: np.ndarray, valid: np.ndarray) -> float:
    """The power of 4 nearest the mean of ``info`` over the ``valid`` frames. Dividing by it rescales the
    information to about 1 exactly (a power of 4 is exact, and so is its root), so that information from
    covariances of 1e-300 to 1e300 neither overflows nor underflows when the normal equations square it."""
    mean = float(np.mean(info[valid])) if valid.any() else 1.0
    if not (np.isfinite(mean) and mean > 0):
        return 1.0
    return 4.0 ** round(math.log(mean, 4))


PSD_RTOL = 1e-12  # eigenvalues within this share of a block's largest are rounding: zero, an unobserved direction
SYM_RTOL = 1e-8  # a covariance whose C - Cᵀ exceeds this share of its largest entry is not symmetric


def check_covariance(cov: np.ndarray) -> None:
    """Refuse a covariance ``(N, 6, 6)`` that is not symmetric (beyond :data:`SYM_RTOL` of its largest entry),
    naming the first such frame. (Non-finite values are refused where the trajectory is made.)"""
    with np.errstate(over="ignore", invalid="ignore"):
        top = np.abs(cov).max(axis=(1, 2))
        asym = np.abs(cov - np.swapaxes(cov, 1, 2)).max(axis=(1, 2))
    bad = np.flatnonzero(~(asym <= SYM_RTOL * top))
    if bad.size:
        i = int(bad[0])
        raise PosekitError(f"trajectory.covariance: frame {i} is not symmetric (largest |C - Cᵀ| {asym[i]:.3g}, "
                           f"entries up to {top[i]:.3g})")


def unobserved_axes(cov: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """``(6,)`` booleans: the axes of ``[δθ, δc]`` whose variance is zero (to :data:`PSD_RTOL` of the largest in
    its block) in every ``valid`` frame of the covariance ``(N, 6, 6)``: axes the sensor does not observe (a 2D
    localiser's z, roll and pitch)."""
    d = np.diagonal(cov, axis1=1, axis2=2)[valid]
    if len(d) == 0:
        return np.zeros(6, dtype=bool)
    top = np.concatenate([np.repeat(np.abs(d[:, :3]).max(axis=1, keepdims=True), 3, axis=1),
                          np.repeat(np.abs(d[:, 3:]).max(axis=1, keepdims=True), 3, axis=1)], axis=1)
    return np.asarray((np.abs(d) <= PSD_RTOL * top).all(axis=0))


def information(trajectory: Trajectory, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray, tuple[float, float]]:
    """Per-frame information matrices ``(N, 3, 3)`` for rotation and position (times ``weights`` ``(N,)``):
    ``weights · I``, or with a covariance ``weights · r / tr(Σ_block) · I``, the inverse mean variance of the
    block's ``r`` observed directions (its eigenvalues above :data:`PSD_RTOL` of the largest; ``r = 3`` for a
    positive definite block).

    A positive *semi*-definite block is read as "not observed" along its null directions (a 2D localiser's zero
    rows and columns for z, roll and pitch): they add nothing to the frame's weight, where a zero variance read as
    "exact" would pin the frame. The information stays isotropic per block (the shape of a block is not used), so
    an unobserved axis cannot get zero information of its own; a frame whose block is all zero gets none in that
    channel. Refused with :class:`~posekit.errors.PosekitError` naming the frame: a covariance that is not
    symmetric (:func:`check_covariance`), a block with a negative eigenvalue beyond rounding (not positive
    semi-definite), one too small to invert; and a channel with no observed direction in any frame.

    Each is divided by its unit (:func:`_unit`, a power of 4, 1 for weights without a covariance), returned third
    as ``(rotation, position)``: the information is the matrices times the unit."""
    n = len(trajectory)
    cov = trajectory.covariance
    valid = weights > 0
    if cov is None:
        eye = np.broadcast_to(np.eye(3), (n, 3, 3))
        wr = weights[:, None, None] * eye
        return np.ascontiguousarray(wr), np.ascontiguousarray(wr), (1.0, 1.0)
    check_covariance(cov)
    out = []
    units = []
    for part, sl in (("rotation", slice(0, 3)), ("position", slice(3, 6))):
        block = cov[:, sl, sl]
        block = 0.5 * (block + np.swapaxes(block, 1, 2))
        ev = np.linalg.eigvalsh(block)
        tol = PSD_RTOL * np.abs(ev).max(axis=1)
        bad = np.flatnonzero(~(ev[:, 0] >= -tol))
        if bad.size:
            i = int(bad[0])
            raise PosekitError(
                f"trajectory.covariance: the {part} block of frame {i} is not positive semi-definite "
                f"(smallest eigenvalue {ev[i, 0]:.3g}, largest {ev[i, -1]:.3g})"
            )
        rank = (ev > tol[:, None]).sum(axis=1)
        if not (rank[valid] > 0).any():
            raise PosekitError(
                f"trajectory.covariance: the {part} block is zero in every frame (no {part} observed), so there is "
                f"nothing to weigh the {part} by; smooth without the covariance (posekit smooth --covariance ignore)"
            )
        # isotropic: the frame's information is 1 / (mean variance per observed axis). The shapes of the marginal
        # blocks of a PnP covariance are unreliable (rotation and position errors there are correlated at |ρ| ≈ 0.99,
        # so a marginal block is nearly singular); the per-frame magnitudes are what tells good frames from bad.
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            info = np.where(rank > 0, rank / np.trace(block, axis1=1, axis2=2), 0.0)
        if not np.all(np.isfinite(info)):  # a variance below about 1e-308 per axis
            i = int(np.flatnonzero(~np.isfinite(info))[0])
            raise PosekitError(
                f"trajectory.covariance: the {part} block of frame {i} is too small to invert "
                f"(trace {float(np.trace(block[i])):.3g})"
            )
        unit = _unit(info, valid)
        units.append(unit)
        out.append(np.ascontiguousarray(np.eye(3) * ((info * weights) / unit)[:, None, None]))
    return out[0], out[1], (units[0], units[1])


def scalar_information(traj: Trajectory, base_w: np.ndarray) -> tuple[np.ndarray, np.ndarray, tuple[float, float]]:
    """Per-frame scalar weights ``(N,)`` for rotation and position, ``weights / (mean variance per axis)``, in the
    units of :func:`information` (returned third)."""
    if traj.covariance is None:
        return base_w, base_w, (1.0, 1.0)
    Wr, Wp, unit = information(traj, base_w)  # validates the blocks
    return np.trace(Wr, axis1=1, axis2=2) / 3, np.trace(Wp, axis1=1, axis2=2) / 3, unit


def mahalanobis(d: np.ndarray, W0: np.ndarray) -> np.ndarray:
    """``sqrt(dᵢᵀ Wᵢ dᵢ)`` ``(N,)`` of residuals ``d`` ``(N, 3)`` under information ``W0`` ``(N, 3, 3)``."""
    return np.sqrt(np.maximum(np.einsum("ni,nij,nj->n", d, W0, d), 0.0))


def scale(s: np.ndarray, valid: np.ndarray, floor: float) -> tuple[float, np.ndarray]:
    """Global robust scale ``max(median(s) / 1.538, floor)`` of the residual norms ``s`` ``(N,)`` of the ``valid``
    frames, and the local one ``(N,)`` (running median over ±12 valid frames, never below the global)."""
    sv = np.ascontiguousarray(s[valid])
    glob = max(float(np.median(sv)) / CHI3_MEDIAN, floor)
    loc = np.empty_like(sv)
    K.running_median(sv, LOCAL_HALF, LOCAL_STRIDE, loc)
    full = np.full(s.shape, glob)
    full[valid] = np.maximum(loc / CHI3_MEDIAN, glob)
    return glob, full


def contrast(z: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Scale joint residuals ``z`` ``(N,)`` down where their close neighbours (±3 valid frames) are large too
    (by ``min(1, 2.5 / median of the neighbours)``); 0 for frames that are not ``valid``.

    An outlier is a frame that disagrees with its neighbours; a run of large residuals (the bias of a strong
    fit where the path turns, or at its ends) is the curve's doing, and rejecting it would feed on itself.
    """
    out = np.zeros_like(z)
    zv = np.ascontiguousarray(z[valid])
    nb = np.empty_like(zv)
    K.running_median(zv, CONTRAST_HALF, 1, nb)
    out[valid] = zv * np.minimum(1.0, Z_TYPICAL / np.maximum(nb, 1e-300))
    return out


def robust_weights(z: np.ndarray, loss: str) -> np.ndarray:
    """IRLS weights of joint residuals ``z``: Huber ``min(1, 3.5/z)``, Cauchy ``1/(1 + (z/4)²)``, Tukey
    ``(1 − (z/9)²)²`` for ``z < 9`` (else 0), or 1 (``l2``)."""
    if loss == "l2":
        return np.ones_like(z)
    if loss == "huber":
        return np.minimum(1.0, HUBER_K / np.maximum(z, 1e-300))
    with np.errstate(over="ignore"):  # z of 1e200 and more: the square is inf and the weight is exactly 0
        if loss == "cauchy":
            return 1.0 / (1.0 + (z / CAUCHY_C) ** 2)
        u = np.maximum(1.0 - (z / TUKEY_C) ** 2, 0.0)  # 0 beyond the cut (no square of a huge negative)
    return u * u


def joint_z(X: np.ndarray, x: np.ndarray, q: np.ndarray, p: np.ndarray, wr: np.ndarray, wp: np.ndarray,
            valid: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Joint residuals ``z`` ``(N,)`` of data ``q`` ``(N, 4)``, ``p`` ``(N, 3)`` about the path ``X``, ``x`` with
    scalar information ``wr``, ``wp`` ``(N,)``, and the global robust scales (rotation, position) without floors."""
    d = np.empty((len(q), 3))
    K.data_residuals(np.ascontiguousarray(X), np.ascontiguousarray(q), d)
    s_r = np.empty(len(q))
    K.row_norms(d, s_r)
    s_r *= np.sqrt(wr)
    s_p = np.empty(len(q))
    K.distances(np.ascontiguousarray(p, dtype=np.float64), np.ascontiguousarray(x, dtype=np.float64), s_p)
    s_p *= np.sqrt(wp)
    sig_r, loc_r = scale(s_r, valid, 1e-12)
    sig_p, loc_p = scale(s_p, valid, 1e-12)
    return contrast(np.sqrt((s_r / loc_r) ** 2 + (s_p / loc_p) ** 2), valid), sig_r, sig_p


def noise(sig_r: float, sig_p: float, wr: np.ndarray, wp: np.ndarray, valid: np.ndarray,
          unit: tuple[float, float] | None) -> Noise:
    """The robust residual scales ``sig_*`` (residuals whitened by each frame's information) in data units:
    divided by the root of the mean per-axis information ``wr`` / ``wp`` ``(N,)`` (rotation, position) of the
    data frames (``valid``), so radians and position units whatever the weights; with a covariance, ``sig_*``
    themselves are how many times the covariance's standard deviation the residuals are: ``unit`` is the unit of
    ``wr`` / ``wp`` (:func:`information`) with a covariance, ``None`` without one."""
    info = (float(np.mean(wr[valid])), float(np.mean(wp[valid])))
    return Noise(sig_r / math.sqrt(info[0]), sig_p / math.sqrt(info[1]),
                 None if unit is None else (float(sig_r * math.sqrt(unit[0])), float(sig_p * math.sqrt(unit[1]))))


def difference_noise(q: np.ndarray, p: np.ndarray, valid: np.ndarray) -> tuple[float, float]:
    """The data's own per-axis noise level (rotation radians, position units) from frame-to-frame differences of the
    ``valid`` frames of ``q`` ``(N, 4)`` (unit, float64) and ``p`` ``(N, 3)``, whatever the smoother did.

    White noise of ``σ`` per axis gives second differences ``n_{k+1} − 2 n_k + n_{k−1}`` of ``6 σ²`` per axis,
    so ``σ ≈ median |Δ² x| / (√6 · 1.538)`` (the median of a χ with 3 degrees of freedom; the median ignores the
    odd outlier frame). Smooth motion adds its second difference (acceleration × spacing²), small at video rates.
    ``nan`` for fewer than 3 valid frames.
    """
    vi = np.flatnonzero(valid)
    if len(vi) < 3:
        return math.nan, math.nan
    qv = np.ascontiguousarray(q[vi])
    steps = np.empty((len(vi) - 1, 3))
    K.data_residuals(np.ascontiguousarray(qv[:-1]), np.ascontiguousarray(qv[1:]), steps)
    d2r = np.linalg.norm(np.diff(steps, axis=0), axis=1)
    d2p = np.linalg.norm(np.diff(p[vi], n=2, axis=0), axis=1)
    c = math.sqrt(6.0) * CHI3_MEDIAN
    return float(np.median(d2r)) / c, float(np.median(d2p)) / c


def weighted_median(x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted median along the last axis of ``x`` ``(G, M)`` with weights ``w`` ``(G, M)`` (zero weights drop)."""
    order = np.argsort(np.where(w > 0, x, np.inf), axis=1)
    xs = np.take_along_axis(x, order, axis=1)
    cw = np.cumsum(np.take_along_axis(w, order, axis=1), axis=1)
    k = np.argmax(cw >= 0.5 * cw[:, -1:], axis=1)
    return np.take_along_axis(xs, k[:, None], axis=1)[:, 0]


def avg_weights(r: np.ndarray, loss: str) -> np.ndarray:
    """Robust IRLS weights of normalised residuals ``r`` of the window averages (``huber``: ``min(1, 1/r)``;
    ``cauchy``: ``1/(1 + r²)``)."""
    if loss == "huber":
        return np.minimum(1.0, 1.0 / np.maximum(r, 1e-300))
    return 1.0 / (1.0 + r * r)


def robust_point_mean(pts: np.ndarray, w: np.ndarray, loss: str, iters: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Weighted robust mean of ``pts`` ``(G, M, 3)`` with weights ``(G, M)``: IRLS from the weighted mean, scale
    the weighted median distance (:func:`avg_weights`; ``l2``: the weighted mean). Returns the means ``(G, 3)`` and
    the final robust weights ``(G, M)``."""
    tot = np.maximum(w.sum(axis=1), 1e-300)
    mean = np.einsum("gm,gmk->gk", w, pts) / tot[:, None]
    rw = np.ones_like(w)
    if loss == "l2":
        return mean, rw
    for _ in range(iters):
        dist = np.linalg.norm(pts - mean[:, None], axis=2)
        sc = np.maximum(weighted_median(dist, w), 1e-12)[:, None]
        rw = avg_weights(dist / sc, loss)
        ww = w * rw
        mean = np.einsum("gm,gmk->gk", ww, pts) / np.maximum(ww.sum(axis=1), 1e-300)[:, None]
    return mean, rw

"""Averages of rotations and poses, plain and robust.

* :func:`average_rotations`: the mean of many unit quaternions ``[w, x, y, z]`` by one of five methods
  (``markley``, ``chordal``, ``geodesic``, ``median``, ``robust``), batched over groups.
* :func:`average_poses`: the same for :class:`~posekit.pose.Pose` batches (rotation as above, translation by the
  matching Euclidean estimator).

Rotation averaging over a view graph (``rotation_graph``) is in :mod:`posekit.graph`.

Every result is a unit quaternion in the canonical hemisphere (``w ≥ 0``). Angles, spreads, residuals and
scales are in radians. Sources: Markley, Cheng, Crassidis & Oshman, JGCD 30(4) 2007; Hartley, Trumpf, Dai &
Li, "Rotation averaging", IJCV 2013; Hartley, Aftab & Trumpf, CVPR 2011 (L1 on SO(3)). The compiled loops are
in :mod:`posekit._average_kernels`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import _average_kernels as AK
from . import quat as Q
from ._batch import safe_norm
from ._checks import as_flag, as_float_array, as_quat, as_weights, check_iter_args
from ._linalg import HUGE as _HUGE
from ._linalg import TINY as _TINY
from ._linalg import project_so3 as _project_so3
from .choices import DEFAULT_ROBUST_LOSS, AverageMethod, RobustLoss, choose, names
from .errors import ConvergenceError, PosekitError
from .pose import Pose
from .quaternion import Quaternion, _wrap

__all__ = ["average_rotations", "average_poses", "METHODS", "LOSSES", "DEFAULT_LOSS"]

METHODS = names(AverageMethod)
LOSSES = names(RobustLoss)
DEFAULT_LOSS = DEFAULT_ROBUST_LOSS.value  # a coherent outlier cluster pulls Huber (and the L1 median), not Cauchy
_LOSS_CODE = {"huber": AK.HUBER, "cauchy": AK.CAUCHY}
_START_RTOL = 1e-6  # the L1 median that starts method="robust" is located to 1e-6 of the mean residual angle
_SCALE_FLOOR = 1e-9  # radians: the default robust scale never goes below this
_SUBSAMPLE = 10_000  # members used to start method="robust" (and to set its default scale) on large groups


# ---------------------------------------------------------------------------------------------- plumbing
def _group_axis(shape: tuple[int, ...], axis: Any, core: int, name: str) -> int:
    """Normalise ``axis`` over the leading (non-core) dimensions of an array of ``shape``."""
    nb = len(shape) - core
    if nb < 1:
        raise PosekitError(f"{name}: expected a batch (..., N, ...) to average over, got shape {shape}")
    if isinstance(axis, bool) or not isinstance(axis, (int, np.integer)):
        raise PosekitError(f"axis: expected an integer, got {axis!r}")
    ax = int(axis) + nb if axis < 0 else int(axis)
    if not 0 <= ax < nb:
        raise PosekitError(f"axis: {axis} is out of range for {name} of batch shape {shape[:nb]}")
    if shape[ax] == 0:
        raise PosekitError(f"{name}: empty input, nothing to average: axis {axis} has length 0 (shape {shape})")
    return ax


def _grouped_weights(weights: Any, batch: tuple[int, ...], ax: int) -> np.ndarray | None:
    """Validated weights moved to ``(G, N)`` (C-contiguous float64), or None."""
    if weights is None:
        return None
    w = as_float_array(weights, "weights")
    n = batch[ax]
    if w.ndim == 1 and len(batch) > 1 and w.shape[0] == n:  # one weight per member, shared by all groups
        shape = [1] * len(batch)
        shape[ax] = n
        w = w.reshape(shape)
    w = as_weights(w, batch, "weights")
    w = np.moveaxis(w, ax, -1)
    gshape = w.shape[:-1]
    w2 = np.array(w, dtype=np.float64, order="C").reshape(-1, n)  # writable: numba types read-only arrays apart
    top = w2.max(axis=1)
    zero = np.flatnonzero(~(top > 0))
    if zero.size:
        g = int(zero[0])
        at = f" in group {tuple(int(i) for i in np.unravel_index(g, gshape))}" if gshape else ""
        raise PosekitError(f"weights: all {n} weights are zero{at}; at least one must be positive")
    # Only the ratios matter: each group's weights are divided by their largest, so that sums of huge finite
    # weights (1e308) do not overflow and tiny ones (denormals) do not lose their digits.
    w2 /= top[:, None]
    return w2


def _origin(batch: tuple[int, ...], ax: int, flat: int) -> str:
    """Position in the user's array of member ``flat = g * N + i`` of the grouped array."""
    n = batch[ax]
    g, i = divmod(int(flat), n)
    rest = batch[:ax] + batch[ax + 1 :]
    gi: list[int] = [int(x) for x in np.unravel_index(g, rest)] if rest else []
    gi.insert(ax, i)
    idx = tuple(int(x) for x in gi)
    return f" at index {idx if len(idx) > 1 else idx[0]}"


def _wmedian(x: np.ndarray, w: np.ndarray | None) -> np.ndarray:
    """Row-wise weighted lower median of ``x`` (G, N): the smallest value at which the cumulative weight of the
    values at or below it reaches half the row's total. With ``w = None`` (equal weights) the same definition,
    i.e. the ``ceil(N/2)``-th smallest value. ``x`` is used as scratch space (reordered)."""
    G, N = x.shape
    if w is None and N <= 4096:
        k = (N + 1) // 2 - 1
        x.partition(k, axis=1)  # in place: x is a scratch array of the callers
        return x[:, k].copy()
    out = np.empty(G)
    wk = np.ones(1) if w is None else w.reshape(-1)
    AK.hist_lower_median(np.ascontiguousarray(x).reshape(-1), wk, w is not None, G, N, out)
    return out


def _scale_array(scale: Any, gshape: tuple[int, ...], name: str) -> np.ndarray:
    s = as_float_array(scale, name).astype(np.float64, copy=False)
    try:
        s = np.broadcast_to(s, gshape)
    except ValueError:
        raise PosekitError(f"{name}: expected a number or an array of group shape {gshape}, got {s.shape}") from None
    if not (np.isfinite(s) & (s > 0)).all():
        raise PosekitError(f"{name}: must be positive and finite, got {scale!r}")
    return np.array(s, dtype=np.float64, order="C").reshape(-1)


def _raise_unconverged(
    what: str, iters: np.ndarray, steps: np.ndarray, conv: np.ndarray, tol: float, gshape: tuple[int, ...]
) -> None:
    bad = np.flatnonzero(~conv)
    if not bad.size:
        return
    g = int(bad[0])
    at = f" for group {tuple(int(i) for i in np.unravel_index(g, gshape))}" if gshape else ""
    raise ConvergenceError(
        f"{what}: did not converge{at} in {int(iters[g])} iterations: last step {float(steps[g]):.3g} "
        f"(tol {tol:g}); {bad.size} of {steps.size} group(s) unconverged. Raise max_iter or tol."
    )


class _Grouped:
    """Quaternions ``(..., N, ..., 4)`` validated and arranged as ``(G, N, 4)`` with their moments."""

    def __init__(self, quats: Any, weights: Any, axis: Any):
        arr = as_quat(quats, "quats")
        self.dtype = arr.dtype
        batch = arr.shape[:-1]
        ax = _group_axis(arr.shape, axis, 1, "quats")
        q = np.moveaxis(arr, ax, -2)
        self.gshape = q.shape[:-2]
        self.n = q.shape[-2]
        # float32 is computed in float64; writable (read-only input is copied): numba compiles a kernel once per array
        # type, and read-only arrays are a type of their own
        self.q = np.require(q, np.float64, ["C", "W"]).reshape(-1, self.n, 4)
        self.w = _grouped_weights(weights, batch, ax)
        self.use_w = self.w is not None
        self.qf = self.q.reshape(-1)
        self.wk = self.w.reshape(-1) if self.w is not None else np.ones(1)
        G = self.q.shape[0]
        self.G = G
        self.mom = np.empty((G, 11))
        bad = AK.moments(self.qf, self.wk, self.use_w, G, self.n, self.mom, _TINY, _HUGE)
        if bad >= 0:
            qi = self.q.reshape(-1, 4)[bad]
            pos = _origin(batch, ax, bad)
            if not np.isfinite(qi).all():
                raise PosekitError(f"quats: contains NaN or infinity{pos}: {qi.tolist()}")
            n = safe_norm(qi)
            raise PosekitError(f"quats: zero or unnormalisable quaternion (norm {n:.3g}){pos} is not a rotation")

    def markley(self) -> np.ndarray:
        a = self.mom[:, :10] / self.mom[:, 10:11]
        M = np.empty((a.shape[0], 4, 4))
        iu = np.triu_indices(4)
        M[:, iu[0], iu[1]] = a
        M[:, iu[1], iu[0]] = a
        _, vec = np.linalg.eigh(M)
        return np.ascontiguousarray(vec[:, :, -1])

    def chordal(self) -> np.ndarray:
        a = self.mom[:, :10] / self.mom[:, 10:11]
        ww, wx, wy, wz, xx, xy, xz, yy, yz, zz = a.T
        R = np.empty((a.shape[0], 3, 3))  # Σ w R(q) / Σ w, R(q) quadratic in q
        R[:, 0, 0] = ww + xx - yy - zz
        R[:, 1, 1] = ww - xx + yy - zz
        R[:, 2, 2] = ww - xx - yy + zz
        R[:, 0, 1] = 2 * (xy - wz)
        R[:, 1, 0] = 2 * (xy + wz)
        R[:, 0, 2] = 2 * (xz + wy)
        R[:, 2, 0] = 2 * (xz - wy)
        R[:, 1, 2] = 2 * (yz - wx)
        R[:, 2, 1] = 2 * (yz + wx)
        return Q.from_matrix(_project_so3(R))

    def iterate(
        self,
        start: np.ndarray,
        code: int,
        scale: np.ndarray,
        tol: float,
        max_iter: int,
        what: str,
        rel_tol: float = 0.0,
    ):
        G = self.q.shape[0]
        out = np.empty((G, 4))
        iters = np.empty(G, dtype=np.int64)
        steps = np.empty(G)
        conv = np.empty(G, dtype=np.bool_)
        wsum = np.ascontiguousarray(self.mom[:, 10])
        AK.rot_iterate(
            self.qf, self.wk, self.use_w, G, self.n, start, code, scale, np.full(G, tol), rel_tol, wsum, max_iter,
            out, iters, steps, conv,
        )  # fmt: skip
        _raise_unconverged(what, iters, steps, conv, tol, self.gshape)
        return out

    def angles(self, mean: np.ndarray) -> np.ndarray:
        out = np.empty(self.q.shape[:2])
        AK.angles(self.qf, self.G, self.n, mean, out.reshape(-1))
        return out

    def spread(self, mean: np.ndarray) -> np.ndarray:
        out = np.empty(self.q.shape[0])
        AK.spread(self.qf, self.wk, self.use_w, self.G, self.n, mean, out)
        return out


# ---------------------------------------------------------------------------------------------- rotations
def average_rotations(
    quats: Any,
    weights: Any = None,
    method: str = "markley",
    axis: int = 0,
    return_spread: bool = False,
    *,
    loss: str = DEFAULT_LOSS,
    scale: Any = None,
    tol: float = 1e-12,
    max_iter: int = 100,
) -> Any:
    """Weighted average of rotations given as quaternions ``[w, x, y, z]``, along ``axis``.

    Args:
        quats: ``(..., N, ..., 4)``; any norm and sign per member (each is used as ``±q/|q|``).
        weights: ``None`` (all 1), an array broadcastable to ``quats.shape[:-1]``, or ``(N,)`` shared by all
            groups; non-negative and finite, not all zero within a group. Zero weights drop members. Only their
            ratios matter (each group's weights are divided by their largest first, so any finite scale works).
        method: one of
            * ``"markley"``: the eigenvector of the largest eigenvalue of ``M = Σ wᵢ qᵢqᵢᵀ/|qᵢ|²`` (Markley et al.
              2007); the sign of each ``qᵢ`` does not matter;
            * ``"chordal"``: ``proj_SO(3)(Σ wᵢ Rᵢ / Σ wᵢ)`` by SVD (Hartley et al. 2013), the minimiser of
              ``Σ wᵢ ‖R − Rᵢ‖_F²``. Since ``‖R − Rᵢ‖_F² = 8 (1 − (q·qᵢ)²)`` it is the same rotation as ``markley``
              (computed independently, from the same one-pass moments);
            * ``"geodesic"``: the Karcher mean, minimiser of ``Σ wᵢ θᵢ²`` with ``θᵢ = d(R, Rᵢ)`` the geodesic angle;
            * ``"median"``: the geodesic L1 median, minimiser of ``Σ wᵢ θᵢ`` (Hartley, Aftab & Trumpf 2011);
            * ``"robust"``: the M-estimator minimising ``Σ wᵢ ρ(θᵢ)`` with ``loss`` ``"cauchy"`` (the default,
              ``ρ = s²/2 · log(1 + θ²/s²)``) or ``"huber"`` (``ρ = θ²/2`` for ``θ ≤ s``, ``sθ − s²/2`` beyond),
              started from the median; it withstands 30 % of gross outliers. The monotone losses (L1 median,
              Huber) are pulled towards a *coherent* outlier cluster by about the inlier noise σ per axis;
              Cauchy, which redescends, is not, which is why it is the default. Measured over 200 groups of 100
              with σ = 2° per axis, as RMS error against the truth:
              - no outliers: markley 0.34°, huber 0.35°, cauchy 0.36°;
              - 30 % at 90° about random axes: median 0.51°, huber 0.52°, cauchy 0.41° (markley 4.0°);
              - 30 % in one cluster 90° away: median 1.78°, huber 2.16°, cauchy 0.45° (markley 23°).
            The iterative methods (``geodesic`` from ``markley``, ``median`` from ``markley``, ``robust`` from
            ``median``) take Newton steps ``R ← R exp(δ)`` in the tangent space with the exact Hessian on SO(3),
            safeguarded by the IRLS step ``δ = Σ wᵢ ρ'(θᵢ) uᵢ / Σ wᵢ ρ'(θᵢ)/θᵢ`` (``uᵢ`` the unit residual
            direction; for L1 this is the Weiszfeld step of Hartley et al.) whenever Newton would not descend.
            For the smooth losses a rejected Newton step halves the next ones, and where the Hessian is not
            positive definite (flat or concave stretches of a Cauchy cost) the IRLS step is doubled while that
            keeps lowering the cost.
            An L1 median that sits on a member is recognised by its subgradient condition (tested every 5
            iterations on the nearest member) and returned exactly.
        axis: the axis of ``quats``' leading dimensions to reduce over.
        return_spread: also return the weighted RMS geodesic deviation ``sqrt(Σ wᵢ θᵢ² / Σ wᵢ)`` from the mean
            (radians), of the group shape.
        loss: robust loss for ``method="robust"``: ``"cauchy"`` (default) or ``"huber"``.
        scale: robust scale ``s`` in radians (a number or an array of the group shape) for ``method="robust"``.
            Default: the weighted (lower) median of the residual angles from the L1 median (located, for this
            purpose, to 1e-6 of the mean residual angle, so that the scale does not depend on the path there),
            ≈ 1.54 σ for isotropic Gaussian noise of σ per axis; floored at 1e-9 rad. Groups of more than
            20,000 members take this start and scale (and ``median`` its starting point) from an evenly strided
            subsample of about 10,000 of them; the estimate itself always uses every member.
        tol: the iterative methods stop when a step is at most ``tol`` radians, or (smooth losses) when two
            Newton steps in a row shrink quadratically and the error they leave, ``d³ / d_prev²``, is at most
            ``tol``.
        max_iter: iteration cap; reaching it with a step above ``tol`` raises :class:`ConvergenceError`.

    Returns:
        Unit quaternions of ``quats.shape`` without ``axis``, canonical (``w ≥ 0``); with ``return_spread`` a
        tuple ``(mean, spread)``. float32 input gives float32 output (computed in float64). The mean is a
        :class:`~posekit.quaternion.Quaternion` when ``quats`` is one, an array otherwise.

    Raises:
        PosekitError: no members along ``axis``, bad ``axis``, weights of the wrong shape, negative,
            non-finite or all zero within a group, NaN / infinite / zero quaternions, unknown ``method`` or ``loss``,
            non-positive ``scale``. :class:`ConvergenceError` (a PosekitError) as above.

    When the two largest eigenvalues of ``M`` coincide (e.g. two rotations 180° apart) the mean is not unique
    and one of the minimisers is returned.
    """
    choose(AverageMethod, method, "method")
    choose(RobustLoss, loss, "loss")
    tol, max_iter = check_iter_args(tol, max_iter)
    return_spread = as_flag(return_spread, "return_spread")
    grp = _Grouped(quats, weights, axis)
    gshape = grp.gshape
    if scale is not None:
        scale_arr = _scale_array(scale, gshape, "scale")
    mean = _rotation_mean(grp, method, loss, None if scale is None else scale_arr, tol, max_iter)
    arr = Q.canonical(mean).reshape(gshape + (4,)).astype(grp.dtype, copy=False)
    out: Any = _wrap(np.ascontiguousarray(arr)) if isinstance(quats, Quaternion) else arr
    if return_spread:
        return out, grp.spread(mean).reshape(gshape)
    return out


def _subsample(grp: _Grouped) -> _Grouped:
    """Every k-th member of each group when groups hold more than 2 * _SUBSAMPLE members (else ``grp``)."""
    k = grp.n // _SUBSAMPLE
    if k < 2:
        return grp
    w = None if grp.w is None else grp.w[:, ::k]
    if w is not None and not (w.sum(axis=1) > 0).all():
        return grp
    return _Grouped(grp.q[:, ::k], w, 1)


def _rotation_mean(grp: _Grouped, method: str, loss: str, scale: np.ndarray | None, tol: float, max_iter: int):
    if method == "markley":
        return grp.markley()
    if method == "chordal":
        return grp.chordal()
    G = grp.q.shape[0]
    ones = np.ones(G)
    start = grp.markley()
    if method == "geodesic":
        return grp.iterate(start, AK.L2, ones, tol, max_iter, "average_rotations(method='geodesic')")
    if method == "median":
        probe = _subsample(grp)
        if probe is not grp:  # a rough median of a subsample starts the full one close to its optimum
            start = probe.iterate(
                probe.markley(), AK.L1, ones, tol, max_iter, "average_rotations(method='median'), start",
                rel_tol=_START_RTOL,
            )
        return grp.iterate(start, AK.L1, ones, tol, max_iter, "average_rotations(method='median')")
    # The robust start and scale need the median only to 1e-6 of the mean residual angle: on large
    # groups they come from an evenly strided subsample of about _SUBSAMPLE members, whose median lies within
    # ~1/sqrt(_SUBSAMPLE) of the inlier spread of the full one; the M-estimate itself always uses every member.
    probe = _subsample(grp)
    if probe is not grp:
        start = probe.markley()
    med = probe.iterate(
        start, AK.L1, ones, tol, max_iter, "average_rotations(method='robust'), median start", rel_tol=_START_RTOL
    )
    if scale is None:
        scale = np.maximum(_wmedian(probe.angles(med), probe.w), _SCALE_FLOOR)
    return grp.iterate(
        med, _LOSS_CODE[loss], scale, tol, max_iter, f"average_rotations(method='robust', loss={loss!r})"
    )


# ---------------------------------------------------------------------------------------------- poses
def average_poses(
    poses: Pose,
    weights: Any = None,
    method: str = "markley",
    axis: int = 0,
    return_spread: bool = False,
    **kw: Any,
) -> Any:
    """Weighted average of rigid transforms ``b_from_a`` along ``axis`` of their batch shape.

    The rotation is :func:`average_rotations` of ``poses.quat`` with the same ``weights``, ``method``, ``axis``
    and keywords (``loss``, ``scale``, ``tol``, ``max_iter``). The translation is averaged in the target frame
    ``b`` as a point of R³, by the matching estimator:

    * ``markley``, ``chordal``, ``geodesic``: the weighted mean ``Σ wᵢ tᵢ / Σ wᵢ``;
    * ``median``: the weighted geometric median ``argmin Σ wᵢ |t − tᵢ|`` (rotation-invariant, unlike a
      coordinate-wise median), by safeguarded Newton / Weiszfeld steps from the mean;
    * ``robust``: ``argmin Σ wᵢ ρ(|t − tᵢ|)`` with the same ``loss``, started from the geometric median, with
      scale ``translation_scale`` (same units as the translations; default: the weighted median distance
      from the geometric median, floored at ``1e-12 · (1 + |median|)``).

    The frame matters: averaging ``world_from_cam`` poses (a Trajectory's) averages camera orientations and
    camera centres in the world; averaging ``cam_from_world`` poses averages ``t = −R c``, which mixes the
    rotations into the positions. Average ``world_from_cam`` unless you mean the latter. Translation steps
    stop at ``tol · (|start| + rms distance from the start)``.

    Returns:
        A :class:`Pose` of the batch shape without ``axis``; with ``return_spread``, ``(pose, spread)`` where
        ``spread`` is the rotation spread of :func:`average_rotations` (radians).
    """
    if not isinstance(poses, Pose):
        raise PosekitError(f"poses: expected a posekit.Pose, got {type(poses).__name__}")
    rot_kw = {k: kw.pop(k) for k in ("loss", "scale", "tol", "max_iter") if k in kw}
    t_scale = kw.pop("translation_scale", None)
    if kw:
        raise PosekitError(f"average_poses: unexpected keyword(s) {', '.join(sorted(kw))}")
    res = average_rotations(poses.quat, weights, method, axis, return_spread, **rot_kw)
    rot, spr = res if return_spread else (res, None)
    tol, max_iter = check_iter_args(rot_kw.get("tol", 1e-12), rot_kw.get("max_iter", 100))
    loss = rot_kw.get("loss", DEFAULT_LOSS)

    t = poses.translation
    batch = t.shape[:-1]
    ax = _group_axis(t.shape, axis, 1, "poses")
    tt = np.require(np.moveaxis(t, ax, -2), np.float64, ["C", "W"])  # writable, as in _Grouped
    gshape, n = tt.shape[:-2], tt.shape[-2]
    t3 = tt.reshape(-1, n, 3)
    w = _grouped_weights(weights, batch, ax)
    wk = w if w is not None else np.ones((1, 1))
    mean = (np.einsum("gn,gnk->gk", w, t3) / w.sum(axis=1)[:, None]) if w is not None else t3.mean(axis=1)
    if method in ("median", "robust"):
        G = t3.shape[0]
        dist = _distances(t3, mean)
        rms = np.sqrt(np.mean(dist**2, axis=1)) if w is None else np.sqrt((w * dist**2).sum(1) / w.sum(1))
        tol_abs = tol * (np.linalg.norm(mean, axis=1) + rms)
        mean = _vec_iterate(t3, wk, w is not None, mean, AK.L1, np.ones(G), tol_abs, max_iter, gshape, "median")
        if method == "robust":
            if t_scale is None:
                dist = _distances(t3, mean)
                floor = 1e-12 * (1.0 + np.linalg.norm(mean, axis=1))
                s = np.maximum(_wmedian(dist, w), floor)
            else:
                s = _scale_array(t_scale, gshape, "translation_scale")
            mean = _vec_iterate(t3, wk, w is not None, mean, _LOSS_CODE[loss], s, tol_abs, max_iter, gshape, "robust")
    pose = Pose(rot, mean.reshape(gshape + (3,)).astype(rot.dtype, copy=False))
    return (pose, spr) if return_spread else pose


# Up to this many points the distances are computed with numpy (the same operations in the same order, so the same
# values): a short run then does not compile the kernel, and at this size numpy is as quick.
DISTANCES_NUMPY_MAX = 10_000


def _distances(t3: np.ndarray, mean: np.ndarray) -> np.ndarray:
    """``(G, N)`` Euclidean distances ``|t3[g, i] − mean[g]|`` of the ``(G, N, 3)`` points from the ``(G, 3)`` means."""
    G, n = t3.shape[:2]
    if G * n <= DISTANCES_NUMPY_MAX:
        dx = t3[:, :, 0] - mean[:, None, 0]
        dy = t3[:, :, 1] - mean[:, None, 1]
        dz = t3[:, :, 2] - mean[:, None, 2]
        return np.sqrt(dx * dx + dy * dy + dz * dz)
    dist = np.empty((G, n))
    AK.distances(t3, mean, dist)
    return dist


def _vec_iterate(t3, wk, use_w, start, code, scale, tol_abs, max_iter, gshape, name):
    G = t3.shape[0]
    out = np.empty((G, 3))
    iters = np.empty(G, dtype=np.int64)
    steps = np.empty(G)
    conv = np.empty(G, dtype=np.bool_)
    AK.vec_iterate(
        t3, wk, use_w, G, t3.shape[1], np.ascontiguousarray(start), code, scale, tol_abs, 0.0, np.ones(G), max_iter,
        out, iters, steps, conv,
    )  # fmt: skip
    bad = np.flatnonzero(~conv)
    if bad.size:
        g = int(bad[0])
        at = f" for group {tuple(int(i) for i in np.unravel_index(g, gshape))}" if gshape else ""
        raise ConvergenceError(
            f"average_poses(method={name!r}): translation did not converge{at} in {int(iters[g])} iterations: "
            f"last step {float(steps[g]):.3g} (tol {float(tol_abs[g]):.3g})"
        )
    return out


def __getattr__(name: str) -> Any:
    # rotation_graph and its result moved to posekit.graph; the old names still resolve
    if name in ("rotation_graph", "RotationGraphResult"):
        from . import graph

        return getattr(graph, name)
    raise AttributeError(f"module 'posekit.average' has no attribute {name!r}")

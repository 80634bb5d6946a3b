"""Trajectory evaluation: timestamp association, Umeyama alignment, APE and RPE, as evo computes them.

All trajectories hold ``world_from_cam`` poses (``P_i`` estimate, ``Q_i`` reference, after association).

* **Association** (:func:`associate`, evo's ``sync.associate_trajectories``): each timestamp of the shorter
  trajectory (the estimate when both are as long) is matched to the nearest timestamp of the other, with
  ``offset`` added to the estimate's times; a match further than ``max_dt`` seconds is dropped.
* **Alignment** (:func:`align`): Umeyama (PAMI 1991) on the associated camera centres, estimate onto
  reference: ``min Σ ‖q_i − (s R p_i + t)‖²``, with ``s = 1`` for ``"se3"``; ``"none"`` is the identity.
  The aligned estimate is ``P'_i = [R | t] · P_i`` with the centre scaled first: ``p'_i = s R p_i + t``,
  ``R'_i = R R_i`` (evo's ``PosePath3D.align``).
* **APE** (:func:`ape`): ``E_i = Q_i⁻¹ P'_i``; rotation error ``angle(E_i)`` in degrees, translation error
  ``‖t(E_i)‖ = ‖p'_i − q_i‖`` in metres (evo ``-r angle_deg`` / ``-r trans_part``).
* **RPE** (:func:`rpe`): over index pairs ``(i, j)`` of the associated sequence,
  ``E_ij = (Q_i⁻¹ Q_j)⁻¹ (P'_i⁻¹ P'_j)``; angle in degrees and ``‖t(E_ij)‖`` in metres. Pairs, as evo's
  default (consecutive, not all pairs): ``delta_unit="frames"``: ``(0, δ), (δ, 2δ), ...``; ``"meters"``,
  ``"degrees"``, ``"radians"``: indices from 0 on, each where the aligned estimate's travelled path (or summed
  rotation angle between neighbours) since the previous index first reaches ``delta``.
  Further RPE options: ``delta_unit="seconds"`` (the TUM benchmark's per-second RPE: the next index is where
  the time since the previous one first reaches ``delta``); ``all_pairs=True`` (evo ``--all_pairs``): every
  index ``i`` starts a pair, ``j = i + δ`` for frames, else the ``j > i`` whose path length / time from ``i`` is
  nearest ``delta`` within ``delta_tol · delta`` (for angles: every ``j > i`` whose direct angle to ``i`` is
  within ``delta ± delta_tol · delta``); ``pairs_from="reference"`` (evo ``--pairs_from_reference``) chooses
  the pairs on the reference instead of the aligned estimate.
* **Time range** (``t_start`` / ``t_end``, evo ``--t_start`` / ``--t_end``): reference frames outside
  ``[t_start, t_end]`` (seconds, the reference's clock) are dropped before association, for APE and RPE alike.
* **More alignments**: ``"posyaw"`` (rpg_trajectory_evaluation's 4-DoF alignment: a rotation about the
  reference's z axis plus a translation, from positions: ``θ = atan2(C₀₁ − C₁₀, C₀₀ + C₁₁)``,
  ``C = Σ (p_i − p̄)(q_i − q̄)ᵀ``, ``t = q̄ − R_z(θ) p̄``; on one frame, rpg's yaw of ``R_p R_qᵀ`` from
  the orientations); ``"scale"`` (evo ``-s``: the sim3 scale only, ``p'_i = s p_i``); ``"origin"`` (evo
  ``--align_origin``: ``T = Q_0 P_0⁻¹``, so the first associated poses coincide); ``"so3"`` (a rotation about
  the origin only, ``min Σ ‖q_i − R p_i‖²``, no translation). ``align_frames=N`` (evo ``--n_to_align``) fits
  on the first ``N`` associated frames only.
* **KITTI** (:func:`kitti`, the KITTI odometry devkit's ``evaluate_odometry.cpp``): path lengths ``d_k`` of the
  associated reference; segments of 100, 200, ..., 800 m start at every 10th frame ``f`` and end at the first
  frame ``l`` with ``d_l > d_f + L``; error pose ``(E_f⁻¹ E_l)⁻¹ (G_f⁻¹ G_l)`` (``E`` estimate, ``G`` reference,
  no alignment), ``t_err = ‖t‖ / L``, ``r_err = angle / L``; the figures are means over all segments, in % and
  deg / 100 m; speed ``L / (0.1 (l − f + 1))`` m/s as the devkit's (10 Hz frames).
* **Relative error over sub-trajectories** (:func:`segments`, rpg_trajectory_evaluation's): for each length
  ``L`` (metres, or a % of the reference's path), every frame ``i`` with a frame ``j ≥ i`` whose reference path
  length from ``i`` is within ``0.2 L`` of ``L`` pairs with the nearest such ``j``; the error
  ``E = (G_i⁻¹ G_j)⁻¹ (P'_i⁻¹ P'_j)`` expressed in the world, ``R_j E R_jᵀ`` (``R_j`` the aligned estimate's
  rotation at ``j``), gives ``‖t‖`` (m and % of L), its angle (deg and deg/m), and its yaw ``|α|`` and gravity
  part ``sqrt(β² + γ²)`` of ``R = R_z(α) R_y(β) R_x(γ)`` (deg).
* **Statistics** (:class:`ErrorStats`): rmse ``sqrt(mean(e²))``, mean, median, max, min, std (population),
  sse ``Σ e²``, as evo's.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import quat as Q
from .choices import DeltaUnit, EvalAlign, PairsFrom, names
from .errors import PosekitError
from .pose import Pose
from .sync import match_nearest
from .trajectory import Trajectory, TrajectoryView, as_trajectory

__all__ = [
    "Association",
    "Alignment",
    "ErrorStats",
    "APEResult",
    "RPEResult",
    "EvalResult",
    "associate",
    "align",
    "umeyama",
    "ape",
    "rpe",
    "kitti",
    "segments",
    "KittiResult",
    "SegmentsResult",
    "evaluate",
    "ALIGN_METHODS",
    "KITTI_LENGTHS",
    "DEFAULT_SEGMENT_PERCENT",
]

ALIGN_METHODS = names(EvalAlign)
DELTA_UNITS = names(DeltaUnit)
PAIRS_FROM = names(PairsFrom)
KITTI_LENGTHS = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)  # m, the devkit's
DEFAULT_SEGMENT_PERCENT = (10.0, 20.0, 30.0, 40.0, 50.0)  # % of the reference's path, rpg's


def _check_float(x: Any, name: str, positive: bool = False) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise PosekitError(f"{name}: expected a number, got {x!r}") from None
    if not np.isfinite(v) or (positive and v < 0):
        raise PosekitError(f"{name}: expected a finite{' non-negative' if positive else ''} number, got {x!r}")
    return v


# ---------------------------------------------------------------------------------------------- association
@dataclass(frozen=True)
class Association:
    """Matched frames: ``est_index[k]`` of the estimate goes with ``ref_index[k]`` of the reference.

    It behaves as the sequence of index pairs: ``len()`` is the number of pairs ``M``, ``a[k]`` is pair ``k``
    (``[i_est, i_ref]``), iteration yields the pairs (``for i, j in a``), and ``np.asarray(a)`` / ``a.pairs``
    give the ``(M, 2)`` int array ``[est_index, ref_index]``.
    """

    est_index: np.ndarray
    ref_index: np.ndarray
    dt: np.ndarray  # (M,) |t_ref - (t_est + offset)|, seconds

    @property
    def pairs(self) -> np.ndarray:
        """``(M, 2)`` int array of ``[est_index, ref_index]`` rows."""
        return np.column_stack([self.est_index, self.ref_index])

    def __len__(self) -> int:
        return int(self.est_index.shape[0])

    def __iter__(self) -> Iterator[np.ndarray]:
        return iter(self.pairs)

    def __getitem__(self, k: Any) -> np.ndarray:
        return self.pairs[k]

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        p = self.pairs
        return p if dtype is None else p.astype(dtype)


def _time_range(ref: Trajectory, t_start: Any, t_end: Any) -> np.ndarray | None:
    """Indices of the reference frames with ``t_start ≤ t ≤ t_end`` (None: no range given)."""
    if t_start is None and t_end is None:
        return None
    lo = ref.timestamps[0] if t_start is None else _check_float(t_start, "t_start")
    hi = ref.timestamps[-1] if t_end is None else _check_float(t_end, "t_end")
    if lo > hi:
        raise PosekitError(f"t_start: {lo:.6f} s is after t_end {hi:.6f} s")
    keep = np.flatnonzero((ref.timestamps >= lo) & (ref.timestamps <= hi))
    if keep.size == 0:
        raise PosekitError(f"t_start, t_end: no reference frame within {lo:.6f}..{hi:.6f} s (the reference spans "
                           f"{ref.timestamps[0]:.6f}..{ref.timestamps[-1]:.6f} s)")
    return keep


def associate(
    est: Trajectory, ref: Trajectory, max_dt: float = 0.01, offset: float = 0.0,
    t_start: float | None = None, t_end: float | None = None,
) -> Association:
    """Match estimate and reference frames by timestamp (evo's association).

    Each frame of the shorter trajectory (the estimate when both have the same length) is matched to the
    frame of the other whose timestamp is nearest to it, comparing ``t_ref`` with ``t_est + offset``; pairs
    more than ``max_dt`` seconds apart are dropped. Several frames of the shorter trajectory may match the same
    frame of the longer one, as in evo.

    Args:
        est, ref: trajectories, timestamps in seconds.
        max_dt: largest accepted time difference, seconds (≥ 0).
        offset: seconds added to the estimate's timestamps before matching.
        t_start, t_end: only reference frames with ``t_start ≤ t ≤ t_end`` (seconds, the reference's clock;
            None: no bound) take part, as evo's ``--t_start`` / ``--t_end``.

    Returns:
        :class:`Association` (``est_index``, ``ref_index``, ``dt``), ordered along the shorter trajectory.

    Raises:
        PosekitError: when no pair is found.
    """
    est = as_trajectory(est, "est")
    ref = as_trajectory(ref, "ref")
    max_dt = _check_float(max_dt, "max_dt", positive=True)
    offset = _check_float(offset, "offset")
    t_est = est.timestamps + offset
    keep = _time_range(ref, t_start, t_end)
    t_ref = ref.timestamps if keep is None else ref.timestamps[keep]
    ei, ri, dt = match_nearest(t_est, t_ref, max_dt)
    if keep is not None:
        ri = keep[ri]
    if ei.size == 0:
        raise PosekitError(
            f"associate: no matching timestamps within max_dt = {max_dt:g} s (offset {offset:g} s); estimate "
            f"spans {est.timestamps[0]:.6f}..{est.timestamps[-1]:.6f} s, reference "
            f"{ref.timestamps[0]:.6f}..{ref.timestamps[-1]:.6f} s"
        )
    return Association(ei, ri, dt)


# ---------------------------------------------------------------------------------------------- alignment
def umeyama(src: Any, dst: Any, with_scale: bool = False) -> tuple[np.ndarray, np.ndarray, float]:
    """Least-squares similarity ``dst ≈ s R src + t`` of point sets ``(N, 3)`` (Umeyama, PAMI 1991).

    ``Σ = (1/N) Σ (d_i − d̄)(s_i − s̄)ᵀ = U D Vᵀ``, ``S = diag(1, 1, ±1)`` (−1 when ``det U det V < 0``),
    ``R = U S Vᵀ``, ``s = tr(D S) / σ²_src`` (1 unless ``with_scale``), ``t = d̄ − s R s̄``.

    Returns ``(R (3, 3), t (3,), s)``.
    """
    x = np.asarray(src, dtype=np.float64)
    y = np.asarray(dst, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3 or x.shape != y.shape:
        raise PosekitError(f"umeyama: expected two (N, 3) point sets, got {x.shape} and {y.shape}")
    n = x.shape[0]
    if n < 2:
        raise PosekitError(f"umeyama: need at least 2 point pairs to align, got {n}")
    mx, my = x.mean(axis=0), y.mean(axis=0)
    xc, yc = x - mx, y - my
    var_x = float(np.sum(xc * xc) / n)
    cov = yc.T @ xc / n
    u, d, vt = np.linalg.svd(cov)
    s_diag = np.ones(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        s_diag[2] = -1.0
    rot = (u * s_diag) @ vt
    if with_scale:
        if var_x <= 1e-24:
            raise PosekitError("umeyama: the estimate's camera centres coincide; the sim3 scale is undefined")
        scale = float(np.sum(d * s_diag) / var_x)
    else:
        scale = 1.0
    t = my - scale * rot @ mx
    return rot, t, scale


@dataclass(frozen=True)
class Alignment(TrajectoryView):
    """A similarity ``x ↦ s R x + t`` applied to the estimate, and the aligned estimate.

    Unpacks like evo's Umeyama result: ``R, t, s = align(est, ref, "sim3")``. ``trajectory`` is the whole
    estimate aligned; ``positions``, ``quats``, ``world_from_cam`` and ``timestamps`` are its.
    """

    method: str
    rotation: np.ndarray  # (3, 3)
    translation: np.ndarray  # (3,)
    scale: float
    trajectory: Trajectory
    association: Association
    frames: int = 0  # associated frames the fit used (the first ``frames``; 0 for "none")

    def to_dict(self) -> dict[str, Any]:
        """``{"method", "rotation" (3x3 rows), "translation" (m), "scale", "frames"}``."""
        return {"method": self.method, "rotation": self.rotation.tolist(), "translation": self.translation.tolist(),
                "scale": float(self.scale), "frames": int(self.frames)}

    def __iter__(self) -> Iterator[Any]:
        yield self.rotation
        yield self.translation
        yield self.scale

    @property
    def pose(self) -> Pose:
        """The rigid part ``[R | t]`` as a Pose (``world_ref_from_world_est``; scale apart)."""
        return Pose(Q.from_matrix(self.rotation), self.translation)

    def apply(self, trajectory: Trajectory) -> Trajectory:
        """``p ↦ s R p + t``, ``R_i ↦ R R_i`` on every frame of ``trajectory``."""
        q_align = Q.from_matrix(self.rotation)
        pos = self.scale * (trajectory.positions @ self.rotation.T) + self.translation
        quats = Q.multiply(q_align, trajectory.quats)
        return trajectory.replace(world_from_cam=Pose(quats, pos))


def _check_method(method: Any) -> str:
    m = str(method).lower()
    if m not in ALIGN_METHODS:
        raise PosekitError(f"align: expected one of {', '.join(ALIGN_METHODS[:3])}, got {method!r}; or a 4-DoF / "
                           f"partial alignment: {', '.join(ALIGN_METHODS[3:])}")
    return m


def _rot_z(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def posyaw_fit(src: Any, dst: Any) -> tuple[np.ndarray, np.ndarray]:
    """The 4-DoF least-squares fit ``dst ≈ R_z(θ) src + t`` of point sets ``(N, 3)`` (rpg's ``posyaw``).

    ``C = Σ (s_i − s̄)(d_i − d̄)ᵀ``, ``θ = atan2(C₀₁ − C₁₀, C₀₀ + C₁₁)`` (the maximiser of
    ``tr(R_z(θ) C)``), ``t = d̄ − R_z(θ) s̄``. Returns ``(R (3, 3), t (3,))``.
    """
    x = np.asarray(src, dtype=np.float64)
    y = np.asarray(dst, dtype=np.float64)
    mx, my = x.mean(axis=0), y.mean(axis=0)
    c = (x - mx).T @ (y - my)
    rot = _rot_z(float(np.arctan2(c[0, 1] - c[1, 0], c[0, 0] + c[1, 1])))
    return rot, my - rot @ mx


def _fit(m: str, est: Pose, ref: Pose) -> tuple[np.ndarray, np.ndarray, float]:
    """``(R, t, s)`` of alignment ``m`` fitted on the associated poses ``est`` / ``ref`` (the frames to use)."""
    p, q = est.translation, ref.translation
    n = p.shape[0]
    if m == "origin":
        r_p, r_q = Q.to_matrix(est.quat[0]), Q.to_matrix(ref.quat[0])
        rot = r_q @ r_p.T
        return rot, q[0] - rot @ p[0], 1.0
    if m == "posyaw" and n == 1:  # rpg's single-frame posyaw: the yaw of R_p R_qᵀ from the orientations
        c = Q.to_matrix(est.quat[0]) @ Q.to_matrix(ref.quat[0]).T
        rot = _rot_z(float(np.arctan2(c[0, 1] - c[1, 0], c[0, 0] + c[1, 1])))
        return rot, q[0] - rot @ p[0], 1.0
    need = {"posyaw": 2, "scale": 2, "so3": 2}.get(m, 3)
    if n < need:
        raise PosekitError(f"align: {m} alignment needs at least {need} associated frames, got {n}")
    if m == "posyaw":
        rot, t = posyaw_fit(p, q)
        return rot, t, 1.0
    if m == "scale":
        return np.eye(3), np.zeros(3), umeyama(p, q, with_scale=True)[2]
    if m == "so3":  # Kabsch about the origin: R = U diag(1, 1, det) Vᵀ of Σ q_i p_iᵀ
        u, _, vt = np.linalg.svd(q.T @ p)
        d = np.ones(3)
        if np.linalg.det(u) * np.linalg.det(vt) < 0:
            d[2] = -1.0
        return (u * d) @ vt, np.zeros(3), 1.0
    return umeyama(p, q, m == "sim3")


def align(
    est: Trajectory, ref: Trajectory, method: str = "se3", max_dt: float = 0.01, offset: float = 0.0,
    align_frames: int | None = None, t_start: float | None = None, t_end: float | None = None,
) -> Alignment:
    """Align the estimate onto the reference (see the module docstring for each method's formula).

    Args:
        est, ref: trajectories; frames are associated with :func:`associate` (``max_dt``, ``offset``,
            ``t_start``, ``t_end``).
        method: ``"none"`` (identity), ``"se3"`` (Umeyama rotation + translation), ``"sim3"`` (and scale),
            ``"posyaw"`` (4-DoF: yaw about the reference's z + translation), ``"scale"`` (scale only),
            ``"origin"`` (first pose onto the reference's first pose) or ``"so3"`` (rotation about the origin).
        align_frames: fit on the first ``N`` associated frames only (evo's ``--n_to_align``); None: all.
            Not for ``"none"`` and ``"origin"`` (which uses the first frame by definition).

    Returns:
        :class:`Alignment` with ``rotation``, ``translation``, ``scale`` and the aligned whole estimate.

    The centres alone fix the rotation only when they span a plane: for collinear centres the rotation about
    the line is arbitrary, for coincident ones (a camera that only turns) ``se3`` gives ``R = I`` and ``sim3``
    raises — as evo's Umeyama does.
    """
    m = _check_method(method)
    est, ref = as_trajectory(est, "est"), as_trajectory(ref, "ref")
    assoc = associate(est, ref, max_dt=max_dt, offset=offset, t_start=t_start, t_end=t_end)
    n = len(assoc)
    if align_frames is not None:
        if m in ("none", "origin"):
            raise PosekitError(f"align_frames: the {m!r} alignment fits nothing on frames; leave it out")
        k = _check_float(align_frames, "align_frames")
        if k != int(k) or k < 1:
            raise PosekitError(f"align_frames: expected a whole number of frames ≥ 1, got {align_frames!r}")
        n = min(int(k), n)
    if m == "none":
        return Alignment(m, np.eye(3), np.zeros(3), 1.0, est, assoc, 0)
    ei, ri = assoc.est_index[:n], assoc.ref_index[:n]
    rot, t, s = _fit(m, est.world_from_cam[ei], ref.world_from_cam[ri])
    out = Alignment(m, rot, t, s, est, assoc, n)
    return Alignment(m, rot, t, s, out.apply(est), assoc, n)


_align = align  # the functions below take a parameter named ``align`` (the method), as the API fixes


# ---------------------------------------------------------------------------------------------- statistics
STAT_NAMES = ("rmse", "mean", "median", "std", "min", "max", "sse")

@dataclass(frozen=True)
class ErrorStats:
    """Statistics of an error array (evo's): rmse, mean, median, max, min, std (population), sse (``Σ e²``)."""

    rmse: float
    mean: float
    median: float
    max: float
    min: float
    std: float
    sse: float = float("nan")

    @classmethod
    def of(cls, errors: np.ndarray) -> ErrorStats:
        """Statistics of a non-empty 1-D array."""
        e = np.asarray(errors, dtype=np.float64)
        if e.size == 0:
            raise PosekitError("errors: no values to summarise")
        return cls(
            rmse=float(np.sqrt(np.mean(e * e))),
            mean=float(np.mean(e)),
            median=float(np.median(e)),
            max=float(np.max(e)),
            min=float(np.min(e)),
            std=float(np.std(e)),
            sse=float(np.sum(e * e)),
        )

    def __getitem__(self, key: str) -> float:
        """``stats["rmse"]`` is ``stats.rmse`` (for any of the six names)."""
        if key not in ("rmse", "mean", "median", "max", "min", "std"):  # sse is an attribute only
            raise KeyError(key)
        return float(getattr(self, key))

    def to_full_dict(self) -> dict[str, float]:
        """All seven: ``{"rmse", "mean", "median", "std", "min", "max", "sse"}``."""
        return {k: float(getattr(self, k)) for k in STAT_NAMES}

    def to_dict(self, full: bool = False) -> dict[str, float]:
        """``{"rmse", "mean", "median", "max"}`` (and ``"min"``, ``"std"`` with ``full``)."""
        d = {"rmse": self.rmse, "mean": self.mean, "median": self.median, "max": self.max}
        if full:
            d.update(min=self.min, std=self.std)
        return d


class _ErrorSeries:
    """Statistics shared by :class:`APEResult` and :class:`RPEResult` (which hold ``rot_deg`` and ``trans_m``)."""

    rot_deg: np.ndarray
    trans_m: np.ndarray

    @property
    def stats(self) -> dict[str, ErrorStats]:
        """``{"rot_deg": ErrorStats, "trans_m": ErrorStats}``."""
        return {"rot_deg": ErrorStats.of(self.rot_deg), "trans_m": ErrorStats.of(self.trans_m)}

    @property
    def rot_stats(self) -> ErrorStats:
        """Statistics of ``rot_deg`` (degrees)."""
        return ErrorStats.of(self.rot_deg)

    @property
    def trans_stats(self) -> ErrorStats:
        """Statistics of ``trans_m`` (metres)."""
        return ErrorStats.of(self.trans_m)

    def to_dict(self) -> dict[str, dict[str, float]]:
        """``{"rot_deg": S, "trans_m": S}``, ``S = {"rmse", "mean", "median", "max"}``."""
        return {k: v.to_dict() for k, v in self.stats.items()}


@dataclass(frozen=True)
class APEResult(_ErrorSeries):
    """Absolute pose errors per associated frame.

    Attributes:
        rot_deg: ``(M,)`` rotation angle of ``Q_i⁻¹ P'_i``, degrees.
        trans_m: ``(M,)`` ``‖p'_i − q_i‖``, metres.
        timestamps: ``(M,)`` the estimate's timestamps of the pairs.
        association, alignment: how the frames were matched and aligned.
    """

    rot_deg: np.ndarray
    trans_m: np.ndarray
    timestamps: np.ndarray
    association: Association
    alignment: Alignment


@dataclass(frozen=True)
class RPEResult(_ErrorSeries):
    """Relative pose errors per index pair ``(i, j)`` of the associated sequence.

    Attributes:
        rot_deg: ``(K,)`` rotation angle of ``(Q_i⁻¹ Q_j)⁻¹ (P'_i⁻¹ P'_j)``, degrees.
        trans_m: ``(K,)`` norm of its translation, metres.
        pairs: ``(K, 2)`` indices ``(i, j)`` into the associated sequence.
        timestamps: ``(K,)`` the estimate's timestamps at ``j``.
    """

    rot_deg: np.ndarray
    trans_m: np.ndarray
    pairs: np.ndarray
    timestamps: np.ndarray
    delta: float
    delta_unit: str
    association: Association
    alignment: Alignment
    all_pairs: bool = False
    pairs_from: str = "estimate"
    delta_tol: float = 0.1


def _ape_from(alignment: Alignment, ref: Trajectory) -> APEResult:
    a = alignment.association
    est_a = alignment.trajectory.world_from_cam[a.est_index]
    ref_a = ref.world_from_cam[a.ref_index]
    rot = np.rad2deg(Q.angle_between(ref_a.quat, est_a.quat))
    trans = np.linalg.norm(est_a.translation - ref_a.translation, axis=1)
    return APEResult(rot, trans, alignment.trajectory.timestamps[a.est_index], a, alignment)


def ape(
    est: Trajectory,
    ref: Trajectory,
    align: str = "none",  # noqa: A002 - the name the API fixes
    max_dt: float = 0.01,
    offset: float = 0.0,
    align_frames: int | None = None,
    t_start: float | None = None,
    t_end: float | None = None,
) -> APEResult:
    """Absolute pose error after association and alignment (module docstring; evo's ``evo_ape``)."""
    ref = as_trajectory(ref, "ref")
    return _ape_from(_align(est, ref, align, max_dt=max_dt, offset=offset, align_frames=align_frames,
                            t_start=t_start, t_end=t_end), ref)


def _accumulated_ids(step: np.ndarray, delta: float) -> np.ndarray:
    """evo's consecutive-pair rule: start at 0; the next index is where the step sum since the last one
    first reaches ``delta``."""
    ids = [0]
    acc = 0.0
    for i, s in enumerate(step.tolist(), start=1):  # a sequential reset: one scalar pass over the frames
        acc += s
        if acc >= delta:
            ids.append(i)
            acc = 0.0
    return np.array(ids, dtype=np.intp)


def _time_ids(t: np.ndarray, delta: float) -> np.ndarray:
    """Consecutive pairs by time: from index 0, the next index is the first whose time since the previous index
    is ≥ ``delta − 1 ns`` (exact differences of the stamps, not a running sum)."""
    ids = [0]
    n = t.size
    while True:
        last = ids[-1]
        j = int(np.searchsorted(t, t[last] + delta - 1e-9, side="left"))
        while j > last + 1 and t[j - 1] - t[last] >= delta - 1e-9:
            j -= 1
        while j < n and t[j] - t[last] < delta - 1e-9:
            j += 1
        if j >= n:
            return np.array(ids, dtype=np.intp)
        ids.append(max(j, last + 1))


def _nearest_ahead(d: np.ndarray, delta: float, tol: float) -> np.ndarray:
    """evo's all-pairs rule on a non-decreasing 1-D ``d`` (path length or time): for each ``i < n − 1`` the first
    ``j > i`` minimising ``|(d_j − d_i) − delta|``, kept when that is ≤ ``tol``; ``(K, 2)`` pairs."""
    n = d.size
    i = np.arange(n - 1)
    k = np.searchsorted(d, d[i] + delta, side="left")  # first j with d_j ≥ d_i + delta (approximately)
    best = np.full(n - 1, -1, dtype=np.intp)
    best_err = np.full(n - 1, np.inf)
    # candidates: the first index of the value before k, k and its neighbours (rounding at the boundary)
    first_of_value = np.maximum(np.searchsorted(d, d[np.clip(k - 1, 0, n - 1)], side="left"), i + 1)
    for cand in (first_of_value, k - 1, k, k + 1):
        c = np.clip(cand, 0, n - 1)
        ok = c > i
        err = np.where(ok, np.abs((d[c] - d[i]) - delta), np.inf)
        better = (err < best_err) | ((err == best_err) & (c < best))
        best = np.where(better, c, best)
        best_err = np.where(better, err, best_err)
    keep = best_err <= tol
    return np.column_stack([i[keep], best[keep]]).astype(np.intp)


def _pair_ids(poses: Pose, delta: float, delta_unit: str, all_pairs: bool = False, tol: float = 0.0,
              timestamps: np.ndarray | None = None) -> np.ndarray:
    n = poses.shape[0]
    if delta_unit == "frames":
        if all_pairs:
            i = np.arange(max(n - int(delta), 0))
            return np.column_stack([i, i + int(delta)]).astype(np.intp)
        ids = np.arange(0, n, int(delta))
    elif delta_unit in ("meters", "seconds"):
        if delta_unit == "meters":
            step = np.linalg.norm(poses.translation[:-1] - poses.translation[1:], axis=1)
            d = np.concatenate([[0.0], np.cumsum(step)])  # evo's accumulated_distances
        else:
            assert timestamps is not None
            step = np.diff(timestamps)
            d = timestamps - timestamps[0]
        if all_pairs:
            return _nearest_ahead(d, delta, tol) if n > 1 else np.empty((0, 2), np.intp)
        ids = _accumulated_ids(step, delta) if delta_unit == "meters" else _time_ids(d, delta)
    else:
        to_unit = np.rad2deg if delta_unit == "degrees" else (lambda a: a)
        if all_pairs:  # the direct angle between i and every j > i within delta ± tol (evo's)
            lo, hi = delta - tol, delta + tol
            rows = []
            for k in range(n - 1):
                ang = to_unit(Q.angle_between(poses.quat[k], poses.quat[k + 1:]))
                j = np.flatnonzero((ang >= lo) & (ang <= hi)) + k + 1
                rows.append(np.column_stack([np.full(j.size, k), j]))
            return np.concatenate(rows).astype(np.intp) if rows else np.empty((0, 2), np.intp)
        ids = _accumulated_ids(to_unit(Q.angle_between(poses.quat[:-1], poses.quat[1:])), delta)
    return np.column_stack([ids[:-1], ids[1:]]).astype(np.intp) if ids.size > 1 else np.empty((0, 2), np.intp)


def _check_delta(delta: Any, delta_unit: Any) -> tuple[float, str]:
    unit = str(delta_unit).lower()
    if unit not in DELTA_UNITS:
        raise PosekitError(f"delta_unit: expected one of {', '.join(DELTA_UNITS)}, got {delta_unit!r}")
    d = _check_float(delta, "delta")
    if unit == "frames" and (d != int(d) or d < 1):
        raise PosekitError(f"delta: expected a whole number of frames ≥ 1, got {delta!r}")
    if d <= 0:
        raise PosekitError(f"delta: expected a positive {unit[:-1]} count, got {delta!r}")
    limit = {"degrees": 180.0, "radians": float(np.pi)}.get(unit)
    if limit is not None and d > limit:
        raise PosekitError(f"delta: an angle between poses is at most {limit:g} {unit}, got {delta!r}")
    return d, unit


def _check_pairs_from(pairs_from: Any) -> str:
    v = str(pairs_from).lower()
    if v not in PAIRS_FROM:
        raise PosekitError(f"pairs_from: expected one of {', '.join(PAIRS_FROM)}, got {pairs_from!r}")
    return v


def _rpe_from(alignment: Alignment, ref: Trajectory, delta: float, delta_unit: str, all_pairs: bool = False,
              delta_tol: float = 0.1, pairs_from: str = "estimate") -> RPEResult:
    a = alignment.association
    est_a = alignment.trajectory.world_from_cam[a.est_index]
    ref_a = ref.world_from_cam[a.ref_index]
    on_ref = pairs_from == "reference"
    stamps = (ref.timestamps[a.ref_index] if on_ref else alignment.trajectory.timestamps[a.est_index])
    pairs = _pair_ids(ref_a if on_ref else est_a, delta, delta_unit, all_pairs, delta * delta_tol, stamps)
    if pairs.shape[0] == 0:
        how = f" within delta_tol {delta_tol:g}" if all_pairs and delta_unit != "frames" else ""
        raise PosekitError(
            f"rpe: delta = {delta:g} {delta_unit} leaves no pair among {len(a)} associated frames{how}; "
            "use a smaller delta"
        )
    i, j = pairs[:, 0], pairs[:, 1]
    ref_rel = ref_a[i].inverse() @ ref_a[j]
    est_rel = est_a[i].inverse() @ est_a[j]
    err = ref_rel.inverse() @ est_rel
    rot = np.rad2deg(Q.angle(err.quat))
    trans = np.linalg.norm(err.translation, axis=1)
    ts = alignment.trajectory.timestamps[a.est_index][j]
    return RPEResult(rot, trans, pairs, ts, delta, delta_unit, a, alignment, bool(all_pairs), pairs_from,
                     float(delta_tol))


def rpe(
    est: Trajectory,
    ref: Trajectory,
    delta: float = 1,
    delta_unit: str = "frames",
    align: str = "none",  # noqa: A002 - the name the API fixes
    max_dt: float = 0.01,
    offset: float = 0.0,
    all_pairs: bool = False,
    delta_tol: float = 0.1,
    pairs_from: str = "estimate",
    t_start: float | None = None,
    t_end: float | None = None,
    align_frames: int | None = None,
) -> RPEResult:
    """Relative pose error between pairs of associated frames (module docstring; evo's ``evo_rpe``).

    Args:
        delta, delta_unit: pair spacing, ``"frames"`` (whole number ≥ 1), ``"meters"`` of travelled path,
            ``"degrees"`` / ``"radians"`` of accumulated rotation (at most 180° / π) or ``"seconds"``.
        align: alignment applied to the estimate first (``"sim3"`` changes the translation errors by its scale).
        all_pairs: every frame starts a pair (evo ``--all_pairs``), instead of consecutive pairs.
        delta_tol: relative tolerance of ``all_pairs`` (a pair is kept within ``delta_tol · delta``; evo's 0.1).
        pairs_from: ``"estimate"`` (the aligned estimate's frames choose the pairs) or ``"reference"``.
        t_start, t_end: the reference's time range, seconds (see :func:`associate`).
        align_frames: fit the alignment on the first N associated frames (see :func:`align`).
    """
    ref = as_trajectory(ref, "ref")
    d, unit = _check_delta(delta, delta_unit)
    tol = _check_float(delta_tol, "delta_tol", positive=True)
    src = _check_pairs_from(pairs_from)
    alignment = _align(est, ref, align, max_dt=max_dt, offset=offset, align_frames=align_frames, t_start=t_start,
                       t_end=t_end)
    return _rpe_from(alignment, ref, d, unit, bool(all_pairs), tol, src)


# ---------------------------------------------------------------------------------------------- KITTI
def _path_lengths(positions: np.ndarray) -> np.ndarray:
    """``(N,)`` travelled path length from the first position, metres."""
    step = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(step)])


def _associated(est: Trajectory, ref: Trajectory, max_dt: float, offset: float, t_start: Any,
                t_end: Any) -> tuple[Association, Pose, Pose]:
    a = associate(est, ref, max_dt=max_dt, offset=offset, t_start=t_start, t_end=t_end)
    return a, est.world_from_cam[a.est_index], ref.world_from_cam[a.ref_index]


@dataclass(frozen=True)
class KittiResult:
    """The KITTI odometry metric (module docstring): one row per segment ``k``.

    Attributes:
        first_frame, last_frame: ``(K,)`` indices into the associated sequence.
        length_m: ``(K,)`` the segment length L (100 ... 800 m).
        trans_err: ``(K,)`` ``‖t‖ / L`` (a fraction: × 100 for %).
        rot_err: ``(K,)`` ``angle / L``, radians per metre.
        speed_mps: ``(K,)`` ``L / (0.1 (last − first + 1))``, the devkit's speed (10 Hz frames).
        timestamps: ``(K,)`` the estimate's time at the first frame (frame index without times).
        distance_m: ``(K,)`` the reference's path length from the start to the first frame.
    """

    first_frame: np.ndarray
    last_frame: np.ndarray
    length_m: np.ndarray
    trans_err: np.ndarray
    rot_err: np.ndarray
    speed_mps: np.ndarray
    timestamps: np.ndarray
    distance_m: np.ndarray
    lengths: tuple[float, ...] = KITTI_LENGTHS

    @property
    def trans_pct(self) -> float:
        """Mean ``t_err`` over all segments, %."""
        return float(100.0 * np.mean(self.trans_err))

    @property
    def rot_deg_per_100m(self) -> float:
        """Mean ``r_err`` over all segments, degrees per 100 m."""
        return float(np.rad2deg(np.mean(self.rot_err)) * 100.0)

    @staticmethod
    def _row(t: np.ndarray, r: np.ndarray) -> dict[str, Any]:
        return {"trans_pct": float(100.0 * np.mean(t)), "rot_deg_per_100m": float(np.rad2deg(np.mean(r)) * 100.0),
                "segments": int(t.size)}

    def to_dict(self) -> dict[str, Any]:
        """``{"trans_pct", "rot_deg_per_100m", "segments", "lengths": {"100": ROW, ...}, "speeds": {"2": ROW, ...}}``.

        ``ROW = {"trans_pct", "rot_deg_per_100m", "segments"}``: the means over the segments of that length (every
        length with a segment), and, as the devkit's speed plot, over the segments within 2 m/s of each speed
        2, 4, ..., 24 m/s that has at least 3 (``"speeds"`` keys in m/s; ``"speed_kmh"`` in each row).
        """
        lengths: dict[str, Any] = {}
        for L in self.lengths:
            sel = np.abs(self.length_m - L) < 1.0
            if sel.any():
                lengths[f"{L:g}"] = self._row(self.trans_err[sel], self.rot_err[sel])
        speeds: dict[str, Any] = {}
        for v in range(2, 25, 2):
            sel = np.abs(self.speed_mps - v) < 2.0
            if sel.sum() >= 3:
                speeds[str(v)] = {**self._row(self.trans_err[sel], self.rot_err[sel]), "speed_kmh": v * 3.6}
        return {"trans_pct": self.trans_pct, "rot_deg_per_100m": self.rot_deg_per_100m,
                "segments": int(self.trans_err.size), "lengths": lengths, "speeds": speeds}


def _kitti_from(est_a: Pose, ref_a: Pose, stamps: np.ndarray, lengths: tuple[float, ...] = KITTI_LENGTHS,
                step: int = 10) -> KittiResult:
    dist = _path_lengths(ref_a.translation)
    n = dist.size
    firsts, lasts, lens = [], [], []
    for f in range(0, n, step):
        for L in lengths:
            beyond = np.flatnonzero(dist[f:] > dist[f] + L)
            if beyond.size:
                firsts.append(f)
                lasts.append(f + int(beyond[0]))
                lens.append(L)
    if not firsts:
        raise PosekitError(f"kitti: the reference's path ({dist[-1]:.1f} m over {n} associated frames) is shorter "
                           f"than the shortest KITTI segment ({min(lengths):g} m)")
    f_i, l_i, L_a = np.array(firsts, np.intp), np.array(lasts, np.intp), np.array(lens, np.float64)
    err = (est_a[f_i].inverse() @ est_a[l_i]).inverse() @ (ref_a[f_i].inverse() @ ref_a[l_i])
    t_err = np.linalg.norm(err.translation, axis=1) / L_a
    r_err = Q.angle(err.quat) / L_a
    speed = L_a / (0.1 * (l_i - f_i + 1))
    return KittiResult(f_i, l_i, L_a, t_err, r_err, speed, stamps[f_i], dist[f_i], tuple(lengths))


def kitti(
    est: Trajectory, ref: Trajectory, max_dt: float = 0.01, offset: float = 0.0,
    t_start: float | None = None, t_end: float | None = None,
) -> KittiResult:
    """The KITTI odometry devkit's metric on the associated frames (no alignment; module docstring).

    Segments of 100, 200, ..., 800 m of reference path start at every 10th associated frame. Raises when the
    reference's path is shorter than 100 m. ``.trans_pct`` (%) and ``.rot_deg_per_100m`` are the headline
    figures; ``.to_dict()`` is ``posekit eval --kitti``'s ``"kitti"`` object.
    """
    est, ref = as_trajectory(est, "est"), as_trajectory(ref, "ref")
    a, est_a, ref_a = _associated(est, ref, _check_float(max_dt, "max_dt", True), offset, t_start, t_end)
    return _kitti_from(est_a, ref_a, est.timestamps[a.est_index])


# ---------------------------------------------------------------------------------------------- rpg segments
SEGMENT_ERRORS = ("trans_m", "trans_pct", "rot_deg", "rot_deg_per_m", "yaw_deg", "gravity_deg")


def _zyx(R: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(α, β, γ)`` of ``R = R_z(α) R_y(β) R_x(γ)`` for ``(..., 3, 3)`` matrices, radians."""
    beta = np.arcsin(np.clip(-R[..., 2, 0], -1.0, 1.0))
    alpha = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    gamma = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    return alpha, beta, gamma


@dataclass(frozen=True)
class SegmentErrors:
    """rpg's relative errors of one sub-trajectory length (``(K,)`` arrays, one per pair ``(i, j)``)."""

    length_m: float
    pairs: np.ndarray  # (K, 2) indices into the associated sequence
    timestamps: np.ndarray  # (K,) the estimate's time at i
    distance_m: np.ndarray  # (K,) the reference's path length at i
    trans_m: np.ndarray
    trans_pct: np.ndarray
    rot_deg: np.ndarray
    rot_deg_per_m: np.ndarray
    yaw_deg: np.ndarray
    gravity_deg: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        """``{"length_m", "pairs": K, "trans_m": S, "trans_pct": S, "rot_deg": S, "rot_deg_per_m": S,
        "yaw_deg": S, "gravity_deg": S}`` with ``S`` all seven statistics."""
        d: dict[str, Any] = {"length_m": self.length_m, "pairs": int(self.pairs.shape[0])}
        for k in SEGMENT_ERRORS:
            d[k] = ErrorStats.of(getattr(self, k)).to_full_dict()
        return d


@dataclass(frozen=True)
class SegmentsResult:
    """rpg's relative error over sub-trajectories, one :class:`SegmentErrors` per length (module docstring)."""

    segments: tuple[SegmentErrors, ...]
    path_m: float  # the reference's whole path, m
    lengths_given: tuple[str, ...]  # as asked: "10%" or "25" (m)

    def to_dict(self) -> dict[str, Any]:
        """``{"path_m", "lengths_m": [...], "lengths": {"L": SegmentErrors.to_dict(), ...}}`` (keys ``f"{L:g}"``)."""
        return {"path_m": self.path_m, "lengths_m": [s.length_m for s in self.segments],
                "lengths": {f"{s.length_m:g}": s.to_dict() for s in self.segments}}


def parse_lengths(spec: Any) -> tuple[str, ...]:
    """Segment lengths as given: ``"10,20%"`` / ``"10%,20%"`` (percent of the path) or ``"5,10"`` (metres), or a
    sequence of numbers (metres) or strings; returns normalised tokens (``"10%"``, ``"5"``)."""
    if spec is None:
        return tuple(f"{p:g}%" for p in DEFAULT_SEGMENT_PERCENT)
    if isinstance(spec, str):
        parts = [p.strip() for p in spec.split(",") if p.strip()]
        pct_all = spec.strip().endswith("%")
        parts = [p if p.endswith("%") or not pct_all else p + "%" for p in parts]
    else:
        parts = [str(p).strip() for p in spec]
    out = []
    for p in parts:
        v = _check_float(p.rstrip("%"), "segments")
        if v <= 0 or (p.endswith("%") and v > 100):
            raise PosekitError(f"segments: expected a length > 0 m or a percentage in (0, 100], got {p!r}")
        out.append(f"{v:g}%" if p.endswith("%") else f"{v:g}")
    if not out:
        raise PosekitError(f"segments: no lengths in {spec!r}")
    return tuple(out)


def _segments_from(est_a: Pose, ref_a: Pose, stamps: np.ndarray, lengths: tuple[str, ...],
                   max_dist_frac: float = 0.2) -> SegmentsResult:
    dist = _path_lengths(ref_a.translation)
    total = float(dist[-1])
    if total <= 0:
        raise PosekitError("segments: the reference does not move (path length 0); no sub-trajectory lengths")
    out = []
    for tok in lengths:
        L = float(tok[:-1]) / 100.0 * total if tok.endswith("%") else float(tok)
        pairs = _nearest_ahead(dist, L, max_dist_frac * L)
        pairs = pairs[np.abs((dist[pairs[:, 1]] - dist[pairs[:, 0]]) - L) < max_dist_frac * L]
        if pairs.shape[0] == 0:
            raise PosekitError(f"segments: no sub-trajectory of {L:.3f} m ({tok}) within {max_dist_frac:g} L on the "
                               f"reference's {total:.3f} m path")
        i, j = pairs[:, 0], pairs[:, 1]
        e_c = (ref_a[i].inverse() @ ref_a[j]).inverse() @ (est_a[i].inverse() @ est_a[j])
        r_j = Q.to_matrix(est_a.quat[j])
        r_w = r_j @ Q.to_matrix(e_c.quat) @ np.swapaxes(r_j, -1, -2)
        alpha, beta, gamma = _zyx(r_w)
        tn = np.linalg.norm(e_c.translation, axis=1)
        rot = np.rad2deg(Q.angle(e_c.quat))
        out.append(SegmentErrors(L, pairs, stamps[i], dist[i], tn, tn / L * 100.0, rot, rot / L,
                                 np.rad2deg(np.abs(alpha)), np.rad2deg(np.hypot(beta, gamma))))
    return SegmentsResult(tuple(out), total, tuple(lengths))


def segments(
    est: Trajectory, ref: Trajectory, lengths: Any = None, align: str = "none",  # noqa: A002
    max_dt: float = 0.01, offset: float = 0.0, align_frames: int | None = None,
    t_start: float | None = None, t_end: float | None = None,
) -> SegmentsResult:
    """rpg_trajectory_evaluation's relative error over sub-trajectories (module docstring).

    Args:
        lengths: ``"10,20,30,40,50%"`` (the default: % of the reference's path), ``"5,10"`` (metres), or a
            sequence of metres / ``"N%"`` strings.
        align: the estimate's alignment first (as :func:`align`; relative errors do not change under a rigid
            alignment, but the yaw / gravity split is taken in the aligned world).

    Returns:
        :class:`SegmentsResult`; each length's errors in m, % of L, deg, deg/m, yaw deg and gravity deg.
    """
    ref = as_trajectory(ref, "ref")
    toks = parse_lengths(lengths)
    al = _align(est, ref, align, max_dt=max_dt, offset=offset, align_frames=align_frames, t_start=t_start,
                t_end=t_end)
    a = al.association
    return _segments_from(al.trajectory.world_from_cam[a.est_index], ref.world_from_cam[a.ref_index],
                          al.trajectory.timestamps[a.est_index], toks)


@dataclass(frozen=True)
class EvalResult:
    """APE and RPE of one estimate against one reference, with one association and one alignment."""

    ape: APEResult
    rpe: RPEResult
    align: str
    max_dt: float
    kitti: KittiResult | None = None
    segments: SegmentsResult | None = None
    options: dict[str, Any] | None = None  # the non-default options among align_frames, t_start, t_end, RPE's

    @property
    def pairs(self) -> int:
        """Number of associated frames."""
        return len(self.ape.association)

    @property
    def alignment(self) -> Alignment:
        return self.ape.alignment

    def to_dict(self) -> dict[str, Any]:
        """``{"pairs": N, "ape": {"rot_deg": S, "trans_m": S}, "rpe": {"rot_deg": S, "trans_m": S}, ...}``.

        ``S = {"rmse", "mean", "median", "max"}`` (degrees / metres). Further top-level keys: ``"align"``
        (method), ``"scale"`` (the sim3 scale, 1 otherwise), ``"max_dt"`` (s), ``"rpe_pairs"`` (number of RPE
        pairs), ``"delta"`` and ``"delta_unit"``. Only when asked for: ``"kitti"`` (:meth:`KittiResult.to_dict`),
        ``"segments"`` (:meth:`SegmentsResult.to_dict`) and the non-default options (``"align_frames"``,
        ``"all_pairs"``, ``"delta_tol"``, ``"pairs_from"``, ``"t_start"``, ``"t_end"``).
        """
        out: dict[str, Any] = {
            "pairs": self.pairs,
            "ape": self.ape.to_dict(),
            "rpe": self.rpe.to_dict(),
            "align": self.align,
            "scale": float(self.alignment.scale),
            "max_dt": self.max_dt,
            "rpe_pairs": int(self.rpe.pairs.shape[0]),
            "delta": self.rpe.delta,
            "delta_unit": self.rpe.delta_unit,
        }
        out.update(self.options or {})
        if self.kitti is not None:
            out["kitti"] = self.kitti.to_dict()
        if self.segments is not None:
            out["segments"] = self.segments.to_dict()
        return out


def evaluate(
    est: Trajectory,
    ref: Trajectory,
    align: str = "none",  # noqa: A002 - the name the API fixes
    max_dt: float = 0.01,
    delta: float = 1,
    delta_unit: str = "frames",
    offset: float = 0.0,
    *,
    align_frames: int | None = None,
    all_pairs: bool = False,
    delta_tol: float = 0.1,
    pairs_from: str = "estimate",
    t_start: float | None = None,
    t_end: float | None = None,
    kitti: bool = False,
    segments: Any = None,
) -> EvalResult:
    """APE and RPE (module docstring) with one association and alignment; ``.to_dict()`` is the JSON of
    ``posekit eval --json``.

    Args (besides :func:`ape` / :func:`rpe`'s):
        kitti: also the KITTI metric (:func:`kitti`: on the associated frames, unaligned).
        segments: also rpg's relative errors over sub-trajectories (:func:`segments`, on the aligned estimate):
            True for the default lengths (10 ... 50 % of the path), or the lengths (see :func:`parse_lengths`).
    """
    ref = as_trajectory(ref, "ref")
    m = _check_method(align)
    d, unit = _check_delta(delta, delta_unit)
    tol = _check_float(delta_tol, "delta_tol", positive=True)
    src = _check_pairs_from(pairs_from)
    seg_toks = None if segments is None or segments is False else parse_lengths(None if segments is True
                                                                                 else segments)
    alignment = _align(est, ref, m, max_dt=max_dt, offset=offset, align_frames=align_frames, t_start=t_start,
                       t_end=t_end)
    a = alignment.association
    est_raw = as_trajectory(est, "est")
    kit = (_kitti_from(est_raw.world_from_cam[a.est_index], ref.world_from_cam[a.ref_index],
                       est_raw.timestamps[a.est_index]) if kitti else None)
    seg = (_segments_from(alignment.trajectory.world_from_cam[a.est_index], ref.world_from_cam[a.ref_index],
                          alignment.trajectory.timestamps[a.est_index], seg_toks) if seg_toks else None)
    defaults = {"align_frames": None, "all_pairs": False, "delta_tol": 0.1, "pairs_from": "estimate",
                "t_start": None, "t_end": None}
    given = {"align_frames": None if align_frames is None else alignment.frames, "all_pairs": bool(all_pairs),
             "delta_tol": tol, "pairs_from": src, "t_start": t_start, "t_end": t_end}
    opts = {k: v for k, v in given.items() if v != defaults[k]}
    return EvalResult(_ape_from(alignment, ref), _rpe_from(alignment, ref, d, unit, bool(all_pairs), tol, src), m,
                      float(max_dt), kit, seg, opts)

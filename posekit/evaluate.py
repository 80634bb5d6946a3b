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
* **Statistics** (:class:`ErrorStats`): rmse ``sqrt(mean(e²))``, mean, median, max, min, std (population),
  as evo's.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import quat as Q
from .choices import AlignMethod, DeltaUnit, names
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
    "evaluate",
    "ALIGN_METHODS",
]

ALIGN_METHODS = names(AlignMethod)
DELTA_UNITS = names(DeltaUnit)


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


def associate(est: Trajectory, ref: Trajectory, max_dt: float = 0.01, offset: float = 0.0) -> Association:
    """Match estimate and reference frames by timestamp (evo's association).

    Each frame of the shorter trajectory (the estimate when both have the same length) is matched to the
    frame of the other whose timestamp is nearest to it, comparing ``t_ref`` with ``t_est + offset``; pairs
    more than ``max_dt`` seconds apart are dropped. Several frames of the shorter trajectory may match the same
    frame of the longer one, as in evo.

    Args:
        est, ref: trajectories, timestamps in seconds.
        max_dt: largest accepted time difference, seconds (≥ 0).
        offset: seconds added to the estimate's timestamps before matching.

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
    t_ref = ref.timestamps
    ei, ri, dt = match_nearest(t_est, t_ref, max_dt)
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
        raise PosekitError(f"align: expected one of {', '.join(ALIGN_METHODS)}, got {method!r}")
    return m


def align(
    est: Trajectory, ref: Trajectory, method: str = "se3", max_dt: float = 0.01, offset: float = 0.0
) -> Alignment:
    """Align the estimate onto the reference by Umeyama on associated camera centres (see module docstring).

    Args:
        est, ref: trajectories; frames are associated with :func:`associate` (``max_dt``, ``offset``).
        method: ``"none"`` (identity), ``"se3"`` (rotation + translation) or ``"sim3"`` (and scale).

    Returns:
        :class:`Alignment` with ``rotation``, ``translation``, ``scale`` and the aligned whole estimate.

    The centres alone fix the rotation only when they span a plane: for collinear centres the rotation about
    the line is arbitrary, for coincident ones (a camera that only turns) ``se3`` gives ``R = I`` and ``sim3``
    raises — as evo's Umeyama does.
    """
    m = _check_method(method)
    est, ref = as_trajectory(est, "est"), as_trajectory(ref, "ref")
    assoc = associate(est, ref, max_dt=max_dt, offset=offset)
    if m == "none":
        rot, t, s = np.eye(3), np.zeros(3), 1.0
    else:
        if len(assoc) < 3:
            raise PosekitError(f"align: {m} alignment needs at least 3 associated frames, got {len(assoc)}")
        rot, t, s = umeyama(est.positions[assoc.est_index], ref.positions[assoc.ref_index], m == "sim3")
    out = Alignment(m, rot, t, s, est, assoc)
    if m != "none":
        out = Alignment(m, rot, t, s, out.apply(est), assoc)
    return out


_align = align  # the functions below take a parameter named ``align`` (the method), as the API fixes


# ---------------------------------------------------------------------------------------------- statistics
@dataclass(frozen=True)
class ErrorStats:
    """Statistics of an error array (evo's): rmse, mean, median, max, min, std (population)."""

    rmse: float
    mean: float
    median: float
    max: float
    min: float
    std: float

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
        )

    def __getitem__(self, key: str) -> float:
        """``stats["rmse"]`` is ``stats.rmse`` (for any of the six names)."""
        if key not in ("rmse", "mean", "median", "max", "min", "std"):
            raise KeyError(key)
        return float(getattr(self, key))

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
) -> APEResult:
    """Absolute pose error after association and alignment (module docstring; evo's ``evo_ape``)."""
    ref = as_trajectory(ref, "ref")
    return _ape_from(_align(est, ref, align, max_dt=max_dt, offset=offset), ref)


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


def _pair_ids(poses: Pose, delta: float, delta_unit: str) -> np.ndarray:
    n = poses.shape[0]
    if delta_unit == "frames":
        ids = np.arange(0, n, int(delta))
    elif delta_unit == "meters":
        ids = _accumulated_ids(np.linalg.norm(np.diff(poses.translation, axis=0), axis=1), delta)
    else:
        step = Q.angle_between(poses.quat[:-1], poses.quat[1:])
        ids = _accumulated_ids(np.rad2deg(step) if delta_unit == "degrees" else step, delta)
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


def _rpe_from(alignment: Alignment, ref: Trajectory, delta: float, delta_unit: str) -> RPEResult:
    a = alignment.association
    est_a = alignment.trajectory.world_from_cam[a.est_index]
    ref_a = ref.world_from_cam[a.ref_index]
    pairs = _pair_ids(est_a, delta, delta_unit)
    if pairs.shape[0] == 0:
        raise PosekitError(
            f"rpe: delta = {delta:g} {delta_unit} leaves no pair among {len(a)} associated frames; use a smaller delta"
        )
    i, j = pairs[:, 0], pairs[:, 1]
    ref_rel = ref_a[i].inverse() @ ref_a[j]
    est_rel = est_a[i].inverse() @ est_a[j]
    err = ref_rel.inverse() @ est_rel
    rot = np.rad2deg(Q.angle(err.quat))
    trans = np.linalg.norm(err.translation, axis=1)
    ts = alignment.trajectory.timestamps[a.est_index][j]
    return RPEResult(rot, trans, pairs, ts, delta, delta_unit, a, alignment)


def rpe(
    est: Trajectory,
    ref: Trajectory,
    delta: float = 1,
    delta_unit: str = "frames",
    align: str = "none",  # noqa: A002 - the name the API fixes
    max_dt: float = 0.01,
    offset: float = 0.0,
) -> RPEResult:
    """Relative pose error between pairs of associated frames (module docstring; evo's ``evo_rpe``).

    Args:
        delta, delta_unit: pair spacing, ``"frames"`` (whole number ≥ 1), ``"meters"`` of travelled path or
            ``"degrees"`` / ``"radians"`` of accumulated rotation (at most 180° / π).
        align: alignment applied to the estimate first (``"sim3"`` changes the translation errors by its scale).
    """
    ref = as_trajectory(ref, "ref")
    d, unit = _check_delta(delta, delta_unit)
    return _rpe_from(_align(est, ref, align, max_dt=max_dt, offset=offset), ref, d, unit)


@dataclass(frozen=True)
class EvalResult:
    """APE and RPE of one estimate against one reference, with one association and one alignment."""

    ape: APEResult
    rpe: RPEResult
    align: str
    max_dt: float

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
        pairs), ``"delta"`` and ``"delta_unit"``.
        """
        return {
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


def evaluate(
    est: Trajectory,
    ref: Trajectory,
    align: str = "none",  # noqa: A002 - the name the API fixes
    max_dt: float = 0.01,
    delta: float = 1,
    delta_unit: str = "frames",
    offset: float = 0.0,
) -> EvalResult:
    """APE and RPE (module docstring) with one association and alignment; ``.to_dict()`` is the JSON of
    ``posekit eval --json``."""
    ref = as_trajectory(ref, "ref")
    m = _check_method(align)
    d, unit = _check_delta(delta, delta_unit)
    alignment = _align(est, ref, m, max_dt=max_dt, offset=offset)
    return EvalResult(_ape_from(alignment, ref), _rpe_from(alignment, ref, d, unit), m, float(max_dt))

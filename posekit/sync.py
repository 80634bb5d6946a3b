"""Timestamps: matching frames across trajectories, interpolating at times, and repeated or unordered stamps.

Every module that pairs frames by time asks here (:mod:`posekit.evaluate`, :mod:`posekit.smooth`,
:mod:`posekit.estimate`, :mod:`posekit.average`'s frame-by-frame averaging, the CLI), so one set of rules holds:

* :func:`nearest`: for each query time, the index of the nearest time of a sorted array. **Tie rule**: a query
  exactly half-way between two times takes the *earlier* one (as ``numpy.argmin`` of the distances would).
* :func:`match_nearest`: evo's association. Each frame of the shorter sequence (the first when both are as long)
  is paired with the nearest frame of the other; pairs more than ``max_dt`` apart are dropped (``dt <= max_dt``
  is kept). Several frames may pair with the same frame of the longer sequence.
* :func:`match_frames`: the same frames in two trajectories, by name when both have names, else by time within
  a tolerance (1 µs by default).
* :func:`group_frames`: frames of several trajectories grouped into one time line (frame-by-frame averaging).
* :func:`interpolate_at`: a trajectory's poses at given times (:meth:`posekit.Trajectory.interpolate`).
* :func:`average_trajectories`: several estimates of one trajectory with the same frames averaged frame by frame
  (frames of the inputs joined by time within a tolerance).
* :func:`average_at_times`: several estimates of one trajectory, at any rates and in any frames, resampled at
  common times by interpolation (never joined by nearest stamp), aligned, outlier inputs left out, averaged
  (``posekit average``); each frame counts its inputs in ``extras["inputs_averaged"]``.
* :func:`apply_stamp_policy`: the duplicate policy of the file readers (``duplicates="first" | "last" |
  "mean" | "error"``, and ``sort``). Real files repeat a stamp now and then; the repair is named and reported
  (a :class:`DuplicateTimestampsWarning` carrying a :class:`StampReport`), never silent. Decreasing stamps are
  an error unless ``sort=True``, which sorts stably before the duplicate policy applies.

All times are seconds, ``float64``.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._checks import as_float_array, as_timestamps
from .choices import Duplicates, InterpMethod, choose
from .errors import PosekitError

__all__ = [
    "nearest",
    "match_nearest",
    "match_frames",
    "group_frames",
    "FrameGroups",
    "interpolate_at",
    "average_trajectories",
    "AveragedTrajectory",
    "average_at_times",
    "AverageAtTimes",
    "InputReport",
    "AverageWarning",
    "INPUTS_AVERAGED",
    "apply_stamp_policy",
    "StampReport",
    "DuplicateTimestampsWarning",
    "Duplicates",
]


# ---------------------------------------------------------------------------------------------- matching
def nearest(times: Any, query: Any) -> np.ndarray:
    """Index into ``times`` (sorted, ``(N,)``, N ≥ 1) of the time nearest to each of ``query`` (any shape).

    A query exactly half-way between two times takes the earlier one. Returns ``intp`` indices of ``query``'s shape.
    """
    t = np.asarray(times, dtype=np.float64)
    x = np.asarray(query, dtype=np.float64)
    if t.ndim != 1 or t.shape[0] == 0:
        raise PosekitError(f"times: expected a non-empty 1-D array of times, got shape {t.shape}")
    k = np.searchsorted(t, x)
    lo = np.clip(k - 1, 0, len(t) - 1)
    hi = np.clip(k, 0, len(t) - 1)
    take_lo = np.abs(t[lo] - x) <= np.abs(t[hi] - x)
    return np.where(take_lo, lo, hi).astype(np.intp)


def match_nearest(t_a: Any, t_b: Any, max_dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """evo's association of two sorted time arrays ``(Na,)``, ``(Nb,)``.

    Each time of the shorter array (``t_a`` when both are as long) is paired with the nearest time of the other
    (:func:`nearest`); pairs with ``|t_b[ib] − t_a[ia]| > max_dt`` are dropped.

    Returns:
        ``(ia, ib, dt)``: indices into ``t_a`` and ``t_b`` (``intp``) and the absolute differences, seconds,
        ordered along the shorter array. Empty when nothing pairs.
    """
    a = np.asarray(t_a, dtype=np.float64)
    b = np.asarray(t_b, dtype=np.float64)
    if len(a) > len(b):  # b is the shorter: pair each of its times into a
        ib = np.arange(len(b))
        ia = nearest(a, b)
    else:
        ia = np.arange(len(a))
        ib = nearest(b, a)
    dt = np.abs(b[ib] - a[ia])
    keep = dt <= max_dt
    return ia[keep].astype(np.intp), ib[keep].astype(np.intp), dt[keep]


def match_frames(a: Any, b: Any, tolerance: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """The frames two trajectories have in common: ``(ia, ib)`` index arrays, in ``a``'s order.

    By name when both have names (each name of ``a`` found in ``b``); else by time: each frame of ``a`` with the
    nearest frame of ``b`` when they are at most ``tolerance`` seconds apart.
    """
    if a.names is not None and b.names is not None:
        pos = {n: i for i, n in enumerate(b.names)}
        ia = [i for i, n in enumerate(a.names) if n in pos]
        ib = [pos[a.names[i]] for i in ia]
        return np.array(ia, dtype=np.intp), np.array(ib, dtype=np.intp)
    if len(a) == 0 or len(b) == 0:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    j = nearest(b.timestamps, a.timestamps)
    ok = np.abs(b.timestamps[j] - a.timestamps) <= tolerance
    return np.flatnonzero(ok).astype(np.intp), j[ok]


@dataclass(frozen=True)
class FrameGroups:
    """Frames of ``M`` trajectories on one time line (:func:`group_frames`).

    Attributes:
        times: ``(G,)`` the mean timestamp of each group's members, seconds.
        member: ``(G, M)`` index of each input's frame in the group, −1 where the input has none.
        count: ``(G,)`` members per group.
    """

    times: np.ndarray
    member: np.ndarray
    count: np.ndarray


def group_frames(timestamps: Sequence[Any], tolerance: float) -> FrameGroups:
    """Group the frames of several trajectories by time.

    All frames are sorted by time (input order on equal times). A frame joins the current group while it lies
    within ``tolerance`` seconds of the group's first frame and its input is not in the group yet; otherwise it
    starts a new group.

    Args:
        timestamps: one sorted ``(N_k,)`` time array per input, seconds.
        tolerance: seconds (≥ 0).
    """
    import math

    t_all = np.concatenate([np.asarray(t, dtype=np.float64) for t in timestamps])
    src = np.concatenate([np.full(len(t), k) for k, t in enumerate(timestamps)])
    idx = np.concatenate([np.arange(len(t)) for t in timestamps])
    order = np.lexsort((src, t_all))
    t_all, src, idx = t_all[order], src[order], idx[order]
    groups: list[dict[int, int]] = []
    times: list[list[float]] = []
    start = -math.inf
    for tt, s, i in zip(t_all.tolist(), src.tolist(), idx.tolist(), strict=True):
        if groups and tt - start <= tolerance and s not in groups[-1]:
            groups[-1][s] = i
            times[-1].append(tt)
        else:
            groups.append({s: i})
            times.append([tt])
            start = tt
    member = np.full((len(groups), len(timestamps)), -1, dtype=np.int64)
    for g, grp in enumerate(groups):
        for s, i in grp.items():
            member[g, s] = i
    return FrameGroups(np.array([sum(v) / len(v) for v in times]), member, (member >= 0).sum(axis=1))


def interpolate_at(trajectory: Any, times: Any, method: str = "squad", extrapolate: bool = False) -> Any:
    """``trajectory``'s poses at ``times`` (seconds, strictly increasing): :meth:`posekit.Trajectory.interpolate`
    with ``method`` (:class:`~posekit.choices.InterpMethod`)."""
    from .trajectory import as_trajectory

    return as_trajectory(trajectory).interpolate(times, method=choose(InterpMethod, method, "method"),
                                                 extrapolate=extrapolate)


# ---------------------------------------------------------------------------------------------- duplicates
# The extras entry of exact integer nanosecond stamps (bags, and TUM / EuRoC text at Unix-time scale): the readers
# keep the file's stamps there, since float64 seconds near 1.7e9 s resolve only about 0.24 µs.
STAMP_NS = "stamp_ns"

@dataclass(frozen=True)
class StampReport:
    """What :func:`apply_stamp_policy` did to a table of stamps read from ``source``.

    Attributes:
        source: the file (and topic) the stamps came from.
        policy: the duplicate policy applied.
        dropped: rows removed (merged into their first, or replaced by their last or mean).
        first_repeat: where the first repeated stamp is (``"file:LINE"``), or None.
        sorted_rows: rows that ``sort=True`` moved (0 when the stamps were in order).
    """

    source: str
    policy: Duplicates
    dropped: int
    first_repeat: str | None
    sorted_rows: int = 0

    def message(self) -> str:
        """One line for stderr: the file, how many lines were dropped and the first one."""
        parts = []
        if self.sorted_rows:
            parts.append(f"sorted {self.sorted_rows} out-of-order line(s)")
        if self.dropped:
            verb = {"first": "kept the first", "last": "kept the last", "mean": "averaged"}.get(self.policy.value, "")
            parts.append(
                f"{self.dropped} line(s) repeat an earlier timestamp (first at {self.first_repeat}); "
                f"{verb} of each repeated stamp (duplicates={self.policy.value!r})"
            )
        return f"{self.source}: " + "; ".join(parts)

    def to_dict(self) -> dict[str, Any]:
        return {"policy": self.policy.value, "dropped": self.dropped, "first_repeat": self.first_repeat,
                "sorted": self.sorted_rows}


class DuplicateTimestampsWarning(UserWarning):
    """Warned by the readers when they repeated or sorted stamps; ``.report`` is the :class:`StampReport`."""

    def __init__(self, report: StampReport):
        super().__init__(report.message())
        self.report = report


def _default_where(i: int) -> str:
    return f"row {i}"


def apply_stamp_policy(
    timestamps: Any,
    quats: Any,
    positions: Any,
    *,
    duplicates: Any = Duplicates.FIRST,
    sort: bool = False,
    source: str = "<input>",
    where: Callable[[int], str] = _default_where,
    covariance: Any = None,
    names: Sequence[str] | None = None,
    extras: Mapping[str, Any] | None = None,
    warn: bool = True,
) -> tuple[Any, StampReport]:
    """A :class:`~posekit.Trajectory` from rows read in file order, applying the duplicate policy.

    Args:
        timestamps: ``(N,)`` seconds, finite, in file order.
        quats: ``(N, 4)`` ``world_from_cam`` quaternions ``[w, x, y, z]`` (unit).
        positions: ``(N, 3)`` camera centres.
        duplicates: a :class:`~posekit.choices.Duplicates`: ``"first"`` / ``"last"`` keep that row of each run of
            equal stamps; ``"mean"`` averages the run (Markley rotation average, mean position, mean covariance,
            first name, mean of numeric extras); ``"error"`` raises on the first repeat.
        sort: sort the rows by time first (stably: equal stamps keep their file order). Without it a decreasing
            stamp is an error naming the row and suggesting ``sort``.
        source: the file (and topic) for messages; ``where(i)`` names row ``i`` (``"file:LINE"``).
        covariance, names, extras: optional per-row data ``(N, 6, 6)``, ``N`` strings, arrays with first dimension N.
        warn: warn a :class:`DuplicateTimestampsWarning` when rows were dropped or sorted.

    Returns:
        ``(trajectory, report)``.

    Raises:
        PosekitError: a decreasing stamp without ``sort``, or a repeat with ``duplicates="error"``, naming the row.
    """
    from .pose import Pose
    from .trajectory import Trajectory

    policy = choose(Duplicates, duplicates, "duplicates")
    t = as_float_array(timestamps, "timestamps").astype(np.float64, copy=False)
    q = np.asarray(quats, dtype=np.float64)
    p = np.asarray(positions, dtype=np.float64)
    n = t.shape[0]
    cov = None if covariance is None else np.asarray(covariance, dtype=np.float64)
    ex = {k: np.asarray(v) for k, v in (extras or {}).items()}
    nm = None if names is None else list(names)
    rows = np.arange(n)
    moved = 0
    step = np.diff(t)
    if n > 1 and (step < 0).any():
        if not sort:
            i = int(np.flatnonzero(step < 0)[0]) + 1
            raise PosekitError(
                f"{where(i)}: decreasing timestamp {t[i].item()!r} (previous {t[i - 1].item()!r} at {where(i - 1)}); "
                "timestamps must not decrease (sort them with --sort, or sort=True)"
            )
        rows = np.argsort(t, kind="stable")
        moved = int((rows != np.arange(n)).sum())
        step = np.diff(t[rows])
    # runs of equal stamps (in sorted order)
    starts = np.r_[0, np.flatnonzero(step != 0) + 1] if n else np.zeros(0, np.intp)
    dropped = n - len(starts)
    first_repeat = None
    if dropped:
        k = int(np.flatnonzero(step == 0)[0]) + 1  # position (in sorted order) of the first repeat
        first_repeat = where(int(rows[k]))
        if policy is Duplicates.ERROR:
            raise PosekitError(
                f"{first_repeat}: duplicate timestamp {t[rows[k]].item()!r} (also at {where(int(rows[k - 1]))}); "
                "timestamps must increase (duplicates='error'; use first, last or mean to repair)"
            )
    if policy is Duplicates.LAST:
        ends = np.r_[starts[1:], n] - 1
        pick = rows[ends]
    else:
        pick = rows[starts]
    tt, qq, pp = t[pick], q[pick], p[pick]
    cc = None if cov is None else cov[pick]
    xx = {key: v[pick] for key, v in ex.items()}
    names_out = None if nm is None else [nm[i] for i in pick]
    if policy is Duplicates.MEAN and dropped:
        from .average import average_rotations

        counts = np.diff(np.r_[starts, n])
        multi = np.flatnonzero(counts > 1)
        qq, pp = qq.copy(), pp.copy()
        cc = None if cc is None else cc.copy()
        for g in multi.tolist():
            members = rows[starts[g] : starts[g] + counts[g]]
            qq[g] = average_rotations(q[members], method="markley")
            pp[g] = p[members].mean(axis=0)
            if cc is not None:
                cc[g] = cov[members].mean(axis=0)  # type: ignore[index]
            for key, v in ex.items():  # numeric extras are averaged, but exact stamps keep the first (no rounding)
                if np.issubdtype(v.dtype, np.number) and key != STAMP_NS:
                    xx[key] = xx[key].astype(np.result_type(v.dtype, np.float64))
                    xx[key][g] = v[members].mean(axis=0)
    traj = Trajectory(as_timestamps(tt, "timestamps"), Pose(qq, pp), covariance=cc, names=names_out, extras=xx)
    report = StampReport(source, policy, int(dropped), first_repeat, moved)
    if warn and (dropped or moved):
        warnings.warn(DuplicateTimestampsWarning(report), stacklevel=3)
    return traj, report


# ---------------------------------------------------------------------------------------------- averaging
@dataclass(frozen=True)
class AveragedTrajectory:
    """Result of :func:`average_trajectories`.

    Attributes:
        trajectory: the averaged frames (``world_from_cam``), at the mean timestamp of each group's members.
        member: ``(G, M)`` index of each input's frame in each averaged frame, −1 where the input has none.
        method, loss: the average used (``loss`` is None unless ``method="robust"``).
    """

    trajectory: Any
    member: np.ndarray
    method: str
    loss: str | None

    @property
    def frames_in_all(self) -> int:
        """Averaged frames that every input has."""
        return int((self.member >= 0).all(axis=1).sum())

    @property
    def members(self) -> list[int]:
        """Frames each input contributed."""
        return [int(c) for c in (self.member >= 0).sum(axis=0)]


def average_trajectories(
    trajectories: Sequence[Any],
    *,
    method: str = "markley",
    loss: str | None = None,
    tolerance: float = 0.01,
    require_all: bool = False,
) -> AveragedTrajectory:
    """Average several estimates of one trajectory frame by frame.

    Frames are grouped by :func:`group_frames` (within ``tolerance`` seconds); each group's ``world_from_cam``
    poses are averaged by :func:`posekit.average.average_poses` with ``method`` (and ``loss`` for
    ``method="robust"``, default :data:`posekit.choices.DEFAULT_ROBUST_LOSS`). Groups that only some inputs
    have are averaged over those, or dropped with ``require_all``.

    Raises:
        PosekitError: an empty input, ``loss`` with a method other than robust, no frame left, or groups that
            collide in time at this tolerance.
    """
    from . import quat as Q
    from .average import average_poses
    from .choices import DEFAULT_ROBUST_LOSS, AverageMethod, RobustLoss
    from .pose import Pose
    from .trajectory import Trajectory, as_trajectory

    trajs = [as_trajectory(t, f"trajectories[{k}]") for k, t in enumerate(trajectories)]
    m = choose(AverageMethod, method, "method")
    if loss is not None and m is not AverageMethod.ROBUST:
        raise PosekitError(f"loss: loss applies to method 'robust', not method {m.value!r}")
    lo = choose(RobustLoss, loss if loss is not None else DEFAULT_ROBUST_LOSS, "loss") if m == "robust" else None
    if not trajs:
        raise PosekitError("trajectories: expected at least one trajectory")
    for k, tr in enumerate(trajs):
        if len(tr) == 0:
            raise PosekitError(f"trajectories[{k}]: has no frames")
    groups = group_frames([tr.timestamps for tr in trajs], tolerance)
    keep = groups.count == len(trajs) if require_all else groups.count > 0
    if not keep.any():
        raise PosekitError(f"average: no frame is in all {len(trajs)} inputs within tolerance {tolerance} s")
    times, member = groups.times[keep], groups.member[keep]
    if not np.all(np.diff(times) > 0):
        raise PosekitError(f"average: frames collide in time at tolerance {tolerance} s; use a smaller tolerance")
    G, M = member.shape
    quats = np.tile(Q.identity(), (G, M, 1))
    pos = np.zeros((G, M, 3))
    for k, tr in enumerate(trajs):
        have = member[:, k] >= 0
        quats[have, k] = tr.quats[member[have, k]]
        pos[have, k] = tr.positions[member[have, k]]
    weights = (member >= 0).astype(np.float64)
    kw: dict[str, Any] = {} if lo is None else {"loss": lo.value}
    mean = average_poses(Pose(quats, pos), weights=weights, method=m.value, axis=1, **kw)
    return AveragedTrajectory(Trajectory(times, mean), member, m.value, None if lo is None else lo.value)


# ---------------------------------------------------------------------------------------------- averaging at times
# The extras entry of an averaged trajectory: how many inputs each frame averaged (posekit JSON keeps it, EuRoC CSV
# writes it as a column).
INPUTS_AVERAGED = "inputs_averaged"
# Defaults of average_at_times: the outlier factor, the gap (in median frame intervals) an input is not interpolated
# across, and the residuals above which inputs that stay in are reported as disagreeing.
OUTLIER_FACTOR = 5.0
GAP_INTERVALS = 5.0
DISAGREE_ROTATION_DEG = 5.0
DISAGREE_POSITION_SHARE = 0.2


class AverageWarning(UserWarning):
    """Warned by :func:`average_at_times` for an input left out as an outlier, or inputs that disagree."""


@dataclass(frozen=True)
class InputReport:
    """How one input of :func:`average_at_times` took part.

    Attributes:
        index: its position among the inputs (0 is the reference).
        frames: common times at which it has a pose (inside its time span and not across a gap).
        used: whether it went into the average.
        outlier: whether the outlier rule flagged it (left out unless ``keep_outliers``).
        rotation_residual_rad, position_residual: median over the times at which at least two inputs have a pose of
            its rotation angle (radians) and centre distance (the trajectory's units) to the robust consensus of
            all inputs (per-frame geodesic L1 median of the orientations and geometric median of the centres);
            None when it shares no such time.
        rotation_residual_rmse_rad, position_residual_rmse: the RMS of the same residuals.
        rotation, translation, scale: the alignment applied to it, ``p ↦ s R p + t``, ``R_i ↦ R R_i`` (identity
            for the reference and for ``align="none"``).
    """

    index: int
    frames: int
    used: bool
    outlier: bool
    rotation_residual_rad: float | None
    position_residual: float | None
    rotation_residual_rmse_rad: float | None
    position_residual_rmse: float | None
    rotation: np.ndarray
    translation: np.ndarray
    scale: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: degrees for the rotation residuals, the alignment as ``rotation`` (3x3 rows), ``translation``,
        ``scale``."""

        def deg(x: float | None) -> float | None:
            return None if x is None else float(np.rad2deg(x))

        return {
            "index": self.index, "frames": self.frames, "used": self.used, "outlier": self.outlier,
            "residual_rotation_deg": {"median": deg(self.rotation_residual_rad),
                                      "rmse": deg(self.rotation_residual_rmse_rad)},
            "residual_position": {"median": self.position_residual, "rmse": self.position_residual_rmse},
            "alignment": {"rotation": self.rotation.tolist(), "translation": self.translation.tolist(),
                          "scale": self.scale},
        }


@dataclass(frozen=True)
class AverageAtTimes:
    """Result of :func:`average_at_times`.

    Attributes:
        trajectory: the average (``world_from_cam``) at the common times where at least one used input (every used
            input with ``require_all``) has a pose; ``extras["inputs_averaged"]`` counts the inputs of each frame.
        times: ``(G,)`` all the common times (before frames without inputs were dropped).
        available: ``(G, M)`` whether input k has a pose at common time g (before any input was left out).
        used: ``(G, M)`` whether it went into the average there (``available`` without the left-out inputs).
        kept: ``(G,)`` whether common time g is a frame of ``trajectory``.
        inputs: one :class:`InputReport` per input.
        method, loss, align, interpolation, outlier_factor: the settings used.
        warnings: the :class:`AverageWarning` messages (also warned).
    """

    trajectory: Any
    times: np.ndarray
    available: np.ndarray
    used: np.ndarray
    kept: np.ndarray
    inputs: list[InputReport]
    method: str
    loss: str | None
    align: str
    interpolation: str
    outlier_factor: float
    warnings: list[str]

    @property
    def left_out(self) -> list[int]:
        """Indices of the inputs left out (outliers)."""
        return [r.index for r in self.inputs if not r.used]

    @property
    def members(self) -> list[int]:
        """Output frames each input contributed to (0 for one left out)."""
        return [int(c) for c in self.used[self.kept].sum(axis=0)]

    @property
    def frames_in_all(self) -> int:
        """Output frames averaged from every used input."""
        n_used = sum(r.used for r in self.inputs)
        return int((self.trajectory.extras[INPUTS_AVERAGED] == n_used).sum())

    def to_dict(self) -> dict[str, Any]:
        """The figures of ``posekit average --json`` (without the paths)."""
        count = self.trajectory.extras[INPUTS_AVERAGED]
        return {
            "method": self.method, "loss": self.loss, "align": self.align, "interpolation": self.interpolation,
            "frames": len(self.trajectory), "frames_in_all": self.frames_in_all, "members": self.members,
            "inputs_averaged": {"min": int(count.min()), "max": int(count.max()),
                                "changes": int(np.count_nonzero(np.diff(count)))},
            "outlier_factor": self.outlier_factor, "left_out": self.left_out,
            "per_input": [r.to_dict() for r in self.inputs], "warnings": list(self.warnings),
        }


def _sample(tr: Any, times: np.ndarray, method: str, max_gap: float | None) -> tuple[np.ndarray, np.ndarray,
                                                                                     np.ndarray]:
    """``(ok (G,), quats (G, 4), positions (G, 3))``: ``tr`` interpolated at ``times`` inside its span, not across a
    gap longer than ``max_gap`` seconds (None: ``GAP_INTERVALS`` of its median frame interval); exact at its own
    frame times. Rows where ``ok`` is False hold the identity."""
    from . import quat as Q

    t = tr.timestamps
    G = times.shape[0]
    quats = np.tile(Q.identity(), (G, 1))
    pos = np.zeros((G, 3))
    j = np.clip(np.searchsorted(t, times, side="right") - 1, 0, len(t) - 1)
    exact = t[j] == times
    inside = (times >= t[0]) & (times <= t[-1])
    ok = exact.copy()
    if len(t) >= 2:
        gap = GAP_INTERVALS * float(np.median(np.diff(t))) if max_gap is None else max_gap
        nxt = np.minimum(j + 1, len(t) - 1)
        ok |= inside & (t[nxt] - t[j] <= gap)
        if ok.any():
            s = tr.interpolate(times[ok], method=method)
            quats[ok], pos[ok] = s.quats, s.positions
    elif ok.any():
        quats[ok], pos[ok] = tr.quats[j[ok]], tr.positions[j[ok]]
    return ok, quats, pos


def average_at_times(
    trajectories: Sequence[Any],
    times: Any = None,
    *,
    method: str = "markley",
    loss: str | None = None,
    align: str = "none",
    interpolation: str = "squad",
    max_gap: float | None = None,
    outlier_factor: float = OUTLIER_FACTOR,
    keep_outliers: bool = False,
    require_all: bool = False,
    names: Sequence[str] | None = None,
) -> AverageAtTimes:
    """Average several estimates of one trajectory at common times (``posekit average``).

    1. **Common times**: ``times`` (seconds, strictly increasing), or the timestamps of the first trajectory (the
       *reference*) when None.
    2. **Resampling**: every input is interpolated at the common times with
       :meth:`~posekit.trajectory.Trajectory.interpolate` (``interpolation``: ``"squad"``, ``"slerp"`` or
       ``"spline"``, orientations and centres with the curves documented there), exact at its own frame times. No
       extrapolation: at a time outside an input's span, or inside a gap of more than ``max_gap`` seconds between
       two of its frames (None: 5 times its median frame interval; ``inf``: no limit), the input has no pose and
       does not contribute. Inputs are never joined by nearest stamp, so inputs at different rates give every
       frame the same members wherever their spans overlap.
    3. **Alignment** (``align``): ``"se3"`` or ``"sim3"`` fits each input onto the reference by Umeyama
       (:func:`posekit.evaluate.umeyama`) on the camera centres at the common times both have, and applies it
       (``p ↦ s R p + t``, ``R_i ↦ R R_i``); ``"none"`` (default) takes the inputs as they are.
    4. **Outliers**: the robust consensus at each time is the geodesic L1 median of the orientations and the
       geometric median of the centres of the inputs that have a pose there. Each input's residual is the median,
       over the times at which at least two inputs have a pose, of its rotation angle and centre distance to that
       consensus. With at least three inputs that have residuals, an input whose rotation (or position) residual
       is more than ``outlier_factor`` times the median of the inputs' rotation (position) residuals, and above a
       floor of 1e-6 rad (1e-6 of the reference's size), is an outlier: it is left out of the average with an
       :class:`AverageWarning` (kept, and still reported, with ``keep_outliers``). The rule stands while fewer
       than half the inputs are outliers; with two inputs none can be told apart.
    5. **Average**: at each common time, the poses of the used inputs that have one there are averaged by
       :func:`posekit.average.average_poses` (``method``, ``loss``). Times without any (with ``require_all``:
       without every used input) are dropped.

    An input left in whose median residual is above 5° or a fifth of the reference's RMS distance from its mean
    centre is reported with an :class:`AverageWarning` too (frames or scales that differ: try ``align``).
    ``names`` (one per input, file names say) name the inputs in messages instead of ``trajectories[k]``.

    Returns:
        :class:`AverageAtTimes`; its trajectory's ``extras["inputs_averaged"]`` counts each frame's inputs.

    Raises:
        PosekitError: no trajectory or an empty one, bad options, an alignment with fewer than 3 common times, or
            no frame left.
    """
    from . import quat as Q
    from ._checks import as_flag, as_real
    from .average import average_poses
    from .choices import DEFAULT_ROBUST_LOSS, AlignMethod, AverageMethod, RobustLoss
    from .evaluate import umeyama
    from .pose import Pose
    from .trajectory import Trajectory, as_trajectory

    trajs = [as_trajectory(t, f"trajectories[{k}]") for k, t in enumerate(trajectories)]
    label = [f"trajectories[{k}]" for k in range(len(trajs))] if names is None else [str(n) for n in names]
    if len(label) != len(trajs):
        raise PosekitError(f"names: expected {len(trajs)} names, one per trajectory, got {len(label)}")
    m = choose(AverageMethod, method, "method")
    if loss is not None and m is not AverageMethod.ROBUST:
        raise PosekitError(f"loss: loss applies to method 'robust', not method {m.value!r}")
    lo = choose(RobustLoss, loss if loss is not None else DEFAULT_ROBUST_LOSS, "loss") if m == "robust" else None
    al = choose(AlignMethod, align, "align")
    interp = choose(InterpMethod, interpolation, "interpolation")
    factor = as_real(outlier_factor, "outlier_factor", positive=True)
    if not factor > 1:
        raise PosekitError(f"outlier_factor: expected a number above 1, got {outlier_factor!r}")
    if max_gap is None:
        gap = None
    elif isinstance(max_gap, (float, np.floating)) and max_gap == np.inf:
        gap = np.inf
    else:
        gap = as_real(max_gap, "max_gap", positive=True)
    keep_outliers = as_flag(keep_outliers, "keep_outliers")
    require_all = as_flag(require_all, "require_all")
    if not trajs:
        raise PosekitError("trajectories: expected at least one trajectory")
    for k, tr in enumerate(trajs):
        if len(tr) == 0:
            raise PosekitError(f"{label[k]}: has no frames")
    T = trajs[0].timestamps if times is None else as_timestamps(times, "times")
    M, G = len(trajs), T.shape[0]
    avail = np.zeros((G, M), dtype=bool)
    quats = np.tile(Q.identity(), (G, M, 1))
    pos = np.zeros((G, M, 3))
    for k, tr in enumerate(trajs):
        avail[:, k], quats[:, k], pos[:, k] = _sample(tr, T, interp.value, gap)
    # alignment onto the reference at the times both have
    rots, trans, scales = [np.eye(3)] * M, [np.zeros(3)] * M, [1.0] * M
    if al is not AlignMethod.NONE:
        for k in range(1, M):
            both = avail[:, k] & avail[:, 0]
            if both.sum() < 3:
                raise PosekitError(
                    f"align: {label[k]} has a pose at {int(both.sum())} of the common times the reference has; "
                    f"{al.value} alignment needs at least 3"
                )
            try:
                R, t, s = umeyama(pos[both, k], pos[both, 0], al is AlignMethod.SIM3)
            except PosekitError as exc:
                raise PosekitError(f"align: {label[k]}: {exc}") from None
            have = avail[:, k]
            pos[have, k] = s * pos[have, k] @ R.T + t
            quats[have, k] = Q.multiply(Q.from_matrix(R), quats[have, k])
            rots[k], trans[k], scales[k] = R, t, float(s)
    # robust consensus and residuals
    count = avail.sum(axis=1)
    multi = count >= 2
    ref_pos = trajs[0].positions
    size = float(np.sqrt(np.mean(np.sum((ref_pos - ref_pos.mean(axis=0)) ** 2, axis=1))))
    # per input: median and RMS of the rotation (rad) and position residuals; NaN where it shares no such time
    rot_med, rot_rms, pos_med, pos_rms = (np.full(M, np.nan) for _ in range(4))
    if multi.any():
        w = avail[multi].astype(np.float64)
        # the consensus only places the residuals: 1e-9 (rad, and relative for the centres) is ample, and coincident
        # inputs (one aligned twice) slow the geometric median's last digits down
        cons = average_poses(Pose(quats[multi], pos[multi]), weights=w, method="median", axis=1, tol=1e-9,
                             max_iter=1000)
        ang = Q.angle_between(quats[multi], cons.quat[:, None, :])
        dist = np.linalg.norm(pos[multi] - cons.translation[:, None, :], axis=2)
        for k in range(M):
            a = avail[multi, k]
            if a.any():
                rot_med[k], rot_rms[k] = np.median(ang[a, k]), np.sqrt(np.mean(ang[a, k] ** 2))
                pos_med[k], pos_rms[k] = np.median(dist[a, k]), np.sqrt(np.mean(dist[a, k] ** 2))
    have_res = np.flatnonzero(~np.isnan(rot_med))
    outlier = np.zeros(M, dtype=bool)
    med_rot = med_pos = 0.0
    if len(have_res) >= 3:
        med_rot, med_pos = float(np.median(rot_med[have_res])), float(np.median(pos_med[have_res]))
        floor_pos = 1e-6 * max(size, 1.0)
        outlier[have_res] = (rot_med[have_res] > factor * max(med_rot, 1e-6)) | (
            pos_med[have_res] > factor * max(med_pos, floor_pos))
    used_input = [not (o and not keep_outliers) for o in outlier.tolist()]
    messages: list[str] = []
    for k in range(M):
        r_deg, p = float(np.rad2deg(rot_med[k])), float(pos_med[k])
        if outlier[k]:
            what = "kept (keep_outliers)" if keep_outliers else "left out"
            messages.append(
                f"{label[k]}: {what}: its median residual to the consensus, {r_deg:.3g} deg and {p:.3g} (position), "
                f"is more than {factor:g} times the inputs' median ({np.rad2deg(med_rot):.3g} deg, {med_pos:.3g})"
            )
        elif r_deg > DISAGREE_ROTATION_DEG or (size > 0 and p > DISAGREE_POSITION_SHARE * size):  # NaN: neither
            few = "" if len(have_res) >= 3 else f"; with {len(have_res)} inputs no outlier can be told apart"
            hint = "" if al is not AlignMethod.NONE else " (other world frames or scales? align='se3' or 'sim3')"
            messages.append(
                f"{label[k]}: disagrees with the consensus by a median {r_deg:.3g} deg and {p:.3g} (position, "
                f"against a reference RMS size of {size:.3g}){hint}{few}"
            )
    for msg in messages:
        warnings.warn(AverageWarning(msg), stacklevel=2)
    used = avail & np.array(used_input)[None, :]
    n_used = used.sum(axis=1)
    keep = n_used == sum(used_input) if require_all else n_used > 0
    if not keep.any():
        need = f"all {sum(used_input)} used inputs" if require_all else "any used input"
        raise PosekitError(f"average: no common time has a pose from {need}")
    w = used[keep].astype(np.float64)
    kw: dict[str, Any] = {} if lo is None else {"loss": lo.value}
    mean = average_poses(Pose(quats[keep], pos[keep]), weights=w, method=m.value, axis=1, **kw)
    traj = Trajectory(T[keep], mean, extras={INPUTS_AVERAGED: n_used[keep].astype(np.int64)},
                      has_times=trajs[0].has_times if times is None else True)
    def num(x: float) -> float | None:
        return None if np.isnan(x) else float(x)

    reports = [
        InputReport(k, int(avail[:, k].sum()), used_input[k], bool(outlier[k]), num(rot_med[k]), num(pos_med[k]),
                    num(rot_rms[k]), num(pos_rms[k]), rots[k], trans[k], scales[k])
        for k in range(M)
    ]
    return AverageAtTimes(traj, T, avail, used, keep, reports, m.value, None if lo is None else lo.value, al.value,
                          interp.value, factor, messages)

"""What a trajectory file holds: :func:`describe` gives the figures ``posekit info`` prints."""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .. import quat as Q
from ..sync import DuplicateTimestampsWarning
from .registry import detect_format, get_format

__all__ = ["describe", "TrajectoryInfo"]


@dataclass(frozen=True)
class TrajectoryInfo:
    """Figures of one trajectory file (or one bag topic).

    Attributes:
        path, format, topic: where it came from (``topic`` None outside bags).
        frames: poses after the duplicate policy ``first``; duration_s: last minus first stamp, seconds (None
        when the file holds no times: a KITTI file's frame index is not a time);
        rate_hz: mean frame rate ``(frames − 1) / duration`` (None for one frame or no times);
        path_length_m: summed distance between consecutive camera centres;
        total_rotation_deg: summed angle between consecutive orientations;
        repeated_stamps: lines dropped as repeats of an earlier stamp; unordered_stamps: lines out of time order;
        has_times: whether the file holds times (a KITTI file without times does not);
        has_covariance: whether it holds per-frame covariance;
        topics: for a bag, ``[{"name", "type", "count"}]`` of its pose topics; when no topic was chosen and the
            bag has several, each entry also holds that topic's figures (the keys above; ``"error"`` instead for
            a topic that cannot be read, an empty one say) and the file's own figures are None.
        tf_trees: for a bag read without a topic chosen, one entry per TF topic
            (:meth:`posekit.io.ros.TfTreeInfo.to_dict`: ``{"tf_topic", "frames", "roots", "links": [{"parent",
            "child", "static", "topic", "count", "rate_hz", "first_s", "last_s"}]}``); None otherwise.
    """

    path: str
    format: str
    frames: int | None
    duration_s: float | None
    rate_hz: float | None
    path_length_m: float | None
    total_rotation_deg: float | None
    repeated_stamps: int | None
    unordered_stamps: int | None
    has_times: bool | None
    has_covariance: bool | None
    topic: str | None = None
    topics: list[dict[str, Any]] = field(default_factory=list)
    tf_trees: list[dict[str, Any]] | None = None

    def to_dict(self) -> dict[str, Any]:
        """The attributes as a dict; ``tf_trees`` only for a bag read without a topic chosen."""
        d = dict(self.__dict__)
        if d["tf_trees"] is None:
            del d["tf_trees"]
        return d


def describe(path: str | os.PathLike[str], format: str | None = None, **options: Any) -> TrajectoryInfo:  # noqa: A002
    """Read ``path`` (sorting, keeping the first of repeated stamps, counting both) and give its figures. The
    repeated and unordered stamps are counted, not warned about; any other warning of the reader is passed on.

    ``options`` are the reader's (``topic=`` for a bag, ``times=`` or ``fps=`` for KITTI).
    """
    fmt = get_format(detect_format(path, format))
    topics: list[dict[str, Any]] = []
    if "topic" in fmt.read_options and options.get("topic") is None:
        return _describe_bag(path, fmt.name, options)
    if "topic" in fmt.read_options:
        from .ros import list_pose_topics

        topics = [{"name": t.name, "type": t.msgtype, "count": t.count} for t in list_pose_topics(path)]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", DuplicateTimestampsWarning)
        traj = fmt.read(path, duplicates="first", sort=True, **options)
    return _info(str(path), fmt.name, traj, caught, options.get("topic"), topics)


def _describe_bag(path: str | os.PathLike[str], fmt: str, options: dict[str, Any]) -> TrajectoryInfo:
    """A bag without a topic chosen, read in one pass (:func:`posekit.io.ros.scan_bag`): the file's figures are
    its one pose topic's when it has one, else None with each topic's figures in ``topics``; ``tf_trees`` holds
    the TF trees. A topic that cannot be read (an empty one) gets ``"error"`` in its entry instead of figures."""
    from ..errors import PosekitError
    from .ros import scan_bag

    scan = scan_bag(path, duplicates="first", sort=True)
    topics: list[dict[str, Any]] = [{"name": t.name, "type": t.msgtype, "count": t.count} for t in scan.topics]
    trees = [t.to_dict() for t in scan.trees]
    if len(topics) == 1:  # the file's figures are its one topic's (an unreadable one raises, as read_bag does)
        name = topics[0]["name"]
        if name in scan.errors:
            raise PosekitError(scan.errors[name])
        info = _info(str(path), fmt, scan.trajectories[name], scan.warnings[name], None, topics)
        return replace(info, tf_trees=trees)
    for t in topics:
        if t["name"] in scan.errors:
            t["error"] = scan.errors[t["name"]]
            continue
        d = _info(str(path), fmt, scan.trajectories[t["name"]], scan.warnings[t["name"]], t["name"], []).to_dict()
        t.update({k: v for k, v in d.items() if k not in ("path", "format", "topic", "topics", "tf_trees")})
    return TrajectoryInfo(str(path), fmt, None, None, None, None, None, None, None, None, None, topics=topics,
                          tf_trees=trees)


def _info(path: str, fmt: str, traj: Any, caught: list[warnings.WarningMessage], topic: str | None,
          topics: list[dict[str, Any]]) -> TrajectoryInfo:
    """The figures of ``traj``, read with the duplicate policy ``first`` and sorting; ``caught`` are the
    warnings of that read (repeated and unordered stamps counted, the others passed on)."""
    repeated = unordered = 0
    for w in caught:
        if isinstance(w.message, DuplicateTimestampsWarning):
            repeated += w.message.report.dropped
            unordered += w.message.report.sorted_rows
        else:  # the reader's other warnings (a bag read without covariance, say) still reach the user
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, source=w.source)
    n = len(traj)
    duration = float(traj.timestamps[-1] - traj.timestamps[0]) if n else 0.0
    steps = np.linalg.norm(np.diff(traj.positions, axis=0), axis=1) if n > 1 else np.zeros(0)
    turns = Q.angle_between(traj.quats[1:], traj.quats[:-1]) if n > 1 else np.zeros(0)
    return TrajectoryInfo(
        path=path, format=fmt, frames=n, duration_s=duration if traj.has_times else None,
        rate_hz=(n - 1) / duration if n > 1 and duration > 0 and traj.has_times else None,
        path_length_m=float(steps.sum()), total_rotation_deg=float(np.degrees(turns.sum())),
        repeated_stamps=repeated, unordered_stamps=unordered, has_times=traj.has_times,
        has_covariance=traj.covariance is not None, topic=topic, topics=topics,
    )

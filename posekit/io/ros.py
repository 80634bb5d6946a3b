"""ROS bags: ROS 1 ``.bag`` files, ROS 2 bag folders (sqlite3 ``.db3`` or MCAP storage with ``metadata.yaml``)
and bare ``.mcap`` files, read and written through the pure-Python ``rosbags`` package (imported only here,
inside the functions, so ``import posekit`` stays free of it).

Messages read, each giving one ``world_from_cam`` pose (``world`` = the message's header frame, ``cam`` = the pose's
body or the transform's child frame):

=========================================  =====================================  ==================
message type                               pose                                   covariance
=========================================  =====================================  ==================
``geometry_msgs/msg/PoseStamped``          ``pose``                               none
``geometry_msgs/msg/PoseWithCovarianceStamped``  ``pose.pose``                    ``pose.covariance``
``geometry_msgs/msg/TransformStamped``     ``transform``                          none
``nav_msgs/msg/Odometry``                  ``pose.pose``                          ``pose.covariance``
``tf2_msgs/msg/TFMessage`` (``/tf``)       a chain ``/tf:PARENT.CHILD``, below    none
=========================================  =====================================  ==================

**Times** are the messages' ``header.stamp`` (ROS 2 ``sec`` + ``nanosec``, ROS 1 ``secs`` + ``nsecs``), as float
seconds ``sec + nanosec * 1e-9`` (what evo computes); the exact integer nanoseconds ``sec * 10**9 + nanosec`` are
kept in ``trajectory.extras["stamp_ns"]`` (``int64``, one per frame), which :func:`write_bag` writes back, so a
bag → Trajectory → bag round trip keeps every stamp to the nanosecond (a float64 second count near 1.7e9 s
resolves only about 0.24 µs). Rows come in the bag's message order; the duplicate policy
(:func:`posekit.sync.apply_stamp_policy`, ``duplicates=`` and ``sort=``) applies to them, with rows named
``"FILE:TOPIC[i]"`` (``i`` = the 0-based index of the message on that topic, in bag order).

**Quaternions** are ROS's ``x, y, z, w``, converted to posekit's ``[w, x, y, z]`` here; a quaternion whose norm is
off 1 by more than :data:`posekit.io.QUAT_NORM_TOL` (an all-zero one, say) is an error naming the message.

**Covariance** (``PoseWithCovariance.covariance``): ROS stores a 6x6 row-major matrix over
``(x, y, z, rot_x, rot_y, rot_z)``, the rotation part about the fixed axes of the header frame. That is a
left (world-frame) rotation perturbation ``R_true = exp(δθ) R_est`` and a position error ``p_true = p_est + δp``
in the header frame, the same perturbations as :class:`~posekit.Trajectory`'s ``covariance`` but in the order
``[δp, δθ]``; posekit's is ``[δθ, δc]``. So the conversion swaps the blocks, ``C_posekit = P C_ros Pᵀ`` with
``P = [[0, I₃], [I₃, 0]]`` (and back: ``P`` is its own inverse). A message whose covariance is all zeros, or whose
first element is −1 (ROS's two ways of saying "unknown"), has no covariance; when every message of the topic has
none, the trajectory has none; when only some do, the trajectory has none and a :class:`UserWarning` says how many
messages lacked one. A NaN or infinite covariance is an error naming the message.

**TF chains** are named as evo names them, ``TOPIC:PARENT.CHILD`` (``/tf:odom.base_link``; the frames split at the
first ``.``; frame ids lose a leading ``/``, as tf2 strips it). The chain's transforms come from the TF topic
``TOPIC`` (dynamic) and from ``/tf_static`` (static, when the bag has it; the last transform of each pair wins);
the path from PARENT to CHILD through the TF tree may go up (an inverted link) as well as down. A chain is
sampled at the stamps of its dynamic link nearest the child (the child's stamps); every other dynamic link is
interpolated at those times as tf2 does (its transforms ordered by stamp, the first of repeated stamps kept; SLERP
for the rotation, linear for the translation), and a time outside such a link's stamp range is dropped (tf2's
extrapolation error, which evo skips too). A chain of static links only is one pose at the latest of their stamps.
The result is ``PARENT_from_CHILD`` (``world_from_cam`` with world = PARENT).

:func:`list_pose_topics` lists the topics of the types above with their message counts and, for each
``TFMessage`` topic, one entry per chain ``TOPIC:ANCESTOR.DESCENDANT`` of the TF tree (every frame pair that a
chain of downward links joins, which includes every (parent, child) pair seen directly), its count being the
number of poses the chain gives. Other pairs (inverse or sideways chains) can still be read by name.

Bad input (a truncated or corrupt bag, a topic of an unsupported type, an empty topic, an unknown topic, a TF chain
that never connects) raises :class:`~posekit.errors.PosekitError` with one line naming the file (and the topic);
rosbags' own exceptions never escape.

**Speed**: ``PoseStamped`` topics are decoded in bulk with numpy (:func:`decode_pose_stamped_cdr`,
:func:`decode_pose_stamped_ros1`, checked against rosbags' deserializer in the tests); in MCAP files (bare, or a
folder's uncompressed MCAP storage) and ROS 1 bags their records are also found by walking the file directly
(chunks decompressed, and for MCAP CRC-checked, by rosbags' own decompressors), in rosbags' message order, which
avoids rosbags' per-message iteration; anything that walk does not expect is left to rosbags. Other types go
through rosbags' deserializer message by message.

:func:`write_bag` writes ``geometry_msgs/msg/PoseStamped``, or ``PoseWithCovarianceStamped`` when the trajectory
has covariance: ``.mcap`` → one ROS 2 MCAP file; ``.bag`` → ROS 1; a path without suffix (or an existing empty
folder) → a ROS 2 bag folder (sqlite3 ``.db3`` + ``metadata.yaml``). The write is atomic.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import struct
import tempfile
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import quat as Q
from ..errors import PosekitError
from ..pose import Pose
from ..trajectory import Trajectory, as_trajectory
from . import _common
from ._common import check_unit_quats

__all__ = [
    "TopicInfo",
    "is_bag",
    "list_pose_topics",
    "read_bag",
    "write_bag",
    "ros_to_posekit_covariance",
    "posekit_to_ros_covariance",
    "POSE_MSGTYPES",
    "TF_MSGTYPE",
]

POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
POSE_COV_STAMPED = "geometry_msgs/msg/PoseWithCovarianceStamped"
TRANSFORM_STAMPED = "geometry_msgs/msg/TransformStamped"
ODOMETRY = "nav_msgs/msg/Odometry"
TF_MSGTYPE = "tf2_msgs/msg/TFMessage"
#: The message types read as one pose per message.
POSE_MSGTYPES = (POSE_STAMPED, POSE_COV_STAMPED, TRANSFORM_STAMPED, ODOMETRY)
TF_STATIC_TOPIC = "/tf_static"

# posekit [δθ, δc] index k takes ROS (x, y, z, rot_x, rot_y, rot_z) index _PERM[k]
_PERM = np.array([3, 4, 5, 0, 1, 2])


@dataclass(frozen=True)
class TopicInfo:
    """A pose-carrying topic of a bag (:func:`list_pose_topics`).

    Attributes:
        name: the topic (``/pose``), or a TF chain ``/tf:PARENT.CHILD``.
        msgtype: the ROS 2 style message type (``geometry_msgs/msg/PoseStamped``; ``tf2_msgs/msg/TFMessage`` for a
            chain).
        count: messages on the topic; for a chain, the poses it gives.
    """

    name: str
    msgtype: str
    count: int

    def describe(self) -> str:
        """``"/a (geometry_msgs/msg/PoseStamped, 100 msgs)"``."""
        return f"{self.name} ({self.msgtype}, {self.count} msgs)"


# ============================================================================================ conversions
def ros_to_posekit_covariance(cov_ros: Any) -> np.ndarray:
    """ROS ``(..., 6, 6)`` pose covariance over ``(x, y, z, rot_x, rot_y, rot_z)`` (rotation about the header frame's
    fixed axes) → posekit's ``(..., 6, 6)`` over ``[δθ, δc]`` (world-frame rotation first, then centre):
    ``C_posekit = P C_ros Pᵀ``, ``P = [[0, I₃], [I₃, 0]]``. Accepts the flat ``(..., 36)`` row-major form too."""
    c = np.asarray(cov_ros, dtype=np.float64)
    if c.shape[-1:] == (36,):
        c = c.reshape(c.shape[:-1] + (6, 6))
    if c.shape[-2:] != (6, 6):
        raise PosekitError(f"cov_ros: expected shape (..., 6, 6) or (..., 36), got {c.shape}")
    return c[..., _PERM[:, None], _PERM[None, :]]


def posekit_to_ros_covariance(cov: Any) -> np.ndarray:
    """The inverse of :func:`ros_to_posekit_covariance` (the same block swap): ``(..., 6, 6)`` → ``(..., 6, 6)``."""
    c = np.asarray(cov, dtype=np.float64)
    if c.shape[-2:] != (6, 6):
        raise PosekitError(f"cov: expected shape (..., 6, 6), got {c.shape}")
    return c[..., _PERM[:, None], _PERM[None, :]]


_stamp_seconds = _common.stamp_seconds  # ``sec + nanosec * 1e-9`` as evo computes it, from integer nanoseconds


# ============================================================================================ opening bags
def is_bag(path: str | os.PathLike[str]) -> bool:
    """True for a ROS 1 ``.bag`` file, an ``.mcap`` file, or a ROS 2 bag folder (``metadata.yaml`` with ``.db3``
    or ``.mcap`` storage beside it). Looks at names only (and the folder's listing), never at the content."""
    p = Path(path)
    if p.is_file():
        return p.suffix.lower() in (".bag", ".mcap")
    if p.is_dir() and (p / "metadata.yaml").is_file():
        return any(f.suffix.lower() in (".db3", ".mcap") for f in p.iterdir())
    return False


def _rosbags_error(exc: BaseException) -> str:
    msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{type(exc).__name__}: {msg}" if msg else type(exc).__name__


@contextlib.contextmanager
def _guard(path: Path, topic: str | None = None, what: str = "cannot be read as a ROS bag") -> Iterator[None]:
    """Turn anything rosbags raises on a corrupt or unsupported bag into one PosekitError line."""
    where = f"{path}:{topic}" if topic else f"{path}"
    try:
        yield
    except PosekitError:
        raise
    except (KeyboardInterrupt, MemoryError):
        raise
    except Exception as exc:  # rosbags raises many types on corrupt input (ReaderError, struct.error, ...)
        raise PosekitError(f"{where}: {what} ({_rosbags_error(exc)})") from None


class _Bag:
    """One opened bag: ``connections``, ``messages(connections)`` yielding ``(connection, log_ns, raw)``,
    ``deserialize(raw, msgtype)``; ``ros1`` tells the serialization."""

    def __init__(self, path: Path):
        from rosbags.typesys import Stores, get_typestore

        self.path = path
        self._stack = contextlib.ExitStack()
        self.ros1 = path.is_file() and path.suffix.lower() == ".bag"
        reader: Any
        if self.ros1:
            from rosbags.rosbag1 import Reader as Reader1

            reader = Reader1(path)
        else:
            from rosbags.rosbag2 import Reader as Reader2

            reader = Reader2(path)  # a bag folder, or a bare .mcap file
        reader.open()
        self._stack.callback(reader.close)
        self.connections = list(reader.connections)
        self.typestore = _typestore_from(self.connections, get_typestore(Stores.ROS1_NOETIC if self.ros1 else
                                                                         Stores.LATEST), self.ros1)
        self._messages = lambda conns: reader.messages(connections=conns)
        # the MCAP files, for the direct PoseStamped path: a bare .mcap, or a folder's uncompressed MCAP storage
        self.mcap_files: list[Path] = []
        storage: Any = getattr(reader, "storage", None)
        if type(storage).__name__ == "McapReader":
            self.mcap_files = [path]
        elif storage is not None:
            storages = list(getattr(storage, "storages", []))
            meta = getattr(storage, "metadata", None)
            if (storages and not getattr(meta, "compression_mode", "?")
                    and all(type(x).__name__ == "McapReader" for x in storages)):
                self.mcap_files = [Path(x.path) for x in storages]

    def close(self) -> None:
        self._stack.close()

    def messages(self, connections: Sequence[Any]) -> Iterator[tuple[Any, int, bytes]]:
        if not connections:
            return iter(())
        return iter(self._messages(list(connections)))

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        if self.ros1:
            return self.typestore.deserialize_ros1(raw, msgtype)
        return self.typestore.deserialize_cdr(raw, msgtype)

    def topics(self) -> dict[str, tuple[str, int, list[Any]]]:
        """topic → (msgtype, message count, connections)."""
        out: dict[str, tuple[str, int, list[Any]]] = {}
        for c in self.connections:
            typ, n, conns = out.get(c.topic, (c.msgtype, 0, []))
            out[c.topic] = (typ, n + int(c.msgcount), conns + [c])
        return out


def _typestore_from(connections: Sequence[Any], fallback: Any, ros1: bool) -> Any:
    """The typestore to deserialize the bag's messages: ``fallback`` (rosbags' ROS 1 Noetic or latest ROS 2 types)
    when it knows every message type posekit reads from the bag with the bag's hash (ROS 1 md5, ROS 2 RIHS01; a
    connection without one is taken on trust), else one built from the definitions the bag embeds, over rosbags'
    types for what they leave out (parsing them costs a few hundred ms, so it is done only when needed)."""
    from rosbags.interfaces import MessageDefinitionFormat
    from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

    wanted = set(POSE_MSGTYPES) | {TF_MSGTYPE}

    def known(c: Any) -> bool:
        if c.msgtype not in fallback.types:
            return False
        if not c.digest:
            return True
        have = fallback.generate_msgdef(c.msgtype)[1] if ros1 else fallback.hash_rihs01(c.msgtype)
        return bool(have == c.digest)

    if all(known(c) for c in connections if c.msgtype in wanted):
        return fallback
    typs: dict[str, Any] = {}
    for c in connections:
        if c.msgtype not in wanted:
            continue
        if c.msgdef.format == MessageDefinitionFormat.MSG:
            typs.update(get_types_from_msg(c.msgdef.data, c.msgtype))
        elif c.msgdef.format == MessageDefinitionFormat.IDL:
            sep = "=" * 80 + "\n"
            data = c.msgdef.data
            for idl in (data.split(sep)[1:] if data.startswith(f"{sep}IDL: ") else [data]):
                typs.update(get_types_from_idl(idl.split("\n", 1)[1] if idl.startswith("IDL: ") else idl))
    if not typs:
        return fallback
    store = get_typestore(Stores.EMPTY)
    # the bag's own definitions win: a type it defines otherwise than rosbags does (another distribution's, a
    # vendor's extra field) replaces rosbags' one instead of clashing with it
    store.register({name: fields for name, fields in fallback.fielddefs.items() if name not in typs})
    store.register(typs)
    return store


@contextlib.contextmanager
def _open(path: str | os.PathLike[str]) -> Iterator[_Bag]:
    p = Path(path)
    if not p.exists():
        raise PosekitError(f"{p}: no such file or folder")
    if not is_bag(p):
        raise PosekitError(
            f"{p}: not a ROS bag (expected a .bag or .mcap file, or a ROS 2 bag folder with metadata.yaml and "
            ".db3 or .mcap storage)"
        )
    with _guard(p):
        bag = _Bag(p)
    try:
        yield bag
    finally:
        with contextlib.suppress(Exception):
            bag.close()


# ============================================================================================ topics
def _match(name: str, wanted: str) -> bool:
    return name.lstrip("/") == wanted.lstrip("/")


def _direct_topics(bag: _Bag) -> list[TopicInfo]:
    return [TopicInfo(t, typ, n) for t, (typ, n, _) in sorted(bag.topics().items()) if typ in POSE_MSGTYPES]


def list_pose_topics(path: str | os.PathLike[str]) -> list[TopicInfo]:
    """The pose-carrying topics of a bag, sorted by name: one :class:`TopicInfo` per topic of a type in
    :data:`POSE_MSGTYPES` (count = its messages, possibly 0), then, for each ``tf2_msgs/msg/TFMessage`` topic
    other than ``/tf_static``, one per TF chain ``TOPIC:ANCESTOR.DESCENDANT`` of the tree its transforms and
    ``/tf_static``'s form (count = the poses :func:`read_bag` gives for it before the duplicate policy)."""
    p = Path(path)
    with _open(p) as bag:
        out = _direct_topics(bag)
        with _guard(p):
            for tf_topic in _tf_topics(bag):
                tree = _TfTree.load(bag, p, tf_topic)
                for parent, child in tree.descendant_pairs():
                    n = len(tree.sample_stamps(tree.path(parent, child)))
                    out.append(TopicInfo(f"{tf_topic}:{parent}.{child}", TF_MSGTYPE, n))
    return out


def _tf_topics(bag: _Bag) -> list[str]:
    return sorted(t for t, (typ, _, _) in bag.topics().items() if typ == TF_MSGTYPE and t != TF_STATIC_TOPIC)


def _topic_list_text(topics: Sequence[TopicInfo]) -> str:
    return ", ".join(t.describe() for t in topics) if topics else "none"


# ============================================================================================ reading
def read_bag(
    path: str | os.PathLike[str],
    topic: str | None = None,
    *,
    duplicates: Any = "first",
    sort: bool = False,
) -> Trajectory:
    """Read one pose topic (or TF chain) of a ROS bag as a :class:`~posekit.Trajectory` of ``world_from_cam`` poses.

    Args:
        path: a ``.bag`` file, an ``.mcap`` file or a ROS 2 bag folder.
        topic: the topic (``/pose`` or ``pose``: the leading ``/`` is optional) or a TF chain ``/tf:PARENT.CHILD``
            (module docstring); ``None`` when the bag has exactly one pose-carrying topic with messages
            (:func:`list_pose_topics`).
        duplicates, sort: the duplicate policy (:func:`posekit.sync.apply_stamp_policy`): ``"first"`` (default),
            ``"last"``, ``"mean"`` or ``"error"`` for repeated stamps; ``sort=True`` sorts the messages by stamp
            first, else a decreasing stamp is an error naming the message.

    Returns:
        A Trajectory: timestamps ``(N,)`` in seconds (``sec + nanosec·1e-9``), poses ``header_from_body``
        (``[w, x, y, z]`` quaternions, positions in the header frame's units), ``covariance`` ``(N, 6, 6)`` in
        posekit's convention when the messages carry one, ``extras["stamp_ns"]`` ``(N,)`` int64 exact stamps.

    Raises:
        PosekitError: one line naming the file (and topic): not a bag, corrupt or truncated, unknown topic (with
        the bag's pose topics, their types and counts), a topic of an unsupported type, an empty topic, a
        malformed message (a non-unit quaternion, a NaN), a TF chain that never connects, decreasing or repeated
        stamps as the policy says.
    """
    p = Path(path)
    with _open(p) as bag:
        topics = bag.topics()
        direct = _direct_topics(bag)
        if topic is None:
            return _read_default(bag, p, direct, duplicates, sort)
        if not isinstance(topic, str) or not topic.strip("/"):
            raise PosekitError(f"topic: expected a topic name such as '/pose', got {topic!r}")
        name = next((t for t in topics if _match(t, topic)), None)
        if name is not None:
            typ, count, conns = topics[name]
            if typ not in POSE_MSGTYPES:
                raise PosekitError(
                    f"{p}:{name}: topic of type {typ}, which posekit does not read "
                    f"(it reads {', '.join(POSE_MSGTYPES)}, and TF chains {name}:PARENT.CHILD for {TF_MSGTYPE}); "
                    f"the bag's pose topics: {_topic_list_text(direct)}"
                    if typ != TF_MSGTYPE else
                    f"{p}:{name}: a {TF_MSGTYPE} topic holds many transforms; name a chain "
                    f"{name}:PARENT.CHILD; the bag's pose topics: {_topic_list_text(_all_topics(bag, p, direct))}"
                )
            if count == 0:
                raise PosekitError(f"{p}:{name}: the topic has no messages ({typ})")
            return _read_direct(bag, p, name, typ, conns, duplicates, sort)
        tf = _split_tf_name(topic, topics)
        if tf is not None:
            tf_topic, parent, child = tf
            return _read_tf(bag, p, tf_topic, parent, child, duplicates, sort)
        raise PosekitError(
            f"{p}: no pose topic {topic!r}; the bag's pose topics: {_topic_list_text(_all_topics(bag, p, direct))}"
        )


def _all_topics(bag: _Bag, path: Path, direct: list[TopicInfo]) -> list[TopicInfo]:
    out = list(direct)
    with _guard(path):
        for tf_topic in _tf_topics(bag):
            tree = _TfTree.load(bag, path, tf_topic)
            out += [TopicInfo(f"{tf_topic}:{a}.{b}", TF_MSGTYPE, len(tree.sample_stamps(tree.path(a, b))))
                    for a, b in tree.descendant_pairs()]
    return out


def _read_default(bag: _Bag, path: Path, direct: list[TopicInfo], duplicates: Any, sort: bool) -> Trajectory:
    every = _all_topics(bag, path, direct)
    carrying = [t for t in every if t.count > 0]
    if len(carrying) != 1:
        if not carrying:
            raise PosekitError(f"{path}: no pose topic with messages; the bag's pose topics: {_topic_list_text(every)}")
        raise PosekitError(
            f"{path}: {len(carrying)} pose topics; choose one with topic= (--topic): {_topic_list_text(carrying)}"
        )
    return _read_named(bag, path, carrying[0].name, duplicates, sort)


def _read_named(bag: _Bag, path: Path, name: str, duplicates: Any, sort: bool) -> Trajectory:
    topics = bag.topics()
    if name in topics:
        typ, _, conns = topics[name]
        return _read_direct(bag, path, name, typ, conns, duplicates, sort)
    tf = _split_tf_name(name, topics)
    if tf is None:  # names come from _all_topics, so this is not expected
        raise PosekitError(f"{path}: no pose topic {name!r}")
    return _read_tf(bag, path, *tf, duplicates, sort)


def _finish(
    path: Path,
    topic: str,
    ns: np.ndarray,
    q_xyzw: np.ndarray,
    xyz: np.ndarray,
    cov_ros: np.ndarray | None,
    duplicates: Any,
    sort: bool,
    where: Callable[[int], str] | None = None,
) -> Trajectory:
    """Checks, conversions and the duplicate policy for rows read in bag order."""
    from ..sync import apply_stamp_policy

    where = where or (lambda i: f"{path}:{topic}[{i}]")
    ns = np.asarray(ns, dtype=np.int64)
    xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    bad = np.flatnonzero(~np.isfinite(xyz).all(axis=1))
    if bad.size:
        raise PosekitError(f"{where(int(bad[0]))}: NaN or infinite position {xyz[bad[0]].tolist()}")
    q = check_unit_quats(Q.from_xyzw(np.asarray(q_xyzw, dtype=np.float64).reshape(-1, 4)), where)
    cov = None
    if cov_ros is not None:
        c = np.asarray(cov_ros, dtype=np.float64).reshape(-1, 36)
        bad = np.flatnonzero(~np.isfinite(c).all(axis=1))
        if bad.size:
            raise PosekitError(f"{where(int(bad[0]))}: NaN or infinite covariance")
        unknown = (c == 0).all(axis=1) | (c[:, 0] == -1)
        if unknown.all():
            cov = None
        elif unknown.any():
            warnings.warn(
                f"{path}:{topic}: {int(unknown.sum())} of {len(c)} messages have no covariance (all zero or -1, "
                f"first at {where(int(np.flatnonzero(unknown)[0]))}); the trajectory is read without covariance",
                UserWarning,
                stacklevel=3,
            )
        else:
            cov = ros_to_posekit_covariance(c)
    t = _stamp_seconds(ns)
    traj, _ = apply_stamp_policy(t, q, xyz, duplicates=duplicates, sort=sort, source=f"{path}:{topic}",
                                 where=where, covariance=cov, warn=True)
    # the exact stamps of the rows kept: each output time is one of the input times (a run of equal stamps
    # shares it); "last" keeps the last row of the run, the others the first
    order = np.argsort(t, kind="stable")
    ts = t[order]
    if str(duplicates) == "last":
        k = np.searchsorted(ts, traj.timestamps, side="right") - 1
    else:
        k = np.searchsorted(ts, traj.timestamps, side="left")
    return traj.replace(extras={"stamp_ns": ns[order[k]]})


# -------------------------------------------------------------------------------------------- direct topics
def _read_direct(bag: _Bag, path: Path, topic: str, msgtype: str, conns: list[Any], duplicates: Any,
                 sort: bool) -> Trajectory:
    if msgtype == POSE_STAMPED and (bag.mcap_files or bag.ros1):
        fast = _bag1_pose_stamped(bag.path, topic) if bag.ros1 else _mcap_pose_stamped(bag.mcap_files, topic)
        if fast is not None:
            ns, xyz, q_xyzw = fast
            return _finish(path, topic, ns, q_xyzw, xyz, None, duplicates, sort)
    with _guard(path, topic):
        raws = [bytes(raw) for _, _, raw in bag.messages(conns)]
    if not raws:
        raise PosekitError(f"{path}:{topic}: the topic has no messages ({msgtype})")
    fast = None
    if msgtype == POSE_STAMPED:
        fast = decode_pose_stamped_ros1(raws) if bag.ros1 else decode_pose_stamped_cdr(raws)
    if fast is not None:
        ns, xyz, q_xyzw = fast
        return _finish(path, topic, ns, q_xyzw, xyz, None, duplicates, sort)
    n = len(raws)
    ns = np.empty(n, dtype=np.int64)
    xyz = np.empty((n, 3))
    q_xyzw = np.empty((n, 4))
    cov = np.empty((n, 36)) if msgtype in (POSE_COV_STAMPED, ODOMETRY) else None
    for i, raw in enumerate(raws):
        with _guard(path, f"{topic}[{i}]", f"message {i} cannot be decoded as {msgtype}"):
            msg = bag.deserialize(raw, msgtype)
        st = msg.header.stamp
        ns[i] = int(st.sec) * 10**9 + int(st.nanosec)
        if msgtype == TRANSFORM_STAMPED:
            tr, rot = msg.transform.translation, msg.transform.rotation
        else:
            pose = msg.pose if msgtype == POSE_STAMPED else msg.pose.pose
            tr, rot = pose.position, pose.orientation
        xyz[i] = (tr.x, tr.y, tr.z)
        q_xyzw[i] = (rot.x, rot.y, rot.z, rot.w)
        if cov is not None:
            cov[i] = np.asarray(msg.pose.covariance, dtype=np.float64).reshape(36)
    return _finish(path, topic, ns, q_xyzw, xyz, cov, duplicates, sort)


def _gather(buf: np.ndarray, offsets: np.ndarray, size: int) -> np.ndarray:
    """``(N, size)`` bytes of ``buf`` starting at each of ``offsets``."""
    return buf[offsets[:, None] + np.arange(size)]


def _joined(raws: Sequence[bytes]) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Payloads as one byte buffer with each one's start and length ``(N,)``; None for no payloads."""
    if len(raws) == 0:
        return None
    lengths = np.fromiter((len(r) for r in raws), dtype=np.int64, count=len(raws))
    starts = np.r_[0, np.cumsum(lengths)[:-1]]
    return np.frombuffer(b"".join(raws), dtype=np.uint8), starts, lengths


def decode_pose_stamped_cdr(raws: Sequence[bytes]) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Bulk-decode CDR (ROS 2, little-endian) ``geometry_msgs/msg/PoseStamped`` payloads with numpy.

    Layout: 4-byte encapsulation header ``00 01 00 00``; ``int32 sec``, ``uint32 nanosec``; ``frame_id`` as a
    ``uint32`` length ``n`` (NUL included) and ``n`` bytes; padding to a multiple of 8 counted from the end of the
    encapsulation header; then 7 ``float64``: position x, y, z and orientation x, y, z, w.

    Returns:
        ``(stamp_ns (N,) int64, xyz (N, 3), q_xyzw (N, 4))``, or None when any payload does not fit this layout
        (big-endian, too short): the caller then deserializes message by message.
    """
    joined = _joined(raws)
    return None if joined is None else _decode_cdr_at(*joined)


def _decode_cdr_at(buf: np.ndarray, starts: np.ndarray, lengths: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """:func:`decode_pose_stamped_cdr` of the payloads ``buf[starts[i] : starts[i] + lengths[i]]``."""
    if len(starts) == 0 or lengths.min() < 16 + 1 + 56:
        return None
    head = _gather(buf, starts, 16)
    if not ((head[:, 0] == 0) & (head[:, 1] == 1)).all():
        return None
    sec = head[:, 4:8].copy().view("<i4")[:, 0].astype(np.int64)
    nsec = head[:, 8:12].copy().view("<u4")[:, 0].astype(np.int64)
    slen = head[:, 12:16].copy().view("<u4")[:, 0].astype(np.int64)
    body = 4 + ((12 + slen + 7) // 8) * 8  # offset of the first float64
    if (slen < 1).any() or (body + 56 > lengths).any():
        return None
    vals = _gather(buf, starts + body, 56).view("<f8")
    return sec * 10**9 + nsec, vals[:, 0:3].copy(), vals[:, 3:7].copy()


def decode_pose_stamped_ros1(raws: Sequence[bytes]) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Bulk-decode ROS 1 ``geometry_msgs/PoseStamped`` payloads: ``uint32 seq``, ``uint32 secs``, ``uint32 nsecs``,
    ``frame_id`` (``uint32`` length + bytes, no NUL), 7 little-endian ``float64`` (position, orientation x y z w),
    no padding. Same return as :func:`decode_pose_stamped_cdr`; None when a payload's length does not fit."""
    joined = _joined(raws)
    return None if joined is None else _decode_ros1_at(*joined)


def _decode_ros1_at(buf: np.ndarray, starts: np.ndarray, lengths: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """:func:`decode_pose_stamped_ros1` of the payloads ``buf[starts[i] : starts[i] + lengths[i]]``."""
    if len(starts) == 0 or lengths.min() < 16 + 56:
        return None
    head = _gather(buf, starts, 16)
    sec = head[:, 4:8].copy().view("<u4")[:, 0].astype(np.int64)
    nsec = head[:, 8:12].copy().view("<u4")[:, 0].astype(np.int64)
    slen = head[:, 12:16].copy().view("<u4")[:, 0].astype(np.int64)
    if (16 + slen + 56 != lengths).any():
        return None
    vals = _gather(buf, starts + 16 + slen, 56).view("<f8")
    return sec * 10**9 + nsec, vals[:, 0:3].copy(), vals[:, 3:7].copy()


_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_MCAP_MAGIC = b"\x89MCAP0\r\n"


_STREAK = 8  # same-size message records seen one by one before a bulk read of the run is tried


def _bulk_run(pos: int, end: int, stride: int, matches: Callable[[np.ndarray], np.ndarray]
              ) -> tuple[int, np.ndarray]:
    """Records at ``pos, pos + stride, ...`` for as long as ``matches`` holds (record k starts at
    ``pos + k * stride`` exactly when the k records before it were such records): ``(next pos, their starts)``.
    Checked in windows that double from 64, so a short run costs little and a long one is read in a few numpy
    passes."""
    found = []
    window = 64
    while True:
        count = min(window, (end - pos) // stride)
        if count <= 0:
            break
        idx = pos + np.arange(count, dtype=np.int64) * stride
        same = matches(idx)
        k = count if same.all() else int(np.argmin(same))
        found.append(idx[:k])
        pos += k * stride
        if k < count:
            break
        window *= 2
    return pos, (np.concatenate(found) if found else np.zeros(0, dtype=np.int64))


def _mcap_string(buf: bytes, pos: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, pos)
    return buf[pos + 4 : pos + 4 + n].decode("utf-8"), pos + 4 + n


def _mcap_scan(buf: bytes, start: int, end: int, chunks: list[bytes], schemas: dict[int, str],
               channels: dict[int, tuple[int, str, str]], rows: list[np.ndarray], part: int) -> None:
    """Walk the MCAP records of ``buf[start:end]``: schemas, channels, and messages as ``(M, 5)`` int64 rows
    ``(channel, log_time, part, payload offset, payload size)`` (``part`` = the index in ``chunks`` of the buffer
    holding them); chunks are decompressed (rosbags' ``decompress``, which checks size and CRC) and walked in
    turn. A run of message records of one size (one channel and frame id: the usual case) is read in bulk."""
    from rosbags.rosbag2.storage_mcap import decompress

    unpack_u64, unpack_u16 = _U64.unpack_from, _U16.unpack_from
    view = np.frombuffer(buf, dtype=np.uint8)
    scalars: list[tuple[int, int, int, int, int]] = []
    streak, last = 0, -1
    pos = start
    while pos < end:
        op = buf[pos]
        (size,) = unpack_u64(buf, pos + 1)
        body = pos + 9
        nxt = body + size
        if nxt > end:
            raise ValueError(f"record at byte {pos} runs past the end")
        if op == 0x05:
            if size < 22:
                raise ValueError(f"message record at byte {pos} is too short")
            (cid,) = unpack_u16(buf, body)
            (log_time,) = unpack_u64(buf, body + 6)
            scalars.append((cid, log_time, part, body + 22, size - 22))
            streak, last = (streak + 1, size) if size == last else (1, size)
            pos = nxt
            if streak >= _STREAK:
                streak = 0

                def same_size(idx: np.ndarray, size: int = size) -> np.ndarray:
                    return (view[idx] == 0x05) & (_gather(view, idx + 1, 8).view("<u8")[:, 0] == size)

                pos, idx = _bulk_run(pos, end, 9 + size, same_size)
                if len(idx):
                    rows.append(np.column_stack([
                        _gather(view, idx + 9, 2).view("<u2")[:, 0].astype(np.int64),
                        _gather(view, idx + 15, 8).view("<u8")[:, 0].astype(np.int64),
                        np.full(len(idx), part, dtype=np.int64), idx + 31,
                        np.full(len(idx), size - 22, dtype=np.int64),
                    ]))
            continue
        if op == 0x06:
            (usize,) = unpack_u64(buf, body + 16)
            (crc,) = _U32.unpack_from(buf, body + 24)
            compression, p = _mcap_string(buf, body + 28)
            (csize,) = unpack_u64(buf, p)
            data = bytes(buf[p + 8 : p + 8 + csize])
            raw = decompress(data, compression, usize, crc)
            chunks.append(raw)
            _mcap_scan(raw, 0, len(raw), chunks, schemas, channels, rows, len(chunks) - 1)
        elif op == 0x04:
            (cid,) = unpack_u16(buf, body)
            (sid,) = unpack_u16(buf, body + 2)
            topic, p = _mcap_string(buf, body + 4)
            encoding, _ = _mcap_string(buf, p)
            channels[cid] = (sid, topic, encoding)
        elif op == 0x03:
            (sid,) = unpack_u16(buf, body)
            schemas[sid] = _mcap_string(buf, body + 2)[0]
        elif op == 0x02:  # footer
            break
        pos = nxt
    if scalars:
        rows.append(np.array(scalars, dtype=np.int64).reshape(-1, 5))


def _mcap_pose_stamped(files: Sequence[Path], topic: str) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The PoseStamped messages of ``topic`` in MCAP ``files``, read by walking the records directly and decoding
    the payloads in bulk (rosbags' per-message iteration is most of the time otherwise). Messages come in rosbags'
    order: by log time, ties in file, chunk and record order. None (the caller reads through rosbags, which
    reports what is wrong) when the files hold anything this walk does not expect."""
    try:
        parts: list[bytes] = []
        rows: list[np.ndarray] = []
        for f in files:
            data = f.read_bytes()
            if data[:8] != _MCAP_MAGIC or data[-8:] != _MCAP_MAGIC:
                return None
            schemas: dict[int, str] = {}
            channels: dict[int, tuple[int, str, str]] = {}
            file_rows: list[np.ndarray] = []
            parts.append(data)
            _mcap_scan(data, 8, len(data) - 8, parts, schemas, channels, file_rows, len(parts) - 1)
            wanted = [cid for cid, (sid, t, enc) in channels.items()
                      if t == topic and enc == "cdr" and schemas.get(sid) == POSE_STAMPED]
            if file_rows:
                these = np.concatenate(file_rows)
                rows.append(these[np.isin(these[:, 0], wanted)])
        arr = np.concatenate(rows) if rows else np.zeros((0, 5), dtype=np.int64)
        if len(arr) == 0:
            return None
        arr = arr[np.lexsort((arr[:, 3], arr[:, 2], arr[:, 1]))]  # log time, then file order
        sizes = np.array([len(b) for b in parts], dtype=np.int64)
        base = np.r_[0, np.cumsum(sizes)[:-1]]
        buf = np.frombuffer(b"".join(parts), dtype=np.uint8)
        return _decode_cdr_at(buf, base[arr[:, 2]] + arr[:, 3], arr[:, 4])
    except Exception:  # noqa: BLE001 - anything unexpected: the rosbags path reads (or reports) it
        return None


_BAG1_MAGIC = b"#ROSBAG V2.0\n"


def _bag1_fields(buf: bytes, pos: int, end: int) -> dict[str, tuple[int, int]]:
    """A ROS 1 record header ``buf[pos:end]``: field name → (value offset, value length)."""
    out = {}
    while pos < end:
        (n,) = _U32.unpack_from(buf, pos)
        field = buf[pos + 4 : pos + 4 + n]
        eq = field.index(b"=")
        out[field[:eq].decode("ascii")] = (pos + 4 + eq + 1, n - eq - 1)
        pos += 4 + n
    if pos != end:
        raise ValueError("record header overruns")
    return out


def _bag1_scan(buf: bytes, start: int, end: int, parts: list[bytes], conns: dict[int, str],
               rows: list[np.ndarray], part: int) -> None:
    """Walk the ROS 1 bag records of ``buf[start:end]``: connections (id → topic) and message data records as
    ``(M, 5)`` int64 rows ``(conn, time ns, part, payload offset, payload size)``; chunks are decompressed (none,
    bz2 or lz4, with rosbags' decompressors) and walked in turn. A run of message records laid out like the first
    (same header template and sizes, only the values differing) is read in bulk."""
    from rosbags.rosbag1.reader import decompressors

    view = np.frombuffer(buf, dtype=np.uint8)
    scalars: list[tuple[int, int, int, int, int]] = []
    streak, last = 0, -1
    pos = start
    while pos < end:
        (hlen,) = _U32.unpack_from(buf, pos)
        hend = pos + 4 + hlen
        fields = _bag1_fields(buf, pos + 4, hend)
        (dlen,) = _U32.unpack_from(buf, hend)
        data = hend + 4
        nxt = data + dlen
        if nxt > end:
            raise ValueError(f"record at byte {pos} runs past the end")
        op = buf[fields["op"][0]]
        if op == 0x02:
            (conn_at, _), (time_at, _) = fields["conn"], fields["time"]
            (cid,) = _U32.unpack_from(buf, conn_at)
            (secs,) = _U32.unpack_from(buf, time_at)
            (nsecs,) = _U32.unpack_from(buf, time_at + 4)
            scalars.append((cid, secs * 10**9 + nsecs, part, data, dlen))
            stride = nxt - pos
            streak, last = (streak + 1, stride) if stride == last else (1, stride)
            if streak >= _STREAK:
                streak = 0
                # the template: this record's header and length words, except the values of conn and time
                mask = np.ones(hlen + 8, dtype=bool)
                mask[conn_at - pos : conn_at - pos + 4] = False
                mask[time_at - pos : time_at - pos + 8] = False
                template = view[pos : pos + hlen + 8][mask]

                def same_layout(idx: np.ndarray, mask: np.ndarray = mask, template: np.ndarray = template,
                                width: int = hlen + 8) -> np.ndarray:
                    return (_gather(view, idx, width)[:, mask] == template).all(axis=1)

                nxt, idx = _bulk_run(nxt, end, stride, same_layout)
                if len(idx):
                    t = _gather(view, idx + (time_at - pos), 8).copy().view("<u4").astype(np.int64)
                    rows.append(np.column_stack([
                        _gather(view, idx + (conn_at - pos), 4).copy().view("<u4")[:, 0].astype(np.int64),
                        t[:, 0] * 10**9 + t[:, 1],
                        np.full(len(idx), part, dtype=np.int64), idx + (data - pos),
                        np.full(len(idx), dlen, dtype=np.int64),
                    ]))
            pos = nxt
            continue
        if op == 0x05:
            comp_at, comp_len = fields["compression"]
            compression = buf[comp_at : comp_at + comp_len].decode("ascii")
            (size,) = _U32.unpack_from(buf, fields["size"][0])
            raw = decompressors[compression](bytes(buf[data:nxt]))
            if len(raw) != size:
                raise ValueError("chunk size mismatch")
            parts.append(raw)
            _bag1_scan(raw, 0, len(raw), parts, conns, rows, len(parts) - 1)
        elif op == 0x07:
            (cid,) = _U32.unpack_from(buf, fields["conn"][0])
            topic_at, topic_len = fields["topic"]
            conns[cid] = buf[topic_at : topic_at + topic_len].decode("utf-8")
        pos = nxt
    if scalars:
        rows.append(np.array(scalars, dtype=np.int64).reshape(-1, 5))


def _bag1_pose_stamped(path: Path, topic: str) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The PoseStamped messages of ``topic`` in a ROS 1 bag, by walking its records directly (like
    :func:`_mcap_pose_stamped`): rosbags' order (receive time, ties in file order), None when anything is
    unexpected. The type was checked by the caller through rosbags' connection list."""
    try:
        data = path.read_bytes()
        if not data.startswith(_BAG1_MAGIC):
            return None
        parts = [data]
        conns: dict[int, str] = {}
        rows: list[np.ndarray] = []
        _bag1_scan(data, len(_BAG1_MAGIC), len(data), parts, conns, rows, 0)
        wanted = [cid for cid, t in conns.items() if t == topic]
        arr = np.concatenate(rows) if rows else np.zeros((0, 5), dtype=np.int64)
        arr = arr[np.isin(arr[:, 0], wanted)]
        if len(arr) == 0:
            return None
        arr = arr[np.lexsort((arr[:, 3], arr[:, 2], arr[:, 1]))]  # receive time, then file order
        sizes = np.array([len(b) for b in parts], dtype=np.int64)
        base = np.r_[0, np.cumsum(sizes)[:-1]]
        buf = np.frombuffer(b"".join(parts), dtype=np.uint8)
        return _decode_ros1_at(buf, base[arr[:, 2]] + arr[:, 3], arr[:, 4])
    except Exception:  # noqa: BLE001 - anything unexpected: the rosbags path reads (or reports) it
        return None


# -------------------------------------------------------------------------------------------- TF
def _split_tf_name(name: str, topics: dict[str, Any]) -> tuple[str, str, str] | None:
    """``(tf_topic, parent, child)`` of a chain name whose topic part is a TFMessage topic of the bag."""
    head, sep, frames = name.partition(":")
    if not sep:
        return None
    tf_topic = next((t for t, (typ, _, _) in topics.items() if typ == TF_MSGTYPE and _match(t, head)), None)
    if tf_topic is None:
        return None
    parent, dot, child = frames.partition(".")
    if not dot or not parent or not child:
        raise PosekitError(f"topic: a TF chain is named TOPIC:PARENT.CHILD (e.g. {tf_topic}:map.base_link), "
                           f"got {name!r}")
    return tf_topic, parent.lstrip("/"), child.lstrip("/")


@dataclass
class _Link:
    """Transforms ``parent_from_child`` of one frame pair, in bag order."""

    ns: np.ndarray  # (M,) int64
    q: np.ndarray  # (M, 4) wxyz
    t: np.ndarray  # (M, 3)
    static: bool

    def lookup_table(self) -> _Link:
        """Ordered by stamp, the first of repeated stamps kept (tf2's buffer)."""
        order = np.argsort(self.ns, kind="stable")
        ns = self.ns[order]
        keep = np.r_[True, np.diff(ns) != 0]
        return _Link(ns[keep], self.q[order][keep], self.t[order][keep], self.static)


class _TfTree:
    def __init__(self, path: Path, tf_topic: str, links: dict[tuple[str, str], _Link]):
        self.file = path
        self.tf_topic = tf_topic
        self.links = links
        self.adj: dict[str, list[tuple[str, tuple[str, str], bool]]] = {}
        for parent, child in links:
            self.adj.setdefault(parent, []).append((child, (parent, child), False))
            self.adj.setdefault(child, []).append((parent, (parent, child), True))

    @classmethod
    def load(cls, bag: _Bag, path: Path, tf_topic: str) -> _TfTree:
        topics = bag.topics()
        rows: dict[tuple[str, str], list[tuple[int, list[float], list[float]]]] = {}
        static_rows: dict[tuple[str, str], tuple[int, list[float], list[float]]] = {}
        for topic, is_static in ((tf_topic, False), (TF_STATIC_TOPIC, True)):
            if topic not in topics or topics[topic][0] != TF_MSGTYPE:
                continue
            with _guard(path, topic):
                for _, _, raw in bag.messages(topics[topic][2]):
                    msg = bag.deserialize(raw, TF_MSGTYPE)
                    for tr in msg.transforms:
                        key = (str(tr.header.frame_id).lstrip("/"), str(tr.child_frame_id).lstrip("/"))
                        st = tr.header.stamp
                        ro, tt = tr.transform.rotation, tr.transform.translation
                        row = (int(st.sec) * 10**9 + int(st.nanosec), [ro.x, ro.y, ro.z, ro.w], [tt.x, tt.y, tt.z])
                        if is_static:
                            static_rows[key] = row
                        else:
                            rows.setdefault(key, []).append(row)
        links: dict[tuple[str, str], _Link] = {}
        for key, rs in list(rows.items()) + [(k, [r]) for k, r in static_rows.items() if k not in rows]:
            where = _tf_where(path, tf_topic if key in rows else TF_STATIC_TOPIC, key)
            q = check_unit_quats(Q.from_xyzw(np.array([r[1] for r in rs], dtype=np.float64)), where)
            t = np.array([r[2] for r in rs], dtype=np.float64)
            if not np.isfinite(t).all():
                raise PosekitError(f"{where(int(np.flatnonzero(~np.isfinite(t).all(axis=1))[0]))}: "
                                   "NaN or infinite translation")
            links[key] = _Link(np.array([r[0] for r in rs], dtype=np.int64), q, t, key not in rows)
        return cls(path, tf_topic, links)

    def frames(self) -> list[str]:
        return sorted(self.adj)

    def descendant_pairs(self) -> list[tuple[str, str]]:
        """Every (ancestor, descendant) pair joined by downward links, sorted."""
        children: dict[str, list[str]] = {}
        for parent, child in self.links:
            children.setdefault(parent, []).append(child)
        out = set()
        for a in children:
            stack, seen = list(children[a]), {a}
            while stack:
                d = stack.pop()
                if d in seen:
                    continue
                seen.add(d)
                out.add((a, d))
                stack.extend(children.get(d, []))
        return sorted(out)

    def path(self, parent: str, child: str) -> list[tuple[tuple[str, str], bool]]:
        """The links from ``parent`` to ``child`` (breadth-first, fewest links), each with ``inverted``."""
        name = f"{self.tf_topic}:{parent}.{child}"
        for frame in (parent, child):
            if frame not in self.adj:
                raise PosekitError(
                    f"{self.file}:{name}: TF chain never connects: no frame {frame!r} in {self.tf_topic} or "
                    f"{TF_STATIC_TOPIC} (frames: {', '.join(self.frames()) or 'none'})"
                )
        if parent == child:
            raise PosekitError(f"{self.file}:{name}: a TF chain needs two different frames")
        prev: dict[str, tuple[str, tuple[str, str], bool]] = {}
        queue, seen = [parent], {parent}
        while queue:
            nxt = []
            for f in queue:
                for g, key, inv in self.adj[f]:
                    if g not in seen:
                        seen.add(g)
                        prev[g] = (f, key, inv)
                        nxt.append(g)
            queue = nxt
        if child not in prev:
            raise PosekitError(
                f"{self.file}:{name}: TF chain never connects: frames {parent!r} and {child!r} are in separate "
                f"TF trees (frames connected to {parent!r}: {', '.join(sorted(seen))})"
            )
        steps = []
        f = child
        while f != parent:
            g, key, inv = prev[f]
            steps.append((key, inv))
            f = g
        return steps[::-1]

    def sample_stamps(self, steps: list[tuple[tuple[str, str], bool]]) -> np.ndarray:
        """The stamps (ns, bag order) the chain is sampled at: its sampling link's, less those outside another
        dynamic link's stamp range."""
        ns, _ = self._samples(steps)
        return ns[self._in_range(steps, ns)]

    def _samples(self, steps: list[tuple[tuple[str, str], bool]]) -> tuple[np.ndarray, int | None]:
        dynamic = [k for k, (key, _) in enumerate(steps) if not self.links[key].static]
        if not dynamic:
            return np.array([max(int(self.links[key].ns.max()) for key, _ in steps)], dtype=np.int64), None
        k = dynamic[-1]
        return self.links[steps[k][0]].ns, k

    def _in_range(self, steps: list[tuple[tuple[str, str], bool]], ns: np.ndarray) -> np.ndarray:
        _, k_sample = self._samples(steps)
        ok = np.ones(len(ns), dtype=bool)
        for k, (key, _) in enumerate(steps):
            link = self.links[key]
            if k != k_sample and not link.static:
                ok &= (ns >= link.ns.min()) & (ns <= link.ns.max())
        return ok

    def chain(self, parent: str, child: str) -> tuple[np.ndarray, Pose, Callable[[int], str]]:
        """``(stamp_ns, PARENT_from_CHILD poses, where)`` in the sampling link's bag order."""
        from ..interp import slerp

        name = f"{self.tf_topic}:{parent}.{child}"
        steps = self.path(parent, child)
        ns_all, k_sample = self._samples(steps)
        ok = self._in_range(steps, ns_all)
        if not ok.any():
            dyn = [f"{a}->{b}" for (a, b), _ in steps if not self.links[(a, b)].static]
            raise PosekitError(
                f"{self.file}:{name}: TF chain never connects in time: the dynamic transforms "
                f"{', '.join(dyn)} have no stamps in common range"
            )
        ns = ns_all[ok]
        kept = np.flatnonzero(ok)
        total = Pose.identity(len(ns))
        for k, (key, inverted) in enumerate(steps):
            link = self.links[key]
            if k == k_sample:
                step = Pose(link.q[kept], link.t[kept])
            elif link.static:
                step = Pose(np.broadcast_to(link.q[-1], (len(ns), 4)), np.broadcast_to(link.t[-1], (len(ns), 3)))
            else:
                tab = link.lookup_table()
                j = np.clip(np.searchsorted(tab.ns, ns, side="right") - 1, 0, max(len(tab.ns) - 2, 0))
                if len(tab.ns) == 1:
                    step = Pose(np.broadcast_to(tab.q[0], (len(ns), 4)), np.broadcast_to(tab.t[0], (len(ns), 3)))
                else:
                    span = (tab.ns[j + 1] - tab.ns[j]).astype(np.float64)
                    h = (ns - tab.ns[j]).astype(np.float64) / span
                    step = Pose(slerp(tab.q[j], tab.q[j + 1], h),
                                tab.t[j] + h[:, None] * (tab.t[j + 1] - tab.t[j]))
            total = total @ (step.inverse() if inverted else step)
        if k_sample is None:
            where = _tf_where(self.file, TF_STATIC_TOPIC, steps[0][0])
        else:
            base = _tf_where(self.file, self.tf_topic, steps[k_sample][0])

            def where(i: int) -> str:
                return base(int(kept[i]))
        return ns, total, where


def _tf_where(path: Path, topic: str, key: tuple[str, str]) -> Callable[[int], str]:
    return lambda i: f"{path}:{topic}[{key[0]}->{key[1]} transform {i}]"


def _read_tf(bag: _Bag, path: Path, tf_topic: str, parent: str, child: str, duplicates: Any,
             sort: bool) -> Trajectory:
    tree = _TfTree.load(bag, path, tf_topic)
    ns, poses, where = tree.chain(parent, child)
    name = f"{tf_topic}:{parent}.{child}"
    return _finish(path, name, ns, Q.to_xyzw(poses.quat), poses.translation, None, duplicates, sort, where)


# ============================================================================================ writing
def _stamps_ns(traj: Trajectory) -> np.ndarray:
    """Integer nanoseconds of each frame: ``extras["stamp_ns"]`` when it is there and agrees with the timestamps
    (to 1 µs), else the nearest nanosecond of each float timestamp."""
    t = traj.timestamps
    ns = _common.exact_stamps_ns(t, traj.extras)
    if ns is not None:
        return ns
    sec = np.floor(t)
    frac = np.round((t - sec) * 1e9).astype(np.int64)
    return sec.astype(np.int64) * 10**9 + frac


def encode_pose_stamped_cdr(ns: np.ndarray, xyz: np.ndarray, q_xyzw: np.ndarray, frame_id: str) -> list[bytes]:
    """CDR (little-endian) ``geometry_msgs/msg/PoseStamped`` payloads, the layout of
    :func:`decode_pose_stamped_cdr`, built with numpy in bulk."""
    fid = frame_id.encode("utf-8") + b"\x00"
    body = 4 + ((12 + len(fid) + 7) // 8) * 8
    size = body + 56
    n = len(ns)
    out = np.zeros((n, size), dtype=np.uint8)
    out[:, 1] = 1
    sec, nsec = np.divmod(np.asarray(ns, dtype=np.int64), 10**9)
    out[:, 4:8] = sec.astype("<i4").view(np.uint8).reshape(n, 4)
    out[:, 8:12] = nsec.astype("<u4").view(np.uint8).reshape(n, 4)
    out[:, 12:16] = np.frombuffer(np.uint32(len(fid)).astype("<u4").tobytes(), dtype=np.uint8)
    out[:, 16:16 + len(fid)] = np.frombuffer(fid, dtype=np.uint8)
    vals = np.ascontiguousarray(np.column_stack([xyz, q_xyzw]), dtype="<f8")
    out[:, body:] = vals.view(np.uint8).reshape(n, 56)
    flat = out.tobytes()
    return [flat[i * size:(i + 1) * size] for i in range(n)]


def encode_pose_stamped_ros1(ns: np.ndarray, xyz: np.ndarray, q_xyzw: np.ndarray, frame_id: str) -> list[bytes]:
    """ROS 1 ``geometry_msgs/PoseStamped`` payloads (``seq`` = the message index), the layout of
    :func:`decode_pose_stamped_ros1`."""
    fid = frame_id.encode("utf-8")
    size = 16 + len(fid) + 56
    n = len(ns)
    out = np.zeros((n, size), dtype=np.uint8)
    sec, nsec = np.divmod(np.asarray(ns, dtype=np.int64), 10**9)
    out[:, 0:4] = np.arange(n, dtype="<u4").view(np.uint8).reshape(n, 4)
    out[:, 4:8] = sec.astype("<u4").view(np.uint8).reshape(n, 4)
    out[:, 8:12] = nsec.astype("<u4").view(np.uint8).reshape(n, 4)
    out[:, 12:16] = np.frombuffer(np.uint32(len(fid)).astype("<u4").tobytes(), dtype=np.uint8)
    out[:, 16:16 + len(fid)] = np.frombuffer(fid, dtype=np.uint8)
    vals = np.ascontiguousarray(np.column_stack([xyz, q_xyzw]), dtype="<f8")
    out[:, 16 + len(fid):] = vals.view(np.uint8).reshape(n, 56)
    flat = out.tobytes()
    return [flat[i * size:(i + 1) * size] for i in range(n)]


def _bag_kind(target: Path) -> str:
    ext = target.suffix.lower()
    if ext == ".mcap":
        return "mcap"
    if ext == ".bag":
        return "ros1"
    if target.is_dir():
        if any(target.iterdir()):
            raise PosekitError(f"{target}: folder exists and is not empty; a ROS 2 bag is written to a new or "
                               "empty folder")
        return "folder"
    if ext == "":
        if target.exists():
            raise PosekitError(f"{target}: exists and is not a folder; a ROS 2 bag folder is written to a new or "
                               "empty folder")
        return "folder"
    raise PosekitError(f"{target}: cannot tell the bag kind from the suffix {ext!r} (use .mcap, .bag, or a path "
                       "without suffix for a ROS 2 bag folder)")


def write_bag(
    path: str | os.PathLike[str],
    trajectory: Any,
    topic: str = "/posekit/pose",
    frame_id: str = "world",
) -> Path:
    """Write a trajectory as one topic of a new ROS bag, atomically.

    Args:
        path: ``.mcap`` → a ROS 2 MCAP file (rosbag2 version 9, uncompressed); ``.bag`` → a ROS 1 bag; a path
            without suffix, or an existing empty folder → a ROS 2 bag folder (sqlite3 ``.db3`` + ``metadata.yaml``).
            An existing file is replaced whole; an existing non-empty folder is refused.
        trajectory: a :class:`~posekit.Trajectory` (or what stands for one); ``world_from_cam`` becomes the pose of
            the body in ``frame_id``.
        topic: the topic name (a leading ``/`` is added when missing).
        frame_id: ``header.frame_id`` of every message.

    Messages are ``geometry_msgs/msg/PoseStamped``, or ``PoseWithCovarianceStamped`` with the covariance converted
    back to ROS's order (:func:`posekit_to_ros_covariance`) when the trajectory has one. Stamps are
    ``extras["stamp_ns"]`` when present and within 1 µs of the timestamps, else each timestamp's nearest
    nanosecond; the bag's receive time of each message is its stamp. Quaternions are written ``x, y, z, w`` with
    ``w ≥ 0``.

    The bag is written under a temporary name in the target's folder and renamed into place; a failure leaves
    nothing behind and leaves an existing file untouched.

    Returns:
        The path written.
    """
    traj = as_trajectory(trajectory)
    target = Path(path)
    if not isinstance(topic, str) or not topic.strip("/") or any(c.isspace() for c in topic):
        raise PosekitError(f"topic: expected a ROS topic name such as '/camera/pose', got {topic!r}")
    topic = "/" + topic.lstrip("/")
    if not isinstance(frame_id, str):
        raise PosekitError(f"frame_id: expected a string, got {type(frame_id).__name__}")
    if len(traj) == 0:
        raise PosekitError("trajectory: has no frames to write")
    kind = _bag_kind(target)
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise PosekitError(f"{target}: output folder {folder} does not exist")
    ns = _stamps_ns(traj)
    limit = 2**32 if kind == "ros1" else 2**31
    if ns.min() < 0 or ns.max() >= limit * 10**9:
        raise PosekitError(f"trajectory: timestamps must lie in [0, {limit}) s to be ROS stamps, got "
                           f"{float(traj.timestamps.min())!r} .. {float(traj.timestamps.max())!r}")
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder))
    except OSError as exc:
        raise PosekitError(f"{target}: cannot write in {folder} ({exc.strerror or exc})") from None
    try:
        with _guard(target, topic, "cannot be written"):
            if kind == "ros1":
                inner = tmp / target.name
                _write_ros1(inner, traj, ns, topic, frame_id)
                os.replace(inner, target)
            else:
                stem = target.stem if kind == "mcap" else target.name
                bagdir = tmp / stem
                _write_ros2(bagdir, traj, ns, topic, frame_id, mcap=kind == "mcap")
                if kind == "mcap":
                    os.replace(bagdir / f"{stem}.mcap", target)
                else:
                    if target.is_dir():
                        target.rmdir()  # empty: checked above
                    os.replace(bagdir, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return target


def _messages(traj: Trajectory, ns: np.ndarray, frame_id: str, ros1: bool, typestore: Any) -> tuple[str, list[bytes]]:
    q_xyzw = Q.to_xyzw(Q.canonical(traj.quats))
    xyz = traj.positions
    if traj.covariance is None:
        enc = encode_pose_stamped_ros1 if ros1 else encode_pose_stamped_cdr
        return POSE_STAMPED, enc(ns, xyz, q_xyzw, frame_id)
    T = typestore.types
    cov_ros = posekit_to_ros_covariance(traj.covariance).reshape(-1, 36)
    out = []
    for i in range(len(traj)):
        sec, nsec = divmod(int(ns[i]), 10**9)
        stamp = T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
        header = T["std_msgs/msg/Header"](seq=i, stamp=stamp, frame_id=frame_id) if ros1 else \
            T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)
        pose = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(xyz[i, 0]), y=float(xyz[i, 1]), z=float(xyz[i, 2])),
            orientation=T["geometry_msgs/msg/Quaternion"](x=float(q_xyzw[i, 0]), y=float(q_xyzw[i, 1]),
                                                         z=float(q_xyzw[i, 2]), w=float(q_xyzw[i, 3])),
        )
        msg = T[POSE_COV_STAMPED](
            header=header, pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov_ros[i].copy())
        )
        out.append(typestore.serialize_ros1(msg, POSE_COV_STAMPED) if ros1 else
                   typestore.serialize_cdr(msg, POSE_COV_STAMPED))
    return POSE_COV_STAMPED, out


def _write_ros1(target: Path, traj: Trajectory, ns: np.ndarray, topic: str, frame_id: str) -> None:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    msgtype, raws = _messages(traj, ns, frame_id, True, store)
    with Writer(target) as writer:
        conn = writer.add_connection(topic, msgtype, typestore=store)
        for t, raw in zip(ns.tolist(), raws, strict=True):
            writer.write(conn, t, raw)


def _write_ros2(bagdir: Path, traj: Trajectory, ns: np.ndarray, topic: str, frame_id: str, mcap: bool) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.LATEST)
    msgtype, raws = _messages(traj, ns, frame_id, False, store)
    plugin = StoragePlugin.MCAP if mcap else StoragePlugin.SQLITE3
    with Writer(bagdir, version=9, storage_plugin=plugin) as writer:
        conn = writer.add_connection(topic, msgtype, typestore=store)
        for t, raw in zip(ns.tolist(), raws, strict=True):
            writer.write(conn, t, raw)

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

**Where a trajectory came from** is recorded in its extras, one string per frame (a read-only broadcast when
every message shares it): ``ros_msgtype`` (the ROS 2 style type; ``tf2_msgs/msg/TFMessage`` for a TF chain),
``ros_frame_id`` (``header.frame_id``; a chain's PARENT) and, for the types that have one, ``ros_child_frame_id``
(Odometry and TransformStamped ``child_frame_id``; a chain's CHILD). :func:`bag_source` reads them back;
:func:`write_bag` writes a trajectory back with them (JSON files keep them too).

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
messages lacked one. A NaN or infinite covariance is an error naming the message. A positive *semi*-definite
covariance is read as it is: a 2D localiser (AMCL) leaves the rows and columns of z, roll and pitch at zero, which
:func:`posekit.smooth.smooth` reads as "not observed" (:func:`posekit.smooth.robust.information`).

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
:func:`scan_bag` (what ``posekit info BAG`` runs) reads every one of those topics and chains with one opening of
the bag, each TF message deserialized once, and describes each TF tree (:class:`TfTreeInfo`: frames, roots, and
each link static or dynamic with its count and rate).

Bad input (a truncated or corrupt bag, a topic of an unsupported type, an empty topic, an unknown topic, a TF chain
that never connects) raises :class:`~posekit.errors.PosekitError` with one line naming the file (and the topic);
rosbags' own exceptions never escape.

**Speed**: ``PoseStamped`` topics are decoded in bulk with numpy (:func:`decode_pose_stamped_cdr`,
:func:`decode_pose_stamped_ros1`, checked against rosbags' deserializer in the tests); in MCAP files (bare, or a
folder's uncompressed MCAP storage) and ROS 1 bags their records are also found by walking the file directly
(chunks decompressed, and for MCAP CRC-checked, by rosbags' own decompressors), in rosbags' message order, which
avoids rosbags' per-message iteration; anything that walk does not expect is left to rosbags. Other types go
through rosbags' deserializer message by message.

:func:`write_bag` writes the message type the trajectory was read as, in its frames (else
``geometry_msgs/msg/PoseStamped``, or ``PoseWithCovarianceStamped`` when the trajectory has covariance, in
``world``): ``.mcap`` → one ROS 2 MCAP file; ``.bag`` → ROS 1; a path without suffix (or an existing empty folder)
→ a ROS 2 bag folder (sqlite3 ``.db3`` + ``metadata.yaml``). Into an existing bag (``bag_mode="add"`` or
``"replace-topic"``) it writes one topic and copies every other connection and message unchanged, into a new bag
of the same kind renamed into place. Every write is atomic.
"""

from __future__ import annotations

import contextlib
import functools
import heapq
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
    "BagSource",
    "is_bag",
    "list_pose_topics",
    "scan_bag",
    "BagScan",
    "TfTreeInfo",
    "TfLinkInfo",
    "bag_topics",
    "bag_source",
    "output_msgtype",
    "read_bag",
    "write_bag",
    "ros_to_posekit_covariance",
    "posekit_to_ros_covariance",
    "POSE_MSGTYPES",
    "TF_MSGTYPE",
    "WRITE_MSGTYPES",
    "CHILD_MSGTYPES",
    "BAG_MODES",
    "SOURCE_MSGTYPE",
    "SOURCE_FRAME_ID",
    "SOURCE_CHILD_FRAME_ID",
]

POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
POSE_COV_STAMPED = "geometry_msgs/msg/PoseWithCovarianceStamped"
TRANSFORM_STAMPED = "geometry_msgs/msg/TransformStamped"
ODOMETRY = "nav_msgs/msg/Odometry"
TF_MSGTYPE = "tf2_msgs/msg/TFMessage"
#: The message types read as one pose per message.
POSE_MSGTYPES = (POSE_STAMPED, POSE_COV_STAMPED, TRANSFORM_STAMPED, ODOMETRY)
TF_STATIC_TOPIC = "/tf_static"
#: The message types :func:`write_bag` writes (``TFMessage``: one transform per message).
WRITE_MSGTYPES = POSE_MSGTYPES + (TF_MSGTYPE,)
#: The ``bag_mode`` values of :func:`write_bag`.
BAG_MODES = ("new", "overwrite", "add", "replace-topic")
#: The ``extras`` entries :func:`read_bag` records where a trajectory came from (one string per frame).
SOURCE_MSGTYPE, SOURCE_FRAME_ID, SOURCE_CHILD_FRAME_ID = "ros_msgtype", "ros_frame_id", "ros_child_frame_id"
#: The message types with a ``child_frame_id``.
CHILD_MSGTYPES = (ODOMETRY, TRANSFORM_STAMPED, TF_MSGTYPE)
_CHILD_TYPES = CHILD_MSGTYPES

# posekit [δθ, δc] index k takes ROS (x, y, z, rot_x, rot_y, rot_z) index _PERM[k]
_PERM = np.array([3, 4, 5, 0, 1, 2])
Strings = str | np.ndarray  # per-row strings: one string for every row, or (N,) strings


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


@dataclass(frozen=True)
class BagSource:
    """Where a trajectory read from a bag came from (:func:`bag_source`): the message type (ROS 2 style name;
    ``tf2_msgs/msg/TFMessage`` for a TF chain), the ``header.frame_id`` and the ``child_frame_id`` (Odometry,
    TransformStamped, a TF chain's child; None for the types without one). Each is None where the frames
    disagree."""

    msgtype: str | None
    frame_id: str | None
    child_frame_id: str | None


def bag_source(trajectory: Any) -> BagSource | None:
    """What :func:`read_bag` recorded in ``trajectory.extras`` (``ros_msgtype``, ``ros_frame_id``,
    ``ros_child_frame_id``, one string per frame): each field the value every frame shares (None where they differ
    or the entry is missing); None when the trajectory records no bag source at all."""
    extras = getattr(trajectory, "extras", None) or {}
    if SOURCE_MSGTYPE not in extras and SOURCE_FRAME_ID not in extras:
        return None

    def shared(key: str) -> str | None:
        v = extras.get(key)
        if v is None:
            return None
        a = np.asarray(v)
        if a.ndim != 1 or len(a) == 0 or a.dtype.kind != "U" or not bool((a == a[0]).all()):
            return None
        return str(a[0])

    return BagSource(shared(SOURCE_MSGTYPE), shared(SOURCE_FRAME_ID), shared(SOURCE_CHILD_FRAME_ID))


def _ros2_type_name(msgtype: str) -> str:
    """``geometry_msgs/PoseStamped`` (ROS 1 style) → ``geometry_msgs/msg/PoseStamped``; others unchanged."""
    parts = msgtype.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else msgtype


def output_msgtype(trajectory: Any, msgtype: str | None = None, source: BagSource | None = None) -> str:
    """The message type :func:`write_bag` writes ``trajectory`` as: ``msgtype`` when given (one of
    :data:`WRITE_MSGTYPES`; a ROS 1 style name ``geometry_msgs/PoseStamped`` is accepted), else the type the
    trajectory was read from (``source``, default :func:`bag_source`; a TF chain's is ``TransformStamped``, the
    parent → child transform of each stamp: a topic of its own is not a TF tree), else
    ``PoseWithCovarianceStamped`` when it has a covariance and ``PoseStamped`` when not."""
    if msgtype is not None:
        if not isinstance(msgtype, str) or _ros2_type_name(msgtype) not in WRITE_MSGTYPES:
            raise PosekitError(f"msgtype: expected one of {', '.join(WRITE_MSGTYPES)}, got {msgtype!r}")
        return _ros2_type_name(msgtype)
    src = source if source is not None else bag_source(trajectory)
    if src is not None and src.msgtype in WRITE_MSGTYPES:
        return TRANSFORM_STAMPED if src.msgtype == TF_MSGTYPE else str(src.msgtype)
    return POSE_COV_STAMPED if getattr(trajectory, "covariance", None) is not None else POSE_STAMPED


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


@dataclass(frozen=True)
class TfLinkInfo:
    """One ``parent -> child`` link of a bag's TF tree (:func:`scan_bag`).

    Attributes:
        parent, child: frame ids (a leading ``/`` dropped, as tf2 does).
        static: True when the link is on ``/tf_static`` only.
        topic: the topic its transforms came from (the TF topic, or ``/tf_static``).
        count: transforms of the link (a static link's last one is the one used).
        rate_hz: ``(distinct stamps − 1) / (last − first stamp)``, Hz; None for a static link or one stamp.
        first_s, last_s: first and last stamp, seconds.
    """

    parent: str
    child: str
    static: bool
    topic: str
    count: int
    rate_hz: float | None
    first_s: float
    last_s: float

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass(frozen=True)
class TfTreeInfo:
    """The TF tree of one ``TFMessage`` topic with ``/tf_static``: its frames, the frames without a parent
    (``roots``) and every link, sorted by (parent, child)."""

    tf_topic: str
    frames: list[str]
    roots: list[str]
    links: list[TfLinkInfo]

    def children(self, frame: str) -> list[TfLinkInfo]:
        """The links from ``frame`` to its children, sorted by child."""
        return [lk for lk in self.links if lk.parent == frame]

    def to_dict(self) -> dict[str, Any]:
        """``{"tf_topic", "frames", "roots", "links": [{"parent", "child", "static", "topic", "count", "rate_hz",
        "first_s", "last_s"}]}``."""
        return {"tf_topic": self.tf_topic, "frames": list(self.frames), "roots": list(self.roots),
                "links": [lk.to_dict() for lk in self.links]}

    def lines(self) -> list[str]:
        """The tree drawn parent to children, one frame a line (``├──`` / ``└──``), each link with ``static`` or
        ``dynamic, N tf, R Hz``. A frame reached twice (a frame with two parents, which tf2 forbids) is drawn
        once, then named with ``(seen above)``."""
        out: list[str] = []
        seen: set[str] = set()

        def label(lk: TfLinkInfo) -> str:
            if lk.static:
                return f"{lk.child}  (static)"
            rate = f", {lk.rate_hz:.1f} Hz" if lk.rate_hz is not None else ""
            return f"{lk.child}  (dynamic, {lk.count} tf{rate})"

        def walk(frame: str, prefix: str) -> None:
            kids = self.children(frame)
            for k, lk in enumerate(kids):
                last = k == len(kids) - 1
                if lk.child in seen:
                    out.append(prefix + ("└── " if last else "├── ") + f"{lk.child}  (seen above)")
                    continue
                seen.add(lk.child)
                out.append(prefix + ("└── " if last else "├── ") + label(lk))
                walk(lk.child, prefix + ("    " if last else "│   "))

        for root in self.roots:
            seen.add(root)
            out.append(root)
            walk(root, "")
        for frame in self.frames:  # a cycle has no root: draw what the walk from the roots missed
            if frame not in seen:
                seen.add(frame)
                out.append(f"{frame}  (in a cycle)")
                walk(frame, "")
        return out


@dataclass
class BagScan:
    """What :func:`scan_bag` read: ``topics`` (as :func:`list_pose_topics`), ``trees`` (one per TF topic),
    ``trajectories`` (topic or chain name → Trajectory, after the duplicate policy), ``errors`` (name → the
    one-line message of a topic that cannot be read: an empty topic, a chain that never connects in time) and
    ``warnings`` (name → the warnings its reading raised, recorded, not shown)."""

    path: str
    topics: list[TopicInfo]
    trees: list[TfTreeInfo]
    trajectories: dict[str, Trajectory]
    errors: dict[str, str]
    warnings: dict[str, list[warnings.WarningMessage]]


def _tree_info(tree: _TfTree) -> TfTreeInfo:
    links = []
    for (parent, child), lk in sorted(tree.links.items()):
        uniq = np.unique(lk.ns)
        span = float(uniq[-1] - uniq[0]) * 1e-9
        rate = (len(uniq) - 1) / span if not lk.static and len(uniq) > 1 and span > 0 else None
        links.append(TfLinkInfo(parent, child, lk.static, TF_STATIC_TOPIC if lk.static else tree.tf_topic,
                                len(lk.ns), rate, float(_stamp_seconds(uniq[:1])[0]),
                                float(_stamp_seconds(uniq[-1:])[0])))
    children = {c for _, c in tree.links}
    frames = tree.frames()
    return TfTreeInfo(tree.tf_topic, frames, [f for f in frames if f not in children], links)


def scan_bag(path: str | os.PathLike[str], *, duplicates: Any = "first", sort: bool = True) -> BagScan:
    """Read every pose topic and every TF chain of a bag in one opening, each TF topic's messages (with
    ``/tf_static``'s) deserialized once: what ``posekit info BAG`` shows.

    Returns a :class:`BagScan`: the pose topics as :func:`list_pose_topics` lists them, the TF trees
    (:class:`TfTreeInfo`), and each topic's or chain's Trajectory as :func:`read_bag` reads it with
    ``duplicates`` and ``sort`` (default: the first of repeated stamps, sorted). A topic that cannot be read
    (empty, a chain that never connects in time) goes to ``errors`` with its one-line message; the warnings of
    each read (repeated stamps, say) are recorded per topic in ``warnings``. A corrupt bag raises, as
    :func:`read_bag` does.
    """
    p = Path(path)
    topics: list[TopicInfo] = []
    trees: list[TfTreeInfo] = []
    trajs: dict[str, Trajectory] = {}
    errors: dict[str, str] = {}
    caught: dict[str, list[warnings.WarningMessage]] = {}
    counts: dict[str, int] = {}

    def attempt(name: str, fn: Callable[[], Trajectory]) -> None:
        with warnings.catch_warnings(record=True) as got:
            warnings.simplefilter("always")
            try:
                trajs[name] = fn()
            except PosekitError as exc:
                errors[name] = str(exc)
        caught[name] = list(got)

    with _open(p) as bag:
        by_topic = bag.topics()
        for info in _direct_topics(bag):
            topics.append(info)
            typ, _, conns = by_topic[info.name]
            if info.count == 0:
                errors[info.name] = f"{p}:{info.name}: the topic has no messages ({typ})"
                continue
            attempt(info.name, functools.partial(_read_direct, bag, p, info.name, typ, conns, duplicates, sort))
        with _guard(p):
            for tf_topic in _tf_topics(bag):
                tree = _TfTree.load(bag, p, tf_topic)
                trees.append(_tree_info(tree))
                groups: dict[bytes, tuple[str, np.ndarray, Trajectory]] = {}
                for parent, child in tree.descendant_pairs():
                    name = f"{tf_topic}:{parent}.{child}"
                    steps = tree.path(parent, child)
                    attempt(name, functools.partial(_grouped_chain, tree, parent, child, steps, duplicates, sort,
                                                    groups, caught, counts))
                    # the poses before the duplicate policy (list_pose_topics' count), known once the chain is read
                    topics.append(TopicInfo(name, TF_MSGTYPE, counts.pop(name) if name in counts else
                                            len(tree.sample_stamps(steps))))
    return BagScan(str(p), topics, trees, trajs, errors, caught)


def _grouped_chain(tree: _TfTree, parent: str, child: str, steps: list[tuple[tuple[str, str], bool]],
                   duplicates: Any, sort: bool, groups: dict[bytes, tuple[str, np.ndarray, Trajectory]],
                   caught: dict[str, list[warnings.WarningMessage]], counts: dict[str, int]) -> Trajectory:
    """:func:`_chain_trajectory` for :func:`scan_bag`: chains sampled at the same stamps (every chain that ends in
    static links below one dynamic link) share what the duplicate policy ``first`` did to those stamps, so only
    the first of them goes through :func:`_finish`; the others take its rows (and re-warn its warning, naming
    themselves). Their poses are products of links checked when the tree was loaded. ``counts[name]`` gets the
    chain's poses before the policy."""
    from dataclasses import replace

    from ..sync import DuplicateTimestampsWarning

    ns, poses, where = tree.chain(parent, child, steps)
    name = f"{tree.tf_topic}:{parent}.{child}"
    counts[name] = len(ns)
    if str(duplicates) != "first":
        return _finish(tree.file, name, ns, Q.to_xyzw(poses.quat), poses.translation, None, duplicates, sort, where,
                       source=(TF_MSGTYPE, parent, child))
    key = np.ascontiguousarray(ns).tobytes() + bytes([sort])
    hit = groups.get(key)
    if hit is None:
        traj = _finish(tree.file, name, ns, Q.to_xyzw(poses.quat), poses.translation, None, duplicates, sort, where,
                       source=(TF_MSGTYPE, parent, child))
        t = _stamp_seconds(ns)
        order = np.argsort(t, kind="stable")
        rows = order[np.searchsorted(t[order], traj.timestamps, side="left")]
        groups[key] = (name, rows, traj)
        return traj
    first, rows, base = hit
    for w in caught.get(first, []):
        if isinstance(w.message, DuplicateTimestampsWarning):
            warnings.warn(DuplicateTimestampsWarning(replace(w.message.report, source=f"{tree.file}:{name}")),
                          stacklevel=2)
    extras = dict(base.extras)
    extras[SOURCE_FRAME_ID] = _pick(parent, rows)
    extras[SOURCE_CHILD_FRAME_ID] = _pick(child, rows)
    return base.replace(world_from_cam=poses[rows], extras=extras)


def bag_topics(path: str | os.PathLike[str]) -> dict[str, tuple[str, int]]:
    """Every topic of a bag, whatever its type: topic → ``(message type, message count)``."""
    with _open(path) as bag:
        return {t: (typ, n) for t, (typ, n, _) in sorted(bag.topics().items())}


def _tf_topics(bag: _Bag) -> list[str]:
    return sorted(t for t, (typ, _, _) in bag.topics().items() if typ == TF_MSGTYPE and t != TF_STATIC_TOPIC)


_LIST_MAX = 12  # topics named in a message; the rest are counted ("... and 37 more")


def _topic_list_text(topics: Sequence[TopicInfo]) -> str:
    if not topics:
        return "none"
    text = ", ".join(t.describe() for t in topics[:_LIST_MAX])
    return text + (f", ... and {len(topics) - _LIST_MAX} more (posekit info lists them all)"
                   if len(topics) > _LIST_MAX else "")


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
    source: tuple[str, Strings, Strings | None] | None = None,
) -> Trajectory:
    """Checks, conversions and the duplicate policy for rows read in bag order; ``source`` = (message type, the
    rows' frame ids, their child frame ids or None) goes to the extras (module docstring)."""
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
    rows = order[k]
    extras: dict[str, np.ndarray] = {"stamp_ns": ns[rows]}
    if source is not None:
        msgtype, frames, children = source
        extras[SOURCE_MSGTYPE] = _pick(msgtype, rows)
        extras[SOURCE_FRAME_ID] = _pick(frames, rows)
        if children is not None:
            extras[SOURCE_CHILD_FRAME_ID] = _pick(children, rows)
    return traj.replace(extras=extras)



def _strings(values: Sequence[str]) -> Strings:
    """One string when all ``values`` are the same (or there are none), else an ``(N,)`` array."""
    if len(values) == 0:
        return ""
    first = values[0]
    return first if all(v == first for v in values) else np.array(values)


def _pick(values: Strings, rows: np.ndarray) -> np.ndarray:
    """The ``rows`` of ``values``; a string shared by every row is a read-only broadcast (no memory per row)."""
    if isinstance(values, str):
        return np.broadcast_to(np.array(values), (len(rows),))
    out = np.asarray(values)[rows]
    return np.broadcast_to(out[:1], (len(rows),)) if len(out) and bool((out == out[0]).all()) else out


def _strings_at(buf: np.ndarray, begin: np.ndarray, lengths: np.ndarray) -> Strings:
    """The UTF-8 strings ``buf[begin[i] : begin[i] + lengths[i]]`` (:func:`_strings`'s form)."""
    n = len(begin)
    if n == 0:
        return ""
    if bool((lengths == lengths[0]).all()):
        size = int(lengths[0])
        if size <= 0:
            return ""
        rows = _gather(buf, begin, size)
        if bool((rows == rows[0]).all()):
            return bytes(rows[0]).decode("utf-8", errors="replace")
    return _strings([bytes(buf[b:b + m]).decode("utf-8", errors="replace")
                     for b, m in zip(begin.tolist(), np.maximum(lengths, 0).tolist(), strict=True)])


def _frame_ids_at(buf: np.ndarray, starts: np.ndarray, cdr: bool) -> Strings:
    """The ``header.frame_id`` of PoseStamped payloads starting at ``starts`` (a layout the bulk decoders accepted):
    a ``uint32`` length at byte 12 (CDR: counting the NUL) and the bytes from byte 16."""
    slen = _gather(buf, starts + 12, 4).copy().view("<u4")[:, 0].astype(np.int64)
    return _strings_at(buf, starts + 16, slen - 1 if cdr else slen)


# -------------------------------------------------------------------------------------------- direct topics
def _read_direct(bag: _Bag, path: Path, topic: str, msgtype: str, conns: list[Any], duplicates: Any,
                 sort: bool) -> Trajectory:
    if msgtype == POSE_STAMPED and (bag.mcap_files or bag.ros1):
        walked = (_bag1_pose_stamped(bag.path, topic, True) if bag.ros1 else
                  _mcap_pose_stamped(bag.mcap_files, topic, True))
        if walked is not None:
            ns, xyz, q_xyzw, frames = walked
            return _finish(path, topic, ns, q_xyzw, xyz, None, duplicates, sort, source=(msgtype, frames, None))
    with _guard(path, topic):
        raws = [bytes(raw) for _, _, raw in bag.messages(conns)]
    if not raws:
        raise PosekitError(f"{path}:{topic}: the topic has no messages ({msgtype})")
    fast = None
    if msgtype == POSE_STAMPED:
        fast = decode_pose_stamped_ros1(raws) if bag.ros1 else decode_pose_stamped_cdr(raws)
    if fast is not None:
        ns, xyz, q_xyzw = fast
        joined = _joined(raws)
        assert joined is not None
        frames = _frame_ids_at(joined[0], joined[1], cdr=not bag.ros1)
        return _finish(path, topic, ns, q_xyzw, xyz, None, duplicates, sort, source=(msgtype, frames, None))
    n = len(raws)
    ns = np.empty(n, dtype=np.int64)
    xyz = np.empty((n, 3))
    q_xyzw = np.empty((n, 4))
    cov = np.empty((n, 36)) if msgtype in (POSE_COV_STAMPED, ODOMETRY) else None
    frame_ids: list[str] = []
    child_ids: list[str] | None = [] if msgtype in _CHILD_TYPES else None
    for i, raw in enumerate(raws):
        with _guard(path, f"{topic}[{i}]", f"message {i} cannot be decoded as {msgtype}"):
            msg = bag.deserialize(raw, msgtype)
        frame_ids.append(str(msg.header.frame_id))
        if child_ids is not None:
            child_ids.append(str(msg.child_frame_id))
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
    source = (msgtype, _strings(frame_ids), None if child_ids is None else _strings(child_ids))
    return _finish(path, topic, ns, q_xyzw, xyz, cov, duplicates, sort, source=source)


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


def _mcap_pose_stamped(files: Sequence[Path], topic: str, with_frames: bool = False) -> tuple[Any, ...] | None:
    """The PoseStamped messages of ``topic`` in MCAP ``files``, read by walking the records directly and decoding
    the payloads in bulk (rosbags' per-message iteration is most of the time otherwise). Messages come in rosbags'
    order: by log time, ties in file, chunk and record order. None (the caller reads through rosbags, which
    reports what is wrong) when the files hold anything this walk does not expect. ``(ns, xyz, q_xyzw)``, and
    with ``with_frames`` the frame ids fourth (:func:`_frame_ids_at`)."""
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
        offsets = base[arr[:, 2]] + arr[:, 3]
        got = _decode_cdr_at(buf, offsets, arr[:, 4])
        return (*got, _frame_ids_at(buf, offsets, cdr=True)) if got is not None and with_frames else got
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


def _bag1_pose_stamped(path: Path, topic: str, with_frames: bool = False) -> tuple[Any, ...] | None:
    """The PoseStamped messages of ``topic`` in a ROS 1 bag, by walking its records directly (like
    :func:`_mcap_pose_stamped`, ``with_frames`` too): rosbags' order (receive time, ties in file order), None when
    anything is unexpected. The type was checked by the caller through rosbags' connection list."""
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
        offsets = base[arr[:, 2]] + arr[:, 3]
        got = _decode_ros1_at(buf, offsets, arr[:, 4])
        return (*got, _frame_ids_at(buf, offsets, cdr=False)) if got is not None and with_frames else got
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
        self._memo: dict[Any, tuple[np.ndarray, np.ndarray]] = {}  # chain(): products of first parts of paths
        self._steps: dict[Any, Pose] = {}  # _at_stamps(): interpolated dynamic links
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

    def _at_stamps(self, key: tuple[str, str], sampler: tuple[str, str] | None, ns: np.ndarray) -> Pose:
        """The dynamic link ``key`` at the stamps ``ns`` (all of the sampling link ``sampler``'s), as tf2 looks
        it up: SLERP and linear interpolation between its stamps (ordered, the first of repeats kept), the end
        segments extended; cached per (link, sampler)."""
        from ..interp import slerp

        hit = self._steps.get((key, sampler))
        if hit is not None:
            return hit
        tab = self.links[key].lookup_table()
        if len(tab.ns) == 1:
            step = Pose(np.broadcast_to(tab.q[0], (len(ns), 4)), np.broadcast_to(tab.t[0], (len(ns), 3)))
        else:
            j = np.clip(np.searchsorted(tab.ns, ns, side="right") - 1, 0, max(len(tab.ns) - 2, 0))
            span = (tab.ns[j + 1] - tab.ns[j]).astype(np.float64)
            h = (ns - tab.ns[j]).astype(np.float64) / span
            step = Pose(slerp(tab.q[j], tab.q[j + 1], h), tab.t[j] + h[:, None] * (tab.t[j + 1] - tab.t[j]))
        self._steps[(key, sampler)] = step
        return step

    def chain(self, parent: str, child: str, steps: list[tuple[tuple[str, str], bool]] | None = None
              ) -> tuple[np.ndarray, Pose, Callable[[int], str]]:
        """``(stamp_ns, PARENT_from_CHILD poses, where)`` in the sampling link's bag order (``steps``: the path,
        when the caller has it already)."""
        name = f"{self.tf_topic}:{parent}.{child}"
        steps = self.path(parent, child) if steps is None else steps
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
        sampler = None if k_sample is None else steps[k_sample][0]
        # chains that share a parent, a first part of the path, a sampling link and the kept stamps share the
        # product of that part: posekit info reads every chain of the tree, ~100 for 40 frames
        memo_tail = (parent, sampler, ok.tobytes())
        # the product in plain arrays, left to right: (q, t) @ (q_s, t_s) = (q ⊗ q_s, R(q) t_s + t)
        q_tot: np.ndarray = np.broadcast_to(Q.identity(), (len(ns), 4))
        t_tot: np.ndarray = np.zeros((len(ns), 3))
        for k, (key, inverted) in enumerate(steps):
            memo_key = (tuple(steps[:k + 1]), memo_tail)
            hit = self._memo.get(memo_key)
            if hit is not None:
                q_tot, t_tot = hit
                continue
            link = self.links[key]
            if k == k_sample:
                q_s, t_s = link.q[kept], link.t[kept]
            elif link.static:  # one pose, broadcast by the product
                q_s, t_s = link.q[-1], link.t[-1]
            else:
                step = self._at_stamps(key, sampler, ns_all)
                q_s, t_s = step.quat[kept], step.translation[kept]
            if inverted:
                q_s = Q.conjugate(q_s)
                t_s = -Q.rotate(q_s, t_s)
            q_tot, t_tot = Q.multiply(q_tot, q_s), Q.rotate(q_tot, t_s) + t_tot
            self._memo[memo_key] = (q_tot, t_tot)
        total = Pose(q_tot, t_tot)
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
    return _chain_trajectory(_TfTree.load(bag, path, tf_topic), parent, child, duplicates, sort)


def _chain_trajectory(tree: _TfTree, parent: str, child: str, duplicates: Any, sort: bool,
                      steps: list[tuple[tuple[str, str], bool]] | None = None) -> Trajectory:
    ns, poses, where = tree.chain(parent, child, steps)
    name = f"{tree.tf_topic}:{parent}.{child}"
    return _finish(tree.file, name, ns, Q.to_xyzw(poses.quat), poses.translation, None, duplicates, sort, where,
                   source=(TF_MSGTYPE, parent, child))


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


def _bag_kind(target: Path, replace: bool = False) -> str:
    """The kind of a new bag at ``target``: ``"ros1"``, ``"mcap"`` or ``"folder"``; ``replace``: an existing ROS 2
    bag folder may be replaced."""
    ext = target.suffix.lower()
    if ext == ".mcap":
        return "mcap"
    if ext == ".bag":
        return "ros1"
    if target.is_dir():
        if any(target.iterdir()) and not (replace and is_bag(target)):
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


def _exists(target: Path) -> bool:
    """Whether ``target`` holds something (an empty folder holds nothing)."""
    if target.is_dir():
        return any(target.iterdir())
    return target.exists() or target.is_symlink()


def _into_kind(target: Path, bag_mode: str) -> str | None:
    """The kind of the existing bag a topic is written into (``add`` / ``replace-topic``), None when the bag is
    written new (nothing there, or ``overwrite``); refuses an existing path for ``new``."""
    if not _exists(target):
        return None
    if bag_mode == "new":
        raise PosekitError(
            f"{target}: exists; bag_mode='add' (--bag-mode add) writes the topic beside the bag's others, "
            "'replace-topic' replaces that one topic and keeps the others, 'overwrite' (--overwrite) replaces the "
            "whole bag"
        )
    if bag_mode == "overwrite":
        return None
    if not is_bag(target):
        raise PosekitError(f"{target}: exists and is not a ROS bag, so no topic can be written into it "
                           f"(bag_mode={bag_mode!r})")
    if target.is_dir():
        return "folder"
    return "ros1" if target.suffix.lower() == ".bag" else "mcap"


def _frame_values(traj: Trajectory, given: str | None, key: str, default: str | None) -> Strings | None:
    """The frame id of each message: ``given``, else the trajectory's own (``extras[key]``, as :func:`read_bag`
    records it), else ``default``."""
    if given is not None:
        return given
    v = traj.extras.get(key)
    if v is not None and v.ndim == 1 and v.dtype.kind == "U" and len(v) == len(traj):
        return str(v[0]) if bool((v == v[0]).all()) else np.asarray(v)
    return default


@dataclass(frozen=True)
class _Out:
    """The topic :func:`write_bag` writes: name, message type, frame ids, child frame ids (None: the type has
    none)."""

    topic: str
    msgtype: str
    frames: Strings
    children: Strings | None


def write_bag(
    path: str | os.PathLike[str],
    trajectory: Any,
    topic: str = "/posekit/pose",
    frame_id: str | None = None,
    *,
    child_frame_id: str | None = None,
    msgtype: str | None = None,
    bag_mode: str = "overwrite",
) -> Path:
    """Write a trajectory as one topic of a ROS bag, atomically: a new bag, or one topic added to (or replaced in)
    an existing bag whose other topics are copied unchanged.

    Args:
        path: ``.mcap`` → a ROS 2 MCAP file (rosbag2 version 9, uncompressed); ``.bag`` → a ROS 1 bag; a path
            without suffix, or an existing empty folder → a ROS 2 bag folder (sqlite3 ``.db3`` + ``metadata.yaml``).
            An existing bag written into (``bag_mode`` add / replace-topic) keeps its kind and storage.
        trajectory: a :class:`~posekit.Trajectory` (or what stands for one); ``world_from_cam`` becomes the pose of
            the body in ``frame_id``.
        topic: the topic name (a leading ``/`` is added when missing).
        frame_id: ``header.frame_id`` of every message; default: the trajectory's own (``extras["ros_frame_id"]``,
            recorded by :func:`read_bag`, per message), else ``"world"``.
        child_frame_id: ``child_frame_id`` of Odometry, TransformStamped and TF messages; default: the
            trajectory's own (``extras["ros_child_frame_id"]``). The other types have none: giving one is an error.
        msgtype: the message type (:data:`WRITE_MSGTYPES`); default :func:`output_msgtype`: the type the
            trajectory was read as, else ``PoseWithCovarianceStamped`` with a covariance and ``PoseStamped``
            without.
        bag_mode: what to do with an existing ``path``: ``"overwrite"`` (default) replaces it whole (an existing
            non-bag folder is refused); ``"new"`` refuses it; ``"add"`` writes ``topic`` into the bag beside its
            other topics (refused when the bag has ``topic`` already); ``"replace-topic"`` writes ``topic`` in place
            of the bag's messages on it. Every other connection is copied with its type, definition, hash, QoS
            (ROS 2) or caller id and latching (ROS 1), and every message with its raw bytes and log time; the
            bag's compression (ROS 1 chunks; ROS 2 file or message mode) and ROS 2 ``custom_data`` are kept.
            Nothing there yet: a new bag, whatever the mode but ``"new"``.

    Messages: ``PoseStamped``; ``PoseWithCovarianceStamped`` with the covariance converted back to ROS's order
    (:func:`posekit_to_ros_covariance`; all zeros, ROS's "unknown", without one); ``Odometry`` likewise with a zero
    twist of zero covariance (a trajectory holds no velocities); ``TransformStamped``; ``TFMessage`` with one
    transform per message (a TF chain written back). A type without covariance drops the trajectory's. Stamps are
    ``extras["stamp_ns"]`` when present and within 1 µs of the timestamps, else each timestamp's nearest
    nanosecond; the bag's log time of each message is its stamp. Quaternions are written ``x, y, z, w`` with
    ``w ≥ 0``.

    The bag is written under a temporary name in the target's folder and renamed into place (a folder: the old one
    moved aside first, and back if the rename fails); a failure leaves nothing behind and leaves an existing bag
    untouched. A bag rewritten keeps the old file's permission bits.

    Returns:
        The path written.
    """
    traj = as_trajectory(trajectory)
    target = Path(path)
    if not isinstance(topic, str) or not topic.strip("/") or any(c.isspace() for c in topic):
        raise PosekitError(f"topic: expected a ROS topic name such as '/camera/pose', got {topic!r}")
    topic = "/" + topic.lstrip("/")
    for name, value in (("frame_id", frame_id), ("child_frame_id", child_frame_id)):
        if value is not None and not isinstance(value, str):
            raise PosekitError(f"{name}: expected a string, got {type(value).__name__}")
    if bag_mode not in BAG_MODES:
        raise PosekitError(f"bag_mode: expected one of {', '.join(map(repr, BAG_MODES))}, got {bag_mode!r}")
    if len(traj) == 0:
        raise PosekitError("trajectory: has no frames to write")
    mtype = output_msgtype(traj, msgtype)
    frames = _frame_values(traj, frame_id, SOURCE_FRAME_ID, "world")
    assert frames is not None
    children = None
    if mtype in _CHILD_TYPES:
        children = _frame_values(traj, child_frame_id, SOURCE_CHILD_FRAME_ID, None)
        if children is None:
            raise PosekitError(f"child_frame_id: {mtype} messages name a child frame; give one "
                               "(child_frame_id=, --child-frame-id)")
    elif child_frame_id is not None:
        raise PosekitError(f"child_frame_id: {mtype} messages have no child frame (Odometry, TransformStamped and "
                           "TF messages have one)")
    out = _Out(topic, mtype, frames, children)
    into = _into_kind(target, bag_mode)
    kind = into or _bag_kind(target, replace=bag_mode == "overwrite")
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
            stem = target.stem if kind == "mcap" else target.name
            if kind == "ros1":
                new = tmp / target.name
                if into is None:
                    _write_ros1(new, traj, ns, out)
                else:
                    _rewrite_ros1(target, new, traj, ns, out, bag_mode)
            else:
                bagdir = tmp / stem
                if into is None:
                    _write_ros2(bagdir, traj, ns, out, kind == "mcap")
                else:
                    _rewrite_ros2(target, bagdir, traj, ns, out, bag_mode)
                new = bagdir / f"{stem}.mcap" if kind == "mcap" else bagdir
            if into is not None:
                _copy_modes(target, new)
            _place(new, target, tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return target


def _copy_modes(old: Path, new: Path) -> None:
    """Give the bag ``new`` the permission bits of the bag ``old`` it replaces (a folder: its own, its
    ``metadata.yaml``'s, and its storage files' those of the old storage)."""
    with contextlib.suppress(OSError):
        shutil.copymode(old, new)
        if old.is_dir() and new.is_dir():
            with contextlib.suppress(OSError):
                shutil.copymode(old / "metadata.yaml", new / "metadata.yaml")
            stored = [f for f in old.iterdir() if f.suffix.lower() in (".db3", ".mcap", ".zstd")]
            if stored:
                for f in new.iterdir():
                    if f.name != "metadata.yaml":
                        shutil.copymode(stored[0], f)


def _place(new: Path, target: Path, tmp: Path) -> None:
    """Rename ``new`` (inside ``tmp``) to ``target``: a file atomically; a folder by moving the old one into ``tmp``
    first (back again when the second rename fails)."""
    if not new.is_dir() or not (target.exists() or target.is_symlink()):
        os.replace(new, target)
        return
    old = tmp / ".replaced"
    os.replace(target, old)
    try:
        os.replace(new, target)
    except BaseException:
        os.replace(old, target)
        raise


def _typestore(ros1: bool) -> Any:
    """rosbags' ROS 1 Noetic (with ``tf2_msgs/msg/TFMessage``, which it lacks) or latest ROS 2 types."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if not ros1:
        return get_typestore(Stores.LATEST)
    store = get_typestore(Stores.ROS1_NOETIC)
    if TF_MSGTYPE not in store.types:
        store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TF_MSGTYPE))
    return store


def _messages(traj: Trajectory, ns: np.ndarray, out: _Out, ros1: bool, typestore: Any) -> list[bytes]:
    """The serialized messages of ``out`` (see :func:`write_bag`), one per frame."""
    q_xyzw = Q.to_xyzw(Q.canonical(traj.quats))
    xyz = traj.positions
    if out.msgtype == POSE_STAMPED and isinstance(out.frames, str):
        enc = encode_pose_stamped_ros1 if ros1 else encode_pose_stamped_cdr
        return enc(ns, xyz, q_xyzw, out.frames)
    T = typestore.types
    cov_ros = None if traj.covariance is None else posekit_to_ros_covariance(traj.covariance).reshape(-1, 36)
    serialize = typestore.serialize_ros1 if ros1 else typestore.serialize_cdr

    def at(v: Strings | None, i: int) -> str:
        return "" if v is None else v if isinstance(v, str) else str(v[i])

    result = []
    for i in range(len(traj)):
        sec, nsec = divmod(int(ns[i]), 10**9)
        stamp = T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
        frame = at(out.frames, i)
        header = T["std_msgs/msg/Header"](seq=i, stamp=stamp, frame_id=frame) if ros1 else \
            T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)
        rot = T["geometry_msgs/msg/Quaternion"](x=float(q_xyzw[i, 0]), y=float(q_xyzw[i, 1]), z=float(q_xyzw[i, 2]),
                                               w=float(q_xyzw[i, 3]))
        x, y, z = (float(v) for v in xyz[i])
        msg: Any
        if out.msgtype in (TRANSFORM_STAMPED, TF_MSGTYPE):
            tf = T[TRANSFORM_STAMPED](header=header, child_frame_id=at(out.children, i),
                                      transform=T["geometry_msgs/msg/Transform"](
                                          translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z), rotation=rot))
            msg = tf if out.msgtype == TRANSFORM_STAMPED else T[TF_MSGTYPE](transforms=[tf])
        else:
            pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=z), orientation=rot)
            if out.msgtype == POSE_STAMPED:
                msg = T[POSE_STAMPED](header=header, pose=pose)
            else:
                pwc = T["geometry_msgs/msg/PoseWithCovariance"](
                    pose=pose, covariance=np.zeros(36) if cov_ros is None else cov_ros[i].copy())
                if out.msgtype == POSE_COV_STAMPED:
                    msg = T[POSE_COV_STAMPED](header=header, pose=pwc)
                else:
                    still = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
                    twist = T["geometry_msgs/msg/TwistWithCovariance"](
                        twist=T["geometry_msgs/msg/Twist"](linear=still, angular=still), covariance=np.zeros(36))
                    msg = T[ODOMETRY](header=header, child_frame_id=at(out.children, i), pose=pwc, twist=twist)
        result.append(serialize(msg, out.msgtype))
    return result


def _write_ros1(target: Path, traj: Trajectory, ns: np.ndarray, out: _Out) -> None:
    from rosbags.rosbag1 import Writer

    store = _typestore(True)
    raws = _messages(traj, ns, out, True, store)
    with Writer(target) as writer:
        conn = writer.add_connection(out.topic, out.msgtype, typestore=store)
        for t, raw in zip(ns.tolist(), raws, strict=True):
            writer.write(conn, t, raw)


def _write_ros2(bagdir: Path, traj: Trajectory, ns: np.ndarray, out: _Out, mcap: bool) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = _typestore(False)
    raws = _messages(traj, ns, out, False, store)
    plugin = StoragePlugin.MCAP if mcap else StoragePlugin.SQLITE3
    with Writer(bagdir, version=9, storage_plugin=plugin) as writer:
        conn = writer.add_connection(out.topic, out.msgtype, typestore=store)
        for t, raw in zip(ns.tolist(), raws, strict=True):
            writer.write(conn, t, raw)


# -------------------------------------------------------------------------------------------- writing into a bag
@contextlib.contextmanager
def _opened(reader_type: Any, src: Path) -> Iterator[Any]:
    """rosbags' reader of the bag a topic is written into; a bag it cannot open is one PosekitError line."""
    with _guard(src, None, "cannot be read as a ROS bag, so no topic can be written into it"):
        reader = reader_type(src)
        reader.open()
    try:
        yield reader
    finally:
        with contextlib.suppress(Exception):
            reader.close()


def _kept(src: Path, connections: Sequence[Any], topic: str, bag_mode: str) -> list[Any]:
    """The connections of an existing bag that are copied: all but ``topic``'s (refused for ``add`` when it has
    any)."""
    mine = [c for c in connections if _match(c.topic, topic)]
    if mine and bag_mode == "add":
        typ = mine[0].msgtype
        count = sum(int(c.msgcount) for c in mine)
        raise PosekitError(f"{src}: already has the topic {mine[0].topic} ({typ}, {count} msgs); "
                           "bag_mode='replace-topic' (--bag-mode replace-topic) replaces it, or write another topic")
    return [c for c in connections if not _match(c.topic, topic)]


def _copy_messages(src: Path, writer: Any, reader: Any, kept: Sequence[Any], conns: dict[int, Any], new_conn: Any,
                   ns: np.ndarray, raws: Sequence[bytes]) -> None:
    """Write the ``kept`` connections' messages (raw bytes and log times as read) and the new ones, merged in log
    time order (a tie: the bag's messages first), and check every message of the bag got across."""
    old = ((int(t), 0, conns[c.id], raw) for c, t, raw in reader.messages(connections=list(kept))) if kept \
        else iter(())
    new = ((int(t), 1, new_conn, raw) for t, raw in zip(ns.tolist(), raws, strict=True))
    copied = 0
    for t, mine, conn, raw in heapq.merge(old, new, key=lambda r: (r[0], r[1])):
        writer.write(conn, t, raw)
        copied += 1 - mine
    expected = sum(int(c.msgcount) for c in kept)
    if copied != expected:
        raise PosekitError(f"{src}: {copied} of the bag's {expected} messages on its other topics were read; the bag "
                           "is left as it was")


def _rewrite_ros1(src: Path, dst: Path, traj: Trajectory, ns: np.ndarray, out: _Out, bag_mode: str) -> None:
    from rosbags.rosbag1 import Reader, Writer
    from rosbags.rosbag1.reader import decompressors

    store = _typestore(True)
    raws = _messages(traj, ns, out, True, store)
    with _opened(Reader, src) as reader:
        kept = _kept(src, reader.connections, out.topic, bag_mode)
        writer = Writer(dst)
        used = {name for name, fn in decompressors.items() for ch in reader.chunks.values()
                if ch.decompressor is fn and name != "none"}
        if used:
            writer.set_compression(Writer.CompressionFormat[sorted(used)[0].upper()])
        with writer:
            made: dict[tuple[Any, ...], Any] = {}
            conns: dict[int, Any] = {}
            for c in kept:
                key = (c.topic, c.msgtype, c.msgdef.data, c.digest, c.ext.callerid, c.ext.latching)
                if key not in made:
                    made[key] = writer.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, md5sum=c.digest,
                                                      callerid=c.ext.callerid, latching=c.ext.latching)
                conns[c.id] = made[key]
            new_conn = writer.add_connection(out.topic, out.msgtype, typestore=store)
            _copy_messages(src, writer, reader, kept, conns, new_conn, ns, raws)


def _ros2_definition(src: Path, c: Any, store: Any) -> tuple[str, str]:
    """``(msgdef, rihs01)`` of a ROS 2 connection to copy: the bag's own, else rosbags' for a type it knows."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    msgdef, digest = str(c.msgdef.data or ""), str(c.digest or "")
    if msgdef and digest:
        return msgdef, digest
    if c.msgtype in store.types:
        gen, _ = store.generate_msgdef(c.msgtype, ros_version=2)
        return msgdef or gen, digest or store.hash_rihs01(c.msgtype)
    if msgdef and not msgdef.startswith("=" * 80 + "\nIDL: "):
        with contextlib.suppress(Exception):
            own = get_typestore(Stores.LATEST)
            own.register(get_types_from_msg(msgdef, c.msgtype))
            return msgdef, own.hash_rihs01(c.msgtype)
    raise PosekitError(f"{src}: the topic {c.topic} ({c.msgtype}) carries no definition of its type that the copy "
                       "could keep; the bag is left as it was")


def _rewrite_ros2(src: Path, bagdir: Path, traj: Trajectory, ns: np.ndarray, out: _Out, bag_mode: str) -> None:
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, Reader, StoragePlugin, Writer

    store = _typestore(False)
    raws = _messages(traj, ns, out, False, store)
    with _opened(Reader, src) as reader:
        kept = _kept(src, reader.connections, out.topic, bag_mode)
        storage: Any = reader.storage
        parts = list(getattr(storage, "storages", None) or [storage])
        mcap = all(type(x).__name__ == "McapReader" for x in parts)
        writer = Writer(bagdir, version=9, storage_plugin=StoragePlugin.MCAP if mcap else StoragePlugin.SQLITE3)
        mode = (reader.compression_mode or "").lower()
        if mode in ("file", "message"):
            writer.set_compression(CompressionMode[mode.upper()], CompressionFormat.ZSTD)
        for key, value in (getattr(storage.metadata, "custom", None) or {}).items():
            writer.set_custom_data(str(key), str(value))
        with writer:
            made: dict[tuple[Any, ...], Any] = {}
            conns: dict[int, Any] = {}
            for c in kept:
                msgdef, digest = _ros2_definition(src, c, store)
                key = (c.topic, c.msgtype, c.ext.serialization_format, repr(c.ext.offered_qos_profiles))
                if key not in made:
                    made[key] = writer.add_connection(
                        c.topic, c.msgtype, msgdef=msgdef, rihs01=digest,
                        serialization_format=c.ext.serialization_format,
                        offered_qos_profiles=c.ext.offered_qos_profiles)
                conns[c.id] = made[key]
            new_conn = writer.add_connection(out.topic, out.msgtype, typestore=store)
            _copy_messages(src, writer, reader, kept, conns, new_conn, ns, raws)

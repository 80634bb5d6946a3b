"""posekit.io.ros's edges that the mutation run over ``posekit/io/`` left untested (MUTATION.md): which typestore
deserializes a bag (rosbags' own, or one built from the bag's MSG or IDL definitions), which reader path a topic
takes (the direct MCAP / ROS 1 walks, the bulk decoders, rosbags' deserializer) and what each reports when it
fails, the exact stamps kept under each duplicate policy, TF lookups at a link's own stamps and among repeated
stamps, the names (topics and frames starting with ``X``, which the ``lstrip`` mutants would eat), the writers'
files, and the small helpers (error text, covariance conversions, the codecs, ``is_bag``).

Every expected value is written out by hand (a known answer, an exact text), or comes from a second method:
rosbags' own reader, writer, serializer and deserializer, or the exception rosbags itself raises on the same
bytes."""

from __future__ import annotations

import sqlite3
import tempfile
import warnings
from types import SimpleNamespace

import numpy as np
import pytest
from contract_helpers import error_message as _message
from test_io_mutation import _T0, _tf_msgs, _zq
from test_io_ros import _store, _transform, make_msg, write_bag_rosbags

from posekit import quat as Q
from posekit.io import ros
from posekit.sync import DuplicateTimestampsWarning
from posekit.trajectory import Trajectory

SEP = "=" * 80 + "\n"


def _rosbags_text(exc: BaseException) -> str:
    """``TYPE: first line`` of an exception rosbags raised, as the module docstring says errors quote it."""
    return f"{type(exc).__name__}: {str(exc).strip().splitlines()[0]}"


def _rows(rng, n, t0=_T0):
    ns = (t0 + np.cumsum(rng.integers(10**7, 3 * 10**8, n))).astype(np.int64)
    return ns, rng.normal(size=(n, 3)), Q.to_xyzw(Q.random(n, rng))


def _bag_of(tmp_path, name, kind, msgtype, ns, xyz, q, topic="/p", frame="map"):
    T = _store(kind == "ros1").types
    msgs = [make_msg(T, msgtype, int(ns[i]), xyz[i], q[i], ros1=kind == "ros1", frame=frame, seq=i)
            for i in range(len(ns))]
    path = tmp_path / (name + (".bag" if kind == "ros1" else ""))
    return write_bag_rosbags(path, {topic: (msgtype, msgs)}, kind)


# ============================================================================================ helpers
def test_rosbags_error_text_is_the_type_and_the_first_line():
    assert ros._rosbags_error(ValueError()) == "ValueError"
    assert ros._rosbags_error(KeyError("")) == "KeyError: ''"
    assert ros._rosbags_error(ValueError("   \n ")) == "ValueError"
    assert ros._rosbags_error(ValueError("  bad record\n second line ")) == "ValueError: bad record"


def test_covariance_conversions_take_integers_and_name_a_bad_shape():
    flat = np.arange(36)  # integers: the result is float64 all the same
    c = ros.ros_to_posekit_covariance(flat)
    assert c.dtype == np.float64
    # posekit [δθ, δc] index k is ROS index (3, 4, 5, 0, 1, 2)[k]: row k, column m holds 6 * perm[k] + perm[m]
    perm = [3, 4, 5, 0, 1, 2]
    np.testing.assert_array_equal(c, [[6 * a + b for b in perm] for a in perm])
    back = ros.posekit_to_ros_covariance(c.astype(np.int64))
    assert back.dtype == np.float64
    np.testing.assert_array_equal(back.reshape(36), flat)
    assert _message(lambda: ros.ros_to_posekit_covariance(np.zeros(5))) == \
        "cov_ros: expected shape (..., 6, 6) or (..., 36), got (5,)"
    assert _message(lambda: ros.posekit_to_ros_covariance(np.zeros((2, 3, 3)))) == \
        "cov: expected shape (..., 6, 6), got (2, 3, 3)"


def test_codecs_of_no_payloads_and_of_integer_arrays():
    assert ros.decode_pose_stamped_cdr([]) is None
    assert ros.decode_pose_stamped_ros1([]) is None
    ns = np.array([_T0 + 5, _T0 + 10**9 + 7])
    xyz = np.array([[1, 2, 3], [-4, 5, 6]])  # integers: written as float64 all the same
    q = np.array([[0, 0, 0, 1], [1, 0, 0, 0]])
    for ros1, enc in ((False, ros.encode_pose_stamped_cdr), (True, ros.encode_pose_stamped_ros1)):
        store = _store(ros1)
        for i, raw in enumerate(enc(ns, xyz, q, "map")):
            msg = store.deserialize_ros1(raw, ros.POSE_STAMPED) if ros1 else \
                store.deserialize_cdr(raw, ros.POSE_STAMPED)
            p, o = msg.pose.position, msg.pose.orientation
            assert [p.x, p.y, p.z, o.x, o.y, o.z, o.w] == [*map(float, xyz[i]), *map(float, q[i])]
            assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == divmod(int(ns[i]), 10**9)


def test_is_bag_wants_metadata_and_storage_in_a_folder(tmp_path):
    only_storage = tmp_path / "s"
    only_storage.mkdir()
    (only_storage / "s.mcap").write_bytes(b"")
    (only_storage / "s.db3").write_bytes(b"")
    only_meta = tmp_path / "m"
    only_meta.mkdir()
    (only_meta / "metadata.yaml").write_text("x: 1\n")
    (only_meta / "notes.txt").write_text("x")
    assert not ros.is_bag(only_storage) and not ros.is_bag(only_meta)
    (only_meta / "m.DB3").write_bytes(b"")
    assert ros.is_bag(only_meta)


# ============================================================================================ typestores
_TS = ros.TRANSFORM_STAMPED


def _conn(msgtype, digest, fmt, data):
    from rosbags.interfaces import MessageDefinition

    return SimpleNamespace(msgtype=msgtype, digest=digest, msgdef=MessageDefinition(fmt, data))


def _fields(store, msgtype):
    return [name for name, _ in store.fielddefs[msgtype][1]]


def test_typestore_is_rosbags_own_when_every_digest_matches_or_is_missing():
    from rosbags.interfaces import MessageDefinitionFormat as F
    from rosbags.typesys import Stores, get_typestore

    for ros1, store in ((False, get_typestore(Stores.LATEST)), (True, get_typestore(Stores.ROS1_NOETIC))):
        msgdef, md5 = store.generate_msgdef(_TS)
        digest = md5 if ros1 else store.hash_rihs01(_TS)
        # a definition text that does not even parse: with the digest rosbags knows, it is never looked at
        for d in (digest, ""):
            assert ros._typestore_from([_conn(_TS, d, F.MSG, "not a definition {")], store, ros1) is store
        other = "0" * 32 if ros1 else "RIHS01_" + "0" * 64
        conns = [_conn("std_msgs/msg/String", "x", F.MSG, "string data"), _conn(_TS, other, F.MSG, msgdef)]
        built = ros._typestore_from(conns, store, ros1)  # a digest rosbags does not know: built from the bag
        assert built is not store
        assert _fields(built, _TS) == ["header", "child_frame_id", "transform"]


def test_typestore_takes_the_bags_definition_of_a_type_rosbags_defines_otherwise():
    """A bag whose TransformStamped has a field more than rosbags' (another distribution's or a vendor's): the
    bag's definition replaces rosbags' one, and the types it refers to come from rosbags."""
    from rosbags.interfaces import MessageDefinitionFormat as F
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    text = ("std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n"
            "uint32 quality\n")
    built = ros._typestore_from([_conn(_TS, "0" * 32, F.MSG, text)], store, True)
    assert _fields(built, _TS) == ["header", "child_frame_id", "transform", "quality"]
    assert _fields(built, "geometry_msgs/msg/Transform") == ["translation", "rotation"]
    assert _fields(store, _TS) == ["header", "child_frame_id", "transform"]  # rosbags' own store is untouched


def test_a_ros1_bag_with_its_own_pose_stamped_definition_reads(tmp_path):
    """End to end: a ROS 1 bag written (by rosbags' writer) with a PoseStamped that has one field more than rosbags'
    own, so its definition and md5 are the bag's: posekit reads the poses from the definition the bag embeds."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    from test_io_ros import _header, _pose

    from posekit.io import read_trajectory

    ps = ros.POSE_STAMPED
    base = get_typestore(Stores.ROS1_NOETIC)
    custom = get_typestore(Stores.EMPTY)
    custom.register({name: fields for name, fields in base.fielddefs.items() if name != ps})
    custom.register(get_types_from_msg("std_msgs/Header header\ngeometry_msgs/Pose pose\nuint32 quality\n", ps))
    T = custom.types
    rng = np.random.default_rng(3)
    xyz, q = rng.normal(size=(4, 3)), Q.random(4, rng)
    path = tmp_path / "own.bag"
    with Writer(path) as w:
        c = w.add_connection("/pose", ps, typestore=custom)
        for k in range(4):
            ns = _T0 + k * 10**9
            msg = T[ps](header=_header(T, ns, "map", True), pose=_pose(T, xyz[k], Q.to_xyzw(q[k:k + 1])[0]),
                        quality=7)
            w.write(c, ns, custom.serialize_ros1(msg, ps))
    traj = read_trajectory(path)
    np.testing.assert_array_equal(traj.positions, xyz)
    np.testing.assert_allclose(Q.angle_between(traj.quats, q), 0.0, atol=1e-7)
    np.testing.assert_allclose(traj.timestamps, _T0 / 1e9 + np.arange(4.0), rtol=0, atol=1e-6)


def _idl(msgtype, body):
    pkg, _, name = msgtype.split("/")
    return f"module {pkg} {{\n  module msg {{\n    struct {name} {{\n{body}    }};\n  }};\n}};\n"


def test_typestore_from_idl_definitions_plain_and_as_rosbag2_writes_them():
    from rosbags.interfaces import MessageDefinitionFormat as F
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.LATEST)
    extra = "posekit_test/msg/Extra"  # a type rosbags does not have: it is in the result only if parsed
    dep = _idl(extra, "      uint32 a;\n      float64 b;\n")
    main = _idl(_TS, "      std_msgs::msg::Header header;\n      string child_frame_id;\n"
                     "      geometry_msgs::msg::Transform transform;\n")
    # rosbag2's ros2idl schema: each type's IDL after a line of 80 '=' and a line "IDL: TYPE"
    joined = f"{SEP}IDL: {extra}\n{dep}{SEP}IDL: {_TS}\n{main}"
    for data in (joined, dep + main):
        built = ros._typestore_from([_conn(_TS, "RIHS01_" + "0" * 64, F.IDL, data)], store, False)
        assert extra not in store.fielddefs
        assert _fields(built, extra) == ["a", "b"]
        assert _fields(built, _TS) == ["header", "child_frame_id", "transform"]
    # a definition in neither format (rosbags' NONE) adds nothing: rosbags' own types
    assert ros._typestore_from([_conn(_TS, "RIHS01_1", F.NONE, "")], store, False) is store


def _bag_with_msgdef(tmp_path, name, ros1, msgdef, digest):
    """A TransformStamped topic of standard messages, its connection carrying ``msgdef`` and ``digest``."""
    store = _store(ros1)
    T = store.types
    ns, xyz, q = _rows(np.random.default_rng(3), 3)
    msgs = [make_msg(T, _TS, int(ns[i]), xyz[i], q[i], ros1=ros1) for i in range(3)]
    if ros1:
        from rosbags.rosbag1 import Writer as W1

        path = tmp_path / f"{name}.bag"
        with W1(path) as w:
            c = w.add_connection("/t", _TS, msgdef=msgdef, md5sum=digest)
            for i, m in enumerate(msgs):
                w.write(c, int(ns[i]), store.serialize_ros1(m, _TS))
    else:
        from rosbags.rosbag2 import Writer

        path = tmp_path / name
        with Writer(path, version=9) as w:
            c = w.add_connection("/t", _TS, msgdef=msgdef, rihs01=digest)
            for i, m in enumerate(msgs):
                w.write(c, int(ns[i]), store.serialize_cdr(m, _TS))
    return path, ns, xyz, q


@pytest.mark.parametrize("ros1", [False, True])
def test_a_bag_whose_digest_rosbags_knows_is_read_with_rosbags_types(tmp_path, ros1):
    """The bag's definition text is a different layout (a field in front), but its digest is the standard one:
    rosbags' own types decode the messages, as written."""
    from rosbags.typesys import Stores, get_typestore

    ref = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.LATEST)
    msgdef, md5 = ref.generate_msgdef(_TS)
    path, ns, xyz, q = _bag_with_msgdef(tmp_path, "k", ros1, "uint32 extra\n" + msgdef,
                                        md5 if ros1 else ref.hash_rihs01(_TS))
    tr = ros.read_bag(path, "/t")
    np.testing.assert_array_equal(tr.extras["stamp_ns"], ns)
    np.testing.assert_array_equal(tr.positions, xyz)


# ============================================================================================ opening bags
def _compressed_mcap_folder(tmp_path, ns, xyz, q):
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

    store = _store(False)
    folder = tmp_path / "zm"
    w = Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP)
    w.set_compression(CompressionMode.MESSAGE, CompressionFormat.ZSTD)
    with w:
        c = w.add_connection("/p", ros.POSE_STAMPED, typestore=store)
        for i in range(len(ns)):
            w.write(c, int(ns[i]), store.serialize_cdr(make_msg(store.types, ros.POSE_STAMPED, int(ns[i]), xyz[i],
                                                                q[i]), ros.POSE_STAMPED))
    return folder


def test_bag_keeps_its_path_closes_its_reader_and_walks_only_uncompressed_mcap(tmp_path, monkeypatch):
    from rosbags.rosbag1 import Reader as R1
    from rosbags.rosbag2 import Reader as R2

    closed = []
    for cls in (R1, R2):
        monkeypatch.setattr(cls, "close", lambda self, real=cls.close: closed.append(type(self)) or real(self))
    ns, xyz, q = _rows(np.random.default_rng(4), 4)
    paths = {kind: _bag_of(tmp_path, kind, kind, ros.POSE_STAMPED, ns, xyz, q) for kind in ("sqlite3", "ros1")}
    paths["zstd"] = _compressed_mcap_folder(tmp_path, ns, xyz, q)
    for kind, path in paths.items():
        closed.clear()
        with ros._open(path) as bag:
            assert bag.path == path
            assert bag.mcap_files == []  # sqlite3, ROS 1, and MCAP whose messages are compressed: no direct walk
            # rosbags' messages(connections=[]) would be every message: an empty list gives none
            assert list(bag.messages([])) == []
        assert closed == [R1 if kind == "ros1" else R2], kind
        tr = ros.read_bag(path, "/p")
        np.testing.assert_array_equal(tr.extras["stamp_ns"], ns)
        np.testing.assert_array_equal(tr.positions, xyz)


def test_a_topic_of_two_connections_gives_the_messages_of_both(tmp_path):
    from rosbags.rosbag1 import Writer as W1

    store = _store(True)
    ns, xyz, q = _rows(np.random.default_rng(6), 5)
    path = tmp_path / "two.bag"
    with W1(path) as w:
        conns = [w.add_connection("/p", _TS, typestore=store, callerid=c) for c in ("/a", "/b")]
        for i in range(5):
            w.write(conns[i % 2], int(ns[i]), store.serialize_ros1(make_msg(store.types, _TS, int(ns[i]), xyz[i],
                                                                            q[i], ros1=True), _TS))
    assert ros.list_pose_topics(path) == [ros.TopicInfo("/p", _TS, 5)]
    tr = ros.read_bag(path, "/p")
    np.testing.assert_array_equal(tr.extras["stamp_ns"], ns)
    np.testing.assert_array_equal(tr.positions, xyz)


# ============================================================================================ reader paths
def _spy(monkeypatch, calls, name, result=None):
    real = getattr(ros, name)

    def spy(*args):
        calls.append((name, *args))
        return real(*args) if result is None else result(*args)

    monkeypatch.setattr(ros, name, spy)


def _kind_bag(tmp_path, kind, msgtype, ns, xyz, q):
    path = _bag_of(tmp_path, "b", "mcap" if kind == "mcap-file" else kind, msgtype, ns, xyz, q)
    return next(path.glob("*.mcap")) if kind == "mcap-file" else path


@pytest.mark.parametrize("kind", ["mcap", "mcap-file", "ros1", "sqlite3"])
def test_pose_stamped_topics_take_the_direct_walk_where_there_is_one(tmp_path, monkeypatch, kind):
    ns, xyz, q = _rows(np.random.default_rng(7), 4)
    path = _kind_bag(tmp_path, kind, ros.POSE_STAMPED, ns, xyz, q)
    other = _bag_of(tmp_path, "t", "ros1" if kind == "ros1" else "mcap", _TS, ns, xyz, q)
    calls: list = []
    for name in ("_mcap_pose_stamped", "_bag1_pose_stamped", "decode_pose_stamped_cdr", "decode_pose_stamped_ros1"):
        _spy(monkeypatch, calls, name)
    tr = ros.read_bag(path, "p")
    mcap = next(path.glob("*.mcap")) if kind == "mcap" else path
    walk = {"mcap": ("_mcap_pose_stamped", [mcap], "/p"), "mcap-file": ("_mcap_pose_stamped", [path], "/p"),
            "ros1": ("_bag1_pose_stamped", path, "/p")}
    if kind in walk:
        assert [(c[0], list(c[1]) if c[0] == "_mcap_pose_stamped" else c[1], c[2]) for c in calls] == [walk[kind]]
    else:  # no walk for sqlite3: rosbags' messages, bulk-decoded
        assert [c[0] for c in calls] == ["decode_pose_stamped_cdr"] and len(calls[0][1]) == 4
    np.testing.assert_array_equal(tr.extras["stamp_ns"], ns)
    np.testing.assert_array_equal(tr.positions, xyz)
    calls.clear()
    tr = ros.read_bag(other, "/p")  # another type: rosbags' deserializer, no walk, no bulk decoder
    assert calls == []
    np.testing.assert_array_equal(tr.positions, xyz)


def _raws_by_rosbags(path, topic):
    from rosbags.rosbag1 import Reader as R1
    from rosbags.rosbag2 import Reader as R2

    with (R1 if path.suffix == ".bag" else R2)(path) as r:
        return [bytes(raw) for _, _, raw in r.messages(connections=[c for c in r.connections if c.topic == topic])]


@pytest.mark.parametrize("kind", ["mcap", "ros1"])
def test_when_the_direct_walk_declines_the_payloads_are_bulk_decoded(tmp_path, monkeypatch, kind):
    ns, xyz, q = _rows(np.random.default_rng(8), 5)
    path = _kind_bag(tmp_path, kind, ros.POSE_STAMPED, ns, xyz, q)
    calls: list = []
    for name in ("_mcap_pose_stamped", "_bag1_pose_stamped"):
        _spy(monkeypatch, calls, name, result=lambda *a: None)
    for name in ("decode_pose_stamped_cdr", "decode_pose_stamped_ros1"):
        _spy(monkeypatch, calls, name)
    tr = ros.read_bag(path, "/p")
    decoder = "decode_pose_stamped_ros1" if kind == "ros1" else "decode_pose_stamped_cdr"
    assert [c[0] for c in calls][1:] == [decoder]
    assert calls[1][1] == _raws_by_rosbags(path, "/p")
    np.testing.assert_array_equal(tr.extras["stamp_ns"], ns)
    np.testing.assert_array_equal(tr.positions, xyz)


def test_big_endian_pose_stamped_is_read_message_by_message(tmp_path):
    from rosbags.rosbag2 import Writer

    store = _store(False)
    ns, xyz, q = _rows(np.random.default_rng(9), 3)
    path = tmp_path / "be"
    with Writer(path, version=9) as w:
        c = w.add_connection("/p", ros.POSE_STAMPED, typestore=store)
        for i in range(3):
            m = make_msg(store.types, ros.POSE_STAMPED, int(ns[i]), xyz[i], q[i])
            w.write(c, int(ns[i]), store.serialize_cdr(m, ros.POSE_STAMPED, little_endian=False))
    tr = ros.read_bag(path, "/p")
    np.testing.assert_array_equal(tr.extras["stamp_ns"], ns)
    np.testing.assert_array_equal(tr.positions, xyz)
    np.testing.assert_allclose(Q.angle_between(tr.quats, Q.from_xyzw(q)), 0, atol=1e-7)


def test_a_topic_whose_messages_are_missing_from_the_storage(tmp_path):
    """metadata.yaml counts 3 messages that the .db3 no longer holds."""
    ns, xyz, q = _rows(np.random.default_rng(10), 3)
    for msgtype in (ros.POSE_STAMPED, _TS):
        path = _bag_of(tmp_path, msgtype.rsplit("/", 1)[1], "sqlite3", msgtype, ns, xyz, q)
        with sqlite3.connect(next(path.glob("*.db3"))) as db:
            db.execute("DELETE FROM messages")
        assert _message(lambda path=path: ros.read_bag(path, "/p")) == \
            f"{path}:/p: the topic has no messages ({msgtype})"


def _corrupt_ros1_chunk(tmp_path, topics, name="bad.bag"):
    """A ROS 1 bag of LZ4 chunks whose first chunk's compressed bytes are overwritten: the index at the end still
    opens, reading the messages fails."""
    from rosbags.rosbag1 import Writer as W1

    store = _store(True)
    path = tmp_path / name
    w = W1(path)
    w.set_compression(W1.CompressionFormat.LZ4)
    with w:
        for topic, (typ, msgs) in topics.items():
            c = w.add_connection(topic, typ, typestore=store)
            for k, m in enumerate(msgs):
                w.write(c, _T0 + k, store.serialize_ros1(m, typ))
    data = bytearray(path.read_bytes())
    at = data.index(b"compression=lz4")
    data[at + 200 : at + 260] = b"\xff" * 60
    path.write_bytes(bytes(data))
    return path


def _rosbags_reading_error(path, topic):
    from rosbags.rosbag1 import Reader as R1

    with R1(path) as r, pytest.raises(Exception) as err:  # noqa: PT011 - whatever rosbags raises is quoted
        list(r.messages(connections=[c for c in r.connections if c.topic == topic]))
    return _rosbags_text(err.value)


def test_a_corrupt_chunk_names_the_file_and_the_topic(tmp_path):
    T = _store(True).types
    ns, xyz, q = _rows(np.random.default_rng(11), 40)
    msgs = [make_msg(T, _TS, int(ns[i]), xyz[i], q[i], ros1=True) for i in range(40)]
    path = _corrupt_ros1_chunk(tmp_path, {"/t": (_TS, msgs)})
    assert _message(lambda: ros.read_bag(path, "/t")) == \
        f"{path}:/t: cannot be read as a ROS bag ({_rosbags_reading_error(path, '/t')})"
    tfs = [T[ros.TF_MSGTYPE](transforms=[_transform(T, int(ns[i]), "odom", "base", xyz[i], q[i], True)])
           for i in range(40)]
    tf = _corrupt_ros1_chunk(tmp_path, {"/tf": (ros.TF_MSGTYPE, tfs)}, "tf.bag")
    assert _message(lambda: ros.read_bag(tf, "/tf:odom.base")) == \
        f"{tf}:/tf: cannot be read as a ROS bag ({_rosbags_reading_error(tf, '/tf')})"


def test_a_malformed_message_inside_a_run_of_same_size_records_is_left_to_rosbags(tmp_path):
    """Record 10 of 20 equal-size MCAP message records (the walk reads records 8 on in bulk) claims a frame id
    8 bytes longer than its payload holds: rosbags' deserializer reports it, by index."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = _store(False)
    ns, xyz, q = _rows(np.random.default_rng(14), 20)
    raws = ros.encode_pose_stamped_cdr(ns, xyz, q, "abcdefghijkl")  # 13 bytes with the NUL: 92-byte payloads
    bad = bytearray(raws[10])
    bad[12:16] = (13 + 8).to_bytes(4, "little")
    raws[10] = bytes(bad)
    folder = tmp_path / "mal"
    with Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/p", ros.POSE_STAMPED, typestore=store)
        for i, raw in enumerate(raws):
            w.write(c, int(ns[i]), raw)
    with pytest.raises(Exception) as err:  # noqa: PT011 - whatever rosbags raises is quoted
        store.deserialize_cdr(raws[10], ros.POSE_STAMPED)
    assert _message(lambda: ros.read_bag(folder, "/p")) == (
        f"{folder}:/p[10]: message 10 cannot be decoded as geometry_msgs/msg/PoseStamped ({_rosbags_text(err.value)})")


# ============================================================================================ stamps and TF
def _twin_rows(rng, groups):
    """Rows in a shuffled bag order whose stamps come in pairs 1 ns apart: one float second count per pair."""
    base = _T0 + np.arange(groups, dtype=np.int64) * 10**7
    ns = rng.permutation(np.r_[base, base + 1])
    return ns, rng.normal(size=(len(ns), 3)), Q.to_xyzw(Q.random(len(ns), rng))


@pytest.mark.parametrize("duplicates", ["first", "last"])
def test_the_exact_stamp_kept_is_that_of_the_row_the_policy_keeps(tmp_path, duplicates):
    ns, xyz, q = _twin_rows(np.random.default_rng(15), 200)
    path = _bag_of(tmp_path, "tw", "mcap", ros.POSE_STAMPED, ns, xyz, q)
    with pytest.warns(DuplicateTimestampsWarning):
        tr = ros.read_bag(path, "/p", duplicates=duplicates, sort=True)
    # by the documented formula sec + nanosec * 1e-9, rows grouped by float time, in bag order
    groups: dict[float, list[int]] = {}
    for i, v in enumerate(ns.tolist()):
        groups.setdefault(float(v // 10**9) + (v % 10**9) * 1e-9, []).append(i)
    keep = [rows[0] if duplicates == "first" else rows[-1] for _, rows in sorted(groups.items())]
    assert len(keep) < len(ns)
    np.testing.assert_array_equal(tr.extras["stamp_ns"], ns[keep])
    np.testing.assert_array_equal(tr.positions, xyz[keep])


def _tf_bag(tmp_path, name, rows, static=()):
    T = _store(False).types
    topics = {"/tf": (ros.TF_MSGTYPE, _tf_msgs(T, rows))}
    if static:
        topics["/tf_static"] = (ros.TF_MSGTYPE, _tf_msgs(T, static))
    return write_bag_rosbags(tmp_path / name, topics)


def test_tf_lookup_keeps_the_first_of_repeated_stamps_in_bag_order(tmp_path):
    rng = np.random.default_rng(16)
    stamps = rng.permutation(np.repeat(np.arange(60), 2))  # each stamp twice, in no order
    rows = [(int(s), "map", "odom", [i, 0, 0], _zq(0)) for i, s in enumerate(stamps)]  # x = the bag position
    rows += [(s, "odom", "base", [0, 0, 0], _zq(0)) for s in range(60)]
    tr = ros.read_bag(_tf_bag(tmp_path, "rep", rows), "/tf:map.base")
    first = [int(np.flatnonzero(stamps == s)[0]) for s in range(60)]
    np.testing.assert_array_equal(tr.positions[:, 0], first)


def test_tf_lookup_at_a_links_own_stamp_is_that_transform_exactly(tmp_path):
    # at 10 s the lookup is transform 1 itself; interpolating from transform 0 at h = 1 gives 1e20 + (3 - 1e20) = 0
    rows = [(0, "map", "odom", [1e20, 0, 0], _zq(0)), (10, "map", "odom", [3, 0, 0], _zq(0)),
            (20, "map", "odom", [3, 0, 0], _zq(0)), *[(s, "odom", "base", [0, 0, 0], _zq(0)) for s in (0, 10, 20)]]
    tr = ros.read_bag(_tf_bag(tmp_path, "own", rows), "/tf:map.base")
    np.testing.assert_array_equal(tr.positions[:, 0], [1e20, 3, 3])


def test_tf_topic_of_empty_messages_has_no_frames(tmp_path):
    T = _store(False).types
    path = write_bag_rosbags(tmp_path / "e", {"/tf": (ros.TF_MSGTYPE, [T[ros.TF_MSGTYPE](transforms=[])] * 2)})
    assert _message(lambda: ros.read_bag(path, "/tf:a.b")) == \
        f"{path}:/tf:a.b: TF chain never connects: no frame 'a' in /tf or /tf_static (frames: none)"


def test_tf_chain_warnings_name_the_file_and_the_chain(tmp_path):
    path = _tf_bag(tmp_path, "s", [(s, "odom", "base", [s, 0, 0], _zq(0)) for s in (3, 1, 2)])
    for topic in (None, "/tf:odom.base"):
        with pytest.warns(DuplicateTimestampsWarning) as got:
            tr = ros.read_bag(path, topic, sort=True)
        assert [str(w.message) for w in got] == [f"{path}:/tf:odom.base: sorted 3 out-of-order line(s)"]
        np.testing.assert_array_equal(tr.positions[:, 0], [1, 2, 3])


# ============================================================================================ names
def test_topics_and_frames_starting_with_x_keep_their_names(tmp_path):
    ns, xyz, q = _rows(np.random.default_rng(17), 3)
    path = _bag_of(tmp_path, "x", "sqlite3", ros.POSE_STAMPED, ns, xyz, q, topic="/X")
    for name in ("X", "/X"):
        np.testing.assert_array_equal(ros.read_bag(path, name).positions, xyz)
    rows = [(s, "/Xmap", "Xodom", [1, 2, 3], _zq(90)) for s in (1, 2)]
    rows += [(s, "Xodom", "/Xbase", [s, 0, 0], _zq(0)) for s in (1, 2)]
    tf = _tf_bag(tmp_path, "xf", rows)
    assert [t.name for t in ros.list_pose_topics(tf)] == ["/tf:Xmap.Xbase", "/tf:Xmap.Xodom", "/tf:Xodom.Xbase"]
    tr = ros.read_bag(tf, "/tf:/Xmap./Xbase")
    np.testing.assert_allclose(tr.positions, [[1, 3, 3], [1, 4, 3]], atol=1e-12)  # (1, 2, 3) + Rz(90) (s, 0, 0)
    out = ros.write_bag(tmp_path / "w.mcap", tr, topic="X")
    assert [t.name for t in ros.list_pose_topics(out)] == ["/X"]


# ============================================================================================ listing in errors
def _pose_and_tf_bag(tmp_path, name, q_tf):
    T = _store(False).types
    ns, xyz, q = _rows(np.random.default_rng(18), 3)
    msgs = [make_msg(T, ros.POSE_STAMPED, int(ns[i]), xyz[i], q[i]) for i in range(3)]
    tf = _tf_msgs(T, [(s, "odom", "base", [s, 0, 0], q_tf) for s in (1, 2, 3)])
    return write_bag_rosbags(tmp_path / name, {"/p": (ros.POSE_STAMPED, msgs), "/tf": (ros.TF_MSGTYPE, tf)})


def test_errors_list_the_pose_topics_and_the_tf_chains(tmp_path):
    path = _pose_and_tf_bag(tmp_path, "both", _zq(0))
    listing = "/p (geometry_msgs/msg/PoseStamped, 3 msgs), /tf:odom.base (tf2_msgs/msg/TFMessage, 3 msgs)"
    assert _message(lambda: ros.read_bag(path, "/nope")) == \
        f"{path}: no pose topic '/nope'; the bag's pose topics: {listing}"
    assert _message(lambda: ros.read_bag(path)) == \
        f"{path}: 2 pose topics; choose one with topic= (--topic): {listing}"
    assert _message(lambda: ros.read_bag(path, "/x:odom.base")) == \
        f"{path}: no pose topic '/x:odom.base'; the bag's pose topics: {listing}"
    # a bad transform is reported by every call that lists the chains
    bad = _pose_and_tf_bag(tmp_path, "bad", [0, 0, 0, 0])
    zero = (f"{bad}:/tf[odom->base transform 0]: quaternion has norm 0, expected a unit quaternion "
            "(tolerance 0.001)")
    for topic in (None, "/tf", "/nope"):
        assert _message(lambda topic=topic: ros.read_bag(bad, topic)) == zero


def test_a_bag_whose_only_pose_topic_is_empty(tmp_path):
    from rosbags.rosbag2 import Writer

    path = tmp_path / "none"
    with Writer(path, version=9) as w:
        w.add_connection("/p", ros.POSE_STAMPED, typestore=_store(False))
    assert _message(lambda: ros.read_bag(path)) == \
        f"{path}: no pose topic with messages; the bag's pose topics: /p (geometry_msgs/msg/PoseStamped, 0 msgs)"


# ============================================================================================ writing
def _trajectory(rng, n=3, cov=False):
    t = 1_714_741_164.25 + np.arange(n) * 0.5
    c = None
    if cov:
        a = rng.normal(size=(n, 6, 6))
        c = a @ a.transpose(0, 2, 1)
    return Trajectory.from_arrays(t, Q.random(n, rng), rng.normal(size=(n, 3)), covariance=c)


def test_write_bag_mcap_is_what_rosbags_writes_for_the_same_messages(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer

    tr = _trajectory(np.random.default_rng(19))
    out = ros.write_bag(tmp_path / "same.mcap", tr, topic="/p", frame_id="cam")
    store = _store(False)
    ns = (1_714_741_164 * 10**9 + 250_000_000 + np.arange(3) * 500_000_000).tolist()
    q_xyzw = Q.to_xyzw(Q.canonical(tr.quats))
    with Writer(tmp_path / "ref" / "same", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/p", ros.POSE_STAMPED, typestore=store)
        for i in range(3):
            m = make_msg(store.types, ros.POSE_STAMPED, ns[i], tr.positions[i], q_xyzw[i], frame="cam")
            w.write(c, ns[i], store.serialize_cdr(m, ros.POSE_STAMPED))
    assert out.read_bytes() == (tmp_path / "ref" / "same" / "same.mcap").read_bytes()


def test_write_bag_folders_are_sqlite3_named_after_the_folder_and_writing_warns_nothing(tmp_path):
    rng = np.random.default_rng(20)
    (tmp_path / "run.v2").mkdir()  # an existing empty folder, its name with a dot
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for name in ("run.v2", "plain", "a.bag", "b.mcap"):
            for cov in (False, True):
                target = tmp_path / (name if not cov else f"c{name}")
                if cov and name == "run.v2":
                    target.mkdir()
                ros.write_bag(target, _trajectory(rng, cov=cov))
    assert sorted(p.name for p in (tmp_path / "run.v2").iterdir()) == ["metadata.yaml", "run.v2.db3"]
    assert sorted(p.name for p in (tmp_path / "plain").iterdir()) == ["metadata.yaml", "plain.db3"]


def test_write_bag_names_the_folder_it_cannot_write_in(tmp_path, monkeypatch):
    tr = _trajectory(np.random.default_rng(21))
    for exc, why in ((PermissionError(13, "Permission denied"), "Permission denied"),
                     (OSError("no room here"), "no room here")):
        def refuse(*args, exc=exc, **kwargs):
            raise exc

        monkeypatch.setattr(tempfile, "mkdtemp", refuse)
        assert _message(lambda: ros.write_bag(tmp_path / "x.bag", tr)) == \
            f"{tmp_path / 'x.bag'}: cannot write in {tmp_path} ({why})"

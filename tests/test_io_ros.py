"""posekit.io.ros: ROS 1 / ROS 2 / MCAP bags read and written through rosbags.

Bags for each message type are written here, in tmp_path, with rosbags' own writers and serializers (not with
posekit's); tests/data/tf_example.bag and tests/data/tf_example/ are evo's real TF example (tests/data/README.md).
Expected values come from the messages as written, from a hand derivation, or from rosbags' deserializer.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.io import ros
from posekit.io.posekit_json import read_json, write_json
from posekit.io.tum import format_tum, parse_tum
from posekit.pose import Pose
from posekit.sync import DuplicateTimestampsWarning
from posekit.trajectory import Trajectory

DATA = Path(__file__).parent / "data"
EPOCH = 1_714_741_164  # seconds: a realistic stamp, where a float64 second count resolves only ~0.24 µs


# ============================================================================================ helpers
def _store(ros1: bool):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if not ros1:
        return get_typestore(Stores.LATEST)
    store = get_typestore(Stores.ROS1_NOETIC)
    store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", ros.TF_MSGTYPE))
    return store


def _header(T, ns: int, frame: str, ros1: bool, seq: int = 0):
    stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
    H = T["std_msgs/msg/Header"]
    return H(seq=seq, stamp=stamp, frame_id=frame) if ros1 else H(stamp=stamp, frame_id=frame)


def _pose(T, xyz, q_xyzw):
    return T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
        orientation=T["geometry_msgs/msg/Quaternion"](x=float(q_xyzw[0]), y=float(q_xyzw[1]), z=float(q_xyzw[2]),
                                                     w=float(q_xyzw[3])),
    )


def _transform(T, ns, parent, child, xyz, q_xyzw, ros1):
    return T["geometry_msgs/msg/TransformStamped"](
        header=_header(T, ns, parent, ros1), child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
            rotation=T["geometry_msgs/msg/Quaternion"](x=float(q_xyzw[0]), y=float(q_xyzw[1]), z=float(q_xyzw[2]),
                                                      w=float(q_xyzw[3])),
        ),
    )


def make_msg(T, msgtype, ns, xyz, q_xyzw, ros1=False, frame="map", cov=None, seq=0):
    """One message of ``msgtype`` built with rosbags' types."""
    if msgtype == ros.POSE_STAMPED:
        return T[msgtype](header=_header(T, ns, frame, ros1, seq), pose=_pose(T, xyz, q_xyzw))
    if msgtype == ros.TRANSFORM_STAMPED:
        return _transform(T, ns, frame, "body", xyz, q_xyzw, ros1)
    pwc = T["geometry_msgs/msg/PoseWithCovariance"](
        pose=_pose(T, xyz, q_xyzw), covariance=np.asarray(cov if cov is not None else np.zeros(36), dtype=np.float64)
    )
    if msgtype == ros.POSE_COV_STAMPED:
        return T[msgtype](header=_header(T, ns, frame, ros1, seq), pose=pwc)
    assert msgtype == ros.ODOMETRY
    twist = T["geometry_msgs/msg/TwistWithCovariance"](
        twist=T["geometry_msgs/msg/Twist"](linear=T["geometry_msgs/msg/Vector3"](x=1.0, y=0.0, z=0.0),
                                           angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.5)),
        covariance=np.zeros(36))
    return T[msgtype](header=_header(T, ns, frame, ros1, seq), child_frame_id="base_link", pose=pwc, twist=twist)


def write_bag_rosbags(path: Path, topics: dict[str, tuple[str, list]], kind: str = "sqlite3") -> Path:
    """A bag written with rosbags' writers: ``topics`` maps a topic to (msgtype, [message, ...]); ``kind`` is
    "sqlite3" / "mcap" (ROS 2 folders), "ros1" (``path`` ends in .bag)."""
    ros1 = kind == "ros1"
    store = _store(ros1)
    if ros1:
        from rosbags.rosbag1 import Writer as W1

        with W1(path) as w:
            for i, (topic, (typ, msgs)) in enumerate(topics.items()):
                c = w.add_connection(topic, typ, typestore=store)
                for k, m in enumerate(msgs):
                    w.write(c, 10**9 * (k + 1) + i, store.serialize_ros1(m, typ))
        return path
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugin = StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        for i, (topic, (typ, msgs)) in enumerate(topics.items()):
            c = w.add_connection(topic, typ, typestore=store)
            for k, m in enumerate(msgs):
                w.write(c, 10**9 * (k + 1) + i, store.serialize_cdr(m, typ))
    return path


def random_rows(rng, n, t0=EPOCH):
    ns = (t0 * 10**9 + np.cumsum(rng.integers(1, 10**8, n))).astype(np.int64)
    xyz = rng.normal(scale=2.0, size=(n, 3))
    q_xyzw = Q.to_xyzw(Q.random(n, rng))
    return ns, xyz, q_xyzw


def pose_bag(tmp_path, kind, msgtype=ros.POSE_STAMPED, n=12, seed=0, name="b", topic="/pose", covs=None):
    rng = np.random.default_rng(seed)
    ns, xyz, q = random_rows(rng, n)
    T = _store(kind == "ros1").types
    msgs = [make_msg(T, msgtype, int(ns[i]), xyz[i], q[i], ros1=kind == "ros1",
                     cov=None if covs is None else covs[i], seq=i) for i in range(n)]
    path = tmp_path / (name + (".bag" if kind == "ros1" else ""))
    write_bag_rosbags(path, {topic: (msgtype, msgs)}, kind)
    return path, ns, xyz, q


def mcap_file(folder: Path) -> Path:
    (f,) = folder.glob("*.mcap")
    return f


# ============================================================================================ is_bag / topics
def test_is_bag_by_kind(tmp_path):
    folder, *_ = pose_bag(tmp_path, "mcap")
    assert ros.is_bag(DATA / "tf_example.bag") and ros.is_bag(DATA / "tf_example") and ros.is_bag(folder)
    assert ros.is_bag(mcap_file(folder))
    (tmp_path / "x.txt").write_text("1 2 3\n")
    (tmp_path / "empty").mkdir()
    assert not ros.is_bag(tmp_path / "x.txt") and not ros.is_bag(tmp_path / "empty")
    assert not ros.is_bag(tmp_path / "missing.bag")
    assert not ros.is_bag(DATA / "freiburg1_xyz-groundtruth.txt")


@pytest.mark.parametrize("bag", ["tf_example.bag", "tf_example"])
def test_tf_example_topics(bag):
    # tests/data/README.md (from evo's test data): /tf holds 517 TFMessages odom -> base_footprint, /tf_static one
    # base_footprint -> base_link
    topics = ros.list_pose_topics(DATA / bag)
    assert topics == [
        ros.TopicInfo("/tf:base_footprint.base_link", ros.TF_MSGTYPE, 1),
        ros.TopicInfo("/tf:odom.base_footprint", ros.TF_MSGTYPE, 517),
        ros.TopicInfo("/tf:odom.base_link", ros.TF_MSGTYPE, 517),
    ]


def test_tf_example_chain_against_the_messages_and_between_ros1_and_ros2():
    from rosbags.highlevel import AnyReader

    a = ros.read_bag(DATA / "tf_example.bag", "/tf:odom.base_link")
    b = ros.read_bag(DATA / "tf_example", "tf:odom.base_link")  # topic without its leading /
    np.testing.assert_array_equal(a.extras["stamp_ns"], b.extras["stamp_ns"])
    np.testing.assert_array_equal(a.positions, b.positions)
    # the dynamic odom -> base_footprint transforms, deserialized by rosbags, composed with the static
    # base_footprint -> base_link by hand (p_odom = R1 (R2 p + t2) + t1)
    with AnyReader([DATA / "tf_example.bag"]) as r:
        dyn, stat = [], None
        for c, _, raw in r.messages():
            for tr in r.deserialize(raw, c.msgtype).transforms:
                st = tr.header.stamp
                row = (st.sec * 10**9 + st.nanosec, tr.transform)
                if c.topic == "/tf_static":
                    stat = tr.transform
                else:
                    dyn.append(row)
    assert len(a) == len(dyn) == 517
    np.testing.assert_array_equal(a.extras["stamp_ns"], [d[0] for d in dyn])
    np.testing.assert_array_equal(a.timestamps, [d[0] // 10**9 + (d[0] % 10**9) * 1e-9 for d in dyn])

    def rot(r):
        return Q.to_matrix(np.array([r.w, r.x, r.y, r.z]))

    R2, t2 = rot(stat.rotation), np.array([stat.translation.x, stat.translation.y, stat.translation.z])
    for k in (0, 200, 516):
        tr = dyn[k][1]
        R1, t1 = rot(tr.rotation), np.array([tr.translation.x, tr.translation.y, tr.translation.z])
        np.testing.assert_allclose(Q.to_matrix(a.quats[k]), R1 @ R2, atol=1e-12)
        np.testing.assert_allclose(a.positions[k], R1 @ t2 + t1, atol=1e-12)
    # the chain read backwards is the inverse pose
    inv = ros.read_bag(DATA / "tf_example.bag", "/tf:base_link.odom")
    ident = Pose(a.quats, a.positions) @ Pose(inv.quats, inv.positions)
    assert Q.angle(ident.quat).max() < 1e-12 and np.abs(ident.translation).max() < 1e-12
    # a static-only chain is one pose at its stamp
    s = ros.read_bag(DATA / "tf_example", "/tf:base_footprint.base_link")
    assert len(s) == 1


def _tf_bag(tmp_path, kind="sqlite3", name="tf"):
    """map -> odom at 1 Hz (0..3 s): rotation 10°·s about z, translation (s, 0, 0) — along one axis, so that SLERP
    and linear interpolation are exact; odom -> base at 10 Hz (0.5..3.5 s): translation (0, s, 0); static
    base -> cam: 90° about x, translation (0, 0, 1); and an unconnected pair other -> thing."""
    ros1 = kind == "ros1"
    T = _store(ros1).types
    t0 = EPOCH * 10**9

    def zrot(deg):
        h = np.deg2rad(deg) / 2
        return [0, 0, np.sin(h), np.cos(h)]

    tf, static = [], []
    for k in range(4):
        tf.append([_transform(T, t0 + k * 10**9, "map", "odom", [k, 0, 0], zrot(10 * k), ros1)])
    for k in range(31):
        s = 0.5 + 0.1 * k
        ns = t0 + 5 * 10**8 + k * 10**8
        tf.append([_transform(T, ns, "odom", "base", [0, s, 0], [0, 0, 0, 1], ros1)])
    tf.append([_transform(T, t0, "other", "thing", [1, 2, 3], [0, 0, 0, 1], ros1)])
    h = np.deg2rad(90) / 2
    static.append([_transform(T, t0, "base", "cam", [0, 0, 1], [np.sin(h), 0, 0, np.cos(h)], ros1)])
    TFM = T[ros.TF_MSGTYPE]
    path = tmp_path / (name + (".bag" if ros1 else ""))
    write_bag_rosbags(path, {"/tf": (ros.TF_MSGTYPE, [TFM(transforms=m) for m in tf]),
                             "/tf_static": (ros.TF_MSGTYPE, [TFM(transforms=m) for m in static])}, kind)
    return path


@pytest.mark.parametrize("kind", ["sqlite3", "ros1"])
def test_tf_chain_interpolates_other_links_at_the_childs_stamps(tmp_path, kind):
    path = _tf_bag(tmp_path, kind)
    traj = ros.read_bag(path, "/tf:map.cam")
    # sampled at odom->base's stamps 0.5, 0.6, ..., 3.5 s; those after 3.0 s (map->odom's last) are dropped
    s = 0.5 + 0.1 * np.arange(26)
    np.testing.assert_array_equal(traj.extras["stamp_ns"], EPOCH * 10**9 + 5 * 10**8 + np.arange(26) * 10**8)
    np.testing.assert_allclose(traj.timestamps - EPOCH, s, atol=1e-6)
    # by hand: R = Rz(θ) Rx(90°), θ = 10°·s; t = Rz(θ) (0, s, 1) + (s, 0, 0)
    th = np.deg2rad(10 * s)
    R_expect = Q.to_matrix(Q.from_rotvec(np.outer(th, [0, 0, 1]))) @ Q.to_matrix(Q.from_rotvec([np.pi / 2, 0, 0]))
    t_expect = np.column_stack([-s * np.sin(th) + s, s * np.cos(th), np.ones_like(s)])
    np.testing.assert_allclose(Q.to_matrix(traj.quats), R_expect, atol=1e-12)
    np.testing.assert_allclose(traj.positions, t_expect, atol=1e-12)
    names = {t.name: t.count for t in ros.list_pose_topics(path)}
    assert names == {"/tf:map.odom": 4, "/tf:map.base": 26, "/tf:map.cam": 26, "/tf:odom.base": 31,
                     "/tf:odom.cam": 31, "/tf:base.cam": 1, "/tf:other.thing": 1}
    # a sideways chain (up to odom, down to cam) can be named though it is not listed: base's stamps, all in range
    side = ros.read_bag(path, "/tf:cam.odom")
    assert len(side) == 31


def test_tf_chain_that_never_connects(tmp_path):
    path = _tf_bag(tmp_path)
    with pytest.raises(PosekitError, match=r"tf:/tf:map\.thing: TF chain never connects: frames 'map' and 'thing'"):
        ros.read_bag(path, "/tf:map.thing")
    with pytest.raises(PosekitError, match=r"never connects: no frame 'nowhere'.*frames: base, cam, map"):
        ros.read_bag(path, "/tf:map.nowhere")
    with pytest.raises(PosekitError, match=r"TF chain is named TOPIC:PARENT\.CHILD"):
        ros.read_bag(path, "/tf:map")
    with pytest.raises(PosekitError, match=r"holds many transforms; name a chain /tf:PARENT\.CHILD"):
        ros.read_bag(path, "/tf")


def test_tf_dynamic_links_that_never_overlap_in_time(tmp_path):
    T = _store(False).types
    TFM = T[ros.TF_MSGTYPE]
    a = [TFM(transforms=[_transform(T, (EPOCH + k) * 10**9, "a", "b", [k, 0, 0], [0, 0, 0, 1], False)])
         for k in range(3)]
    b = [TFM(transforms=[_transform(T, (EPOCH + 10 + k) * 10**9, "b", "c", [k, 0, 0], [0, 0, 0, 1], False)])
         for k in range(3)]
    path = write_bag_rosbags(tmp_path / "gap", {"/tf": (ros.TF_MSGTYPE, a + b)})
    with pytest.raises(PosekitError, match=r"gap:/tf:a\.c: TF chain never connects in time.*a->b, b->c"):
        ros.read_bag(path, "/tf:a.c")


# ============================================================================================ direct topics
@pytest.mark.parametrize("kind", ["sqlite3", "mcap", "mcap-file", "ros1"])
@pytest.mark.parametrize("msgtype", [ros.POSE_STAMPED, ros.TRANSFORM_STAMPED, ros.POSE_COV_STAMPED, ros.ODOMETRY])
def test_every_message_type_in_every_bag_kind(tmp_path, kind, msgtype):
    path, ns, xyz, q_xyzw = pose_bag(tmp_path, "mcap" if kind == "mcap-file" else kind, msgtype)
    if kind == "mcap-file":
        path = mcap_file(path)
    assert ros.list_pose_topics(path) == [ros.TopicInfo("/pose", msgtype, 12)]
    traj = ros.read_bag(path)  # the one pose topic needs no name
    np.testing.assert_array_equal(traj.extras["stamp_ns"], ns)
    assert traj.extras["stamp_ns"].dtype == np.int64
    np.testing.assert_array_equal(traj.timestamps, (ns // 10**9) + (ns % 10**9) * 1e-9)
    np.testing.assert_array_equal(traj.positions, xyz)
    # ROS x, y, z, w -> posekit w, x, y, z (written unit, so kept exactly up to the renormalisation)
    np.testing.assert_allclose(traj.quats, q_xyzw[:, [3, 0, 1, 2]], atol=1e-15)
    assert traj.covariance is None  # none, or all zero: ROS's "unknown"


def test_quaternion_order_known_answer(tmp_path):
    T = _store(False).types
    h = np.deg2rad(90) / 2  # 90° about z: ROS (x, y, z, w) = (0, 0, sin 45°, cos 45°)
    msg = make_msg(T, ros.POSE_STAMPED, EPOCH * 10**9, [1, 2, 3], [0, 0, np.sin(h), np.cos(h)])
    path = write_bag_rosbags(tmp_path / "q", {"/p": (ros.POSE_STAMPED, [msg])})
    traj = ros.read_bag(path, "p")
    np.testing.assert_allclose(Q.rotate(traj.quats[0], [1.0, 0, 0]), [0, 1, 0], atol=1e-15)  # x -> y


def test_covariance_conversion_hand_built(tmp_path):
    # ROS order (x, y, z, rot_x, rot_y, rot_z): variances 1..6 (x1e-2), x correlated with rot_z (+0.001),
    # y with z (-0.002); rot_x with rot_y (0.003)
    ros_cov = np.diag([1.0, 2, 3, 4, 5, 6]) * 1e-2
    ros_cov[0, 5] = ros_cov[5, 0] = 0.001
    ros_cov[1, 2] = ros_cov[2, 1] = -0.002
    ros_cov[3, 4] = ros_cov[4, 3] = 0.003
    # posekit order [δθx, δθy, δθz, δcx, δcy, δcz], by hand: variances 4, 5, 6, 1, 2, 3 (x1e-2);
    # rot_z~x -> [2, 3]; y~z -> [4, 5]; rot_x~rot_y -> [0, 1]
    expect = np.diag([4.0, 5, 6, 1, 2, 3]) * 1e-2
    expect[2, 3] = expect[3, 2] = 0.001
    expect[4, 5] = expect[5, 4] = -0.002
    expect[0, 1] = expect[1, 0] = 0.003
    np.testing.assert_array_equal(ros.ros_to_posekit_covariance(ros_cov), expect)
    np.testing.assert_array_equal(ros.ros_to_posekit_covariance(ros_cov.ravel()), expect)
    np.testing.assert_array_equal(ros.posekit_to_ros_covariance(expect), ros_cov)
    covs = [ros_cov.ravel() * (k + 1) for k in range(12)]
    for msgtype in (ros.POSE_COV_STAMPED, ros.ODOMETRY):
        path, *_ = pose_bag(tmp_path, "sqlite3", msgtype, name=msgtype.split("/")[-1], covs=covs)
        traj = ros.read_bag(path)
        assert traj.covariance.shape == (12, 6, 6)
        np.testing.assert_array_equal(traj.covariance[0], expect)
        np.testing.assert_array_equal(traj.covariance[11], expect * 12)


def test_unknown_covariance_is_none_and_mixed_warns(tmp_path):
    minus_one = np.zeros(36)
    minus_one[0] = -1.0
    path, *_ = pose_bag(tmp_path, "sqlite3", ros.POSE_COV_STAMPED, name="m1", covs=[minus_one] * 12)
    assert ros.read_bag(path).covariance is None
    mixed = [np.eye(6).ravel()] * 6 + [np.zeros(36)] * 6
    path, *_ = pose_bag(tmp_path, "sqlite3", ros.POSE_COV_STAMPED, name="mixed", covs=mixed)
    with pytest.warns(UserWarning, match=r"mixed:/pose: 6 of 12 messages have no covariance.*first at .*/pose\[6\]"):
        assert ros.read_bag(path).covariance is None
    bad = [np.eye(6).ravel()] * 12
    bad[3] = np.full(36, np.nan)
    path, *_ = pose_bag(tmp_path, "sqlite3", ros.POSE_COV_STAMPED, name="nan", covs=bad)
    with pytest.raises(PosekitError, match=r"nan:/pose\[3\]: NaN or infinite covariance"):
        ros.read_bag(path)


# ============================================================================================ fast decoding
@pytest.mark.parametrize("ros1", [False, True])
def test_bulk_pose_stamped_codec_matches_rosbags(ros1):
    rng = np.random.default_rng(5)
    store = _store(ros1)
    n = 40
    ns, xyz, q = random_rows(rng, n)
    frames = ["", "w", "map", "odom_", "camera_link", "a" * 13]  # every padding the string length can give
    msgs = [make_msg(store.types, ros.POSE_STAMPED, int(ns[i]), xyz[i], q[i], ros1=ros1, frame=frames[i % 6], seq=i)
            for i in range(n)]
    ser = store.serialize_ros1 if ros1 else store.serialize_cdr
    raws = [bytes(ser(m, ros.POSE_STAMPED)) for m in msgs]
    dec = ros.decode_pose_stamped_ros1 if ros1 else ros.decode_pose_stamped_cdr
    got = dec(raws)
    assert got is not None
    de = store.deserialize_ros1 if ros1 else store.deserialize_cdr
    ref = [de(r, ros.POSE_STAMPED) for r in raws]
    np.testing.assert_array_equal(got[0], [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in ref])
    np.testing.assert_array_equal(got[1], [[m.pose.position.x, m.pose.position.y, m.pose.position.z] for m in ref])
    np.testing.assert_array_equal(got[2], [[m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
                                            m.pose.orientation.w] for m in ref])
    # and the bulk encoder writes the serializer's bytes, for each frame id
    enc = ros.encode_pose_stamped_ros1 if ros1 else ros.encode_pose_stamped_cdr
    for f in frames:
        sub = [i for i in range(n) if frames[i % 6] == f]
        mine = enc(ns[sub], xyz[sub], q[sub], f)
        if ros1:  # the encoder numbers seq from 0
            theirs = [bytes(ser(make_msg(store.types, ros.POSE_STAMPED, int(ns[i]), xyz[i], q[i], ros1=True,
                                         frame=f, seq=k), ros.POSE_STAMPED)) for k, i in enumerate(sub)]
        else:
            theirs = [raws[i] for i in sub]
        assert mine == theirs


def test_bulk_decoder_declines_what_it_does_not_know():
    store = _store(False)
    m = make_msg(store.types, ros.POSE_STAMPED, 5, [1, 2, 3], [0, 0, 0, 1])
    raw = bytes(store.serialize_cdr(m, ros.POSE_STAMPED))
    big = bytes(store.serialize_cdr(m, ros.POSE_STAMPED, little_endian=False))
    assert ros.decode_pose_stamped_cdr([raw, big]) is None  # big-endian: message-by-message instead
    assert ros.decode_pose_stamped_cdr([raw[:40]]) is None
    assert ros.decode_pose_stamped_ros1([raw + b"\0"]) is None


# ============================================================================================ choosing a topic
def _two_topics(tmp_path):
    T = _store(False).types
    rng = np.random.default_rng(1)
    ns, xyz, q = random_rows(rng, 5)
    ps = [make_msg(T, ros.POSE_STAMPED, int(ns[i]), xyz[i], q[i]) for i in range(5)]
    odo = [make_msg(T, ros.ODOMETRY, int(ns[i]), xyz[i], q[i]) for i in range(3)]
    imu = [T["sensor_msgs/msg/Imu"](header=_header(T, int(ns[0]), "imu", False),
                                    orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                                    orientation_covariance=np.zeros(9),
                                    angular_velocity=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                                    angular_velocity_covariance=np.zeros(9),
                                    linear_acceleration=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                                    linear_acceleration_covariance=np.zeros(9))]
    return write_bag_rosbags(tmp_path / "two", {"/a/pose": (ros.POSE_STAMPED, ps), "/odom": (ros.ODOMETRY, odo),
                                                "/imu": ("sensor_msgs/msg/Imu", imu)})


def test_topic_choice_and_errors(tmp_path):
    path = _two_topics(tmp_path)
    assert len(ros.read_bag(path, "a/pose")) == 5 and len(ros.read_bag(path, "/odom")) == 3
    listing = "/a/pose (geometry_msgs/msg/PoseStamped, 5 msgs), /odom (nav_msgs/msg/Odometry, 3 msgs)"
    with pytest.raises(PosekitError) as err:
        ros.read_bag(path, "/nope")
    assert str(err.value) == f"{path}: no pose topic '/nope'; the bag's pose topics: {listing}"
    with pytest.raises(PosekitError, match=r"two: 2 pose topics; choose one with topic= \(--topic\): /a/pose"):
        ros.read_bag(path)
    with pytest.raises(PosekitError, match=r"two:/imu: topic of type sensor_msgs/msg/Imu, which posekit does not "
                                           r"read .*the bag's pose topics: /a/pose"):
        ros.read_bag(path, "imu")


def test_empty_topic(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = _store(False)
    folder = tmp_path / "empty"
    with Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        w.add_connection("/pose", ros.POSE_STAMPED, typestore=store)
    for path in (folder, mcap_file(folder)):
        assert ros.list_pose_topics(path) == [ros.TopicInfo("/pose", ros.POSE_STAMPED, 0)]
        with pytest.raises(PosekitError, match=r"empty.*:/pose: the topic has no messages"):
            ros.read_bag(path, "/pose")
        with pytest.raises(PosekitError, match=r"no pose topic with messages"):
            ros.read_bag(path)


# ============================================================================================ stamps
def _stamped_bag(tmp_path, secs, name="d"):
    T = _store(False).types
    msgs = [make_msg(T, ros.POSE_STAMPED, int(EPOCH * 10**9 + s * 10**8), [i, 0, 0], [0, 0, 0, 1])
            for i, s in enumerate(secs)]
    return write_bag_rosbags(tmp_path / name, {"/p": (ros.POSE_STAMPED, msgs)})


def test_duplicate_policy_applies_with_message_names(tmp_path):
    path = _stamped_bag(tmp_path, [0, 1, 1, 2, 3, 3, 3])
    with pytest.warns(DuplicateTimestampsWarning, match=r"d:/p: 3 line\(s\) repeat .*first at .*d:/p\[2\]"):
        first = ros.read_bag(path)
    np.testing.assert_array_equal(first.positions[:, 0], [0, 1, 3, 4])
    np.testing.assert_array_equal(first.extras["stamp_ns"], EPOCH * 10**9 + np.array([0, 1, 2, 3]) * 10**8)
    with pytest.warns(DuplicateTimestampsWarning):
        last = ros.read_bag(path, duplicates="last")
        mean = ros.read_bag(path, duplicates="mean")
    np.testing.assert_array_equal(last.positions[:, 0], [0, 2, 3, 6])
    np.testing.assert_array_equal(mean.positions[:, 0], [0, 1.5, 3, 5])
    np.testing.assert_array_equal(mean.extras["stamp_ns"], first.extras["stamp_ns"])
    assert mean.extras["stamp_ns"].dtype == np.int64
    with pytest.raises(PosekitError, match=r"d:/p\[2\]: duplicate timestamp"):
        ros.read_bag(path, duplicates="error")


def test_decreasing_stamps_need_sort(tmp_path):
    path = _stamped_bag(tmp_path, [0, 2, 1, 3], name="dec")
    with pytest.raises(PosekitError, match=r"dec:/p\[2\]: decreasing timestamp.*--sort"):
        ros.read_bag(path)
    with pytest.warns(DuplicateTimestampsWarning, match="sorted 2 out-of-order"):
        traj = ros.read_bag(path, sort=True)
    np.testing.assert_array_equal(traj.positions[:, 0], [0, 2, 1, 3])
    np.testing.assert_array_equal(np.diff(traj.extras["stamp_ns"]), [10**8] * 3)


def test_zero_quaternion_names_the_message(tmp_path):
    T = _store(False).types
    msgs = [make_msg(T, ros.POSE_STAMPED, EPOCH * 10**9 + i, [0, 0, 0], [0, 0, 0, 1 if i != 2 else 0])
            for i in range(4)]
    path = write_bag_rosbags(tmp_path / "zq", {"/p": (ros.POSE_STAMPED, msgs)})
    with pytest.raises(PosekitError, match=r"zq:/p\[2\]: quaternion has norm 0"):
        ros.read_bag(path)


# ============================================================================================ bad bags
def test_corrupt_and_truncated_bags_are_one_line_errors(tmp_path):
    raw = (DATA / "tf_example.bag").read_bytes()
    (tmp_path / "trunc.bag").write_bytes(raw[: len(raw) // 2])
    (tmp_path / "junk.bag").write_bytes(b"#ROSBAG V2.0\n" + bytes(range(256)) * 4)
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap file at all" * 10)
    (tmp_path / "empty.mcap").write_bytes(b"")
    folder, *_ = pose_bag(tmp_path, "mcap", name="cut")
    f = mcap_file(folder)
    f.write_bytes(f.read_bytes()[:-200])
    db = tmp_path / "db"
    shutil.copytree(DATA / "tf_example", db)
    (db / "tf_example.db3").write_bytes(b"SQLite format 3\0" + b"\xff" * 5000)
    for bad in ("trunc.bag", "junk.bag", "junk.mcap", "empty.mcap", "cut", "cut/cut.mcap", "db"):
        with pytest.raises(PosekitError) as err:
            ros.read_bag(tmp_path / bad, "/tf:odom.base_link")
        msg = str(err.value)
        assert msg.startswith(str(tmp_path / bad)) and "\n" not in msg, msg
    with pytest.raises(PosekitError, match=r"no such file or folder"):
        ros.read_bag(tmp_path / "missing.bag")
    (tmp_path / "x.txt").write_text("0 0 0 0 0 0 0 1\n")
    with pytest.raises(PosekitError, match=r"x\.txt: not a ROS bag"):
        ros.list_pose_topics(tmp_path / "x.txt")


# ============================================================================================ writing
@pytest.mark.parametrize("name", ["out.mcap", "out.bag", "outdir"])
@pytest.mark.parametrize("with_cov", [False, True])
def test_write_then_read_with_rosbags(tmp_path, name, with_cov):
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2.storage_mcap import McapReader
    from rosbags.typesys import Stores, get_typestore

    rng = np.random.default_rng(2)
    ns, xyz, q_xyzw = random_rows(rng, 15)
    cov = None
    if with_cov:
        a = rng.normal(size=(15, 6, 6))
        cov = a @ np.swapaxes(a, 1, 2)
    traj = Trajectory(ros._stamp_seconds(ns), Pose(Q.from_xyzw(q_xyzw), xyz), covariance=cov,
                      extras={"stamp_ns": ns})
    out = ros.write_bag(tmp_path / name, traj, topic="camera/pose", frame_id="odom")
    assert out == tmp_path / name and sorted(os.listdir(tmp_path)) == [name]  # no temporary left
    back = ros.read_bag(out)
    np.testing.assert_array_equal(back.extras["stamp_ns"], ns)
    np.testing.assert_array_equal(back.positions, xyz)
    assert Q.angle_between(back.quats, traj.quats).max() < 1e-15
    if with_cov:
        np.testing.assert_allclose(back.covariance, cov, rtol=0, atol=1e-15)
    # rosbags reads what was written: the type, topic, frame and the ROS-order covariance
    want = ros.POSE_COV_STAMPED if with_cov else ros.POSE_STAMPED
    if name.endswith(".mcap"):
        r = McapReader(out)
        r.open()
        conns = list(r.connections)
        first = next(iter(r.messages(conns)))[2]
        store = get_typestore(Stores.LATEST)
        msg = store.deserialize_cdr(first, want)
        r.close()
    else:
        with AnyReader([out]) as r:
            conns = list(r.connections)
            c, _, raw = next(iter(r.messages()))
            msg = r.deserialize(raw, c.msgtype)
    assert [(c.topic, c.msgtype) for c in conns] == [("/camera/pose", want)]
    assert msg.header.frame_id == "odom" and msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == ns[0]
    if with_cov:
        np.testing.assert_allclose(np.asarray(msg.pose.covariance).reshape(6, 6),
                                   ros.posekit_to_ros_covariance(cov[0]), atol=1e-15)
        assert msg.pose.covariance[0] == cov[0][3, 3]  # ROS's x variance is posekit's δc_x


def test_round_trip_through_tum_and_json(tmp_path):
    # bag -> Trajectory -> TUM/JSON -> Trajectory -> bag
    src, ns, xyz, q = pose_bag(tmp_path, "mcap", n=30, seed=4, name="src")
    a = ros.read_bag(src)
    j = tmp_path / "a.json"
    write_json(j, a)
    ros.write_bag(tmp_path / "j.mcap", read_json(j))
    bj = ros.read_bag(tmp_path / "j.mcap")
    np.testing.assert_array_equal(bj.extras["stamp_ns"], ns)  # JSON keeps extras["stamp_ns"]: to the ns
    np.testing.assert_array_equal(bj.positions, xyz)
    via_tum = parse_tum(format_tum(a))
    ros.write_bag(tmp_path / "t.bag", via_tum)
    bt = ros.read_bag(tmp_path / "t.bag")
    np.testing.assert_allclose(bt.positions, xyz, rtol=0, atol=1e-9)  # TUM prints 9 decimals
    assert Q.angle_between(bt.quats, a.quats).max() < 1e-11
    # TUM prints the stamps from the exact nanoseconds and reads them back exactly: bag -> TUM -> bag to 1 ns
    np.testing.assert_array_equal(bt.timestamps, a.timestamps)
    np.testing.assert_array_equal(bt.extras["stamp_ns"], ns)


def test_write_is_atomic_and_refuses_what_it_cannot_do(tmp_path, monkeypatch):
    traj = Trajectory([EPOCH + 0.5, EPOCH + 1.0], Pose(Q.identity(2), np.zeros((2, 3))))
    keep = tmp_path / "keep.mcap"
    keep.write_bytes(b"the user's file")

    def boom(*args, **kwargs):
        (args[0]).mkdir(parents=True)
        (args[0] / "partial.mcap").write_bytes(b"half")
        raise OSError("disk full")

    monkeypatch.setattr(ros, "_write_ros2", boom)
    with pytest.raises(PosekitError, match=r"keep\.mcap:/posekit/pose: cannot be written \(OSError: disk full\)"):
        ros.write_bag(keep, traj)
    assert keep.read_bytes() == b"the user's file" and sorted(os.listdir(tmp_path)) == ["keep.mcap"]
    monkeypatch.undo()
    ros.write_bag(keep, traj)  # an existing file is replaced whole
    assert len(ros.read_bag(keep)) == 2
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    (tmp_path / "emptydir").mkdir()
    with pytest.raises(PosekitError, match=r"full: folder exists and is not empty"):
        ros.write_bag(tmp_path / "full", traj)
    ros.write_bag(tmp_path / "emptydir", traj)
    assert (tmp_path / "emptydir" / "metadata.yaml").is_file() and len(ros.read_bag(tmp_path / "emptydir")) == 2
    (tmp_path / "plainfile").write_text("x")
    with pytest.raises(PosekitError, match=r"plainfile: exists and is not a folder"):
        ros.write_bag(tmp_path / "plainfile", traj)
    (tmp_path / "plainfile").unlink()
    with pytest.raises(PosekitError, match=r"cannot tell the bag kind from the suffix '\.txt'"):
        ros.write_bag(tmp_path / "x.txt", traj)
    with pytest.raises(PosekitError, match=r"output folder .*nowhere does not exist"):
        ros.write_bag(tmp_path / "nowhere" / "a.mcap", traj)
    with pytest.raises(PosekitError, match=r"timestamps must lie in \[0, 2147483648\) s"):
        ros.write_bag(tmp_path / "neg.mcap", Trajectory([-1.0, 0.0], Pose(Q.identity(2), np.zeros((2, 3)))))
    with pytest.raises(PosekitError, match=r"topic: expected a ROS topic name"):
        ros.write_bag(tmp_path / "t.mcap", traj, topic="has space")
    assert sorted(os.listdir(tmp_path)) == ["emptydir", "full", "keep.mcap"]  # the refusals left nothing


def test_importing_the_module_does_not_import_rosbags():
    import subprocess
    import sys

    code = "import sys, posekit.io.ros; print(any(m.split('.')[0] == 'rosbags' for m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])})
    assert out.stdout.strip() == "False"


# ============================================================================================ against evo
EVO = DATA / "evo_reference.json"  # scripts/evo_reference.py: evo 1.38.1's own figures on these files


@pytest.mark.parametrize("key,path", [("ros1_bag", "freiburg1_xyz.bag"), ("ros2_mcap", "freiburg1_xyz_mcap"),
                                      ("ros2_mcap", "freiburg1_xyz_mcap/freiburg1_xyz_mcap.mcap"),
                                      ("tf_ros1_chain_vs_perturbed", None)])
def test_eval_of_bag_trajectories_matches_evo(key, path):
    import json

    from posekit.evaluate import evaluate
    from posekit.io.tum import read_tum

    entry = json.loads(EVO.read_text())["pairs"][key]
    if path is None:
        ref = ros.read_bag(DATA / entry["ref"], entry["ref_topic"])
        est = read_tum(DATA / entry["est"])
    else:
        ref = ros.read_bag(DATA / path, entry["ref_topic"])
        est = ros.read_bag(DATA / path, entry["est_topic"])
    for align in ("none", "se3"):
        res = evaluate(est, ref, align=align)
        assert res.pairs == entry["ape"][align]["trans"]["pairs"]
        for ours, theirs in ((res.ape.to_dict()["trans_m"], entry["ape"][align]["trans"]),
                             (res.ape.to_dict()["rot_deg"], entry["ape"][align]["rot_deg"]),
                             (res.rpe.to_dict()["trans_m"], entry["rpe"]["trans"]),
                             (res.rpe.to_dict()["rot_deg"], entry["rpe"]["rot_deg"])):
            for stat in ("rmse", "mean", "median", "max"):
                assert ours[stat] == pytest.approx(theirs[stat], rel=1e-6), (key, align, stat)


def test_bag_of_the_tum_pair_holds_the_tum_files_exactly():
    from posekit.io.tum import read_tum

    for topic, name in (("/groundtruth", "freiburg1_xyz-groundtruth.txt"), ("/rgbdslam", "freiburg1_xyz-rgbdslam.txt")):
        tum = read_tum(DATA / name)
        for bag in ("freiburg1_xyz.bag", "freiburg1_xyz_mcap"):
            b = ros.read_bag(DATA / bag, topic)
            np.testing.assert_array_equal(b.positions, tum.positions)
            np.testing.assert_allclose(b.timestamps, tum.timestamps, rtol=0, atol=5e-7)
            assert Q.angle_between(b.quats, tum.quats).max() < 1e-6  # TUM's quaternions: 6 decimals, renormalised


@pytest.mark.parametrize("compressed", [False, True])
def test_direct_mcap_walk_matches_rosbags_reader(tmp_path, compressed):
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

    rng = np.random.default_rng(9)
    store = _store(False)
    n = 1500  # ~900-byte messages on two topics: more than one 1 MiB chunk
    ns, xyz, q = random_rows(rng, n)
    a = ros.encode_pose_stamped_cdr(ns, xyz, q, "map" * 300)
    b = ros.encode_pose_stamped_cdr(ns[::-1], xyz, q, "camera_link")  # another record size
    folder = tmp_path / "two"
    w = Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP)
    if compressed:
        w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    log = rng.permutation(n).astype(np.int64) * 1000 + 10**15  # log times out of order, with a tie
    log[5] = log[4]
    with w:
        ca = w.add_connection("/a", ros.POSE_STAMPED, typestore=store)
        cb = w.add_connection("/b", ros.POSE_STAMPED, typestore=store)
        for i in range(n):
            w.write(ca, int(log[i]), a[i])
            if i % 3 == 0:
                w.write(cb, int(log[i]), b[i])
    from rosbags.rosbag2.storage_mcap import McapReader

    index = McapReader(mcap_file(folder))
    index.open()
    assert len(index.chunks) > 1
    index.close()
    with ros._open(folder) as bag:
        assert bag.mcap_files == [mcap_file(folder)]
        for topic in ("/a", "/b"):
            conns = [c for c in bag.connections if c.topic == topic]
            via_rosbags = ros.decode_pose_stamped_cdr([r for _, _, r in bag.messages(conns)])
            direct = ros._mcap_pose_stamped(bag.mcap_files, topic)
            assert direct is not None and len(direct[0]) == (n if topic == "/a" else (n + 2) // 3)
            for x, y in zip(direct, via_rosbags, strict=True):
                np.testing.assert_array_equal(x, y)
        assert ros._mcap_pose_stamped(bag.mcap_files, "/nope") is None
    # what the walk does not expect leaves it to rosbags: a cut file is None here, an error from read_bag
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(mcap_file(folder).read_bytes()[:-100])
    assert ros._mcap_pose_stamped([cut], "/a") is None


@pytest.mark.parametrize("compression", [None, "BZ2", "LZ4"])
def test_direct_ros1_walk_matches_rosbags_reader(tmp_path, compression):
    from rosbags.rosbag1 import Writer as W1

    rng = np.random.default_rng(10)
    store = _store(True)
    n = 1500  # ~900-byte messages on two topics: more than one 1 MiB chunk
    ns, xyz, q = random_rows(rng, n)
    a = ros.encode_pose_stamped_ros1(ns, xyz, q, "map" * 300)
    b = ros.encode_pose_stamped_ros1(ns[::-1], xyz, q, "camera_link")
    log = rng.permutation(n).astype(np.int64) * 1000 + 10**15  # receive times out of order, with a tie
    if compression == "BZ2":  # rosbags decompresses a chunk per message that jumps chunks: keep bz2 in order
        log.sort()
    log[5] = log[4]
    path = tmp_path / "two.bag"
    w = W1(path)
    if compression:
        w.set_compression(getattr(W1.CompressionFormat, compression))
    with w:
        ca = w.add_connection("/a", ros.POSE_STAMPED, typestore=store)
        cb = w.add_connection("/b", ros.POSE_STAMPED, typestore=store)
        for i in range(n):
            w.write(ca, int(log[i]), a[i])
            if i % 3 == 0:
                w.write(cb, int(log[i]), b[i])
    with ros._open(path) as bag:
        for topic in ("/a", "/b"):
            conns = [c for c in bag.connections if c.topic == topic]
            via_rosbags = ros.decode_pose_stamped_ros1([r for _, _, r in bag.messages(conns)])
            direct = ros._bag1_pose_stamped(path, topic)
            assert direct is not None and len(direct[0]) == (n if topic == "/a" else (n + 2) // 3)
            for x, y in zip(direct, via_rosbags, strict=True):
                np.testing.assert_array_equal(x, y)
    assert ros._bag1_pose_stamped(path, "/nope") is None
    cut = tmp_path / "cut.bag"
    cut.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])
    assert ros._bag1_pose_stamped(cut, "/a") is None
    with pytest.raises(PosekitError, match=r"cut\.bag: cannot be read as a ROS bag"):
        ros.read_bag(cut, "/a")

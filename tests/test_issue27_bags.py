"""Issue 27, bags and covariances: writing into an existing bag keeps every other topic byte for byte
(``--bag-mode add|replace-topic``, refused without it or ``--overwrite``, atomic), a topic written back keeps its
message type and frames, and an AMCL-style semi-definite covariance (zero z, roll, pitch rows) is read, smoothed
("not observed") and written back beside the bag's other topics.

The bags are written here with rosbags' own writers and serializers (ROS 1, ROS 2 sqlite3, ROS 2 MCAP folder, bare
MCAP file), seeded with ``np.random.default_rng``; the real files are tests/data/freiburg1_xyz.bag (and its MCAP
folder) and tests/data/tf_example.bag (and its sqlite3 folder).
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run_main

from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.evaluate import evaluate
from posekit.io import read_trajectory, ros, write_trajectory
from posekit.pose import Pose
from posekit.smooth import robust, smooth
from posekit.trajectory import Trajectory

DATA = Path(__file__).resolve().parent / "data"
T0 = 1_700_000_000 * 10**9
KINDS = ["ros1", "sqlite3", "mcap", "mcap-file"]
AMCL = "geometry_msgs/msg/PoseWithCovarianceStamped"


# ---------------------------------------------------------------------------------------------- bags
def _store(ros1: bool):
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.LATEST)


def _path(tmp_path: Path, kind: str, name: str = "run") -> Path:
    return tmp_path / {"ros1": f"{name}.bag", "mcap-file": f"{name}.mcap"}.get(kind, name)


def _amcl_cov(i: int) -> np.ndarray:
    """AMCL's pattern: x, y (correlated) and yaw positive; the rows and columns of z, roll and pitch all zero."""
    c = np.zeros((6, 6))
    c[0, 0], c[1, 1], c[0, 1], c[1, 0], c[5, 5] = 4e-4 * (1 + i % 5), 5e-4, 1e-5, 1e-5, 3e-4 * (1 + i % 3)
    return c


def _amcl_rows(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stamps (ns), planar positions and yaw of a robot driving an arc, with noise."""
    k = np.arange(n)
    ns = T0 + k * 100_000_000
    xy = np.column_stack([np.cos(0.02 * k), np.sin(0.02 * k)]) + rng.normal(0, 0.02, (n, 2))
    yaw = 0.02 * k + np.pi / 2 + rng.normal(0, 0.01, n)
    return ns, xy, yaw


def _write_bag(path: Path, kind: str, seed: int = 0, n: int = 120) -> None:
    """A bag as a robot records one: ``/amcl_pose`` (PoseWithCovarianceStamped in ``map``, AMCL's covariance
    pattern), ``/odom`` (Odometry ``odom`` -> ``base_link``, with a twist), ``/chatter`` (std_msgs/String, latched or
    transient-local), ``/tf`` (one TFMessage per odom message)."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    rng = np.random.default_rng(seed)
    ros1 = kind == "ros1"
    store = _store(ros1)
    T = store.types
    ser = store.serialize_ros1 if ros1 else store.serialize_cdr
    if ros1 and "tf2_msgs/msg/TFMessage" not in T:
        from rosbags.typesys import get_types_from_msg

        store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))

    def header(i: int, ns: int, frame: str):
        st = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        return T["std_msgs/msg/Header"](seq=i, stamp=st, frame_id=frame) if ros1 else \
            T["std_msgs/msg/Header"](stamp=st, frame_id=frame)

    def pose(x: float, y: float, yaw: float):
        q = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=float(np.sin(yaw / 2)), w=float(np.cos(yaw / 2)))
        return T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
                                           orientation=q)

    ns, xy, yaw = _amcl_rows(rng, n)
    amcl = [(int(ns[i]), ser(T[AMCL](header=header(i, int(ns[i]), "map"), pose=T[
        "geometry_msgs/msg/PoseWithCovariance"](pose=pose(*xy[i], yaw[i]), covariance=_amcl_cov(i).ravel())), AMCL))
        for i in range(n)]
    odom, tf = [], []
    for i in range(0, n, 2):
        t = int(ns[i]) + 3_000_000
        v = T["geometry_msgs/msg/Vector3"](x=float(rng.normal()), y=0.0, z=0.0)
        tw = T["geometry_msgs/msg/TwistWithCovariance"](twist=T["geometry_msgs/msg/Twist"](linear=v, angular=v),
                                                        covariance=np.eye(6).ravel() * 0.1)
        pc = T["geometry_msgs/msg/PoseWithCovariance"](pose=pose(*(xy[i] * 0.9), yaw[i] - 0.1),
                                                       covariance=np.eye(6).ravel() * 1e-3)
        m = T["nav_msgs/msg/Odometry"](header=header(i, t, "odom"), child_frame_id="base_link", pose=pc, twist=tw)
        odom.append((t, ser(m, "nav_msgs/msg/Odometry")))
        p = pc.pose
        tr = T["geometry_msgs/msg/TransformStamped"](
            header=header(0, t, "odom"), child_frame_id="base_link",
            transform=T["geometry_msgs/msg/Transform"](translation=T["geometry_msgs/msg/Vector3"](
                x=p.position.x, y=p.position.y, z=0.0), rotation=p.orientation))
        tf.append((t, ser(T["tf2_msgs/msg/TFMessage"](transforms=[tr]), "tf2_msgs/msg/TFMessage")))
    chatter = [(T0 + k * 37_000_000 + 11, ser(T["std_msgs/msg/String"](data=f"hello {k} " * (k % 4)),
                                              "std_msgs/msg/String")) for k in range(150)]
    if ros1:
        from rosbags.rosbag1 import Writer as W1

        w1 = W1(path)
        with w1:
            conns = [w1.add_connection("/amcl_pose", AMCL, typestore=store),
                     w1.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=store, callerid="/ekf"),
                     w1.add_connection("/chatter", "std_msgs/msg/String", typestore=store, callerid="/talker",
                                       latching=1),
                     w1.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=store)]
            for conn, rows in zip(conns, (amcl, odom, chatter, tf), strict=True):
                for t, raw in rows:
                    w1.write(conn, t, raw)
        return
    from rosbags.rosbag2 import StoragePlugin, Writer

    latched = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, QosTime(0, 0),
                  QosTime(0, 0), QosLiveliness.AUTOMATIC, QosTime(0, 0), False)
    folder = path.parent / f"{path.stem}_folder" if kind == "mcap-file" else path
    plugin = StoragePlugin.SQLITE3 if kind == "sqlite3" else StoragePlugin.MCAP
    with Writer(folder, version=9, storage_plugin=plugin) as w:
        w.set_custom_data("robot", "r2")
        conns = [w.add_connection("/amcl_pose", AMCL, typestore=store),
                 w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=store),
                 w.add_connection("/chatter", "std_msgs/msg/String", typestore=store, offered_qos_profiles=[latched]),
                 w.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=store)]
        for conn, rows in zip(conns, (amcl, odom, chatter, tf), strict=True):
            for t, raw in rows:
                w.write(conn, t, raw)
    if kind == "mcap-file":
        shutil.move(folder / f"{folder.name}.mcap", path)
        shutil.rmtree(folder)


def _snapshot(path: Path) -> dict[str, dict]:
    """Every topic of a bag: its connections' type, definition, hash and extension (caller id and latching, or
    serialization and QoS), and its messages as (log time, raw bytes) in the reader's order."""
    from rosbags.rosbag1 import Reader as R1
    from rosbags.rosbag2 import Reader as R2

    out: dict[str, dict] = {}
    with (R1 if path.suffix == ".bag" else R2)(path) as r:
        for c in r.connections:
            d = out.setdefault(c.topic, {"conns": [], "msgs": []})
            d["conns"].append((c.msgtype, c.msgdef.data, c.digest, c.ext))
        for c, t, raw in r.messages():
            out[c.topic]["msgs"].append((t, bytes(raw)))
    return out


def _same_except(before: dict, after: dict, topic: str) -> None:
    for name, d in before.items():
        if name == topic:
            continue
        assert name in after, name
        assert after[name]["conns"] == d["conns"], name
        assert len(after[name]["msgs"]) == len(d["msgs"]) and after[name]["msgs"] == d["msgs"], name


def _files(path: Path) -> dict[str, bytes]:
    if path.is_dir():
        return {p.name: p.read_bytes() for p in sorted(path.iterdir())}
    return {path.name: path.read_bytes()}


def _one_message(path: Path, topic: str):
    """The first message of ``topic``, deserialized (with its connection's type)."""
    with ros._open(path) as bag:
        conns = [c for c in bag.connections if c.topic == topic]
        assert conns, topic
        _, _, raw = next(iter(bag.messages(conns)))
        return conns[0].msgtype, bag.deserialize(bytes(raw), conns[0].msgtype)


def _tum(tmp_path: Path, n: int = 30, seed: int = 3) -> Path:
    rng = np.random.default_rng(seed)
    t = T0 / 1e9 + 0.5 + np.arange(n) * 0.1
    src = tmp_path / "new.tum"
    write_trajectory(src, Trajectory(t, Pose(Q.random(n, rng), rng.normal(size=(n, 3)))))
    return src


# ---------------------------------------------------------------------------------------------- bag modes
@pytest.mark.parametrize("kind", KINDS)
def test_add_writes_one_topic_and_keeps_every_other_byte_for_byte(tmp_path, capsys, kind):
    bag = _path(tmp_path, kind)
    _write_bag(bag, kind, seed=1)
    stored = bag if kind in ("ros1", "mcap-file") else next(p for p in bag.iterdir() if p.suffix in (".db3", ".mcap"))
    os.chmod(stored, 0o640)
    before = _snapshot(bag)
    src = _tum(tmp_path)
    code, _, err = run_main(["convert", str(src), str(bag), "--out-topic", "/traj", "--bag-mode", "add"], capsys)
    assert code == 0, err
    after = _snapshot(bag)
    assert sorted(after) == sorted([*before, "/traj"])
    _same_except(before, after, "/traj")
    assert [c[0] for c in after["/traj"]["conns"]] == ["geometry_msgs/msg/PoseStamped"]
    back = ros.read_bag(bag, "/traj")
    np.testing.assert_allclose(back.positions, read_trajectory(src).positions, atol=1e-9)
    stored = bag if kind in ("ros1", "mcap-file") else next(p for p in bag.iterdir() if p.suffix in (".db3", ".mcap"))
    assert stored.stat().st_mode & 0o777 == 0o640  # the rewritten bag keeps the old one's permissions
    if kind == "sqlite3":  # a ROS 2 folder keeps its storage, and its custom data
        assert sorted(p.suffix for p in bag.iterdir()) == [".db3", ".yaml"]
        assert "robot: r2" in (bag / "metadata.yaml").read_text()
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []  # no temporary left


@pytest.mark.parametrize("kind", KINDS)
def test_replace_topic_swaps_that_topic_only(tmp_path, capsys, kind):
    bag = _path(tmp_path, kind)
    _write_bag(bag, kind, seed=2)
    before = _snapshot(bag)
    src = _tum(tmp_path, n=7)
    code, _, err = run_main(["convert", str(src), str(bag), "--out-topic", "odom", "--bag-mode", "replace-topic"],
                            capsys)
    assert code == 0, err
    after = _snapshot(bag)
    assert sorted(after) == sorted(before)
    _same_except(before, after, "/odom")
    assert len(after["/odom"]["msgs"]) == 7 and len(before["/odom"]["msgs"]) == 60
    np.testing.assert_allclose(ros.read_bag(bag, "/odom").positions, read_trajectory(src).positions, atol=1e-9)


@pytest.mark.parametrize("kind", ["ros1", "sqlite3", "mcap-file"])
def test_an_existing_bag_is_refused_without_a_mode_and_replaced_whole_with_overwrite(tmp_path, capsys, kind):
    bag = _path(tmp_path, kind)
    _write_bag(bag, kind, seed=3)
    files = _files(bag)
    src = _tum(tmp_path)
    code, _, err = run_main(["convert", str(src), str(bag), "--out-topic", "/traj"], capsys)
    assert code == 2 and "--bag-mode" in err and "--overwrite" in err and err.count("\n") == 1, err
    assert _files(bag) == files
    # add of a topic the bag has: refused, naming replace-topic
    code, _, err = run_main(["convert", str(src), str(bag), "--out-topic", "/amcl_pose", "--bag-mode", "add"], capsys)
    assert code == 2 and "already has the topic /amcl_pose" in err and "--bag-mode replace-topic" in err, err
    assert _files(bag) == files
    code, _, err = run_main(["convert", str(src), str(bag), "--out-topic", "/traj", "--bag-mode", "add",
                             "--overwrite"], capsys)
    assert code == 2 and "give one" in err, err
    code, _, err = run_main(["convert", str(src), str(bag), "--out-topic", "/traj", "--overwrite"], capsys)
    assert code == 0, err
    assert sorted(_snapshot(bag)) == ["/traj"]


def test_the_api_refuses_an_existing_bag_for_new_and_a_missing_bag_is_made(tmp_path):
    bag = tmp_path / "a.mcap"
    _write_bag(bag, "mcap-file", seed=4)
    tr = read_trajectory(_tum(tmp_path))
    with pytest.raises(PosekitError, match=r"a\.mcap: exists; bag_mode='add' \(--bag-mode add\)"):
        ros.write_bag(bag, tr, topic="/x", bag_mode="new")
    with pytest.raises(PosekitError, match="bag_mode: expected one of"):
        ros.write_bag(bag, tr, topic="/x", bag_mode="append")
    (tmp_path / "notes.bag").write_text("notes")
    with pytest.raises(PosekitError, match=r"notes\.bag: cannot be read as a ROS bag, so no topic can be written"):
        ros.write_bag(tmp_path / "notes.bag", tr, bag_mode="add")
    assert (tmp_path / "notes.bag").read_text() == "notes"
    (tmp_path / "folder").mkdir()
    (tmp_path / "folder" / "x.txt").write_text("x")
    with pytest.raises(PosekitError, match="folder: exists and is not a ROS bag"):
        ros.write_bag(tmp_path / "folder", tr, bag_mode="replace-topic")
    ros.write_bag(tmp_path / "fresh.bag", tr, topic="/x", bag_mode="add")  # nothing there: a new bag
    assert list(_snapshot(tmp_path / "fresh.bag")) == ["/x"]


@pytest.mark.parametrize("kind", ["ros1", "sqlite3", "mcap-file"])
def test_a_failed_write_leaves_the_bag_as_it_was(tmp_path, monkeypatch, kind):
    bag = _path(tmp_path, kind)
    _write_bag(bag, kind, seed=5)
    files = _files(bag)
    tr = read_trajectory(_tum(tmp_path))
    real = ros._copy_messages

    def half(src, writer, reader, kept, conns, new_conn, ns, raws):
        real(src, writer, reader, kept, conns, new_conn, ns[:3], raws[:3])
        raise OSError("disk full")

    monkeypatch.setattr(ros, "_copy_messages", half)
    with pytest.raises(PosekitError, match=r"cannot be written \(OSError: disk full\)"):
        ros.write_bag(bag, tr, topic="/x", bag_mode="add")
    assert _files(bag) == files
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([bag.name, "new.tum"])
    monkeypatch.undo()
    if kind == "sqlite3":  # a folder is swapped in two renames: the old one comes back when the second fails
        real_replace = os.replace

        def fail_second(a, b):
            if Path(b) == bag and Path(a).name == bag.name:
                raise OSError("no room")
            return real_replace(a, b)

        monkeypatch.setattr(ros.os, "replace", fail_second)
        with pytest.raises(PosekitError, match="no room"):
            ros.write_bag(bag, tr, topic="/x", bag_mode="add")
        monkeypatch.undo()
        assert _files(bag) == files


def test_output_equal_to_input_is_written_into_only_with_a_bag_mode(tmp_path, capsys):
    bag = tmp_path / "run.bag"
    _write_bag(bag, "ros1", seed=6)
    files = _files(bag)
    code, _, err = run_main(["smooth", str(bag), "--topic", "/odom", "-o", str(bag), "--out-topic", "/odom_s"], capsys)
    assert code == 2 and "output is the same file as the input" in err and "--bag-mode" in err, err
    assert _files(bag) == files
    code, _, err = run_main(["interpolate", str(bag), "--topic", "/odom", "-o", str(bag), "--out-topic", "/odom_20hz",
                             "--bag-mode", "add", "--fps", "20", "--quiet"], capsys)
    assert code == 0, err
    snap = _snapshot(bag)
    assert sorted(snap) == ["/amcl_pose", "/chatter", "/odom", "/odom_20hz", "/tf"]
    assert snap["/odom_20hz"]["conns"][0][0] == "nav_msgs/msg/Odometry"
    assert len(snap["/odom_20hz"]["msgs"]) == len(ros.read_bag(bag, "/odom").resample(20)) > 200
    _same_except(_snapshot_of_files(tmp_path, files, "run.bag"), snap, "/odom_20hz")


def _snapshot_of_files(tmp_path: Path, files: dict[str, bytes], name: str) -> dict:
    old = tmp_path / "old"
    old.mkdir()
    (old / name).write_bytes(files[name])
    return _snapshot(old / name)


def test_the_batch_form_refuses_and_writes_as_the_single_form(tmp_path, capsys):
    bag = tmp_path / "run.mcap"
    _write_bag(bag, "mcap-file", seed=7)
    before = _snapshot(bag)
    summary = tmp_path / "s.csv"
    code, _, err = run_main(["smooth", str(bag), "--topic", "/amcl_pose", "-o", str(bag), "--out-topic", "/s",
                             "--summary", str(summary), "--quiet"], capsys)
    assert code == 2 and "same file as the input" in err, err
    code, _, err = run_main(["smooth", str(bag), "--topic", "/amcl_pose", "-o", str(bag), "--out-topic", "/s",
                             "--bag-mode", "add", "--summary", str(summary), "--quiet"], capsys)
    assert code == 0, err
    after = _snapshot(bag)
    _same_except(before, after, "/s")
    assert after["/s"]["conns"][0][0] == AMCL and len(after["/s"]["msgs"]) == 120
    # a batch into an output folder: a bag already there is refused without a mode, and named
    out = tmp_path / "out"
    out.mkdir()
    shutil.copy(bag, out / "run.mcap")
    _write_bag(tmp_path / "new.mcap", "mcap-file", seed=8)
    code, _, err = run_main(["smooth", str(bag), str(tmp_path / "new.mcap"), "-o", str(out), "--topic", "/amcl_pose",
                             "--quiet"], capsys)
    assert code == 1 and "run.mcap: exists" in err, err
    assert (out / "new.mcap").is_file() and _snapshot(out / "run.mcap") == after


# ---------------------------------------------------------------------------------------------- type and frames
@pytest.mark.parametrize("kind", ["ros1", "mcap-file"])
def test_a_topic_written_back_keeps_its_type_and_frames(tmp_path, capsys, kind):
    bag = _path(tmp_path, kind)
    _write_bag(bag, kind, seed=9)
    tr = ros.read_bag(bag, "/odom")
    assert ros.bag_source(tr) == ros.BagSource("nav_msgs/msg/Odometry", "odom", "base_link")
    out = tmp_path / "smoothed.mcap"
    code, _, err = run_main(["smooth", str(bag), "--topic", "/odom", "-o", str(out), "--out-topic", "/odom_smooth",
                             "--quiet"], capsys)
    assert code == 0, err
    msgtype, msg = _one_message(out, "/odom_smooth")
    assert msgtype == "nav_msgs/msg/Odometry"
    assert msg.header.frame_id == "odom" and msg.child_frame_id == "base_link"
    assert np.all(np.asarray(msg.twist.covariance) == 0)  # no velocities are invented: zero twist, "unknown"
    # --frame-id / --child-frame-id rename them
    code, _, err = run_main(["smooth", str(bag), "--topic", "/odom", "-o", str(out), "--out-topic", "/renamed",
                             "--bag-mode", "add", "--frame-id", "map", "--child-frame-id", "base_footprint",
                             "--quiet"], capsys)
    assert code == 0, err
    _, msg = _one_message(out, "/renamed")
    assert (msg.header.frame_id, msg.child_frame_id) == ("map", "base_footprint")
    # AMCL's PoseWithCovarianceStamped has no child frame: --child-frame-id there is an error
    code, _, err = run_main(["smooth", str(bag), "--topic", "/amcl_pose", "-o", str(tmp_path / "x.bag"),
                             "--child-frame-id", "base_link", "--quiet"], capsys)
    assert code == 2 and "--child-frame-id" in err and "PoseWithCovarianceStamped" in err, err
    # --frame-id on an output that is not a bag
    code, _, err = run_main(["convert", str(bag), str(tmp_path / "x.tum"), "--topic", "/odom", "--frame-id", "map"],
                            capsys)
    assert code == 2 and "--frame-id: applies to a bag output" in err, err
    assert not (tmp_path / "x.tum").exists() and not (tmp_path / "x.bag").exists()


def test_the_source_survives_a_json_round_trip_and_a_tf_chain_comes_back_as_transforms(tmp_path, capsys):
    bag = tmp_path / "run.bag"
    _write_bag(bag, "ros1", seed=10)
    code, _, err = run_main(["convert", str(bag), str(tmp_path / "odom.json"), "--topic", "/odom"], capsys)
    assert code == 0, err
    code, _, err = run_main(["convert", str(tmp_path / "odom.json"), str(tmp_path / "back.bag")], capsys)
    assert code == 0, err
    msgtype, msg = _one_message(tmp_path / "back.bag", "/posekit/pose")
    assert msgtype == "nav_msgs/msg/Odometry" and (msg.header.frame_id, msg.child_frame_id) == ("odom", "base_link")
    # a TF chain: TransformStamped PARENT -> CHILD on a topic of its own
    code, _, err = run_main(["convert", str(DATA / "tf_example.bag"), str(tmp_path / "chain.mcap"), "--topic",
                             "/tf:odom.base_link", "--out-topic", "/odom_base"], capsys)
    assert code == 0, err
    msgtype, msg = _one_message(tmp_path / "chain.mcap", "/odom_base")
    assert msgtype == "geometry_msgs/msg/TransformStamped"
    assert (msg.header.frame_id, msg.child_frame_id) == ("odom", "base_link")
    a = ros.read_bag(DATA / "tf_example.bag", "/tf:odom.base_link")
    b = ros.read_bag(tmp_path / "chain.mcap", "/odom_base")
    np.testing.assert_array_equal(b.extras["stamp_ns"], a.extras["stamp_ns"])
    np.testing.assert_allclose(b.positions, a.positions, rtol=0, atol=1e-15)
    # a plain trajectory still goes out as PoseStamped in "world"
    code, _, err = run_main(["convert", str(_tum(tmp_path)), str(tmp_path / "plain.bag")], capsys)
    assert code == 0, err
    msgtype, msg = _one_message(tmp_path / "plain.bag", "/posekit/pose")
    assert msgtype == "geometry_msgs/msg/PoseStamped" and msg.header.frame_id == "world"


def test_the_reader_records_where_a_trajectory_came_from():
    gt = ros.read_bag(DATA / "freiburg1_xyz.bag", "/groundtruth")
    assert ros.bag_source(gt) == ros.BagSource("geometry_msgs/msg/PoseStamped", "world", None)
    assert gt.extras["ros_frame_id"].shape == (len(gt),) and gt.extras["ros_frame_id"].strides == (0,)
    mc = ros.read_bag(DATA / "freiburg1_xyz_mcap", "/rgbdslam")
    assert ros.bag_source(mc) == ros.BagSource("geometry_msgs/msg/PoseStamped", "world", None)
    chain = ros.read_bag(DATA / "tf_example", "/tf:odom.base_link")
    assert ros.bag_source(chain) == ros.BagSource("tf2_msgs/msg/TFMessage", "odom", "base_link")
    assert ros.output_msgtype(chain) == "geometry_msgs/msg/TransformStamped"
    assert ros.bag_source(read_trajectory(DATA / "freiburg1_xyz-rgbdslam.txt")) is None


def test_frame_ids_that_differ_from_message_to_message_are_kept_per_message(tmp_path):
    rng = np.random.default_rng(11)
    n = 12
    frames = np.array(["map" if i % 3 else "odom" for i in range(n)])
    tr = Trajectory(1.7e9 + np.arange(n) * 0.1, Pose(Q.random(n, rng), rng.normal(size=(n, 3))),
                    extras={"ros_msgtype": np.full(n, "geometry_msgs/msg/PoseStamped"), "ros_frame_id": frames})
    for name in ("f.bag", "f.mcap"):
        back = ros.read_bag(ros.write_bag(tmp_path / name, tr, topic="/p"))
        np.testing.assert_array_equal(back.extras["ros_frame_id"], frames)
        assert ros.bag_source(back) == ros.BagSource("geometry_msgs/msg/PoseStamped", None, None)


# ---------------------------------------------------------------------------------------------- covariances
def _amcl_trajectory(n: int = 80, seed: int = 12) -> Trajectory:
    ns, xy, yaw = _amcl_rows(np.random.default_rng(seed), n)
    q = Q.from_axis_angle(np.array([0.0, 0.0, 1.0]), yaw)
    cov = ros.ros_to_posekit_covariance(np.stack([_amcl_cov(i) for i in range(n)]))
    return Trajectory(ns / 1e9, Pose(q, np.column_stack([xy, np.zeros(n)])), covariance=cov)


def test_a_semidefinite_block_weighs_by_its_observed_axes_only():
    tr = _amcl_trajectory()
    wr, wp, unit = robust.information(tr, np.ones(len(tr)))
    # rotation: yaw alone is observed, so the frame's information is 1 / var(yaw), not 3 / var(yaw) (which would
    # read roll and pitch as exact) and not 1 / (3 var(yaw)) (which would count them as observed with variance 0)
    c = tr.covariance
    np.testing.assert_allclose(wr[:, 0, 0] * unit[0], 1.0 / c[:, 2, 2], rtol=1e-12)
    np.testing.assert_allclose(wp[:, 0, 0] * unit[1], 2.0 / (c[:, 3, 3] + c[:, 4, 4]), rtol=1e-12)
    # a positive definite block is what it was: 3 / trace
    full = tr.replace(covariance=np.broadcast_to(np.diag([1e-4, 2e-4, 3e-4, 1e-2, 2e-2, 3e-2]), (len(tr), 6, 6)))
    wr, wp, unit = robust.information(full, np.ones(len(tr)))
    np.testing.assert_allclose(wr[:, 0, 0] * unit[0], 3.0 / 6e-4, rtol=1e-12)
    np.testing.assert_allclose(wp[:, 0, 0] * unit[1], 3.0 / 6e-2, rtol=1e-12)
    np.testing.assert_array_equal(robust.unobserved_axes(tr.covariance, np.ones(len(tr), bool)),
                                  [True, True, False, False, False, True])


def test_an_amcl_trajectory_smooths_and_its_unobserved_axes_stay_unobserved():
    tr = _amcl_trajectory()
    res = smooth(tr)
    out = res.trajectory
    # the data's z, roll and pitch are exactly 0, and the smoothed path stays in the plane
    assert np.abs(out.positions[:, 2]).max() < 1e-12
    assert np.abs(out.quats[:, 1:3]).max() < 1e-12
    cov = ros.posekit_to_ros_covariance(out.covariance)
    for k in (2, 3, 4):  # z, roll, pitch: zero rows and columns, as AMCL wrote them
        assert np.all(cov[:, k, :] == 0) and np.all(cov[:, :, k] == 0)
    assert (cov[:, 0, 0] > 0).all() and (cov[:, 1, 1] > 0).all() and (cov[:, 5, 5] > 0).all()
    # the weights matter: a frame the covariance says is poor pulls less than with no covariance
    pos = tr.positions.copy()
    pos[40, :2] += 0.2  # a jump on one frame ...
    cov2 = tr.covariance.copy()
    cov2[40, 3:5, 3:5] *= 1e4  # ... that its covariance says is 100 times less certain
    a = smooth(tr.replace(world_from_cam=Pose(tr.quats, pos), covariance=cov2), strength=0.5, loss="l2")
    b = smooth(tr.replace(world_from_cam=Pose(tr.quats, pos), covariance=None), strength=0.5, loss="l2")
    ref = smooth(tr.replace(covariance=None), strength=0.5, loss="l2")
    pull_a = np.linalg.norm(a.trajectory.positions[40] - ref.trajectory.positions[40])
    pull_b = np.linalg.norm(b.trajectory.positions[40] - ref.trajectory.positions[40])
    assert pull_a < 0.05 * pull_b


def test_a_frame_whose_position_is_not_observed_does_not_pull_the_path():
    tr = _amcl_trajectory(80, seed=15)
    pos = tr.positions.copy()
    pos[[10, 11, 50], :2] += 0.5  # wild positions on three frames ...
    cov = tr.covariance.copy()
    cov[[10, 11, 50], 3:, 3:] = 0.0  # ... whose covariance says their position was not observed
    clean = smooth(tr, strength=0.5).trajectory.positions
    blind = smooth(tr.replace(world_from_cam=Pose(tr.quats, pos), covariance=cov), strength=0.5).trajectory.positions
    seen = smooth(tr.replace(world_from_cam=Pose(tr.quats, pos)), strength=0.5, loss="l2").trajectory.positions
    assert np.linalg.norm(blind - clean, axis=1).max() < 0.02  # 5 mm here; 16 cm with the frames seen
    assert np.linalg.norm(seen - clean, axis=1).max() > 0.1


def test_truly_invalid_covariances_are_refused_naming_the_frame(tmp_path, capsys):
    tr = _amcl_trajectory(40)
    bad = tr.covariance.copy()
    bad[17, 0, 5] += 1e-4  # not symmetric
    with pytest.raises(PosekitError, match="covariance: frame 17 is not symmetric"):
        smooth(tr.replace(covariance=bad))
    bad = tr.covariance.copy()
    bad[9, 2, 2] = -1e-6  # a negative variance, far beyond rounding
    with pytest.raises(PosekitError, match="the rotation block of frame 9 is not positive semi-definite"):
        smooth(tr.replace(covariance=bad))
    rounding = tr.covariance.copy()
    rounding[9, 0, 0] = -1e-20  # rounding of a zero: still "not observed"
    assert np.isfinite(smooth(tr.replace(covariance=rounding)).trajectory.positions).all()
    no_rot = tr.covariance.copy()
    no_rot[:, :3, :3] = 0.0
    with pytest.raises(PosekitError, match=r"rotation block is zero in every frame .*--covariance ignore"):
        smooth(tr.replace(covariance=no_rot))
    # through the command line: exit 2, one line naming the frame
    src = tmp_path / "bad.json"
    bad = tr.covariance.copy()
    bad[5, 4, 3] -= 1e-3
    write_trajectory(src, tr.replace(covariance=bad))
    code, _, err = run_main(["smooth", str(src), "-o", str(tmp_path / "s.tum")], capsys)
    assert code == 2 and "frame 5 is not symmetric" in err and err.count("\n") == 1, err
    assert not (tmp_path / "s.tum").exists()


def test_covariance_ignore_smooths_as_if_there_were_none(tmp_path, capsys):
    tr = _amcl_trajectory(60, seed=13)
    pos = tr.positions.copy()
    pos[30, :2] += 0.3
    cov = tr.covariance.copy()
    cov[30, 3:5, 3:5] *= 1e4
    with_cov = tr.replace(world_from_cam=Pose(tr.quats, pos), covariance=cov)
    write_trajectory(tmp_path / "in.json", with_cov)
    write_trajectory(tmp_path / "plain.json", with_cov.replace(covariance=None))
    outs = {}
    for name, src, extra in (("ignore", "in.json", ["--covariance", "ignore"]), ("plain", "plain.json", []),
                             ("use", "in.json", ["--covariance", "use"])):
        code, _, err = run_main(["smooth", str(tmp_path / src), "-o", str(tmp_path / f"{name}.tum"), "--strength",
                                 "0.5", "--loss", "l2", "--quiet", *extra], capsys)
        assert code == 0, err
        outs[name] = read_trajectory(tmp_path / f"{name}.tum").positions
    np.testing.assert_array_equal(outs["ignore"], outs["plain"])
    assert np.abs(outs["use"] - outs["plain"]).max() > 0.01  # the covariance down-weights the jump at frame 30


@pytest.mark.parametrize("kind", ["ros1", "sqlite3", "mcap"])
def test_an_amcl_topic_is_smoothed_into_the_bag_beside_the_others(tmp_path, capsys, kind):
    bag = _path(tmp_path, kind, "that")
    _write_bag(bag, kind, seed=14)
    before = _snapshot(bag)
    code, out, err = run_main(["smooth", str(bag), "--topic", "/amcl_pose", "-o", str(bag), "--out-topic",
                               "/amcl_smooth", "--bag-mode", "add", "--json"], capsys)
    assert code == 0, err
    d = json.loads(out)
    assert d["frames"] == 120 and d["covariance_scale"]["rotation"] is not None
    after = _snapshot(bag)
    assert sorted(after) == sorted([*before, "/amcl_smooth"])
    _same_except(before, after, "/amcl_smooth")
    msgtype, msg = _one_message(bag, "/amcl_smooth")
    assert msgtype == AMCL and msg.header.frame_id == "map"
    raw = ros.read_bag(bag, "/amcl_pose")
    sm = ros.read_bag(bag, "/amcl_smooth")
    np.testing.assert_array_equal(sm.extras["stamp_ns"], raw.extras["stamp_ns"])
    c = ros.posekit_to_ros_covariance(sm.covariance)
    assert np.all(c[:, 2:5, :] == 0) and np.all(c[:, :, 2:5] == 0) and (c[:, 5, 5] > 0).all()
    assert np.abs(sm.positions[:, 2]).max() == 0 and np.abs(sm.quats[:, 1:3]).max() < 1e-12
    assert res_rougher(raw) > 5 * res_rougher(sm)


def res_rougher(tr: Trajectory) -> float:
    """RMS second difference of the planar positions."""
    return float(np.sqrt(np.mean(np.sum(np.diff(tr.positions[:, :2], n=2, axis=0) ** 2, axis=1))))


# ---------------------------------------------------------------------------------------------- real files
@pytest.mark.parametrize("name, topic, others", [
    ("freiburg1_xyz.bag", "/rgbdslam", ["/groundtruth", "/rgbdslam"]),
    ("freiburg1_xyz_mcap", "/rgbdslam", ["/groundtruth", "/rgbdslam"]),
    ("tf_example.bag", "/tf:odom.base_link", ["/tf", "/tf_static"]),
    ("tf_example", "/tf:odom.base_link", ["/tf", "/tf_static"]),
])
def test_a_real_bags_topic_smoothed_and_written_back_beside_the_others(tmp_path, capsys, name, topic, others):
    copy = tmp_path / name
    (shutil.copytree if (DATA / name).is_dir() else shutil.copy)(DATA / name, copy)
    before = _snapshot(copy)
    assert sorted(before) == others
    code, _, err = run_main(["smooth", str(copy), "--topic", topic, "-o", str(copy), "--out-topic", "/smoothed",
                             "--bag-mode", "add", "--quiet"], capsys)
    assert code == 0, err
    after = _snapshot(copy)
    assert sorted(after) == sorted([*others, "/smoothed"])
    _same_except(before, after, "/smoothed")
    raw = ros.read_bag(DATA / name, topic)
    sm = ros.read_bag(copy, "/smoothed")
    np.testing.assert_array_equal(sm.extras["stamp_ns"], raw.extras["stamp_ns"])
    msgtype, msg = _one_message(copy, "/smoothed")
    if topic == "/rgbdslam":
        assert msgtype == "geometry_msgs/msg/PoseStamped" and msg.header.frame_id == "world"
        gt = ros.read_bag(copy, "/groundtruth")
        e_raw = evaluate(raw, gt, align="se3").to_dict()["rpe"]["trans_m"]["rmse"]
        e_sm = evaluate(sm, gt, align="se3").to_dict()["rpe"]["trans_m"]["rmse"]
        assert e_sm < 0.75 * e_raw  # 5.76 mm -> about 3.8 mm
    else:
        assert msgtype == "geometry_msgs/msg/TransformStamped"
        assert (msg.header.frame_id, msg.child_frame_id) == ("odom", "base_link")


def test_help_documents_the_options(capsys):
    for cmd, flags in (("smooth", ["--bag-mode", "--overwrite", "--out-topic", "--frame-id", "--child-frame-id",
                                   "--covariance", "not observed"]),
                       ("interpolate", ["--bag-mode", "--out-topic", "--frame-id"]),
                       ("convert", ["--bag-mode", "--overwrite", "--frame-id", "--child-frame-id"]),
                       ("estimate", ["--bag-mode", "--overwrite"])):
        code, out, _ = run_main([cmd, "--help"], capsys)
        assert code == 0
        text = " ".join(out.split())
        for flag in flags:
            assert flag in text, (cmd, flag)

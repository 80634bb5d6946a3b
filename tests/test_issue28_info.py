"""issue 28: ``posekit info BAG`` in one pass — every pose topic and TF chain with its figures, the TF tree drawn.

The bags are written here with rosbags' own writer and serializer: tests/tf_bag_maker.py's robot (40 frames, 12
dynamic and 27 static links, 156 chains) and small hand-built trees. Expected values come from the tree as it is
built, and from :func:`posekit.io.ros.read_bag` of each topic on its own (the reader ``posekit info`` used to call
once per topic, ~100 times).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run_main
from test_io_ros import _store, _transform, write_bag_rosbags
from tf_bag_maker import ARM, EPOCH_NS, WHEELS, dynamic_links, make_tf_bag, static_links

from posekit.errors import PosekitError
from posekit.io import ros
from posekit.io.info import describe


@pytest.fixture(scope="module")
def robot_bag(tmp_path_factory) -> Path:
    return make_tf_bag(tmp_path_factory.mktemp("issue28") / "robot", seconds=4.0)


def _tree(d: dict) -> dict:
    (tree,) = d["tf_trees"]
    return tree


def test_tree_of_the_robot_bag_in_json(robot_bag, capsys):
    code, out, err = run_main(["info", str(robot_bag), "--json"], capsys)
    assert code == 0, err
    d = json.loads(out)
    tree = _tree(d)
    assert tree["tf_topic"] == "/tf" and tree["roots"] == ["map"] and len(tree["frames"]) == 40
    links = {(lk["parent"], lk["child"]): lk for lk in tree["links"]}
    assert set(links) == {(a, b) for a, b, _ in dynamic_links()} | set(static_links())
    for a, b, rate in dynamic_links():
        lk = links[(a, b)]
        assert not lk["static"] and lk["topic"] == "/tf"
        assert lk["count"] == int(4.0 * rate) and lk["rate_hz"] == pytest.approx(rate, rel=1e-9)
        assert lk["first_s"] == pytest.approx(EPOCH_NS / 1e9) and lk["last_s"] > lk["first_s"]
    for a, b in static_links():
        lk = links[(a, b)]
        assert lk["static"] and lk["topic"] == "/tf_static" and lk["rate_hz"] is None and lk["count"] == 1
    # every topic: the direct one and 156 chains (every ancestor -> descendant pair), each with its figures
    names = [t["name"] for t in d["topics"]]
    assert names[0] == "/ground_truth" and len(names) == 1 + 156
    assert "/tf:map.gripper" in names and "/tf:base_link.imu_link" in names and "/tf:odom.map" not in names
    assert all("frames" in t and "error" not in t for t in d["topics"])


def test_text_draws_the_tree_parent_to_children(robot_bag, capsys):
    code, out, err = run_main(["info", str(robot_bag)], capsys)
    assert code == 0, err
    lines = out.splitlines()
    k = next(i for i, line in enumerate(lines) if line.startswith("  TF tree of /tf and /tf_static"))
    assert "40 frames, 12 dynamic and 27 static links" in lines[k]
    tree = [line[4:] for line in lines[k + 1:]]
    assert tree[0] == "map"
    assert tree[1] == "└── odom  (dynamic, 40 tf, 10.0 Hz)"
    assert tree[2] == "    └── base_link  (dynamic, 200 tf, 50.0 Hz)"
    assert tree[3] == "        ├── arm_base  (static)"
    assert tree[4] == "        │   └── arm_link1  (dynamic, 100 tf, 25.0 Hz)"
    assert "gripper  (static)" in tree[10] and tree[10].index("gripper") > tree[9].index(ARM[-1])
    assert tree[-1] == f"        └── {WHEELS[-1]}  (dynamic, 200 tf, 50.0 Hz)"
    assert len(tree) == 40  # every frame once
    # and the topics' blocks before it, as before
    assert "topic: tf2_msgs/msg/TFMessage topic /tf:map.cam_left_optical" in out
    assert "topic: geometry_msgs/msg/PoseStamped topic /ground_truth" in out


def test_scan_reads_the_bag_once(robot_bag, monkeypatch):
    loads, deser = [], []
    real_load, real_deser = ros._TfTree.load.__func__, ros._Bag.deserialize

    def load(cls, bag, path, tf_topic):
        loads.append(tf_topic)
        return real_load(cls, bag, path, tf_topic)

    def deserialize(self, raw, msgtype):
        deser.append(msgtype)
        return real_deser(self, raw, msgtype)

    monkeypatch.setattr(ros._TfTree, "load", classmethod(load))
    monkeypatch.setattr(ros._Bag, "deserialize", deserialize)
    describe(robot_bag)
    n_tf = ros.bag_topics(robot_bag)["/tf"][1] + ros.bag_topics(robot_bag)["/tf_static"][1]
    assert loads == ["/tf"]
    assert len(deser) == n_tf  # each TF message deserialized once, for all 156 chains


def test_scan_gives_what_read_bag_gives_topic_by_topic(robot_bag):
    scan = ros.scan_bag(robot_bag)
    assert [t.name for t in scan.topics] == [t.name for t in ros.list_pose_topics(robot_bag)]
    assert [t.count for t in scan.topics] == [t.count for t in ros.list_pose_topics(robot_bag)]
    assert not scan.errors
    # chains of one sampling group (the static frames below base_link share its stamps), chains through the
    # arm (their own group), an inverted-free deep one and the direct topic
    some = ["/ground_truth", "/tf:map.odom", "/tf:map.base_link", "/tf:map.cam_left_optical", "/tf:base_link.imu_link",
            "/tf:odom.antenna", "/tf:camera_rig.cam_rgb_optical", "/tf:map.gripper", "/tf:arm_link2.arm_link5",
            "/tf:base_link.wheel_rr"]
    for name in some:
        want = ros.read_bag(robot_bag, name, duplicates="first", sort=True)
        got = scan.trajectories[name]
        np.testing.assert_array_equal(got.timestamps, want.timestamps)
        np.testing.assert_allclose(got.positions, want.positions, rtol=0, atol=1e-12)
        np.testing.assert_allclose(got.quats, want.quats, rtol=0, atol=1e-12)
        assert sorted(got.extras) == sorted(want.extras)
        for key in got.extras:
            np.testing.assert_array_equal(got.extras[key], want.extras[key])
    # the figures equal describe() of that topic alone
    d = describe(robot_bag).to_dict()
    by_name = {t["name"]: t for t in d["topics"]}
    for name in some:
        one = describe(robot_bag, topic=name).to_dict()
        for key in ("frames", "duration_s", "rate_hz", "repeated_stamps", "unordered_stamps", "has_times"):
            assert by_name[name][key] == one[key], (name, key)
        for key in ("path_length_m", "total_rotation_deg"):
            assert by_name[name][key] == pytest.approx(one[key], rel=1e-9, abs=1e-9), (name, key)
    # a static-only chain is one pose; a chain below base_link runs at base_link's 50 Hz
    assert by_name["/tf:base_link.imu_link"]["frames"] == 1 and by_name["/tf:base_link.imu_link"]["rate_hz"] is None
    assert by_name["/tf:odom.antenna"]["rate_hz"] == pytest.approx(50.0)


def _small_tree_bag(tmp_path: Path, kind: str = "sqlite3") -> Path:
    """a -> b at 10 Hz over 0..1 s with one stamp repeated; b -> c, b -> d static; x -> y at 0..1 s and y -> z at
    5..6 s (never overlap: the chain x.z never connects in time); and an empty PoseStamped topic."""
    ros1 = kind == "ros1"
    T = _store(ros1).types
    TFM = T[ros.TF_MSGTYPE]
    q0 = [0.0, 0.0, 0.0, 1.0]
    t0 = EPOCH_NS
    tf = []
    stamps = [t0 + k * 10**8 for k in range(11)]
    stamps.insert(5, stamps[4])  # a repeated stamp on a -> b
    for k, ns in enumerate(stamps):
        tf.append(TFM(transforms=[_transform(T, ns, "a", "b", [0.1 * k, 0, 0], q0, ros1)]))
    for k in range(3):
        tf.append(TFM(transforms=[_transform(T, t0 + k * 5 * 10**8, "x", "y", [0, k, 0], q0, ros1)]))
        tf.append(TFM(transforms=[_transform(T, t0 + 5 * 10**9 + k * 5 * 10**8, "y", "z", [0, 0, k], q0, ros1)]))
    static = [TFM(transforms=[_transform(T, t0, "b", "c", [1, 0, 0], q0, ros1),
                              _transform(T, t0, "b", "d", [0, 1, 0], q0, ros1)])]
    path = tmp_path / ("small" + (".bag" if ros1 else ""))
    return write_bag_rosbags(path, {"/tf": (ros.TF_MSGTYPE, tf), "/tf_static": (ros.TF_MSGTYPE, static),
                                    "/empty": (ros.POSE_STAMPED, [])}, kind)


@pytest.mark.parametrize("kind", ["sqlite3", "ros1"])
def test_unreadable_topics_are_named_and_repeats_counted_per_chain(tmp_path, capsys, kind):
    path = _small_tree_bag(tmp_path, kind)
    code, out, err = run_main(["info", str(path), "--json"], capsys)
    assert code == 0, err
    d = json.loads(out)
    by_name = {t["name"]: t for t in d["topics"]}
    assert set(by_name) == {"/empty", "/tf:a.b", "/tf:a.c", "/tf:a.d", "/tf:b.c", "/tf:b.d", "/tf:x.y", "/tf:x.z",
                            "/tf:y.z"}
    assert "no messages" in by_name["/empty"]["error"]
    assert "never connects in time" in by_name["/tf:x.z"]["error"] and by_name["/tf:x.z"]["count"] == 0
    # a -> b's repeated stamp is dropped from a.b and from both chains sharing its stamps (a.c, a.d)
    for name in ("/tf:a.b", "/tf:a.c", "/tf:a.d"):
        assert by_name[name]["count"] == 12 and by_name[name]["frames"] == 11
        assert by_name[name]["repeated_stamps"] == 1 and by_name[name]["rate_hz"] == pytest.approx(10.0)
    # b moves 0.1 m a message (x = 0.1 k, k = 0..11, the 6th message the repeat dropped): c moves with it
    assert by_name["/tf:a.c"]["path_length_m"] == pytest.approx(1.1)
    tree = _tree(d)
    assert tree["roots"] == ["a", "x"] and tree["frames"] == ["a", "b", "c", "d", "x", "y", "z"]
    # text: the unreadable topics say why, the two trees are drawn, ROS 1 names stay ROS 1
    code, out, err = run_main(["info", str(path)], capsys)
    assert code == 0, err
    assert "/tf:x.z (0 poses)\n    cannot be read:" in out and "never connects in time" in out
    assert "\n    a\n    └── b  (dynamic, 12 tf, 10.0 Hz)\n        ├── c  (static)\n        └── d  (static)\n" in out
    assert "\n    x\n    └── y  (dynamic, 3 tf, 2.0 Hz)\n        └── z  (dynamic, 3 tf, 2.0 Hz)" in out
    if kind == "ros1":
        assert "/msg/" not in out


def test_warnings_of_each_chain_name_that_chain(tmp_path):
    path = _small_tree_bag(tmp_path)
    scan = ros.scan_bag(path)
    for name in ("/tf:a.b", "/tf:a.c", "/tf:a.d"):
        (w,) = [w for w in scan.warnings[name] if "repeat" in str(w.message)]
        assert str(w.message).startswith(f"{path}:{name}: ")
        assert w.message.report.dropped == 1
    assert scan.warnings["/tf:b.c"] == []


def test_topic_still_reads_that_topic_only_and_corrupt_bags_raise(robot_bag, tmp_path, capsys):
    code, out, err = run_main(["info", str(robot_bag), "--topic", "/tf:map.gripper", "--json"], capsys)
    assert code == 0, err
    d = json.loads(out)
    # the arm at 25 Hz (0 .. 3.96 s), less the two stamps past map -> odom's last (3.9 s)
    assert d["topic"] == "/tf:map.gripper" and d["frames"] == 98 and "tf_trees" not in d
    bad = tmp_path / "bad.mcap"
    bad.write_bytes((next(robot_bag.glob("*.mcap"))).read_bytes()[:5000])
    with pytest.raises(PosekitError, match="bad.mcap"):
        ros.scan_bag(bad)


def test_a_file_not_a_bag_has_no_tree(tmp_path):
    p = tmp_path / "a.tum"
    p.write_text("0 0 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n")
    assert "tf_trees" not in describe(p).to_dict()

"""ROS bags through the command line: --topic, --est-topic / --ref-topic, info, convert to and from bags, and
bad bags (exit 2, one line naming the file and topic, nothing left behind)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run_main

from posekit import quat as Q
from posekit.io import read_trajectory, write_trajectory
from posekit.pose import Pose
from posekit.trajectory import Trajectory

DATA = Path(__file__).resolve().parent / "data"
BAG1 = DATA / "tf_example.bag"  # ROS 1: /tf (odom -> base_footprint), /tf_static (base_footprint -> base_link)
BAG2 = DATA / "tf_example"  # the same as a ROS 2 folder
CHAIN = "/tf:odom.base_link"


def _traj(n=50, seed=0):
    rng = np.random.default_rng(seed)
    t = 1.7e9 + np.cumsum(rng.uniform(0.02, 0.04, n))
    return Trajectory(t, Pose(Q.random(n, rng), rng.normal(size=(n, 3))))


def test_tum_to_mcap_and_back_with_a_topic(tmp_path, capsys):
    src = tmp_path / "in.tum"
    write_trajectory(src, _traj())
    code, _, err = run_main(["convert", str(src), str(tmp_path / "out.mcap"), "--topic", "/camera/pose"], capsys)
    assert code == 0, err
    code, out, err = run_main(["info", str(tmp_path / "out.mcap"), "--json"], capsys)
    assert code == 0, err
    d = json.loads(out)
    assert d["format"] == "rosbag" and d["frames"] == 50
    assert d["topics"] == [{"name": "/camera/pose", "type": "geometry_msgs/msg/PoseStamped", "count": 50}]
    # the topic without its leading slash names the same topic
    code, _, err = run_main(["convert", str(tmp_path / "out.mcap"), str(tmp_path / "back.tum"), "--topic",
                             "camera/pose"], capsys)
    assert code == 0, err
    a, b = read_trajectory(src), read_trajectory(tmp_path / "back.tum")
    np.testing.assert_allclose(b.timestamps, a.timestamps, rtol=0, atol=1e-6)  # float seconds near 1.7e9
    np.testing.assert_allclose(b.positions, a.positions, rtol=0, atol=1e-9)
    assert Q.angle_between(a.quats, b.quats).max() < 1e-9


def test_ros1_and_ros2_bags_give_the_same_tf_chain(tmp_path, capsys):
    code, out, err = run_main(["eval", str(BAG1), str(BAG2), "--est-topic", CHAIN, "--ref-topic", CHAIN,
                               "--json"], capsys)
    assert code == 0, err
    d = json.loads(out)
    assert d["pairs"] == 517
    assert d["ape"]["trans_m"]["max"] < 1e-12 and d["ape"]["rot_deg"]["max"] < 1e-9


def test_several_pose_topics_need_a_topic(tmp_path, capsys):
    code, _, err = run_main(["convert", str(BAG1), str(tmp_path / "x.tum")], capsys)
    assert code == 2 and err.count("\n") == 1
    assert "tf_example.bag: 3 pose topics" in err and "/tf:odom.base_link (tf2_msgs/msg/TFMessage, 517 msgs)" in err
    assert not (tmp_path / "x.tum").exists()
    code, out, err = run_main(["info", str(BAG1), "--json"], capsys)
    assert code == 0, err
    d = json.loads(out)
    assert d["frames"] is None and {t["name"] for t in d["topics"]} == {
        "/tf:odom.base_footprint", "/tf:odom.base_link", "/tf:base_footprint.base_link"}
    assert next(t for t in d["topics"] if t["name"] == CHAIN)["frames"] == 517


@pytest.mark.parametrize(("topic", "match"), [
    ("/nope", r"tf_example\.bag: no pose topic '/nope'; the bag's pose topics: "),
    ("/tf:odom.camera", r"tf_example\.bag.*camera"),  # a TF chain that never connects
])
def test_unknown_topic_or_chain_exit_2(tmp_path, capsys, topic, match):
    import re

    code, _, err = run_main(["smooth", str(BAG1), "-o", str(tmp_path / "s.tum"), "--topic", topic], capsys)
    assert code == 2 and err.count("\n") == 1 and re.search(match, err), err
    assert not (tmp_path / "s.tum").exists()


def test_truncated_bag_exit_2_and_nothing_left(tmp_path, capsys):
    bad = tmp_path / "cut.bag"
    bad.write_bytes(BAG1.read_bytes()[: BAG1.stat().st_size // 2])
    code, _, err = run_main(["convert", str(bad), str(tmp_path / "x.tum"), "--topic", CHAIN], capsys)
    assert code == 2 and err.count("\n") == 1 and "cut.bag" in err, err
    assert "Traceback" not in err and not (tmp_path / "x.tum").exists()


def test_topic_on_a_plain_file_is_refused(tmp_path, capsys):
    src = tmp_path / "in.tum"
    write_trajectory(src, _traj())
    code, _, err = run_main(["convert", str(src), str(tmp_path / "out.csv"), "--topic", "/x"], capsys)
    assert code == 2 and "in.tum: --topic applies to bags; this is a tum file" in err
    assert not (tmp_path / "out.csv").exists()


def test_ros2_folder_written_by_convert(tmp_path, capsys):
    src = tmp_path / "in.tum"
    write_trajectory(src, _traj(seed=2))
    code, _, err = run_main(["convert", str(src), str(tmp_path / "r2"), "--to", "rosbag", "--topic", "/c"], capsys)
    assert code == 0, err
    assert (tmp_path / "r2" / "metadata.yaml").is_file()
    back = read_trajectory(tmp_path / "r2")
    np.testing.assert_allclose(back.positions, read_trajectory(src).positions, rtol=0, atol=1e-9)
    shutil.rmtree(tmp_path / "r2")

"""The contract of posekit.io on small files written by hand: posekit JSON's layout and every one of its error
messages (file and key named, exactly), and the figures of ``describe`` (``posekit info``) worked out by hand."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from contract_helpers import error_message as _message
from contract_helpers import z_rotations as _z

from posekit import quat as Q
from posekit.io import read_trajectory, write_trajectory
from posekit.io.info import describe
from posekit.io.posekit_json import format_json, from_json_dict, parse_json, to_json_dict
from posekit.trajectory import Trajectory


def _doc(**changes):
    d = {"format": "posekit-trajectory", "version": 1, "frame": "world_from_cam", "timestamps": [0.0, 0.5],
         "quat_wxyz": [[1.0, 0, 0, 0], [0.0, 1.0, 0, 0]], "position": [[0.0, 0, 0], [1.0, 2.0, 3.0]],
         "covariance": None, "names": None, "extras": {}}
    d.update(changes)
    return d


# ---------------------------------------------------------------- posekit JSON
def test_json_layout_is_the_documented_one():
    tr = Trajectory.from_arrays([0.0, 0.5], [[1.0, 0, 0, 0], [0, -1.0, 0, 0]], [[0.0, 0, 0], [1.0, 2, 3]],
                                names=["a.png", "b.png"], extras={"n": np.array([3, 4], np.int64),
                                                                  "tag": np.array(["x", "yz"])})
    d = to_json_dict(tr)
    assert list(d) == ["format", "version", "frame", "timestamps", "quat_wxyz", "position", "covariance", "names",
                       "extras"]
    assert d["format"] == "posekit-trajectory" and d["version"] == 1 and d["frame"] == "world_from_cam"
    assert d["quat_wxyz"][1] == [0.0, -1.0, 0.0, 0.0]  # the stored sign, not canonicalised
    assert d["covariance"] is None and d["names"] == ["a.png", "b.png"]
    assert d["extras"] == {"n": {"dtype": "int64", "shape": [2], "data": [3, 4]},
                           "tag": {"dtype": "<U2", "shape": [2], "data": ["x", "yz"]}}
    assert json.loads(format_json(tr)) == d  # the text form is the same document
    assert format_json(tr).endswith("}\n") and format_json(tr).count("\n") == 1
    back = from_json_dict(d)
    np.testing.assert_array_equal(back.quats, tr.quats)
    np.testing.assert_array_equal(back.extras["n"], [3, 4])
    assert back.extras["n"].dtype == np.int64 and back.extras["tag"].tolist() == ["x", "yz"]
    with pytest.raises(Exception, match=r"^extras\['o'\]: dtype object cannot be written to JSON$"):
        to_json_dict(tr.replace(extras={"o": np.array([None, 1], dtype=object)}))


@pytest.mark.parametrize("changes, message", [
    ({"format": "tum"}, "f.json: expected a JSON object with \"format\": \"posekit-trajectory\", got 'tum'"),
    ({"version": 2}, "f.json: unsupported posekit-trajectory version 2 (expected 1)"),
    ({"frame": "cam_from_world"}, "f.json: key 'frame': expected 'world_from_cam', got 'cam_from_world'"),
    ({"timestamps": "soon"}, "f.json: key 'timestamps': expected an array of numbers of shape (N, ())"),
    ({"quat_wxyz": [[1.0, 0, 0], [1.0, 0, 0]]}, "f.json: key 'quat_wxyz': expected shape (N, 4), got (2, 3)"),
    ({"position": [[0.0, 0, 0], [np.inf, 0, 0]]}, "f.json: key 'position'[1]: NaN or infinity"),
    ({"position": [[0.0, 0, 0]]}, "f.json: 2 timestamps but 2 quaternions and 1 positions"),
    ({"timestamps": [], "quat_wxyz": [], "position": []}, "f.json: key 'quat_wxyz': expected shape (N, 4), got (0,)"),
    ({"covariance": [np.eye(6).tolist()]}, "f.json: key 'covariance': expected 2 matrices, got 1"),
    ({"names": ["a", 3]}, "f.json: key 'names': expected a list of strings or null"),
    ({"names": "ab"}, "f.json: key 'names': expected a list of strings or null"),
    ({"extras": [1]}, "f.json: key 'extras': expected an object of name: {dtype, shape, data}, got list"),
    ({"extras": {"k": [1, 2]}}, "f.json: key 'extras'['k']: expected an object with keys dtype, shape and data, "
                                "got list"),
    ({"extras": {"k": {"dtype": "float64", "data": [1, 2]}}},
     "f.json: key 'extras'['k']: expected an object with keys dtype, shape and data, got ['data', 'dtype']"),
    ({"extras": {"k": {"dtype": "float64", "shape": [2.0], "data": [1, 2]}}},
     "f.json: key 'extras'['k']: key 'shape': expected a list of non-negative integers, got [2.0]"),
    ({"extras": {"k": {"dtype": "float64", "shape": [True], "data": [1]}}},
     "f.json: key 'extras'['k']: key 'shape': expected a list of non-negative integers, got [True]"),
    ({"extras": {"k": {"dtype": "float64", "shape": [-2], "data": [1, 2]}}},
     "f.json: key 'extras'['k']: key 'shape': expected a list of non-negative integers, got [-2]"),
    ({"extras": {"k": {"dtype": "object", "shape": [2], "data": [1, 2]}}},
     "f.json: key 'extras'['k']: key 'dtype': expected a numeric or unicode numpy dtype (strings up to 256 Ki "
     "characters), got 'object'"),
    ({"extras": {"k": {"dtype": "nonsense", "shape": [2], "data": [1, 2]}}},
     "f.json: key 'extras'['k']: key 'dtype': expected a numeric or unicode numpy dtype (strings up to 256 Ki "
     "characters), got 'nonsense'"),
    ({"extras": {"k": {"dtype": "<U2000000", "shape": [2], "data": ["a", "b"]}}},
     "f.json: key 'extras'['k']: key 'dtype': expected a numeric or unicode numpy dtype (strings up to 256 Ki "
     "characters), got '<U2000000'"),
    ({"extras": {"k": {"dtype": "float64", "shape": [3], "data": [1, 2]}}},
     "f.json: key 'extras'['k']: data does not match dtype float64 and shape [3] (cannot reshape array of size 2 "
     "into shape (3,))"),
    ({"extras": {"k": {"dtype": "float64", "shape": [3], "data": [1, 2, 3]}}},
     "f.json: extras['k']: expected first dimension 2, got shape (3,)"),
])
def test_json_errors_name_the_file_and_key(changes, message):
    assert _message(lambda: from_json_dict(_doc(**changes), "f.json")) == message


def test_json_errors_outside_the_keys():
    assert _message(lambda: from_json_dict([1, 2], "f.json")) == (
        "f.json: expected a JSON object with \"format\": \"posekit-trajectory\", got 'list'")
    assert _message(lambda: from_json_dict(_doc(timestamps=[0.0], quat_wxyz=[[1.0, 0, 0, 0]],
                                                position=[[0.0, 0, 0]], names=["a", "b"]), "f.json")) == (
        "f.json: names: expected 1 names, got 2")
    assert _message(lambda: from_json_dict(_doc(quat_wxyz=[[1.0, 0, 0, 0], [0.0, 0, 0, 0]]), "f.json")).startswith(
        "f.json: key 'quat_wxyz'[1]: ")
    assert _message(lambda: from_json_dict(_doc(timestamps=[0.5, 0.0]), "f.json")).startswith(
        "f.json: key 'timestamps'[1]: ")
    assert _message(lambda: parse_json('{"format": \n "posekit-trajectory",, }', "f.json")).startswith(
        "f.json:2: invalid JSON at column ")
    empty = _doc(timestamps=[], quat_wxyz=np.zeros((0, 4)).tolist(), position=np.zeros((0, 3)).tolist())
    # an empty list has shape (0,), not (0, 4): an empty file fails on its shape
    assert _message(lambda: from_json_dict(empty, "f.json")) == (
        "f.json: key 'quat_wxyz': expected shape (N, 4), got (0,)")
    no_frame = _doc()
    del no_frame["frame"]
    assert len(from_json_dict(no_frame)) == 2  # "frame" may be left out (it is the only one)


def test_json_repeated_stamps_follow_the_policy():
    d = _doc(timestamps=[0.0, 0.0])
    assert len(from_json_dict(d, duplicates="first")) == 1
    np.testing.assert_array_equal(from_json_dict(d, duplicates="last").positions, [[1.0, 2.0, 3.0]])
    with pytest.raises(Exception, match=r"f.json: key 'timestamps'\[1\]"):
        from_json_dict(d, "f.json", duplicates="error")
    unordered = _doc(timestamps=[0.5, 0.0])
    np.testing.assert_array_equal(from_json_dict(unordered, sort=True).timestamps, [0.0, 0.5])


# ---------------------------------------------------------------- describe (posekit info)
def test_describe_a_tum_file_by_hand(tmp_path):
    # four poses 0.5 s apart, centres on a 3-4-5 path, turning 10° then 20° then 30° about z; one repeated stamp
    # and two rows out of order, all counted
    lines = []
    for t, x, y, deg in [(0.0, 0, 0, 0), (0.5, 3, 4, 10), (0.5, 9, 9, 99), (1.5, 3, 4, 60), (1.0, 3, 8, 30)]:
        qw, qz = math.cos(math.radians(deg) / 2), math.sin(math.radians(deg) / 2)
        lines.append(f"{t} {x} {y} 0 0 0 {qz} {qw}")
    path = tmp_path / "walk.tum"
    path.write_text("\n".join(lines) + "\n")
    info = describe(path)
    assert info.format == "tum" and info.path == str(path) and info.topic is None and info.topics == []
    assert info.frames == 4 and info.repeated_stamps == 1
    assert info.unordered_stamps == 2  # the rows at 1.5 s and 1.0 s trade places when sorted
    assert info.duration_s == 1.5 and info.rate_hz == 2.0  # (4 − 1) / 1.5
    assert info.path_length_m == pytest.approx(5.0 + 4.0 + 4.0, abs=1e-12)
    assert info.total_rotation_deg == pytest.approx(60.0, abs=1e-9)
    assert info.has_times is True and info.has_covariance is False
    d = info.to_dict()
    assert d["frames"] == 4 and set(d) >= {"path", "format", "rate_hz", "topics"}


def test_describe_kitti_without_times_and_json_with_covariance(tmp_path):
    kitti = tmp_path / "poses.txt"
    rows = []
    for x in (0.0, 1.0, 3.0):
        rows.append(f"1 0 0 {x} 0 1 0 0 0 0 1 0")
    kitti.write_text("\n".join(rows) + "\n")
    info = describe(kitti, "kitti")
    assert info.frames == 3 and info.has_times is False and info.rate_hz is None
    assert info.path_length_m == 3.0 and info.total_rotation_deg == 0.0
    tr = Trajectory.from_arrays([0.0, 2.0], _z([0.0, 90.0]), np.zeros((2, 3)), covariance=np.tile(np.eye(6), (2, 1, 1)))
    js = tmp_path / "t.json"
    write_trajectory(js, tr)
    info = describe(js)
    assert info.format == "json" and info.has_covariance is True and info.rate_hz == 0.5
    assert info.total_rotation_deg == pytest.approx(90.0, abs=1e-12)
    one = tmp_path / "one.tum"
    one.write_text("3.0 0 0 0 0 0 0 1\n")
    single = describe(one)
    assert single.frames == 1 and single.duration_s == 0.0 and single.rate_hz is None
    assert single.path_length_m == 0.0 and single.total_rotation_deg == 0.0
    back = read_trajectory(js)
    assert Q.angle_between(back.quats, tr.quats).max() == 0.0

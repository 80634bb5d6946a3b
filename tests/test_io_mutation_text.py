"""posekit.io's text-format edges that the second mutation run found untested (the survivors outside the bag
reader): ``describe``'s figures and its per-topic entries, the line scan and the numeric parse of
``posekit.io._common``, posekit JSON's defaults, shapes, dtypes and exact text, the registry's 64 KiB head, its
messages and the hooks a plug-in format gets (``claims``, ``sniff``, the reader's options), and the COLMAP image
names printed from the timestamps.

Every expected value is written out by hand (a known answer, an exact text or message), or is an invariance
(a write -> read round trip)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from contract_helpers import error_message as _message
from test_io_contract import _doc
from test_io_ros import _store as _ros_store
from test_io_ros import make_msg, write_bag_rosbags

from posekit.io import _common as C
from posekit.io import colmap as CM
from posekit.io import registry as R
from posekit.io.info import describe
from posekit.io.posekit_json import format_json, from_json_dict, parse_json, read_json, to_json_dict
from posekit.io.tum import parse_tum
from posekit.pose import Pose
from posekit.sync import Duplicates, DuplicateTimestampsWarning, StampReport
from posekit.trajectory import Trajectory

_TUM = "timestamp tx ty tz qx qy qz qw"
_KNOWN = "tum, kitti, euroc, colmap, json, rosbag, nerfstudio, camera-path, gltf"


# ============================================================================================ describe
def test_describe_honours_the_format_given_and_counts_two_frames(tmp_path):
    # TUM lines in a .csv file (the suffix says EuRoC): two poses 0.5 s apart, centres 5 m apart (3-4-5)
    path = tmp_path / "two.csv"
    path.write_text("10.0 0 0 0 0 0 0 1\n10.5 3 4 0 0 0 0 1\n")
    info = describe(path, "tum")
    assert info.format == "tum" and info.frames == 2
    assert info.duration_s == 0.5 and info.rate_hz == 2.0  # (2 − 1) / 0.5
    assert info.path_length_m == 5.0 and info.total_rotation_deg == 0.0


def _two_topic_bag(path):
    """A ROS 2 bag with PoseStamped topics ``/a`` (stamps 1, 2, 3 s) and ``/b`` (3, 1, 1 s: one repeat, out of
    order), written with rosbags."""
    T = _ros_store(False).types
    ps = "geometry_msgs/msg/PoseStamped"
    ident, half = (0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 1.0, 0.0)  # xyzw: identity, 180° about z
    a = [make_msg(T, ps, s * 10**9, xyz, q) for s, xyz, q in
         [(1, (0, 0, 0), ident), (2, (3, 4, 0), ident), (3, (3, 4, 12), half)]]
    b = [make_msg(T, ps, s * 10**9, xyz, ident) for s, xyz in [(3, (0, 0, 5)), (1, (0, 0, 0)), (1, (9, 9, 9))]]
    return write_bag_rosbags(path, {"/a": (ps, a), "/b": (ps, b)}, "sqlite3")


def test_describe_a_bag_of_two_topics_gives_each_topic_its_figures(tmp_path):
    # the folder's name is a COLMAP model file's: only the format given says it is a bag, for each topic too
    bag = _two_topic_bag(tmp_path / "frames.bin")
    assert R.detect_format(bag) == "colmap"
    info = describe(bag, "rosbag")
    assert info.path == str(bag) and info.format == "rosbag" and info.topic is None
    assert info.frames is None and info.duration_s is None and info.repeated_stamps is None
    ps = "geometry_msgs/msg/PoseStamped"
    assert info.topics == [
        {"name": "/a", "type": ps, "count": 3, "frames": 3, "duration_s": 2.0, "rate_hz": 1.0,
         "path_length_m": 17.0, "total_rotation_deg": 180.0, "repeated_stamps": 0, "unordered_stamps": 0,
         "has_times": True, "has_covariance": False},
        # sorted 1, 1, 3 s: the three rows all move, the second 1 s is dropped (its centre too)
        {"name": "/b", "type": ps, "count": 3, "frames": 2, "duration_s": 2.0, "rate_hz": 0.5,
         "path_length_m": 5.0, "total_rotation_deg": 0.0, "repeated_stamps": 1, "unordered_stamps": 3,
         "has_times": True, "has_covariance": False},
    ]
    one = describe(bag, "rosbag", topic="/b")
    assert one.topic == "/b" and one.path == str(bag) and one.format == "rosbag"
    assert (one.frames, one.repeated_stamps, one.unordered_stamps, one.path_length_m) == (2, 1, 3, 5.0)
    assert one.topics == [{"name": "/a", "type": ps, "count": 3}, {"name": "/b", "type": ps, "count": 3}]


def test_describe_asks_a_plug_in_reader_for_the_first_and_sorted_and_sums_its_reports(tmp_path, monkeypatch):
    seen = {}

    def read_pieces(path, **options):  # a reader that builds its trajectory from two pieces, each reported
        seen.update(options)
        for dropped, first, moved in ((2, 3, 1), (3, 9, 4)):
            report = StampReport(str(path), Duplicates.FIRST, dropped, f"{path}:{first}", moved)
            warnings.warn(DuplicateTimestampsWarning(report), stacklevel=2)
        return Trajectory(np.array([0.0, 1.0]), Pose(np.tile([1.0, 0, 0, 0], (2, 1)), np.zeros((2, 3))))

    monkeypatch.setitem(R.FORMATS, "pieces", R.Format(name="pieces", description="two pieces", reader=read_pieces))
    info = describe(tmp_path / "x.pieces", "pieces")
    assert seen == {"duplicates": "first", "sort": True}
    assert info.repeated_stamps == 5 and info.unordered_stamps == 5 and info.frames == 2


def test_describe_passes_on_the_readers_other_warnings(tmp_path, monkeypatch):
    def read_warning(path, **options):  # counted: the stamps report; passed on: anything else
        report = StampReport(str(path), Duplicates.FIRST, 1, f"{path}:2", 0)
        warnings.warn(DuplicateTimestampsWarning(report), stacklevel=2)
        warnings.warn(f"{path}: 2 of 3 messages have no covariance; read without covariance", UserWarning,
                      stacklevel=2)
        return Trajectory(np.array([0.0, 1.0]), Pose(np.tile([1.0, 0, 0, 0], (2, 1)), np.zeros((2, 3))))

    monkeypatch.setitem(R.FORMATS, "warns", R.Format(name="warns", description="warns", reader=read_warning))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        info = describe(tmp_path / "x.warns", "warns")
    assert info.repeated_stamps == 1
    assert [(w.category, str(w.message)) for w in caught] == [
        (UserWarning, f"{tmp_path / 'x.warns'}: 2 of 3 messages have no covariance; read without covariance")]


# ============================================================================================ _common
def test_data_line_arrays_skips_indented_comments_and_blank_lines_with_spaces():
    numbers, texts = C.data_line_arrays("1 2\n  # indented comment\n \n\t\n3 4\n")
    assert numbers.dtype == np.int64 and numbers.tolist() == [1, 5]
    assert texts == ["1 2", "3 4"]
    assert R.sniff_text("  # indented comment\n1 0 0 0 0 0 0 1\n") == "tum"


def test_tum_errors_after_a_comment_name_the_line_as_an_integer():
    msg = _message(lambda: parse_tum("# header\n1 2 3\n", "f.txt"))
    assert msg == f"f.txt:2: expected 8 values ({_TUM}), got 3"
    msg = _message(lambda: parse_tum("# header\n\n1 0 0 0 0 0 0 x\n", "f.txt"))
    assert msg == f"f.txt:3: 'x' is not a number (expected {_TUM})"


def test_a_trailing_comment_on_a_data_line_is_not_a_comment():
    msg = _message(lambda: parse_tum("1 0 0 0 0 0 0 1 # note\n", "f.txt"))
    assert msg == f"f.txt:1: expected 8 values ({_TUM}), got 10"


def test_parse_numeric_texts_empty_separator_and_mismatched_numbers():
    empty = C.parse_numeric_texts(np.zeros(0, np.int64), [], "f", 3, "a b c")
    assert empty.shape == (0, 3) and empty.dtype == np.float64
    # the slow pass splits on the separator too
    msg = _message(lambda: C.parse_numeric_texts(np.array([4, 6]), ["1,2,3", "4,x,6"], "f", 3, "a,b,c", sep=","))
    assert msg == "f:6: 'x' is not a number (expected a,b,c)"
    np.testing.assert_array_equal(C.parse_numeric_texts(np.array([1]), ["1,2,3"], "f", 3, "a,b,c", sep=","),
                                  [[1.0, 2.0, 3.0]])
    # with a separator, a row of three numbers apart by spaces is one field, not three
    assert _message(lambda: C.parse_numeric_texts(np.array([2]), ["1 2 3"], "f", 3, "a,b,c", sep=",")) == \
        "f:2: expected 3 values (a,b,c), got 1"
    # one line number for two texts is a caller's mistake, not a table to number short
    with pytest.raises(ValueError, match="zip"):
        C.parse_numeric_texts(np.array([1]), ["1 2", "3 x"], "f", 2, "a b")


def test_format_rows_joins_its_chunks_without_a_separator(monkeypatch):
    monkeypatch.setattr(C, "ROWS_PER_CHUNK", 2)
    assert C.format_rows(np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]), ["%.1f", "%.2f"]) == \
        "1.0 2.00\n3.0 4.00\n5.0 6.00\n"


# ============================================================================================ posekit JSON
def test_json_defaults_name_the_input_in_messages():
    assert _message(lambda: from_json_dict([])) == \
        "<json>: expected a JSON object with \"format\": \"posekit-trajectory\", got 'list'"
    assert _message(lambda: parse_json('{"format": "x"}')) == \
        "<string>: expected a JSON object with \"format\": \"posekit-trajectory\", got 'x'"


def test_json_without_poses_and_a_covariance_of_the_wrong_shape():
    empty = _doc(timestamps=[], quat_wxyz=np.zeros((0, 4)), position=np.zeros((0, 3)))
    assert _message(lambda: from_json_dict(empty, "f.json")) == "f.json: no poses found"
    bad = _doc(covariance=np.zeros((2, 6)).tolist())
    assert _message(lambda: from_json_dict(bad, "f.json")) == \
        "f.json: key 'covariance': expected shape (N, 6, 6), got (2, 6)"


def test_json_repeated_stamp_warning_names_the_file():
    with pytest.warns(DuplicateTimestampsWarning) as rec:
        tr = from_json_dict(_doc(timestamps=[0.5, 0.5]), "f.json")
    assert len(tr) == 1
    assert [str(w.message) for w in rec] == [
        "f.json: 1 line(s) repeat an earlier timestamp (first at f.json: key 'timestamps'[1]); kept the first of "
        "each repeated stamp (duplicates='first')"]


def test_parse_and_read_json_pass_sort_on_and_do_not_sort_by_default(tmp_path):
    text = format_json(Trajectory.from_arrays([0.0, 0.5], np.tile([1.0, 0, 0, 0], (2, 1)), np.zeros((2, 3))))
    text = text.replace("[0.0,0.5]", "[0.5,0.0]")  # the stamps swapped
    assert _message(lambda: parse_json(text, "f.json")) == (
        "f.json: key 'timestamps'[1]: decreasing timestamp 0.0 (previous 0.5 at f.json: key 'timestamps'[0]); "
        "timestamps must not decrease (sort them with --sort, or sort=True)")
    with pytest.warns(DuplicateTimestampsWarning):
        assert parse_json(text, "f.json", sort=True).timestamps.tolist() == [0.0, 0.5]
    path = tmp_path / "u.json"
    path.write_text(text)
    with pytest.warns(DuplicateTimestampsWarning):
        assert read_json(path, sort=True).timestamps.tolist() == [0.0, 0.5]


def _extra_doc(dtype, shape, data):
    return _doc(extras={"e": {"dtype": dtype, "shape": shape, "data": data}})


def test_json_extras_shape_with_a_zero_and_the_string_size_limit():
    assert from_json_dict(_extra_doc("float64", [2, 0], [[], []])).extras["e"].shape == (2, 0)
    # 262144 characters of 4 bytes: exactly 1 MiB per string is allowed, one character more is not
    at_limit = from_json_dict(_extra_doc("<U262144", [2], ["a", "b"])).extras["e"]
    assert at_limit.dtype == np.dtype("<U262144") and at_limit.tolist() == ["a", "b"]
    assert _message(lambda: from_json_dict(_extra_doc("<U262145", [2], ["a", "b"]), "f.json")) == (
        "f.json: key 'extras'['e']: key 'dtype': expected a numeric or unicode numpy dtype (strings up to 256 Ki "
        "characters), got '<U262145'")


def test_json_extras_keep_their_dtype_through_a_round_trip():
    ex = {"f": np.array([0.5, 0.25], np.float32), "i": np.array([3, 4], np.int16)}
    tr = Trajectory.from_arrays([0.0, 1.0], np.tile([1.0, 0, 0, 0], (2, 1)), np.zeros((2, 3)), extras=ex)
    for back in (parse_json(format_json(tr)), from_json_dict(to_json_dict(tr))):
        for k, v in ex.items():
            assert back.extras[k].dtype == v.dtype and back.extras[k].tolist() == v.tolist()


def test_format_json_writes_float32_extras_as_their_shortest_float32_text():
    # float32(0.1) is 0.100000001490116...: "0.1" is the shortest text that reads back to it
    tr = Trajectory.from_arrays([0.5], [[1.0, 0, 0, 0]], [[1.0, 2.0, 3.0]], extras={"e": np.array([0.1], np.float32)})
    assert format_json(tr) == (
        '{"format":"posekit-trajectory","version":1,"frame":"world_from_cam","timestamps":[0.5],'
        '"quat_wxyz":[[1.0,0.0,0.0,0.0]],"position":[[1.0,2.0,3.0]],"covariance":null,"names":null,'
        '"extras":{"e":{"dtype":"float32","shape":[1],"data":[0.1]}}}\n')
    assert parse_json(format_json(tr)).extras["e"].tolist() == tr.extras["e"].tolist()


# ============================================================================================ registry
def test_detection_reads_the_first_64_kib_only(tmp_path):
    path = tmp_path / "big.dat"
    path.write_text("#" + "x" * 65534 + "\n" + "5,1,2,3,1,0,0,0\n")  # the comment line is 65536 bytes
    assert _message(lambda: R.detect_format(path)) == \
        f"{path}: no data lines; cannot tell the format (pass a format: {_KNOWN})"
    path.write_text("#" + "x" * 65532 + "\n" + "5,1,2,3,1,0,0,0\n")  # two bytes shorter: the head ends at a ","
    assert R.detect_format(path) == "euroc"


def test_head_errors_name_the_path(tmp_path):
    assert _message(lambda: R._head(tmp_path / "none")) == f"{tmp_path / 'none'}: no such file"
    assert _message(lambda: R._head(tmp_path)) == \
        f"{tmp_path}: cannot be read ([Errno 21] Is a directory: '{tmp_path}')"


def test_parse_trajectory_names_stdin_by_default():
    assert _message(lambda: R.parse_trajectory("1 2 3\n")) == (
        "<stdin>:1: cannot tell the format: 3 values on the first data line (8 = tum, 12 = kitti); pass a format: "
        f"{_KNOWN}")


def test_a_plug_in_claims_hook_is_told_whether_the_path_is_for_writing(tmp_path, monkeypatch):
    fmt = R.Format(name="outonly", description="d", reader="x:y", claims=lambda p, for_writing: for_writing)
    monkeypatch.setitem(R.FORMATS, "outonly", fmt)
    assert R.detect_format(tmp_path / "a.tum", for_writing=True) == "outonly"
    assert R.detect_format(tmp_path / "a.tum") == "tum"


def test_a_plug_in_sniff_gets_an_empty_first_line_when_there_are_no_data_lines(monkeypatch):
    seen = []

    def sniff(first, head):
        seen.append((first, head))
        return True

    monkeypatch.setitem(R.FORMATS, "spy", R.Format(name="spy", description="d", reader="x:y", sniff=sniff))
    assert R.sniff_text("\n# only a comment\n") == "spy"
    assert seen == [("", "# only a comment\n")]


# ============================================================================================ COLMAP
def test_colmap_names_from_timestamps_under_2_ns_apart_are_fine_when_they_print_apart():
    t = np.array([1.0, 1.0 + 1.75e-9])  # 1.75 ns apart: the nine decimals still tell them apart
    tr = Trajectory(t, Pose(np.tile([1.0, 0, 0, 0], (2, 1)), np.zeros((2, 3))))
    assert CM._names_for(tr) == ["0000000001.000000000.png", "0000000001.000000002.png"]


def test_colmap_refuses_a_carriage_return_inside_a_name(tmp_path):
    """A carriage return inside a name (not at an end, where stripping would show it) would split the name's
    images.txt line for readers that take \\r as a line break: refused like \\n."""
    from posekit.io import colmap as CM

    traj = Trajectory(np.array([0.0, 1.0]), Pose(np.tile([1.0, 0, 0, 0], (2, 1)), np.zeros((2, 3))),
                      names=["a.png", "b\rc.png"])
    msg = _message(lambda: CM.write_colmap(tmp_path / "m", traj))
    assert msg == ("trajectory.names: a COLMAP image name cannot start or end with whitespace or hold a line break "
                   "(frame 1: 'b\\rc.png')")
    assert not (tmp_path / "m").exists()

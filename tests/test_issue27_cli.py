"""Issue 27, the command line's part: never invent data (KITTI times, a COLMAP camera), never keep the last of a
repeated option, and say things in the command line's words (options with dashes, one warning line, cut lists,
unmatched poses, REF optional for one bag, which file was the reference).

Real files from tests/data (see tests/data/README.md): the TUM RGB-D freiburg1_xyz pair, its KITTI export with
KITTI's times.txt, and the same pair in a ROS 1 bag and an MCAP bag folder; evo 1.38.1's figures for them are in
tests/data/evo_reference.json (scripts/evo_reference.py). Synthetic inputs use numpy default_rng with the seed
named in each test.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run_main
from test_io_ros import make_msg, write_bag_rosbags

from posekit import quat as Q
from posekit.io import read_trajectory, write_trajectory
from posekit.pose import Pose
from posekit.trajectory import Trajectory

DATA = Path(__file__).resolve().parent / "data"
GT, EST = DATA / "freiburg1_xyz-groundtruth.txt", DATA / "freiburg1_xyz-rgbdslam.txt"
GT_K, EST_K = DATA / "freiburg1_xyz-groundtruth.kitti.txt", DATA / "freiburg1_xyz-rgbdslam.kitti.txt"
TIMES = DATA / "freiburg1_xyz-kitti-times.txt"
BAG1, MCAP = DATA / "freiburg1_xyz.bag", DATA / "freiburg1_xyz_mcap"
EVO = json.loads((DATA / "evo_reference.json").read_text(encoding="utf-8"))

CAMERA_YAML = """%YAML:1.0
---
image_width: 640
image_height: 480
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 517.3, 0., 318.6, 0., 516.5, 255.3, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0.2624, -0.9531, -0.0054, 0.0026, 0. ]
"""


def _kitti_copy(tmp_path: Path, src: Path = EST_K, name: str = "poses.txt") -> Path:
    """A KITTI file alone in a folder (no times.txt beside it: no times)."""
    dst = tmp_path / name
    shutil.copyfile(src, dst)
    return dst


def _one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def _traj(seed: int, n: int = 40, rate: float = 10.0, t0: float = 0.0) -> Trajectory:
    rng = np.random.default_rng(seed)
    t = t0 + np.arange(n) / rate
    q = Q.from_rotvec(np.column_stack([np.sin(t), 0.3 * t, 0.1 * t]) + rng.normal(scale=0.01, size=(n, 3)))
    c = np.column_stack([np.cos(t), np.sin(t), 0.1 * t]) + rng.normal(scale=0.01, size=(n, 3))
    return Trajectory(t, Pose(q, c))


# ---------------------------------------------------------------------------------------------- KITTI times
@pytest.mark.parametrize("argv, flag", [
    (["smooth", "{k}", "-o", "{out}/s.kitti", "--fps", "30", "-q"], "--times"),
    (["interpolate", "{k}", "-o", "{out}/i.tum", "--fps", "10", "-q"], "--kitti-times"),
    (["average", "{k}", "{k2}", "-o", "{out}/a.tum", "-q"], "--kitti-times"),  # its --times: common times
    (["convert", "{k}", "{out}/c.tum"], "--times"),
    (["eval", "{k}", str(GT)], "--times"),
])
def test_kitti_without_times_is_refused_by_time_based_commands(tmp_path, capsys, argv, flag):
    k = _kitti_copy(tmp_path)
    k2 = _kitti_copy(tmp_path, GT_K, "gt_poses.txt")
    out = tmp_path / "out"
    out.mkdir()
    args = [a.format(k=k, k2=k2, out=out) for a in argv]
    code, _, err = run_main(args, capsys)
    line = _one_error_line(err)
    assert code == 2 and "KITTI poses without times" in line, err
    assert f"{flag} FILE" in line and "--fps-in RATE" in line, line
    assert list(out.iterdir()) == []  # nothing written


def test_kitti_with_fps_in_or_times_works_and_kitti_to_kitti_needs_none(tmp_path, capsys):
    k = _kitti_copy(tmp_path)
    # KITTI -> KITTI: no times needed, none invented (no sidecar times file)
    code, _, err = run_main(["convert", str(k), str(tmp_path / "copy.kitti"), "-q"], capsys)
    assert code == 0, err
    assert not (tmp_path / "copy.times.txt").exists()
    # --fps-in: frame i at i / RATE seconds; smoothing at --fps 30 then keeps the frame count (not 30x it)
    code, _, err = run_main(["smooth", str(k), "-o", str(tmp_path / "s.tum"), "--fps-in", "30", "--fps", "30", "-q"],
                            capsys)
    assert code == 0, err
    s = read_trajectory(tmp_path / "s.tum")
    assert len(s) == 785 and s.timestamps[-1] == pytest.approx(784 / 30)
    # --times: KITTI's times.txt
    code, _, err = run_main(["convert", str(k), str(tmp_path / "t.tum"), "--times", str(TIMES), "-q"], capsys)
    assert code == 0, err
    want = np.loadtxt(TIMES)
    np.testing.assert_allclose(read_trajectory(tmp_path / "t.tum").timestamps, want, atol=1e-9)
    # both at once: one way only
    code, _, err = run_main(["convert", str(k), str(tmp_path / "u.tum"), "--times", str(TIMES), "--fps-in", "30"],
                            capsys)
    assert code == 2 and "--times and --fps-in" in _one_error_line(err)
    code, _, err = run_main(["smooth", str(k), "-o", str(tmp_path / "v.tum"), "--fps-in", "0"], capsys)
    assert code == 2 and "--fps-in: expected a positive frame rate" in _one_error_line(err)


def test_info_on_kitti_without_times_reports_frames_but_no_duration(tmp_path, capsys):
    k = _kitti_copy(tmp_path)
    code, out, err = run_main(["info", str(k)], capsys)
    assert code == 0, err
    assert "frames 785" in out and "no times" in out and "duration 784" not in out and "rate -" not in out
    code, out, _ = run_main(["info", str(k), "--json"], capsys)
    d = json.loads(out)
    assert d["frames"] == 785 and d["duration_s"] is None and d["rate_hz"] is None and d["has_times"] is False
    code, out, _ = run_main(["info", str(k), "--json", "--fps-in", "30"], capsys)
    d = json.loads(out)
    assert d["duration_s"] == pytest.approx(784 / 30) and d["rate_hz"] == pytest.approx(30.0) and d["has_times"]


def test_eval_of_two_kitti_files_without_times_is_frame_by_frame(tmp_path, capsys):
    est, ref = _kitti_copy(tmp_path), _kitti_copy(tmp_path, GT_K, "gt_poses.txt")
    code, out, err = run_main(["eval", str(est), str(ref), "--json"], capsys)
    assert code == 0, err
    d = json.loads(out)
    assert d["matched_by"] == "frame index" and d["pairs"] == 785
    evo = EVO["pairs"]["kitti"]
    assert d["ape"]["trans_m"]["rmse"] == pytest.approx(evo["ape"]["none"]["trans"]["rmse"], rel=1e-6)
    # a different number of poses cannot be paired frame by frame
    short = tmp_path / "short.txt"
    short.write_text("".join(est.read_text().splitlines(keepends=True)[:700]))
    code, _, err = run_main(["eval", str(short), str(ref)], capsys)
    line = _one_error_line(err)
    assert code == 2 and "700" in line and "785" in line and "--fps-in" in line


def test_batch_refuses_kitti_without_times_naming_both_options(tmp_path, capsys):
    runs = tmp_path / "runs"
    runs.mkdir()
    _kitti_copy(runs, EST_K, "a.kitti")
    _kitti_copy(runs, GT_K, "b.kitti")
    code, _, err = run_main(["smooth", str(runs), "-o", str(tmp_path / "sm"), "-j", "1", "-q"], capsys)
    assert code == 1
    failed = [ln for ln in err.splitlines() if "failed:" in ln]
    assert len(failed) == 2 and all("--times FILE" in ln and "--fps-in RATE" in ln for ln in failed), err
    assert all("fps_in=" not in ln and "kitti_times=" not in ln for ln in failed), err
    code, _, err = run_main(["smooth", str(runs), "-o", str(tmp_path / "sm2"), "-j", "1", "-q", "--fps-in", "30"],
                            capsys)
    assert code == 0, err
    assert len(read_trajectory(tmp_path / "sm2" / "a.kitti")) == 785


# ---------------------------------------------------------------------------------------------- the workflow
def test_workflow_kitti_with_times_evaluated_end_to_end_as_evo(tmp_path, capsys):
    """KITTI estimate and reference with KITTI's times.txt: eval as evo 1.38.1 computes it, and the JSON says
    which file was the reference and how many estimate poses were matched."""
    evo = EVO["pairs"]["kitti"]
    assert evo["times"] == TIMES.name and evo["est"] == EST_K.name and evo["ref"] == GT_K.name
    for align, key in (("none", "none"), ("se3", "se3")):
        code, out, err = run_main(["eval", str(EST_K), str(GT_K), "--times", str(TIMES), "--align", align, "--json"],
                                  capsys)
        assert code == 0, err
        d = json.loads(out)
        assert d["estimate"] == str(EST_K) and d["reference"] == str(GT_K) and d["matched_by"] == "time"
        assert d["estimate_poses"] == d["reference_poses"] == d["estimate_matched"] == 785
        assert d["estimate_unmatched"] == 0 and d["pairs"] == evo["ape"][key]["trans"]["pairs"]
        for ours, theirs in (("rot_deg", "rot_deg"), ("trans_m", "trans")):
            for stat in ("rmse", "mean", "median", "max"):
                assert d["ape"][ours][stat] == pytest.approx(evo["ape"][key][theirs][stat], rel=1e-6, abs=1e-9)
                assert d["rpe"][ours][stat] == pytest.approx(evo["rpe"][theirs][stat], rel=1e-6, abs=1e-9)


# ---------------------------------------------------------------------------------------------- COLMAP camera
def test_colmap_output_needs_a_camera(tmp_path, capsys):
    out = tmp_path / "model"
    code, _, err = run_main(["convert", str(EST), str(out) + "/"], capsys)
    line = _one_error_line(err)
    assert code == 2 and "needs the camera" in line and "--camera FILE" in line
    assert not out.exists()
    (tmp_path / "cam.yaml").write_text(CAMERA_YAML)
    code, _, err = run_main(["convert", str(EST), str(out) + "/", "--camera", str(tmp_path / "cam.yaml"), "-q"], capsys)
    assert code == 0, err
    cams = [ln.split() for ln in (out / "cameras.txt").read_text().splitlines() if ln and not ln.startswith("#")]
    assert len(cams) == 1 and cams[0][1:4] == ["OPENCV", "640", "480"]
    params = np.array(cams[0][4:], dtype=float)
    np.testing.assert_allclose(params, [517.3, 516.5, 319.1, 255.8, 0.2624, -0.9531, -0.0054, 0.0026])  # cx + 0.5
    back = read_trajectory(out)
    assert back.names[:2] == ["frame_000000.png", "frame_000001.png"]
    np.testing.assert_allclose(back.timestamps, read_trajectory(EST).timestamps, atol=1e-9)  # times kept beside


def test_colmap_to_colmap_keeps_each_images_camera(tmp_path, capsys):
    import pycolmap

    from posekit.io.colmap import ColmapCamera, read_cameras

    src = tmp_path / "src"
    traj = _traj(seed=27, n=6).replace(names=[f"im{i}.png" for i in range(6)])
    a = ColmapCamera("PINHOLE", 320, 240, (300.0, 301.0, 160.0, 120.0))
    b = ColmapCamera("SIMPLE_RADIAL", 640, 480, (500.0, 320.0, 240.0, 0.01))
    write_trajectory(src, traj, format="colmap", camera={n: (a if i % 2 else b) for i, n in enumerate(traj.names)})
    code, _, err = run_main(["smooth", str(src), "-o", str(tmp_path / "dst") + "/", "-q"], capsys)
    assert code == 0, err
    cams, by_name = read_cameras(tmp_path / "dst")
    assert {n: cams[i] for n, i in by_name.items()} == {n: (a if i % 2 else b) for i, n in enumerate(traj.names)}
    assert len(pycolmap.Reconstruction(str(tmp_path / "dst")).cameras) == 2
    # resampled frames have no image names: refused without --camera
    code, _, err = run_main(["smooth", str(src), "-o", str(tmp_path / "re") + "/", "--fps", "20", "-q"], capsys)
    line = _one_error_line(err)
    assert code == 2 and "no image names" in line and "--camera" in line


def test_estimate_to_colmap_takes_the_scene_camera(tmp_path, capsys):
    scene = tmp_path / "scene"
    spec = Path(__file__).resolve().parents[1] / "synthetic_data" / "charuco_default.json"
    code, _, err = run_main(["synth", str(spec), "-o", str(scene), "--frames", "3", "--size", "320x240", "-q"], capsys)
    assert code == 0, err
    code, _, err = run_main(["estimate", str(scene), "-o", str(tmp_path / "m") + "/", "-q"], capsys)
    assert code == 0, err
    sj = json.loads((scene / "scene.json").read_text())["camera"]
    cam = [ln.split() for ln in (tmp_path / "m" / "cameras.txt").read_text().splitlines() if ln[:1] != "#"]
    assert cam[0][1:4] == ["PINHOLE", str(sj["width"]), str(sj["height"])]
    np.testing.assert_allclose(np.array(cam[0][4:], float), [sj["fx"], sj["fy"], sj["cx"] + 0.5, sj["cy"] + 0.5])
    assert read_trajectory(tmp_path / "m").names[0] == "images/000000.png"


def test_camera_file_without_image_size_is_refused(tmp_path, capsys):
    (tmp_path / "cam.yaml").write_text("\n".join(ln for ln in CAMERA_YAML.splitlines() if "image_" not in ln) + "\n")
    code, _, err = run_main(["convert", str(EST), str(tmp_path / "m") + "/", "--camera", str(tmp_path / "cam.yaml")],
                            capsys)
    line = _one_error_line(err)
    assert code == 2 and "image_width" in line and "--camera" in line


# ---------------------------------------------------------------------------------------------- repeated options
@pytest.mark.parametrize("argv, flag", [
    (["smooth", str(BAG1), "-o", "{tmp}/a.tum", "--topic", "/rgbdslam", "--topic", "/groundtruth"], "--topic"),
    (["info", str(BAG1), "--topic=/rgbdslam", "--topic", "/groundtruth"], "--topic"),
    (["eval", str(EST), str(GT), "--align", "se3", "--align", "sim3"], "--align"),
    (["convert", str(EST), "-o", "{tmp}/a.tum", "--output", "{tmp}/b.tum"], "-o/--output"),
    (["smooth", str(EST), "-o", "{tmp}/a.tum", "--strength=0.1", "--strength", "0.2"], "--strength"),
])
def test_a_repeated_single_value_option_is_an_error(tmp_path, capsys, argv, flag):
    code, _, err = run_main([a.format(tmp=tmp_path) for a in argv], capsys)
    line = _one_error_line(err)
    assert code == 2 and line.startswith(f"posekit {argv[0]}: error: {flag} given twice"), line
    assert list(tmp_path.iterdir()) == []


def test_repeatable_options_and_flags_still_repeat(tmp_path, capsys):
    # --labels is multiple=True, --sort a flag: repeating them is fine; a value equal to an option name is a value
    write_trajectory(tmp_path / "a.tum", _traj(seed=3))
    code, _, err = run_main(["convert", str(tmp_path / "a.tum"), str(tmp_path / "b.csv"), "--sort", "--sort", "-q"],
                            capsys)
    assert code == 0, err
    code, _, err = run_main(["eval", str(tmp_path / "a.tum"), str(tmp_path / "b.csv"), "--offset", "-0.0",
                             "--offset", "0"], capsys)
    assert code == 2 and "--offset given twice" in err


# ---------------------------------------------------------------------------------------------- messages
def test_errors_name_options_with_dashes(tmp_path, capsys):
    code, _, err = run_main(["smooth", str(BAG1), "-o", str(tmp_path / "a.tum")], capsys)
    line = _one_error_line(err)
    assert code == 2 and "choose one with --topic" in line and "topic=" not in line
    write_trajectory(tmp_path / "k.tum", _traj(seed=5, t0=1.0))
    (tmp_path / "q.txt").write_text("0.5\n1.5\n")
    code, _, err = run_main(["interpolate", str(tmp_path / "k.tum"), "-o", str(tmp_path / "i.tum"), "--times",
                             str(tmp_path / "q.txt")], capsys)
    line = _one_error_line(err)
    assert code == 2 and "pass --extrapolate" in line and "=True" not in line and "query_times" not in line


def test_warnings_print_as_one_posekit_line(tmp_path, capsys):
    # a strength of 20 s on fr1_xyz's hand-held motion removes motion as noise: SmoothWarning, twice
    code, _, err = run_main(["smooth", str(EST), "-o", str(tmp_path / "s.tum"), "--strength", "20", "-q"], capsys)
    assert code == 0
    lines = err.strip().splitlines()
    assert len(lines) == 2 and all(ln.startswith("posekit: warning: smooth: the ") for ln in lines), err
    assert "SmoothWarning" not in err and ".py:" not in err and "warnings.warn" not in err


def test_a_batch_workers_warnings_print_as_posekit_lines(tmp_path, capsys):
    runs = tmp_path / "runs"
    runs.mkdir()
    for name in ("a.tum", "b.tum"):
        shutil.copyfile(EST, runs / name)
    code, _, err = run_main(["smooth", str(runs), "-o", str(tmp_path / "sm"), "--strength", "20", "-j", "2", "-q"],
                            capsys)
    assert code == 0, err
    lines = err.strip().splitlines()
    assert len(lines) == 4 and all(ln.startswith("posekit: warning: smooth: the ") for ln in lines), err
    assert ".py:" not in err and "SmoothWarning" not in err


def test_an_unknown_topics_list_is_cut_with_a_count(tmp_path, capsys):
    from test_io_ros import _store

    rng = np.random.default_rng(2727)
    T = _store(False).types
    topics = {}
    for k in range(40):
        q = Q.to_xyzw(Q.random(2, rng))
        msgs = [make_msg(T, "geometry_msgs/msg/PoseStamped", 10**9 * (i + 1), rng.normal(size=3), q[i])
                for i in range(2)]
        topics[f"/robot_{k:02d}/pose"] = ("geometry_msgs/msg/PoseStamped", msgs)
    bag = write_bag_rosbags(tmp_path / "many", topics)
    code, _, err = run_main(["smooth", str(bag), "-o", str(tmp_path / "a.tum"), "--topic", "/nope"], capsys)
    line = _one_error_line(err)
    assert code == 2 and "no pose topic '/nope'" in line
    assert line.count("(geometry_msgs/msg/PoseStamped, 2 msgs)") == 12 and "... and 28 more" in line
    assert len(line) < 1200


def test_eval_reports_unmatched_poses_and_names_the_reference(capsys):
    code, out, err = run_main(["eval", str(EST), str(GT), "--align", "se3"], capsys)
    assert code == 0, err
    assert "785 of 788 estimate poses matched a reference pose within --max-dt 0.01 s; 3 without one" in out
    code, out, _ = run_main(["eval", str(EST), str(GT), "--json", "--max-dt", "0.002"], capsys)
    d = json.loads(out)
    assert d["estimate"] == str(EST) and d["reference"] == str(GT)
    assert d["estimate_poses"] == 788 and d["reference_poses"] == 3000
    assert d["estimate_matched"] + d["estimate_unmatched"] == 788 and d["estimate_matched"] == d["pairs"] < 785


@pytest.mark.parametrize("bag", [BAG1, MCAP])
def test_eval_of_one_bag_needs_no_ref(bag, capsys):
    topics = ["--est-topic", "/rgbdslam", "--ref-topic", "/groundtruth", "--align", "se3", "--json"]
    code, out, err = run_main(["eval", str(bag), *topics], capsys)
    assert code == 0, err
    one = json.loads(out)
    code, out, _ = run_main(["eval", str(bag), str(bag), *topics], capsys)
    two = json.loads(out)
    assert one["ape"] == two["ape"] and one["rpe"] == two["rpe"]
    assert one["reference"] == one["estimate"] == str(bag)
    assert (one["estimate_topic"], one["reference_topic"]) == ("/rgbdslam", "/groundtruth")
    evo = EVO["pairs"]["ros1_bag" if bag == BAG1 else "ros2_mcap"]
    assert one["ape"]["trans_m"]["rmse"] == pytest.approx(evo["ape"]["se3"]["trans"]["rmse"], rel=1e-6)
    code, _, err = run_main(["eval", str(bag), "--est-topic", "/rgbdslam"], capsys)
    line = _one_error_line(err)
    assert code == 2 and "give REF" in line and "Missing argument" not in line


def test_eval_help_says_the_order_and_evos_reverse(capsys):
    code, out, _ = run_main(["eval", "--help"], capsys)
    text = " ".join(out.split())
    assert code == 0 and "EST first (the estimate), then REF (the reference" in text
    assert "the reverse of evo's `evo_ape tum REF EST`" in text and '"reference": REF' in text


def test_info_topic_prints_that_topic_only_and_ros1_names(capsys):
    code, out, err = run_main(["info", str(BAG1), "--topic", "/rgbdslam"], capsys)
    assert code == 0, err
    assert "frames 788" in out and "/groundtruth" not in out and "3000" not in out
    code, out, _ = run_main(["info", str(BAG1)], capsys)
    assert "geometry_msgs/PoseStamped" in out and "/msg/" not in out
    code, out, _ = run_main(["info", str(BAG1), "--json"], capsys)
    assert {t["type"] for t in json.loads(out)["topics"]} == {"geometry_msgs/PoseStamped"}
    code, out, _ = run_main(["info", str(MCAP), "--json"], capsys)  # ROS 2 keeps its own names
    assert {t["type"] for t in json.loads(out)["topics"]} == {"geometry_msgs/msg/PoseStamped"}


def test_new_options_are_in_help(capsys):
    for cmd in ("smooth", "interpolate", "convert", "average", "eval", "info", "plot"):
        code, out, _ = run_main([cmd, "--help"], capsys)
        assert code == 0 and "--fps-in RATE" in out, cmd
    for cmd in ("smooth", "interpolate", "convert", "average", "estimate"):
        code, out, _ = run_main([cmd, "--help"], capsys)
        assert "--camera FILE" in out, cmd
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    assert re.search(r"`--fps-in RATE`", readme) and "`--camera FILE`" in readme

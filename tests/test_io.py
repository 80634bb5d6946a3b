"""posekit.io: round trips for every format, format detection, and every malformed-input branch."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.io import (
    FORMATS,
    QUAT_NORM_TOL,
    detect_format,
    format_trajectory,
    parse_trajectory,
    read_trajectory,
    write_trajectory,
)
from posekit.io.colmap import timestamps_from_names
from posekit.io.kitti import sidecar_times_path
from posekit.pose import Pose
from posekit.trajectory import Trajectory

# printed precision of each text format: (timestamps s, positions m, rotation rad)
PRECISION = {
    "tum": (1e-9, 1e-9, 1e-11),
    "kitti": (1e-9, 1e-11, 1e-11),
    "euroc": (1e-9, 1e-9, 1e-11),
    "colmap": (1e-9, 1e-9, 1e-11),
    "json": (0.0, 0.0, 1e-15),
    "rosbag": (1e-9, 1e-12, 1e-12),
    "gltf": (1e-6, 1e-6, 1e-6),  # float32 samples, times from 0
}
PATHS = {"tum": "traj.tum", "kitti": "traj.kitti", "euroc": "traj.csv", "colmap": "model", "json": "traj.json",
         "rosbag": "traj.mcap", "gltf": "traj.gltf"}
# formats that write any trajectory (nerfstudio needs a camera, camera-path a fixed frame rate: test_issue29_formats)
ANY_TRAJECTORY = [f for f in FORMATS if f not in ("nerfstudio", "camera-path")]


def random_trajectory(rng: np.random.Generator, n: int = 20, t0: float = 1.5, extras: bool = False) -> Trajectory:
    t = t0 + np.cumsum(rng.uniform(0.01, 0.1, n))
    q = Q.random(n, rng)
    c = rng.normal(scale=3.0, size=(n, 3))
    kw = {}
    if extras:
        a = rng.normal(size=(n, 6, 6))
        kw = {
            "covariance": a @ np.swapaxes(a, 1, 2),
            "names": [f"images/{i:06d}.png" for i in range(n)],
            "extras": {"rms_reprojection_px": rng.random(n), "n_corners": rng.integers(0, 40, n)},
        }
    return Trajectory(t, Pose(q, c), **kw)


def assert_same(a: Trajectory, b: Trajectory, tol: tuple[float, float, float]) -> None:
    assert len(a) == len(b)
    np.testing.assert_allclose(a.timestamps, b.timestamps, rtol=0, atol=tol[0] + 1e-12 * np.abs(a.timestamps).max())
    np.testing.assert_allclose(a.positions, b.positions, rtol=0, atol=tol[1])
    assert Q.angle_between(a.quats, b.quats).max() <= tol[2]


# ---------------------------------------------------------------------------------------------- round trips
@pytest.mark.parametrize("fmt", ANY_TRAJECTORY)
def test_round_trip_every_format_by_extension(tmp_path, fmt):
    rng = np.random.default_rng(1)
    traj = random_trajectory(rng)
    path = tmp_path / PATHS[fmt]
    write_trajectory(path, traj)
    assert detect_format(path) == fmt
    back = read_trajectory(path)
    assert_same(traj, back, PRECISION[fmt])
    # writing what was read gives the same file (stable to the printed precision)
    path2 = tmp_path / ("again_" + PATHS[fmt])
    write_trajectory(path2, back)
    assert_same(back, read_trajectory(path2), PRECISION[fmt])


@pytest.mark.parametrize("fmt", [f for f in ANY_TRAJECTORY if f != "rosbag"])  # a bag's kind is its suffix
def test_round_trip_with_explicit_format_and_odd_extension(tmp_path, fmt):
    rng = np.random.default_rng(2)
    traj = random_trajectory(rng, n=7)
    path = tmp_path / "poses.data"
    write_trajectory(path, traj, format=fmt)
    assert_same(traj, read_trajectory(path, format=fmt), PRECISION[fmt])


def test_json_is_lossless_with_covariance_names_extras(tmp_path):
    rng = np.random.default_rng(3)
    traj = random_trajectory(rng, extras=True)
    path = tmp_path / "t.json"
    write_trajectory(path, traj)
    back = read_trajectory(path)
    np.testing.assert_array_equal(back.timestamps, traj.timestamps)
    np.testing.assert_array_equal(back.positions, traj.positions)
    np.testing.assert_allclose(back.quats, traj.quats, rtol=0, atol=1e-15)  # same sign, as stored
    np.testing.assert_array_equal(back.covariance, traj.covariance)
    assert back.names == traj.names
    assert set(back.extras) == set(traj.extras)
    for k in traj.extras:
        np.testing.assert_array_equal(back.extras[k], traj.extras[k])
        assert back.extras[k].dtype == traj.extras[k].dtype
    d = json.loads(path.read_text())
    assert d["format"] == "posekit-trajectory" and d["version"] == 1


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 30), t0=st.floats(-1e3, 2e9))
def test_tum_and_euroc_text_round_trip_property(seed, n, t0):
    rng = np.random.default_rng(seed)
    traj = random_trajectory(rng, n=n, t0=t0)
    for fmt in ("tum", "euroc", "json"):
        back = parse_trajectory(format_trajectory(traj, fmt), fmt)
        # float64 timestamps near 2e9 s are only good to ~2.4e-7 s; the files print 1 ns
        tol_t = max(1e-9, 4 * np.spacing(np.abs(traj.timestamps).max()))
        assert_same(traj, back, (tol_t, 1e-9, 1e-11))


def test_euroc_nanoseconds_exact_and_header(tmp_path):
    path = tmp_path / "data.csv"
    path.write_text(
        "#timestamp [ns], p_x [m], p_y [m], p_z [m], q_w [], q_x [], q_y [], q_z []\n"
        "1403636579763555584,1,2,3,1,0,0,0\n"
        "1403636579813555456,1,2,3,0,1,0,0\n"
    )
    traj = read_trajectory(path)
    assert traj.timestamps[1] - traj.timestamps[0] == pytest.approx(0.049999872, abs=3e-7)
    np.testing.assert_allclose(traj.quats[1], [0, 1, 0, 0])
    text = format_trajectory(traj, "euroc")
    assert text.splitlines()[0].startswith("#timestamp [ns]")
    assert text.splitlines()[1].split(",")[0].isdigit()


def test_euroc_groundtruth_with_extra_columns_goes_to_extras(tmp_path):
    path = tmp_path / "gt.csv"
    header = "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], v_x,v_y"
    path.write_text(header + "\n" + "10,0,0,0,1,0,0,0,0.5,0.25\n20,1,0,0,1,0,0,0,0.75,0.125\n")
    traj = read_trajectory(path)
    np.testing.assert_allclose(traj.extras["v_x"], [0.5, 0.75])
    np.testing.assert_allclose(traj.extras["v_y"], [0.25, 0.125])
    np.testing.assert_allclose(traj.timestamps, [1e-8, 2e-8])


def test_kitti_timestamps_from_sidecar_times_txt_or_index(tmp_path):
    rng = np.random.default_rng(4)
    traj = random_trajectory(rng, n=5)
    path = tmp_path / "00.txt"
    write_trajectory(path, traj, format="kitti")
    side = sidecar_times_path(path)
    assert side == tmp_path / "00.times.txt" and side.is_file()
    assert detect_format(path) == "kitti"  # .txt with 12 numbers a line
    np.testing.assert_allclose(read_trajectory(path).timestamps, traj.timestamps, atol=1e-9)
    side.unlink()
    np.testing.assert_array_equal(read_trajectory(path).timestamps, np.arange(5.0))
    (tmp_path / "times.txt").write_text("\n".join(f"{v:.6e}" for v in 0.1 * np.arange(1, 6)) + "\n")
    np.testing.assert_allclose(read_trajectory(path).timestamps, 0.1 * np.arange(1, 6))


def test_kitti_index_timestamps_write_no_sidecar(tmp_path):
    rng = np.random.default_rng(5)
    traj = random_trajectory(rng, n=4).replace(timestamps=np.arange(4.0))
    path = tmp_path / "seq.kitti"
    write_trajectory(path, traj)
    assert not sidecar_times_path(path).exists()
    assert len(path.read_text().splitlines()[0].split()) == 12


def test_kitti_rows_are_world_from_cam_row_major(tmp_path):
    path = tmp_path / "p.kitti"
    # camera rotated 90 degrees about z, centre at (1, 2, 3)
    path.write_text("0 -1 0 1 1 0 0 2 0 0 1 3\n")
    traj = read_trajectory(path)
    np.testing.assert_allclose(traj.positions[0], [1, 2, 3])
    np.testing.assert_allclose(traj.world_from_cam.rotation_matrix[0], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)


def test_tum_order_and_direction(tmp_path):
    path = tmp_path / "a.tum"
    s = np.sqrt(0.5)
    path.write_text(f"# comment\n\n0.5 1 2 3 0 0 {s} {s}\n")
    traj = read_trajectory(path)
    np.testing.assert_allclose(traj.quats[0], [s, 0, 0, s])  # qx qy qz qw -> w x y z
    np.testing.assert_allclose(traj.positions[0], [1, 2, 3])


def test_quaternion_within_tolerance_is_normalised(tmp_path):
    path = tmp_path / "a.tum"
    f = 1 + 0.5 * QUAT_NORM_TOL
    path.write_text(f"0 0 0 0 0 0 0 {f}\n1 0 0 0 0 0 {0.6 * f} {0.8 * f}\n")
    traj = read_trajectory(path)
    np.testing.assert_allclose(np.linalg.norm(traj.quats, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(traj.quats[1], [0.8, 0, 0, 0.6], atol=1e-15)


def test_txt_files_are_told_apart_by_content(tmp_path):
    traj = random_trajectory(np.random.default_rng(10), n=3)
    for fmt in ("tum", "kitti", "euroc"):
        p = tmp_path / f"{fmt}.txt"
        p.write_text(format_trajectory(traj, fmt))
        assert detect_format(p) == fmt
        assert len(read_trajectory(p)) == 3


def test_content_sniffing_without_extension(tmp_path):
    rng = np.random.default_rng(6)
    traj = random_trajectory(rng, n=3)
    for fmt in ("tum", "kitti", "euroc", "json"):
        p = tmp_path / f"noext_{fmt}"
        p.write_text(format_trajectory(traj, fmt))
        assert detect_format(p) == fmt


def test_colmap_timestamps_from_names():
    np.testing.assert_allclose(timestamps_from_names(["f_000010.png", "f_000020.png"]), [10.0, 20.0])
    np.testing.assert_allclose(timestamps_from_names(["0.50.png", "1.25.png"]), [0.5, 1.25])
    ns = timestamps_from_names(["1403636579763555584.png", "1403636579813555456.png"])
    assert ns[1] - ns[0] == pytest.approx(0.049999872, abs=3e-7)
    np.testing.assert_array_equal(timestamps_from_names(["a.png", "b7.png"]), [0.0, 1.0])  # not all numbered
    np.testing.assert_array_equal(timestamps_from_names(["x9.png", "y3.png"]), [0.0, 1.0])  # not increasing


def test_write_is_atomic_and_leaves_no_temp_files(tmp_path):
    rng = np.random.default_rng(7)
    traj = random_trajectory(rng, n=3)
    path = tmp_path / "a.tum"
    write_trajectory(path, traj)
    with pytest.raises(PosekitError, match="does not exist"):
        write_trajectory(tmp_path / "missing" / "a.tum", traj)
    assert sorted(os.listdir(tmp_path)) == ["a.tum"]


@pytest.mark.parametrize("exc", [OSError(28, "No space left on device"), KeyboardInterrupt()])
def test_a_failed_write_leaves_the_existing_file_as_it_was(tmp_path, monkeypatch, exc):
    """The rename is the last step: when it (or anything before it) fails, the old file keeps its bytes and the
    temporary file is removed; an OSError becomes a PosekitError naming the file, anything else propagates."""
    import posekit.io._common as common

    rng = np.random.default_rng(8)
    path = tmp_path / "a.tum"
    write_trajectory(path, random_trajectory(rng, n=3))
    before = path.read_bytes()

    def failing_replace(src, dst):
        assert os.path.getsize(src) > 0  # the new content was written to the temporary file
        raise exc

    monkeypatch.setattr(common.os, "replace", failing_replace)
    expected = (PosekitError, "a.tum: cannot write \\(No space left") if isinstance(exc, OSError) else \
        (KeyboardInterrupt, None)
    with pytest.raises(expected[0], match=expected[1]):
        write_trajectory(path, random_trajectory(rng, n=5))
    assert path.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["a.tum"]


# ---------------------------------------------------------------------------------------------- malformed input
TUM_OK = "0 0 0 0 0 0 0 1\n"
MALFORMED = [
    # (file name, content, message regex)
    ("a.tum", TUM_OK + "1 0 0 0 0 0 1\n", r"a\.tum:2: expected 8 values"),
    ("a.tum", TUM_OK + "1 0 0 x 0 0 0 1\n", r"a\.tum:2: 'x' is not a number"),
    ("a.tum", "# c\n" + TUM_OK + "1 0 0 0 0 0 0 1.5\n", r"a\.tum:3: quaternion has norm 1\.5"),
    ("a.tum", "2 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n", r"a\.tum:2: decreasing timestamp"),
    ("a.tum", TUM_OK + "1 nan 0 0 0 0 0 1\n", r"a\.tum:2: NaN or infinity"),
    ("a.tum", "# only a comment\n", r"a\.tum: no poses found"),
    ("a.kitti", "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1\n", r"a\.kitti:2: expected 12 values"),
    ("a.kitti", "1 0 0 0 0 1 0 0 0 0 2 0\n", r"a\.kitti:1: rotation part is not a rotation matrix"),
    ("a.kitti", "1 0 0 0 0 1 0 0 0 0 -1 0\n", r"a\.kitti:1: rotation part is not a rotation matrix.*det = -1"),
    ("a.csv", "#timestamp [ns],x\n1.5,0,0,0,1,0,0,0\n", r"a\.csv:2: '1\.5' is not an integer timestamp"),
    ("a.csv", "1,0,0,0,1,0,0,0\n2,0,0,0,1,0,0\n", r"a\.csv:2: expected 7 values"),
    ("a.csv", "1,0,0,0,1,0,0,0\n2,0,0,0,0.5,0,0,0\n", r"a\.csv:2: quaternion has norm 0\.5"),
    ("a.csv", "1 0 0 0 1 0 0 0\n", r"a\.csv:1: expected comma-separated values"),
    ("a.json", '{"format": "posekit-trajectory",\n "version": 1,\n "timestamps": [0, 1,]}', r"a\.json:3: invalid JSON"),
    ("a.json", '{"format": "other"}', r"a\.json: expected a JSON object with \"format\""),
    ("a.json", '{"format": "posekit-trajectory", "version": 1, "timestamps": [0]}', r"missing key 'quat_wxyz'"),
    (
        "a.json",
        '{"format": "posekit-trajectory", "version": 1, "timestamps": [0, 1], "quat_wxyz": [[1,0,0,0],[2,0,0,0]],'
        ' "position": [[0,0,0],[0,0,0]]}',
        r"a\.json: key 'quat_wxyz'\[1\]: quaternion has norm 2",
    ),
    (
        "a.json",
        '{"format": "posekit-trajectory", "version": 1, "timestamps": [1, 0], "quat_wxyz": [[1,0,0,0],[1,0,0,0]],'
        ' "position": [[0,0,0],[0,0,0]]}',
        r"a\.json: key 'timestamps'\[1\]: decreasing timestamp",
    ),
    ("a.json", '{"format": "posekit-trajectory", "version": 7}', r"unsupported posekit-trajectory version 7"),
]


@pytest.mark.parametrize(("name", "content", "match"), MALFORMED)
def test_malformed_files_raise_with_file_and_line(tmp_path, name, content, match):
    path = tmp_path / name
    path.write_text(content)
    with pytest.raises(PosekitError, match=match):
        read_trajectory(path)
    assert path.read_text() == content  # input untouched


def test_kitti_times_file_mismatch_and_bad_times(tmp_path):
    path = tmp_path / "01.kitti"
    path.write_text("1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 1 0 1 0 0 0 0 1 0\n")
    side = tmp_path / "01.times.txt"
    side.write_text("0.0\n")
    with pytest.raises(PosekitError, match=r"01\.kitti: 2 poses but .*01\.times\.txt holds 1 times"):
        read_trajectory(path)
    side.write_text("0.0\n0.0\n")
    with pytest.raises(PosekitError, match=r"01\.times\.txt:2: duplicate timestamp"):
        read_trajectory(path, duplicates="error")


def test_unknown_format_and_missing_file(tmp_path):
    with pytest.raises(PosekitError, match="unknown format 'xyz'"):
        read_trajectory(tmp_path / "a.tum", format="xyz")
    with pytest.raises(PosekitError, match=r"a\.tum: no such file"):
        read_trajectory(tmp_path / "a.tum")
    with pytest.raises(PosekitError, match="cannot tell the format from the extension '.dat'"):
        write_trajectory(tmp_path / "a.dat", random_trajectory(np.random.default_rng(8), n=2))
    (tmp_path / "odd").write_text("1 2 3\n")
    with pytest.raises(PosekitError, match=r"odd:1: cannot tell the format: 3 values"):
        read_trajectory(tmp_path / "odd")
    with pytest.raises(PosekitError, match="expected a posekit.Trajectory"):
        write_trajectory(tmp_path / "a.tum", "not a trajectory")  # type: ignore[arg-type]
    with pytest.raises(PosekitError, match="cannot be read from a stream"):
        parse_trajectory("", "colmap")


def test_writing_onto_a_folder_or_unwritable_place_is_a_posekit_error(tmp_path):
    traj = random_trajectory(np.random.default_rng(9), n=2)
    (tmp_path / "d.tum").mkdir()
    with pytest.raises(PosekitError, match=r"d\.tum: is a folder"):
        write_trajectory(tmp_path / "d.tum", traj)
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if os.access(ro, os.W_OK):  # running as root: permissions do not bind, use a path under a file instead
            target = tmp_path / "a_file"
            target.write_text("x")
            with pytest.raises(PosekitError, match="does not exist"):
                write_trajectory(target / "t.tum", traj)
        else:
            with pytest.raises(PosekitError, match="cannot write"):
                write_trajectory(ro / "t.tum", traj)
    finally:
        ro.chmod(0o700)


# ---------------------------------------------------------------------------------------------- repeated stamps
REPEATED = {
    "tum": ("a.tum", "0 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n1 2 0 0 0 0 0 1\n1 4 0 0 0 0 0 1\n2 0 0 0 0 0 0 1\n", 2),
    "euroc": ("a.csv", "0,0,0,0,1,0,0,0\n1000,0,0,0,1,0,0,0\n1000,2,0,0,1,0,0,0\n1000,4,0,0,1,0,0,0\n"
                       "2000,0,0,0,1,0,0,0\n", 2),
}


@pytest.mark.parametrize("fmt", sorted(REPEATED))
def test_repeated_stamps_follow_the_duplicate_policy(tmp_path, fmt):
    name, text, line = REPEATED[fmt]
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(PosekitError, match=rf"{name.replace('.', '[.]')}:{line + 1}: duplicate timestamp"):
        read_trajectory(path, duplicates="error")
    with pytest.warns(UserWarning, match=rf"2 line\(s\) repeat an earlier timestamp \(first at .*:{line + 1}\)"):
        first = read_trajectory(path)
    assert len(first) == 3
    # the repeated stamp carries x = 0, 2, 4 on three lines: first keeps 0, last 4, mean 2
    np.testing.assert_array_equal(first.positions[1], [0, 0, 0])
    np.testing.assert_array_equal(read_trajectory(path, duplicates="last").positions[1], [4, 0, 0])
    np.testing.assert_allclose(read_trajectory(path, duplicates="mean").positions[1], [2, 0, 0], atol=1e-15)


def test_mean_policy_averages_rotations(tmp_path):
    # two lines at t = 1 turned +-10 degrees about z: their rotation average is the identity
    c, s = np.cos(np.radians(5)), np.sin(np.radians(5))
    path = tmp_path / "r.tum"
    path.write_text(f"0 0 0 0 0 0 0 1\n1 0 0 0 0 0 {s} {c}\n1 0 0 0 0 0 {-s} {c}\n2 0 0 0 0 0 0 1\n")
    traj = read_trajectory(path, duplicates="mean")
    assert Q.angle_between(traj.quats[1], [1, 0, 0, 0]) < 1e-12
    with pytest.raises(PosekitError, match=r"duplicates: unknown duplicates 'average'"):
        read_trajectory(path, duplicates="average")


def test_decreasing_stamps_need_sort(tmp_path):
    path = tmp_path / "d.tum"
    path.write_text("0 0 0 0 0 0 0 1\n2 2 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n1 5 0 0 0 0 0 1\n")
    with pytest.raises(PosekitError, match=r"d\.tum:3: decreasing timestamp 1\.0 .*--sort"):
        read_trajectory(path)
    with pytest.warns(UserWarning, match=r"sorted 3 out-of-order line\(s\); 1 line\(s\) repeat"):
        traj = read_trajectory(path, sort=True)
    np.testing.assert_array_equal(traj.timestamps, [0, 1, 2])
    np.testing.assert_array_equal(traj.positions[:, 0], [0, 1, 2])  # stable: line 3 (x = 1) before line 4 (x = 5)


def test_unknown_reader_option_is_named(tmp_path):
    path = tmp_path / "a.tum"
    path.write_text("0 0 0 0 0 0 0 1\n")
    with pytest.raises(PosekitError, match=r"format 'tum' takes no option 'topic'"):
        read_trajectory(path, topic="/pose")


def test_tum_keeps_unix_stamps_to_the_nanosecond(tmp_path):
    # float64 seconds near 1.7e9 resolve ~0.24 us; the nine decimals of the file are kept as int64 nanoseconds
    text = "1714741164.177519307 0 0 0 0 0 0 1\n1714741164.177520308 1 0 0 0 0 0 1\n"
    traj = parse_trajectory(text, "tum")
    np.testing.assert_array_equal(traj.extras["stamp_ns"], [1714741164177519307, 1714741164177520308])
    assert format_trajectory(traj, "tum").splitlines()[1:] == [
        "1714741164.177519307 0.000000000 0.000000000 0.000000000 0.000000000000 0.000000000000 0.000000000000 "
        "1.000000000000",
        "1714741164.177520308 1.000000000 0.000000000 0.000000000 0.000000000000 0.000000000000 0.000000000000 "
        "1.000000000000",
    ]
    # small times are exact in float64 already: nothing is kept, and stale nanoseconds are not printed
    assert "stamp_ns" not in parse_trajectory("0.5 0 0 0 0 0 0 1\n", "tum").extras
    moved = traj.replace(timestamps=traj.timestamps + 1.0)
    assert format_trajectory(moved, "tum").splitlines()[1].startswith("1714741165.177519")


def test_kitti_float32_rounded_matrices_are_read(tmp_path):
    # real KITTI files hold float32-rounded matrices (diagonals of 0.99999994): accepted, to float32 accuracy
    rng = np.random.default_rng(21)
    q = Q.random(50, rng)
    R = Q.to_matrix(q).astype(np.float32)
    c = rng.normal(scale=100, size=(50, 3)).astype(np.float32)
    rows = np.concatenate([R, c[:, :, None]], axis=2).reshape(50, 12)
    path = tmp_path / "00.txt"
    path.write_text("".join(" ".join(f"{v:.8e}" for v in r) + "\n" for r in rows))
    (tmp_path / "times.txt").write_text("".join(f"{0.1 * k:.6e}\n" for k in range(50)))
    traj = read_trajectory(path)
    assert detect_format(path) == "kitti" and traj.has_times
    assert Q.angle_between(traj.quats, q).max() < 1e-6
    np.testing.assert_allclose(traj.timestamps, 0.1 * np.arange(50), atol=1e-12)
    one = R[0].astype(np.float64)
    assert np.abs(one.T @ one - np.eye(3)).max() > 0  # the file's rotation is not exactly orthonormal
    # a matrix far from a rotation is an error naming the line
    rows[7, :3] *= 1.1
    path.write_text("".join(" ".join(f"{v:.8e}" for v in r) + "\n" for r in rows))
    with pytest.raises(PosekitError, match=r"00\.txt:8: rotation part is not a rotation matrix"):
        read_trajectory(path)


def test_mean_policy_keeps_exact_stamps_integer(tmp_path):
    path = tmp_path / "u.tum"
    path.write_text("1714741164.177519307 0 0 0 0 0 0 1\n1714741164.177519307 2 0 0 0 0 0 1\n"
                    "1714741165.000000001 0 0 0 0 0 0 1\n")
    traj = read_trajectory(path, duplicates="mean")
    assert traj.extras["stamp_ns"].dtype == np.int64
    np.testing.assert_array_equal(traj.extras["stamp_ns"], [1714741164177519307, 1714741165000000001])
    np.testing.assert_array_equal(traj.positions[:, 0], [1.0, 0.0])

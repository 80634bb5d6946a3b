"""COLMAP models through pycolmap: models pycolmap writes (text and binary) read back to pycolmap's own camera
centres and rotations; posekit's models read by pycolmap; malformed models."""

from __future__ import annotations

import numpy as np
import pycolmap
import pytest

from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.io import detect_format, read_trajectory, write_trajectory
from posekit.pose import Pose
from posekit.trajectory import Trajectory


def pycolmap_model(rng: np.random.Generator, n: int, names: list[str]) -> pycolmap.Reconstruction:
    rec = pycolmap.Reconstruction()
    cam = pycolmap.Camera.create_from_model_id(1, pycolmap.CameraModelId.PINHOLE, 600.0, 800, 600)
    rec.add_camera_with_trivial_rig(cam)
    for k in range(n):
        xyzw = Q.to_xyzw(Q.random((), rng))
        rigid = pycolmap.Rigid3d(pycolmap.Rotation3d(xyzw), rng.normal(size=3))
        # image ids deliberately not in name order
        rec.add_image_with_trivial_frame(pycolmap.Image(name=names[k], camera_id=1, image_id=n - k), rigid)
    return rec


@pytest.mark.parametrize("binary", [False, True])
def test_pycolmap_written_model_reads_back_to_pycolmap_centres_and_rotations(tmp_path, binary):
    rng = np.random.default_rng(11)
    n = 9
    names = [f"frame_{k:04d}.jpg" for k in rng.permutation(n) * 3]
    rec = pycolmap_model(rng, n, names)
    folder = tmp_path / "sparse"
    folder.mkdir()
    (rec.write_binary if binary else rec.write_text)(str(folder))
    traj = read_trajectory(folder)
    assert detect_format(folder) == "colmap"
    ims = sorted(rec.images.values(), key=lambda im: im.name)
    assert traj.names == [im.name for im in ims]
    np.testing.assert_array_equal(traj.timestamps, [float(int(im.name[6:10])) for im in ims])
    centres = np.array([im.projection_center() for im in ims])
    np.testing.assert_allclose(traj.positions, centres, rtol=0, atol=1e-12)
    R_cw = np.array([im.cam_from_world().rotation.matrix() for im in ims])
    np.testing.assert_allclose(traj.world_from_cam.rotation_matrix, np.swapaxes(R_cw, 1, 2), atol=1e-12)
    # the same through a path naming one of the model files
    other = read_trajectory(folder / ("images.bin" if binary else "images.txt"))
    np.testing.assert_array_equal(other.positions, traj.positions)


@pytest.mark.parametrize("target", ["model", "model_bin/images.bin"])
def test_posekit_written_model_is_read_by_pycolmap(tmp_path, target):
    rng = np.random.default_rng(12)
    n = 6
    t = np.cumsum(rng.uniform(0.02, 0.2, n))
    traj = Trajectory(t, Pose(Q.random(n, rng), rng.normal(size=(n, 3))))
    path = tmp_path / target
    path.parent.mkdir(exist_ok=True)
    write_trajectory(path, traj)
    folder = path.parent if path.suffix else path
    suffix = ".bin" if path.suffix == ".bin" else ".txt"
    assert (folder / f"images{suffix}").is_file() and (folder / f"cameras{suffix}").is_file()
    rec = pycolmap.Reconstruction(str(folder))
    ims = sorted(rec.images.values(), key=lambda im: im.name)
    assert len(ims) == n
    np.testing.assert_allclose([im.projection_center() for im in ims], traj.positions, atol=1e-9)
    cam = rec.cameras[ims[0].camera_id]
    assert cam.model == pycolmap.CameraModelId.SIMPLE_PINHOLE
    back = read_trajectory(path)
    np.testing.assert_allclose(back.timestamps, t, atol=1e-9)  # timestamps survive through the image names
    assert not (folder / "posekit_timestamps.txt").exists()  # to the nanosecond the names print: no sidecar
    assert Q.angle_between(back.quats, traj.quats).max() < 1e-12


def test_images_txt_is_quat_w_first_cam_from_world(tmp_path):
    folder = tmp_path / "m"
    folder.mkdir()
    (folder / "cameras.txt").write_text("1 SIMPLE_PINHOLE 640 480 500 320 240\n")
    s = np.sqrt(0.5)
    # 90 degrees about z, cam_from_world translation (1, 0, 0): centre = -R^T t = (0, 1, 0)
    (folder / "images.txt").write_text(f"# header\n1 {s} 0 0 {s} 1 0 0 1 a.png\n\n")
    (folder / "points3D.txt").write_text("")
    traj = read_trajectory(folder)
    np.testing.assert_allclose(traj.positions[0], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(Q.canonical(traj.quats[0]), [s, 0, 0, -s], atol=1e-15)


def _text_model(folder, images_txt: str) -> None:
    folder.mkdir()
    (folder / "cameras.txt").write_text("1 SIMPLE_PINHOLE 640 480 500 320 240\n")
    (folder / "images.txt").write_text(images_txt)
    (folder / "points3D.txt").write_text("")


@pytest.mark.parametrize(
    ("images_txt", "match"),
    [
        ("# c\n1 1 0 0 0 0 0 0 1 a.png\n\n2 1 0 0 0 0 0 1 b.png\n\n", r"images\.txt:4: expected 10 values"),
        ("1 1 0 0 0 0 0 0 1 a.png\n\n2 1 0 zero 0 0 0 0 1 b.png\n\n", r"images\.txt:3: 'zero' is not a number"),
        ("1 1 0 0 0 0 0 0 1 a.png\n\n2 2 0 0 0 1 0 0 1 b.png\n\n", r"images\.txt:3: quaternion QW QX QY QZ has norm 2"),
        ("1 1 0 0 0 0 0 0 1.5 a.png\n\n", r"images\.txt:1: IMAGE_ID and CAMERA_ID must be integers"),
        ("1 1 0 0 0 0 0 0 1 a.png\n\n2 1 0 0 0 0 0 0 1 a.png\n\n", r"duplicate image name 'a\.png'"),
    ],
)
def test_malformed_text_model(tmp_path, images_txt, match):
    folder = tmp_path / "m"
    _text_model(folder, images_txt)
    with pytest.raises(PosekitError, match=match):
        read_trajectory(folder)
    assert (folder / "images.txt").read_text() == images_txt


def test_binary_model_with_non_unit_quaternion_names_the_image(tmp_path):
    rec = pycolmap.Reconstruction()
    rec.add_camera_with_trivial_rig(
        pycolmap.Camera.create_from_model_id(1, pycolmap.CameraModelId.SIMPLE_PINHOLE, 500.0, 640, 480)
    )
    rigid = pycolmap.Rigid3d(pycolmap.Rotation3d(np.array([0.0, 0.0, 0.0, 1.2])), np.zeros(3))
    rec.add_image_with_trivial_frame(pycolmap.Image(name="bad.png", camera_id=1, image_id=1), rigid)
    folder = tmp_path / "b"
    folder.mkdir()
    rec.write_binary(str(folder))
    with pytest.raises(PosekitError, match=r"image 'bad\.png': quaternion has norm 1\.2"):
        read_trajectory(folder)


def test_not_a_model_folder(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(PosekitError, match=r"empty: not a readable COLMAP model"):
        read_trajectory(tmp_path / "empty")
    with pytest.raises(PosekitError, match="no such COLMAP model folder"):
        read_trajectory(tmp_path / "nope", format="colmap")


# ---------------------------------------------------------------------------------------------- timestamps sidecar
def _named(rng: np.random.Generator, names: list[str]) -> Trajectory:
    n = len(names)
    t = 0.000931439 + np.cumsum(rng.uniform(0.025, 0.04, n))  # real, jittered camera times
    return Trajectory(t, Pose(Q.random(n, rng), rng.normal(size=(n, 3))), names=names)


@pytest.mark.parametrize("binary", [False, True])
def test_timestamps_the_names_do_not_carry_survive_exactly(tmp_path, binary):
    rng = np.random.default_rng(40)
    traj = _named(rng, [f"images/{k:06d}.png" for k in range(7)])  # the names give 0, 1, 2, ...
    folder = tmp_path / "m"
    write_trajectory(folder / "images.bin" if binary else folder, traj)
    assert (folder / "posekit_timestamps.txt").is_file()
    back = read_trajectory(folder)
    np.testing.assert_array_equal(back.timestamps, traj.timestamps)
    assert back.names == traj.names
    assert Q.angle_between(back.quats, traj.quats).max() < 1e-12
    np.testing.assert_allclose(back.positions, traj.positions, atol=1e-12)
    # pycolmap reads the model as it is (the file is not part of COLMAP's format)
    assert pycolmap.Reconstruction(str(folder)).num_images() == 7


def test_names_out_of_time_order_come_back_in_time_order(tmp_path):
    rng = np.random.default_rng(41)
    traj = _named(rng, ["c.png", "a.png", "b.png", "d.png"])
    write_trajectory(tmp_path / "m", traj)
    back = read_trajectory(tmp_path / "m")
    np.testing.assert_array_equal(back.timestamps, traj.timestamps)
    assert back.names == traj.names
    assert back.world_from_cam.allclose(traj.world_from_cam, atol=1e-12)


def test_no_sidecar_when_the_names_carry_the_times_and_a_stale_one_is_removed(tmp_path):
    rng = np.random.default_rng(42)
    folder = tmp_path / "m"
    write_trajectory(folder, _named(rng, [f"{k:06d}.png" for k in range(5)]))
    assert (folder / "posekit_timestamps.txt").is_file()
    names = [f"{k:06d}.png" for k in range(5)]
    frames = Trajectory(np.arange(5.0), Pose(Q.random(5, rng), np.zeros((5, 3))), names=names)
    write_trajectory(folder, frames)
    assert not (folder / "posekit_timestamps.txt").exists()
    np.testing.assert_array_equal(read_trajectory(folder).timestamps, np.arange(5.0))


@pytest.mark.parametrize(
    ("sidecar", "match"),
    [
        ("# h\n0.5 a.png\nsoon b.png\n", r"posekit_timestamps\.txt:3: 'soon' is not a number"),
        ("0.5 a.png\n0.7\n", r"posekit_timestamps\.txt:2: expected 'TIMESTAMP IMAGE_NAME'"),
        ("0.5 a.png\n", r"posekit_timestamps\.txt: no timestamp for image 'b\.png' \(1 of 2"),
        ("0.5 a.png\n0.6 a.png\n", r"posekit_timestamps\.txt:2: image 'a\.png' again \(first on line 1\)"),
        ("nan a.png\n0.6 b.png\n", r"posekit_timestamps\.txt:1: timestamp 'nan' is not finite"),
    ],
)
def test_malformed_sidecar(tmp_path, sidecar, match):
    folder = tmp_path / "m"
    _text_model(folder, "1 1 0 0 0 0 0 0 1 a.png\n\n2 1 0 0 0 0 0 0 1 b.png\n\n")
    (folder / "posekit_timestamps.txt").write_text(sidecar)
    with pytest.raises(PosekitError, match=match):
        read_trajectory(folder)
    assert (folder / "posekit_timestamps.txt").read_text() == sidecar


def test_names_the_timestamps_file_cannot_hold_are_refused_before_writing(tmp_path):
    rng = np.random.default_rng(43)
    traj = _named(rng, [" a.png", "b.png"])
    with pytest.raises(PosekitError, match="cannot start or end with whitespace"):
        write_trajectory(tmp_path / "m", traj)
    assert not (tmp_path / "m").exists()
    assert [p.name for p in tmp_path.iterdir()] == []


def test_sidecar_repeated_timestamp_follows_the_duplicate_policy(tmp_path):
    folder = tmp_path / "m"
    _text_model(folder, "1 1 0 0 0 0 0 0 1 a.png\n\n2 1 0 0 0 0 0 0 1 b.png\n\n")
    (folder / "posekit_timestamps.txt").write_text("0.5 a.png\n0.5 b.png\n")
    with pytest.raises(PosekitError, match=r"posekit_timestamps\.txt:2: duplicate timestamp 0\.5 \(also at .*txt:1\)"):
        read_trajectory(folder, duplicates="error")
    with pytest.warns(UserWarning, match=r"1 line\(s\) repeat an earlier timestamp \(first at .*timestamps\.txt:2\)"):
        first = read_trajectory(folder)
    assert first.names == ["a.png"]
    last = read_trajectory(folder, duplicates="last")
    assert last.names == ["b.png"]

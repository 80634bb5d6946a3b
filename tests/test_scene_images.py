"""Scene folders for a user's own images: scene.json without a target, `posekit scene`, OpenCV camera files."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest

from posekit.errors import PosekitError
from posekit.estimate import from_scene, rotation_errors
from posekit.synth import read_scene, render_scene
from posekit.synth.scene import read_camera_file, scene_from_images
from tests.cli_helpers import run_main

ROOM = {
    "name": "room-images", "seed": 3,
    "camera": {"width": 320, "height": 240, "fx": 240.0, "fy": 240.0},
    "target": {"type": "textured-room", "size": [4.0, 3.0, 4.0]},
    "motion": {"type": "path", "frames": 6, "fps": 10.0, "yaw_deg": [0.0, 25.0], "pitch_deg": [0.0, 5.0]},
    "degradations": {"noise_sigma": 1.0},
}
K = np.array([[240.0, 0.0, 159.5], [0.0, 240.0, 119.5], [0.0, 0.0, 1.0]])


@pytest.fixture(scope="module")
def user_images(tmp_path_factory):
    """A folder of 'user' images (renamed frames of a rendered room, numbered 10, 12, ...) and the truth."""
    base = tmp_path_factory.mktemp("user")
    rendered = render_scene(ROOM, base / "rendered")
    src = base / "my_images"
    src.mkdir()
    sc = read_scene(rendered)
    for i, fr in enumerate(sc.frames):
        shutil.copy(rendered / fr.file, src / f"cam_{10 + 2 * i:05d}.png")
    (src / "notes.txt").write_text("not an image")
    return src, sc.groundtruth


def test_scene_from_images_references_the_images_and_features_estimate_them(user_images, tmp_path):
    src, truth = user_images
    before = {p.name: p.read_bytes() for p in src.iterdir()}
    out = scene_from_images(src, tmp_path / "scene", K, fps=20.0)
    data = json.loads((out / "scene.json").read_text())
    assert "target" not in data
    assert all(not f["file"].startswith("/") for f in data["frames"])  # relative to the scene folder
    assert [(out / f["file"]).resolve() for f in data["frames"]] == [
        (src / f"cam_{n:05d}.png").resolve() for n in range(10, 22, 2)]
    assert [f["timestamp"] for f in data["frames"]] == pytest.approx([n / 20.0 for n in range(10, 22, 2)])
    assert data["camera"]["width"] == 320 and data["camera"]["height"] == 240
    sc = read_scene(out)
    assert sc.target == {} and len(sc) == 6
    res = from_scene(out, method="features", cross_check=False)
    assert res.n_estimated == 6
    est = res.trajectory.replace(names=None, timestamps=truth.timestamps)
    assert np.median(rotation_errors(est, truth.replace(names=None), align=True)) < 0.5
    assert {p.name: p.read_bytes() for p in src.iterdir()} == before  # the user's folder is untouched
    with pytest.raises(PosekitError, match=r"target: missing; method 'charuco' needs a charuco target"):
        from_scene(out, method="charuco")


def test_timestamps_from_names_units_and_errors(user_images, tmp_path):
    src, _ = user_images
    sc = read_scene(scene_from_images(src, tmp_path / "a", K, time_unit="ms"))
    assert np.allclose(sc.timestamps, np.arange(10, 22, 2) * 1e-3)
    bad = tmp_path / "bad"
    shutil.copytree(src, bad)
    shutil.copy(bad / "cam_00010.png", bad / "other_010.png")
    with pytest.raises(PosekitError, match=r"cam_00010\.png and other_010\.png have the same timestamp"):
        scene_from_images(bad, tmp_path / "b", K)
    plain = tmp_path / "plain"
    plain.mkdir()
    shutil.copy(src / "cam_00010.png", plain / "first.png")
    shutil.copy(src / "cam_00012.png", plain / "second.png")
    with pytest.raises(PosekitError, match=r"first\.png: the file name has no number .* give fps"):
        scene_from_images(plain, tmp_path / "c", K)
    sc = read_scene(scene_from_images(plain, tmp_path / "d", K, fps=4.0))
    assert sc.names[0].endswith("first.png") and np.allclose(sc.timestamps, [0.0, 0.25])
    with pytest.raises(PosekitError, match=r"images_dir: .* has no image files"):
        scene_from_images(tmp_path / "d", tmp_path / "e", K)
    with pytest.raises(PosekitError, match=r"out_dir: .* is not empty and is not a scene folder"):
        scene_from_images(src, src, K)
    with pytest.raises(PosekitError, match=r"dist: expected 5 finite numbers"):
        scene_from_images(src, tmp_path / "f", K, [0.1, 0.2])


def _write_camera(path, keys=("camera_matrix", "distortion_coefficients"), dist=(0.1, -0.05, 0.001, 0.002),
                  size=(320, 240)):
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    if size is not None:
        fs.write("image_width", size[0])
        fs.write("image_height", size[1])
    fs.write(keys[0], K)
    fs.write(keys[1], np.array(dist, np.float64).reshape(-1, 1))
    fs.release()
    return path


def test_read_camera_file_key_variants(tmp_path):
    Kr, d, w, h = read_camera_file(_write_camera(tmp_path / "a.yaml"))
    assert np.array_equal(Kr, K) and np.allclose(d, [0.1, -0.05, 0.001, 0.002, 0.0]) and (w, h) == (320, 240)
    Kr, d, w, h = read_camera_file(_write_camera(tmp_path / "b.xml", ("Camera_Matrix", "Distortion_Coefficients"),
                                                 (0.1, 0, 0, 0, 0.3, 0, 0, 0), None))
    assert np.allclose(d, [0.1, 0, 0, 0, 0.3]) and w is None and h is None
    with pytest.raises(PosekitError, match=r"distortion_coefficients: expected 4 or 5 coefficients"):
        read_camera_file(_write_camera(tmp_path / "c.yaml", dist=(0.1, 0, 0, 0, 0, 0.2, 0, 0)))
    fs = cv2.FileStorage(str(tmp_path / "d.yaml"), cv2.FILE_STORAGE_WRITE)
    fs.write("something", 3)
    fs.release()
    with pytest.raises(PosekitError, match=r"d\.yaml: no camera_matrix"):
        read_camera_file(tmp_path / "d.yaml")
    (tmp_path / "e.yaml").write_text("this: [is, not\n")
    with pytest.raises(PosekitError, match=r"e\.yaml: not an OpenCV FileStorage file"):
        read_camera_file(tmp_path / "e.yaml")


def test_cli_scene(user_images, tmp_path, capsys):
    src, _ = user_images
    cam = _write_camera(tmp_path / "calib.yaml")
    code, out, err = run_main(["scene", str(src), "-o", str(tmp_path / "s1"), "--camera", str(cam), "--fps", "10",
                               "--json"], capsys)
    assert code == 0, err
    assert json.loads(out) == {"scene": str(tmp_path / "s1"), "frames": 6, "width": 320, "height": 240}
    sc = read_scene(tmp_path / "s1")
    assert np.allclose(sc.camera.dist, [0.1, -0.05, 0.001, 0.002, 0.0]) and np.allclose(sc.timestamps[:2], [1, 1.2])
    code, out, err = run_main(["scene", str(src), "-o", str(tmp_path / "s2"), "--fx", "240", "--fy", "240",
                               "--cx", "159.5", "--cy", "119.5", "--dist", "0.01,0,0,0"], capsys)
    assert code == 0 and "6 frames, 320x240" in out
    assert np.allclose(read_scene(tmp_path / "s2").camera.dist, [0.01, 0, 0, 0, 0])
    code, _, err = run_main(["scene", str(src), "-o", str(tmp_path / "s3"), "--fx", "240"], capsys)
    assert code == 2 and "--fy, --cx, --cy: missing" in err
    code, _, err = run_main(["scene", str(src), "-o", str(tmp_path / "s3"), "--camera", str(cam), "--fx", "2"], capsys)
    assert code == 2 and "give either --camera or --fx, not both" in err
    small = _write_camera(tmp_path / "small.yaml", size=(640, 480))
    code, _, err = run_main(["scene", str(src), "-o", str(tmp_path / "s4"), "--camera", str(small)], capsys)
    assert code == 2 and "the intrinsics are for 640x480 images" in err and not (tmp_path / "s4").exists()


def test_cli_scene_help_has_an_example(capsys):
    code, out, _ = run_main(["scene", "--help"], capsys)
    assert code == 0 and "Example" in out and "posekit scene my_images -o my_scene" in out

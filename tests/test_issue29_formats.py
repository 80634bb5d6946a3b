"""Issue 29: the renderer formats (nerfstudio transforms.json, camera_path.json, glTF) and the OpenGL camera."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pygltflib
import pytest

from posekit import Trajectory
from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.io import detect_format, read_trajectory, write_trajectory
from posekit.io._render import CV_FROM_GL, matrices_from_pose, pose_from_matrices
from posekit.pose import Pose

DATA = Path(__file__).parent / "data"
TUM = DATA / "freiburg1_xyz-groundtruth.txt"
INTR = (525.0, 524.5, 319.5, 239.5, 640, 480)


@pytest.fixture(scope="module")
def track() -> Trajectory:
    return read_trajectory(TUM)[:200]


def _same_poses(a: Trajectory, b: Trajectory, rot_tol: float = 1e-9, pos_tol: float = 1e-9) -> None:
    assert len(a) == len(b)
    assert np.abs(a.positions - b.positions).max() < pos_tol
    assert np.degrees(Q.angle_between(a.quats, b.quats)).max() < np.degrees(rot_tol) + 1e-12


# ---------------------------------------------------------------------------------------------- transforms.json
def test_transforms_json_round_trip_from_tum(track, tmp_path):
    out = tmp_path / "transforms.json"
    write_trajectory(out, track, format="nerfstudio", intrinsics=INTR)
    assert detect_format(out) == "nerfstudio"
    back = read_trajectory(out)
    _same_poses(track, back, 1e-12, 1e-12)
    np.testing.assert_array_equal(back.timestamps, track.timestamps)
    assert back.has_times


def test_transform_matrix_is_world_from_cam_with_y_and_z_negated(track, tmp_path):
    out = tmp_path / "transforms.json"
    write_trajectory(out, track, format="nerfstudio", intrinsics=INTR)
    d = json.loads(out.read_text())
    m = np.array([f["transform_matrix"] for f in d["frames"]])
    assert m.shape == (len(track), 4, 4)
    r_cv = Q.to_matrix(track.quats)
    np.testing.assert_allclose(m[:, :3, 0], r_cv[:, :, 0], atol=1e-15)
    np.testing.assert_allclose(m[:, :3, 1], -r_cv[:, :, 1], atol=1e-15)
    np.testing.assert_allclose(m[:, :3, 2], -r_cv[:, :, 2], atol=1e-15)
    np.testing.assert_allclose(m[:, :3, 3], track.positions, atol=0)
    np.testing.assert_array_equal(m[:, 3], np.tile([0, 0, 0, 1.0], (len(track), 1)))
    assert "applied_transform" not in d  # posekit did not change the world


def test_intrinsics_are_as_given(track, tmp_path):
    out = tmp_path / "transforms.json"
    write_trajectory(out, track, format="nerfstudio", intrinsics=INTR)
    d = json.loads(out.read_text())
    assert (d["fl_x"], d["fl_y"], d["cx"], d["cy"], d["w"], d["h"]) == INTR
    assert isinstance(d["w"], int) and isinstance(d["h"], int)
    assert d["frames"][0]["file_path"] == "images/frame_00001.png"
    back = read_trajectory(out)
    np.testing.assert_array_equal(back.extras["intrinsics"], np.tile(INTR, (len(track), 1)))


def test_per_frame_intrinsics(tmp_path, track):
    per = np.tile(np.array(INTR, dtype=float), (3, 1))
    per[1, 0] = 600.0
    out = tmp_path / "transforms.json"
    write_trajectory(out, track[:3], format="nerfstudio", intrinsics=per)
    d = json.loads(out.read_text())
    assert "fl_x" not in d and d["frames"][1]["fl_x"] == 600.0
    np.testing.assert_array_equal(read_trajectory(out).extras["intrinsics"], per)


def test_writing_needs_intrinsics(track, tmp_path):
    with pytest.raises(PosekitError, match="needs the camera intrinsics"):
        write_trajectory(tmp_path / "transforms.json", track, format="nerfstudio")
    assert not (tmp_path / "transforms.json").exists()


def _truth() -> Trajectory:
    return read_trajectory(DATA / "nerf_fixture_truth.tum")


def test_ns_process_data_form_reads_back_colmap_world():
    """ns-process-data's colmap_to_json: applied_transform undone, frames in file_path order, OPENCV camera."""
    tr = read_trajectory(DATA / "ns-process-data_transforms.json")
    truth = _truth()
    assert tr.names == [f"images/frame_{k:05d}.png" for k in range(1, 5)]
    assert not tr.has_times
    _same_poses(truth, tr, 1e-12, 1e-12)
    np.testing.assert_array_equal(tr.extras["intrinsics"][0], [520.5, 519.25, 320.25, 240.75, 640, 480])
    np.testing.assert_array_equal(tr.extras["distortion"][0], [-0.01, 0.002, 0.0001, -0.0002])
    a = tr.extras["applied_transform"][0]
    np.testing.assert_array_equal(a[:3], [[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0]])


def test_ns_process_data_round_trip_keeps_applied_transform(tmp_path):
    src = DATA / "ns-process-data_transforms.json"
    tr = read_trajectory(src)
    out = tmp_path / "transforms.json"
    write_trajectory(out, tr)
    d, s = json.loads(out.read_text()), json.loads(src.read_text())
    assert d["applied_transform"] == s["applied_transform"]
    by_name = {f["file_path"]: f["transform_matrix"] for f in s["frames"]}
    for f in d["frames"]:
        np.testing.assert_allclose(f["transform_matrix"], by_name[f["file_path"]], atol=1e-12)


def test_applied_transform_given_when_writing(track, tmp_path):
    a = np.eye(4)[[1, 0, 2, 3]]
    a[2] *= -1
    a[:3, 3] = [1.0, 2.0, 3.0]
    out = tmp_path / "transforms.json"
    write_trajectory(out, track[:5], format="nerfstudio", intrinsics=INTR, applied_transform=a)
    d = json.loads(out.read_text())
    np.testing.assert_array_equal(d["applied_transform"], a[:3])
    m = np.array(d["frames"][0]["transform_matrix"])
    np.testing.assert_allclose(m, a @ matrices_from_pose(track[:1].world_from_cam, "opengl")[0], atol=1e-12)
    _same_poses(track[:5], read_trajectory(out), 1e-12, 1e-12)


def test_colmap2nerf_form_reads_correctly():
    """instant-ngp's colmap2nerf: OpenGL camera-to-world in its own (rotated, centred, scaled) world; relative
    camera rotations and the centres' shape are the COLMAP model's, intrinsics from fl_x ... h."""
    path = DATA / "colmap2nerf_transforms.json"
    assert detect_format(path) == "nerfstudio"
    tr = read_trajectory(path)
    truth = _truth()
    d = json.loads(path.read_text())
    m = np.array([f["transform_matrix"] for f in d["frames"]])
    np.testing.assert_allclose(Q.to_matrix(tr.quats), m[:, :3, :3] @ CV_FROM_GL, atol=1e-12)
    np.testing.assert_allclose(tr.positions, m[:, :3, 3], atol=0)
    # relative rotations cam_i_from_cam_j are world-independent
    for i in range(4):
        for j in range(4):
            rel_t = Q.multiply(Q.conjugate(truth.quats[i]), truth.quats[j])
            rel = Q.multiply(Q.conjugate(tr.quats[i]), tr.quats[j])
            assert np.degrees(Q.angle_between(rel, rel_t)) < 1e-9
    # centres: the same shape up to scale
    dt = np.linalg.norm(truth.positions[:, None] - truth.positions[None], axis=2)
    dr = np.linalg.norm(tr.positions[:, None] - tr.positions[None], axis=2)
    np.testing.assert_allclose(dr / dr[0, 1], dt / dt[0, 1], atol=1e-12)
    np.testing.assert_allclose(tr.extras["intrinsics"][0], [520.5, 519.25, 320.25, 240.75, 640, 480])
    assert tr.names[0] == "./images/0001.jpg"


def test_camera_angle_stands_for_focal_length(tmp_path):
    m = np.eye(4).tolist()
    d = {"camera_angle_x": 2 * np.arctan(400 / (2 * 500.0)), "w": 400, "h": 300, "frames": [
        {"file_path": "a.png", "transform_matrix": m}, {"file_path": "b.png", "transform_matrix": m,
                                                        "fl_x": 123.0, "fl_y": 124.0}]}
    p = tmp_path / "transforms.json"
    p.write_text(json.dumps(d))
    intr = read_trajectory(p, fps=10).extras["intrinsics"]
    np.testing.assert_allclose(intr[0], [500, 500, 200, 150, 400, 300])
    np.testing.assert_allclose(intr[1], [123, 124, 200, 150, 400, 300])


def test_projects_a_known_point_through_both_conventions(track):
    """A point in front of the camera: OpenCV projects with +z depth, OpenGL with −z depth and y up; same pixel."""
    fx, fy, cx, cy = 500.0, 480.0, 320.0, 240.0
    pose = track[17].world_from_cam
    x_cam = np.array([0.3, -0.2, 2.5])  # OpenCV camera: right, down, forward
    x_world = Q.rotate(pose.quat[0], x_cam) + pose.translation[0]
    m_cv = matrices_from_pose(pose, "opencv")[0]
    m_gl = matrices_from_pose(pose, "opengl")[0]
    p_cv = np.linalg.inv(m_cv) @ np.append(x_world, 1)
    p_gl = np.linalg.inv(m_gl) @ np.append(x_world, 1)
    u_cv = np.array([fx * p_cv[0] / p_cv[2] + cx, fy * p_cv[1] / p_cv[2] + cy])
    assert p_gl[2] < 0  # in front of an OpenGL camera is −z
    u_gl = np.array([fx * p_gl[0] / -p_gl[2] + cx, -fy * p_gl[1] / -p_gl[2] + cy])  # image y down = −(GL y)
    expect = [fx * 0.3 / 2.5 + cx, fy * -0.2 / 2.5 + cy]
    np.testing.assert_allclose(u_cv, expect, atol=1e-9)
    np.testing.assert_allclose(u_gl, expect, atol=1e-9)
    back = pose_from_matrices(m_gl[None], "opengl")
    assert np.degrees(Q.angle_between(back.quat[0], pose.quat[0])) < 1e-9


def test_bad_transforms_files(tmp_path):
    p = tmp_path / "transforms.json"
    p.write_text(json.dumps({"frames": [{"file_path": "a.png"}]}))
    with pytest.raises(PosekitError, match=r"frames\[0\]: missing key 'transform_matrix'"):
        read_trajectory(p)
    p.write_text(json.dumps({"frames": [{"file_path": "a.png", "transform_matrix": [[2, 0, 0, 0], [0, 1, 0, 0],
                                                                                     [0, 0, 1, 0]]}]}))
    with pytest.raises(PosekitError, match="not a rotation"):
        read_trajectory(p)
    p.write_text(json.dumps({"frames": []}))
    with pytest.raises(PosekitError, match="no frames"):
        read_trajectory(p)


# ---------------------------------------------------------------------------------------------- camera_path.json
def _uniform(track: Trajectory, n: int = 40, fps: float = 30.0) -> Trajectory:
    return Trajectory(np.arange(n) / fps, track.world_from_cam[:n])


def test_camera_path_round_trip_and_layout(track, tmp_path):
    tr = _uniform(track)
    out = tmp_path / "camera_path.json"
    write_trajectory(out, tr, fov=55.0, size=(1280, 720))
    assert detect_format(out) == "camera-path"
    d = json.loads(out.read_text())
    assert (d["render_width"], d["render_height"], d["fps"], d["seconds"]) == (1280, 720, 30.0, 40 / 30.0)
    cam = d["camera_path"][3]
    assert cam["fov"] == 55.0 and cam["aspect"] == 1280 / 720 and len(cam["camera_to_world"]) == 16
    np.testing.assert_allclose(np.reshape(cam["camera_to_world"], (4, 4)),
                               matrices_from_pose(tr[3].world_from_cam, "opengl")[0], atol=1e-15)
    back = read_trajectory(out)
    _same_poses(tr, back, 1e-12, 1e-12)
    np.testing.assert_allclose(back.timestamps, tr.timestamps, atol=1e-12)
    np.testing.assert_array_equal(back.extras["image_size"][0], [1280, 720])


def test_camera_path_refuses_uneven_frames(track, tmp_path):
    with pytest.raises(PosekitError, match="fixed rate"):
        write_trajectory(tmp_path / "camera_path.json", Trajectory(np.array([0, 0.1, 0.3]), track.world_from_cam[:3]))


def test_dataparser_transforms_map_into_the_model_frame(track, tmp_path):
    tr = _uniform(track, 10)
    a = np.eye(4)[[0, 2, 1, 3]]
    a[2] *= -1
    tr = tr.replace(extras={"applied_transform": np.tile(a, (10, 1, 1))})
    t = np.eye(4)[:3]
    t[:3, :3] = Q.to_matrix(Q.from_axis_angle([0, 0, 1], 0.3))
    t[:3, 3] = [0.1, -0.2, 0.3]
    dp = tmp_path / "dataparser_transforms.json"
    dp.write_text(json.dumps({"transform": t.tolist(), "scale": 0.25}))
    out = tmp_path / "camera_path.json"
    write_trajectory(out, tr, dataparser_transforms=dp)
    d = json.loads(out.read_text())
    m = np.reshape(d["camera_path"][2]["camera_to_world"], (4, 4))
    t4 = np.vstack([t, [0, 0, 0, 1]])
    expect = t4 @ a @ matrices_from_pose(tr[2].world_from_cam, "opengl")[0]
    expect[:3, 3] *= 0.25
    np.testing.assert_allclose(m, expect, atol=1e-12)
    back = read_trajectory(out, dataparser_transforms=dp)  # undoes T and the scale (not A: the data frame)
    want = a @ matrices_from_pose(tr.world_from_cam, "opengl")
    np.testing.assert_allclose(matrices_from_pose(back.world_from_cam, "opengl"), want, atol=1e-12)


# ---------------------------------------------------------------------------------------------- glTF
@pytest.mark.parametrize("suffix", [".gltf", ".glb"])
def test_gltf_read_by_pygltflib(track, tmp_path, suffix):
    tr = track[:50]
    out = tmp_path / f"path{suffix}"
    write_trajectory(out, tr, fov=50.0, size=(1600, 900))
    g = pygltflib.GLTF2().load(str(out))
    assert len(g.cameras) == 1 and g.cameras[0].type == "perspective"
    assert g.cameras[0].perspective.yfov == pytest.approx(np.radians(50.0))
    assert g.cameras[0].perspective.aspectRatio == pytest.approx(16 / 9)
    (node,) = [n for n in g.nodes if n.camera is not None]
    assert len(g.animations) == 1
    anim = g.animations[0]
    paths = {ch.target.path: anim.samplers[ch.sampler] for ch in anim.channels}
    assert set(paths) == {"translation", "rotation"}
    assert all(ch.target.node == g.nodes.index(node) for ch in anim.channels)
    blob = g.binary_blob() if suffix == ".glb" else g.get_data_from_buffer_uri(g.buffers[0].uri)

    def acc(i: int, width: int) -> np.ndarray:
        a = g.accessors[i]
        v = g.bufferViews[a.bufferView]
        assert a.componentType == pygltflib.FLOAT
        return np.frombuffer(blob, dtype="<f4", count=a.count * width, offset=v.byteOffset + (a.byteOffset or 0)
                             ).reshape(a.count, width)

    t = acc(paths["translation"].input, 1)[:, 0]
    assert t[0] == 0.0
    np.testing.assert_allclose(t, tr.timestamps - tr.timestamps[0], atol=1e-6)
    pos = acc(paths["translation"].output, 3)
    np.testing.assert_allclose(pos, tr.positions, rtol=1e-7, atol=1e-6)
    q_gl = Q.from_xyzw(acc(paths["rotation"].output, 4).astype(np.float64))
    r_gl = Q.to_matrix(q_gl / np.linalg.norm(q_gl, axis=1, keepdims=True))
    np.testing.assert_allclose(r_gl, Q.to_matrix(tr.quats) @ CV_FROM_GL, atol=3e-7)  # OpenGL camera, float32
    back = read_trajectory(out)
    _same_poses(tr, back, 1e-6, 1e-6)
    np.testing.assert_allclose(back.timestamps, tr.timestamps, atol=1e-6)


def test_gltf_without_animation_reads_the_node(tmp_path):
    q = Q.from_axis_angle([0, 1, 0], 0.4)
    doc = {"asset": {"version": "2.0"}, "nodes": [{"camera": 0, "translation": [1, 2, 3],
                                                   "rotation": Q.to_xyzw(q).tolist()}],
           "cameras": [{"type": "perspective", "perspective": {"yfov": 0.8, "aspectRatio": 1.5, "znear": 0.1}}]}
    p = tmp_path / "cam.gltf"
    p.write_text(json.dumps(doc))
    tr = read_trajectory(p)
    assert len(tr) == 1
    np.testing.assert_allclose(tr.positions[0], [1, 2, 3])
    gl = Q.to_matrix(tr.quats[0]) @ CV_FROM_GL
    np.testing.assert_allclose(gl, Q.to_matrix(q), atol=1e-12)
    assert tr.extras["fov_deg"][0] == pytest.approx(np.degrees(0.8))


def test_gltf_without_camera_is_an_error(tmp_path):
    p = tmp_path / "x.gltf"
    p.write_text(json.dumps({"asset": {"version": "2.0"}, "nodes": [{}]}))
    with pytest.raises(PosekitError, match="no node with a camera"):
        read_trajectory(p)


def test_opencv_opengl_matrices_invert(track):
    rng = np.random.default_rng(29)
    q = Q.random(20, rng)
    c = rng.normal(size=(20, 3))
    m = matrices_from_pose(Pose(q, c), "opengl")
    back = pose_from_matrices(m, "opengl")
    assert np.degrees(Q.angle_between(back.quat, q)).max() < 1e-9
    np.testing.assert_allclose(back.translation, c)
    np.testing.assert_allclose(m[:, :3, :3], Q.to_matrix(q) @ np.diag([1, -1, -1]), atol=1e-15)


def test_each_format_names_its_camera_frame():
    from posekit.io import FORMATS

    frames = {name: f.camera_frame for name, f in FORMATS.items()}
    assert frames["nerfstudio"] == frames["camera-path"] == frames["gltf"] == "opengl"
    assert all(frames[n] == "opencv" for n in ("tum", "kitti", "euroc", "colmap", "json"))

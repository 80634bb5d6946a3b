"""Issue 29: camera paths designed from keyframes, orbits, and the path / orbit commands with their previews."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from posekit import Trajectory
from posekit import quat as Q
from posekit.camera_path import design_path, look_at_quats, orbit, read_keyframes, select_keys
from posekit.errors import PosekitError
from posekit.io import read_trajectory, write_trajectory
from posekit.io._render import CV_FROM_GL
from posekit.pose import Pose
from tests.cli_helpers import run_main

DATA = Path(__file__).parent / "data"


def _object_track(seed: int = 29, n: int = 100) -> Trajectory:
    """Views around an object at the origin: a wobbly circle of radius ~2, cameras looking near the object."""
    rng = np.random.default_rng(seed)
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    r = 2.0 + 0.3 * np.sin(3 * a + rng.uniform(0, 1))
    c = np.stack([r * np.cos(a), r * np.sin(a), 1.0 + 0.2 * np.sin(2 * a)], axis=1)
    q = look_at_quats(c, [0, 0, 0.5])
    q = Q.multiply(q, Q.from_rotvec(rng.normal(0, 0.03, (n, 3))))
    return Trajectory(1000.0 + np.arange(n) / 10, Pose(q, c))


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles between unit vectors ``(N, 3)``, degrees (atan2 of the cross and dot products: exact near 0)."""
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ni,ni->n", a, b)))


def _steps(c: np.ndarray, loop: bool) -> np.ndarray:
    if loop:
        c = np.concatenate([c, c[:1]])
    return np.linalg.norm(np.diff(c, axis=0), axis=1)


KEYS = [0, 20, 40, 60, 80]


def test_cli_constant_speed_loop_camera_path(tmp_path, capsys):
    track = tmp_path / "track.tum"
    tr = _object_track()
    write_trajectory(track, tr)
    out = tmp_path / "camera_path.json"
    code, stdout, err = run_main(["path", str(track), "--keys", ",".join(map(str, KEYS)), "-o", str(out), "--fps",
                                  "30", "--duration", "8", "--speed", "constant", "--loop", "--fov", "60", "--size",
                                  "1280,720", "--json"], capsys)
    assert code == 0, err
    d = json.loads(out.read_text())
    cams = d["camera_path"]
    assert len(cams) == 240
    assert (d["render_width"], d["render_height"], d["fps"], d["seconds"]) == (1280, 720, 30.0, 8.0)
    assert all(c["fov"] == 60.0 and c["aspect"] == pytest.approx(1280 / 720) for c in cams)
    m = np.array([c["camera_to_world"] for c in cams]).reshape(-1, 4, 4)
    centres = m[:, :3, 3]
    st = _steps(centres, loop=True)  # the seam (last to first) included
    assert (st.max() - st.min()) / st.mean() <= 0.01
    rot_cv = m[:, :3, :3] @ CV_FROM_GL
    keys = tr[np.array(KEYS)]
    for i in range(len(KEYS)):
        d_c = np.linalg.norm(centres - keys.positions[i], axis=1)
        j = int(np.argmin(d_c))
        assert d_c[j] <= 0.5 * st.mean()  # on the path within half a step
        ang = np.degrees(Q.angle_between(Q.from_matrix(rot_cv[j]), keys.quats[i]))
        step_ang = np.degrees(Q.angle_between(Q.from_matrix(rot_cv[j]), Q.from_matrix(rot_cv[(j + 1) % 240])))
        assert ang <= 0.75 * step_ang + 1e-6  # and so is its rotation
    summary = json.loads(stdout)
    assert summary["frames"] == 240 and summary["duration_s"] == 8.0 and summary["loop"] is True
    assert summary["path_length"] == pytest.approx(st.sum(), rel=1e-9)
    for key in ("peak_angular_speed_deg_s", "peak_angular_acceleration_deg_s2"):
        assert summary[key] > 0


def test_loop_is_smooth_across_the_seam():
    tr = _object_track()[np.array(KEYS)]
    p = design_path(tr, fps=30, duration=8, speed="constant", loop=True)
    c = p.positions
    # second differences of the centres: the seam's are like every other frame's
    ext = np.concatenate([c[-3:], c, c[:3]])
    acc = np.linalg.norm(ext[2:] - 2 * ext[1:-1] + ext[:-2], axis=1)
    jerk = np.linalg.norm(np.diff(ext[2:] - 2 * ext[1:-1] + ext[:-2], axis=0), axis=1)
    seam = jerk[[1, 2, 3, -4, -3, -2]]
    assert seam.max() <= 3 * np.median(jerk) + 1e-12
    assert acc.max() < 5 * np.median(acc)
    w = np.degrees(np.linalg.norm(p._omega(), axis=1))
    assert abs(w[-1] - w[0]) < 0.05 * w.mean() + 1e-9


def test_keys_speed_passes_keyframes_at_their_times():
    tr = _object_track()
    keys = tr[np.array([0, 10, 30, 60])]
    p = design_path(keys, fps=10)
    # keyframe times 1000.0, 1001.0, 1003.0, 1006.0 -> frames 0, 10, 30, 60 of a 10 fps path of 6 s
    assert len(p) == 61 and p.duration == 6.0
    np.testing.assert_allclose(p.key_times, [0, 1, 3, 6], atol=1e-12)
    np.testing.assert_allclose(p.positions[[10, 30]], keys.positions[1:3], atol=1e-12)
    np.testing.assert_allclose(p.positions[0], keys.positions[0], atol=1e-12)
    np.testing.assert_allclose(p.positions[-1], keys.positions[-1], atol=1e-12)
    assert np.degrees(Q.angle_between(p.quats[-1], keys.quats[-1])) < 1e-9
    np.testing.assert_allclose(p.timestamps, np.arange(61) / 10)


@pytest.mark.parametrize("rotation", ["spline", "squad"])
def test_path_goes_through_every_keyframe_pose(rotation):
    tr = _object_track()
    keys = tr[np.array([0, 15, 35, 50, 70])]
    p = design_path(keys, frames=71, fps=10, rotation=rotation)  # frame k at k / 70 of the keys' 7 s span
    idx = np.round(p.key_times * 10).astype(int)
    np.testing.assert_array_equal(idx, [0, 15, 35, 50, 70])
    np.testing.assert_allclose(p.positions[idx], keys.positions, atol=1e-9)
    assert np.degrees(Q.angle_between(p.quats[idx], keys.quats)).max() < 1e-7


def test_ease_in_out_starts_and_stops_gently():
    tr = _object_track()[np.array([0, 30, 60])]
    p = design_path(tr, fps=30, duration=4, speed="constant", ease="in-out")
    st = _steps(p.positions, loop=False)
    assert st[0] < 0.01 * st.max() and st[-1] < 0.01 * st.max()
    np.testing.assert_allclose(p.positions[0], tr.positions[0], atol=1e-12)
    np.testing.assert_allclose(p.positions[-1], tr.positions[-1], atol=1e-12)


def test_constant_speed_with_a_still_centre_turns_at_equal_steps():
    c = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 0], [2, 0, 0.0]])
    q = Q.from_axis_angle([0, 0, 1], np.radians([0, 0, 90, 90]))
    keys = Trajectory(np.arange(4.0), Pose(q, c))
    p = design_path(keys, fps=30, frames=301, speed="constant")
    k1, k2 = np.round(p.key_times[1:3] * 30).astype(int)
    turn = Q.angle_between(p.quats[k1:k2][:-1], p.quats[k1:k2][1:])
    inner = turn[2:-2]
    assert len(inner) > 10
    assert (inner.max() - inner.min()) / inner.mean() < 0.02


def test_look_at_keeps_the_target_centred_without_roll():
    tr = _object_track()[np.array(KEYS)]
    target, up = np.array([0.1, -0.2, 0.4]), np.array([0, 0, 1.0])
    p = design_path(tr, fps=30, duration=3, look_at=target, up=up, loop=True)
    r = Q.to_matrix(p.quats)
    d = target - p.positions
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    assert _angle_deg(r[:, :, 2], d).max() < 1e-9
    np.testing.assert_allclose(r[:, :, 0] @ up, 0, atol=1e-12)  # x level: no roll
    assert np.all(r[:, :, 1] @ up < 0)  # image y (down) points down


def test_orbit_cameras_at_the_radius_looking_at_the_centre(tmp_path, capsys):
    out = tmp_path / "orbit.json"
    code, stdout, err = run_main(["orbit", "-o", str(out), "--center", "0.5,-1,2", "--radius", "3", "--height",
                                  "1.5", "--frames", "90", "--turns", "1.5", "--fov", "45", "--up", "0,0,1",
                                  "--json"], capsys)
    assert code == 0, err
    d = json.loads(out.read_text())
    assert len(d["camera_path"]) == 90 and d["camera_path"][0]["fov"] == 45.0
    m = np.array([c["camera_to_world"] for c in d["camera_path"]]).reshape(-1, 4, 4)
    centre = np.array([0.5, -1, 2])
    rel = m[:, :3, 3] - centre
    np.testing.assert_allclose(np.linalg.norm(rel[:, :2], axis=1), 3.0, atol=1e-12)
    np.testing.assert_allclose(rel[:, 2], 1.5, atol=1e-12)
    forward = -m[:, :3, 2]  # OpenGL: the camera looks along −z
    to_c = -rel / np.linalg.norm(rel, axis=1, keepdims=True)
    assert _angle_deg(forward, to_c).max() < 1e-4
    np.testing.assert_allclose(m[:, 2, 0], 0, atol=1e-12)  # no roll: camera x level
    phi = np.unwrap(np.arctan2(rel[:, 1], rel[:, 0]))
    np.testing.assert_allclose(phi[-1] - phi[0], 1.5 * 2 * np.pi * 89 / 90, atol=1e-9)


def test_orbit_api_other_up_and_gltf(tmp_path):
    up = np.array([0, 1.0, 1.0]) / np.sqrt(2)
    p = orbit([1, 2, 3], 2.0, -0.5, 36, up=up)
    rel = p.positions - np.array([1, 2, 3])
    h = rel @ up
    np.testing.assert_allclose(h, -0.5, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(rel - h[:, None] * up, axis=1), 2.0, atol=1e-12)
    out = tmp_path / "orbit.glb"
    write_trajectory(out, p.trajectory)
    back = read_trajectory(out)
    fwd = Q.rotate(back.quats, [0, 0, 1.0])
    to_c = -rel / np.linalg.norm(rel, axis=1, keepdims=True)
    assert _angle_deg(fwd, to_c).max() < 1e-4


def test_keyframe_json_with_fov_interpolated(tmp_path):
    tr = _object_track()
    keys = [{"time": float(i), "position": tr.positions[k].tolist(), "quat_wxyz": tr.quats[k].tolist(),
             "fov": 40.0 + 10 * i} for i, k in enumerate([0, 25, 50])]
    p_json = tmp_path / "keys.json"
    p_json.write_text(json.dumps({"keyframes": keys}))
    kf = read_keyframes(p_json)
    p = design_path(kf, fps=10, frames=21)
    np.testing.assert_allclose(p.fov_deg[[0, 10, 20]], [40, 50, 60], atol=1e-9)
    assert 40 < p.fov_deg[5] < 50


def test_cli_keyframe_json_to_gltf_with_previews(tmp_path, capsys):
    tr = _object_track()
    keys = [{"position": tr.positions[k].tolist(), "quat_wxyz": tr.quats[k].tolist()} for k in (0, 30, 60)]
    (tmp_path / "keys.json").write_text(json.dumps({"keyframes": keys}))
    out, png, html = tmp_path / "path.gltf", tmp_path / "path.png", tmp_path / "path.html"
    code, _, err = run_main(["path", str(tmp_path / "keys.json"), "-o", str(out), "--frames", "50", "--ease",
                             "in-out", "--plot", str(png), "--html", str(html), "-q"], capsys)
    assert code == 0, err
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    page = html.read_text()
    assert page.lstrip().lower().startswith("<html") or page.lstrip().lower().startswith("<!doctype html")
    assert not re.search(r"<script[^>]+src=[\"']https?://", page)  # plotly.js inline: no network
    assert "Plotly.newPlot" in page and len(page) > 1_000_000
    for name in ('"name":"path"', '"name":"frustums"', '"name":"keyframes"'):
        assert name in page.replace(" ", "")
    assert len(read_trajectory(out)) == 50


@pytest.mark.parametrize("suffix", [".pdf", ".svg"])
def test_orbit_plot_by_extension(tmp_path, capsys, suffix):
    plot = tmp_path / f"orbit{suffix}"
    code, _, err = run_main(["orbit", "-o", str(tmp_path / "o.json"), "--center", "0,0,0", "--radius", "1",
                             "--frames", "12", "--plot", str(plot), "-q"], capsys)
    assert code == 0, err
    head = plot.read_bytes()[:400]
    assert head.startswith(b"%PDF") if suffix == ".pdf" else b"<svg" in head


def test_cli_errors(tmp_path, capsys):
    track = tmp_path / "t.tum"
    write_trajectory(track, _object_track())
    cases = [
        (["path", str(track), "--keys", "0,500", "-o", str(tmp_path / "a.json")], "out of range"),
        (["path", str(track), "--keys", "0,x", "-o", str(tmp_path / "a.json")], "--keys"),
        (["path", str(track), "-o", str(tmp_path / "a.json"), "--size", "10"], "--size"),
        (["path", str(track), "-o", str(tmp_path / "a.json"), "--look-at", "1,2"], "--look-at"),
        (["path", str(track), "-o", str(tmp_path / "a.json"), "--plot", str(tmp_path / "p.jpg")], "--plot"),
        (["path", str(track), "-o", str(tmp_path / "a.gltf"), "--dataparser-transforms", "x.json"],
         "applies to a camera-path"),
        (["orbit", "-o", str(tmp_path / "o.json"), "--center", "0,0,0", "--radius", "-1"], "radius"),
    ]
    for argv, msg in cases:
        code, _, err = run_main(argv, capsys)
        assert code == 2, (argv, err)
        assert msg in err, (argv, err)
    assert not (tmp_path / "a.json").exists()


def test_convert_to_nerfstudio_with_intrinsics(tmp_path, capsys):
    out = tmp_path / "out.json"
    code, _, err = run_main(["convert", str(DATA / "freiburg1_xyz-groundtruth.txt"), str(out), "--to", "nerfstudio",
                             "--intrinsics", "517.3,516.5,318.6,255.3,640,480"], capsys)
    assert code == 0, err
    d = json.loads(out.read_text())
    assert (d["fl_x"], d["fl_y"], d["cx"], d["cy"], d["w"], d["h"]) == (517.3, 516.5, 318.6, 255.3, 640, 480)
    code, _, err = run_main(["convert", str(DATA / "freiburg1_xyz-groundtruth.txt"), str(tmp_path / "x.json"),
                             "--to", "nerfstudio", "--intrinsics", "1,2,3"], capsys)
    assert code == 2 and "--intrinsics" in err


def test_smooth_writes_a_camera_path_directly(tmp_path, capsys):
    track = tmp_path / "shaky.tum"
    tr = _object_track(n=60)
    rng = np.random.default_rng(3)
    shaky = tr.replace(world_from_cam=Pose(tr.quats, tr.positions + rng.normal(0, 0.01, (60, 3))))
    write_trajectory(track, shaky)
    out = tmp_path / "camera_path.json"
    code, _, err = run_main(["smooth", str(track), "-o", str(out), "--fps", "30", "--fov", "40", "--size",
                             "800,600", "-q"], capsys)
    assert code == 0, err
    d = json.loads(out.read_text())
    assert d["fps"] == 30.0 and d["render_width"] == 800 and d["camera_path"][0]["fov"] == 40.0
    out2 = tmp_path / "transforms.json"
    code, _, err = run_main(["smooth", str(track), "-o", str(out2), "--intrinsics", "500,500,400,300,800,600", "-q"],
                            capsys)
    assert code == 0, err
    assert json.loads(out2.read_text())["fl_x"] == 500.0


def test_api_validation():
    tr = _object_track()
    with pytest.raises(PosekitError, match="at least 3 keyframes"):
        design_path(tr[:2], loop=True)
    with pytest.raises(PosekitError, match="speed"):
        design_path(tr[:3], speed="fast")
    with pytest.raises(PosekitError, match="duration and frames"):
        design_path(tr[:3], duration=2, frames=10)
    with pytest.raises(PosekitError, match="given twice"):
        select_keys(tr, [1, 1])
    same = Trajectory(np.arange(3.0), Pose(np.tile(tr.quats[:1], (3, 1)), np.tile(tr.positions[:1], (3, 1))))
    with pytest.raises(PosekitError, match="same pose"):
        design_path(same, speed="constant")
    with pytest.raises(PosekitError, match="looks along up"):
        look_at_quats([[0, 0, 5.0]], [0, 0, 0])

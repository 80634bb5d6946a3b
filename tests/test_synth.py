"""posekit.synth: spec validation, motions, renderer exactness, determinism, scene folders and their errors."""

from __future__ import annotations

import copy
import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.synth import load_spec, read_scene, render_scene, spec_from_dict
from posekit.synth.motion import evaluate_schedule, motion_trajectory
from posekit.synth.render import Renderer, supersample_matrix
from posekit.synth.targets import make_board

DATA = Path(__file__).resolve().parents[1] / "synthetic_data"
SPECS = sorted(DATA.glob("*.json"))

BASE = {
    "name": "tiny",
    "seed": 3,
    "camera": {"width": 400, "height": 300, "fx": 350.0, "fy": 350.0},
    "target": {
        "type": "charuco",
        "squares_x": 8,
        "squares_y": 6,
        "square_length": 0.035,
        "marker_length": 0.026,
        "dictionary": "DICT_5X5_100",
    },
    "motion": {
        "type": "orbit",
        "frames": 6,
        "fps": 30.0,
        "distance": 0.36,
        "tilt_deg": {"start": 15.0, "amplitude": 10.0, "cycles": 1.0},
        "azimuth_deg": [0.0, 250.0],
        "roll_deg": {"amplitude": 12.0},
        "shake": {"rotation_deg": 0.3, "translation_m": 0.002},
    },
    "render": {"supersample": 3},
}


def spec_dict(**changes):
    d = copy.deepcopy(BASE)
    for path, value in changes.items():
        node = d
        keys = path.split("__")
        for k in keys[:-1]:
            node = node.setdefault(k, {})
        if value is None:
            node.pop(keys[-1], None)
        else:
            node[keys[-1]] = value
    return d


def write_json(path: Path, obj) -> Path:
    path.write_text(json.dumps(obj))
    return path


def folder_digest(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.rglob("*"))
            if p.is_file()}


# ---------------------------------------------------------------------------------------------- specs
@pytest.mark.parametrize("path", SPECS, ids=[p.stem for p in SPECS])
def test_committed_specs_validate(path):
    spec = load_spec(path)
    assert spec.frames >= 30
    assert spec.camera.width >= 320
    traj = motion_trajectory(spec.motion, spec.seed)
    assert len(traj) == spec.frames
    assert np.all(np.diff(traj.timestamps) > 0)


def test_default_spec_matches_design_example():
    spec = load_spec(DATA / "charuco_default.json")
    cam = spec.camera
    assert (cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy) == (800, 600, 700.0, 700.0, 399.5, 299.5)
    assert spec.target["dictionary"] == "DICT_5X5_100" and spec.frames == 60 and spec.motion["fps"] == 30.0


def test_hard_spec_is_hard():
    spec = load_spec(DATA / "charuco_hard.json")
    assert np.any(spec.camera.dist_array != 0)
    assert spec.degradations["blur_sigma"][1] > 1.0 and spec.degradations["occlusion"]["probability"] > 0
    assert spec.motion["tilt_deg"]["start"] + spec.motion["tilt_deg"]["amplitude"] >= 60


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"camera__fx": None}, r"camera\.fx: missing required field"),
        ({"camera__fx": "700"}, r"camera\.fx: expected a number, got \"700\" \(str\)"),
        ({"camera__fx": -1.0}, r"camera\.fx: expected a number > 0"),
        ({"camera__width": 10.5}, r"camera\.width: expected an integer"),
        ({"camera__dist": [0, 0, 0]}, r"camera\.dist: expected a list of 5 numbers"),
        ({"seed": None}, r"seed: missing required field"),
        ({"seed": True}, r"seed: expected an integer"),
        ({"target__dictionary": "DICT_9X9_7"}, r"target\.dictionary: unknown ArUco dictionary 'DICT_9X9_7'"),
        ({"target__marker_length": 0.04}, r"target\.marker_length: must be smaller than square_length"),
        ({"target__type": "sphere"}, r"target\.type: expected one of 'charuco', 'textured-room'"),
        ({"target__squares_x": 30, "target__squares_y": 30}, r"target\.dictionary: has 100 markers"),
        ({"motion__type": "spiral"}, r"motion\.type: expected one of"),
        ({"motion__frames": "ten"}, r"motion\.frames: expected an integer"),
        ({"motion__distance": None}, r"motion\.distance: missing required field"),
        ({"motion__tilt_deg": {"strat": 1}}, r"motion\.tilt_deg\.strat: unknown schedule field"),
        ({"motion__timestamp_jitter": 0.02}, r"motion\.timestamp_jitter: must be below half a frame interval"),
        ({"motion__shake": [1, 2]}, r"motion\.shake: expected a JSON object"),
        ({"degradations__gain": [1.2, 0.8]}, r"degradations\.gain: expected \[low, high\] with low <= high"),
        ({"render__supersample": 0}, r"render\.supersample: expected an integer >= 1"),
    ],
)
def test_spec_errors_name_file_and_field(tmp_path, changes, match):
    path = write_json(tmp_path / "bad_spec.json", spec_dict(**changes))
    with pytest.raises(PosekitError, match=match) as info:
        load_spec(path)
    assert str(path) in str(info.value)


def test_spec_file_errors(tmp_path):
    with pytest.raises(PosekitError, match=r"nope\.json: no such scene spec"):
        load_spec(tmp_path / "nope.json")
    bad = tmp_path / "broken.json"
    bad.write_text('{"seed": 1,\n  "camera": }')
    with pytest.raises(PosekitError, match=r"broken\.json:2:\d+: invalid JSON"):
        load_spec(bad)
    arr = write_json(tmp_path / "list.json", [1, 2])
    with pytest.raises(PosekitError, match=r"top level: expected a JSON object"):
        load_spec(arr)


def test_reduced_scales_intrinsics_and_resamples_motion():
    spec = spec_from_dict(spec_dict(motion__frames=11))
    small = spec.reduced(size=(200, 150), frames=4)
    c0, c1 = spec.camera, small.camera
    assert c1.fx == pytest.approx(c0.fx / 2) and c1.fy == pytest.approx(c0.fy / 2)
    # pixel centre convention: (c + 0.5) scales
    assert c1.cx + 0.5 == pytest.approx((c0.cx + 0.5) / 2) and c1.cy + 0.5 == pytest.approx((c0.cy + 0.5) / 2)
    full = motion_trajectory(spec.motion, spec.seed)
    part = motion_trajectory(small.motion, small.seed)
    assert part.timestamps[0] == pytest.approx(full.timestamps[0]) and part.duration == pytest.approx(full.duration)
    # same path: first and last poses coincide (the shake is a function of time, so it agrees too)
    assert np.allclose(Q.angle_between(part.quats[[0, -1]], full.quats[[0, -1]]), 0, atol=1e-9)
    assert np.allclose(part.positions[[0, -1]], full.positions[[0, -1]], atol=1e-12)
    with pytest.raises(PosekitError, match=r"size: expected at least 16x16"):
        spec.reduced(size=(8, 8))
    with pytest.raises(PosekitError, match=r"frames: expected a positive integer"):
        spec.reduced(frames=0)


def test_schedule_formula():
    s = np.linspace(0, 1, 7)
    sched = {"start": 1.0, "end": 3.0, "amplitude": 0.5, "cycles": 2.0, "phase_deg": 30.0}
    expect = 1.0 + 2.0 * s + 0.5 * np.sin(2 * np.pi * 2.0 * s + np.radians(30.0))
    assert np.allclose(evaluate_schedule(sched, s), expect)


def test_orbit_looks_at_centre_and_shake_rms():
    spec = spec_from_dict(spec_dict(motion__shake=None, motion__roll_deg=0.0, motion__frames=40))
    traj = motion_trajectory(spec.motion, spec.seed)
    centre = np.array(spec.motion["center"])
    z_axis = Q.rotate(traj.quats, np.array([0.0, 0.0, 1.0]))
    to_centre = centre - traj.positions
    to_centre /= np.linalg.norm(to_centre, axis=1, keepdims=True)
    assert np.allclose(np.einsum("ij,ij->i", z_axis, to_centre), 1.0, atol=1e-12)
    assert np.allclose(np.linalg.norm(traj.positions - centre, axis=1), 0.36)
    # image "down" (camera y) stays in the plane spanned by world y and the viewing direction (no roll)
    x_axis = Q.rotate(traj.quats, np.array([1.0, 0.0, 0.0]))
    assert np.allclose(x_axis[:, 1], 0.0, atol=1e-12)
    shaken = spec_from_dict(spec_dict(motion__frames=400, motion__fps=100.0,
                                      motion__shake={"rotation_deg": 0.5, "translation_m": 0.0}))
    calm = spec_from_dict(spec_dict(motion__frames=400, motion__fps=100.0, motion__shake=None))
    a = motion_trajectory(shaken.motion, 1)
    b = motion_trajectory(calm.motion, 1)
    rms = np.sqrt(np.mean(np.degrees(Q.angle_between(a.quats, b.quats)) ** 2))
    assert 0.3 < rms < 0.7, rms


# ---------------------------------------------------------------------------------------------- renderer
def _corner_errors(spec, frames):
    import cv2

    r = Renderer(spec)
    obj = np.asarray(make_board(spec.target).getChessboardCorners(), np.float64)
    cam = spec.camera
    errs = []
    for i in frames:
        img = r.render(i).astype(np.float32)
        cw = r.groundtruth.world_from_cam[i].inverse()
        rv, _ = cv2.Rodrigues(cw.rotation_matrix)
        proj, _ = cv2.projectPoints(obj, rv, cw.translation, cam.K, cam.dist_array)
        proj = proj.reshape(-1, 2)
        # a symmetric blur moves no X-junction; it makes cornerSubPix's gradients isotropic
        sm = cv2.GaussianBlur(img, (0, 0), 1.0)
        crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-5)
        found = cv2.cornerSubPix(sm, proj.astype(np.float32).reshape(-1, 1, 2).copy(), (3, 3), (-1, -1), crit)
        errs.append(found.reshape(-1, 2) - proj)
    return np.concatenate(errs)


@pytest.mark.parametrize("dist", [None, [-0.15, 0.05, 0.001, -0.001, 0.0]], ids=["pinhole", "distorted"])
def test_renderer_puts_corners_where_projectpoints_says(dist):
    spec = spec_from_dict(spec_dict(**({"camera__dist": dist} if dist else {})))
    d = _corner_errors(spec, range(0, 6, 2))
    err = np.linalg.norm(d, axis=1)
    median, bias = float(np.median(err)), np.abs(d.mean(axis=0))
    assert median < 0.05, f"median corner error {median:.4f} px"
    assert np.all(bias < 0.01), f"mean signed error {bias} px (a convention error shows here)"
    assert np.percentile(err, 95) < 0.1


def test_a_half_pixel_convention_error_would_be_caught():
    # the same check with the image shifted by 1/2 supersampled pixel fails: the test has teeth
    import cv2

    spec = spec_from_dict(spec_dict())
    r = Renderer(spec)
    img = r.render(0).astype(np.float32)
    shifted = cv2.warpAffine(img, np.float32([[1, 0, 0.5], [0, 1, 0]]), img.shape[::-1], flags=cv2.INTER_LINEAR)
    obj = np.asarray(make_board(spec.target).getChessboardCorners(), np.float64)
    cw = r.groundtruth.world_from_cam[0].inverse()
    rv, _ = cv2.Rodrigues(cw.rotation_matrix)
    proj, _ = cv2.projectPoints(obj, rv, cw.translation, spec.camera.K, None)
    sm = cv2.GaussianBlur(shifted, (0, 0), 1.0)
    found = cv2.cornerSubPix(sm, proj.astype(np.float32).copy(), (3, 3), (-1, -1), (3, 100, 1e-5))
    assert abs(float(np.mean(found.reshape(-1, 2)[:, 0] - proj.reshape(-1, 2)[:, 0])) - 0.5) < 0.05


def test_supersample_matrix_maps_pixel_areas():
    k = 3
    S = supersample_matrix(k)
    # output pixel u covers [u-1/2, u+1/2]; its k sub-pixel centres average back to u
    U = S @ np.array([5.0, 7.0, 1.0])
    subs = np.arange(k) - (k - 1) / 2 + U[0]
    assert np.allclose(((subs + 0.5) / k - 0.5).mean(), 5.0)
    assert np.allclose((subs[0] + 0.5) / k - 0.5 - 0.5 / k, 4.5)


def test_quad_behind_camera_is_clipped():
    # camera almost in the board plane, near its middle: part of the board is behind the camera
    spec = spec_from_dict(spec_dict(motion__distance=0.08, motion__tilt_deg=84.0, motion__shake=None,
                                    motion__frames=1, degradations={}))
    r = Renderer(spec)
    wfc = r.groundtruth.world_from_cam[0]
    z = (r.corners - wfc.translation) @ wfc.rotation_matrix
    assert (z[:, 2] < 0).any() and (z[:, 2] > 0).any()
    img = r.render_clean(0)
    cv = r.cv
    R_cw = wfc.rotation_matrix.T
    rays = np.stack(np.meshgrid(np.arange(cv.size[0]), np.arange(cv.size[1])), -1).reshape(-1, 2)
    rays = np.column_stack([rays, np.ones(len(rays))]) @ np.linalg.inv(cv.SK).T
    d_w = rays @ R_cw  # world directions
    lam = -wfc.translation[2] / d_w[:, 2]  # ray parameter where it meets the board plane z = 0
    hit = wfc.translation + lam[:, None] * d_w
    lo, hi = r.corners[0, :2], r.corners[2, :2]
    on_board = (lam > 0) & np.all((hit[:, :2] > lo - 1e-3) & (hit[:, :2] < hi + 1e-3), axis=1)
    mirrored = (lam < 0) & np.all((hit[:, :2] > lo) & (hit[:, :2] < hi), axis=1)
    flat = img.ravel()
    assert mirrored.sum() > 1000  # a plain homography would paint these
    assert np.all(flat[~on_board] == np.float32(spec.render["background"]))
    assert flat[on_board].std() > 0.2


def test_room_render_is_geometrically_consistent():
    import cv2

    spec = load_spec(DATA / "textured_room.json").reduced(size=(320, 240), frames=16)
    r = Renderer(spec)
    a, b = r.render(3), r.render(4)
    sift = cv2.SIFT_create(1000)
    ka, da = sift.detectAndCompute(a, None)
    kb, db = sift.detectAndCompute(b, None)
    good = [m[0] for m in cv2.BFMatcher().knnMatch(da, db, k=2) if m[0].distance < 0.7 * m[1].distance]
    pa = np.array([ka[m.queryIdx].pt for m in good])
    pb = np.array([kb[m.trainIdx].pt for m in good])
    assert len(good) > 100
    gt = r.groundtruth
    Ra, Rb = Q.to_matrix(gt.quats[3]), Q.to_matrix(gt.quats[4])
    R = Rb.T @ Ra
    t = Rb.T @ (gt.positions[3] - gt.positions[4])
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    Kinv = np.linalg.inv(spec.camera.K)
    F = Kinv.T @ tx @ R @ Kinv
    xa, xb = np.column_stack([pa, np.ones(len(pa))]), np.column_stack([pb, np.ones(len(pb))])
    Fa, Ftb = xa @ F.T, xb @ F
    samp = np.abs(np.einsum("ij,ij->i", xb, Fa)) / np.sqrt(Fa[:, 0] ** 2 + Fa[:, 1] ** 2 + Ftb[:, 0] ** 2 +
                                                            Ftb[:, 1] ** 2)
    assert np.median(samp) < 0.2, np.median(samp)
    # a 0.5 degree rotation error in the "ground truth" is clearly visible in the same statistic
    R_bad = Q.to_matrix(Q.from_axis_angle([0, 1, 0], np.radians(0.5))) @ R
    F = Kinv.T @ tx @ R_bad @ Kinv
    Fa, Ftb = xa @ F.T, xb @ F
    samp_bad = np.abs(np.einsum("ij,ij->i", xb, Fa)) / np.sqrt(Fa[:, 0] ** 2 + Fa[:, 1] ** 2 + Ftb[:, 0] ** 2 +
                                                                Ftb[:, 1] ** 2)
    assert np.median(samp_bad) > 3 * np.median(samp)


def test_degradations_change_pixels_but_not_geometry():
    clean = Renderer(spec_from_dict(spec_dict(motion__frames=2)))
    noisy = Renderer(spec_from_dict(spec_dict(motion__frames=2, degradations={"noise_sigma": 3.0, "gain": [0.8, 0.9]})))
    a, b = clean.render(1).astype(float), noisy.render(1).astype(float)
    assert np.allclose(clean.groundtruth.quats, noisy.groundtruth.quats)
    diff = b - 0.85 * a
    assert 1.5 < np.std(diff) < 8.0 and b.mean() < a.mean()


# ---------------------------------------------------------------------------------------------- scene folders
@pytest.fixture(scope="module")
def tiny_scene(tmp_path_factory):
    out = tmp_path_factory.mktemp("scene") / "tiny"
    calls = []

    def progress(iterable, total):
        calls.append(total)
        return iterable

    render_scene(spec_dict(), out, progress=progress)
    assert calls == [6]
    return out


def test_scene_folder_layout_and_round_trip(tiny_scene):
    scene = read_scene(tiny_scene)
    data = json.loads((tiny_scene / "scene.json").read_text())
    assert set(data) >= {"camera", "target", "frames"}
    assert data["camera"]["model"] == "pinhole" and len(data["camera"]["dist"]) == 5
    assert [f["file"] for f in data["frames"]] == [f"images/{i:06d}.png" for i in range(6)]
    assert scene.camera.K.shape == (3, 3) and scene.camera.dist.shape == (5,)
    assert scene.camera.width == 400 and scene.camera.cx == pytest.approx(199.5)
    assert scene.frames[0] == (data["frames"][0]["file"], data["frames"][0]["timestamp"])
    assert scene.groundtruth is not None and len(scene.groundtruth) == 6
    truth = Renderer(spec_from_dict(spec_dict())).groundtruth
    assert np.allclose(Q.angle_between(scene.groundtruth.quats, truth.quats), 0, atol=1e-9)
    assert np.allclose(scene.groundtruth.positions, truth.positions, atol=1e-8)
    assert scene.groundtruth.names == scene.names


def test_render_is_deterministic(tiny_scene, tmp_path):
    again = render_scene(spec_dict(), tmp_path / "again")
    assert folder_digest(again) == folder_digest(tiny_scene)
    # and a different seed is a different scene
    other = render_scene(spec_dict(seed=4), tmp_path / "other")
    assert folder_digest(other)["images/000001.png"] != folder_digest(tiny_scene)["images/000001.png"]


def test_render_refuses_a_foreign_folder(tmp_path):
    (tmp_path / "mine.txt").write_text("keep me")
    with pytest.raises(PosekitError, match=r"out_dir: .* is not empty and is not a scene folder"):
        render_scene(spec_dict(), tmp_path)
    assert (tmp_path / "mine.txt").read_text() == "keep me"


def test_rerender_smaller_removes_stale_images(tmp_path):
    out = render_scene(spec_dict(), tmp_path / "s")
    render_scene(spec_dict(motion__frames=3), out)
    assert sorted(p.name for p in (out / "images").iterdir()) == ["000000.png", "000001.png", "000002.png"]
    assert len(read_scene(out).frames) == 3


def _copy_scene(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst)
    return dst


def _edit_json(scene: Path, edit) -> Path:
    path = scene / "scene.json"
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda d: d["camera"].pop("fx"), r"scene\.json: camera\.fx: missing required field"),
        (lambda d: d["camera"].update(fy="700"), r"scene\.json: camera\.fy: expected a number, got \"700\""),
        (lambda d: d["camera"].update(width=400.5), r"scene\.json: camera\.width: expected an integer"),
        (lambda d: d["camera"].update(dist=[0, 0]), r"scene\.json: camera\.dist: expected a list of 5 numbers"),
        (lambda d: d["camera"].update(model="fisheye"), r"camera\.model: only 'pinhole' cameras are supported"),
        (lambda d: d.pop("camera"), r"scene\.json: camera: missing required field"),
        (lambda d: d.pop("frames"), r"scene\.json: frames: missing required field"),
        (lambda d: d.update(frames={}), r"scene\.json: frames: expected a list"),
        (lambda d: d["frames"][2].pop("file"), r"scene\.json: frames\[2\]\.file: missing required field"),
        (lambda d: d["frames"][1].update(timestamp="0.1"), r"frames\[1\]\.timestamp: expected a number"),
        (lambda d: d["frames"][3].update(timestamp=0.0), r"frames\[3\]\.timestamp: must be greater than"),
        (lambda d: d["target"].update(dictionary="DICT_5X5_1000000"),
         r"scene\.json: target\.dictionary: unknown ArUco dictionary 'DICT_5X5_1000000'"),
        (lambda d: d["target"].pop("square_length"), r"target\.square_length: missing required field"),
        (lambda d: d["target"].update(squares_x="8"), r"target\.squares_x: expected an integer"),
        (lambda d: d.update(target=[1]), r"scene\.json: target: expected a JSON object"),
    ],
)
def test_read_scene_errors_name_file_and_field(tiny_scene, tmp_path, edit, match):
    scene = _copy_scene(tiny_scene, tmp_path / "copy")
    _edit_json(scene, edit)
    with pytest.raises(PosekitError, match=match):
        read_scene(scene)


def test_read_scene_missing_image_names_file_and_field(tiny_scene, tmp_path):
    scene = _copy_scene(tiny_scene, tmp_path / "copy")
    (scene / "images" / "000004.png").unlink()
    with pytest.raises(PosekitError, match=r"scene\.json: frames\[4\]\.file: image .*000004\.png does not exist"):
        read_scene(scene)


def test_read_scene_folder_and_json_errors(tiny_scene, tmp_path):
    with pytest.raises(PosekitError, match=r"no such scene folder"):
        read_scene(tmp_path / "absent")
    scene = _copy_scene(tiny_scene, tmp_path / "copy")
    (scene / "scene.json").write_text("{\n\n  oops")
    with pytest.raises(PosekitError, match=r"scene\.json:3:\d+: invalid JSON"):
        read_scene(scene)
    (scene / "scene.json").unlink()
    with pytest.raises(PosekitError, match=r"scene\.json: no such scene\.json"):
        read_scene(scene)


def test_read_scene_ignores_unknown_fields_and_accepts_other_targets(tiny_scene, tmp_path):
    scene = _copy_scene(tiny_scene, tmp_path / "copy")

    def edit(d):
        d["made_by"] = {"tool": "someone else"}
        d["camera"]["serial"] = "X1"
        d["frames"][0]["exposure"] = 0.01
        d["target"]["colour"] = "white"

    _edit_json(scene, edit)
    sc = read_scene(scene)
    assert sc.target["colour"] == "white" and len(sc.frames) == 6
    _edit_json(scene, lambda d: d.update(target={"type": "april-grid", "whatever": 1}))
    assert read_scene(scene).target["type"] == "april-grid"


def test_read_scene_groundtruth_must_match_frames(tiny_scene, tmp_path):
    scene = _copy_scene(tiny_scene, tmp_path / "copy")
    lines = (scene / "groundtruth.tum").read_text().splitlines()
    (scene / "groundtruth.tum").write_text("\n".join(lines[:-1]) + "\n")
    with pytest.raises(PosekitError, match=r"groundtruth\.tum: expected 6 poses .* got 5"):
        read_scene(scene)
    (scene / "groundtruth.tum").unlink()
    assert read_scene(scene).groundtruth is None


def test_demo_scene_is_the_committed_demo_spec():
    from posekit.demo import DEMO_SCENE

    assert json.loads((DATA / "charuco_demo.json").read_text()) == DEMO_SCENE
    spec = load_spec(DATA / "charuco_demo.json")
    assert spec.target == load_spec(DATA / "charuco_default.json").target
